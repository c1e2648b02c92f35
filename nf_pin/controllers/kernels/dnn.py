r"""The DNN comparator's law compiled: :func:`nf_pin.controllers.dnn.dnn_law` (the paper's [18], docs/dnn.md).

The law is ``dnn_law``'s, to rounding; the work is arranged for speed (it has 100 sigmoid units and
2 x 308 weights where the NF law has 8 rules and 2 x 112; docs/dnn.md, "Step cost", has the measurements):

- the weights ``\hat W`` (``n n_a`` numbers: 2 898 on a 7-joint arm, against 4n for ``(q, \dot q, \hat x)``) are
  the kernel's *discrete* state (``Kernel.discrete``: RK4 neither combines nor copies them). Per row their law
  is linear, ``\dot{\hat W}_j = a_{sj} \hat W_j + g_{sj} (S_{e,sj} Y_s + \sigma_m W_{0j})`` with the stage's rate
  ``g_{sj} = \eta_j`` (Eq. (37)) and ``a_{sj} = -g_{sj} \sigma_m``, so RK4's stage weights are ``\hat W_{s,j} =
  \alpha_{sj} \hat W_j + \sum_{m<s} \beta_{smj} Y_m + \gamma_{sj} W_{0j}`` (``\alpha``, ``\beta``, ``\gamma`` from the
  earlier stages' rates and RK4's ``c_s``, :func:`dnn_law_into`) and the stage's ``u_j = -\hat W_{s,j} Y_s - K_j
  S_{e,j}`` needs one product ``\hat W_j \cdot Y_s`` per row and the products ``Y_m \cdot Y_s`` of the stages before;
  :func:`dnn_after_step` applies the step, ``\hat W_j \leftarrow \hat W_j + (\rho_j - 1) \hat W_j + \sum_m c_{mj}
  Y_m + c^0_j W_{0j}``, in one pass (``\alpha - 1``, ``\rho - 1`` formed without the 1: no rounding of a factor
  near 1 applied at every step). Under sampled control the held derivative (Eq. (29) at the sampling stage) is
  formed and applied as RK4 applies a constant one;
- the units' input weights are fixed: ``V`` and ``c`` are one table ``VcT`` (2n + 1, L), stored by
  input, so that ``a_k = ((V_{k0} z_0 + V_{k1} z_1) + ...) + c_k`` is summed for all units at once
  (the same sum per unit, in a loop the compiler vectorises);
- ``e^{-|a|}`` is computed here, not by the C library (whose ``exp`` is a call per unit, 2/3 of
  the law's time): ``2^m e^r``, ``m = round(-|a| / ln 2)``, ``r = -|a| - m ln 2`` (two-part
  ``ln 2``, exact products), ``e^r`` by its Taylor polynomial to degree 13 (truncation below
  5e-18 relative), ``2^m`` from its bits (:func:`~nf_pin.controllers.kernels.layout.exp_poly`). The logistic
  computed from it equals the one from ``numpy.exp`` bitwise on 92 % of 200 000 test arguments, within 3e-16
  relative on the others; ``e^{-|a|}`` is floored at ``e^{-708}`` (3e-308), where a double stops being normal;
- the logistic ``(1 \text{ or } e) / (1 + e)`` selects its numerator without a branch and the
  law is compiled with ``error_model="numpy"`` (no divisor can be 0: ``1 + e >= 1``,
  ``\|Y\|_\infty + 0.5 >= 0.5``), so that no ``ZeroDivisionError`` test keeps the loops scalar;
- ``\|Y\|_\infty`` in four interleaved running maxima (the maximum of a set does not depend on the
  order), and over the ``\phi \otimes \hat h`` block as ``\max_j \mathrm{fl}(\max_k |s_k| |\hat h_j|)``,
  equal to ``\max_{kj} |\mathrm{fl}(s_k \hat h_j)|`` (rounding is monotone);
- the products ``\hat W_j \cdot Y`` in vectorised partial sums (:func:`~nf_pin.controllers.kernels.layout.dot`,
  reassociated: the same number to rounding);
- on the two-link arm (``n = 2``) the units' sums and the ``\phi \otimes \hat h`` block each have one
  loop instead of nested ones (the same operations).

``tests/test_dnn.py`` holds the stages and the step equal to RK4 of ``dnn_law`` at seeded random inputs, and a
compiled run equal to an ``evaluate`` one.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from nf_pin.controllers.kernels.layout import (
    EXP_FLOOR,
    LN2_HI,
    LN2_LO,
    LOG2E,
    borrowed,
    dot,
    held_step,
    rank4_step,
    rows_view,
    stage_buffers,
    stages_ran,
)
from nf_pin.controllers.kernels.layout import exp_poly as _exp_poly

__all__ = ["DNNParams", "dnn_params", "dnn_pack", "dnn_unpack", "dnn_workspace_size", "dnn_law_into", "dnn_stage",
           "dnn_after_step", "dnn_internals"]


class DNNParams(NamedTuple):
    """Parameters of :func:`dnn_law_into` (the arguments of ``dnn_law`` of the same names)."""

    W0: np.ndarray           #: (n n_a,) sigma-modification anchor of Eq. (29), row-major
    VcT: np.ndarray          #: (2n + 1, L_2 + L_1) the units' input weights V and offsets c, transposed (c last row)
    hidden_phi: int          #: L_2, the first units (phi); the other L_1 are sigma
    gains: np.ndarray        #: (4, n) rows r (Eq. (21)), r0 (Eq. (23)), K (Eq. (25)), c_j of (37) (rate_scale in)
    sigma: float             #: Eq. (29)
    learn: float             #: 1 = Eq. (29), -1 flipped, 0 frozen
    premise_plant: bool      #: units fed the plant's x (True) or x-hat (False)
    offset: float            #: the units' shift, s = logistic - offset
    rate_offset: float       #: Eq. (37)'s 0.5 (``nf_adaptive.RATE_OFFSET``)
    work: np.ndarray         #: (:func:`dnn_workspace_size`,) scratch
    ebits: np.ndarray        #: (L_2 + L_1,) int64 scratch (the exponents of 2^m in :func:`dnn_law_into`)
    zero_anchor: bool        #: W0 is zero (Eq. (29)'s anchor at the "totally unknown" start)
    h: float                 #: the RK4 step (nan until the run's step is known)
    stages: np.ndarray       #: (4, n_a + 10 n + 1) per stage: Y, its per-row coefficients, whether the law ran at it
    held: np.ndarray         #: (n n_a,) the held derivative of the weights under sampled control


def dnn_params(W0, VcT, hidden_phi, gains, sigma, learn, premise_plant, offset, rate_offset, h) -> np.ndarray:
    """The packed parameters (:func:`dnn_pack`) of the law for ``n`` = ``gains.shape[1]`` joints, with its scratch, for
    the RK4 step ``h``: what :func:`dnn_stage` and :func:`dnn_after_step` take."""
    n = gains.shape[1]
    L = VcT.shape[1]
    na = n * int(hidden_phi) + 2 * n + (L - int(hidden_phi))
    W0 = np.ascontiguousarray(W0, dtype=float).ravel()
    return dnn_pack(DNNParams(
        W0=W0, VcT=np.ascontiguousarray(VcT, dtype=float), hidden_phi=int(hidden_phi),
        gains=np.ascontiguousarray(gains, dtype=float), sigma=float(sigma), learn=float(learn),
        premise_plant=bool(premise_plant), offset=float(offset), rate_offset=float(rate_offset),
        work=np.zeros(dnn_workspace_size(n, L, na)), ebits=np.zeros(L, dtype=np.int64), zero_anchor=not np.any(W0),
        h=float(h), stages=np.zeros((4, na + 10 * n + 1)), held=np.zeros(n * na)))


def dnn_pack(p: DNNParams) -> np.ndarray:
    """``p`` as one float array (copies), as the compiled functions take it (handing them one array costs about 0.1
    us, :class:`DNNParams` about 0.4 us). Layout (:func:`dnn_unpack`): ``n``, ``L``, ``L_2``, ``\\sigma``, learn,
    premise_plant, offset, rate_offset, zero_anchor, ``h``, then ``W0``, ``VcT``, ``gains``, ``work``, ``ebits`` (their
    bits), ``stages``, ``held``."""
    n, L = p.gains.shape[1], p.VcT.shape[1]
    head = [n, L, p.hidden_phi, p.sigma, p.learn, float(p.premise_plant), p.offset, p.rate_offset,
            float(p.zero_anchor), p.h]
    parts = [np.array(head, dtype=float), p.W0, p.VcT, p.gains, p.work, np.ascontiguousarray(p.ebits).view(np.float64),
             p.stages, p.held]
    return np.concatenate([np.ascontiguousarray(a, dtype=np.float64).ravel() for a in parts])


@nb.njit(cache=True)
def dnn_unpack(P):
    """The :class:`DNNParams` of views of a packed array (:func:`dnn_pack`)."""
    n, L, L2 = int(P[0]), int(P[1]), int(P[2])
    na = n * L2 + 2 * n + (L - L2)
    o = 10
    W0 = P[o:o + n * na]
    o += n * na
    VcT = rows_view(P[o:o + (2 * n + 1) * L], 2 * n + 1, L)
    o += (2 * n + 1) * L
    gains = rows_view(P[o:o + 4 * n], 4, n)
    o += 4 * n
    nw = 2 * n + 2 * L + na     # dnn_workspace_size
    work = P[o:o + nw]
    o += nw
    ebits = P[o:o + L].view(np.int64)
    o += L
    w = na + 10 * n + 1
    stages = rows_view(P[o:o + 4 * w], 4, w)
    o += 4 * w
    held = P[o:o + n * na]
    return DNNParams(W0, VcT, L2, gains, P[3], P[4], P[5] != 0.0, P[6], P[7], work, ebits, P[8] != 0.0, P[9],
                     stages, held)


def dnn_workspace_size(n: int, n_units: int, n_a: int) -> int:
    """Scratch floats of :func:`dnn_law_into`: ``S_e``, ``\\hat h`` (2n), the units (L), ``Y`` (n_a), ``exp(r)`` (L)."""
    return 2 * n + 2 * n_units + n_a


@nb.njit(cache=True, inline="always")
def _absmax(buf, start, stop):
    """``max |buf[start:stop]|`` (0 if empty) in four interleaved running maxima: the same number as one
    running maximum (the maximum does not depend on the order), without its chain of dependent steps."""
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    m3 = 0.0
    i = start
    while i + 3 < stop:
        m0 = max(m0, abs(buf[i]))
        m1 = max(m1, abs(buf[i + 1]))
        m2 = max(m2, abs(buf[i + 2]))
        m3 = max(m3, abs(buf[i + 3]))
        i += 4
    while i < stop:
        m0 = max(m0, abs(buf[i]))
        i += 1
    return max(max(m0, m1), max(m2, m3))


@nb.njit(cache=True, error_model="numpy")  # no ZeroDivisionError branch (no divisor can be 0): the loops vectorise
def dnn_law_into(x, Wh, ref, p, s_stage, u, dz):
    r"""Stage ``s_stage`` of the DNN controller into buffers: ``dnn_law`` of ``nf_pin.controllers.dnn``, the weights
    held (module docstring).

    ``S_0`` (Eq. (21)), ``\hat h`` (after Eq. (22)), ``S_e`` (Eq. (26)); the units
    ``s_k = logistic(V_k \cdot z + c_k) - offset``; ``Y = (\phi \otimes \hat h, \hat x, \sigma)``;
    ``u = -\hat W_s Y - K S_e`` (Eqs. (24), (25)) with the stage's weights ``\hat W_s`` from the step's start and
    the earlier stages' Eq. (29), ``\dot{\hat W} = \eta (S_e Y^T + \sigma_m (W_0 - \hat W))``, ``\eta_j = c_j /
    (\|Y\|_\infty + 0.5)`` (Eq. (37)), whose terms this stage keeps in ``p.stages``; ``\dot{\hat x} = (\hat q',
    -\hat h)`` (Eqs. (20), (23)).

    Parameters
    ----------
    x : (>= 4n,) the stage state ``(q, q', \hat x, ...)``.
    Wh : (n n_a,) the weights at the step's start ``vec \hat W`` (row-major).
    ref : (>=3, n) rows ``q_d, q_d', q_d''``.
    p : :class:`DNNParams`.
    s_stage : the RK4 stage (0-3).
    u : (n,) out: Eq. (25).
    dz : (2n,) out: ``\dot{\hat x} = (\hat q', -\hat h)``.
    """
    n = u.shape[0]
    VcT, W0, gains, work = p.VcT, p.W0, p.gains, p.work
    L, nin = VcT.shape[1], VcT.shape[0] - 1
    L2 = p.hidden_phi
    L1 = L - L2
    na = n * L2 + 2 * n + L1
    sigma, learn, shift = p.sigma, p.learn, p.offset
    # S_e at work[0:n], h-hat at work[n:2n] (by index: a view costs a reference count in and out)
    s = work[2 * n:2 * n + L]
    st = p.stages
    Y = st[s_stage, 0:na]           # this stage's Y, kept for the later stages and the step
    pe = work[2 * n + L + na:2 * n + 2 * L + na]
    eb = p.ebits                    # the bits of 2^m, int64
    e2 = eb.view(np.float64)        # ... read as the float 2^m
    xh0 = 2 * n

    for j in range(n):
        rj = gains[0, j]
        qhj, vhj = x[xh0 + j], x[xh0 + n + j]
        S0 = rj * (qhj - ref[0, j]) + (vhj - ref[1, j])                   # Eq. (21)
        h = rj * (vhj - ref[1, j]) + gains[1, j] * S0 - ref[2, j]         # h-hat after Eq. (22)
        work[n + j] = h
        work[j] = rj * (x[j] - qhj) + (x[n + j] - vhj)                    # S_e, Eq. (26)
        dz[j] = vhj                                                       # Eqs. (20), (23)
        dz[n + j] = -h

    # sigmoid units (module docstring): a_k in input order, e_k = exp(-|a_k|) (module docstring), the logistic
    zoff = 0 if p.premise_plant else xh0
    x0 = x[zoff]
    if nin == 4:                            # the two-link arm: the whole sum in one loop
        x1, x2, x3 = x[zoff + 1], x[zoff + 2], x[zoff + 3]
        for k in range(L):
            s[k] = (((VcT[0, k] * x0 + VcT[1, k] * x1) + VcT[2, k] * x2) + VcT[3, k] * x3) + VcT[4, k]
    else:
        for k in range(L):
            s[k] = VcT[0, k] * x0
        for i in range(1, nin):             # unit by unit the same sum, ((V_k0 z_0 + V_k1 z_1) + ...) + c_k
            xi = x[zoff + i]
            for k in range(L):
                s[k] += VcT[i, k] * xi
        for k in range(L):
            s[k] += VcT[nin, k]
    for k in range(L):                      # exp(-|a|) = 2^m exp(r): the polynomial and the bits of 2^m
        xn = max(-abs(s[k]), EXP_FLOOR)
        m = np.floor(xn * LOG2E + 0.5)
        r = (xn - m * LN2_HI) - m * LN2_LO
        pe[k] = _exp_poly(r)
        eb[k] = (np.int64(m) + 1023) << 52
    for k in range(L):
        e = pe[k] * e2[k]
        num = 1.0 if s[k] >= 0 else e
        s[k] = num / (1.0 + e) - shift

    # Y = (phi (x) h-hat, x-hat, sigma) and ||Y||_inf (Eq. (37)), block by block
    if n == 2:                              # the two-link arm: both columns in one loop
        h0, h1 = work[2], work[3]
        for k in range(L2):
            Y[2 * k] = s[k] * h0
            Y[2 * k + 1] = s[k] * h1
    else:
        for k in range(L2):
            for j in range(n):
                Y[k * n + j] = s[k] * work[n + j]
    off = n * L2
    for i in range(2 * n):
        Y[off + i] = x[xh0 + i]
    off += 2 * n
    for k in range(L1):
        Y[off + k] = s[L2 + k]
    smax = _absmax(s, 0, L2)
    ymax = _absmax(Y, off - 2 * n, na)
    for j in range(n):
        ymax = max(ymax, smax * abs(work[n + j]))

    # Eq. (29)'s rates (37) and the stage's weights W_s = alpha_s W + sum_{m<s} beta_sm Y_m + gamma_s W0 per row
    # (module docstring), then u = -W_s Y - K S_e (Eqs. (24), (25))
    den = ymax + p.rate_offset
    a_s, gsa, g_s = st[s_stage, na:na + n], st[s_stage, na + n:na + 2 * n], st[s_stage, na + 2 * n:na + 3 * n]
    dal, gam = st[s_stage, na + 3 * n:na + 4 * n], st[s_stage, na + 4 * n:na + 5 * n]
    beta, S_s = st[s_stage, na + 5 * n:na + 9 * n], st[s_stage, na + 9 * n:na + 10 * n]
    c = 0.0 if s_stage == 0 else (p.h if s_stage == 3 else 0.5 * p.h)
    for j in range(n):
        ga, sa = learn * (gains[3, j] / den), work[j]
        g_s[j] = ga
        S_s[j] = sa
        gsa[j] = ga * sa
        a_s[j] = -ga * sigma
        for m in range(4):
            beta[m * n + j] = 0.0
        if s_stage == 0:
            dal[j] = 0.0
            gam[j] = 0.0
        else:               # W_s = W + c_s k_{s-1}, k_{s-1} = a_{s-1} W_{s-1} + g_{s-1} (S_{e,s-1} Y_{s-1} + sigma W0)
            q = s_stage - 1
            ap = st[q, na + j]
            dal[j] = c * ap * (1.0 + st[q, na + 3 * n + j])
            for m in range(q):
                beta[m * n + j] = c * ap * st[q, na + 5 * n + m * n + j]
            beta[q * n + j] = c * st[q, na + n + j]
            gam[j] = c * (ap * st[q, na + 4 * n + j] + st[q, na + 2 * n + j] * sigma)
        acc = dot(Wh[j * na:(j + 1) * na], Y, na)
        u[j] = acc + dal[j] * acc
    for m in range(s_stage):
        f = dot(st[m, 0:na], Y, na)
        for j in range(n):
            u[j] += beta[m * n + j] * f
    if not p.zero_anchor:
        for j in range(n):
            u[j] += gam[j] * dot(W0[j * na:(j + 1) * na], Y, na)
    for j in range(n):
        u[j] = -u[j] - gains[2, j] * work[j]
    flag = na + 10 * n
    if s_stage == 0:        # a step starts: the stages that ran (dnn_after_step reads them)
        for m in range(1, 4):
            st[m, flag] = 0.0
    st[s_stage, flag] = 1.0


@nb.njit(cache=True)
def dnn_after_step(k, B, R, P):
    r"""The :class:`~nf_pin.controllers.base.Kernel` ``after_step``: the weights (``X[4n:]``) over the step.

    The four stages ran: per row ``\hat W_j \leftarrow \hat W_j + (\rho_j - 1) \hat W_j + \sum_m c_{mj} Y_m +
    c^0_j W_{0j}`` (module docstring). Only stage 0 (sampled control's sampling instant, whose derivative the
    simulator holds over the step): the held ``k_h`` = Eq. (29) at stage 0, applied as RK4 applies a constant
    derivative, ``\hat W + h/6 (((k_h + 2 k_h) + 2 k_h) + k_h)``; none (a held step): the same with the ``k_h`` kept.
    """
    n = R.shape[2]
    p = dnn_unpack(borrowed(P))
    X, _, _, _, _ = stage_buffers(borrowed(B), n)
    W = X[4 * n:]
    L = p.VcT.shape[1]
    L2 = p.hidden_phi
    na = n * L2 + 2 * n + (L - L2)
    st = p.stages
    flag = na + 10 * n
    h = p.h
    sigma = p.sigma
    if stages_ran(st, flag) == 4:
        Ys = np.empty((4, na))  # the stages' Y in an array of its own: the compiler keeps it apart from the weights
        for m in range(4):
            for l in range(na):
                Ys[m, l] = st[m, l]
        wt = (1.0, 2.0, 2.0, 1.0)
        for j in range(n):
            drho = 0.0
            c0 = 0.0
            c1 = 0.0
            c2 = 0.0
            c3 = 0.0
            cw = 0.0
            for s in range(4):  # h/6 (k_0 + 2 k_1 + 2 k_2 + k_3), k_s = a_s W_s + g_s (S_s Y_s + sigma W0)
                a = st[s, na + j]
                drho += wt[s] * a * (1.0 + st[s, na + 3 * n + j])
                b = st[s, na + 5 * n:na + 9 * n]
                c0 += wt[s] * a * b[j]
                c1 += wt[s] * a * b[n + j]
                c2 += wt[s] * a * b[2 * n + j]
                c3 += wt[s] * a * b[3 * n + j]
                cw += wt[s] * (a * st[s, na + 4 * n + j] + st[s, na + 2 * n + j] * sigma)
            c0 += st[0, na + n + j]
            c1 += 2.0 * st[1, na + n + j]
            c2 += 2.0 * st[2, na + n + j]
            c3 += st[3, na + n + j]
            f = h / 6.0
            w = W[j * na:(j + 1) * na]
            rank4_step(w, f * drho, f * c0, f * c1, f * c2, f * c3, Ys)
            if not p.zero_anchor:   # + c0_j W0_j
                cw = f * cw
                w_0 = p.W0[j * na:(j + 1) * na]
                for l in range(na):
                    w[l] += cw * w_0[l]
    else:
        held = p.held
        if st[0, flag] != 0.0:  # the sampling instant: Eq. (29) at stage 0, held
            Y0 = st[0, 0:na]
            for j in range(n):
                ga, sa = st[0, na + 2 * n + j], st[0, na + 9 * n + j]
                w = W[j * na:(j + 1) * na]
                d = held[j * na:(j + 1) * na]
                if p.zero_anchor:   # W_0 = 0: sigma (0 - w) = -sigma w, the same number
                    for l in range(na):
                        d[l] = ga * (sa * Y0[l] - sigma * w[l])
                else:
                    w_0 = p.W0[j * na:(j + 1) * na]
                    for l in range(na):
                        d[l] = ga * (sa * Y0[l] + sigma * (w_0[l] - w[l]))
        held_step(W, held, h)
    for m in range(4):
        st[m, flag] = 0.0


@nb.njit(cache=True)
def dnn_stage(s, k, B, R, dyn, P):
    """The :class:`~nf_pin.controllers.base.Kernel` ``law`` of the DNN controller at RK4 stage ``s``: the stage state's
    ``(q, q', \\hat x)``, the weights at the step's start (``X``: a discrete state, not copied into ``X_s``); ``P`` the
    packed :class:`DNNParams` (:func:`dnn_params`)."""
    n = R.shape[2]
    X, x, K, U, tau = stage_buffers(borrowed(B), n)  # views without reference counting: B and P outlive the call
    ref = R[k]
    u = U[s]
    dnn_law_into(x, X[4 * n:], ref, dnn_unpack(borrowed(P)), s, u, K[s, 2 * n:4 * n])
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


@nb.njit(cache=True, fastmath={"reassoc", "contract"})
def dnn_internals(X, n, out, W_init):
    r"""``out = (\|\hat W\|_F, \|\hat W - \hat W(0)\|_F)`` from the state ``X`` (``W_init = \hat W(0)``, or an empty
    array when it is zero: then the two are one sum); the sums of squares vectorised (reassociated: with
    ``record_internals`` the simulator takes them at every recorded step)."""
    off = 4 * n
    W = X[off:]
    if W_init.shape[0] == 0:
        out[0] = np.sqrt(dot(W, W, W.shape[0]))
        out[1] = out[0]
        return
    s1 = 0.0
    s2 = 0.0
    na = W_init.shape[1]
    for j in range(W_init.shape[0]):
        row = W[j * na:(j + 1) * na]     # row views: indices from 0 (no negative-index test)
        w0 = W_init[j]
        for l in range(na):
            w = row[l]
            s1 += w * w
            dw = w - w0[l]
            s2 += dw * dw
    out[0] = np.sqrt(s1)
    out[1] = np.sqrt(s2)
