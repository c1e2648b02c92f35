"""The compiled views of the stage buffers and packed parameters (``nf_pin/controllers/kernels/layout.py``).

``rows_view`` (a reshape without numba's C helper) and ``borrowed`` (an array without its reference count) are
what the compiled stages see instead of ``reshape`` and the arrays themselves: held here against numpy's
views (same numbers, writes reach the buffer) and against the reference counts of the arrays they view (a
view taken in compiled code and returned keeps its buffer alive; a borrowed one leaves no count behind).
"""

from __future__ import annotations

import sys

import numba as nb
import numpy as np
import pytest

from nf_pin.controllers.kernels.layout import borrowed, buffer_size, rows_view, stage_buffers


@nb.njit
def _views(B, n):
    X, Xs, K, U, tau = stage_buffers(B, n)
    K[1, 0] = -1.0  # written through the view
    return X, Xs, K, U, tau


@nb.njit
def _sum_borrowed(B, rows, cols):
    V = rows_view(borrowed(B)[:rows * cols], rows, cols)
    acc = 0.0
    for i in range(rows):
        for j in range(cols):
            acc += V[i, j] * (i + 1)
    V[0, 0] = 7.0
    return acc


@pytest.mark.parametrize("n, N", [(2, 1950), (7, 31), (1, 3)])
def test_the_stage_buffers_are_numpys_views(n, N):
    B = np.arange(buffer_size(n, N), dtype=float)
    X, Xs, K, U, tau = _views(B, n)
    assert nb.typeof(K).layout == "C" and nb.typeof(U).layout == "C"
    np.testing.assert_array_equal(X, B[:N])
    np.testing.assert_array_equal(Xs, B[N:2 * N])
    np.testing.assert_array_equal(U, B[6 * N:6 * N + 4 * n].reshape(4, n))
    np.testing.assert_array_equal(tau, B[6 * N + 4 * n:])
    assert B[2 * N + N] == -1.0 and K[1, 0] == -1.0
    np.testing.assert_array_equal(K, B[2 * N:6 * N].reshape(4, N))


def test_views_keep_their_buffer_and_borrowed_ones_leave_no_count():
    B = np.arange(60, dtype=float)
    base = sys.getrefcount(B)
    X, Xs, K, U, tau = _views(B, 2)
    assert sys.getrefcount(B) > base  # the returned views own a reference
    del X, Xs, K, U, tau
    assert sys.getrefcount(B) == base
    expect = float((B[:12].reshape(3, 4) * np.arange(1, 4)[:, None]).sum())
    for _ in range(3):
        assert _sum_borrowed(B, 3, 4) == expect
        B[0] = 0.0
    assert sys.getrefcount(B) == base
    assert _sum_borrowed(B, 3, 4) == expect and B[0] == 7.0  # the borrowed view wrote into B


def test_rows_view_refuses_what_it_cannot_view():
    @nb.njit
    def on_2d(A):
        return rows_view(A, 2, 2)

    with pytest.raises(nb.core.errors.TypingError):
        on_2d(np.zeros((2, 2)))
