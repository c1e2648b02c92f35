r"""The one RK4 integrator: a readable numpy reference and the compiled stage arithmetic.

Classical fourth-order Runge-Kutta for ``x' = f(t, x)`` on a step ``h``:

.. math::
    k_1 = f(t, x), \quad k_2 = f(t + h/2, x + \tfrac h2 k_1), \quad
    k_3 = f(t + h/2, x + \tfrac h2 k_2), \quad k_4 = f(t + h, x + h k_3),

    x \leftarrow x + \tfrac h6 (k_1 + 2 k_2 + 2 k_3 + k_4).

Two forms of the same arithmetic (same association of sums and products):

- :func:`rk4_step` and :func:`integrate`: readable numpy, for any ``f`` (the T-S model's free
  runs in identification, tests);
- :func:`rk4_stage_state`, :func:`rk4_stage_end`, :func:`rk4_finish`:
  the same stages compiled (numba) on preallocated buffers, which the closed-loop simulator
  (:func:`nf_pin.simulation.simulate`) composes with a controller's law and Pinocchio's ABA.
  :func:`rk4_stage_state` is defined with those buffers (:mod:`nf_pin.controllers.kernels.layout`, imported
  here), below the controllers, so that a compiled law can form its own stage state
  (:attr:`~nf_pin.controllers.base.Kernel.stage_state`): one function for both callers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba as nb
import numpy as np

from nf_pin.controllers.kernels.layout import rk4_stage_state

__all__ = ["rk4_step", "integrate", "Integration", "rk4_stage_state", "rk4_stage_end", "rk4_finish"]


def rk4_step(f: Callable, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical RK4 step of ``x' = f(t, x)`` from ``(t, x)`` over ``dt``; returns the new ``x``."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


@dataclass
class Integration:
    """States of :func:`integrate` on the sample grid.

    Attributes
    ----------
    t : (T,) array
        The sample times reached (a prefix of ``t_grid``).
    x : (T, N) array
        The state at ``t``.
    stopped : bool
        ``stop`` returned a message: integration ended early.
    t_stop : float or None
        End time of the RK4 step after which ``stop`` fired.
    message : str
        What ``stop`` said (empty when the run completed).
    """

    t: np.ndarray
    x: np.ndarray
    stopped: bool = False
    t_stop: float | None = None
    message: str = ""

    def to_dict(self) -> dict:
        return {"t": self.t.tolist(), "x": self.x.tolist(), "stopped": self.stopped, "t_stop": self.t_stop,
                "message": self.message}


def integrate(f: Callable, x0, t_grid, *, substeps: int = 1, u=None,
              stop: Callable[[np.ndarray], str] | None = None) -> Integration:
    r"""RK4 over ``t_grid`` with ``substeps`` equal steps per sample interval.

    Parameters
    ----------
    f : callable
        ``f(t, x)`` (``u`` not given) or ``f(t, x, u_t)`` (``u`` given): the derivative ``x'``.
    x0 : (N,) array
        State at ``t_grid[0]``.
    t_grid : (T,) array
        Increasing sample times; the result holds the state at each of them.
    substeps : int
        RK4 steps per sample interval ``[t_k, t_{k+1}]`` (step ``h = (t_{k+1} - t_k) / substeps``).
    u : (T, m) array, optional
        An input sampled on ``t_grid``, linear between samples: at the fraction ``a`` of an
        interval ``f`` gets ``u_t = (1 - a) u_k + a u_{k+1}`` (``a`` = ``s / substeps``,
        ``(s + 1/2) / substeps``, ``(s + 1) / substeps`` for the stages of sub-step ``s``).
    stop : callable, optional
        ``stop(x)`` after every RK4 step: a non-empty string ends the integration (the message
        kept in the result), e.g. a divergence test.

    Returns
    -------
    Integration
    """
    t_grid = np.asarray(t_grid, dtype=float)
    x = np.array(x0, dtype=float)
    substeps = int(substeps)
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    if u is not None:
        u = np.asarray(u, dtype=float)
        if u.shape[0] != t_grid.shape[0]:
            raise ValueError(f"u has {u.shape[0]} samples, t_grid {t_grid.shape[0]}")
    xs = [x.copy()]
    for k in range(t_grid.size - 1):
        h = (t_grid[k + 1] - t_grid[k]) / substeps
        for s in range(substeps):
            t = t_grid[k] + s * h
            if u is None:
                x = rk4_step(f, t, x, h)
            else:
                a0, a1, a2 = s / substeps, (s + 0.5) / substeps, (s + 1) / substeps
                u0 = (1 - a0) * u[k] + a0 * u[k + 1]
                u1 = (1 - a1) * u[k] + a1 * u[k + 1]
                u2 = (1 - a2) * u[k] + a2 * u[k + 1]
                x = _rk4_step_input(f, t, x, h, u0, u1, u2)
            if stop is not None:
                message = stop(x)
                if message:
                    return Integration(t=t_grid[:k + 1].copy(), x=np.array(xs), stopped=True,
                                       t_stop=float(t_grid[k] + (s + 1) * h), message=message)
        xs.append(x.copy())
    return Integration(t=t_grid.copy(), x=np.array(xs))


def _rk4_step_input(f, t, x, dt, u0, u1, u2):
    """:func:`rk4_step` of ``f(t, x, u)`` with the input ``u0``, ``u1``, ``u2`` at ``t``, ``t + dt/2``, ``t + dt``."""
    k1 = f(t, x, u0)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1, u1)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2, u1)
    k4 = f(t + dt, x + dt * k3, u2)
    return x + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


# ---------------------------------------------------------------------------------------------
# the same stages compiled, on the simulator's buffers
# ---------------------------------------------------------------------------------------------
# The closed-loop state is X = (q, q', z) (N numbers, n joints); K (4, N) holds the stage
# derivatives k_1..k_4 = (q', q'', z'), Xs the stage state. Per stage the simulator calls
# rk4_stage_state, then the controller (its compiled law, or Controller.evaluate and
# rk4_stage_end), then Pinocchio's ABA for q''; per step rk4_finish.
#
# RK4 integrates the first nc entries of X. The last N - nc (a controller's discrete state, e.g.
# a memory updated once per step by its kernel's ``after_step``, Kernel.discrete) are held over
# the stages: neither combined nor copied, so X_s keeps them as the after-step update wrote them.
@nb.njit(cache=True)
def rk4_stage_end(s, k, K, u, dz, R, U, tau):
    r"""A controller's ``(u, z')`` into stage ``s``: ``K_s[2n:] = z'``, ``U_s = u``, ``\tau = u + R[k, 3]``.

    ``R[k, 3]`` is the disturbance torque ``d``. Returns False (and writes nothing) when ``u``
    or ``z'`` has the wrong length.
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
        tau[j] = u[j] + R[k, 3, j]
    return True


@nb.njit(cache=True)
def rk4_finish(dt, X, K, a, U, position_bound, velocity_bound, nc):
    r"""``X \leftarrow X + dt/6 (K_1 + 2 K_2 + 2 K_3 + K_4)`` (``a`` = ``q''`` of stage 4) on the first ``nc``
    entries (the rest held: a controller's discrete state).

    Returns True when the run must stop: ``X[:nc]`` non-finite, ``|q_j|`` above ``position_bound``,
    ``|q'_j|`` above ``velocity_bound`` or the torque of the first stage ``U[0]`` non-finite.
    """
    n = U.shape[1]
    N = nc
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
