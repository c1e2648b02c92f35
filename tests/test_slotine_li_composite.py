"""Composite Slotine-Li: the momentum-form regressors, the compiled law against the readable one, and what the
prediction-error term buys.

- ``Y_M pi = M(q) q'`` and ``Y_h pi = g(q) - C(q, q')^T q'`` against Pinocchio's ``crba``,
  ``computeCoriolisMatrix`` and ``computeGeneralizedGravity`` on random inertias (an independent
  computation: the regressors are built on the nominal arm, the parameters of another one);
- the compiled regressors and law against the numpy/Pinocchio reference at seeded random states;
- a compiled run against the ``evaluate`` run; ``R = 0`` is plain Slotine-Li, step by step;
- on fig4 (a payload the controller is not told) the estimate's torque-prediction error on random states,
  against the true parameters (Pinocchio's dynamic parameters of the plant): the composite law's is a
  quarter of plain Slotine-Li's.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from nf_pin import Arm, Reference, make_controller, paper_scenario, simulate
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.kernels.regressor import kinematic_tree
from nf_pin.controllers.kernels.slotine_li_composite import momentum_regressors
from nf_pin.controllers.slotine_li import SlotineLiController, dynamic_parameters
from nf_pin.controllers.slotine_li_composite import (
    SlotineLiCompositeController,
    bias_regressor,
    momentum_regressor,
)
from nf_pin.exceptions import InvalidInputError
from nf_pin.simulation import tracking_metrics

from conftest import Evaluated

ARMS = ("two_link", "ur5", "panda")


def _arm(name, prismatic_urdf):
    return Arm.load(prismatic_urdf if name == "prismatic" else name)


@pytest.mark.parametrize("arm_name", ARMS + ("prismatic",))
def test_the_momentum_form_regressors_are_the_arms_matrices(arm_name, prismatic_urdf):
    arm = _arm(arm_name, prismatic_urdf)
    rng = np.random.default_rng(11)
    tree = kinematic_tree(arm.model)
    c = SlotineLiCompositeController(arm)
    other = pin.Model(arm.model)  # same joints and placements, other inertias
    for j in range(1, other.njoints):
        other.inertias[j] = pin.Inertia.Random()
    data = other.createData()
    pi = dynamic_parameters(other)
    for trial in range(4):
        q, v = rng.normal(size=arm.n), rng.normal(size=arm.n)
        M = pin.crba(other, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(other, data, q, v).copy()
        g = pin.computeGeneralizedGravity(other, data, q).copy()
        YM = momentum_regressor(c.model0, c.data0, q, v)
        Yh = bias_regressor(c.model, c.data, q, v)
        where = f"{arm_name} trial {trial}"
        np.testing.assert_allclose(YM @ pi, M @ v, rtol=1e-10, atol=1e-10 * np.abs(M @ v).max(), err_msg=where)
        h = g - C.T @ v
        np.testing.assert_allclose(Yh @ pi, h, rtol=1e-10, atol=1e-10 * np.abs(h).max(), err_msg=where)
        YMk, Yhk = momentum_regressors(tree, q, v)  # the compiled twins
        np.testing.assert_allclose(YMk, YM, rtol=1e-11, atol=1e-11 * np.abs(YM).max(), err_msg=where)
        np.testing.assert_allclose(Yhk, Yh, rtol=1e-11, atol=1e-11 * np.abs(Yh).max(), err_msg=where)


def _kernel_evaluate(c, q, v, ref, z, d):
    """One evaluation through the controller's kernel (stage 1, half-step 1), as the simulator does it."""
    ker = c.kernel()
    n = q.size
    x = np.concatenate([q, v, z])
    R = np.zeros((3, 4, n))
    R[1] = np.stack([ref.q, ref.v, ref.a, d])
    B = np.full(buffer_size(n, x.size), np.nan)
    _, Xs, K, U, tau = stage_buffers(B, n)
    Xs[:] = x
    ker.law(1, 1, B, R, None, ker.params)
    np.testing.assert_array_equal(Xs, x)
    return U[1].copy(), K[1, 2 * n:].copy(), tau.copy()


def _pattern(model) -> np.ndarray:
    """(n, 10 n) True where joint j supports body i: where Y_M, Y_h and so Phi (from Phi(0) = lambda_f Y_M) live."""
    mask = np.zeros((model.nv, 10 * (model.njoints - 1)), dtype=bool)
    for i in range(1, model.njoints):
        for j in model.supports[i][1:]:
            mask[model.joints[j].idx_v, 10 * (i - 1):10 * i] = True
    return mask


@pytest.mark.parametrize("arm_name", ARMS + ("prismatic",))
def test_the_compiled_law_is_the_readable_one(arm_name, prismatic_urdf):
    arm = _arm(arm_name, prismatic_urdf)
    nominal = arm.with_payload(0.5) if arm_name != "prismatic" else arm
    rng = np.random.default_rng(5)
    n = arm.n
    c = SlotineLiCompositeController(nominal, Lambda=rng.uniform(1, 10, n), K_D=rng.uniform(1, 10, n),
                                     gamma=rng.uniform(0.01, 1.0, 10 * n), lambda_f=rng.uniform(5, 50),
                                     R=rng.uniform(0.01, 1.0, n))
    for trial in range(3):
        q, v, qd, vd, ad, d = (rng.normal(size=n) for _ in range(6))
        ref = Reference(qd, vd, ad)
        z = c.initial_state(q, v, ref)
        z = z * (1 + 0.2 * rng.normal(size=z.size)) + 0.1 * rng.normal(size=z.size)  # every part of z nonzero
        z[c.pi0.size + n:] *= _pattern(c.model).ravel()  # Phi on its pattern (the state never leaves it)
        u, dz = c.evaluate(0.0, q, v, ref, z)
        uk, dzk, tau = _kernel_evaluate(c, q, v, ref, z, d)
        where = f"{arm_name} trial {trial}"
        np.testing.assert_allclose(uk, u, rtol=1e-10, atol=1e-10 * np.abs(u).max(), err_msg=where)
        np.testing.assert_allclose(tau, u + d, rtol=1e-10, atol=1e-10 * np.abs(u).max(), err_msg=where)
        np.testing.assert_allclose(dzk, dz, rtol=1e-10, atol=1e-10 * np.abs(dz).max(), err_msg=where)


def test_the_prediction_term_is_in_the_update():
    """The update differs from plain Slotine-Li's by exactly ``-Gamma W^T R eps`` (an independent formula)."""
    arm = Arm.load("two_link")
    rng = np.random.default_rng(8)
    c = SlotineLiCompositeController(arm, R=0.3, lambda_f=15.0)
    plain = SlotineLiController(arm)
    q, v, qd, vd, ad = (rng.normal(size=2) for _ in range(5))
    ref = Reference(qd, vd, ad)
    z = c.initial_state(q, v, ref) + 0.1 * rng.normal(size=c.initial_state(q, v, ref).size)
    pi, tau_f, Phi = c.split(z)
    u, dz = c.evaluate(0.0, q, v, ref, z)
    u0, dpi0 = plain.evaluate(0.0, q, v, ref, pi)
    W = 15.0 * momentum_regressor(c.model0, c.data0, q, v) - Phi
    np.testing.assert_allclose(u, u0, rtol=1e-12)
    np.testing.assert_allclose(dz[:20], dpi0 - 0.1 * W.T @ (0.3 * (W @ pi - tau_f)), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dz[20:22], 15.0 * (u - tau_f), rtol=1e-12)


def test_the_filtered_torque_is_predicted_exactly_on_the_exact_plant():
    """On the nominal plant without disturbance, ``W pi`` with the true ``pi`` is the filtered torque ``tau_f``
    along the run (the derivation, no acceleration used): the prediction error stays at the integrator's level."""
    arm = Arm.load("two_link")
    sc = paper_scenario("fig2", arm, duration=2.0)
    c = SlotineLiCompositeController(arm, gamma=0.0)  # estimate frozen at the true parameters
    res = simulate(sc, c, record_controller_state=True, record_every=10)
    pi = dynamic_parameters(arm.model)
    worst, scale = 0.0, 0.0
    for k, z in enumerate(res.controller_states):
        _, tau_f, Phi = c.split(z)
        W = c.lambda_f * momentum_regressor(c.model0, c.data0, res.q[k], res.v[k]) - Phi
        worst = max(worst, float(np.abs(W @ pi - tau_f).max()))
        scale = max(scale, float(np.abs(tau_f).max()))
    assert scale > 50.0 and worst < 1e-6 * scale, (worst, scale)
    off = ~_pattern(arm.model)
    assert all(np.all(c.split(z)[2][off] == 0.0) for z in res.controller_states)  # Phi stays on its pattern


def test_the_compiled_run_is_the_evaluate_run():
    sc = paper_scenario("fig3", Arm.load("two_link"), duration=0.3)
    c = SlotineLiCompositeController(sc.plant)
    fast = simulate(sc, c, record_every=5, record_internals=True)
    slow = simulate(sc, Evaluated(c), record_every=5, record_internals=True)
    for key in ("q", "v", "tau"):
        ref = getattr(slow, key)
        np.testing.assert_allclose(getattr(fast, key), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max(), err_msg=key)
    np.testing.assert_allclose(fast.final_state, slow.final_state, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fast.internals["weights_change"], slow.internals["weights_change"], rtol=1e-9)


def test_zero_weight_is_plain_slotine_li():
    sc = paper_scenario("fig4", Arm.load("two_link"), duration=0.5)
    arm = Arm.load("two_link")
    plain = simulate(sc, SlotineLiController(arm))
    comp = simulate(sc, SlotineLiCompositeController(arm, R=0.0))
    np.testing.assert_allclose(comp.q, plain.q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(comp.final_state[:2 * 2 + 20], plain.final_state, rtol=1e-12, atol=1e-12)


def _torque_prediction_error(arm, theta, true, samples=200):
    """``|Y (theta - pi)| / |Y pi|`` on random states: the estimate's error where the data can see it."""
    rng = np.random.default_rng(1)
    lo, hi = arm.position_limits
    Y = np.vstack([pin.computeJointTorqueRegressor(arm.model, arm.data, rng.uniform(lo, hi), rng.normal(size=arm.n),
                                                   rng.normal(size=arm.n)).copy() for _ in range(samples)])
    return float(np.linalg.norm(Y @ (theta - true)) / np.linalg.norm(Y @ true))


def test_the_prediction_term_learns_the_payload():
    """fig4, 10 s on two_link: both track (pinned); the composite estimate predicts the plant's torques with a
    quarter of plain Slotine-Li's error (0.037 against 0.156; 0.287 at the start, the nominal parameters)."""
    arm = Arm.load("two_link")
    sc = paper_scenario("fig4", arm, duration=10.0)
    true = dynamic_parameters(sc.plant.model)
    out = {}
    for name in ("slotine-li", "slotine-li-composite"):
        res = simulate(sc, make_controller(name, arm, scenario=sc), record_controller_state=True, record_every=100)
        m = tracking_metrics(res, window=5.0)
        out[name] = (m, _torque_prediction_error(arm, res.controller_states[-1][:true.size], true))
    start = _torque_prediction_error(arm, dynamic_parameters(arm.model), true)
    (m_sl, e_sl), (m_c, e_c) = out["slotine-li"], out["slotine-li-composite"]
    assert m_sl.status == m_c.status == "tracking"
    assert 0.25 < start < 0.32, start
    assert 0.12 < e_sl < 0.19 and 0.02 < e_c < 0.05, (e_sl, e_c)
    assert e_c < 0.35 * e_sl
    assert np.all(np.asarray(m_c.rms_last10) < 0.02), m_c.rms_last10
    assert max(m_c.rms_last10) < max(m_sl.rms_last10), (m_c.rms_last10, m_sl.rms_last10)


@pytest.mark.parametrize("bad", [{"lambda_f": 0.0}, {"lambda_f": "x"}, {"R": -1.0}, {"R": [0.1, 0.2, 0.3]},
                                 {"R": float("nan")}])
def test_bad_settings_are_one_line_errors(bad):
    with pytest.raises(InvalidInputError, match="lambda_f|R must"):
        SlotineLiCompositeController(Arm.load("two_link"), **bad)
