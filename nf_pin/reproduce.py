"""Reproduce the paper end to end: identify, run every controller on Figs. 2-4, report.

:func:`reproduce` is what ``nf-pin reproduce`` runs: the property checks, one identification per
NF variant, every (scenario, controller) job through the one batch runner
(:mod:`nf_pin.runner`), then figures, animations, metrics and the report. Everything is written
into a hidden staging folder first and moved into the output folder file by file when complete
(:class:`~nf_pin.atomic.OwnedFolder`): an interrupted run leaves the previous results whole, and
files in the folder that nf-pin did not write are never touched.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nf_pin.arm import Arm
from nf_pin.atomic import OwnedFolder, write_atomically
from nf_pin.controllers import NFAdaptiveController
from nf_pin.controllers.registry import CONTROLLER_NAMES, CONTROLLERS
from nf_pin.controllers.resolve import resolve
from nf_pin.exceptions import InvalidInputError, NfPinError
from nf_pin.identification import identify
from nf_pin.league import LeagueSpec, run_league, write_league
from nf_pin.league.outputs import league_html
from nf_pin.properties import verify_properties
from nf_pin.report import claim_verdicts, write_report
from nf_pin.runner import Failure, Job, JobOutcome, ProcessExecutor, Progress, run_batch
from nf_pin.runner.batch import build_controller, job_scenario, nominal_arm, run_job
from nf_pin.serialize import dumps, jsonable
from nf_pin.simulation import SCENARIOS, PlantSettings, Scenario, gain_condition_for_run, paper_scenario
from nf_pin.tasks import SuiteOptions, make_suite
from nf_pin.visual.meshcat_export import export_animation
from nf_pin.visual.plots import plot_comparison, plot_torques, plot_tracking_error
from nf_pin.visual.report_page import write_report_page

__all__ = ["ReproduceConfig", "ReproduceResult", "reproduce", "DEFAULT_CONTROLLERS", "SCENARIO_NAMES"]

#: Every controller of the registry: the NF controller (default variant and the paper's method as
#: written) and the baselines.
DEFAULT_CONTROLLERS = CONTROLLER_NAMES
SCENARIO_NAMES = tuple(SCENARIOS)


@dataclass
class ReproduceConfig:
    """What ``nf-pin reproduce`` runs.

    Attributes
    ----------
    out : Path
        Output folder: new, empty, or written by ``nf-pin reproduce`` before (its own files are
        replaced, nothing else is touched).
    duration : float
        Simulated seconds per run (the paper's figures show the first and the last 10 s).
    arm : str
        Built-in arm name or URDF path.
    controllers, scenarios : tuples of names
    dt : float
        RK4 step.
    jobs : int
        Worker processes for the simulations (both cores by default).
    animate : bool
        Write one meshcat HTML animation per scenario (NF controller).
    fps : float
        Animation frame rate (frames are decimated, time is not).
    seed : int
        Identification and verification seed. Each NF variant identifies its own T-S model with
        its own settings (``nf_pin.controllers.NF_PAPER``, ``NF_DEFAULT``).
    plant : PlantSettings
        The realistic plant (:class:`~nf_pin.simulation.PlantSettings`: actuator saturation,
        measurement noise, joint friction), none of it by default: the paper simulates Eq. (3)
        without them, and ``report.md`` says which were used.
    lock_joints : tuple of str
        Joints of ``arm`` fixed at their neutral position (:meth:`Arm.load`'s ``locked_joints``,
        ``--lock-joints``), for the identification, every run and the report.
    tasks : tuple of Task
        Task files (``--task``, :mod:`nf_pin.tasks`) run as scenarios named by the tasks' names
        (list them in ``scenarios``).
    bench : int
        Also run a league (:mod:`nf_pin.league`) of the controllers on this many test tasks
        (``make_suite(arm, "test", bench, seed)``, drawn for the run's duration), added to report.md
        and report.html; 0: none.
    presets : dict
        Controller name -> partial settings (a preset file's ``[settings]``, ``--preset FILE``)
        over the resolved settings (:func:`nf_pin.controllers.resolve.resolve`).
    """

    out: Path = Path("results")
    duration: float = 50.0
    arm: str = "two_link"
    controllers: tuple = DEFAULT_CONTROLLERS
    scenarios: tuple = SCENARIO_NAMES
    dt: float = 1e-3
    jobs: int = 2
    animate: bool = True
    fps: float = 30.0
    seed: int = 0
    verify_samples: int = 100
    plant: PlantSettings = field(default_factory=PlantSettings)
    lock_joints: tuple = ()
    tasks: tuple = ()
    bench: int = 0
    presets: dict = field(default_factory=dict)

    def scenario(self, name: str, arm) -> Scenario:
        """The scenario ``name``: the task of that name, or the paper's (:func:`paper_scenario`)."""
        task = {t.name: t for t in self.tasks}.get(name)
        if task is not None:
            return task.scenario(arm, duration=self.duration)
        return paper_scenario(name, arm, duration=self.duration)

    def validate(self) -> None:
        if not np.isfinite(self.duration) or self.duration <= 0:
            raise InvalidInputError(f"duration must be a positive number of seconds, got {self.duration}")
        if not np.isfinite(self.dt) or self.dt <= 0 or self.dt > self.duration:
            raise InvalidInputError(f"dt must be positive and at most the duration, got {self.dt}")
        if self.jobs < 1:
            raise InvalidInputError(f"jobs must be >= 1, got {self.jobs}")
        known = SCENARIO_NAMES + tuple(t.name for t in self.tasks)
        bad = [s for s in self.scenarios if s not in known]
        if bad or not self.scenarios:
            raise InvalidInputError(f"unknown scenario(s) {bad}: use {', '.join(known)}")
        bad = [c for c in self.controllers if c not in CONTROLLERS]
        if bad or not self.controllers:
            raise InvalidInputError(f"unknown controller(s) {bad}: use {', '.join(CONTROLLERS)}")
        bad = [c for c in self.presets if c not in self.controllers]
        if bad:
            raise InvalidInputError(f"a preset is for {bad[0]!r}, which is not among the controllers run "
                                    f"({', '.join(self.controllers)})")

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d.update(d.pop("plant").to_dict())  # the plant's settings stay top-level keys of metrics.json
        d["out"] = str(self.out)
        d["controllers"], d["scenarios"] = list(self.controllers), list(self.scenarios)
        d["lock_joints"] = list(self.lock_joints)
        d["tasks"] = [t.to_dict() for t in self.tasks]
        return d


@dataclass
class ReproduceResult:
    """Where the results went and the metrics table."""

    out: Path
    files: list
    metrics: list
    wall_s: float
    identification: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"out": str(self.out), "files": [str(f) for f in self.files], "wall_s": self.wall_s,
                "metrics": self.metrics, "identification": self.identification}


def _options(config: ReproduceConfig, c: str) -> dict:
    """Controller ``c``'s partial settings in this run: its preset, and the run's identification seed (NF)."""
    options = dict(config.presets.get(c, {}))
    if CONTROLLERS[c].needs_model:
        options["identify"] = {**dict(options.get("identify", {})), "seed": config.seed}
    return options


def _settings(config: ReproduceConfig, arm, c: str):
    """Controller ``c``'s resolved settings in this run: what its job's ``make_controller(c, arm, **options)`` builds
    (a shipped preset matching the arm under :func:`_options`), not the controller's own preset alone."""
    return resolve(c, arm, overrides=_options(config, c))


def _jobs(config: ReproduceConfig, model_paths: dict) -> list[Job]:
    tasks = {t.name: t.to_dict() for t in config.tasks}
    return [Job(arm=config.arm, lock_joints=tuple(config.lock_joints), scenario=s, controller=c,
                duration=config.duration, dt=config.dt, model=str(model_paths[c]) if c in model_paths else None,
                gain_condition=c in model_paths, plant=config.plant, task=tasks.get(s), options=_options(config, c))
            for s in config.scenarios for c in config.controllers]


def _run(job: Job) -> JobOutcome:
    r"""One job of the reproduction, condition (30) included for the NF runs.

    A controller whose :math:`\hat x` follows the reference (Eq. (23) imposed) has
    :math:`\hat x(t)` in closed form (:func:`~nf_pin.simulation.nf_reference`), which is all that
    condition (30) reads of its state: its run records no controller state (for the composite law
    that would be every filter and memory entry at every step, about 1 GB per 50 s run) and the
    condition is evaluated on the plain result. Any other NF controller is recorded
    (:func:`~nf_pin.runner.run_job` with ``gain_condition``).
    """
    scenario, _ = job.plant.apply(job_scenario(job))
    controller = build_controller(job, scenario) if job.gain_condition else None
    if not (isinstance(controller, NFAdaptiveController) and controller.xhat_dynamics == "reference"):
        return run_job(job)
    outcome = run_job(dataclasses.replace(job, gain_condition=False))
    try:
        gc = gain_condition_for_run(scenario.plant, controller, outcome.result).to_dict()
    except Exception as exc:  # the report says why the condition could not be evaluated
        gc = {"error": f"{type(exc).__name__}: {exc}"}
    return dataclasses.replace(outcome, job=job, gain_condition=gc)


#: Simulated seconds of the run that compiles an NF controller's kernels after its identification.
COMPILE_RUN_S = 0.005


def _task(kind: str, arg):
    """One call of the reproduction's batches, in a worker: ``("run", Job)`` a run (:func:`_run`),
    ``("verify", (arm, lock_joints, samples, seed))`` the property checks,
    ``("identify", (arm, lock_joints, controller, options, path, job))`` a T-S model identified with the
    controller's resolved identification settings (``options``: its partial settings, the run's seed
    in them), saved to ``path``, then ``job`` (the controller's first run) for :data:`COMPILE_RUN_S`
    simulated seconds, which compiles the controller's kernels into numba's cache (or loads them) in
    this worker while the other runs go on, before the batch of the NF runs starts; returns the
    JSON-ready summary of the identification."""
    if kind == "run":
        return _run(arg)
    if kind == "verify":
        spec, lock, samples, seed = arg
        return verify_properties(nominal_arm(spec, lock), samples=samples, seed=seed)
    spec, lock, c, options, path, job = arg
    arm = nominal_arm(spec, lock)
    ident = identify(arm, settings=resolve(c, arm, overrides=options).identify, free_run_check=False)
    ident.model.save(path)
    _run(dataclasses.replace(job, duration=min(job.duration, max(COMPILE_RUN_S, 2 * job.dt))))
    return jsonable(_ident_summary(ident))


def _share(grids: dict, scenario: str, result) -> None:
    """The runs of a scenario share its time grid and reference arrays (one copy in this process
    instead of one per controller): ``grids[scenario]`` is its longest result so far."""
    ref = grids.setdefault(scenario, result)
    if result.t.shape[0] > ref.t.shape[0]:
        grids[scenario], ref = result, result
    for name in ("t", "q_desired", "v_desired"):
        mine, theirs = getattr(result, name), getattr(ref, name)
        if mine is not theirs and mine.shape == theirs.shape and np.array_equal(mine, theirs):
            setattr(result, name, theirs)


def _batches(config: ReproduceConfig, tmp: Path, bar: Progress) -> tuple:
    """Everything that runs on the workers, in two batches of :func:`~nf_pin.runner.run_batch`: the
    identifications (each compiling its controller's kernels, the longest compilations of a fresh
    install: one identification per NF kernel, the law with terms first, the other after the first
    scenario's runs without a model, the others after all runs, when their kernel is in numba's cache),
    the property checks and the runs without a T-S model; then
    the NF runs on the models just saved, their kernels in numba's cache. Returns the property
    report, the identification summaries and the jobs with their outcomes (in job order)."""
    lock = tuple(config.lock_joints)
    model_paths = {c: tmp / f"model_{c}.npz" for c in config.controllers if CONTROLLERS[c].needs_model}
    jobs = _jobs(config, model_paths)
    first_run = {c: next(j for j in jobs if j.controller == c) for c in model_paths}
    identifications = {c: ("identify", (config.arm, lock, c, _options(config, c), path, first_run[c]))
                       for c, path in model_paths.items()}
    # one compilation per NF kernel (the law with optional terms, or without): an identification whose kernel an
    # earlier one compiles goes after the runs, so that two workers do not compile the same kernel at once. On a
    # fresh install the first call compiles the identification's kernels and the simulator's, then the longest NF
    # kernel (the law with terms) and the law's parts the kernels share; the other workers start on the first
    # scenario's runs without a model (their own kernels) and reach the other NF kernels' identifications after
    # them, when what they share with the first is in numba's cache (not compiled twice, at once, in two workers)
    arm = nominal_arm(config.arm, lock)
    kernels: dict = {}
    for c in model_paths:
        kernels.setdefault(bool(_settings(config, arm, c).terms), c)
    leaders = [kernels[terms] for terms in sorted(kernels, reverse=True)]  # the law with terms first
    verify = ("verify", (config.arm, lock, config.verify_samples, config.seed))
    opening = [("run", j) for j in jobs if j.model is None and j.scenario == config.scenarios[0]]
    rest = [("run", j) for j in jobs if j.model is None and j.scenario != config.scenarios[0]]
    first = ([identifications[c] for c in leaders[:1]] + opening + [identifications[c] for c in leaders[1:]]
             + [verify] + rest + [identifications[c] for c in model_paths if c not in leaders])
    second = [("run", j) for j in jobs if j.model is not None]
    by_job: dict = {}
    grids: dict = {}

    def done(calls: list):
        def step(k: int, value) -> None:
            kind, arg = calls[k]
            if isinstance(value, Failure):
                what = {"run": lambda: f"{arg.scenario} {arg.controller}", "verify": lambda: "the property checks",
                        "identify": lambda: f"the identification for {arg[2]}"}[kind]()
                raise NfPinError(f"{what} failed: {value}")
            if kind == "verify":
                bar.step("verified the paper's assumptions")
            elif kind == "identify":
                bar.step(f"identified the T-S model of {arg[2]}")
            else:
                _share(grids, arg.scenario, value.result)
                by_job[id(arg)] = value
                bar.step(f"{arg.scenario} {arg.controller}" + (" (diverged)" if value.result.diverged else ""))
        return step

    values = run_batch(first, fn=_task, executor=ProcessExecutor(config.jobs), on_result=done(first))
    if second:
        run_batch(second, fn=_task, executor=ProcessExecutor(config.jobs), on_result=done(second))
    by_call = {id(call): value for call, value in zip(first, values)}
    report = by_call[id(verify)]
    identification = {c: by_call[id(identifications[c])] for c in model_paths}
    return report, identification, jobs, [by_job[id(j)] for j in jobs]


def reproduce(config: ReproduceConfig, *, progress: bool = True) -> ReproduceResult:
    """Run the identification and every (scenario, controller) pair; write figures and report.

    Files written into ``config.out``: ``fig2.png``, ``fig3.png``, ``fig4.png`` (the paper's
    layout, NF controller), ``comparison_figN.png`` (error norm of every controller, log scale),
    ``torques_figN.png``, ``metrics.json``, ``metrics.csv``, ``report.md``, ``report.html`` (every run on one
    offline page: :mod:`nf_pin.visual.report_page`), ``figN.html``
    (meshcat animations, NF controller), ``model_<controller>.npz`` (the identified T-S models).
    ``config.out`` must be new, empty, or a folder ``nf-pin reproduce`` wrote before
    (:class:`~nf_pin.atomic.OwnedFolder`): only its own files are replaced, nothing else is touched.
    """
    config.validate()
    arm = Arm.load(config.arm, locked_joints=config.lock_joints)  # fails fast on a bad arm, before any work
    config.plant.check(arm)  # ... and on bad plant settings
    for task in config.tasks:  # ... and on a task that does not fit the arm
        task.check(arm, where=task.name, duration=config.duration)
    folder = OwnedFolder(config.out, kind="reproduce")
    start = time.perf_counter()
    with folder.staging() as tmp:
        n_runs = len(config.scenarios) * len(config.controllers)
        n_models = sum(CONTROLLERS[c].needs_model for c in config.controllers)
        bar = Progress(n_runs + 1 + n_models, enabled=progress, desc="reproduce")

        report, identification, jobs, outcomes = _batches(config, tmp, bar)
        settings = {c: _settings(config, arm, c) for c in config.controllers}  # what each run used
        results = {(j.scenario, j.controller): o.result for j, o in zip(jobs, outcomes)}
        extras = {(j.scenario, j.controller): {"parameters": o.parameters, "settings": settings[j.controller].to_dict(),
                                               **({"gain_condition": o.gain_condition} if j.gain_condition else {})}
                  for j, o in zip(jobs, outcomes)}
        metrics = [o.metrics for o in outcomes]
        _write_outputs(tmp, config, arm, results, extras, metrics, report, identification, bar)
        if config.bench:
            _write_league(tmp, config, arm, bar)
        bar.close()
        files = folder.commit(tmp)
    wall = time.perf_counter() - start
    return ReproduceResult(out=folder.out, files=files, metrics=[m.to_dict() for m in metrics],
                           wall_s=wall, identification=identification)


def _write_league(tmp: Path, config: ReproduceConfig, arm, bar) -> None:
    """The league of ``config.bench`` test tasks: league.md/csv/png beside the report, its table in both reports."""
    suite = make_suite(arm, "test", config.bench, config.seed, options=SuiteOptions(duration=config.duration))
    spec = LeagueSpec(arm=config.arm, tasks=tuple(suite),
                      controllers=tuple(config.controllers), n=arm.n, duration=config.duration, dt=config.dt,
                      lock_joints=tuple(config.lock_joints))
    store = tmp / ".league-store"  # parts and table of the batch; only the league's files are kept
    result = run_league(spec, store, executor=ProcessExecutor(config.jobs), progress=False, log=bar.note,
                        write=write_league)
    if result.failed:
        raise NfPinError(f"the league had {result.failed} failed run(s): see {config.out}/league.csv")
    for name in ("league.md", "league.csv", "league.png"):
        os.replace(store / name, tmp / name)
    shutil.rmtree(store, ignore_errors=True)
    md = (tmp / "report.md").read_text()
    table = (tmp / "league.md").read_text().replace("# League", "## League", 1)
    write_atomically(tmp / "report.md", md.rstrip("\n") + "\n\n" + table)
    page = (tmp / "report.html").read_text()
    section = league_html(spec, result, tmp / "league.png")
    write_atomically(tmp / "report.html", page.replace("</body>", section + "\n</body>", 1))
    bar.note(f"league of {config.bench} test tasks written")


def _ident_summary(ident) -> dict:
    d = ident.to_dict() if hasattr(ident, "to_dict") else {}
    keep = ("settings", "rules", "neurons", "vaf_train", "vaf_validation", "g_inverse_vs_m", "g_report")
    return {k: d[k] for k in keep if k in d}


def _write_outputs(tmp: Path, config, arm, results, extras, metrics, report, identification, bar) -> list:
    files = [tmp / f"model_{c}.npz" for c in identification]
    for s in config.scenarios:
        main = "nf" if "nf" in config.controllers else config.controllers[0]
        title = f"{s}: {results[(s, main)].controller} on {arm.name}"
        disturbance = config.scenario(s, arm).disturbance
        onset = disturbance.onset if disturbance is not None else None
        files.append(Path(plot_tracking_error(results[(s, main)], tmp / f"{s}.png", title=title, onset=onset)))
        scen_results = [results[(s, c)] for c in config.controllers]
        files.append(Path(plot_comparison(scen_results, tmp / f"comparison_{s}.png", onset=onset)))
        files.append(Path(plot_torques(scen_results, tmp / f"torques_{s}.png", onset=onset)))
        if config.animate:
            sc = config.scenario(s, arm)
            files.append(Path(export_animation(sc.plant, results[(s, main)], tmp / f"{s}.html", fps=config.fps,
                                               title=title, disturbance=sc.disturbance)))
            bar.note(f"animation {s}.html written")

    rows = [m.to_dict() for m in metrics]
    for row, (key) in zip(rows, [(m.scenario, m.controller) for m in metrics]):
        row["gain_condition"] = extras.get(key, {}).get("gain_condition")
    payload = {"config": config.to_dict(), "arm": arm.describe(), "identification": identification,
               "properties": report.to_dict(), "runs": rows,
               "controller_parameters": {f"{s}/{c}": extras[(s, c)].get("parameters") for s, c in extras},
               "settings": {c: extras[(config.scenarios[0], c)]["settings"] for c in config.controllers}}
    files.append(write_atomically(tmp / "metrics.json", dumps(payload)))
    files.append(_write_csv(tmp / "metrics.csv", metrics, arm.n))
    files.append(write_report(tmp / "report.md", config=config, arm=arm, metrics=metrics, extras=extras,
                              properties=report, identification=identification))
    # report.html: every run above on one offline page (3-D arms, plots, tables), from memory
    files.append(write_report_page(
        tmp / "report.html", arm=arm,
        results={(s, c): results[(s, c)] for s in config.scenarios for c in config.controllers},
        scenarios={s: config.scenario(s, arm) for s in config.scenarios}, metrics=metrics,
        properties=report, claims=claim_verdicts(metrics), extras=extras, identification=identification,
        title=f"nf-pin reproduction of Sun, Sun, Li & Li (2003) on {arm.name}"))
    bar.note("report.html written")
    return files


#: Per-joint columns of ``metrics.csv`` over a window (a diverged run's cells say where it stopped).
CSV_WINDOWED = ("rms_first10", "max_first10", "rms_last10", "max_last10", "tau_peak_after1", "tau_rms_last10",
                "tau_max_last10")
#: Per-joint columns over the whole run (what was run, also for a diverged run).
CSV_WHOLE = ("tau_rms", "tau_max")


def _write_csv(path: Path, metrics, n: int) -> Path:
    """``metrics.csv``: one row per run, per-joint columns (through the one atomic writer).

    ``window_s`` is the length of the ``*_first10`` / ``*_last10`` windows (``min(10, T)``); a
    diverged run's windowed cells read ``diverged at t = ... s`` (its ``status`` too) instead of the
    numbers of a stopped run. ``saturated_fraction`` is empty without a torque limit.
    """
    header = ["scenario", "controller", "neurons", "status", "diverged", "t_diverged", "window_s", "steps", "wall_s"]
    header += [f"{k}_q{j + 1}" for k in CSV_WINDOWED + CSV_WHOLE for j in range(n)]
    header += ["saturated_fraction", "weights_norm_end"]
    text = io.StringIO(newline="")
    w = csv.writer(text)
    w.writerow(header)
    for m in metrics:
        d = m.to_dict()
        stop = f"diverged at t = {m.t_diverged:.4g} s" if m.diverged and m.t_diverged is not None else "diverged"
        row = [m.scenario, m.controller, m.neurons if m.neurons is not None else "",
               stop if m.diverged else getattr(m, "status", "completed"), m.diverged,
               "" if m.t_diverged is None else f"{m.t_diverged:.6g}", f"{m.window:g}", m.steps, f"{m.wall_s:.3f}"]
        for k in CSV_WINDOWED:
            row += [stop] * n if m.diverged else [f"{d[k][j]:.6g}" for j in range(n)]
        row += [f"{d[k][j]:.6g}" for k in CSV_WHOLE for j in range(n)]
        row.append("" if m.saturated_fraction is None else f"{m.saturated_fraction:.6g}")
        row.append("" if m.weights_norm_end is None else f"{m.weights_norm_end:.6g}")
        w.writerow(row)
    return write_atomically(path, text.getvalue())
