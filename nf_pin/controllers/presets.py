"""The named settings of the NF controller: ``nf-paper`` (the paper as written) and ``nf`` (nf-pin's default).

Each preset is one :class:`~nf_pin.controllers.settings.NFSettings`; the gains ``K``, ``r``,
``rates`` are left to the arm's gain rule, which :func:`nf_pin.controllers.resolve.resolve` applies.
:data:`NF_PAPER` and :data:`NF_DEFAULT` are the presets' ``{"identify": ..., "controller": ...}``
views (:meth:`~nf_pin.controllers.settings.NFSettings.variant_view`): the identification keyword
arguments and the law's readings, as the CLI's ``identify --for``, the sweeps and the model checks
read them.
"""

from __future__ import annotations

from nf_pin.controllers.settings import (
    Composite,
    IdentifySettings,
    LeakShaping,
    NFSettings,
    PaperLaw,
    RegressorGain,
    TaskWeights,
    Warmup,
)
from nf_pin.exceptions import InvalidInputError

__all__ = ["PRESETS", "NF_OTHER_ARM", "NF_PAPER", "NF_DEFAULT", "preset_settings"]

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
    # nf-pin's default (docs/controller.md, Secs. 4-5, 11-12: the measurements behind each choice): the local
    # fit with b_i, rates x0.1, x-hat(0) = x_d(0), the reference x-hat (23), max-entry ||Y||; W(0) fitted along
    # the task to the nominal arm's inverse dynamics; the whitened Gamma plus 30 on the bias block; the leak per
    # block; a 5 s warm-up of the rates; joint 2's rate x20; the composite term in its integral form (memory
    # 1/beta = 1.5 s, lambda = 100 /s, the identified weights as the bracket model, kappa = 135, on from 1 s to
    # full at 3 s), with which the leak is nearly off (sigma = 1e-6).
    "nf": NFSettings(
        controller="nf",
        law=PaperLaw(rate_scale=0.1, rate_norm="max_entry", xhat_dynamics="reference", xhat0="desired",
                     premise="nf", sigma=1e-6, W0="initial", bias0="model", rate_factors=(1.0, 20.0)),
        identify=IdentifySettings(rules=8, kappa=4.0, fit="local", bias=True),
        initial_weights=TaskWeights(target="nominal", ridge=1e-6), gamma=RegressorGain("whiten", 1e-3, 30.0),
        leak=LeakShaping((1.0, 0.3, 1e-3)), warmup=Warmup(5.0, 0.01),
        composite=Composite(lam=100.0, kappa=135.0, gamma="law", memory=1.5, onset=(1.0, 3.0), scale="warmup")),
}
#: ``nf`` on an arm without the paper arm's dynamics: no per-joint rate factors, no regressor-side Gamma, no
#: composite term, sigma = 3e-3. Joint 2's rate factor and the whitened Gamma were fitted on the two-link arm;
#: on the UR5 and the Panda they track worse and the dense Gamma costs a step time growing as n_a^2
#: (docs/controller.md Sec. 11 has the measurements).
NF_OTHER_ARM: dict[str, dict] = {"nf": {"rate_factors": None, "gamma": False, "composite": False, "sigma": 3e-3}}

#: ``nf-paper``'s and ``nf``'s ``{"identify": ..., "controller": ...}`` views.
NF_PAPER = PRESETS["nf-paper"].variant_view()
NF_DEFAULT = PRESETS["nf"].variant_view()


def preset_settings(name: str) -> NFSettings:
    """The named preset (:data:`PRESETS`), or a one-line error listing them."""
    try:
        return PRESETS[name]
    except KeyError:
        raise InvalidInputError(f"unknown NF preset {name!r}: use one of {', '.join(PRESETS)}") from None
