"""Where the default NF controller's RK4 step goes: a per-term timing of its compiled law.

Usage::

    .venv/bin/python benchmarks/nf_step_profile.py            # two_link and panda
    .venv/bin/python benchmarks/nf_step_profile.py --arms two_link

The default ``nf`` (``make_controller("nf", arm, scenario=fig2)``) is timed whole in the simulator
(``SimulationResult.wall_s / steps``) beside the floor (4 ``pin.aba`` calls from Python per step),
and its compiled law ``nf_law_into`` (called 4 times per RK4 step, once per stage) is timed on the
state the run reached, with its terms switched off one at a time on a copy of its parameters
(``NFParams._replace``): the difference is what the term costs. The composite law's pieces
(``nf_composite_into``: filters and prediction error; ``nf_memory_into``: the integral form's
``E_j = W_j R + Q_j`` from the memory held over the step; ``nf_after_step``: the memory's once-per-step
update; ``nf_gamma_y``: one ``Gamma_c y`` product) are also timed alone. Nothing in ``nf_pin/controllers``
is changed: the script only calls its kernels.

All timings: CPU seconds of this process (``time.process_time``: what other processes on a shared
machine take does not count), best of k; the law's a compiled loop of many calls (no Python call in
the timed loop), the whole step ``(T(2000 steps) - T(10 steps)) / 1990`` of ``simulate``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numba as nb
import numpy as np
import pinocchio as pin

from nf_pin import make_controller
from nf_pin.arm import Arm
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.kernels.nf import nf_after_step, nf_composite_into, nf_gamma_y, nf_law_into, nf_memory_into
from nf_pin.simulation import paper_scenario, simulate

CALLS = 5000


@nb.njit(cache=True)
def _loop_law(x, ref, p, u, dz, calls):
    for _ in range(calls):
        nf_law_into(x, ref, p, u, dz)


@nb.njit(cache=True)
def _loop_composite(x, dz, u, theta, hhat, p, n, calls):
    for _ in range(calls):
        nf_composite_into(x, dz, u, theta, hhat, p, n)


@nb.njit(cache=True)
def _loop_memory(x, E, n, fR, calls):
    for _ in range(calls):
        nf_memory_into(x, E, n, fR)


@nb.njit(cache=True)
def _loop_after(B, R, p, calls):
    for _ in range(calls):
        nf_after_step(0, B, R, p)


@nb.njit(cache=True)
def _loop_gamma(G, y, out, calls):
    for _ in range(calls):
        nf_gamma_y(G, y, out)


def best(fn, repeats: int) -> float:
    """Least seconds of ``repeats`` calls of ``fn``."""
    out = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        out = min(out, time.process_time() - t0)
    return out


def floor_per_step(arm, repeats: int, steps: int = 2000) -> float:
    model, data = arm.model, arm.data
    z = np.zeros(arm.n)

    def run() -> None:
        for _ in range(steps):
            for _ in range(4):
                pin.aba(model, data, z, z, z)

    return best(run, repeats) / steps


def profile(arm_name: str, repeats: int) -> list[tuple[str, float]]:
    """Rows (what, microseconds per RK4 step) for the default nf on ``arm_name``."""
    arm = Arm.load(arm_name)
    sc = paper_scenario("fig2", arm, duration=0.2)
    ctrl = make_controller("nf", arm, scenario=sc)
    res = simulate(sc, ctrl, duration=1.0)  # a state reached along a run; compiles the kernels
    kern = ctrl.kernel()
    p = kern.params._replace(half_dt=0.5e-3)  # the NamedTuple form (with_dt packs it), for _replace below
    n = arm.n
    x = np.array(res.final_state, dtype=float)
    ref = np.zeros((4, n))
    ref[0], ref[1] = res.q_desired[-1], res.v_desired[-1]
    u, dz = np.zeros(n), np.zeros(x.size - 2 * n)
    m = p.centers.shape[0]
    na = (3 * n + 1) * m
    rows: list[tuple[str, float]] = []

    long_run = best(lambda: simulate(sc, ctrl, duration=2.0), max(3, repeats // 3))
    short_run = best(lambda: simulate(sc, ctrl, duration=0.01), repeats)
    whole = (long_run - short_run) / 1990
    rows += [("simulator step, whole (RK4, 4 stages)", whole),
             ("floor: 4 pin.aba from Python", floor_per_step(arm, repeats))]

    def law(params) -> float:
        _loop_law(x, ref, params, u, dz, 10)
        return 4 * best(lambda: _loop_law(x, ref, params, u, dz, CALLS), repeats) / CALLS

    full = law(p)
    rows.append(("law, 4 calls (nf_law_into, all terms)", full))
    variants = [("  of which the composite term (composite off)", p._replace(composite=False))]
    if p.composite and p.c_beta > 0.0:
        variants.append(("  of which the integral (memory) form (c_beta = 0)", p._replace(c_beta=0.0)))
    if p.shaped:
        variants.append(("  of which Gamma / leak shaping (shaped off)", p._replace(shaped=False)))
    if p.ts_model:
        variants.append(("  of which x-hat by Eq. (20) (ts_model off)", p._replace(ts_model=False)))
    for name, q in variants:
        rows.append((name, full - law(q)))
    base = p._replace(composite=False, shaped=False, ts_model=False, warmup_time=0.0)
    rows.append(("  law (29) alone (every option off)", law(base)))
    if p.composite:
        # the pieces alone, on the buffers nf_law_into leaves behind (theta, h-hat in p.work)
        nf_law_into(x, ref, p, u, dz)
        theta = p.work[3 * n:3 * n + m].copy()
        hhat = p.work[n:2 * n].copy()
        _loop_composite(x, dz, u, theta, hhat, p, n, 10)
        rows.append(("  nf_composite_into alone, 4 calls",
                     4 * best(lambda: _loop_composite(x, dz, u, theta, hhat, p, n, CALLS), repeats) / CALLS))
        if p.c_beta > 0.0:
            mem = 4 * n + n * na + 7 * n * m + m + n
            E = np.zeros(n * na)
            _loop_memory(x, E, n, mem, 10)
            rows.append(("    nf_memory_into alone, 4 calls (E = W R + Q from the held memory)",
                         4 * best(lambda: _loop_memory(x, E, n, mem, CALLS), repeats) / CALLS))
            B = np.zeros(buffer_size(n, x.size))
            stage_buffers(B, n)[0][:] = x
            Rt = np.zeros((4, 4, n))
            _loop_after(B, Rt, p, 10)
            rows.append(("    nf_after_step alone, once per step (the memory's exponential update)",
                         best(lambda: _loop_after(B, Rt, p, CALLS), repeats) / CALLS))
        G = p.c_gamma
        if G.shape[0] > 1:
            y, out = np.ones(na), np.zeros(na)
            _loop_gamma(G, y, out, 10)
            rows.append((f"    one Gamma_c y product ({na} x {na}), x {4 * (n + 1)} per step (4 stages x (n + 1))",
                         4 * (n + 1) * best(lambda: _loop_gamma(G, y, out, CALLS), repeats) / CALLS))
    state = x.size - 2 * n
    rows.append((f"  (state z: {state} numbers = x-hat {2 * n}, W-hat {n * na}, filters and memory "
                 f"{state - 2 * n - n * na}; n_a = {na}, m = {m} rules)", float("nan")))
    rows.append(("rest: simulator, RK4 state updates, call overhead (whole - floor - law)",
                 whole - rows[1][1] - full))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=["two_link", "panda"])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)
    print(f"load average {tuple(round(v, 2) for v in os.getloadavg())}")
    for arm_name in args.arms:
        rows = profile(arm_name, args.repeats)
        floor = rows[1][1]
        print(f"\n{arm_name}: default nf, fig2, dt = 1 ms (us per RK4 step; x floor = / the 4-ABA floor)")
        for name, sec in rows:
            if np.isnan(sec):
                print(name)
            else:
                print(f"{sec * 1e6:9.2f} us  {sec / floor:6.2f}x  {name}")
    print(f"load average {tuple(round(v, 2) for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
