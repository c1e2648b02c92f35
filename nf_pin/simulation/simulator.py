"""The one closed-loop simulator: fixed-step RK4 over the arm and the controller's states.

The integrated state is ``X = (q, q', z)`` where ``z`` is the controller's own state (the NF
system's x-hat and weights, adaptive estimates, ...). At every RK4 stage the controller gives
the torque ``u`` and ``z'``; the arm's acceleration comes from Pinocchio's ABA on

    M(q) q'' + C(q, q') q' + G(q) + F(q, q') = u + d(t)

where ``d`` is the scenario's disturbance torque. The simulator stops as soon as the state is
non-finite or leaves the documented bounds, and says so (``diverged = True``).

One loop, on preallocated buffers: per RK4 stage the controller, then ``pin.aba`` for ``q''``;
per step one compiled call (numba, :func:`nf_pin.controllers._kernels.rk4_finish`) combines
the stages and checks the state. A stage evaluates the controller one of two ways:

- a controller with a ``kernel()`` method (the NF controller) gives a compiled stage function
  (:class:`nf_pin.controllers._kernels.StageKernel`) that forms the stage state and writes the
  torque and ``z'`` into the buffers in one call;
- any other controller is called through :meth:`Controller.evaluate`, with views of the
  stage-state buffer as ``q``, ``q'``, ``z`` (valid during the call: copy them to keep them),
  and compiled bookkeeping around it (``rk4_stage_begin``, ``rk4_stage_end``).

Compilation (or loading from numba's cache) happens before the timed loop. The arithmetic is
that of the straightforward numpy loop (``benchmarks/reference_loop.py``): the same numbers to
floating-point noise (``tests/test_speed_reference.py``).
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
             velocity_bound: float = VELOCITY_BOUND, progress=None,
             control_period: float | None = None) -> SimulationResult:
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
    control_period : float, optional
        ``None`` (default): the controller is continuous-time, evaluated at every RK4 stage.
        Otherwise a sampled-data controller (the paper leaves its sampling open; Sec. 3.1 quotes
        Slotine's ``lambda <= 0.25 / delta``, i.e. delta ~ 0.02 s for r = 12): the controller is
        evaluated every ``control_period`` seconds (a whole multiple of ``dt``), its torque is held
        (zero-order hold) and its state advances with the held derivative (forward Euler over the
        period), while the arm and the disturbance are integrated with RK4 at ``dt``.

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
    hold = 0
    if control_period is not None:
        try:
            period = float(control_period)
        except (TypeError, ValueError):
            raise InvalidInputError(f"control_period must be a number of seconds, got {control_period!r}") from None
        hold = int(round(period / dt)) if np.isfinite(period) and period > 0 else 0
        if hold < 1 or abs(hold * dt - period) > 1e-9 * max(1.0, period):
            raise InvalidInputError(f"control_period must be a positive whole multiple of dt = {dt:g} s, got {period:g}")

    # The reference at every RK4 stage time t0 + k dt/2, computed once, vectorized.
    t_half = np.arange(2 * steps + 1) * (dt / 2)
    qd_all, vd_all, ad_all = scenario.trajectory.evaluate(t_half)
    if scenario.disturbance is not None:
        d_all = scenario.disturbance.at(t_half)
    else:
        d_all = np.zeros((t_half.size, n))

    from nf_pin.controllers._kernels import rk4_finish, rk4_stage_begin, rk4_stage_end  # numba: import on use

    q0 = plant.check_vector(scenario.q0, "initial position q0")
    v0 = plant.check_vector(scenario.v0, "initial velocity v0")
    ref0 = Reference(qd_all[0], vd_all[0], ad_all[0])
    z0 = np.asarray(controller.initial_state(q0, v0, ref0), dtype=float)
    X = np.concatenate([q0, v0, z0])
    N = X.size

    # Preallocated buffers: K (4, N) the stage derivatives (q', q'', z'), Xs the stage state (q, q'
    # and z are views of it, handed to the controller and to ABA as they are), U (4, n) the stage
    # torques, tau the torque given to ABA, R[k] = (q_d, q_d', q_d'', d) at half-step index k.
    K = np.zeros((4, N))
    Xs = np.empty(N)
    U = np.zeros((4, n))
    tau = np.zeros(n)
    R = np.ascontiguousarray(np.stack([qd_all, vd_all, ad_all, d_all], axis=1), dtype=float)
    qs, vs, zs = Xs[:n], Xs[n:2 * n], Xs[2 * n:]
    model, data, friction, aba = plant.model, plant.data, plant.friction, pin.aba
    pb, vb = float(position_bound), float(velocity_bound)

    make_kernel = getattr(controller, "kernel", None)
    # A sampled-data controller runs through evaluate (the compiled stages are continuous-time).
    kernel = make_kernel() if callable(make_kernel) and not hold else None
    if kernel is not None:
        kstage, params = kernel.stage, tuple(kernel.params)

        def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
            """RK4 stage s at half-step k: the controller's compiled stage, then ABA; returns q''."""
            kstage(s, k, dt, X, K, a, Xs, U, tau, R, *params)
            if friction is not None:
                tau[:] = tau - plant.external_torque(qs, vs)
            return aba(model, data, qs, vs, tau)
    else:
        evaluate = controller.evaluate
        held: list = []  # sampled-data mode: the (u, z') of the last sampling instant

        def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
            """RK4 stage s at half-step k through ``controller.evaluate``, then ABA; returns q''."""
            rk4_stage_begin(s, dt, X, K, a, Xs, n)
            if hold and held and not (s == 0 and (k // 2) % hold == 0):
                u, dz = held
            else:
                u, dz = evaluate(t_half[k], qs, vs, Reference(qd_all[k], vd_all[k], ad_all[k]), zs)
                if u.__class__ is not np.ndarray or dz.__class__ is not np.ndarray:
                    u, dz = np.asarray(u, dtype=float), np.asarray(dz, dtype=float)
                if hold:
                    held[:] = [u.copy(), dz.copy()]
            if not rk4_stage_end(s, K, u, dz, R[k, 3], U, tau):
                raise InvalidInputError(f"controller {controller.name!r} returned u of shape {np.shape(u)} and z' "
                                        f"of shape {np.shape(dz)}; expected ({n},) and ({N - 2 * n},)")
            if friction is not None:
                tau[:] = tau - plant.external_torque(qs, vs)
            return aba(model, data, qs, vs, tau)

    n_rec = steps // record_every + 1
    rec_t = np.empty(n_rec)
    rec_x = np.empty((n_rec, 2 * n))
    rec_tau = np.empty((n_rec, n))
    compiled_internals = kernel is not None and kernel.internals is not None
    if compiled_internals:
        internals_fn, internal_params = kernel.internals, tuple(kernel.internal_params)
        rec_int = np.empty((n_rec, len(kernel.internal_names)))
    internals: dict[str, list] = {}

    def record(r: int, k: int) -> None:
        """Sample r: the state at the start of the step and the torque of its first stage."""
        rec_t[r] = t_half[k]
        rec_x[r] = X[:2 * n]
        rec_tau[r] = U[0]
        if compiled_internals:
            internals_fn(X, rec_int[r], *internal_params)
        else:
            for key, val in controller.internals(X[2 * n:].copy()).items():
                internals.setdefault(key, []).append(val)

    # compile, or load from numba's cache, outside the timed loop (on scratch copies)
    a = np.zeros(n)
    rk4_stage_begin(0, dt, X.copy(), K.copy(), a, Xs.copy(), n)
    rk4_stage_end(0, K.copy(), U[0].copy(), np.zeros(N - 2 * n), R[0, 3], U.copy(), tau.copy())
    rk4_finish(dt, X.copy(), K.copy(), a, U.copy(), pb, vb)
    if kernel is not None:
        kstage(0, 0, dt, X.copy(), K.copy(), a, Xs.copy(), U.copy(), tau.copy(), R, *params)
    if compiled_internals:
        internals_fn(X, rec_int[0], *internal_params)

    diverged, message = False, ""
    n_done = 0
    every_progress = max(1, steps // 100)
    start = time.perf_counter()
    for i in range(steps):
        k = 2 * i
        a = stage(0, k, a)
        if i % record_every == 0:
            record(i // record_every, k)
        a = stage(1, k + 1, a)
        a = stage(2, k + 1, a)
        a = stage(3, k + 2, a)
        n_done = i + 1
        if rk4_finish(dt, X, K, a, U, pb, vb):  # X += dt/6 (k1 + 2 k2 + 2 k3 + k4), then the bounds
            diverged = True
            bad = _check_state(X, n, position_bound, velocity_bound)
            message = (f"simulation diverged at t = {t_half[2 * n_done]:.4g} s "
                       f"({bad or 'non-finite control torque'}); stopped")
            break
        if progress is not None and n_done % every_progress == 0:
            progress(n_done / steps)
    wall = time.perf_counter() - start

    if not diverged:
        # record the final state too when it falls on the grid
        if steps % record_every == 0:
            stage(0, 2 * steps, a)
            record(steps // record_every, 2 * steps)
            n_rec_used = steps // record_every + 1
        else:
            n_rec_used = (steps - 1) // record_every + 1
    else:
        n_rec_used = (n_done - 1) // record_every + 1
    if compiled_internals:
        internals = {key: rec_int[:n_rec_used, j].copy() for j, key in enumerate(kernel.internal_names)}
    else:
        internals = {key: np.asarray(val[:n_rec_used], dtype=float) for key, val in internals.items()}
    idx = np.round(rec_t[:n_rec_used] / (dt / 2)).astype(int)
    return SimulationResult(
        t=rec_t[:n_rec_used].copy(), q=rec_x[:n_rec_used, :n].copy(), v=rec_x[:n_rec_used, n:].copy(),
        q_desired=qd_all[idx], v_desired=vd_all[idx], tau=rec_tau[:n_rec_used].copy(), internals=internals,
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
