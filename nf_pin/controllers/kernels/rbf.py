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
would scale the weights by its rounding error at every step).

The Gaussians are cut off (``RBFNNController``'s ``support``): ``\phi_{s,k} = 0`` where ``\|q_s - c_k\|^2 / w^2``
exceeds it, as in ``rbf_law``. A stage computes ``\|q_s - c_k\|^2`` for every centre (vectorised over ``k``: the
centres are stored one row per joint), keeps the centres inside the cut-off in order, as runs of consecutive
ones (centres sampled along a path: typically one to five runs), takes their exponentials
(:func:`~nf_pin.controllers.kernels.layout.exp_into`), forms the basis ``\phi_{s,k} \psi_s`` on their rows and
sums, per joint and run, one vectorised product of the run's rows of ``\hat w`` (contiguous) and the basis. Each
stage keeps its basis for the step, one row of ``L`` per centre (zero on the centres it did not keep: a stage
clears the rows it wrote at its previous call and does not write again, :func:`clear_left`). The step's update is
the rank-4 one (:func:`~nf_pin.controllers.kernels.layout.rank4_rows`) on the runs of centres some stage kept
(:func:`union_runs`), each run's rows of ``\hat w`` against the four stages' bases on it, as the stages formed
them, a chunk of centres at a time whose four basis rows stay in the level-1 cache while every joint's rows are
stepped (:data:`CHUNK`), and the leak alone, ``\hat w + (\rho - 1) \hat w`` (:func:`leak_step`), on the rows
between them: every weight is written at every step, so the state the simulator reads (at recorded steps, at the
end) is the step's. The numbers are ``rbf_law``'s integrated by the simulator's RK4 to rounding: the sums are
associated otherwise (``tests/test_kernels.py`` holds one step to RK4 of ``rbf_law``, runs to
``Controller.evaluate``'s and fig2 runs to the previous kernel's; ``tests/test_rbf_support.py`` the same with
centres cut).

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
    rank4_rows,
    rows_view,
    stage_buffers,
    stages_ran,
)

__all__ = ["RBFParams", "CHUNK", "chunk_rows", "rk4_coefficients", "rbf_workspace_size", "rbf_index_size", "rbf_pack",
           "rbf_unpack", "leak_step", "union_runs", "clear_left", "rbf_law_into", "rbf_stage", "rbf_after_step",
           "rbf_internals"]


class RBFParams(NamedTuple):
    """Parameters of :func:`rbf_law_into` (the arguments of ``rbf_law`` of the same names) and its step's scratch."""

    centers: np.ndarray      #: (n, N) RBF centres, one row per joint (``c_k`` the column k)
    lam: np.ndarray          #: (n,) the sliding-variable slope r
    K: np.ndarray            #: (n,) feedback gain
    inv_width2: float        #: 1 / w^2
    gamma: float             #: adaptation gain
    sigma: float             #: sigma-modification
    support: float           #: the Gaussians' cut-off: phi_k = 0 where |q - c_k|^2 / w^2 > support (inf: none)
    rk4: np.ndarray          #: (26,) :func:`rk4_coefficients` of the step (nan until the step is known)
    stages: np.ndarray       #: (4, N + L + n + 1) per stage: phi, psi, s and whether the law ran at it
    held: np.ndarray         #: (n N L,) the held derivative of the weights under sampled control
    work: np.ndarray         #: (:func:`rbf_workspace_size`,) scratch: the stages' bases (zero where not written)
    ibits: np.ndarray        #: (:func:`rbf_index_size`,) int64 scratch: exp_into's bits, kept centres, their runs


def rbf_workspace_size(n: int, N: int) -> int:
    """Scratch floats of :func:`rbf_law_into` and :func:`rbf_after_step`: ``\\dot q_r`` (n), the exponents and values
    of the kept RBFs (2 N), each stage's basis ``\\phi_k \\psi``, one row of ``L = n + n^2 + 1`` per centre (4 N
    L)."""
    L = n + n * n + 1
    return n + 2 * N + 4 * N * L


#: Numbers in :func:`rbf_after_step`'s chunk of the four stages' basis rows ``\\phi_{m,k} \\psi_m`` (16 kB): they
#: stay in the level-1 cache while every joint's weights of the chunk's centres are stepped against them (a chunk
#: of ``CHUNK // (4 L)`` centres: 73 on the two-link arm, 8 on a 7-joint one).
CHUNK = 2048


@nb.njit(cache=True, inline="always")
def chunk_rows(L):
    """Centres in a chunk of :func:`rbf_after_step` for rows of ``L`` weights: ``CHUNK // (4 L)``, at least 1."""
    return max(CHUNK // (4 * L), 1)


def rbf_index_size(N: int) -> int:
    """Scratch integers of :func:`rbf_law_into` and :func:`rbf_after_step`: the bits of
    :func:`~nf_pin.controllers.kernels.layout.exp_into` (N), a stage's kept centres (N), each stage's runs of them
    (4 (N + 2): their count, then ``(start, stop)`` of each, at most ``(N + 1) // 2``), the runs of their union (N
    + 1), :func:`union_runs`'s four cursors and a stage's runs at its previous call (N + 2)."""
    return 8 * N + 15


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
    two-link stage's law. Layout (:func:`rbf_unpack`): ``N``, ``1 / w^2``, ``\\Gamma``, ``\\sigma``, the cut-off,
    then ``r``, ``K``, ``rk4``, the centres, ``stages``, ``held``, ``work`` and ``ibits`` (their bits)."""
    parts = [np.array([p.centers.shape[1], p.inv_width2, p.gamma, p.sigma, p.support], dtype=float), p.lam,
             p.K, p.rk4, p.centers, p.stages, p.held, p.work, np.ascontiguousarray(p.ibits).view(np.float64)]
    return np.concatenate([np.ascontiguousarray(a, dtype=np.float64).ravel() for a in parts])


@nb.njit(cache=True)
def rbf_unpack(P, n):
    """The :class:`RBFParams` of views of a packed array (:func:`rbf_pack`) for ``n`` joints."""
    Nc = int(P[0])
    L = n + n * n + 1
    o = 5
    lam = P[o:o + n]
    o += n
    K = P[o:o + n]
    o += n
    rk = P[o:o + 26]
    o += 26
    centers = rows_view(P[o:o + n * Nc], n, Nc)
    o += Nc * n
    w = Nc + L + n + 1
    stages = rows_view(P[o:o + 4 * w], 4, w)
    o += 4 * w
    held = P[o:o + n * Nc * L]
    o += n * Nc * L
    size = n + 2 * Nc + 4 * Nc * L     # rbf_workspace_size
    work = P[o:o + size]
    o += size
    ibits = P[o:o + 8 * Nc + 15].view(np.int64)   # rbf_index_size
    return RBFParams(centers, lam, K, P[1], P[2], P[3], P[4], rk, stages, held, work, ibits)


@nb.njit(cache=True)
def leak_step(w, drho):
    """``w \\leftarrow w + (\\rho - 1) w``: :func:`~nf_pin.controllers.kernels.layout.rank4_step` of weights whose four
    stage vectors are zero (the same numbers: ``x + 0`` is ``x``), in one vectorised pass over contiguous rows."""
    for i in range(w.shape[0]):
        w[i] = w[i] + drho * w[i]


@nb.njit(cache=True)
def union_runs(lists, stride, cursors, out):
    """The union of four sorted lists of disjoint runs of centres ``[k_0, k_1)`` into ``out`` (``(k_0, k_1)`` pairs,
    sorted, disjoint and not adjacent: at most ``(N + 1) // 2``); returns their count. List ``s`` is ``lists[s
    stride:]``: its count, then its pairs (a stage's kept centres, :func:`rbf_law_into`); ``cursors`` (4,) scratch."""
    for s in range(4):
        cursors[s] = 0
    m = 0
    while True:
        pick = -1           # the list whose next run starts first
        start = 0
        for s in range(4):
            c = cursors[s]
            if c < lists[s * stride]:
                k0 = lists[s * stride + 1 + 2 * c]
                if pick < 0 or k0 < start:
                    pick = s
                    start = k0
        if pick < 0:
            return m
        stop = lists[pick * stride + 2 + 2 * cursors[pick]]
        cursors[pick] += 1
        if m > 0 and start <= out[2 * m - 1]:   # overlaps or touches the last run: extends it
            if stop > out[2 * m - 1]:
                out[2 * m - 1] = stop
        else:
            out[2 * m] = start
            out[2 * m + 1] = stop
            m += 1


@nb.njit(cache=True, inline="always")
def clear_left(b, old, new, L):
    """Zero the rows ``[k L, (k + 1) L)`` of ``b`` for the centres ``k`` in a run of ``old`` and in none of ``new``
    (two lists of sorted disjoint runs, as :func:`rbf_law_into` writes them: their count, then ``(start, stop)``
    pairs): a stage's basis rows it wrote at its previous call and does not write at this one."""
    for g in range(old[0]):
        a0, a1 = old[1 + 2 * g], old[2 + 2 * g]
        k = a0              # the rows before k are covered or cleared
        for h in range(new[0]):
            n0, n1 = new[1 + 2 * h], new[2 + 2 * h]
            if n1 <= k:
                continue
            if n0 >= a1:
                break
            if n0 > k:
                b[k * L:n0 * L] = 0.0
            k = n1
            if k >= a1:
                break
        if k < a1:
            b[k * L:a1 * L] = 0.0


@nb.njit(cache=True, inline="always")
def rbf_law_into(x, W, ref, p, s_stage, u):
    r"""Stage ``s_stage`` of ``rbf_law`` (``nf_pin.controllers.rbf_nn``) into ``u``, the weights held (module
    docstring).

    ``e = q - q_d``, ``s = \dot e + r e``, ``\dot q_r = \dot q_d - r e``, ``\ddot q_r = \ddot q_d - r \dot e``;
    ``\phi_k = \exp(-a_k)``, ``a_k = \|q - c_k\|^2 / w^2``, for the centres kept (``a_k <=`` the cut-off
    ``p.support``), 0 for the others; ``\psi = (\ddot q_r, \dot q \otimes \dot q_r, 1)``; ``u_j = \sum_{kl} \hat
    w_{s,jkl} \phi_k \psi_l - K_j s_j`` with the stage's weights ``\hat w_s = \alpha_s \hat w + \sum_{m<s}
    \beta_{sm} b_m`` from the step's start ``W`` (``\hat w`` (n, N, L) row-major) and the earlier stages' ``b_m =
    s_m \otimes \phi_m \otimes \psi_m`` (kept in ``p.stages``, where this stage's go); ``\alpha_s \hat w`` as ``\hat
    w + (\alpha_s - 1) \hat w``. The sum over ``k`` runs over the kept centres only, one vectorised product per run
    of consecutive kept centres and joint (their rows of ``W`` are contiguous) against the basis ``\phi_k \psi``
    formed on them.

    ``x = (q, q')``, ``ref`` rows ``q_d, q_d', q_d''``.
    """
    n = u.shape[0]
    centers = p.centers
    Nc = centers.shape[1]
    L = n + n * n + 1
    r, Kg = p.lam, p.K
    inv_width2, support = p.inv_width2, p.support
    work = p.work
    st = p.stages
    phi = st[s_stage, 0:Nc]
    psi = st[s_stage, Nc:Nc + L]
    s = st[s_stage, Nc + L:Nc + L + n]
    vr = work[0:n]
    arg = work[n:n + Nc]
    val = work[n + Nc:n + 2 * Nc]
    b = work[n + 2 * Nc + s_stage * Nc * L:n + 2 * Nc + (s_stage + 1) * Nc * L]   # this stage's basis, row k centre k
    ebits = p.ibits[0:Nc]
    kept = p.ibits[Nc:2 * Nc]       # the kept centres, in order
    sr = p.ibits[2 * Nc + s_stage * (Nc + 2):2 * Nc + (s_stage + 1) * (Nc + 2)]   # this stage's runs of them
    old = p.ibits[7 * Nc + 13:8 * Nc + 15]   # this stage's runs at its previous call
    old[0:1 + 2 * sr[0]] = sr[0:1 + 2 * sr[0]]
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
    for k in range(Nc):     # |q - c_k|^2, vectorised over k (the centres one row per joint)
        arg[k] = 0.0
    for j in range(n):
        xj = x[j]
        cj = centers[j]
        for k in range(Nc):
            d = xj - cj[k]
            arg[k] += d * d
    m = 0                   # the kept centres: their exponents gathered into arg (m <= k), their runs into sr
    runs = 0
    inside = False
    for k in range(Nc):
        a = arg[k] * inv_width2
        phi[k] = 0.0
        keep = a <= support
        if keep:
            arg[m] = -a
            kept[m] = k
            m += 1
            if not inside:
                sr[1 + 2 * runs] = k
        elif inside:
            sr[2 + 2 * runs] = k
            runs += 1
        inside = keep
    if inside:
        sr[2 + 2 * runs] = Nc
        runs += 1
    sr[0] = runs
    clear_left(b, old, sr, L)   # the rows of centres this stage kept at its previous call and not now
    exp_into(arg[0:m], val[0:m], ebits[0:m])
    for i in range(m):
        pk = val[i]
        kk = kept[i]
        phi[kk] = pk
        row = b[kk * L:(kk + 1) * L]
        for l in range(L):
            row[l] = pk * psi[l]
    rk = p.rk4
    dalpha = rk[s_stage]    # alpha_s - 1
    for j in range(n):      # alpha_s W_j . b over the runs of kept centres
        acc = 0.0
        for g in range(runs):
            k0, k1 = sr[1 + 2 * g], sr[2 + 2 * g]
            count = (k1 - k0) * L
            base = (j * Nc + k0) * L
            acc += dot(W[base:base + count], b[k0 * L:k1 * L], count)
        u[j] = acc + dalpha * acc
    for mm in range(s_stage):  # + beta_sm s_m (phi_m . phi_s)(psi_m . psi_s)
        f = rk[4 + 4 * s_stage + mm] * dot(st[mm, 0:Nc], phi, Nc) * dot(st[mm, Nc:Nc + L], psi, L)
        for j in range(n):
            u[j] += f * st[mm, Nc + L + j]
    for j in range(n):
        u[j] -= Kg[j] * s[j]
    flag = Nc + L + n
    if s_stage == 0:        # a step starts: the stages that ran (rbf_after_step reads them)
        for mm in range(1, 4):
            st[mm, flag] = 0.0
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

    The four stages ran: ``\hat w \leftarrow \rho \hat w + \sum_m c_m b_m`` (module docstring): on the runs of
    centres some stage kept (:func:`union_runs` of the stages' runs) by
    :func:`~nf_pin.controllers.kernels.layout.rank4_rows`, each joint's rows of a run against the stages' bases
    ``\phi_{m,k} \psi_m`` on it (as the stages formed them, zero on the centres a stage did not keep), a chunk of
    centres at a time (:data:`CHUNK`); on the rows
    between the runs (``b_m = 0`` there) by :func:`leak_step`, the same numbers. Only stage 0 (the sampling instant
    of sampled control, whose ``\dot{\hat w}`` the simulator holds over the step): the held ``k_h = -\Gamma (b_0 +
    \sigma \hat w)`` formed and applied as RK4 applies a constant derivative, ``\hat w + h/6 (((k_h + 2 k_h) + 2 k_h) +
    k_h)``; none (a held step): the same with the ``k_h`` kept.
    """
    n = R.shape[2]
    p = rbf_unpack(borrowed(P), n)
    X, _, _, _, _ = stage_buffers(borrowed(B), n)
    W = X[2 * n:]
    Nc = p.centers.shape[1]
    L = n + n * n + 1
    st = p.stages
    flag = Nc + L + n
    rk = p.rk4
    if stages_ran(st, flag) == 4:
        drho = rk[20]       # rho - 1
        c0, c1, c2, c3 = rk[21], rk[22], rk[23], rk[24]
        o = Nc + L
        bounds = p.ibits[6 * Nc + 8:7 * Nc + 9]     # (start, stop) of each run of centres kept at some stage
        runs = union_runs(p.ibits[2 * Nc:6 * Nc + 8], Nc + 2, p.ibits[7 * Nc + 9:7 * Nc + 13], bounds)
        b0 = n + 2 * Nc     # the stages' bases in p.work, Nc L each
        size = Nc * L
        rows = chunk_rows(L)
        done = 0            # the centres before `done` are stepped
        for g in range(runs + 1):
            k0 = bounds[2 * g] if g < runs else Nc
            if k0 > done:   # a gap: the leak alone, for every joint
                for j in range(n):
                    leak_step(W[(j * Nc + done) * L:(j * Nc + k0) * L], drho)
            if g == runs:
                break
            k1 = bounds[2 * g + 1]
            for c_start in range(k0, k1, rows):  # a chunk's four basis rows in the level-1 cache, every joint
                count = (min(c_start + rows, k1) - c_start) * L
                v = b0 + c_start * L
                V0 = p.work[v:v + count]
                V1 = p.work[v + size:v + size + count]
                V2 = p.work[v + 2 * size:v + 2 * size + count]
                V3 = p.work[v + 3 * size:v + 3 * size + count]
                for j in range(n):
                    base = (j * Nc + c_start) * L
                    rank4_rows(W[base:base + count], drho, c0 * st[0, o + j], c1 * st[1, o + j],
                               c2 * st[2, o + j], c3 * st[3, o + j], V0, V1, V2, V3)
            done = k1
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
    vectorised (:func:`~nf_pin.controllers.kernels.layout.dot`: with ``record_internals`` the simulator takes it at
    every recorded step, over all ``n N L`` weights)."""
    W = X[2 * n:]
    out[0] = np.sqrt(dot(W, W, W.shape[0]))
    out[1] = out[0]
