"""The NF accuracy options (Issue 12): Gamma, the shaped leak, the warm-up, task-fitted W(0), the default recipe.

- the compiled law (``kernels/nf.py``) against the readable ``nf_law`` with every option on, at
  seeded random T-S models, states and weights (the style of ``tests/test_kernels.py``);
- the Lyapunov identity the Appendix needs, on ``nf_law``'s output, and that a wrong gain breaks it;
- the task fits against independent computations (Pinocchio's RNEA, the T-S model's forward Eq. (7));
- compiled and ``evaluate`` closed loops with the default recipe (the warm-up's clock on both paths).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from nf_pin import (
    Arm,
    InvalidInputError,
    NFAdaptiveController,
    Reference,
    TSModel,
    make_controller,
    paper_scenario,
    simulate,
    tracking_metrics,
)
from nf_pin.cli.main import main
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.kernels.nf import NFParams, NFPlainParams, nf_stage
from nf_pin.controllers.nf_accuracy import (
    accuracy_settings,
    block_values,
    model_torque,
    nominal_torque,
    task_gamma,
    task_regressor,
    task_weights,
)
from nf_pin.controllers.nf_adaptive import nf_law
from nf_pin.controllers.presets import PRESETS
from nf_pin.simulation import lyapunov_along, simulate_recording

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def model():
    return TSModel.load(DATA / "reference_nf_model.npz")


@pytest.fixture(scope="module")
def arm():
    return Arm.load("two_link")


def random_tsmodel(rng, n: int, m: int) -> TSModel:
    B = np.array([np.eye(n) * rng.uniform(0.5, 2.0) + 0.2 * rng.normal(size=(n, n)) for _ in range(m)])
    return TSModel(centers=rng.normal(size=(m, 2 * n)), widths=rng.uniform(0.5, 2.0, size=(m, 2 * n)),
                   A_bar=rng.normal(size=(m, n, 2 * n)), B_bar=B, b_bar=rng.normal(size=(m, n)))


def random_spd(rng, k: int) -> np.ndarray:
    A = rng.normal(size=(k, k))
    return A @ A.T / k + 0.1 * np.eye(k)


def kernel_at(c: NFAdaptiveController, q, v, ref: Reference, z, k: int, dt: float):
    """The kernel's (u, z') at RK4 stage 1 of half-step ``k`` with step ``dt`` (as the simulator calls it)."""
    ker = c.kernel()
    p = ker.params if ker.with_dt is None else ker.with_dt(dt)
    n = q.size
    x = np.concatenate([q, v, z if ker.encode is None else ker.encode(z)])  # the kernel's coordinates
    R = np.zeros((k + 2, 4, n))
    R[k] = np.stack([ref.q, ref.v, ref.a, np.zeros(n)])
    B = np.full(buffer_size(n, x.size), np.nan)
    _, Xs, K, U, _ = stage_buffers(B, n)
    Xs[:] = x
    ker.law(1, k, B, R, np.zeros(0), p)
    dz = K[1, 2 * n:x.size - ker.discrete].copy()  # the discrete state (Kernel.discrete) has no z'
    return U[1].copy(), dz if ker.decode is None else ker.decode(dz)



def option_sets(rng, na):
    return [{"gamma": random_spd(rng, na)}, {"leak": rng.uniform(1e-3, 2.0, na)},
            {"gamma": random_spd(rng, na), "leak": rng.uniform(1e-3, 2.0, na), "warmup": (0.7, 0.05)},
            {"warmup": (2.0, 0.3)}]


@pytest.mark.parametrize("case", range(8))
def test_the_kernel_is_nf_law_with_the_accuracy_options(case):
    rng = np.random.default_rng(100 + case)
    model = random_tsmodel(rng, 2 + case % 2, 3 + case % 3)
    base = NFAdaptiveController(model)
    opts = option_sets(rng, base.n_a)[case % 4]
    c = NFAdaptiveController(model, sigma=0.05, rate_scale=0.3, rates=rng.uniform(50, 300, size=model.n),
                             premise="plant" if case >= 4 else "nf",
                             initial_weights=base.W_model * (1 + 0.1 * rng.normal(size=base.W_model.shape)), **opts)
    c.W0 = c.W_init + 0.2 * rng.normal(size=c.W_init.shape)  # W0 != W: the leak term is seen
    n, dt = c.n, 1e-3
    for _ in range(3):
        k = int(rng.integers(0, 3000))
        q, v, qd, vd, ad = (rng.normal(size=n) for _ in range(5))
        xhat = rng.normal(size=2 * n)
        W = c.W_init * (1 + 0.3 * rng.normal(size=c.W_init.shape))
        t = k * dt / 2
        u, xhat_dot, W_dot = nf_law(q, v, qd, vd, ad, xhat, W, c.W0, c.centers, c.inv_widths, c.r, c.r0, c.K,
                                    c.rate_scale * c.rates, c.sigma, c.premise == "plant", c.premise_q_only, 1.0,
                                    c.gamma, c.leak, c.rate_factor(t))
        z = np.concatenate([xhat, W.ravel()])
        uk, dz = kernel_at(c, q, v, Reference(qd, vd, ad), z, k, dt)
        np.testing.assert_allclose(uk, u, rtol=1e-12, atol=1e-12 * np.abs(u).max())
        np.testing.assert_allclose(dz[:2 * n], xhat_dot, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(dz[2 * n:], W_dot.ravel(), rtol=1e-11, atol=1e-11 * np.abs(W_dot).max())
        ue, dze = c.evaluate(t, q, v, Reference(qd, vd, ad), z)
        np.testing.assert_allclose(dze, dz, rtol=1e-11, atol=1e-11 * np.abs(dz).max())
        # and the options are seen: Eq. (29) as written gives another W'
        _, _, W_plain = nf_law(q, v, qd, vd, ad, xhat, W, c.W0, c.centers, c.inv_widths, c.r, c.r0, c.K,
                               c.rate_scale * c.rates, c.sigma, c.premise == "plant", c.premise_q_only, 1.0)
        assert np.abs(W_plain - W_dot).max() > 1e-6 * np.abs(W_plain).max()


def test_the_shaped_law_cancels_the_cross_term_of_its_lyapunov_term(model):
    """V_W = 1/2 tr(W~^T eta^-1 W~ Gamma^-1): -tr(eta^-1 W' Gamma^-1 W~^T) = -S_e^T W~ Y
    - sigma tr((W0 - W) Sigma W~^T), the identity (A.2) needs."""
    rng = np.random.default_rng(5)
    base = NFAdaptiveController(model)
    c = NFAdaptiveController(model, gamma=random_spd(rng, base.n_a), leak=rng.uniform(0.01, 1, base.n_a), sigma=0.3)
    q, v, qd, vd, ad = (rng.normal(size=2) for _ in range(5))
    xhat = rng.normal(size=4)
    W_hat, W_true = (c.W_init + rng.normal(size=c.W_init.shape) for _ in range(2))
    _, _, W_dot = nf_law(q, v, qd, vd, ad, xhat, W_hat, c.W0, c.centers, c.inv_widths, c.r, c.r0, c.K,
                         c.rate_scale * c.rates, c.sigma, False, False, 1.0, c.gamma, c.leak)
    sig = c.signals(q[None], v[None], qd[None], vd[None], ad[None], np.concatenate([xhat, W_hat.ravel()])[None])
    Y, eta, Se = sig["Y"][0], sig["eta"][0], sig["Se"][0]
    Wt = W_true - W_hat
    lhs = -np.trace((W_dot / eta[:, None]) @ np.linalg.inv(c.gamma) @ Wt.T)
    rhs = -Se @ Wt @ Y - c.sigma * np.trace(((c.W0 - W_hat) * c.leak) @ Wt.T)
    assert lhs == pytest.approx(rhs, rel=1e-8)
    assert -np.trace((W_dot / eta[:, None]) @ Wt.T) != pytest.approx(rhs, rel=1e-3)  # Gamma^-1 is needed


def test_the_warmup_is_nondecreasing_from_phi0(model):
    c = NFAdaptiveController(model, warmup=(4.0, 0.01))
    phi = np.array([c.rate_factor(t) for t in np.linspace(0, 6, 61)])
    assert phi[0] == pytest.approx(0.01) and phi[-1] == 1.0 and np.all(np.diff(phi) >= 0)
    assert c.rate_factor(2.0) == pytest.approx(0.01 + 0.99 * 0.5)
    assert NFAdaptiveController(model).rate_factor(0.0) == 1.0


@pytest.mark.parametrize("bad", [{"gamma": -np.eye(56)}, {"gamma": np.eye(3)}, {"leak": np.zeros(56)},
                                 {"warmup": (0.0, 0.1)}, {"warmup": (1.0, 2.0)}, {"warmup": "soon"},
                                 {"initial_weights": np.full((2, 56), np.nan)}])
def test_bad_accuracy_options_are_refused_in_one_line(model, bad):
    with pytest.raises(InvalidInputError):
        NFAdaptiveController(model, **bad)


def test_the_nominal_task_fit_reproduces_rnea_along_x_d(model, arm):
    """Ridge 0: -W Y_d matches the nominal arm's RNEA along x_d to < 0.05 N m RMS (out of ~200); ridge 1e-6
    stays nearer W(0) and explains the torque 10x better than W(0)."""
    c = NFAdaptiveController(model)
    qd, vd, ad, Y = task_regressor(c, paper_scenario("fig2", arm).trajectory)
    tau = nominal_torque(arm, qd, vd, ad)
    # independent: Pinocchio's RNEA at three samples, by hand
    for i in (0, 400, 1000):
        np.testing.assert_allclose(tau[i], pin.rnea(arm.model, arm.data, qd[i], vd[i], ad[i]), rtol=1e-12)
    W, info = task_weights(c, Y, tau, ridge=0.0)
    resid = np.sqrt(np.mean((Y @ W.T + tau) ** 2, axis=0))
    assert np.all(resid < 0.05) and np.all(np.sqrt(np.mean(tau ** 2, axis=0)) > 50)
    assert info["cond_task"] > 1e6  # the ill-posedness the issue reports
    W1, info1 = task_weights(c, Y, tau, ridge=1e-6)
    assert info1["distance"] < info["distance"]
    assert np.all(np.array(info1["unexplained_rms"]) < np.array(info1["unexplained_rms_anchor"]) / 10)


def test_the_task_fit_floor_bounds_the_weight_of_a_column_the_task_hardly_fires(model, arm):
    """A column of Y_d scaled by 1e-20 (a rule the task hardly fires): without the floor its weight is ~1e20 (the
    unit-RMS scaling lets it carry torque); with the floor 1e-3 it stays near its anchor, the rest of the fit
    unchanged in kind. Independent: the same ridge solved as an augmented least-squares problem."""
    c = NFAdaptiveController(model)
    qd, vd, ad, Y = task_regressor(c, paper_scenario("fig2", arm).trajectory)
    tau = nominal_torque(arm, qd, vd, ad)
    Y = Y.copy()
    k = int(np.argmax(np.sqrt(np.mean(Y ** 2, axis=0))))
    Y[:, k] *= 1e-20
    W0, info0 = task_weights(c, Y, tau, ridge=1e-6, floor=0.0)
    W3, info3 = task_weights(c, Y, tau, ridge=1e-6, floor=1e-3)
    assert np.abs(W0[:, k]).max() > 1e15 and info0["columns_floored"] == 0
    assert np.abs(W3).max() < 1e6 and info3["columns_floored"] == 1
    # the augmented problem: rows [P; sqrt(ridge N) I] V^T = [-tau; sqrt(ridge N) (Wa D)^T], W = V / D
    D = np.sqrt(np.mean(Y ** 2, axis=0))
    D = np.maximum(D, 1e-3 * D.max())
    N, na = Y.shape
    g = np.sqrt(1e-6 * N)
    A = np.vstack([Y / D, g * np.eye(na)])
    b = np.vstack([-tau, g * (c.W_model * D).T])
    V = np.linalg.lstsq(A, b, rcond=None)[0]
    np.testing.assert_allclose(W3, V.T / D, rtol=1e-6, atol=1e-8 * np.abs(W3).max())
    # on the paper's fig2 no column is under the floor: the floor changes nothing there
    Yp = task_regressor(c, paper_scenario("fig2", arm).trajectory)[3]
    Wa, ia = task_weights(c, Yp, tau, floor=0.0)
    Wb, ib = task_weights(c, Yp, tau)
    assert ib["floor"] == 1e-3 and ib["columns_floored"] == 0
    np.testing.assert_array_equal(Wa, Wb)


@pytest.mark.parametrize("bad", [-1e-3, 1.5, float("nan")])
def test_a_bad_task_fit_floor_is_refused(model, arm, bad):
    c = NFAdaptiveController(model)
    Y = task_regressor(c, paper_scenario("fig2", arm).trajectory, samples=50)[3]
    with pytest.raises(InvalidInputError, match="floor"):
        task_weights(c, Y, np.zeros((Y.shape[0], 2)), floor=bad)


def test_the_model_torque_inverts_the_ts_model(model, arm):
    """model_torque gives the u with which the T-S model's forward Eq. (7) predicts q_d''
    (independent: TSModel.acceleration)."""
    c = NFAdaptiveController(model)
    qd, vd, ad, _ = task_regressor(c, paper_scenario("fig2", arm).trajectory, samples=200)
    u = model_torque(model, qd, vd, ad)
    np.testing.assert_allclose(model.acceleration(np.concatenate([qd, vd], axis=1), u), ad, atol=1e-9)
    # and it is not the identified weights' torque (rule-wise inverses blended) nor RNEA
    W0_torque = -(task_regressor(c, paper_scenario("fig2", arm).trajectory, samples=200)[3] @ c.W_model.T)
    assert np.sqrt(np.mean((W0_torque - u) ** 2)) > 0.1


def test_task_gamma_is_spd_keeps_the_mean_gain_and_adds_the_bias_block(model, arm):
    c = NFAdaptiveController(model)
    Y = task_regressor(c, paper_scenario("fig2", arm).trajectory)[3]
    G0 = task_gamma(c, Y)
    assert np.linalg.eigvalsh(G0)[0] > 0
    assert np.mean(np.einsum("tk,kl,tl->t", Y, G0, Y)) == pytest.approx(np.mean(np.sum(Y * Y, axis=1)), rel=1e-9)
    G = task_gamma(c, Y, bias_gain=30.0)
    np.testing.assert_allclose(G - G0, np.diag(block_values(c, (0, 0, 30))), atol=1e-9 * np.abs(G0).max())
    assert np.count_nonzero(block_values(c, (0, 0, 1))) == c.m


def test_the_default_nf_is_the_recipe(arm):
    sc = paper_scenario("fig2", arm, duration=1.0)
    c = make_controller("nf", arm, scenario=sc, preset={})
    plain = make_controller("nf", arm, scenario=sc, preset={}, initial_weights="identified", gamma=None, leak=None,
                            rate_factors=None, warmup=None)
    np.testing.assert_array_equal(c.rates, plain.rates)  # the paper's c_j, times rate_factors in the law
    # the composite law's sigma (Sec. 12), no per-joint rate factor
    nf = PRESETS["nf"]
    np.testing.assert_array_equal(c.rate_factors, np.ones(c.n))
    assert c.sigma == nf.law.sigma and c.warmup == (nf.warmup.time, nf.warmup.phi0)
    np.testing.assert_array_equal(c.leak[-c.m:], nf.leak.blocks[2])
    assert np.linalg.eigvalsh(c.gamma)[0] > 0
    assert not np.allclose(c.W_init, c.W_model) and np.array_equal(c.W0, c.W_init)
    np.testing.assert_array_equal(plain.W_init, plain.W_model)
    assert plain.gamma is None and plain.leak is None and plain.warmup is None
    assert c.parameters()["accuracy"]["initial_weights"] == "task-nominal"
    # nf-paper keeps the paper as written
    p = make_controller("nf-paper", arm, scenario=sc)
    assert p.gamma is None and p.leak is None and p.warmup is None and np.array_equal(p.W_init, p.W_model)
    with pytest.raises(InvalidInputError):
        accuracy_settings(c.model, arm, None, {"initial_weights": "oracle"})


def test_other_arms_get_the_same_law():
    """One law on every arm: on the UR5 (a one-rule model: no identification) the task W(0), Gamma, the leak,
    the warm-up and the composite term, no rate factor; an explicit option still wins."""
    ur5 = Arm.load("ur5")
    n = ur5.n
    model = TSModel(centers=np.zeros((1, 2 * n)), widths=np.ones((1, 2 * n)), A_bar=np.zeros((1, n, 2 * n)),
                    B_bar=np.eye(n)[None], b_bar=np.zeros((1, n)))
    c = make_controller("nf", ur5, model=model, preset={})
    assert c.gamma is not None and np.all(c.rate_factors == 1.0) and c.leak is not None and c.warmup is not None
    assert c.composite is not None and not np.allclose(c.W_init, c.W_model)
    forced = make_controller("nf", ur5, model=model, preset={}, gamma=None, rate_factors=(1.0, 2.0))
    assert forced.gamma is None and forced.rate_factors.tolist() == [1.0] + [2.0] * (n - 1)


class EvaluatePath(NFAdaptiveController):
    """The same controller through ``evaluate`` (a subclass that overrides it gets no compiled law)."""

    def evaluate(self, t, q, v, ref, z):
        return super().evaluate(t, q, v, ref, z)


RECIPE = {"composite": None, "sigma": 3e-3, "rate_factors": (1.0, 10.0)}  # Sec. 11, the default before Sec. 12


@pytest.mark.parametrize("extra", [RECIPE, {}])
def test_compiled_and_evaluate_runs_agree_with_the_recipe(arm, extra):
    """0.8 s of fig3 with the recipe: warm-up phi(t) (the kernel's clock from Kernel.with_dt), Gamma, Sigma;
    and the default (the composite law of Sec. 12, whose onset ramp has its clock from Kernel.with_dt too)."""
    sc = paper_scenario("fig3", arm, duration=0.8)
    c = make_controller("nf", arm, scenario=sc, **extra)
    e = EvaluatePath.__new__(EvaluatePath)
    e.__dict__.update(c.__dict__)
    assert e.kernel() is None and c.kernel() is not None
    rc, re_ = simulate(sc, c, dt=2e-3), simulate(sc, e, dt=2e-3)
    np.testing.assert_allclose(rc.q, re_.q, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(rc.tau, re_.tau, rtol=1e-8, atol=1e-8 * np.abs(re_.tau).max())


@pytest.mark.slow
def test_the_default_nf_reaches_the_issue_goal_on_fig2(arm):
    """Issue 12's goal, fig2: last-10 s RMS at most 1e-3 rad per joint (measured 7.3e-7 / 4.6e-7 with the preset
    nf-two_link; the recipe of Sec. 11 1.7e-4 / 6.5e-5), below slotine-li (4.4e-3 / 2.8e-3)."""
    sc = paper_scenario("fig2", arm, duration=50.0)
    m = tracking_metrics(simulate(sc, make_controller("nf", arm, scenario=sc)))
    assert max(m.rms_last10) < 1e-3 and min(m.rms_last10) > 1e-8


@pytest.mark.slow  # a 7 s NF run through the CLI
def test_simulate_json_reports_the_regressor_condition(capsys, arm):
    """``nf-pin simulate --json``: cond(Y) along the run for NF controllers, none for the others. With
    x-hat = x_d (the default) Y(t) is the task regressor, so 7 s of the run (more than one 2 pi s period)
    give cond(Y_d) over one period (independent: task_regressor at other sample times) within 20 %."""
    code = main(["simulate", "two_link", "--controller", "nf", "--duration", "7", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    c = make_controller("nf", arm, scenario=paper_scenario("fig2", arm))
    Y = task_regressor(c, paper_scenario("fig2", arm).trajectory)[3]
    sv = np.linalg.svd(Y / np.sqrt(np.mean(Y ** 2, axis=0)), compute_uv=False)
    assert out["regressor_condition"] == pytest.approx(sv[0] / sv[-1], rel=0.2)
    assert 1e6 < out["regressor_condition"] < 1e11
    assert main(["simulate", "two_link", "--controller", "pd", "--duration", "0.2", "--json"]) == 0
    assert "regressor_condition" not in json.loads(capsys.readouterr().out)


def test_lyapunov_along_uses_gamma_inverse_and_the_warmup(model, arm):
    """The weight term of (A.1) with the options: Gamma = 2 I halves it (Gamma^-1, not Gamma), the warm-up
    divides it by phi(t) (eta(t) = phi(t) eta); the other three terms do not depend on them."""
    sc = paper_scenario("fig2", arm, duration=0.3)
    base = NFAdaptiveController(model)
    run = simulate_recording(sc, base, dt=1e-3)
    W_ref = base.W_init + 0.5
    ref = lyapunov_along(base, run, W_ref=W_ref)
    for opts, factor in (({"gamma": 2.0 * np.eye(base.n_a)}, np.full(len(run.result.t), 0.5)),
                         ({"warmup": (1.0, 0.1)}, 1.0 / (0.1 + 0.9 * run.result.t))):
        c = NFAdaptiveController(model, **opts)
        tr = lyapunov_along(c, run, W_ref=W_ref)
        np.testing.assert_allclose(tr.weights, ref.weights * factor, rtol=1e-10)
        np.testing.assert_allclose(tr.se + tr.s0 + tr.qe, ref.se + ref.s0 + ref.qe, rtol=1e-12)


@pytest.mark.parametrize("case", range(6))
def test_a_variant_without_terms_runs_the_plain_kernel_with_the_same_numbers(case):
    """No Gamma, Sigma, warm-up or composite term: the kernel is built without them (NFPlainParams, nf_plain_stage)
    and gives the full kernel's numbers bit for bit (the same operations), for each reading of (37) and (20)."""
    rng = np.random.default_rng(300 + case)
    model = random_tsmodel(rng, 2 + case % 2, 3 + case % 3)
    c = NFAdaptiveController(model, sigma=0.05, rate_scale=0.3, rates=rng.uniform(50, 300, size=model.n),
                             rate_norm=("max_entry", "l2", "sup")[case % 3],
                             xhat_dynamics="ts_model" if case >= 3 else "reference",
                             premise="plant" if case == 4 else "nf")
    ker = c.kernel()
    assert isinstance(ker.params, NFPlainParams) and ker.law is not nf_stage
    p = ker.params
    full = NFParams(W0=p.W0, centers=p.centers, inv_widths=p.inv_widths, gains=p.gains, sigma=p.sigma,
                    learn=p.learn, premise_plant=p.premise_plant, rate_offset=p.rate_offset, rate_norm=p.rate_norm,
                    ts_model=p.ts_model, state=np.array([0.0, 1.0, 1.0]), work=np.zeros_like(p.work))
    n = c.n
    for _ in range(3):
        q, v, qd, vd, ad = (rng.normal(size=n) for _ in range(5))
        W = c.W_init * (1 + 0.3 * rng.normal(size=c.W_init.shape))
        x = np.concatenate([q, v, rng.normal(size=2 * n), W.ravel()])
        R = np.zeros((3, 4, n))
        R[1] = np.stack([qd, vd, ad, np.zeros(n)])
        out = []
        for law, params in ((ker.law, p), (nf_stage, full)):
            B = np.full(buffer_size(n, x.size), np.nan)
            _, Xs, K, U, _ = stage_buffers(B, n)
            Xs[:] = x
            law(1, 1, B, R, np.zeros(0), params)
            out.append((U[1].copy(), K[1, 2 * n:].copy()))
        np.testing.assert_array_equal(out[0][0], out[1][0])
        np.testing.assert_array_equal(out[0][1], out[1][1])
    with_term = NFAdaptiveController(model, warmup=(1.0, 0.5))
    assert isinstance(with_term.kernel().params, NFParams)
