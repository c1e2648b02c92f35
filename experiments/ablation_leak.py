"""Ablation: how large the leak of the default `nf` is, per block of W (the recipe of docs/controller.md Sec. 11).

Each row changes the recipe (the default ``nf`` without its composite term) only as its label says: the bias-
and A-block leaks. (The leak outside Gamma and the saturated e-modification measured here before left the
controller: docs/controller.md, Sec. 11, keeps their table.)

    nice -n 10 .venv/bin/python experiments/ablation_leak.py [--duration 50] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

#: The recipe of Sec. 11 (the default before the composite law of Sec. 12).
RECIPE = {"composite": None, "sigma": 3e-3, "rate_factors": (1.0, 10.0)}

VARIANTS = [
    Variant("recipe (nf default, leak inside Gamma)", "nf", RECIPE),
    Variant("bias leak 3e-4", "nf", {**RECIPE, "leak": (1.0, 0.3, 3e-4)}),
    Variant("bias leak 1e-4", "nf", {**RECIPE, "leak": (1.0, 0.3, 1e-4)}),
    Variant("A-block leak 0.5", "nf", {**RECIPE, "leak": (1.0, 0.5, 1e-3)}),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_leak", __doc__.splitlines()[0], VARIANTS))
