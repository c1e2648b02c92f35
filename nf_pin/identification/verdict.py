r"""Is an identified T-S model usable for the NF controller? The checks and the verdict.

The controller inverts the model through ``G_F^{-1} = sum_i theta_i G_i^{-1}`` (Eq. (22)), and
its derivation and proof need what the paper states without checking:

- every ``G_i = C B_bar_i`` positive definite ("it is easy to verify that G_i is positive and
  symmetric", after Eq. (15); reading note 9);
- ``G^{-1} = M(q)`` "from (5)" (Appendix): measured as the mean relative Frobenius error of
  ``sum_i theta_i G_i^{-1}`` against the arm's ``M(q)`` along the validation states (the arm is
  used here to *judge* the model; when the model was identified with ``consequent_prior="nominal"``
  the arm's ``M`` also shaped it, and the verdict says so: ``checks["prior"]``, and
  ``checks["g_inverse_vs_m"]["independent"] = False``);
- a model that predicts the dynamics: validation VAF of every joint acceleration.

A model failing any one is reported as not usable, with every reason, and ``nf-pin identify``
exits 1 (as ``nf-pin verify`` does for a property that does not hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Verdict", "model_verdict", "record_verdict", "recorded_verdict", "MAX_G_INVERSE_ERROR", "MIN_VAF"]

#: Largest mean relative error of sum theta_i G_i^-1 against M(q) for a usable model.
MAX_G_INVERSE_ERROR = 0.25
#: Smallest validation VAF of any joint acceleration for a usable model.
MIN_VAF = 0.9


@dataclass
class Verdict:
    """The verdict on a model: ``usable`` and, when not, every ``reasons`` line.

    Attributes
    ----------
    usable : bool
    reasons : list of str
        One line per failed check (empty when usable).
    checks : dict
        Each check's measured value, threshold and outcome.
    """

    usable: bool
    reasons: list[str] = field(default_factory=list)
    checks: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"usable": self.usable, "reasons": list(self.reasons), "checks": self.checks}

    def line(self) -> str:
        """One line for the terminal."""
        prior = self.checks.get("prior")
        note = (f" [grey-box: G_i^-1 pulled toward the nominal arm's M(c_i), weight {prior['weight']:g}; G^-1 vs M "
                "is not independent of the arm]" if prior else "")
        if self.usable:
            limit = 100 * self.checks["g_inverse_vs_m"]["threshold"]
            return (f"verdict: usable for the NF controller (every G_i PD, G^-1 within {limit:.0f} % of M, "
                    f"VAF >= {self.checks['vaf']['threshold']:g}){note}")
        return "verdict: NOT usable for the NF controller: " + "; ".join(self.reasons) + note


def model_verdict(result, *, max_g_inverse_error: float = MAX_G_INVERSE_ERROR, min_vaf: float = MIN_VAF) -> Verdict:
    """The verdict on an :class:`~nf_pin.identification.IdentificationResult` (module docstring).

    A check that could not be made (no validation run, no arm for G^-1 vs M) fails: an unchecked
    model is not declared usable.
    """
    reasons: list[str] = []
    checks: dict = {}
    g = result.g_report
    pd = g.positive_definite_rules
    checks["g_positive_definite"] = {"value": int(np.sum(pd)), "rules": int(pd.size), "passed": bool(np.all(pd)),
                                     "min_eig_symmetric": float(np.min(g.min_eig_symmetric)),
                                     "max_asymmetry": float(np.max(g.asymmetry))}
    if not np.all(pd):
        bad = [str(i + 1) for i in np.flatnonzero(~pd)]
        reasons.append(f"G_i not positive definite ({len(bad)} of {pd.size} rules: {', '.join(bad[:8])}"
                       f"{', ...' if len(bad) > 8 else ''}; smallest eigenvalue of a symmetric part "
                       f"{np.min(g.min_eig_symmetric):.3g})")
    gi = result.g_inverse_vs_m
    value = None if gi is None else float(gi.mean)
    ok = value is not None and np.isfinite(value) and value <= max_g_inverse_error
    checks["g_inverse_vs_m"] = {"value": value, "max": None if gi is None else float(gi.max),
                                "threshold": float(max_g_inverse_error), "passed": bool(ok)}
    if value is None:
        reasons.append("G^-1 vs M not measured (needs the arm and a validation run)")
    elif not ok:
        reasons.append(f"sum theta_i G_i^-1 is {100 * value:.0f} % off M(q) on average along the validation states "
                       f"(at most {100 * max_g_inverse_error:.0f} %)")
    settings = getattr(result, "settings", None) or {}
    if settings.get("consequent_prior") == "nominal":  # a grey-box model: the arm's M shaped G_i^-1
        checks["g_inverse_vs_m"]["independent"] = False
        checks["prior"] = {"kind": "nominal", "weight": float(settings.get("prior_weight", float("nan"))),
                           "source": settings.get("prior_source", "")}
    v = result.vaf_validation
    vals = None if v is None else [float(a) for a in v]
    ok = vals is not None and all(a >= min_vaf for a in vals)
    checks["vaf"] = {"value": vals, "threshold": float(min_vaf), "passed": bool(ok)}
    if vals is None:
        reasons.append("validation VAF not measured (no validation run)")
    elif not ok:
        low = [f"joint {j + 1} {a:.3f}" for j, a in enumerate(vals) if a < min_vaf]
        reasons.append(f"validation VAF below {min_vaf:g} ({', '.join(low)})")
    return Verdict(usable=not reasons, reasons=reasons, checks=checks)


def record_verdict(model, verdict: Verdict) -> None:
    """Write ``verdict`` (usable and its reasons) into the model's metadata, ``info["verdict"]``, so that
    the model file carries it to ``simulate --model`` (:func:`recorded_verdict`)."""
    model.info["verdict"] = {"usable": bool(verdict.usable), "reasons": list(verdict.reasons)}


def recorded_verdict(model) -> dict | None:
    """``{"usable": bool, "reasons": [...]}`` recorded by :func:`record_verdict`, or None (a model
    identified through the Python API without it, or an older file)."""
    v = getattr(model, "info", {}).get("verdict")
    if isinstance(v, dict) and "usable" in v:
        return {"usable": bool(v["usable"]), "reasons": [str(r) for r in v.get("reasons", [])]}
    return None
