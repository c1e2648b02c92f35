r"""Composite Slotine-Li compiled: the tracking law, the momentum-form regressors and the filters in one call.

The readable reference is :class:`~nf_pin.controllers.slotine_li_composite.SlotineLiCompositeController`'s
``evaluate`` (Pinocchio's regressors and kinematics); the derivation is in its module docstring. The
controller state is ``z = (\hat\pi, \tau_f, \Phi)``: the estimate (``p = 10 n``), the filtered torque
(``n``) and the filter ``\Phi`` of the momentum-form regressor (``n \times p``, row-major). At every stage

.. math::
    u = Y_s \hat\pi - K_D s, \qquad W = \lambda_f Y_M - \Phi, \qquad \epsilon = W \hat\pi - \tau_f,

    \dot{\hat\pi} = -\Gamma (Y_s^T s + W^T R \epsilon), \qquad
    \dot\tau_f = \lambda_f (u - \tau_f), \qquad
    \dot\Phi = \lambda_f (\lambda_f Y_M - Y_h - \Phi),

with ``Y_M \pi = M(q) \dot q`` and ``Y_h \pi = g(q) - C(q, \dot q)^T \dot q``. The tracking part is
:func:`~nf_pin.controllers.kernels.slotine_li.sl_law_into` as it is; :func:`momentum_regressors_into`
forms ``Y_M`` and ``Y_h`` with the recursions of :mod:`~nf_pin.controllers.kernels.regressor`:
per body ``i`` the momentum block ``Y_b(0, v_i)`` (``I_i v_i = Y_b(0, v_i) \pi_i``) and the gravity
block ``Y_b(0, a^g_i)`` (``a^g`` the accelerations of the base's ``-g`` alone), seen from every
ancestor ``j`` (``{}^{j}X_i^*``), where

.. math::
    Y_M[j, \pi_i] = S_j^T\, {}^{j}X_i^* Y_b(0, v_i), \qquad
    Y_h[j, \pi_i] = S_j^T\, {}^{j}X_i^* Y_b(0, a^g_i) - c_j^T\, {}^{j}X_i^* Y_b(0, v_i), \qquad
    c_j = v_j \times S_j

(``(C^T \dot q)_j = \partial T / \partial q_j = c_j^T H_j``, ``H_j`` the momentum of the subtree of
``j``), each row formed as ``({}^{i}X_j S_j)^T Y_b`` (the ancestors' axes carried down to body ``i``, one
motion transform per pair: no 6 x 10 block is moved). The velocities ``v_i`` are the sum of the tracking
law's two velocity passes (``u + w = \dot q``). Cost O(n^2) per stage (the regressors' pattern: joint ``j``
an ancestor of body ``i``), against O(n) for the tracking part; ``tests/test_slotine_li_composite.py``
holds it equal to the reference. :func:`slc_stage` forms each row pair of ``Y_M`` and ``Y_h`` once and uses it as
formed (``W``, ``\epsilon``, ``\dot\Phi`` in the same pass), and takes its parameters packed into one array
(:func:`slc_pack`).
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from nf_pin.controllers.kernels.layout import borrowed, rows_view, stage_buffers
from nf_pin.controllers.kernels.regressor import (
    A2,
    REVOLUTE,
    V2,
    A,
    KinematicTree,
    V,
    act_inv,
    joint_transforms,
    load,
    motion_pass,
    placement,
    regressor_views,
    regressor_work_size,
    store,
)
from nf_pin.controllers.kernels.slotine_li import SLParams, sl_law_into

__all__ = ["SLCParams", "slc_state_size", "slc_pack", "momentum_regressors_into", "momentum_regressors", "slc_stage"]


class SLCParams(NamedTuple):
    """The composite law: the tracking law's :class:`SLParams`, the filter and weight, and scratch."""

    sl: SLParams          #: the tracking part (gains, the arm's tree, its scratch)
    lambda_f: float       #: the filter's bandwidth lambda_f (1/s)
    R: np.ndarray         #: (n,) diagonal of the prediction-error weight R
    YM: np.ndarray        #: (n, p) scratch: Y_M (the entries off its pattern stay 0)
    Yh: np.ndarray        #: (n, p) scratch: Y_h
    axes: np.ndarray      #: (n, n, 12) scratch: S_j and c_j of every ancestor j in body i's frame
    eps: np.ndarray       #: (n,) scratch: the prediction error
    ulim: np.ndarray      #: (n,) the actuators' torque limits (inf: none): tau_f filters u clipped at them


def slc_state_size(n: int) -> int:
    """Entries of ``z = (\\hat\\pi, \\tau_f, \\Phi)`` for ``n`` joints (``p = 10 n``)."""
    p = 10 * n
    return p + n + n * p


def slc_pack(p: SLCParams) -> np.ndarray:
    r"""``p`` as one float array (copies of its arrays), as :func:`slc_stage` takes it: handing a compiled function
    one array costs about 0.1 us, :class:`SLCParams` with its nested tuples (twelve arrays) about 0.4 us.

    Layout for ``n`` joints (:func:`_unpack`): ``\lambda_f``, then ``\Lambda``, ``K_D``, ``\Gamma``'s diagonal, ``R``,
    ``eps``, the actuators' limits, the tree's frames (15 n), its base acceleration (6), the tracking law's
    scratch, ``Y_M``, ``Y_h``, ``axes`` and the tree's joint table (3 n integers, their bits).
    """
    sl, tree = p.sl, p.sl.tree
    joints = np.ascontiguousarray(tree.joints, dtype=np.int64).ravel().view(np.float64)
    parts = [np.array([p.lambda_f]), sl.Lambda, sl.K_D, sl.gamma, p.R, p.eps, p.ulim, tree.frames,
             tree.base_acceleration, sl.work, p.YM, p.Yh, p.axes, joints]
    return np.concatenate([np.ascontiguousarray(a, dtype=np.float64).ravel() for a in parts])


@nb.njit(cache=True)
def _unpack(P, n):
    """The :class:`SLCParams` of views of a packed array (:func:`slc_pack`) for ``n`` joints (2-D ones by
    :func:`~nf_pin.controllers.kernels.layout.rows_view`: no reshape's check, which costs a C call)."""
    npar = 10 * n
    o = 1
    Lambda = P[o:o + n]
    o += n
    K_D = P[o:o + n]
    o += n
    gamma = P[o:o + npar]
    o += npar
    R = P[o:o + n]
    o += n
    eps = P[o:o + n]
    o += n
    ulim = P[o:o + n]
    o += n
    frames = rows_view(P[o:o + 15 * n], n, 15)
    o += 15 * n
    base = P[o:o + 6]
    o += 6
    work = P[o:o + regressor_work_size(n)]
    o += regressor_work_size(n)
    YM = rows_view(P[o:o + n * npar], n, npar)
    o += n * npar
    Yh = rows_view(P[o:o + n * npar], n, npar)
    o += n * npar
    axes = P[o:o + 12 * n * n].reshape((n, n, 12))
    o += 12 * n * n
    joints = rows_view(P[o:o + 3 * n].view(np.int64), n, 3)
    tree = KinematicTree(joints, frames, base)
    return SLCParams(SLParams(Lambda, K_D, gamma, tree, work), P[0], R, YM, Yh, axes, eps, ulim)


@nb.njit(cache=True, inline="always")
def _cross_axis(tree, j, v):
    r"""``c_j = v \times S_j`` (6-tuple): revolute ``S = (0, k)``: ``(v_{lin} \times k, \omega \times k)``;
    prismatic ``S = (k, 0)``: ``(\omega \times k, 0)``."""
    k0, k1, k2 = tree.frames[j, 0], tree.frames[j, 1], tree.frames[j, 2]
    l0, l1, l2, w0, w1, w2 = v
    wk = (w1 * k2 - w2 * k1, w2 * k0 - w0 * k2, w0 * k1 - w1 * k0)
    if tree.joints[j, 1] == REVOLUTE:
        return (l1 * k2 - l2 * k1, l2 * k0 - l0 * k2, l0 * k1 - l1 * k0, wk[0], wk[1], wk[2])
    return (wk[0], wk[1], wk[2], 0.0, 0.0, 0.0)


@nb.njit(cache=True, inline="always")
def _axis(tree, j):
    """``S_j`` as a 6-tuple: ``(0, k)`` revolute, ``(k, 0)`` prismatic."""
    k0, k1, k2 = tree.frames[j, 0], tree.frames[j, 1], tree.frames[j, 2]
    if tree.joints[j, 1] == REVOLUTE:
        return (0.0, 0.0, 0.0, k0, k1, k2)
    return (k0, k1, k2, 0.0, 0.0, 0.0)


@nb.njit(cache=True, inline="always")
def _row(p0, p1, p2, al0, al1, al2, m):
    r"""``Y_b^T m`` (10-tuple) for features ``(a' = p, \alpha = al, \omega\omega^T = 0)``: the body regressor
    :func:`~nf_pin.controllers.kernels.regressor.body_regressor_transpose` without its velocity products (a
    body's momentum ``I v = Y_b(0, v) \pi`` and its weight ``Y_b(0, a^g) \pi`` have none)."""
    f0, f1, f2, n0, n1, n2 = m
    return (p0 * f0 + p1 * f1 + p2 * f2,
            al2 * f1 - al1 * f2 - p2 * n1 + p1 * n2,
            -al2 * f0 + al0 * f2 + p2 * n0 - p0 * n2,
            al1 * f0 - al0 * f1 - p1 * n0 + p0 * n1,
            al0 * n0,
            al1 * n0 + al0 * n1,
            al1 * n1,
            al2 * n0 + al0 * n2,
            al2 * n1 + al1 * n2,
            al2 * n2)


@nb.njit(cache=True, inline="always")
def _body_axes(tree, W, axes, i):
    r"""Body ``i``'s gravity acceleration ``a^g_i`` (into slot ``A2``, returned) and the axes ``S_j``, ``c_j`` of
    ``i`` and its ancestors in its frame (``axes[i, j]``: the parent's, one motion transform each)."""
    J = tree.joints
    par = J[i, 0]
    X = placement(W, i)
    if par < 0:
        g = tree.base_acceleration
        ag = act_inv(X, (g[0], g[1], g[2], g[3], g[4], g[5]))
    else:
        ag = act_inv(X, load(W, par, A2))
    store(W, i, A2, ag)
    vi = load(W, i, V)
    Si, ci = _axis(tree, i), _cross_axis(tree, i, vi)
    for r in range(6):
        axes[i, i, r] = Si[r]
        axes[i, i, 6 + r] = ci[r]
    j = par
    while j >= 0:  # the ancestors' axes, from the parent's frame into this body's
        a = act_inv(X, (axes[par, j, 0], axes[par, j, 1], axes[par, j, 2], axes[par, j, 3], axes[par, j, 4],
                        axes[par, j, 5]))
        b = act_inv(X, (axes[par, j, 6], axes[par, j, 7], axes[par, j, 8], axes[par, j, 9], axes[par, j, 10],
                        axes[par, j, 11]))
        for r in range(6):
            axes[i, j, r] = a[r]
            axes[i, j, 6 + r] = b[r]
        j = J[j, 0]
    return ag


@nb.njit(cache=True, inline="always")
def _gravity_row(g0, g1, g2, m):
    r"""``Y_b(0, a^g)^T m`` (its four non-zero entries): :func:`_row` at ``\alpha = 0`` without the zero terms (the
    same sums for finite numbers)."""
    f0, f1, f2, n0, n1, n2 = m
    return (g0 * f0 + g1 * f1 + g2 * f2, -g2 * n1 + g1 * n2, g2 * n0 - g0 * n2, -g1 * n0 + g0 * n1)


@nb.njit(cache=True, inline="always")
def _pair_rows(axes, i, j, vi, ag):
    r"""Joint ``j``'s rows of ``Y_M`` and ``Y_h`` on body ``i``'s block (10-tuples): ``Y_b(0, v_i)^T S_j`` and
    ``Y_b(0, a^g_i)^T S_j - Y_b(0, v_i)^T c_j`` (module docstring, the axes in body ``i``'s frame)."""
    l0, l1, l2, w0, w1, w2 = vi      # I_i v_i = Y_b(0, v_i) pi_i: features (v_lin, omega, 0)
    S = (axes[i, j, 0], axes[i, j, 1], axes[i, j, 2], axes[i, j, 3], axes[i, j, 4], axes[i, j, 5])
    c = (axes[i, j, 6], axes[i, j, 7], axes[i, j, 8], axes[i, j, 9], axes[i, j, 10], axes[i, j, 11])
    m = _row(l0, l1, l2, w0, w1, w2, S)
    h = _gravity_row(ag[0], ag[1], ag[2], S)  # Y_b(0, a^g_i): features (a^g_lin, 0, 0) (no angular part)
    k = _row(l0, l1, l2, w0, w1, w2, c)
    return m, (h[0] - k[0], h[1] - k[1], h[2] - k[2], h[3] - k[3], -k[4], -k[5], -k[6], -k[7], -k[8], -k[9])


@nb.njit(cache=True)
def momentum_regressors_into(tree, W, YM, Yh, axes):
    r"""The entries of ``Y_M`` (``Y_M \pi = M(q) \dot q``) and ``Y_h`` (``Y_h \pi = g(q) - C(q, \dot q)^T \dot q``)
    on their pattern (joint ``j`` an ancestor of body ``i``, or ``i`` itself) into ``YM``, ``Yh`` (n, 10 n).

    Needs the placements in ``W`` and the body velocities ``v_i`` in its slot ``V``; overwrites slot ``A2``
    with the accelerations of gravity alone. The rows are formed from the other side of the module
    docstring's product: ``S_j^T {}^{j}X_i^* Y_b = ({}^{i}X_j S_j)^T Y_b``, so that body ``i`` carries the
    axes ``S_j`` and ``c_j = v_j \times S_j`` of its ancestors into its own frame (``axes[i, j]``, one
    motion transform each) and each block row is a transposed body regressor
    (:func:`~nf_pin.controllers.kernels.regressor.body_regressor_transpose`, on the features).
    """
    J = tree.joints
    for i in range(J.shape[0]):
        ag = _body_axes(tree, W, axes, i)
        vi = load(W, i, V)
        o = 10 * i
        j = i
        while j >= 0:
            jv = J[j, 2]
            m, yh = _pair_rows(axes, i, j, vi, ag)
            for col in range(10):
                YM[jv, o + col] = m[col]
                Yh[jv, o + col] = yh[col]
            j = J[j, 0]


def momentum_regressors(tree: KinematicTree, q, v) -> tuple[np.ndarray, np.ndarray]:
    """:func:`momentum_regressors_into` into new arrays: ``(Y_M, Y_h)``, (n, 10 n) each."""
    n = tree.joints.shape[0]
    work = np.zeros(regressor_work_size(n))
    W = regressor_views(work, n)
    f = np.ascontiguousarray
    joint_transforms(tree, f(q, dtype=float), W)
    motion_pass(tree, W, f(v, dtype=float), np.zeros(n), np.zeros(6), V, A)
    YM, Yh = np.zeros((n, 10 * n)), np.zeros((n, 10 * n))
    momentum_regressors_into(tree, W, YM, Yh, np.zeros((n, n, 12)))
    return YM, Yh


@nb.njit(cache=True)
def slc_stage(s, k, B, R, dyn, P):
    r"""The :class:`~nf_pin.controllers.base.Kernel` ``law`` of composite Slotine-Li at RK4 stage ``s``
    (module docstring; no ``dynamics``). The products with ``W`` run over the regressors' pattern only
    (``\Phi`` keeps it: it starts on it and is driven by ``Y_M`` and ``Y_h``). ``P``: the packed
    :class:`SLCParams` (:func:`slc_pack`)."""
    n = R.shape[2]
    p = _unpack(borrowed(P), n)   # views without reference counting: P and B outlive the call
    _, x, K, U, tau = stage_buffers(borrowed(B), n)
    ref = R[k]
    u = U[s]
    npar = 10 * n
    z0 = 2 * n
    dz = K[s]
    tree = p.sl.tree
    J = tree.joints
    sl_law_into(x, ref, p.sl, u, dz[z0:z0 + npar])    # u = Y_s pi - K_D s; -Gamma Y_s^T s; the placements
    W = regressor_views(p.sl.work, n)
    for i in range(n):  # v_i = v_i(u) + v_i(w): the tracking law's two velocity passes, u + w = q'
        a, b = load(W, i, V), load(W, i, V2)
        store(W, i, V, (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5]))
    YM, eps = p.YM, p.eps
    lam = p.lambda_f
    t0 = z0 + npar          # tau_f
    f0 = t0 + n             # Phi, row-major
    dz[f0:f0 + n * npar] = 0.0
    for j in range(n):
        eps[j] = 0.0
    for i in range(n):      # the rows of Y_M, Y_h on the pattern (row jv, body i's block), used as formed
        ag = _body_axes(tree, W, p.axes, i)
        vi = load(W, i, V)
        o = 10 * i
        pi_i = x[z0 + o:z0 + o + 10]    # (views: indices from 0, no negative-index test)
        j = i
        while j >= 0:
            jv = J[j, 2]
            m, yh = _pair_rows(p.axes, i, j, vi, ag)
            row = f0 + jv * npar + o
            phi, d, w_row = x[row:row + 10], dz[row:row + 10], YM[jv, o:o + 10]
            e = eps[jv]
            for col in range(10):
                w = lam * m[col] - phi[col]             # W = lambda_f Y_M - Phi, kept in YM's place
                w_row[col] = w
                e += w * pi_i[col]
                d[col] = lam * (w - yh[col])            # Phi' = lambda_f (lambda_f Y_M - Y_h - Phi)
            eps[jv] = e
            j = J[j, 0]
    for j in range(n):
        eps[j] = p.R[j] * (eps[j] - x[t0 + j])             # R (W pi - tau_f)
        dz[t0 + j] = lam * (min(max(u[j], -p.ulim[j]), p.ulim[j]) - x[t0 + j])  # the applied torque
        tau[j] = u[j] + ref[3, j]
    gamma = p.sl.gamma
    dpi = dz[z0:z0 + npar]
    for i in range(n):      # - Gamma W^T R eps
        o = 10 * i
        g = gamma[o:o + 10]
        d = dpi[o:o + 10]
        j = i
        while j >= 0:
            jv = J[j, 2]
            e = eps[jv]
            w = YM[jv, o:o + 10]
            for c in range(10):
                d[c] -= g[c] * w[c] * e
            j = J[j, 0]
