"""What a sweep may vary, in one table: :data:`PARAMETER_TABLE`, and the lists derived from it.

Controller names, the NF variants, the gain names and the identification settings are not written
here: they come from the controller registry (:mod:`nf_pin.controllers.registry`) and the
signature of :func:`nf_pin.identification.identify`.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

from nf_pin.controllers.registry import CONTROLLER_NAMES, CONTROLLERS, MODEL_CONTROLLERS
from nf_pin.identification import identify
from nf_pin.sweep.schema import Rule

__all__ = ["CONTROLLER_NAMES", "CONTROLLER_PARAMETERS", "IDENTIFICATION_SETTINGS", "MODEL_CONTROLLERS",
           "OPTION_NAMES", "PARAMETERS", "PARAMETER_TABLE", "PLANT_PARAMETERS", "Parameter"]

# ---------------------------------------------------------------------- from the controller registry
# CONTROLLER_NAMES (the controllers a sweep can run) and MODEL_CONTROLLERS (those built on an
# identified T-S model, identified once per settings on the client) are the registry's.
#: Controllers with the PD gains ``K``, ``r`` of Eq. (25).
_GAIN_CONTROLLERS: tuple[str, ...] = tuple(n for n, s in CONTROLLERS.items() if s.gain_names is not None)
#: Constructor keyword of a swept parameter, where the controller names it otherwise
#: (Slotine-Li's ``Lambda`` plays the role of ``r``, ``K_D`` that of ``K``).
OPTION_NAMES: dict[str, dict[str, str]] = {n: dict(zip(("K", "r"), s.gain_names, strict=True))
                                           for n, s in CONTROLLERS.items()
                                           if s.gain_names is not None and s.gain_names != ("K", "r")}


# ---------------------------------------------------------------------- the sweepable parameters
@dataclass(frozen=True)
class Parameter:
    """A parameter a spec may sweep: its meaning, the rule of each value, and who uses it.

    ``per_joint``: a value may also be a list of one number per joint. ``users``: the controllers
    that use it (``None``: a parameter of the simulated plant, used by every controller).
    """

    meaning: str
    value: Rule
    per_joint: bool = False
    users: tuple[str, ...] | None = None


_GAIN = Rule("number", low=0.0, strict=True)
#: Every parameter a spec may sweep, in table-column order: the one place the lists below come from.
PARAMETER_TABLE: dict[str, Parameter] = {
    "payload": Parameter("extra point mass at the tool frame (kg), unknown to the controller (Fig. 4)",
                         Rule("number", low=0.0, unit="kg")),
    "disturbance": Parameter("constant disturbance torque at every joint (N m), or one value per joint (Fig. 3)",
                             Rule("number", unit="N m"), per_joint=True),
    "onset": Parameter("time from which the disturbance acts (s)", Rule("number", low=0.0, unit="s")),
    "noise": Parameter("measurement noise: std of the Gaussian error on q (rad) and q' (rad/s) seen by the controller",
                       Rule("number", low=0.0, unit="rad, rad/s")),
    "friction_viscous": Parameter("viscous joint friction F_v of F(q, q') in Eq. (3), plant only (scalar or per joint)",
                                  Rule("number", low=0.0, unit="N m s/rad"), per_joint=True),
    "friction_coulomb": Parameter("Coulomb joint friction F_c of F(q, q') in Eq. (3), plant only (scalar or per joint)",
                                  Rule("number", low=0.0, unit="N m"), per_joint=True),
    "K": Parameter("feedback gain K of Eq. (25) (scalar or one value per joint)", _GAIN, per_joint=True,
                   users=_GAIN_CONTROLLERS),
    "r": Parameter("sliding-surface slope r, C = [r, I] (scalar or one value per joint)", _GAIN, per_joint=True,
                   users=_GAIN_CONTROLLERS + ("computed-torque", "computed-torque-nominal")),  # Kp = r^2, Kd = 2 r
    "r0": Parameter("convergence rate r_0 of the NF system, Eq. (23) (scalar or one value per joint)", _GAIN,
                    per_joint=True, users=MODEL_CONTROLLERS + ("dnn",)),
    "rate_scale": Parameter("scale on the NF learning rates (adaptation laws)", Rule("number", low=0.0),
                            users=MODEL_CONTROLLERS + ("dnn",)),
    "sigma": Parameter("sigma-modification leakage of the NF adaptation laws", Rule("number", low=0.0),
                       users=MODEL_CONTROLLERS + ("rbf-nn", "dnn")),
    "identification_seed": Parameter("seed of the T-S identification (one model per seed, computed once)",
                                     Rule("whole", low=0), users=MODEL_CONTROLLERS),
}
#: Parameter name -> meaning.
PARAMETERS: dict[str, str] = {k: p.meaning for k, p in PARAMETER_TABLE.items()}
#: Parameters of the simulated plant, used by every controller.
PLANT_PARAMETERS: tuple[str, ...] = tuple(k for k, p in PARAMETER_TABLE.items() if p.users is None)
#: The parameters each controller uses beyond the plant's.
CONTROLLER_PARAMETERS: dict[str, tuple[str, ...]] = {
    c: tuple(k for k, p in PARAMETER_TABLE.items() if p.users is not None and c in p.users) for c in CONTROLLER_NAMES}
#: Settings of ``[identification]``: the keywords of :func:`nf_pin.identification.identify` after the arm.
IDENTIFICATION_SETTINGS: tuple[str, ...] = tuple(
    p.name for p in list(inspect.signature(identify).parameters.values())[1:]
    if p.kind in (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    and p.name not in ("arm", "validation_data", "gk_options", "free_run_check", "settings"))
