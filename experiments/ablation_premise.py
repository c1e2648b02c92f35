"""Ablation: the premise of the firing strengths, theta at x-hat (default, the paper) vs at x.

The paper stresses that the NF system's nonlinear components take "its own state" (theta at
x-hat, the default and nf-paper); the alternative evaluates the rules at the measured plant
state x. One change from the default, and from the paper's method as written.

    .venv/bin/python experiments/ablation_premise.py [--duration 50] [--out DIR] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

VARIANTS = [
    Variant("nf (default: theta at xhat)", "nf"),
    Variant("nf, theta at x (without the composite term, which needs theta at x-hat)", "nf",
            {"premise": "plant", "composite": None}),
    Variant("nf-paper (theta at xhat, paper as written)", "nf-paper"),
    Variant("nf-paper, theta at x", "nf-paper", {"premise": "plant"}),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_premise", __doc__.splitlines()[0], VARIANTS))
