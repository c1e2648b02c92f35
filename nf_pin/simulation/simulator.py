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
(``rk4_finish``) and writes the next step's first stage state. A stage is built from two parts:

- the controller's (:func:`_controller_stage`), one of three kinds: the compiled law that
  :meth:`Controller.kernel` returns (a :class:`~nf_pin.controllers.base.Kernel`: NF, RBF-NN, PD,
  PD + gravity, Slotine-Li), with the Pinocchio calls the law needs (gravity, RNEA, regressors)
  made from Python in between, as ABA is; a torque kernel (computed torque: the torque is one
  RNEA call); or :meth:`Controller.evaluate`, with views of the stage-state buffer as ``q``,
  ``q'``, ``z`` (valid during the call: copy them to keep them);
- the plant's (:func:`_plant_stage`): measurement noise, sampled control (zero-order hold),
  actuator saturation and friction, written once around whichever controller part. A run with
  none of them uses a stage without these calls (and, for a compiled law without Pinocchio calls,
  the four stages of a step in one Python call: :func:`_law_step`).

A compiled law may keep a *discrete* state: the last ``Kernel.discrete`` entries of ``z``, which RK4
neither combines nor copies (``rk4_stage_state`` and ``rk4_finish`` integrate ``X[:nc]``), so that the
stages read them held over the step; the kernel's ``after_step`` advances them once per step, after
``finish`` (the NF composite law's memory, by the exact exponential of its forgetting). Controllers
without one integrate their whole state.

The reference ``(q_d, q_d', q_d'', d)`` the stages read, and the measurement noise, are
evaluated in windows of :data:`WINDOW_STEPS` steps (:class:`_ReferenceWindow`), so that memory
does not grow with the run's length where nothing is recorded; a law that reads the time from the
half-step index (``Kernel.with_dt`` with ``reads_time``) gets the whole run's table.

The options of a run are one :class:`~nf_pin.simulation.RunOptions`. The compiled functions are
called through their compiled entry points (:func:`_entry`), which skips numba's per-call type
dispatch; compilation (or loading from numba's cache) happens before the timed loop. The
arithmetic is that of the straightforward numpy loop (``benchmarks/reference_loop.py``): the same
numbers to floating-point noise (``tests/test_speed_reference.py``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numba as nb
import numpy as np
import pinocchio as pin

from nf_pin.checks import number
from nf_pin.controllers.base import Controller, Reference
from nf_pin.controllers.kernels.layout import borrowed, buffer_size, stage_buffers
from nf_pin.exceptions import InvalidInputError
from nf_pin.limits import check_steps
from nf_pin.simulation.integrator import rk4_finish, rk4_stage_end, rk4_stage_state
from nf_pin.simulation.metrics import tracking_metrics
from nf_pin.simulation.run_options import POSITION_BOUND, VELOCITY_BOUND, RunOptions

__all__ = ["SimulationResult", "simulate", "RunOptions", "POSITION_BOUND", "VELOCITY_BOUND"]


@dataclass
class SimulationResult:
    """Time series of one closed-loop run (:func:`nf_pin.visual.plot_tracking_error` draws it).

    Attributes
    ----------
    t : (T,) array
        Recorded times (every ``record_every`` steps, t = 0 included).
    q, v : (T, n) arrays
        Joint positions and velocities.
    q_desired, v_desired : (T, n) arrays
        Desired joint positions and velocities of the trajectory at the recorded times.
    tau : (T, n) array
        Applied control torque ``u`` at the recorded times (disturbance not included; with a
        ``torque_limit``, the saturated torque the actuators applied).
    internals : dict of str -> (T,) array
        Controller internals (e.g. ``weights_norm``), recorded on the same grid, with
        ``simulate(record_internals=True)`` (empty otherwise).
    diverged : bool
        True when the run had to stop early.
    message : str
        Why the run stopped early (empty when it completed).
    steps : int
        RK4 steps taken.
    wall_s : float
        Wall-clock seconds spent in the integration loop alone.
    dt : float
        The RK4 step (s).
    duration : float
        The run's length (s).
    controller, scenario, arm : str
        Names of the controller, the scenario and the arm of the run.
    neurons : int or None
        The number of neurons of a neural controller, None for the others.
    final_state : (N,) array or None
        The integrated state ``(q, q', z)`` where the run ended.
    final_internals : dict of str -> float
        The controller's internals at ``final_state`` (every run; for a diverged run the state that left the
        bounds, which may be non-finite).
    controller_states : (T, nz) array or None
        The controller's state ``z`` at the recorded times, with ``simulate(record_controller_state=True)``
        (None otherwise: nothing of ``z`` is kept).
    torque_limit : (n,) array or None
        The actuator limits the run was saturated at (``inf``: a joint without one), None: none.
    noise, noise_seed : float, int
        The measurement noise's standard deviation (0: none) and seed.
    effort_limits : (n,) array or None
        The plant's URDF effort limits (N m or N), for the effort check of
        :func:`~nf_pin.simulation.tracking_metrics` (``effort_limit_exceeded``).
    refined_from : dict or None
        None, or the first run at the asked step that diverged, after which this run was integrated
        at ``dt`` = that step / :attr:`RunOptions.refine`: ``{"dt": s, "t_diverged": s, "message": str}``.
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
    final_internals: dict = field(default_factory=dict)
    controller_states: np.ndarray | None = None
    torque_limit: np.ndarray | None = None
    noise: float = 0.0
    noise_seed: int = 0
    effort_limits: np.ndarray | None = None
    refined_from: dict | None = None

    @property
    def refinement(self) -> str:
        """One line on a run integrated again at a smaller step after a divergence (empty otherwise)."""
        if self.refined_from is None:
            return ""
        first = self.refined_from
        if self.diverged:  # at the smaller step too: the loop's divergence, not the integrator's
            return (f"RK4 at dt = {first['dt']:g} s diverged at t = {first['t_diverged']:.4g} s; integrated again at "
                    f"dt = {self.dt:g} s, it diverges there too")
        return (f"RK4 at dt = {first['dt']:g} s diverged at t = {first['t_diverged']:.4g} s (outside its stability "
                f"region for this closed loop); integrated again at dt = {self.dt:g} s")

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
        """The run's figures and verdict in a few lines (:func:`~nf_pin.simulation.tracking_metrics`).

        Returns
        -------
        str
            The run's one-line description, then the metrics' summary.
        """
        return f"{self!r}\n{tracking_metrics(self).summary()}"

    def to_dict(self) -> dict:
        """JSON-ready dict of every series (lists) and the run's description.

        Returns
        -------
        dict
            The names, step, duration, step count, wall time, divergence flag and message, and the
            series ``t``, ``q``, ``v``, ``q_desired``, ``v_desired``, ``tau`` and ``internals`` as
            lists, and ``final_internals``.
        """
        return {
            "controller": self.controller, "scenario": self.scenario, "arm": self.arm,
            "dt": self.dt, "duration": self.duration, "steps": self.steps, "wall_s": self.wall_s,
            "diverged": self.diverged, "message": self.message, "neurons": self.neurons,
            "refined_from": self.refined_from,
            "t": self.t.tolist(), "q": self.q.tolist(), "v": self.v.tolist(),
            "q_desired": self.q_desired.tolist(), "v_desired": self.v_desired.tolist(),
            "tau": self.tau.tolist(), "internals": {k: np.asarray(v).tolist() for k, v in self.internals.items()},
            "final_internals": {k: float(v) for k, v in self.final_internals.items()},
        }


def simulate(scenario, controller: Controller, options: RunOptions | None = None, *, progress=None,
             **run_options) -> SimulationResult:
    """Run ``controller`` on ``scenario`` with fixed-step RK4.

    The plant options (measurement noise, sampled control, saturation, friction) are applied
    around the controller in one stage whatever the controller's kind (module docstring): the
    noise is added to the stage state the controller reads and taken off before ABA, the torque
    is clipped after it, friction enters with the torque.

    Parameters
    ----------
    scenario : Scenario
        Arm (plant), trajectory, initial state, duration and disturbance.
    controller : Controller
        The controller closing the loop (its kernel or its ``evaluate``).
    options : RunOptions, optional
        The run's options (step, length, recording, bounds, sampled control, saturation, noise);
        the defaults when omitted.
    progress : callable, optional
        Called as ``progress(fraction_done)`` about a hundred times along the run.
    **run_options
        Fields of :class:`RunOptions` by name (``dt=2e-3, record_every=10, noise=1e-3, ...``),
        replacing those of ``options``; each is checked by its rule (one-line
        :class:`~nf_pin.exceptions.InvalidInputError`). More than :data:`nf_pin.limits.STEPS` RK4
        steps are refused before anything is allocated unless ``allow_large``.

    Returns
    -------
    SimulationResult
        With ``diverged = True`` and a ``message`` if the run had to stop. A run that diverged at
        ``dt`` is integrated again at ``dt / refine`` (:class:`RunOptions`), and that run is returned
        with :attr:`~SimulationResult.refined_from` set, diverged or not.

    Raises
    ------
    InvalidInputError
        A bad run option, a step longer than the duration or than the controller's largest stable
        step (:meth:`~nf_pin.controllers.base.Controller.check_step`), a control period longer than
        the run, too many steps, or an initial state of the wrong size.
    """
    opts = RunOptions.of(options, **run_options)
    result = _simulate(scenario, controller, opts, progress)
    if not result.diverged or opts.refine == 1:
        return result
    # RK4 left its stability region, or the loop diverges: the same run at dt / refine tells which
    fine_dt = opts.dt / opts.refine
    try:
        check_steps(result.duration, fine_dt, allow_large=opts.allow_large)
    except InvalidInputError as exc:
        result.message += f"; not integrated again at dt = {fine_dt:g} s ({exc})"
        return result
    fine = dataclasses.replace(opts, dt=fine_dt, record_every=opts.record_every * opts.refine, refine=1)
    second = _simulate(scenario, controller, fine, progress)
    second.refined_from = {"dt": opts.dt, "t_diverged": float(result.steps * opts.dt), "message": result.message}
    second.wall_s += result.wall_s
    return second


def _simulate(scenario, controller: Controller, opts: RunOptions, progress) -> SimulationResult:
    """One fixed-step RK4 run of :func:`simulate` at ``opts.dt`` (no second run)."""
    plant = scenario.plant
    n = plant.n
    dt = opts.dt
    T = number(scenario.duration if opts.duration is None else opts.duration, "duration (a number of seconds)",
               minimum=0.0, strict=True, unit="s")
    if dt > T:
        raise InvalidInputError(f"dt = {dt} s is longer than the duration {T} s")
    check_steps(T, dt, allow_large=opts.allow_large)  # before the reference and record buffers are allocated
    controller.check_step(dt)  # a step outside RK4's stability region for the controller's own fastest mode
    controller.check_duration(T)  # a run longer than what the controller's build fitted its task terms over
    steps = int(round(T / dt))
    record_every = opts.record_every
    hold = opts.hold
    lim = opts.torque_limits(n)
    controller.set_actuator_limits(lim)  # a law that filters its own torque filters the applied one
    if hold > steps:
        raise InvalidInputError(f"control_period {hold * dt:g} s is longer than the run ({T:g} s): the controller "
                                "would act once; give a period at most the duration")

    q0 = plant.check_vector(scenario.q0, "initial position q0")
    v0 = plant.check_vector(scenario.v0, "initial velocity v0")
    qd0, vd0, ad0 = scenario.trajectory.evaluate(np.zeros(1))
    z0 = np.asarray(controller.initial_state(q0, v0, Reference(qd0[0], vd0[0], ad0[0])), dtype=float)
    X0 = np.concatenate([q0, v0, z0])
    N = X0.size

    # Preallocated buffers, views of one flat array B (nf_pin.controllers.kernels.layout): X the
    # state at the start of the step, Xs the stage state (q, q' and z are views of it, handed to the
    # controller and to ABA as they are), K (4, N) the stage derivatives (q', q'', z'), U (4, n) the
    # stage torques, tau the torque given to ABA; R[k] = (q_d, q_d', q_d'', d) at half-step index
    # k0 + k of the reference window (_ReferenceWindow).
    B = np.zeros(buffer_size(n, N))
    X, Xs, _, U, _ = stage_buffers(B, n)
    X[:] = X0
    Xs[:] = X0
    aba, model, data = _forward_dynamics(plant)
    a = np.zeros(n)
    n_rec = steps // record_every + 1
    rec_x = np.empty((n_rec, 2 * n))
    rec_tau = np.empty((n_rec, n))

    # the compiled functions, resolved (compiled, or loaded from numba's cache) before the timed loop
    kernel = controller.kernel()
    decode = None
    if kernel is not None and kernel.encode is not None:  # a law that runs its state in other coordinates
        X[2 * n:] = kernel.encode(X[2 * n:])
        Xs[:] = X
        decode = kernel.decode
    # RK4 integrates X[:nc]; a compiled law's discrete state (Kernel.discrete), the rest, is held over the
    # stages and advanced once per step by its after_step
    nc = N - (kernel.discrete if kernel is not None else 0)
    state = _entry(_stage_state, 0, dt, B, a, n, nc)
    finish = _entry(_finish, dt, B, a, n, nc, opts.position_bound, opts.velocity_bound, rec_x, rec_tau, 0)
    # a law that reads the time k dt / 2 (Kernel.with_dt) gets the whole run's table, any other a window
    reads_time = kernel is not None and kernel.with_dt is not None and kernel.reads_time
    window = steps if reads_time else _window_steps(steps, hold)
    ref = _ReferenceWindow(scenario, dt, n, steps, window, opts.noise, opts.noise_seed)
    R, t_half = ref.R, ref.t
    control = _controller_stage(controller, kernel, dt, B, R, t_half, n, N)

    step, stage = _stages(control, kernel, scenario, opts, ref, B, n, nc, aba, model, data, state)
    after = control.after
    recording = _recording(controller, kernel, X, n, n_rec, opts.record_controller_state, opts.record_internals,
                           decode)
    record = recording.record  # None: nothing of z recorded on the grid

    diverged, message = False, ""
    n_done = 0
    every_progress = max(1, steps // 100)
    position_bound, velocity_bound, params = opts.position_bound, opts.velocity_bound, control.params  # locals:
    # the loop reads them every step
    state(0, dt, B, a, n, nc)  # stage 0's state of the first step (then ``finish`` writes it for the next)
    i0 = 0  # the step the reference window starts at
    start = time.perf_counter()
    for i0 in range(0, steps, window):
        if i0:
            ref.fill(2 * i0)
        k = 0  # half-step index in the window
        for i in range(i0, min(i0 + window, steps)):
            a = step(k, a)
            k += 2
            n_done = i + 1
            r = -1
            if i % record_every == 0:  # sample r: the state at the start of the step, its first stage's torque
                r = i // record_every
                if record is not None:
                    record(r)
            if finish(dt, B, a, n, nc, position_bound, velocity_bound, rec_x, rec_tau, r):
                diverged = True  # X += dt/6 (k1 + 2 k2 + 2 k3 + k4) left the bounds
                bad = _check_state(X, n, opts.position_bound, opts.velocity_bound)
                message = (f"simulation diverged at t = {2 * n_done * (dt / 2):.4g} s "
                           f"({bad or 'non-finite control torque'}); stopped")
                break
            if after is not None:  # the controller's discrete state, once per step (Kernel.after_step)
                after(k, B, R, params)
            if progress is not None and n_done % every_progress == 0:
                progress(n_done / steps)
        if diverged:
            break
    wall = time.perf_counter() - start

    if not diverged:
        # record the final state too when it falls on the grid
        if steps % record_every == 0:
            stage(0, 2 * (steps - i0), a)
            r = steps // record_every
            rec_x[r], rec_tau[r] = X[:2 * n], U[0]
            if record is not None:
                record(r)
            n_rec_used = steps // record_every + 1
        else:
            n_rec_used = (steps - 1) // record_every + 1
    else:
        n_rec_used = (n_done - 1) // record_every + 1
    t_rec, qd_rec, vd_rec = _desired(scenario, 2 * record_every * np.arange(n_rec_used), dt, n)
    return SimulationResult(
        t=t_rec, q=rec_x[:n_rec_used, :n].copy(), v=rec_x[:n_rec_used, n:].copy(),
        q_desired=qd_rec, v_desired=vd_rec, tau=rec_tau[:n_rec_used].copy(),
        internals=recording.internals(n_rec_used), final_internals=recording.final(), diverged=diverged,
        message=message, steps=n_done, wall_s=wall,
        dt=dt, duration=T, controller=controller.name, scenario=scenario.name, arm=plant.name,
        neurons=controller.neurons, final_state=_decoded(X, n, decode), controller_states=recording.states(n_rec_used),
        torque_limit=None if lim is None else lim.copy(), noise=opts.noise, noise_seed=opts.noise_seed,
        effort_limits=np.array(plant.effort_limits, dtype=float))


#: Half-steps of the trajectory evaluated in one vectorised call (bounds its temporaries).
_EVALUATE_ROWS = 8192
#: RK4 steps of the reference window (a whole multiple of the control period's steps).
WINDOW_STEPS = 4096


def _fill_reference(scenario, k0: int, dt: float, R: np.ndarray, t: np.ndarray) -> None:
    """``t[k] = (k0 + k) dt / 2`` and ``R[k] = (q_d, q_d', q_d'', d)`` at it, for the rows of ``t``,
    evaluated ``_EVALUATE_ROWS`` at a time (the trajectory's and the disturbance's arithmetic is per
    time: the same numbers as one call on all the times, with temporaries of bounded size)."""
    for a in range(0, t.size, _EVALUATE_ROWS):
        b = min(a + _EVALUATE_ROWS, t.size)
        tt = np.arange(k0 + a, k0 + b) * (dt / 2)
        t[a:b] = tt
        R[a:b, 0], R[a:b, 1], R[a:b, 2] = scenario.trajectory.evaluate(tt)
        R[a:b, 3] = scenario.disturbance.at(tt) if scenario.disturbance is not None else 0.0


def _desired(scenario, half_steps: np.ndarray, dt: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, q_d, q_d')`` at the half-step indices ``half_steps`` (the recorded samples)."""
    t = half_steps * (dt / 2)
    qd, vd = np.empty((t.size, n)), np.empty((t.size, n))
    for a in range(0, t.size, _EVALUATE_ROWS):
        b = min(a + _EVALUATE_ROWS, t.size)
        qd[a:b], vd[a:b], _ = scenario.trajectory.evaluate(t[a:b])
    return t, qd, vd


def _window_steps(steps: int, hold: int) -> int:
    """Steps per reference window: :data:`WINDOW_STEPS`, rounded up to a whole number of control periods."""
    per = max(hold, 1)
    return min(steps, -(-WINDOW_STEPS // per) * per)


class _ReferenceWindow:
    """The reference table the stages read, ``window`` RK4 steps of it at a time.

    ``R[k] = (q_d, q_d', q_d'', d)`` and ``t[k]`` at the half-step ``k0 + k`` for
    ``k = 0 .. 2 window`` (the layout of the controllers' ``R``, :class:`~nf_pin.controllers.base.Kernel`),
    and with measurement noise ``W[k]``, the noise of that instant. :meth:`fill` moves the window
    on by ``window`` steps: consecutive windows share their boundary row, and the noise is drawn in
    order from one generator, so the run sees the numbers of one table of the whole run (one
    ``normal(size=(2 steps + 1, 2n))`` draw) while its memory does not grow with the run's length.
    """

    def __init__(self, scenario, dt: float, n: int, steps: int, window: int, noise: float, seed: int) -> None:
        self.scenario, self.dt, self.n, self.last = scenario, dt, n, 2 * steps
        rows = 2 * window + 1
        self.R = np.zeros((rows, 4, n))
        self.t = np.zeros(rows)
        self.noise = noise
        self.rng = np.random.default_rng(seed) if noise > 0 else None
        self.W = np.zeros((rows if noise > 0 else 1, 2 * n))
        self.k0 = -1
        self.fill(0)

    def fill(self, k0: int) -> None:
        """The window from half-step ``k0`` (0, or the previous window's last row)."""
        rows = min(self.R.shape[0], self.last + 1 - k0)
        _fill_reference(self.scenario, k0, self.dt, self.R[:rows], self.t[:rows])
        if self.rng is not None:
            first = 0
            if self.k0 >= 0:  # the boundary instant keeps its draw
                self.W[0] = self.W[k0 - self.k0]
                first = 1
            self.W[first:rows] = self.rng.normal(0.0, self.noise, size=(rows - first, 2 * self.n))
        self.k0 = k0


def _forward_dynamics(plant):
    """``(aba, model, data)`` with ``aba(model, data, q, q', tau) -> q''`` for ``plant``: Pinocchio's
    ABA on an arm; on any other plant (a model standing in for the arm) its ``forward_dynamics``."""
    if isinstance(getattr(plant, "model", None), pin.Model):
        return pin.aba, plant.model, plant.data
    forward = plant.forward_dynamics
    return (lambda _model, _data, q, v, tau: forward(q, v, tau)), None, None


class _Control(NamedTuple):
    """The controller's part of an RK4 stage: ``call(s, k)`` writes ``U[s]``, ``z'`` into ``K[s, 2n:]``
    and ``tau = U[s] + d`` from the stage state; a compiled law's ``params`` and ``prepare``."""

    call: Callable[[int, int], None]
    params: Any = None
    prepare: Any = None
    after: Any = None


def _controller_stage(controller: Controller, kernel, dt: float, B, R, t_half, n: int, N: int):
    """``control(s, k)`` for ``controller`` (see :class:`_Control`), whatever its kind:

    - a compiled law (:class:`~nf_pin.controllers.base.Kernel` with ``law``): ``prepare`` (if any),
      the Pinocchio calls of ``dynamics`` (if any), then the law;
    - a torque kernel (``law = None``): ``dynamics`` is the torque, applied with the disturbance;
    - no kernel: :meth:`Controller.evaluate` on views of the stage state (valid during the call),
      its ``(u, z')`` written by ``rk4_stage_end`` after a shape check.
    """
    _, Xs, _, _, _ = stage_buffers(B, n)
    qs, vs, zs = Xs[:n], Xs[n:2 * n], Xs[2 * n:]
    if kernel is None:
        evaluate = controller.evaluate
        Rq, Rv, Ra = R[:, 0], R[:, 1], R[:, 2]  # (rows, n) views: one index per call

        def control(s: int, k: int) -> None:
            u, dz = evaluate(t_half[k], qs, vs, Reference(Rq[k], Rv[k], Ra[k]), zs)
            if u.__class__ is not np.ndarray or dz.__class__ is not np.ndarray:
                u, dz = np.asarray(u, dtype=float), np.asarray(dz, dtype=float)
            if not _stage_end(s, k, B, u, dz, R, n):
                raise InvalidInputError(f"controller {controller.name!r} returned u of shape {np.shape(u)} and z' "
                                        f"of shape {np.shape(dz)}; expected ({n},) and ({N - 2 * n},)")
        return _Control(control)

    p = kernel.params if kernel.with_dt is None else kernel.with_dt(dt)
    prepare = None if kernel.prepare is None else _entry(kernel.prepare, 0, 0, B, R, p)
    dynamics = kernel.dynamics
    if prepare is not None:
        prepare(0, 0, B, R, p)
    dyn0 = None if dynamics is None else dynamics(qs, vs)  # None: nothing to unbox at each call
    after = None if kernel.after_step is None else _entry(kernel.after_step, 0, B, R, p)
    if kernel.law is None:  # a torque kernel: `dynamics` gives the torque itself (computed torque: one RNEA call)
        apply_torque = _entry(_apply_torque, 0, 0, B, dyn0, R, n)

        def control(s: int, k: int) -> None:
            if prepare is not None:
                prepare(s, k, B, R, p)
            apply_torque(s, k, B, dynamics(qs, vs), R, n)
        return _Control(control, p, prepare, after)

    if kernel.stage_state:  # the stage state is the caller's here (the plant options' stage): an empty q''
        dyn0 = _NO_ACCELERATION
    law = _entry(kernel.law, 0, 0, B, R, dyn0, p)
    if prepare is None and dynamics is None:
        def control(s: int, k: int) -> None:
            law(s, k, B, R, dyn0, p)
    elif prepare is None:
        def control(s: int, k: int) -> None:
            law(s, k, B, R, dynamics(qs, vs), p)
    else:
        def control(s: int, k: int) -> None:
            prepare(s, k, B, R, p)
            law(s, k, B, R, None if dynamics is None else dynamics(qs, vs), p)
    return _Control(control, p, prepare, after)


def _stages(control: _Control, kernel, scenario, opts: RunOptions, ref: _ReferenceWindow, B, n: int, nc: int, aba,
            model, data, state):
    """``(step, stage)``: the step from half-step k, ``step(k, a) -> q''`` of its last stage, and one
    stage, ``stage(s, k, a) -> q''``, for this controller and plant:

    - with a plant option (noise, sampled control, saturation, friction): :func:`_plant_stage`;
    - on the paper's plant, a compiled law without Pinocchio calls: :func:`_law_step` (the four
      stages in one Python call); a torque kernel without a disturbance: ABA gets its torque as
      it is; any other controller: stage state, the controller, ABA.
    """
    dt, R = opts.dt, ref.R
    _, Xs, _, U, tau = stage_buffers(B, n)
    qs, vs = Xs[:n], Xs[n:2 * n]
    if opts.acts_on_plant or scenario.plant.friction is not None:
        stage = _plant_stage(control, scenario.plant, opts, ref, B, n, nc, aba, model, data, state)
    elif kernel is not None and kernel.law is not None and kernel.prepare is None and kernel.dynamics is None:
        return _law_step(kernel.law, control.params, dt, B, R, n, nc, aba, model, data, state, kernel.stage_state)
    elif kernel is not None and kernel.law is None and scenario.disturbance is None:
        dynamics, prepare, p = kernel.dynamics, control.prepare, control.params
        assert dynamics is not None, "a torque kernel (law None) gives its torque by `dynamics`"

        def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
            """RK4 stage s of a torque kernel without a disturbance: ABA gets the controller's torque as it is."""
            state(s, dt, B, a, n, nc)
            if prepare is not None:
                prepare(s, k, B, R, p)
            u = dynamics(qs, vs)
            if s == 0:  # U[0] is recorded and checked; the other stages' torques are not kept
                U[0] = u
            return aba(model, data, qs, vs, u)
    else:
        call = control.call

        def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
            """RK4 stage s at half-step k on the paper's plant: stage state, the controller, ABA."""
            state(s, dt, B, a, n, nc)
            call(s, k)
            return aba(model, data, qs, vs, tau)

    def four_stages(k: int, a: np.ndarray) -> np.ndarray:
        """The four RK4 stages of the step from half-step k; returns the last stage's q''."""
        a = stage(0, k, a)
        a = stage(1, k + 1, a)
        a = stage(2, k + 1, a)
        return stage(3, k + 2, a)
    return four_stages, stage


def _plant_stage(control: _Control, plant, opts: RunOptions, ref: _ReferenceWindow, B, n: int, nc: int, aba, model,
                 data, state):
    """The RK4 stage with the plant options, for every kind of controller: ``stage(s, k, a) -> q''``.

    1. the stage state; with measurement noise the controller reads it with ``W[k]`` added (the
       true state kept aside);
    2. the controller (``control``), or with sampled control between two sampling instants the
       ``(u, z')`` of the last one, held;
    3. the true state back, the torque clipped at the actuator limits (saturation);
    4. friction: ``tau - F(q, q')`` (the plant's :meth:`~nf_pin.arm.Arm.external_torque`);
    5. ABA for ``q''``.
    """
    dt, hold = opts.dt, opts.hold
    R, W = ref.R, ref.W
    _, Xs, K, U, tau = stage_buffers(B, n)
    qs, vs = Xs[:n], Xs[n:2 * n]
    call = control.call
    lim = opts.torque_limits(n)
    noisy = opts.noise > 0
    realistic = noisy or lim is not None
    friction = plant.friction is not None
    limits = np.full(n, np.inf) if lim is None else lim
    saved = np.zeros(2 * n)
    if noisy:  # one draw of (w_q, w_v) per instant t = k dt/2 of the RK4 grid (the window's W)
        measured_state = _entry(_stage_state_measured, 0, dt, B, np.zeros(n), n, nc, W, 0, saved)
    if realistic:
        actuate = _entry(_actuate, 0, 0, B, R, limits, saved, n, noisy)
    held: list = []  # sampled control: the (u, z') of the last sampling instant
    if hold:
        stage_end = _entry(_stage_end, 0, 0, B, U[0].copy(), K[0, 2 * n:].copy(), R, n)

    def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
        """RK4 stage s at half-step k with the plant options (see :func:`_plant_stage`); returns q''."""
        if noisy:
            measured_state(s, dt, B, a, n, nc, W, k, saved)
        else:
            state(s, dt, B, a, n, nc)
        if hold and held and not (s == 0 and (k // 2) % hold == 0):
            stage_end(s, k, B, held[0], held[1], R, n)
        else:
            call(s, k)
            if hold:
                held[:] = [U[s].copy(), K[s, 2 * n:].copy()]
        if realistic:
            actuate(s, k, B, R, limits, saved, n, noisy)
        if friction:
            tau[:] = tau - plant.external_torque(qs, vs)
        return aba(model, data, qs, vs, tau)
    return stage


def _law_step(law_dispatcher, p, dt: float, B, R, n: int, nc: int, aba, model, data, state, own_state: bool):
    """A compiled law without Pinocchio calls on the paper's plant: ``(step, stage)``, the four
    stages of a step in one Python call (the first stage's state is the one the previous
    ``finish``, or the start of the run, wrote) and one stage alone (for the final record).
    ``own_state`` (``Kernel.stage_state``): the law forms stages 1-3's state from the ``q''`` it is given."""
    _, Xs, _, _, tau = stage_buffers(B, n)
    qs, vs = Xs[:n], Xs[n:2 * n]
    law = _entry(law_dispatcher, 0, 0, B, R, np.zeros(n) if own_state else None, p)

    def stage(s: int, k: int, a: np.ndarray) -> np.ndarray:
        """RK4 stage s at half-step k: stage state, the compiled law, then ABA; returns q''."""
        state(s, dt, B, a, n, nc)
        law(s, k, B, R, a if own_state else None, p)  # a law forming its state again writes the same numbers
        return aba(model, data, qs, vs, tau)

    if own_state:
        def own_step(k: int, a: np.ndarray) -> np.ndarray:
            """The four stages of the step from half-step k, the law forming stages 1-3's state from ``a``."""
            law(0, k, B, R, a, p)
            a = aba(model, data, qs, vs, tau)
            law(1, k + 1, B, R, a, p)
            a = aba(model, data, qs, vs, tau)
            law(2, k + 1, B, R, a, p)
            a = aba(model, data, qs, vs, tau)
            law(3, k + 2, B, R, a, p)
            return aba(model, data, qs, vs, tau)
        return own_step, stage

    def step(k: int, a: np.ndarray) -> np.ndarray:
        """The four stages of the step from half-step k."""
        law(0, k, B, R, None, p)
        a = aba(model, data, qs, vs, tau)
        state(1, dt, B, a, n, nc)
        law(1, k + 1, B, R, None, p)
        a = aba(model, data, qs, vs, tau)
        state(2, dt, B, a, n, nc)
        law(2, k + 1, B, R, None, p)
        a = aba(model, data, qs, vs, tau)
        state(3, dt, B, a, n, nc)
        law(3, k + 2, B, R, None, p)
        return aba(model, data, qs, vs, tau)
    return step, stage


class _Recording(NamedTuple):
    """``record(r)`` takes sample r of what is asked of the controller (its internals, its state) from
    the state at the start of the step (None: nothing asked); ``internals(used)`` and ``states(used)`` give the
    first ``used`` samples at the end of the run, ``final()`` the internals of the state where the run ended."""

    record: Callable[[int], None] | None
    internals: Callable[[int], dict]
    states: Callable[[int], np.ndarray | None]
    final: Callable[[], dict]


def _decoded(X, n: int, decode) -> np.ndarray:
    """A copy of the closed-loop state ``X`` with ``z`` in the controller's coordinates (``Kernel.decode``)."""
    out = X.copy()
    if decode is not None:
        out[2 * n:] = decode(X[2 * n:])
    return out


def _recording(controller: Controller, kernel, X, n: int, n_rec: int, keep_state: bool, keep_internals: bool,
               decode=None) -> _Recording:
    """The internals by the kernel's compiled ``internals`` into a preallocated table, else (the ``evaluate`` path)
    by :meth:`Controller.internals`, on the grid with ``keep_internals`` and once at the end in any case; the state
    ``z`` only with ``keep_state`` (decoded at the end, ``Kernel.decode``)."""
    rec_z = np.empty((n_rec, X.size - 2 * n)) if keep_state else None
    compiled = kernel is not None and kernel.internals is not None
    names = tuple(kernel.internal_names) if compiled else ()
    table = np.zeros((n_rec if keep_internals else 0, len(names)))
    ip = kernel.internal_params if compiled else None
    end = np.zeros(len(names))
    fn = _entry(kernel.internals, X, n, end, ip) if compiled else None
    python = kernel is None  # a kernel without internals records none
    values: dict[str, list] = {}
    internals = controller.internals

    def record(r: int) -> None:
        if rec_z is not None:
            rec_z[r] = X[2 * n:]
        if not keep_internals:
            return
        if fn is not None:
            fn(X, n, table[r], ip)
        elif python:
            for key, val in internals(X[2 * n:].copy()).items():
                values.setdefault(key, []).append(val)

    def recorded(used: int) -> dict:
        if not keep_internals:
            return {}
        if compiled:
            return {key: table[:used, j].copy() for j, key in enumerate(names)}
        return {key: np.asarray(val[:used], dtype=float) for key, val in values.items()}

    def states(used: int) -> np.ndarray | None:
        if rec_z is None:
            return None
        return rec_z[:used].copy() if decode is None else decode(rec_z[:used])

    def final() -> dict:
        if fn is not None:
            fn(X, n, end, ip)
            return {key: float(end[j]) for j, key in enumerate(names)}
        if python:
            return {key: float(val) for key, val in internals(X[2 * n:].copy()).items()}
        return {}

    asked = keep_state or (keep_internals and (compiled or python))
    return _Recording(record if asked else None, recorded, states, final)


#: The ``q''`` handed to a law that forms its own stage state (``Kernel.stage_state``) where it must not: none.
_NO_ACCELERATION = np.zeros(0)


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
def _stage_state(s, dt, B, a, n, nc):
    """:func:`~nf_pin.simulation.integrator.rk4_stage_state` on the stage buffers ``B`` (the first ``nc`` entries of
    the state integrated, the rest a controller's discrete state, held)."""
    X, Xs, K, _, _ = stage_buffers(borrowed(B), n)  # views without reference counting: B outlives the call
    rk4_stage_state(s, dt, X, K, a, Xs, n, nc)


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
def _stage_state_measured(s, dt, B, a, n, nc, W, k, saved):
    """:func:`_stage_state`, then measurement noise: the stage's true ``(q, q')`` kept in ``saved``,
    ``W[k]`` added to what the controller reads (:func:`_actuate` puts the true state back)."""
    X, Xs, K, _, _ = stage_buffers(B, n)
    rk4_stage_state(s, dt, X, K, a, Xs, n, nc)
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
def _finish(dt, B, a, n, nc, position_bound, velocity_bound, rec_x, rec_tau, r):
    """Record sample ``r`` (unless ``r < 0``: ``(q, q')`` at the start of the step, the first stage's
    torque), then :func:`~nf_pin.simulation.integrator.rk4_finish`; True when the run must stop.
    Then the next step's first stage state, as :func:`_stage_state` at ``s = 0`` writes it."""
    X, Xs, K, U, _ = stage_buffers(borrowed(B), n)
    if r >= 0:
        for j in range(2 * n):
            rec_x[r, j] = X[j]
        for j in range(n):
            rec_tau[r, j] = U[0, j]
    stop = rk4_finish(dt, X, K, a, U, position_bound, velocity_bound, nc)
    rk4_stage_state(0, dt, X, K, a, Xs, n, nc)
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
