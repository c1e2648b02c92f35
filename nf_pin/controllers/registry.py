"""The one list of controllers: names, labels, colours, gains, how each is built.

Everything that lists controllers reads :data:`CONTROLLERS`: the factory
(:func:`nf_pin.runner.make_controller`), ``nf-pin simulate --controller`` and ``reproduce
--controllers``, the sweep spec, the figure colours and labels (:mod:`nf_pin.visual.style`) and
the docs. A new controller is one :class:`ControllerSpec` here.

The NF variants' settings are the presets of :mod:`nf_pin.controllers.presets` (``nf-paper``, the
paper's method as written; ``nf``, nf-pin's default); :func:`nf_pin.controllers.resolve.resolve`
decides every controller's settings on an arm, the factory identifies (or loads) the T-S model and
hands both to :attr:`ControllerSpec.build`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from nf_pin.controllers.base import Controller
from nf_pin.controllers.computed_torque import ComputedTorqueController
from nf_pin.controllers.dnn import DNNController
from nf_pin.controllers.gains import model_gain_rule
from nf_pin.controllers.nf_accuracy import build_nf_controller
from nf_pin.controllers.pd import PDController, PDGravityController
from nf_pin.controllers.presets import NF_DEFAULT, NF_IDENTIFIED, NF_PAPER
from nf_pin.controllers.rbf_nn import DEFAULT_GAMMA as RBF_GAMMA
from nf_pin.controllers.rbf_nn import RBFNNController
from nf_pin.controllers.settings import NFSettings
from nf_pin.controllers.slotine_li import DEFAULT_GAMMA as SLOTINE_LI_GAMMA
from nf_pin.controllers.slotine_li import SlotineLiController
from nf_pin.controllers.slotine_li_composite import SlotineLiCompositeController
from nf_pin.exceptions import InvalidInputError

__all__ = ["ControllerSpec", "CONTROLLERS", "CONTROLLER_NAMES", "MODEL_CONTROLLERS", "NF_PAPER", "NF_DEFAULT",
           "NF_IDENTIFIED", "GAIN_SOURCES", "controller_spec"]

#: Where a controller's gains ``K``, ``r``, ``rates`` come from (:attr:`ControllerSpec.gains`).
GAIN_SOURCES = ("paper", "rule", "rule-paper", "model")

#: ``build(arm, scenario, model, settings)``: ``arm`` the nominal arm, ``scenario`` the run's
#: scenario or None, ``model`` the T-S model (NF controllers only), ``settings`` the resolved
#: :class:`~nf_pin.controllers.settings.NFSettings` (NF) or the constructor's options (a dict).
Builder = Callable[..., Controller]


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of the registry.

    Attributes
    ----------
    name : str
        The name the CLI, the tables and the sweep specs use.
    label : str
        Legend label (the paper's and the literature's names).
    color : str
        Line colour in every figure (Okabe-Ito colour-blind-safe palette).
    description : str
        One line for ``--help`` and the docs.
    build : callable
        ``build(arm, scenario, model, settings) -> Controller``.
    gain_names : (str, str) or None
        Option names of the PD part's ``(K, r)``, completed by the gain rule
        (:func:`nf_pin.controllers.gains.gain_rule`) when the caller does not give them.
    learning_rates : bool
        Takes the rate constants ``rates`` of Eq. (37) from the gain rule.
    adaptation_gain : float or None
        Default adaptation gain ``gamma``; on arms other than the paper's it is multiplied by
        :attr:`~nf_pin.controllers.gains.GainRule.adaptation_scale`.
    variant : dict or None
        NF controllers: their preset's ``{"identify": ..., "controller": ...}`` (the identification
        method and the law's fields, :meth:`NFSettings.variant_view`); they need a T-S model.
    variant_name : str
        ``"paper"`` / ``"default"`` / ``"identified"`` for the NF variants.
    gains : str
        Where the gains come from (:data:`GAIN_SOURCES`): ``"paper"`` the gain rule with the paper's
        (36)-(37) on an arm with the paper arm's dynamics; ``"rule"`` the NF gain rule on every arm
        (:func:`~nf_pin.controllers.gains.nf_gain_rule`: ``a`` = 51.1 /s, ``r`` = 36, caps over the
        workspace); ``"rule-paper"`` the NF gain rule on every arm but one with the paper arm's dynamics, which
        gets the paper's (36)-(37) (the Slotine-Li baselines: the NF default's ``K``, ``r`` as their ``K_D``,
        ``Lambda``); ``"model"`` the NF rule on the identified T-S model's inertia
        (:func:`~nf_pin.controllers.gains.model_gain_rule`),
        filled in when the controller is built: the arm's ``M(q)`` is never read.
    shipped_defaults : bool
        With no preset given, a shipped preset tuned on an arm of the same dynamics is the
        default (:func:`nf_pin.controllers.resolve.matched_preset`).
    constructor : type or None
        The baseline's class: its keyword arguments are the controller's settings (option names).
    """

    name: str
    label: str
    color: str
    description: str
    build: Builder = field(repr=False)
    gain_names: tuple[str, str] | None = ("K", "r")
    learning_rates: bool = False
    adaptation_gain: float | None = None
    variant: dict | None = None
    variant_name: str = ""
    constructor: type | None = None
    gains: str = "paper"
    shipped_defaults: bool = False

    @property
    def needs_model(self) -> bool:
        """True for the NF controllers (they take an identified T-S model)."""
        return self.variant is not None


def _nf_builder(name: str, variant_name: str, gains: str = "paper") -> Builder:
    def build(arm, scenario, model, settings: NFSettings):
        if gains == "model" and (settings.law.K is None or settings.law.rates is None):
            rule = model_gain_rule(model, arm)  # the identified model's inertia, not the arm's M(q)
            settings = settings.override({k: tuple(getattr(rule, k).tolist()) for k in ("K", "rates")
                                          if getattr(settings.law, k) is None})
        return build_nf_controller(model, settings, arm, scenario.trajectory if scenario is not None else None,
                                   duration=scenario.duration if scenario is not None else None,
                                   name=name, variant=variant_name)
    return build


def _rbf(arm, scenario, model, options):
    if "trajectory" not in options and "centers" not in options and scenario is not None:
        options = {**options, "trajectory": scenario.trajectory}
    return RBFNNController(arm, **options)


def _dnn(arm, scenario, model, options):
    # the units are placed on the run's desired path (docs/dnn.md), as the RBF network's centres
    if "trajectory" not in options and scenario is not None:
        options = {**options, "trajectory": scenario.trajectory}
    return DNNController(arm, **options)


def _computed_torque(arm, scenario, model, options):
    # The exact model: the scenario's plant (payload included) when there is a scenario.
    return ComputedTorqueController(scenario.plant if scenario is not None else arm, **options)


def _computed_torque_nominal(arm, scenario, model, options):
    # The nominal model: the arm the controller is built on, unaware of a payload change (Fig. 4).
    return ComputedTorqueController(arm, name="computed-torque-nominal", **options)


_SPECS = (
    ControllerSpec("nf", "NF, nf-pin default", "#D55E00",
                   "the paper's dynamic-inversion NF adaptive controller, nf-pin's default variant",
                   _nf_builder("nf", "default"), learning_rates=True, variant=NF_DEFAULT,
                   variant_name="default", gains="rule", shipped_defaults=True),
    ControllerSpec("nf-identified", "NF, identified model only", "#F0E442",
                   "nf's law with W(0) the identified T-S model's weights (35) and gains from the model's "
                   "inertia: no nominal arm anywhere",
                   _nf_builder("nf-identified", "identified", gains="model"), learning_rates=True,
                   variant=NF_IDENTIFIED, variant_name="identified", gains="model", shipped_defaults=True),
    ControllerSpec("nf-paper", "NF of Sun et al. 2003, as written", "#8C3B00",
                   "the same controller with the paper's method as written (Secs. 4.1-4.2)",
                   _nf_builder("nf-paper", "paper"), learning_rates=True, variant=NF_PAPER,
                   variant_name="paper"),
    ControllerSpec("pd", "PD", "#0072B2", "the PD part of Eq. (25) alone",
                   lambda arm, scenario, model, options: PDController(arm.n, **options), constructor=PDController),
    ControllerSpec("pd-gravity", "PD + gravity", "#56B4E9", "PD plus the nominal arm's gravity",
                   lambda arm, scenario, model, options: PDGravityController(arm, **options),
                   constructor=PDGravityController),
    ControllerSpec("computed-torque", "computed torque (exact model, knows the payload)", "#555555",
                   "inverse dynamics with the exact model (the scenario's plant, payload included)", _computed_torque,
                   gain_names=None, constructor=ComputedTorqueController),
    ControllerSpec("computed-torque-nominal", "computed torque (nominal model)", "#999999",
                   "inverse dynamics with the nominal arm's model (unaware of a payload change): the honest "
                   "comparator of Fig. 4", _computed_torque_nominal, gain_names=None,
                   constructor=ComputedTorqueController),
    ControllerSpec("slotine-li", "Slotine-Li adaptive", "#CC79A7",
                   "Slotine-Li adaptive control from the nominal arm's parameters",
                   lambda arm, scenario, model, options: SlotineLiController(arm, **options),
                   gain_names=("K_D", "Lambda"), adaptation_gain=SLOTINE_LI_GAMMA, constructor=SlotineLiController,
                   gains="rule-paper"),
    ControllerSpec("slotine-li-composite", "composite Slotine-Li adaptive", "#882255",
                   "Slotine-Li with the filtered-torque prediction error in the update (Slotine & Li 1989)",
                   lambda arm, scenario, model, options: SlotineLiCompositeController(arm, **options),
                   gain_names=("K_D", "Lambda"), adaptation_gain=SLOTINE_LI_GAMMA,
                   constructor=SlotineLiCompositeController, gains="rule-paper"),
    ControllerSpec("rbf-nn", "RBF neural network", "#E69F00",
                   "a structured RBF network (142 neurons on two_link), zero initial weights", _rbf,
                   adaptation_gain=RBF_GAMMA, constructor=RBFNNController),
    ControllerSpec("dnn", "dynamic NN [18] (reconstruction)", "#009E73",
                   "a dynamical-NN dynamic-inversion controller (154 neurons on two_link), zero initial weights; "
                   "the paper's comparator [18] as reconstructed in docs/dnn.md", _dnn, learning_rates=True,
                   constructor=DNNController),
)

#: name -> :class:`ControllerSpec`, in the order of tables and legends.
CONTROLLERS: dict[str, ControllerSpec] = {s.name: s for s in _SPECS}
#: The names, in order (``nf-pin simulate --controller`` choices).
CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLERS)
#: Controllers that need an identified T-S model.
MODEL_CONTROLLERS: tuple[str, ...] = tuple(s.name for s in _SPECS if s.needs_model)


def controller_spec(name: str) -> ControllerSpec:
    """The registry entry of ``name``.

    Parameters
    ----------
    name : str
        A controller name of :data:`CONTROLLERS`.

    Returns
    -------
    ControllerSpec
        Its registry entry.

    Raises
    ------
    InvalidInputError
        Unknown name (the message lists the names).
    """
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise InvalidInputError(f"unknown controller {name!r}: use one of {', '.join(CONTROLLER_NAMES)}") from None
