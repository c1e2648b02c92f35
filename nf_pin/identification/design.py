r"""Identification settings per arm: the paper's on its arm, an n-DOF design elsewhere.

The paper identifies one two-link arm (Sec. 4.1) and says nothing about excitation, clustering
space or constraints. What works there fails on n-DOF arms (docs/experiments.md Sec. 4: on the
UR5 and Panda no G_i is positive definite and sum theta_i G_i^-1 is 148-276 % off M(q)). The
settings a caller leaves unset (``None``) are resolved here, from the arm alone:

- **the paper's arm** (recognised by its physics, :func:`nf_pin.controllers.gains.is_paper_arm`,
  whatever its name or path), or data without an arm: excitation 0.1 of the task torque, product-space clustering
  ``[x, u, q'']``, consequents as least squares gives them: every two-link number stays as
  documented (and as the tests pin it);
- **any other arm** (:data:`NDOF_DESIGN`, measured in docs/experiments.md Sec. 6):

  - *excitation*: a multisine of each joint's task-torque RMS times a level chosen per arm from
    the data: one identification per level of :data:`NDOF_EXCITATION_CANDIDATES`; the strongest
    level whose model passes the data checks (every G_i positive definite, smallest validation
    VAF >= 0.8) is kept (more excitation identifies G_i better: docs/identification.md); if none
    passes, the level with the best smallest validation VAF (the task torque comes from the arm's own inverse
    dynamics along its trajectory, so the excitation is scaled per joint to the arm's inertia);
  - *clustering space*: the premise ``x`` alone (2n dimensions instead of the product space's
    4n, where 8 clusters on 400 samples are sparse; and 10x faster);
  - *consequents*: ``"auto"``: the local least squares, replaced by the SPD-constrained fit of
    :mod:`nf_pin.fuzzy.spd` when one of its G_i is not positive definite, unless the SPD fit's
    smallest validation VAF is below the free fit's by more than 0.05 (then the free fit is kept
    and the verdict says its G_i are not PD); global fits, the paper's Eq. (10), are never
    constrained;
  - *consequent prior* (:data:`NDOF_CONSEQUENT_PRIOR`, ``"nominal"``): for local fits with b in the
    forward form, each rule's consequents are pulled toward the nominal arm's local model at its
    centre (:mod:`nf_pin.identification.prior`): a grey-box model, which reads the nominal arm's
    dynamics. :func:`identification_prior` says whether an identification applies it (the league
    labels such a controller's information ``nominal``); ``consequent_prior="none"`` gives the
    data-only fit.

Without the prior the design reads the arm's inverse dynamics only to scale the excitation
torque, as the two-link default does.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from nf_pin.controllers.gains import is_paper_arm
from nf_pin.controllers.settings import IdentifySettings

__all__ = ["IdentificationDesign", "PAPER_ARM_DESIGN", "NDOF_DESIGN", "NDOF_EXCITATION", "NDOF_EXCITATION_CANDIDATES",
           "design_for", "resolve_design", "applied_prior", "identification_prior"]

#: Excitation RMS of the n-DOF design, as a fraction of each joint's task-torque RMS.
NDOF_EXCITATION = 1.0
#: The excitation levels the n-DOF design tries when the caller sets none (the strongest whose model
#: has PD G_i and smallest validation VAF >= 0.8 is kept; else the best VAF).
NDOF_EXCITATION_CANDIDATES = (1.0, 0.3, 0.1)
#: The n-DOF design's consequent prior (``nf_pin.identification.prior``).
NDOF_CONSEQUENT_PRIOR = "nominal"


@dataclass(frozen=True)
class IdentificationDesign:
    """The settings :func:`~nf_pin.identification.identify` takes from the arm when left unset."""

    name: str
    excitation: float
    clustering_space: str
    consequent_constraint: str
    excitation_candidates: tuple = ()
    consequent_prior: str = "none"

    def to_dict(self) -> dict:
        return asdict(self)


PAPER_ARM_DESIGN = IdentificationDesign("paper-arm", 0.1, "product", "none")
NDOF_DESIGN = IdentificationDesign("n-dof", NDOF_EXCITATION, "premise", "auto", NDOF_EXCITATION_CANDIDATES,
                                   NDOF_CONSEQUENT_PRIOR)


def design_for(arm) -> IdentificationDesign:
    """:data:`PAPER_ARM_DESIGN` on the paper's arm or without an arm, :data:`NDOF_DESIGN` on any other."""
    if arm is None or is_paper_arm(arm):
        return PAPER_ARM_DESIGN
    return NDOF_DESIGN


def resolve_design(arm, *, excitation, clustering_space, consequent_constraint, consequent_prior=None):
    """The four settings with every ``None`` replaced by the arm's design; also the design's name."""
    d = design_for(arm)
    return (d.excitation if excitation is None else excitation,
            d.clustering_space if clustering_space is None else clustering_space,
            d.consequent_constraint if consequent_constraint is None else consequent_constraint,
            d.consequent_prior if consequent_prior is None else consequent_prior,
            d.name)


def applied_prior(prior: str, *, given: bool, fit: str, bias: bool, fit_target: str) -> str:
    """The consequent prior an identification applies: the design's ``"nominal"`` is for local fits with b in
    the forward form (``"none"`` for any other fit); a prior the caller gives (``given``) stays as given."""
    if prior == "nominal" and not given and (fit != "local" or not bias or fit_target != "forward"):
        return "none"
    return prior


def identification_prior(arm, identify) -> str:
    """``"nominal"`` when identifying with the settings ``identify`` (an ``IdentifySettings.to_dict()``) on
    ``arm`` pulls the consequents toward the nominal arm (module docstring), else ``"none"``."""
    settings = {**IdentifySettings().to_dict(), **identify}  # what identify() takes for a setting left out
    given = settings.get("consequent_prior")  # None (unset) is left out of to_dict()
    prior = design_for(arm).consequent_prior if given is None else given
    return applied_prior(prior, given=given is not None, fit=settings["fit"], bias=bool(settings["bias"]),
                         fit_target=settings["fit_target"])
