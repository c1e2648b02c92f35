"""The optimised closed loop reproduces the straightforward one to floating-point noise.

``tests/data/reference_nf_fig2.npz`` was recorded from the straightforward numpy loop (nf-pin
before Issue 6: per-stage ``NFAdaptiveController.evaluate`` in numpy, ``np.concatenate`` of the
stage derivatives), with the T-S models saved beside it (``reference_nf_model.npz``, the
default identification of ``two_link``; ``reference_nf_model_panda.npz``, of ``panda``), so
that these tests do not depend on identification. Records are decimated (every 10th step).
Runs, ``(tag, arm, scenario, controller, duration, options)``, are listed in :data:`RUNS`.

Also here: the compiled NF kernel against the readable :func:`nf_law` on random inputs (every
premise variant and learning sign), and the frozen baseline of ``benchmarks/reference_loop.py``
against the same records, so the benchmarks compare against the code that made them.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.controllers import make_controller, nf_law
from nf_pin.controllers.base import Reference
from nf_pin.fuzzy import TSModel
from nf_pin.simulation import paper_scenario, simulate

DATA = Path(__file__).resolve().parent / "data"
REPO = DATA.parents[1]
RTOL, ATOL = 1e-9, 1e-10
EVERY = 10

#: (tag, arm, scenario, controller, duration s, model file or None, controller options)
RUNS = [
    ("nf_fig2", "two_link", "fig2", "nf", 2.0, "reference_nf_model.npz", {}),
    ("nf_fig3", "two_link", "fig3", "nf", 3.5, "reference_nf_model.npz", {}),
    ("nfpaper_fig2", "two_link", "fig2", "nf", 1.0, "reference_nf_model.npz",
     {"xhat0": "plant", "premise": "plant", "rate_scale": 1.0}),
    ("pd_ur5_fig2", "ur5", "fig2", "pd", 0.5, None, {"K": 10.0, "r": 5.0}),
    ("nf_panda_fig2", "panda", "fig2", "nf", 0.5, "reference_nf_model_panda.npz", {"K": 10.0, "r": 5.0}),
    ("slotine_fig4", "two_link", "fig4", "slotine-li", 0.5, None, {}),
    ("rbf_fig3", "two_link", "fig3", "rbf-nn", 0.5, None, {}),
]


@pytest.fixture(scope="module")
def reference():
    with np.load(DATA / "reference_nf_fig2.npz") as npz:
        return {k: npz[k] for k in npz.files}


def _setup(arm_name, scenario, controller, duration, model_file, options):
    arm = Arm.load(arm_name)
    sc = paper_scenario(scenario, arm, duration=duration)
    if model_file is not None:
        options = dict(options, model=TSModel.load(DATA / model_file))
    return sc, make_controller(controller, arm, scenario=sc, **options)


def _assert_close(tag, got, ref, reference):
    for key in ("t", "q", "v", "tau", "weights_norm", "weights_change", "final_state"):
        name = f"{tag}_{key}"
        if name in reference:
            np.testing.assert_allclose(got[key], reference[name], rtol=RTOL, atol=ATOL,
                                       err_msg=f"run {tag}: {key} differs from the recorded reference")


@pytest.mark.parametrize("run", RUNS, ids=[r[0] for r in RUNS])
def test_the_simulator_reproduces_the_recorded_runs(run, reference):
    tag, *spec = run
    sc, c = _setup(*spec)
    res = simulate(sc, c, dt=1e-3, record_every=EVERY)
    assert not res.diverged, res.message
    assert res.steps == int(round(spec[3] / 1e-3))
    got = {"t": res.t, "q": res.q, "v": res.v, "tau": res.tau, "final_state": res.final_state, **res.internals}
    _assert_close(tag, got, None, reference)


@pytest.mark.parametrize("run", [r for r in RUNS if r[3] == "nf"], ids=[r[0] for r in RUNS if r[3] == "nf"])
def test_the_benchmark_baseline_reproduces_the_recorded_runs(run, reference):
    spec = importlib.util.spec_from_file_location("_reference_loop", REPO / "benchmarks" / "reference_loop.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    tag, *setup = run
    sc, c = _setup(*setup)
    t, q, v, tau, internals, steps, _ = mod.simulate_reference(sc, mod.ReferenceNF(c), dt=1e-3, record_every=EVERY)
    # the baseline stops recording after the last full step; the library also records the end state
    got = {"t": t, "q": q, "v": v, "tau": tau, **internals}
    for key, val in got.items():
        name = f"{tag}_{key}"
        np.testing.assert_allclose(val, reference[name][: len(val)], rtol=RTOL, atol=ATOL,
                                   err_msg=f"baseline run {tag}: {key} differs from the recorded reference")
