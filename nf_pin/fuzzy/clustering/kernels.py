r"""Compiled passes of Gustafson-Kessel clustering (numba, one fused pass per iteration).

One call of :func:`gk_pass` on a range of samples does, block by block of ``_BLOCK`` samples and
without any ``N x c x d`` array,

1. the squared distances :math:`D_{ik}^2 = \| R_i (z_k - v_i) \|^2` with :math:`R_i` the
   upper-triangular factor of the norm-inducing matrix, :math:`A_i = R_i^T R_i`
   (``_distances``);
2. the memberships :math:`u_{ik} = q_{ik} / \sum_j q_{jk}`,
   :math:`q_{ik} = (\min_j D_{jk}^2 / D_{ik}^2)^{p} \in [0, 1]`, :math:`p = 1/(m-1)` (the rules of
   :func:`nf_pin.fuzzy.clustering.engine._memberships`: zero distances share the membership,
   memberships below ``1e-150`` are 0), written over the old partition, along the samples
   (``_block_memberships``);
3. the objective :math:`\sum_{ik} u_{ik}^m D_{ik}^2`, the partition change
   :math:`\max_{ik} |u_{ik} - u^{old}_{ik}|` and each cluster's largest weight;
4. the weighted moments of the new weights :math:`w_{ik} = u_{ik}^m` about the data mean, packed
   as the ``(d+1)(d+2)/2`` distinct products of the augmented sample :math:`[z_k - \bar z; 1]`
   (``_weighted_moments``, products formed on the fly; :func:`moments_pass` alone does this
   for given weights).

The arithmetic is IEEE double precision; the distances may fuse multiply-adds (``fastmath``
``contract``) and the moment sums are vectorised (``reassoc``: the summation order is the vector
unit's), nothing else is relaxed. A call's result does not depend on the machine's thread count
(the engine runs it on fixed halves of the data). The readable twin is
:func:`nf_pin.fuzzy.clustering.reference.reference_gustafson_kessel`; ``tests/test_clustering.py``
holds them equal on seeded random problems, and :func:`gk_pass` equal to the formulas written in
NumPy, for every remainder of the loops' unrolling.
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


@nb.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _weighted_moments(xa, Wb, nb_, acc):
    r"""``acc[i, p] += \sum_k Wb[i, k] xa[r, k] xa[j, k]`` for the distinct pairs ``p = (r, j)``, ``r <= j``.

    Four clusters and two pairs per sweep along the block, the products formed on the fly: the
    eight sums stay in registers (vectorised sums: the summation order is the vector unit's).
    """
    d1 = xa.shape[0]
    c = Wb.shape[0]
    for r in range(d1):
        p = r * (2 * d1 - r + 1) // 2  # the pair (r, r)
        j = r
        while j + 2 <= d1:
            i = 0
            while i + 4 <= c:
                s0 = s1 = s2 = s3 = 0.0
                e0 = e1 = e2 = e3 = 0.0
                for k in range(nb_):
                    y = xa[r, k]
                    x = y * xa[j, k]
                    z = y * xa[j + 1, k]
                    w0, w1, w2, w3 = Wb[i, k], Wb[i + 1, k], Wb[i + 2, k], Wb[i + 3, k]
                    s0 += w0 * x
                    s1 += w1 * x
                    s2 += w2 * x
                    s3 += w3 * x
                    e0 += w0 * z
                    e1 += w1 * z
                    e2 += w2 * z
                    e3 += w3 * z
                acc[i, p] += s0
                acc[i + 1, p] += s1
                acc[i + 2, p] += s2
                acc[i + 3, p] += s3
                acc[i, p + 1] += e0
                acc[i + 1, p + 1] += e1
                acc[i + 2, p + 1] += e2
                acc[i + 3, p + 1] += e3
                i += 4
            while i < c:
                s0 = e0 = 0.0
                for k in range(nb_):
                    y = xa[r, k] * Wb[i, k]
                    s0 += y * xa[j, k]
                    e0 += y * xa[j + 1, k]
                acc[i, p] += s0
                acc[i, p + 1] += e0
                i += 1
            j += 2
            p += 2
        if j < d1:
            for i in range(c):
                s0 = 0.0
                for k in range(nb_):
                    s0 += Wb[i, k] * (xa[r, k] * xa[j, k])
                acc[i, p] += s0


@nb.njit(cache=True, nogil=True, fastmath={"contract"})
def _distances(xa, R, V, nb_, D, t0, t1):
    r"""``D[i, k] = \| R_i (x_k - v_i) \|^2`` along the block, ``R_i`` upper triangular (only its upper
    triangle is read).

    Two rows of :math:`R_i` at a time and four of its columns per sweep along the block; the
    differences :math:`x_{jk} - v_{ij}` are formed where they are used (the same numbers for every
    row, so a sample on a centre is at distance exactly 0), without a centred copy of the block.
    """
    c, d = R.shape[0], R.shape[1]
    for i in range(c):
        for k in range(nb_):
            D[i, k] = 0.0
        r = 0
        while r + 2 <= d:
            a0, a1, b1 = R[i, r, r], R[i, r, r + 1], R[i, r + 1, r + 1]
            v0, v1 = V[i, r], V[i, r + 1]
            for k in range(nb_):
                x0, x1 = xa[r, k] - v0, xa[r + 1, k] - v1
                t0[k] = a0 * x0 + a1 * x1
                t1[k] = b1 * x1
            j = r + 2
            while j + 4 <= d:
                p0, p1, p2, p3 = R[i, r, j], R[i, r, j + 1], R[i, r, j + 2], R[i, r, j + 3]
                q0, q1, q2, q3 = R[i, r + 1, j], R[i, r + 1, j + 1], R[i, r + 1, j + 2], R[i, r + 1, j + 3]
                w0, w1, w2, w3 = V[i, j], V[i, j + 1], V[i, j + 2], V[i, j + 3]
                for k in range(nb_):
                    x0, x1, x2, x3 = xa[j, k] - w0, xa[j + 1, k] - w1, xa[j + 2, k] - w2, xa[j + 3, k] - w3
                    t0[k] += (p0 * x0 + p1 * x1) + (p2 * x2 + p3 * x3)
                    t1[k] += (q0 * x0 + q1 * x1) + (q2 * x2 + q3 * x3)
                j += 4
            while j < d:
                ra, rb, w0 = R[i, r, j], R[i, r + 1, j], V[i, j]
                for k in range(nb_):
                    x = xa[j, k] - w0
                    t0[k] += ra * x
                    t1[k] += rb * x
                j += 1
            for k in range(nb_):
                D[i, k] += t0[k] * t0[k] + t1[k] * t1[k]
            r += 2
        if r < d:
            rr, w0 = R[i, r, r], V[i, r]
            for k in range(nb_):
                x = rr * (xa[r, k] - w0)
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
    Wb = np.empty((c, _BLOCK))
    for a in range(lo, hi, _BLOCK):
        b = min(a + _BLOCK, hi)
        _centred_block(Z, mean, a, b, xa)
        for i in range(c):
            for k in range(b - a):
                Wb[i, k] = W[i, a + k]
        _weighted_moments(xa, Wb, b - a, acc)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _block_memberships(D, nb_, m, U, a, Wb, dmin, tot, objk, delk, wmaxb):
    r"""The memberships of a block from its distances ``D[:, :nb_]``, along the samples (vectorised).

    Writes the new partition over ``U[:, a:a+nb_]`` and the weights ``u**m`` into ``Wb``, and folds
    the objective terms, the partition changes and the weights into the per-lane ``objk``,
    ``delk`` (maxima) and ``wmaxb`` (maxima), reduced once after the last block.
    """
    c = D.shape[0]
    p = 1.0 / (m - 1.0)
    for k in range(nb_):
        dmin[k] = np.inf
        tot[k] = 0.0
    for i in range(c):
        for k in range(nb_):
            x = D[i, k]
            dmin[k] = x if x < dmin[k] else dmin[k]
    # q_ik = (dmin_k / D_ik)^p = r_ik^-p in [0, 1] (in Wb for now) and the column sums
    if p == 1.0:
        for i in range(c):
            for k in range(nb_):
                q = dmin[k] / D[i, k]
                Wb[i, k] = q
                tot[k] += q
    else:
        for i in range(c):
            for k in range(nb_):
                q = (dmin[k] / D[i, k]) ** p
                Wb[i, k] = q
                tot[k] += q
    for k in range(nb_):
        dk = dmin[k]
        if dk <= 0.0:  # on a centre: membership shared among the clusters at zero distance
            n_zero = 0
            for i in range(c):
                if D[i, k] <= 0.0:
                    n_zero += 1
            for i in range(c):
                Wb[i, k] = 1.0 / n_zero if D[i, k] <= 0.0 else 0.0
            tot[k] = 1.0
        elif not dk < np.inf:  # overflowed distances (absurd data scales): uniform
            for i in range(c):
                Wb[i, k] = 1.0 / c
            tot[k] = 1.0
    for k in range(nb_):
        tot[k] = 1.0 / tot[k]
    for i in range(c):
        for k in range(nb_):
            u = Wb[i, k] * tot[k]
            u = 0.0 if u < U_FLOOR else u
            change = abs(u - U[i, a + k])
            delk[k] = change if change > delk[k] else delk[k]
            U[i, a + k] = u
            Wb[i, k] = u
    if m == 2.0:
        for i in range(c):
            for k in range(nb_):
                w = Wb[i, k] * Wb[i, k]
                Wb[i, k] = w
                wmaxb[i, k] = w if w > wmaxb[i, k] else wmaxb[i, k]
                objk[k] += w * D[i, k] if w != 0.0 else 0.0
    else:
        for i in range(c):
            for k in range(nb_):
                w = _weight(Wb[i, k], m)
                Wb[i, k] = w
                wmaxb[i, k] = w if w > wmaxb[i, k] else wmaxb[i, k]
                objk[k] += w * D[i, k] if w != 0.0 else 0.0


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
    xa = np.empty((d + 1, _BLOCK))
    t0 = np.empty(_BLOCK)
    t1 = np.empty(_BLOCK)
    D = np.empty((c, _BLOCK))
    Wb = np.empty((c, _BLOCK))
    dmin = np.empty(_BLOCK)
    tot = np.empty(_BLOCK)
    objk = np.zeros(_BLOCK)
    delk = np.zeros(_BLOCK)
    wmaxb = np.zeros((c, _BLOCK))
    for a in range(lo, hi, _BLOCK):
        b = min(a + _BLOCK, hi)
        nb_ = b - a
        _centred_block(Z, mean, a, b, xa)
        _distances(xa, R, V, nb_, D, t0, t1)
        _block_memberships(D, nb_, m, U, a, Wb, dmin, tot, objk, delk, wmaxb)
        _weighted_moments(xa, Wb, nb_, acc)
    obj = 0.0
    delta = 0.0
    for k in range(_BLOCK):
        obj += objk[k]
        delta = max(delta, delk[k])
    for i in range(c):
        for k in range(_BLOCK):
            wmax[i] = max(wmax[i], wmaxb[i, k])
    return obj, delta
