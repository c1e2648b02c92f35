"""The optimised closed loop reproduces the straightforward one to floating-point noise.

``tests/data/reference_nf_fig2.npz`` was recorded with the straightforward numpy loop (the
simulator and ``NFAdaptiveController.evaluate`` of commit f51a1ba: per-stage numpy NF law,
``np.concatenate`` of the stage derivatives), before any optimisation, from controllers made by
``make_controller`` with explicit gains and the T-S models saved beside it
(``reference_nf_model.npz``: ``nf_model(two_link, **NF_DEFAULT["identify"])``;
``reference_nf_model_panda.npz``: the same on ``panda``), so that these tests do not depend on
identification. Records are decimated (every 10th step). ``nfdefault_fig3`` (the default variant
of Issue 12, with the accuracy options) was added later, recorded through ``Controller.evaluate``;
its resolved settings (the task-nominal ``W(0)``, the whitened ``Gamma``, the leak) are stored
beside it (``reference_nfdefault_settings.npz``): ``W(0)`` is an ill-conditioned least-squares fit
whose last digits depend on the CPU's BLAS kernels (1.9e-7 relative between an Intel Xeon and an AMD
EPYC, invisible in ``q`` but not in the recorded weights), and these tests pin the simulator and
the law, not LAPACK's rounding (re-recorded so on 2026-12-18).
The runs are :data:`RUNS`; the NF ones
cover both premises, both ``x-hat(0)`` choices, the paper's rates, a disturbance (fig3) and a
7-joint arm; the baselines (PD, Slotine-Li, RBF-NN, recorded through ``Controller.evaluate``) now run
compiled too (``Controller.kernel``), so these records pin both.

Also here: the divergence stop of the compiled path against the ``evaluate`` path, and the
frozen baseline of ``benchmarks/reference_loop.py`` against the same records (the benchmarks
compare against the code that made them).
"""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.controllers import (
    NFAdaptiveController,
    PDController,
    RBFNNController,
    SlotineLiController,
)
from nf_pin.controllers.nf_accuracy import accuracy_settings
from nf_pin.controllers.trajectory import paper_initial_state
from nf_pin.fuzzy import TSModel
from nf_pin.simulation import paper_scenario, simulate

from conftest import Evaluated

DATA = Path(__file__).resolve().parent / "data"
REPO = DATA.parents[1]
RTOL, ATOL = 1e-9, 1e-10
EVERY = 10

#: The settings of ``make_controller("nf", ...)`` when the references were recorded
#: (``NF_DEFAULT["controller"]``), spelled out so that the factory's defaults may evolve.
NF_SETTINGS = {"rate_scale": 0.1, "xhat0": "desired", "premise": "nf", "bias0": "model"}

#: The scalar settings of the Issue 12 recipe when ``nfdefault_fig3`` was recorded (its arrays are in
#: ``reference_nfdefault_settings.npz``), spelled out so that the registry's default may evolve.
NFDEFAULT_RECIPE = {"sigma": 3e-3, "rate_factors": (1.0, 10.0), "warmup": (5.0, 0.01)}

#: (tag, arm, scenario, controller, duration s, model file or None, controller options). The
#: controllers are built from their classes with explicit gains (the factory's per-arm defaults
#: may change; these runs pin the simulator and the controllers' arithmetic).
RUNS = [
    ("nf_fig2", "two_link", "fig2", "nf", 2.0, "reference_nf_model.npz", {}),
    ("nf_fig3", "two_link", "fig3", "nf", 3.5, "reference_nf_model.npz", {}),
    # x-hat(0) = x(0), premise = the plant's state, the paper's rates (37)
    ("nfpaper_fig2", "two_link", "fig2", "nf", 1.0, "reference_nf_model.npz",
     {"xhat0": "plant", "premise": "plant", "rate_scale": 1.0}),
    ("pd_ur5_fig2", "ur5", "fig2", "pd", 0.5, None, {"K": 10.0, "r": 5.0}),
    ("nf_panda_fig2", "panda", "fig2", "nf", 0.5, "reference_nf_model_panda.npz", {"K": 10.0, "r": 5.0}),
    ("slotine_fig4", "two_link", "fig4", "slotine-li", 0.5, None, {}),
    ("rbf_fig3", "two_link", "fig3", "rbf-nn", 0.5, None, {}),
    # the default variant since Issue 12: NF_SETTINGS plus the accuracy options (Gamma, Sigma, warm-up,
    # task-nominal W(0)); recorded through the evaluate path (readable nf_law) when they were added
    ("nfdefault_fig3", "two_link", "fig3", "nf-default", 3.5, "reference_nf_model.npz", {}),
]


@pytest.fixture(scope="module")
def reference():
    with np.load(DATA / "reference_nf_fig2.npz") as npz:
        return {k: npz[k] for k in npz.files}


def _setup(arm_name, scenario, controller, duration, model_file, options):
    arm = Arm.load(arm_name)
    sc = paper_scenario(scenario, arm, duration=duration)
    if arm_name != "two_link":  # recorded before the velocity-limit scaling: amplitude min(0.5, span / 8)
        lo, hi = arm.position_limits
        trajectory = dataclasses.replace(sc.trajectory, amplitude=np.minimum(0.5, 0.125 * (hi - lo)))
        q0, v0 = paper_initial_state(arm, trajectory)
        sc = dataclasses.replace(sc, trajectory=trajectory, q0=q0, v0=v0)
    if controller == "nf":
        ctrl = NFAdaptiveController(TSModel.load(DATA / model_file), **{**NF_SETTINGS, **options})
    elif controller == "nf-default":
        model = TSModel.load(DATA / model_file)
        with np.load(DATA / "reference_nfdefault_settings.npz") as npz:  # the recipe's arrays, as recorded
            arrays = {k: npz[k] for k in npz.files}
        ctrl = NFAdaptiveController(model, **{**NF_SETTINGS, **NFDEFAULT_RECIPE, **arrays, **options})
    elif controller == "pd":
        ctrl = PDController(arm.n, **options)
    elif controller == "slotine-li":
        ctrl = SlotineLiController(arm, **options)
    else:
        ctrl = RBFNNController(arm, trajectory=sc.trajectory, **options)
    return sc, ctrl


def _assert_close(tag, got, reference, what="run"):
    for key, val in got.items():
        name = f"{tag}_{key}"
        assert name in reference, f"no recorded {key} for {tag}"
        ref = reference[name][: len(val)] if key != "final_state" else reference[name]
        np.testing.assert_allclose(val, ref, rtol=RTOL, atol=ATOL,
                                   err_msg=f"{what} {tag}: {key} differs from the recorded reference")


@pytest.mark.parametrize("run", RUNS, ids=[r[0] for r in RUNS])
def test_the_simulator_reproduces_the_recorded_runs(run, reference):
    tag, *spec = run
    sc, c = _setup(*spec)
    res = simulate(sc, c, dt=1e-3, record_every=EVERY, record_internals=True)
    assert not res.diverged, res.message
    assert res.steps == int(round(spec[3] / 1e-3))
    assert len(res.t) == len(reference[f"{tag}_t"])
    got = {"t": res.t, "q": res.q, "v": res.v, "tau": res.tau, "final_state": res.final_state, **res.internals}
    _assert_close(tag, got, reference)


# the first NF run checks the benchmark's baseline loop in the fast tier, the others are slow
@pytest.mark.parametrize("run", [pytest.param(r, marks=() if i == 0 else pytest.mark.slow, id=r[0])
                                 for i, r in enumerate(r for r in RUNS if r[3] == "nf")])
def test_the_benchmark_baseline_reproduces_the_recorded_runs(run, reference):
    spec = importlib.util.spec_from_file_location("_reference_loop", REPO / "benchmarks" / "reference_loop.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    tag, *setup = run
    sc, c = _setup(*setup)
    t, q, v, tau, internals, steps, _ = mod.simulate_reference(sc, mod.ReferenceNF(c), dt=1e-3, record_every=EVERY)
    # the baseline stops recording after the last full step; the library also records the end state
    assert steps == int(round(setup[3] / 1e-3))
    _assert_close(tag, {"t": t, "q": q, "v": v, "tau": tau, **internals}, reference, "baseline run")


# ------------------------------------------------------------------ the compiled path vs the evaluate path
# (the compiled laws against the readable ones, law by law: tests/test_kernels.py)
@pytest.mark.parametrize("K", [1e4, 3e4])
def test_the_compiled_path_stops_a_diverging_run_as_the_evaluate_path_does(K):
    arm = Arm.load("two_link")
    sc = paper_scenario("fig2", arm, duration=1.0)
    c = NFAdaptiveController(TSModel.load(DATA / "reference_nf_model.npz"), K=K)
    fast, slow = simulate(sc, c, refine=1), simulate(sc, Evaluated(c), refine=1)  # the stop at 1 ms, not a second run
    assert fast.diverged and slow.diverged and fast.steps == slow.steps < 10
    assert fast.message == slow.message and "velocity bound" in fast.message
    np.testing.assert_allclose(fast.q, slow.q, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(fast.final_state, slow.final_state, rtol=1e-9)


def test_the_evaluate_path_reproduces_the_recorded_nf_run(reference):
    tag, *spec = RUNS[0]
    sc, c = _setup(*spec)
    res = simulate(sc, Evaluated(c), dt=1e-3, record_every=EVERY, record_internals=True)
    got = {"t": res.t, "q": res.q, "v": res.v, "tau": res.tau, "final_state": res.final_state, **res.internals}
    _assert_close(tag, got, reference, "evaluate-path run")


def test_the_stored_recipe_arrays_are_what_accuracy_settings_computes():
    """The arrays nfdefault_fig3 runs on are the recipe's, to the CPU-dependent rounding of its
    ill-conditioned fits (relative 1e-5 is far above it, far below any change of the recipe)."""
    arm = Arm.load("two_link")
    sc = paper_scenario("fig3", arm, duration=3.5)
    model = TSModel.load(DATA / "reference_nf_model.npz")
    recipe = {"initial_weights": "task-nominal", "task_ridge": 1e-6, "gamma": "whiten", "gamma_eps": 1e-3,
              "gamma_bias": 30.0, "leak": (1.0, 0.3, 1e-3)}
    settings = accuracy_settings(model, arm, sc.trajectory, {**NF_SETTINGS, **NFDEFAULT_RECIPE, **recipe})
    with np.load(DATA / "reference_nfdefault_settings.npz") as npz:
        for key in npz.files:
            scale = np.abs(npz[key]).max()
            np.testing.assert_allclose(settings[key], npz[key], rtol=1e-5, atol=1e-5 * scale, err_msg=key)
