"""Issue 12 diagnostics: the frozen-W floor of the NF structure beside the learning controller, and cond(Y).

For each paper scenario (two-link arm, 50 s by default), through the batch runner:

- ``nf`` (the default variant) and ``nf`` with the law (29) as written (``--law`` rows: the identified
  W(0), no accuracy options): last-10 s RMS per joint and ``cond(Y)`` of the regressor along the run
  (Eq. (28) on unit-RMS columns, :func:`nf_pin.controllers.nf_accuracy.regressor_condition`);
- the frozen-W floor: the constant ``W`` fitted along ``x_d`` over one period to the torque the
  scenario's *plant* needs (its RNEA minus the disturbance acting at the end of the run), ridge
  ``--ridge`` toward the identified W(0) (:func:`~nf_pin.controllers.nf_accuracy.task_weights`), used as
  ``W(0)`` with the learning off (``rate_scale = 0``): what the structure allows, and how much torque
  W and the identified W(0) leave unexplained.

    nice -n 10 .venv/bin/python experiments/nf_floor.py [--duration 50] [--ridge 0 1e-6] [--out DIR]

Prints two markdown tables and writes them to ``DIR/table.md`` (default ``experiments/out/nf_floor/``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _common import parser

from nf_pin import Arm, Job, make_controller, paper_scenario, run_batch
from nf_pin.atomic import write_atomically
from nf_pin.controllers.nf_accuracy import nominal_torque, regressor_condition, task_regressor, task_weights
from nf_pin.runner import ProcessExecutor

#: The default variant without the accuracy options: Eq. (29) as written, sigma 1e-3, the identified W(0).
LAW = {"initial_weights": "identified", "gamma": None, "leak": None, "sigma": 1e-3, "rate_factors": None,
       "warmup": None, "composite": None}


def floor_weights(arm, name: str, duration: float, ridge: float):
    """``(W, info)``: the task fit to the scenario plant's torque (disturbance included)."""
    sc = paper_scenario(name, arm, duration=duration)
    c = make_controller("nf", arm, scenario=sc, **LAW)
    qd, vd, ad, Y = task_regressor(c, sc.trajectory)
    d = None if sc.disturbance is None else sc.disturbance.at(np.array([duration]))[0]
    return task_weights(c, Y, nominal_torque(sc.plant, qd, vd, ad, d), ridge=ridge)


def main() -> None:
    ap = parser("nf_floor", __doc__.splitlines()[0])
    ap.add_argument("--ridge", type=float, nargs="+", default=[0.0, 1e-6],
                    help="ridge(s) of the floor's fit toward the identified W(0) (default 0 1e-6)")
    args = ap.parse_args()
    out_dir = args.out or Path(__file__).resolve().parent / "out" / "nf_floor"
    arm = Arm.load(args.arm)
    record = {"record_controller_state": True}
    jobs, fits = [], []
    for name in args.scenarios:
        jobs.append(Job(args.arm, name, "nf", duration=args.duration, dt=args.dt, label="nf", simulate_options=record))
        jobs.append(Job(args.arm, name, "nf", LAW, duration=args.duration, dt=args.dt, label="law (29)",
                        simulate_options=record))
        for ridge in args.ridge:
            W, info = floor_weights(arm, name, args.duration, ridge)
            fits.append((name, ridge, info))
            jobs.append(Job(args.arm, name, "nf", {**LAW, "initial_weights": W, "rate_scale": 0.0},
                            duration=args.duration, dt=args.dt, label=f"frozen floor, ridge {ridge:g}"))
    outcomes = run_batch([(j,) for j in jobs], executor=ProcessExecutor(args.jobs))
    lines = ["| scenario | run | last 10 s RMS (rad) | cond(Y) along the run | peak torque (N m) |",
             "| --- | --- | --- | --- | --- |"]
    for job, out in zip(jobs, outcomes):
        if not hasattr(out, "metrics"):
            lines.append(f"| {job.scenario} | {job.name} | failed: {out} | | |")
            continue
        res, m = out.result, out.metrics
        cond = "-"
        if res.controller_states is not None:
            sc = paper_scenario(job.scenario, arm, duration=job.duration)
            c = make_controller("nf", arm, scenario=sc, **job.options)
            cond = f"{regressor_condition(c, res, sc.trajectory):.3g}"
        last = ", ".join(f"{v:.2g}" for v in m.rms_last10)
        peak = ", ".join(f"{v:.0f}" for v in np.max(np.abs(res.tau), axis=0))
        lines.append(f"| {job.scenario} | {job.name} | ({last}) | {cond} | ({peak}) |")
    lines += ["", "| scenario | ridge | torque RMS (N m) | unexplained by W (N m) | by the identified W(0) (N m) | "
              "\\|W - W(0)\\| / \\|W(0)\\| | cond(Y_d) along x_d |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, ridge, info in fits:
        f = lambda v: ", ".join(f"{x:.3g}" for x in v)  # noqa: E731
        lines.append(f"| {name} | {ridge:g} | ({f(info['torque_rms'])}) | ({f(info['unexplained_rms'])}) | "
                     f"({f(info['unexplained_rms_anchor'])}) | {info['distance']:.3g} | {info['cond_task']:.3g} |")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomically(out_dir / "table.md", text)
    print(f"wrote {out_dir / 'table.md'}")


if __name__ == "__main__":
    main()
