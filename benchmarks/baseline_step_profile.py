"""Where an adaptive baseline's RK4 step goes (rbf-nn, dnn, slotine-li-composite), beside the default nf's.

Usage::

    .venv/bin/python benchmarks/baseline_step_profile.py                       # the three, on ur5 and panda
    .venv/bin/python benchmarks/baseline_step_profile.py --arms two_link --controllers rbf-nn

``benchmarks/nf_step_profile.py``'s method for a baseline (``make_controller(name, arm, scenario=fig2)``):

1. whole, in the simulator, as ``benchmarks/run.py`` times it (``wall_s / steps`` of 0.2 s runs, the least over
   the repeats; beside it the CPU time of this process per step), with the default ``nf``'s step and the floor
   (4 ``pin.aba`` from Python) in the same interleaved repeats;
2. by the calls one step makes from Python, each as the simulator calls it (the compiled entry points of
   ``simulator._entry`` on the simulator's own buffers): 4 ``pin.aba``, 4 laws (``Kernel.law``), 3 stage states,
   ``finish``, the kernel's ``after_step`` (if any); the rest (whole CPU less their sum) is the Python loop;
3. the law alone, inside one compiled loop of whole steps (4 stages of ``Kernel.law`` and the ``after_step``):
   its cost without the calls from Python.

All best of k. Nothing in ``nf_pin`` is changed: the script only calls its functions.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from nf_step_profile import CALLS, DURATION, _loop_steps, best, floor_per_step, per_call, step_pieces  # noqa: E402

from nf_pin import make_controller  # noqa: E402
from nf_pin.arm import Arm  # noqa: E402
from nf_pin.simulation import paper_scenario, simulate  # noqa: E402

BASELINES = ("rbf-nn", "dnn", "slotine-li-composite")


def whole_steps(sc, ctrls: dict, repeats: int) -> dict[str, tuple[float, float]]:
    """``name -> (wall, cpu)`` seconds per step of ``simulate``, the controllers interleaved repeat by repeat."""
    steps = int(round(DURATION / 1e-3))
    out = {name: [np.inf, np.inf, np.inf] for name in ctrls}
    for _ in range(repeats):
        for name, ctrl in ctrls.items():
            o = out[name]
            t0 = time.process_time()
            res = simulate(sc, ctrl, duration=DURATION)
            o[1] = min(o[1], time.process_time() - t0)
            if res.diverged or res.steps != steps:
                raise RuntimeError(f"{name}: the timed run stopped after {res.steps} of {steps} steps: {res.message}")
            o[0] = min(o[0], res.wall_s / res.steps)
            t0 = time.process_time()
            simulate(sc, ctrl, duration=DURATION / 10)
            o[2] = min(o[2], time.process_time() - t0)
    return {name: (o[0], (o[1] - o[2]) / (steps - steps // 10)) for name, o in out.items()}


def calls_of_a_step(sc, ctrl, repeats: int) -> list[tuple[str, float]]:
    """The calls one step of ``ctrl`` makes from Python, each timed alone (seconds per step), and the law in a
    compiled loop."""
    res = simulate(sc, ctrl)
    st = step_pieces(sc, ctrl, res)
    kern, B, R, p, saved, N, calls = st.kern, st.B, st.R, st.p, st.saved, st.N, st.calls
    rows = []
    for name, count, fn in calls:
        rows.append((f"  {name}", count * per_call(fn, repeats)))
        B[:] = saved  # finish and after_step move the state: start every piece from the same one
    _loop_steps(kern.law, kern.after_step, B, R, p, 2)
    B[:] = saved
    sec = best(lambda: _loop_steps(kern.law, kern.after_step, B, R, p, CALLS), repeats) / CALLS
    B[:] = saved
    rows.append(("law, 4 stages + after_step, compiled loop", sec))
    rows.append((f"  (state: {N} numbers, of which {kern.discrete} discrete (held over the stages))", float("nan")))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=["ur5", "panda"])
    ap.add_argument("--controllers", nargs="+", default=list(BASELINES), choices=BASELINES)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)
    print(f"load average {tuple(round(v, 2) for v in os.getloadavg())}")
    for arm_name in args.arms:
        arm = Arm.load(arm_name)
        sc = paper_scenario("fig2", arm, duration=DURATION)
        ctrls = {name: make_controller(name, arm, scenario=sc) for name in ("nf", *args.controllers)}
        for c in ctrls.values():
            simulate(sc, c)  # compile or load the kernels
        whole = whole_steps(sc, ctrls, args.repeats)
        floor = floor_per_step(arm, args.repeats)
        nf_wall = whole["nf"][0]
        print(f"\n{arm_name}: fig2, dt = 1 ms, us per RK4 step (x floor = / 4-ABA floor {floor * 1e6:.2f} us; "
              f"x nf = / the default nf's wall {nf_wall * 1e6:.2f} us)")
        for name in ctrls:
            w, c = whole[name]
            print(f"{w * 1e6:9.2f} us  {w / floor:6.2f}x floor  {w / nf_wall:5.2f}x nf   {name}: whole step, wall "
                  f"(CPU {c * 1e6:.2f} us)")
        for name in args.controllers:
            print(f"  {name}, piece by piece:")
            for what, sec in calls_of_a_step(sc, ctrls[name], args.repeats):
                print(what if np.isnan(sec) else f"{sec * 1e6:9.2f} us  {sec / floor:6.2f}x floor  {what}")
    print(f"load average {tuple(round(v, 2) for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
