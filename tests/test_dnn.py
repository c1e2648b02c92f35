"""The dynamical-NN comparator ``dnn`` (the paper's [18], docs/dnn.md): count, kernel, learning sign, runs."""

from __future__ import annotations

import numpy as np
import pytest

from nf_pin import Arm, InvalidInputError, Reference, make_controller, paper_scenario, simulate, tracking_metrics
from nf_pin.controllers.dnn import DNNController, dnn_law, dnn_neurons
from nf_pin.controllers.gains import gain_rule
from nf_pin.controllers.kernels.dnn import dnn_after_step, dnn_params, dnn_stage
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.registry import controller_spec


@pytest.fixture(scope="module")
def two_link():
    return Arm.load("two_link")


def test_neuron_count_is_154_on_the_two_link_arm(two_link):
    c = make_controller("dnn", two_link, scenario=paper_scenario("fig2", two_link))
    assert c.neurons == 154
    assert c.parameters()["neurons"] == 154
    # counted independently: the regressor the law multiplies W with has 154 entries
    z = c.initial_state(np.zeros(2), np.zeros(2), _ref(np.zeros(2)))
    xhat, W = c.split_state(z)
    assert W.shape == (2, 154)
    assert 2 * 50 + 4 + 50 == 154 == dnn_neurons(2, 50, 50)


def test_registry_entry():
    spec = controller_spec("dnn")
    assert spec.gain_names == ("K", "r") and spec.learning_rates and not spec.needs_model
    assert spec.label == "dynamic NN [18] (reconstruction)"


def test_neuron_count_formula_other_sizes():
    # n L_2 + 2n + L_1: the phi (x) h-hat block, x-hat, sigma
    assert dnn_neurons(6, 50, 50) == 6 * 50 + 12 + 50
    assert dnn_neurons(3, 7, 11) == 21 + 6 + 11


def _ref(q):
    return Reference(q, np.zeros_like(q), np.zeros_like(q))


@pytest.mark.parametrize("seed", range(9))
def test_kernel_equals_readable_law(seed):
    """The compiled stages and ``after_step`` (the weights a discrete state, advanced once per step in closed form)
    against RK4 of ``dnn_law`` at seeded random stage states: every stage's torque and x-hat', the step's weights;
    continuous, at a sampling instant of sampled control (stage 0 alone) and on a held step."""
    rng = np.random.default_rng(seed)
    n = 2 if seed % 3 == 0 else int(rng.integers(1, 7))  # n = 2 has its own loops in the kernel
    L2, L1 = int(rng.integers(1, 9)), int(rng.integers(1, 9))
    na = dnn_neurons(n, L2, L1)
    W, W0 = rng.normal(size=(n, na)), rng.normal(size=(n, na)) * (seed % 4 != 0)  # W0 = 0 has its own loops
    V, c = rng.normal(size=(L2 + L1, 2 * n)) * 3, rng.normal(size=L2 + L1)
    r, r0, K, rates = (rng.uniform(0.1, 20, size=n) for _ in range(4))
    sigma = float(rng.uniform(0, 0.1)) if seed % 2 else float(rng.uniform(1, 5))
    plant = bool(seed % 2)
    offset = [0.0, 0.5, 0.3][seed % 3]
    learn = [1.0, -1.0, 0.0][seed % 3]
    dt = 0.02  # rates dt large enough that every coefficient of the closed form shows
    P = dnn_params(W0, np.concatenate([V, c[:, None]], axis=1).T, L2, np.stack([r, r0, K, rates]), sigma, learn,
                   plant, offset, 0.5, dt)
    R = np.stack([np.stack([rng.normal(size=n) for _ in range(3)] + [np.zeros(n)]) for _ in range(3)])
    ks = (0, 1, 1, 2)
    cs = (0.0, 0.5 * dt, 0.5 * dt, dt)
    states = [[rng.normal(size=n), rng.normal(size=n), rng.normal(size=2 * n)] for _ in range(4)]
    B = np.full(buffer_size(n, 4 * n + n * na), np.nan)
    X, Xs, Kb, U, _ = stage_buffers(B, n)
    X[:4 * n] = np.concatenate(states[0])
    X[4 * n:] = W.ravel()
    held = None
    for ran in (4, 1, 0):
        kd = []
        for s in range(4):
            if s >= ran:
                kd.append(kd[-1] if kd else held)
                continue
            q, v, xhat = states[s]
            Ws = W if s == 0 else W + cs[s] * kd[-1]
            qd, vd, ad = R[ks[s], :3]
            u_ref, xh_dot, W_dot = dnn_law(q, v, qd, vd, ad, xhat, Ws, W0, V, c, L2, r, r0, K, rates, sigma, plant,
                                           offset, learn)
            kd.append(W_dot)
            Xs[:4 * n] = np.concatenate(states[s])
            dnn_stage(s, ks[s], B, R, None, P)
            where = f"{ran} stages ran, stage {s}"
            np.testing.assert_allclose(U[s], u_ref, rtol=1e-12, atol=1e-12 * max(np.abs(u_ref).max(), 1), err_msg=where)
            np.testing.assert_allclose(Kb[s, 2 * n:4 * n], xh_dot, rtol=1e-12, atol=1e-12, err_msg=where)
        held = kd[-1]
        W = W + dt / 6 * (((kd[0] + 2 * kd[1]) + 2 * kd[2]) + kd[3])
        dnn_after_step(2, B, R, P)
        np.testing.assert_allclose(X[4 * n:], W.ravel(), rtol=1e-12, atol=1e-12 * np.abs(W).max(),
                                   err_msg=f"{ran} stages ran: the step's weights")


def test_readable_law_against_hand_computation():
    """One unit per layer, n = 1: every quantity written out by hand."""
    q, v, qd, vd, ad = (np.array([a]) for a in (0.3, -0.2, 0.1, 0.4, -1.0))
    xhat = np.array([0.2, 0.1])
    V, c = np.array([[1.0, -2.0], [0.5, 0.5]]), np.array([0.1, -0.3])
    W = np.array([[2.0, -1.0, 0.5, 3.0]])          # (Gamma_1 | A (1 x 2) | W1_1)
    r, r0, K, rates = (np.array([a]) for a in (12.0, 0.12, 100.0, 2.0))
    S0 = 12 * (0.2 - 0.1) + (0.1 - 0.4)
    hhat = 12 * (0.1 - 0.4) + 0.12 * S0 + 1.0
    Se = 12 * (0.3 - 0.2) + (-0.2 - 0.1)
    phi = 1 / (1 + np.exp(-(0.2 - 0.2 + 0.1)))
    sig = 1 / (1 + np.exp(-(0.1 + 0.05 - 0.3)))
    Y = np.array([phi * hhat, 0.2, 0.1, sig])
    u, xh_dot, W_dot = dnn_law(q, v, qd, vd, ad, xhat, W, np.zeros_like(W), V, c, 1, r, r0, K, rates, 0.0, False)
    np.testing.assert_allclose(u, [-(W[0] @ Y) - 100 * Se], rtol=1e-12)
    np.testing.assert_allclose(xh_dot, [0.1, -hhat], rtol=1e-12)
    eta = 2.0 / (np.max(np.abs(Y)) + 0.5)
    np.testing.assert_allclose(W_dot[0], eta * Se * Y, rtol=1e-12)


class _NoKernel(DNNController):
    def kernel(self):
        return None  # the simulator then calls evaluate (the readable law)


def test_compiled_run_equals_evaluate_run(two_link):
    sc = paper_scenario("fig3", two_link, duration=0.5)
    fast = make_controller("dnn", two_link, scenario=sc)
    slow = make_controller("dnn", two_link, scenario=sc)
    slow.__class__ = _NoKernel
    a, b = simulate(sc, fast, record_internals=True), simulate(sc, slow, record_internals=True)
    np.testing.assert_allclose(a.q, b.q, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(a.tau, b.tau, rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(a.internals["weights_norm"], b.internals["weights_norm"], rtol=1e-9, atol=1e-12)
    assert a.internals["weights_norm"][-1] > 0  # it learned something


def _last10(arm, scenario, learn, duration=50.0):
    sc = paper_scenario(scenario, arm)
    c = make_controller("dnn", arm, scenario=sc)
    c._learn = learn
    res = simulate(sc, c, duration=duration)
    assert not res.diverged, res.message
    return np.asarray(tracking_metrics(res).rms_last10)


@pytest.mark.slow
def test_learning_lowers_the_error_against_frozen_weights(two_link):
    """Eq. (29)'s sign: learning beats the frozen (zero) weights, the flipped law does worse."""
    learned = _last10(two_link, "fig2", 1.0)
    frozen = _last10(two_link, "fig2", 0.0)
    assert np.all(learned < 0.75 * frozen), (learned, frozen)
    sc = paper_scenario("fig2", two_link)
    c = make_controller("dnn", two_link, scenario=sc)
    c._learn = -1.0
    flipped = simulate(sc, c, duration=50.0)
    flipped_rms = np.asarray(tracking_metrics(flipped).rms_last10)
    assert flipped.diverged or np.all(flipped_rms > frozen), (flipped_rms, frozen)


@pytest.mark.slow
def test_fig2_tracking_in_band(two_link):
    """Measured (docs/dnn.md): last-10 s RMS (0.1149, 0.0404) rad at 50 s; PD (0.185, 0.071)."""
    rms = _last10(two_link, "fig2", 1.0)
    assert 0.09 < rms[0] < 0.14 and 0.03 < rms[1] < 0.05, rms


@pytest.mark.slow
def test_ur5_short_run_does_not_diverge_and_stays_near_pd():
    arm = Arm.load("ur5")
    sc = paper_scenario("fig2", arm)
    c = make_controller("dnn", arm, scenario=sc)
    rule = gain_rule(arm)
    np.testing.assert_allclose(c.K, rule.K)        # arm-scaled gains through the one gain rule
    np.testing.assert_allclose(c.rates, rule.rates)
    assert c.neurons == dnn_neurons(6, 50, 50) == 362
    res = simulate(sc, c, duration=3.0)
    pd = simulate(sc, make_controller("pd", arm, scenario=sc), duration=3.0)
    assert not res.diverged, res.message
    last = res.t >= 2.0

    def rms(r):
        return np.sqrt(np.mean((r.q - r.q_desired)[last] ** 2, axis=0))

    # measured: within 5 % of PD's per joint, 30-45 % better on joints 4 and 6
    assert np.all(rms(res) < 1.3 * rms(pd)), (rms(res), rms(pd))
    assert res.final_internals["weights_change"] > 0


def test_bad_options_are_one_clear_error(two_link):
    sc = paper_scenario("fig2", two_link)
    for bad in ({"hidden": 0}, {"hidden": 2.5}, {"slope": -1}, {"premise": "x"}, {"xhat0": "zero"},
                {"W_init": np.zeros((2, 3))}, {"rate_scale": float("nan")}):
        with pytest.raises(InvalidInputError):
            make_controller("dnn", two_link, scenario=sc, **bad)
