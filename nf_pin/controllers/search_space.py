"""Each controller's tuning search space, declared once, keyed by the registry's names.

``nf-pin tune`` (:mod:`nf_pin.tuning`) samples every parameter of :data:`SEARCH_SPACES` ``[name]`` as a
log-uniform *factor* ``f`` in ``[low, high]`` on the option's resolved default: the value handed to
``make_controller(name, arm, option=...)`` is ``f`` times what the controller would use without it
(the gain rule's per-joint ``K``, ``r`` / ``K_D``, ``Lambda``, the arm-scaled adaptation gain, or the
constructor's default :attr:`Factor.fallback`). A per-joint array keeps its shape: one factor scales
every joint (the search stays a few dimensions whatever the arm, and the default's ratio between
joints, which the gain rule sets from the arm's inertias, is kept). ``f = 1`` everywhere is the
default controller; the tuner evaluates it first. docs/tuning.md lists these spaces (a test holds
the page to this table).

An option is named as the controller's resolved settings name it in ``to_dict()`` (what
``nf-pin config ARM --controller NAME --toml`` prints and a preset file's ``[settings]`` holds): a
baseline's constructor keyword (``K_D``), an NF law field at the top level (``rate_scale``), or a
field of a nested table as ``table.field`` (``composite.kappa``: ``[settings.composite] kappa``). A
nested field whose table is off by default is not searched.

A :class:`Switch` is an optional term of a law searched as on (the resolved term, as it is) or off
(``term = false`` in the preset): a choice between the controller's own settings, not a new value.
Like a nested field, it is searched only where the term is on by default (the NF terms are on by
default on every arm). A switch off drops its table's factors from the trial's settings.

A :class:`Choice` is a named option of the settings searched over its named values (``identify.fit_target``:
``"forward"`` or ``"inverse"``, the two readings of Sec. 4.1's fit): the first is the controller's default,
the value trial 0 runs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from nf_pin.controllers.dnn import DEFAULT_RATE_SCALE as DNN_RATE_SCALE
from nf_pin.controllers.nf_adaptive import DEFAULT_RATE_SCALE as NF_RATE_SCALE
from nf_pin.controllers.pd import PAPER_K, PAPER_R
from nf_pin.controllers.presets import PRESETS
from nf_pin.controllers.rbf_nn import DEFAULT_GAMMA as RBF_GAMMA
from nf_pin.controllers.slotine_li import DEFAULT_GAMMA as SL_GAMMA
from nf_pin.controllers.slotine_li_composite import DEFAULT_LAMBDA_F, DEFAULT_RHO
from nf_pin.exceptions import InvalidInputError

__all__ = ["Factor", "Switch", "Choice", "SEARCH_SPACES", "search_space", "TUNABLE", "markdown_table", "NF_GAIN_HIGH"]


@dataclass(frozen=True)
class Factor:
    """One tuned option: ``option = f * default`` with ``f`` log-uniform in ``[low, high]``.

    Attributes
    ----------
    option : str
        The settings key (module docstring): a ``make_controller`` keyword, or ``table.field``.
    low, high : float
        The factor's range (``low < 1 < high``: the default is inside).
    fallback : float or tuple
        The default when the gain rule gives none for this arm (the constructor's default).
    description : str
    """

    option: str
    low: float
    high: float
    fallback: float | tuple
    description: str = ""

    @property
    def path(self) -> tuple[str, ...]:
        """The option's keys in the settings dict: ``("K",)``, ``("composite", "kappa")``."""
        return tuple(self.option.split("."))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Switch:
    """One optional term searched on or off: ``option = false`` in the preset when off.

    Attributes
    ----------
    option : str
        The term's table in the settings (``gamma``: ``[settings.gamma]``).
    description : str
    """

    option: str
    description: str = ""

    @property
    def path(self) -> tuple[str, ...]:
        return (self.option,)

    def to_dict(self) -> dict:
        return {"option": self.option, "switch": [True, False], "description": self.description}


@dataclass(frozen=True)
class Choice:
    """One named option searched over its values: ``option = value`` in the preset (``[settings.table] field``
    for ``table.field``).

    Attributes
    ----------
    option : str
        The settings key, as for :class:`Factor`.
    choices : tuple of str
        The values searched; the first is the default (trial 0's).
    description : str
    """

    option: str
    choices: tuple[str, ...]
    description: str = ""

    @property
    def path(self) -> tuple[str, ...]:
        return tuple(self.option.split("."))

    def to_dict(self) -> dict:
        return {"option": self.option, "choices": list(self.choices), "description": self.description}


#: One tuned option of any kind.
Option = Factor | Switch | Choice


def _gains(k: str, r: str, high: float = 4.0) -> tuple[Factor, Factor]:
    return (Factor(k, 0.25, high, PAPER_K, "PD part's stiffness (gain rule, per joint)"),
            Factor(r, 0.25, high, PAPER_R, "sliding-surface slope (gain rule, per joint)"))


#: The top of the NF default's ``K`` and ``r`` factors (the comment above ``_NF_SPACE``).
NF_GAIN_HIGH = 2.0


_NF_COMPOSITE = PRESETS["nf"].composite
_NF_KAPPA = _NF_COMPOSITE.kappa if _NF_COMPOSITE is not None else 135.0
#: The NF default's space: the gains, the rates, the composite's kappa, sigma and the two switchable terms. The
#: gains' factors are on :func:`~nf_pin.controllers.gains.nf_gain_rule`'s ``K`` (``a`` = 51.1 /s under its RK4
#: caps: at most 1 per joint and 2 on the coupled velocity loop over the workspace) and ``r`` (36 /s), which are
#: the tuned presets' values on the train splits (their ``K`` x3.4-4.0, ``r`` x1.1-3.7 of the paper-ratio rule):
#: x0.25-x2 spans 1-8 times the paper's joint-2 ``a``. Above x2 the coupled loop's ``\lambda_{max}(M^{-1} K) h``
#: at home passes RK4's real-axis limit 2.785 on the Panda (1.7 at x1).
_NF_SPACE: tuple[Option, ...] = _gains("K", "r", NF_GAIN_HIGH) + (
    Factor("rate_scale", 0.1, 10.0, NF_RATE_SCALE, "multiplier of the learning rates (37)"),
    Factor("composite.kappa", 0.25, 4.0, _NF_KAPPA,
           "composite term's gain kappa ([settings.composite]; where the term is on)"),
    Factor("sigma", 0.1, 10.0, PRESETS["nf"].law.sigma, "leak sigma of the update (29)"),
    Switch("gamma", "the regressor-side gain Gamma of Eq. (29) ([settings.gamma]): on or off"),
    Switch("composite", "the composite term ([settings.composite]): on or off"))

#: name -> the factors ``nf-pin tune`` searches (module docstring).
SEARCH_SPACES: dict[str, tuple[Option, ...]] = {
    "pd": _gains("K", "r"),
    "pd-gravity": _gains("K", "r"),
    "slotine-li": _gains("K_D", "Lambda") + (
        Factor("gamma", 0.1, 10.0, SL_GAMMA, "adaptation gain Gamma = gamma I (arm-scaled)"),),
    "slotine-li-composite": _gains("K_D", "Lambda") + (
        Factor("gamma", 0.1, 10.0, SL_GAMMA, "adaptation gain Gamma = gamma I (arm-scaled)"),
        Factor("lambda_f", 0.25, 5.0, DEFAULT_LAMBDA_F, "torque filter bandwidth (1/s)"),
        Factor("R", 0.1, 10.0, DEFAULT_RHO, "prediction-error weight R = rho I")),
    "rbf-nn": _gains("K", "r") + (
        Factor("gamma", 0.1, 10.0, RBF_GAMMA, "weight adaptation gain (arm-scaled)"),),
    "dnn": _gains("K", "r") + (
        Factor("rate_scale", 0.1, 10.0, DNN_RATE_SCALE, "multiplier of the learning rates (37)"),),
    "nf": _NF_SPACE,
    # the data-only class also chooses how its model's consequents are fitted: forward (Eq. (7), G_i then
    # inverted into W(0)) or inverse (Eq. (22) directly, the controller's weights): measured on train splits
    # (16 tasks, seed 0, 50 s, the shipped presets): panda 8 -> 16 of 16 tracked with the inverse fit, kinova
    # 13 -> 5 (docs/controller.md Sec. 14)
    # and how its identification data are excited: the multisine or levels held over each sampling period, which
    # identify the light directions the PD loop answers before a sample sees the multisine (the xArm7's joints 1
    # and 3: docs/identification.md, "Excitation signal"); on the train splits neither wins on every arm
    "nf-identified": _NF_SPACE + (
        Choice("identify.fit_target", ("forward", "inverse"),
               "the T-S model's consequents fitted forward (Eq. (7)) or inverse (Eq. (22), W(0) directly)"),
        Choice("identify.excitation_signal", ("multisine", "steps"),
               "the identification's excitation: a multisine, or random levels held over each sampling period")),
}
#: The controllers ``nf-pin tune`` accepts.
TUNABLE: tuple[str, ...] = tuple(SEARCH_SPACES)


def search_space(name: str) -> tuple[Option, ...]:
    """The factors of controller ``name``; a one-line :class:`InvalidInputError` naming the tunable ones."""
    try:
        return SEARCH_SPACES[name]
    except (KeyError, TypeError):
        raise InvalidInputError(f"controller {name!r} has no search space: tune one of {', '.join(TUNABLE)}") from None


def markdown_table() -> str:
    """The search spaces as the Markdown table of docs/tuning.md (one row per controller and option)."""
    rows = ["| controller | option | factor range (log-uniform) | default when the gain rule gives none | what |",
            "| --- | --- | --- | --- | --- |"]
    for name, space in SEARCH_SPACES.items():
        for f in space:
            if isinstance(f, Switch):
                rows.append(f"| {name} | `{f.option}` | on / off (a switch) | on | {f.description} |")
            elif isinstance(f, Choice):
                rows.append(f"| {name} | `{f.option}` | {' / '.join(f.choices)} (a choice) | {f.choices[0]} | "
                            f"{f.description} |")
            else:
                rows.append(f"| {name} | `{f.option}` | {f.low:g} - {f.high:g} | {f.fallback} | {f.description} |")
    return "\n".join(rows)
