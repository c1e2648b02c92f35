"""The default NF controller's RK4 step against the dynamics floor, with the adaptive baselines beside it.

Usage::

    .venv/bin/python benchmarks/nf_step.py            # about 2 minutes on a loaded 2-core machine
    .venv/bin/python benchmarks/nf_step.py --quick    # fewer repeats (about 40 s)
    .venv/bin/python benchmarks/nf_step.py --json     # also the rows as JSON

The method is ``benchmarks/run.py``'s: per arm (``two_link``, ``ur5``, ``panda``) on fig2 at RK4 dt = 1 ms,
the *floor* (4 ``pin.aba`` calls per step from Python on preallocated arrays, ``run.floor_per_step``) and
``simulate()`` of each controller on the compiled path (``Controller.kernel``), 0.2 s runs repeated and
interleaved so that every case shares the machine's load, the minimum over the repeats kept (wall time, the
verdicts' measure); beside it the CPU time of this process per step (``time.process_time`` of a 0.2 s run less
that of a 0.02 s run, over the 180 steps between them; the floor's loop alike), which what other processes on a
loaded machine take does not inflate. Controllers:
``nf`` (the registry's default, as ``nf-pin simulate --controller nf`` builds it: on two_link the composite
law with its memory, the whitened Gamma, the leak and the warm-up; on ur5 and panda the leak and the
warm-up), the same law with the composite term off (``make_controller("nf", arm, composite=False)``) and with
the composite term and Gamma off (``composite=False, gamma=False``), ``nf-paper`` (Eq. (29) as written) and the
adaptive baselines ``slotine-li`` and ``slotine-li-composite``.

Checked, with the ratios measured in this one run (Issue 26, item 1): the default ``nf`` step <= 3x the
floor on two_link and <= 4x on panda, the two variants of its law held to the same bound, and every
baseline's step <= the default ``nf``'s. The exit code is
1 when a target is missed, so that a run the reader cannot trust as "met" does not look like one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from run import floor_per_step, machine  # noqa: E402  (the shared method beside this file)

from nf_pin import make_controller  # noqa: E402
from nf_pin.arm import Arm  # noqa: E402
from nf_pin.simulation import paper_scenario, simulate  # noqa: E402

ARMS = ("two_link", "ur5", "panda")
#: row label -> (registry name, make_controller overrides): the default nf, its law with the composite term off
#: (the "flags" kernel keeps the whitened Gamma), with the composite term and Gamma off (task weights, leak,
#: warm-up), the paper's law (29) and the adaptive baselines.
CONTROLLERS = {"nf": ("nf", {}), "nf composite off": ("nf", {"composite": False}),
               "nf composite, gamma off": ("nf", {"composite": False, "gamma": False}),
               "nf-paper": ("nf-paper", {}), "slotine-li": ("slotine-li", {}),
               "slotine-li-composite": ("slotine-li-composite", {})}
#: The default nf's variants, each held to the default's target (tuning may switch either term off on an arm).
VARIANTS = ("nf composite off", "nf composite, gamma off")
#: The baselines whose step must not exceed the default nf's.
BASELINES = ("slotine-li", "slotine-li-composite")
#: Issue 26 item 1: the default nf's step over the floor.
TARGET_X_FLOOR = {"two_link": 3.0, "panda": 4.0}
DURATION = 0.2
#: The short run whose CPU time is subtracted from the long one's (CPU per step without the run's setup).
SHORT = 0.02
DT = 1e-3


def arm_rows(arm_name: str, repeats: int) -> list[dict]:
    """The floor and every controller on one arm, interleaved repeat by repeat; best of ``repeats``."""
    arm = Arm.load(arm_name)
    sc = paper_scenario("fig2", arm, duration=DURATION)
    ctrls = {label: make_controller(name, arm, scenario=sc, **overrides)
             for label, (name, overrides) in CONTROLLERS.items()}
    for name, c in ctrls.items():  # compile / load every kernel, and check the runs complete
        res = simulate(sc, c, dt=DT)
        if res.diverged:
            raise RuntimeError(f"{name} on {arm_name}: {res.message}")
        if c.kernel() is None:
            raise RuntimeError(f"{name} on {arm_name} has no compiled kernel: its step would not be comparable")
    steps = int(round(DURATION / DT))
    short = paper_scenario("fig2", arm, duration=SHORT)
    best = dict.fromkeys(("floor",) + tuple(CONTROLLERS), np.inf)
    cpu = dict.fromkeys(("floor",) + tuple(CONTROLLERS), np.inf)
    cpu_short = dict.fromkeys(tuple(CONTROLLERS), np.inf)
    for _ in range(repeats):
        best["floor"] = min(best["floor"], floor_per_step(arm, steps))
        t0 = time.process_time()
        floor_per_step(arm, steps)
        cpu["floor"] = min(cpu["floor"], (time.process_time() - t0) / steps)
        for name, c in ctrls.items():
            t0 = time.process_time()
            res = simulate(sc, c, dt=DT)
            cpu[name] = min(cpu[name], time.process_time() - t0)
            best[name] = min(best[name], res.wall_s / res.steps)
            t0 = time.process_time()
            simulate(short, c, dt=DT)
            cpu_short[name] = min(cpu_short[name], time.process_time() - t0)
    short_steps = int(round(SHORT / DT))
    for name in CONTROLLERS:  # CPU seconds per step: the long run less the short one (the run's setup cancels)
        cpu[name] = (cpu[name] - cpu_short[name]) / (steps - short_steps)
    flo, nf, cflo, cnf = best["floor"], best["nf"], cpu["floor"], cpu["nf"]
    rows = [{"arm": arm_name, "dof": arm.n, "controller": "floor (4 ABA)", "us_per_step": flo * 1e6,
             "x_floor": 1.0, "x_nf": flo / nf, "cpu_us_per_step": cflo * 1e6, "cpu_x_floor": 1.0,
             "cpu_x_nf": cflo / cnf}]
    for name in CONTROLLERS:
        rows.append({"arm": arm_name, "dof": arm.n, "controller": name, "us_per_step": best[name] * 1e6,
                     "x_floor": best[name] / flo, "x_nf": best[name] / nf, "cpu_us_per_step": cpu[name] * 1e6,
                     "cpu_x_floor": cpu[name] / cflo, "cpu_x_nf": cpu[name] / cnf})
    return rows


def verdicts(rows: list[dict]) -> list[tuple[str, bool]]:
    """Each target of Issue 26 item 1 with whether this run meets it."""
    out = []
    for arm_name in ARMS:
        by = {r["controller"]: r for r in rows if r["arm"] == arm_name}
        if not by:
            continue
        target = TARGET_X_FLOOR.get(arm_name)
        if target is not None:
            for name in ("nf",) + VARIANTS:
                v = by[name]
                label = "default nf" if name == "nf" else name
                out.append((f"{arm_name}: {label} step {v['us_per_step']:.1f} us = {v['x_floor']:.2f}x the floor "
                            f"<= {target:g}x (CPU time: {v['cpu_x_floor']:.2f}x)", v["x_floor"] <= target))
        for name in BASELINES:
            b = by[name]
            out.append((f"{arm_name}: {name} step {b['us_per_step']:.1f} us = {b['x_nf']:.2f}x the default nf's "
                        f"<= 1x (CPU time: {b['cpu_x_nf']:.2f}x)", b["x_nf"] <= 1.0))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (noisier minimum)")
    ap.add_argument("--json", action="store_true", help="also print the rows as JSON")
    ap.add_argument("--arms", default=",".join(ARMS), help="comma-separated arms (default: all three)")
    args = ap.parse_args(argv)
    arms = [a.strip() for a in args.arms.split(",") if a.strip()]
    unknown = [a for a in arms if a not in ARMS]
    if unknown:
        print(f"nf_step: unknown arm {unknown[0]!r}: use one of {', '.join(ARMS)}", file=sys.stderr)
        return 2
    repeats = 15 if args.quick else 40
    info = machine()
    print(f"machine: {info['nproc']} CPU(s), {info['cpu']}; {info['platform']}; Python {info['python']}, "
          f"numpy {info['numpy']}, pinocchio {info['pinocchio']}, numba {info['numba']}")
    print(f"load average at the start (1, 5, 15 min): {tuple(round(v, 2) for v in info['loadavg_start'])}")
    print(f"fig2, RK4 dt = {DT * 1e3:g} ms, per step, best of {repeats} interleaved runs of {DURATION:g} s")
    print(f"{'arm':9s} {'controller':24s} {'us/step':>8s} {'x floor':>8s} {'x nf':>6s} {'CPU us':>7s} "
          f"{'CPU x floor':>11s} {'CPU x nf':>8s}")
    rows = []
    for arm_name in arms:
        for r in arm_rows(arm_name, repeats):
            rows.append(r)
            print(f"{r['arm']:9s} {r['controller']:24s} {r['us_per_step']:8.1f} {r['x_floor']:8.2f} {r['x_nf']:6.2f} "
                  f"{r['cpu_us_per_step']:7.1f} {r['cpu_x_floor']:11.2f} {r['cpu_x_nf']:8.2f}", flush=True)
    print(f"load average at the end: {tuple(round(v, 2) for v in os.getloadavg())}")
    checks = verdicts(rows)
    for text, ok in checks:
        print(f"{'met    ' if ok else 'NOT met'} {text}")
    if args.json:
        print(json.dumps({"machine": info, "rows": rows, "checks": [{"check": t, "met": ok} for t, ok in checks]},
                         indent=1))
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
