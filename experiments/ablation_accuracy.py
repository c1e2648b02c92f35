"""Ablation (Issue 12): the NF accuracy options, one at a time, on the default `nf` and on today's law (29).

Rows 1-4 add one option at a time to the law as written in Eq. (29) (``OFF``: the default variant
without the accuracy options, the ``nf`` of before Issue 12); the recipe row is the default ``nf``
(the ``nf`` preset without its composite term); the "recipe, ..." rows change one setting of it.
docs/controller.md ("Accuracy options") has the table.

    nice -n 10 .venv/bin/python experiments/ablation_accuracy.py [--duration 50] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

#: The default variant with every accuracy option off: Eq. (29) with sigma = 1e-3, the identified W(0).
OFF = {"initial_weights": "identified", "gamma": None, "leak": None, "sigma": 1e-3, "rate_factors": None,
       "warmup": None, "composite": None}
#: The recipe of Sec. 11 (the default before the composite law of Sec. 12).
RECIPE = {"composite": None, "sigma": 3e-3, "rate_factors": (1.0, 10.0)}

VARIANTS = [
    Variant("law (29), identified W(0) (nf before Issue 12)", "nf", OFF),
    Variant("(29) + task-nominal W(0)", "nf", {**OFF, "initial_weights": "task-nominal"}),
    Variant("(29) + task-model W(0)", "nf", {**OFF, "initial_weights": "task-model"}),
    Variant("(29) + Gamma whitened", "nf", {**OFF, "gamma": "whiten", "gamma_bias": 0.0}),
    Variant("recipe (nf default: task-nominal W(0))", "nf", RECIPE),
    Variant("recipe, task-model W(0)", "nf", {**RECIPE, "initial_weights": "task-model"}),
    Variant("recipe, identified W(0)", "nf", {**RECIPE, "initial_weights": "identified"}),
    Variant("recipe, no warm-up", "nf", {**RECIPE, "warmup": None}),
    Variant("recipe, leak Sigma = I", "nf", {**RECIPE, "leak": None}),
    Variant("recipe, no bias-block gain", "nf", {**RECIPE, "gamma_bias": 0.0}),
    Variant("recipe, Gamma = I + bias block", "nf", {**RECIPE, "gamma": "identity"}),
    Variant("recipe, joint-2 rate x1", "nf", {**RECIPE, "rate_factors": None}),
    Variant("recipe, sigma = 1e-3", "nf", {**RECIPE, "sigma": 1e-3}),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_accuracy", __doc__.splitlines()[0], VARIANTS))
