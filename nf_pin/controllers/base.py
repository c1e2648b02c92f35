"""The interface every controller implements, so that one simulator runs them all.

A controller is a continuous-time system with its own state ``z`` (the NF system's x-hat and
weights W, adaptive parameter estimates, ...; empty for PD). The simulator integrates the arm's
state and ``z`` together with RK4, evaluating the controller at every stage one of two ways:

- :meth:`Controller.evaluate`, readable numpy (every controller has it; it is the reference);
- the compiled law that :meth:`Controller.kernel` returns (a :class:`Kernel`), when it returns
  one: the same arithmetic in numba, tested against :meth:`Controller.evaluate`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from nf_pin.exceptions import InvalidInputError

__all__ = ["Controller", "Kernel", "Reference", "RK4_REAL_LIMIT"]

#: RK4's stability limit on the negative real axis: ``x' = -a x`` is stable for ``a dt <= 2.785``.
RK4_REAL_LIMIT = 2.785


@dataclass(frozen=True)
class Kernel:
    r"""A controller's compiled law, as the simulator calls it at every RK4 stage.

    The simulator keeps its stage buffers in one flat array ``B``
    (:mod:`nf_pin.controllers.kernels.layout`: the state ``X``, the stage state ``X_s = (q, q', z)``,
    the stage derivatives ``K`` (4, N), the stage torques ``U`` (4, n), the torque given to the arm
    ``tau``) and the reference table ``R`` (2 steps + 1, 4, n), ``R[k] = (q_d, q_d', q_d'', d)`` at
    the half-step index ``k`` (time ``k dt / 2``). At stage ``s`` (0-3), half-step ``k``, it calls

    1. ``prepare(s, k, B, R, params)`` (if given): writes into ``params``' buffers what
       ``dynamics`` reads;
    2. ``dyn = dynamics(q, q')`` (if given; else None): the Pinocchio calls of the law
       (gravity, RNEA, the regressor), from Python; it must return the same types at every call;
    3. ``law(s, k, B, R, dyn, params)``: from ``X_s`` and ``R[k]``, writes the torque into
       ``U[s]``, ``z'`` into ``K[s, 2n:]`` and ``U[s] + d`` into ``tau``. ``law = None`` makes a
       *torque kernel* (no controller state): ``dyn`` is the torque itself, which the simulator
       applies (computed torque: ``dyn = RNEA(q, q', a)``, one Pinocchio call per stage).

    Attributes
    ----------
    law : numba dispatcher or None
    params : NamedTuple or array
        The law's parameters and scratch buffers, by name (numba-typed fields: arrays, floats, bools), or packed
        into one float array (handed to a compiled function faster than a tuple of arrays).
    prepare : numba dispatcher or None
    dynamics : callable or None
    internals : numba dispatcher or None
        ``internals(X, n, out, internal_params)`` writes the scalars of :meth:`Controller.internals`
        (in the order of ``internal_names``) into ``out`` from the closed-loop state ``X``; None when
        the controller records none.
    internal_names : tuple of str
    internal_params : array
        What ``internals`` needs besides ``X`` (e.g. the initial weights).
    with_dt : callable or None
        ``with_dt(dt) -> params`` for a law that reads the time ``k dt / 2`` (the NF rate warm-up) or the step;
        the simulator calls it once with its step and uses what it returns as ``params``.
    reads_time : bool
        With ``with_dt``: the law reads the time from the half-step index ``k`` (the simulator then hands it the
        whole run's reference table); False: it needs the step alone (``R`` stays a window, ``k`` within it).
    after_step : numba dispatcher or None
        ``after_step(k, B, R, params)`` once per RK4 step, after the stages are combined (``k`` the half-step
        index of the step's end): updates the controller's discrete state, the last ``discrete`` entries of
        ``z``, in ``X`` and ``X_s`` (e.g. a memory advanced by the exact exponential of its forgetting, from an
        input the law kept during the stages).
    discrete : int
        How many of ``z``'s last entries are that discrete state: RK4 neither integrates them nor copies them
        into ``X_s`` (the law reads them held over the step's stages and writes no derivative for them).
    stage_state : bool
        The law forms the state of stages 1-3 itself (a law without ``prepare``, ``dynamics`` and discrete state):
        on the paper's plant the simulator then calls ``law(s, k, B, R, a, params)`` with ``a`` the ``q''`` of
        stage ``s - 1`` (Pinocchio's ABA) in ``dyn``'s place, instead of a stage-state call of its own before it
        (:func:`~nf_pin.controllers.kernels.layout.own_stage_state`: the integrator's
        :func:`~nf_pin.controllers.kernels.layout.rk4_stage_state`, one Python-level call fewer per stage); an empty
        ``a`` leaves ``X_s`` as the caller wrote it (the plant options' stage, which adds measurement noise to it).
    encode, decode : callable or None
        For a law that integrates its state in other coordinates (the NF weights in Gamma's basis): linear maps
        ``z -> z_k`` and back, on (nz,) or (T, nz) arrays (returning new arrays). The simulator encodes ``z(0)``
        before the first step and decodes the state it returns (``final_state``, the recorded states), so that
        a run's results are in the controller's own coordinates; the law's ``z'`` is ``encode(z')``, and
        ``internals`` reads the encoded state. None: the law runs on ``z`` itself.
    """

    law: Any = None
    params: NamedTuple | np.ndarray | None = None
    prepare: Any = None
    dynamics: Callable | None = None
    internals: Any = None
    internal_names: tuple = ()
    internal_params: Any = None
    with_dt: Callable | None = None
    reads_time: bool = True
    after_step: Any = None
    discrete: int = 0
    stage_state: bool = False
    encode: Callable | None = None
    decode: Callable | None = None

    def __post_init__(self) -> None:
        if self.stage_state and (self.law is None or self.prepare is not None or self.dynamics is not None
                                 or self.discrete):
            raise ValueError("Kernel.stage_state: only a law without prepare, dynamics and discrete state forms "
                             "its own stage state")


class Reference:
    """Desired joint position, velocity and acceleration at one instant (views, not copies).

    Parameters
    ----------
    q, v, a : (n,) arrays
        Desired joint positions, velocities and accelerations.
    """

    __slots__ = ("q", "v", "a")

    def __init__(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        self.q, self.v, self.a = q, v, a


class Controller(ABC):
    """Base class of the controllers.

    Subclasses set :attr:`name` and implement :meth:`initial_state` and :meth:`evaluate`.

    Attributes
    ----------
    name : str
        Short name used by the CLI and in tables (``nf``, ``pd``, ...).
    neurons : int or None
        Number of adaptive basis functions ("neurons") for NN/NF controllers, else ``None``.
    resolved_settings : NFSettings, BaselineSettings or None
        The settings the controller was built from (:func:`nf_pin.controllers.resolve.resolve`; set
        by the factory), printed with every run; None for a controller built by hand.
    settings_given : dict or None
        What the caller set over the resolved defaults (a preset, options; flat names such as
        ``identify.kappa``), set by the factory; ``repr`` shows it, so two controllers built with
        different settings print differently (scikit-learn's convention).
    """

    name: str = "controller"
    neurons: int | None = None
    resolved_settings: Any = None
    settings_given: dict | None = None

    def __repr__(self) -> str:
        if self.settings_given is None:  # built by hand: its constructor's arguments are not recorded
            return f"{type(self).__name__}(name={self.name!r})"
        given = ", ".join(f"{key}={value!r}" for key, value in self.settings_given.items())
        return f"{type(self).__name__}({self.name!r}{', ' + given if given else ''})"

    def initial_state(self, q0: np.ndarray, v0: np.ndarray, ref0: Reference) -> np.ndarray:
        """Controller state ``z(0)`` for the arm starting at (q0, v0); empty by default.

        Parameters
        ----------
        q0, v0 : (n,) arrays
            The arm's initial joint positions and velocities.
        ref0 : Reference
            The desired trajectory at t = 0.

        Returns
        -------
        array
            ``z(0)``, (nz,); empty by default.
        """
        return np.zeros(0)

    @abstractmethod
    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference,
                 z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque ``u`` and controller-state derivative ``z'`` at time ``t``.

        Must not modify ``q``, ``v``, ``ref`` or ``z`` in place.

        Parameters
        ----------
        t : float
            Time (s).
        q, v : (n,) arrays
            Joint positions and velocities.
        ref : Reference
            Desired position, velocity and acceleration at ``t``.
        z : array
            The controller's state, (nz,).

        Returns
        -------
        u : (n,) array
            The torque (N m or N).
        z_dot : array
            ``z'``, (nz,).
        """

    def kernel(self) -> Kernel | None:
        """The compiled form of :meth:`evaluate` for the simulator, or None (then it calls :meth:`evaluate`).

        Built on the controller's parameters as they are at the call (the simulator calls it once per run).

        Returns
        -------
        Kernel or None
            The compiled law; None by default.
        """
        return None

    def max_stable_dt(self) -> float:
        """The longest RK4 step (s) at which the controller's own fastest known mode stays stable.

        Returns
        -------
        float
            ``2.785 / rate`` for a controller that knows its fastest rate; inf by default.
        """
        return math.inf

    def check_step(self, dt: float) -> None:
        """Refuse a step longer than :meth:`max_stable_dt` (the simulator calls it before a run).

        Parameters
        ----------
        dt : float
            The RK4 step (s).

        Raises
        ------
        InvalidInputError
            ``dt > max_stable_dt()``; the message names both and what to do.
        """
        limit = self.max_stable_dt()
        if dt > limit:
            raise InvalidInputError(f"dt = {dt:g} s is above controller {self.name!r}'s largest stable RK4 step "
                                    f"{limit:.3g} s: use a smaller --dt (at most {limit:.2g} s)")

    #: The torque limits the plant's actuators saturate at ((n,), ``inf`` where none), or None: an ideal plant.
    #: The simulator sets them before a run (:meth:`Controller.set_actuator_limits`); a law that filters its own
    #: torque (the composite terms' ``H[u]``) filters the torque the actuators apply, the command clipped at them.
    actuator_limits: np.ndarray | None = None

    def set_actuator_limits(self, limits) -> None:
        """Tell the controller the torque limits its actuators saturate at (the simulator does, before each run).

        Parameters
        ----------
        limits : (n,) array or None
            Per-joint limits (N m or N; ``inf``: unlimited), or None for an ideal plant.
        """
        self.actuator_limits = None if limits is None else np.array(limits, dtype=float)

    def applied_torque(self, u: np.ndarray) -> np.ndarray:
        """The torque the actuators apply for the command ``u``: ``u`` clipped at :attr:`actuator_limits`.

        Parameters
        ----------
        u : (n,) array
            The commanded torque.

        Returns
        -------
        (n,) array
            ``clip(u, -limits, limits)``, or ``u`` itself on an ideal plant.
        """
        lim = self.actuator_limits
        return u if lim is None else np.clip(u, -lim, lim)

    def check_duration(self, duration: float) -> None:
        """Refuse a run longer than what the controller's build fitted its task quantities over (none here).

        Parameters
        ----------
        duration : float
            The run's simulated seconds.

        Raises
        ------
        InvalidInputError
            In a controller whose build fits quantities over the run's reference (the NF controller's
            task window): the run outlasts that window; the message says what to do.
        """
        return None  # nothing fitted over a window here

    def _evaluates_as(self, cls: type[Controller]) -> bool:
        """True when :meth:`evaluate` is ``cls``'s: a subclass with its own ``evaluate`` gets no compiled law."""
        return type(self).evaluate is cls.evaluate

    def internals(self, z: np.ndarray) -> dict[str, float]:
        """Scalars worth recording along a run (e.g. ``weights_norm``), from the state ``z``.

        Parameters
        ----------
        z : array
            The controller's state.

        Returns
        -------
        dict of str -> float
            Name to value; empty by default.
        """
        return {}

    def parameters(self) -> dict:
        """JSON-ready description of the controller's settings (gains, rates, ...).

        Returns
        -------
        dict
            At least ``name``.
        """
        return {"name": self.name}
