"""The options of one closed-loop run: step, length, recording, bounds, and the plant options the simulator applies.

:class:`RunOptions` is what :func:`nf_pin.simulation.simulate` runs with; its keywords are these
fields. Every field is checked by the rule beside it (one declarative table, one-line errors
naming the field), so an options object that exists is a valid one. The plant options that change
the arm itself (friction) live in :class:`nf_pin.simulation.PlantSettings`, which resolves its
torque limit spelling (``"urdf"``) and noise into these fields.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nf_pin.checks import number, whole_number
from nf_pin.exceptions import InvalidInputError

__all__ = ["RunOptions", "POSITION_BOUND", "VELOCITY_BOUND", "REFINE"]

#: A run is declared diverged when any |q_j| exceeds this (rad or m) ...
POSITION_BOUND = 100.0
#: ... or any |q'_j| exceeds this (rad/s or m/s), or anything becomes non-finite.
VELOCITY_BOUND = 1000.0
#: A diverged run is integrated again at ``dt / REFINE`` (:attr:`RunOptions.refine`).
REFINE = 4


def _seconds(label: str, optional: bool = False) -> Callable[[Any], Any]:
    def check(value):
        if optional and value is None:
            return None
        return number(value, f"{label} (a number of seconds)", minimum=0.0, strict=True, unit="s")
    return check


def _positive(label: str) -> Callable[[Any], float]:
    return lambda value: number(value, label, minimum=0.0, strict=True)


def _flag(label: str) -> Callable[[Any], bool]:
    def check(value):
        if not isinstance(value, (bool, np.bool_)):
            raise InvalidInputError(f"{label} must be True or False, got {value!r}")
        return bool(value)
    return check


def _noise(value) -> float:
    return 0.0 if value is None else number(value, "noise (a standard deviation)", minimum=0.0)


def _torque_limit(value):
    """None, one limit or one per joint, each > 0 (``inf``: that joint unlimited); a tuple of floats."""
    if value is None:
        return None
    try:
        values = tuple(float(v) for v in np.atleast_1d(np.asarray(value, dtype=float)).ravel())
    except (TypeError, ValueError):
        raise InvalidInputError(f"torque_limit must be one number > 0 or one per joint, got {value!r}") from None
    if not values or any(math.isnan(v) or v <= 0 for v in values):
        raise InvalidInputError(f"torque limits must be > 0 (inf: none), got {list(values)}")
    return values


def _rule(default, check: Callable[[Any], Any]):
    """A field with its default and the rule that checks (and normalises) its value."""
    return field(default=default, metadata={"check": check})


@dataclass(frozen=True)
class RunOptions:
    """How :func:`~nf_pin.simulation.simulate` runs: every field is a keyword of ``simulate``.

    Attributes
    ----------
    dt : float
        RK4 step (s), 1 ms by default.
    duration : float or None
        Length of the run (s); None: the scenario's.
    record_every : int
        Record one sample every this many steps (t = 0 included).
    position_bound, velocity_bound : float
        The run stops as diverged when any ``|q_j|`` or ``|q'_j|`` exceeds these.
    control_period : float or None
        None: the controller is continuous-time, evaluated at every RK4 stage. Otherwise sampled
        data: evaluated every ``control_period`` seconds (a whole multiple of ``dt``), its torque
        held (zero-order hold) and its state advanced with the held derivative (forward Euler over
        the period), while the arm and the disturbance are integrated with RK4 at ``dt``. The paper
        leaves its sampling open; Sec. 3.1 quotes Slotine's ``lambda <= 0.25 / delta``.
    record_controller_state : bool
        Also record the controller's state ``z`` on the recording grid
        (:attr:`SimulationResult.controller_states`); off, nothing of ``z`` is kept.
    record_internals : bool
        Also record the controller's internals (``weights_norm``, ...) on the recording grid
        (:attr:`SimulationResult.internals`); off, only their values where the run ended
        (:attr:`SimulationResult.final_internals`), computed once. On the 7-DOF Panda the default
        ``nf``'s two norms cost about a quarter of its RK4 step (``benchmarks/results.md``).
    torque_limit : tuple of float or None
        Actuator saturation, one limit or one per joint (N m or N; ``inf``: unlimited): the torque
        given to ABA is ``clip(u, -limit, limit) + d - F`` and the recorded ``tau`` the clipped
        ``u``. :func:`~nf_pin.simulation.resolve_torque_limit` turns ``"urdf"`` into numbers.
    noise : float
        Measurement noise: the controller sees ``q + w_q``, ``q' + w_v``, ``w`` zero-mean Gaussian
        of this standard deviation (rad, rad/s), one draw per instant ``t = k dt/2`` of the RK4 grid
        (the stages at one instant see one measurement), from ``numpy.random.default_rng(noise_seed)``.
        The plant and the recording see the true state. 0: exact measurements.
    noise_seed : int
    allow_large : bool
        Run more than :data:`nf_pin.limits.STEPS` RK4 steps.
    refine : int
        When RK4 at ``dt`` leaves the bounds, the run is integrated again from ``t = 0`` at
        ``dt / refine`` (the recording grid and the control period kept) and that run is the result
        (:attr:`SimulationResult.refined_from` says so): a closed loop stiffer than RK4's stability
        region at ``dt`` (``|lambda| dt > 2.785`` on the real axis) blows up numerically where the continuous-time loop
        tracks. A loop that diverges at ``dt / refine`` too is the controller's divergence. 1: no
        second run. A run that does not diverge is the same with any ``refine``.
    """

    dt: float = _rule(1e-3, _seconds("dt"))
    duration: float | None = _rule(None, _seconds("duration", optional=True))
    record_every: int = _rule(1, lambda v: whole_number(v, "record_every", minimum=1))
    position_bound: float = _rule(POSITION_BOUND, _positive("position_bound"))
    velocity_bound: float = _rule(VELOCITY_BOUND, _positive("velocity_bound"))
    control_period: float | None = _rule(None, _seconds("control_period", optional=True))
    record_controller_state: bool = _rule(False, _flag("record_controller_state"))
    record_internals: bool = _rule(False, _flag("record_internals"))
    torque_limit: tuple | None = _rule(None, _torque_limit)
    noise: float = _rule(0.0, _noise)
    noise_seed: int = _rule(0, lambda v: whole_number(v, "noise_seed"))
    allow_large: bool = _rule(False, _flag("allow_large"))
    refine: int = _rule(REFINE, lambda v: whole_number(v, "refine", minimum=1))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, f.metadata["check"](getattr(self, f.name)))
        self.hold  # noqa: B018 - the cross-field rule: the period is a whole multiple of dt

    @property
    def hold(self) -> int:
        """RK4 steps per control period (0: continuous-time control)."""
        if self.control_period is None:
            return 0
        period, dt = self.control_period, self.dt
        hold = int(round(period / dt))
        if hold < 1 or abs(hold * dt - period) > 1e-9 * max(1.0, period):
            raise InvalidInputError(f"control_period must be a positive whole multiple of dt = {dt:g} s, "
                                    f"got {period:g}")
        return hold

    @property
    def acts_on_plant(self) -> bool:
        """Sampled control, saturation or measurement noise is set: the run needs the stage with the
        plant options (friction, the fourth, is a property of the scenario's arm)."""
        return self.control_period is not None or self.torque_limit is not None or self.noise > 0

    def torque_limits(self, n: int) -> np.ndarray | None:
        """The per-joint torque limits; one limit is every joint's.

        Parameters
        ----------
        n : int
            Number of joints of the arm.

        Returns
        -------
        numpy.ndarray or None
            Shape ``(n,)`` (N m or N, ``inf``: that joint unlimited); None: no saturation.

        Raises
        ------
        InvalidInputError
            If :attr:`torque_limit` has neither one nor ``n`` values.

        Examples
        --------
        >>> RunOptions(torque_limit=50.0).torque_limits(2).tolist()
        [50.0, 50.0]
        >>> RunOptions().torque_limits(2) is None
        True
        """
        if self.torque_limit is None:
            return None
        if len(self.torque_limit) not in (1, n):
            raise InvalidInputError(f"torque_limit must be one number > 0 or {n} (one per joint), "
                                    f"got {len(self.torque_limit)}")
        return np.array(np.broadcast_to(np.asarray(self.torque_limit, dtype=float), (n,)))

    @classmethod
    def of(cls, options: RunOptions | None = None, **keywords) -> RunOptions:
        """``options`` with ``keywords`` replacing fields.

        Parameters
        ----------
        options : RunOptions or None
            The options to start from; None: the defaults.
        **keywords
            Field names of :class:`RunOptions` and their new values (each checked by its rule).

        Returns
        -------
        RunOptions

        Raises
        ------
        TypeError
            If a keyword is not a field (as a function called with an unknown keyword).
        InvalidInputError
            If a value breaks its field's rule.

        Examples
        --------
        >>> RunOptions.of(RunOptions(dt=2e-3), record_every=5).dt
        0.002
        """
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(keywords) - names)
        if unknown:
            raise TypeError(f"simulate() got unexpected keyword argument(s) {', '.join(unknown)} "
                            f"(run options: {', '.join(sorted(names))})")
        if options is None:
            return cls(**keywords)
        return dataclasses.replace(options, **keywords) if keywords else options

    def to_dict(self) -> dict:
        """Every field by name, for JSON.

        Returns
        -------
        dict
            Field name to value (a tuple of torque limits as a list).
        """
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}
