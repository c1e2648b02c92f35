r"""The RBF-NN baseline's law compiled: :func:`nf_pin.controllers.rbf_nn.rbf_law`, the weights advanced once per step.

The weights ``\hat w`` (``n N L`` numbers: 56 658 on a 7-joint arm, against 14 for ``(q, \dot q)``) obey a linear
law, ``\dot{\hat w} = a \hat w - \Gamma b``, ``a = -\Gamma \sigma``, driven by the rank-one ``b = s \otimes \phi
\otimes \psi`` of the stage. So one RK4 step of them is, exactly (in exact arithmetic),

.. math::
    \hat w_s = \alpha_s \hat w + \sum_{m < s} \beta_{sm} b_m \ (\text{stage } s = 0..3), \qquad
    \hat w \leftarrow \rho\, \hat w + \sum_{m=0}^{3} c_m b_m,

with ``\alpha``, ``\beta``, ``\rho``, ``c`` polynomials in ``a h`` and ``\Gamma h`` (:func:`rk4_coefficients`).
The weights are therefore the kernel's *discrete* state (``Kernel.discrete``: RK4 neither combines nor copies
them), and a stage's torque needs one pass over them,

.. math::
    u_{s,j} = \alpha_s \sum_l \psi_{s,l} \sum_k \phi_{s,k} \hat w_{jkl}
    + \sum_{m < s} \beta_{sm}\, s_{m,j}\, (\phi_m \cdot \phi_s)(\psi_m \cdot \psi_s) - K_j s_{s,j},

where the straightforward stage (``\hat w_s`` formed, ``\dot{\hat w}`` written, RK4 combining both) takes about
six. :func:`rbf_after_step` then applies the step's update in one more pass, ``\hat w + ((\rho - 1) \hat w +
\sum_m c_m b_m)`` (``\rho - 1`` and ``\alpha_s - 1`` formed without the 1: a factor near 1 rounded to a double
would scale the weights by its rounding error at every step). The sums over ``k`` and the update run along ``l``
with the weights in place (loops the compiler vectorises; rows shorter than :data:`SHORT_ROWS` use the formed
basis ``\phi \otimes \psi`` instead); the exponentials are :func:`~nf_pin.controllers.kernels.layout.exp_into`'s.
The numbers are ``rbf_law``'s integrated by the simulator's RK4 to rounding: the sums are associated otherwise
(``tests/test_kernels.py`` holds one step to RK4 of ``rbf_law``, runs to ``Controller.evaluate``'s and fig2 runs
to the previous kernel's).

Under sampled control (the simulator calls the law at stage 0 of a sampling step only and holds its ``(u,
\dot z)``) the held derivative ``\dot{\hat w}`` is formed at that stage (:func:`rbf_after_step` sees which
stages ran) and applied as RK4 applies a constant derivative.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from nf_pin.controllers.kernels.layout import (
    borrowed,
    dot,
    exp_into,
    held_step,
    rank4_step,
    rows_view,
    stage_buffers,
    stages_ran,
)

__all__ = ["RBFParams", "SHORT_ROWS", "rk4_coefficients", "rbf_workspace_size", "rbf_pack", "rbf_unpack",
           "rbf_law_into", "rbf_stage", "rbf_after_step", "rbf_internals"]


class RBFParams(NamedTuple):
    """Parameters of :func:`rbf_law_into` (the arguments of ``rbf_law`` of the same names) and its step's scratch."""

    centers: np.ndarray      #: (N, n) RBF centres
    lam: np.ndarray          #: (n,) the sliding-variable slope r
    K: np.ndarray            #: (n,) feedback gain
    inv_width2: float        #: 1 / w^2
    gamma: float             #: adaptation gain
    sigma: float             #: sigma-modification
    rk4: np.ndarray          #: (26,) :func:`rk4_coefficients` of the step (nan until the step is known)
    stages: np.ndarray       #: (4, N + L + n + 1) per stage: phi, psi, s and whether the law ran at it
    held: np.ndarray         #: (n N L,) the held derivative of the weights under sampled control
    work: np.ndarray         #: (:func:`rbf_workspace_size`,) scratch
    ebits: np.ndarray        #: (N,) int64 scratch of :func:`~nf_pin.controllers.kernels.layout.exp_into`


#: Rows of fewer weights than this (``L = n + n^2 + 1``: 7 on the two-link arm, 13 on a 3-joint one; 43 on a 6-joint
#: one) are too short for the sums over the centres along them: a stage forms the basis ``\\phi \\otimes \\psi`` and
#: takes one vectorised product per joint over its ``N L`` weights instead (the same sum, associated otherwise).
SHORT_ROWS = 16


def rbf_workspace_size(n: int, N: int) -> int:
    """Scratch floats of :func:`rbf_law_into`: ``\\dot q_r`` (n), the exponents of the RBFs (N)."""
    return n + N


def rk4_coefficients(h: float, gamma: float, sigma: float) -> np.ndarray:
    r"""``(\alpha_{0..3} - 1, \beta (4 x 4, row-major), \rho - 1, c_{0..3}, h)`` of one RK4 step ``h`` of ``\dot w = a
    w - \Gamma b_s`` (module docstring), ``a = -\Gamma \sigma``: stage ``s``'s weights ``\alpha_s w + \sum_{m<s}
    \beta_{sm} b_m``, the step's end ``\rho w + \sum_m c_m b_m``. RK4's stages: ``w_s = w + c_s k_{s-1}``
    (``c = (0, h/2, h/2, h)``), ``k_s = a w_s - \Gamma b_s``, ``w + h/6 (k_0 + 2 k_1 + 2 k_2 + k_3)``.

    ``\alpha - 1`` and ``\rho - 1`` (of the order of ``a h``) are formed without the 1 and applied as ``w + (\rho - 1)
    w``: ``\rho`` rounded to a double would scale the weights by its rounding error (~1e-16) at every step, an
    error that adds up over a run (the straightforward RK4 rounds only the small increments)."""
    a = -float(gamma) * float(sigma)
    g = float(gamma)
    c = (0.0, 0.5 * h, 0.5 * h, h)
    dalpha = np.zeros(4)    # alpha_s - 1
    beta = np.zeros((4, 4))
    for s in range(1, 4):   # w_s = w + c_s (a w_{s-1} - gamma b_{s-1})
        dalpha[s] = c[s] * a * (1.0 + dalpha[s - 1])
        beta[s, :s - 1] = c[s] * a * beta[s - 1, :s - 1]
        beta[s, s - 1] = -c[s] * g
    weights = (1.0, 2.0, 2.0, 1.0)
    drho = h / 6.0 * sum(wt * a * (1.0 + dalpha[s]) for s, wt in enumerate(weights))
    cm = np.array([h / 6.0 * sum(wt * (a * beta[s, m] - (g if m == s else 0.0)) for s, wt in enumerate(weights))
                   for m in range(4)])
    return np.concatenate([dalpha, beta.ravel(), [drho], cm, [h]])


def rbf_pack(p: RBFParams) -> np.ndarray:
    """``p`` as one float array (copies of its arrays), as :func:`rbf_stage` and :func:`rbf_after_step` take it: handing
    a compiled function one array costs about 0.1 us, :class:`RBFParams` (nine arrays) about 0.6 us, as much as a
    two-link stage's law. Layout (:func:`rbf_unpack`): ``N``, ``1 / w^2``, ``\\Gamma``, ``\\sigma``, then ``r``,
    ``K``, ``rk4``, the centres, ``stages``, ``held``, ``work`` and ``ebits`` (their bits)."""
    parts = [np.array([p.centers.shape[0], p.inv_width2, p.gamma, p.sigma], dtype=float), p.lam,
             p.K, p.rk4, p.centers, p.stages, p.held, p.work, np.ascontiguousarray(p.ebits).view(np.float64)]
    return np.concatenate([np.ascontiguousarray(a, dtype=np.float64).ravel() for a in parts])


@nb.njit(cache=True)
def rbf_unpack(P, n):
    """The :class:`RBFParams` of views of a packed array (:func:`rbf_pack`) for ``n`` joints."""
    Nc = int(P[0])
    L = n + n * n + 1
    o = 4
    lam = P[o:o + n]
    o += n
    K = P[o:o + n]
    o += n
    rk = P[o:o + 26]
    o += 26
    centers = rows_view(P[o:o + Nc * n], Nc, n)
    o += Nc * n
    w = Nc + L + n + 1
    stages = rows_view(P[o:o + 4 * w], 4, w)
    o += 4 * w
    held = P[o:o + n * Nc * L]
    o += n * Nc * L
    work = P[o:o + n + Nc]     # rbf_workspace_size
    o += n + Nc
    ebits = P[o:o + Nc].view(np.int64)
    return RBFParams(centers, lam, K, P[1], P[2], P[3], rk, stages, held, work, ebits)


@nb.njit(cache=True)
def rbf_law_into(x, W, ref, p, s_stage, u):
    r"""Stage ``s_stage`` of ``rbf_law`` (``nf_pin.controllers.rbf_nn``) into ``u``, the weights held (module
    docstring).

    ``e = q - q_d``, ``s = \dot e + r e``, ``\dot q_r = \dot q_d - r e``, ``\ddot q_r = \ddot q_d - r \dot e``;
    ``\phi_k = \exp(-\|q - c_k\|^2 / w^2)``, ``\psi = (\ddot q_r, \dot q \otimes \dot q_r, 1)``;
    ``u_j = \sum_{kl} \hat w_{s,jkl} \phi_k \psi_l - K_j s_j`` with the stage's weights ``\hat w_s = \alpha_s
    \hat w + \sum_{m<s} \beta_{sm} b_m`` from the step's start ``W`` (``\hat w`` (n, N, L) row-major) and the
    earlier stages' ``b_m = s_m \otimes \phi_m \otimes \psi_m`` (kept in ``p.stages``, where this stage's go);
    ``\alpha_s \hat w`` as ``\hat w + (\alpha_s - 1) \hat w``.

    ``x = (q, q')``, ``ref`` rows ``q_d, q_d', q_d''``.
    """
    n = u.shape[0]
    centers = p.centers
    Nc = centers.shape[0]
    L = n + n * n + 1
    r, Kg = p.lam, p.K
    inv_width2 = p.inv_width2
    work = p.work
    st = p.stages
    phi = st[s_stage, 0:Nc]
    psi = st[s_stage, Nc:Nc + L]
    s = st[s_stage, Nc + L:Nc + L + n]
    vr = work[0:n]
    arg = work[n:n + Nc]
    qd, vd, ad = ref[0], ref[1], ref[2]
    for j in range(n):
        e = x[j] - qd[j]
        ed = x[n + j] - vd[j]
        s[j] = ed + r[j] * e
        vr[j] = vd[j] - r[j] * e
        psi[j] = ad[j] - r[j] * ed
    for i in range(n):
        for j in range(n):
            psi[n + i * n + j] = x[n + i] * vr[j]
    psi[L - 1] = 1.0
    for k in range(Nc):
        acc = 0.0
        for j in range(n):
            d = x[j] - centers[k, j]
            acc += d * d
        arg[k] = -acc * inv_width2
    exp_into(arg, phi, p.ebits)     # (from another array than phi's: the compiler then vectorises it)
    rk = p.rk4
    dalpha = rk[s_stage]    # alpha_s - 1
    if L < SHORT_ROWS:      # the basis b = phi (x) psi formed: u_j = alpha_s W_j . b, one vectorised sum per joint
        NL = Nc * L
        b = np.empty(NL)
        for k in range(Nc):
            pk = phi[k]
            row = b[k * L:(k + 1) * L]
            for l in range(L):
                row[l] = pk * psi[l]
        for j in range(n):
            acc = dot(W[j * NL:(j + 1) * NL], b, NL)
            u[j] = acc + dalpha * acc
    else:                   # alpha_s sum_l psi_l sum_k phi_k w_jkl: the sums over k along l (vectorised), W read once
        G = np.empty(L)     # its own array (not a view of p's): the compiler keeps the sums apart from the weights
        for j in range(n):
            for l in range(L):
                G[l] = 0.0
            for k in range(Nc):
                pk = phi[k]
                base = (j * Nc + k) * L
                w = W[base:base + L]    # a row view: indices from 0, no negative-index test in the loop
                for l in range(L):
                    G[l] += pk * w[l]
            acc = dot(psi, G, L)
            u[j] = acc + dalpha * acc
    for m in range(s_stage):  # + beta_sm s_m (phi_m . phi_s)(psi_m . psi_s)
        f = rk[4 + 4 * s_stage + m] * dot(st[m, 0:Nc], phi, Nc) * dot(st[m, Nc:Nc + L], psi, L)
        for j in range(n):
            u[j] += f * st[m, Nc + L + j]
    for j in range(n):
        u[j] -= Kg[j] * s[j]
    flag = Nc + L + n
    if s_stage == 0:        # a step starts: the stages that ran (rbf_after_step reads them)
        for m in range(1, 4):
            st[m, flag] = 0.0
    st[s_stage, flag] = 1.0


@nb.njit(cache=True)
def rbf_stage(s, k, B, R, dyn, P):
    """The :class:`~nf_pin.controllers.base.Kernel` ``law`` of the RBF-NN controller at RK4 stage ``s``: the stage
    state's ``(q, q')``, the weights at the step's start (``X``: a discrete state, not copied into ``X_s``); ``P`` the
    packed :class:`RBFParams` (:func:`rbf_pack`)."""
    n = R.shape[2]
    X, x, _, U, tau = stage_buffers(borrowed(B), n)  # views without reference counting: B outlives the call
    ref = R[k]
    u = U[s]
    rbf_law_into(x, X[2 * n:], ref, rbf_unpack(borrowed(P), n), s, u)
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


@nb.njit(cache=True)
def rbf_after_step(k, B, R, P):
    r"""The :class:`~nf_pin.controllers.base.Kernel` ``after_step``: the weights (``X[2n:]``) over the step.

    The four stages ran: ``\hat w \leftarrow \rho \hat w + \sum_m c_m b_m`` (module docstring). Only stage 0 (the
    sampling instant of sampled control, whose ``\dot{\hat w}`` the simulator holds over the step): the held
    ``k_h = -\Gamma (b_0 + \sigma \hat w)`` formed and applied as RK4 applies a constant derivative, ``\hat w +
    h/6 (((k_h + 2 k_h) + 2 k_h) + k_h)``; none (a held step): the same with the ``k_h`` kept.
    """
    n = R.shape[2]
    p = rbf_unpack(borrowed(P), n)
    X, _, _, _, _ = stage_buffers(borrowed(B), n)
    W = X[2 * n:]
    Nc = p.centers.shape[0]
    L = n + n * n + 1
    st = p.stages
    flag = Nc + L + n
    rk = p.rk4
    if stages_ran(st, flag) == 4:
        drho = rk[20]       # rho - 1
        c0, c1, c2, c3 = rk[21], rk[22], rk[23], rk[24]
        o = Nc + L
        Psi = np.empty((4, L))  # the stages' psi in an array of its own: the compiler keeps it apart from the weights
        for m in range(4):
            for l in range(L):
                Psi[m, l] = st[m, Nc + l]
        for j in range(n):
            a0, a1, a2, a3 = c0 * st[0, o + j], c1 * st[1, o + j], c2 * st[2, o + j], c3 * st[3, o + j]
            for kk in range(Nc):
                base = (j * Nc + kk) * L
                rank4_step(W[base:base + L], drho, a0 * st[0, kk], a1 * st[1, kk], a2 * st[2, kk], a3 * st[3, kk], Psi)
    else:
        held = p.held
        if st[0, flag] != 0.0:  # the sampling instant: the derivative rbf_law gives at stage 0, held
            gamma, sigma = p.gamma, p.sigma
            phi, psi = st[0, 0:Nc], st[0, Nc:Nc + L]
            for j in range(n):
                g = st[0, Nc + L + j]
                for kk in range(Nc):
                    pk = phi[kk]
                    base = (j * Nc + kk) * L
                    for l in range(L):
                        held[base + l] = -gamma * (g * (pk * psi[l]) + sigma * W[base + l])
        held_step(W, held, rk[25])
    for m in range(4):
        st[m, flag] = 0.0


@nb.njit(cache=True)
def rbf_internals(X, n, out, ip):
    r"""``out = (\|\hat w\|, \|\hat w\|)``: ``weights_norm``, ``weights_change`` (``\hat w(0) = 0``); the sum of squares
    vectorised (:func:`~nf_pin.controllers.kernels.layout.dot`: the simulator records it at every step by default,
    over all ``n N L`` weights)."""
    W = X[2 * n:]
    out[0] = np.sqrt(dot(W, W, W.shape[0]))
    out[1] = out[0]
