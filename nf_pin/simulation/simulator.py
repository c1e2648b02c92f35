"""The one closed-loop simulator: fixed-step RK4 over the arm and the controller's states.

The integrated state is ``X = (q, q', z)`` where ``z`` is the controller's own state (the NF
system's x-hat and weights, adaptive estimates, ...). At every RK4 stage the controller gives
the torque ``u`` and ``z'``; the arm's acceleration comes from Pinocchio's ABA on

    M(q) q'' + C(q, q') q' + G(q) + F(q, q') = u + d(t)

where ``d`` is the scenario's disturbance torque. The simulator stops as soon as the state is
non-finite or leaves the documented bounds, and says so (``diverged = True``).

One loop, on preallocated buffers, with the RK4 arithmetic of :mod:`nf_pin.simulation.integrator`
compiled (numba): per RK4 stage the stage state (``rk4_stage_state``), the controller, then
``pin.aba`` for ``q''``; per step one call combines the stages, checks the state
(``rk4_finish``) and writes the next step's first stage state. A stage evaluates the controller
one of two ways:

- when :meth:`Controller.kernel` returns a :class:`~nf_pin.controllers.base.Kernel` (NF, RBF-NN,
  PD, PD + gravity, computed torque, Slotine-Li), its compiled law, with the Pinocchio calls the
  law needs (gravity, RNEA, regressors) made from Python in between, as ABA is;
- otherwise :meth:`Controller.evaluate`, with views of the stage-state buffer as ``q``, ``q'``,
  ``z`` (valid during the call: copy them to keep them), and ``rk4_stage_end`` after it.

The compiled functions are called through their compiled entry points (:func:`_entry`), which
skips numba's per-call type dispatch. With ``control_period`` (sampled data) both ways hold the
torque and ``z'`` of the last sampling instant over the period.

Compilation (or loading from numba's cache) happens before the timed loop. The arithmetic is
that of the straightforward numpy loop (``benchmarks/reference_loop.py``): the same numbers to
floating-point noise (``tests/test_speed_reference.py``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numba as nb
import numpy as np
import pinocchio as pin

from nf_pin.controllers.base import Controller, Reference
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.exceptions import InvalidInputError
from nf_pin.limits import check_steps
from nf_pin.simulation.integrator import rk4_finish, rk4_stage_end, rk4_stage_state
from nf_pin.simulation.metrics import tracking_metrics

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
        Applied control torque ``u`` at the recorded times (disturbance not included; with a
        ``torque_limit``, the saturated torque the actuators applied).
    internals : dict of str -> (T,) array
        Controller internals (e.g. ``weights_norm``), recorded on the same grid.
    diverged : bool
    message : str
        Why the run stopped early (empty when it completed).
    steps : int
        RK4 steps taken.
    wall_s : float
        Wall-clock seconds spent in the integration loop alone.
    final_state : (N,) array or None
        The integrated state ``(q, q', z)`` where the run ended.
    controller_states : (T, nz) array or None
        The controller's state ``z`` at the recorded times, with ``simulate(record_controller_state=True)``.
    torque_limit : (n,) array or None
        The actuator limits the run was saturated at (``inf``: a joint without one), None: none.
    noise, noise_seed : float, int
        The measurement noise's standard deviation (0: none) and seed.
    effort_limits : (n,) array or None
        The plant's URDF effort limits (N m or N), for the effort check of
        :func:`~nf_pin.simulation.tracking_metrics` (``effort_limit_exceeded``).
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
    controller_states: np.ndarray | None = None
    torque_limit: np.ndarray | None = None
    noise: float = 0.0
    noise_seed: int = 0
    effort_limits: np.ndarray | None = None

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``q - q_d``, (T, n)."""
        return self.q - self.q_desired

    @property
    def q_d(self) -> np.ndarray:
        """The desired positions ``q_d(t)``, the paper's (and the README's) name of :attr:`q_desired`."""
        return self.q_desired

    @property
    def v_d(self) -> np.ndarray:
        """The desired velocities ``q_d'(t)``, the short name of :attr:`v_desired`."""
        return self.v_desired

    def __repr__(self) -> str:
        n = self.q.shape[1] if self.q.ndim == 2 else 0
        state = f"diverged at t = {float(self.t[-1]):.4g} s" if self.diverged and len(self.t) else "completed"
        return (f"SimulationResult({self.controller} on {self.arm}/{self.scenario}: {self.duration:g} s, "
                f"{len(self.t)} samples x {n} joints, {state})")

    def summary(self) -> str:
        """The run's figures and verdict in a few lines (:func:`~nf_pin.simulation.tracking_metrics`)."""
        return f"{self!r}\n{tracking_metrics(self).summary()}"

    def plot(self, path=None, **options):
        """The paper's layout of Figs. 2-4 for this run: a matplotlib Figure, or the PNG written to ``path``.

        A thin hook on :func:`nf_pin.visual.plots.plot_tracking_error` (``options``: ``title``,
        ``window``, ``onset``, ...), the one copy of the figure code.
        """
        # Lazy import: the visual layer sits above the simulator and loads matplotlib, a heavy
        # dependency that only a plot call needs (``import nf_pin`` stays free of it).
        from nf_pin.visual.plots import plot_tracking_error

        return plot_tracking_error(self, path, **options)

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
             control_period: float | None = None, record_controller_state: bool = False,
             torque_limit=None, noise: float | None = None, noise_seed: int = 0,
             allow_large: bool = False) -> SimulationResult:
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
        period), while the arm and the disturbance are integrated with RK4 at ``dt``; on the compiled
        path (:meth:`Controller.kernel`) as on the ``evaluate`` path, with the same numbers.
    record_controller_state : bool
        Also record the controller's state ``z`` (x-hat, weights, ...) on the recording grid, into
        :attr:`SimulationResult.controller_states` (the NF analyses along a run need it).

    torque_limit : (n,) array or None
        Actuator saturation (:mod:`nf_pin.simulation.plant` resolves ``"urdf"`` and the CLI's
        spellings): the torque given to ABA is ``clip(u, -limit, limit) + d - F``, and the recorded
        ``tau`` is the clipped ``u``. ``inf`` leaves a joint unlimited. None (default): no saturation.
    noise : float, optional
        Measurement noise: the controller sees ``q + w_q``, ``q' + w_v`` with ``w`` zero-mean
        Gaussian of this standard deviation (rad, rad/s), one draw per instant ``t = k dt/2`` of the
        RK4 grid (the stages at one instant see one measurement; with ``control_period`` the
        controller reads it at its sampling instants only), from
        ``numpy.random.default_rng(noise_seed)``. The plant (ABA, friction) and the recording see
        the true state; the controller's initial state is built from the true ``(q0, q'0)``.
    noise_seed : int
        Seed of the noise (same seed, same run).
    allow_large : bool
        Run more than :data:`nf_pin.limits.STEPS` RK4 steps (``duration / dt``; 1,000,000 by
        default, ``NF_PIN_MAX_STEPS`` raises it). Without it a longer run is refused with a
        one-line :class:`~nf_pin.exceptions.SizeLimitError` before anything is allocated.

    On both paths (compiled laws and ``evaluate``) saturation and noise are applied around the
    controller from Python, as friction and ABA are: the noise is added to the stage state the
    controller reads (and taken off before ABA), the torque clipped after it; the fast stage
    loops without these calls are used only when neither option is set.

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
    check_steps(T, dt, allow_large=allow_large)  # before the reference and record buffers are allocated
    steps = int(round(T / dt))
    hold = 0
    if control_period is not None:
        try:
            period = float(control_period)
        except (TypeError, ValueError):
            raise InvalidInputError(f"control_period must be a number of seconds, got {control_period!r}") from None
        hold = int(round(period / dt)) if np.isfinite(period) and period > 0 else 0
        if hold < 1 or abs(hold * dt - period) > 1e-9 * max(1.0, period):
            raise InvalidInputError(f"control_period must be a positive whole multiple of dt = {dt:g} s, "
                                    f"got {period:g}")
        if hold > steps:
            raise InvalidInputError(f"control_period {period:g} s is longer than the run ({T:g} s): the controller "
                                    "would act once; give a period at most the duration")

    lim = None
    if torque_limit is not None:
        try:
            lim = np.array(np.broadcast_to(np.asarray(torque_limit, dtype=float), (n,)))
        except (TypeError, ValueError):
            raise InvalidInputError(f"torque_limit must be one number > 0 or {n} (one per joint), "
                                    f"got {torque_limit!r}") from None
        if np.any(np.isnan(lim)) or np.any(lim <= 0):
            raise InvalidInputError(f"torque limits must be > 0 (inf: none), got {lim.tolist()}")
    sigma = 0.0 if noise is None else float(noise)
    if not np.isfinite(sigma) or sigma < 0:
        raise InvalidInputError(f"noise must be a standard deviation >= 0, got {noise!r}")
    noisy = sigma > 0
    realistic = noisy or lim is not None  # the stage loops with the plant options' calls
    if noisy:  # one draw of (w_q, w_v) per instant t = k dt/2 of the RK4 grid
        W = np.random.default_rng(int(noise_seed)).normal(0.0, sigma, size=(2 * steps + 1, 2 * n))
    else:
        W = np.zeros((1, 2 * n))
    limits = np.full(n, np.inf) if lim is None else lim
    saved = np.zeros(2 * n)

    # The reference at every RK4 stage time t0 + k dt/2, computed once, vectorized.
    t_half = np.arange(2 * steps + 1) * (dt / 2)
    qd_all, vd_all, ad_all = scenario.trajectory.evaluate(t_half)
    if scenario.disturbance is not None:
        d_all = scenario.disturbance.at(t_half)
    else:
        d_all = np.zeros((t_half.size, n))

    q0 = plant.check_vector(scenario.q0, "initial position q0")
    v0 = plant.check_vector(scenario.v0, "initial velocity v0")
    ref0 = Reference(qd_all[0], vd_all[0], ad_all[0])
    z0 = np.asarray(controller.initial_state(q0, v0, ref0), dtype=float)
    X0 = np.concatenate([q0, v0, z0])
    N = X0.size

    # Preallocated buffers, views of one flat array B (nf_pin.controllers.kernels.layout): X the
    # state at the start of the step, Xs the stage state (q, q' and z are views of it, handed to the
    # controller and to ABA as they are), K (4, N) the stage derivatives (q', q'', z'), U (4, n) the
    # stage torques, tau the torque given to ABA; R[k] = (q_d, q_d', q_d'', d) at half-step index k.
    B = np.zeros(buffer_size(n, N))
    X, Xs, K, U, tau = stage_buffers(B, n)
    X[:] = X0
    Xs[:] = X0
    R = np.ascontiguousarray(np.stack([qd_all, vd_all, ad_all, d_all], axis=1), dtype=float)
    qs, vs, zs = Xs[:n], Xs[n:2 * n], Xs[2 * n:]
    model, data, friction, aba = plant.model, plant.data, plant.friction, pin.aba
    pb, vb = float(position_bound), float(velocity_bound)
    a = np.zeros(n)
    n_rec = steps // record_every + 1
    rec_x = np.empty((n_rec, 2 * n))
    rec_tau = np.empty((n_rec, n))

    # the compiled functions, resolved (compiled, or loaded from numba's cache) before the timed loop
    state = _entry(_stage_state, 0, dt, B, a, n)
    finish = _entry(_finish, dt, B, a, n, pb, vb, rec_x, rec_tau, 0)
    if realistic:
        actuate = _entry(_actuate, 0, 0, B, R, limits, saved, n, noisy)
    if noisy:  # the stage state as the controller measures it, in one compiled call
        measured_state = _entry(_stage_state_measured, 0, dt, B, a, n, W, 0, saved)

    kernel = controller.kernel()
    step_fn: Callable[[int, np.ndarray], np.ndarray] | None = None  # the fast path's whole step
    held: list = []  # sampled-data mode: the (u, z') of the last sampling instant
    if kernel is not None:
        p = kernel.params if kernel.with_dt is None else kernel.with_dt(dt)
        prepare = None if kernel.prepare is None else _entry(kernel.prepare, 0, 0, B, R, p)
        dynamics = kernel.dynamics
        if prepare is not None:
            prepare(0, 0, B, R, p)
        no_dyn = None  # what a law without `dynamics` gets (None: nothing to unbox at each call)
        dyn0 = no_dyn if dynamics is None else dynamics(qs, vs)
        if kernel.law is not None:
            law = _entry(kernel.law, 0, 0, B, R, dyn0, p)
        else:  # a torque kernel: `dynamics` gives the torque itself (computed torque: one RNEA call)
            apply_torque = _entry(_apply_torque, 0, 0, B, dyn0, R, n)

            def law(s, k, B, R, u, p):
                apply_torque(s, k, B, u, R, n)
        if hold:
            stage_end = _entry(_stage_end, 0, 0, B, U[0].copy(), K[0, 2 * n:].copy(), R, n)

        if not hold and prepare is None and dynamics is None and friction is None and not realistic:
            def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
                """RK4 stage s at half-step k: stage state, the compiled law, then ABA; returns q''."""
                state(s, dt, B, a, n)
                law(s, k, B, R, no_dyn, p)
                return aba(model, data, qs, vs, tau)

            def fast_step(k: int, a: np.ndarray) -> np.ndarray:
                """The four stages of the step from half-step k in one Python call; the first stage's
                state is the one the previous ``finish`` (or the start of the run) wrote."""
                law(0, k, B, R, no_dyn, p)
                a = aba(model, data, qs, vs, tau)
                state(1, dt, B, a, n)
                law(1, k + 1, B, R, no_dyn, p)
                a = aba(model, data, qs, vs, tau)
                state(2, dt, B, a, n)
                law(2, k + 1, B, R, no_dyn, p)
                a = aba(model, data, qs, vs, tau)
                state(3, dt, B, a, n)
                law(3, k + 2, B, R, no_dyn, p)
                return aba(model, data, qs, vs, tau)

            step_fn = fast_step
        elif kernel.law is None and dynamics is not None and not hold and friction is None \
                and scenario.disturbance is None and not realistic:
            def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
                """RK4 stage s of a torque kernel without a disturbance: ABA gets the controller's torque as it is."""
                state(s, dt, B, a, n)
                if prepare is not None:
                    prepare(s, k, B, R, p)
                u = dynamics(qs, vs)
                if s == 0:  # U[0] is recorded and checked; the other stages' torques are not kept
                    U[0] = u
                return aba(model, data, qs, vs, u)
        else:
            def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
                """RK4 stage s at half-step k: stage state, the compiled law (or the held one), ABA."""
                if noisy:  # the controller reads the measured state (the true one is back before ABA)
                    measured_state(s, dt, B, a, n, W, k, saved)
                else:
                    state(s, dt, B, a, n)
                if hold and held and not (s == 0 and (k // 2) % hold == 0):
                    stage_end(s, k, B, held[0], held[1], R, n)
                else:
                    if prepare is not None:
                        prepare(s, k, B, R, p)
                    law(s, k, B, R, no_dyn if dynamics is None else dynamics(qs, vs), p)
                    if hold:
                        held[:] = [U[s].copy(), K[s, 2 * n:].copy()]
                if realistic:  # the true state back, the torque saturated
                    actuate(s, k, B, R, limits, saved, n, noisy)
                if friction is not None:
                    tau[:] = tau - plant.external_torque(qs, vs)
                return aba(model, data, qs, vs, tau)
    else:
        evaluate = controller.evaluate

        def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
            """RK4 stage s at half-step k through ``controller.evaluate``, then ABA; returns q''."""
            if noisy:  # the controller reads the measured state (the true one is back before ABA)
                measured_state(s, dt, B, a, n, W, k, saved)
            else:
                state(s, dt, B, a, n)
            if hold and held and not (s == 0 and (k // 2) % hold == 0):
                u, dz = held
            else:
                u, dz = evaluate(t_half[k], qs, vs, Reference(qd_all[k], vd_all[k], ad_all[k]), zs)
                if u.__class__ is not np.ndarray or dz.__class__ is not np.ndarray:
                    u, dz = np.asarray(u, dtype=float), np.asarray(dz, dtype=float)
                if hold:
                    held[:] = [u.copy(), dz.copy()]
            if not _stage_end(s, k, B, u, dz, R, n):
                raise InvalidInputError(f"controller {controller.name!r} returned u of shape {np.shape(u)} and z' "
                                        f"of shape {np.shape(dz)}; expected ({n},) and ({N - 2 * n},)")
            if realistic:  # the true state back, the torque saturated
                actuate(s, k, B, R, limits, saved, n, noisy)
            if friction is not None:
                tau[:] = tau - plant.external_torque(qs, vs)
            return aba(model, data, qs, vs, tau)

    if kernel is not None and kernel.internals is not None:
        rec_int = np.zeros((n_rec, len(kernel.internal_names)))
        ip = kernel.internal_params
        internals_fn = _entry(kernel.internals, X, n, rec_int[0], ip)
    else:
        internals_fn = None
    python_internals = kernel is None  # a kernel without internals records none
    python_values: dict[str, list] = {}
    rec_z = np.empty((n_rec, X.size - 2 * n)) if record_controller_state else None

    def record_internals(r: int) -> None:
        """Sample r of the controller's internals (and state), from the state at the start of the step."""
        if rec_z is not None:
            rec_z[r] = X[2 * n:]
        if internals_fn is not None:
            internals_fn(X, n, rec_int[r], ip)
        elif python_internals:
            for key, val in controller.internals(X[2 * n:].copy()).items():
                python_values.setdefault(key, []).append(val)

    def four_stages(k: int, a: np.ndarray) -> np.ndarray:
        """The four RK4 stages of the step from half-step k; returns the last stage's q''."""
        a = stage(0, k, a)
        a = stage(1, k + 1, a)
        a = stage(2, k + 1, a)
        return stage(3, k + 2, a)

    step = four_stages if step_fn is None else step_fn  # one Python call per step on the fast path

    diverged, message = False, ""
    n_done = 0
    every_progress = max(1, steps // 100)
    state(0, dt, B, a, n)  # stage 0's state of the first step (then ``finish`` writes it for the next)
    start = time.perf_counter()
    for i in range(steps):
        k = 2 * i
        a = step(k, a)
        n_done = i + 1
        r = -1
        if i % record_every == 0:  # sample r: the state at the start of the step, its first stage's torque
            r = i // record_every
            record_internals(r)
        if finish(dt, B, a, n, pb, vb, rec_x, rec_tau, r):  # X += dt/6 (k1 + 2 k2 + 2 k3 + k4), bounds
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
            r = steps // record_every
            rec_x[r], rec_tau[r] = X[:2 * n], U[0]
            record_internals(r)
            n_rec_used = steps // record_every + 1
        else:
            n_rec_used = (steps - 1) // record_every + 1
    else:
        n_rec_used = (n_done - 1) // record_every + 1
    if internals_fn is not None:
        names = kernel.internal_names if kernel is not None else ()
        internals = {key: rec_int[:n_rec_used, j].copy() for j, key in enumerate(names)}
    else:
        internals = {key: np.asarray(val[:n_rec_used], dtype=float) for key, val in python_values.items()}
    idx = 2 * record_every * np.arange(n_rec_used)
    return SimulationResult(
        t=t_half[idx], q=rec_x[:n_rec_used, :n].copy(), v=rec_x[:n_rec_used, n:].copy(),
        q_desired=qd_all[idx], v_desired=vd_all[idx], tau=rec_tau[:n_rec_used].copy(), internals=internals,
        diverged=diverged, message=message, steps=n_done, wall_s=wall, dt=dt, duration=T,
        controller=controller.name, scenario=scenario.name, arm=plant.name, neurons=controller.neurons,
        final_state=X.copy(), controller_states=None if rec_z is None else rec_z[:n_rec_used].copy(),
        torque_limit=None if lim is None else lim.copy(), noise=sigma, noise_seed=int(noise_seed),
        effort_limits=np.array(plant.effort_limits, dtype=float))


def _entry(dispatcher, *args):
    """The compiled specialisation of ``dispatcher`` for the types of ``args``, ready to call.

    Compiles it, or loads it from numba's cache, without running it, and returns its entry
    point: a call that skips numba's per-call type dispatch (about 0.5 us of the ~1 us a
    dispatcher call costs). Only call it with arguments of the same types (here: the
    simulator's own buffers, Python ints and floats).
    """
    sig = tuple(nb.typeof(x) for x in args)
    return dispatcher.compile(sig)


@nb.njit(cache=True)
def _stage_state(s, dt, B, a, n):
    """:func:`~nf_pin.simulation.integrator.rk4_stage_state` on the stage buffers ``B``."""
    X, Xs, K, _, _ = stage_buffers(B, n)
    rk4_stage_state(s, dt, X, K, a, Xs, n)


@nb.njit(cache=True)
def _stage_end(s, k, B, u, dz, R, n):
    """:func:`~nf_pin.simulation.integrator.rk4_stage_end` on the stage buffers ``B``."""
    _, _, K, U, tau = stage_buffers(B, n)
    return rk4_stage_end(s, k, K, u, dz, R, U, tau)


@nb.njit(cache=True)
def _apply_torque(s, k, B, u, R, n):
    """A torque kernel's torque ``u`` into stage ``s``: ``U[s] = u``, ``tau = u + R[k, 3]`` (the disturbance)."""
    _, _, _, U, tau = stage_buffers(B, n)
    for j in range(n):
        U[s, j] = u[j]
        tau[j] = u[j] + R[k, 3, j]


@nb.njit(cache=True)
def _stage_state_measured(s, dt, B, a, n, W, k, saved):
    """:func:`_stage_state`, then measurement noise: the stage's true ``(q, q')`` kept in ``saved``,
    ``W[k]`` added to what the controller reads (:func:`_actuate` puts the true state back)."""
    X, Xs, K, _, _ = stage_buffers(B, n)
    rk4_stage_state(s, dt, X, K, a, Xs, n)
    for j in range(2 * n):
        saved[j] = Xs[j]
        Xs[j] += W[k, j]


@nb.njit(cache=True)
def _actuate(s, k, B, R, limits, saved, n, restore):
    """After the controller: the true ``(q, q')`` back (``restore``), ``U[s] = clip(u, -limits, limits)``
    (actuator saturation; a nan stays nan for the divergence check), ``tau = U[s] + R[k, 3]``."""
    _, Xs, _, U, tau = stage_buffers(B, n)
    if restore:
        for j in range(2 * n):
            Xs[j] = saved[j]
    for j in range(n):
        u = U[s, j]
        if u > limits[j]:
            u = limits[j]
        elif u < -limits[j]:
            u = -limits[j]
        U[s, j] = u
        tau[j] = u + R[k, 3, j]


@nb.njit(cache=True)
def _finish(dt, B, a, n, position_bound, velocity_bound, rec_x, rec_tau, r):
    """Record sample ``r`` (unless ``r < 0``: ``(q, q')`` at the start of the step, the first stage's
    torque), then :func:`~nf_pin.simulation.integrator.rk4_finish`; True when the run must stop.
    Then the next step's first stage state, as :func:`_stage_state` at ``s = 0`` writes it."""
    X, Xs, K, U, _ = stage_buffers(B, n)
    if r >= 0:
        for j in range(2 * n):
            rec_x[r, j] = X[j]
        for j in range(n):
            rec_tau[r, j] = U[0, j]
    stop = rk4_finish(dt, X, K, a, U, position_bound, velocity_bound)
    rk4_stage_state(0, dt, X, K, a, Xs, n)
    return stop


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
