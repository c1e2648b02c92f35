r"""Compiled passes of Gustafson-Kessel clustering (numba, one fused pass per iteration).

One call of :func:`gk_pass` on a range of samples does, block by block of ``_BLOCK`` samples and
without any ``N x c x d`` array,

1. the squared distances :math:`D_{ik}^2 = \| R_i (z_k - v_i) \|^2` with :math:`R_i` the
   (upper-triangular, where its Cholesky factorisation succeeds) factor of the norm-inducing
   matrix, :math:`A_i = R_i^T R_i`;
2. the memberships :math:`u_{ik} = r_{ik}^{-p} / \sum_j r_{jk}^{-p}`,
   :math:`r_{ik} = D_{ik}^2 / \min_j D_{jk}^2`, :math:`p = 1/(m-1)` (the rules of
   :func:`nf_pin.fuzzy.clustering.engine._memberships`: zero distances share the membership,
   memberships below ``1e-150`` are 0), written over the old partition;
3. the objective :math:`\sum_{ik} u_{ik}^m D_{ik}^2`, the partition change
   :math:`\max_{ik} |u_{ik} - u^{old}_{ik}|` and each cluster's largest weight;
4. the weighted moments of the new weights :math:`w_{ik} = u_{ik}^m` about the data mean, packed
   as the ``(d+1)(d+2)/2`` distinct products of the augmented sample :math:`[z_k - \bar z; 1]`
   (:func:`moments_pass` alone does this for given weights).

The arithmetic is IEEE double precision without reassociation (no ``fastmath``): a call's result
does not depend on the machine's thread count. The readable twin is
:func:`nf_pin.fuzzy.clustering.reference.reference_gustafson_kessel`; ``tests/test_clustering.py`` holds them
equal on seeded random problems.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["gk_pass", "moments_pass", "U_FLOOR", "W_FLOOR"]

#: Memberships below this are set to exactly 0 (they carry no information and would make the
#: arithmetic crawl through denormal numbers).
U_FLOOR = 1e-150
#: Weights ``u**m`` below this are set to 0 (only reachable for m > 2).
W_FLOOR = 1e-290
#: Samples per block: the block's centred samples and distances stay in the L1/L2 cache.
_BLOCK = 256


@nb.njit(cache=True, nogil=True)
def _weight(u: float, m: float) -> float:
    if m == 2.0:
        return u * u
    w = u**m
    if m > 2.0 and w < W_FLOOR:
        return 0.0
    return w


@nb.njit(cache=True, nogil=True)
def _products(xa, nb_, PT):
    """``PT[p, k] = xa[r, k] * xa[j, k]`` for the distinct pairs ``r <= j`` (row by row), along the block."""
    d1 = xa.shape[0]
    p = 0
    for r in range(d1):
        for j in range(r, d1):
            for k in range(nb_):
                PT[p, k] = xa[r, k] * xa[j, k]
            p += 1


@nb.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _weighted_sums(PT, Wb, nb_, acc):
    r"""``acc[i, p] += \sum_k Wb[i, k] PT[p, k]`` (vectorised sums: the summation order is the vector unit's)."""
    c, n_prod = acc.shape
    for p in range(n_prod):
        for i in range(c):
            s = 0.0
            for k in range(nb_):
                s += Wb[i, k] * PT[p, k]
            acc[i, p] += s


@nb.njit(cache=True, nogil=True)
def _distances(xa, R, V, nb_, D, xc, t0, t1):
    r"""``D[i, k] = \| R_i (x_k - v_i) \|^2`` along the block, ``R_i`` upper triangular; two rows at a time."""
    c, d = R.shape[0], R.shape[1]
    for i in range(c):
        for j in range(d):
            vj = V[i, j]
            for k in range(nb_):
                xc[j, k] = xa[j, k] - vj
        for k in range(nb_):
            D[i, k] = 0.0
        r = 0
        while r + 2 <= d:
            a0, a1, b1 = R[i, r, r], R[i, r, r + 1], R[i, r + 1, r + 1]
            for k in range(nb_):
                t0[k] = a0 * xc[r, k] + a1 * xc[r + 1, k]
                t1[k] = b1 * xc[r + 1, k]
            for j in range(r + 2, d):
                ra, rb = R[i, r, j], R[i, r + 1, j]
                for k in range(nb_):
                    x = xc[j, k]
                    t0[k] += ra * x
                    t1[k] += rb * x
            for k in range(nb_):
                D[i, k] += t0[k] * t0[k] + t1[k] * t1[k]
            r += 2
        if r < d:
            rr = R[i, r, r]
            for k in range(nb_):
                x = rr * xc[r, k]
                D[i, k] += x * x


@nb.njit(cache=True, nogil=True)
def _centred_block(Z, mean, a, b, xa):
    """``xa[:d, :b-a] = (Z[a:b] - mean)^T``; the last row of ``xa`` holds ones."""
    d = Z.shape[1]
    for k in range(b - a):
        for j in range(d):
            xa[j, k] = Z[a + k, j] - mean[j]
        xa[d, k] = 1.0


@nb.njit(cache=True, nogil=True)
def moments_pass(Z, mean, W, lo, hi, acc):
    r"""``acc[i] += \sum_{k=lo}^{hi-1} W[i, k] \, \mathrm{products}([z_k - \bar z; 1])``, packed (c, n_prod)."""
    d = Z.shape[1]
    c = W.shape[0]
    xa = np.empty((d + 1, _BLOCK))
    PT = np.empty((acc.shape[1], _BLOCK))
    Wb = np.empty((c, _BLOCK))
    for a in range(lo, hi, _BLOCK):
        b = min(a + _BLOCK, hi)
        _centred_block(Z, mean, a, b, xa)
        for i in range(c):
            for k in range(b - a):
                Wb[i, k] = W[i, a + k]
        _products(xa, b - a, PT)
        _weighted_sums(PT, Wb, b - a, acc)


@nb.njit(cache=True, nogil=True)
def gk_pass(Z, mean, R, V, U, m, lo, hi, acc, wmax):
    r"""One fused GK pass over samples ``lo:hi`` (see the module docstring).

    Parameters: ``Z`` (N, d) data; ``mean`` (d,) data mean; ``R`` (c, d, d) upper-triangular
    distance factors; ``V`` (c, d) centres relative to the data mean; ``U`` (c, N) the old
    partition, overwritten with the new one on ``lo:hi``; ``m`` fuzziness; ``acc`` (c, n_prod)
    moment accumulators (added to); ``wmax`` (c,) largest weight per cluster (maximised into).

    Returns ``(objective, delta)`` over the range.
    """
    d = Z.shape[1]
    c = U.shape[0]
    p = 1.0 / (m - 1.0)
    xa = np.empty((d + 1, _BLOCK))
    xc = np.empty((d, _BLOCK))
    t0 = np.empty(_BLOCK)
    t1 = np.empty(_BLOCK)
    D = np.empty((c, _BLOCK))
    Wb = np.empty((c, _BLOCK))
    PT = np.empty((acc.shape[1], _BLOCK))
    r_ = np.empty(c)
    obj = 0.0
    delta = 0.0
    for a in range(lo, hi, _BLOCK):
        b = min(a + _BLOCK, hi)
        nb_ = b - a
        _centred_block(Z, mean, a, b, xa)
        _distances(xa, R, V, nb_, D, xc, t0, t1)
        for k in range(nb_):
            dmin = np.inf
            for i in range(c):
                if D[i, k] < dmin:
                    dmin = D[i, k]
            if dmin <= 0.0:  # on a centre: membership shared among the clusters at zero distance
                n_zero = 0
                for i in range(c):
                    if D[i, k] <= 0.0:
                        n_zero += 1
                for i in range(c):
                    r_[i] = 1.0 / n_zero if D[i, k] <= 0.0 else 0.0
            elif not np.isfinite(dmin):  # overflowed distances (absurd data scales): uniform
                for i in range(c):
                    r_[i] = 1.0 / c
            else:
                total = 0.0
                for i in range(c):
                    ratio = D[i, k] / dmin
                    ri = 1.0 / ratio if p == 1.0 else ratio ** (-p)
                    r_[i] = ri
                    total += ri
                for i in range(c):
                    r_[i] /= total
            for i in range(c):
                u = r_[i]
                if u < U_FLOOR:
                    u = 0.0
                change = abs(u - U[i, a + k])
                if change > delta:
                    delta = change
                U[i, a + k] = u
                wi = _weight(u, m)
                Wb[i, k] = wi
                if wi > wmax[i]:
                    wmax[i] = wi
                if wi != 0.0:
                    obj += wi * D[i, k]
        _products(xa, nb_, PT)
        _weighted_sums(PT, Wb, nb_, acc)
    return obj, delta
