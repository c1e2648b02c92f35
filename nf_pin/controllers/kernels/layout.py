r"""The simulator's stage buffers, as the compiled laws see them: one flat array ``B``.

``B = (X | X_s | K | U | \tau)``: the closed-loop state at the start of the RK4 step ``X`` and
the stage state ``X_s`` (``N`` each, ``X = (q, q', z)``), the stage derivatives ``K`` (4, N),
the stage torques ``U`` (4, n) and the torque given to the arm ``\tau`` (n,). One array instead
of five because handing an array to a compiled function costs about as much as a small law:
the simulator passes ``B`` (and the reference table ``R``) to every stage.

Also loops several laws share: :func:`dot` (a vectorised sum), :func:`exp_into` (a vectorised ``exp``) and the
closed-form RK4 steps of a linear discrete state (:func:`rank4_step`, :func:`held_step`; compiled once for all).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba.core import cgutils, types
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

__all__ = ["buffer_size", "stage_buffers", "rows_view", "borrowed", "dot", "exp_poly", "exp_into", "rank4_step",
           "rank4_rows", "held_step", "stages_ran", "rk4_stage_state", "own_stage_state"]


def buffer_size(n: int, N: int) -> int:
    """Floats of ``B`` for ``n`` joints and a closed-loop state of ``N`` numbers."""
    return 6 * N + 5 * n


@nb.njit(cache=True)
def stage_buffers(B, n):
    """``(X, X_s, K, U, tau)``: views of ``B`` (callable from Python too, for the same views)."""
    N = (B.shape[0] - 5 * n) // 6
    X = B[0:N]
    Xs = B[N:2 * N]
    K = rows_view(B[2 * N:6 * N], 4, N)
    U = rows_view(B[6 * N:6 * N + 4 * n], 4, n)
    tau = B[6 * N + 4 * n:6 * N + 5 * n]
    return X, Xs, K, U, tau


@nb.njit(cache=True)
def rk4_stage_state(s, dt, X, K, a, Xs, n, nc):
    r"""Stage ``s`` (0-3): ``K_{s-1}[n:2n] = a``, ``X_s = X + c_s K_{s-1}`` on the first ``nc`` entries, then
    ``K_s[:n] = q'_s``.

    ``c = (0, dt/2, dt/2, dt)`` and ``a`` is the ``q''`` (ABA) of stage ``s - 1``; as
    :func:`~nf_pin.simulation.integrator.rk4_step`: ``x + 0.5 dt k_1``, ``x + 0.5 dt k_2``, ``x + dt k_3``. The
    entries from ``nc`` on are held (not written). The integrator's (:mod:`nf_pin.simulation.integrator`), defined
    here beside the buffers it works on so that a compiled law can call it
    (:attr:`~nf_pin.controllers.base.Kernel.stage_state`).
    """
    N = nc
    if s == 0:
        for j in range(N):
            Xs[j] = X[j]
    else:
        prev = K[s - 1]
        for j in range(n):
            prev[n + j] = a[j]
        c = dt if s == 3 else 0.5 * dt
        for j in range(N):
            Xs[j] = X[j] + c * prev[j]
    row = K[s]
    for j in range(n):
        row[j] = Xs[n + j]


@nb.njit(cache=True, inline="always")  # into the laws that form their own stage state (Kernel.stage_state)
def own_stage_state(s, dt, B, a, n):
    """Stage ``s``'s state on the buffers ``B`` by :func:`rk4_stage_state` (every entry of the state integrated: a
    law without discrete state) when ``s > 0`` and ``a`` is the previous stage's ``q''`` (n numbers); nothing for
    ``s = 0`` (the simulator's ``finish`` wrote it) or an empty ``a`` (the caller wrote ``X_s``)."""
    if s > 0 and a.shape[0] == n:
        X, Xs, K, _, _ = stage_buffers(borrowed(B), n)
        rk4_stage_state(s, dt, X, K, a, Xs, n, X.shape[0])


@intrinsic
def rows_view(typingctx, flat, rows, cols):
    """``flat.reshape((rows, cols))`` for a contiguous 1-D ``flat`` of ``rows * cols`` numbers, in compiled code
    only: the C-ordered view built from its shape and strides alone. numba's ``reshape`` calls a C helper
    (~30 ns) to check that a view is possible, which the stages would pay several times per RK4 stage; here
    the caller guarantees it (a contiguous slice of exactly ``rows * cols`` numbers)."""
    if not (isinstance(flat, types.Array) and flat.ndim == 1 and flat.layout == "C"):
        return None
    ret = types.Array(flat.dtype, 2, "C")
    sig = ret(flat, rows, cols)

    def codegen(context, builder, sig, args):
        src = make_array(sig.args[0])(context, builder, args[0])
        out = make_array(ret)(context, builder)
        r = context.cast(builder, args[1], sig.args[1], types.intp)
        c = context.cast(builder, args[2], sig.args[2], types.intp)
        itemsize = context.get_constant(types.intp, context.get_abi_sizeof(context.get_data_type(flat.dtype)))
        populate_array(out, data=src.data, shape=cgutils.pack_array(builder, [r, c]),
                       strides=cgutils.pack_array(builder, [builder.mul(c, itemsize), itemsize]),
                       itemsize=itemsize, meminfo=src.meminfo, parent=src.parent)
        return impl_ret_borrowed(context, builder, ret, out._getvalue())

    return sig, codegen


@intrinsic
def borrowed(typingctx, arr):
    """``arr`` without its owner (compiled code only): the same data, shape and strides, no reference count.

    Views taken from it (slices, :func:`rows_view`) then cost no atomic reference counting, which a compiled
    law taking ~30 views of its parameters and buffers per call would otherwise pay (~20 cycles a view). Only
    for arrays that live at least as long as the call that uses the result, which must not return or keep it."""
    if not isinstance(arr, types.Array):
        return None
    sig = arr(arr)

    def codegen(context, builder, sig, args):
        src = make_array(sig.args[0])(context, builder, args[0])
        out = make_array(sig.return_type)(context, builder)
        null = context.get_constant_null(types.MemInfoPointer(types.voidptr))
        populate_array(out, data=src.data, shape=src.shape, strides=src.strides, itemsize=src.itemsize,
                       meminfo=null, parent=None)
        return out._getvalue()

    return sig, codegen


@nb.njit(cache=True, fastmath={"reassoc", "contract"})
def dot(a, b, count):
    """``\\sum_{l < count} a_l b_l`` with the sum reassociated into vectorised partial sums and the products fused:
    the same number to rounding, several times faster than the sum in order (whose every addition waits for the
    previous one). A function of its own, not inlined by numba: its flags stay on its loop alone."""
    acc = 0.0
    for l in range(count):
        acc += a[l] * b[l]
    return acc


#: log2(e); ln 2 split in two (fdlibm's ln2_hi has 21 trailing zero bits: m ln2_hi is exact for |m| < 2^21)
LOG2E = 1.4426950408889634
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
#: exp(-|a|) below exp(-708) (< 3.3e-308, the edge of the normal doubles) is taken at exp(-708)
EXP_FLOOR = -708.0


@nb.njit(cache=True, inline="always")
def exp_poly(r):
    """``exp(r)`` on ``|r| <= ln2 / 2``: Taylor to degree 13 (truncation < 5e-18 relative), Horner."""
    return 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (
        1.0 / 720.0 + r * (1.0 / 5040.0 + r * (1.0 / 40320.0 + r * (1.0 / 362880.0 + r * (
            1.0 / 3628800.0 + r * (1.0 / 39916800.0 + r * (1.0 / 479001600.0 + r * (1.0 / 6227020800.0)))))))))))))


@nb.njit(cache=True)
def exp_into(x, out, bits):
    """``out_k = e^{x_k}`` for ``x_k <= 0`` (``x`` and ``out`` may be one array; ``bits`` int64 scratch of the same
    length), without a call per number (the C library's ``exp``): ``2^m e^r``, ``m = round(x / ln 2)``, ``r = x - m
    \\ln 2`` (two-part ``ln 2``, exact products), ``e^r`` by :func:`exp_poly`, ``2^m`` from its bits (both loops
    vectorised). Within 3e-16 relative of ``numpy.exp`` (bitwise equal on most arguments); ``x`` below
    :data:`EXP_FLOOR` is taken at it (``e^{-708}``, 3e-308, where a double stops being normal)."""
    e2 = bits.view(np.float64)
    for k in range(x.shape[0]):
        xn = max(x[k], EXP_FLOOR)
        m = np.floor(xn * LOG2E + 0.5)
        r = (xn - m * LN2_HI) - m * LN2_LO
        out[k] = exp_poly(r)
        bits[k] = (np.int64(m) + 1023) << 52
    for k in range(x.shape[0]):
        out[k] = out[k] * e2[k]


@nb.njit(cache=True, inline="always")  # typed at each call site: no compile of its own
def stages_ran(stages, flag):
    """How many of an RK4 step's four stages ran their law (``stages[m, flag] != 0``: the flag a stage sets when
    it stores its inputs for the discrete state's step)."""
    ran = 0
    for m in range(4):
        if stages[m, flag] != 0.0:
            ran += 1
    return ran


@nb.njit(cache=True)
def rank4_step(w, drho, c0, c1, c2, c3, V):
    """``w \\leftarrow w + ((\\rho - 1) w + (((c_0 V_0 + c_1 V_1) + c_2 V_2) + c_3 V_3))``: one RK4 step of a row of
    weights whose law is linear (``\\dot w = a_s w + \\text{(the stage's vector)}``), in closed form (``V`` (4, len
    w), the stages' vectors). ``V`` must not overlap ``w``."""
    rank4_rows(w, drho, c0, c1, c2, c3, V[0], V[1], V[2], V[3])


@nb.njit(cache=True, inline="always")  # typed at each call site: no compile of its own
def rank4_rows(w, drho, c0, c1, c2, c3, V0, V1, V2, V3):
    """:func:`rank4_step` with the four stage vectors as four arrays (each of ``len w``, none overlapping ``w``)."""
    for l in range(w.shape[0]):
        w[l] = w[l] + (drho * w[l] + (((c0 * V0[l] + c1 * V1[l]) + c2 * V2[l]) + c3 * V3[l]))


@nb.njit(cache=True)
def held_step(w, d, h):
    """``w \\leftarrow w + h/6 (((d + 2 d) + 2 d) + d)``: RK4's step ``h`` with the derivative ``d`` held at its four
    stages (sampled control), as the simulator's ``rk4_finish`` combines them."""
    f = h / 6.0
    for i in range(w.shape[0]):
        x = d[i]
        w[i] = w[i] + f * (((x + 2 * x) + 2 * x) + x)
