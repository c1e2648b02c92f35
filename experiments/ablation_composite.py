"""Ablation: the composite law of the default `nf` (docs/controller.md Sec. 12), one setting at a time.

Row 1 is the previous default (the recipe of Sec. 11: no composite term, sigma = 3e-3, joint 2's rate x10); row 2
the default `nf` (the ``composite`` term of the ``nf`` preset); the other rows change one setting of the
default (or, "recipe + ...", of row 1).

    nice -n 10 .venv/bin/python experiments/ablation_composite.py [--duration 50] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

from nf_pin.controllers.presets import PRESETS

#: The default before the composite law: the recipe of Sec. 11.
RECIPE = {"composite": None, "sigma": 3e-3, "rate_factors": (1.0, 10.0)}
C = PRESETS["nf"].composite.to_dict()  # type: ignore[union-attr]


def comp(**change) -> dict:
    """The default's composite settings with ``change``."""
    return {"composite": {**C, **change}}


VARIANTS = [
    Variant("recipe (previous default: no composite term)", "nf", RECIPE),
    Variant("nf default (composite, integral form)", "nf"),
    Variant("recipe + sigma 1e-6, joint-2 rate x20 (no composite)", "nf", {"composite": None}),
    Variant("law's regressor + identified bracket, gradient (kappa 10)", "nf", comp(memory=0.0, kappa=10.0)),
    Variant("composite with sigma = 3e-3 (joint-2 rate x20)", "nf", {"sigma": 3e-3}),
    Variant("composite with the recipe's sigma 3e-3 and joint-2 rate x10", "nf",
            {"sigma": 3e-3, "rate_factors": (1.0, 10.0)}),
    Variant("composite with sigma = 1e-4", "nf", {"sigma": 1e-4}),
    Variant("composite, joint-2 rate x10", "nf", {"rate_factors": (1.0, 10.0)}),
    Variant("composite, no onset (from t = 0)", "nf", comp(onset=None)),
    Variant("composite, lambda = 20", "nf", comp(lam=20.0)),
    Variant("composite, kappa = 67", "nf", comp(kappa=67.0)),
    Variant("composite, kappa = 270", "nf", comp(kappa=270.0)),
    Variant("composite, memory beta = 1 (kappa 90)", "nf", comp(memory=1.0, kappa=90.0)),
    Variant("composite, memory beta = 3 (kappa 270)", "nf", comp(memory=3.0, kappa=270.0)),
    Variant("composite, Gamma_c = I (kappa 230)", "nf", comp(gamma="identity", kappa=230.0)),
    Variant("composite alone (rate_scale 0: no Eq. (29) term)", "nf", {"rate_scale": 0.0}),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_composite", __doc__.splitlines()[0], VARIANTS))
