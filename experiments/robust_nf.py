"""Robustness of the default `nf` off its tuning (issue 28): variants of the law on a folder of train tasks.

Each variant (a controller name and ``make_controller`` options) runs on every task of ``--tasks`` (task files
written by ``nf-pin tasks ARM --split train``) through the one batch runner (``Job(task=...)``), next to PD; the
table gives per variant the league's figures (nf_pin.league: tracking and diverged fractions, median / p90 /
worst of the max-joint last-10 s RMS, the fraction of tasks where it beats PD).

Two option values are resolved here, per task, from the task's own reference (the NF state follows
``x_d`` exactly with ``xhat0 = "desired"``, so the regressor (28) of the run is ``Y_d(t)``, known in advance):

- ``gamma = ("whiten", WINDOW)``: Gamma whitened (``task_gamma``, eps 1e-3, +30 on the bias block, as the
  default) over ``WINDOW`` = ``"period"`` (the reference's true period ``2 pi / gcd(omegas)``, capped at the
  duration) or ``"run"`` (the whole run) instead of the registry's fixed ``[0, 2 pi)`` window;
- ``gamma = ("blend", WINDOW)``: the mean of that Gamma and I;
- ``initial_weights = ("task-nominal", "run")``: W(0) fitted (``task_weights``) to the nominal arm's inverse
  dynamics along the whole run instead of ``[0, 2 pi)``;
- ``law_rate = L``: ``rate_scale`` set so that the learning law's largest integral gain along the run,
  ``max_t max_j eta_j rf_j Y_d^T Gamma Y_d`` (:func:`law_rate`), is ``L`` (1/s);
- ``damping = zeta``: per-joint rate factors that damp the S_e loop at ``zeta`` (:func:`damping_rate_factors`);
- ``composite_kappa = ("rk4", F)``: the composite term's kappa set so that its memory term's fastest rate,
  ``kappa max_j g_j lambda_max(R Gamma_c)`` with ``R = mean(Y_d Y_d^T) / beta`` (Eq. (28) along the run), is
  ``F`` times the RK4 limit 2.785 / dt.

``--diagnose`` prints, per task, the stiffness of the default law's update along ``Y_d``: the composite memory
term's fastest rate against 2.785 / dt, the learning law's ``max eta_j rf_j Y^T Gamma Y``, and how far the
2 pi window's covariance misses the run's.

    nice -n 19 .venv/bin/python experiments/robust_nf.py --tasks /tmp/h28_train2 --duration 30 --jobs 1
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from fractions import Fraction
from pathlib import Path

import numpy as np
from _common import OUT_ROOT, Variant, identify_models

from nf_pin.arm import Arm
from nf_pin.atomic import write_atomically
from nf_pin.cli.common import positive_float, positive_int
from nf_pin.controllers.nf_accuracy import nominal_torque, task_gamma, task_regressor, task_weights
from nf_pin.league.league import run_error, summarise
from nf_pin.runner import Failure, Job, ProcessExecutor, make_controller, run_batch
from nf_pin.serialize import dumps
from nf_pin.tasks import load_tasks

#: RK4's stability limit on the negative real axis, |lambda dt| < 2.785.
RK4_LIMIT = 2.785
#: The default's composite settings (registry NF_COMPOSITE) that variants change.
COMPOSITE = {"lam": 100.0, "kappa": 135.0, "nu": 0.0, "gamma": "law", "scale": "warmup", "bracket": "identified",
             "memory": 1.5, "onset": (1.0, 3.0)}

VARIANTS = [
    Variant("nf (default)", "nf", {}),
    Variant("Gamma = I (gamma=None)", "nf", {"gamma": None}),
    Variant("Gamma = I + 30 bias", "nf", {"gamma": "identity", "gamma_bias": 30.0}),
    Variant("Gamma whitened over the task's period", "nf", {"gamma": ("whiten", "period")}),
    Variant("Gamma whitened over the run", "nf", {"gamma": ("whiten", "run")}),
    Variant("composite off", "nf", {"composite": None}),
    Variant("composite off, sigma 3e-3", "nf", {"composite": None, "sigma": 3e-3}),
    Variant("rate_factors (1, 1)", "nf", {"rate_factors": (1.0, 1.0)}),
    Variant("initial_weights identified", "nf", {"initial_weights": "identified"}),
    Variant("initial_weights task-model", "nf", {"initial_weights": "task-model"}),
    Variant("sigma 1e-3", "nf", {"sigma": 1e-3}),
    Variant("sigma 1e-2", "nf", {"sigma": 1e-2}),
    Variant("warmup (10 s, 0.01)", "nf", {"warmup": (10.0, 0.01)}),
    Variant("no warmup", "nf", {"warmup": None}),
    Variant("leak (1, 1, 1)", "nf", {"leak": (1.0, 1.0, 1.0)}),
    Variant("gamma_eps 1e-2", "nf", {"gamma_eps": 1e-2}),
    Variant("gamma_eps 1e-1", "nf", {"gamma_eps": 1e-1}),
    Variant("composite kappa at 1/3 RK4 limit", "nf", {"composite_kappa": ("rk4", 1 / 3)}),
    Variant("Gamma = I, composite off", "nf", {"gamma": None, "composite": None}),
    Variant("Gamma = I, rate_factors (1, 1)", "nf", {"gamma": None, "rate_factors": (1.0, 1.0)}),
    Variant("slotine-li", "slotine-li", {}),
    Variant("Gamma whitened over the run, eps 1e-2", "nf", {"gamma": ("whiten", "run"), "gamma_eps": 1e-2}),
    Variant("Gamma whitened over the run, eps 1e-1", "nf", {"gamma": ("whiten", "run"), "gamma_eps": 1e-1}),
    Variant("Gamma whitened over the run, no bias gain", "nf", {"gamma": ("whiten", "run"), "gamma_bias": 0.0}),
    Variant("Gamma whitened over the run, rate_factors (1, 1)", "nf",
            {"gamma": ("whiten", "run"), "rate_factors": (1.0, 1.0)}),
    Variant("Gamma = I, composite kappa at 1/3 RK4 limit", "nf", {"gamma": None, "composite_kappa": ("rk4", 1 / 3)}),
    Variant("Gamma = I, rate_factors (1, 1), composite kappa at 1/3 RK4 limit", "nf",
            {"gamma": None, "rate_factors": (1.0, 1.0), "composite_kappa": ("rk4", 1 / 3)}),
    Variant("Gamma = I, composite off, rate_factors (1, 1)", "nf",
            {"gamma": None, "composite": None, "rate_factors": (1.0, 1.0)}),
    Variant("Gamma = I, composite off, sigma 3e-3", "nf", {"gamma": None, "composite": None, "sigma": 3e-3}),
    Variant("Gamma = I, composite off, sigma 1e-3", "nf", {"gamma": None, "composite": None, "sigma": 1e-3}),
    Variant("Gamma whitened over the run, composite off", "nf", {"gamma": ("whiten", "run"), "composite": None}),
    Variant("Gamma = I, composite off, rate_scale 0.2", "nf", {"gamma": None, "composite": None, "rate_scale": 0.2}),
    *(Variant(f"Gamma = I, composite off, sigma 1e-3, law rate {L:g}/s", "nf",
              {"gamma": None, "composite": None, "sigma": 1e-3, "law_rate": L})
      for L in (1000.0, 2000.0, 4000.0, 8000.0, 16000.0, 32000.0)),
    Variant("Gamma = I, composite on, law rate 4000/s", "nf", {"gamma": None, "law_rate": 4000.0}),
    Variant("W(0) task-nominal fitted over the run", "nf", {"initial_weights": ("task-nominal", "run")}),
    Variant("W(0) over the run, Gamma whitened over the run", "nf",
            {"initial_weights": ("task-nominal", "run"), "gamma": ("whiten", "run")}),
    Variant("W(0) over the run, Gamma = I, composite off, sigma 1e-3, law rate 4000/s", "nf",
            {"initial_weights": ("task-nominal", "run"), "gamma": None, "composite": None, "sigma": 1e-3,
             "law_rate": 4000.0}),
    Variant("W(0) over the run, Gamma = I, composite off, sigma 1e-3, law rate 1000/s", "nf",
            {"initial_weights": ("task-nominal", "run"), "gamma": None, "composite": None, "sigma": 1e-3,
             "law_rate": 1000.0}),
    *(Variant(f"W(0) over the run, Gamma = I, composite off, sigma 1e-3, damping {z:g}", "nf",
              {"initial_weights": ("task-nominal", "run"), "gamma": None, "composite": None, "sigma": 1e-3,
               "damping": z}) for z in (0.25, 0.5)),
    *(Variant(f"W(0) over the run, law rate {L:g}/s", "nf", {"initial_weights": ("task-nominal", "run"), "law_rate": L})
      for L in (50.0, 100.0, 200.0, 400.0)),
    Variant("W(0) over the run, Gamma (whitened over the run + I) / 2", "nf",
            {"initial_weights": ("task-nominal", "run"), "gamma": ("blend", "run")}),
    Variant("W(0) over the run, Gamma whitened over the run, sigma 3e-3", "nf",
            {"initial_weights": ("task-nominal", "run"), "gamma": ("whiten", "run"), "sigma": 3e-3}),
    *(Variant(f"W(0) over the run, Gamma whitened over the run, law rate {L:g}/s", "nf",
              {"initial_weights": ("task-nominal", "run"), "gamma": ("whiten", "run"), "law_rate": L})
      for L in (1000.0, 2000.0)),
    Variant("W(0) over the run, Gamma whitened over the run, composite bracket current", "nf",
            {"initial_weights": ("task-nominal", "run"), "gamma": ("whiten", "run"),
             "composite": {**COMPOSITE, "bracket": "current"}}),
    *(Variant(f"W(0) over the run, Gamma whitened over the run, composite kappa {k:g}", "nf",
              {"initial_weights": ("task-nominal", "run"), "gamma": ("whiten", "run"),
               "composite": {**COMPOSITE, "kappa": k}}) for k in (45.0, 15.0)),
]


# --------------------------------------------------------------------------------- per-task options
def reference_period(task, duration: float) -> float:
    """The reference's period ``2 pi / omega_0``, ``omega_0`` the fundamental of its frequencies (their ratios to
    the slowest read as fractions with denominators up to 100), at most ``duration``."""
    omegas = [float(w) for row in task.reference.omegas for w in row if w > 0]
    w0 = min(omegas)
    den = 1
    for w in omegas:
        den = math.lcm(den, Fraction(w / w0).limit_denominator(100).denominator)
    return min(2 * math.pi * den / w0, float(duration))


def run_regressor(controller, trajectory, window: float):
    """``Y_d`` of Eq. (28) over ``[0, window)``, 5 ms apart (``task_regressor``)."""
    return task_regressor(controller, trajectory, window=window, samples=max(200, int(round(window / 5e-3))))[3]


def resolve_options(variant: Variant, arm, task, model, duration: float, dt: float) -> dict:
    """The variant's ``make_controller`` options with the per-task values (module docstring) made arrays."""
    options = {k: v for k, v in variant.options.items() if k != "identify"}
    gamma, kappa = options.get("gamma"), options.pop("composite_kappa", None)
    target = options.pop("law_rate", None)
    damping = options.pop("damping", None)
    if not (isinstance(gamma, tuple) or isinstance(options.get("initial_weights"), tuple) or kappa is not None
            or target is not None or damping is not None):
        return options
    scenario = task.scenario(arm, duration=duration)
    base = make_controller(variant.controller, arm, scenario=scenario, model=model,
                           **{k: v for k, v in options.items() if not isinstance(v, tuple)
                              or k not in ("gamma", "initial_weights")})
    if isinstance(options.get("initial_weights"), tuple):
        t = np.linspace(0.0, float(duration), max(200, int(round(duration / 5e-3))), endpoint=False)
        qd, vd, ad = scenario.trajectory.evaluate(t)
        Y = run_regressor(base, scenario.trajectory, float(duration))
        options["initial_weights"] = task_weights(base, Y, nominal_torque(arm, qd, vd, ad),
                                                  ridge=options.get("task_ridge", 1e-6))[0]
    if isinstance(gamma, tuple):
        window = reference_period(task, duration) if gamma[1] == "period" else float(duration)
        options["gamma"] = task_gamma(base, run_regressor(base, scenario.trajectory, window),
                                      eps=options.pop("gamma_eps", 1e-3), bias_gain=options.pop("gamma_bias", 30.0))
        if gamma[0] == "blend":
            options["gamma"] = 0.5 * (options["gamma"] + np.eye(base.n_a))
        base = make_controller(variant.controller, arm, scenario=scenario, model=model, **options)
    if kappa is not None:
        comp = dict(COMPOSITE if options.get("composite", COMPOSITE) is not None else {})
        rate = composite_rate(base, run_regressor(base, scenario.trajectory, float(duration)), kappa=1.0)
        comp["kappa"] = float(kappa[1]) * RK4_LIMIT / dt / rate
        options["composite"] = comp
    if target is not None:
        scale = base.rate_scale
        options["rate_scale"] = scale * float(target) / law_rate(base, run_regressor(base, scenario.trajectory,
                                                                                     float(duration)))
    if damping is not None:
        options["rate_factors"] = damping_rate_factors(arm, base, scenario.trajectory, float(duration), damping)
    return options


def damping_rate_factors(arm, controller, trajectory, duration: float, zeta: float) -> np.ndarray:
    """Per joint, the rate factor that makes the S_e loop ``M_jj S_e' = -K_j S_e - k_j int S_e`` (the PD part and
    the learning law's integral gain ``k_j = max_t eta_j Y_d^T Gamma Y_d``) damped at ``zeta``:
    ``k_j = K_j^2 / (4 zeta^2 M_jj)``, ``M_jj`` the nominal arm's largest along ``q_d`` over the run."""
    Y = run_regressor(controller, trajectory, duration)
    gamma = getattr(controller, "gamma", None)
    yg = np.einsum("ti,ti->t", Y, Y if gamma is None else Y @ gamma)
    eta = (np.asarray(controller.rates) * controller.rate_scale)[None, :] / (np.max(np.abs(Y), axis=1)[:, None] + 0.5)
    gain = np.max(eta * yg[:, None], axis=0)
    q = trajectory.evaluate(np.linspace(0.0, duration, 500))[0]
    M = np.max([np.diag(arm.mass_matrix(x)) for x in q], axis=0)
    return np.asarray(controller.K) ** 2 / (4 * zeta ** 2 * M) / gain


def composite_rate(controller, Y: np.ndarray, *, kappa: float | None = None) -> float:
    """The composite memory term's fastest rate along ``Y``: ``kappa lambda_max(R Gamma_c)``, ``R = mean(Y Y^T)
    / beta`` (its steady memory; the row gain ``g`` is the warm-up's, 1 after it). The controller's own
    composite settings (kappa, memory = 1 / beta, Gamma_c); the default's when it has none."""
    comp = controller.composite or COMPOSITE
    beta = 1.0 / (comp["memory"] or COMPOSITE["memory"])
    k = comp["kappa"] if kappa is None else kappa
    gamma = controller.gamma_c if controller.composite else controller.gamma
    R = Y.T @ Y / Y.shape[0] / beta
    RG = R if gamma is None else R @ gamma
    return float(k * np.max(np.real(np.linalg.eigvals(RG))))


def law_rate(controller, Y: np.ndarray) -> float:
    """``max_t max_j eta_j rf_j Y^T Gamma Y`` along ``Y`` (Eq. (37)'s rates with ``max_entry``, the rate factors):
    the learning loop's integral gain (Eq. (29)) at its largest."""
    gamma = getattr(controller, "gamma", None)
    GY = Y if gamma is None else Y @ gamma
    yg = np.einsum("ti,ti->t", Y, GY)
    c = np.asarray(controller.rates) * controller.rate_scale * np.asarray(
        getattr(controller, "rate_factors", None) if getattr(controller, "rate_factors", None) is not None
        else np.ones(controller.n))
    eta = c[None, :] / (np.max(np.abs(Y), axis=1)[:, None] + 0.5)
    return float(np.max(eta * yg[:, None]))


# --------------------------------------------------------------------------------- running
def build_jobs(variants, arm_name: str, tasks, models: dict, duration: float, dt: float) -> list[Job]:
    arm = Arm.load(arm_name)
    jobs = []
    for task in tasks:
        jobs.append(Job(arm=arm_name, scenario=task.name, controller="pd", label="pd", duration=duration, dt=dt,
                        task=task.to_dict()))
        for v in variants:
            model = str(models[v.label]) if v.label in models else None
            options = resolve_options(v, arm, task, model, duration, dt) if model else dict(v.options)
            jobs.append(Job(arm=arm_name, scenario=task.name, controller=v.controller, label=v.label,
                            duration=duration, dt=dt, options=options, model=model, task=task.to_dict()))
    return jobs


def row_of(job: Job, outcome) -> dict:
    """A league table row (nf_pin.league's ``run_error`` / ``summarise`` read it)."""
    if isinstance(outcome, Failure):
        return {"scenario": job.scenario, "controller": job.name, "status": "failed", "message": str(outcome)}
    m = outcome.metrics
    return {"scenario": job.scenario, "controller": job.name, "status": "diverged" if m.diverged else "ok",
            "tracking": m.status, "rms_last10": list(m.rms_last10), "steps": m.steps,
            "sim_wall_s": outcome.result.wall_s, "t_end": float(outcome.result.t[-1])}


def _g(x) -> str:
    return "-" if x is None else ("inf" if isinstance(x, float) and math.isinf(x) else f"{x:.3g}")


def summary_table(rows: list[dict], labels, tasks) -> str:
    summ = summarise(rows, ["pd", *labels], tasks)
    lines = ["| variant | tracks | diverged | beats PD | median (rad) | p90 (rad) | worst (rad) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for s in summ:
        lines.append(f"| {s['controller']} | {_g(s['tracking_fraction'])} | {_g(s['diverged_fraction'])} | "
                     f"{_g(s['beats_pd_fraction'])} | {_g(s['median'])} | {_g(s['p90'])} | {_g(s['worst'])} |")
    return "\n".join(lines)


def per_task_table(rows: list[dict], labels, tasks) -> str:
    by = {(r["scenario"], r["controller"]): r for r in rows}
    short = [t.rsplit("-", 1)[-1] for t in tasks]
    lines = ["| variant | " + " | ".join(short) + " |", "| --- |" + " --- |" * len(tasks)]
    for c in ["pd", *labels]:
        cells = []
        for t in tasks:
            r = by.get((t, c))
            if r is None:
                cells.append("-")
            elif r["status"] == "diverged":
                cells.append(f"div {r['t_end']:.3g} s")
            elif r["status"] != "ok":
                cells.append("failed")
            else:
                e = run_error(r)
                cells.append(f"{max(r['rms_last10']):.2g}" + ("" if math.isfinite(e) else " (no track)"))
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def diagnose(arm_name: str, tasks, model: str, duration: float, dt: float) -> str:
    """Per task: the default's composite memory rate and learning-law gain along the run's ``Y_d``."""
    arm = Arm.load(arm_name)
    lines = ["| task | freq. scale | period (s) | composite rate x dt (limit 2.785) | same, Gamma whitened over run | "
             "law max eta Y'GY (1/s) | lambda_max(R_2pi^-1 R_run) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for task in tasks:
        scenario = task.scenario(arm, duration=duration)
        c = make_controller("nf", arm, scenario=scenario, model=model)
        Y = run_regressor(c, scenario.trajectory, duration)
        Y2 = run_regressor(c, scenario.trajectory, 2 * math.pi)
        Gr = task_gamma(c, Y, eps=1e-3, bias_gain=30.0)
        cr = make_controller("nf", arm, scenario=scenario, model=model, gamma=Gr)
        R, R2 = Y.T @ Y / len(Y), Y2.T @ Y2 / len(Y2)
        na = R.shape[0]
        R2r = R2 + 1e-3 * np.trace(R2) / na * np.eye(na)
        miss = float(np.max(np.real(np.linalg.eigvals(np.linalg.solve(R2r, R)))))
        lines.append(f"| {task.name.rsplit('-', 1)[-1]} | {task.reference.omegas[0][0]:.3g} | "
                     f"{reference_period(task, 1e9):.3g} | {composite_rate(c, Y) * dt:.3g} | "
                     f"{composite_rate(cr, Y) * dt:.3g} | {law_rate(c, Y):.3g} | {miss:.3g} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="experiments/robust_nf.py", description=__doc__.splitlines()[0])
    p.add_argument("--arm", default="two_link", help="built-in arm name or URDF path (default two_link)")
    p.add_argument("--tasks", type=Path, required=True, help="folder of task files (nf-pin tasks ... --split train)")
    p.add_argument("--duration", type=positive_float, default=30.0, help="simulated seconds per run (default 30)")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step in seconds (default 0.001)")
    p.add_argument("--jobs", type=positive_int, default=1, help="worker processes (default 1)")
    p.add_argument("--variants", nargs="+", type=int, default=None, metavar="I",
                   help=f"indices into the variant list (0-{len(VARIANTS) - 1}; default all)")
    p.add_argument("--diagnose", action="store_true", help="also print the per-task stiffness table")
    p.add_argument("--out", type=Path, default=OUT_ROOT / "robust_nf", help="output folder")
    args = p.parse_args(argv)
    tasks = load_tasks(args.tasks)
    variants = [VARIANTS[i] for i in (args.variants if args.variants is not None else range(len(VARIANTS)))]
    start = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    models = identify_models(Arm.load(args.arm), variants, args.out / "models")
    print(f"robust_nf: {len(variants)} variants + pd x {len(tasks)} tasks from {args.tasks}, {args.duration:g} s, "
          f"{args.jobs} workers", flush=True)
    jobs = build_jobs(variants, args.arm, tasks, models, args.duration, args.dt)
    rows: list = [None] * len(jobs)

    def done(i: int, outcome) -> None:
        rows[i] = row_of(jobs[i], outcome)
        r = rows[i]
        state = r["status"] if r["status"] != "ok" else f"{max(r['rms_last10']):.3g} rad ({r['tracking']})"
        if r["status"] == "diverged":
            state += f" at {r['t_end']:.3g} s"
        print(f"  [{time.perf_counter() - start:6.1f} s] {jobs[i].scenario} {jobs[i].name}: {state}", flush=True)

    run_batch([(j,) for j in jobs], executor=ProcessExecutor(args.jobs), on_result=done)
    names = [t.name for t in tasks]
    labels = [v.label for v in variants]
    text = (f"# robust_nf on {args.arm}: {args.tasks}, {args.duration:g} s, RK4 {args.dt * 1e3:g} ms\n\n"
            f"Error = max-joint RMS |q - q_d| over the last 10 s (rad); a run that does not track counts inf.\n\n"
            f"{summary_table(rows, labels, names)}\n\nPer task (max-joint last-10 s RMS, rad):\n\n"
            f"{per_task_table(rows, labels, names)}\n")
    if args.diagnose and models:
        text += f"\nStiffness of the default law along Y_d (dt = {args.dt:g} s):\n\n"
        text += diagnose(args.arm, tasks, str(next(iter(models.values()))), args.duration, args.dt) + "\n"
    print()
    print(text)
    write_atomically(args.out / "table.md", text)
    write_atomically(args.out / "results.json", dumps({"tasks": str(args.tasks), "duration": args.duration,
                                                       "variants": [v.to_dict() for v in variants], "rows": rows}))
    print(f"wrote {args.out}/table.md, results.json in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
