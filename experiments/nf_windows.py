"""The default ``nf`` (or another controller) on a folder of train tasks, window by window: the error's growth.

The league judges the last 10 s of a run and the tuning budget runs 20 s, so a run whose error grows slowly
(adaptation that drifts) can pass the tuning and fail the league. This script runs the arm's default ``nf``
(its shipped preset, through ``make_controller``) with the options given on every task file of a folder
(``nf-pin tasks ARM --split train --n 100 --seed 7 --duration 50 --out DIR``; never a test split) and prints,
per task, the max-joint RMS error of ``q - q_d`` over each 10 s window and ``growth`` = last window / second
window; then, per option set, the runs that track (last window below 0.05 rad and not diverged), the median and
p90 of the last window and the runs whose growth exceeds 3. docs/controller.md Sec. 14 ("The xArm7's drift")
quotes it.

    nice -n 10 .venv/bin/python experiments/nf_windows.py ARM --tasks TRAIN_DIR
        [--options '{}' '{"K_factor": 2}'] [--controller nf] [--duration T] [--jobs 2] [--out DIR]

``--controller`` (default ``nf``) runs another registered controller the same way (its shipped preset where
``make_controller`` picks one: ``nf-identified``), e.g. ``--controller nf-identified --options '{}'
'{"identify": {"fit_target": "inverse"}}'``; ``--controller pd`` gives the row the league's "beats PD" compares.

``K_factor`` multiplies the resolved ``K`` (the preset's) on every joint; any other key is a ``make_controller``
option (``sigma``, ``rate_scale``, ...). Writes ``OUT/nf_windows-ARM.json``; about 6 minutes per option set for
100 xArm7 tasks of 50 s on 2 cores.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from _common import write_table

from nf_pin.arm import Arm
from nf_pin.controllers.resolve import resolve
from nf_pin.runner import Failure, Job, ProcessExecutor, run_batch
from nf_pin.tasks import load_task

WINDOW = 10.0
TRACKS_BELOW = 0.05
GROWTH = 3.0


def window_jobs(arm: str, tasks, option_sets, duration: float | None = None, controller: str = "nf") -> list[tuple]:
    """One :class:`Job` of ``controller`` per (option set, task); ``K_factor`` becomes ``K`` = the factor times the
    resolved ``K`` (the preset's: the same on every task of the arm)."""
    nominal = Arm.load(arm)
    calls = []
    for options in option_sets:
        opts = dict(options)
        factor = opts.pop("K_factor", None)
        if factor is not None:
            opts["K"] = [float(factor) * k for k in resolve(controller, nominal).to_dict()["K"]]
        label = json.dumps(options, sort_keys=True)
        for task in tasks:
            calls.append((Job(arm=arm, scenario=task.name, controller=controller, options=opts,
                              duration=float(duration or task.duration), task=task.to_dict(), label=label),))
    return calls


def windows_of(outcome) -> dict:
    """The max-joint RMS of ``q - q_d`` over each 10 s window of one run (rad), and whether it diverged."""
    result = outcome.result
    e = result.q - result.q_desired
    windows = []
    for start in np.arange(0.0, result.t[-1] - 1e-9, WINDOW):
        mask = (result.t >= start) & (result.t < start + WINDOW)
        windows.append(float(np.sqrt(np.mean(e[mask] ** 2, axis=0)).max()) if mask.any() else float("nan"))
    return {"task": outcome.job.scenario, "windows": windows, "diverged": bool(result.diverged)}


def summary(rows: list) -> dict:
    """Tracks / median / p90 of the last window and the count of runs whose error grows more than 3x."""
    last = np.array([np.inf if r["diverged"] or not r["windows"] else r["windows"][-1] for r in rows])
    growth = [r["windows"][-1] / r["windows"][1] if len(r["windows"]) > 1 and not r["diverged"] else np.inf
              for r in rows]
    return {"runs": len(rows), "tracks": int(np.sum(last < TRACKS_BELOW)), "median": float(np.median(last)),
            "p90": float(np.quantile(last, 0.9)), "growing": int(np.sum(np.array(growth) > GROWTH)),
            "not_tracked": [r["task"] for r, v in zip(rows, last) if not v < TRACKS_BELOW]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("arm")
    ap.add_argument("--tasks", type=Path, required=True, help="a folder of train task files")
    ap.add_argument("--options", nargs="+", default=["{}"], help="JSON option sets (default: the preset alone)")
    ap.add_argument("--controller", default="nf", help="the registered controller to run (default nf)")
    ap.add_argument("--duration", type=float, default=None, help="seconds per run (default: each task's own)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (2)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "out" / "nf_windows",
                    help="output folder (default experiments/out/nf_windows)")
    args = ap.parse_args(argv)
    files = sorted(args.tasks.glob("*.toml"))
    if not files:
        raise SystemExit(f"no task files in {args.tasks}: make them with `nf-pin tasks {args.arm} --split train ...`")
    tasks = [load_task(f) for f in files]
    if any(task.split == "test" for task in tasks):
        raise SystemExit(f"{args.tasks} holds test tasks: this script chooses settings, so it takes train tasks only")
    try:
        option_sets = [json.loads(o) for o in args.options]
    except ValueError as exc:
        raise SystemExit(f"--options: not JSON ({exc}): give e.g. '{{\"K_factor\": 2}}'") from None
    calls = window_jobs(args.arm, tasks, option_sets, args.duration, args.controller)
    outcomes = run_batch(calls, executor=ProcessExecutor(args.jobs))
    rows: dict = {}
    for (job,), out in zip(calls, outcomes):
        if isinstance(out, Failure):
            raise SystemExit(f"{job.label} {job.scenario} failed: {out}")
        r = windows_of(out)
        w = r["windows"]
        print(f"{job.label} {r['task']} {'diverged ' if r['diverged'] else ''}" + " ".join(f"{x:.2e}" for x in w)
              + (f" growth {w[-1] / w[1]:.2f}" if len(w) > 1 else ""), flush=True)
        rows.setdefault(job.label, []).append(r)
    table = {label: {"summary": summary(r), "tasks": r} for label, r in rows.items()}
    for label, entry in table.items():
        s = entry["summary"]
        print(f"{args.arm} {args.controller} {label}: tracks {s['tracks']}/{s['runs']}, median {s['median']:.3g}, "
              f"p90 {s['p90']:.3g}, "
              f"growing > {GROWTH:g}x: {s['growing']}; not tracked: {', '.join(s['not_tracked']) or 'none'}")
    write_table(args.out, f"nf_windows-{args.arm}" + ("" if args.controller == "nf" else f"-{args.controller}"), table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
