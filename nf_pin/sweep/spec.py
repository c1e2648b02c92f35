"""A parameter sweep described in a TOML file: :class:`SweepSpec`, :func:`load_spec`.

A spec names the arm, the controllers, the base scenario (``fig2``, ``fig3`` or ``fig4``), the
duration and step, and the values of each swept parameter, either on a grid (Cartesian product)
or drawn at random (``samples`` draws from a seeded generator). The whole file is checked by
:func:`load_spec` before anything runs: every problem is one line naming the file and the key.

Example (``experiments/sweep_payload_disturbance.toml`` is a documented one)::

    arm = "two_link"
    scenario = "fig3"
    duration = 20.0
    controllers = ["nf", "pd"]

    [parameters]
    payload = {start = 0.0, stop = 8.0, num = 5}     # kg at the tool, unknown to the controller
    disturbance = [0.0, 50.0, 100.0, 150.0]         # N m at every joint ...
    onset = 3.0                                     # ... from t >= 3 s

:meth:`SweepSpec.points` lists the points in a deterministic order, each with a stable
``point_id``: a hash of everything that determines its result (controller, its parameters and
options, arm, scenario, duration, dt, identification settings), so a re-run can skip the points
already done.
"""

from __future__ import annotations

import difflib
import hashlib
import inspect
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nf_pin.exceptions import InvalidInputError, NfPinError

__all__ = [
    "CONTROLLER_NAMES", "CONTROLLER_PARAMETERS", "MODEL_CONTROLLERS", "OPTION_NAMES", "PARAMETERS",
    "PLANT_PARAMETERS", "SweepPoint", "SweepSpec", "SweepSpecError", "load_spec", "make_controller_function",
]

#: Parameters of the simulated plant, used by every controller.
PLANT_PARAMETERS = ("payload", "disturbance", "onset")
#: Every parameter a spec may sweep, in table-column order, with its meaning.
PARAMETERS = {
    "payload": "extra point mass at the tool frame (kg), unknown to the controller (Fig. 4)",
    "disturbance": "constant disturbance torque at every joint (N m), or one value per joint (Fig. 3)",
    "onset": "time from which the disturbance acts (s)",
    "K": "feedback gain K of Eq. (25) (scalar or one value per joint)",
    "r": "sliding-surface slope r, C = [r, I] (scalar or one value per joint)",
    "r0": "convergence rate r_0 of the NF system, Eq. (23) (scalar or one value per joint)",
    "rate_scale": "scale on the NF learning rates (adaptation laws)",
    "sigma": "sigma-modification leakage of the NF adaptation laws",
    "identification_seed": "seed of the T-S identification (one model per seed, computed once)",
}
#: Parameters that may be given per joint (a list of n numbers) instead of one number.
_VECTOR_PARAMETERS = ("disturbance", "K", "r", "r0")
_INT_PARAMETERS = ("identification_seed",)
#: Lower bounds: (bound, strict).
_BOUNDS = {"payload": (0.0, False), "onset": (0.0, False), "K": (0.0, True), "r": (0.0, True),
           "r0": (0.0, True), "rate_scale": (0.0, False), "sigma": (0.0, False), "identification_seed": (0, False)}

#: Controllers a sweep can run (the names of :func:`nf_pin.controllers.make_controller`), and the
#: parameters each one uses beyond the plant's.
_NF = ("K", "r", "r0", "rate_scale", "sigma", "identification_seed")
CONTROLLER_PARAMETERS: dict[str, tuple[str, ...]] = {
    "nf": _NF,
    "nf-paper": _NF,
    "pd": ("K", "r"),
    "pd-gravity": ("K", "r"),
    "computed-torque": ("r",),
    "slotine-li": ("K", "r"),
    "rbf-nn": ("K", "r", "sigma"),
}
CONTROLLER_NAMES = tuple(CONTROLLER_PARAMETERS)
#: Controllers built on an identified T-S model (identified once per settings, on the client).
MODEL_CONTROLLERS = ("nf", "nf-paper")
#: Constructor keyword of a swept parameter, where the controller names it otherwise
#: (Slotine-Li's ``Lambda`` plays the role of ``r``, ``K_D`` that of ``K``).
OPTION_NAMES = {"slotine-li": {"K": "K_D", "r": "Lambda"}}

_TOP_KEYS = ("arm", "scenario", "duration", "dt", "controllers", "mode", "samples", "seed",
             "parameters", "identification", "options", "figure", "name", "description")
_IDENTIFICATION_KEYS = ("rules", "kappa", "fit", "seed")
_MODES = ("grid", "random")


class SweepSpecError(InvalidInputError):
    """A sweep spec file is unreadable or describes an invalid sweep."""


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
    identification : dict or None
        Every T-S identification setting of NF controllers (the variant's defaults from
        :mod:`nf_pin.controllers.factory`, the spec's ``[identification]``, the seed), else ``None``.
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

    @property
    def model_key(self) -> str | None:
        """Key of the T-S model this point needs (hash of arm + identification settings), or None."""
        if self.identification is None:
            return None
        return _hash({"arm": self.arm, "identification": self.identification})


@dataclass
class SweepSpec:
    """A validated sweep: build with :func:`load_spec` (or :meth:`from_dict`).

    Attributes
    ----------
    arm : str
        Built-in arm name or URDF path.
    scenario : str
        Base scenario, ``fig2``, ``fig3`` or ``fig4``. ``payload``, ``disturbance`` and
        ``onset``, when given, replace the base scenario's.
    duration, dt : float
        Simulated seconds and RK4 step.
    controllers : tuple of str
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
    source : Path or None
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

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, data: dict, *, source: str | Path | None = None) -> "SweepSpec":
        """Validate a parsed TOML document; :class:`SweepSpecError` (one line) on any problem."""
        where = str(source) if source is not None else "sweep spec"
        return _validate(data, where, Path(source) if source is not None else None)

    def to_dict(self) -> dict:
        """The normalized spec (defaults filled in), JSON-ready; its hash is :attr:`spec_hash`."""
        return {
            "name": self.name, "arm": self.arm, "scenario": self.scenario, "duration": self.duration, "dt": self.dt,
            "controllers": list(self.controllers), "mode": self.mode, "samples": self.samples, "seed": self.seed,
            "parameters": {k: v.to_dict() for k, v in self.parameters.items()},
            "identification": self.identification, "options": self.options,
            "figure": list(self.figure) if self.figure else None,
        }

    @property
    def spec_hash(self) -> str:
        """16 hex digits identifying the normalized spec (comments and layout do not matter)."""
        return _hash(self.to_dict())

    @property
    def uses_model(self) -> bool:
        return any(c in MODEL_CONTROLLERS for c in self.controllers)

    def swept_parameters(self) -> list[str]:
        """Parameters taking more than one value, in file order."""
        return [k for k, v in self.parameters.items() if v.swept]

    def figure_axes(self) -> tuple[str | None, str | None]:
        """(x, y) parameters of the summary heat map: ``[figure]`` or the first two swept."""
        if self.figure:
            return self.figure
        swept = self.swept_parameters()
        return (swept[0] if swept else None, swept[1] if len(swept) > 1 else None)

    # ------------------------------------------------------------------ points
    def combinations(self) -> list[dict]:
        """Parameter combinations (all parameters), grid order or seeded random draws."""
        names = list(self.parameters)
        if self.mode == "grid":
            grids = [self.parameters[k].values for k in names]
            return [dict(zip(names, combo)) for combo in itertools.product(*grids)]
        rng = np.random.default_rng(self.seed)
        combos = []
        for _ in range(self.samples):
            combos.append({k: _draw(self.parameters[k], rng) for k in names})
        return combos

    def points(self) -> list[SweepPoint]:
        """Every point of the sweep, deterministic order: each combination, then each controller.

        A controller's point keeps the plant parameters and the parameters it uses
        (``CONTROLLER_PARAMETERS``); combinations that differ only in parameters a controller
        ignores give one point for it (e.g. one PD point per payload when ``sigma`` is swept).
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
                             "dt": self.dt, "options": options, "identification": ident})
                if pid in seen:
                    continue
                seen.add(pid)
                out.append(SweepPoint(point_id=pid, index=len(out), controller=ctrl, parameters=params,
                                      arm=self.arm, scenario=self.scenario, duration=self.duration, dt=self.dt,
                                      options=options, identification=ident))
        return out

    def vector_parameters(self) -> set[str]:
        """Parameters given per joint somewhere in the spec (their table column is a list)."""
        out = set()
        for k, rng in self.parameters.items():
            if rng.values is not None and any(isinstance(v, tuple) for v in rng.values):
                out.add(k)
        return out


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec TOML file.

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
    return SweepSpec.from_dict(data, source=path)


# ---------------------------------------------------------------------- validation
def _fail(where: str, key: str, problem: str):
    raise SweepSpecError(f"{where}: {key}: {problem}")


def _suggest(word: str, known) -> str:
    close = difflib.get_close_matches(word, list(known), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(where, key, value, *, integer=False) -> float | int:
    if integer:
        if not isinstance(value, int) or isinstance(value, bool):
            _fail(where, key, f"expected a whole number, got {value!r}")
        return int(value)
    if not _is_number(value):
        _fail(where, key, f"expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        _fail(where, key, f"expected a finite number, got {value}")
    return value


def _validate(data: dict, where: str, source: Path | None) -> SweepSpec:
    if not isinstance(data, dict):
        _fail(where, "spec", "expected a TOML table")
    for key in data:
        if key not in _TOP_KEYS:
            _fail(where, key, f"unknown key{_suggest(key, _TOP_KEYS)}; known keys: {', '.join(_TOP_KEYS)}")

    # arm
    arm_name = data.get("arm", "two_link")
    if not isinstance(arm_name, str) or not arm_name:
        _fail(where, "arm", f"expected a built-in arm name or a URDF path, got {arm_name!r}")
    if source is not None and arm_name.endswith(".urdf") and not Path(arm_name).is_absolute():
        candidate = source.parent / arm_name
        if candidate.exists() and not Path(arm_name).exists():
            arm_name = str(candidate.resolve())
    from nf_pin.arm import Arm

    try:
        arm = Arm.load(arm_name)
    except NfPinError as exc:
        _fail(where, "arm", str(exc))
    except Exception as exc:  # example-robot-data, Pinocchio: whatever they raise, one line
        _fail(where, "arm", f"cannot load arm {arm_name!r}: {type(exc).__name__}: {exc}")
    n = arm.n

    # scenario, duration, dt
    from nf_pin.simulation import SCENARIOS

    scenario = data.get("scenario", "fig2")
    if scenario not in SCENARIOS:
        _fail(where, "scenario", f"unknown scenario {scenario!r}{_suggest(str(scenario), SCENARIOS)}; "
                                 f"use one of {', '.join(SCENARIOS)}")
    if "duration" not in data:
        _fail(where, "duration", "missing: give the simulated seconds per point, e.g. duration = 20.0")
    duration = _number(where, "duration", data["duration"])
    if duration <= 0:
        _fail(where, "duration", f"must be > 0 s, got {duration}")
    dt = _number(where, "dt", data.get("dt", 1e-3))
    if dt <= 0 or dt > duration:
        _fail(where, "dt", f"must be > 0 and at most the duration {duration} s, got {dt}")

    # controllers
    ctrls = data.get("controllers")
    if ctrls is None:
        _fail(where, "controllers", f"missing: list the controllers to run, e.g. [\"nf\", \"pd\"] "
                                    f"(known: {', '.join(CONTROLLER_NAMES)})")
    if isinstance(ctrls, str):
        ctrls = [ctrls]
    if not isinstance(ctrls, list) or not ctrls:
        _fail(where, "controllers", "expected a non-empty list of controller names")
    for c in ctrls:
        if not isinstance(c, str):
            _fail(where, "controllers", f"expected controller names (strings), got {c!r}")
        if c not in CONTROLLER_PARAMETERS:
            _fail(where, "controllers", f"unknown controller {c!r}{_suggest(str(c), CONTROLLER_NAMES)}; "
                                        f"known: {', '.join(CONTROLLER_NAMES)}")
        _check_available(where, c)
    if len(set(ctrls)) != len(ctrls):
        _fail(where, "controllers", f"a controller is listed twice: {ctrls}")

    # mode, samples, seed
    mode = data.get("mode", "grid")
    if mode not in _MODES:
        _fail(where, "mode", f"expected 'grid' or 'random', got {mode!r}")
    samples = seed = None
    if mode == "random":
        if "samples" not in data:
            _fail(where, "samples", "missing: mode = 'random' needs the number of points to draw, e.g. samples = 30")
        samples = _number(where, "samples", data["samples"], integer=True)
        if samples < 1:
            _fail(where, "samples", f"must be >= 1, got {samples}")
        seed = _number(where, "seed", data.get("seed", 0), integer=True)
        if seed < 0:
            _fail(where, "seed", f"must be >= 0, got {seed}")
    else:
        for key in ("samples", "seed"):
            if key in data:
                _fail(where, key, "only used with mode = 'random' (this spec is a grid)")

    # parameters
    raw = data.get("parameters", {})
    if not isinstance(raw, dict):
        _fail(where, "parameters", "expected a table [parameters] of name = values")
    params: dict[str, ParameterRange] = {}
    for name, value in raw.items():
        key = f"parameters.{name}"
        if name not in PARAMETERS:
            _fail(where, key, f"unknown parameter{_suggest(name, PARAMETERS)}; known: {', '.join(PARAMETERS)}")
        params[name] = _parse_range(where, key, name, value, mode, n)
        users = [c for c in ctrls if name in PLANT_PARAMETERS or name in CONTROLLER_PARAMETERS[c]]
        if not users:
            _fail(where, key, f"used by none of the controllers {', '.join(ctrls)}")
    if "onset" in params and "disturbance" not in params and scenario != "fig3":
        _fail(where, "parameters.onset", f"the base scenario {scenario} has no disturbance: sweep 'disturbance' "
                                         "too or use scenario = 'fig3'")

    # identification
    ident_raw = data.get("identification", {})
    if not isinstance(ident_raw, dict):
        _fail(where, "identification", "expected a table [identification] of settings")
    identification = _parse_identification(where, ident_raw) if any(c in MODEL_CONTROLLERS for c in ctrls) else {}
    if identification == {} and ident_raw:
        _fail(where, "identification", f"none of the controllers {', '.join(ctrls)} uses an identified model")

    # options
    opts_raw = data.get("options", {})
    if not isinstance(opts_raw, dict):
        _fail(where, "options", "expected tables [options.<controller>] of fixed controller options")
    options: dict[str, dict] = {}
    for c, table in opts_raw.items():
        if c not in ctrls:
            _fail(where, f"options.{c}", f"not one of this spec's controllers ({', '.join(ctrls)})")
        if not isinstance(table, dict):
            _fail(where, f"options.{c}", "expected a table of option = value")
        for k, v in table.items():
            if k in params:
                _fail(where, f"options.{c}.{k}", "is also swept in [parameters]: give it in one place only")
            if k in PLANT_PARAMETERS or k == "identification_seed":
                _fail(where, f"options.{c}.{k}", "is not a controller option: put it in [parameters]")
            if not _plain_value(v):
                _fail(where, f"options.{c}.{k}", f"expected a number, string, boolean or list of numbers, got {v!r}")
        options[c] = {k: table[k] for k in sorted(table)}

    # figure
    figure = None
    fig_raw = data.get("figure")
    if fig_raw is not None:
        if not isinstance(fig_raw, dict) or set(fig_raw) - {"x", "y"} or "x" not in fig_raw:
            _fail(where, "figure", "expected a table with x = \"<parameter>\" and optionally y = \"<parameter>\"")
        for k in ("x", "y"):
            if k in fig_raw and fig_raw[k] not in params:
                _fail(where, f"figure.{k}",
                      f"{fig_raw[k]!r} is not one of this spec's parameters ({', '.join(params)})")
        if fig_raw.get("y") == fig_raw["x"]:
            _fail(where, "figure.y", "must differ from figure.x")
        figure = (fig_raw["x"], fig_raw.get("y"))

    name = data.get("name", source.stem if source is not None else "")
    if not isinstance(name, str):
        _fail(where, "name", f"expected a string, got {name!r}")
    if "description" in data and not isinstance(data["description"], str):
        _fail(where, "description", "expected a string")

    spec = SweepSpec(arm=arm_name, scenario=scenario, duration=duration, dt=dt, controllers=tuple(ctrls), mode=mode,
                     parameters=params, samples=samples, seed=seed, identification=identification, options=options,
                     figure=figure, n=n, name=name, source=source)
    if not spec.points():
        _fail(where, "parameters", "the sweep has no point")
    return spec


def _check_available(where: str, controller: str) -> None:
    if make_controller_function() is None:
        _fail(where, "controllers", f"controller {controller!r} cannot be built: this install lacks "
                                    "nf_pin.controllers.make_controller")
    if controller in MODEL_CONTROLLERS:
        from nf_pin.sweep.models import identify_function

        if identify_function() is None:
            _fail(where, "controllers", f"controller {controller!r} needs nf_pin.fuzzy.identify, which this "
                                        "install lacks")


def make_controller_function():
    """:func:`nf_pin.controllers.make_controller`, or None when this install has no factory."""
    import importlib

    import nf_pin.controllers as controllers

    fn = getattr(controllers, "make_controller", None)
    if fn is not None:
        return fn
    try:
        return importlib.import_module("nf_pin.controllers.factory").make_controller
    except (ImportError, AttributeError):
        return None


def _variant_identification(controller: str) -> dict:
    """The identification settings the factory uses for an NF variant (``nf`` or ``nf-paper``)."""
    import importlib

    try:
        factory = importlib.import_module("nf_pin.controllers.factory")
        variant = {"nf": "NF_DEFAULT", "nf-paper": "NF_PAPER"}[controller]
        return dict(getattr(factory, variant)["identify"])
    except (ImportError, AttributeError, KeyError):
        return {}


def _parse_identification(where: str, raw: dict) -> dict:
    known = _IDENTIFICATION_KEYS
    from nf_pin.sweep.models import identify_function

    identify = identify_function()
    if identify is not None:
        params = list(inspect.signature(identify).parameters.values())[1:]  # after the arm
        known = tuple(p.name for p in params if p.kind in (inspect.Parameter.KEYWORD_ONLY,
                                                           inspect.Parameter.POSITIONAL_OR_KEYWORD)
                      and p.name not in ("arm", "validation_data", "gk_options", "free_run_check"))
    out = {}
    for k, v in raw.items():
        if k not in known:
            _fail(where, f"identification.{k}", f"unknown setting{_suggest(k, known)}; known: {', '.join(known)}")
        if not _plain_value(v):
            _fail(where, f"identification.{k}", f"expected a number, string, boolean or list of numbers, got {v!r}")
        out[k] = float(v) if k == "kappa" and _is_number(v) else v
    if "rules" in out and (not isinstance(out["rules"], int) or isinstance(out["rules"], bool) or out["rules"] < 1):
        _fail(where, "identification.rules", f"expected a whole number >= 1, got {out['rules']!r}")
    if "seed" in out and (not isinstance(out["seed"], int) or isinstance(out["seed"], bool) or out["seed"] < 0):
        _fail(where, "identification.seed", f"expected a whole number >= 0, got {out['seed']!r}")
    out.setdefault("seed", 0)
    return {k: out[k] for k in sorted(out)}


def _plain_value(v) -> bool:
    if isinstance(v, (str, bool)) or _is_number(v):
        return True
    return isinstance(v, list) and all(_is_number(x) for x in v)


def _parse_value(where, key, name, value, n):
    """One parameter value: number (or whole number), or a list of n numbers for per-joint parameters."""
    integer = name in _INT_PARAMETERS
    if isinstance(value, list):
        if name not in _VECTOR_PARAMETERS:
            _fail(where, key, f"expected a number, got the list {value!r}")
        if len(value) != n:
            _fail(where, key, f"a per-joint value needs {n} entries (the arm has {n} joints), got {value!r}")
        vec = tuple(_number(where, key, x) for x in value)
        for x in vec:
            _check_bound(where, key, name, x)
        return vec
    x = _number(where, key, value, integer=integer)
    _check_bound(where, key, name, x)
    return x


def _check_bound(where, key, name, x):
    if name in _BOUNDS:
        bound, strict = _BOUNDS[name]
        if x < bound or (strict and x == bound):
            _fail(where, key, f"values must be {'>' if strict else '>='} {bound}, got {x}")


def _parse_range(where, key, name, value, mode, n) -> ParameterRange:
    """A parameter's values: scalar, list, {start, stop, num|step}, {low, high[, log]} or {choices}."""
    if isinstance(value, dict):
        keys = set(value)
        if keys <= {"start", "stop", "num", "step"} and {"start", "stop"} <= keys:
            if mode != "grid":
                _fail(where, key, "{start, stop, ...} is a grid range; with mode = 'random' use {low, high}")
            if ("num" in keys) == ("step" in keys):
                _fail(where, key, "give exactly one of num or step with start and stop")
            integer = name in _INT_PARAMETERS
            start = _number(where, f"{key}.start", value["start"], integer=integer)
            stop = _number(where, f"{key}.stop", value["stop"], integer=integer)
            if stop < start:
                _fail(where, key, f"empty range: stop {stop} < start {start}")
            if "num" in keys:
                num = _number(where, f"{key}.num", value["num"], integer=True)
                if num < 1:
                    _fail(where, key, f"empty range: num = {num}")
                if integer:
                    vals = sorted(set(int(round(x)) for x in np.linspace(start, stop, num)))
                else:
                    vals = [_round(x) for x in np.linspace(start, stop, num)]
            else:
                step = _number(where, f"{key}.step", value["step"], integer=integer)
                if step <= 0:
                    _fail(where, key, f"step must be > 0, got {step}")
                count = int(math.floor((stop - start) / step + 1e-9)) + 1
                vals = [start + i * step if integer else _round(start + i * step) for i in range(count)]
            for x in vals:
                _check_bound(where, key, name, x)
            return ParameterRange(name, values=tuple(vals))
        if keys <= {"low", "high", "log"} and {"low", "high"} <= keys:
            if mode != "random":
                _fail(where, key, "{low, high} is a random range: set mode = 'random' and samples, or use "
                                  "{start, stop, num} for a grid")
            integer = name in _INT_PARAMETERS
            low = _number(where, f"{key}.low", value["low"], integer=integer)
            high = _number(where, f"{key}.high", value["high"], integer=integer)
            if high < low or (high == low and not integer):
                _fail(where, key, f"empty range: low {low} >= high {high}")
            log = value.get("log", False)
            if not isinstance(log, bool):
                _fail(where, f"{key}.log", f"expected true or false, got {log!r}")
            if log and (integer or low <= 0):
                _fail(where, f"{key}.log", "a log-uniform range needs 0 < low < high (and a real-valued parameter)")
            _check_bound(where, key, name, low)
            return ParameterRange(name, low=low, high=high, log=log)
        if keys == {"choices"}:
            value = value["choices"]
            if not isinstance(value, list):
                _fail(where, f"{key}.choices", "expected a list of values")
        else:
            _fail(where, key, f"unknown range keys {sorted(keys)}: use a list of values, {{start, stop, num}} or "
                              "{start, stop, step} (grid), {low, high[, log]} or {choices} (random)")
    if isinstance(value, list):  # a list of values; a per-joint value is itself a list: [[100, 80]]
        if not value:
            _fail(where, key, "empty range: the list of values is empty")
        vals = tuple(_parse_value(where, key, name, v, n) for v in value)
    else:
        vals = (_parse_value(where, key, name, value, n),)
    if len(set(vals)) != len(vals):
        _fail(where, key, f"a value is listed twice: {[_jsonable(v) for v in vals]}")
    return ParameterRange(name, values=vals)


def _draw(rng_spec: ParameterRange, rng: np.random.Generator):
    if rng_spec.values is not None:
        if len(rng_spec.values) == 1:
            return rng_spec.values[0]
        return rng_spec.values[int(rng.integers(len(rng_spec.values)))]
    if rng_spec.name in _INT_PARAMETERS:
        return int(rng.integers(int(rng_spec.low), int(rng_spec.high) + 1))
    if rng_spec.log:
        return _round(float(np.exp(rng.uniform(np.log(rng_spec.low), np.log(rng_spec.high)))))
    return _round(float(rng.uniform(rng_spec.low, rng_spec.high)))


def _round(x: float) -> float:
    """Ten significant digits: stable point ids and readable tables (linspace's 0.30000000000000004)."""
    return float(f"{float(x):.10g}")


def _jsonable(v):
    return list(v) if isinstance(v, tuple) else v


def _hash(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
