r"""The DNN comparator's law compiled: :func:`nf_pin.controllers.dnn.dnn_law` (the paper's [18], docs/dnn.md).

The law is ``dnn_law``'s, every sum in the same order; the work is arranged for speed (it has 100
sigmoid units and 2 x 308 weights where the NF law has 8 rules and 2 x 112; docs/dnn.md, "Step
cost", has the measurements):

- the units' input weights are fixed: ``V`` and ``c`` are one table ``VcT`` (2n + 1, L), stored by
  input, so that ``a_k = ((V_{k0} z_0 + V_{k1} z_1) + ...) + c_k`` is summed for all units at once
  (the same sum per unit, in a loop the compiler vectorises);
- ``e^{-|a|}`` is computed here, not by the C library (whose ``exp`` is a call per unit, 2/3 of
  the law's time): ``2^m e^r``, ``m = round(-|a| / ln 2)``, ``r = -|a| - m ln 2`` (two-part
  ``ln 2``, exact products), ``e^r`` by its Taylor polynomial to degree 13 (truncation below
  5e-18 relative), ``2^m`` from its bits. The logistic computed from it equals the one from ``numpy.exp``
  bitwise on 92 % of 200 000 test arguments, within 3e-16 relative on the others; ``e^{-|a|}`` is
  floored at ``e^{-708}`` (3e-308), where a double stops being normal;
- the logistic ``(1 \text{ or } e) / (1 + e)`` selects its numerator without a branch and the
  law is compiled with ``error_model="numpy"`` (no divisor can be 0: ``1 + e >= 1``,
  ``\|Y\|_\infty + 0.5 >= 0.5``), so that no ``ZeroDivisionError`` test keeps the loops scalar;
- ``\|Y\|_\infty`` in four interleaved running maxima (the maximum of a set does not depend on the
  order), and over the ``\phi \otimes \hat h`` block as ``\max_j \mathrm{fl}(\max_k |s_k| |\hat h_j|)``,
  equal to ``\max_{kj} |\mathrm{fl}(s_k \hat h_j)|`` (rounding is monotone);
- ``u_j = -\sum_l \hat W_{jl} Y_l`` summed in vectorised partial sums (reassociated: the same number to
  rounding), Eq. (29)'s ``\dot{\hat W}`` beside it as it is (elementwise), with ``\sigma_m (W_0 - \hat W) =
  -\sigma_m \hat W`` when ``W_0 = 0`` (the same number);
- on the two-link arm (``n = 2``) the units' sums and the ``\phi \otimes \hat h`` block each have one
  loop instead of nested ones (the same operations).

``tests/test_dnn.py`` holds :func:`dnn_law_into` equal to ``dnn_law`` at seeded random inputs.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from nf_pin.controllers.kernels.layout import EXP_FLOOR, LN2_HI, LN2_LO, LOG2E, dot, stage_buffers
from nf_pin.controllers.kernels.layout import exp_poly as _exp_poly

__all__ = ["DNNParams", "dnn_workspace_size", "dnn_law_into", "dnn_stage", "dnn_internals"]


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
    zero_anchor: bool = False  #: W0 is zero (Eq. (29)'s anchor at the "totally unknown" start)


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
def dnn_law_into(x, ref, p, u, dz):
    r"""One evaluation of the DNN controller into buffers: ``dnn_law`` of ``nf_pin.controllers.dnn``.

    ``S_0`` (Eq. (21)), ``\hat h`` (after Eq. (22)), ``S_e`` (Eq. (26)); the units
    ``s_k = logistic(V_k \cdot z + c_k) - offset``; ``Y = (\phi \otimes \hat h, \hat x, \sigma)``;
    ``u = -\hat W Y - K S_e`` (Eqs. (24), (25)); ``\dot{\hat W} = \eta (S_e Y^T + \sigma_m (W_0 -
    \hat W))``, ``\eta_j = c_j / (\|Y\|_\infty + 0.5)`` (Eqs. (29), (37)); ``\dot{\hat x} = (\hat q',
    -\hat h)`` (Eqs. (20), (23)).

    Parameters
    ----------
    x : (4n + n n_a,) the closed-loop state ``(q, q', \hat x, vec \hat W)`` (row-major).
    ref : (>=3, n) rows ``q_d, q_d', q_d''``.
    p : :class:`DNNParams`.
    u : (n,) out: Eq. (25).
    dz : (2n + n n_a,) out: ``z' = (\hat q', -\hat h, vec \dot{\hat W})``.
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
    Y = work[2 * n + L:2 * n + L + na]
    pe = work[2 * n + L + na:2 * n + 2 * L + na]
    eb = p.ebits                    # the bits of 2^m, int64
    e2 = eb.view(np.float64)        # ... read as the float 2^m
    xh0, w0 = 2 * n, 4 * n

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

    # u = -W Y - K S_e (Eqs. (24), (25)) and Eq. (29) with the rates (37), row by row: the sum (vectorised) and
    # the derivative (elementwise: the compiler vectorises it as it is)
    den = ymax + p.rate_offset
    zero_anchor = p.zero_anchor
    for j in range(n):
        ra, da, aa = w0 + j * na, xh0 + j * na, j * na
        ga, sa = learn * (gains[3, j] / den), work[j]
        w = x[ra:ra + na]   # row views: indices from 0 (no negative-index test), loops the compiler vectorises
        d = dz[da:da + na]
        u[j] = -dot(w, Y, na) - gains[2, j] * sa
        if zero_anchor:     # W_0 = 0: sigma (0 - w) = -sigma w, the same number
            for l in range(na):
                d[l] = ga * (sa * Y[l] - sigma * w[l])
        else:
            w_0 = W0[aa:aa + na]
            for l in range(na):
                d[l] = ga * (sa * Y[l] + sigma * (w_0[l] - w[l]))


@nb.njit(cache=True)
def dnn_stage(s, k, B, R, dyn, p):
    """The :class:`~nf_pin.controllers.base.Kernel` ``law`` of the DNN controller at RK4 stage ``s``."""
    n = R.shape[2]
    _, x, K, U, tau = stage_buffers(B, n)
    ref = R[k]
    u = U[s]
    dnn_law_into(x, ref, p, u, K[s, 2 * n:])
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


@nb.njit(cache=True, fastmath={"reassoc", "contract"})
def dnn_internals(X, n, out, W_init):
    r"""``out = (\|\hat W\|_F, \|\hat W - \hat W(0)\|_F)`` from the state ``X`` (``W_init = \hat W(0)``); the sums of
    squares vectorised (reassociated: the simulator records them at every step by default)."""
    off = 4 * n
    s1 = 0.0
    s2 = 0.0
    na = W_init.shape[1]
    for j in range(W_init.shape[0]):
        row = X[off + j * na:off + (j + 1) * na]     # row views: indices from 0 (no negative-index test)
        w0 = W_init[j]
        for l in range(na):
            w = row[l]
            s1 += w * w
            dw = w - w0[l]
            s2 += dw * dw
    out[0] = np.sqrt(s1)
    out[1] = np.sqrt(s2)
