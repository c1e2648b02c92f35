"""A parameter sweep described in a TOML file: :class:`SweepSpec`, :func:`load_spec`.

A spec names the arm, the controllers, the base scenario (``fig2``, ``fig3`` or ``fig4``), the
duration and step, and the values of each swept parameter, either on a grid (Cartesian product)
or drawn at random (``samples`` draws from a seeded generator). The whole file is checked by
:func:`load_spec` before anything runs: every problem is one line naming the file and the key.

The checks are declarative: each TOML table is a dataclass (``_SpecFile``, ``_Grid``, ...) whose
fields carry a :class:`~nf_pin.sweep.schema.Rule` (type, bounds, allowed values), walked by the
one validator :func:`~nf_pin.sweep.schema.read_table`; the values of each swept parameter follow
its entry in :data:`~nf_pin.sweep.parameters.PARAMETER_TABLE`. What relates several keys (``dt``
at most ``duration``, ``samples`` only in random mode, a parameter some controller uses, ...) is
checked after, in :func:`_build`.

Example (``experiments/sweep_payload_disturbance.toml`` is a documented one)::

    arm = "two_link"
    scenario = "fig3"
    duration = 20.0
    controllers = ["nf", "pd"]
    # lock_joints = ["joint2"]                      # optional: joints fixed at their neutral position

    [parameters]
    payload = {start = 0.0, stop = 8.0, num = 5}     # kg at the tool, unknown to the controller
    disturbance = [0.0, 50.0, 100.0, 150.0]         # N m at every joint ...
    onset = 3.0                                     # ... from t >= 3 s
    noise = [0.0, 1e-3]                             # measurement noise std on q, q' (rad, rad/s)

    [plant]                                         # fixed for every point, optional
    torque_limit = "urdf"                           # actuator saturation: "urdf", "none", N m, or per joint
    noise_seed = 0

:meth:`SweepSpec.points` lists the points in a deterministic order, each with a stable
``point_id``: a hash of everything that determines its result (controller, its parameters and
options, arm, locked joints, scenario, duration, dt, identification settings), so a re-run can skip the points
already done.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nf_pin.arm import Arm
from nf_pin.checks import is_number
from nf_pin.controllers.registry import CONTROLLERS
from nf_pin.controllers.resolve import check_option_names, option_names
from nf_pin.exceptions import InvalidInputError, NfPinError, SizeLimitError
from nf_pin.limits import SWEEP_POINTS, Limit, check_steps
from nf_pin.simulation import SCENARIOS
from nf_pin.sweep.parameters import (
    CONTROLLER_NAMES,
    CONTROLLER_PARAMETERS,
    IDENTIFICATION_SETTINGS,
    MODEL_CONTROLLERS,
    OPTION_NAMES,
    PARAMETER_TABLE,
    PARAMETERS,
    PLANT_PARAMETERS,
    Parameter,
)
from nf_pin.sweep.schema import Rule, SweepSpecError, fail, read_table, rule, suggest

__all__ = [
    "CONTROLLER_NAMES", "CONTROLLER_PARAMETERS", "MODEL_CONTROLLERS", "OPTION_NAMES", "PARAMETERS",
    "PLANT_PARAMETERS", "Parameter", "SweepPoint", "SweepSpec", "SweepSpecError", "load_spec",
]

#: Rules of the identification settings checked here (the others are checked by ``identify``).
_IDENTIFICATION_RULES = {"rules": Rule("whole", low=1), "seed": Rule("whole", low=0)}
_PLAIN = Rule("plain")
_WHOLE_STEP = Rule("whole", low=0, strict=True)


# ---------------------------------------------------------------------- the file's tables
@dataclass(kw_only=True)
class _SpecFile:
    """The top-level keys of a spec file, each with its rule (checked by :func:`read_table`)."""

    arm: str = rule("two_link", kind="name", what="a built-in arm name or a URDF path")
    lock_joints: tuple = rule((), kind="names", what="a list of the arm's joint names, e.g. [\"wrist_3_joint\"]")
    scenario: str = rule("fig2", kind="choice", choices=SCENARIOS, what="scenario")
    duration: float = rule(kind="number", low=0.0, strict=True, unit="s",
                           missing="give the simulated seconds per point, e.g. duration = 20.0")
    dt: float = rule(1e-3, kind="number", low=0.0, strict=True, unit="s")
    controllers: tuple = rule(kind="choices", choices=CONTROLLER_NAMES, what="controller",
                              missing=f"list the controllers to run, e.g. [\"nf\", \"pd\"] "
                                      f"(known: {', '.join(CONTROLLER_NAMES)})")
    mode: str = rule("grid", kind="choice", choices=("grid", "random"), what="mode")
    samples: int | None = rule(None, kind="whole", low=1)  # required in random mode: checked by _build
    seed: int = rule(0, kind="whole", low=0)
    parameters: dict = rule({}, kind="table", what="a table [parameters] of name = values")
    identification: dict = rule({}, kind="table", what="a table [identification] of settings")
    options: dict = rule({}, kind="table", what="tables [options.<controller>] of fixed controller options")
    plant: dict = rule({}, kind="table", what="a table [plant] of torque_limit, noise_seed")
    figure: dict | None = rule(None, kind="table",
                               what="a table with x = \"<parameter>\" and optionally y = \"<parameter>\"")
    name: str | None = rule(None, kind="text")
    description: str = rule("", kind="text")


@dataclass(kw_only=True)
class _Figure:
    """``[figure]``: the two parameters of the summary heat map."""

    x: str = rule(kind="name", what="a parameter name", missing="give x = \"<parameter>\"")
    y: str | None = rule(None, kind="name", what="a parameter name")


@dataclass(kw_only=True)
class _Grid:
    """A grid range ``{start, stop, num}`` or ``{start, stop, step}`` (start, stop: the parameter's rule)."""

    start: float = rule(kind="number")
    stop: float = rule(kind="number")
    num: int | None = rule(None, kind="whole")
    step: float | None = rule(None, kind="number", low=0.0, strict=True)


@dataclass(kw_only=True)
class _Uniform:
    """A random range ``{low, high[, log]}``: uniform, or log-uniform with ``log = true``."""

    low: float = rule(kind="number")
    high: float = rule(kind="number")
    log: bool = rule(False, kind="bool")


@dataclass(kw_only=True)
class _Choices:
    """A random range ``{choices = [...]}``: values drawn uniformly."""

    choices: list = rule(kind="list", what="a list of values")


@dataclass(frozen=True)
class _Plant:
    """``[plant]``: fixed settings of the simulated plant for every point (:mod:`nf_pin.simulation.plant`)."""

    torque_limit: object = rule(None, kind="plain", what="'urdf', 'none', a number > 0 or one per joint (N m)")
    noise_seed: int = rule(0, kind="whole", low=0)


@dataclass(frozen=True)
class ParameterRange:
    """The values of one parameter.

    Grid mode: ``values`` (one or more). Random mode: either ``values`` (choices drawn
    uniformly) or ``low``/``high`` (uniform, log-uniform with ``log``; integers for
    ``identification_seed``).
    """

    name: str
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False

    @property
    def swept(self) -> bool:
        """True when the parameter takes more than one value."""
        return self.values is None or len(self.values) > 1

    def to_dict(self) -> dict:
        if self.values is not None:
            return {"values": [_jsonable(v) for v in self.values]}
        return {"low": self.low, "high": self.high, "log": self.log}


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep: a controller on the base scenario with some parameters set.

    Self-contained (picklable) so that a worker needs nothing else but the T-S model.

    Attributes
    ----------
    point_id : str
        16 hex digits, a hash of everything that determines the result.
    index : int
        Position in :meth:`SweepSpec.points`.
    controller : str
    parameters : dict
        Parameter name -> value (float, int, or tuple of floats per joint), only those set by the
        spec and used by this controller.
    arm, scenario : str
    duration, dt : float
    options : dict
        Fixed controller options from ``[options.<controller>]``.
    lock_joints : tuple of str
        The spec's ``lock_joints``: joints of the arm fixed at their neutral position.
    plant : dict
        ``[plant]``'s settings (``torque_limit``, ``noise_seed``), only those given.
    identification : dict or None
        Every T-S identification setting of NF controllers (the variant's defaults from
        :mod:`nf_pin.controllers.registry`, the spec's ``[identification]``, the seed), else ``None``.
    """

    point_id: str
    index: int
    controller: str
    parameters: dict
    arm: str
    scenario: str
    duration: float
    dt: float
    options: dict = field(default_factory=dict)
    identification: dict | None = None
    plant: dict = field(default_factory=dict)
    lock_joints: tuple = ()

    @property
    def model_key(self) -> str | None:
        """Key of the T-S model this point needs (hash of arm, locked joints + identification settings), or None."""
        if self.identification is None:
            return None
        return _hash({"arm": self.arm, "identification": self.identification,
                      **({"lock_joints": list(self.lock_joints)} if self.lock_joints else {})})


@dataclass
class SweepSpec:
    """A validated sweep: build with :func:`load_spec` (or :meth:`SweepSpec.from_dict`).

    Attributes
    ----------
    arm : str
        Built-in arm name or URDF path.
    lock_joints : tuple of str
        Top-level ``lock_joints = [...]``: joints of the arm fixed at their neutral position
        (:meth:`Arm.load`'s ``locked_joints``, added to those the name locks already). Part of the
        spec hash and of every point id when given (a spec without it keeps its ids).
    scenario : str
        Base scenario, ``fig2``, ``fig3`` or ``fig4``. ``payload``, ``disturbance`` and
        ``onset``, when given, replace the base scenario's.
    duration, dt : float
        Simulated seconds and RK4 step.
    controllers : tuple of str
        The registry names of the controllers swept.
    mode : str
        ``grid`` (Cartesian product of the values) or ``random`` (``samples`` draws).
    parameters : dict of str -> ParameterRange
        In file order.
    samples, seed : int or None
        Random mode only.
    identification : dict
        T-S identification settings of the spec (``rules``, ``kappa``, ``fit``, ``seed``, ...),
        overriding the NF variant's own (``nf``: nf-pin's default, ``nf-paper``: the paper's).
    options : dict of str -> dict
        Fixed options per controller.
    figure : tuple of str or None
        The two parameters of the summary heat map (x, y), or None to choose the first two swept.
    n : int
        Number of joints of the arm.
    name : str
        The spec's ``name``, else its file's stem (empty without a file).
    source : Path or None
        The spec file, None for a spec built from a dict.
    plant : dict
        ``[plant]``'s fixed settings of the simulated plant (only those given).
    """

    arm: str
    scenario: str
    duration: float
    dt: float
    controllers: tuple
    mode: str
    parameters: dict
    samples: int | None
    seed: int | None
    identification: dict
    options: dict
    figure: tuple | None
    n: int
    name: str = ""
    source: Path | None = None
    plant: dict = field(default_factory=dict)
    lock_joints: tuple = ()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, data: dict, *, source: str | Path | None = None) -> SweepSpec:
        """Validate a parsed TOML document.

        Parameters
        ----------
        data : dict
            The parsed TOML document.
        source : str or Path, optional
            The file it came from, named in the messages.

        Returns
        -------
        SweepSpec
            The validated spec, defaults filled in.

        Raises
        ------
        SweepSpecError
            One line on any problem.
        """
        where = str(source) if source is not None else "sweep spec"
        depth = nesting_depth(data)
        if depth > MAX_SPEC_DEPTH:
            raise SweepSpecError(f"{where}: arrays or tables nested {depth} deep, more than the {MAX_SPEC_DEPTH} "
                                 "levels a spec can need")
        return _build(data, where, Path(source) if source is not None else None)

    def to_dict(self) -> dict:
        """The normalized spec (defaults filled in), JSON-ready; its hash is :attr:`spec_hash`.

        Returns
        -------
        dict
            Every setting of the spec; ``plant`` and ``lock_joints`` only when given.
        """
        return {
            "name": self.name, "arm": self.arm, "scenario": self.scenario, "duration": self.duration, "dt": self.dt,
            "controllers": list(self.controllers), "mode": self.mode, "samples": self.samples, "seed": self.seed,
            "parameters": {k: v.to_dict() for k, v in self.parameters.items()},
            "identification": self.identification, "options": self.options,
            "figure": list(self.figure) if self.figure else None,
            **({"plant": self.plant} if self.plant else {}),
            **({"lock_joints": list(self.lock_joints)} if self.lock_joints else {}),
        }

    @property
    def spec_hash(self) -> str:
        """16 hex digits identifying the normalized spec (comments and layout do not matter)."""
        return _hash(self.to_dict())

    @property
    def uses_model(self) -> bool:
        """True when a controller of the sweep needs a T-S model (an NF controller)."""
        return any(c in MODEL_CONTROLLERS for c in self.controllers)

    def swept_parameters(self) -> list[str]:
        """Parameters taking more than one value, in file order.

        Returns
        -------
        list of str
            Their names.
        """
        return [k for k, v in self.parameters.items() if v.swept]

    def figure_axes(self) -> tuple[str | None, str | None]:
        """(x, y) parameters of the summary heat map: ``[figure]`` or the first two swept.

        Returns
        -------
        x, y : str or None
            The parameters' names (None where fewer are swept).
        """
        if self.figure:
            return self.figure
        swept = self.swept_parameters()
        return (swept[0] if swept else None, swept[1] if len(swept) > 1 else None)

    # ------------------------------------------------------------------ points
    def combinations(self) -> list[dict]:
        """Parameter combinations (all parameters), grid order or seeded random draws.

        Returns
        -------
        list of dict
            One dict of parameter name to value per combination.
        """
        names = list(self.parameters)
        if self.mode == "grid":
            grids = [self.parameters[k].values for k in names]
            return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*grids)]
        rng = np.random.default_rng(self.seed)
        combos = []
        for _ in range(self.samples or 0):  # random mode always has samples
            combos.append({k: _draw(self.parameters[k], rng) for k in names})
        return combos

    def points(self) -> list[SweepPoint]:
        """Every point of the sweep, deterministic order: each combination, then each controller.

        A controller's point keeps the plant parameters and the parameters it uses
        (``CONTROLLER_PARAMETERS``); combinations that differ only in parameters a controller
        ignores give one point for it (e.g. one PD point per payload when ``sigma`` is swept).

        Returns
        -------
        list of SweepPoint
            The points, each once.
        """
        out: list[SweepPoint] = []
        seen: set[str] = set()
        for combo in self.combinations():
            for ctrl in self.controllers:
                used = set(PLANT_PARAMETERS) | set(CONTROLLER_PARAMETERS[ctrl])
                params = {k: v for k, v in combo.items() if k in used}
                ident = None
                if ctrl in MODEL_CONTROLLERS:
                    ident = {**_variant_identification(ctrl), **self.identification}
                    if "identification_seed" in params:
                        ident["seed"] = params["identification_seed"]
                options = dict(self.options.get(ctrl, {}))
                pid = _hash({"controller": ctrl, "parameters": {k: _jsonable(v) for k, v in params.items()},
                             "arm": self.arm, "scenario": self.scenario, "duration": self.duration,
                             "dt": self.dt, "options": options, "identification": ident,
                             **({"plant": self.plant} if self.plant else {}),
                             **({"lock_joints": list(self.lock_joints)} if self.lock_joints else {})})
                if pid in seen:
                    continue
                seen.add(pid)
                out.append(SweepPoint(point_id=pid, index=len(out), controller=ctrl, parameters=params,
                                      arm=self.arm, scenario=self.scenario, duration=self.duration, dt=self.dt,
                                      options=options, identification=ident, plant=dict(self.plant),
                                      lock_joints=tuple(self.lock_joints)))
        return out

    def vector_parameters(self) -> set[str]:
        """Parameters given per joint somewhere in the spec (their table column is a list).

        Returns
        -------
        set of str
            Their names.
        """
        out = set()
        for k, rng in self.parameters.items():
            if rng.values is not None and any(isinstance(v, tuple) for v in rng.values):
                out.add(k)
        return out


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec TOML file.

    Parameters
    ----------
    path : str or Path
        The spec file.

    Returns
    -------
    SweepSpec
        The validated spec.

    Raises
    ------
    SweepSpecError
        One line naming the file, the key and the problem: unreadable file, bad TOML, unknown
        key or parameter, empty range, unknown arm or controller, wrong type.
    """
    path = Path(path)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise SweepSpecError(f"sweep spec {path} does not exist") from None
    except OSError as exc:
        raise SweepSpecError(f"cannot read sweep spec {path}: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise SweepSpecError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepSpecError(f"{path}: invalid TOML: {str(exc).splitlines()[0]}") from None
    except RecursionError:
        raise SweepSpecError(f"{path}: arrays or tables nested too deeply for the TOML reader (a spec needs "
                             f"at most {MAX_SPEC_DEPTH} levels)") from None
    return SweepSpec.from_dict(data, source=path)


#: Deepest nesting of tables and arrays a spec may have (the deepest real one is
#: ``[options.nf] K = [[...]]``: 4 levels).
MAX_SPEC_DEPTH = 16


def nesting_depth(value, limit: int = 1000) -> int:
    """Levels of dicts and lists in ``value`` (a scalar is 0), counted without recursion, at most ``limit + 1``."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            d += 1
            deepest = max(deepest, d)
            if d > limit:
                return d
            stack.extend((x, d) for x in (v.values() if isinstance(v, dict) else v))
    return deepest



# ---------------------------------------------------------------------- validation
def _build(data, where: str, source: Path | None) -> SweepSpec:
    """The checks of :meth:`SweepSpec.from_dict`: each table by its rules, then what relates the keys."""
    doc: _SpecFile = read_table(_SpecFile, data, where)
    arm_name, n, arm = _load_arm(where, doc.arm, source, doc.lock_joints)
    if doc.dt > doc.duration:
        fail(where, "dt", f"must be at most the duration {doc.duration} s, got {doc.dt}")
    try:
        check_steps(doc.duration, doc.dt)
    except SizeLimitError as exc:
        fail(where, "duration", str(exc))
    ctrls = doc.controllers
    samples: int | None
    seed: int | None
    if doc.mode == "random":
        if doc.samples is None:
            fail(where, "samples", "missing: mode = 'random' needs the number of points to draw, e.g. samples = 30")
        samples, seed = doc.samples, doc.seed
        _within(where, "samples", SWEEP_POINTS, samples * len(doc.controllers),
                f"samples = {samples} x {len(doc.controllers)} controller(s)", "draw fewer samples")
    else:
        for key in ("samples", "seed"):
            if key in data:
                fail(where, key, "only used with mode = 'random' (this spec is a grid)")
        samples = seed = None

    params: dict[str, ParameterRange] = {}
    for name, value in doc.parameters.items():
        key = f"parameters.{name}"
        if name not in PARAMETER_TABLE:
            fail(where, key, f"unknown parameter{suggest(name, PARAMETERS)}; known: {', '.join(PARAMETERS)}")
        params[name] = _parse_range(where, key, name, value, doc.mode, n)
        users = PARAMETER_TABLE[name].users
        if users is not None and not set(users) & set(ctrls):
            fail(where, key, f"used by none of the controllers {', '.join(ctrls)}")
    if "onset" in params and "disturbance" not in params and doc.scenario != "fig3":
        fail(where, "parameters.onset", f"the base scenario {doc.scenario} has no disturbance: sweep 'disturbance' "
                                        "too or use scenario = 'fig3'")

    if any(c in MODEL_CONTROLLERS for c in ctrls):
        identification = _parse_identification(where, doc.identification)
    elif doc.identification:
        fail(where, "identification", f"none of the controllers {', '.join(ctrls)} uses an identified model")
    else:
        identification = {}
    options = _parse_options(where, doc.options, ctrls, params)
    _check_options_apply(where, options)
    if doc.mode == "grid":  # the Cartesian product, counted before it is built
        sizes = [len(r.values or ()) for r in params.values()]
        _within(where, "parameters", SWEEP_POINTS, math.prod(sizes) * len(ctrls),
                " x ".join(map(str, sizes + [len(ctrls)])) + " (values per parameter x controllers)",
                "use fewer values")

    figure = None
    if doc.figure is not None:
        fig: _Figure = read_table(_Figure, doc.figure, where, "figure.")
        for k in ("x", "y"):
            value = getattr(fig, k)
            if value is not None and value not in params:
                fail(where, f"figure.{k}", f"{value!r} is not one of this spec's parameters ({', '.join(params)})")
        if fig.y == fig.x:
            fail(where, "figure.y", "must differ from figure.x")
        figure = (fig.x, fig.y)

    plant = _parse_plant(where, doc.plant, n)
    name = doc.name if doc.name is not None else (source.stem if source is not None else "")
    spec = SweepSpec(arm=arm_name, scenario=doc.scenario, duration=doc.duration, dt=doc.dt, controllers=ctrls,
                     mode=doc.mode, parameters=params, samples=samples, seed=seed, identification=identification,
                     options=options, figure=figure, n=n, name=name, source=source, plant=plant,
                     lock_joints=tuple(doc.lock_joints))
    if not spec.points():
        fail(where, "parameters", "the sweep has no point")
    return spec


def _parse_plant(where: str, table: dict, n: int) -> dict:
    """``[plant]``: ``torque_limit`` ('urdf', 'none', a number > 0 or n of them) and ``noise_seed``; the
    given keys only (a spec without ``[plant]`` keeps its point ids)."""
    plant: _Plant = read_table(_Plant, table, where, "plant.")
    out: dict = {}
    if "torque_limit" in table:
        lim = plant.torque_limit
        ok = (lim in ("urdf", "none") or (is_number(lim) and math.isfinite(lim) and lim > 0)
              or (isinstance(lim, list) and len(lim) == n and all(is_number(x) and math.isfinite(x) and x > 0
                                                                  for x in lim)))
        if not ok:
            fail(where, "plant.torque_limit", f"must be 'urdf', 'none', a number > 0 or {n} numbers > 0 (one per "
                                              f"joint), got {lim!r}")
        out["torque_limit"] = tuple(float(x) for x in lim) if isinstance(lim, list) else lim
    if "noise_seed" in table:
        out["noise_seed"] = plant.noise_seed
    return out


def _load_arm(where: str, arm_name: str, source: Path | None, lock_joints=()) -> tuple[str, int, Arm]:
    """The arm's name (a relative URDF path resolved against the spec's folder) and its joint count
    (with ``lock_joints`` fixed: a joint it does not have is a ``lock_joints`` error)."""
    if source is not None and arm_name.endswith(".urdf") and not Path(arm_name).expanduser().is_absolute():
        arm_name = str((source.parent / arm_name).resolve())  # the spec's folder, never the working folder
    try:
        arm = Arm.load(arm_name, locked_joints=tuple(lock_joints))
    except NfPinError as exc:
        fail(where, "lock_joints" if lock_joints and str(exc).startswith("cannot lock") else "arm", str(exc))
    except Exception as exc:  # example-robot-data, Pinocchio: whatever they raise, one line
        fail(where, "arm", f"cannot load arm {arm_name!r}: {type(exc).__name__}: {exc}")
    return arm_name, arm.n, arm


def _parse_identification(where: str, raw: dict) -> dict:
    known = IDENTIFICATION_SETTINGS
    out = {}
    for k, v in raw.items():
        key = f"identification.{k}"
        if k not in known:
            fail(where, key, f"unknown setting{suggest(k, known)}; known: {', '.join(known)}")
        v = _IDENTIFICATION_RULES.get(k, _PLAIN).check(where, key, v)
        out[k] = float(v) if k == "kappa" and is_number(v) else v
    out.setdefault("seed", 0)
    return {k: out[k] for k in sorted(out)}


#: Keywords the sweep itself gives the controller factory (make_controller's own): never an option.
FACTORY_KEYWORDS = ("arm", "name", "scenario", "model", "force")
#: Options an NF controller takes besides its constructor's: identification settings and the model cache.
_NF_EXTRA_OPTIONS = ("identify", "cache")


def _check_options_apply(where: str, options: dict) -> None:
    """Every ``[options.<controller>]`` key is one the controller takes, before any point runs.

    A factory keyword is refused; every other key is checked by the resolver's option check
    (:func:`~nf_pin.controllers.resolve.check_option_names`, the names ``make_controller`` takes), so
    the spec words an unknown option as the controller factory does. A bad *value* is left to the
    points, which report it per point.
    """
    for c, table in options.items():
        for k in table:
            if k in FACTORY_KEYWORDS:
                fail(where, f"options.{c}.{k}", "is set by the sweep itself (a keyword of the controller factory), "
                                                "not a controller option")
        try:
            check_option_names(c, table)
        except InvalidInputError as exc:
            known = option_names(c)
            bad = next((k for k in table if k not in known), None)
            fail(where, f"options.{c}.{bad}" if bad is not None else f"options.{c}", str(exc))


def _parse_options(where: str, raw: dict, ctrls: tuple, params: dict) -> dict:
    options: dict[str, dict] = {}
    for c, table in raw.items():
        if c not in ctrls:
            fail(where, f"options.{c}", f"not one of this spec's controllers ({', '.join(ctrls)})")
        if not isinstance(table, dict):
            fail(where, f"options.{c}", "must be a table of option = value")
        for k, v in table.items():
            key = f"options.{c}.{k}"
            if k in params:
                fail(where, key, "is also swept in [parameters]: give it in one place only")
            if k in PLANT_PARAMETERS or k == "identification_seed":
                fail(where, key, "is not a controller option: put it in [parameters]")
            _PLAIN.check(where, key, v)
        options[c] = {k: table[k] for k in sorted(table)}
    return options



def _parse_value(where: str, key: str, param: Parameter, value, n: int):
    """One value of a parameter: by its rule, or (per-joint parameters) a list of ``n`` such numbers."""
    if not isinstance(value, list):
        return param.value.check(where, key, value)
    if not param.per_joint:
        per_joint = ", ".join(k for k, p in PARAMETER_TABLE.items() if p.per_joint)
        fail(where, key, f"must be {param.value.describe()}, got the list {value!r} (only {per_joint} take "
                         "one value per joint)")
    if len(value) != n:
        fail(where, key, f"a per-joint value needs {n} entries (the arm has {n} joints), got {value!r}")
    return tuple(param.value.check(where, f"{key}[{i}]", x) for i, x in enumerate(value))


def _parse_range(where: str, key: str, name: str, value, mode: str, n: int) -> ParameterRange:
    """A parameter's values: scalar, list, {start, stop, num|step}, {low, high[, log]} or {choices}."""
    param = PARAMETER_TABLE[name]
    whole = param.value.kind == "whole"
    if isinstance(value, dict):
        keys = set(value)
        if keys & {"start", "stop", "num", "step"}:
            if mode != "grid":
                fail(where, key, "{start, stop, ...} is a grid range; with mode = 'random' use {low, high}")
            return ParameterRange(name, values=_grid_values(where, key, param, value))
        if keys & {"low", "high", "log"}:
            if mode != "random":
                fail(where, key, "{low, high} is a random range: set mode = 'random' and samples, or use "
                                 "{start, stop, num} for a grid")
            uniform: _Uniform = read_table(_Uniform, value, where, f"{key}.")
            low, high = (param.value.check(where, f"{key}.{k}", value[k]) for k in ("low", "high"))
            if high < low or (high == low and not whole):
                fail(where, key, f"empty range: low {low} >= high {high}")
            if uniform.log and (whole or low <= 0):
                fail(where, f"{key}.log", "a log-uniform range needs 0 < low < high (and a real-valued parameter)")
            return ParameterRange(name, low=low, high=high, log=uniform.log)
        if keys != {"choices"}:
            fail(where, key, f"unknown range keys {sorted(keys)}: use a list of values, {{start, stop, num}} or "
                             "{start, stop, step} (grid), {low, high[, log]} or {choices} (random)")
        value = read_table(_Choices, value, where, f"{key}.").choices
    if isinstance(value, list):  # a list of values; a per-joint value is itself a list: [[100, 80]]
        if not value:
            fail(where, key, "empty range: the list of values is empty")
        vals = tuple(_parse_value(where, f"{key}[{i}]", param, v, n) for i, v in enumerate(value))
    else:
        vals = (_parse_value(where, key, param, value, n),)
    if len(set(vals)) != len(vals):
        fail(where, key, f"a value is listed twice: {[_jsonable(v) for v in vals]}")
    return ParameterRange(name, values=vals)


def _within(where: str, key: str, limit: Limit, count: float, asked: str, fix: str) -> int:
    """``limit.check`` as a one-line :class:`SweepSpecError` naming ``key`` (:mod:`nf_pin.limits`)."""
    try:
        return limit.check(count, asked=asked, fix=fix)
    except SizeLimitError as exc:
        fail(where, key, str(exc))
    raise AssertionError  # fail() raised


def _grid_values(where: str, key: str, param: Parameter, value: dict) -> tuple:
    """The values of a grid range ``{start, stop, num}`` or ``{start, stop, step}``."""
    whole = param.value.kind == "whole"
    grid: _Grid = read_table(_Grid, value, where, f"{key}.")
    for k in ("start", "stop"):
        param.value.check(where, f"{key}.{k}", value[k])
    if (grid.num is None) == (grid.step is None):
        fail(where, key, "give exactly one of num or step with start and stop")
    start, stop = (int(value["start"]), int(value["stop"])) if whole else (grid.start, grid.stop)
    if stop < start:
        fail(where, key, f"empty range: stop {stop} < start {start}")
    vals: list
    if grid.num is not None:
        if grid.num < 1:
            fail(where, key, f"empty range: num = {grid.num}")
        _within(where, f"{key}.num", SWEEP_POINTS, grid.num, f"num = {grid.num}", "use a smaller num")
        if whole:
            vals = sorted(set(int(round(x)) for x in np.linspace(start, stop, grid.num)))
        else:
            vals = [_round(x) for x in np.linspace(start, stop, grid.num)]
    else:
        step = _WHOLE_STEP.check(where, f"{key}.step", value["step"]) if whole else float(value["step"])
        span = (stop - start) / step  # float: a tiny step gives a huge (or infinite) count, refused here
        _within(where, f"{key}.step", SWEEP_POINTS, span + 1, f"step = {step:g} from {start:g} to {stop:g}",
                "use a larger step")
        count = int(math.floor(span + 1e-9)) + 1
        vals = [start + i * step if whole else _round(start + i * step) for i in range(count)]
    for i, x in enumerate(vals):
        param.value.check(where, f"{key}[{i}]", x)
    return tuple(vals)


def _variant_identification(controller: str) -> dict:
    """The identification settings of an NF variant (``nf`` or ``nf-paper``), from the registry."""
    variant = CONTROLLERS[controller].variant
    assert variant is not None  # only called for MODEL_CONTROLLERS
    return dict(variant["identify"])


def _draw(rng_spec: ParameterRange, rng: np.random.Generator):
    if rng_spec.values is not None:
        if len(rng_spec.values) == 1:
            return rng_spec.values[0]
        return rng_spec.values[int(rng.integers(len(rng_spec.values)))]
    low, high = rng_spec.low, rng_spec.high
    assert low is not None and high is not None  # a range without values has bounds
    if PARAMETER_TABLE[rng_spec.name].value.kind == "whole":
        return int(rng.integers(int(low), int(high) + 1))
    if rng_spec.log:
        return _round(float(np.exp(rng.uniform(np.log(low), np.log(high)))))
    return _round(float(rng.uniform(low, high)))


def _round(x: float) -> float:
    """Ten significant digits: stable point ids and readable tables (linspace's 0.30000000000000004)."""
    return float(f"{float(x):.10g}")


def _jsonable(v):
    return list(v) if isinstance(v, tuple) else v


def _hash(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
