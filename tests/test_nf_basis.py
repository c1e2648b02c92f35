"""The NF kernel in Gamma's basis (``Z = W T``, ``nf_adaptive.gamma_basis``), held against the kernel on the weights.

- ``gamma_basis``: ``Sigma Gamma T = T Lambda`` and ``T T^{-1} = I`` on random SPD ``Gamma`` and positive leaks
  (hypothesis);
- one evaluation: the basis kernel's torque and ``z'`` (decoded, ``Kernel.decode``) equal the kernel on the
  weights' (and ``nf_law`` + ``composite_law``'s) at random states, to rounding, with and without the composite
  term; its internals equal ``||W||`` and ``||W - W(0)||`` computed from the decoded weights;
- a closed-loop run of the default ``nf`` on panda (3 s): the basis run and the run on the weights agree to
  rounding in ``q``, in the final state and in the recorded states and internals;
- where the basis is used (the rule of ``NFAdaptiveController.uses_basis``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_nf_accuracy import kernel_at, random_spd, random_tsmodel

from nf_pin import NFAdaptiveController, make_controller, paper_scenario, simulate
from nf_pin.arm import Arm
from nf_pin.controllers.base import Reference
from nf_pin.controllers.kernels.nf import nf_stage
from nf_pin.controllers.nf_adaptive import BASIS_WEIGHT_LIMIT, gamma_basis
from nf_pin.tasks.suite import make_suite


@settings(max_examples=30, deadline=None)
@given(na=st.integers(2, 40), seed=st.integers(0, 2 ** 31 - 1), with_leak=st.booleans())
def test_gamma_basis_diagonalises_sigma_gamma(na, seed, with_leak):
    rng = np.random.default_rng(seed)
    G = random_spd(rng, na)
    leak = rng.uniform(1e-3, 2.0, na) if with_leak else None
    T, T_inv, lam = gamma_basis(G, leak)
    Sigma = np.eye(na) if leak is None else np.diag(leak)
    np.testing.assert_allclose(T @ T_inv, np.eye(na), atol=1e-10)
    lhs = Sigma @ G @ T
    np.testing.assert_allclose(lhs, T * lam[None, :], atol=1e-10 * np.abs(lhs).max())
    assert np.all(lam > 0)  # Sigma Gamma is similar to an SPD matrix
    if leak is None:
        np.testing.assert_allclose(T.T @ T, np.eye(na), atol=1e-10)  # orthogonal without a leak


#: the optional terms the basis covers: Gamma and the leak, the warm-up, the composite term's gradient form with
#: Gamma_c = Gamma (its default "law")
BASIS_TERMS = [
    {"leak": "random"},
    {"leak": None, "warmup": (0.7, 0.05)},
    {"leak": "random", "warmup": (0.7, 0.05),
     "composite": {"lam": 30.0, "kappa": 1.5, "memory": 0.0, "scale": "warmup", "onset": (0.1, 0.9)}},
    {"leak": "random", "premise": "plant"},
]


def _controller(case: int, n: int = 3) -> NFAdaptiveController:
    rng = np.random.default_rng(40 + case)
    model = random_tsmodel(rng, n, 4)
    na = NFAdaptiveController(model).n_a
    opts = dict(BASIS_TERMS[case])
    if opts.get("leak") == "random":
        opts["leak"] = rng.uniform(1e-3, 2.0, na)
    return NFAdaptiveController(model, sigma=0.05, rate_scale=0.3, rates=rng.uniform(50, 300, size=n),
                                gamma=random_spd(rng, na), **opts)


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("case", range(len(BASIS_TERMS)))
def test_the_basis_kernel_is_the_kernel_on_the_weights(case, n, monkeypatch):
    c = _controller(case, n)
    assert c.uses_basis()
    rng = np.random.default_rng(case)
    runs = []
    for basis in (True, False):
        if not basis:
            monkeypatch.setattr(NFAdaptiveController, "uses_basis", lambda self: False)
        ker = c.kernel()
        assert (ker.encode is not None) == basis
        runs.append(ker)
    for trial in range(3):
        q, v, qd, vd, ad = (rng.normal(size=n) for _ in range(5))
        W = c.W_init * (1 + 0.3 * rng.normal(size=c.W_init.shape)) + 0.1 * rng.normal(size=c.W_init.shape)
        z = np.concatenate([rng.normal(size=2 * n), W.ravel(), rng.normal(size=c.state_size - 2 * n - n * c.n_a)])
        ref = Reference(qd, vd, ad)
        monkeypatch.undo()
        ub, dzb = kernel_at(c, q, v, ref, z, 700, 1e-3)       # in the basis (decoded)
        monkeypatch.setattr(NFAdaptiveController, "uses_basis", lambda self: False)
        uw, dzw = kernel_at(c, q, v, ref, z, 700, 1e-3)       # on the weights
        monkeypatch.undo()
        np.testing.assert_allclose(ub, uw, rtol=1e-11, atol=1e-11 * np.abs(uw).max(), err_msg=f"trial {trial}")
        np.testing.assert_allclose(dzb, dzw, rtol=1e-10, atol=1e-10 * np.abs(dzw).max(), err_msg=f"trial {trial}")
        ue, dze = c.evaluate(0.35, q, v, ref, z)               # the readable law (t = 700 half-steps of 0.5 ms)
        np.testing.assert_allclose(ub, ue, rtol=1e-11, atol=1e-11 * np.abs(ue).max())
        np.testing.assert_allclose(dzb, dze, rtol=1e-10, atol=1e-10 * np.abs(dze).max())
        # the internals from the encoded state: the norms of the decoded weights
        ker = runs[0]
        x = np.concatenate([q, v, ker.encode(z)])
        out = np.full(2, np.nan)
        ker.internals(x, n, out, ker.internal_params)
        np.testing.assert_allclose(out, [np.linalg.norm(W), np.linalg.norm(W - c.W_init)], rtol=1e-11)


def test_the_encoding_is_linear_and_inverted_by_the_decoding():
    c = _controller(2)
    ker = c.kernel()
    rng = np.random.default_rng(1)
    Z = rng.normal(size=(5, c.state_size))
    np.testing.assert_allclose(ker.decode(ker.encode(Z)), Z, atol=1e-11)
    enc = ker.encode(Z)
    np.testing.assert_array_equal(enc[:, :2 * c.n], Z[:, :2 * c.n])             # x-hat untouched
    n, m, na = c.n, c.m, c.n_a
    hi = 2 * n + n * na                   # the composite filters (F_1, F_2, F_x, F_theta, F_u, F_h, F_x-hat) from here
    ft, fu = hi + 4 * n * m, hi + 4 * n * m + m
    plant_side = np.r_[hi:ft, fu:fu + n]   # F_1, F_2, F_x, F_u: as they are
    np.testing.assert_array_equal(enc[:, plant_side], Z[:, plant_side])
    W = Z[0, 2 * n:hi].reshape(n, na)
    T, T_inv, _ = gamma_basis(c.gamma, c.leak)
    np.testing.assert_allclose(enc[0, 2 * n:hi], (W @ T).ravel(), rtol=1e-13, atol=1e-13)
    # the law's filtered regressor Y_r = (F_h, F_x-hat, F_theta): T^-1 Y_r, where Y_r is
    yr = np.r_[fu + n:fu + n + 3 * n * m, ft:ft + m]
    np.testing.assert_allclose(enc[0, yr], T_inv @ Z[0, yr], rtol=1e-12, atol=1e-12 * np.abs(T_inv @ Z[0, yr]).max())


@pytest.fixture(scope="module")
def panda() -> Arm:
    return Arm.load("panda")


def test_a_run_in_the_basis_is_the_run_on_the_weights(panda, monkeypatch):
    sc = paper_scenario("fig2", panda, duration=3.0)
    c = make_controller("nf", panda, scenario=sc)
    assert c.uses_basis()
    a = simulate(sc, c, record_controller_state=True, record_internals=True, record_every=50)
    monkeypatch.setattr(NFAdaptiveController, "uses_basis", lambda self: False)
    b = simulate(sc, c, record_controller_state=True, record_internals=True, record_every=50)
    assert not (a.diverged or b.diverged)
    err = np.abs(b.q - b.q_desired).max()
    assert 0 < np.abs(a.q - b.q).max() <= 1e-6 * err  # rounding apart, far below the tracking error
    zs = np.abs(b.controller_states).max()
    np.testing.assert_allclose(a.controller_states, b.controller_states, atol=1e-10 * zs)
    np.testing.assert_allclose(a.final_state, b.final_state, atol=1e-10 * np.abs(b.final_state).max())
    for k in ("weights_norm", "weights_change"):
        np.testing.assert_allclose(a.internals[k], b.internals[k], rtol=1e-9, atol=1e-12)
    assert b.internals["weights_change"][-1] > 1e-3 * b.internals["weights_norm"][-1]  # the weights did move


def test_where_the_basis_is_used(two_link, panda):
    assert make_controller("nf", panda).uses_basis()
    assert make_controller("nf", two_link).uses_basis()  # n = 2: one product with T^-1 against two with Gamma
    assert not make_controller("nf", panda, gamma=None).uses_basis()
    assert not make_controller("nf", panda, composite={"memory": 1.5}).uses_basis()  # the memory (R, Q) is W's
    assert not make_controller("nf-paper", panda).uses_basis()
    c = _controller(0)
    assert not NFAdaptiveController(c.model, gamma=c.gamma, xhat_dynamics="ts_model").uses_basis()


@pytest.mark.slow
def test_an_ill_conditioned_whitened_gamma_is_decomposed():
    """z1's test task 028: numpy's eigh (LAPACK syevd) fails to converge on its whitened Gamma (eigenvalues 0.036
    to 1.3e4); gamma_basis (scipy, syevr) decomposes it."""
    z1 = Arm.load("z1")
    task = next(t for t in make_suite(z1, "test", 50, 1) if t.name == "z1-test-s1-028")
    c = make_controller("nf", z1, scenario=task.scenario(z1))
    T, T_inv, lam = gamma_basis(c.gamma, c.leak)
    lhs = np.diag(c.leak) @ c.gamma @ T
    np.testing.assert_allclose(lhs, T * lam[None, :], atol=1e-9 * np.abs(lhs).max())
    np.testing.assert_allclose(T @ T_inv, np.eye(c.n_a), atol=1e-9)


def test_without_a_decomposition_the_kernel_runs_on_the_weights(monkeypatch):
    c = _controller(0)

    def fails(*args, **kwargs):
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    monkeypatch.setattr("nf_pin.controllers.nf_adaptive.gamma_basis", fails)
    ker = c.kernel()
    assert c.uses_basis() and ker.encode is None and ker.law is nf_stage


def test_weights_far_larger_than_a_run_has_stay_off_the_basis():
    """W(0) with entries above BASIS_WEIGHT_LIMIT (a task W(0) on rules the task never fires: panda-test-s1-007's
    1.6e24) would round in the basis at eps ||W|| ||T|| ||T^-1|| ||Y||: the kernel runs on the weights."""
    c = _controller(0)
    assert c.uses_basis()
    big = NFAdaptiveController(c.model, gamma=c.gamma, leak=c.leak, initial_weights=c.W_init * 1e20)
    assert np.abs(big.W_init).max() > BASIS_WEIGHT_LIMIT
    assert not big.uses_basis() and big.kernel().encode is None
