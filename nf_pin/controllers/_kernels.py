r"""Compiled (numba) kernels of the closed loop: the NF law and the RK4 stage arithmetic.

The simulator's fast path (``nf_pin/simulation/simulator.py``) integrates the state
``X = (q, q', z)`` with RK4 and calls Pinocchio's ABA from Python at each of the four stages;
everything else of a stage runs here, in one compiled call, on preallocated buffers:

- :func:`rk4_stage_state` forms the stage state ``X_s = X + c_s K_{s-1}`` (``c = 0, dt/2,
  dt/2, dt``) after storing the previous stage's ``q''`` into ``K_{s-1}``;
- :func:`nf_law_into` is :func:`nf_pin.controllers.nf_adaptive.nf_law` (Eqs. (20)-(29), (37))
  written into the stage derivative ``K_s = (q', ., \hat x', vec \dot{\hat W})`` and the torque;
- :func:`nf_stage` is one stage of the NF closed loop (the two above, plus ``\tau = u + d``);
- :func:`rk4_finish` is the RK4 combination ``X += dt/6 (K_1 + 2 K_2 + 2 K_3 + K_4)`` and the
  simulator's divergence test;
- :func:`rk4_stage_begin`, :func:`rk4_stage_end` do the same bookkeeping around a controller
  evaluated in Python (:meth:`Controller.evaluate`), for controllers without a kernel;
- :func:`rbf_law_into`, :func:`rbf_stage`, :func:`rbf_kernel`: the same for the RBF-NN
  baseline (``rbf_law`` of ``nf_pin/controllers/rbf_nn.py``), for an ``RBFNNController.kernel``
  method that returns ``rbf_kernel(self)``.

The arithmetic follows the numpy code operation for operation (same association of sums and
products where it matters), so a run reproduces the numpy loop to floating-point noise
(``tests/test_speed_reference.py``). Every function is ``cache=True``: compiled once per machine
and loaded from ``__pycache__`` afterwards.

A controller exposes its compiled path as :class:`StageKernel` from a ``kernel()`` method; the
simulator uses it when present and falls back to :meth:`Controller.evaluate` otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

__all__ = ["StageKernel", "rk4_stage_state", "rk4_stage_begin", "rk4_stage_end", "rk4_finish", "nf_law_into",
           "nf_stage", "nf_internals", "nf_workspace_size", "rbf_law_into", "rbf_stage", "rbf_internals", "rbf_kernel"]

#: Eq. (37)'s offset in the rate normalisation (as ``nf_adaptive.RATE_OFFSET``).
RATE_OFFSET = 0.5


@dataclass(frozen=True)
class StageKernel:
    """A controller's compiled fast path, as the simulator calls it.

    Attributes
    ----------
    stage : numba dispatcher
        ``stage(s, k, dt, X, K, a, Xs, U, tau, R, *params)``: RK4 stage ``s`` (0-3) at the
        half-step index ``k`` (time ``k dt/2``). Stores ``a`` (the ``q''`` of stage ``s - 1``)
        into ``K[s - 1]``, forms ``Xs``, writes the torque into ``U[s]``, the stage derivative
        except ``q''`` into ``K[s]`` and ``U[s] + R[k, 3]`` (torque plus disturbance) into
        ``tau``. ``R[k] = (q_d, q_d', q_d'', d)`` at ``k``.
    params : tuple of arrays
        The controller's parameters and scratch space, passed after the simulator's arguments.
    internals : numba dispatcher or None
        ``internals(X, out, *internal_params)`` writes the scalars of
        :meth:`Controller.internals` (in the order of ``internal_names``) into ``out``.
    internal_names : tuple of str
    internal_params : tuple of arrays
    """

    stage: object
    params: tuple
    internals: object = None
    internal_names: tuple = ()
    internal_params: tuple = ()


# ---------------------------------------------------------------------------------------------
# RK4 (the simulator's arithmetic, shared by every compiled controller)
# ---------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def rk4_stage_state(s, dt, X, K, a, Xs, n):
    r"""``K_{s-1}[n:2n] = a``, then ``X_s = X + c_s K_{s-1}``, ``c = (0, dt/2, dt/2, dt)``.

    As the numpy loop: ``X + (dt / 2) * k1``, ``X + (dt / 2) * k2``, ``X + dt * k3``.
    """
    N = X.shape[0]
    if s == 0:
        for j in range(N):
            Xs[j] = X[j]
        return
    prev = K[s - 1]
    for j in range(n):
        prev[n + j] = a[j]
    c = dt if s == 3 else dt / 2
    for j in range(N):
        Xs[j] = X[j] + c * prev[j]


@nb.njit(cache=True)
def rk4_finish(dt, X, K, a, U, position_bound, velocity_bound):
    r"""``X \leftarrow X + dt/6 (K_1 + 2 K_2 + 2 K_3 + K_4)`` (``a`` = ``q''`` of stage 4).

    Returns True when the run must stop: ``X`` non-finite, ``|q_j|`` above ``position_bound``,
    ``|q'_j|`` above ``velocity_bound`` or the torque of the first stage ``U[0]`` non-finite
    (the simulator's ``_check_state`` then words the message).
    """
    n = U.shape[1]
    N = X.shape[0]
    for j in range(n):
        K[3, n + j] = a[j]
    h = dt / 6
    bad = False
    for j in range(N):
        x = X[j] + h * (((K[0, j] + 2 * K[1, j]) + 2 * K[2, j]) + K[3, j])
        X[j] = x
        if not np.isfinite(x):
            bad = True
    for j in range(n):
        if abs(X[j]) > position_bound or abs(X[n + j]) > velocity_bound or not np.isfinite(U[0, j]):
            bad = True
    return bad


@nb.njit(cache=True)
def rk4_stage_begin(s, dt, X, K, a, Xs, n):
    r"""For a controller evaluated in Python: :func:`rk4_stage_state`, then ``K_s[:n] = q'_s``."""
    rk4_stage_state(s, dt, X, K, a, Xs, n)
    row = K[s]
    for j in range(n):
        row[j] = Xs[n + j]


@nb.njit(cache=True)
def rk4_stage_end(s, K, u, dz, d, U, tau):
    r"""For a controller evaluated in Python: ``K_s[2n:] = z'``, ``U_s = u``, ``\tau = u + d``.

    Returns False (and writes nothing) when ``u`` or ``z'`` has the wrong length.
    """
    n = U.shape[1]
    two_n = 2 * n
    if u.shape[0] != n or dz.shape[0] != K.shape[1] - two_n:
        return False
    row = K[s]
    for j in range(dz.shape[0]):
        row[two_n + j] = dz[j]
    for j in range(n):
        U[s, j] = u[j]
        tau[j] = u[j] + d[j]
    return True


# ---------------------------------------------------------------------------------------------
# the NF controller, Eqs. (20)-(29), (37)
# ---------------------------------------------------------------------------------------------
def nf_workspace_size(n: int, m: int) -> int:
    """Scratch floats :func:`nf_law_into` needs: ``S_0, \\hat h, S_e`` (3n), ``\\theta`` (m), ``Y`` (n_a)."""
    return 3 * n + m + (3 * n + 1) * m


@nb.njit(cache=True)
def nf_law_into(x, ref, W0, centers, inv_widths, gains, flags, work, u, dx):
    r"""One evaluation of the NF controller into buffers: ``nf_law`` of ``nf_adaptive``.

    Parameters
    ----------
    x : (4n + n n_a,) the closed-loop state ``(q, q', \hat x, vec \hat W)`` (``vec`` row-major).
    ref : (>=3, n) rows ``q_d, q_d', q_d''``.
    W0 : (n, n_a) the sigma-modification anchor ``W_0``.
    centers, inv_widths : (m, p) membership centres and reciprocal widths.
    gains : (4, n) rows ``r``, ``r_0``, ``K`` and the ``c_j`` of Eq. (37) (``rate_scale`` applied).
    flags : (3,) ``sigma`` (Eq. (29)), ``learn`` (1 = Eq. (29), -1 flipped, 0 frozen), and
        the premise taken from the plant's ``x`` (1) or from ``\hat x`` (0). The premise is the
        first ``p`` entries of that state: ``p = 2n`` (``z = x``) or ``n`` (a ``premise="q"`` model).
    work : (:func:`nf_workspace_size`,) scratch.
    u : (n,) out: the torque, Eq. (25).
    dx : (4n + n n_a,) out: ``dx[:n] = q'``, ``dx[2n:4n] = (\hat q', -\hat h)`` (Eqs. (20), (23)),
        ``dx[4n:] = vec \dot{\hat W}`` (Eq. (29)); ``dx[n:2n]`` (``q''``) is left to ABA.
    """
    n = u.shape[0]
    m, p = centers.shape
    na = (3 * n + 1) * m
    nm = n * m
    r, r0, Kg, rates = gains[0], gains[1], gains[2], gains[3]
    sigma, learn = flags[0], flags[1]
    premise_plant = flags[2] != 0.0
    S0 = work[0:n]
    hhat = work[n:2 * n]
    Se = work[2 * n:3 * n]
    theta = work[3 * n:3 * n + m]
    Y = work[3 * n + m:3 * n + m + na]
    qd, vd, ad = ref[0], ref[1], ref[2]
    q0, v0, xh0, w0 = 0, n, 2 * n, 4 * n  # offsets of q, q', x-hat, vec W in x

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
        for j in range(p):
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

    # Eq. (28): Y = (theta (x) h-hat, theta (x) x-hat, theta), in W's order; ||Y||_inf for (37)
    ymax = 0.0
    for i in range(m):
        for j in range(n):
            y = theta[i] * hhat[j]
            Y[i * n + j] = y
            ymax = max(ymax, abs(y))
        for j in range(2 * n):
            y = theta[i] * x[xh0 + j]
            Y[nm + i * 2 * n + j] = y
            ymax = max(ymax, abs(y))
        Y[3 * nm + i] = theta[i]
        ymax = max(ymax, abs(theta[i]))

    for j in range(n):
        wrow = w0 + j * na
        acc = 0.0
        for l in range(na):
            acc += x[wrow + l] * Y[l]
        u[j] = -acc - Kg[j] * Se[j]                                       # Eqs. (24), (25)
        g = learn * (rates[j] / (ymax + RATE_OFFSET))                     # Eq. (37)
        se = Se[j]
        for l in range(na):                                               # Eq. (29)
            dx[wrow + l] = g * (se * Y[l] + sigma * (W0[j, l] - x[wrow + l]))
        dx[j] = x[v0 + j]                                                 # d/dt q = q'
        dx[xh0 + j] = x[xh0 + n + j]                                      # Eqs. (20), (23)
        dx[xh0 + n + j] = -hhat[j]


@nb.njit(cache=True)
def nf_stage(s, k, dt, X, K, a, Xs, U, tau, R, W0, centers, inv_widths, gains, flags, work):
    """One RK4 stage of the NF closed loop (:class:`StageKernel` ``stage``): Eqs. (20)-(29), (37)."""
    n = U.shape[1]
    rk4_stage_state(s, dt, X, K, a, Xs, n)
    ref = R[k]
    u = U[s]
    nf_law_into(Xs, ref, W0, centers, inv_widths, gains, flags, work, u, K[s])
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


@nb.njit(cache=True)
def nf_internals(X, out, n, W_init):
    r"""``out = (\|\hat W\|_F, \|\hat W - \hat W(0)\|_F)`` from the closed-loop state ``X``."""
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


# ---------------------------------------------------------------------------------------------
# the RBF-NN baseline (nf_pin/controllers/rbf_nn.py), for a ``kernel()`` method there
# ---------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def rbf_law_into(x, ref, centers, gains, scalars, work, u, dx):
    r"""``rbf_law`` of ``nf_pin.controllers.rbf_nn`` into buffers.

    ``e = q - q_d``, ``s = \dot e + r e``, ``\dot q_r = \dot q_d - r e``, ``\ddot q_r = \ddot q_d
    - r \dot e``; ``\phi_k = \exp(-\|q - c_k\|^2 / w^2)``, ``\psi = (\ddot q_r, \dot q \otimes
    \dot q_r, 1)``; ``u_j = \sum_{kl} \hat w_{jkl} \phi_k \psi_l - K_j s_j``, ``\dot{\hat w}_{jkl}
    = -\Gamma (s_j \phi_k \psi_l + \sigma \hat w_{jkl})``.

    ``x = (q, q', vec \hat w)`` (``\hat w`` (n, N, L) row-major), ``ref`` rows ``q_d, q_d',
    q_d''``, ``centers`` (N, n), ``gains`` (2, n) rows ``r``, ``K``; ``scalars`` =
    ``(1/w^2, \Gamma, \sigma)``; ``work`` (2n + N + L,). Writes ``u`` and ``dx[:n] = q'``,
    ``dx[2n:] = vec \dot{\hat w}`` (``dx[n:2n]`` is left to ABA).
    """
    n = u.shape[0]
    Nc = centers.shape[0]
    L = n + n * n + 1
    r, Kg = gains[0], gains[1]
    inv_width2, gamma, sigma = scalars[0], scalars[1], scalars[2]
    qd, vd, ad = ref[0], ref[1], ref[2]
    s = work[0:n]
    vr = work[n:2 * n]
    phi = work[2 * n:2 * n + Nc]
    psi = work[2 * n + Nc:2 * n + Nc + L]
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
        phi[k] = np.exp(-acc * inv_width2)
    w0 = 2 * n
    for j in range(n):
        acc = 0.0
        g = s[j]
        for k in range(Nc):
            base = w0 + (j * Nc + k) * L
            pk = phi[k]
            for l in range(L):
                b = pk * psi[l]
                w = x[base + l]
                acc += w * b
                dx[base + l] = -gamma * (g * b + sigma * w)
        u[j] = acc - Kg[j] * s[j]
        dx[j] = x[n + j]


@nb.njit(cache=True)
def rbf_stage(s, k, dt, X, K, a, Xs, U, tau, R, centers, gains, scalars, work):
    """One RK4 stage of the RBF-NN closed loop (:class:`StageKernel` ``stage``)."""
    n = U.shape[1]
    rk4_stage_state(s, dt, X, K, a, Xs, n)
    ref = R[k]
    u = U[s]
    rbf_law_into(Xs, ref, centers, gains, scalars, work, u, K[s])
    for j in range(n):
        tau[j] = u[j] + ref[3, j]


@nb.njit(cache=True)
def rbf_internals(X, out, n):
    r"""``out = (\|\hat w\|, \|\hat w\|)``: ``weights_norm``, ``weights_change`` (``\hat w(0) = 0``)."""
    acc = 0.0
    for j in range(2 * n, X.shape[0]):
        acc += X[j] * X[j]
    out[0] = np.sqrt(acc)
    out[1] = out[0]


def rbf_kernel(controller) -> StageKernel:
    """The :class:`StageKernel` of an ``RBFNNController`` (what its ``kernel()`` method returns)."""
    c = controller
    n, Nc = c.n, c.centers.shape[0]
    L = n + n * n + 1
    return StageKernel(
        stage=rbf_stage,
        params=(np.ascontiguousarray(c.centers, dtype=float), np.ascontiguousarray(np.stack([c.r, c.K])),
                np.array([c.inv_width2, c.gamma, c.sigma], dtype=float), np.zeros(2 * n + Nc + L)),
        internals=rbf_internals, internal_names=("weights_norm", "weights_change"), internal_params=(n,))
