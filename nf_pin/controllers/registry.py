"""The one list of controllers: names, labels, colours, gains, how each is built.

Everything that lists controllers reads :data:`CONTROLLERS`: the factory
(:func:`nf_pin.runner.make_controller`), ``nf-pin simulate --controller`` and ``reproduce
--controllers``, the sweep spec, the figure colours and labels (:mod:`nf_pin.visual.style`) and
the docs. A new controller is one :class:`ControllerSpec` here.

The NF variants carry their identification and controller settings (:data:`NF_PAPER`, the
paper's method as written; :data:`NF_DEFAULT`, nf-pin's default variant); the factory identifies
(or loads) the T-S model and hands it to :attr:`ControllerSpec.build`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from nf_pin.controllers.base import Controller
from nf_pin.controllers.computed_torque import ComputedTorqueController
from nf_pin.controllers.dnn import DNNController
from nf_pin.controllers.gains import is_paper_arm
from nf_pin.controllers.nf_accuracy import accuracy_settings
from nf_pin.controllers.nf_adaptive import NFAdaptiveController
from nf_pin.controllers.pd import PDController, PDGravityController
from nf_pin.controllers.rbf_nn import DEFAULT_GAMMA as RBF_GAMMA
from nf_pin.controllers.rbf_nn import RBFNNController
from nf_pin.controllers.slotine_li import DEFAULT_GAMMA as SLOTINE_LI_GAMMA
from nf_pin.controllers.slotine_li import SlotineLiController
from nf_pin.exceptions import InvalidInputError

__all__ = ["ControllerSpec", "CONTROLLERS", "CONTROLLER_NAMES", "MODEL_CONTROLLERS", "NF_PAPER", "NF_DEFAULT",
           "NF_ACCURACY", "NF_COMPOSITE", "controller_spec"]

#: The paper's method as written, every open point at its most literal reading (docs/readings.md
#: quotes the sentence each rests on): 8 rules, w = 2, kappa = 9.8, Eq. (12) as printed, global
#: least squares (10) weighted by theta of Eq. (9) (the Gaussians), the forward fit, no b_bar, data
#: from the control process without added excitation; b_i(0) = 0, the rates (37) as given with
#: ||Y||_inf of Eq. (2) (running sup of |Y|), x-hat by Eq. (20) driven by u_I, x-hat(0) = x(0),
#: premise = the NF state, W_0 = W(0), sigma = 1e-3 (not given; the Theorem needs sigma > 0).
NF_PAPER = {
    "identify": {"rules": 8, "kappa": 9.8, "fit": "global", "bias": False, "consequent_weights": "gaussian",
                 "width_formula": "printed", "fit_target": "forward", "excitation": 0.0},
    "controller": {"rate_scale": 1.0, "xhat0": "plant", "premise": "nf", "bias0": "zero", "rate_norm": "sup",
                   "xhat_dynamics": "ts_model", "sigma": 1e-3, "W0": "initial"},
}
#: The accuracy options of the default variant (Issue 12; docs/controller.md, "Accuracy options"), resolved
#: along the run's task by :func:`nf_pin.controllers.nf_accuracy.accuracy_settings`: W(0) fitted along x_d to
#: the nominal arm's inverse dynamics (prior knowledge of the nominal model, as Slotine-Li's theta(0)), the
#: whitened regressor-side gain Gamma plus 30 on the bias block, the leak Sigma per block, joint 2's rate x10,
#: a 5 s warm-up of the rates. Gamma and the rate factors on the paper's two-link arm only: on ur5 and panda
#: (fig2, 20 s) x1 tracks 2-5x better than x10, Gamma = I as well as the whitened one, and the dense Gamma
#: costs 17x the step time on panda (n_a = 176).
NF_ACCURACY = {"initial_weights": "task-nominal", "task_ridge": 1e-6, "gamma": "whiten", "gamma_eps": 1e-3,
               "gamma_bias": 30.0, "leak": (1.0, 0.3, 1e-3), "sigma": 3e-3, "rate_factors": (1.0, 10.0),
               "warmup": (5.0, 0.01)}
#: The composite law of the default variant on the paper's two-link arm (Issue 12; docs/controller.md Sec. 12):
#: the torque-prediction-error term in its integral form (memory 1/beta = 0.67 s) along the law's own regressor
#: filtered (lambda = 100 /s), the identified weights (35) as the model of the error dynamics, the law's Gamma,
#: kappa = 135 (a third of the RK4 limit at 1 ms), on from 1 s to full at 3 s; with it the leak is nearly off
#: (sigma = 1e-6: the Theorem needs sigma > 0, 3e-3 costs the payload's accuracy) and joint 2's rate is x20
#: (the first 10 s). Merged over NF_ACCURACY on the paper's arm only (the builder), like Gamma and the rate factors.
NF_COMPOSITE = {"composite": {"lam": 100.0, "kappa": 135.0, "nu": 0.0, "gamma": "law", "scale": "warmup",
                              "bracket": "identified", "memory": 1.5, "onset": (1.0, 3.0)},
                "sigma": 1e-6, "rate_factors": (1.0, 20.0)}
#: nf-pin's default (see docs/controller.md for the measurements behind every deviation); ``paper_arm``: the
#: settings added on the paper's two-link arm.
NF_DEFAULT = {
    "identify": {"rules": 8, "kappa": 4.0, "fit": "local", "bias": True},
    "controller": {"rate_scale": 0.1, "xhat0": "desired", "premise": "nf", "bias0": "model", **NF_ACCURACY},
    "paper_arm": NF_COMPOSITE,
}

#: ``build(arm, scenario, model, options)``: ``arm`` the nominal arm, ``scenario`` the run's
#: scenario or None, ``model`` the T-S model (NF controllers only), ``options`` the constructor's.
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
        ``build(arm, scenario, model, options) -> Controller``.
    gain_names : (str, str) or None
        Option names of the PD part's ``(K, r)``, completed by the gain rule
        (:func:`nf_pin.controllers.gains.gain_rule`) when the caller does not give them.
    learning_rates : bool
        Takes the rate constants ``rates`` of Eq. (37) from the gain rule.
    adaptation_gain : float or None
        Default adaptation gain ``gamma``; on arms other than the paper's it is multiplied by
        :attr:`~nf_pin.controllers.gains.GainRule.adaptation_scale`.
    variant : dict or None
        NF controllers: ``{"identify": ..., "controller": ...}`` settings; they need a T-S model.
    variant_name : str
        ``"paper"`` / ``"default"`` for the NF variants.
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

    @property
    def needs_model(self) -> bool:
        """True for the NF controllers (they take an identified T-S model)."""
        return self.variant is not None


def _nf_builder(name: str, variant_name: str, variant: dict) -> Builder:
    def build(arm, scenario, model, options):
        paper_arm = is_paper_arm(arm)
        settings = {**variant["controller"], **(variant.get("paper_arm", {}) if paper_arm else {}), **options}
        if not paper_arm:  # joint 2's rate factor and the whitened Gamma are the two-link arm's (docs/controller.md)
            for key in ("rate_factors", "gamma", "gamma_bias"):
                if key not in options:
                    settings.pop(key, None)
        # the accuracy options (Issue 12) along the run's task, from the nominal arm and the model
        settings = accuracy_settings(model, arm, scenario.trajectory if scenario is not None else None, settings)
        return NFAdaptiveController(model, name=name, variant=variant_name, **settings)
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
                   _nf_builder("nf", "default", NF_DEFAULT), learning_rates=True, variant=NF_DEFAULT,
                   variant_name="default"),
    ControllerSpec("nf-paper", "NF of Sun et al. 2003, as written", "#8C3B00",
                   "the same controller with the paper's method as written (Secs. 4.1-4.2)",
                   _nf_builder("nf-paper", "paper", NF_PAPER), learning_rates=True, variant=NF_PAPER,
                   variant_name="paper"),
    ControllerSpec("pd", "PD", "#0072B2", "the PD part of Eq. (25) alone",
                   lambda arm, scenario, model, options: PDController(arm.n, **options)),
    ControllerSpec("pd-gravity", "PD + gravity", "#56B4E9", "PD plus the nominal arm's gravity",
                   lambda arm, scenario, model, options: PDGravityController(arm, **options)),
    ControllerSpec("computed-torque", "computed torque (exact model, knows the payload)", "#555555",
                   "inverse dynamics with the exact model (the scenario's plant, payload included)", _computed_torque,
                   gain_names=None),
    ControllerSpec("computed-torque-nominal", "computed torque (nominal model)", "#999999",
                   "inverse dynamics with the nominal arm's model (unaware of a payload change): the honest "
                   "comparator of Fig. 4", _computed_torque_nominal, gain_names=None),
    ControllerSpec("slotine-li", "Slotine-Li adaptive", "#CC79A7",
                   "Slotine-Li adaptive control from the nominal arm's parameters",
                   lambda arm, scenario, model, options: SlotineLiController(arm, **options),
                   gain_names=("K_D", "Lambda"), adaptation_gain=SLOTINE_LI_GAMMA),
    ControllerSpec("rbf-nn", "RBF neural network", "#E69F00",
                   "a structured RBF network (142 neurons on two_link), zero initial weights", _rbf,
                   adaptation_gain=RBF_GAMMA),
    ControllerSpec("dnn", "dynamic NN [18] (reconstruction)", "#009E73",
                   "a dynamical-NN dynamic-inversion controller (154 neurons on two_link), zero initial weights; "
                   "the paper's comparator [18] as reconstructed in docs/dnn.md", _dnn, learning_rates=True),
)

#: name -> :class:`ControllerSpec`, in the order of tables and legends.
CONTROLLERS: dict[str, ControllerSpec] = {s.name: s for s in _SPECS}
#: The names, in order (``nf-pin simulate --controller`` choices).
CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLERS)
#: Controllers that need an identified T-S model.
MODEL_CONTROLLERS: tuple[str, ...] = tuple(s.name for s in _SPECS if s.needs_model)


def controller_spec(name: str) -> ControllerSpec:
    """The registry entry of ``name``; :class:`~nf_pin.exceptions.InvalidInputError` listing the names if unknown."""
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise InvalidInputError(f"unknown controller {name!r}: use one of {', '.join(CONTROLLER_NAMES)}") from None
