"""Where the default NF controller's RK4 step goes: the simulator's step by piece, and the compiled law by term.

Usage::

    .venv/bin/python benchmarks/nf_step_profile.py            # two_link and panda
    .venv/bin/python benchmarks/nf_step_profile.py --arms two_link

The default ``nf`` (``make_controller("nf", arm, scenario=fig2)``, built for the scenario it runs) is timed
three ways:

1. whole, in the simulator, as ``benchmarks/run.py`` times it: ``SimulationResult.wall_s / steps`` of 0.2 s
   runs, the least over the repeats; beside it the CPU time of this process per step (``time.process_time``
   of a 0.2 s run less that of a 0.02 s run, over the 180 steps between them), which other processes on a
   loaded machine do not inflate. Every timed run must complete (a run that stopped early times fewer steps
   than it is divided by: the script refuses it);
2. by the calls one step makes from Python, each called as the simulator calls it (the compiled entry points of
   ``simulator._entry`` on the simulator's own buffers): 4 ``pin.aba``, 4 laws (``Kernel.law``, the packed
   parameters), 3 stage states (none for a law that forms its own, ``Kernel.stage_state``), ``finish``, the
   kernel's ``after_step``; the rest (whole less their sum) is the Python loop itself; apart, what recording the
   internals at every step adds (``record_internals=True``; the default computes them once, at the end);
3. the law by term, inside one compiled loop of whole steps (4 stages of ``Kernel.law`` and the ``after_step``:
   the law's own cost without a call from Python), its terms switched off one at a time on a copy of its
   parameters (``NFParams._replace``, then packed as the simulator packs them): the difference is what the
   term costs; and the two 56 x 56 products alone (``nf_memory_into``: the composite memory's
   ``E_j = W_j R + Q_j``; ``nf_rows_gamma``: ``V \\Gamma``).

All best of k. Nothing in ``nf_pin`` is changed: the script only calls its functions.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from types import SimpleNamespace

import numba as nb
import numpy as np
import pinocchio as pin

from nf_pin import make_controller
from nf_pin.arm import Arm
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.kernels.nf import nf_memory_into, nf_pack, nf_rows_gamma
from nf_pin.simulation import paper_scenario, simulate
from nf_pin.simulation import simulator as sim

CALLS = 2000
DURATION = 0.2


@nb.njit(cache=False)  # not cached: numba's cache of a function taking dispatchers (law, after) breaks once the
# kernels' source changes (KeyError / "underlying object has vanished" on loading or saving its index)
def _loop_steps(law, after, B, R, p, steps):
    """``steps`` RK4 steps of the law alone: 4 stages (half-steps k, k + 1, k + 1, k + 2), then ``after``."""
    for i in range(steps):
        k = 2 * (i % 50)
        law(0, k, B, R, None, p)
        law(1, k + 1, B, R, None, p)
        law(2, k + 1, B, R, None, p)
        law(3, k + 2, B, R, None, p)
        if after is not None:
            after(k, B, R, p)


@nb.njit(cache=True)
def _loop_memory(x, E, n, fR, calls):
    for _ in range(calls):
        nf_memory_into(x, E, n, fR)


@nb.njit(cache=True)
def _loop_gamma(V, G, dz, n, calls):
    for _ in range(calls):
        nf_rows_gamma(V, G, dz, 0, n)


def best(fn, repeats: int) -> float:
    """Least CPU seconds (``time.process_time``) of ``repeats`` calls of ``fn``."""
    out = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        out = min(out, time.process_time() - t0)
    return out


def per_call(fn, repeats: int, calls: int = 500) -> float:
    """Seconds per call of ``fn`` from Python, best of ``repeats`` loops of ``calls``."""
    def loop() -> None:
        for _ in range(calls):
            fn()
    return best(loop, repeats) / calls


def floor_per_step(arm, repeats: int, steps: int = 200) -> float:
    """4 ``pin.aba`` per step from Python on preallocated arrays (``benchmarks/run.py``'s floor)."""
    model, data = arm.model, arm.data
    X = np.zeros(2 * arm.n)
    q, v = X[:arm.n], X[arm.n:]
    tau = np.ones(arm.n)
    aba = pin.aba

    def run() -> None:
        for _ in range(steps):
            aba(model, data, q, v, tau)
            aba(model, data, q, v, tau)
            aba(model, data, q, v, tau)
            aba(model, data, q, v, tau)

    return best(run, repeats) / steps


def whole_step(sc, ctrl, repeats: int) -> tuple[float, float]:
    """``(wall, cpu)`` seconds per step of ``simulate`` (see the module docstring); refuses a run that stopped."""
    steps = int(round(DURATION / 1e-3))
    wall, long_cpu, short_cpu = np.inf, np.inf, np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        res = simulate(sc, ctrl, duration=DURATION)
        long_cpu = min(long_cpu, time.process_time() - t0)
        if res.diverged or res.steps != steps:
            raise RuntimeError(f"the timed run stopped after {res.steps} of {steps} steps: {res.message}")
        wall = min(wall, res.wall_s / res.steps)
        t0 = time.process_time()
        simulate(sc, ctrl, duration=DURATION / 10)
        short_cpu = min(short_cpu, time.process_time() - t0)
    return wall, (long_cpu - short_cpu) / (steps - steps // 10)


def step_pieces(sc, ctrl, res, after_name: str = "after_step") -> SimpleNamespace:
    """The buffers and compiled entry points of one simulator step of ``ctrl`` on ``sc``, at the state the run
    ``res`` reached (as the simulator makes them), and the calls of a step: ``(name, count, fn)``."""
    arm, kern = sc.plant, ctrl.kernel()
    dt, n = 1e-3, arm.n
    X0 = np.array(res.final_state, dtype=float)
    N = X0.size
    nc = N - kern.discrete
    B = np.zeros(buffer_size(n, N))
    X, Xs, _, _, tau = stage_buffers(B, n)
    X[:] = X0
    Xs[:] = X0
    saved = B.copy()
    a = np.zeros(n)
    p = kern.with_dt(dt) if kern.with_dt is not None else kern.params
    R = sim._ReferenceWindow(sc, dt, n, 100, 100, 0.0, 0).R
    own = kern.stage_state  # the law forms stages 1-3's state from the q'' it is handed (the simulator's step)
    law = sim._entry(kern.law, 0, 0, B, R, a if own else None, p)
    state = sim._entry(sim._stage_state, 0, dt, B, a, n, nc)
    rec_x, rec_tau = np.empty((1, 2 * n)), np.empty((1, n))
    finish = sim._entry(sim._finish, dt, B, a, n, nc, 1e3, 1e3, rec_x, rec_tau, 0)
    after = None if kern.after_step is None else sim._entry(kern.after_step, 0, B, R, p)
    model, data = arm.model, arm.data
    qs, vs = Xs[:n], Xs[n:2 * n]
    calls = [("4 laws (Kernel.law, from Python" + (", each forming its stage state)" if own else ")"), 4,
              lambda: law(1, 3, B, R, a if own else None, p)),
             ("4 pin.aba on the stage state", 4, lambda: pin.aba(model, data, qs, vs, tau))]
    if not own:
        calls.append(("3 stage states (rk4_stage_state)", 3, lambda: state(1, dt, B, a, n, nc)))
    calls.append(("finish (rk4_finish, the checks, the next stage 0)", 1,
                  lambda: finish(dt, B, a, n, nc, 1e3, 1e3, rec_x, rec_tau, -1)))
    if after is not None:
        calls.append((after_name, 1, lambda: after(2, B, R, p)))
    return SimpleNamespace(B=B, X=X, R=R, p=p, saved=saved, X0=X0, N=N, nc=nc, kern=kern, calls=calls)


def profile(arm_name: str, repeats: int) -> list[tuple[str, float]]:
    """Rows (what, seconds per RK4 step; nan: a text line) for the default nf on ``arm_name``."""
    arm = Arm.load(arm_name)
    sc = paper_scenario("fig2", arm, duration=DURATION)
    ctrl = make_controller("nf", arm, scenario=sc)
    res = simulate(sc, ctrl)  # compiles (or loads) the kernels; the state a run reaches
    kern = ctrl.kernel()
    dt, n = 1e-3, arm.n
    rows: list[tuple[str, float]] = []

    wall, cpu = whole_step(sc, ctrl, repeats)
    floor = floor_per_step(arm, repeats)
    rows += [("simulator step, whole: wall_s / steps (run.py's measure)", wall),
             ("simulator step, whole: CPU of this process", cpu),
             ("floor: 4 pin.aba from Python", floor)]

    # the calls of one step, as the simulator makes them, on its buffers at the state the run reached
    st = step_pieces(sc, ctrl, res, "after_step (the composite memory's update)")
    B, R, saved, X0, N, nc = st.B, st.R, st.saved, st.X0, st.N, st.nc
    record = sim._recording(ctrl, kern, st.X, n, 1, False, True).record
    total = 0.0
    for name, count, fn in st.calls:
        sec = count * per_call(fn, repeats)
        B[:] = saved  # finish and after_step move the state: start every piece from the same one
        total += sec
        rows.append((f"  {name}", sec))
    rows.append(("  rest: the Python loop (whole CPU less the calls above)", cpu - total))
    rows.append(("(not in the step: what record_internals=True adds, the internals at record_every = 1)",
                 per_call(lambda: record(0), repeats)))

    # the law by term, in a compiled loop of whole steps
    pt = kern.params._replace(half_dt=0.5 * dt)

    def law_steps(params) -> float:
        P = nf_pack(params)
        after_fn = kern.after_step
        _loop_steps(kern.law, after_fn, B, R, P, 2)
        B[:] = saved
        sec = best(lambda: _loop_steps(kern.law, after_fn, B, R, P, CALLS), repeats) / CALLS
        B[:] = saved
        return sec

    full = law_steps(pt)
    rows.append(("law, 4 stages + after_step, compiled loop (all terms)", full))
    variants = []
    if getattr(pt, "composite", False):
        variants.append(("  of which the composite term (composite off)", pt._replace(composite=False)))
        if pt.c_beta > 0.0:
            variants.append(("  of which the integral (memory) form (c_beta = 0)", pt._replace(c_beta=0.0)))
    if getattr(pt, "shaped", False):
        variants.append(("  of which Gamma / leak shaping (shaped off)", pt._replace(shaped=False)))
    for name, q in variants:
        rows.append((name, full - law_steps(q)))
    if hasattr(pt, "composite"):
        base = pt._replace(composite=False, shaped=False, ts_model=False, warmup_time=0.0)
        rows.append(("  law (29) alone (every option off)", law_steps(base)))
    m = pt.centers.shape[0]
    na = (3 * n + 1) * m
    if getattr(pt, "composite", False) and pt.c_beta > 0.0:
        mem = 4 * n + n * na + 7 * n * m + m + n
        E = np.zeros(n * na)
        _loop_memory(X0, E, n, mem, 2)
        rows.append((f"    4 memory products E = W R + Q ({n} x {na} by {na} x {na}, packed R), alone",
                     4 * best(lambda: _loop_memory(X0, E, n, mem, CALLS), repeats) / CALLS))
    if getattr(pt, "shaped", False) and pt.gamma.shape[0] == na:
        V, dzg = np.ones((n, na)), np.zeros(n * na)
        _loop_gamma(V, pt.gamma, dzg, n, 2)
        rows.append((f"    4 products V Gamma ({n} x {na} by {na} x {na}), alone",
                     4 * best(lambda: _loop_gamma(V, pt.gamma, dzg, n, CALLS), repeats) / CALLS))
    z = N - 2 * n
    rows.append((f"  (state z: {z} numbers = x-hat {2 * n}, W-hat {n * na}, filters and memory "
                 f"{z - 2 * n - n * na}, of which {kern.discrete} discrete (held over the stages); "
                 f"RK4 integrates {nc} of the {N}; n_a = {na}, m = {m} rules)", float("nan")))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", nargs="+", default=["two_link", "panda"])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)
    print(f"load average {tuple(round(v, 2) for v in os.getloadavg())}")
    for arm_name in args.arms:
        rows = profile(arm_name, args.repeats)
        floor = rows[2][1]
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
