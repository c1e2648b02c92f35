r"""Gustafson-Kessel clustering with the improved covariance estimation of Babuska, van der Veen & Kaymak (2002).

Note on the norm-inducing matrix: the determinant is raised to the power
``1/d`` with ``d`` the *data dimension*, so that ``det(A_i) = rho_i``.  An
exponent ``1/m`` (a bug reported in pyFUME's GK) is only right by accident
when ``d == m`` and makes the centres collapse onto the data mean in 8-D or
14-D data.

A cluster whose covariance would lose more than ~8 significant digits of its
smallest eigenvalue to the engine's moment expansion (ill-conditioned relative
to its offset from the data mean, e.g. a cluster in a subspace) is recomputed
from explicitly centred data.  Determinants are computed from the (clipped)
eigenvalues in the log domain, so singular or ill-conditioned clusters in 14-D
do not under/overflow.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.clustering.checks import _check_float, _check_rho, _common_checks
from nf_pin.fuzzy.clustering.engine import _CHECK_FLOATS, _Kernels, _weights
from nf_pin.fuzzy.clustering.initialisation import _initial_partition
from nf_pin.fuzzy.clustering.result import GKResult

__all__ = ["gustafson_kessel"]

_EPS = np.finfo(float).eps
# Relative accuracy wanted for the smallest covariance eigenvalue before the
# moment expansion is replaced by an explicitly centred computation.
_EXPANSION_RTOL = 1e-8


def _logdet_root(lam: np.ndarray) -> float:
    """``det^(1/d)`` of a PSD matrix from its eigenvalues; 0 if singular."""
    if np.any(lam <= 0.0):
        return 0.0
    return float(np.exp(np.mean(np.log(lam))))


def _data_covariance(Z: np.ndarray) -> np.ndarray:
    """``cov(Z)`` (rows are samples, ``1/(N-1)``), accumulated over row blocks (no centred copy)."""
    n, d = Z.shape
    if n < 2:
        return np.zeros((d, d))
    mean = Z.mean(axis=0)
    rows = max(1, _CHECK_FLOATS // d)
    F0 = np.zeros((d, d))
    for a in range(0, n, rows):
        X = Z[a : a + rows] - mean
        F0 += X.T @ X
    F0 /= n - 1
    return 0.5 * (F0 + F0.T)


def _abs_floor(F0: np.ndarray) -> float:
    """Absolute eigenvalue floor, far below any meaningful scale of the data.

    Only engages for clusters whose covariance is (numerically) zero, e.g. a
    cluster of exact duplicates; it keeps ``F_i`` invertible.
    """
    scale = float(np.trace(F0)) / F0.shape[0]
    if not (scale > 0.0 and np.isfinite(scale)):
        scale = 1.0
    return max(scale * _EPS * _EPS, np.finfo(float).tiny / _EPS)


def _regularise(F: np.ndarray, gamma: float, g0: float, beta: float, floor_abs: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Improved covariance estimation (Babuška, van der Veen & Kaymak 2002).

    .. math::
        F \leftarrow (1-\gamma) F + \gamma \det(F_0)^{1/d} I, \qquad
        F = Q \Lambda Q^T, \quad
        \lambda_j \leftarrow \max(\lambda_j, \lambda_{\max}/\beta)

    (plus an absolute floor, see :func:`_abs_floor`).  ``F`` is one (d, d) matrix or a stack
    (c, d, d) of them.  Returns the clipped eigenvalues (ascending) and the eigenvectors.
    """
    d = F.shape[-1]
    if gamma > 0.0:
        F = (1.0 - gamma) * F + (gamma * g0) * np.eye(d)
    lam, Q = np.linalg.eigh(F)
    lam_max = lam[..., -1:]
    with np.errstate(invalid="ignore"):
        floor = np.where(np.isfinite(lam_max) & (lam_max > 0.0), lam_max / beta, 0.0)
    return np.maximum(lam, np.maximum(floor, floor_abs)), Q



def gustafson_kessel(
    Z: Any,
    n_clusters: int,
    *,
    m: float = 2.0,
    rho: Any = None,
    gamma: float = 0.0,
    beta: float = 1e15,
    tol: float = 1e-6,
    max_iter: int = 200,
    init: Any = None,
    seed: Any = None,
) -> GKResult:
    r"""Gustafson–Kessel fuzzy clustering with improved covariance estimation.

    Minimises

    .. math::
        J(Z; U, V, \{A_i\}) = \sum_{i=1}^{c} \sum_{k=1}^{N} u_{ik}^m D_{ik}^2,
        \qquad D_{ik}^2 = (z_k - v_i)^T A_i (z_k - v_i),

    subject to :math:`\sum_i u_{ik} = 1`, :math:`u_{ik} \in [0, 1]` and
    :math:`\det A_i = \rho_i`, by alternating optimisation.  Iteration
    :math:`l` (Babuška 1998, Alg. 4.2), given :math:`U^{(l-1)}`:

    1. prototypes :math:`v_i = \sum_k u_{ik}^m z_k / \sum_k u_{ik}^m`;
    2. fuzzy covariances
       :math:`F_i = \sum_k u_{ik}^m (z_k - v_i)(z_k - v_i)^T / \sum_k u_{ik}^m`;
    3. improved estimation (Babuška, van der Veen & Kaymak 2002):
       :math:`F_i \leftarrow (1-\gamma) F_i + \gamma \det(F_0)^{1/d} I`
       with :math:`F_0 = \operatorname{cov}(Z)`, then
       :math:`F_i = Q_i \Lambda_i Q_i^T` and every eigenvalue below
       :math:`\lambda_{i,\max}/\beta` is raised to :math:`\lambda_{i,\max}/\beta`;
    4. distances with the norm-inducing matrix
       :math:`A_i = [\rho_i \det F_i]^{1/d} F_i^{-1}` (``d`` = data
       dimension, so :math:`\det A_i = \rho_i`), i.e.
       :math:`D_{ik}^2 = [\rho_i \det F_i]^{1/d} \,
       \| \Lambda_i^{-1/2} Q_i^T (z_k - v_i) \|^2`;
    5. memberships
       :math:`u_{ik} = 1 / \sum_j (D_{ik}/D_{jk})^{2/(m-1)}`; if
       :math:`D_{ik} = 0` for some clusters, sample :math:`k` gets membership
       1 shared equally among those clusters and 0 in the others;

    until :math:`\max_{ik} |u^{(l)}_{ik} - u^{(l-1)}_{ik}| < \text{tol}`.
    :math:`\det F_i` is evaluated as :math:`\exp(\sum_j \log\lambda_{ij})`
    from the clipped eigenvalues, so it neither under- nor overflows.

    With ``gamma = 0`` and ``beta = inf`` every step is an exact minimiser of
    ``J`` in its block of variables, so the objective history
    :math:`J(U^{(l)}, V^{(l)}, A^{(l)})` is non-increasing (the default
    ``beta = 1e15`` practically never binds on non-degenerate data).

    Parameters
    ----------
    Z : array_like, shape (N, d)
        Data, one sample per row.  Must be finite.
    n_clusters : int
        Number of clusters ``c``, ``1 <= c <= N``.
    m : float, default 2.0
        Fuzziness exponent, ``m > 1``.
    rho : float or array_like of shape (c,), optional
        Cluster volumes :math:`\rho_i > 0` (default all 1).
    gamma : float in [0, 1], default 0.0
        Weight of the scaled identity matrix mixed into each covariance.
    beta : float >= 1, default 1e15
        Maximal condition number of each covariance (``inf`` disables the
        clipping except for an absolute floor far below the data scale that
        keeps an exactly singular :math:`F_i` invertible).
    tol : float, default 1e-6
        Termination tolerance on the partition change.
    max_iter : int, default 200
        Maximal number of iterations (``>= 1``).
    init : None, {'kmeans++', 'random'} or array_like of shape (c, N), optional
        Initial partition.  An array is validated (shape, finite,
        non-negative, no all-zero column) and its columns are normalised to
        sum to 1.  ``None``/``'kmeans++'`` (default): greedy k-means++
        seeding of ``c`` centres among the samples on per-feature
        standardised data (first centre uniform, the next ones drawn with
        probability proportional to the squared distance to the nearest
        chosen centre, best of ``2 + ln c`` candidates), converted into a
        partition with the FCM membership formula.  ``'random'``: uniform
        random memberships with normalised columns (as in Babuška's
        toolbox).
    seed : int, numpy.random.Generator or None, optional
        Seed of ``np.random.default_rng`` for the initialisation; the same
        seed gives the same result.

    Returns
    -------
    GKResult
        ``centers`` and ``covariances`` (after step 3) are recomputed from
        the returned partition.

    Raises
    ------
    nf_pin.exceptions.InvalidInputError
        If ``Z`` is not a finite 2-D array, ``n_clusters`` is not in
        ``[1, N]``, ``m <= 1``, ``gamma`` not in ``[0, 1]``, ``beta < 1``,
        ``rho`` not positive, ``tol < 0``, ``max_iter < 1`` or ``init`` is
        malformed.

    Notes
    -----
    Cost per iteration is :math:`O(c N d^2)` flops in one compiled pass over the data
    (:mod:`nf_pin.fuzzy.clustering.kernels`: distances through the triangular factor
    :math:`R_i` of :math:`A_i = R_i^T R_i`, memberships, and the moments of the new weights for the
    next iteration), on two fixed halves in two threads from 16 384 samples on; ``benchmarks/run.py``
    measures it beside :func:`~nf_pin.fuzzy.clustering.reference.reference_gustafson_kessel`.
    The results equal the reference's to rounding (``tests/test_clustering.py``: partition within
    1e-9 relative, 1e-12 absolute) and do not depend on the number of CPUs.
    Memberships below 1e-150 are set to exactly 0 (they would otherwise make
    the arithmetic crawl through denormal numbers).
    """
    Z, c, m, tol, max_iter = _common_checks(Z, n_clusters, m, tol, max_iter)
    n, d = Z.shape
    rho_arr = _check_rho(rho, c)
    gamma = _check_float("gamma", gamma)
    if not (0.0 <= gamma <= 1.0):
        raise InvalidInputError(f"gamma must be in [0, 1]; got {gamma}.")
    beta = _check_float("beta", beta)
    if not (beta >= 1.0):
        raise InvalidInputError(f"beta (maximal condition number) must be >= 1; got {beta}.")

    F0 = _data_covariance(Z)
    g0 = _logdet_root(np.linalg.eigvalsh(F0)) if gamma > 0.0 else 0.0
    floor_abs = _abs_floor(F0)
    log_rho_d = np.log(rho_arr) / d

    ker = _Kernels(Z, c)
    Vg = np.zeros((c, d))  # centres relative to the data mean
    covs = np.empty((c, d, d))
    R = np.zeros((c, d, d))  # upper-triangular distance factors, A_i = R_i^T R_i

    def prototypes(S: np.ndarray, U: np.ndarray, scale: np.ndarray) -> None:
        """Steps 1-3 and the distance factors from the moments ``S`` of ``(U**m) / scale``, all
        clusters at once (stacked ``eigh`` and ``qr``)."""
        s = S[:, d, d]  # sums of the weights
        ok = (s > 0.0) & np.isfinite(s)  # the others are empty: keep the previous centre, use cov(Z)
        s_ok = np.where(ok, s, 1.0)
        S = np.where(ok[:, None, None], S, 0.0)
        V = S[:, :d, d] / s_ok[:, None]
        F = S[:, :d, :d] / s_ok[:, None, None] - V[:, :, None] * V[:, None, :]
        F = np.where(ok[:, None, None], 0.5 * (F + F.transpose(0, 2, 1)), F0)
        lam, Q = _regularise(F, gamma, g0, beta, floor_abs)
        err = 64.0 * _EPS * (np.einsum("ij,ij->i", V, V) + np.abs(np.trace(F, axis1=1, axis2=2)))
        for i in np.flatnonzero(ok & (err > _EXPANSION_RTOL * lam[:, 0])):
            Fi = ker.centred_cov(_weights(U[i], m) / scale[i], V[i], float(s[i]))
            lam[i], Q[i] = _regularise(Fi, gamma, g0, beta, floor_abs)
        Vg[ok] = V[ok]
        covs[:] = (Q * lam[:, None, :]) @ Q.transpose(0, 2, 1)
        # A_i = (rho_i det F_i)^(1/d) F_i^-1 = M M^T with M = Q diag(sqrt(scale/lam)); the QR
        # factorisation M^T = Q' R gives A_i = R^T R with R upper triangular, without forming A_i
        M = Q * np.sqrt(np.exp(log_rho_d + np.mean(np.log(lam), axis=1))[:, None] / lam)[:, None, :]
        R[:] = np.linalg.qr(M.transpose(0, 2, 1), mode="r")

    try:
        # the initial partition is a fresh array: the passes overwrite it with each new partition
        U = _initial_partition(init, Z, c, m, seed)
        S, scale = ker.gk_moments(U, m)
        objective: list[float] = []
        converged = False
        for _ in range(max_iter):
            prototypes(S, U, scale)
            S, scale, obj, delta = ker.gk_pass(R, Vg, U, m)
            objective.append(obj)
            if delta < tol:
                converged = True
                break
        prototypes(S, U, scale)  # centres and covariances of the returned partition
    finally:
        ker.close()
    n_iter = len(objective)
    return GKResult(
        centers=Vg + ker.mean,
        partition=U,
        covariances=covs.copy(),
        n_iter=n_iter,
        converged=converged,
        objective=np.asarray(objective, dtype=float),
        m=m,
        method="gk",
        rho=rho_arr,
    )
