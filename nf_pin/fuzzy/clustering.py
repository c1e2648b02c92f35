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
``1/d`` with ``d`` the *data dimension*, so that ``det(A_i) = rho_i``.  An
exponent ``1/m`` (a bug reported in pyFUME's GK) is only right by accident
when ``d == m`` and makes the centres collapse onto the data mean in 8-D or
14-D data.

Numerics and cost: the samples are processed in blocks of 512 (in two
threads on two fixed halves of large data sets, so results do not depend on
the CPU count); no ``N x c x d x d`` or ``N x c x d`` array is formed.  Per
iteration, one blocked pass forms the ``(d+1)(d+2)/2`` distinct products of
every (centred, augmented) sample and contracts them with all clusters'
weights in one GEMM -- giving all weight sums, first and second moments about
the data mean -- and one more pass gives all squared distances with one GEMM
against the stacked norm factors.  Every block is centred on the fly into a
block buffer, so the data are never copied: peak extra memory is a few
``c x N`` arrays (partition, weights, distances and the membership update)
plus ``O(512 (c d + d^2) + c d^2)`` block buffers and covariances, i.e.
``O(N c + c d^2)``; the k-means++ seeding, the data covariance and the
finiteness check are blocked too.  A cluster whose covariance would lose more than ~8 significant
digits of its smallest eigenvalue to this moment expansion (ill-conditioned
relative to its offset from the data mean, e.g. a cluster in a subspace) is
recomputed from explicitly centred data.  Determinants are computed from the
(clipped) eigenvalues in the log domain, so singular or ill-conditioned
clusters in 14-D do not under/overflow, and a sample lying exactly on a
centre gets full membership (shared among coinciding centres) instead of NaN.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from nf_pin.exceptions import InvalidInputError

__all__ = ["GKResult", "gustafson_kessel", "fuzzy_c_means"]

_EPS = np.finfo(float).eps
# A weight row whose largest entry is below this is rescaled before use, so
# that u**m of far-away samples cannot underflow into denormals.
_RESCALE_BELOW = 1e-100
# Memberships below this are set to exactly 0.  They carry no information in
# double precision, and u**m and its products with the data would otherwise be
# denormal numbers, which make the arithmetic ~10x slower.  Columns still sum
# to 1 within c * 1e-150.
_U_FLOOR = 1e-150
# Weights u**m below this are set to 0 (only reachable for m > 2).
_W_FLOOR = 1e-290
# Rows per block of the blocked kernels (block buffers stay in cache).
_BLOCK = 512
# From this many samples on, the blocked kernels run on two fixed halves of
# the data in two threads (numpy and BLAS release the GIL).  The split does
# not depend on the number of CPUs, so results are bit-identical everywhere.
_PARALLEL_MIN_N = 16384
# Relative accuracy wanted for the smallest covariance eigenvalue before the
# moment expansion is replaced by an explicitly centred computation.
_EXPANSION_RTOL = 1e-8
# Floats per block of the passes that only stream over the data once
# (finiteness check, data covariance, k-means++ distances).
_CHECK_FLOATS = 1 << 16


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
    arr = np.ascontiguousarray(arr)
    rows = max(1, _CHECK_FLOATS // arr.shape[1])
    bad = sum(int(np.count_nonzero(~np.isfinite(arr[a : a + rows]))) for a in range(0, arr.shape[0], rows))
    if bad:
        raise InvalidInputError(f"Z contains {bad} non-finite value(s) (NaN or inf); clean the data first.")
    return arr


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
    distance, and 0 elsewhere.  Memberships below ``_U_FLOOR`` (1e-150) are
    set to 0.
    """
    p = 1.0 / (m - 1.0)
    dmin = D2.min(axis=0)
    if not np.isfinite(dmin).all():  # overflowed distances (absurd data scales)
        D2 = np.where(np.isfinite(dmin), D2, 1.0)
        dmin = np.where(np.isfinite(dmin), dmin, 1.0)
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
    if R.min() < _U_FLOOR:  # flush: see _U_FLOOR
        np.putmask(R, R < _U_FLOOR, 0.0)
    return R


def _weights(U: np.ndarray, m: float) -> np.ndarray:
    """``W = U**m`` with a cheap path for ``m = 2``."""
    if m == 2.0:
        return U * U  # >= 1e-300 or 0 thanks to _U_FLOOR
    W = np.power(U, m)
    if m > 2.0:
        np.putmask(W, W < _W_FLOOR, 0.0)
    return W


def _logdet_root(lam: np.ndarray) -> float:
    """``det^(1/d)`` of a PSD matrix from its eigenvalues; 0 if singular."""
    if lam.size == 0 or np.any(lam <= 0.0):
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

    (plus an absolute floor, see :func:`_abs_floor`).  Returns the clipped
    eigenvalues (ascending) and the eigenvectors.
    """
    d = F.shape[0]
    if gamma > 0.0:
        F = (1.0 - gamma) * F + (gamma * g0) * np.eye(d)
    lam, Q = np.linalg.eigh(F)
    lam_max = lam[-1]
    floor = lam_max / beta if (np.isfinite(lam_max) and lam_max > 0.0) else 0.0
    floor = max(floor, floor_abs)
    return np.maximum(lam, floor), Q


class _Kernels:
    """Blocked, optionally two-threaded passes over the (centred) samples.

    The data are not copied: each block of samples is centred and transposed
    into a block buffer with a row of ones appended, ``[Z_b - mean, 1]^T`` of
    shape (d+1, B), so that every elementwise operation runs along a
    contiguous axis.
    """

    def __init__(self, Z: np.ndarray, c: int) -> None:
        n, d = Z.shape
        self.n, self.d, self.c = n, d, c
        self.Z = Z
        self.mean = Z.mean(axis=0)
        self.block = max(1, min(_BLOCK, n))
        if n >= _PARALLEL_MIN_N:
            half = -(-n // 2 // self.block) * self.block
            self.parts = [(0, half), (half, n)]
        else:
            self.parts = [(0, n)]
        workers = min(len(self.parts), os.cpu_count() or 1)
        self.pool = ThreadPoolExecutor(workers) if workers > 1 else None
        d1 = d + 1
        self.n_prod = d1 * (d1 + 1) // 2  # products z~_j z~_l, j <= l, of the augmented sample
        self.offsets = np.r_[0, np.cumsum(np.arange(d1, 0, -1))]
        self.GT = np.kron(np.eye(c), np.ones((1, d)))  # c x (c d) block-sum matrix
        self._P = [np.empty((self.n_prod, self.block)) for _ in self.parts]
        self._Y = [np.empty((c * d, self.block)) for _ in self.parts]
        self._tmp = [np.empty((c, self.n_prod)) for _ in self.parts]
        self._Zb = [np.ones((d1, self.block)) for _ in self.parts]  # last row stays 1

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None

    def _run(self, fn: Callable[[int], Any]) -> list[Any]:
        if self.pool is None:
            return [fn(j) for j in range(len(self.parts))]
        futures = [self.pool.submit(fn, j) for j in range(len(self.parts))]
        return [f.result() for f in futures]  # fixed order: deterministic sums

    def _centred_block(self, j: int, a: int, b: int) -> np.ndarray:
        """``[Z[a:b] - mean, 1]^T``, (d+1, b-a), in part ``j``'s block buffer."""
        zb = self._Zb[j][:, : b - a]
        np.subtract(self.Z[a:b].T, self.mean[:, None], out=zb[: self.d])
        return zb

    def moments(self, W: np.ndarray) -> np.ndarray:
        r"""Weighted moments about the data mean for all clusters at once.

        Returns ``S`` of shape (c, d+1, d+1) with
        :math:`S_i = \sum_k w_{ik} a_k a_k^T`, :math:`a_k = [z_k - \bar z; 1]`,
        i.e. the second moments, the first moments (last column) and the
        weight sum (corner).  Per block, the ``(d+1)(d+2)/2`` distinct products
        of every sample are formed once and contracted with all clusters'
        weights in one GEMM.
        """
        c, d1, B, offs = self.c, self.d + 1, self.block, self.offsets

        def part(j: int) -> np.ndarray:
            lo, hi = self.parts[j]
            P, tmp = self._P[j], self._tmp[j]
            S = np.zeros((c, self.n_prod))
            for a in range(lo, hi, B):
                b = min(a + B, hi)
                zb = self._centred_block(j, a, b)
                p = P[:, : b - a]
                for r in range(d1):
                    np.multiply(zb[r:], zb[r], out=p[offs[r] : offs[r + 1]])
                np.matmul(W[:, a:b], p.T, out=tmp)
                S += tmp
            return S

        packed = sum(self._run(part))
        S = np.empty((c, d1, d1))
        for r in range(d1):
            S[:, r, r:] = packed[:, offs[r] : offs[r + 1]]
            S[:, r:, r] = packed[:, offs[r] : offs[r + 1]]
        return S

    def sqdist(self, Ma: np.ndarray, D2: np.ndarray) -> None:
        r"""``D2[i, k] = || [z~_k, 1] @ Ma[:, i d:(i+1) d] ||^2`` for all i, k."""
        B, GT = self.block, self.GT
        MaT = np.ascontiguousarray(Ma.T)

        def part(j: int) -> None:
            lo, hi = self.parts[j]
            Y = self._Y[j]
            for a in range(lo, hi, B):
                b = min(a + B, hi)
                y = Y[:, : b - a] if b - a == B else np.empty((Y.shape[0], b - a))
                np.matmul(MaT, self._centred_block(j, a, b), out=y)
                np.multiply(y, y, out=y)
                np.matmul(GT, y, out=D2[:, a:b])

        self._run(part)

    def first_moments(self, W: np.ndarray) -> np.ndarray:
        r""":math:`\sum_k w_{ik} (z_k - \bar z)` for all clusters, (c, d)."""
        B = self.block

        def part(j: int) -> np.ndarray:
            lo, hi = self.parts[j]
            out = np.zeros((self.c, self.d))
            for a in range(lo, hi, B):
                b = min(a + B, hi)
                out += W[:, a:b] @ self._centred_block(j, a, b)[: self.d].T
            return out

        return sum(self._run(part))

    def centred_cov(self, w: np.ndarray, v: np.ndarray, s: float) -> np.ndarray:
        r""":math:`\sum_k w_k (z_k - v)(z_k - v)^T / s` from explicitly centred data.

        ``v`` is relative to the data mean; blocks of ``_CHECK_FLOATS`` floats.
        """
        rows = max(1, _CHECK_FLOATS // self.d)
        F = np.zeros((self.d, self.d))
        for a in range(0, self.n, rows):
            X = self.Z[a : a + rows] - self.mean
            X -= v
            F += (X * w[a : a + rows, None]).T @ X
        F /= s
        return 0.5 * (F + F.T)


def _rescale_rows(W: np.ndarray) -> np.ndarray:
    """Divide rows whose largest weight is tiny by that weight (copy if needed).

    Centres and covariances are invariant to a per-cluster weight scale; this
    keeps far-away clusters' sums away from denormals.
    """
    wmax = W.max(axis=1)
    tiny = (wmax > 0.0) & (wmax < _RESCALE_BELOW)
    if not tiny.any():
        return W
    W = W.copy()
    W[tiny] /= wmax[tiny, None]
    return W


def _column_std(Z: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """``Z.std(axis=0)`` over row blocks: the same sequential sums, without an N x d temporary."""
    n, d = Z.shape
    rows = max(1, _CHECK_FLOATS // d)
    acc = np.zeros((1, d))
    for a in range(0, n, rows):
        x = Z[a : a + rows] - mu
        np.multiply(x, x, out=x)
        acc = np.add.reduce(np.concatenate([acc, x]), axis=0, keepdims=True)
    return np.sqrt(acc[0] / n)


def _kmeanspp_partition(Z: np.ndarray, c: int, m: float, rng: np.random.Generator) -> np.ndarray:
    """Greedy k-means++ seeding on standardised data, turned into an FCM partition."""
    n, d = Z.shape
    mu = Z.mean(axis=0)
    sd = _column_std(Z, mu)
    sd[~(sd > 0.0)] = 1.0
    n_trials = 2 + int(np.log(c))
    rows = max(1, _CHECK_FLOATS // d)
    buf = np.empty((2, min(rows, n), d))

    def sample(k: int) -> np.ndarray:
        return (Z[k] - mu) / sd

    def sqdist(xs: np.ndarray) -> np.ndarray:
        """Squared distances of every standardised sample to each row of ``xs``: (len(xs), N).

        The data are standardised block by block (no N x d copy), once for all of ``xs``.
        """
        out = np.empty((len(xs), n))
        for a in range(0, n, rows):
            b = min(a + rows, n)
            xb, tmp = buf[0, : b - a], buf[1, : b - a]
            np.subtract(Z[a:b], mu, out=xb)
            np.divide(xb, sd, out=xb)
            for i, x in enumerate(xs):
                np.subtract(xb, x, out=tmp)
                out[i, a:b] = np.einsum("ij,ij->i", tmp, tmp)
        return out

    centres = np.empty((c, d))
    centres[0] = sample(rng.integers(n))
    closest = sqdist(centres[:1])[0]
    for j in range(1, c):
        total = closest.sum()
        if not (total > 0.0):  # fewer distinct points than clusters
            idx = rng.integers(n, size=n_trials)
        else:
            cdf = np.cumsum(closest)
            idx = np.searchsorted(cdf, rng.random(n_trials) * cdf[-1], side="right")
            idx = np.minimum(idx, n - 1)
        best_pot, best_idx, best_closest = np.inf, int(idx[0]), closest
        dists = sqdist(np.array([sample(t) for t in idx]))
        for t, dist in zip(idx, dists):
            cand = np.minimum(closest, dist)
            pot = float(cand.sum())
            if pot < best_pot:
                best_pot, best_idx, best_closest = pot, int(t), cand
        centres[j] = sample(best_idx)
        closest = best_closest
    return _memberships(sqdist(centres), m)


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


def _iterate(
    U: np.ndarray,
    m: float,
    tol: float,
    max_iter: int,
    step: Callable[[np.ndarray, bool], None],
    D2: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, int, bool, list[float]]:
    """Alternating optimisation loop shared by GK and FCM.

    ``step(W, want_d2)`` updates the prototypes from the weights ``W = U**m``
    and (if asked) fills ``D2``.  Returns the final partition, its weights,
    the number of iterations, the convergence flag and the objective history.
    """
    W = _weights(U, m)
    objective: list[float] = []
    converged = False
    n_iter = 0
    for n_iter in range(1, max_iter + 1):
        step(W, True)
        U_new = _memberships(D2, m)
        W = _weights(U_new, m)
        objective.append(float(np.einsum("ij,ij->", W, D2)))
        diff = np.subtract(U_new, U, out=U)  # U is ours: reuse as buffer
        delta = float(np.max(np.abs(diff, out=diff)))
        U = U_new
        if delta < tol:
            converged = True
            break
    return U, W, n_iter, converged, objective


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
    Cost per iteration is :math:`O(c N d^2)` flops in two blocked passes over
    the data (see the module docstring); at ``N = 50 000``, ``d = 14``,
    ``c = 8`` one iteration takes about 20-25 ms on an idle two-core machine.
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
    Ma = np.empty((d + 1, c * d))
    D2 = np.empty((c, n))

    def step(W: np.ndarray, want_d2: bool) -> None:
        Wr = _rescale_rows(W)
        S = ker.moments(Wr)
        for i in range(c):
            s = float(S[i, d, d])  # sum of the weights
            if s > 0.0 and np.isfinite(s):
                v = S[i, :d, d] / s
                F = S[i, :d, :d] / s - np.outer(v, v)
                F = 0.5 * (F + F.T)
                lam, Q = _regularise(F, gamma, g0, beta, floor_abs)
                err = 64.0 * _EPS * (float(v @ v) + abs(float(np.trace(F))))
                if err > _EXPANSION_RTOL * lam[0]:
                    F = ker.centred_cov(Wr[i], v, s)
                    lam, Q = _regularise(F, gamma, g0, beta, floor_abs)
                Vg[i] = v
            else:  # empty cluster: keep the previous centre, use the data covariance
                lam, Q = _regularise(F0, gamma, g0, beta, floor_abs)
            covs[i] = (Q * lam) @ Q.T
            if want_d2:
                # A_i = (rho_i det F_i)^(1/d) F_i^-1 = M M^T with M = Q diag(sqrt(scale/lam))
                scale = np.exp(log_rho_d[i] + np.mean(np.log(lam)))
                M = Q * np.sqrt(scale / lam)
                Ma[:d, i * d : (i + 1) * d] = M
                Ma[d, i * d : (i + 1) * d] = -(Vg[i] @ M)
        if want_d2:
            ker.sqdist(Ma, D2)

    try:
        # no reference to the initial partition is kept here: _iterate reuses it as a buffer
        U, W, n_iter, converged, objective = _iterate(_initial_partition(init, Z, c, m, seed), m, tol, max_iter,
                                                      step, D2)
        step(W, False)
    finally:
        ker.close()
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
    ker = _Kernels(Z, c)
    Vg = np.zeros((c, d))
    Ma = np.zeros((d + 1, c * d))
    for i in range(c):
        Ma[:d, i * d : (i + 1) * d] = np.eye(d)
    D2 = np.empty((c, n))

    def step(W: np.ndarray, want_d2: bool) -> None:
        Wr = _rescale_rows(W)
        s_all = Wr.sum(axis=1)
        ok = (s_all > 0.0) & np.isfinite(s_all)
        num = ker.first_moments(Wr)
        Vg[ok] = num[ok] / s_all[ok, None]  # empty clusters keep their centre
        if want_d2:
            Ma[d] = -Vg.ravel()
            ker.sqdist(Ma, D2)

    try:
        # no reference to the initial partition is kept here: _iterate reuses it as a buffer
        U, W, n_iter, converged, objective = _iterate(_initial_partition(init, Z, c, m, seed), m, tol, max_iter,
                                                      step, D2)
        step(W, False)
        Wr = _rescale_rows(W)
        covs = np.zeros((c, d, d))
        for i in range(c):
            s = float(Wr[i].sum())
            if s > 0.0 and np.isfinite(s):
                covs[i] = ker.centred_cov(Wr[i], Vg[i], s)
    finally:
        ker.close()
    return GKResult(
        centers=Vg + ker.mean,
        partition=U,
        covariances=covs,
        n_iter=n_iter,
        converged=converged,
        objective=np.asarray(objective, dtype=float),
        m=m,
        method="fcm",
        rho=None,
    )
