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
block ``Y_b(0, a^g_i)`` (``a^g`` the accelerations of the base's ``-g`` alone), carried to every
ancestor ``j`` (``{}^{j}X_i^*``), where

.. math::
    Y_M[j, \pi_i] = S_j^T\, {}^{j}X_i^* Y_b(0, v_i), \qquad
    Y_h[j, \pi_i] = S_j^T\, {}^{j}X_i^* Y_b(0, a^g_i) - c_j^T\, {}^{j}X_i^* Y_b(0, v_i), \qquad
    c_j = v_j \times S_j

(``(C^T \dot q)_j = \partial T / \partial q_j = c_j^T H_j``, ``H_j`` the momentum of the subtree of
``j``). Cost O(n^2) per stage (two ``n \times p`` matrices, the filter ``\Phi``), against O(n) for the
tracking part; ``tests/test_slotine_li_composite.py`` holds it equal to the reference.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from nf_pin.controllers.kernels.layout import stage_buffers
from nf_pin.controllers.kernels.regressor import (
    A2,
    REVOLUTE,
    SIGMA,
    V2,
    A,
    KinematicTree,
    V,
    act_force,
    body_features,
    joint_transforms,
    load,
    motion_pass,
    placement,
    regressor_views,
    regressor_work_size,
    store,
    write_body_regressor,
)
from nf_pin.controllers.kernels.slotine_li import SLParams, sl_law_into

__all__ = ["SLCParams", "slc_state_size", "momentum_regressors_into", "momentum_regressors", "slc_stage"]


class SLCParams(NamedTuple):
    """The composite law: the tracking law's :class:`SLParams`, the filter and weight, and scratch."""

    sl: SLParams          #: the tracking part (gains, the arm's tree, its scratch)
    lambda_f: float       #: the filter's bandwidth lambda_f (1/s)
    R: np.ndarray         #: (n,) diagonal of the prediction-error weight R
    YM: np.ndarray        #: (n, p) scratch: Y_M
    Yh: np.ndarray        #: (n, p) scratch: Y_h
    blocks: np.ndarray    #: (2, 6, 10) scratch: the body's momentum and gravity blocks
    eps: np.ndarray       #: (n,) scratch: the prediction error
    zero: np.ndarray      #: (n,) zeros
    zero6: np.ndarray     #: (6,) zeros (the base's acceleration of a pass without gravity)


def slc_state_size(n: int) -> int:
    """Entries of ``z = (\\hat\\pi, \\tau_f, \\Phi)`` for ``n`` joints (``p = 10 n``)."""
    p = 10 * n
    return p + n + n * p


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


@nb.njit(cache=True)
def momentum_regressors_into(tree, W, v, zero, zero6, YM, Yh, blocks):
    r"""``Y_M`` (``Y_M \pi = M(q) \dot q``) and ``Y_h`` (``Y_h \pi = g(q) - C(q, \dot q)^T \dot q``) into
    ``YM``, ``Yh`` (n, 10 n) (module docstring). Needs the placements in ``W``
    (:func:`~nf_pin.controllers.kernels.regressor.joint_transforms`); overwrites its slots ``V``, ``A``,
    ``V2``, ``A2`` and ``SIGMA``."""
    J = tree.joints
    nb_ = J.shape[0]
    motion_pass(tree, W, v, zero, zero6, V, A)                       # v_i
    motion_pass(tree, W, zero, zero, tree.base_acceleration, V2, A2)  # a^g_i (v = 0)
    for i in range(nb_):
        store(W, i, SIGMA, _cross_axis(tree, i, load(W, i, V)))     # c_i = v_i x S_i
    for r in range(YM.shape[0]):
        for c in range(YM.shape[1]):
            YM[r, c] = 0.0
            Yh[r, c] = 0.0
    none = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    bm, bg = blocks[0], blocks[1]
    for i in range(nb_):
        write_body_regressor(body_features(none, load(W, i, V)), bm)
        write_body_regressor(body_features(none, load(W, i, A2)), bg)
        j = i
        while True:
            jv = J[j, 2]
            k0, k1, k2 = tree.frames[j, 0], tree.frames[j, 1], tree.frames[j, 2]
            cj = load(W, j, SIGMA)
            o = 3 if J[j, 1] == REVOLUTE else 0   # S_j^T f: the moment (revolute) or the force (prismatic)
            for c in range(10):
                sm = k0 * bm[o, c] + k1 * bm[o + 1, c] + k2 * bm[o + 2, c]
                sg = k0 * bg[o, c] + k1 * bg[o + 1, c] + k2 * bg[o + 2, c]
                cm = (cj[0] * bm[0, c] + cj[1] * bm[1, c] + cj[2] * bm[2, c] + cj[3] * bm[3, c]
                      + cj[4] * bm[4, c] + cj[5] * bm[5, c])
                YM[jv, 10 * i + c] = sm
                Yh[jv, 10 * i + c] = sg - cm
            par = J[j, 0]
            if par < 0:
                break
            X = placement(W, j)
            for c in range(10):
                f = act_force(X, (bm[0, c], bm[1, c], bm[2, c], bm[3, c], bm[4, c], bm[5, c]))
                h = act_force(X, (bg[0, c], bg[1, c], bg[2, c], bg[3, c], bg[4, c], bg[5, c]))
                for r in range(6):
                    bm[r, c] = f[r]
                    bg[r, c] = h[r]
            j = par


def momentum_regressors(tree: KinematicTree, q, v) -> tuple[np.ndarray, np.ndarray]:
    """:func:`momentum_regressors_into` into new arrays: ``(Y_M, Y_h)``, (n, 10 n) each."""
    n = tree.joints.shape[0]
    work = np.zeros(regressor_work_size(n))
    W = regressor_views(work, n)
    f = np.ascontiguousarray
    joint_transforms(tree, f(q, dtype=float), W)
    YM, Yh = np.zeros((n, 10 * n)), np.zeros((n, 10 * n))
    momentum_regressors_into(tree, W, f(v, dtype=float), np.zeros(n), np.zeros(6), YM, Yh, np.zeros((2, 6, 10)))
    return YM, Yh


@nb.njit(cache=True)
def slc_stage(s, k, B, R, dyn, p):
    r"""The :class:`~nf_pin.controllers.base.Kernel` ``law`` of composite Slotine-Li at RK4 stage ``s``
    (module docstring; no ``dynamics``)."""
    n = R.shape[2]
    _, x, K, U, tau = stage_buffers(B, n)
    ref = R[k]
    u = U[s]
    npar = 10 * n
    z0 = 2 * n
    dz = K[s]
    sl_law_into(x, ref, p.sl, u, dz[z0:z0 + npar])    # u = Y_s pi - K_D s; -Gamma Y_s^T s; the placements
    W = regressor_views(p.sl.work, n)
    momentum_regressors_into(p.sl.tree, W, x[n:2 * n], p.zero, p.zero6, p.YM, p.Yh, p.blocks)
    lam = p.lambda_f
    t0 = z0 + npar          # tau_f
    f0 = t0 + n             # Phi, row-major
    YM, Yh, eps = p.YM, p.Yh, p.eps
    for j in range(n):
        acc = 0.0
        row = f0 + j * npar
        for l in range(npar):
            acc += (lam * YM[j, l] - x[row + l]) * x[z0 + l]
        eps[j] = p.R[j] * (acc - x[t0 + j])               # R (W pi - tau_f)
    gamma = p.sl.gamma
    for l in range(npar):
        acc = 0.0
        for j in range(n):
            acc += (lam * YM[j, l] - x[f0 + j * npar + l]) * eps[j]
        dz[z0 + l] -= gamma[l] * acc                        # - Gamma W^T R eps
    for j in range(n):
        dz[t0 + j] = lam * (u[j] - x[t0 + j])
        tau[j] = u[j] + ref[3, j]
        row = f0 + j * npar
        for l in range(npar):
            dz[row + l] = lam * (lam * YM[j, l] - Yh[j, l] - x[row + l])
