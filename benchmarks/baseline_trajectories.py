"""Whole fig2 runs of the adaptive baselines, saved or held against saved ones: a faster kernel's numbers are the old's.

Usage::

    # with the code before a change (e.g. main's checkout first on the path, its own numba cache):
    PYTHONPATH=/work/main NUMBA_CACHE_DIR=/tmp/cache .venv/bin/python benchmarks/baseline_trajectories.py --save old.npz
    # with the changed code:
    .venv/bin/python benchmarks/baseline_trajectories.py --compare old.npz

Runs ``rbf-nn``, ``dnn`` and ``slotine-li-composite`` (``make_controller(name, arm, scenario=sc)``) on fig2
(50 s unless ``--duration``) on ``two_link`` and ``panda`` through the compiled path, records ``q``, ``q'`` and the
torque every ``--every`` steps (10), and the final state. ``--compare`` prints, per run, the largest difference
relative to the largest magnitude of each recorded quantity, and exits 1 when one is above ``--rtol`` (1e-12).

``--pins FILE`` records ``tests/data/baseline_kernel_pins.npz`` instead (``tests/test_kernels.py`` holds the kernels
to it): 5 s runs, every 25 steps, no final state, and each controller's resolved options (JSON), so that the test
builds the same controllers from their classes whatever the registry's defaults become.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from nf_pin import make_controller
from nf_pin.arm import Arm
from nf_pin.simulation import paper_scenario, simulate

ARMS = ("two_link", "panda")
CONTROLLERS = ("rbf-nn", "dnn", "slotine-li-composite")


def runs(duration: float, controllers, arms, every: int = 10, pins: bool = False) -> dict[str, np.ndarray]:
    out = {}
    for arm_name in arms:
        arm = Arm.load(arm_name)
        sc = paper_scenario("fig2", arm, duration=duration)
        for name in controllers:
            c = make_controller(name, arm, scenario=sc)
            res = simulate(sc, c, record_every=every)
            key = f"{arm_name}/{name}"
            for what in ("q", "v", "tau") if pins else ("q", "v", "tau", "final_state"):
                out[f"{key}/{what}"] = np.asarray(getattr(res, what))
            if pins:
                out[f"{key}/options"] = np.array(json.dumps(c.resolved_settings.options))
            out[f"{key}/diverged"] = np.array(res.diverged)
            print(f"{key}: {res.steps} steps in {res.wall_s:.2f} s{' (diverged)' if res.diverged else ''}", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save", default=None, help="write the runs to this .npz")
    ap.add_argument("--compare", default=None, help="hold the runs against this .npz")
    ap.add_argument("--pins", default=None, help="record the test pins (5 s runs, every 25 steps) to this .npz")
    ap.add_argument("--duration", type=float, default=50.0)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--rtol", type=float, default=1e-12)
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    ap.add_argument("--arms", nargs="+", default=list(ARMS))
    args = ap.parse_args(argv)
    if sum(a is not None for a in (args.save, args.compare, args.pins)) != 1:
        print("baseline_trajectories: give one of --save FILE, --compare FILE, --pins FILE", file=sys.stderr)
        return 2
    if args.pins:
        np.savez(args.pins, duration=np.array(5.0), every=np.array(25),
                 **runs(5.0, args.controllers, args.arms, every=25, pins=True))
        print(f"written to {args.pins}")
        return 0
    new = runs(args.duration, args.controllers, args.arms, every=args.every)
    if args.save:
        np.savez(args.save, **new)
        print(f"written to {args.save}")
        return 0
    old = np.load(args.compare)
    worst = 0.0
    for key in sorted(k for k in new if not k.endswith("/diverged")):
        if key not in old:
            print(f"{key}: not in {args.compare}")
            return 1
        a, b = new[key], old[key]
        if a.shape != b.shape:
            print(f"{key}: shape {a.shape} against {b.shape}")
            return 1
        rel = float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))
        worst = max(worst, rel)
        print(f"{key:48s} max |new - old| / max |old| = {rel:.2e}")
    print(f"largest: {worst:.2e} ({'<=' if worst <= args.rtol else '>'} {args.rtol:g})")
    return 0 if worst <= args.rtol else 1


if __name__ == "__main__":
    sys.exit(main())
