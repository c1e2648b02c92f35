r"""Slotine-Li compiled: the whole law in one call on the compiled regressor, or on Pinocchio's.

``nf_pin/controllers/slotine_li.py`` forms ``Y_s`` with ``Y_s \pi = M a_r + C(q, v) v_r + g``
from three Pinocchio regressors (the readable reference). Both compiled forms use the
polarisation of the quadratic ``h(w) = C(q, w) w`` (exact for the Christoffel form,
``C(q, x) y = C(q, y) x``, Property 2): with ``u = (v + v_r) / 2`` and ``w = (v - v_r) / 2``,
``h(u) - h(w) = C(q, v) v_r``, so

.. math:: Y_s = Y(q, u, a_r) - Y_0(q, w, 0)

where ``Y_0`` is the regressor without gravity. Then ``u = Y_s \hat\pi - K_D s`` and
``\dot{\hat\pi} = -\Gamma Y_s^T s``.

- :func:`sl_stage` (the path for every arm of revolute and prismatic joints,
  :func:`~nf_pin.controllers.kernels.regressor.kinematic_tree`): one compiled call per RK4 stage,
  no Pinocchio call besides the simulator's ABA. Per body, the difference of the two body
  regressors ``D_i = Y_b(v^u_i, a^u_i) - Y_b(v^w_i, a^w_i)`` (two forward passes of
  :mod:`~nf_pin.controllers.kernels.regressor`); ``Y_s \hat\pi`` is the backward pass of
  ``f_i = D_i \hat\pi_i`` and ``Y_s^T s`` is ``D_i^T \sigma_i`` (O(n) each, the matrix ``Y_s`` is
  never formed).
- :func:`sl_pinocchio_prepare` and :func:`sl_pinocchio_stage` (any other joint): the kernel's
  ``dynamics`` calls :func:`pinocchio.computeJointTorqueRegressor` twice per stage (on the model and
  on a zero-gravity copy) between them.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from nf_pin.controllers.kernels.layout import stage_buffers
from nf_pin.controllers.kernels.regressor import (
    A2,
    SIGMA,
    V2,
    A,
    F,
    KinematicTree,
    V,
    act_force,
    act_inv,
    body_features,
    body_force,
    body_regressor_transpose,
    feature_difference,
    joint_acceleration,
    joint_component,
    joint_transforms,
    joint_velocity,
    load,
    placement,
    regressor_views,
    regressor_work_size,
    store,
)

__all__ = ["SLParams", "sl_work_size", "sl_law_into", "sl_stage", "SLPinocchioParams", "sl_pinocchio_prepare",
           "sl_pinocchio_stage", "sl_internals"]


class SLParams(NamedTuple):
    """Gains of the Slotine-Li law, the arm's tree and the scratch of :func:`sl_law_into`."""

    Lambda: np.ndarray   #: (n,)
    K_D: np.ndarray      #: (n,)
    gamma: np.ndarray    #: (10 n,) diagonal of Gamma
    tree: KinematicTree  #: the nominal arm (:func:`~nf_pin.controllers.kernels.regressor.kinematic_tree`)
    work: np.ndarray     #: (:func:`sl_work_size`,) scratch


def sl_work_size(n: int) -> int:
    """Scratch floats of :func:`sl_law_into`: the regressor's
    (:func:`~nf_pin.controllers.kernels.regressor.regressor_views`)."""
    return regressor_work_size(n)


@nb.njit(cache=True)
def sl_law_into(x, ref, p, u, dz):
    r"""One evaluation of the Slotine-Li law into buffers (``SlotineLiController.evaluate``).

    One forward pass over the bodies (parents first) carries three motion recursions at once: the
    velocities and accelerations of ``(q, u, a_r)`` with gravity, of ``(q, w, 0)`` without, and
    ``\sigma`` (the velocities of the rates ``s``). Body ``i`` then has
    ``D_i = Y_b(v^u_i, a^u_i) - Y_b(v^w_i, a^w_i)`` (the features' difference), its block of
    ``\dot{\hat\pi} = -\Gamma D_i^T \sigma_i`` and its force ``f_i = D_i \hat\pi_i``; the backward
    pass sums the forces into the joint torques ``(Y_s \hat\pi)_j = S_j^T F_j``.

    Parameters
    ----------
    x : (12 n,) the closed-loop state ``(q, q', \hat\pi)``.
    ref : (>=3, n) rows ``q_d, q_d', q_d''``.
    p : :class:`SLParams`.
    u : (n,) out: ``u = Y_s \hat\pi - K_D s``.
    dz : (10 n,) out: ``\dot{\hat\pi} = -\Gamma Y_s^T s``.
    """
    n = u.shape[0]
    tree = p.tree
    J = tree.joints
    W = regressor_views(p.work, n)
    joint_transforms(tree, x[:n], W)
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    g = tree.base_acceleration
    base = (g[0], g[1], g[2], g[3], g[4], g[5])
    pi = x[2 * n:]
    for i in range(n):
        par, j = J[i, 0], J[i, 2]
        e = x[j] - ref[0, j]
        ed = x[n + j] - ref[1, j]
        lam = p.Lambda[j]
        s = ed + lam * e                       # s = e' + Lambda e
        vr = ref[1, j] - lam * e               # v_r = q_d' - Lambda e
        ar = ref[2, j] - lam * ed              # a_r = q_d'' - Lambda e'
        wu = 0.5 * (x[n + j] + vr)             # u = (v + v_r) / 2
        ww = 0.5 * (x[n + j] - vr)             # w = (v - v_r) / 2
        u[j] = -p.K_D[j] * s
        X = placement(W, i)
        if par < 0:
            vu, au, vw, aw, sg = zero, act_inv(X, base), zero, zero, zero
        else:
            vu, au = act_inv(X, load(W, par, V)), act_inv(X, load(W, par, A))
            vw, aw = act_inv(X, load(W, par, V2)), act_inv(X, load(W, par, A2))
            sg = act_inv(X, load(W, par, SIGMA))
        vu = joint_velocity(tree, i, wu, vu)
        au = joint_acceleration(tree, i, wu, ar, vu, au)
        vw = joint_velocity(tree, i, ww, vw)
        aw = joint_acceleration(tree, i, ww, 0.0, vw, aw)
        sg = joint_velocity(tree, i, s, sg)
        store(W, i, V, vu)
        store(W, i, A, au)
        store(W, i, V2, vw)
        store(W, i, A2, aw)
        store(W, i, SIGMA, sg)
        phi = feature_difference(body_features(vu, au), body_features(vw, aw))
        store(W, i, F, body_force(phi, pi, 10 * i))
        body_regressor_transpose(phi, sg, dz, 10 * i)
        for c in range(10 * i, 10 * i + 10):
            dz[c] = -p.gamma[c] * dz[c]
    for i in range(n - 1, -1, -1):  # backward: F_i = f_i + sum of the children's forces
        f = load(W, i, F)
        u[J[i, 2]] += joint_component(tree, i, f)
        par = J[i, 0]
        if par >= 0:
            fp = act_force(placement(W, i), f)
            q0 = load(W, par, F)
            store(W, par, F, (q0[0] + fp[0], q0[1] + fp[1], q0[2] + fp[2], q0[3] + fp[3], q0[4] + fp[4],
                              q0[5] + fp[5]))


@nb.njit(cache=True)
def sl_stage(s, k, B, R, dyn, p):
    """The :class:`~nf_pin.controllers.base.Kernel` ``law`` of Slotine-Li at RK4 stage ``s`` (no ``dynamics``)."""
    n = R.shape[2]
    _, x, K, U, tau = stage_buffers(B, n)
    ref = R[k]
    u = U[s]
    sl_law_into(x, ref, p, u, K[s, 2 * n:])
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


class SLPinocchioParams(NamedTuple):
    """Gains of the Slotine-Li law and the buffers between its compiled parts and Pinocchio's regressors."""

    Lambda: np.ndarray   #: (n,)
    K_D: np.ndarray      #: (n,)
    gamma: np.ndarray    #: (p,) diagonal of Gamma
    s: np.ndarray        #: (n,) sliding variable, written by :func:`sl_pinocchio_prepare`
    v_sum: np.ndarray    #: (n,) u = (v + v_r) / 2
    v_diff: np.ndarray   #: (n,) w = (v - v_r) / 2
    a_r: np.ndarray      #: (n,) reference acceleration
    zero: np.ndarray     #: (n,) zeros


@nb.njit(cache=True)
def sl_pinocchio_prepare(s, k, B, R, p):
    r"""``e``, ``s = e' + \Lambda e``, ``v_r = q_d' - \Lambda e``, ``a_r = q_d'' - \Lambda e'``; ``u``, ``w``."""
    n = p.s.shape[0]
    _, x, _, _, _ = stage_buffers(B, n)
    ref = R[k]
    for j in range(n):
        e = x[j] - ref[0, j]
        ed = x[n + j] - ref[1, j]
        lam = p.Lambda[j]
        p.s[j] = ed + lam * e
        vr = ref[1, j] - lam * e
        p.a_r[j] = ref[2, j] - lam * ed
        p.v_sum[j] = 0.5 * (x[n + j] + vr)
        p.v_diff[j] = 0.5 * (x[n + j] - vr)


@nb.njit(cache=True)
def sl_pinocchio_stage(s, k, B, R, dyn, p):
    r"""``Y_s = dyn[0] - dyn[1]`` (Pinocchio's regressors); ``u = Y_s \hat\pi - K_D s``,
    ``\dot{\hat\pi} = -\Gamma Y_s^T s``."""
    Yg, Y0 = dyn[0], dyn[1]
    n, npar = Yg.shape
    _, x, K, U, tau = stage_buffers(B, n)
    z0 = 2 * n
    dz = K[s]
    for l in range(npar):
        dz[z0 + l] = 0.0
    for j in range(n):
        acc = 0.0
        sj = p.s[j]
        for l in range(npar):
            y = Yg[j, l] - Y0[j, l]
            acc += y * x[z0 + l]
            dz[z0 + l] += y * sj
        uj = acc - p.K_D[j] * sj
        U[s, j] = uj
        tau[j] = uj + R[k, 3, j]
    for l in range(npar):
        dz[z0 + l] = -p.gamma[l] * dz[z0 + l]


@nb.njit(cache=True)
def sl_internals(X, n, out, pi0):
    r"""``out = (\|\hat\pi\|, \|\hat\pi - \hat\pi(0)\|)`` (``pi0`` = ``\hat\pi(0)``)."""
    s1 = 0.0
    s2 = 0.0
    for l in range(pi0.shape[0]):
        z = X[2 * n + l]
        s1 += z * z
        d = z - pi0[l]
        s2 += d * d
    out[0] = np.sqrt(s1)
    out[1] = np.sqrt(s2)
