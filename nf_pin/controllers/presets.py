"""The named settings of the NF controller: ``nf-paper`` (the paper as written), ``nf`` (nf-pin's default) and
``nf-identified`` (the default law on the identified model only).

Each preset is one :class:`~nf_pin.controllers.settings.NFSettings`, the same structure on every arm; the
gains ``K``, ``r``, ``rates`` are left to the gain rule, which :func:`nf_pin.controllers.resolve.resolve`
applies (or, for ``nf-identified``, the identified model's gain rule when the controller is built).
:data:`NF_PAPER`, :data:`NF_DEFAULT` and :data:`NF_IDENTIFIED` are the presets' ``{"identify": ..., "controller": ...}``
views (:meth:`~nf_pin.controllers.settings.NFSettings.variant_view`): the identification keyword
arguments and the law's readings, as the CLI's ``identify --for``, the sweeps and the model checks
read them.
"""

from __future__ import annotations

from dataclasses import replace

from nf_pin.controllers.settings import (
    Composite,
    IdentifySettings,
    LeakShaping,
    NFSettings,
    PaperLaw,
    RateCap,
    RegressorGain,
    TaskWeights,
    Warmup,
)
from nf_pin.exceptions import InvalidInputError

__all__ = ["PRESETS", "NF_PAPER", "NF_DEFAULT", "NF_IDENTIFIED", "preset_settings"]

#: The named NF presets.
PRESETS: dict[str, NFSettings] = {
    # The paper's method as written, every open point at its most literal reading (docs/readings.md):
    # 8 rules, w = 2, kappa = 9.8, Eq. (12) as printed, global least squares (10) weighted by the
    # Gaussians' theta (9), the forward fit, no b_bar, no added excitation; b_i(0) = 0, the rates (37)
    # as given with ||Y||_inf of Eq. (2) (running sup of |Y|), x-hat by Eq. (20) driven by u_I,
    # x-hat(0) = x(0), premise = the NF state, W_0 = W(0), sigma = 1e-3 (not given; the Theorem needs > 0).
    "nf-paper": NFSettings(
        controller="nf-paper", law=PaperLaw(),
        identify=IdentifySettings(rules=8, kappa=9.8, fit="global", bias=False, consequent_weights="gaussian",
                                  width_formula="printed", fit_target="forward", excitation=0.0)),
    # nf-pin's default on every arm (docs/controller.md, Secs. 4-5, 11-12: the measurements behind each term): the
    # local fit with b_i, rates x0.1, x-hat(0) = x_d(0), the reference x-hat (23), max-entry ||Y||; W(0) fitted
    # along the task to the nominal arm's inverse dynamics; the whitened Gamma plus 30 on the bias block; the leak
    # per block; a 5 s warm-up of the rates; the composite term in its integral form (forgetting rate beta = 1.5 /s,
    # lambda = 100 /s, the identified weights as the bracket model, kappa = 135, on from 1 s to full at 3 s), with
    # which the leak is nearly off (sigma = 1e-6). No per-joint rate factor; K, r, rates from the gain rule on
    # every arm (the paper's arm included). A shipped preset tuned on an arm of the same dynamics replaces these
    # values there (resolve.matched_preset).
    "nf": NFSettings(
        controller="nf",
        law=PaperLaw(rate_scale=0.1, rate_norm="max_entry", xhat_dynamics="reference", xhat0="desired",
                     premise="nf", sigma=1e-6, W0="initial", bias0="model"),
        identify=IdentifySettings(rules=8, kappa=4.0, fit="local", bias=True),
        initial_weights=TaskWeights(target="nominal", ridge=1e-6), gamma=RegressorGain("whiten", 1e-3, 30.0),
        leak=LeakShaping((1.0, 0.3, 1e-3)), warmup=Warmup(5.0, 0.01),
        composite=Composite(lam=100.0, kappa=135.0, gamma="law", memory=1.5, onset=(1.0, 3.0), scale="warmup"),
        rate_cap=RateCap(margin=0.1, inertia="arm")),
}
#: ``nf``'s law with W(0) the identified model's weights (35) (no task-fitted W(0): that needs the nominal arm) and
#: without the Routh cap (its ``inertia = "model"`` form lost panda's train tasks: 7 of 50 tracked against 33);
#: its gains come from the identified model (:func:`nf_pin.controllers.gains.model_gain_rule`), and its model from
#: the data alone (``consequent_prior = "none"``: not the n-DOF design's prior, which pulls each rule toward the
#: nominal arm's local model, nf_pin.identification.design): it knows no nominal arm on any arm.
PRESETS["nf-identified"] = replace(PRESETS["nf"].override({"initial_weights": False,
                                                           "identify": {"consequent_prior": "none"},
                                                           "rate_cap": False}),
                                   controller="nf-identified")

#: ``nf-paper``'s, ``nf``'s and ``nf-identified``'s ``{"identify": ..., "controller": ...}`` views.
NF_PAPER = PRESETS["nf-paper"].variant_view()
NF_DEFAULT = PRESETS["nf"].variant_view()
NF_IDENTIFIED = PRESETS["nf-identified"].variant_view()


def preset_settings(name: str) -> NFSettings:
    """The named preset (:data:`PRESETS`), or a one-line error listing them."""
    try:
        return PRESETS[name]
    except KeyError:
        raise InvalidInputError(f"unknown NF preset {name!r}: use one of {', '.join(PRESETS)}") from None
