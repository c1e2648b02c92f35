r"""The straightforward closed loop, as it was before Issue 6: the baseline of the benchmarks.

A faithful copy of nf-pin's original ``simulate`` loop (``nf_pin/simulation/simulator.py``) and
of the original numpy NF law (``nf_law``, ``firing_strengths`` and
``NFAdaptiveController.evaluate`` of ``nf_pin/controllers/nf_adaptive.py``), frozen here so the
speed-up the benchmarks report stays measured against the same code after the library is
optimised. Per RK4 stage: a ``Reference`` object, the controller's ``evaluate`` in plain numpy
(a dozen small temporaries), ``np.concatenate`` of the stage derivative, and ``pin.aba``.

Only what the benchmarks need is kept: no progress callback, no internals recording beyond the
library's, no divergence message formatting beyond the library's.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from nf_pin.controllers.base import Reference

__all__ = ["ReferenceNF", "simulate_reference"]

RATE_OFFSET = 0.5


def firing_strengths(z, centers, inv_widths):
    """Eqs. (9), (11), as the original ``nf_pin.controllers.nf_adaptive.firing_strengths``."""
    d = (z[None, :] - centers) * inv_widths
    logmu = -np.sum(d * d, axis=1)
    e = np.exp(logmu - np.max(logmu))
    return e / np.sum(e)


def nf_law(q, v, qd, vd, ad, xhat, W, W0, centers, inv_widths, r, r0, K, rates, sigma,
           premise_plant, premise_q_only, learn=1.0):
    """Eqs. (20)-(29), (37), as the original ``nf_pin.controllers.nf_adaptive.nf_law``."""
    n = q.shape[0]
    qh = xhat[:n]
    vh = xhat[n:]
    S0 = r * (qh - qd) + (vh - vd)                       # Eq. (21)
    hhat = r * (vh - vd) + r0 * S0 - ad                  # h-hat after Eq. (22)
    Se = r * (q - qh) + (v - vh)                         # Eq. (26)
    if premise_plant:
        zfull = np.concatenate((q, v))
    else:
        zfull = xhat
    z = zfull[:n] if premise_q_only else zfull
    theta = firing_strengths(z, centers, inv_widths)     # Eq. (9)
    Y = np.concatenate((np.outer(theta, hhat).ravel(), np.outer(theta, xhat).ravel(), theta))  # Eq. (28)
    uI = -(W @ Y)                                        # Eq. (24)
    u = uI - K * Se                                      # Eq. (25)
    eta = rates / (np.max(np.abs(Y)) + RATE_OFFSET)      # Eq. (37)
    W_dot = (learn * eta)[:, None] * (np.outer(Se, Y) + sigma * (W0 - W))  # Eq. (29)
    xhat_dot = np.concatenate((vh, -hhat))               # Eqs. (20), (23)
    return u, xhat_dot, W_dot


class ReferenceNF:
    """The original ``NFAdaptiveController.evaluate`` / ``internals`` over a controller's parameters."""

    def __init__(self, controller) -> None:
        self.c = controller
        self.name, self.neurons = controller.name, controller.neurons

    def initial_state(self, q0, v0, ref0):
        return self.c.initial_state(q0, v0, ref0)

    def split_state(self, z):
        two_n = 2 * self.c.n
        return z[..., :two_n], z[..., two_n:].reshape(z.shape[:-1] + (self.c.n, self.c.n_a))

    def evaluate(self, t, q, v, ref, z):
        c = self.c
        xhat, W = self.split_state(z)
        u, xhat_dot, W_dot = nf_law(q, v, ref.q, ref.v, ref.a, xhat, W, c.W0, c.centers, c.inv_widths,
                                    c.r, c.r0, c.K, c.rate_scale * c.rates, c.sigma,
                                    c.premise == "plant", c.premise_q_only, c._learn)
        return u, np.concatenate([xhat_dot, W_dot.ravel()])

    def internals(self, z):
        _, W = self.split_state(z)
        return {"weights_norm": float(np.linalg.norm(W)),
                "weights_change": float(np.linalg.norm(W - self.c.W_init))}


def simulate_reference(scenario, controller, *, dt=1e-3, duration=None, record_every=1,
                       position_bound=100.0, velocity_bound=1000.0):
    """The original RK4 loop. ``controller`` is any Controller (wrap an NF one in :class:`ReferenceNF`).

    Returns ``(t, q, v, tau, internals, steps, wall_s)``.
    """
    plant = scenario.plant
    n = plant.n
    T = float(scenario.duration if duration is None else duration)
    steps = int(round(T / dt))
    t_half = np.arange(2 * steps + 1) * (dt / 2)
    qd_all, vd_all, ad_all = scenario.trajectory.evaluate(t_half)
    if scenario.disturbance is not None:
        d_all = scenario.disturbance.at(t_half)
    else:
        d_all = np.zeros((t_half.size, n))
    model, data = plant.model, plant.data
    friction = plant.friction
    q0 = plant.check_vector(scenario.q0, "initial position q0")
    v0 = plant.check_vector(scenario.v0, "initial velocity v0")
    ref0 = Reference(qd_all[0], vd_all[0], ad_all[0])
    z0 = np.asarray(controller.initial_state(q0, v0, ref0), dtype=float)
    X = np.concatenate([q0, v0, z0])

    def f(k, Xs):
        q, v, z = Xs[:n], Xs[n:2 * n], Xs[2 * n:]
        ref = Reference(qd_all[k], vd_all[k], ad_all[k])
        u, dz = controller.evaluate(t_half[k], q, v, ref, z)
        tau = u + d_all[k]
        if friction is not None:
            tau = tau - plant.external_torque(q, v)
        a = pin.aba(model, data, q, v, tau)
        return np.concatenate([v, a, dz]), u

    n_rec = steps // record_every + 1
    rec_t = np.empty(n_rec)
    rec_x = np.empty((n_rec, 2 * n))
    rec_tau = np.empty((n_rec, n))
    internals = {}
    n_done = 0
    start = time.perf_counter()
    for i in range(steps):
        k = 2 * i
        k1, u = f(k, X)
        if i % record_every == 0:
            r = i // record_every
            rec_t[r] = t_half[k]
            rec_x[r] = X[:2 * n]
            rec_tau[r] = u
            for key, val in controller.internals(X[2 * n:]).items():
                internals.setdefault(key, []).append(val)
        k2, _ = f(k + 1, X + (dt / 2) * k1)
        k3, _ = f(k + 1, X + (dt / 2) * k2)
        k4, _ = f(k + 2, X + dt * k3)
        X = X + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        n_done = i + 1
        bad = _check_state(X, n, position_bound, velocity_bound)
        if bad or not np.all(np.isfinite(u)):
            break
    wall = time.perf_counter() - start
    used = (n_done - 1) // record_every + 1
    return (rec_t[:used], rec_x[:used, :n], rec_x[:used, n:], rec_tau[:used],
            {k: np.asarray(v[:used]) for k, v in internals.items()}, n_done, wall)


def _check_state(X, n, position_bound, velocity_bound):
    if not np.all(np.isfinite(X)):
        return "state became non-finite"
    qmax = float(np.max(np.abs(X[:n])))
    if qmax > position_bound:
        return "position bound"
    vmax = float(np.max(np.abs(X[n:2 * n])))
    if vmax > velocity_bound:
        return "velocity bound"
    return ""
