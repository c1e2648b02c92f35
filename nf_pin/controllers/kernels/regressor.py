r"""Pinocchio's joint-torque regressor compiled (numba), for fixed-base trees of 1-DOF joints.

``Y(q, v, a)`` with ``Y(q, v, a) \pi = M(q) a + C(q, v) v + g(q)``: the compiled twin of
:func:`pinocchio.computeJointTorqueRegressor`, in its conventions. Body ``i`` is joint ``i``'s
body, described in the joint frame; its 10 parameters are
``model.inertias[i].toDynamicParameters()`` = ``(m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz,
I_yz, I_zz)`` with ``I`` the rotational inertia about the frame origin; spatial motions are
``(linear, angular)``, forces ``(force, moment)``; gravity is ``model.gravity``. Joints: revolute
(``RX``, ``RY``, ``RZ``, ``RevoluteUnaligned``) and prismatic (``PX``, ``PY``, ``PZ``,
``PrismaticUnaligned``), which is what :class:`~nf_pin.arm.Arm` builds from a URDF; for any other
joint :func:`kinematic_tree` returns None and the caller uses Pinocchio. Used by the compiled
Slotine-Li law (:mod:`nf_pin.controllers.kernels.slotine_li`).

The recursion (Atkinson, An & Hollerbach 1986; Pinocchio's ``computeJointTorqueRegressor``),
bodies in Pinocchio's order (parents first), ``\lambda(i)`` the parent, ``S_i`` the joint's motion
subspace (``(0, k_i)`` revolute, ``(k_i, 0)`` prismatic about/along the unit axis ``k_i``):

.. math::
    {}^{\lambda}M_i = M^0_i\, M_{J}(q_i) \qquad (\text{joint placement, then the joint's motion})

    v_i = {}^{i}X_{\lambda} v_{\lambda} + S_i \dot q_i, \qquad
    a_i = {}^{i}X_{\lambda} a_{\lambda} + S_i \ddot q_i + v_i \times S_i \dot q_i,
    \qquad v_0 = 0,\ a_0 = -g

    f_i = I_i a_i + v_i \times^* I_i v_i = Y_b(v_i, a_i)\, \pi_i \qquad (\text{body regressor, } 6 \times 10)

    Y[j, \pi_i] = S_j^T\, {}^{j}X_i^*\, Y_b(v_i, a_i) \quad \text{for every ancestor } j \text{ of } i
    \text{ (} i \text{ included), 0 elsewhere.}

With ``a' = a_{lin} + \omega \times v_{lin}`` (the classical acceleration of the frame origin),
``Y_b`` is: column ``m``: ``(a', 0)``; columns ``m c``: ``([\alpha]_\times + [\omega]_\times^2,
-[a']_\times)``; columns ``I``: ``(0, L(\alpha) + [\omega]_\times L(\omega))`` with ``I x = L(x)
(I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)``. Every entry is linear in 12 *features* of ``(v, a)``:
``a'``, ``\alpha`` and the six products ``\omega_k \omega_l`` (:func:`body_features`), so a
difference of body regressors is the body regressor of the features' difference.

The products with ``Y`` need no matrix: ``Y \pi`` is RNEA's backward pass of
``f_i = Y_{b,i} \pi_i`` (:func:`body_force`), and ``Y^T s`` is, per body, ``Y_{b,i}^T \sigma_i``
(:func:`body_regressor_transpose`) with ``\sigma`` the velocities the joint rates ``s`` would give
(``\sigma_i = {}^{i}X_{\lambda} \sigma_{\lambda} + S_i s_i``, ``\sigma_0 = 0``): since
``({}^{j}X_i^*)^T = {}^{i}X_j``, ``\sum_j s_j S_j^T {}^{j}X_i^* = (\sum_j {}^{i}X_j S_j s_j)^T =
\sigma_i^T``. Both are O(n), against O(n^2) for the matrix; the compiled Slotine-Li law uses them.

Numerics: the helpers pass spatial vectors as tuples of floats (registers) and the placement
``{}^{\lambda}M_i`` as a 12-tuple ``(R row-major, p)``, inlined (``inline="always"``); on arrays
of arrays the same arithmetic costs about four times more (index arithmetic, views). Every piece
is held against Pinocchio in ``tests/test_regressor.py`` (``computeJointTorqueRegressor``,
``bodyRegressor``).
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
import pinocchio as pin

__all__ = ["KinematicTree", "SUPPORTED_JOINTS", "kinematic_tree", "regressor_work_size", "regressor_views",
           "load", "store", "placement", "joint_transforms", "act_inv", "act_force", "joint_velocity",
           "joint_acceleration", "joint_component", "motion_pass", "body_features", "feature_difference",
           "write_body_regressor", "body_force", "body_regressor_transpose", "joint_torque_regressor_into",
           "joint_torque_regressor", "body_regressor", "V", "A", "V2", "A2", "SIGMA", "F", "PLACEMENT"]

REVOLUTE, PRISMATIC = 0, 1
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
#: Pinocchio joint types (``shortname()``) the compiled regressor handles: joint kind and axis (None: the joint's own).
SUPPORTED_JOINTS = {
    **{f"JointModelR{a}": (REVOLUTE, axis) for a, axis in _AXES.items()},
    "JointModelRevoluteUnaligned": (REVOLUTE, None),
    **{f"JointModelP{a}": (PRISMATIC, axis) for a, axis in _AXES.items()},
    "JointModelPrismaticUnaligned": (PRISMATIC, None),
}


class KinematicTree(NamedTuple):
    """A Pinocchio model's tree as plain arrays (bodies 0..nb-1 are joints 1..njoints-1)."""

    joints: np.ndarray   #: (nb, 3) int: parent body (-1: the fixed base), kind (0 revolute, 1 prismatic), idx_v
    frames: np.ndarray   #: (nb, 15): joint axis k (3), placement M^0_i: rotation (9, row-major), translation (3)
    base_acceleration: np.ndarray  #: (6,) a_0 = -model.gravity


def kinematic_tree(model: pin.Model) -> KinematicTree | None:
    """The arrays of ``model``'s tree, or None when a joint is not in :data:`SUPPORTED_JOINTS`."""
    nb_ = model.njoints - 1
    if nb_ < 1:
        return None
    joints = np.zeros((nb_, 3), dtype=np.int64)
    frames = np.zeros((nb_, 15))
    for j in range(1, model.njoints):
        jm = model.joints[j]
        kind_axis = SUPPORTED_JOINTS.get(jm.shortname())
        if kind_axis is None or jm.nq != 1 or jm.nv != 1:
            return None
        kind, fixed_axis = kind_axis
        axis = np.asarray(jm.extract().axis if fixed_axis is None else fixed_axis, dtype=float)
        M0 = model.jointPlacements[j]
        joints[j - 1] = (model.parents[j] - 1, kind, jm.idx_v)
        frames[j - 1, 0:3] = axis
        frames[j - 1, 3:12] = np.asarray(M0.rotation).ravel()
        frames[j - 1, 12:15] = M0.translation
    return KinematicTree(joints=joints, frames=frames, base_acceleration=-np.asarray(model.gravity.vector, dtype=float))


#: Slots of the scratch ``W`` (nb, 8, 6) (:func:`regressor_views`): per body six spatial vectors
#: (two motion passes' velocities and accelerations, the ``sigma`` pass, the backward pass's force)
#: and the placement ``{}^{\lambda}M_i`` in the last two rows (R row-major, then p).
V, A, V2, A2, SIGMA, F, PLACEMENT = 0, 1, 2, 3, 4, 5, 6


@nb.njit(cache=True)
def regressor_work_size(nb_):
    """Scratch floats of :func:`regressor_views` for ``nb_`` bodies (callable from Python too)."""
    return 48 * nb_


@nb.njit(cache=True)
def regressor_views(work, nb_):
    """``W`` (nb, 8, 6): the flat scratch ``work`` by body and slot (:data:`V` ... :data:`PLACEMENT`)."""
    return work[:48 * nb_].reshape((nb_, 8, 6))


@nb.njit(cache=True, inline="always")
def load(W, i, slot):
    """The spatial vector of body ``i`` in ``slot``, as a 6-tuple."""
    return (W[i, slot, 0], W[i, slot, 1], W[i, slot, 2], W[i, slot, 3], W[i, slot, 4], W[i, slot, 5])


@nb.njit(cache=True, inline="always")
def store(W, i, slot, m):
    """Write the 6-tuple ``m`` into body ``i``'s ``slot``."""
    W[i, slot, 0], W[i, slot, 1], W[i, slot, 2], W[i, slot, 3], W[i, slot, 4], W[i, slot, 5] = m


@nb.njit(cache=True, inline="always")
def placement(W, i):
    r"""``{}^{\lambda}M_i`` of body ``i`` as a 12-tuple ``(R_00, R_01, ..., R_22, p_0, p_1, p_2)``."""
    P = PLACEMENT
    return (W[i, P, 0], W[i, P, 1], W[i, P, 2], W[i, P, 3], W[i, P, 4], W[i, P, 5],
            W[i, P + 1, 0], W[i, P + 1, 1], W[i, P + 1, 2], W[i, P + 1, 3], W[i, P + 1, 4], W[i, P + 1, 5])


@nb.njit(cache=True)
def joint_transforms(tree, q, W):
    r"""``{}^{\lambda}M_i = M^0_i M_J(q_i)`` of every body into ``W`` (slot :data:`PLACEMENT`).

    Revolute: ``M_J = (\exp([k]_\times q), 0)`` (Rodrigues); prismatic: ``M_J = (I, k q)``. The joint's
    coordinate is ``q[idx_v]`` (one per joint: ``idx_q = idx_v``).
    """
    J, G = tree.joints, tree.frames
    P = PLACEMENT
    for i in range(J.shape[0]):
        qi = q[J[i, 2]]
        kx, ky, kz = G[i, 0], G[i, 1], G[i, 2]
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = (G[i, 3], G[i, 4], G[i, 5], G[i, 6], G[i, 7], G[i, 8],
                                                       G[i, 9], G[i, 10], G[i, 11])
        p0, p1, p2 = G[i, 12], G[i, 13], G[i, 14]
        if J[i, 1] == REVOLUTE:
            c, s = np.cos(qi), np.sin(qi)
            t = 1.0 - c
            # exp([k] q) = c I + s [k]_x + (1 - c) k k^T
            e00, e01, e02 = c + t * kx * kx, t * kx * ky - s * kz, t * kx * kz + s * ky
            e10, e11, e12 = t * kx * ky + s * kz, c + t * ky * ky, t * ky * kz - s * kx
            e20, e21, e22 = t * kx * kz - s * ky, t * ky * kz + s * kx, c + t * kz * kz
            r = (a00 * e00 + a01 * e10 + a02 * e20, a00 * e01 + a01 * e11 + a02 * e21,
                 a00 * e02 + a01 * e12 + a02 * e22,
                 a10 * e00 + a11 * e10 + a12 * e20, a10 * e01 + a11 * e11 + a12 * e21,
                 a10 * e02 + a11 * e12 + a12 * e22,
                 a20 * e00 + a21 * e10 + a22 * e20, a20 * e01 + a21 * e11 + a22 * e21,
                 a20 * e02 + a21 * e12 + a22 * e22)
        else:
            r = (a00, a01, a02, a10, a11, a12, a20, a21, a22)
            p0 += (a00 * kx + a01 * ky + a02 * kz) * qi
            p1 += (a10 * kx + a11 * ky + a12 * kz) * qi
            p2 += (a20 * kx + a21 * ky + a22 * kz) * qi
        W[i, P, 0], W[i, P, 1], W[i, P, 2], W[i, P, 3], W[i, P, 4], W[i, P, 5] = r[0], r[1], r[2], r[3], r[4], r[5]
        W[i, P + 1, 0], W[i, P + 1, 1], W[i, P + 1, 2] = r[6], r[7], r[8]
        W[i, P + 1, 3], W[i, P + 1, 4], W[i, P + 1, 5] = p0, p1, p2


@nb.njit(cache=True, inline="always")
def act_inv(X, m):
    r"""``{}^{i}X_{\lambda} m``: the motion ``m`` (parent frame) in the child's,
    ``(R^T (v + \omega \times p), R^T \omega)``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = X
    m0, m1, m2, w0, w1, w2 = m
    v0 = m0 + w1 * p2 - w2 * p1
    v1 = m1 + w2 * p0 - w0 * p2
    v2 = m2 + w0 * p1 - w1 * p0
    return (r00 * v0 + r10 * v1 + r20 * v2, r01 * v0 + r11 * v1 + r21 * v2, r02 * v0 + r12 * v1 + r22 * v2,
            r00 * w0 + r10 * w1 + r20 * w2, r01 * w0 + r11 * w1 + r21 * w2, r02 * w0 + r12 * w1 + r22 * w2)


@nb.njit(cache=True, inline="always")
def act_force(X, f):
    r"""``{}^{\lambda}X_i^* f``: the force ``f`` (child frame) in the parent's: ``(R f, R n + p \times R f)``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, p0, p1, p2 = X
    f0, f1, f2, n0, n1, n2 = f
    g0 = r00 * f0 + r01 * f1 + r02 * f2
    g1 = r10 * f0 + r11 * f1 + r12 * f2
    g2 = r20 * f0 + r21 * f1 + r22 * f2
    return (g0, g1, g2,
            r00 * n0 + r01 * n1 + r02 * n2 + (p1 * g2 - p2 * g1),
            r10 * n0 + r11 * n1 + r12 * n2 + (p2 * g0 - p0 * g2),
            r20 * n0 + r21 * n1 + r22 * n2 + (p0 * g1 - p1 * g0))


@nb.njit(cache=True, inline="always")
def joint_velocity(tree, i, w, m):
    """``m + S_i w``: ``S_i = (0, k)`` revolute, ``(k, 0)`` prismatic."""
    k0, k1, k2 = tree.frames[i, 0] * w, tree.frames[i, 1] * w, tree.frames[i, 2] * w
    if tree.joints[i, 1] == REVOLUTE:
        return (m[0], m[1], m[2], m[3] + k0, m[4] + k1, m[5] + k2)
    return (m[0] + k0, m[1] + k1, m[2] + k2, m[3], m[4], m[5])


@nb.njit(cache=True, inline="always")
def joint_acceleration(tree, i, w, wd, v, a):
    r"""``a + S_i \dot w + v \times S_i w`` (``v`` the body's velocity, ``v_J = S_i w``):
    ``v \times v_J = (\omega \times v_{J,lin} + v_{lin} \times \omega_J, \omega \times \omega_J)``."""
    k0, k1, k2 = tree.frames[i, 0], tree.frames[i, 1], tree.frames[i, 2]
    j0, j1, j2 = k0 * w, k1 * w, k2 * w
    v0, v1, v2, w0, w1, w2 = v
    if tree.joints[i, 1] == REVOLUTE:   # v_J = (0, k w)
        return (a[0] + (v1 * j2 - v2 * j1), a[1] + (v2 * j0 - v0 * j2), a[2] + (v0 * j1 - v1 * j0),
                a[3] + k0 * wd + (w1 * j2 - w2 * j1), a[4] + k1 * wd + (w2 * j0 - w0 * j2),
                a[5] + k2 * wd + (w0 * j1 - w1 * j0))
    return (a[0] + k0 * wd + (w1 * j2 - w2 * j1), a[1] + k1 * wd + (w2 * j0 - w0 * j2),  # v_J = (k w, 0)
            a[2] + k2 * wd + (w0 * j1 - w1 * j0), a[3], a[4], a[5])


@nb.njit(cache=True, inline="always")
def joint_component(tree, i, f):
    """``S_i^T f``: the joint's axis against the moment (revolute) or the force (prismatic)."""
    G = tree.frames
    if tree.joints[i, 1] == REVOLUTE:
        return G[i, 0] * f[3] + G[i, 1] * f[4] + G[i, 2] * f[5]
    return G[i, 0] * f[0] + G[i, 1] * f[1] + G[i, 2] * f[2]


@nb.njit(cache=True)
def motion_pass(tree, W, qd, qdd, a0, sv, sa):
    r"""Body velocities (slot ``sv``) and accelerations (slot ``sa``) of the forward recursion (module docstring).

    ``a0`` (6,) is the base's acceleration: ``tree.base_acceleration`` (``-g``), or zeros for a pass
    without gravity; the base does not move (``v_0 = 0``). Needs the placements (:func:`joint_transforms`).
    """
    J = tree.joints
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    base = (a0[0], a0[1], a0[2], a0[3], a0[4], a0[5])
    for i in range(J.shape[0]):
        par, iv = J[i, 0], J[i, 2]
        X = placement(W, i)
        if par < 0:
            v, a = zero, act_inv(X, base)
        else:
            v, a = act_inv(X, load(W, par, sv)), act_inv(X, load(W, par, sa))
        v = joint_velocity(tree, i, qd[iv], v)
        store(W, i, sv, v)
        store(W, i, sa, joint_acceleration(tree, i, qd[iv], qdd[iv], v, a))


@nb.njit(cache=True, inline="always")
def body_features(v, a):
    r"""The 12 features of ``(v, a)`` that ``Y_b`` is linear in: ``a' = a_{lin} + \omega \times v_{lin}``,
    ``\alpha``, ``(\omega_0^2, \omega_1^2, \omega_2^2, \omega_0 \omega_1, \omega_0 \omega_2, \omega_1 \omega_2)``."""
    v0, v1, v2, w0, w1, w2 = v
    return (a[0] + (w1 * v2 - w2 * v1), a[1] + (w2 * v0 - w0 * v2), a[2] + (w0 * v1 - w1 * v0),
            a[3], a[4], a[5], w0 * w0, w1 * w1, w2 * w2, w0 * w1, w0 * w2, w1 * w2)


@nb.njit(cache=True, inline="always")
def feature_difference(x, y):
    """``x - y`` of two 12-tuples of :func:`body_features` (the features of ``Y_b(x) - Y_b(y)``)."""
    return (x[0] - y[0], x[1] - y[1], x[2] - y[2], x[3] - y[3], x[4] - y[4], x[5] - y[5],
            x[6] - y[6], x[7] - y[7], x[8] - y[8], x[9] - y[9], x[10] - y[10], x[11] - y[11])


@nb.njit(cache=True)
def write_body_regressor(phi, Yb):
    r"""``Y_b`` (6, 10) from the features ``phi`` (:func:`body_features`): Pinocchio's ``bodyRegressor``.

    Columns (module docstring): ``m``: ``(a', 0)``; ``m c``: force ``([\alpha]_\times + \omega \omega^T -
    |\omega|^2 I)``, moment ``-[a']_\times``; ``I``: moment ``L(\alpha) + [\omega]_\times L(\omega)``.
    """
    p0, p1, p2, al0, al1, al2, w00, w11, w22, w01, w02, w12 = phi
    cols = (
        (p0, p1, p2, 0.0, 0.0, 0.0),                                   # m
        (-(w11 + w22), w01 + al2, w02 - al1, 0.0, -p2, p1),            # m c_x
        (w01 - al2, -(w00 + w22), w12 + al0, p2, 0.0, -p0),            # m c_y
        (w02 + al1, w12 - al0, -(w00 + w11), -p1, p0, 0.0),            # m c_z
        (0.0, 0.0, 0.0, al0, w02, -w01),                               # I_xx
        (0.0, 0.0, 0.0, al1 - w02, al0 + w12, w00 - w11),              # I_xy
        (0.0, 0.0, 0.0, -w12, al1, w01),                               # I_yy
        (0.0, 0.0, 0.0, al2 + w01, w22 - w00, al0 - w12),              # I_xz
        (0.0, 0.0, 0.0, w11 - w22, al2 - w01, al1 + w02),              # I_yz
        (0.0, 0.0, 0.0, w12, -w02, al2),                               # I_zz
    )
    for c in range(10):
        col = cols[c]
        for r in range(6):
            Yb[r, c] = col[r]


@nb.njit(cache=True, inline="always")
def body_force(phi, pi, o):
    r"""``Y_b \pi_b`` (a force, 6-tuple), ``\pi_b = pi[o:o + 10]``: :func:`write_body_regressor`'s matrix times it."""
    p0, p1, p2, al0, al1, al2, w00, w11, w22, w01, w02, w12 = phi
    m, cx, cy, cz, ixx, ixy, iyy, ixz, iyz, izz = (pi[o], pi[o + 1], pi[o + 2], pi[o + 3], pi[o + 4], pi[o + 5],
                                                   pi[o + 6], pi[o + 7], pi[o + 8], pi[o + 9])
    return (p0 * m - (w11 + w22) * cx + (w01 - al2) * cy + (w02 + al1) * cz,
            p1 * m + (w01 + al2) * cx - (w00 + w22) * cy + (w12 - al0) * cz,
            p2 * m + (w02 - al1) * cx + (w12 + al0) * cy - (w00 + w11) * cz,
            p2 * cy - p1 * cz + al0 * ixx + (al1 - w02) * ixy - w12 * iyy + (al2 + w01) * ixz + (w11 - w22) * iyz
            + w12 * izz,
            -p2 * cx + p0 * cz + w02 * ixx + (al0 + w12) * ixy + al1 * iyy + (w22 - w00) * ixz + (al2 - w01) * iyz
            - w02 * izz,
            p1 * cx - p0 * cy - w01 * ixx + (w00 - w11) * ixy + w01 * iyy + (al0 - w12) * ixz + (al1 + w02) * iyz
            + al2 * izz)


@nb.njit(cache=True, inline="always")
def body_regressor_transpose(phi, m, out, o):
    r"""``out[o:o + 10] = Y_b^T m`` for the motion ``m`` (6-tuple): :func:`write_body_regressor`'s matrix,
    transposed, times it."""
    p0, p1, p2, al0, al1, al2, w00, w11, w22, w01, w02, w12 = phi
    f0, f1, f2, n0, n1, n2 = m
    out[o] = p0 * f0 + p1 * f1 + p2 * f2
    out[o + 1] = -(w11 + w22) * f0 + (w01 + al2) * f1 + (w02 - al1) * f2 - p2 * n1 + p1 * n2
    out[o + 2] = (w01 - al2) * f0 - (w00 + w22) * f1 + (w12 + al0) * f2 + p2 * n0 - p0 * n2
    out[o + 3] = (w02 + al1) * f0 + (w12 - al0) * f1 - (w00 + w11) * f2 - p1 * n0 + p0 * n1
    out[o + 4] = al0 * n0 + w02 * n1 - w01 * n2
    out[o + 5] = (al1 - w02) * n0 + (al0 + w12) * n1 + (w00 - w11) * n2
    out[o + 6] = -w12 * n0 + al1 * n1 + w01 * n2
    out[o + 7] = (al2 + w01) * n0 + (w22 - w00) * n1 + (al0 - w12) * n2
    out[o + 8] = (w11 - w22) * n0 + (al2 - w01) * n1 + (al1 + w02) * n2
    out[o + 9] = w12 * n0 - w02 * n1 + al2 * n2


@nb.njit(cache=True)
def joint_torque_regressor_into(tree, q, v, a, Y, work):
    r"""``Y = Y(q, v, a)`` (nv, 10 nb), Pinocchio's ``computeJointTorqueRegressor`` (module docstring).

    Each body's block ``Y_b(v_i, a_i)`` is carried up to the root, one ancestor ``j`` at a time
    (``{}^{\lambda}X_j^*`` on each of its 10 columns), its row ``S_j^T (\cdot)`` written on the way.
    """
    J = tree.joints
    nb_ = J.shape[0]
    W = regressor_views(work, nb_)
    joint_transforms(tree, q, W)
    motion_pass(tree, W, v, a, tree.base_acceleration, V, A)
    for r in range(Y.shape[0]):
        for c in range(Y.shape[1]):
            Y[r, c] = 0.0
    blk = np.zeros((6, 10))
    for i in range(nb_):
        write_body_regressor(body_features(load(W, i, V), load(W, i, A)), blk)
        j = i
        while True:
            for c in range(10):
                Y[J[j, 2], 10 * i + c] = joint_component(tree, j, blk[:, c])
            par = J[j, 0]
            if par < 0:
                break
            X = placement(W, j)
            for c in range(10):
                f = act_force(X, (blk[0, c], blk[1, c], blk[2, c], blk[3, c], blk[4, c], blk[5, c]))
                for r in range(6):
                    blk[r, c] = f[r]
            j = par


def joint_torque_regressor(tree: KinematicTree, q, v, a) -> np.ndarray:
    """:func:`joint_torque_regressor_into` into new arrays: ``Y(q, v, a)``, (nv, 10 nb)."""
    nb_ = tree.joints.shape[0]
    Y = np.zeros((nb_, 10 * nb_))
    f = np.ascontiguousarray
    joint_torque_regressor_into(tree, f(q, dtype=float), f(v, dtype=float), f(a, dtype=float), Y,
                                np.zeros(regressor_work_size(nb_)))
    return Y


def body_regressor(v, a) -> np.ndarray:
    """``Y_b(v, a)`` (6, 10) for the spatial velocity and acceleration ``v``, ``a`` (6,) (``pin.bodyRegressor``)."""
    Yb = np.zeros((6, 10))
    write_body_regressor(body_features(tuple(float(x) for x in v), tuple(float(x) for x in a)), Yb)
    return Yb
