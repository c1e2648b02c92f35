"""``simulate()`` to the last digits: runs pinned against records of the simulator before its rewrite.

``tests/data/simulate_pins.npz`` holds the runs of :data:`RUNS` as the simulator computed them at
commit 96758d6 (two plant paths: the compiled-kernel stages and the ``evaluate`` stages, each with
its own copy of the noise, hold, saturation and friction code), recorded with
``python tests/test_simulate_pins.py --record``. The simulator now has one stage for every
controller kind; these tests hold it to those numbers at rtol 1e-12 (the arithmetic is the same
operations in the same order, so the runs agree to the bit on one machine; NF's compiled law, compiled for
each CPU, at 1e-10 and NF through ``evaluate``, the readable law, at 1e-9: :data:`RTOL_OF`).

The runs cover each way a controller reaches the simulator: a compiled law without Pinocchio
calls (PD), a compiled law with them (Slotine-Li's regressor; NF's default variant on the two-link
arm, with its internals and recorded state), a torque kernel (computed torque: the torque is one
RNEA call) and ``Controller.evaluate`` (:class:`conftest.Evaluated`). Each runs on the paper's
plant and on the realistic one: measurement noise, sampled control held over 2 ms, actuator
saturation below what fig4 asks, viscous + Coulomb friction.

The NF runs (``nf_fig3``, ``nf_fig4_real``, ``nf_fig4_real_eval``) hold the default ``nf`` as it resolves on the
two-link arm now (the shipped preset nf-two_link): they were
recorded again when the default changed, with every other run of the file bit-identical to its record; the two
realistic ones again when the composite term's torque filter took the applied (saturated) torque instead of the
command (``q`` over their first second unchanged: the term's onset is later; its filter states changed), and
again when the preset took the composite term's gradient form (``composite.memory = 0``, confirmed on the
50-task train split: ``experiments/leagues.py confirm``), every other run bit-identical; and again when the task
fit of ``W(0)`` floored its columns' RMS (``[settings.initial_weights] floor``: over these runs' 1 s and 0.3 s
windows 1 and 8 columns are under it, where the paper's 50 s runs have none), every other run bit-identical; and
again when the compiled law ran the two-link arm's weights in Gamma's basis (``NFAdaptiveController.uses_basis``
from 2 joints: ``q`` 1e-15, ``tau`` 1.7e-12 of its largest from the previous record; the evaluate run unchanged).
The NF controller is built by :func:`nf_pin.runner.make_controller` on the stored T-S model
(``reference_nf_model.npz``), so the run does not depend on identification; its task-fitted
``W(0)`` and its whitened ``Gamma`` are fits whose last digits depend on the CPU's BLAS kernels (see
``tests/test_speed_reference.py``; measured 2026-12-25 on an AMD EPYC without AVX-512 against the record: ``W(0)``
4.5e-9 of its largest entry apart, ``q`` 5e-16, ``tau`` 2.7e-12, past rtol 1e-12), so the record stores the two
arrays of each NF run beside it (``TAG:fit/initial_weights``, ``TAG:fit/gamma``) and the run is built with them
(:func:`_pinned_fit`: the resolver's other choices as they are, these two arrays the recorded ones): the pins hold
the simulator and the law, not LAPACK's rounding. The NF runs were recorded so on 2026-12-25.
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.controllers import nf_accuracy
from nf_pin.fuzzy import TSModel
from nf_pin.runner import make_controller
from nf_pin.simulation import PlantSettings, paper_scenario, simulate, simulator

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import Evaluated  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"
PINS = DATA / "simulate_pins.npz"
RTOL = 1e-12
#: NF through ``evaluate`` runs the readable law, the reference the compiled law is tested against,
#: not a production path: its rounding may change with the law's own code (a vectorised rewrite),
#: so its run is held at the tolerance of tests/test_speed_reference.py (the simulator's share of it is
#: pinned to rtol 1e-12 by the PD and Slotine-Li runs through ``evaluate``).
#:
#: The compiled NF law is compiled for the CPU it runs on with fastmath (numba's ``cache`` keys on it): LLVM may
#: reassociate its sums by the vector width (AVX2, AVX-512) and contract multiply-adds, so its runs agree to the
#: bit on one machine and to the last digits across machines, through 10 s of adaptation: measured 2026-12-25, an
#: Intel Xeon with AVX-512 against the record of an AMD EPYC without it, ``final_state`` 5e-12, the recorded
#: states 1.8e-12, ``q`` and ``tau`` below 1e-12 of their largest entries; the two runs are held at 1e-10 (every
#: baseline at 1e-12, bit-identical on both machines).
RTOL_NF_COMPILED = 1e-10
RTOL_OF = {"nf_fig4_real_eval": 1e-9, "nf_fig3": RTOL_NF_COMPILED, "nf_fig4_real": RTOL_NF_COMPILED}
#: the stored model predates the arm fingerprint; it is the model, not the check, these runs need
pytestmark = pytest.mark.filterwarnings("ignore:the T-S model has no arm fingerprint")
EVERY = 25

#: The realistic plant of the pinned runs: saturation below fig4's peak torques, noise, friction.
REALISTIC = PlantSettings(torque_limit=(300.0, 120.0), noise=2e-3, noise_seed=7, friction_viscous=(0.5, 0.3),
                          friction_coulomb=(1.0, 0.5))
#: Sampled control of the realistic runs (s): the torque and z' held over two RK4 steps.
HOLD = 2e-3

#: One option of the realistic plant at a time (PlantSettings' fields, or ``control_period``).
ALONE = {"noise": PlantSettings(noise=2e-3, noise_seed=3), "limit": PlantSettings(torque_limit=(300.0, 120.0)),
         "friction": PlantSettings(friction_viscous=0.5, friction_coulomb=1.0), "hold": PlantSettings()}

#: (tag, controller, scenario, duration s, plant: True the realistic one, False the paper's, or a key of
#: ALONE; through evaluate; record the controller state)
RUNS = [
    ("pd_fig2", "pd", "fig2", 1.0, False, False, False),
    ("pd_fig4_real", "pd", "fig4", 1.0, True, False, False),
    ("pd_fig4_real_eval", "pd", "fig4", 1.0, True, True, False),
    ("sl_fig3", "slotine-li", "fig3", 1.0, False, False, False),
    ("sl_fig4_real", "slotine-li", "fig4", 1.0, True, False, False),
    ("sl_fig4_real_eval", "slotine-li", "fig4", 0.5, True, True, True),
    ("ct_fig2", "computed-torque", "fig2", 0.5, False, False, False),
    ("ct_fig3", "computed-torque", "fig3", 0.5, False, False, False),
    ("ct_fig3_real", "computed-torque", "fig3", 0.5, True, False, False),
    ("pd_fig3_hold", "pd", "fig3", 0.5, "hold", False, False),
    ("pd_fig4_limit_eval", "pd", "fig4", 0.5, "limit", True, False),
    ("sl_fig2_noise", "slotine-li", "fig2", 0.5, "noise", False, False),
    ("sl_fig2_noise_eval", "slotine-li", "fig2", 0.5, "noise", True, False),
    ("ct_fig2_friction", "computed-torque", "fig2", 0.5, "friction", False, False),
    ("pd_fig2_friction", "pd", "fig2", 0.5, "friction", False, False),
    ("nf_fig3", "nf", "fig3", 1.0, False, False, False),
    ("nf_fig4_real", "nf", "fig4", 1.0, True, False, True),
    ("nf_fig4_real_eval", "nf", "fig4", 0.3, True, True, False),
]


#: The arrays of an NF run's settings that are BLAS-dependent fits (nf_accuracy.accuracy_settings' keys).
FIT_KEYS = ("initial_weights", "gamma")


@contextlib.contextmanager
def _pinned_fit(fit: dict | None, used: dict):
    """While open, :func:`nf_accuracy.accuracy_settings` resolves as it does, then (``fit`` given) its
    :data:`FIT_KEYS` arrays are replaced by ``fit``'s (same shapes); what it finally returns is kept in ``used``."""
    real = nf_accuracy.accuracy_settings

    def pinned(*args, **kwargs):
        out = real(*args, **kwargs)
        for key in FIT_KEYS:
            if out.get(key) is None:
                continue
            if fit is not None:
                assert np.shape(out[key]) == fit[key].shape, f"{key}: {np.shape(out[key])}, recorded {fit[key].shape}"
                out[key] = fit[key].copy()
            used[key] = np.array(out[key], dtype=float)
        return out

    nf_accuracy.accuracy_settings = pinned
    try:
        yield
    finally:
        nf_accuracy.accuracy_settings = real


def _run(tag, name, scenario, duration, realistic, evaluated, record_state, fit=None, used=None):
    """Run ``tag`` of :data:`RUNS`: its arrays by name. An NF run is built with ``fit``'s arrays (:func:`_pinned_fit`;
    None: this machine's own), the ones it used written into ``used``."""
    arm = Arm.load("two_link")
    sc = paper_scenario(scenario, arm, duration=duration)
    model = TSModel.load(DATA / "reference_nf_model.npz") if name == "nf" else None
    with _pinned_fit(fit, {} if used is None else used):
        ctrl = make_controller(name, arm, scenario=sc, model=model)
    if evaluated:
        ctrl = Evaluated(ctrl)
    options: dict = {}
    if realistic is True:
        sc, options = REALISTIC.apply(sc)
        options["control_period"] = HOLD
    elif realistic:
        sc, options = ALONE[realistic].apply(sc)
        if realistic == "hold":
            options["control_period"] = HOLD
    res = simulate(sc, ctrl, dt=1e-3, record_every=EVERY, record_controller_state=record_state,
                   record_internals=True, **options)
    out = {"t": res.t, "q": res.q, "v": res.v, "tau": res.tau, "final_state": res.final_state,
           "steps": np.array([res.steps]), "diverged": np.array([res.diverged])}
    out.update({f"internal_{k}": v for k, v in res.internals.items()})
    if res.controller_states is not None:  # every 17th component: NF's z has 1946 (the file stays small)
        out["controller_states"] = res.controller_states[:, ::17]
    return out


@pytest.fixture(scope="module")
def pins():
    with np.load(PINS) as npz:
        return {k: npz[k] for k in npz.files}


def _fit(pins: dict, tag: str) -> dict | None:
    """The recorded fit arrays of run ``tag`` (None for a run without them: a baseline)."""
    fit = {key: pins[f"{tag}:fit/{key}"] for key in FIT_KEYS if f"{tag}:fit/{key}" in pins}
    return fit or None


@pytest.mark.parametrize("run", [pytest.param(r, id=r[0], marks=pytest.mark.slow if r[1] == "nf" else ())
                                 for r in RUNS])
def test_simulate_reproduces_the_pinned_run(run, pins):
    tag = run[0]
    got = _run(*run, fit=_fit(pins, tag))
    recorded = sorted(k[len(tag) + 1:] for k in pins if k.startswith(tag + "/"))
    assert sorted(got) == recorded, f"{tag}: recorded {recorded}, got {sorted(got)}"
    for key, val in got.items():
        ref = pins[f"{tag}/{key}"]
        assert val.shape == ref.shape, f"{tag}: {key} has shape {val.shape}, recorded {ref.shape}"
        scale = float(np.max(np.abs(ref))) if ref.size and ref.dtype.kind == "f" else 1.0
        rtol = RTOL_OF.get(tag, RTOL)
        np.testing.assert_allclose(val, ref, rtol=rtol, atol=rtol * scale,
                                   err_msg=f"{tag}: {key} differs from the pinned run")


@pytest.mark.parametrize("window, rows, with_nf", [pytest.param(37, 101, True, marks=pytest.mark.slow),
                                                  (250, 8192, False)])
def test_a_moving_reference_window_gives_the_same_runs(window, rows, with_nf, monkeypatch):
    """The reference table (and the noise) in windows of ``window`` steps (38 with the 2 ms hold),
    the trajectory evaluated ``rows`` half-steps at a time: the same runs to the bit as with one
    window for the whole run (NF reads the time from the half-step index, ``Kernel.with_dt``, and
    keeps the whole table; its runs check the evaluation in pieces)."""
    for run in RUNS:
        if run[1] == "nf" and not with_nf:
            continue
        whole = _run(*run)  # this machine's fits, the same in both runs
        with monkeypatch.context() as patch:
            patch.setattr(simulator, "WINDOW_STEPS", window)
            patch.setattr(simulator, "_EVALUATE_ROWS", rows)
            moving = _run(*run)
        for key, val in moving.items():
            np.testing.assert_array_equal(val, whole[key], err_msg=f"{run[0]}: {key}, window {window}")


def test_the_pins_are_not_trivial(pins):
    """The realistic runs differ from the paper's plant where they should: saturation is active,
    the noise and the hold change the torque, and every run completed."""
    lim = np.array(REALISTIC.torque_limit)
    tau = pins["pd_fig4_real/tau"]
    assert np.any(np.isclose(np.abs(tau), lim, rtol=0, atol=1e-12)), "saturation never active in pd_fig4_real"
    assert np.all(np.abs(tau) <= lim + 1e-12)
    assert not any(pins[f"{r[0]}/diverged"][0] for r in RUNS)
    # the evaluate path and the compiled path are the same physics: the same run to rounding
    np.testing.assert_allclose(pins["pd_fig4_real_eval/q"], pins["pd_fig4_real/q"], rtol=1e-9, atol=1e-12)


if __name__ == "__main__":  # python tests/test_simulate_pins.py --record
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/test_simulate_pins.py --record")
    warnings.filterwarnings("ignore", "the T-S model has no arm fingerprint")
    arrays = {}
    for run in RUNS:
        used: dict = {}
        for key, val in _run(*run, used=used).items():
            arrays[f"{run[0]}/{key}"] = val
        for key, val in used.items():
            arrays[f"{run[0]}:fit/{key}"] = val
    np.savez_compressed(PINS, **arrays)
    print(f"wrote {PINS} ({len(arrays)} arrays)")
