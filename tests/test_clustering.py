"""Tests of nf_pin.fuzzy.clustering (Gustafson–Kessel and fuzzy c-means)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.stats import special_ortho_group

from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.clustering import GKResult, fuzzy_c_means, gustafson_kessel
from nf_pin.fuzzy.clustering.engine import _Kernels, _memberships
from nf_pin.fuzzy.clustering.initialisation import _initial_partition
from nf_pin.fuzzy.clustering.reference import reference_gustafson_kessel


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def two_tilted_lines(rng: np.random.Generator, n: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """Two long thin lines of different orientation, 3 apart: y = 0 and y = 3 + 0.2 x."""
    x1 = rng.uniform(-10, 10, n)
    x2 = rng.uniform(-10, 10, n)
    a = np.c_[x1, 0.15 * rng.normal(size=n)]
    b = np.c_[x2, 3.0 + 0.2 * x2 + 0.15 * rng.normal(size=n)]
    return np.vstack([a, b]), np.r_[np.zeros(n, int), np.ones(n, int)]


def blobs(rng, d, c, n_per, sizes, sep):
    """Gaussian blobs with random orientations, anisotropic shapes and distinct volumes."""
    centres, covs, parts, labels = [], [], [], []
    for i in range(c):
        Q = special_ortho_group.rvs(d, random_state=rng)
        lam = sizes[i] ** 2 * np.r_[4.0, np.logspace(0, -1.5, d - 1)]  # clear principal axis
        C = (Q * lam) @ Q.T
        mu = rng.normal(size=d)
        mu *= sep * (1 + i) / np.linalg.norm(mu)
        centres.append(mu)
        covs.append(C)
        parts.append(rng.multivariate_normal(mu, C, size=n_per))
        labels.append(np.full(n_per, i))
    return np.vstack(parts), np.concatenate(labels), np.array(centres), np.array(covs)


def hard_accuracy(labels: np.ndarray, truth: np.ndarray) -> float:
    """Accuracy of a hard assignment under the best cluster permutation."""
    k = max(labels.max(), truth.max()) + 1
    conf = np.zeros((k, k))
    np.add.at(conf, (labels, truth), 1)
    r, c = linear_sum_assignment(-conf)
    return conf[r, c].sum() / truth.size


def normalised(C: np.ndarray) -> np.ndarray:
    """Covariance scaled to unit determinant (shape and orientation only)."""
    return C / np.exp(np.mean(np.log(np.linalg.eigvalsh(C))))


def assert_valid(res: GKResult, n: int, c: int, d: int) -> None:
    assert res.centers.shape == (c, d)
    assert res.partition.shape == (c, n)
    assert res.covariances.shape == (c, d, d)
    for arr in (res.centers, res.partition, res.covariances, res.objective):
        assert np.all(np.isfinite(arr))
    assert np.all(res.partition >= 0.0) and np.all(res.partition <= 1.0)
    np.testing.assert_allclose(res.partition.sum(axis=0), 1.0, atol=1e-12)
    assert res.objective.shape == (res.n_iter,)
    assert 1 <= res.n_iter


def reference_gk(Z, U, m, n_iter, gamma=0.0, beta=np.inf, rho=None):
    """The package's readable GK (nf_pin.fuzzy.clustering.reference): partition, centres, covariances."""
    ref = reference_gustafson_kessel(Z, U, n_iter, m=m, gamma=gamma, beta=beta, rho=rho)
    return ref.partition, ref.centers, ref.covariances


def textbook_gk(Z, U, m, n_iter, gamma=0.0, beta=np.inf, rho=None):
    """Textbook GK (Babuska 1998, Alg. 4.2), written sample by sample with det/inv; the centres and
    covariances returned are those of the partition before the last iteration."""
    c, n = U.shape
    d = Z.shape[1]
    rho = np.ones(c) if rho is None else np.asarray(rho, float)
    F0 = np.cov(Z, rowvar=False)
    for _ in range(n_iter):
        W = U**m
        V = np.array([W[i] @ Z / W[i].sum() for i in range(c)])
        D2 = np.empty((c, n))
        covs = []
        for i in range(c):
            F = sum(W[i, k] * np.outer(Z[k] - V[i], Z[k] - V[i]) for k in range(n)) / W[i].sum()
            F = (1 - gamma) * F + gamma * np.linalg.det(F0) ** (1 / d) * np.eye(d)
            lam, Q = np.linalg.eigh(F)
            lam = np.maximum(lam, lam.max() / beta)
            F = (Q * lam) @ Q.T
            covs.append(F)
            A = (rho[i] * np.linalg.det(F)) ** (1.0 / d) * np.linalg.inv(F)
            for k in range(n):
                D2[i, k] = (Z[k] - V[i]) @ A @ (Z[k] - V[i])
        U = np.array([[1.0 / np.sum((D2[i, k] / D2[:, k]) ** (1 / (m - 1))) for k in range(n)] for i in range(c)])
    return U, V, np.array(covs)


# ---------------------------------------------------------------------------
# formulas against a direct reference implementation
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "m, gamma, beta, rho",
    [(2.0, 0.0, np.inf, None), (1.6, 0.3, 5.0, [1.0, 2.0, 0.5]), (2.5, 0.0, 1e15, [3.0, 1.0, 1.0])],
)
def test_matches_textbook_reference(m, gamma, beta, rho):
    rng = np.random.default_rng(7)
    d, n, c = 4, 60, 3
    Z = rng.normal(size=(n, d)) @ rng.normal(size=(d, d)) + 3.0
    Z[: n // 3] += 6.0
    U0 = rng.random((c, n))
    U0 /= U0.sum(axis=0)
    for it in (1, 4):
        U_ref, V_ref, F_ref = reference_gk(Z, U0, m, it, gamma=gamma, beta=beta, rho=rho)
        res = gustafson_kessel(Z, c, m=m, gamma=gamma, beta=beta, rho=rho, init=U0, max_iter=it, tol=0.0)
        assert res.n_iter == it and not res.converged
        np.testing.assert_allclose(res.partition, U_ref, rtol=1e-9, atol=1e-12)
    # returned centres/covariances are those of the returned partition
    _, V_next, F_next = reference_gk(Z, U_ref, m, 0, gamma=gamma, beta=beta, rho=rho)
    np.testing.assert_allclose(res.centers, V_next, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.covariances, F_next, rtol=1e-8, atol=1e-10)


def test_readable_reference_matches_the_textbook_loops():
    # the package's reference (one cluster at a time, vectorised over samples) against the loops
    rng = np.random.default_rng(11)
    Z = rng.normal(size=(40, 3)) @ rng.normal(size=(3, 3))
    Z[:15] += 5.0
    U0 = rng.random((3, 40))
    U0 /= U0.sum(axis=0)
    for m, gamma, beta, rho in [(2.0, 0.0, np.inf, None), (1.7, 0.4, 20.0, [1.0, 3.0, 0.5])]:
        U3, V2, F2 = textbook_gk(Z, U0, m, 3, gamma=gamma, beta=beta, rho=rho)
        np.testing.assert_allclose(reference_gk(Z, U0, m, 3, gamma=gamma, beta=beta, rho=rho)[0], U3,
                                   rtol=1e-10, atol=1e-12)
        _, V, F = reference_gk(Z, U0, m, 2, gamma=gamma, beta=beta, rho=rho)  # prototypes of U2
        np.testing.assert_allclose(V, V2, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(F, F2, rtol=1e-10, atol=1e-12)


def _random_gk_problem(seed: int, n: int, d: int, c: int) -> tuple[np.ndarray, np.ndarray]:
    """Anisotropic blobs with random offsets and a random initial partition."""
    rng = np.random.default_rng(seed)
    lab = rng.integers(c, size=n)
    shapes = rng.normal(size=(c, d, d)) * rng.uniform(0.2, 2.0, size=(c, 1, d))
    Z = rng.normal(scale=4.0, size=(c, d))[lab] + np.einsum("kj,kjl->kl", rng.normal(size=(n, d)), shapes[lab])
    U0 = rng.random((c, n)) + 4.0 * (np.arange(c)[:, None] == lab)  # a noisy version of the truth
    return Z, U0 / U0.sum(axis=0)


@pytest.mark.parametrize("seed", range(6))
def test_compiled_passes_match_the_readable_reference_on_random_problems(seed):
    rng = np.random.default_rng(100 + seed)
    n, d, c = int(rng.integers(50, 400)), int(rng.integers(1, 7)), int(rng.integers(1, 6))
    m = float(rng.choice([1.5, 2.0, 2.6]))
    gamma = float(rng.choice([0.0, 0.3]))
    beta = float(rng.choice([np.inf, 1e3]))
    rho = rng.uniform(0.5, 2.0, size=c)
    Z, U0 = _random_gk_problem(seed, n, d, c)
    for it in (1, 5):
        ref = reference_gustafson_kessel(Z, U0, it, m=m, rho=rho, gamma=gamma, beta=beta)
        res = gustafson_kessel(Z, c, m=m, rho=rho, gamma=gamma, beta=beta, init=U0, max_iter=it, tol=0.0)
        where = f"seed {seed}: n={n} d={d} c={c} m={m} gamma={gamma} beta={beta}, {it} iteration(s)"
        np.testing.assert_allclose(res.partition, ref.partition, rtol=1e-9, atol=1e-12, err_msg=where)
        np.testing.assert_allclose(res.centers, ref.centers, rtol=1e-9, atol=1e-9, err_msg=where)
        np.testing.assert_allclose(res.covariances, ref.covariances, rtol=1e-8, atol=1e-10, err_msg=where)
        np.testing.assert_allclose(res.objective, ref.objective, rtol=1e-9, err_msg=where)


def test_compiled_passes_match_the_reference_at_benchmark_shape_on_two_threads():
    # 20 000 samples: the passes run on two fixed halves in two threads; d = 14, c = 8 as benchmarked
    Z, U0 = _random_gk_problem(7, 20_000, 14, 8)
    ref = reference_gustafson_kessel(Z, U0, 3, beta=1e15)
    res = gustafson_kessel(Z, 8, init=U0, max_iter=3, tol=0.0)
    np.testing.assert_allclose(res.partition, ref.partition, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(res.centers, ref.centers, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.covariances, ref.covariances, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(res.objective, ref.objective, rtol=1e-10)
    # the result does not depend on how many threads ran the halves
    again = gustafson_kessel(Z, 8, init=U0, max_iter=3, tol=0.0)
    np.testing.assert_array_equal(again.partition, res.partition)


@pytest.mark.parametrize("d, c, m", [(1, 1, 2.0), (2, 3, 1.5), (5, 4, 2.0), (7, 5, 2.6), (9, 6, 2.0),
                                     (14, 8, 2.0), (15, 9, 1.7), (16, 7, 2.0)])
def test_fused_pass_is_the_formulas_for_every_remainder_of_its_unrolling(d, c, m):
    # kernels.gk_pass against the formulas in NumPy: distances R_i (x - v_i) (two rows and four
    # columns at a time), memberships, weights, objective, change, largest weights and the packed
    # moments (four clusters and two products at a time) -- d, c and the block count chosen so
    # that every remainder loop runs; one sample sits exactly on a centre (distance exactly 0)
    from nf_pin.fuzzy.clustering.kernels import _BLOCK, gk_pass

    rng = np.random.default_rng(10 * d + c)
    n = 2 * _BLOCK + 37
    Z = rng.normal(size=(n, d)) * rng.uniform(0.5, 3.0, size=d) + rng.normal(size=d)
    mean = Z.mean(axis=0)
    X = Z - mean
    V = rng.normal(size=(c, d))
    V[c - 1] = X[5]  # sample 5 lies on the last centre
    R = np.triu(rng.normal(size=(c, d, d))) + 3.0 * np.eye(d)
    R += np.tril(np.full((d, d), np.nan), -1)  # the lower triangle is never read
    U0 = rng.random((c, n))
    U0 /= U0.sum(axis=0)
    lo, hi = 3, n  # a range not starting at a block boundary
    U = U0.copy()
    acc, wmax = np.zeros((c, (d + 1) * (d + 2) // 2)), np.zeros(c)
    obj, delta = gk_pass(Z, mean, R, V, U, m, lo, hi, acc, wmax)

    Rt = np.nan_to_num(R)  # the upper triangle
    D2 = np.array([np.sum(((X[lo:hi] - V[i]) @ Rt[i].T) ** 2, axis=1) for i in range(c)])
    assert D2[c - 1, 5 - lo] == 0.0
    U_new = _memberships(D2, m)
    W = U_new**m
    np.testing.assert_array_equal(U[:, :lo], U0[:, :lo])  # outside the range: untouched
    np.testing.assert_allclose(U[:, lo:], U_new, rtol=1e-12, atol=1e-15)
    assert U[c - 1, 5] == 1.0 and np.all(U[: c - 1, 5] == 0.0)
    np.testing.assert_allclose(obj, np.sum(W * D2), rtol=1e-12)
    np.testing.assert_allclose(delta, np.max(np.abs(U_new - U0[:, lo:])), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(wmax, W.max(axis=1), rtol=1e-12)
    A = np.c_[X[lo:hi], np.ones(hi - lo)]
    rows, cols = np.triu_indices(d + 1)  # the packing: row by row, r <= j
    np.testing.assert_allclose(acc, np.einsum("ik,kp->ip", W, A[:, rows] * A[:, cols]), rtol=1e-11, atol=1e-12)


def test_cluster_of_tiny_weights_is_rescaled_not_lost():
    # cluster 1 starts with memberships 1e-60 everywhere (weights 1e-120, below the 1e-100 at which
    # the moments are recomputed from rescaled weights): the same centres and partition as the
    # reference, which sums the tiny weights as they are
    rng = np.random.default_rng(5)
    Z = np.vstack([rng.normal(size=(100, 3)), rng.normal(size=(100, 3)) + [6.0, 0.0, 0.0]])
    U0 = np.vstack([np.ones(200), np.full(200, 1e-60), rng.random(200)])
    U0 /= U0.sum(axis=0)
    for it in (1, 3):
        ref = reference_gustafson_kessel(Z, U0, it)
        res = gustafson_kessel(Z, 3, init=U0, max_iter=it, tol=0.0, beta=np.inf)
        np.testing.assert_allclose(res.partition, ref.partition, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.centers, ref.centers, rtol=1e-9, atol=1e-9)


def test_fcm_matches_textbook_reference():
    rng = np.random.default_rng(3)
    Z = rng.normal(size=(50, 3))
    Z[:20] += 4.0
    U = rng.random((2, 50))
    U /= U.sum(axis=0)
    res = fuzzy_c_means(Z, 2, m=1.8, init=U, max_iter=3, tol=0.0)
    for _ in range(3):
        W = U**1.8
        V = W @ Z / W.sum(axis=1, keepdims=True)
        D2 = ((Z[None] - V[:, None]) ** 2).sum(-1)
        U = 1.0 / ((D2[:, None, :] / D2[None, :, :]) ** (1 / 0.8)).sum(axis=1)
    np.testing.assert_allclose(res.partition, U, rtol=1e-10, atol=1e-13)
    W = U**1.8
    V = W @ Z / W.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(res.centers, V, rtol=1e-10, atol=1e-12)
    F1 = (W[1, :, None] * (Z - V[1])).T @ (Z - V[1]) / W[1].sum()
    np.testing.assert_allclose(res.covariances[1], F1, rtol=1e-10, atol=1e-12)
    assert res.method == "fcm"


# ---------------------------------------------------------------------------
# 1. line-shaped clusters: GK right, FCM wrong
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gk_separates_differently_oriented_lines_fcm_does_not(seed):
    Z, truth = two_tilted_lines(np.random.default_rng(seed))
    gk = gustafson_kessel(Z, 2, seed=seed)
    fcm = fuzzy_c_means(Z, 2, seed=seed)
    assert gk.converged
    assert hard_accuracy(gk.labels, truth) > 0.95
    assert hard_accuracy(fcm.labels, truth) < 0.8  # FCM cuts the lines into left/right halves
    # each GK cluster's principal axis follows its line: slopes 0 and 0.2
    slopes = []
    for F in gk.covariances:
        lam, Q = np.linalg.eigh(F)
        assert lam[-1] / lam[0] > 100.0  # long and thin
        slopes.append(Q[1, -1] / Q[0, -1])
    np.testing.assert_allclose(sorted(slopes), [0.0, 0.2], atol=0.02)
    np.testing.assert_allclose(sorted(gk.centers[:, 1]), [0.0, 3.0], atol=0.15)


# ---------------------------------------------------------------------------
# 2. anisotropic blobs in 8-D and 14-D: centres and shapes recovered
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "d, c, n_per, sizes, sep, seed",
    [(8, 4, 400, [1.0, 1.4, 0.8, 1.2], 15.0, 0), (8, 4, 400, [1.0, 1.4, 0.8, 1.2], 15.0, 3),
     (14, 3, 500, [1.0, 1.4, 0.8], 30.0, 1)],
)
def test_recovers_anisotropic_blobs_in_high_dimension(d, c, n_per, sizes, sep, seed):
    rng = np.random.default_rng(seed)
    Z, truth, mu, covs = blobs(rng, d, c, n_per, sizes, sep)
    res = gustafson_kessel(Z, c, seed=seed)
    assert_valid(res, Z.shape[0], c, d)
    assert res.converged
    assert hard_accuracy(res.labels, truth) > 0.99
    # no collapse: every centre is far from the data mean and from the others
    zbar = Z.mean(axis=0)
    assert np.linalg.norm(res.centers - zbar, axis=1).min() > 0.5 * sep
    gaps = np.linalg.norm(res.centers[:, None] - res.centers[None], axis=2) + np.eye(c) * 1e9
    assert gaps.min() > 0.5 * sep
    # match centres to the truth and compare
    rows, cols = linear_sum_assignment(np.linalg.norm(res.centers[:, None] - mu[None], axis=2))
    for a, b in zip(rows, cols, strict=True):
        assert np.linalg.norm(res.centers[a] - mu[b]) < 0.3 * sizes[b]
        true_shape = normalised(covs[b])
        err = np.linalg.norm(normalised(res.covariances[a]) - true_shape) / np.linalg.norm(true_shape)
        wrong = np.linalg.norm(np.eye(d) - true_shape) / np.linalg.norm(true_shape)
        assert wrong > 0.6  # the test data really are anisotropic
        assert err < 0.25
        axis_est = np.linalg.eigh(res.covariances[a])[1][:, -1]
        axis_true = np.linalg.eigh(covs[b])[1][:, -1]
        assert abs(axis_est @ axis_true) > 0.97
        # volume: fuzzy covariance determinant close to the true one (log scale)
        ld_est = np.linalg.slogdet(res.covariances[a])[1]
        ld_true = np.linalg.slogdet(covs[b])[1]
        assert abs(ld_est - ld_true) / d < 0.25


# ---------------------------------------------------------------------------
# 3. singular clusters: subspaces and exact duplicates
# ---------------------------------------------------------------------------
def singular_data(rng):
    t = rng.uniform(-3, 3, 80)
    line = np.array([10.0, 0.0, 0.0]) + t[:, None] * np.array([1.0, 2.0, -1.0]) / np.sqrt(6.0)
    ab = rng.uniform(-2, 2, (80, 2))
    plane = np.array([0.0, 10.0, 5.0]) + ab @ np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    dup = np.tile([[-10.0, -5.0, 3.0]], (40, 1))
    Z = np.vstack([line, plane, dup])
    return Z, np.r_[np.zeros(80, int), np.ones(80, int), np.full(40, 2)]


@pytest.mark.parametrize("gamma, beta", [(0.0, 1e15), (0.0, np.inf), (0.2, 1e15), (0.0, 100.0)])
def test_singular_and_duplicate_clusters_stay_finite(gamma, beta):
    Z, truth = singular_data(np.random.default_rng(5))
    with np.errstate(all="raise"):  # no silent overflow / invalid / division warnings
        res = gustafson_kessel(Z, 3, gamma=gamma, beta=beta, seed=1)
    assert_valid(res, Z.shape[0], 3, 3)
    np.testing.assert_allclose(res.covariances, res.covariances.transpose(0, 2, 1), rtol=0, atol=1e-14)
    if beta <= 100.0:  # (a 1e15-conditioned matrix cannot be checked after reconstruction)
        for F in res.covariances:
            lam = np.linalg.eigvalsh(F)
            assert lam.min() > 0.0 and lam.max() / lam.min() <= beta * (1 + 1e-6)
    dup = np.argmax(res.partition[:, -1])
    assert res.partition[dup, truth == 2].min() > 0.99
    if gamma > 0.0 or beta <= 100.0:
        assert hard_accuracy(res.labels, truth) == 1.0
    else:
        # gamma = 0, beta >= 1e15: the zero-volume duplicate cluster is inflated to unit
        # volume with the shape of its (rounding-level) contamination, a 1e15-conditioned
        # needle that can capture the odd point lying along it -- the degeneracy the
        # identity mixing (gamma > 0) of Babuska, van der Veen & Kaymak (2002) cures.
        assert hard_accuracy(res.labels, truth) >= 0.99


def test_flat_cluster_far_from_the_mean_keeps_full_precision():
    # cluster 0 lies exactly in the plane x = 1e4, 2e4 away (along its normal) from
    # cluster 1: expanding the covariance about the data mean would swamp its zero
    # variance with rounding noise ~eps * 1e8; the result must match the centred textbook
    # computation.
    rng = np.random.default_rng(4)
    flat = np.c_[np.zeros(30), rng.normal(size=(30, 2))] + [1e4, 0.0, 0.0]
    blob = rng.normal(size=(30, 3)) - [1e4, 0.0, 0.0]
    Z = np.vstack([flat, blob])
    U0 = np.repeat(np.eye(2), 30, axis=1)
    res = gustafson_kessel(Z, 2, init=U0, max_iter=2, tol=0.0, beta=1e12)
    U_ref, _, _ = reference_gk(Z, U0, 2.0, 2, beta=1e12)
    _, V_ref, F_ref = reference_gk(Z, U_ref, 2.0, 0, beta=1e12)
    np.testing.assert_allclose(res.partition, U_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.centers, V_ref, rtol=1e-12, atol=1e-9)
    assert F_ref[0, 0, 0] < 1e-11  # zero variance along x, clipped to lambda_max / beta
    np.testing.assert_allclose(res.covariances, F_ref, rtol=1e-7, atol=1e-14)


def test_data_in_a_subspace_with_identity_mixing():
    # all data in the plane z = 0: det(cov(Z)) = 0, so the mixed-in identity term vanishes
    rng = np.random.default_rng(2)
    Z = np.c_[rng.normal(size=(200, 2)) + np.repeat([[0, 0], [8, 0]], 100, axis=0), np.zeros(200)]
    res = gustafson_kessel(Z, 2, gamma=0.5, seed=0)
    assert_valid(res, 200, 2, 3)
    assert hard_accuracy(res.labels, np.repeat([0, 1], 100)) == 1.0


def test_all_points_identical_and_one_cluster():
    Z = np.ones((10, 4))
    for c in (1, 3):
        res = gustafson_kessel(Z, c, seed=0)
        assert_valid(res, 10, c, 4)
        np.testing.assert_allclose(res.partition, 1.0 / c)
        res = fuzzy_c_means(Z, c, seed=0)
        assert_valid(res, 10, c, 4)


def test_zero_distance_membership_is_shared_not_nan():
    D2 = np.array([[0.0, 1.0, 4.0], [0.0, 0.0, 1.0], [2.0, 3.0, 0.0], [1.0, 5.0, 8.0]])
    U = _memberships(D2, 2.0)
    np.testing.assert_array_equal(U[:, 0], [0.5, 0.5, 0.0, 0.0])
    np.testing.assert_array_equal(U[:, 2], [0.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(U[:, 1], [0.0, 1.0, 0.0, 0.0])  # one zero: it takes it all
    U = _memberships(np.array([[1e-300], [1.0]]), 2.0)  # tiny but non-zero: no overflow
    np.testing.assert_allclose(U[:, 0], [1.0, 0.0])
    # ordinary column: 1/D2 normalised
    U = _memberships(np.array([[1.0], [3.0]]), 2.0)
    np.testing.assert_allclose(U[:, 0], [0.75, 0.25])
    U = _memberships(np.array([[1.0], [4.0]]), 3.0)  # (D_i/D_j)^(2/(m-1)) = (1/4)^(1/2)
    np.testing.assert_allclose(U[:, 0], [2 / 3, 1 / 3])


def test_samples_on_the_centres_get_full_membership():
    Z = np.repeat([[0.0, 0.0], [5.0, 1.0]], 20, axis=0)  # two points, 20 copies each
    truth = np.repeat([0, 1], 20)
    for fn in (gustafson_kessel, fuzzy_c_means):
        res = fn(Z, 2, seed=0)
        assert_valid(res, 40, 2, 2)
        assert hard_accuracy(res.labels, truth) == 1.0
        assert res.partition.max(axis=0).min() > 1 - 1e-9


# ---------------------------------------------------------------------------
# 4. determinism
# ---------------------------------------------------------------------------
def test_same_seed_same_result_different_seed_same_partition():
    Z, _, _, _ = blobs(np.random.default_rng(11), 5, 3, 150, [1.0, 1.0, 1.0], 12.0)
    for fn in (gustafson_kessel, fuzzy_c_means):
        a, b = fn(Z, 3, seed=42), fn(Z, 3, seed=42)
        for name in ("centers", "partition", "covariances", "objective"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert a.n_iter == b.n_iter
        c = fn(Z, 3, seed=7)
        order = linear_sum_assignment(np.linalg.norm(a.centers[:, None] - c.centers[None], axis=2))[1]
        np.testing.assert_allclose(c.partition[order], a.partition, atol=1e-5)
        r1, r2 = fn(Z, 3, seed=3, init="random"), fn(Z, 3, seed=3, init="random")
        np.testing.assert_array_equal(r1.partition, r2.partition)


def test_generator_seed_is_accepted():
    Z, _ = two_tilted_lines(np.random.default_rng(0), 50)
    a = gustafson_kessel(Z, 2, seed=np.random.default_rng(9))
    b = gustafson_kessel(Z, 2, seed=np.random.default_rng(9))
    np.testing.assert_array_equal(a.partition, b.partition)


# ---------------------------------------------------------------------------
# 5. partition validity and descent
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("m", [2.0, 1.5, 3.0])
def test_partition_valid_and_objective_non_increasing(m):
    Z, _ = two_tilted_lines(np.random.default_rng(4), 200)
    for res in (
        gustafson_kessel(Z, 3, m=m, beta=np.inf, seed=0, init="random", tol=1e-9),
        fuzzy_c_means(Z, 3, m=m, seed=0, init="random", tol=1e-9),
    ):
        assert_valid(res, Z.shape[0], 3, 2)
        assert res.n_iter > 3
        J = res.objective
        assert np.all(np.diff(J) <= 1e-10 * np.abs(J[:-1])), np.diff(J).max()
        assert J[-1] < J[0]


def test_objective_is_the_gk_functional():
    rng = np.random.default_rng(1)
    Z = rng.normal(size=(40, 3))
    U0 = rng.random((2, 40))
    U0 /= U0.sum(axis=0)
    res = gustafson_kessel(Z, 2, init=U0, max_iter=1, tol=0.0)
    U1 = reference_gk(Z, U0, 2.0, 1, beta=1e15)[0]
    _, V1, F1 = reference_gk(Z, U0, 2.0, 0, beta=1e15)  # the prototypes of U0
    D2 = np.array(
        [
            [(z - V1[i]) @ (np.linalg.det(F1[i]) ** (1 / 3) * np.linalg.inv(F1[i])) @ (z - V1[i]) for z in Z]
            for i in range(2)
        ]
    )
    np.testing.assert_allclose(res.objective[0], np.sum(U1**2 * D2), rtol=1e-10)


# ---------------------------------------------------------------------------
# 6. init
# ---------------------------------------------------------------------------
def test_init_partition_is_honoured():
    rng = np.random.default_rng(8)
    Z, truth, _, _ = blobs(rng, 3, 3, 100, [1.0, 1.0, 1.0], 10.0)
    truth_U = np.eye(3)[truth].T
    res = gustafson_kessel(Z, 3, init=truth_U, max_iter=1)
    np.testing.assert_array_equal(res.labels, truth)  # started from, and kept, the truth labelling
    res = gustafson_kessel(Z, 3, init=truth_U)
    assert res.converged and res.n_iter <= 10
    np.testing.assert_array_equal(res.labels, truth)
    # a converged partition is a fixed point: one iteration
    again = gustafson_kessel(Z, 3, init=res.partition, tol=1e-5)
    assert again.converged and again.n_iter == 1
    # the init array is not modified, un-normalised columns are normalised
    scaled = 5.0 * truth_U
    keep = scaled.copy()
    res2 = gustafson_kessel(Z, 3, init=scaled, max_iter=1)
    np.testing.assert_array_equal(scaled, keep)
    np.testing.assert_allclose(res2.partition, gustafson_kessel(Z, 3, init=truth_U, max_iter=1).partition)
    # different init, different (one-step) result: the argument is really used
    other = np.roll(truth_U, 1, axis=0)
    assert not np.array_equal(gustafson_kessel(Z, 3, init=other, max_iter=1).labels, truth)
    fcm = fuzzy_c_means(Z, 3, init=truth_U, max_iter=1)
    np.testing.assert_array_equal(fcm.labels, truth)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.full((3, 10), 1 / 3), r"shape \(n_clusters, N\) = \(2, 10\)"),
        (np.full((10, 2), 0.5), "transposed"),
        (np.full((2, 9), 0.5), "shape"),
        (np.full(20, 0.5), "shape"),
        (np.where(np.eye(2, 10) > 0, np.nan, 0.5), "non-finite"),
        (np.r_[np.full((1, 10), -0.5), np.full((1, 10), 1.5)], "non-negative"),
        (np.c_[np.zeros((2, 1)), np.full((2, 9), 0.5)], "column 0 sums to 0"),
        ("bogus", "init must be"),
    ],
)
def test_bad_init_raises(bad, match):
    Z = np.random.default_rng(0).normal(size=(10, 2))
    for fn in (gustafson_kessel, fuzzy_c_means):
        with pytest.raises(InvalidInputError, match=match):
            fn(Z, 2, init=bad)


# ---------------------------------------------------------------------------
# 7. bad inputs
# ---------------------------------------------------------------------------
Z_OK = np.random.default_rng(0).normal(size=(20, 3))


@pytest.mark.parametrize(
    "Z, kwargs, match",
    [
        (np.ones(10), {}, "2-D"),
        (np.ones((2, 5, 3)), {}, "2-D"),
        (np.ones((0, 3)), {}, "at least one sample"),
        (np.where(np.eye(20, 3) > 0, np.nan, 1.0), {}, "non-finite"),
        (np.where(np.eye(20, 3) > 0, np.inf, 1.0), {}, "non-finite"),
        ([["a", "b"]], {}, "numeric"),
        (Z_OK, {"n_clusters": 0}, "n_clusters"),
        (Z_OK, {"n_clusters": 21}, "N=20"),
        (Z_OK, {"n_clusters": 2.5}, "integer"),
        (Z_OK, {"n_clusters": True}, "integer"),
        (Z_OK, {"m": 1.0}, "> 1"),
        (Z_OK, {"m": 0.5}, "> 1"),
        (Z_OK, {"m": np.nan}, "NaN"),
        (Z_OK, {"m": np.inf}, "finite"),
        (Z_OK, {"tol": -1.0}, "tol"),
        (Z_OK, {"max_iter": 0}, "max_iter"),
    ],
)
def test_bad_inputs_raise_package_error(Z, kwargs, match):
    kwargs = dict(kwargs)
    c = kwargs.pop("n_clusters", 2)
    for fn in (gustafson_kessel, fuzzy_c_means):
        with pytest.raises(InvalidInputError, match=match):
            fn(Z, c, **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rho": -1.0}, "rho"),
        ({"rho": [1.0, 2.0, 3.0]}, "rho"),
        ({"rho": [1.0, np.inf]}, "rho"),
        ({"gamma": 1.5}, "gamma"),
        ({"gamma": -0.1}, "gamma"),
        ({"beta": 0.5}, "beta"),
        ({"beta": np.nan}, "beta"),
    ],
)
def test_bad_gk_options_raise(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        gustafson_kessel(Z_OK, 2, **kwargs)


def test_package_error_is_a_value_error():
    with pytest.raises(ValueError):
        gustafson_kessel(Z_OK, 0)


# ---------------------------------------------------------------------------
# result object
# ---------------------------------------------------------------------------
def test_result_is_frozen_and_serialisable():
    Z, _ = two_tilted_lines(np.random.default_rng(0), 30)
    res = gustafson_kessel(Z, 2, seed=0, rho=[1.0, 2.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.n_iter = 3  # type: ignore[misc]
    with pytest.raises(ValueError):
        res.partition[0, 0] = 0.5
    d = json.loads(json.dumps(res.to_dict()))
    assert d["method"] == "gk" and d["n_clusters"] == 2 and d["n_iter"] == res.n_iter
    np.testing.assert_allclose(d["partition"], res.partition)
    np.testing.assert_allclose(d["covariances"], res.covariances)
    np.testing.assert_allclose(d["centers"], res.centers)
    assert d["rho"] == [1.0, 2.0] and isinstance(d["converged"], bool)
    assert len(d["objective"]) == res.n_iter
    assert json.loads(json.dumps(fuzzy_c_means(Z, 2, seed=0).to_dict()))["rho"] is None


def test_rho_sets_relative_cluster_volumes():
    # one elongated blob, two clusters started from the same partition
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(400, 3)) * [3.0, 1.0, 0.5]
    base = gustafson_kessel(Z, 2, seed=0)
    same = gustafson_kessel(Z, 2, rho=2.0, seed=0)
    np.testing.assert_allclose(same.partition, base.partition, atol=1e-9)  # a common rho is a no-op
    # det(A_1) = 8 det(A_0): cluster 1's distances double, so it keeps fewer samples
    res = gustafson_kessel(Z, 2, rho=[1.0, 8.0], init=base.partition)
    share = res.partition.sum(axis=1) / 400
    assert share[1] < base.partition[1].sum() / 400 - 0.05
    assert share[1] < 0.45


# ---------------------------------------------------------------------------
# 8. moderate-size smoke run
# ---------------------------------------------------------------------------
def test_smoke_50k_by_14_with_8_clusters():
    rng = np.random.default_rng(0)
    n, d, c = 50_000, 14, 8
    centres = rng.normal(scale=5.0, size=(c, d))
    lab = rng.integers(c, size=n)
    Z = centres[lab] + rng.normal(size=(n, d)) * rng.uniform(0.2, 2.0, size=(c, d))[lab]
    res = gustafson_kessel(Z, c, max_iter=3, seed=0)
    assert_valid(res, n, c, d)
    assert res.n_iter == 3
    assert np.all(np.isfinite(res.objective))


# ---------------------------------------------------------------------------
# 9. the split's building blocks: initialisation and the threaded engine
# ---------------------------------------------------------------------------
def _three_far_blobs(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 100.0, 50.0]])
    truth = np.repeat([0, 1, 2], 40)
    return centres[truth] + rng.normal(size=(120, 3)), truth


def test_kmeanspp_seeding_is_deterministic_per_seed_and_uses_samples_as_centres():
    Z, _ = _three_far_blobs()
    a, b = _initial_partition(None, Z, 3, 2.0, 5), _initial_partition("kmeans++", Z, 3, 2.0, 5)
    np.testing.assert_array_equal(a, b)  # None means k-means++; the same seed, the same partition
    assert not np.array_equal(a, _initial_partition(None, Z, 3, 2.0, 6))  # the seed is used
    np.testing.assert_allclose(a.sum(axis=0), 1.0, atol=1e-12)
    # every centre is a sample: that sample is at distance 0 from it, so it has membership exactly 1
    for i in range(3):
        assert np.any(a[i] == 1.0)


@pytest.mark.parametrize("seed", range(8))
def test_kmeanspp_spreads_the_centres_over_far_apart_blobs(seed):
    # D^2 sampling puts the next centre in another blob with probability ~1 - 1e-4; a uniform
    # choice of 3 samples would hit three different blobs only 2/9 of the time
    Z, truth = _three_far_blobs(seed)
    U = _initial_partition(None, Z, 3, 2.0, seed)
    assert hard_accuracy(np.argmax(U, axis=0), truth) == 1.0


def test_random_init_is_seeded_and_normalised():
    Z, _ = _three_far_blobs()
    a, b = _initial_partition("random", Z, 3, 2.0, 1), _initial_partition("random", Z, 3, 2.0, 1)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a.sum(axis=0), 1.0, atol=1e-12)
    assert not np.array_equal(a, _initial_partition("random", Z, 3, 2.0, 2))


@pytest.mark.parametrize("n", [1000, 20_000])  # one block pass, and two threads on two halves
def test_engine_moments_and_distances_match_direct_numpy(n):
    rng = np.random.default_rng(n)
    d, c = 5, 3
    Z = rng.normal(size=(n, d)) * [1.0, 2.0, 0.5, 3.0, 1.0] + 7.0
    W = rng.random((c, n))
    ker = _Kernels(Z, c)
    try:
        assert len(ker.parts) == (2 if n >= 16384 else 1)
        S = ker.moments(W)
        A = np.c_[Z - Z.mean(axis=0), np.ones(n)]  # [z - zbar, 1]
        np.testing.assert_allclose(S, np.einsum("ik,kj,kl->ijl", W, A, A), rtol=1e-11)
        np.testing.assert_allclose(ker.first_moments(W), W @ (Z - Z.mean(axis=0)), rtol=1e-11, atol=1e-9)
        M = rng.normal(size=(c, d, d))
        v = rng.normal(size=(c, d))
        Ma = np.empty((d + 1, c * d))
        for i in range(c):
            Ma[:d, i * d:(i + 1) * d] = M[i]
            Ma[d, i * d:(i + 1) * d] = -(v[i] @ M[i])
        D2 = np.empty((c, n))
        ker.sqdist(Ma, D2)
        X = Z - Z.mean(axis=0)
        direct = np.array([np.sum(((X - v[i]) @ M[i]) ** 2, axis=1) for i in range(c)])
        np.testing.assert_allclose(D2, direct, rtol=1e-10, atol=1e-10)
        w, s = W[1], float(W[1].sum())
        F = (w[:, None] * (X - v[1])).T @ (X - v[1]) / s
        np.testing.assert_allclose(ker.centred_cov(w, v[1], s), F, rtol=1e-11)
    finally:
        ker.close()
