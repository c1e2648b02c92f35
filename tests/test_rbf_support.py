"""The RBF network's cut-off (``RBFNNController(support=...)``): ``phi_k = 0`` where ``|q - c_k|^2 / w^2 > support``.

- the default leaves out values below ``e^{-30} = 9.4e-14`` of a Gaussian's peak, and a 5 s fig2 run with it is
  the run without a cut-off (``support = inf``) to 1e-12 of each quantity's largest magnitude on two_link and panda;
- the compiled stages and step against RK4 of ``rbf_law`` with a cut-off that leaves out about half the centres
  (the readable twin cuts the same Gaussians), continuous, at a sampling instant and held;
- each stage's basis kept for the step and cleared at its next call: steps whose stages keep other centres, a
  stage called twice, against RK4 of ``rbf_law``;
- :func:`~nf_pin.controllers.kernels.rbf.union_runs` (the runs of centres some stage kept) against a set union;
- a cut-off that is not a number > 0 is refused.
"""

from __future__ import annotations

import numpy as np
import pytest

from nf_pin import Arm, RBFNNController, make_controller, paper_scenario, simulate
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.kernels.rbf import clear_left, union_runs
from nf_pin.controllers.rbf_nn import DEFAULT_SUPPORT, rbf_law
from nf_pin.exceptions import InvalidInputError


def test_the_default_cut_off_leaves_out_values_below_its_bound():
    """Every Gaussian value left out is below ``e^{-DEFAULT_SUPPORT} < 1e-13`` of the peak (1); one just inside
    the cut-off is kept as it is."""
    assert np.exp(-DEFAULT_SUPPORT) < 1e-13
    arm = Arm.load("two_link")
    c = RBFNNController(arm, centers=np.zeros((2, 2)), width=1.0)
    assert c.support == DEFAULT_SUPPORT and c.parameters()["support"] == DEFAULT_SUPPORT
    n, N, L = c.n, c.neurons, c.L
    W = np.ones((n, N, L))
    zero = np.zeros(n)
    for a, kept in ((DEFAULT_SUPPORT * (1 - 1e-9), True), (DEFAULT_SUPPORT * (1 + 1e-9), False)):
        q = np.array([np.sqrt(a), 0.0])   # |q - c_k|^2 / w^2 = a for both centres
        u, W_dot = rbf_law(q, zero, q, zero, zero, W, c.centers, c.inv_width2, c.r, c.K, c.gamma, c.sigma)
        # psi = (0, 0, 0 x 4, 1): u_j = sum_k phi_k w_jk,L-1
        np.testing.assert_allclose(u, 2 * np.exp(-a) if kept else 0.0, rtol=1e-15, atol=0)


@pytest.mark.parametrize("arm_name", ["two_link", "panda"])
def test_a_run_with_the_cut_off_is_the_run_without_it(arm_name):
    """fig2, 5 s, the registry's options for the arm: the default cut-off against ``support = inf`` (every
    Gaussian kept, the kernel's numbers before the cut-off to rounding: ``tests/test_kernels.py``'s pins). Measured:
    q, v, tau and ``weights_norm`` within 1e-13 of their largest magnitude on both arms, the final weights within
    2.1e-13 (two_link) and 4.0e-12 (panda) of the largest weight (weights far from the path learn only where their
    Gaussian is below e^-30)."""
    arm = Arm.load(arm_name)
    sc = paper_scenario("fig2", arm, duration=5.0)
    runs = [simulate(sc, make_controller("rbf-nn", arm, scenario=sc, support=support), record_every=25,
                     record_internals=True)
            for support in (DEFAULT_SUPPORT, np.inf)]
    cut, full = runs
    assert not cut.diverged and not full.diverged, (cut.message, full.message)
    for what in ("q", "v", "tau"):
        ref = getattr(full, what)
        rel = np.abs(getattr(cut, what) - ref).max() / np.abs(ref).max()
        assert rel <= 1e-12, f"{arm_name} {what}: {rel:.2e} of its largest magnitude from the run without a cut-off"
    ref = full.internals["weights_norm"]
    rel = np.abs(cut.internals["weights_norm"] - ref).max() / ref.max()
    assert rel <= 1e-12, f"{arm_name} weights_norm: {rel:.2e}"
    n = arm.n
    W_cut, W_full = cut.final_state[2 * n:], full.final_state[2 * n:]
    rel = np.abs(W_cut - W_full).max() / np.abs(W_full).max()
    assert rel <= 1e-10, f"{arm_name} final weights: {rel:.2e} of the largest weight"


def _rk4_step(c, dt, W, stage_states, R, ks, ran, held):
    """One RK4 step of ``rbf_law`` with the controller's cut-off, as the simulator integrates it (``W_s = W + c_s
    k_{s-1}``, ``W + dt/6 (((k_0 + 2 k_1) + 2 k_2) + k_3)``); the stages after ``ran`` hold the last derivative,
    ``held`` the one before the step (sampled control). Returns the stages' torques, the step's end, the last
    derivative and how many centres each stage kept."""
    cs = (0.0, 0.5 * dt, 0.5 * dt, dt)
    us, ks_dot, kept = [], [], []
    for s in range(4):
        if s >= ran:
            ks_dot.append(ks_dot[-1] if ks_dot else held)
            continue
        Ws = W if s == 0 else W + cs[s] * ks_dot[-1]
        q, v = stage_states[s]
        r = R[ks[s]]
        u, W_dot = rbf_law(q, v, r[0], r[1], r[2], Ws, c.centers, c.inv_width2, c.r, c.K, c.gamma, c.sigma,
                           c.support)
        us.append(u)
        ks_dot.append(W_dot)
        kept.append(int(np.sum(np.sum((q - c.centers) ** 2, axis=1) * c.inv_width2 <= c.support)))
    return us, W + dt / 6 * (((ks_dot[0] + 2 * ks_dot[1]) + 2 * ks_dot[2]) + ks_dot[3]), ks_dot[-1], kept


def _stepped_kernel(c, dt, rng):
    """The controller's compiled kernel for a step ``dt`` with seeded references and weights: ``(kernel, params,
    R, the stages' reference rows, W, B)``, ``B`` NaN but the weights (``X[2n:]``)."""
    n = c.n
    ker = c.kernel()
    p = ker.with_dt(dt)
    R = rng.normal(size=(3, 4, n))
    W = rng.normal(size=c.shape)
    B = np.full(buffer_size(n, 2 * n + W.size), np.nan)
    stage_buffers(B, n)[0][2 * n:] = W.ravel()
    return ker, p, R, (0, 1, 1, 2), W, B


@pytest.mark.parametrize("arm_name", ["two_link", "ur5"])
def test_the_kernel_cuts_the_gaussians_rbf_law_cuts(arm_name):
    """Seeded centres on a path (runs of consecutive kept centres, gaps between them) and a cut-off at the median
    of the stage states' ``|q - c_k|^2 / w^2``: every stage's torque and the step's weights against RK4 of
    ``rbf_law`` to 1e-12, continuous, at a sampling instant and held."""
    rng = np.random.default_rng(23)
    arm = Arm.load(arm_name)
    n = arm.n
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    centers = np.stack([np.sin((j + 1) * t + j) for j in range(n)], axis=1)
    width = 0.6
    states = [(0.8 * np.sin(np.arange(n) + 0.01 * s), rng.normal(size=n)) for s in range(4)]
    support = float(np.median(np.sum((states[0][0] - centers) ** 2, axis=1))) / width ** 2
    c = RBFNNController(arm, centers=centers, width=width, gamma=30.0, sigma=0.3, K=rng.uniform(1, 10, n),
                        r=rng.uniform(1, 10, n), support=support)
    dt = 0.01
    ker, p, R, ks, W, B = _stepped_kernel(c, dt, rng)
    X, Xs, _, U, tau = stage_buffers(B, n)
    X[:2 * n] = np.concatenate(states[0])
    held = None
    for ran in (4, 1, 0):  # continuous, the sampling instant of sampled control, a held step
        us, W_end, held, kept = _rk4_step(c, dt, W, states, R, ks, ran, held)
        assert all(0 < k < c.neurons for k in kept), kept  # some centres kept, some cut
        for s in range(ran):
            Xs[:2 * n] = np.concatenate(states[s])
            ker.law(s, ks[s], B, R, None, p)
            np.testing.assert_allclose(U[s], us[s], rtol=1e-12, atol=1e-12 * np.abs(us[s]).max(),
                                       err_msg=f"{arm_name}, {ran} stages ran, stage {s}")
            np.testing.assert_allclose(tau, us[s] + R[ks[s], 3], rtol=1e-12, atol=1e-12 * np.abs(us[s]).max())
        ker.after_step(2, B, R, p)
        np.testing.assert_allclose(X[2 * n:], W_end.ravel(), rtol=1e-12, atol=1e-12 * np.abs(W_end).max(),
                                   err_msg=f"{arm_name}, {ran} stages ran: the step's weights")
        W = W_end


def test_a_stages_basis_from_an_earlier_call_does_not_reach_the_step():
    """Each stage keeps its basis ``phi_k psi`` for the step, zero on the centres it did not keep, and clears the
    rows it wrote at its previous call. Seeded steps whose four stages sit at different points of a path (each keeps
    other centres, their union wider than any one), a stage called twice in a step (the first call's centres not the
    second's) and a held step between: every step's weights against RK4 of ``rbf_law`` to 1e-12 (rows a stale basis
    reached would be off by the basis times ``c_m s_m``, of the order of the step's update)."""
    rng = np.random.default_rng(5)
    arm = Arm.load("two_link")
    n = arm.n
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    centers = np.stack([np.sin(t), np.cos(2 * t)], axis=1)
    c = RBFNNController(arm, centers=centers, width=0.3, gamma=30.0, sigma=0.3, support=4.0)
    dt = 0.01
    ker, p, R, ks, W, B = _stepped_kernel(c, dt, rng)
    X, Xs, _, U, tau = stage_buffers(B, n)
    held = None
    for step, (where, ran) in enumerate(((0.3, 4), (2.0, 4), (4.0, 1), (4.5, 0), (1.0, 4))):
        # the stages along the path: each keeps other centres
        states = [(np.array([np.sin(where + 0.25 * s), np.cos(2 * (where + 0.25 * s))]), rng.normal(size=n))
                  for s in range(4)]
        us, W_end, held, kept = _rk4_step(c, dt, W, states, R, ks, ran, held)
        X[:2 * n] = np.concatenate(states[0])
        for s in range(ran):
            if s == 1:  # stage 1 first at another point of the path (its centres left behind), then at its own
                Xs[:2 * n] = np.concatenate(states[3] if step % 2 else states[0])
                Xs[:n] += 0.4
                ker.law(s, ks[s], B, R, None, p)
            Xs[:2 * n] = np.concatenate(states[s])
            ker.law(s, ks[s], B, R, None, p)
            np.testing.assert_allclose(U[s], us[s], rtol=1e-12, atol=1e-12 * np.abs(us[s]).max())
        ker.after_step(2, B, R, p)
        np.testing.assert_allclose(X[2 * n:], W_end.ravel(), rtol=1e-12, atol=1e-12 * np.abs(W_end).max(),
                                   err_msg=f"step {step}, {ran} stages ran: the step's weights")
        W = W_end


def test_union_runs_is_the_union_of_the_stages_runs():
    """Seeded random kept sets of 37 centres for four stages (empty ones included), as their runs: the union's
    runs are sorted, disjoint, not adjacent, and cover the union of the sets exactly."""
    rng = np.random.default_rng(4)
    N = 37
    stride = N + 2
    for trial in range(200):
        sets = [rng.random(N) < rng.choice([0.0, 0.2, 0.5, 0.9]) for _ in range(4)]
        lists = np.zeros(4 * stride, dtype=np.int64)
        for s, keep in enumerate(sets):
            edges = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(int), [0]])))
            lists[s * stride] = edges.size // 2
            lists[s * stride + 1:s * stride + 1 + edges.size] = edges
        out = np.full(N + 1, -1, dtype=np.int64)
        m = union_runs(lists, stride, np.zeros(4, dtype=np.int64), out)
        runs = out[:2 * m].reshape(m, 2)
        covered = np.zeros(N, dtype=bool)
        for k0, k1 in runs:
            covered[k0:k1] = True
        assert np.array_equal(covered, np.logical_or.reduce(sets)), f"trial {trial}"
        assert np.all(runs[:, 0] < runs[:, 1]) and np.all(runs[1:, 0] > runs[:-1, 1]), f"trial {trial}: {runs}"


def _runs_of(keep: np.ndarray, size: int) -> np.ndarray:
    """A kept set as :func:`rbf_law_into` lists it: the count of runs, then their ``(start, stop)``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(int), [0]])))
    out = np.zeros(size, dtype=np.int64)
    out[0] = edges.size // 2
    out[1:1 + edges.size] = edges
    return out


def test_clear_left_zeroes_the_rows_of_the_old_runs_outside_the_new():
    """Seeded pairs of kept sets of 41 centres (empty and full ones included), rows of 3: the rows of centres in the
    old set and not in the new are zero, every other row untouched."""
    rng = np.random.default_rng(8)
    N, L = 41, 3
    for trial in range(300):
        old, new = (rng.random(N) < rng.choice([0.0, 0.3, 0.7, 1.0]) for _ in range(2))
        b = rng.normal(size=N * L)
        before = b.copy()
        clear_left(b, _runs_of(old, N + 2), _runs_of(new, N + 2), L)
        gone = np.repeat(old & ~new, L)
        assert np.all(b[gone] == 0.0) and np.array_equal(b[~gone], before[~gone]), f"trial {trial}"


@pytest.mark.parametrize("support", [0.0, -1.0, np.nan, "wide"])
def test_a_cut_off_that_is_not_a_positive_number_is_refused(support):
    with pytest.raises((InvalidInputError, ValueError), match="support"):
        RBFNNController(Arm.load("two_link"), n_centers=5, support=support)
