r"""Fuzzy clustering: Gustafson–Kessel (GK) and fuzzy c-means (FCM).

The GK algorithm partitions data into fuzzy clusters of different shape and
orientation by giving every cluster its own Mahalanobis-type norm, scaled so
that all norms enclose the same (or a prescribed) volume.  It is the product-
space clustering step used to build Takagi–Sugeno antecedents for the
neuro-fuzzy controller.

Formulation follows Babuška; the covariance safeguards follow Babuška, van der
Veen & Kaymak (2002):

* D. E. Gustafson and W. C. Kessel, "Fuzzy clustering with a fuzzy covariance
  matrix", *Proc. IEEE CDC*, 1979, pp. 761–766.
* R. Babuška and H. B. Verbruggen, "Constructing fuzzy models by product space
  clustering", in *Fuzzy Model Identification*, Springer, 1997, pp. 53–90.
* R. Babuška, *Fuzzy Modeling for Control*, Kluwer, 1998, ch. 4.
* R. Babuška, P. J. van der Veen and U. Kaymak, "Improved covariance estimation
  for Gustafson–Kessel clustering", *Proc. FUZZ-IEEE*, 2002, pp. 1081–1085.
* J. C. Bezdek, *Pattern Recognition with Fuzzy Objective Function
  Algorithms*, Plenum, 1981 (fuzzy c-means).

Note on the norm-inducing matrix: the determinant is raised to the power
``1/d`` with ``d`` the *data dimension*, so that ``det(A_i) = rho_i``.  Some
implementations (e.g. pyFUME) use ``1/m``, which is only correct by accident
when ``d == m`` and makes every centre collapse onto the data mean in higher
dimensions.

Numerics: everything is vectorised over samples; the only Python loop runs
over the (few) clusters.  Peak extra memory is two ``N x d`` work buffers plus
a handful of ``c x N`` arrays.  Determinants are computed from the (clipped)
eigenvalues in the log domain, so ill-conditioned or singular clusters in
14-D do not under/overflow, and a sample lying exactly on a centre gets full
membership (shared among coinciding centres) instead of NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nf_pin.exceptions import InvalidInputError

__all__ = ["GKResult", "gustafson_kessel", "fuzzy_c_means"]

_EPS = np.finfo(float).eps
# A weight row whose largest entry is below this is rescaled before use, so
# that u**m of far-away samples cannot underflow into denormals.
_RESCALE_BELOW = 1e-100


# ---------------------------------------------------------------------------
# result type
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class GKResult:
    r"""Result of :func:`gustafson_kessel` or :func:`fuzzy_c_means`.

    The dataclass is frozen and its arrays are made read-only.

    Attributes
    ----------
    centers : ndarray, shape (c, d)
        Cluster prototypes :math:`v_i`, computed from the returned partition.
    partition : ndarray, shape (c, N)
        Fuzzy partition matrix :math:`U = [u_{ik}]`; every column sums to 1.
    covariances : ndarray, shape (c, d, d)
        Fuzzy covariance matrices :math:`F_i` computed from the returned
        partition (for GK after the improved estimation: mixing with the data
        covariance and eigenvalue clipping; for FCM the raw fuzzy
        covariances).
    n_iter : int
        Number of iterations performed.
    converged : bool
        Whether :math:`\max_{ik} |u^{(l)}_{ik} - u^{(l-1)}_{ik}| < \text{tol}`
        was reached within ``max_iter`` iterations.
    objective : ndarray, shape (n_iter,)
        History of the objective
        :math:`J = \sum_i \sum_k u_{ik}^m D_{ik}^2` evaluated after each
        membership update.
    m : float
        Fuzziness exponent used.
    method : str
        ``"gk"`` or ``"fcm"``.
    """

    centers: np.ndarray
    partition: np.ndarray
    covariances: np.ndarray
    n_iter: int
    converged: bool
    objective: np.ndarray
    m: float = 2.0
    method: str = "gk"
    rho: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        for name in ("centers", "partition", "covariances", "objective", "rho"):
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False

    @property
    def n_clusters(self) -> int:
        """Number of clusters ``c``."""
        return int(self.centers.shape[0])

    @property
    def labels(self) -> np.ndarray:
        """Hard assignment ``argmax_i u_ik`` of every sample, shape (N,)."""
        return np.argmax(self.partition, axis=0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary (arrays as nested lists)."""
        return {
            "method": self.method,
            "m": float(self.m),
            "n_clusters": self.n_clusters,
            "centers": self.centers.tolist(),
            "partition": self.partition.tolist(),
            "covariances": self.covariances.tolist(),
            "n_iter": int(self.n_iter),
            "converged": bool(self.converged),
            "objective": self.objective.tolist(),
            "rho": None if self.rho is None else self.rho.tolist(),
        }


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------
def _as_data(Z: Any) -> np.ndarray:
    try:
        arr = np.asarray(Z, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"Z must be a numeric (N, d) array; got {type(Z).__name__} ({exc}).") from None
    if arr.ndim != 2:
        raise InvalidInputError(f"Z must be a 2-D (N, d) array with samples as rows; got shape {arr.shape}.")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InvalidInputError(f"Z must have at least one sample and one feature; got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise InvalidInputError(f"Z contains {bad} non-finite value(s) (NaN or inf); clean the data first.")
    return np.ascontiguousarray(arr)


def _check_int(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidInputError(f"{name} must be an integer; got {value!r}.")
    value = int(value)
    if value < lo or (hi is not None and value > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise InvalidInputError(f"{name} must be {rng}; got {value}.")
    return value


def _check_float(name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a real number; got {value!r}.") from None
    if np.isnan(out):
        raise InvalidInputError(f"{name} must not be NaN.")
    return out


def _common_checks(Z: Any, n_clusters: Any, m: Any, tol: Any, max_iter: Any) -> tuple[np.ndarray, int, float, float, int]:
    Z = _as_data(Z)
    n = Z.shape[0]
    c = _check_int("n_clusters", n_clusters, 1)
    if c > n:
        raise InvalidInputError(f"n_clusters must be <= the number of samples N={n}; got {c}.")
    m = _check_float("m", m)
    if not (np.isfinite(m) and m > 1.0):
        raise InvalidInputError(f"fuzziness exponent m must be finite and > 1; got {m}.")
    tol = _check_float("tol", tol)
    if not (tol >= 0.0):
        raise InvalidInputError(f"tol must be >= 0; got {tol}.")
    max_iter = _check_int("max_iter", max_iter, 1)
    return Z, c, m, tol, max_iter


def _check_init(init: Any, c: int, n: int) -> np.ndarray:
    try:
        U = np.array(init, dtype=float)  # copy: never modify the caller's array
    except (TypeError, ValueError):
        raise InvalidInputError("init must be a numeric (n_clusters, N) partition matrix.") from None
    if U.shape != (c, n):
        raise InvalidInputError(
            f"init must have shape (n_clusters, N) = ({c}, {n}); got {U.shape}."
            + (" (Did you pass it transposed?)" if U.shape == (n, c) else "")
        )
    if not np.all(np.isfinite(U)):
        raise InvalidInputError("init contains non-finite values (NaN or inf).")
    if np.any(U < 0.0):
        raise InvalidInputError("init memberships must be non-negative.")
    col = U.sum(axis=0)
    if np.any(col <= 0.0):
        k = int(np.flatnonzero(col <= 0.0)[0])
        raise InvalidInputError(f"init column {k} sums to 0: every sample needs a positive membership somewhere.")
    U /= col
    return U


def _check_rho(rho: Any, c: int) -> np.ndarray:
    if rho is None:
        return np.ones(c)
    try:
        r = np.asarray(rho, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"rho must be a positive scalar or a length-{c} array; got {rho!r}.") from None
    if r.ndim == 0:
        r = np.full(c, float(r))
    if r.shape != (c,):
        raise InvalidInputError(f"rho must be a scalar or have shape ({c},); got shape {r.shape}.")
    if not np.all(np.isfinite(r) & (r > 0.0)):
        raise InvalidInputError("rho (cluster volumes) must be finite and > 0.")
    return r.copy()


# ---------------------------------------------------------------------------
# building blocks
# ---------------------------------------------------------------------------
def _memberships(D2: np.ndarray, m: float) -> np.ndarray:
    r"""Membership update from squared distances (c x N).

    .. math:: u_{ik} = \Big[\sum_j (D_{ik}/D_{jk})^{2/(m-1)}\Big]^{-1}

    evaluated as :math:`r_{ik}^{-p} / \sum_j r_{jk}^{-p}` with
    :math:`r_{ik} = D_{ik}^2 / \min_j D_{jk}^2 \ge 1` and
    :math:`p = 1/(m-1)`, which cannot overflow.  A column with a zero
    distance gives membership 1, shared equally among the clusters at zero
    distance, and 0 elsewhere.
    """
    p = 1.0 / (m - 1.0)
    dmin = D2.min(axis=0)
    zero = dmin <= 0.0
    any_zero = bool(zero.any())
    if any_zero:
        dmin = np.where(zero, 1.0, dmin)
    # Zero-distance columns produce inf/NaN here and are overwritten below.
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        R = D2 / dmin  # >= 1 in the other columns, may be +inf
        if p == 1.0:
            np.reciprocal(R, out=R)
        else:
            np.power(R, -p, out=R)
        R /= R.sum(axis=0)
    if any_zero:
        cols = np.flatnonzero(zero)
        hit = (D2[:, cols] <= 0.0).astype(float)
        R[:, cols] = hit / hit.sum(axis=0)
    return R


def _weights(U: np.ndarray, m: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (W, sqrt(W)) with W = U**m, using cheap paths for m = 2."""
    if m == 2.0:
        return U * U, U
    sqrtW = np.power(U, 0.5 * m)
    return sqrtW * sqrtW, sqrtW


def _logdet_root(lam: np.ndarray) -> float:
    """``det^(1/d)`` of a PSD matrix from its eigenvalues; 0 if singular."""
    if lam.size == 0 or np.any(lam <= 0.0):
        return 0.0
    return float(np.exp(np.mean(np.log(lam))))


def _data_covariance(Z: np.ndarray) -> np.ndarray:
    n, d = Z.shape
    if n < 2:
        return np.zeros((d, d))
    F0 = np.cov(Z, rowvar=False).reshape(d, d)
    return 0.5 * (F0 + F0.T)


def _abs_floor(F0: np.ndarray) -> float:
    """Absolute eigenvalue floor, far below any physically meaningful scale.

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

    Returns the clipped eigenvalues (ascending) and eigenvectors.
    """
    d = F.shape[0]
    if gamma > 0.0:
        F = (1.0 - gamma) * F + (gamma * g0) * np.eye(d)
    lam, Q = np.linalg.eigh(F)
    lam_max = lam[-1] if lam.size else 0.0
    floor = lam_max / beta if (np.isfinite(lam_max) and lam_max > 0.0) else 0.0
    floor = max(floor, floor_abs)
    return np.maximum(lam, floor), Q


def _weighted_row(sqrtW_i: np.ndarray, W_i: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Rescale one weight row if it is tiny (centre/covariance are scale-invariant)."""
    wmax = float(W_i.max()) if W_i.size else 0.0
    if 0.0 < wmax < _RESCALE_BELOW:
        smax = float(sqrtW_i.max())
        sqrtW_i = sqrtW_i / smax
        W_i = sqrtW_i * sqrtW_i
    return sqrtW_i, W_i, float(W_i.sum())


def _kmeanspp_partition(Z: np.ndarray, c: int, m: float, rng: np.random.Generator) -> np.ndarray:
    """Greedy k-means++ seeding on standardised data, turned into an FCM partition."""
    n, d = Z.shape
    mu = Z.mean(axis=0)
    sd = Z.std(axis=0)
    sd[~(sd > 0.0)] = 1.0
    X = (Z - mu) / sd
    n_trials = 2 + int(np.log(c))
    buf = np.empty_like(X)

    def sqdist(x: np.ndarray) -> np.ndarray:
        np.subtract(X, x, out=buf)
        return np.einsum("ij,ij->i", buf, buf)

    centres = np.empty((c, d))
    centres[0] = X[rng.integers(n)]
    closest = sqdist(centres[0])
    for j in range(1, c):
        total = closest.sum()
        if not (total > 0.0):  # fewer distinct points than clusters
            idx = rng.integers(n, size=n_trials)
        else:
            cdf = np.cumsum(closest)
            idx = np.searchsorted(cdf, rng.random(n_trials) * cdf[-1], side="right")
            idx = np.minimum(idx, n - 1)
        best_pot, best_idx, best_closest = np.inf, int(idx[0]), closest
        for t in idx:
            cand = np.minimum(closest, sqdist(X[t]))
            pot = float(cand.sum())
            if pot < best_pot:
                best_pot, best_idx, best_closest = pot, int(t), cand
        centres[j] = X[best_idx]
        closest = best_closest
    D2 = np.empty((c, n))
    for i in range(c):
        D2[i] = sqdist(centres[i])
    return _memberships(D2, m)


def _initial_partition(init: Any, Z: np.ndarray, c: int, m: float, seed: Any) -> np.ndarray:
    n = Z.shape[0]
    if init is None or (isinstance(init, str) and init == "kmeans++"):
        return _kmeanspp_partition(Z, c, m, np.random.default_rng(seed))
    if isinstance(init, str):
        if init == "random":
            U = np.random.default_rng(seed).random((c, n))
            return U / U.sum(axis=0)
        raise InvalidInputError(f"init must be None, 'kmeans++', 'random' or a (c, N) array; got {init!r}.")
    return _check_init(init, c, n)


# ---------------------------------------------------------------------------
# Gustafson–Kessel
# ---------------------------------------------------------------------------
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
       dimension), i.e.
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
    ``J`` in its block of variables, so the objective history is
    non-increasing.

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
        clipping except for an absolute floor far below machine scale that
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
        random memberships with normalised columns (Babuška's toolbox).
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
    Cost per iteration is :math:`O(c N d^2)` flops with two ``N x d`` work
    buffers; no ``N x c x d x d`` tensor is formed.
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
    mean_z = Z.mean(axis=0)

    U = _initial_partition(init, Z, c, m, seed)
    W, sqrtW = _weights(U, m)

    buf1 = np.empty_like(Z)
    buf2 = np.empty_like(Z)
    V = np.tile(mean_z, (c, 1))
    covs = np.empty((c, d, d))
    D2 = np.empty((c, n))

    def update_prototypes(W: np.ndarray, sqrtW: np.ndarray, want_d2: bool) -> None:
        for i in range(c):
            sw, w, s = _weighted_row(sqrtW[i], W[i])
            if s > 0.0 and np.isfinite(s):
                V[i] = (w @ Z) / s
                np.subtract(Z, V[i], out=buf1)
                np.multiply(buf1, sw[:, None], out=buf2)
                F = (buf2.T @ buf2) / s
                F = 0.5 * (F + F.T)
            else:  # empty cluster: keep the previous centre, use the data covariance
                np.subtract(Z, V[i], out=buf1)
                F = F0
            lam, Q = _regularise(F, gamma, g0, beta, floor_abs)
            covs[i] = (Q * lam) @ Q.T
            if want_d2:
                # (rho det F)^(1/d) via logs; D2 = scale * ||Lambda^-1/2 Q^T zc||^2
                log_scale = log_rho_d[i] + np.mean(np.log(lam))
                M = Q * np.sqrt(np.exp(log_scale) / lam)
                np.matmul(buf1, M, out=buf2)
                np.einsum("ij,ij->i", buf2, buf2, out=D2[i])

    objective: list[float] = []
    converged = False
    n_iter = 0
    for n_iter in range(1, max_iter + 1):
        update_prototypes(W, sqrtW, want_d2=True)
        U_new = _memberships(D2, m)
        W, sqrtW = _weights(U_new, m)
        objective.append(float(np.einsum("ij,ij->", W, D2)))
        delta = float(np.max(np.abs(U_new - U)))
        U = U_new
        if delta < tol:
            converged = True
            break

    update_prototypes(W, sqrtW, want_d2=False)
    return GKResult(
        centers=V.copy(),
        partition=U,
        covariances=covs.copy(),
        n_iter=n_iter,
        converged=converged,
        objective=np.asarray(objective, dtype=float),
        m=m,
        method="gk",
        rho=rho_arr,
    )


# ---------------------------------------------------------------------------
# fuzzy c-means
# ---------------------------------------------------------------------------
def fuzzy_c_means(
    Z: Any,
    n_clusters: int,
    *,
    m: float = 2.0,
    tol: float = 1e-6,
    max_iter: int = 200,
    init: Any = None,
    seed: Any = None,
) -> GKResult:
    r"""Fuzzy c-means clustering (Bezdek 1981) with the Euclidean norm.

    Minimises :math:`J = \sum_i \sum_k u_{ik}^m \|z_k - v_i\|^2` subject to
    :math:`\sum_i u_{ik} = 1` by alternating

    .. math::
        v_i = \frac{\sum_k u_{ik}^m z_k}{\sum_k u_{ik}^m}, \qquad
        u_{ik} = \Big[\sum_j \big(D_{ik}/D_{jk}\big)^{2/(m-1)}\Big]^{-1},
        \quad D_{ik} = \|z_k - v_i\|,

    (zero distances handled as in :func:`gustafson_kessel`) until
    :math:`\max_{ik}|\Delta u_{ik}| < \text{tol}`.  All clusters share the
    same spherical norm, so FCM cannot adapt to elongated clusters of
    different orientation — the situation GK is made for.

    Parameters
    ----------
    Z, n_clusters, m, tol, max_iter, init, seed
        As in :func:`gustafson_kessel`.

    Returns
    -------
    GKResult
        ``covariances`` are the raw fuzzy covariances
        :math:`F_i = \sum_k u_{ik}^m (z_k-v_i)(z_k-v_i)^T / \sum_k u_{ik}^m`
        of the returned partition (``method == "fcm"``).

    Raises
    ------
    nf_pin.exceptions.InvalidInputError
        On malformed inputs (see :func:`gustafson_kessel`).
    """
    Z, c, m, tol, max_iter = _common_checks(Z, n_clusters, m, tol, max_iter)
    n, d = Z.shape
    U = _initial_partition(init, Z, c, m, seed)
    W, sqrtW = _weights(U, m)
    buf = np.empty_like(Z)
    V = np.tile(Z.mean(axis=0), (c, 1))
    D2 = np.empty((c, n))

    def centres(W: np.ndarray, sqrtW: np.ndarray) -> None:
        for i in range(c):
            _, w, s = _weighted_row(sqrtW[i], W[i])
            if s > 0.0 and np.isfinite(s):
                V[i] = (w @ Z) / s

    objective: list[float] = []
    converged = False
    n_iter = 0
    for n_iter in range(1, max_iter + 1):
        centres(W, sqrtW)
        for i in range(c):
            np.subtract(Z, V[i], out=buf)
            np.einsum("ij,ij->i", buf, buf, out=D2[i])
        U_new = _memberships(D2, m)
        W, sqrtW = _weights(U_new, m)
        objective.append(float(np.einsum("ij,ij->", W, D2)))
        delta = float(np.max(np.abs(U_new - U)))
        U = U_new
        if delta < tol:
            converged = True
            break

    centres(W, sqrtW)
    covs = np.zeros((c, d, d))
    buf2 = np.empty_like(Z)
    for i in range(c):
        sw, _, s = _weighted_row(sqrtW[i], W[i])
        if s > 0.0 and np.isfinite(s):
            np.subtract(Z, V[i], out=buf)
            np.multiply(buf, sw[:, None], out=buf2)
            F = (buf2.T @ buf2) / s
            covs[i] = 0.5 * (F + F.T)
    return GKResult(
        centers=V.copy(),
        partition=U,
        covariances=covs,
        n_iter=n_iter,
        converged=converged,
        objective=np.asarray(objective, dtype=float),
        m=m,
        method="fcm",
        rho=None,
    )
