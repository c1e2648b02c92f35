"""The one closed-loop simulator: fixed-step RK4 over the arm and the controller's states.

The integrated state is ``X = (q, q', z)`` where ``z`` is the controller's own state (the NF
system's x-hat and weights, adaptive estimates, ...). At every RK4 stage the controller gives
the torque ``u`` and ``z'``; the arm's acceleration comes from Pinocchio's ABA on

    M(q) q'' + C(q, q') q' + G(q) + F(q, q') = u + d(t)

where ``d`` is the scenario's disturbance torque. The simulator stops as soon as the state is
non-finite or leaves the documented bounds, and says so (``diverged = True``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from nf_pin.controllers.base import Controller, Reference
from nf_pin.exceptions import InvalidInputError

__all__ = ["SimulationResult", "simulate", "POSITION_BOUND", "VELOCITY_BOUND"]

#: A run is declared diverged when any |q_j| exceeds this (rad or m) ...
POSITION_BOUND = 100.0
#: ... or any |q'_j| exceeds this (rad/s or m/s), or anything becomes non-finite.
VELOCITY_BOUND = 1000.0


@dataclass
class SimulationResult:
    """Time series of one closed-loop run.

    Attributes
    ----------
    t : (T,) array
        Recorded times (every ``record_every`` steps, t = 0 included).
    q, v : (T, n) arrays
        Joint positions and velocities.
    q_desired, v_desired : (T, n) arrays
    tau : (T, n) array
        Applied control torque ``u`` at the recorded times (disturbance not included).
    internals : dict of str -> (T,) array
        Controller internals (e.g. ``weights_norm``), recorded on the same grid.
    diverged : bool
    message : str
        Why the run stopped early (empty when it completed).
    steps : int
        RK4 steps taken.
    wall_s : float
        Wall-clock seconds spent in the integration loop alone.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_desired: np.ndarray
    v_desired: np.ndarray
    tau: np.ndarray
    internals: dict = field(default_factory=dict)
    diverged: bool = False
    message: str = ""
    steps: int = 0
    wall_s: float = 0.0
    dt: float = 1e-3
    duration: float = 0.0
    controller: str = ""
    scenario: str = ""
    arm: str = ""
    neurons: int | None = None
    final_state: np.ndarray | None = None

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``q - q_d``, (T, n)."""
        return self.q - self.q_desired

    def to_dict(self) -> dict:
        """JSON-ready dict of every series (lists) and the run's description."""
        return {
            "controller": self.controller, "scenario": self.scenario, "arm": self.arm,
            "dt": self.dt, "duration": self.duration, "steps": self.steps, "wall_s": self.wall_s,
            "diverged": self.diverged, "message": self.message, "neurons": self.neurons,
            "t": self.t.tolist(), "q": self.q.tolist(), "v": self.v.tolist(),
            "q_desired": self.q_desired.tolist(), "v_desired": self.v_desired.tolist(),
            "tau": self.tau.tolist(), "internals": {k: np.asarray(v).tolist() for k, v in self.internals.items()},
        }


def simulate(scenario, controller: Controller, *, dt: float = 1e-3, duration: float | None = None,
             record_every: int = 1, position_bound: float = POSITION_BOUND,
             velocity_bound: float = VELOCITY_BOUND, progress=None) -> SimulationResult:
    """Run ``controller`` on ``scenario`` with fixed-step RK4.

    Parameters
    ----------
    scenario : Scenario
        Arm (plant), trajectory, initial state, duration and disturbance.
    controller : Controller
    dt : float
        RK4 step (s), 1 ms by default.
    duration : float, optional
        Overrides ``scenario.duration``.
    record_every : int
        Record one sample every this many steps.
    position_bound, velocity_bound : float
        Divergence bounds on |q| and |q'|.
    progress : callable, optional
        Called as ``progress(fraction_done)`` about a hundred times along the run.

    Returns
    -------
    SimulationResult
        With ``diverged = True`` and a ``message`` if the run had to stop.
    """
    plant = scenario.plant
    n = plant.n
    T = float(scenario.duration if duration is None else duration)
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0:
        raise InvalidInputError(f"dt must be a positive number of seconds, got {dt}")
    if not np.isfinite(T) or T <= 0:
        raise InvalidInputError(f"duration must be a positive number of seconds, got {T}")
    if dt > T:
        raise InvalidInputError(f"dt = {dt} s is longer than the duration {T} s")
    record_every = int(record_every)
    if record_every < 1:
        raise InvalidInputError(f"record_every must be >= 1, got {record_every}")
    steps = int(round(T / dt))

    # The reference at every RK4 stage time t0 + k dt/2, computed once, vectorized.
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

    def f(k: int, Xs: np.ndarray):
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
    internals: dict[str, list] = {}
    diverged, message = False, ""
    n_done = 0
    every_progress = max(1, steps // 100)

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
            diverged = True
            message = (f"simulation diverged at t = {t_half[2 * n_done]:.4g} s "
                       f"({bad or 'non-finite control torque'}); stopped")
            break
        if progress is not None and n_done % every_progress == 0:
            progress(n_done / steps)
    wall = time.perf_counter() - start

    if not diverged:
        # record the final state too when it falls on the grid
        if steps % record_every == 0:
            r = steps // record_every
            _, u = f(2 * steps, X)
            rec_t[r], rec_x[r], rec_tau[r] = t_half[2 * steps], X[:2 * n], u
            for key, val in controller.internals(X[2 * n:]).items():
                internals.setdefault(key, []).append(val)
            n_rec_used = r + 1
        else:
            n_rec_used = (steps - 1) // record_every + 1
    else:
        n_rec_used = (n_done - 1) // record_every + 1
    idx = np.round(rec_t[:n_rec_used] / (dt / 2)).astype(int)
    return SimulationResult(
        t=rec_t[:n_rec_used].copy(), q=rec_x[:n_rec_used, :n].copy(), v=rec_x[:n_rec_used, n:].copy(),
        q_desired=qd_all[idx], v_desired=vd_all[idx], tau=rec_tau[:n_rec_used].copy(),
        internals={k: np.asarray(v[:n_rec_used], dtype=float) for k, v in internals.items()},
        diverged=diverged, message=message, steps=n_done, wall_s=wall, dt=dt, duration=T,
        controller=controller.name, scenario=scenario.name, arm=plant.name, neurons=controller.neurons,
        final_state=X.copy())


def _check_state(X: np.ndarray, n: int, position_bound: float, velocity_bound: float) -> str:
    if not np.all(np.isfinite(X)):
        return "state became non-finite"
    qmax = float(np.max(np.abs(X[:n])))
    if qmax > position_bound:
        return f"|q| = {qmax:.3g} exceeds the position bound {position_bound:g}"
    vmax = float(np.max(np.abs(X[n:2 * n])))
    if vmax > velocity_bound:
        return f"|q'| = {vmax:.3g} exceeds the velocity bound {velocity_bound:g}"
    return ""
