r"""A controller's settings as data: the NF law, its optional terms, the identification, the baselines.

The NF controller of Sec. 3 is one law, Eqs. (20)-(29) with the rates (37), whose open points are the
fields of :class:`PaperLaw` (each a reading of docs/readings.md), plus optional terms, each its own
small configuration (``None``: the term is absent):

- :class:`TaskWeights`: ``\hat W(0)`` fitted along the task (prior knowledge of the nominal arm);
- :class:`RegressorGain`: the regressor-side learning gain ``\Gamma`` of Eq. (29) shaped;
- :class:`LeakShaping`: the leak ``\sigma (W_0 - \hat W) \Sigma`` with one weight per block of ``W``;
- :class:`Warmup`: the rates (37) ramped in by ``\phi(t)``;
- :class:`Composite`: the torque-prediction-error term added to (29).

:class:`IdentifySettings` holds the settings of :func:`nf_pin.identification.identify` (Sec. 2.4,
Sec. 4.1); it lives here, below the identification, so that the controllers' presets can name it.
:class:`NFSettings` joins them; :class:`BaselineSettings` holds a baseline's constructor options.

Every field is checked in one table, :data:`FIELD_RULES` (one :class:`Rule` per field), when an
object is built; a bad value is one line naming the field and the rule (:class:`InvalidInputError`).
``to_dict()`` gives plain JSON / TOML values (tuples as lists; an absent term as ``false``, a
``None`` field left out), ``from_dict()`` reads them back, :meth:`NFSettings.override` applies a
partial dict (a preset file's ``[settings]`` table) field by field, and :func:`toml_text` writes
the nested tables of such a dict.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from nf_pin.exceptions import InvalidInputError

__all__ = ["Rule", "FIELD_RULES", "PaperLaw", "TaskWeights", "RegressorGain", "LeakShaping", "Warmup", "Composite",
           "IdentifySettings", "NFSettings", "BaselineSettings", "TERMS", "toml_text", "settings_from_dict"]


@dataclass(frozen=True)
class Rule:
    """What one field accepts.

    ``kind``: ``"choice"`` (one of ``values``), ``"number"`` (finite, within ``low`` / ``high``,
    ``> low`` with ``strict``), ``"whole"`` (an int ``>= low``), ``"bool"``, ``"vector"`` (numbers
    each within the bounds, ``length`` of them when set; without a length one number is a vector of one,
    which the controllers extend to every joint), ``"interval"`` (two numbers
    ``low <= a < b``). ``optional``: ``None`` is accepted too.
    """

    kind: str
    values: tuple = ()
    low: float | None = None
    high: float | None = None
    strict: bool = False
    optional: bool = False
    length: int | None = None

    def text(self) -> str:
        """The rule in words, for the error message."""
        opt = " or absent" if self.optional else ""
        if self.kind == "choice":
            return f"one of {', '.join(map(str, self.values))}{opt}"
        if self.kind == "bool":
            return f"true or false{opt}"
        if self.kind == "whole":
            return f"a whole number >= {self.low:g}{opt}"
        bound = self._bound_text()
        if self.kind == "number":
            return f"a number{bound}{opt}"
        if self.kind == "interval":
            return f"two numbers t0 < t1{bound}{opt}"
        size = f"{self.length} numbers" if self.length else "a list of numbers"
        return f"{size}{', each' if bound else ''}{bound}{opt}"

    def _bound_text(self) -> str:
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.strict else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"<= {self.high:g}")
        return (" " + " and ".join(parts)) if parts else ""

    def _number_ok(self, x) -> bool:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
            return False
        if self.low is not None and (x <= self.low if self.strict else x < self.low):
            return False
        return self.high is None or x <= self.high

    def check(self, where: str, value):
        """``value`` normalised (floats, tuples), or :class:`InvalidInputError` naming ``where`` and the rule."""
        if value is None and self.optional:
            return None
        ok, out = False, value
        if self.kind == "choice":
            ok = isinstance(value, str) and value in self.values
        elif self.kind == "bool":
            ok = isinstance(value, bool)
        elif self.kind == "whole":
            whole = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
            ok = not isinstance(value, bool) and whole and value >= (self.low or 0)
            out = int(value) if ok else value
        elif self.kind == "number":
            ok = self._number_ok(value)
            out = float(value) if ok else value
        elif self.kind == "vector" and self.length is None and self._number_ok(value):
            ok, out = True, (float(value),)  # one number: every joint (the last value repeats)
        elif self.kind in ("vector", "interval"):
            try:
                items = tuple(value)
            except TypeError:
                items = None
            if items is not None and not isinstance(value, (str, bytes, Mapping)):
                ok = len(items) > 0 and all(self._number_ok(x) for x in items)
                if self.kind == "interval":
                    ok = ok and len(items) == 2 and items[0] < items[1]
                elif self.length is not None:
                    ok = ok and len(items) == self.length
                out = tuple(float(x) for x in items) if ok else value
        if not ok:
            raise InvalidInputError(f"setting {where} must be {self.text()}, got {value!r}")
        return out


def _choice(*values, optional=False) -> Rule:
    return Rule("choice", tuple(values), optional=optional)


def _num(low=None, high=None, *, strict=False, optional=False) -> Rule:
    return Rule("number", low=low, high=high, strict=strict, optional=optional)


def _vec(low=None, *, strict=False, optional=True, length=None) -> Rule:
    return Rule("vector", low=low, strict=strict, optional=optional, length=length)


#: The one table of allowed values: section -> field -> :class:`Rule`. The choices of the identification
#: mirror ``nf_pin.fuzzy`` / ``nf_pin.identification`` (tests/test_settings.py holds them equal).
FIELD_RULES: dict[str, dict[str, Rule]] = {
    "law": {
        "rate_scale": _num(0.0),                       # multiplier of the c_j of Eq. (37) (0: no learning)
        "rate_norm": _choice("sup", "l2", "max_entry"),  # ||Y||_inf of (37): Eq. (2)'s sup, |Y|, max |Y_k|
        "xhat_dynamics": _choice("ts_model", "reference"),  # Eq. (20) driven by u_I, or (23) imposed
        "xhat0": _choice("plant", "desired"),          # x-hat(0) = x(0) or x_d(0)
        "premise": _choice("nf", "plant"),             # theta(x-hat) or theta(x)
        "sigma": _num(0.0),                            # Eq. (29)
        "W0": _choice("initial", "zero"),              # the anchor of the sigma-modification
        "bias0": _choice("zero", "model"),             # b_i(0) = 0 or the model's b_bar
        "r0": _num(0.0, strict=True),                  # Eq. (23), (36): r_0 (1/s)
        "K": _vec(0.0, strict=True),                   # Eq. (25), (36): K (N m s/rad); absent: the gain rule
        "r": _vec(0.0, strict=True),                   # Eq. (13), (36): r (1/s); absent: the gain rule
        "rates": _vec(0.0, strict=True),               # Eq. (37): c_j; absent: the gain rule
        "rate_factors": _vec(0.0, strict=True),        # per-joint multipliers of the rates; absent: 1
    },
    "initial_weights": {"target": _choice("nominal", "model"), "ridge": _num(0.0), "floor": _num(0.0, 1.0)},
    "gamma": {"kind": _choice("whiten", "identity"), "eps": _num(0.0, strict=True), "bias": _num(0.0)},
    "leak": {"blocks": _vec(0.0, strict=True, optional=False, length=3)},
    "warmup": {"time": _num(0.0, strict=True), "phi0": _num(0.0, 1.0, strict=True)},
    "composite": {"lam": _num(0.0, strict=True), "kappa": _num(0.0), "gamma": _choice("law", "identity", "whiten"),
                  "memory": _num(0.0), "onset": Rule("interval", low=0.0, optional=True),
                  "scale": _choice("warmup", "none")},
    "rate_cap": {"margin": _num(0.0, strict=True), "inertia": _choice("arm", "model")},
    "identify": {
        "rules": Rule("whole", low=1), "kappa": _num(0.0, strict=True), "fit": _choice("global", "local"),
        "bias": Rule("bool"), "ridge": _num(0.0), "m": _num(1.0, strict=True), "seed": Rule("whole", low=0),
        "samples": Rule("whole", low=1), "dt": _num(0.0, strict=True),
        "clustering_space": _choice("product", "premise", optional=True),
        "consequent_weights": _choice("gaussian", "partition"), "premise": _choice("x", "q"),
        "excitation": _num(0.0, optional=True), "excitation_signal": _choice("multisine", "steps"),
        "width_formula": _choice("root", "printed"),
        "fit_target": _choice("forward", "inverse"),
        "consequent_constraint": _choice("none", "spd", "auto", optional=True),
        "estimate_derivatives": Rule("bool"), "scenario": _choice("fig2", "fig3", "fig4"),
        "consequent_prior": _choice("none", "nominal", optional=True), "prior_weight": _num(0.0, optional=True),
    },
}


class _Checked:
    """Frozen dataclass whose fields are checked against ``FIELD_RULES[SECTION]`` when built."""

    SECTION = ""

    def __post_init__(self) -> None:
        rules = FIELD_RULES[self.SECTION]
        for f in fields(self):  # type: ignore[arg-type]
            object.__setattr__(self, f.name, rules[f.name].check(f"{self.SECTION}.{f.name}", getattr(self, f.name)))

    def to_dict(self) -> dict:
        """Plain values (tuples as lists); ``None`` fields left out (TOML has no null)."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)  # type: ignore[arg-type]
                if getattr(self, f.name) is not None}

    @classmethod
    def from_dict(cls, data: Mapping):
        """The object from :meth:`to_dict`'s form; an unknown key is a one-line error listing the known ones."""
        _known(cls, data, cls.SECTION)
        return cls(**dict(data))

    def override(self, data: Mapping):
        """A copy with the fields of the partial dict ``data`` replaced (each checked)."""
        _known(type(self), data, self.SECTION)
        return replace(self, **dict(data))  # type: ignore[type-var]


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def check_setting_names(controller: str, names, known) -> None:
    """Refuse the first of ``names`` that is not in ``known``: the one line of an unknown setting.

    The resolver, the settings objects and the sweep spec check all word an unknown setting so.

    Parameters
    ----------
    controller : str
        The controller the settings are for (named in the message).
    names : iterable of str
        The names given (a partial settings dict's keys, ``make_controller``'s keyword names).
    known : sequence of str
        The names the controller takes, listed in the message.

    Raises
    ------
    InvalidInputError
        ``unknown setting 'NAME' of CONTROLLER: use one of A, B, ...``.

    Examples
    --------
    >>> check_setting_names("pd", ["K"], ("K", "r"))
    >>> check_setting_names("pd", ["Kp"], ("K", "r"))
    Traceback (most recent call last):
    ...
    nf_pin.exceptions.InvalidInputError: unknown setting 'Kp' of pd: use one of K, r
    """
    unknown = [k for k in names if k not in known]
    if unknown:
        raise InvalidInputError(f"unknown setting {unknown[0]!r} of {controller}: use one of {', '.join(known)}")


def _known(cls, data, section: str) -> None:
    if not isinstance(data, Mapping):
        raise InvalidInputError(f"setting {section} must be a table of settings, got {data!r}")
    names = [f.name for f in fields(cls)]
    unknown = [k for k in data if k not in names]
    if unknown:
        raise InvalidInputError(f"unknown setting {section}.{unknown[0]}: use one of {', '.join(names)}")


@dataclass(frozen=True)
class PaperLaw(_Checked):
    r"""The paper's law, Eqs. (20)-(29), (36)-(37), with each open point a field (docs/readings.md).

    ``K``, ``r``, ``rates`` absent: the arm's gain rule (:func:`nf_pin.controllers.gains.gain_rule`)
    decides them when the settings are resolved. The defaults are the literal reading (``nf-paper``).
    """

    SECTION = "law"
    rate_scale: float = 1.0
    rate_norm: str = "sup"
    xhat_dynamics: str = "ts_model"
    xhat0: str = "plant"
    premise: str = "nf"
    sigma: float = 1e-3
    W0: str = "initial"
    bias0: str = "zero"
    r0: float = 0.12
    K: tuple | None = None
    r: tuple | None = None
    rates: tuple | None = None
    rate_factors: tuple | None = None


@dataclass(frozen=True)
class TaskWeights(_Checked):
    r"""``\hat W(0)`` fitted along the task to the torque of the nominal arm (``"nominal"``) or of the model.

    ``min_W \sum_k |W Y_d(t_k) + \tau_d(t_k)|^2 + ridge N \|(W - \hat W_{(35)}) D\|_F^2``, ``D`` the RMS of
    each column of ``Y_d`` along the task, floored at ``floor`` times the largest
    (:func:`nf_pin.controllers.nf_accuracy.task_weights`).
    """

    SECTION = "initial_weights"
    target: str = "nominal"
    ridge: float = 1e-6
    floor: float = 1e-3


@dataclass(frozen=True)
class RegressorGain(_Checked):
    r"""The regressor-side gain of Eq. (29), ``\dot{\hat W} = \eta (S_e Y^T + \sigma (W_0 - \hat W)\Sigma) \Gamma``.

    ``kind``: ``"whiten"`` (the task regressor's covariance whitened, regularised by ``eps``,
    :func:`nf_pin.controllers.nf_accuracy.task_gamma`) or ``"identity"``; plus ``bias`` on the bias
    block's columns.
    """

    SECTION = "gamma"
    kind: str = "whiten"
    eps: float = 1e-3
    bias: float = 0.0


@dataclass(frozen=True)
class LeakShaping(_Checked):
    r"""The leak ``\Sigma`` of Eq. (29): one weight per column block of ``W`` (``G^{-1}``, ``A``, bias)."""

    SECTION = "leak"
    blocks: tuple = (1.0, 0.3, 1e-3)


@dataclass(frozen=True)
class Warmup(_Checked):
    r"""The rates (37) times ``\phi(t) = \phi_0 + (1 - \phi_0) \min(1, t / T_w)``; ``time`` = ``T_w`` (s)."""

    SECTION = "warmup"
    time: float = 5.0
    phi0: float = 0.01


@dataclass(frozen=True)
class Composite(_Checked):
    r"""The torque-prediction-error term added to Eq. (29) (:func:`nf_pin.controllers.nf_adaptive.composite_law`).

    ``lam`` the filter's ``\lambda`` (1/s), ``kappa`` its gain, ``gamma`` its ``\Gamma_c`` (the law's,
    ``I`` or the whitened task covariance), ``memory`` the integral form's forgetting rate ``\beta`` (1/s:
    ``R' = -\beta R + Y_f Y_f^T``, so 1.5 forgets in 0.67 s; 0: the instantaneous form), ``onset``
    ``(t_0, t_1)`` (s: off before ``t_0``, full from ``t_1``), ``scale`` the row gain (the warm-up
    ``\phi(t)`` or 1). The bracket model is the identified weights (35).
    """

    SECTION = "composite"
    lam: float = 100.0
    kappa: float = 135.0
    gamma: str = "law"
    memory: float = 1.5
    onset: tuple | None = None
    scale: str = "warmup"


@dataclass(frozen=True)
class IdentifySettings(_Checked):
    """The settings of :func:`nf_pin.identification.identify` (its parameters of the same names).

    ``None`` (``clustering_space``, ``excitation``, ``consequent_constraint``, ``consequent_prior``,
    ``prior_weight``): the arm's identification design decides
    (:func:`nf_pin.identification.design.design_for`).
    """

    SECTION = "identify"
    rules: int = 8
    kappa: float = 9.8
    fit: str = "global"
    bias: bool = False
    ridge: float = 0.0
    m: float = 2.0
    seed: int = 0
    samples: int = 400
    dt: float = 0.02
    clustering_space: str | None = None
    consequent_weights: str = "gaussian"
    premise: str = "x"
    excitation: float | None = None
    excitation_signal: str = "multisine"
    width_formula: str = "root"
    fit_target: str = "forward"
    consequent_constraint: str | None = None
    estimate_derivatives: bool = False
    scenario: str = "fig2"
    consequent_prior: str | None = None
    prior_weight: float | None = None

    #: The fields that say which method a model was identified with (not the seed or the data size).
    METHOD = ("rules", "kappa", "fit", "bias", "consequent_weights", "width_formula", "fit_target", "excitation",
              "excitation_signal", "consequent_prior")

    def method(self) -> dict:
        """The :data:`METHOD` fields that are set: what a model must record to suit these settings."""
        return {k: getattr(self, k) for k in self.METHOD if getattr(self, k) is not None}


@dataclass(frozen=True)
class RateCap(_Checked):
    r"""The learning rates (37) capped per joint by the learning loop's Routh condition along the task.

    Joint ``j`` under ``u = -K S_e - \hat W Y`` with Eq. (29) is ``M s^3 + K s^2 + (K r + k_I) s + k_I r`` with
    ``k_I = \eta_j \max_t Y^T \Gamma Y`` (``\eta_j`` of Eq. (37) at ``Y_d``): stable for any ``k_I`` where
    ``K \ge M r``, else for ``k_I < K^2 r / (M r - K)``. ``margin``: the largest ``k_I`` allowed as a fraction
    of that bound, with ``M`` the joint's largest ``M_jj`` along the task's reference: the arm's (``inertia =
    "arm"``, the nominal arm) or the identified model's ``(\sum_i \theta_i \bar B_i)^{-1}`` (``"model"``)
    (:func:`nf_pin.controllers.nf_accuracy.routh_rate_factors`).
    """

    SECTION = "rate_cap"
    margin: float = 0.1
    inertia: str = "arm"


#: The optional terms: field of :class:`NFSettings` -> its configuration class.
TERMS: dict[str, Any] = {"initial_weights": TaskWeights, "gamma": RegressorGain, "leak": LeakShaping,
                          "warmup": Warmup, "composite": Composite, "rate_cap": RateCap}


@dataclass(frozen=True)
class NFSettings:
    """One NF variant: the law, its optional terms (None: absent) and the identification of its model.

    ``to_dict()``: the law's fields at the top level, ``identify`` and each term a nested table
    (an absent term ``false``), the format of a preset file's ``[settings]`` table.
    """

    controller: str = "nf-paper"
    law: PaperLaw = field(default_factory=PaperLaw)
    identify: IdentifySettings = field(default_factory=IdentifySettings)
    initial_weights: TaskWeights | None = None
    gamma: RegressorGain | None = None
    leak: LeakShaping | None = None
    warmup: Warmup | None = None
    composite: Composite | None = None
    rate_cap: RateCap | None = None
    #: Where the values come from when not the controller's own preset and gain rule (e.g. ``"preset nf-ur5:
    #: the arm's dynamics match"``); recorded in ``to_dict()`` when set, not a setting.
    source: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.law, PaperLaw) or not isinstance(self.identify, IdentifySettings):
            raise InvalidInputError("NFSettings needs a PaperLaw and an IdentifySettings")
        for name, cls in TERMS.items():
            value = getattr(self, name)
            if value is not None and not isinstance(value, cls):
                raise InvalidInputError(f"setting {name} must be a {cls.__name__} or absent, got {value!r}")
        if self.composite is not None and self.law.premise == "plant":
            raise InvalidInputError("setting composite needs premise 'nf' (theta(x) would need q'')")

    def variant_view(self) -> dict:
        """``{"identify": the identification method (:meth:`IdentifySettings.method`), "controller": the law's
        readings (its fields but the gains)}``."""
        gains = ("r0", "K", "r", "rates", "rate_factors")
        return {"identify": self.identify.method(),
                "controller": {k: v for k, v in self.law.to_dict().items() if k not in gains}}

    @property
    def terms(self) -> tuple[str, ...]:
        """The names of the terms that are present."""
        return tuple(name for name in TERMS if getattr(self, name) is not None)

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"controller": self.controller, **self.law.to_dict(),
                               "identify": self.identify.to_dict()}
        for name in TERMS:
            term = getattr(self, name)
            out[name] = False if term is None else term.to_dict()
        if self.source:
            out["source"] = self.source
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> NFSettings:
        """The settings from :meth:`to_dict`'s form (missing keys: the defaults, i.e. nf-paper's)."""
        data = dict(data)
        controller = data.pop("controller", "nf-paper")
        source = str(data.pop("source", "") or "")
        return replace(cls(controller=str(controller)).override(data, complete=True), source=source)

    def override(self, data: Mapping, *, complete: bool = False) -> NFSettings:
        """A copy with the partial dict ``data`` applied field by field.

        Law fields at the top level, ``identify`` and the terms as nested dicts; a term ``false`` (or
        ``None``) removes it, ``true`` adds it with its defaults, a dict sets its fields (added from
        the defaults if absent). ``complete``: ``data`` is a whole :meth:`to_dict` (a term it does not
        name is absent).
        """
        if not isinstance(data, Mapping):
            raise InvalidInputError(f"settings must be a table, got {data!r}")
        data = dict(data)
        data.pop("controller", None)
        data.pop("source", None)
        law_names = [f.name for f in fields(PaperLaw)]
        known = law_names + ["identify", *TERMS]
        check_setting_names(self.controller, data, known)
        law_part = {k: v for k, v in data.items() if k in law_names}
        law = PaperLaw.from_dict(law_part) if complete else self.law.override(law_part)
        ident = self.identify
        if "identify" in data:
            ident = IdentifySettings.from_dict(data["identify"]) if complete else ident.override(data["identify"])
        changes: dict[str, Any] = {"law": law, "identify": ident}
        for name, term_cls in TERMS.items():
            if name not in data:
                if complete:
                    changes[name] = None
                continue
            value = data[name]
            if value is None or value is False:
                changes[name] = None
            elif value is True:
                changes[name] = getattr(self, name) or term_cls()
            elif isinstance(value, Mapping):
                base = getattr(self, name)
                changes[name] = term_cls.from_dict(value) if base is None or complete else base.override(value)
            else:
                raise InvalidInputError(f"setting {name} must be a table, true or false, got {value!r}")
        return replace(self, **changes)


@dataclass(frozen=True)
class BaselineSettings:
    """A baseline controller's settings: its constructor options (``make_controller``'s keyword names).

    ``options`` values are plain numbers, strings or lists (arrays as lists); ``valid``: the names
    the controller's constructor takes.
    """

    controller: str
    options: Mapping = field(default_factory=dict)
    valid: tuple = ()

    def __post_init__(self) -> None:
        opts = {k: _jsonable(v) for k, v in dict(self.options).items()}
        if self.valid:
            check_setting_names(self.controller, opts, self.valid)
        object.__setattr__(self, "options", opts)

    def to_dict(self) -> dict:
        return {"controller": self.controller, **{k: v for k, v in self.options.items() if v is not None}}

    @classmethod
    def from_dict(cls, data: Mapping, valid: tuple = ()) -> BaselineSettings:
        data = dict(data)
        return cls(controller=str(data.pop("controller", "")), options=data, valid=valid)

    def override(self, data: Mapping) -> BaselineSettings:
        if not isinstance(data, Mapping):
            raise InvalidInputError(f"settings must be a table, got {data!r}")
        data = {k: v for k, v in dict(data).items() if k != "controller"}
        return replace(self, options={**self.options, **data})


def _jsonable(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type) and hasattr(value, "to_dict"):
        return value.to_dict()
    return value


def settings_from_dict(data: Mapping) -> NFSettings | BaselineSettings:
    """:class:`NFSettings` when ``data["controller"]`` is an NF variant's name (``nf``, ``nf-paper``), else
    :class:`BaselineSettings` (no check of the option names: the resolver has them)."""
    if str(data.get("controller", "")).startswith("nf"):
        return NFSettings.from_dict(data)
    return BaselineSettings.from_dict(data)


# ---------------------------------------------------------------------------------------------
# TOML: a writer for the nested tables of these dicts (tomllib reads them)
# ---------------------------------------------------------------------------------------------
def _toml_key(key: str) -> str:
    return key if key and all(c.isalnum() or c in "-_" for c in key) else _toml_string(key)


def _toml_string(s: str) -> str:
    out = ['"']
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return "".join(out) + '"'


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # shortest round-trip form; TOML reads 1e-06 and 0.1 alike
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise InvalidInputError(f"cannot write {value!r} ({type(value).__name__}) to TOML")


def toml_text(data: Mapping, *, table: str = "") -> str:
    """``data`` as TOML: scalars and arrays first, then each nested mapping as a ``[table.sub]`` table.

    ``None`` values are left out (TOML has no null). ``table``: the name of the table ``data`` is
    (``""``: the document's top level).
    """
    lines, subs = [], []
    for key, value in data.items():
        if value is None:
            continue
        if isinstance(value, Mapping):
            subs.append((key, value))
        else:
            lines.append(f"{_toml_key(str(key))} = {_toml_value(_jsonable(value))}")
    out = ([f"[{table}]"] if table and (lines or not subs) else []) + lines
    text = "\n".join(out)
    for key, value in subs:
        name = f"{table}.{_toml_key(str(key))}" if table else _toml_key(str(key))
        text = text.rstrip("\n") + ("\n\n" if text else "") + toml_text(value, table=name)
    return text + ("\n" if text and not text.endswith("\n") else "")
