"""The composite law of the NF controller (Issue 12; docs/controller.md Sec. 12).

- the compiled law (``kernels/nf.py``: ``nf_composite_into``, ``nf_memory_into``) against the readable
  ``evaluate`` (``nf_law`` + ``composite_law``) at seeded random models, states and weights, every form;
- the filters against an independent computation: a closed-loop run's recorded states against the recorded
  signals filtered offline (``H[u]``, and ``H[theta (x) q'']`` from finite differences of the recorded ``q'``);
- the Lyapunov identity of the composite term (the sign the Theorem needs) on ``composite_law``'s output, and
  that a regressor-side gain other than the law's breaks it;
- the default ``nf`` on the paper's arm (settings, bands of a short fig4 run) and on other arms (off).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_nf_accuracy import kernel_at, random_spd, random_tsmodel

from nf_pin import (
    Arm,
    InvalidInputError,
    NFAdaptiveController,
    Reference,
    TSModel,
    make_controller,
    paper_scenario,
    simulate,
)
from nf_pin.controllers.nf_accuracy import accuracy_settings, constructor_settings
from nf_pin.controllers.nf_adaptive import composite_law, composite_sizes, firing_strengths, premise_rate
from nf_pin.controllers.presets import PRESETS
from nf_pin.controllers.slotine_li_composite import SlotineLiCompositeController

from conftest import Evaluated

DATA = Path(__file__).resolve().parent / "data"
#: the default variant's controller settings (NF_DEFAULT["controller"] without the accuracy options)
NF_SETTINGS = {"rate_scale": 0.1, "xhat0": "desired", "premise": "nf", "bias0": "model"}


@pytest.fixture(scope="module")
def model():
    return TSModel.load(DATA / "reference_nf_model.npz")


@pytest.fixture(scope="module")
def arm():
    return Arm.load("two_link")


def composite_cases(rng, na):
    return [{"memory": 0.0, "bracket": "identified", "scale": "none"},
            {"memory": 0.0, "bracket": "identified", "scale": "warmup", "gamma": "identity"},
            {"memory": 0.7, "bracket": "identified", "scale": "none", "onset": (0.2, 1.3)},
            {"memory": 0.7, "scale": "warmup", "gamma": random_spd(rng, na)},
            {"memory": 1.5, "bracket": "identified", "scale": "warmup", "onset": (0.0, 0.4)}]


@pytest.mark.parametrize("case", range(10))
def test_the_kernel_is_evaluate_with_the_composite_law(case):
    rng = np.random.default_rng(700 + case)
    model = random_tsmodel(rng, 2 + case % 2, 3 + case % 3)
    base = NFAdaptiveController(model)
    comp = {"lam": rng.uniform(5, 50), "kappa": rng.uniform(0.5, 5), **composite_cases(rng, base.n_a)[case % 5]}
    c = NFAdaptiveController(model, sigma=0.05, rate_scale=0.3, rates=rng.uniform(50, 300, size=model.n),
                             rate_factors=rng.uniform(0.5, 3, model.n), gamma=random_spd(rng, base.n_a),
                             leak=rng.uniform(1e-3, 2, base.n_a), warmup=(0.7, 0.05), composite=comp,
                             xhat_dynamics="ts_model" if case == 9 else "reference")
    n, dt = c.n, 1e-3
    for _ in range(3):
        k = int(rng.integers(0, 3000))
        q, v, qd, vd, ad = (rng.normal(size=n) for _ in range(5))
        z = np.concatenate([rng.normal(size=2 * n), (c.W_init * (1 + 0.3 * rng.normal(size=c.W_init.shape))).ravel(),
                            rng.normal(size=c.state_size - 2 * n - n * c.n_a)])
        uk, dz = kernel_at(c, q, v, Reference(qd, vd, ad), z, k, dt)
        ue, dze = c.evaluate(k * dt / 2, q, v, Reference(qd, vd, ad), z)
        np.testing.assert_allclose(uk, ue, rtol=1e-12, atol=1e-12 * np.abs(ue).max())
        # the kernel's memory (R, Q) is a discrete state (nf_after_step; test_nf_memory_step.py): no z' for it
        dze = dze[:dz.size]
        np.testing.assert_allclose(dz, dze, rtol=1e-10, atol=1e-11 * np.abs(dze).max())
        # the composite term is seen: without it W' differs
        plain = NFAdaptiveController.__new__(NFAdaptiveController)
        plain.__dict__.update({**c.__dict__, "composite": None})
        _, dz0 = plain.evaluate(k * dt / 2, q, v, Reference(qd, vd, ad), z[:2 * n + n * c.n_a])
        if c.rate_factor(k * dt / 2) > 0 and (comp.get("onset") is None or k * dt / 2 > comp["onset"][0]):
            assert np.abs(dz0[2 * n:] - dze[2 * n:2 * n + n * c.n_a]).max() > 1e-9 * np.abs(dz0).max()


def test_premise_rate_is_the_derivative_of_the_firing_strengths(model):
    """theta' from the softmax formula against a central difference of firing_strengths along z + s z'."""
    rng = np.random.default_rng(3)
    z, zdot = rng.normal(size=4) * 0.5, rng.normal(size=4)
    theta, theta_dot = premise_rate(z, zdot, model.centers, 1.0 / model.widths)
    h = 1e-6
    fd = (firing_strengths(z + h * zdot, model.centers, 1.0 / model.widths)
          - firing_strengths(z - h * zdot, model.centers, 1.0 / model.widths)) / (2 * h)
    np.testing.assert_allclose(theta, firing_strengths(z, model.centers, 1.0 / model.widths), rtol=1e-14)
    np.testing.assert_allclose(theta_dot, fd, atol=1e-7)
    assert np.sum(theta_dot) == pytest.approx(0.0, abs=1e-12) and np.abs(theta_dot).max() > 1e-3


def _filter(signal, lam, dt):
    """H = lam / (s + lam), zero initial state, on samples dt apart: exact for a piecewise-linear input."""
    a = np.exp(-lam * dt)
    b1 = 1 - (1 - a) / (lam * dt)   # weight of the new sample
    b0 = (1 - a) / (lam * dt) - a   # weight of the old one
    out = np.zeros_like(signal)
    for k in range(1, len(signal)):
        out[k] = a * out[k - 1] + b0 * signal[k - 1] + b1 * signal[k]
    return out


def test_the_filters_are_h_of_the_recorded_signals(model, arm):
    """A 1.5 s fig4 run with the composite law's filters running (kappa 0: no effect on the run): the recorded
    F_u is H[u] of the recorded torque, and the first block of Y_f, lam (P - F_1) - F_2, is H[theta (x) q'']
    with q'' from central differences of the recorded q' (independent: offline filters on the records)."""
    sc = paper_scenario("fig4", arm, duration=1.5)
    lam = 20.0
    beta = 1.5
    c = NFAdaptiveController(model, **NF_SETTINGS, composite={"lam": lam, "kappa": 0.0, "bracket": "identified",
                                                              "memory": beta})
    res = simulate(sc, c, dt=1e-3, record_controller_state=True)
    ref = simulate(sc, NFAdaptiveController(model, **NF_SETTINGS), dt=1e-3)
    np.testing.assert_array_equal(res.q, ref.q)  # kappa 0: the filters do not act
    n, m, na = c.n, c.m, c.n_a
    ends = np.cumsum(composite_sizes(n, m))
    F = res.controller_states[:, 2 * n + n * na:]
    F1, F2, _, _, Fu = (F[:, a:b] for a, b in zip(np.r_[0, ends[:4]], ends[:5]))
    dt = res.t[1] - res.t[0]
    Hu = _filter(res.tau, lam, dt)
    np.testing.assert_allclose(Fu[100:], Hu[100:], atol=2e-3 * np.abs(Hu).max())
    xhat = res.controller_states[:, :2 * n]
    theta = firing_strengths(xhat, c.centers, c.inv_widths)
    P = (theta[:, :, None] * res.v[:, None, :]).reshape(len(theta), -1)
    acc = np.gradient(res.v, dt, axis=0)
    Hqdd = _filter((theta[:, :, None] * acc[:, None, :]).reshape(len(theta), -1), lam, dt)
    block = lam * (P - F1) - F2
    np.testing.assert_allclose(block[100:-1], Hqdd[100:-1], atol=5e-3 * np.abs(Hqdd).max())
    assert np.abs(Hqdd).max() > 1.0  # the transient's accelerations are seen
    # the memory R = int e^{-beta (t - s)} Y_l Y_l^T ds of the recorded Y_l = (F_h, F_x-hat, F_theta)
    Fth, Fh, Fxh = F[:, ends[2]:ends[3]], F[:, ends[4]:ends[5]], F[:, ends[5]:ends[6]]
    Yl = np.concatenate([Fh, Fxh, Fth], axis=1)
    R = np.zeros((na, na))
    a = np.exp(-beta * dt)
    for k in range(1, len(Yl)):  # trapezoid on the decayed products
        R = a * R + 0.5 * dt * (a * np.outer(Yl[k - 1], Yl[k - 1]) + np.outer(Yl[k], Yl[k]))
    packed = F[-1, ends[6]:ends[6] + na * (na + 1) // 2]
    np.testing.assert_allclose(packed, R[np.triu_indices(na)], atol=2e-3 * np.abs(R).max())
    assert np.abs(R).max() > 0.1


def _memory_state(rng, c, W_true):
    """A memory consistent with a true W: R = sum of Y Y^T, Q = -W_true R (tau_r = -W_true Y exactly)."""
    na = c.n_a
    Ys = rng.normal(size=(30, na))
    R = Ys.T @ Ys / 30
    Q = -W_true @ R
    return R, Q


def test_the_composite_term_is_a_negative_term_of_the_lyapunov_derivative(model):
    """V_W = 1/2 tr(eta^-1 W~ Gamma^-1 W~^T): the memory term -kappa g_j (W R + Q)_j Gamma with Q = -W R
    (the relation without residual) adds -kappa sum_j (g_j / eta_j) w~_j R w~_j^T <= 0 to dV_W/dt; the same with
    another regressor-side gain (Gamma_c = I while the law's Gamma is not) is no such form (the proof needs the
    law's Gamma)."""
    rng = np.random.default_rng(21)
    base = NFAdaptiveController(model)
    G = random_spd(rng, base.n_a)
    c = NFAdaptiveController(model, gamma=G, composite={"memory": 1.0, "kappa": 2.0, "bracket": "identified"})
    n, m, na = c.n, c.m, c.n_a
    W_true, W_hat = (c.W_init + rng.normal(size=c.W_init.shape) for _ in range(2))
    R, Q = _memory_state(rng, c, W_true)
    filters = np.zeros(sum(composite_sizes(n, m)))
    F = np.concatenate([filters, R[np.triu_indices(na)], Q.ravel()])
    theta = np.full(m, 1.0 / m)
    eta = rng.uniform(0.5, 3.0, n)  # row gains g_j (here the law's eta_j: the metric of V_W)
    q, v, u = (rng.normal(size=n) for _ in range(3))
    hhat, xhat = rng.normal(size=n), rng.normal(size=2 * n)
    Wt = W_true - W_hat
    for gamma_c, holds in ((G, True), (None, False)):
        dW, _, _ = composite_law(q, v, u, W_hat, F, theta, np.zeros(m), hhat, xhat, 20.0, 2.0, gamma_c, eta,
                                 c.W_c, 1.0)
        dV = -np.trace((dW / eta[:, None]) @ np.linalg.inv(G) @ Wt.T)
        expected = -2.0 * sum(Wt[j] @ R @ Wt[j] for j in range(n))
        assert expected < 0
        assert bool(dV == pytest.approx(expected, rel=1e-8)) is holds


def test_the_gradient_form_predicts_minus_w_tilde_y(model):
    """Without memory, eps = F_u + W Y_l + W_c (Y_f - Y_l): with F_u built as -W_true Y_l - W_c (Y_f - Y_l) (the
    relation, no residual) eps = -(W_true - W) Y_l, and the term is -kappa g_j eps_j (Gamma Y_l)^T."""
    rng = np.random.default_rng(8)
    c = NFAdaptiveController(model, composite={"memory": 0.0, "kappa": 3.0, "bracket": "identified"})
    n, m = c.n, c.m
    sizes = composite_sizes(n, m)
    F = rng.normal(size=sum(sizes))
    ends = np.cumsum(sizes)
    F1, F2, Fx, Fth, _, Fh, Fxh = np.split(F, ends[:-1])
    q, v = rng.normal(size=n), rng.normal(size=n)
    theta = firing_strengths(rng.normal(size=2 * n), c.centers, c.inv_widths)
    lam = 7.0
    Yf = np.concatenate([-(lam * (np.outer(theta, v).ravel() - F1) - F2), Fx, Fth])
    Yl = np.concatenate([Fh, Fxh, Fth])
    W_true, W_hat = (c.W_init + rng.normal(size=c.W_init.shape) for _ in range(2))
    F[ends[3]:ends[4]] = -W_true @ Yl - c.W_c @ (Yf - Yl)
    gain = np.array([0.7, 1.3])
    dW, _, eps = composite_law(q, v, np.zeros(n), W_hat, F, theta, np.zeros(m), np.zeros(n), np.zeros(2 * n), lam,
                               3.0, None, gain, c.W_c, 0.0)
    np.testing.assert_allclose(eps, -(W_true - W_hat) @ Yl, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(dW, -(3.0 * gain * eps)[:, None] * Yl[None, :], rtol=1e-12)


@pytest.mark.parametrize("bad", [{"composite": {"kappa": 1.0, "rate": 2}}, {"composite": {"scale": "fast"}},
                                 {"composite": {"bracket": "current"}}, {"composite": {"onset": (3.0, 1.0)}},
                                 {"composite": {"onset": "soon"}}, {"composite": {"lam": 0.0}},
                                 {"composite": {"kappa": -1.0}}, {"composite": {"gamma": np.eye(3)}},
                                 {"composite": {"kappa": 1.0}, "premise": "plant"}, {"composite": "on"}])
def test_bad_composite_options_are_refused_in_one_line(model, bad):
    with pytest.raises(InvalidInputError):
        NFAdaptiveController(model, **bad)


def test_the_default_nf_has_the_composite_law_on_every_arm(arm):
    sc = paper_scenario("fig2", arm, duration=1.0)
    c = make_controller("nf", arm, scenario=sc, preset={})  # the rule; shipped presets may switch it off
    nf = PRESETS["nf"]
    assert c.composite is not None and c.composite["memory"] == nf.composite.memory > 0
    assert c.sigma == nf.law.sigma and c.rate_factors.tolist() == [1.0] * c.n  # no per-joint rate factor
    assert c.gamma_c is c.gamma and np.array_equal(c.W_c, c.W_model)  # the law's Gamma; the identified bracket
    assert c.parameters()["accuracy"]["composite"]["kappa"] == nf.composite.kappa
    assert c.state_size == 2 * c.n + c.n * c.n_a + sum(composite_sizes(c.n, c.m, True))
    assert make_controller("nf-paper", arm, scenario=sc).composite is None
    assert make_controller("nf", arm, scenario=sc, composite=None).composite is None
    ur5 = Arm.load("ur5")
    n = ur5.n
    one_rule = TSModel(centers=np.zeros((1, 2 * n)), widths=np.ones((1, 2 * n)), A_bar=np.zeros((1, n, 2 * n)),
                       B_bar=np.eye(n)[None], b_bar=np.zeros((1, n)))
    other = make_controller("nf", ur5, model=one_rule, preset={})
    assert other.composite is not None and other.sigma == nf.law.sigma  # one law on every arm


def _default_settings(model, arm, sc, **options):
    return accuracy_settings(model, arm, sc.trajectory, {**constructor_settings(PRESETS["nf"]), **options})


@pytest.mark.slow  # two 12 s runs
def test_the_composite_law_beats_the_recipe_on_fig4_in_12_s(model, arm):
    """fig4 (payload), the reference model, 12 s: RMS over 8-12 s with the composite law in a band (measured
    (6.6e-3, 3.5e-3) with the one-law default's values, no per-joint rate factor; (6.9e-3, 2.4e-3) with joint 2's
    x20), below the recipe without it (measured (0.056, 0.0067)); the same peak torque."""
    sc = paper_scenario("fig4", arm, duration=12.0)
    runs = {}
    for name, opts in (("composite", {}), ("recipe", {"composite": None, "sigma": 3e-3, "rate_factors": (1.0, 10.0)})):
        res = simulate(sc, NFAdaptiveController(model, **_default_settings(model, arm, sc, **opts)), record_every=10)
        s = res.t >= 8.0
        runs[name] = (np.sqrt(np.mean((res.q[s] - res.q_desired[s]) ** 2, axis=0)), np.abs(res.tau).max(axis=0))
    comp, recipe = runs["composite"][0], runs["recipe"][0]
    assert np.all(comp > 0.5 * np.array([6.9e-3, 2.4e-3])) and np.all(comp < 2.0 * np.array([6.9e-3, 2.4e-3]))
    assert comp[0] < recipe[0] / 5 and comp[1] < recipe[1] / 1.5
    np.testing.assert_allclose(runs["composite"][1], runs["recipe"][1], rtol=0.02)


@pytest.mark.slow  # three 50 s runs
def test_the_default_nf_reaches_the_issue_goal_on_every_scenario(arm):
    """Last-10 s RMS at most 1e-3 rad per joint on fig2, fig3, fig4 with the default (the preset nf-two_link, tuned
    on train tasks only, its composite term in the gradient form confirmed on the 50-task train split; measured
    (7.3e-7, 4.6e-7), (2.4e-5, 1.3e-4), (4.5e-5, 1.3e-4)), below rbf-nn's fig4 (0.0081, 0.0029); above 1e-8 (the
    controller does not know the plant)."""
    for name in ("fig2", "fig3", "fig4"):
        sc = paper_scenario(name, arm, duration=50.0)
        res = simulate(sc, make_controller("nf", arm, scenario=sc), record_every=10)
        s = res.t >= 40.0
        last = np.sqrt(np.mean((res.q[s] - res.q_desired[s]) ** 2, axis=0))
        assert np.all(last < 1e-3) and np.all(last > 1e-8), (name, last)


@pytest.mark.parametrize("law", ["nf", "slotine-li-composite"])
def test_under_saturation_the_torque_filter_is_of_the_applied_torque(model, arm, law):
    """With actuator limits that bind (fig4, 1.5 s, limits well below the initial transient's torques), the
    composite law's filtered torque is H[tau] of the recorded torque, which is the applied (clipped) one, not of
    the command: it stays inside the limits, matches an offline filter of the records, and the compiled run is
    the readable one. (Filtering the command made the composite terms learn a torque the arm never got: on ur5
    fig2 at the URDF's limits the default nf diverged at 9.7 s.)"""
    sc = paper_scenario("fig4", arm, duration=1.5)
    lam = 20.0
    limits = np.array([150.0, 40.0])
    if law == "nf":
        c = NFAdaptiveController(model, **NF_SETTINGS, composite={"lam": lam, "kappa": 0.0, "bracket": "identified",
                                                                  "memory": 1.5})
        n, m, na = c.n, c.m, c.n_a
        ends = np.cumsum(composite_sizes(n, m))
        start, stop = 2 * n + n * na + ends[3], 2 * n + n * na + ends[4]
    else:
        c = SlotineLiCompositeController(sc.plant, lambda_f=lam)
        n = 2
        start, stop = 10 * n, 10 * n + n
    res = simulate(sc, c, dt=1e-3, torque_limit=limits, record_controller_state=True)
    clipped = np.abs(res.tau) >= limits * (1 - 1e-12)
    assert clipped[:, 0].sum() > 20 and clipped[:, 1].sum() > 20, clipped.sum(axis=0)
    Fu = res.controller_states[:, start:stop]
    assert np.all(np.abs(Fu) <= limits * (1 + 1e-9)), np.abs(Fu).max(axis=0)
    Hu = _filter(res.tau, lam, res.t[1] - res.t[0])
    np.testing.assert_allclose(Fu[100:], Hu[100:], atol=2e-3 * np.abs(Hu).max())
    slow = simulate(sc, Evaluated(c), dt=1e-3, torque_limit=limits, record_controller_state=True)
    np.testing.assert_allclose(res.q, slow.q, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.controller_states[:, start:stop], slow.controller_states[:, start:stop],
                               rtol=1e-8, atol=1e-8 * limits.max())
    free = simulate(sc, c, dt=1e-3, record_controller_state=True)  # the ideal plant: the command unclipped
    assert np.abs(free.controller_states[:, start:stop]).max(axis=0).max() > limits.max()
