r"""The simulator's stage buffers, as the compiled laws see them: one flat array ``B``.

``B = (X | X_s | K | U | \tau)``: the closed-loop state at the start of the RK4 step ``X`` and
the stage state ``X_s`` (``N`` each, ``X = (q, q', z)``), the stage derivatives ``K`` (4, N),
the stage torques ``U`` (4, n) and the torque given to the arm ``\tau`` (n,). One array instead
of five because handing an array to a compiled function costs about as much as a small law:
the simulator passes ``B`` (and the reference table ``R``) to every stage.
"""

from __future__ import annotations

import numba as nb
from numba.core import cgutils, types
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

__all__ = ["buffer_size", "stage_buffers", "rows_view", "borrowed"]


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
