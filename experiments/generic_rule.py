"""The generic gain rule of the default ``nf`` on the train splits of every arm (docs/controller.md Sec. 14).

Runs ``make_controller("nf", arm, preset=VARIANT)`` (no shipped preset under it: the untuned default) on each
arm's train split (``nf-pin tasks ARM --split train --n 8 --seed 0 --duration 20``) and prints, per arm and
variant, how many of the tasks track, how many diverge, the median and the largest max-joint last-10 s RMS
error of the tracking runs, and the first divergence time. Train tasks only: nothing here reads a test split.
Variants: ``rule`` (``preset={}``: ``nf_gain_rule``), ``old-rule`` (the same law with the gains of the
paper-ratio rule, ``gain_rule``: ``a = 12.78 /s``, ``r = 12``, the caps at home: the generic default before
``nf_gain_rule``; the rates are the same), the terms switched off one at a time (``no-composite``, ...), and
``--factors`` on the defaults as ``nf-pin tune`` draws them.

    nice -n 10 .venv/bin/python experiments/generic_rule.py --variants old-rule rule
    nice -n 10 .venv/bin/python experiments/generic_rule.py --arms z1 --variants old-rule no-composite no-gamma
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from nf_pin.arm import Arm
from nf_pin.atomic import write_atomically
from nf_pin.controllers.gains import gain_rule
from nf_pin.controllers.search_space import search_space
from nf_pin.runner import Failure, ProcessExecutor, run_batch
from nf_pin.tuning.objective import run_error
from nf_pin.tuning.study import resolved_defaults, settings_for
from nf_pin.tuning.tasks import task_job, train_tasks

ARMS = ("two_link", "ur5", "panda", "ur10", "kinova", "talos_arm", "xarm7", "z1")
#: name -> the partial settings over the controller's own default (``preset={}`` is the rule).
VARIANTS: dict[str, dict] = {
    "rule": {},
    "no-composite": {"composite": False},
    "no-gamma": {"gamma": False},
    "no-warmup": {"warmup": False},
    "no-leak": {"leak": False},
    "no-gamma-composite": {"gamma": False, "composite": False},
}


def row(arm_name: str, variant: str, outcomes) -> dict:
    runs = [run_error(o) for o in outcomes]
    errs = np.array([e for e, s in runs if s == "tracking"])
    statuses = [s for _, s in runs]
    div_t = []
    for o in outcomes:
        if not isinstance(o, Failure) and o is not None and o.metrics.status == "diverged":
            t = o.metrics.t_diverged
            if t is not None:
                div_t.append(float(t))
    return {"arm": arm_name, "variant": variant, "tasks": len(runs),
            "tracks": int(sum(s == "tracking" for s in statuses)),
            "diverged": int(sum(s == "diverged" for s in statuses)),
            "median": float(np.median(errs)) if errs.size else float("inf"),
            "max": float(np.max(errs)) if errs.size else float("inf"),
            "first_divergence_s": min(div_t) if div_t else None, "statuses": statuses}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arms", nargs="+", default=list(ARMS))
    p.add_argument("--variants", nargs="*", default=["rule"])
    p.add_argument("--factors", nargs="*", default=[],
                   help="JSON of tuner factors on the defaults, e.g. '{\"K\": 4, \"composite\": false}' "
                        "(one variant each)")
    p.add_argument("--controller", default="nf")
    p.add_argument("--n", type=int, default=8)
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--jobs", type=int, default=2, help="worker processes")
    p.add_argument("--tasks", default=None, help="a folder of train task files (or of one folder per arm) instead "
                                                 "of the seeded train suite (nf-pin tasks ARM --split train)")
    p.add_argument("--out", default=None, help="write the rows here (JSON)")
    a = p.parse_args(argv)
    unknown = [v for v in a.variants if v not in VARIANTS and v != "old-rule"]
    if unknown:
        p.error(f"unknown variant(s) {', '.join(unknown)}: use old-rule or {', '.join(VARIANTS)}")
    variants = {v: VARIANTS[v] for v in a.variants if v in VARIANTS}
    rows = []
    ex = ProcessExecutor(a.jobs)
    print(f"{'arm':10s} {'variant':22s} tracks diverged   median      max   first div (s)")
    for name in a.arms:
        arm = Arm.load(name)
        folder = None if a.tasks is None else (Path(a.tasks) / name if (Path(a.tasks) / name).is_dir() else a.tasks)
        tasks = train_tasks(arm, split="train", n=a.n, seed=0, duration=a.duration, tasks_dir=folder)
        defaults = resolved_defaults(a.controller, arm, search_space(a.controller))
        todo = dict(variants)
        if "old-rule" in a.variants:  # the rule before nf_gain_rule: the baselines' a = 12.78 /s, r = 12, home caps
            old = gain_rule(arm)
            todo["old-rule"] = {"K": old.K.tolist(), "r": old.r.tolist()}
        for text in a.factors:
            todo[text.replace(" ", "").replace('"', "")] = settings_for(json.loads(text), defaults)
        for v, settings in todo.items():
            calls = [(task_job(t, name, a.controller, settings, a.duration),) for t in tasks]
            r = row(name, v, run_batch(calls, executor=ex))
            rows.append(r)
            fd = "" if r["first_divergence_s"] is None else f"{r['first_divergence_s']:.2f}"
            print(f"{name:10s} {v:22s} {r['tracks']:3d}/{r['tasks']:<2d} {r['diverged']:5d}   {r['median']:8.3g} "
                  f"{r['max']:8.3g}   {fd}", flush=True)
    if a.out:
        write_atomically(a.out, json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
