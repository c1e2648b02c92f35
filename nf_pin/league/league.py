"""The league: every controller on every task of a suite, through the one batch runner.

A :class:`LeagueSpec` is an arm, a list of tasks (:mod:`nf_pin.tasks`) and controllers (registry
names); each (task, controller) pair is one :class:`~nf_pin.runner.Job` carrying the task. The runs go
through :func:`~nf_pin.runner.run_batch` (a process pool, or Dask with ``scheduler``), and each finished
run is one Parquet part of the sweep's store (:class:`nf_pin.sweep.store.ResultStore`: the same folder
layout, resume and consolidation as ``nf-pin sweep``), so an interrupted league loses nothing computed
and a re-run skips what is done. The T-S models of the NF controllers are identified once, on the
client (:func:`nf_pin.sweep.models.sweep_models`).

The per-run error is the largest joint's RMS tracking error over the last 10 s
(:func:`~nf_pin.simulation.tracking_metrics`); a run that did not track (diverged, failed to
track, or failed) counts as infinite. Per controller: the fractions that tracked, diverged and beat
PD on the same task, the median, 90th percentile and worst error, and the median microseconds per RK4
step (:func:`summarise`).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from nf_pin.controllers.registry import CONTROLLERS
from nf_pin.controllers.resolve import SHIPPED_PRESETS, SHIPPED_PRESETS_DIR, load_preset_file, preset_path, resolve
from nf_pin.exceptions import InvalidInputError
from nf_pin.identification.design import identification_prior
from nf_pin.runner import DaskExecutor, Failure, Job, ProcessExecutor, Progress, nominal_arm, run_batch, run_job
from nf_pin.runner.batch import where
from nf_pin.sweep.models import sweep_models
from nf_pin.sweep.spec import SweepSpec
from nf_pin.sweep.store import ResultStore, utc_now
from nf_pin.tasks import Task

__all__ = ["INFORMATION", "INFORMATION_LEVELS", "LeagueSpec", "LeaguePoint", "LeaguePreset", "league_preset",
           "preset_path", "SHIPPED_PRESETS", "SHIPPED_PRESETS_DIR",
           "LeagueResult", "run_league", "summarise", "run_error", "league_point_row", "DEFAULT_CONTROLLERS"]

#: What each controller knows (by registry name): ``data`` (an identified T-S model or nothing beyond
#: the measured state), ``nominal`` (the nominal arm's model), ``exact`` (the true plant, payload included).
INFORMATION = {
    "pd": "data", "nf-paper": "data", "nf-identified": "data", "rbf-nn": "data", "dnn": "data",
    "pd-gravity": "nominal", "computed-torque-nominal": "nominal", "slotine-li": "nominal",
    "slotine-li-composite": "nominal", "nf": "nominal",
    "computed-torque": "exact",
}
INFORMATION_LEVELS = ("data", "nominal", "exact")
#: The league's default controllers: the registry's but the NF controller as written (``nf-paper``).
DEFAULT_CONTROLLERS = tuple(c for c in CONTROLLERS if c != "nf-paper")


@dataclass(frozen=True)
class LeaguePreset:
    """A league row with tuned settings (:func:`league_preset`).

    Attributes
    ----------
    label : str
        ``<controller>@<file stem>``: the row's name beside the controller's default row.
    controller : str
        The registry name (the file's ``controller``).
    settings : dict
        The file's ``[settings]``: partial settings in the ``to_dict()`` form of the controller's
        settings object, applied by the one resolver (:func:`~nf_pin.controllers.resolve.resolve`).
    source : str
        The file read.
    """

    label: str
    controller: str
    settings: dict
    source: str = ""

    def to_dict(self) -> dict:
        """The preset row as JSON-ready data.

        Returns
        -------
        dict
            ``label``, ``controller``, ``settings`` and ``source``.
        """
        return {"label": self.label, "controller": self.controller, "settings": self.settings, "source": self.source}


def league_preset(path) -> LeaguePreset:
    """The preset file ``path`` (or a shipped preset's name, :func:`preset_path`) as a league row.

    The file is read by the one preset reader (:func:`~nf_pin.controllers.resolve.load_preset_file`,
    the reader of ``simulate --preset``): a top-level ``controller = "NAME"`` and a ``[settings]``
    table, for every controller of the registry, the NF controllers included. Each run of the row
    hands the settings to ``make_controller``, whose resolver applies them field by field over the
    controller's own default, as ``simulate --preset`` and the tuner read a preset file: for ``nf``
    and ``nf-identified`` no shipped preset is under them. A bad file is one line naming it.

    Parameters
    ----------
    path : str or path-like
        A preset file, or a shipped preset's name (:data:`SHIPPED_PRESETS`).

    Returns
    -------
    LeaguePreset
        The row, labelled ``<controller>@<file stem>``.

    Raises
    ------
    InvalidInputError
        When the file cannot be read as a preset (one line naming the file).
    """
    p = preset_path(path)
    try:
        preset = load_preset_file(p)
    except InvalidInputError as exc:
        text = str(exc)
        raise InvalidInputError(text if str(p) in text else f"preset file {p}: {text}") from None
    return LeaguePreset(label=f"{preset.controller}@{p.stem}", controller=preset.controller,
                        settings=dict(preset.settings), source=str(p))


@dataclass(frozen=True)
class LeaguePoint:
    """One run of the league: ``task`` x ``controller``, as the batch runner's ``job``.

    ``model_key`` / ``identification`` / ``arm`` / ``lock_joints``: what ``sweep_models`` reads
    to identify the NF controllers' models once.

    Attributes
    ----------
    point_id : str
        Hash of the run's arm, locked joints, controller, task, duration, dt and options: its key in
        the store.
    index : int
        Position of the run among the league's points.
    task : str
        The task's name.
    controller : str
        The row's name: a registry name, or a preset's label.
    job : Job
        The batch runner's job of the run.
    model_key : str or None
        Hash of the identification settings of an NF row; None for a controller without a T-S model.
    identification : dict
        The NF row's identification settings (empty for a controller without a T-S model).
    arm : str
        Built-in arm name or URDF path (the nominal arm).
    lock_joints : tuple
        Joints locked on the arm.
    """

    point_id: str
    index: int
    task: str
    controller: str
    job: Job
    model_key: str | None = None
    identification: dict = field(default_factory=dict)
    arm: str = ""
    lock_joints: tuple = ()


@dataclass
class LeagueSpec:
    """What a league runs (module docstring).

    Attributes
    ----------
    arm : str
        Built-in arm name or URDF path (the nominal arm).
    tasks : tuple of Task
        The tasks every controller runs on; their names are distinct.
    controllers : tuple of str
        Registry names, distinct.
    n : int
        The arm's joints.
    duration : float or None
        Overrides every task's duration (s).
    dt : float
        Time step of the runs (s).
    presets : tuple of LeaguePreset
        Tuned settings (``--preset FILE``, :func:`league_preset`): a row per preset beside the defaults.
    lock_joints : tuple of str
        Joints locked on the arm.
    parameters : dict
        No swept parameter: empty, so that the store's table has the common columns and the results only.

    Raises
    ------
    InvalidInputError
        For an unknown or repeated controller, no task, two tasks of one name, or two presets (or a
        preset and a controller) of one name.
    """

    arm: str
    tasks: tuple
    controllers: tuple
    n: int
    duration: float | None = None
    dt: float = 1e-3
    presets: tuple = ()
    lock_joints: tuple = ()
    source = None
    #: No swept parameter: the store's table has the common columns and the results only.
    parameters: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = [c for c in self.controllers if c not in CONTROLLERS]
        if unknown:
            raise InvalidInputError(f"unknown controller(s) {', '.join(unknown)}: use {', '.join(CONTROLLERS)}")
        if not self.controllers or len(set(self.controllers)) != len(self.controllers):
            raise InvalidInputError(f"--controllers needs distinct names, got {list(self.controllers)}")
        if not self.tasks:
            raise InvalidInputError("the league has no task")
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise InvalidInputError(f"two tasks share a name: {sorted({n for n in names if names.count(n) > 1})}")
        labels = [p.label for p in self.presets]
        if len(set(labels)) != len(labels) or set(labels) & set(self.controllers):
            raise InvalidInputError(f"two presets (or a preset and a controller) share the name: {labels}")

    def vector_parameters(self) -> set:
        """The swept parameters that are vectors: none, a league sweeps no parameter.

        Returns
        -------
        set
            The empty set.
        """
        return set()

    def to_dict(self) -> dict:
        """The spec as JSON-ready data (hashed by ``spec_hash``).

        Returns
        -------
        dict
            ``kind`` (``"league"``), ``arm``, ``lock_joints``, ``controllers``, ``duration``, ``dt``,
            ``presets`` and ``tasks``.
        """
        return {"kind": "league", "arm": self.arm, "lock_joints": list(self.lock_joints),
                "controllers": list(self.controllers), "duration": self.duration, "dt": self.dt,
                "presets": [p.to_dict() for p in self.presets], "tasks": [t.to_dict() for t in self.tasks]}

    @property
    def spec_hash(self) -> str:
        """The first 16 hex digits of the SHA-256 of ``to_dict()`` as sorted JSON.

        Returns
        -------
        str
            The hash the store keys the league by.
        """
        return _hash(self.to_dict())

    def run_duration(self, task: Task) -> float:
        """The simulated seconds of a run on ``task``: ``duration``, or the task's own.

        Parameters
        ----------
        task : Task
            The task run on.

        Returns
        -------
        float
            The run's duration (s).
        """
        return float(self.duration if self.duration is not None else task.duration)

    @property
    def rows(self) -> tuple:
        """The league's rows: each controller with its default settings followed by its presets' rows (default
        and tuned side by side), then the presets of controllers not in ``controllers``."""
        rows: list[str] = []
        for c in self.controllers:
            rows += [c] + [p.label for p in self.presets if p.controller == c]
        return tuple(rows) + tuple(p.label for p in self.presets if p.controller not in self.controllers)

    def information(self) -> dict:
        """Row label -> what the row's controller knows (:data:`INFORMATION`), on this arm with its settings: an NF
        row whose identification pulls the consequents toward the nominal arm (the n-DOF design's prior,
        :func:`~nf_pin.identification.design.identification_prior`) knows the nominal arm.

        Returns
        -------
        dict
            ``{row label: "data" | "nominal" | "exact"}``, one entry per row of :attr:`rows`.
        """
        arm = None
        out = {}
        for label, c, _, preset in self._entries():
            info = INFORMATION.get(c, "unknown")
            if info == "data" and CONTROLLERS[c].needs_model:
                arm = arm or nominal_arm(self.arm, tuple(self.lock_joints))
                if identification_prior(arm, self._identification(c, preset) or {}) == "nominal":
                    info = "nominal"
            out[label] = info
        return out

    def points(self) -> list[LeaguePoint]:
        """Every run of the league: each task x (each controller with its default settings, then each preset).

        Returns
        -------
        list of LeaguePoint
            The runs, task by task; a preset's settings are its job's options.
        """
        out: list[LeaguePoint] = []
        entries = self._entries()
        identify = {label: self._identification(c, preset) for label, c, _, preset in entries}
        settings = {label: self._settings(c, options) for label, c, options, _ in entries}
        for task in self.tasks:
            for label, c, options, _ in entries:
                job = Job(arm=self.arm, scenario=task.name, controller=c, options=dict(options),
                          duration=self.run_duration(task), dt=self.dt, lock_joints=tuple(self.lock_joints),
                          task=task.to_dict(), label=label if label != c else "")
                # the row and its resolved settings: a run is redone when a default, a gain rule or a shipped
                # preset under the row changes; two rows of equal settings stay two runs
                key = {"arm": self.arm, "lock_joints": list(self.lock_joints), "controller": c, "row": label,
                       "task": task.to_dict(), "duration": job.duration, "dt": self.dt, "settings": settings[label]}
                pid = _hash(key)
                ident = identify[label]
                out.append(LeaguePoint(point_id=pid, index=len(out), task=task.name, controller=label, job=job,
                                       model_key=None if ident is None else _hash(ident), identification=ident or {},
                                       arm=self.arm, lock_joints=tuple(self.lock_joints)))
        return out

    def _entries(self) -> list[tuple[str, str, dict, dict | None]]:
        """``(label, controller, make_controller options, preset settings or None)`` per row: each controller's
        default row, then each preset's. A preset's settings are its job's options: make_controller hands them
        to the resolver as partial settings, applied field by field over the controller's own default, as
        simulate --preset and the tuner read a preset file (for a controller with shipped defaults, nf and
        nf-identified, they go as ``preset``, so that no shipped preset is under them)."""
        entries: list[tuple[str, str, dict, dict | None]] = [(c, c, {}, None) for c in self.controllers]
        entries += [(p.label, p.controller, _preset_options(p.controller, p.settings), dict(p.settings))
                    for p in self.presets]
        return entries

    def _settings(self, controller: str, options: Mapping) -> dict:
        """The settings a row's runs use (``resolve``, as ``make_controller`` reads the row's options), in
        ``to_dict()`` form: part of every run's key."""
        arm = nominal_arm(self.arm, tuple(self.lock_joints))
        opts = {k: v for k, v in options.items() if k not in ("preset", "cache")}
        return resolve(controller, arm, preset=options.get("preset"), overrides=opts).to_dict()

    def _identification(self, controller: str, preset: dict | None) -> dict | None:
        """The identification settings of an NF row (its resolved ``identify`` table; ``preset``: a preset row's
        settings, None for the controller's default row), None for a controller without a T-S model. Rows of
        equal settings share one model."""
        if not CONTROLLERS[controller].needs_model:
            return None
        arm = nominal_arm(self.arm, tuple(self.lock_joints))
        return resolve(controller, arm, preset=preset).identify.to_dict()


def _preset_options(controller: str, settings: Mapping) -> dict:
    """A preset row's ``make_controller`` options: its settings over the controller's own default (module
    :func:`league_preset`); a controller with shipped defaults takes them as ``preset`` (no shipped preset under)."""
    if CONTROLLERS[controller].shipped_defaults:
        return {"preset": dict(settings)}
    return dict(settings)


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=_json_default).encode()).hexdigest()[:16]


def _json_default(v):
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    raise TypeError(f"not JSON: {v!r}")


# ------------------------------------------------------------------------------ one run
def _base_row(point: LeaguePoint) -> dict:
    return {"point_id": point.point_id, "index": point.index, "controller": point.controller, "arm": point.arm,
            "scenario": point.task, "duration": point.job.duration, "dt": point.job.dt}


def _failed_row(point: LeaguePoint, message: str, **extra) -> dict:
    row = _base_row(point)
    row.update(status="failed", message=" ".join(str(message).split())[:2000], finished_at=utc_now(), **extra)
    return row


def _effort_ratio_after1(m) -> float | None:
    """``max_j max_{t >= 1 s} |tau_j| / effort_j``: the run's torque after the initial transient, per URDF effort.

    ``effort_ratio_j = max_t |tau_j| / effort_j`` (the whole run), so the ratio after 1 s is
    ``effort_ratio_j * tau_peak_after1_j / tau_max_j``; None when the limits or the samples after 1 s are unknown.
    """
    if not m.effort_ratio or m.tau_peak_after1 is None or m.tau_max is None:
        return None
    out = [r * a / t if t > 0 else 0.0
           for r, a, t in zip(m.effort_ratio, m.tau_peak_after1, m.tau_max) if r is not None]
    out = [x for x in out if math.isfinite(x)]
    return max(out) if out else None


def league_point_row(point: LeaguePoint, model=None) -> dict:
    """Run one (task, controller) job and return its row of the store's table (never raises)."""
    start, cpu = time.perf_counter(), time.process_time()
    try:
        outcome = run_job(point.job, model)
    except Exception as exc:  # a failed run is a row, never a crashed league
        return _failed_row(point, f"{type(exc).__name__}: {exc}", worker=where(), wall_s=time.perf_counter() - start,
                           cpu_s=time.process_time() - cpu)
    m = outcome.metrics
    ratios = [r for r in (m.effort_ratio or []) if r is not None]
    row = _base_row(point)
    after1 = _effort_ratio_after1(m)
    row.update(status="diverged" if m.diverged else "ok", message=m.message, tracking=m.status,
               tracking_reason=m.status_reason, effort_ratio_max=max(ratios) if ratios else None,
               effort_ratio_after1_max=after1,
               saturated_fraction=m.saturated_fraction,
               rms_last10_norm=float(np.linalg.norm(m.rms_last10)),
               rms_first10_norm=float(np.linalg.norm(m.rms_first10)),
               rms_last10=list(m.rms_last10), max_last10=list(m.max_last10), rms_first10=list(m.rms_first10),
               max_first10=list(m.max_first10), tau_rms=list(m.tau_rms), tau_max=list(m.tau_max),
               weights_norm_end=m.weights_norm_end if m.weights_norm_end is not None
               and math.isfinite(m.weights_norm_end) else None,
               neurons=m.neurons, steps=m.steps, sim_wall_s=m.wall_s, wall_s=time.perf_counter() - start,
               cpu_s=time.process_time() - cpu, worker=outcome.worker, finished_at=utc_now(),
               dt_run=m.dt, refinement=m.refinement)
    return row


# ------------------------------------------------------------------------------ the table
def run_error(row: dict) -> float:
    """The league's error of one run: ``max_j`` RMS ``|q_j - q_d,j|`` over the last 10 s (rad), ``inf`` when
    the run did not track (diverged, failed to track, or failed). A run too short to be judged (< 2 s)
    counts by its error.

    Parameters
    ----------
    row : dict
        One run's row of the store's table.

    Returns
    -------
    float
        The error (rad), or ``inf``.
    """
    if row.get("status") != "ok" or row.get("tracking") == "failed to track" or not row.get("rms_last10"):
        return math.inf
    value = float(max(row["rms_last10"]))
    return value if math.isfinite(value) else math.inf


def _quantile(sorted_values: list, q: float) -> float:
    """Linear-interpolation quantile that stays ``inf`` where an infinite value is involved."""
    pos = q * (len(sorted_values) - 1)
    lo, hi = math.floor(pos), math.ceil(pos)
    a, b = sorted_values[lo], sorted_values[hi]
    if math.isinf(a) or math.isinf(b):
        return math.inf if (math.isinf(b) and pos > lo) or math.isinf(a) else a
    return a + (b - a) * (pos - lo)


def summarise(rows: list[dict], controllers, tasks, information: Mapping | None = None) -> list[dict]:
    """One row per controller (module docstring).

    Parameters
    ----------
    rows : list of dict
        The runs' rows of the store's table.
    controllers : sequence of str
        The league's rows: registry names and preset labels, in the order given.
    tasks : sequence of str
        The tasks' names.
    information : mapping, optional
        Row label -> what it knows (:meth:`LeagueSpec.information`); default :data:`INFORMATION` by controller.

    Returns
    -------
    list of dict
        Per controller: ``controller``, ``information``, ``runs``, ``tasks``, ``tracking_fraction``,
        ``diverged_fraction``, ``failed_fraction``, ``beats_pd_fraction`` (None for PD), ``median``,
        ``p90`` and ``worst`` error (rad, :func:`run_error`) and ``us_per_step`` (median microseconds
        per RK4 step).
    """
    by = {(r["scenario"], r["controller"]): r for r in rows}
    pd_err = {t: run_error(by[(t, "pd")]) for t in tasks if (t, "pd") in by}
    out = []
    for c in controllers:
        runs = [by[(t, c)] for t in tasks if (t, c) in by]
        errs = sorted(run_error(r) for r in runs)
        n = len(runs)
        steps = [r["sim_wall_s"] / r["steps"] * 1e6 for r in runs if r.get("steps") and r.get("sim_wall_s")]
        beats = [run_error(by[(t, c)]) < pd_err[t] for t in tasks if (t, c) in by and t in pd_err]
        out.append({
            "controller": c, "information": (information or {}).get(c) or INFORMATION.get(c.split("@")[0], "unknown"),
            "runs": n, "tasks": len(tasks),
            "tracking_fraction": sum(math.isfinite(e) for e in errs) / n if n else None,
            "diverged_fraction": sum(r["status"] == "diverged" for r in runs) / n if n else None,
            "failed_fraction": sum(r["status"] == "failed" for r in runs) / n if n else None,
            "beats_pd_fraction": None if c == "pd" or not beats else sum(beats) / len(beats),
            "median": _quantile(errs, 0.5) if n else None, "p90": _quantile(errs, 0.9) if n else None,
            "worst": errs[-1] if n else None,
            "us_per_step": float(np.median(steps)) if steps else None,
        })
    return out


@dataclass
class LeagueResult:
    """What a league gave: a row per controller, a row per run, and what was computed.

    Attributes
    ----------
    out : Path
        The league's folder.
    controllers : list of dict
        :func:`summarise`'s rows.
    runs : list of dict
        ``task``, ``controller``, ``status`` (``ok``, ``diverged``, ``failed``), ``tracking``,
        ``error`` (:func:`run_error`), ``rms_last10`` (per joint, rad), ``us_per_step``, ``message``.
    total : int
        Number of runs of the league.
    reused : int
        Runs found done in the store.
    computed : int
        Runs computed by this call.
    failed : int
        Runs whose status is ``failed``.
    pending : int
        Runs neither ``ok`` nor ``diverged``.
    compute_s : float
        Wall-clock seconds of the computed runs (0 when none was computed).
    workers : int
        The executor's workers.
    files : list of Path
        The files written: the store's ``results.parquet`` and those of ``write``.
    """

    out: Path
    controllers: list
    runs: list
    total: int
    reused: int = 0
    computed: int = 0
    failed: int = 0
    pending: int = 0
    compute_s: float = 0.0
    workers: int = 1
    files: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """The result as JSON-ready data.

        Returns
        -------
        dict
            Every attribute, ``out`` and ``files`` as strings.
        """
        return {"controllers": self.controllers, "runs": self.runs, "out": str(self.out), "total": self.total,
                "reused": self.reused, "computed": self.computed, "failed": self.failed, "pending": self.pending,
                "compute_s": self.compute_s, "workers": self.workers, "files": [str(f) for f in self.files]}

    def __repr__(self) -> str:
        return (f"LeagueResult({len(self.controllers)} controllers x {self.total // max(len(self.controllers), 1)} "
                f"tasks in {self.out}: {self.computed} run, {self.reused} reused, {self.failed} failed)")


def _run_rows(rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        err = run_error(r)
        out.append({"task": r["scenario"], "controller": r["controller"], "status": r["status"],
                    "tracking": r.get("tracking"), "error": err, "rms_last10": r.get("rms_last10"),
                    "us_per_step": r["sim_wall_s"] / r["steps"] * 1e6 if r.get("steps") and r.get("sim_wall_s")
                    else None, "message": r.get("message") or "", "dt_run": r.get("dt_run"),
                    "refinement": r.get("refinement") or ""})
    return out


def run_league(spec: LeagueSpec, out, *, workers: int = 2, scheduler: str | None = None, executor=None,
               force: bool = False, progress: bool = True, log: Callable[[str], None] | None = None,
               write: Callable | None = None) -> LeagueResult:
    """Run the points of ``spec`` not yet done in ``out``, then write the league's files (``write``:
    :func:`nf_pin.league.outputs.write_league` by the caller; None writes only the store's table).

    ``executor``: any executor of :mod:`nf_pin.runner.batch`; default a pool of ``workers`` processes, or
    a Dask client of ``scheduler`` (``tcp://host:8786``).

    Parameters
    ----------
    spec : LeagueSpec
        What the league runs.
    out : str or Path
        The league's folder (the store).
    workers : int
        Processes of the default pool.
    scheduler : str or None
        Address of a Dask scheduler to run on, when no ``executor`` is given.
    executor : object or None
        Any executor of :mod:`nf_pin.runner.batch`.
    force : bool
        Take over a folder made by a different spec, reusing the runs that are also in this one
        (``ResultStore.open``).
    progress : bool
        Show a progress bar while runs are pending.
    log : callable or None
        Receives the log lines (default: printed to stderr).
    write : callable or None
        ``write(spec, result, out)`` writes the league's files and returns their paths.

    Returns
    -------
    LeagueResult
        The rows per controller and per run, and what was reused and computed.

    Raises
    ------
    InvalidInputError
        When the Dask scheduler cannot be reached.
    OutputError
        When ``out`` cannot be used as the league's store (``ResultStore.open``).
    """
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    # the store reads a spec's spec_hash, source, to_dict(), n, parameters and vector_parameters(): a league has them
    store = ResultStore.open(out, cast(SweepSpec, spec), force=force)
    points = spec.points()
    done = store.done(points)
    pending = [p for p in points if p.point_id not in done]
    if done:
        log(f"resuming in {store.out}: {len(done)} of {len(points)} runs already done")
    bar = Progress(len(points), initial=len(done), unit="run", desc="bench", interval=2.0,
                   enabled=progress and bool(pending))
    counts = {"ok": 0, "diverged": 0, "failed": 0}

    def finished(row: dict) -> None:
        store.write_row(row)
        counts[row["status"]] = counts.get(row["status"], 0) + 1
        bar.step(f"{row['scenario']} {row['controller']}", failed=counts["failed"], diverged=counts["diverged"])

    client = None
    t0 = time.perf_counter()
    n_workers = 1
    try:
        if pending:
            models, errors = sweep_models(pending, store.models, log=log)
            for p in [p for p in pending if p.model_key in errors]:
                finished(_failed_row(p, errors[p.model_key]))
            pending = [p for p in pending if p.model_key not in errors]
            if executor is None and scheduler:
                from distributed import Client  # dask.distributed is heavy: loaded only to run on a cluster

                try:
                    client = Client(scheduler, timeout="20s")
                except (OSError, TimeoutError) as exc:
                    raise InvalidInputError(f"cannot connect to the dask scheduler at {scheduler}: {exc}") from None
                executor = DaskExecutor(client, retries=2, key_prefix="nf-pin-bench")
            executor = executor or ProcessExecutor(workers)
            n_workers = executor.workers
            shared = {k: executor.scatter(m) for k, m in models.items()}
            calls = [(p, shared.get(p.model_key)) for p in pending]
            t0 = time.perf_counter()

            def on_result(i: int, value) -> None:
                finished(_failed_row(pending[i], str(value)) if isinstance(value, Failure) else value)

            run_batch(calls, fn=league_point_row, executor=executor, on_result=on_result,
                      keys=[p.point_id for p in pending])
    finally:
        bar.close()
        if client is not None:
            client.close()
    compute_s = time.perf_counter() - t0
    table = store.consolidate(points)
    rows = table.to_pylist()
    task_names = [t.name for t in spec.tasks]
    result = LeagueResult(out=store.out, controllers=summarise(rows, spec.rows, task_names, spec.information()),
                          runs=_run_rows(rows), total=len(points), reused=len(done), computed=sum(counts.values()),
                          failed=sum(r["status"] == "failed" for r in rows),
                          pending=len(points) - sum(r["status"] in ("ok", "diverged") for r in rows),
                          compute_s=compute_s if sum(counts.values()) else 0.0, workers=n_workers,
                          files=[store.out / "results.parquet"])
    if write is not None:
        result.files += write(spec, result, store.out)
    return result
