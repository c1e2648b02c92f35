r"""The engine shared by GK and FCM: memberships, weights, blocked threaded passes, the iteration loop.

GK runs one compiled pass per iteration (:meth:`_Kernels.gk_pass`,
:mod:`nf_pin.fuzzy.clustering.kernels`: distances, memberships, objective, partition change and
the next moments in one sweep over the data, on the same two fixed halves in two threads); FCM
runs the NumPy passes below.

Numerics and cost of the NumPy passes: the samples are processed in blocks of 512 (in two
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
finiteness check are blocked too.  A sample lying exactly on a centre gets
full membership (shared among coinciding centres) instead of NaN.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from nf_pin.fuzzy.clustering.kernels import U_FLOOR, W_FLOOR, gk_pass, moments_pass

# A weight row whose largest entry is below this is rescaled before use, so
# that u**m of far-away samples cannot underflow into denormals.
_RESCALE_BELOW = 1e-100
# Memberships below U_FLOOR (1e-150) are set to exactly 0.  They carry no
# information in double precision, and u**m and its products with the data
# would otherwise be denormal numbers, which make the arithmetic ~10x slower.
# Columns still sum to 1 within c * 1e-150.  Weights u**m below W_FLOOR (1e-290)
# are set to 0 (only reachable for m > 2).
_U_FLOOR = U_FLOOR
_W_FLOOR = W_FLOOR
# Rows per block of the blocked kernels (block buffers stay in cache).
_BLOCK = 512
# From this many samples on, the blocked kernels run on two fixed halves of
# the data in two threads (numpy and BLAS release the GIL).  The split does
# not depend on the number of CPUs, so results are bit-identical everywhere.
_PARALLEL_MIN_N = 16384
# Floats per block of the passes that only stream over the data once
# (finiteness check, data covariance, k-means++ distances).
_CHECK_FLOATS = 1 << 16


def _total(parts: list[np.ndarray]) -> np.ndarray:
    """The sum of the parts' arrays, in their fixed order."""
    total = np.array(parts[0], dtype=float)
    for p in parts[1:]:
        total += p
    return total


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
        # the calling thread runs the first part itself, the pool the others
        self.pool = ThreadPoolExecutor(workers - 1) if workers > 1 else None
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
        futures = [self.pool.submit(fn, j) for j in range(1, len(self.parts))]
        try:
            first = fn(0)
        finally:
            results = [f.result() for f in futures]
        return [first, *results]  # fixed order: deterministic sums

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

        return self._unpack(_total(self._run(part)))

    def _unpack(self, packed: np.ndarray) -> np.ndarray:
        """(c, n_prod) distinct products -> symmetric (c, d+1, d+1) moments."""
        c, d1, offs = packed.shape[0], self.d + 1, self.offsets
        S = np.empty((c, d1, d1))
        for r in range(d1):
            S[:, r, r:] = packed[:, offs[r] : offs[r + 1]]
            S[:, r:, r] = packed[:, offs[r] : offs[r + 1]]
        return S

    def _compiled_moments(self, W: np.ndarray) -> np.ndarray:
        """:meth:`moments` of ``W`` with the compiled pass (:func:`.kernels.moments_pass`)."""
        W = np.ascontiguousarray(W)

        def part(j: int) -> np.ndarray:
            acc = np.zeros((W.shape[0], self.n_prod))
            moments_pass(self.Z, self.mean, W, *self.parts[j], acc)
            return acc

        return self._unpack(_total(self._run(part)))

    def _rescaled(self, S: np.ndarray, U: np.ndarray, m: float, wmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Moments of the clusters whose largest weight is below ``_RESCALE_BELOW``, recomputed from
        ``U**m / wmax`` (centres and covariances do not change with a cluster's weight scale; this
        keeps its sums away from denormals). Returns the moments and each cluster's scale."""
        scale = np.ones(self.c)
        tiny = np.flatnonzero((wmax > 0.0) & (wmax < _RESCALE_BELOW))
        if tiny.size:
            scale[tiny] = wmax[tiny]
            S = S.copy()
            S[tiny] = self._compiled_moments(_weights(U[tiny], m) / wmax[tiny, None])
        return S, scale

    def gk_moments(self, U: np.ndarray, m: float) -> tuple[np.ndarray, np.ndarray]:
        """Moments (c, d+1, d+1) of the weights ``U**m`` (rescaled per cluster as in :meth:`gk_pass`)
        and each cluster's weight scale."""
        W = _weights(U, m)
        wmax = W.max(axis=1)
        return self._rescaled(self._compiled_moments(W), U, m, wmax)

    def gk_pass(self, R: np.ndarray, V: np.ndarray, U: np.ndarray, m: float
                ) -> tuple[np.ndarray, np.ndarray, float, float]:
        r"""One fused GK iteration over the data (:func:`.kernels.gk_pass`) on the fixed parts.

        ``U`` is overwritten with the new partition. Returns the moments of its weights (and their
        per-cluster scale, see :meth:`gk_moments`), the objective
        :math:`\sum u_{ik}^m D_{ik}^2` and the partition change :math:`\max |\Delta u_{ik}|`.
        """
        R, V = np.ascontiguousarray(R), np.ascontiguousarray(V)

        def part(j: int) -> tuple[np.ndarray, np.ndarray, float, float]:
            acc, wmax = np.zeros((self.c, self.n_prod)), np.zeros(self.c)
            obj, delta = gk_pass(self.Z, self.mean, R, V, U, m, *self.parts[j], acc, wmax)
            return acc, wmax, obj, delta

        out = self._run(part)  # fixed order: deterministic sums
        S = self._unpack(_total([o[0] for o in out]))
        wmax = np.max([o[1] for o in out], axis=0)
        S, scale = self._rescaled(S, U, m, wmax)
        return S, scale, float(sum(o[2] for o in out)), float(max(o[3] for o in out))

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

        return _total(self._run(part))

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
    for _ in range(max_iter):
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
    return U, W, len(objective), converged, objective
