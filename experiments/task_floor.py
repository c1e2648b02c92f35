"""The task fit's floor (``[settings.initial_weights] floor``) on an arm's train split: errors and ``max |W(0)|``.

The default ``nf`` (the arm's shipped preset) with ``task_floor`` = each value given, on every task file of a
train folder (``nf-pin tasks ARM --split train --n 50 --seed 0 --duration 50 --out DIR``; never a test
split), through the one batch runner. Per floor: the runs below 0.05 rad, the median and p90 of the max-joint
last-10 s RMS (a run that diverged counts as infinite), and the largest ``max |W(0)|`` of the tasks.
docs/controller.md Sec. 14 ("The task fit's floor") quotes the table.

    nice -n 10 .venv/bin/python experiments/task_floor.py ARM --tasks TRAIN_DIR [--floors 0 1e-4 1e-3]
        [--duration T] [--jobs 2] [--out DIR]

Writes ``OUT/task_floor-ARM.json`` (per floor the summary and every task's error and ``max |W(0)|``); about
10 minutes for 50 UR5 tasks x 2 floors of 50 s on 2 cores.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from _common import write_table

from nf_pin.runner import Failure, Job, ProcessExecutor, run_batch
from nf_pin.tasks import load_task


def floor_jobs(arm: str, folder: Path, floors, duration: float | None = None) -> list[tuple]:
    """One :class:`Job` per (task file, floor), in that order; ``duration`` None: each task's own."""
    calls = []
    for path in sorted(folder.glob("*.toml")):
        task = load_task(path)
        for f in floors:
            calls.append((Job(arm=arm, scenario=task.name, controller="nf", options={"task_floor": float(f)},
                              duration=float(duration or task.duration), task=task.to_dict(),
                              label=f"floor {f:g}"),))
    return calls


def summary(outcomes, calls) -> dict:
    """Per floor label: ``{"below_0.05", "runs", "median", "p90", "max_weight"}``."""
    rows: dict = {}
    for (job,), out in zip(calls, outcomes):
        err, weight = math.inf, math.nan
        if not isinstance(out, Failure):
            if not out.result.diverged:
                err = float(max(out.metrics.rms_last10))
            weight = float(out.parameters.get("accuracy", {}).get("task_max_weight", math.nan))
        rows.setdefault(job.label, []).append((job.scenario, err, weight))
    table = {}
    for label, vals in rows.items():
        e = np.array([v[1] for v in vals])
        table[label] = {"runs": len(vals), "below_0.05": int(np.sum(e < 0.05)), "median": float(np.median(e)),
                        "p90": float(np.quantile(e, 0.9)), "max_weight": float(np.nanmax([v[2] for v in vals])),
                        "tasks": {v[0]: [v[1], v[2]] for v in vals}}
    return table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("arm")
    ap.add_argument("--tasks", type=Path, required=True,
                    help="a folder of train task files (nf-pin tasks ARM --split train ...)")
    ap.add_argument("--floors", type=float, nargs="+", default=[0.0, 1e-4, 1e-3])
    ap.add_argument("--duration", type=float, default=None, help="seconds per run (default: each task's own)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (2)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "out" / "task_floor",
                    help="output folder (default experiments/out/task_floor)")
    args = ap.parse_args(argv)
    calls = floor_jobs(args.arm, args.tasks, args.floors, args.duration)
    if not calls:
        raise SystemExit(f"no task files in {args.tasks}: make them with `nf-pin tasks {args.arm} --split train ...`")
    outcomes = run_batch(calls, executor=ProcessExecutor(args.jobs))
    table = summary(outcomes, calls)
    print(f"{args.arm}: {len(calls) // len(args.floors)} train tasks")
    for label, r in table.items():
        print(f"{label}: below 0.05 rad {r['below_0.05']}/{r['runs']}, median {r['median']:.3g}, p90 {r['p90']:.3g}, "
              f"largest max|W(0)| {r['max_weight']:.2g}")
    write_table(args.out, f"task_floor-{args.arm}", table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
