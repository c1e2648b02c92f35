r"""Identification data for Sec. 4.1: I/O samples of an arm under excited PD tracking.

The paper identifies its T-S model from "I/O data from the robot control process with
sampling interval 0.02 s ... 400 sets of data", without saying which controller or excitation
produced them. The default here (every choice is a parameter):

- **Controller** (:func:`default_controller`): :class:`~nf_pin.controllers.PDController`
  with the arm's default gains (the paper's (36) on its arm, the one gain rule of
  :mod:`nf_pin.controllers.gains` elsewhere), ``u = -K (r e + e')``, tracking the paper's
  trajectory (31) from the initial state (32) (:func:`~nf_pin.simulation.paper_scenario`,
  scenario ``fig2``). Plain PD
  rather than PD + gravity: identification must not presuppose the model it identifies, and
  PD is what one can run on a robot whose dynamics are unknown.
- **Excitation**: a seeded random torque added to the PD torque so that ``u`` varies
  independently of the state (least squares needs it to separate ``B_bar_i`` from
  ``A_bar_i``). Per joint ``j`` its RMS is ``excitation * s_j`` where ``s_j`` is the RMS, along
  the desired trajectory (one 2 pi s period), of the torque the task needs (inverse dynamics of the nominal arm;
  used only to scale the excitation, pass ``excitation_torque`` in N m to avoid it). Signal
  ``"multisine"`` (default): a sum of 8 sinusoids per joint with seeded frequencies
  log-uniform in [0.1, 5] Hz (below the 25 Hz Nyquist rate of 0.02 s sampling) and phases,
  continuous so that q'' can be estimated from sampled q; ``"steps"``: uniform random levels
  held over each sampling period (zero-order hold, as a digital controller applies them).
- **Simulation**: the one simulator (:func:`~nf_pin.simulation.simulate`, RK4 at 1 ms),
  sampled every ``dt`` (``record_every = dt / 1 ms``) for ``samples`` samples.
- **Derivatives**: ``x' = (q', q'')`` with ``q'' = forward_dynamics(q, q', u + d)`` at the
  samples (the true derivative); or, with ``estimate_derivatives=True``, from the sampled q
  alone by Savitzky-Golay differentiation (quartic, 7-sample window) as on a real robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nf_pin.checks import keywords_checked, number, whole_number
from nf_pin.controllers.base import Controller, Reference
from nf_pin.controllers.gains import gain_rule
from nf_pin.controllers.pd import PDController
from nf_pin.exceptions import InvalidInputError, SimulationDiverged
from nf_pin.limits import STEPS
from nf_pin.simulation import Scenario, paper_scenario, simulate

__all__ = ["IdentificationData", "ExcitationController", "collect_data", "default_controller", "excitation_signal",
           "SIMULATION_DT", "EXCITATION_SIGNALS"]

#: RK4 step of the data-collection runs (s).
SIMULATION_DT = 1e-3
EXCITATION_SIGNALS = ("multisine", "steps")
_MULTISINE_COMPONENTS = 8
_MULTISINE_BAND_HZ = (0.1, 5.0)
#: Savitzky-Golay differentiation: window (samples, odd) and polynomial order.
SG_WINDOW = 7
SG_ORDER = 4


@dataclass(eq=False)
class IdentificationData:
    """Sampled I/O data of an arm: the ``(x(t), u(t), x'(t))`` of Eq. (10).

    Attributes
    ----------
    t : (N,) array
        Sample times (s).
    x : (N, 2n) array
        States ``(q, q')``.
    u : (N, n) array
        Applied control torques (disturbances not included).
    xdot : (N, 2n) array
        State derivatives used for fitting: true, or estimated from q (see :attr:`estimated`).
    xdot_true : (N, 2n) array or None
        The simulator's true derivatives, when known.
    estimated : bool
        True when :attr:`xdot` is estimated from the sampled q, False when it is the simulator's.
    source : str
        One-line description of how the data were made.
    info : dict
        JSON-ready details (arm, scenario, controller, excitation, seed, ...).
    controller, scenario : optional
        The excited controller and the scenario that produced the data (when simulated), so
        that a model can be run in the same closed loop (:func:`nf_pin.identification.free_run`).
    simulation_dt : float
        RK4 step of the run that produced the data (s); the closed-loop free run integrates at it.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    xdot: np.ndarray
    source: str = ""
    xdot_true: np.ndarray | None = None
    estimated: bool = False
    info: dict = field(default_factory=dict)
    controller: Controller | None = field(default=None, repr=False, compare=False)
    scenario: Scenario | None = field(default=None, repr=False, compare=False)
    simulation_dt: float = SIMULATION_DT

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.x = np.atleast_2d(np.asarray(self.x, dtype=float))
        self.u = np.atleast_2d(np.asarray(self.u, dtype=float))
        self.xdot = np.atleast_2d(np.asarray(self.xdot, dtype=float))
        N, two_n = self.x.shape
        n = two_n // 2
        if two_n != 2 * n or n < 1:
            raise InvalidInputError(f"x must have shape (N, 2n), got {self.x.shape}")
        if self.u.shape != (N, n) or self.xdot.shape != (N, 2 * n) or self.t.shape != (N,):
            raise InvalidInputError(
                f"identification data shapes disagree: t {self.t.shape}, x {self.x.shape}, u {self.u.shape}, "
                f"xdot {self.xdot.shape} (expected (N,), (N, 2n), (N, n), (N, 2n))")
        for label, arr in (("t", self.t), ("x", self.x), ("u", self.u), ("xdot", self.xdot)):
            if not np.all(np.isfinite(arr)):
                raise InvalidInputError(f"identification data '{label}' has non-finite entries")

    @property
    def n(self) -> int:
        """Number of joints (half the state's width)."""
        return self.x.shape[1] // 2

    @property
    def samples(self) -> int:
        """Number of samples N."""
        return self.x.shape[0]

    @property
    def q(self) -> np.ndarray:
        """Joint positions, (N, n)."""
        return self.x[:, : self.n]

    @property
    def v(self) -> np.ndarray:
        """Joint velocities, (N, n)."""
        return self.x[:, self.n:]

    @property
    def acceleration(self) -> np.ndarray:
        """``q''`` used for fitting, (N, n)."""
        return self.xdot[:, self.n:]

    @property
    def acceleration_true(self) -> np.ndarray | None:
        """The simulator's true ``q''``, (N, n), or None when unknown."""
        return None if self.xdot_true is None else self.xdot_true[:, self.n:]

    def to_dict(self) -> dict:
        """JSON-ready summary (sizes and ranges, not the samples).

        Returns
        -------
        dict
            The source, the sizes, the duration (s), the per-column range of ``x``, the per-joint
            RMS of ``u`` and :attr:`info`.
        """
        return {"source": self.source, "samples": self.samples, "n": self.n, "estimated": self.estimated,
                "duration": float(self.t[-1] - self.t[0]) if self.samples else 0.0,
                "x_min": self.x.min(0).tolist(), "x_max": self.x.max(0).tolist(),
                "u_rms": np.sqrt(np.mean(self.u ** 2, 0)).tolist(), "info": self.info}


def excitation_signal(kind: str, n: int, amplitude: np.ndarray, period: float, seed: int):
    """A seeded excitation torque ``e(t)`` with per-joint RMS ``amplitude``; returns a callable.

    ``"multisine"``: ``e_j(t) = a_j sqrt(2/K) sum_k sin(2 pi f_jk t + phi_jk)``, K = 8,
    ``f_jk`` log-uniform in [0.1, 5] Hz, ``phi_jk`` uniform; ``"steps"``: levels uniform in
    ``[-sqrt(3) a_j, sqrt(3) a_j]`` held over ``[k period, (k+1) period)``.
    """
    rng = np.random.default_rng(seed)
    amplitude = np.asarray(amplitude, dtype=float)
    if kind == "multisine":
        lo, hi = np.log(_MULTISINE_BAND_HZ)
        freqs = np.exp(rng.uniform(lo, hi, size=(n, _MULTISINE_COMPONENTS)))
        phases = rng.uniform(0, 2 * np.pi, size=(n, _MULTISINE_COMPONENTS))
        omega = 2 * np.pi * freqs
        gain = amplitude * np.sqrt(2.0 / _MULTISINE_COMPONENTS)

        def signal(t: float) -> np.ndarray:
            return gain * np.sin(omega * t + phases).sum(axis=1)
    elif kind == "steps":
        cache: dict[int, np.ndarray] = {}
        step_rng = rng

        def signal(t: float) -> np.ndarray:
            k = int(np.floor(t / period + 1e-9))
            while len(cache) <= k:  # draw levels in order, so they do not depend on call order
                cache[len(cache)] = step_rng.uniform(-1.0, 1.0, size=n) * np.sqrt(3.0) * amplitude
            return cache[k]
    else:
        raise InvalidInputError(f"excitation signal must be one of {', '.join(EXCITATION_SIGNALS)}, got {kind!r}")
    return signal


class ExcitationController(Controller):
    """A controller plus an excitation torque: ``u = u_base(t, q, q') + e(t)``.

    Parameters
    ----------
    base : Controller
        The excited controller.
    signal : callable
        ``signal(t) -> (n,) array``: the excitation torque ``e(t)`` (N m or N).
    """

    name = "excited"

    def __init__(self, base: Controller, signal) -> None:
        self.base = base
        self.signal = signal
        self.name = f"{base.name}+excitation"

    def initial_state(self, q0, v0, ref0: Reference) -> np.ndarray:
        """The base controller's initial state.

        Parameters
        ----------
        q0, v0 : (n,) arrays
            The arm's initial joint positions and velocities.
        ref0 : Reference
            The desired trajectory at t = 0.

        Returns
        -------
        array
            The base controller's ``z(0)``.
        """
        return self.base.initial_state(q0, v0, ref0)

    def evaluate(self, t, q, v, ref: Reference, z):
        """The base controller's torque plus ``e(t)``, and the base's state derivative.

        Parameters
        ----------
        t : float
            Time (s).
        q, v : (n,) arrays
            Joint positions and velocities.
        ref : Reference
            Desired position, velocity and acceleration at ``t``.
        z : array
            The base controller's state.

        Returns
        -------
        u : (n,) array
            ``u_base + e(t)``.
        z_dot : array
            The base controller's ``z'``.
        """
        u, dz = self.base.evaluate(t, q, v, ref, z)
        return u + self.signal(t), dz

    def parameters(self) -> dict:
        """JSON-ready description.

        Returns
        -------
        dict
            ``name`` and the base controller's parameters under ``base``.
        """
        return {"name": self.name, "base": self.base.parameters()}


@keywords_checked
def collect_data(arm, *, samples: int = 400, dt: float = 0.02, excitation: float = 0.1, seed: int = 0,
                 controller: Controller | None = None, scenario: str = "fig2",
                 estimate_derivatives: bool = False, excitation_signal_kind: str = "multisine",
                 excitation_torque=None, start_time: float = 0.0) -> IdentificationData:
    """Collect ``samples`` I/O samples every ``dt`` seconds (module docstring for the defaults).

    Parameters
    ----------
    arm : Arm
        The nominal arm; the scenario decides the plant (``fig4`` adds the payload).
    samples : int
        Number of samples N (400 in Sec. 4.1).
    dt : float
        Sampling period (0.02 s in Sec. 4.1), a whole multiple of the 1 ms RK4 step.
    excitation : float
        RMS of the excitation torque as a fraction of the task torque's RMS per joint (>= 0).
    seed : int
        Seed of the excitation signal.
    controller : Controller, optional
        Excited controller (default: PD with the paper's gains (36)).
    scenario : str
        ``fig2`` (default), ``fig3`` or ``fig4`` (:func:`~nf_pin.simulation.paper_scenario`).
    estimate_derivatives : bool
        Estimate q' and q'' from the sampled q (Savitzky-Golay) instead of using the
        simulator's state and ABA.
    excitation_signal_kind : str
        ``"multisine"`` or ``"steps"``.
    excitation_torque : float or (n,) array, optional
        Excitation RMS in N m per joint; overrides ``excitation``.
    start_time : float
        Time at which sampling starts (the run is simulated from t = 0 but sampled after it).

    Returns
    -------
    IdentificationData
        The samples, with the excited controller and the scenario that produced them.

    Raises
    ------
    InvalidInputError
        Bad sizes or rates; :class:`SimulationDiverged` if the excited run diverges.
    """
    samples = whole_number(samples, "samples", minimum=2)
    dt = number(dt, "sampling period dt", minimum=0, strict=True, unit="s")
    record_every = int(round(dt / SIMULATION_DT))
    if record_every < 1 or abs(record_every * SIMULATION_DT - dt) > 1e-9:
        raise InvalidInputError(f"sampling period dt must be a whole multiple of {SIMULATION_DT * 1e3:g} ms, got {dt}")
    excitation = float(excitation)
    if not np.isfinite(excitation) or excitation < 0:
        raise InvalidInputError(f"excitation must be a fraction >= 0, got {excitation}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"seed must be a whole number >= 0, got {seed!r}")
    start_time = float(start_time)
    if not np.isfinite(start_time) or start_time < 0:
        raise InvalidInputError(f"start_time must be >= 0 s, got {start_time}")
    skip = int(round(start_time / dt))
    if estimate_derivatives and samples < SG_WINDOW:
        raise InvalidInputError(f"estimate_derivatives needs at least {SG_WINDOW} samples, got {samples}")

    duration = (samples + skip - 1) * dt
    STEPS.check(duration / SIMULATION_DT, asked=f"samples {samples} x dt {dt:g} s ({duration:g} s simulated at "
                f"{SIMULATION_DT * 1e3:g} ms)", fix="use fewer samples or a shorter dt")  # before allocating
    sc = paper_scenario(scenario, arm, duration=max(duration, dt))
    n = arm.n
    if excitation_torque is not None:
        amp = np.broadcast_to(np.asarray(excitation_torque, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(amp)) or np.any(amp < 0):
            raise InvalidInputError(f"excitation_torque must be >= 0 N m, got {amp.tolist()}")
    else:
        amp = excitation * task_torque_rms(arm, sc.trajectory)
    base = controller if controller is not None else default_controller(arm, sc.trajectory)
    if not isinstance(base, Controller):
        raise InvalidInputError("controller must be an nf_pin Controller")
    ctrl = ExcitationController(base, excitation_signal(excitation_signal_kind, n, amp, dt, seed))
    res = simulate(sc, ctrl, dt=SIMULATION_DT, duration=max(duration, dt), record_every=record_every)
    if res.diverged:
        raise SimulationDiverged(f"the excited identification run diverged ({res.message}); lower the excitation "
                                 "or pass a controller with gentler gains")
    t, q, v, u = res.t[skip:skip + samples], res.q[skip:skip + samples], res.v[skip:skip + samples], \
        res.tau[skip:skip + samples]
    if t.shape[0] != samples:  # pragma: no cover - the grid is exact by construction
        raise InvalidInputError(f"the simulation gave {t.shape[0]} samples, expected {samples}")
    d = sc.disturbance.at(t) if sc.disturbance is not None else np.zeros_like(u)
    plant = sc.plant
    a_true = np.stack([plant.forward_dynamics(q[k], v[k], u[k] + d[k]) for k in range(samples)])
    x = np.hstack([q, v])
    xdot_true = np.hstack([v, a_true])
    if estimate_derivatives:
        from scipy.signal import savgol_filter  # scipy.signal takes 0.9 s to import: loaded by the runs that use it

        v_est = savgol_filter(q, SG_WINDOW, SG_ORDER, deriv=1, delta=dt, axis=0, mode="interp")
        a_est = savgol_filter(q, SG_WINDOW, SG_ORDER, deriv=2, delta=dt, axis=0, mode="interp")
        x = np.hstack([q, v_est])
        xdot = np.hstack([v_est, a_est])
    else:
        xdot = xdot_true
    source = (f"{ctrl.name} on '{plant.name}' ({scenario}), {samples} samples every {dt:g} s, "
              f"{excitation_signal_kind} excitation RMS {np.round(amp, 3).tolist()} N m, seed {seed}"
              + (", derivatives estimated from q (Savitzky-Golay)" if estimate_derivatives else ""))
    info = {"arm": arm.name, "plant": plant.name, "payload": plant.payload, "scenario": scenario,
            "controller": base.parameters(), "excitation": excitation, "excitation_signal": excitation_signal_kind,
            "excitation_rms": amp.tolist(), "seed": int(seed), "samples": samples, "dt": dt,
            "simulation_dt": SIMULATION_DT, "start_time": skip * dt,
            "estimate_derivatives": bool(estimate_derivatives)}
    return IdentificationData(t=t, x=x, u=u, xdot=xdot, source=source, xdot_true=xdot_true,
                              estimated=bool(estimate_derivatives), info=info, controller=ctrl, scenario=sc,
                              simulation_dt=SIMULATION_DT)


def default_controller(arm, trajectory=None):
    """The excited PD: ``u = -K (r e + e')`` with the arm's default gains (the one gain rule).

    :func:`nf_pin.controllers.gains.gain_rule` gives the paper's (36), K = diag(100, 80),
    r = 12, on ``two_link`` and the inertia-scaled, RK4-capped gains on any other arm, the same
    the controllers start from. ``trajectory`` is accepted for compatibility and not used: the
    rule takes the inertia at the paper trajectory's home configuration.
    """
    rule = gain_rule(arm)
    return PDController(arm.n, K=rule.K, r=rule.r)


def task_torque_rms(arm, trajectory) -> np.ndarray:
    """Per-joint RMS of the inverse-dynamics torque along the desired trajectory (N m or N).

    Taken over one period, 2 pi s, of Eq. (31) (its frequencies are 1 to 4 rad/s), whatever
    the run's length, so that a longer run has the same excitation.
    """
    t = np.linspace(0.0, 2 * np.pi, 200, endpoint=False)
    qd, vd, ad = trajectory.evaluate(t)
    tau = np.stack([arm.inverse_dynamics(qd[k], vd[k], ad[k]) for k in range(t.size)])
    return np.sqrt(np.mean(tau ** 2, axis=0))
