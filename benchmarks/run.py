"""nf-pin benchmarks: closed-loop step cost against the dynamics floor, and GK clustering cost.

Usage::

    .venv/bin/python benchmarks/run.py            # full run (a few minutes); writes benchmarks/results.md
    .venv/bin/python benchmarks/run.py --quick    # < 1 minute; writes nothing unless --out is given
    .venv/bin/python benchmarks/run.py --json     # also print the results as JSON
    .venv/bin/python benchmarks/run.py --reproduce  # also time `nf-pin reproduce`, fresh and warm (~2.5 minutes more)
    .venv/bin/python benchmarks/run.py --only reproduce  # that alone

Cases (all timings are best-of-k: the minimum over k repeats):

- **closed loop**: per arm (``two_link``, ``ur5``, ``panda``) on fig2, RK4 at dt = 1 ms, per step:
  the *floor* (4 ``pin.aba`` calls per step from Python, nothing else), then NF, PD, PD + gravity,
  computed torque, Slotine-Li and RBF-NN, every one on the simulator's compiled path
  (``Controller.kernel``), repeat by repeat interleaved so that they share the machine's load;
  ratios to the floor and to NF. For NF also the *reference* (the straightforward numpy loop of
  ``benchmarks/reference_loop.py``, a frozen copy of the code before the compiled path).
  ``wall_s`` of the simulator times the integration loop alone.
- **compile**: in a fresh process, ``import nf_pin`` and the first ``simulate`` of each of the six
  controllers (outside the timed loop), with an empty numba cache (compilation) and with the
  cache filled (loading).
- **reproduce** (``--reproduce``): ``nf-pin reproduce`` at its defaults twice in a row with numba's
  cache in a new empty folder (``NUMBA_CACHE_DIR``), in two pairs: the first run of a pair is a fresh
  install's (every kernel compiled), the second loads what the first compiled (warm); wall time, CPU time
  and peak resident set of each (``/usr/bin/time -v``), the ratio of the best fresh wall to the best warm
  one, and whether every run wrote the same metrics.
- **GK**: Gustafson-Kessel per iteration, from a fixed initial partition, ``(T(11 iterations) -
  T(1 iteration)) / 10``; the peak extra memory of a whole call (k-means++ seeding and 3
  iterations) with tracemalloc; against N (5k, 20k, 50k; d = 14, c = 8) and d (4, 8, 14; N = 50k).

Models: ``two_link`` and ``panda`` use the T-S models saved in ``tests/data`` (identified with
``nf_model(arm, **NF_DEFAULT["identify"])``); ``ur5`` identifies its own (cached). NF gains: the
paper's on ``two_link``; ``K = 10``, ``r = 5`` on ``ur5`` and ``panda``, where the paper's
``K = (100, 80)``, ``r = 12`` make RK4 at 1 ms diverge in the first steps (docs/controller.md,
Sec. 10); the baselines: ``make_controller(name, arm, scenario=sc)`` (the arm-scaled defaults).
The tracking quality is not measured here, only the cost.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pinocchio as pin
from distributed import Client, LocalCluster

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

import reference_loop  # noqa: E402  (the frozen baseline beside this file)

from nf_pin import NFAdaptiveController, make_controller  # noqa: E402
from nf_pin.arm import Arm  # noqa: E402
from nf_pin.controllers.kernels.regressor import kinematic_tree  # noqa: E402
from nf_pin.controllers.registry import CONTROLLER_NAMES as REGISTRY_NAMES  # noqa: E402
from nf_pin.controllers.registry import CONTROLLERS  # noqa: E402
from nf_pin.fuzzy import TSModel, gustafson_kessel  # noqa: E402
from nf_pin.fuzzy.clustering import _initial_partition  # noqa: E402
from nf_pin.fuzzy.clustering.reference import reference_gustafson_kessel  # noqa: E402
from nf_pin.identification import nf_model  # noqa: E402
from nf_pin.runner import DaskExecutor, Failure, Job, run_batch  # noqa: E402
from nf_pin.simulation import paper_scenario, simulate  # noqa: E402
from nf_pin.tasks import SuiteOptions, make_suite  # noqa: E402

DATA = REPO / "tests" / "data"
ARMS = {  # arm -> (saved model or None, controller gains)
    "two_link": ("reference_nf_model.npz", {}),
    "ur5": (None, {"K": 10.0, "r": 5.0}),
    "panda": ("reference_nf_model_panda.npz", {"K": 10.0, "r": 5.0}),
}
TARGETS_US = {"two_link": 50.0, "panda": 150.0}
GK_TARGET_MS = 10.0


# --------------------------------------------------------------------------- machine
def blas_info() -> str:
    """The BLAS numpy runs and the kernel it picked (threadpoolctl), with the OPENBLAS_* settings."""
    env = ", ".join(f"{k}={v}" for k, v in sorted(os.environ.items()) if k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE",
                                                                               "OPENBLAS_NUM_THREADS"))
    try:
        import threadpoolctl  # optional: only the benchmarks read it
    except ImportError:
        kernel = "kernel unknown (pip install threadpoolctl to see it)"
    else:
        libs = [i for i in threadpoolctl.threadpool_info() if i.get("user_api") == "blas"]
        kernel = "; ".join(f"{i.get('internal_api')} {i.get('version')} kernel {i.get('architecture')}, "
                           f"{i.get('num_threads')} threads" for i in libs) or "no BLAS found"
    return kernel + (f" ({env})" if env else " (no OPENBLAS_* variables set)")


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import scipy

    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "pinocchio": pin.__version__, "numba": numba.__version__,
            "platform": platform.platform(), "loadavg_start": list(os.getloadavg()), "blas": blas_info()}


# --------------------------------------------------------------------------- closed loop
#: The controllers timed on every arm, in table order (every one on the simulator's compiled path).
#: ``nf``: the NF law of Eq. (29) on the stored model (the step Issue 6/10 pin); ``nf-default``: the
#: registry's default variant as ``nf-pin simulate --controller nf`` builds it (on two_link with the
#: Issue 12 recipe: the regressor-side gain, the block leak, the warm-up).
CONTROLLER_NAMES = ("nf", "nf-default", "nf-default+internals", "pd", "pd-gravity", "computed-torque", "slotine-li",
                    "slotine-li-composite", "rbf-nn", "dnn")
#: Rows timed with other run options than ``simulate``'s defaults: the default nf recording its two norms at every
#: step (``record_internals``; off by default, when only their values at the end are computed).
RUN_OPTIONS = {"nf-default+internals": {"record_internals": True}}
#: The rows of the NF controller itself (not baselines).
NF_ROWS = ("nf", "nf-default", "nf-default+internals")
#: The baselines Issue 10 asks to cost no more than the NF step.
BASELINES = ("pd", "pd-gravity", "computed-torque", "slotine-li")


def nf_controller(arm, scenario):
    model_file, gains = ARMS[arm.name]
    if model_file is not None:
        return NFAdaptiveController(TSModel.load(DATA / model_file), **gains)
    # identified once, then from the model cache; the law (29) terms only (the reference loop's law): a shipped
    # preset's composite term and Gamma off
    return make_controller("nf", arm, scenario=scenario, composite=False, gamma=False, **gains)


def floor_per_step(arm, steps: int) -> float:
    """4 ``pin.aba`` calls per step from Python on preallocated arrays: the cost of the dynamics."""
    model, data = arm.model, arm.data
    X = np.zeros(2 * arm.n)
    q, v = X[:arm.n], X[arm.n:]
    tau = np.ones(arm.n)
    aba = pin.aba
    t0 = time.perf_counter()
    for _ in range(steps):
        aba(model, data, q, v, tau)
        aba(model, data, q, v, tau)
        aba(model, data, q, v, tau)
        aba(model, data, q, v, tau)
    return (time.perf_counter() - t0) / steps


def dynamics_floor_per_step(arm, name: str, steps: int) -> float:
    """The Pinocchio calls a controller's step cannot avoid, from Python: 4 ABA plus, per stage,
    gravity (pd-gravity) or RNEA (computed-torque); slotine-li none on an arm of revolute and
    prismatic joints (its regressor is compiled, ``kernels/regressor.py``), two joint-torque
    regressors on any other (the Pinocchio path it falls back to)."""
    model, data = arm.model, arm.data
    data2 = model.createData()
    z = np.zeros(arm.n)
    aba = pin.aba
    regressor = [(pin.computeJointTorqueRegressor, (model, data2, z, z, z))] * 2
    sl_calls = [] if kinematic_tree(model) is not None else regressor
    calls = {"pd-gravity": [(pin.computeGeneralizedGravity, (model, data2, z))],
             "computed-torque": [(pin.rnea, (model, data2, z, z, z))],
             "slotine-li": sl_calls}.get(name, [])
    t0 = time.perf_counter()
    for _ in range(steps):
        for _ in range(4):
            aba(model, data, z, z, z)
            for fn, args in calls:
                fn(*args)
    return (time.perf_counter() - t0) / steps


def reference_per_step(sc, controller, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        *_, steps, wall = reference_loop.simulate_reference(sc, controller)
        best = min(best, wall / steps)
    return best


def closed_loop_cases(quick: bool) -> list[dict]:
    """Per arm: the floor and every controller, interleaved repeat by repeat; best of k each.

    The machine is shared: interleaving puts every case under the same load, and the minimum
    over many short repeats is the cost with the least interference.
    """
    # short runs, many repeats: on a loaded machine a 0.2 s run (a few ms of wall time) often runs
    # uninterrupted, a 1 s one rarely; the minimum over the repeats is the uninterrupted cost
    duration = 0.2
    reps, ref_reps = (15, 4) if quick else (60, 20)
    rows = []
    for arm_name in ARMS:
        arm = Arm.load(arm_name)
        sc = paper_scenario("fig2", arm, duration=duration)
        # built for the paper's 50 s run (the task window its whitened Gamma and task W(0) are fitted over, as
        # in a real run), timed on its first 0.2 s
        full = paper_scenario("fig2", arm)
        ctrls = {name: nf_controller(arm, sc) if name == "nf" else
                 make_controller("nf" if name.startswith("nf-default") else name, arm, scenario=full)
                 for name in CONTROLLER_NAMES}
        best = {name: np.inf for name in ("floor",) + CONTROLLER_NAMES}
        own = {name: np.inf for name in ("pd-gravity", "computed-torque", "slotine-li")}
        steps = int(round(duration / 1e-3))
        for name, c in ctrls.items():  # compile / load every kernel, and check the runs complete
            res = simulate(sc, c, **RUN_OPTIONS.get(name, {}))
            if res.diverged:
                raise RuntimeError(f"{name} on {arm_name}: {res.message}")
        for _ in range(reps):
            best["floor"] = min(best["floor"], floor_per_step(arm, steps))
            for name in own:
                own[name] = min(own[name], dynamics_floor_per_step(arm, name, steps))
            for name, c in ctrls.items():
                res = simulate(sc, c, **RUN_OPTIONS.get(name, {}))
                best[name] = min(best[name], res.wall_s / res.steps)
        ref = reference_per_step(sc, reference_loop.ReferenceNF(ctrls["nf"]), ref_reps)
        flo, nf = best["floor"], best["nf"]
        for name in CONTROLLER_NAMES:
            us = best[name]
            row = {"case": f"{arm_name} {name}", "arm": arm_name, "controller": name, "dof": arm.n, "steps": steps,
                   "us_per_step": us * 1e6, "floor_us": flo * 1e6, "x_floor": us / flo, "x_nf": us / nf,
                   "realtime_x": 1e-3 / us, "target_us": TARGETS_US.get(arm_name) if name == "nf" else None,
                   "reference_us": None, "speedup": None,
                   "own_floor_us": own.get(name, flo) * 1e6, "x_own_floor": us / own.get(name, flo),
                   "basis": bool(getattr(ctrls[name], "uses_basis", lambda: False)())
                   if name.startswith("nf-default") else None}
            if name == "nf":
                row.update(reference_us=ref * 1e6, speedup=ref / us)
            rows.append(row)
    return rows


_PROBE = """
import time, sys
t0 = time.perf_counter()
import nf_pin
from nf_pin import Arm, NFAdaptiveController, TSModel, make_controller, paper_scenario, simulate
t1 = time.perf_counter()
arm = Arm.load("two_link")
sc = paper_scenario("fig2", arm, duration=0.01)
extra = 0.0
for name in ("nf", "pd", "pd-gravity", "computed-torque", "slotine-li", "rbf-nn", "dnn"):
    c = NFAdaptiveController(TSModel.load(sys.argv[1])) if name == "nf" else make_controller(name, arm, scenario=sc)
    t2 = time.perf_counter()
    res = simulate(sc, c)
    extra += (time.perf_counter() - t2) - res.wall_s
print(t1 - t0, extra)
"""


def compile_case() -> dict:
    """Seconds the first ``simulate`` spends outside its timed loop: cold (empty cache) and warm."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            p = subprocess.run([sys.executable, "-c", _PROBE, str(DATA / "reference_nf_model.npz")], env=env,
                               capture_output=True, text=True, check=True, cwd=str(REPO))
            out.append([float(x) for x in p.stdout.strip().splitlines()[-1].split()])
    return {"import_cold_s": out[0][0], "cold_s": out[0][1], "import_warm_s": out[1][0], "warm_s": out[1][1]}


# --------------------------------------------------------------------------- GK
def gk_data(n: int, d: int, c: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    parts = [rng.normal(size=(n // c + (i < n % c), d)) @ rng.normal(size=(d, d)) + 3 * rng.normal(size=d)
             for i in range(c)]
    return np.concatenate(parts)


def gk_case(n: int, d: int, c: int, repeats: int) -> dict:
    """GK per iteration beside the straightforward NumPy GK (``clustering/reference.py``), same data,
    same initial partition, same run; and the peak extra memory of a whole GK call."""
    Z = gk_data(n, d, c)
    U0 = _initial_partition(None, Z, c, 2.0, 0)

    def best_of(fn, k: int) -> np.ndarray:
        """Least wall and least CPU seconds (all threads) of ``k`` calls."""
        best = np.array([np.inf, np.inf])
        for _ in range(k):
            w0, c0 = time.perf_counter(), time.process_time()
            fn()
            best = np.minimum(best, [time.perf_counter() - w0, time.process_time() - c0])
        return best

    per_iter, cpu_per_iter = (best_of(lambda: gustafson_kessel(Z, c, init=U0, max_iter=11, tol=0.0), repeats)
                              - best_of(lambda: gustafson_kessel(Z, c, init=U0, max_iter=1, tol=0.0), repeats)) / 10
    ref_reps = max(1, repeats // 2)
    ref_per_iter, ref_cpu = (best_of(lambda: reference_gustafson_kessel(Z, U0, 3, beta=1e15), ref_reps)
                             - best_of(lambda: reference_gustafson_kessel(Z, U0, 1, beta=1e15), ref_reps)) / 2
    tracemalloc.start()
    gustafson_kessel(Z, c, max_iter=3, tol=0.0, seed=0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"N": n, "d": d, "c": c, "ms_per_iter": per_iter * 1e3, "cpu_ms_per_iter": cpu_per_iter * 1e3,
            "reference_ms_per_iter": ref_per_iter * 1e3, "reference_cpu_ms_per_iter": ref_cpu * 1e3,
            "speedup": ref_per_iter / per_iter, "peak_mb": peak / 1e6,
            "peak_over_Nc": peak / (8 * n * c), "peak_over_Nd": peak / (8 * n * d)}


def gk_cases(quick: bool) -> list[dict]:
    reps = 3 if quick else 9
    grid = [(5000, 14, 8), (20000, 14, 8), (50000, 14, 8), (50000, 4, 8), (50000, 8, 8)]
    if quick:
        grid = [(5000, 14, 8), (50000, 14, 8), (50000, 4, 8)]
    return [gk_case(n, d, c, reps) for n, d, c in grid]


# --------------------------------------------------------------------------- report
def _fmt(x, spec=".1f") -> str:
    return "-" if x is None else format(x, spec)


def tables(res: dict) -> str:
    lines = [] if not res["closed_loop"] else [
             "Closed loop, fig2, RK4 dt = 1 ms, every controller on the compiled path (per step; best of "
             f"{'15' if res['quick'] else '60'} interleaved runs of 0.2 s; the controllers built for the paper's 50 s "
             "run, so that the task quantities the default nf fits, its whitened Gamma and task W(0), are a run's; "
             "nf-default in Gamma's basis where `NFAdaptiveController.uses_basis`, docs/controller.md Sec. 10; every "
             "run at `simulate`'s defaults, which compute the controller's internals (the NF weights' two norms) at "
             "the end only, but the row \"internals recorded\": `record_internals=True`, at every step):", "",
             "| arm | DOF | controller | us/step | x floor (4 ABA) | x NF | own floor us | x own floor | x real time "
             "| reference us | speed-up |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in res["closed_loop"]:
        if r["controller"] == "nf":
            lines.append(f"| {r['arm']} | {r['dof']} | floor (4 ABA) | {r['floor_us']:.1f} | 1.00 | "
                         f"{r['floor_us'] / r['us_per_step']:.2f} | - | - | - | - | - |")
        label = r["controller"].replace("+internals", ", internals recorded") + (" (Γ basis)" if r.get("basis") else "")
        lines.append(f"| {r['arm']} | {r['dof']} | {label} | {r['us_per_step']:.1f} | {r['x_floor']:.2f} "
                     f"| {r['x_nf']:.2f} | {r['own_floor_us']:.1f} | {r['x_own_floor']:.2f} | {r['realtime_x']:.0f}x "
                     f"| {_fmt(r['reference_us'])} "
                     f"| {_fmt(r['speedup'])}{'x' if r['speedup'] else ''} |")
    comp = res.get("compile")
    if comp:
        lines += ["", f"Fresh process, two_link, the six controllers once each: the first simulate() calls spend "
                  f"{comp['cold_s']:.2f} s outside their timed loops with an empty numba cache (compilation), "
                  f"{comp['warm_s']:.2f} s with the cache filled (loading); `import nf_pin` takes "
                  f"{comp['import_cold_s']:.2f} s / {comp['import_warm_s']:.2f} s (empty / filled cache)."]
    lines += [] if not res["gk"] else [
              "", "GK clustering (c = 8; per iteration, least wall time and least CPU time of all threads over k "
              "calls; target <= "
              f"{GK_TARGET_MS:g} ms at N = 50k, d = 14; reference = the straightforward NumPy GK of "
              "`nf_pin/fuzzy/clustering/reference.py` on the same data and initial partition in the same run; "
              "peak = tracemalloc peak of a whole call):", "",
              "| N | d | c | ms/iter | CPU ms/iter | reference ms/iter | reference CPU ms/iter | speed-up | peak MB "
              "| peak / (8 N c bytes) | peak / (8 N d bytes) |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in res["gk"]:
        lines.append(f"| {r['N']} | {r['d']} | {r['c']} | {r['ms_per_iter']:.1f} | {r['cpu_ms_per_iter']:.1f} "
                     f"| {r['reference_ms_per_iter']:.1f} | {r['reference_cpu_ms_per_iter']:.1f} "
                     f"| {r['speedup']:.0f}x | {r['peak_mb']:.1f} "
                     f"| {r['peak_over_Nc']:.1f} | {r['peak_over_Nd']:.1f} |")
    if res.get("league"):
        lines += league_table(res["league"])
    if res.get("reproduce"):
        lines += reproduce_table(res["reproduce"])
    lines += ["", "Targets:", ""] + [f"- {t}" for t in targets(res)]
    return "\n".join(lines)


def targets(res: dict) -> list[str]:
    """The Issue 6 targets, each with the measured value and whether it is met."""
    def mark(ok: bool) -> str:
        return "met" if ok else "NOT met"

    loops = {r["arm"]: r for r in res["closed_loop"] if r["controller"] == "nf"}
    out = []
    for arm_name in ARMS:
        rows = [r for r in res["closed_loop"] if r["arm"] == arm_name and r["controller"] in BASELINES]
        if rows:
            over = [f"{r['controller']} ({r['x_nf']:.2f}x)" for r in rows if r["x_nf"] > 1.0]
            out.append(f"{arm_name}: PD, PD + gravity, computed torque, Slotine-Li steps <= the NF step "
                       "in the same run: "
                       f"{mark(not over)}" + (f" (above: {', '.join(over)})" if over else ""))
        dnn = [r for r in res["closed_loop"] if r["arm"] == arm_name and r["controller"] == "dnn"]
        if dnn:  # Issue 17: the dynamic-NN comparator's step no slower than the NF step
            out.append(f"{arm_name}: dnn step ({dnn[0]['us_per_step']:.1f} us, {dnn[0]['x_nf']:.2f}x) <= the NF step "
                       f"in the same run: {mark(dnn[0]['x_nf'] <= 1.0)}")
    two = loops.get("two_link")
    if two:
        out.append(f"two_link NF step {two['us_per_step']:.1f} us <= 50 us: {mark(two['us_per_step'] <= 50)}; "
                   f"{two['realtime_x']:.0f}x real time >= 20x: {mark(two['realtime_x'] >= 20)}; "
                   f"{two['speedup']:.1f}x the straightforward loop >= 8x: {mark(two['speedup'] >= 8)}; "
                   f"{two['x_floor']:.2f}x the floor (4 ABA) <= 4.0x (Issue 10: 13.4 us on the Xeon whose floor "
                   f"was 3.3 us; a ratio, since the floor itself moves with the machine): "
                   f"{mark(two['x_floor'] <= 4.0)}")
    panda = loops.get("panda")
    if panda:
        out.append(f"panda NF step {panda['us_per_step']:.1f} us <= 150 us: {mark(panda['us_per_step'] <= 150)}")
    # the default nf (the registry's default variant, composite law on two_link) against the floor
    limits = {"two_link": 3.0, "panda": 4.0}
    for arm_name, limit in limits.items():
        rows = {r["controller"]: r for r in res["closed_loop"] if r["arm"] == arm_name}
        d = rows.get("nf-default")
        if d is None:
            continue
        # issue 26: every baseline of the league (slotine-li-composite, rbf-nn and dnn included)
        slower = [f"{name} ({r['us_per_step'] / d['us_per_step']:.2f}x)" for name, r in rows.items()
                  if name not in NF_ROWS and r["us_per_step"] > d["us_per_step"]]
        out.append(f"{arm_name} default nf step {d['us_per_step']:.1f} us = {d['x_floor']:.2f}x the floor (4 ABA) "
                   f"<= {limit:g}x: {mark(d['x_floor'] <= limit)}; every baseline's step <= the default nf's: "
                   f"{mark(not slower)}" + (f" (above: {', '.join(slower)})" if slower else ""))
    gk = [r for r in res["gk"] if (r["N"], r["d"], r["c"]) == (50000, 14, 8)]
    if gk:
        r = gk[0]
        out.append(f"GK N = 50k, d = 14, c = 8: {r['ms_per_iter']:.1f} ms/iteration <= {GK_TARGET_MS:g} ms: "
                   f"{mark(r['ms_per_iter'] <= GK_TARGET_MS)} ({r['speedup']:.0f}x the straightforward NumPy GK's "
                   f"{r['reference_ms_per_iter']:.0f} ms in the same run); peak {r['peak_mb']:.1f} MB = "
                   f"{r['peak_over_Nc']:.1f} x (N c doubles), not growing with N or d (table: no N d term)")
    lg = res.get("league")
    if lg:
        out.append(f"league of {lg['tasks']} test tasks x {lg['controllers']} controllers x {lg['duration_s']:g} s on "
                   f"two_link: {lg['wall_2']:.0f} s on 2 local Dask workers <= 600 s: {mark(lg['wall_2'] <= 600)}; "
                   f"{lg['speedup']:.2f}x faster than on 1 (>= 1.7x): {mark(lg['speedup'] >= 1.7)}")
    rep = res.get("reproduce")
    if rep:
        warm, fresh, k = rep["warm"], rep["fresh"], rep["pairs"]
        out.append(f"`nf-pin reproduce` (50 s, {len(REGISTRY_NAMES)} controllers x 3 scenarios, 2 jobs, warm "
                   f"compile cache, best of {k}): {warm['wall_s']:.1f} s wall <= 40 s: {mark(warm['wall_s'] <= 40)}; "
                   f"peak resident set {warm['max_rss_mb']:.0f} MB <= 600 MB: {mark(warm['max_rss_mb'] <= 600)}; "
                   f"{warm['cpu_s']:.1f} CPU s (load average {warm['load_before']:.2f} before, "
                   f"{warm['load_after']:.2f} after; other python processes at the start: {rep['other_python']})")
        out.append(f"`nf-pin reproduce` on a fresh install (empty numba cache, the kernels compiled and cached by "
                   f"this run; best of {k}): {fresh['wall_s']:.1f} s wall = {rep['ratio']:.2f}x the best warm run's "
                   f"{warm['wall_s']:.1f} s <= 2x: {mark(rep['ratio'] <= 2.0)}; the same metrics in every run: "
                   f"{mark(rep['same_metrics'])}")
    return out


def _timed_reproduce(out: Path, env: dict) -> dict:
    """Wall time, CPU time and peak resident set (the largest process: parent or worker) of
    ``nf-pin reproduce --out out`` at its defaults, through ``/usr/bin/time -v``."""
    exe = Path(sys.executable).with_name("nf-pin")
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-v", str(exe), "reproduce", "--out", str(out), "--quiet"], check=True,
                       cwd=str(REPO), capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    fields = dict(line.strip().rsplit(": ", 1) for line in p.stderr.splitlines() if ": " in line)
    return {"wall_s": wall, "load_before": load0, "load_after": os.getloadavg()[0],
            "max_rss_mb": int(fields.get("Maximum resident set size (kbytes)", 0)) / 1024,
            "cpu_s": float(fields.get("User time (seconds)", 0)) + float(fields.get("System time (seconds)", 0))}


def _without_timings(value):
    """A metrics.json's content without what differs between two runs of the same code: timings and the folder."""
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in ("wall_s", "cpu_s", "out")}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def metrics_digest(metrics: dict) -> str:
    """sha256 (first 16 hex digits) of a metrics.json's content without its timings (:func:`_without_timings`)."""
    return hashlib.sha256(json.dumps(_without_timings(metrics), sort_keys=True).encode()).hexdigest()[:16]


#: Pairs of (fresh, warm) ``nf-pin reproduce`` runs; each kind's time is the best of its runs, as every timing here.
REPRODUCE_PAIRS = 2


def reproduce_case(pairs: int = REPRODUCE_PAIRS) -> dict:
    """``nf-pin reproduce`` at its defaults twice in a row, numba's cache in a new empty folder
    (``NUMBA_CACHE_DIR``), ``pairs`` times: ``fresh``, the first run on the empty cache (a fresh install: every
    kernel compiled and saved), then ``warm``, the same command loading those kernels; each timed by
    :func:`_timed_reproduce`. ``runs``: every run in order; ``fresh`` and ``warm``: the run of least wall time of
    each kind, with the largest peak resident set of that kind's runs (the machine's speed varies between runs by
    10-35 %, so one pair's ratio is noisy: best of k, as every timing here). ``ratio`` = best fresh wall / best
    warm wall; ``same_metrics``: every run's metrics.json is equal to the others' but for the timings;
    ``metrics_digest``: a hash of the last warm run's (the timings aside), to compare the results of two versions
    of the code run apart."""
    others = subprocess.run(["pgrep", "-c", "python"], capture_output=True, text=True).stdout.strip()
    out: dict = {"other_python": max(0, int(others or 1) - 1), "pairs": pairs, "runs": []}
    metrics = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(pairs):
            env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / f"numba-cache-{k}"))
            for kind in ("fresh", "warm"):
                folder = Path(tmp) / f"{kind}-{k}"
                out["runs"].append({"kind": kind, "pair": k, **_timed_reproduce(folder, env)})
                metrics.append(json.loads((folder / "metrics.json").read_text()))
    out["same_metrics"] = all(_without_timings(m) == _without_timings(metrics[0]) for m in metrics[1:])
    out["metrics_digest"] = metrics_digest(metrics[-1])
    for kind in ("fresh", "warm"):
        runs = [r for r in out["runs"] if r["kind"] == kind]
        out[kind] = dict(min(runs, key=lambda r: r["wall_s"]), max_rss_mb=max(r["max_rss_mb"] for r in runs))
    out["ratio"] = out["fresh"]["wall_s"] / out["warm"]["wall_s"]
    return out


def reproduce_table(rep: dict) -> list[str]:
    return ["", "`nf-pin reproduce --out DIR` at its defaults, twice in a row with numba's cache in a new empty "
            "folder (`NUMBA_CACHE_DIR`), in " + str(rep["pairs"]) + " pairs: fresh = the first run of a pair (a "
            "fresh install: every kernel compiled and cached, the NF kernels by the identification tasks, one per "
            "worker, while the other runs go on), warm = the second (every kernel loaded):", "",
            "| run | wall s | CPU s | peak RSS MB | load average before |", "| --- | --- | --- | --- | --- |"] + [
            f"| {r['kind']} {r['pair'] + 1} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['max_rss_mb']:.0f} "
            f"| {r['load_before']:.2f} |" for r in rep["runs"]] + [
            "", f"Best fresh / best warm wall: {rep['fresh']['wall_s']:.1f} / {rep['warm']['wall_s']:.1f} s = "
            f"{rep['ratio']:.2f}x; the runs' metrics.json "
            f"{'are equal' if rep['same_metrics'] else 'DIFFER'} (timings aside; digest {rep['metrics_digest']})."]


# --------------------------------------------------------------------------- league
#: The league's controllers: the leagues' judged rows and PD + gravity (8).
LEAGUE_CONTROLLERS = ("nf", "nf-identified", "pd", "pd-gravity", "slotine-li", "slotine-li-composite", "rbf-nn",
                      "dnn")
LEAGUE_SECONDS = 50.0
#: The league's tasks: the two-link arm's test split, as `experiments/leagues.py judge` draws it.
LEAGUE_TASKS, LEAGUE_SEED = 50, 1


def league_jobs(model_paths: dict, duration: float, n_tasks: int = LEAGUE_TASKS) -> list:
    """The league's jobs on two_link: each of ``n_tasks`` test tasks (``nf-pin tasks two_link --split test --n N
    --seed 1``) x each of :data:`LEAGUE_CONTROLLERS`, each run ``duration`` s."""
    arm = Arm.load("two_link")
    tasks = make_suite(arm, "test", n_tasks, LEAGUE_SEED, options=SuiteOptions(duration=duration))
    return [Job(arm="two_link", scenario=t.name, controller=c, duration=duration, model=model_paths.get(c),
                task=t.to_dict()) for t in tasks for c in LEAGUE_CONTROLLERS]


def league_case(duration: float = LEAGUE_SECONDS, n_tasks: int = LEAGUE_TASKS) -> dict:
    """Wall time of the league on 1 and on 2 local Dask workers (one single-threaded worker process
    per core), through the batch runner, and the ratio. The T-S models are identified (or read from
    the model cache) once, before the clock starts; each cluster is started and warmed (every
    worker imports nf-pin and loads the compiled kernels from the cache) before it is timed."""
    arm = Arm.load("two_link")
    out: dict = {"duration_s": duration, "load_start": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        model_paths = {}
        for c in LEAGUE_CONTROLLERS:
            spec = CONTROLLERS[c]
            if spec.needs_model:
                path = Path(tmp) / f"model_{c}.npz"
                nf_model(arm, **(spec.variant or {})["identify"]).save(path)
                model_paths[c] = str(path)
        jobs = league_jobs(model_paths, duration, n_tasks)
        warm = league_jobs(model_paths, 0.01, 1)
        out.update(tasks=n_tasks, controllers=len(LEAGUE_CONTROLLERS), jobs=len(jobs))
        for workers in (1, 2):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                              worker_dashboard_address=None) as cluster, Client(cluster) as client:
                ex = DaskExecutor(client)
                run_batch([(j,) for j in warm * workers], executor=ex)  # imports and kernel loading, untimed
                t0 = time.perf_counter()
                outcomes = run_batch([(j,) for j in jobs], executor=ex)
                wall = time.perf_counter() - t0
            failed = [str(o) for o in outcomes if isinstance(o, Failure)]
            if failed:
                raise RuntimeError(f"league on {workers} worker(s): {len(failed)} job(s) failed: {failed[0]}")
            out[f"wall_{workers}"] = wall
            out[f"cpu_{workers}"] = float(sum(o.cpu_s for o in outcomes))
    out["speedup"] = out["wall_1"] / out["wall_2"]
    out["load_end"] = os.getloadavg()[0]
    return out


def league_table(lg: dict) -> list[str]:
    return ["", f"League on two_link ({lg['tasks']} test tasks (`nf-pin tasks two_link --split test --n {lg['tasks']} "
            f"--seed {LEAGUE_SEED}`) x {lg['controllers']} controllers ({', '.join(LEAGUE_CONTROLLERS)}) x "
            f"{lg['duration_s']:g} s = {lg['jobs']} runs, through the batch runner on a local Dask cluster of "
            "single-threaded worker processes):", "",
            "| workers | wall s | CPU s of the runs | speed-up |", "| --- | --- | --- | --- |",
            f"| 1 | {lg['wall_1']:.1f} | {lg['cpu_1']:.1f} | 1.00 |",
            f"| 2 | {lg['wall_2']:.1f} | {lg['cpu_2']:.1f} | {lg['speedup']:.2f} |",
            "", f"Load average (1 min) {lg['load_start']:.2f} at the start, {lg['load_end']:.2f} at the end."]


def write_markdown(path: Path, res: dict, command: str) -> None:
    m = res["machine"]
    text = "\n".join([
        "# nf-pin benchmarks", "",
        f"Command: `{command}` ({'quick' if res['quick'] else 'full'} run, {res['wall_s']:.0f} s).", "",
        f"Machine: {m['nproc']} CPU(s), {m['cpu']}; {m['platform']}; Python {m['python']}, numpy {m['numpy']}, "
        f"scipy {m['scipy']}, pinocchio {m['pinocchio']}, numba {m['numba']}. Load average (1, 5, 15 min) "
        f"at the start {tuple(round(x, 2) for x in m['loadavg_start'])}, at the end "
        f"{tuple(round(x, 2) for x in m['loadavg_end'])}. BLAS: {m['blas']}.", "",
        "Floor = 4 `pin.aba` calls per step from Python, nothing else; own floor = the Pinocchio calls the "
        "controller's step cannot avoid, from Python (4 ABA, plus 4 gravity for pd-gravity, 4 RNEA for "
        "computed-torque; for slotine-li the 4 ABA alone: its joint-torque regressor is compiled, "
        "`nf_pin/controllers/kernels/regressor.py`, and the whole law is one compiled call per stage; on a "
        "model with other joints than revolute and prismatic ones it falls back to 8 Pinocchio regressor "
        "calls per step); reference = the straightforward numpy "
        "loop of `benchmarks/reference_loop.py` (the code before the compiled path), measured in the same run; "
        "speed-up = reference / library; x floor = library / floor. ur5 and panda: `K = 10`, `r = 5` (the "
        "paper's gains make RK4 at 1 ms diverge on their light wrist joints).", "",
        tables(res), ""])
    path.write_text(text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a < 1 minute version (fewer repeats, shorter runs)")
    ap.add_argument("--json", action="store_true", help="also print the results as JSON")
    ap.add_argument("--reproduce", action="store_true",
                    help="also time `nf-pin reproduce` at its defaults, on an empty numba cache then warm, "
                         "two pairs (about 2.5 minutes)")
    ap.add_argument("--league", action="store_true",
                    help="also time a small league (3 tasks x every controller x 50 s on two_link) on 1 and 2 "
                         "local Dask workers (a few minutes)")
    ap.add_argument("--league-tasks", type=int, default=LEAGUE_TASKS,
                    help=f"test tasks of the league (default {LEAGUE_TASKS})")
    ap.add_argument("--league-seconds", type=float, default=LEAGUE_SECONDS,
                    help=f"simulated seconds per league run (default {LEAGUE_SECONDS:g})")
    ap.add_argument("--only", choices=("closed-loop", "gk", "league", "reproduce"), default=None,
                    help="run only this case (no results.md unless --out is given)")
    ap.add_argument("--out", type=Path, default=None,
                    help="markdown report (default benchmarks/results.md for a full run, none for --quick)")
    args = ap.parse_args(argv)
    command = " ".join([".venv/bin/python", "benchmarks/run.py"] + (argv if argv is not None else sys.argv[1:]))
    t0 = time.perf_counter()
    res = {"quick": args.quick, "machine": machine()}
    only = args.only
    res["closed_loop"] = closed_loop_cases(args.quick) if only in (None, "closed-loop") else []
    res["compile"] = None if (args.quick or only) else compile_case()
    res["gk"] = gk_cases(args.quick) if only in (None, "gk") else []
    res["league"] = (league_case(args.league_seconds, args.league_tasks) if (args.league or only == "league")
                     else None)
    res["reproduce"] = reproduce_case() if (args.reproduce or only == "reproduce") else None
    res["machine"]["loadavg_end"] = list(os.getloadavg())
    res["wall_s"] = time.perf_counter() - t0
    m = res["machine"]
    print(f"{m['nproc']} CPU(s), {m['cpu']}; Python {m['python']}, numpy {m['numpy']}, pinocchio {m['pinocchio']}, "
          f"numba {m['numba']}; load average {tuple(round(x, 2) for x in m['loadavg_start'])} -> "
          f"{tuple(round(x, 2) for x in m['loadavg_end'])}")
    print(f"BLAS: {m['blas']}")
    print(tables(res))
    out = args.out if args.out is not None else (None if (args.quick or only) else HERE / "results.md")
    if out is not None:
        write_markdown(out, res, command)
        print(f"\nwritten to {out}")
    if args.json:
        print(json.dumps(res, indent=2))
    if res["reproduce"] and not res["reproduce"]["same_metrics"]:  # compiled and cached kernels disagree
        print("the fresh and the warm `nf-pin reproduce` wrote different metrics", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
