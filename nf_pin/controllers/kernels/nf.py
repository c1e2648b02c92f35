r"""The NF controller's law compiled: :func:`nf_pin.controllers.nf_adaptive.nf_law`, Eqs. (20)-(29), (37).

The arithmetic is ``nf_law``'s (and ``composite_law``'s) up to the order of sums: the dot products
are vectorised (numba ``fastmath`` reassociation and fused multiply-adds, :data:`FASTMATH`), the
shaped rows and the composite term meet one product with ``\Gamma`` (:func:`nf_rows_gamma`), and the
memory's ``\hat W R`` is read off the packed triangle of ``R`` (:func:`nf_memory_into`), so that one
evaluation reproduces the numpy one to floating-point noise. The composite law's memory ``(R, Q)`` is the
kernel's discrete state (``Kernel.discrete``): held over the RK4 stages and advanced once per step by the exact
exponential of its forgetting from the input of the step's midpoint stage (:func:`nf_after_step`,
:func:`nf_memory_step`), where ``evaluate`` integrates it with RK4; the two closed loops differ at O(h) through
the memory (``tests/test_nf_memory_step.py`` holds the gap in bands). :func:`nf_basis_stage` runs the same law with
the weights in Gamma's basis (``Z = \hat W T``, :data:`NFBasisParams`, ``nf_adaptive.gamma_basis``; one product
with ``T^{-1}`` per evaluation instead of the rows times Gamma, the composite term's filtered regressor held in the
basis; ``tests/test_nf_basis.py``). ``tests/test_kernels.py``,
``tests/test_nf_composite.py`` and ``tests/test_nf_packed.py`` hold it against ``nf_law`` and
``evaluate`` at seeded random models, states and weights.
"""

from __future__ import annotations

import collections
from typing import Any, NamedTuple

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from nf_pin.controllers.kernels.layout import borrowed, dot, own_stage_state, rows_view, stage_buffers

#: numba's fastmath flags of the hot loops: sums may be reassociated (dot products vectorised) and
#: multiply-adds fused; no assumption on NaN or infinity, so a diverging run still shows as non-finite.
FASTMATH = {"reassoc", "contract"}

__all__ = ["NFParams", "NFPlainParams", "nf_pack", "nf_workspace_size", "nf_law_into", "nf_plain_law_into", "nf_stage",
           "nf_plain_stage", "NFBasisParams", "nf_basis_stage", "nf_internals", "nf_internals_basis", "nf_rows_gamma",
           "nf_gamma_y", "nf_composite_into", "nf_memory_into", "nf_memory_step", "nf_after_step", "onset_factor",
           "composite_workspace_size", "warmup_factor", "RATE_NORM_CODES"]

#: :attr:`NFParams.rate_norm`: the reading of ``||Y||_inf`` in Eq. (37) (``nf_adaptive.RATE_NORMS``).
RATE_NORM_CODES = {"max_entry": 0, "l2": 1, "sup": 2}


class NFParams(NamedTuple):
    """Parameters of :func:`nf_law_into` (the arguments of ``nf_law`` of the same names)."""

    W0: np.ndarray           #: (n, n_a) sigma-modification anchor of Eq. (29)
    centers: np.ndarray      #: (m, p) membership centres
    inv_widths: np.ndarray   #: (m, p) reciprocal widths
    gains: np.ndarray        #: (4, n) rows r (Eq. (13)), r_0 (Eq. (23)), K (Eq. (25)), the c_j of Eq. (37) (rate_scale
                             #: applied): one array, since each array argument costs ~70 ns per call to unbox
    sigma: float             #: Eq. (29)
    learn: float             #: 1 = Eq. (29), -1 flipped, 0 frozen
    premise_plant: bool      #: premise from the plant's x (True) or from x-hat (False)
    rate_offset: float       #: Eq. (37)'s 0.5 (``nf_adaptive.RATE_OFFSET``)
    rate_norm: int           #: ||Y||_inf of (37), :data:`RATE_NORM_CODES`: 0 largest entry, 1 |Y|, 2 running sup
    ts_model: bool           #: x-hat by Eq. (20) driven by u_I (True) or Eq. (23) imposed (False)
    state: np.ndarray        #: (3,) kept across calls, fresh per run: the running sup of |Y| (rate_norm 2), the
                             #: warm-up's phi(t) and the composite onset's factor, both written by :func:`nf_stage`
    work: np.ndarray         #: (:func:`nf_workspace_size`,) scratch, with Gamma's (2 n_a) at its end
    # the optional terms (docs/controller.md, "Accuracy options", "The composite law"); the defaults are Eq. (29)
    shaped: bool = False     #: use the regressor-side gain Gamma and the leak Sigma (:func:`nf_rows_gamma`)
    gamma: np.ndarray = np.eye(1)         #: (n_a, n_a) Gamma, exactly symmetric (read when ``shaped``)
    leak: np.ndarray = np.ones(1)         #: (n_a,) diagonal of the leak Sigma (read when ``shaped``)
    warmup_time: float = 0.0              #: T_w of the rate warm-up phi(t) (0: none)
    warmup_phi0: float = 1.0              #: phi(0)
    half_dt: float = 0.0                  #: dt / 2 (set by ``Kernel.with_dt``): time of half-step k is k half_dt
    composite: bool = False               #: add the torque-prediction-error term (:func:`nf_composite_into`)
    c_lam: float = 0.0                    #: its filter's lambda (1/s)
    c_kappa: float = 0.0                  #: its gain kappa
    c_gamma: np.ndarray = np.eye(1)       #: (n_a, n_a) Gamma_c, exactly symmetric; 1 x 1: identity
    c_warmup: bool = True                 #: row gain: the warm-up phi(t) (True) or 1 (False)
    c_work: np.ndarray = np.zeros(1)      #: (:func:`composite_workspace_size`,) scratch
    c_Wc: np.ndarray = np.zeros((1, 1))   #: (n, n_a) the bracket model W_c (read when ``composite``)
    c_beta: float = 0.0                   #: > 0: the integral (memory) form, forgetting rate beta (1/s)
    c_onset0: float = 0.0                 #: the composite term's onset: 0 before t0, ramps to 1 at t1 (t1 0: none)
    c_onset1: float = 0.0
    c_merge: bool = False                 #: Gamma_c is Gamma (and ``shaped``): the composite term joins the rows
                                          #: before the one product with Gamma (:func:`nf_law_into`)
    rows: np.ndarray = np.zeros((1, 1))   #: (n, n_a) scratch: the rows V before Gamma (``shaped``)
    c_ulim: np.ndarray = np.zeros(0)      #: (n,) the actuators' torque limits (inf: none; read when ``composite``):
                                          #: the composite's H[u] filters the applied torque, u clipped at them;
                                          #: another size (the default, empty): no limits


#: :class:`NFParams` with the weights in Gamma's basis, ``Z = \hat W T`` (``nf_adaptive.gamma_basis``), for
#: :func:`nf_basis_stage`: the state holds ``vec Z``, ``W0`` is ``W_0 T``; ``gamma``, ``c_gamma`` and ``leak`` are
#: not read (``\Sigma`` and ``\Gamma`` are in ``T`` and ``\Lambda``). Then ``b_tinv`` (n_a, n_a) ``T^{-1}``,
#: ``b_lam`` (n_a,) ``\Lambda`` (``\Sigma \Gamma = T \Lambda T^{-1}``), ``b_work`` (2 n_a,), scratch for
#: ``T^{-1} Y`` and ``T^{-1} Y_r``, and ``b_wct`` (n, n_a), the composite term's bracket model ``W_c`` with its
#: ``\theta`` block 0, times ``T`` (:func:`_composite_basis_into`; 1 x 1 without the term). A type of its own, so
#: that the kernel on the weights (:func:`nf_stage`) compiles without the basis' code.
def _basis_params_type() -> Any:
    return collections.namedtuple("NFBasisParams", NFParams._fields + ("b_tinv", "b_lam", "b_work", "b_wct"))


NFBasisParams = _basis_params_type()


class NFPlainParams(NamedTuple):
    """Parameters of :func:`nf_plain_law_into`: the paper's law without any optional term (:class:`NFParams`'s
    first fields and ``half_dt``)."""

    W0: np.ndarray
    centers: np.ndarray
    inv_widths: np.ndarray
    gains: np.ndarray
    sigma: float
    learn: float
    premise_plant: bool
    rate_offset: float
    rate_norm: int
    ts_model: bool
    state: np.ndarray
    work: np.ndarray
    half_dt: float = 0.0


@nb.njit(cache=True)
def nf_workspace_size(n: int, m: int) -> int:
    """Scratch floats :func:`nf_law_into` needs: ``S_0, \\hat h, S_e`` (3n), ``\\theta`` (m), ``Y`` (n_a),
    for the ``ts_model`` x-hat an n x n matrix, two n-vectors (the solve) and ``u_I`` (n)."""
    return 3 * n + m + (3 * n + 1) * m + n * n + 3 * n


@nb.njit(cache=True, fastmath=FASTMATH)
def _signals_into(x, ref, centers, inv_widths, gains, work, state, premise_plant, rate_norm, n):
    r"""``S_0``, ``\hat h``, ``S_e``, ``\theta``, ``Y`` into ``work`` (``nf_adaptive.nf_signals``); returns
    ``\|Y\|_\infty`` of Eq. (37) (``rate_norm``; the running sup kept in ``state[0]``). The fields of
    :class:`NFParams` by name, as arrays and numbers: a call that hands the whole tuple copies all its fields."""
    m, pz = centers.shape
    na = (3 * n + 1) * m
    nm = n * m
    r, r0 = gains[0], gains[1]
    S0 = work[0:n]
    hhat = work[n:2 * n]
    Se = work[2 * n:3 * n]
    theta = work[3 * n:3 * n + m]
    Y = work[3 * n + m:3 * n + m + na]
    qd, vd, ad = ref[0], ref[1], ref[2]
    q0, v0, xh0 = 0, n, 2 * n              # offsets of q, q', x-hat in x

    for j in range(n):
        qhj, vhj = x[xh0 + j], x[xh0 + n + j]
        S0[j] = r[j] * (qhj - qd[j]) + (vhj - vd[j])                      # Eq. (21)
        hhat[j] = r[j] * (vhj - vd[j]) + r0[j] * S0[j] - ad[j]            # h-hat after Eq. (22)
        Se[j] = r[j] * (x[q0 + j] - qhj) + (x[v0 + j] - vhj)              # Eq. (26)

    # Eqs. (9), (11): theta = softmax of the log memberships at z, the first p entries of
    # x-hat (premise "nf") or of x = (q, q') (premise "plant"); p = n for a premise="q" model.
    zoff = 0 if premise_plant else xh0
    lmax = -np.inf
    for i in range(m):
        acc = 0.0
        for j in range(pz):
            d = (x[zoff + j] - centers[i, j]) * inv_widths[i, j]
            acc += d * d
        theta[i] = -acc
        if theta[i] > lmax:
            lmax = theta[i]
    tot = 0.0
    for i in range(m):
        theta[i] = np.exp(theta[i] - lmax)
        tot += theta[i]
    for i in range(m):
        theta[i] = theta[i] / tot

    # Eq. (28): Y = (theta (x) h-hat, theta (x) x-hat, theta), in W's order
    for i in range(m):
        for j in range(n):
            Y[i * n + j] = theta[i] * hhat[j]
        for j in range(2 * n):
            Y[nm + i * 2 * n + j] = theta[i] * x[xh0 + j]
        Y[3 * nm + i] = theta[i]
    # ||Y||_inf of (37), as nf_adaptive.rate_norm_value: largest entry (0), |Y| (1), running sup |Y| (2, Eq. (2))
    ymax = 0.0
    if rate_norm == 0:
        # max_l |Y_l| = max_i theta_i * max(max_j |h-hat_j|, max_j |x-hat_j|, 1): theta_i >= 0 and rounding is
        # monotone, so that the product of the two largest factors is the largest rounded product (the same number)
        wmax = 1.0
        for j in range(n):
            wmax = max(wmax, abs(hhat[j]))
        for j in range(2 * n):
            wmax = max(wmax, abs(x[xh0 + j]))
        for i in range(m):
            ymax = max(ymax, theta[i])
        ymax = ymax * wmax
    else:
        acc = 0.0
        for l in range(na):
            acc += Y[l] * Y[l]
        ymax = np.sqrt(acc)
        if rate_norm == 2:
            ymax = max(state[0], ymax)
            state[0] = ymax
    return ymax


@nb.njit(cache=True, fastmath=FASTMATH)
def _ts_model_into(x, work, m, dz, n):
    r"""``d/dt \hat q'`` by Eq. (20) driven by ``u_I`` into ``dz[n:2n]``: ``\sum_i \theta_i G_i (A_i \hat x + b_i
    + u_I)`` (``nf_adaptive.ts_model_acceleration``), ``\theta`` and ``u_I`` read from ``work``."""
    na = (3 * n + 1) * m
    nm = n * m
    theta = work[3 * n:3 * n + m]
    ts_at = 3 * n + m + na                 # G_i^-1 (row-major), rhs, solution, u_I
    Gm = work[ts_at:ts_at + n * n]
    rhs = work[ts_at + n * n:ts_at + n * n + n]
    sol = work[ts_at + n * n + n:ts_at + n * n + 2 * n]
    uI = work[ts_at + n * n + 2 * n:ts_at + n * n + 3 * n]
    xh0, w0 = 2 * n, 4 * n
    for j in range(n):
        dz[n + j] = 0.0
    for i in range(m):
        for j in range(n):
            wrow = w0 + j * na
            acc = x[wrow + 3 * nm + i] + uI[j]
            for l in range(2 * n):
                acc += x[wrow + nm + i * 2 * n + l] * x[xh0 + l]
            rhs[j] = acc
            for l in range(n):
                Gm[j * n + l] = x[wrow + i * n + l]
        _solve_small(Gm, rhs, sol, n)
        for j in range(n):
            dz[n + j] += theta[i] * sol[j]


@nb.njit(cache=True, fastmath=FASTMATH)
def nf_plain_law_into(x, ref, p, u, dz):
    r"""The paper's law without any added term: :func:`nf_law_into` for a :class:`NFPlainParams` (Eqs. (20)-(29),
    (37)), so that a variant without the optional terms pays for none of them."""
    _law29_into(x, ref, p.W0, p.centers, p.inv_widths, p.gains, p.work, p.state, p.sigma, p.learn, p.premise_plant,
                p.rate_offset, p.rate_norm, p.ts_model, u, dz, 1.0)


@nb.njit(cache=True, fastmath=FASTMATH)
def _law29_into(x, ref, W0, centers, inv_widths, gains, work, state, sigma, learn, premise_plant, rate_offset,
                rate_norm, ts_model, u, dz, phi):
    r"""Eqs. (20)-(29), (37) with the rates times ``phi`` (the warm-up, or 1): the signals, ``u``, ``\hat x'`` and
    the rows of ``\dot{\hat W}``; the one copy of the unshaped rows, so that every kernel without ``\Gamma`` and
    ``\Sigma`` runs the same operations."""
    n = u.shape[0]
    m = centers.shape[0]
    na = (3 * n + 1) * m
    Kg, rates = gains[2], gains[3]
    hhat = work[n:2 * n]
    Se = work[2 * n:3 * n]
    Y = work[3 * n + m:3 * n + m + na]
    uI = work[3 * n + m + na + n * n + 2 * n:3 * n + m + na + n * n + 3 * n]
    xh0, w0, dw0 = 2 * n, 4 * n, 2 * n
    ymax = _signals_into(x, ref, centers, inv_widths, gains, work, state, premise_plant, rate_norm, n)
    for j in range(n):
        Wj = x[w0 + j * na:w0 + (j + 1) * na]
        dzj = dz[dw0 + j * na:dw0 + (j + 1) * na]
        W0j = W0[j]
        acc = 0.0
        for l in range(na):
            acc += Wj[l] * Y[l]
        uI[j] = -acc                                                      # Eq. (24)
        u[j] = -acc - Kg[j] * Se[j]                                       # Eq. (25)
        g = learn * (rates[j] / (ymax + rate_offset)) * phi               # Eq. (37)
        se = Se[j]
        for l in range(na):                                               # Eq. (29)
            dzj[l] = g * (se * Y[l] + sigma * (W0j[l] - Wj[l]))
        dz[j] = x[xh0 + n + j]                                            # Eqs. (20), (23)
        dz[n + j] = -hhat[j]
    if ts_model:                                                          # Eq. (20) driven by u_I
        _ts_model_into(x, work, m, dz, n)


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")  # into its callers: its parameter tuple
# of ~30 fields is not passed
def nf_law_into(x, ref, p, u, dz):
    r"""One evaluation of the NF controller into buffers: ``nf_law`` of ``nf_adaptive``.

    Parameters
    ----------
    x : (4n + n n_a,) the closed-loop state ``(q, q', \hat x, vec \hat W)`` (``vec`` row-major).
    ref : (>=3, n) rows ``q_d, q_d', q_d''``.
    p : :class:`NFParams`. The premise is the first ``p`` entries of the plant's ``x`` or of
        ``\hat x``: ``p = 2n`` (``z = x``) or ``n`` (a ``premise="q"`` model).
    u : (n,) out: the torque, Eq. (25).
    dz : (2n + n n_a,) out: ``z' = (\hat q', d/dt \hat q', vec \dot{\hat W})`` (Eqs. (20), (23), (29)):
        ``d/dt \hat q' = -\hat h`` (Eq. (23) imposed) or, with ``p.ts_model``, Eq. (20) driven by ``u_I``.

    Without an optional term this is the law (29) of :func:`nf_plain_law_into`. The part of the law without the
    optional terms (the signals, the rows of Eq. (29), the T-S x-hat) takes the parameter fields it reads, not
    the parameter tuple, so that it is one compiled function for both kernels. With ``p.shaped`` the rows
    ``V_j = g_j (S_{e,j} Y^T + \sigma (W_0 - \hat W)_j \Sigma)`` are formed first and multiplied by ``\Gamma``
    once, all rows together (:func:`nf_rows_gamma`); with ``p.c_merge`` (``\Gamma_c = \Gamma``) the composite
    term joins ``V`` before that product, so that ``\Gamma`` is applied once per evaluation.

    Two parts, each inlined (:func:`_law_rows_into`, then :func:`nf_composite_into`): numba copies an inlined
    function's IR once per block with all its variables, so that two parts cost about half of one of both
    (:func:`nf_stage` inlines them apart too).
    """
    _law_rows_into(x, ref, p, u, dz)
    n = u.shape[0]
    if p.composite:  # the torque-prediction-error term and its filters (into V when merged, else into dz)
        nf_composite_into(x, dz, u, p.work[3 * n:3 * n + p.centers.shape[0]], p, n)
    if p.shaped and p.c_merge:  # the rows V, the composite term in them, times Gamma
        nf_rows_gamma(p.rows, p.gamma, dz, 2 * n, n)


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")  # into its callers: its parameter tuple is not passed
def _law_rows_into(x, ref, p, u, dz):
    r""":func:`nf_law_into` but the composite term and, with ``p.c_merge``, the product with ``\Gamma``: the signals,
    ``u``, ``\hat x'``, the rows of ``\dot{\hat W}`` (into ``dz``; with ``p.shaped``, ``V`` into ``p.rows`` and,
    unless merged, ``V \Gamma`` into ``dz``) and the composite law's row gains (into ``p.c_work``)."""
    if not (p.shaped or p.composite or p.warmup_time > 0.0):
        _law29_into(x, ref, p.W0, p.centers, p.inv_widths, p.gains, p.work, p.state, p.sigma, p.learn,
                    p.premise_plant, p.rate_offset, p.rate_norm, p.ts_model, u, dz, 1.0)
        return
    n = u.shape[0]
    m = p.centers.shape[0]
    na = (3 * n + 1) * m
    work, learn = p.work, p.learn
    hhat = work[n:2 * n]
    if p.composite:                                                       # the composite law's row gains
        cg = p.c_work[2 * m + 2 * na + n:2 * m + 2 * na + 2 * n]
        for j in range(n):
            cg[j] = learn * p.state[1] if p.c_warmup and p.warmup_time > 0.0 else learn
            if p.c_onset1 > 0.0:
                cg[j] = cg[j] * p.state[2]
    W0, gains, state = p.W0, p.gains, p.state
    if not p.shaped:                                                      # Eq. (29) rows, the warm-up phi(t)
        _law29_into(x, ref, W0, p.centers, p.inv_widths, gains, work, state, p.sigma, learn, p.premise_plant,
                    p.rate_offset, p.rate_norm, p.ts_model, u, dz, state[1] if p.warmup_time > 0.0 else 1.0)
    else:
        # with Gamma and Sigma: the rows V_j (the warm-up in g_j), the composite term into them or after them, one
        # product with Gamma
        Kg, rates = gains[2], gains[3]
        sigma = p.sigma
        Se = work[2 * n:3 * n]
        Y = work[3 * n + m:3 * n + m + na]
        uI = work[3 * n + m + na + n * n + 2 * n:3 * n + m + na + n * n + 3 * n]
        xh0, w0, dw0 = 2 * n, 4 * n, 2 * n    # offsets of x-hat, vec W in x, of vec W' in dz
        ymax = _signals_into(x, ref, p.centers, p.inv_widths, gains, work, state, p.premise_plant, p.rate_norm, n)
        leak, V = p.leak, p.rows
        rate_offset, warm = p.rate_offset, p.warmup_time > 0.0
        for j in range(n):
            Wj = x[w0 + j * na:w0 + (j + 1) * na]
            acc = 0.0
            for l in range(na):
                acc += Wj[l] * Y[l]
            uI[j] = -acc                                                  # Eq. (24)
            u[j] = -acc - Kg[j] * Se[j]                                   # Eq. (25)
            g = learn * (rates[j] / (ymax + rate_offset))                 # Eq. (37)
            se = Se[j]
            if warm:                                                      # the warm-up phi(t)
                g = g * state[1]
            W0j = W0[j]
            Vj = V[j]                                                     # Gamma, Sigma: V_j, times Gamma below
            for l in range(na):
                Vj[l] = g * (se * Y[l] + sigma * ((W0j[l] - Wj[l]) * leak[l]))
            dz[j] = x[xh0 + n + j]                                        # Eqs. (20), (23)
            dz[n + j] = -hhat[j]
        if p.ts_model:  # Eq. (20) driven by u_I: d/dt q-hat' = sum_i theta_i G_i (A_i x-hat + b_i + u_I)
            _ts_model_into(x, work, m, dz, n)
        if not p.c_merge:
            nf_rows_gamma(V, p.gamma, dz, dw0, n)


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")  # into nf_basis_stage, as nf_law_into into nf_stage
def nf_basis_law_into(x, ref, p, u, dz):
    r""":func:`nf_law_into` with the weights in Gamma's basis (:data:`NFBasisParams`; ``nf_adaptive.gamma_basis``).

    ``x = (q, q', \hat x, vec Z, ...)``, ``Z = \hat W T``; with ``\tilde Y = T^{-1} Y``: ``u_I = -Z \tilde Y``,
    ``V_j = g_j (S_{e,j} \tilde Y^T + \sigma (Z_0 - Z)_j)`` (the composite term's ``-\kappa g_j \epsilon_j
    (T^{-1} Y_r)^T`` joins them) and ``\dot Z_j = V_j \Lambda``: one product with ``T^{-1}`` instead of ``V \Gamma``
    (the composite term's filtered regressor is held in the basis, ``T^{-1} Y_r``: :func:`_composite_basis_into`).
    The x-hat of Eq. (23) (``uses_basis``: not Eq. (20), which reads the weights' blocks); the composite term in its
    gradient form with ``\Gamma_c = \Gamma`` (merged) or off.
    """
    n = u.shape[0]
    m = p.centers.shape[0]
    na = (3 * n + 1) * m
    work, learn, W0, gains, state = p.work, p.learn, p.W0, p.gains, p.state
    theta = work[3 * n:3 * n + m]
    hhat = work[n:2 * n]
    Se = work[2 * n:3 * n]
    Y = work[3 * n + m:3 * n + m + na]
    uI = work[3 * n + m + na + n * n + 2 * n:3 * n + m + na + n * n + 3 * n]
    warm = p.warmup_time > 0.0
    cg = p.c_work[2 * m + 2 * na + n:2 * m + 2 * na + 2 * n]
    if p.composite:                                                       # the composite law's row gains
        for j in range(n):
            cg[j] = learn * state[1] if p.c_warmup and warm else learn
            if p.c_onset1 > 0.0:
                cg[j] = cg[j] * state[2]
    Kg, rates = gains[2], gains[3]
    sigma, rate_offset = p.sigma, p.rate_offset
    xh0, w0, dw0 = 2 * n, 4 * n, 2 * n
    ymax = _signals_into(x, ref, p.centers, p.inv_widths, gains, work, state, p.premise_plant, p.rate_norm, n)
    Yt = _basis_y(p.b_tinv, Y, p.b_work)
    for j in range(n):
        acc = dot(x[w0 + j * na:w0 + (j + 1) * na], Yt, na)
        uI[j] = -acc                                                      # Eq. (24): W Y = Z T^-1 Y
        u[j] = -acc - Kg[j] * Se[j]                                       # Eq. (25)
        dz[j] = x[xh0 + n + j]                                            # Eq. (23)
        dz[n + j] = -hhat[j]
    Ft = p.b_work[na:2 * na]
    eps = p.c_work[2 * m + 2 * na:2 * m + 2 * na + n]
    if p.composite:  # the gradient form, merged (uses_basis); its filtered regressor held in the basis
        _composite_basis_into(x, dz, u, theta, Yt, p.centers, p.inv_widths, p.c_lam, p.c_work, p.c_ulim,
                              p.c_Wc, p.b_wct, Ft, n)
    lam = p.b_lam
    for j in range(n):                     # Z'_j = V_j Lambda, V_j = g_j (S_e,j Y~ + sigma (Z_0 - Z)_j) - c_j F~
        g = learn * (rates[j] / (ymax + rate_offset))                     # Eq. (37)
        if warm:
            g = g * state[1]
        se = Se[j]
        Zj = x[w0 + j * na:w0 + (j + 1) * na]
        Z0j = W0[j]
        out = dz[dw0 + j * na:dw0 + (j + 1) * na]
        if p.composite:
            gc = p.c_kappa * cg[j] * eps[j]                              # -kappa g_j eps_j F~ (the composite term)
            for l in range(na):
                out[l] = (g * (se * Yt[l] + sigma * (Z0j[l] - Zj[l])) - gc * Ft[l]) * lam[l]
        else:
            for l in range(na):
                out[l] = g * (se * Yt[l] + sigma * (Z0j[l] - Zj[l])) * lam[l]


@nb.njit(cache=True, fastmath=FASTMATH)
def _basis_y(tinv, Y, work):
    r"""``T^{-1} Y`` into ``work[:n_a]`` (a vectorised dot product per row of ``T^{-1}``)."""
    na = Y.shape[0]
    out = work[0:na]
    for l in range(na):
        out[l] = dot(tinv[l], Y, na)
    return out


@nb.njit(cache=True, fastmath=FASTMATH)
def nf_rows_gamma(V, gamma, dz, off, n):
    r"""``\dot{\hat W}_j = V_j \Gamma`` into ``dz[off + j n_a:off + (j + 1) n_a]`` for the ``n`` rows of ``V``
    (``\Gamma`` symmetric: ``V_j \Gamma = \sum_k V_{jk} \Gamma_k``, its rows added four at a time, in ``k`` order);
    a ``gamma`` of another size than n_a (the 1 x 1 placeholder) is ``\Gamma = I``."""
    na = V.shape[1]
    if gamma.shape[0] != na:
        for j in range(n):
            out = dz[off + j * na:off + (j + 1) * na]
            Vj = V[j]
            for l in range(na):
                out[l] = Vj[l]
        return
    # V_j Gamma = sum_k V_jk Gamma_k (Gamma symmetric: its rows), four rows of Gamma at a time: a loop of
    # multiply-adds over contiguous rows (vectorised), each entry of the result stored once per four rows
    kb = 0
    while kb + 4 <= na:
        g0, g1, g2, g3 = gamma[kb], gamma[kb + 1], gamma[kb + 2], gamma[kb + 3]
        for j in range(n):
            out = dz[off + j * na:off + (j + 1) * na]
            Vj = V[j]
            c0, c1, c2, c3 = Vj[kb], Vj[kb + 1], Vj[kb + 2], Vj[kb + 3]
            if kb == 0:
                for l in range(na):
                    out[l] = ((c0 * g0[l] + c1 * g1[l]) + c2 * g2[l]) + c3 * g3[l]
            else:
                for l in range(na):
                    out[l] += ((c0 * g0[l] + c1 * g1[l]) + c2 * g2[l]) + c3 * g3[l]
        kb += 4
    for k in range(kb, na):                # the last rows (n_a not a multiple of 4)
        gr = gamma[k]
        for j in range(n):
            out = dz[off + j * na:off + (j + 1) * na]
            ck = V[j, k]
            if k == 0:
                for l in range(na):
                    out[l] = ck * gr[l]
            else:
                for l in range(na):
                    out[l] += ck * gr[l]


@nb.njit(cache=True, fastmath=FASTMATH)
def _add_rows_gamma(E, gamma, coef, dz, off, n):
    r"""``\dot{\hat W}_j \mathrel{-}= c_j E_j \Gamma_c`` in ``dz`` for the ``n`` rows of ``E`` ((n, n_a) flat), all rows
    at once; a ``gamma`` of another size than n_a is ``\Gamma_c = I``."""
    na = E.shape[0] // n
    if gamma.shape[0] != na:
        for j in range(n):
            out = dz[off + j * na:off + (j + 1) * na]
            Ej = E[j * na:(j + 1) * na]
            cj = coef[j]
            for l in range(na):
                out[l] -= cj * Ej[l]
        return
    for k in range(na):
        gr = gamma[k]
        for j in range(n):
            ck = coef[j] * E[j * na + k]
            out = dz[off + j * na:off + (j + 1) * na]
            for l in range(na):
                out[l] -= gr[l] * ck


def composite_workspace_size(n: int, m: int) -> int:
    """Scratch floats of :func:`nf_composite_into`: ``d log mu`` and ``\\theta'`` (2m), ``Y_r`` and ``\\Gamma_c Y_r``
    (2 n_a), ``\\epsilon`` (n), the row gains (n), ``Y_f`` (n_a), the memory's rows ``E`` (n n_a), their weights
    (n), then the memory's input kept for :func:`nf_after_step`: ``Y_r`` (n_a) and ``\\tau_r`` (n)."""
    na = (3 * n + 1) * m
    return 2 * m + 4 * na + 4 * n + n * na


@nb.njit(cache=True, fastmath=FASTMATH, inline="always")  # into its callers: its parameter tuple
# of ~30 fields is not passed
def nf_composite_into(x, dz, u, theta, p, n):
    r"""The composite law (``nf_adaptive.composite_law``): add ``-\kappa g_j \epsilon_j (\Gamma_c Y_l)^T`` (or its
    integral form) to row ``j`` of ``\dot{\hat W}`` and write the filters' derivatives.

    ``x = (q, q', \hat x, vec \hat W, F_1, F_2, F_x, F_\theta, F_u, F_h, F_{\hat x})``; ``dz`` holds ``\hat x'`` and
    the rows of Eq. (29) already (or, with ``p.c_merge``, ``p.rows`` holds them before ``\Gamma``: the term is then
    added there, without ``\Gamma_c = \Gamma``); ``theta`` the premise's firing strengths at ``\hat x`` (the law's
    regressor ``Y`` read from ``p.work``, the input of ``F_h, F_{\hat x}, F_\theta``); the row gains ``g_j`` were
    written into ``p.c_work`` by :func:`nf_law_into`. The update runs
    along the law's regressor filtered, ``Y_r = Y_l``, with ``\epsilon = F_u + \hat W Y_l + W_c (Y_f - Y_l)``
    (``W_c`` the bracket model). In Gamma's basis: :func:`_composite_basis_into`.
    """
    centers = p.centers
    m = centers.shape[0]
    na = (3 * n + 1) * m
    nm = n * m
    cw = p.c_work
    Yr = cw[2 * m:2 * m + na]
    GY = cw[2 * m + na:2 * m + 2 * na]
    eps = cw[2 * m + 2 * na:2 * m + 2 * na + n]
    cg = cw[2 * m + 2 * na + n:2 * m + 2 * na + 2 * n]
    Yf = cw[2 * m + 2 * na + 2 * n:2 * m + 3 * na + 2 * n]
    coef = cw[2 * m + 3 * na + 2 * n:2 * m + 3 * na + 3 * n]
    E = cw[2 * m + 3 * na + 3 * n:2 * m + 3 * na + 3 * n + n * na]
    w0 = 4 * n
    fo = 4 * n + n * na                    # offset of the filters in x
    dfo = 2 * n + n * na                   # ... and in dz
    lam = p.c_lam
    _composite_filters_into(x, dz, u, theta, centers, p.inv_widths, lam, cw, p.c_ulim, n)
    ft, fu = fo + 4 * nm, fo + 4 * nm + m
    dt_, du = dfo + 4 * nm, dfo + 4 * nm + m
    fh, dh = fu + n, du + n                # H[theta (x) h-hat], then H[theta (x) x-hat]
    # the law's regressor (28) filtered, Y_r = Y_l = H[Y] = (F_h, F_x-hat, F_theta), from the law's Y (work): contiguous
    # slices from 0 (the loops vectorise)
    Y = p.work[3 * n + m:3 * n + m + na]
    Fl, dFl, Ft, dFt = x[fh:fh + 3 * nm], dz[dh:dh + 3 * nm], x[ft:ft + m], dz[dt_:dt_ + m]
    for l in range(3 * nm):
        Yr[l] = Fl[l]
        dFl[l] = lam * (Y[l] - Fl[l])
    for i in range(m):                     # H[theta]; Y_f's last block is F_theta too (Y_f - Y_r is 0 there)
        Yr[3 * nm + i] = Ft[i]
        Yf[3 * nm + i] = Ft[i]
        dFt[i] = lam * (Y[3 * nm + i] - Ft[i])
    Wc = p.c_Wc
    Yd = Yr                                # the direction the weights are read and moved along
    for j in range(n):
        Wj = x[w0 + j * na:w0 + (j + 1) * na]
        Wcj = Wc[j]
        acc = x[fu + j]
        for l in range(na):
            acc += Wj[l] * Yd[l]
        acc2 = 0.0
        for l in range(na):
            acc2 += Wcj[l] * (Yf[l] - Yr[l])
        eps[j] = acc + acc2
        coef[j] = x[fu + j] + acc2         # tau_r = eps - W Y_r, the estimated torque (the memory's input)
    mem = fo + 7 * nm + m + n              # offset of the memory (R, Q) in x
    if p.c_beta > 0.0:  # the integral form, the memory (R, Q) held over the step (nf_after_step advances it)
        if p.state.shape[0] < 4 or p.state[3] <= 1.0:  # the input of stages 0 and 1 (t + h/2) is kept
            keep = cw[2 * m + 3 * na + 3 * n + n * na:2 * m + 4 * na + 4 * n + n * na]
            for l in range(na):
                keep[l] = Yr[l]
            for j in range(n):
                keep[na + j] = coef[j]
        nf_memory_into(x, E, n, mem)
        for j in range(n):
            coef[j] = p.c_kappa * cg[j]
        if p.c_merge:                      # -kappa g_j E_j joins the rows V before Gamma
            for j in range(n):
                Vj = p.rows[j]
                Ej = E[j * na:(j + 1) * na]
                cj = coef[j]
                for l in range(na):
                    Vj[l] -= cj * Ej[l]
        else:
            _add_rows_gamma(E, p.c_gamma, coef, dz, 2 * n, n)
        return
    if p.c_merge:                          # -kappa g_j eps_j Y_r joins the rows V before Gamma
        for j in range(n):
            Vj = p.rows[j]
            gj = p.c_kappa * cg[j] * eps[j]
            for l in range(na):
                Vj[l] -= gj * Yd[l]
        return
    nf_gamma_y(p.c_gamma, Yr, GY)          # the gradient form's direction Gamma_c Y_r
    for j in range(n):
        gj = p.c_kappa * cg[j] * eps[j]
        dzj = dz[2 * n + j * na:2 * n + (j + 1) * na]
        for l in range(na):
            dzj[l] -= gj * GY[l]


@nb.njit(cache=True, fastmath=FASTMATH)
def _composite_filters_into(x, dz, u, theta, centers, inv_widths, lam, cw, ulim, n):
    r"""The composite law's filters on the plant's side, both kernels' (:func:`nf_composite_into`,
    :func:`_composite_basis_into`): ``\theta'`` from ``z' = \hat x'`` (the first ``p`` entries of ``dz``) into
    ``cw``, ``Y_f``'s first two blocks ``(-(\lambda (P - F_1) - F_2), F_x)`` (``P = \theta \otimes q'``) into
    ``cw``, and the derivatives of ``F_1, F_2, F_x`` and of ``F_u`` (the applied torque: the command clipped at
    ``ulim``, an array of another size than n: no limits) into ``dz``."""
    m, pz = centers.shape
    na = (3 * n + 1) * m
    nm = n * m
    lmud = cw[0:m]
    thd = cw[m:2 * m]
    Yf = cw[2 * m + 2 * na + 2 * n:2 * m + 3 * na + 2 * n]
    xh0 = 2 * n
    fo = 4 * n + n * na                    # offset of the filters in x
    dfo = 2 * n + n * na                   # ... and in dz
    # theta' from z' = x-hat' (the first pz entries of dz): theta_i (d log mu_i - sum_l theta_l d log mu_l)
    mean = 0.0
    for i in range(m):
        acc = 0.0
        for k in range(pz):
            w = inv_widths[i, k]
            acc += (x[xh0 + k] - centers[i, k]) * (w * w) * dz[k]
        lmud[i] = -2.0 * acc
        mean += theta[i] * lmud[i]
    for i in range(m):
        thd[i] = theta[i] * (lmud[i] - mean)
    # Y_f = (-(lambda (P - F1) - F2), F_x, F_theta), P = theta (x) q'; filter derivatives
    f1, f2, fx, fu = fo, fo + nm, fo + 2 * nm, fo + 4 * nm + m
    d1, d2, dx, du = dfo, dfo + nm, dfo + 2 * nm, dfo + 4 * nm + m
    xp, v = x[0:2 * n], x[n:2 * n]         # the plant's (q, q') and q'
    for i in range(m):                     # rule i's entries: slices from 0 (indices known non-negative)
        th, thdi = theta[i], thd[i]
        a, b = i * n, (i + 1) * n
        F1, F2, Yfi, D1, D2 = x[f1 + a:f1 + b], x[f2 + a:f2 + b], Yf[a:b], dz[d1 + a:d1 + b], dz[d2 + a:d2 + b]
        for j in range(n):
            g1 = th * v[j] - F1[j]
            Yfi[j] = -(lam * g1 - F2[j])
            D1[j] = lam * g1
            D2[j] = lam * (thdi * v[j] - F2[j])
        a, b = 2 * a, 2 * b
        Fx, Yfx, Dx = x[fx + a:fx + b], Yf[nm + a:nm + b], dz[dx + a:dx + b]
        for j in range(2 * n):
            Yfx[j] = Fx[j]
            Dx[j] = lam * (th * xp[j] - Fx[j])
    limited = ulim.shape[0] == n
    for j in range(n):                     # H[u] of the applied torque: the command clipped at the actuators' limits
        uj = min(max(u[j], -ulim[j]), ulim[j]) if limited else u[j]
        dz[du + j] = lam * (uj - x[fu + j])


@nb.njit(cache=True, fastmath=FASTMATH)
def _composite_basis_into(x, dz, u, theta, Yt, centers, inv_widths, lam, cw, ulim, Wc, Wct, Ft, n):
    r"""The composite law's gradient form in Gamma's basis (:func:`nf_basis_law_into`): its filters' derivatives,
    ``\tilde Y_r`` into ``Ft`` and the errors ``\epsilon_j`` into ``cw``, from which the law's rows take
    ``-\kappa g_j \epsilon_j \tilde Y_r^T``.

    The law's regressor filtered, ``Y_r = H[Y]`` (the filters ``F_h, F_{\hat x}, F_\theta``), is linear in ``Y``:
    the state holds it in the basis, ``\tilde F = T^{-1} Y_r = H[\tilde Y]`` (entries ``l < 3nm`` where ``F_h,
    F_{\hat x}`` are, the last ``m`` where ``F_\theta`` is; ``Kernel.encode``), so that
    ``\tilde F' = \lambda (\tilde Y - \tilde F)`` needs no product with ``T^{-1}`` (``Yt`` = ``\tilde Y`` the law
    computed). ``\epsilon_j = F_{u,j} + Z_j \tilde F + W_{c,j} (Y_f - Y_r)``, where ``Y_f - Y_r`` is 0 on the
    ``\theta`` block and ``W_c Y_r`` on the others is ``Wct \tilde F`` (``Wct`` = ``W_c`` with its ``\theta``
    block 0, times ``T``). ``cw`` the composite scratch (the row gains ``g_j`` in it), ``Ft`` (n_a,) scratch for
    ``\tilde F``."""
    _composite_filters_into(x, dz, u, theta, centers, inv_widths, lam, cw, ulim, n)
    m = centers.shape[0]
    na = (3 * n + 1) * m
    nm = n * m
    eps = cw[2 * m + 2 * na:2 * m + 2 * na + n]
    Yf = cw[2 * m + 2 * na + 2 * n:2 * m + 3 * na + 2 * n]
    w0 = 4 * n
    fo = 4 * n + n * na                    # offset of the filters in x
    dfo = 2 * n + n * na                   # ... and in dz
    ft, fu = fo + 4 * nm, fo + 4 * nm + m
    fh = fu + n
    dt_, dh = dfo + 4 * nm, dfo + 4 * nm + m + n
    Fl, dFl, Fth, dFth = x[fh:fh + 3 * nm], dz[dh:dh + 3 * nm], x[ft:ft + m], dz[dt_:dt_ + m]
    for l in range(3 * nm):                # F~' = lambda (Y~ - F~) (slices from 0: the loops vectorise)
        Ft[l] = Fl[l]
        dFl[l] = lam * (Yt[l] - Fl[l])
    Ytt, Ftt = Yt[3 * nm:], Ft[3 * nm:]
    for i in range(m):
        Ftt[i] = Fth[i]
        dFth[i] = lam * (Ytt[i] - Fth[i])
    for j in range(n):
        Zj = x[w0 + j * na:w0 + (j + 1) * na]
        Wcj = Wc[j]
        acc2 = 0.0
        for l in range(3 * nm):
            acc2 += Wcj[l] * Yf[l]
        eps[j] = (x[fu + j] + dot(Zj, Ft, na)) + (acc2 - dot(Wct[j], Ft, na))


@nb.njit(cache=True, fastmath=FASTMATH)
def nf_memory_into(x, E, n, fR):
    r"""The composite law's integral form (``nf_adaptive.composite_law`` with ``beta`` > 0): from the memory ``R`` at
    ``x[fR:]`` (symmetric n_a x n_a, its upper triangle packed row by row: ``n_a (n_a + 1) / 2`` numbers, then
    ``Q``, n x n_a, row-major), the rows ``E_j = (\hat W R + Q)_j`` into ``E`` ((n n_a,), row-major). The memory is
    held over the RK4 step's stages and advanced once per step (:func:`nf_memory_step`).

    ``E`` from the triangle's rows ``k`` (``R_{kl}``, ``l >= k``)
    four at a time: ``\hat W_{jk} R_{kl}`` added to ``E_{jl}`` and ``\sum_{l > k} \hat W_{jl} R_{kl}`` to ``E_{jk}``
    (``R_{lk} = R_{kl}``), for every row ``j``, so that each ``E_{jl}`` is stored once per four rows of ``R``
    (the loop is bound by its stores); ``R`` is never unpacked."""
    na = E.shape[0] // n
    npk = na * (na + 1) // 2
    fQ = fR + npk
    w0 = 4 * n
    for j in range(n):
        Qj = x[fQ + j * na:fQ + (j + 1) * na]
        Ej = E[j * na:(j + 1) * na]
        for l in range(na):
            Ej[l] = Qj[l]
    kb = 0
    while kb + 4 <= na:                    # E += W R, rows kb..kb+3 of the triangle together
        o0 = fR + kb * na - kb * (kb - 1) // 2       # start of packed row kb
        o1 = o0 + na - kb
        o2 = o1 + na - kb - 1
        o3 = o2 + na - kb - 2
        for j in range(n):                 # the 4 x 4 block on the diagonal
            ej = j * na + kb
            wj = w0 + j * na + kb
            for a in range(4):
                oa = (o0, o1, o2, o3)[a]
                wa = x[wj + a]
                for b in range(a, 4):
                    r = x[oa + b - a]
                    E[ej + b] += wa * r
                    if b > a:
                        E[ej + a] += x[wj + b] * r
        L = na - kb - 4                    # the rest of the four rows: l >= kb + 4
        R0 = x[o0 + 4:o0 + 4 + L]
        R1 = x[o1 + 3:o1 + 3 + L]
        R2 = x[o2 + 2:o2 + 2 + L]
        R3 = x[o3 + 1:o3 + 1 + L]
        for j in range(n):
            Wj = x[w0 + j * na:w0 + (j + 1) * na]
            Ej = E[j * na:(j + 1) * na]
            Wt = Wj[kb + 4:]
            Et = Ej[kb + 4:]
            wa, wb, wc, wd = Wj[kb], Wj[kb + 1], Wj[kb + 2], Wj[kb + 3]
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            for l in range(L):
                r0, r1, r2, r3 = R0[l], R1[l], R2[l], R3[l]
                Et[l] += wa * r0 + wb * r1 + wc * r2 + wd * r3
                wl = Wt[l]
                a0 += wl * r0
                a1 += wl * r1
                a2 += wl * r2
                a3 += wl * r3
            Ej[kb] += a0
            Ej[kb + 1] += a1
            Ej[kb + 2] += a2
            Ej[kb + 3] += a3
        kb += 4
    at = kb * na - kb * (kb - 1) // 2
    for k in range(kb, na):                # the last rows (n_a not a multiple of 4), one at a time
        L = na - k
        Rk = x[fR + at:fR + at + L]
        for j in range(n):
            Wj = x[w0 + j * na + k:w0 + (j + 1) * na]
            Ej = E[j * na + k:(j + 1) * na]
            wjk = Wj[0]
            Ej[0] += wjk * Rk[0]
            acc = 0.0
            for l in range(1, L):
                Ej[l] += wjk * Rk[l]
                acc += Wj[l] * Rk[l]
            Ej[0] += acc
        at += L


@nb.njit(cache=True, fastmath=FASTMATH)
def nf_memory_step(Xm, keep, na, n, decay, gain, Xcopy=None):
    r"""The memory's step: ``R \leftarrow e^{-\beta h} R + \frac{1 - e^{-\beta h}}{\beta} Y_r Y_r^T``,
    ``Q \leftarrow e^{-\beta h} Q + \frac{1 - e^{-\beta h}}{\beta} \tau_r Y_r^T`` (``decay`` and ``gain`` those two
    factors): the exact solution over a step ``h`` of ``R' = -\beta R + Y_r Y_r^T``, ``Q' = -\beta Q + \tau_r Y_r^T``
    with the input held at ``keep = (Y_r, \tau_r)``. ``Xm``: ``R``'s packed upper triangle, then ``Q`` (row-major),
    updated in place; ``Xcopy`` (same length), when given, gets the same numbers (the stage state's copy of the
    memory), written in the same pass. Each entry is ``decay * old + gain_k * keep_l``, row by row of the triangle
    (contiguous slices, so that the loop vectorises)."""
    if Xcopy is None:
        _memory_step(Xm, Xm, keep, na, n, decay, gain)
    else:
        _memory_step(Xm, Xcopy, keep, na, n, decay, gain)


@nb.njit(cache=True, fastmath=FASTMATH)
def _memory_step(Xm, Xcopy, keep, na, n, decay, gain):
    """:func:`nf_memory_step` into ``Xm`` and ``Xcopy`` (``Xcopy`` may be ``Xm`` itself)."""
    at = 0
    for k in range(na):
        gk = gain * keep[k]
        L = na - k
        row = Xm[at:at + L]
        srow = Xcopy[at:at + L]
        kk = keep[k:na]
        for l in range(L):
            v = decay * row[l] + gk * kk[l]
            row[l] = v
            srow[l] = v
        at += L
    for j in range(n):
        gj = gain * keep[na + j]
        row = Xm[at:at + na]
        srow = Xcopy[at:at + na]
        for l in range(na):
            v = decay * row[l] + gj * keep[l]
            row[l] = v
            srow[l] = v
        at += na


@nb.njit(cache=True)
def _solve_small(A, b, out, n):
    """``out = A^{-1} b`` for a small row-major ``A`` (n x n, overwritten): Gaussian elimination with
    partial pivoting (``b`` overwritten); a singular ``A`` gives non-finite ``out``."""
    for c in range(n):
        piv_row = c
        for rr in range(c + 1, n):
            if abs(A[rr * n + c]) > abs(A[piv_row * n + c]):
                piv_row = rr
        if piv_row != c:
            for l in range(n):
                tmp = A[c * n + l]
                A[c * n + l] = A[piv_row * n + l]
                A[piv_row * n + l] = tmp
            tmp = b[c]
            b[c] = b[piv_row]
            b[piv_row] = tmp
        piv = A[c * n + c]
        for rr in range(c + 1, n):
            f = A[rr * n + c] / piv
            for l in range(c, n):
                A[rr * n + l] -= f * A[c * n + l]
            b[rr] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for l in range(c + 1, n):
            acc -= A[c * n + l] * out[l]
        out[c] = acc / A[c * n + c]


# ---------------------------------------------------------------------------------------------
# the parameters packed into one array: what the simulator hands to every stage
# ---------------------------------------------------------------------------------------------
# Handing a NamedTuple to a compiled function unboxes each of its fields (about 40 ns an array):
# NFParams' thirteen arrays cost ~0.5 us a call, four calls a step. nf_pack lays every field into
# one float array (a header of three numbers per field: the value, or an array's offset and
# shape; then the arrays' data), and the stages rebuild the NamedTuple of views inside compiled
# code, where it costs nothing. The kinds below are the fields' in NFParams' order.
_KINDS = {"W0": "mat", "centers": "mat", "inv_widths": "mat", "gains": "mat", "sigma": "num", "learn": "num",
          "premise_plant": "flag", "rate_offset": "num", "rate_norm": "int", "ts_model": "flag", "state": "vec",
          "work": "vec", "shaped": "flag", "gamma": "mat", "leak": "vec", "warmup_time": "num",
          "warmup_phi0": "num", "half_dt": "num", "composite": "flag", "c_lam": "num", "c_kappa": "num",
          "c_gamma": "mat", "c_warmup": "flag", "c_work": "vec", "c_Wc": "mat", "c_beta": "num",
          "c_onset0": "num", "c_onset1": "num", "c_merge": "flag", "rows": "mat", "c_ulim": "vec", "b_tinv": "mat",
          "b_lam": "vec", "b_work": "vec", "b_wct": "mat"}


def nf_pack(p) -> np.ndarray:
    """``p`` (:class:`NFParams`, :class:`NFPlainParams` or :data:`NFBasisParams`) as one float array (copies of its
    arrays; :func:`nf_stage`, :func:`nf_plain_stage` and :func:`nf_basis_stage` take either form)."""
    fields = p._fields
    head = np.zeros(3 * len(fields))
    chunks = []
    at = head.size
    for i, name in enumerate(fields):
        kind, value = _KINDS[name], getattr(p, name)
        if kind in ("vec", "mat"):
            arr = np.ascontiguousarray(value, dtype=float)
            if arr.ndim != (1 if kind == "vec" else 2):
                raise ValueError(f"NF parameter {name} must be {'1' if kind == 'vec' else '2'}-D, got {arr.shape}")
            head[3 * i:3 * i + 3] = (at, arr.shape[0], arr.shape[1] if kind == "mat" else 0)
            chunks.append(arr.ravel())
            at += arr.size
        else:
            head[3 * i] = float(value)
    return np.concatenate([head] + chunks)


@nb.njit(cache=True, inline="always")  # typed at each call site (i is a literal): no compile of its own
def _vec(P, i):
    o = int(P[3 * i])
    return P[o:o + int(P[3 * i + 1])]


@nb.njit(cache=True, inline="always")  # typed at each call site (i is a literal): no compile of its own
def _mat(P, i):
    o, r, c = int(P[3 * i]), int(P[3 * i + 1]), int(P[3 * i + 2])
    return rows_view(P[o:o + r * c], r, c)  # reshape without numba's C helper (~30 ns a matrix)


@nb.njit(cache=True, inline="always")  # into the stage: the fields it does not read are never built (~50 ns a call)
def _unpack_full(P):
    """The :class:`NFParams` of views of a packed array (:func:`nf_pack`), fields in their order."""
    return NFParams(_mat(P, 0), _mat(P, 1), _mat(P, 2), _mat(P, 3), P[12], P[15], P[18] != 0.0, P[21], int(P[24]),
                    P[27] != 0.0, _vec(P, 10), _vec(P, 11), P[36] != 0.0, _mat(P, 13), _vec(P, 14), P[45], P[48],
                    P[51], P[54] != 0.0, P[57], P[60], _mat(P, 21), P[66] != 0.0, _vec(P, 23), _mat(P, 24), P[75],
                    P[78], P[81], P[84] != 0.0, _mat(P, 29), _vec(P, 30))


@nb.njit(cache=True, inline="always")  # as _unpack_full
def _unpack_basis(P):
    """The :data:`NFBasisParams` of views of a packed array (:func:`nf_pack`), fields in their order."""
    return NFBasisParams(_mat(P, 0), _mat(P, 1), _mat(P, 2), _mat(P, 3), P[12], P[15], P[18] != 0.0, P[21],
                         int(P[24]), P[27] != 0.0, _vec(P, 10), _vec(P, 11), P[36] != 0.0, _mat(P, 13), _vec(P, 14),
                         P[45], P[48], P[51], P[54] != 0.0, P[57], P[60], _mat(P, 21), P[66] != 0.0, _vec(P, 23),
                         _mat(P, 24), P[75], P[78], P[81], P[84] != 0.0, _mat(P, 29), _vec(P, 30), _mat(P, 31),
                         _vec(P, 32), _vec(P, 33), _mat(P, 34))


@nb.njit(cache=True, inline="always")  # as _unpack_full
def _unpack_plain(P):
    """The :class:`NFPlainParams` of views of a packed array (:func:`nf_pack`)."""
    return NFPlainParams(_mat(P, 0), _mat(P, 1), _mat(P, 2), _mat(P, 3), P[12], P[15], P[18] != 0.0, P[21],
                         int(P[24]), P[27] != 0.0, _vec(P, 10), _vec(P, 11), P[36])


def _full_params(p):
    """``p`` as :class:`NFParams`: the NamedTuple itself, or the views of a packed array."""


@overload(_full_params, inline="always")
def _full_params_impl(p):
    if isinstance(p, types.Array):
        return lambda p: _unpack_full(borrowed(p))
    return lambda p: p


def _basis_params(p):
    """``p`` as :data:`NFBasisParams`: the tuple itself, or the views of a packed array."""


@overload(_basis_params, inline="always")
def _basis_params_impl(p):
    if isinstance(p, types.Array):
        return lambda p: _unpack_basis(borrowed(p))
    return lambda p: p


def _plain_params(p):
    """``p`` as :class:`NFPlainParams`: the NamedTuple itself, or the views of a packed array."""


@overload(_plain_params, inline="always")
def _plain_params_impl(p):
    if isinstance(p, types.Array):
        return lambda p: _unpack_plain(p)
    return lambda p: p


@nb.njit(cache=True, fastmath=FASTMATH)  # nf_law_into's parts are inlined here, with their flags
def nf_stage(s, k, B, R, dyn, p):
    """The :class:`~nf_pin.controllers.base.Kernel` ``law`` of the NF controller at RK4 stage ``s``; ``p`` an
    :class:`NFParams` or its packed array (:func:`nf_pack`). ``dyn``: the previous stage's ``q''`` when the law
    forms its stage state (``Kernel.stage_state``: :func:`~nf_pin.controllers.kernels.layout.own_stage_state`),
    else empty or None."""
    p = _full_params(p)
    n = R.shape[2]
    if dyn is not None:
        own_stage_state(s, 2.0 * p.half_dt, B, dyn, n)
    _, x, K, U, tau = stage_buffers(borrowed(B), n)  # views without reference counting (the call's own)
    ref = borrowed(R)[k]
    u = U[s]
    if p.warmup_time > 0.0:
        p.state[1] = warmup_factor(k * p.half_dt, p.warmup_time, p.warmup_phi0)
    if p.c_onset1 > 0.0:
        p.state[2] = onset_factor(k * p.half_dt, p.c_onset0, p.c_onset1)
    if p.state.shape[0] > 3:
        p.state[3] = s                     # the stage: the memory keeps the input of stages 0 and 1
    dz = K[s, 2 * n:]
    _law_rows_into(x, ref, p, u, dz)       # nf_law_into, its two parts inlined apart (one IR copy each)
    if p.composite:
        nf_composite_into(x, dz, u, p.work[3 * n:3 * n + p.centers.shape[0]], p, n)
    if p.shaped and p.c_merge:
        nf_rows_gamma(p.rows, p.gamma, dz, 2 * n, n)
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


@nb.njit(cache=True, fastmath=FASTMATH)  # nf_basis_law_into is inlined here, with its flags
def nf_basis_stage(s, k, B, R, dyn, p):
    """:func:`nf_stage` with the weights in Gamma's basis; ``p`` an :data:`NFBasisParams` or its packed array."""
    p = _basis_params(p)
    n = R.shape[2]
    if dyn is not None:
        own_stage_state(s, 2.0 * p.half_dt, B, dyn, n)
    _, x, K, U, tau = stage_buffers(borrowed(B), n)
    ref = borrowed(R)[k]
    u = U[s]
    if p.warmup_time > 0.0:
        p.state[1] = warmup_factor(k * p.half_dt, p.warmup_time, p.warmup_phi0)
    if p.c_onset1 > 0.0:
        p.state[2] = onset_factor(k * p.half_dt, p.c_onset0, p.c_onset1)
    nf_basis_law_into(x, ref, p, u, K[s, 2 * n:])
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


@nb.njit(cache=True)
def nf_plain_stage(s, k, B, R, dyn, p):
    """The :class:`~nf_pin.controllers.base.Kernel` ``law`` of a variant without optional terms; ``p`` an
    :class:`NFPlainParams` or its packed array (:func:`nf_pack`)."""
    p = _plain_params(p)
    n = R.shape[2]
    _, x, K, U, tau = stage_buffers(B, n)
    ref = R[k]
    u = U[s]
    nf_plain_law_into(x, ref, p, u, K[s, 2 * n:])
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


@nb.njit(cache=True)
def nf_after_step(k, B, R, p):
    r"""The :class:`~nf_pin.controllers.base.Kernel` ``after_step`` of the NF controller: with the composite law's
    integral form, the memory ``(R, Q)`` (the state's last ``n_a (n_a + 1) / 2 + n n_a`` numbers, its
    ``Kernel.discrete``) advanced over the step ``h = 2 half_dt`` by :func:`nf_memory_step`, from the input
    ``(Y_r, \tau_r)`` the law kept at the step's midpoint stage (stage 1, ``t + h/2``; stage 0's under sampled
    control), in ``X`` and ``X_s``; nothing otherwise. ``p`` an :class:`NFParams` or its packed array."""
    p = _full_params(p)
    if not (p.composite and p.c_beta > 0.0):
        return
    n = R.shape[2]
    X, Xs, _, _, _ = stage_buffers(borrowed(B), n)
    m = p.centers.shape[0]
    na = (3 * n + 1) * m
    mem = 4 * n + n * na + 7 * n * m + m + n
    cw = p.c_work
    keep = cw[2 * m + 3 * na + 3 * n + n * na:2 * m + 4 * na + 4 * n + n * na]
    decay = np.exp(-p.c_beta * 2.0 * p.half_dt)
    nf_memory_step(X[mem:], keep, na, n, decay, (1.0 - decay) / p.c_beta, Xs[mem:])


@nb.njit(cache=True, fastmath=FASTMATH)
def nf_gamma_y(gamma, Y, gy):
    r"""``gy = \Gamma Y`` (n_a^2; the composite law's direction); a ``gamma`` of another size than n_a (the 1 x 1
    placeholder) is ``\Gamma = I``."""
    na = Y.shape[0]
    if gamma.shape[0] != na:
        for l in range(na):
            gy[l] = Y[l]
        return
    for l in range(na):  # Gamma Y = sum_k Y_k Gamma_k (Gamma symmetric): rows added in k order (vectorised)
        gy[l] = 0.0
    for k in range(na):
        yk = Y[k]
        gr = gamma[k]
        for l in range(na):
            gy[l] += gr[l] * yk


@nb.njit(cache=True)
def onset_factor(t, t0, t1):
    r"""``\psi(t) = \min(1, \max(0, (t - t_0) / (t_1 - t_0)))``: the composite term's onset (0 before ``t_0``)."""
    if t >= t1:
        return 1.0
    if t <= t0:
        return 0.0
    return (t - t0) / (t1 - t0)


@nb.njit(cache=True)
def warmup_factor(t, t_warm, phi0):
    r"""``\phi(t) = \phi_0 + (1 - \phi_0) \min(1, t / T_w)``: nondecreasing, ``\phi(0) = \phi_0 > 0``."""
    if t >= t_warm:
        return 1.0
    return phi0 + (1.0 - phi0) * (t / t_warm)


@nb.njit(cache=True)
def nf_internals(X, n, out, W_init):
    r"""``out = (\|\hat W\|_F, \|\hat W - \hat W(0)\|_F)`` from the closed-loop state ``X``; ``W_init = \hat W(0)``."""
    off = 4 * n
    s1 = 0.0
    s2 = 0.0
    for j in range(W_init.shape[0]):
        for l in range(W_init.shape[1]):
            w = X[off + j * W_init.shape[1] + l]
            s1 += w * w
            dw = w - W_init[j, l]
            s2 += dw * dw
    out[0] = np.sqrt(s1)
    out[1] = np.sqrt(s2)


@nb.njit(cache=True, fastmath=FASTMATH)
def nf_internals_basis(X, n, out, ip):
    r""":func:`nf_internals` for a state whose weights are in Gamma's basis, ``Z = \hat W T``.

    ``ip`` (``nf_adaptive.basis_internal_params``) packs ``n_a``, the upper triangle of ``L^T`` row by row
    (``T^{-1} T^{-T} = L L^T``, Cholesky; ``n_a (n_a + 1) / 2`` numbers), ``Z(0) = \hat W(0) T``,
    ``P = \hat W(0) T^{-T}``, ``\|\hat W(0)\|_F^2`` and n n_a numbers of scratch. ``D = Z - Z(0)``:
    ``\|\hat W - \hat W(0)\|_F^2 = \sum_j \|D_j L\|^2`` (n n_a^2 / 2 products: ``(D_j L)_k = D_{j, k:}
    (L^T)_{k, k:}``, dot products over four rows of ``L^T`` at a time, each ``D_{jl}`` loaded once for the four) and
    ``\|\hat W\|_F^2 = \|\hat W - \hat W(0)\|_F^2 + 2 \langle D, P \rangle + \|\hat W(0)\|_F^2``. The triangle
    packed: half the numbers to stream from the cache per call."""
    na = int(ip[0])
    npk = na * (na + 1) // 2
    U = ip[1:1 + npk]                                                   # L^T's rows k, from column k
    at = 1 + npk
    Z0 = ip[at:at + n * na]
    P = ip[at + n * na:at + 2 * n * na]
    c = ip[at + 2 * n * na]
    D = rows_view(ip[at + 2 * n * na + 1:at + 3 * n * na + 1], n, na)    # scratch: D
    off = 4 * n
    cross = 0.0
    for j in range(n):
        Dj = D[j]
        for l in range(na):
            Dj[l] = X[off + j * na + l] - Z0[j * na + l]
        cross += dot(Dj, P[j * na:(j + 1) * na], na)
    s2 = 0.0
    kb = 0
    o0 = 0                                # start of packed row kb
    while kb + 4 <= na:                   # (D_j L)_k for k = kb..kb+3: the triangle's corner, then l >= kb + 3
        o1 = o0 + na - kb
        o2 = o1 + na - kb - 1
        o3 = o2 + na - kb - 2
        L3 = na - kb - 3
        t0, t1, t2, t3 = U[o0 + 3:o0 + 3 + L3], U[o1 + 2:o1 + 2 + L3], U[o2 + 1:o2 + 1 + L3], U[o3:o3 + L3]
        c00, c01, c02, c11, c12, c22 = U[o0], U[o0 + 1], U[o0 + 2], U[o1], U[o1 + 1], U[o2]
        for j in range(n):
            Dj = D[j]
            d0, d1, d2 = Dj[kb], Dj[kb + 1], Dj[kb + 2]
            a0 = d0 * c00 + d1 * c01 + d2 * c02
            a1 = d1 * c11 + d2 * c12
            a2 = d2 * c22
            a3 = 0.0
            Dt = Dj[kb + 3:]
            for l in range(L3):           # slices from 0: indices known non-negative (the loop vectorises)
                d = Dt[l]
                a0 += d * t0[l]
                a1 += d * t1[l]
                a2 += d * t2[l]
                a3 += d * t3[l]
            s2 += ((a0 * a0 + a1 * a1) + a2 * a2) + a3 * a3
        o0 = o3 + na - kb - 3
        kb += 4
    for k in range(kb, na):               # the last rows (n_a not a multiple of 4)
        for j in range(n):
            a = dot(D[j, k:], U[o0:o0 + na - k], na - k)
            s2 += a * a
        o0 += na - k
    out[0] = np.sqrt(max(s2 + 2.0 * cross + c, 0.0))
    out[1] = np.sqrt(s2)
