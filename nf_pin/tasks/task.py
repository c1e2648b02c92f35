"""A task file: what one closed-loop run is asked to do, as data (docs/tasks.md).

A :class:`Task` mirrors the TOML file table by table: ``[task]`` (name, arm, duration),
``[reference]`` (:class:`TaskReference`, the sum of sinusoids of Eq. (31)'s form),
``[initial]`` (:class:`TaskInitial`, the deviation of Eq. (32)), ``[plant]`` (:class:`TaskPlant`:
payload, mass scale, noise, friction, torque limit) and ``[[plant.disturbance]]``
(:class:`DisturbanceStep`). Every field carries its rule (:class:`Key`) in its metadata, and one
walker (:func:`_read`) checks a file against them; the rules that need the arm (one value per
joint, the joint and velocity limits) are checked by :meth:`Task.check`. Every problem is one
:class:`TaskFileError` line naming the file and the key.

Arm-generic values: an absent ``[reference]`` is the arm's Eq. (31) pattern
(:func:`~nf_pin.simulation.paper_trajectory`), an absent ``[initial]`` Eq. (32)'s
(:func:`~nf_pin.simulation.paper_initial_state`), ``payload = "fig4"`` Fig. 4's payload as carried
to the arm (:func:`~nf_pin.simulation.scenarios.scenario_payload`) and ``torque = "fig3"`` Fig. 3's
disturbance (:func:`~nf_pin.simulation.scenarios.scenario_disturbance`); the shipped ``fig2``,
``fig3`` and ``fig4`` tasks are written so and give ``--scenario``'s numbers on every arm.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from nf_pin.checks import is_number, suggest
from nf_pin.controllers.trajectory import SinusoidTrajectory, paper_initial_state, paper_trajectory
from nf_pin.exceptions import InvalidInputError
from nf_pin.simulation import PlantSettings, Scenario
from nf_pin.simulation.scenarios import StepDisturbance, scenario_disturbance, scenario_payload

__all__ = ["Task", "TaskReference", "TaskInitial", "TaskPlant", "DisturbanceStep", "TaskFileError", "Key",
           "load_task", "load_tasks", "parse_task", "shipped_task_path", "SHIPPED_TASKS", "SHIPPED_DIR", "SPLITS"]

SHIPPED_DIR = Path(__file__).resolve().parent / "shipped"
#: The paper's three cases as task files (``nf_pin/tasks/shipped``).
SHIPPED_TASKS = ("fig2", "fig3", "fig4")
#: The splits a task can belong to (``task.split``): tuned on, or held back for judging.
SPLITS = ("train", "test")
#: Sampling step (s) of the reference when it is checked against the joint and velocity limits.
_CHECK_STEP = 1e-3
#: Relative slack of those checks (rounding of a file's decimals).
_SLACK = 1e-9


class TaskFileError(InvalidInputError):
    """A task file is unreadable or describes a task the arm cannot run: one line naming the key."""


def _fail(where: str, key: str, problem: str) -> NoReturn:
    raise TaskFileError(f"{where}: {key}: {problem}" if where else f"{key}: {problem}")


# ------------------------------------------------------------------------------ the rules
@dataclass(frozen=True)
class Key:
    """The rule of one key of a task file.

    Attributes
    ----------
    kind : str
        ``number`` (finite), ``whole``, ``text``, ``split`` (one of :data:`SPLITS`), ``joints`` (one
        finite number per joint), ``per_joint_k`` (one row of K finite numbers per joint),
        ``scalar_or_joints`` (a number, or one per joint), ``payload`` (a number or ``"fig4"``),
        ``torque`` (one number per joint, one for all, or ``"fig3"``), ``torque_limit`` (``"none"``,
        ``"urdf"``, a number > 0 or one per joint), ``steps`` (an array of ``[[plant.disturbance]]`` tables).
    low : float or None
        Lower bound (``strict``: excluded) of every number.
    unit : str
    """

    kind: str
    low: float | None = None
    strict: bool = False
    unit: str = ""

    def bound(self) -> str:
        rule = "" if self.low is None else f" {'>' if self.strict else '>='} {self.low:g}"
        return rule + (f" ({self.unit})" if self.unit else "")

    def describe(self) -> str:
        return {"number": f"a finite number{self.bound()}", "whole": "a whole number >= 0", "text": "a string",
                "split": " or ".join(f'"{x}"' for x in SPLITS),
                "joints": f"a list of finite numbers, one per joint{self.bound()}",
                "per_joint_k": f"a list of rows of finite numbers, one row per joint{self.bound()}",
                "scalar_or_joints": f"a finite number or one per joint{self.bound()}",
                "payload": 'a finite number >= 0 (kg) or "fig4"',
                "torque": 'a list of finite numbers, one per joint (N m), one number for every joint, or "fig3"',
                "torque_limit": '"none", "urdf", a number > 0 or one per joint (N m)',
                "steps": "an array of [[plant.disturbance]] tables"}[self.kind]

    def _number_ok(self, x) -> bool:
        if not is_number(x) or not math.isfinite(float(x)):
            return False
        return self.low is None or x > self.low or (not self.strict and x == self.low)

    def check(self, where: str, key: str, value):
        """``value`` converted (floats, tuples of floats) if it follows the rule, else one line."""
        kind = self.kind
        if kind == "text" and isinstance(value, str):
            return value
        if kind == "split" and value in SPLITS:
            return value
        if kind == "whole" and isinstance(value, int) and not isinstance(value, bool) and value >= 0:
            return value
        if kind == "number" and self._number_ok(value):
            return float(value)
        if kind == "payload" and (value == "fig4" or (is_number(value) and self._number_ok(value))):
            return value if isinstance(value, str) else float(value)
        if kind == "torque" and value == "fig3":
            return value
        if kind == "torque_limit":
            if isinstance(value, str) and value.lower() in ("none", "urdf"):
                return value.lower()
            if is_number(value) and math.isfinite(value) and value > 0:
                return float(value)
            if isinstance(value, list) and value and all(is_number(x) and math.isfinite(x) and x > 0 for x in value):
                return tuple(float(x) for x in value)
        if kind in ("scalar_or_joints", "torque") and is_number(value):
            if self._number_ok(value):
                return float(value)
        if kind in ("joints", "scalar_or_joints", "torque") and isinstance(value, list) and value:
            for i, x in enumerate(value):
                if not self._number_ok(x):
                    _fail(where, f"{key}[{i}]", f"must be a finite number{self.bound()}, got {x!r}")
            return tuple(float(x) for x in value)
        if kind == "per_joint_k" and isinstance(value, list) and value and all(isinstance(r, list) for r in value):
            widths = {len(r) for r in value}
            if len(widths) != 1 or 0 in widths:
                _fail(where, key, f"every row must have the same number (>= 1) of terms, got {sorted(widths)}")
            for i, row in enumerate(value):
                for k, x in enumerate(row):
                    if not self._number_ok(x):
                        _fail(where, f"{key}[{i}][{k}]", f"must be a finite number{self.bound()}, got {x!r}")
            return tuple(tuple(float(x) for x in row) for row in value)
        if kind == "steps" and isinstance(value, list) and all(isinstance(s, dict) for s in value):
            return tuple(_read(DisturbanceStep, s, where, f"{key}[{i}].") for i, s in enumerate(value))
        if is_number(value) and not math.isfinite(float(value)):
            _fail(where, key, f"must be finite: {self.describe()}, got {value!r}")
        _fail(where, key, f"must be {self.describe()}, got {value!r}")


def _key(default: Any = dataclasses.MISSING, **rule) -> Any:
    return field(default=default, metadata={"key": Key(**rule)})


def _read(cls, data, where: str, prefix: str = ""):
    """``cls(**data)`` with every key checked by its field's :class:`Key`; unknown keys refused."""
    if not isinstance(data, dict):
        _fail(where, prefix.rstrip(".") or "task", "must be a TOML table")
    fields = {f.name: f for f in dataclasses.fields(cls) if "key" in f.metadata}
    for key in data:
        if key not in fields:
            _fail(where, prefix + key, f"unknown key{suggest(key, fields)}; known keys: {', '.join(fields)}")
    values = {}
    for name, f in fields.items():
        if name in data:
            values[name] = f.metadata["key"].check(where, prefix + name, data[name])
        elif f.default is dataclasses.MISSING:
            _fail(where, prefix + name, f"missing: give {f.metadata['key'].describe()}")
    return cls(**values)


# ------------------------------------------------------------------------------ the tables
@dataclass(frozen=True)
class TaskReference:
    r"""``[reference]``: :math:`q_{d,j}(t) = o_j + a_j \sum_k \sin(\omega_{jk} t + \phi_{jk})` (Eq. (31)'s form).

    Attributes
    ----------
    offset, amplitude : tuple of n floats (rad or m)
    omegas : n rows of K angular frequencies (rad/s)
    phases : n rows of K phases (rad); default 0.
    """

    offset: tuple = _key(kind="joints", unit="rad")
    amplitude: tuple = _key(kind="joints", unit="rad")
    omegas: tuple = _key(kind="per_joint_k", unit="rad/s")
    phases: tuple | None = _key(None, kind="per_joint_k", unit="rad")

    def trajectory(self) -> SinusoidTrajectory:
        """The reference as the simulator's desired trajectory (phases 0 when absent).

        Returns
        -------
        SinusoidTrajectory
        """
        omegas = np.array(self.omegas, dtype=float)
        phases = np.zeros_like(omegas) if self.phases is None else np.array(self.phases, dtype=float)
        return SinusoidTrajectory(offset=np.array(self.offset, dtype=float),
                                  amplitude=np.array(self.amplitude, dtype=float), omegas=omegas, phases=phases)


@dataclass(frozen=True)
class TaskInitial:
    r"""``[initial]``: ``q(0) - q_d(0)`` and ``q'(0) - q_d'(0)``; ``q(0)`` is clipped to the joint limits.

    An absent key is Eq. (32)'s pattern for that joint (as :func:`paper_initial_state`).

    Attributes
    ----------
    dq : tuple of n floats or None
        Initial position error :math:`q(0) - q_d(0)` (rad or m), one per joint; None: Eq. (32)'s.
    dv : tuple of n floats or None
        Initial velocity error :math:`\dot q(0) - \dot q_d(0)` (rad/s or m/s), one per joint;
        None: Eq. (32)'s.
    """

    dq: tuple | None = _key(None, kind="joints", unit="rad")
    dv: tuple | None = _key(None, kind="joints", unit="rad/s")


@dataclass(frozen=True)
class DisturbanceStep:
    """``[[plant.disturbance]]``: ``torque`` added at the joints for ``onset <= t < until``.

    Attributes
    ----------
    torque : float, tuple of n floats or str
        One value per joint (N m), one for every joint, or ``"fig3"`` (Fig. 3's 100 N m as carried
        to the arm, :func:`scenario_disturbance`).
    onset : float
        Time the step starts (s), default 0.
    until : float
        Time the step ends (s, excluded), default ``inf`` (the step lasts to the end of the run).

    Raises
    ------
    TaskFileError
        If ``until <= onset``.
    """

    torque: float | tuple | str = _key(kind="torque", unit="N m")
    onset: float = _key(0.0, kind="number", low=0.0, unit="s")
    until: float = _key(math.inf, kind="number", low=0.0, unit="s")

    def __post_init__(self) -> None:
        if self.until <= self.onset:
            raise TaskFileError(f"plant.disturbance: until ({self.until:g} s) must be after onset ({self.onset:g} s)")

    def torque_on(self, arm) -> np.ndarray:
        """The step's joint torques on ``arm``.

        Parameters
        ----------
        arm : Arm
            The nominal arm (``"fig3"`` is carried to it, one number is repeated over its joints).

        Returns
        -------
        numpy.ndarray
            Shape ``(arm.n,)``, N m (or N for a prismatic joint).
        """
        if isinstance(self.torque, str):
            return scenario_disturbance(arm)
        return np.broadcast_to(np.asarray(self.torque, dtype=float), (arm.n,)).copy()

    def to_dict(self) -> dict:
        """The ``[[plant.disturbance]]`` table of this step.

        Returns
        -------
        dict
            ``torque`` and ``onset``, and ``until`` when it is finite.
        """
        out: dict = {"torque": self.torque if isinstance(self.torque, (str, float)) else list(self.torque),
                     "onset": self.onset}
        if math.isfinite(self.until):
            out["until"] = self.until
        return out


@dataclass(frozen=True)
class TaskPlant:
    """``[plant]``: what the simulated plant is (the controllers keep the nominal arm).

    Attributes
    ----------
    payload : float or ``"fig4"``
        Point mass at the tool (kg), added after the mass scale.
    mass_scale : float or n floats
        Every link's mass and rotational inertia about its COM times this
        (:meth:`~nf_pin.arm.Arm.with_mass_scale`).
    noise, noise_seed : measurement noise std on (q, q') seen by the controller, and its seed.
    friction_viscous, friction_coulomb : N m s/rad and N m, one or one per joint.
    torque_limit : ``"none"``, ``"urdf"`` or numbers (N m): actuator saturation.
    disturbance : tuple of :class:`DisturbanceStep` (they add up).
    """

    payload: float | str = _key(0.0, kind="payload")
    mass_scale: float | tuple = _key(1.0, kind="scalar_or_joints", low=0.0, strict=True)
    noise: float = _key(0.0, kind="number", low=0.0, unit="rad, rad/s")
    noise_seed: int = _key(0, kind="whole")
    friction_viscous: float | tuple = _key(0.0, kind="scalar_or_joints", low=0.0, unit="N m s/rad")
    friction_coulomb: float | tuple = _key(0.0, kind="scalar_or_joints", low=0.0, unit="N m")
    torque_limit: str | float | tuple = _key("none", kind="torque_limit")
    disturbance: tuple = _key((), kind="steps")

    def settings(self) -> PlantSettings:
        """The realistic plant of the simulator: this table's noise, friction and torque limit.

        Returns
        -------
        PlantSettings
            :class:`~nf_pin.simulation.PlantSettings` with None for every effect the table leaves
            out (no friction when both friction coefficients are 0).
        """
        friction = any(np.any(np.asarray(v) != 0) for v in (self.friction_viscous, self.friction_coulomb))
        return PlantSettings(torque_limit=None if self.torque_limit == "none" else self.torque_limit,
                             noise=self.noise or None, noise_seed=self.noise_seed,
                             friction_viscous=self.friction_viscous if friction else None,
                             friction_coulomb=self.friction_coulomb if friction else None)

    def to_dict(self) -> dict:
        """The ``[plant]`` table: the keys that differ from their defaults.

        Returns
        -------
        dict
            Key to value (lists for per-joint values, a list of tables for ``disturbance``).
        """
        out: dict = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v == f.default:
                continue
            if f.name == "disturbance":
                out[f.name] = [s.to_dict() for s in v]
            else:
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


@dataclass(frozen=True)
class Task:
    """One task file (module docstring): ``[task]`` keys, then the other tables.

    Attributes
    ----------
    name : str
        A label for tables (default: the file's stem).
    arm : str or None
        The arm the task was written for (informative: the command's ARM wins).
    duration : float
        Simulated seconds.
    split : str or None
        The suite's split the task was drawn for (``train`` or ``test``, :func:`~nf_pin.tasks.make_suite`);
        None for a task written by hand. ``nf-pin tune`` refuses a ``test`` task.
    reference : TaskReference or None
        None: the arm's Eq. (31) pattern.
    initial : TaskInitial
    plant : TaskPlant
    """

    name: str = _key("", kind="text")
    arm: str | None = _key(None, kind="text")
    duration: float = _key(50.0, kind="number", low=0.0, strict=True, unit="s")
    split: str | None = _key(None, kind="split")
    reference: TaskReference | None = None
    initial: TaskInitial = field(default_factory=TaskInitial)
    plant: TaskPlant = field(default_factory=TaskPlant)

    # -------------------------------------------------------------- data
    def to_dict(self) -> dict:
        """The TOML tables as a dict (absent tables and default keys left out); :meth:`from_dict` reads it.

        Returns
        -------
        dict
            Table name (``task``, ``reference``, ``initial``, ``plant``) to its keys.
        """
        head = {k: v for k, v in (("name", self.name), ("arm", self.arm), ("duration", self.duration),
                                  ("split", self.split)) if v not in ("", None)}
        out: dict = {"task": head}
        if self.reference is not None:
            ref = {k: _plain(v) for k, v in dataclasses.asdict(self.reference).items() if v is not None}
            out["reference"] = ref
        init = {k: list(v) for k, v in dataclasses.asdict(self.initial).items() if v is not None}
        if init:
            out["initial"] = init
        plant = self.plant.to_dict()
        if plant:
            out["plant"] = plant
        return out

    @classmethod
    def from_dict(cls, data, *, where: str = "") -> Task:
        """The task of a parsed file (or of :meth:`to_dict`).

        Parameters
        ----------
        data : dict
            The file's tables, as :func:`tomllib.loads` gives them.
        where : str
            The file's name, put at the start of an error's line.

        Returns
        -------
        Task

        Raises
        ------
        TaskFileError
            One line naming the unknown table, the unknown or missing key, or the bad value.
        """
        if not isinstance(data, dict):
            _fail(where, "task", "must be a TOML document of tables")
        for key in data:
            if key not in _TABLES:
                _fail(where, key, f"unknown table{suggest(key, _TABLES)}; known tables: {', '.join(_TABLES)}")
        head = _read(cls, data.get("task", {}), where, "task.")  # the [task] keys: the fields with a Key
        try:
            return dataclasses.replace(
                head, reference=_read(TaskReference, data["reference"], where, "reference.")
                if "reference" in data else None,
                initial=_read(TaskInitial, data.get("initial", {}), where, "initial."),
                plant=_read(TaskPlant, data.get("plant", {}), where, "plant."))
        except TaskFileError as exc:
            if where and not str(exc).startswith(where):
                raise TaskFileError(f"{where}: {exc}") from None
            raise

    def to_toml(self) -> str:
        """The task file's text (floats written exactly: :func:`load_task` gives this task back).

        Returns
        -------
        str
            TOML text.
        """
        return _toml(self.to_dict())

    # -------------------------------------------------------------- the arm
    def check(self, arm, *, where: str = "", duration: float | None = None) -> None:
        """Check the rules that need the arm.

        One value per joint, the reference inside the joint limits and under the URDF velocity
        limits (sampled every 1 ms over ``duration``), and the plant settings valid for the arm.

        Parameters
        ----------
        arm : Arm
            The nominal arm the task runs on.
        where : str
            The file's name, put at the start of an error's line.
        duration : float or None
            Seconds of reference to check (s); None: the task's ``duration``.

        Raises
        ------
        TaskFileError
            One line naming the key that does not fit the arm.
        """
        n, name = arm.n, arm.name

        def joints(key: str, value, rows: bool = False) -> None:
            if value is None or isinstance(value, (str, float)):
                return
            if len(value) != n:
                what = "rows" if rows else "values"
                _fail(where, key, f"needs {n} {what} (one per joint of '{name}'), got {len(value)}")

        ref = self.reference
        if ref is not None:
            for k in ("offset", "amplitude"):
                joints(f"reference.{k}", getattr(ref, k))
            joints("reference.omegas", ref.omegas, rows=True)
            if ref.phases is not None:
                joints("reference.phases", ref.phases, rows=True)
                if np.shape(ref.phases) != np.shape(ref.omegas):
                    _fail(where, "reference.phases", f"must have the shape of reference.omegas "
                                                     f"{np.shape(ref.omegas)}, got {np.shape(ref.phases)}")
            self._check_reference(arm, where, self.duration if duration is None else float(duration))
        joints("initial.dq", self.initial.dq)
        joints("initial.dv", self.initial.dv)
        p = self.plant
        for k in ("mass_scale", "friction_viscous", "friction_coulomb"):
            joints(f"plant.{k}", getattr(p, k))
        if isinstance(p.torque_limit, tuple):
            joints("plant.torque_limit", p.torque_limit)
        for i, step in enumerate(p.disturbance):
            joints(f"plant.disturbance[{i}].torque", step.torque)
        try:
            p.settings().check(arm)
        except InvalidInputError as exc:
            _fail(where, "plant", str(exc))

    def _check_reference(self, arm, where: str, duration: float) -> None:
        assert self.reference is not None
        traj = self.reference.trajectory()
        t = np.arange(0.0, duration + _CHECK_STEP, _CHECK_STEP)
        q, v, _ = traj.evaluate(t)
        lower, upper = arm.position_limits
        span = np.maximum(upper - lower, 1.0)
        for j in range(arm.n):
            lo, hi = float(q[:, j].min()), float(q[:, j].max())
            if lo < lower[j] - _SLACK * span[j] or hi > upper[j] + _SLACK * span[j]:
                _fail(where, "reference", f"joint {j + 1} ({arm.joint_names[j]}) goes to [{lo:.4g}, {hi:.4g}], "
                                          f"outside its limits [{lower[j]:.4g}, {upper[j]:.4g}]: reduce the "
                                          "amplitude or move the offset")
        vlim = arm.velocity_limits
        for j in range(arm.n):
            peak = float(np.abs(v[:, j]).max())
            if np.isfinite(vlim[j]) and vlim[j] > 0 and peak > vlim[j] * (1 + _SLACK):
                _fail(where, "reference", f"joint {j + 1} ({arm.joint_names[j]}) moves at up to {peak:.4g}, above "
                                          f"its URDF velocity limit {vlim[j]:.4g}: reduce the amplitude or the "
                                          "frequencies")

    def trajectory(self, arm) -> SinusoidTrajectory:
        """The desired trajectory on ``arm``: the file's reference, or the arm's Eq. (31).

        Parameters
        ----------
        arm : Arm
            The nominal arm (used when the task has no ``[reference]``).

        Returns
        -------
        SinusoidTrajectory
        """
        return paper_trajectory(arm) if self.reference is None else self.reference.trajectory()

    def scenario(self, arm, *, duration: float | None = None, where: str = "") -> Scenario:
        r"""The :class:`~nf_pin.simulation.Scenario` of this task on the nominal ``arm``.

        The plant: ``arm`` with its links' masses and inertias times ``mass_scale``
        (:meth:`~nf_pin.arm.Arm.with_mass_scale`), then the payload at the tool; the disturbance steps
        (:class:`~nf_pin.simulation.scenarios.StepDisturbance`). Noise, friction and the torque limit are
        the simulator's realistic plant: :meth:`plant_settings`, applied by the caller (the CLI, the
        batch runner) as for ``--scenario``.

        Parameters
        ----------
        arm : Arm
            The nominal arm (the controllers' model).
        duration : float or None
            Simulated seconds (s); None: the task's ``duration``.
        where : str
            The file's name, put at the start of an error's line.

        Returns
        -------
        Scenario
            The plant, the trajectory, :math:`q(0)`, :math:`\dot q(0)`, the duration and the disturbance.

        Raises
        ------
        TaskFileError
            If the task does not fit ``arm`` (:meth:`check`).
        """
        self.check(arm, where=where, duration=duration)
        traj = self.trajectory(arm)
        if self.initial.dq is None and self.initial.dv is None:
            q0, v0 = paper_initial_state(arm, traj)
        else:
            p0, pv0 = paper_initial_state(arm, traj)
            qd0, vd0, _ = traj.evaluate(0.0)
            lower, upper = arm.position_limits
            q0 = p0 if self.initial.dq is None else np.clip(qd0 + np.asarray(self.initial.dq), lower, upper)
            v0 = pv0 if self.initial.dv is None else vd0 + np.asarray(self.initial.dv)
        p = self.plant
        plant = arm
        if np.any(np.asarray(p.mass_scale) != 1.0):
            plant = plant.with_mass_scale(p.mass_scale)
        payload = scenario_payload(arm) if p.payload == "fig4" else float(p.payload)
        if payload > 0:
            plant = plant.with_payload(payload)
        disturbance = None
        if p.disturbance:
            disturbance = StepDisturbance(torques=np.stack([s.torque_on(arm) for s in p.disturbance]),
                                          onsets=np.array([s.onset for s in p.disturbance]),
                                          untils=np.array([s.until for s in p.disturbance]))
        return Scenario(name=self.name or "task", plant=plant, trajectory=traj, q0=np.asarray(q0, dtype=float),
                        v0=np.asarray(v0, dtype=float), duration=float(self.duration if duration is None else duration),
                        disturbance=disturbance, description=self.describe(payload))

    def plant_settings(self, override: PlantSettings | None = None) -> PlantSettings:
        """The task's noise, friction and torque limit as the simulator's :class:`PlantSettings`.

        Parameters
        ----------
        override : PlantSettings or None
            Settings given besides the task (the CLI's ``--noise``, ``--friction``,
            ``--torque-limit``; a job's ``plant``): each field it sets wins; ``noise_seed`` goes
            with ``noise``.

        Returns
        -------
        PlantSettings
        """
        settings = self.plant.settings()
        if override is None:
            return settings
        own = {k: v for k, v in dataclasses.asdict(override).items() if v is not None and k != "noise_seed"}
        if "noise" in own:
            own["noise_seed"] = override.noise_seed
        return dataclasses.replace(settings, **own)

    def describe(self, payload: float | None = None) -> str:
        """One line: the reference and what the plant changes.

        Parameters
        ----------
        payload : float or None
            The payload as carried to the arm (kg); None: the file's ``payload`` value.

        Returns
        -------
        str
        """
        p = self.plant
        parts = ["Eq. (31) reference" if self.reference is None else "own reference"]
        mass = payload if payload is not None else p.payload
        if mass not in (0.0, "0"):
            parts.append(f"payload {mass:.4g} kg" if isinstance(mass, float) else f"payload {mass}")
        if np.any(np.asarray(p.mass_scale) != 1.0):
            parts.append(f"mass x {np.round(np.asarray(p.mass_scale), 3).tolist()}")
        if p.disturbance:
            parts.append(f"{len(p.disturbance)} disturbance step{'s' * (len(p.disturbance) > 1)}")
        if p.noise:
            parts.append(f"noise {p.noise:g}")
        if p.settings().friction_viscous is not None:
            parts.append("friction")
        if p.torque_limit != "none":
            parts.append(f"torque limit {p.torque_limit}")
        return ", ".join(parts)

    def __repr__(self) -> str:
        return f"Task({self.name or 'unnamed'}: {self.duration:g} s, {self.describe()})"


_TABLES = ("task", "reference", "initial", "plant")


def _plain(v):
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


# ------------------------------------------------------------------------------ TOML
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")


def _toml(data: dict) -> str:
    lines: list[str] = []
    for table, body in data.items():
        steps = body.get("disturbance", []) if table == "plant" else []
        lines.append(f"[{table}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items() if not (table == "plant" and k == "disturbance")]
        for step in steps:
            lines += ["", "[[plant.disturbance]]"] + [f"{k} = {_toml_value(v)}" for k, v in step.items()]
        lines.append("")
    return "\n".join(lines)


def parse_task(text: str, *, where: str = "") -> Task:
    """The task of a task file's text.

    Parameters
    ----------
    text : str
        TOML text of a task file.
    where : str
        The file's name: put at the start of an error's line, and the task's name when the file
        gives none.

    Returns
    -------
    Task

    Raises
    ------
    TaskFileError
        If the text is not TOML or breaks a rule of the file (one line naming the key).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TaskFileError(f"{where or 'task'}: invalid TOML: {str(exc).splitlines()[0]}") from None
    task = Task.from_dict(data, where=where)
    if not task.name and where:
        task = dataclasses.replace(task, name=Path(where).stem)
    return task


def shipped_task_path(name: str) -> Path | None:
    """The shipped task file ``name`` (``fig2`` or ``fig2.toml``), or None.

    Parameters
    ----------
    name : str
        One of :data:`SHIPPED_TASKS`, with or without ``.toml``.

    Returns
    -------
    pathlib.Path or None
        The file in ``nf_pin/tasks/shipped``; None when ``name`` is not a shipped task.

    Examples
    --------
    >>> shipped_task_path("fig3.toml").name
    'fig3.toml'
    >>> shipped_task_path("fig9") is None
    True
    """
    stem = name[:-5] if name.endswith(".toml") else name
    return SHIPPED_DIR / f"{stem}.toml" if stem in SHIPPED_TASKS else None


def load_task(path) -> Task:
    """Read a task file; a name of :data:`SHIPPED_TASKS` that is not a file is the shipped task.

    Parameters
    ----------
    path : str or os.PathLike
        The task file, or a shipped task's name (``fig2``, ``fig3``, ``fig4``).

    Returns
    -------
    Task
        Named after the file's stem when the file gives no ``task.name``.

    Raises
    ------
    TaskFileError
        If the file is missing, a folder, not UTF-8 text, or not a valid task file.

    Examples
    --------
    >>> task = load_task("fig3")
    >>> task.name, len(task.plant.disturbance)
    ('fig3', 1)
    """
    p = Path(path).expanduser()
    if not p.is_file() and shipped_task_path(str(path)) is not None:
        p = shipped_task_path(str(path))  # type: ignore[assignment]
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        shipped = ", ".join(SHIPPED_TASKS)
        raise TaskFileError(f"task file {path} does not exist (shipped tasks: {shipped})") from None
    except IsADirectoryError:
        raise TaskFileError(f"task file {path} is a folder: give a .toml file (or --tasks DIR)") from None
    except UnicodeDecodeError:
        raise TaskFileError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise TaskFileError(f"cannot read task file {path}: {exc.strerror or exc}") from None
    return parse_task(text, where=str(path))


def load_tasks(folder) -> list[Task]:
    """Every ``*.toml`` task file of ``folder``, in name order.

    Parameters
    ----------
    folder : str or os.PathLike
        A folder holding task files (``nf-pin tasks suite`` writes one).

    Returns
    -------
    list of Task

    Raises
    ------
    TaskFileError
        If ``folder`` is not a folder, holds no ``*.toml`` file, holds a bad task file, or two of
        its tasks have the same name.
    """
    d = Path(folder).expanduser()
    if not d.is_dir():
        raise TaskFileError(f"--tasks {folder} is not a folder of task files")
    files = sorted(d.glob("*.toml"))
    if not files:
        raise TaskFileError(f"--tasks {folder} holds no *.toml task file")
    tasks = [load_task(f) for f in files]
    seen: dict[str, Path] = {}
    for f, t in zip(files, tasks):
        if t.name in seen:
            raise TaskFileError(f"{f}: task.name: '{t.name}' is also the name of {seen[t.name]}: names must differ")
        seen[t.name] = f
    return tasks
