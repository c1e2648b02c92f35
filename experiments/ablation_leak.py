"""Ablation (Issue 12): where the leak sits and how large it is on the default `nf` (outside Gamma, e-modification).

Each row changes the recipe (the default ``nf``, ``NF_ACCURACY`` of the registry) only as its label says:
``leak_side = "outside"`` (``W' = phi eta (S_e (Gamma Y)^T + sigma (W0 - W) Sigma)``) at several sigma, the
saturated e-modification ``emod_ref`` (row j's sigma times min(1, |S_e,j| / emod_ref), at least ``emod_floor``),
the bias- and
A-block leaks. docs/controller.md (Sec. 11, "Leak outside Gamma, the e-modification") has the table.

    nice -n 10 .venv/bin/python experiments/ablation_leak.py [--duration 50] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

EMOD = {"emod_ref": 0.3, "sigma": 1e-2, "leak": (1.0, 0.3, 3e-4)}
#: The recipe of Sec. 11 (the default before the composite law of Sec. 12): NF_ACCURACY alone.
RECIPE = {"composite": None, "sigma": 3e-3, "rate_factors": (1.0, 10.0)}

VARIANTS = [
    Variant("recipe (nf default, leak inside Gamma)", "nf", RECIPE),
    *(Variant(f"leak outside Gamma, sigma = {s:g}", "nf", {**RECIPE, "leak_side": "outside", "sigma": s})
      for s in (1e-3, 3e-3, 1e-2, 0.03, 0.1, 1.0)),
    Variant("e-mod s = 0.03", "nf", {**RECIPE, "emod_ref": 0.03}),
    Variant("e-mod s = 0.1", "nf", {**RECIPE, "emod_ref": 0.1}),
    Variant("e-mod s = 0.1, sigma = 5e-3", "nf", {**RECIPE, "emod_ref": 0.1, "sigma": 5e-3}),
    Variant("e-mod s = 0.3, sigma = 1e-2", "nf", {**RECIPE, "emod_ref": 0.3, "sigma": 1e-2}),
    Variant("e-mod s = 0.3, sigma = 1e-2, bias leak 3e-4", "nf", {**RECIPE, **EMOD}),
    Variant("same, s = 0.5", "nf", {**RECIPE, **EMOD, "emod_ref": 0.5}),
    Variant("same, s = 0.2", "nf", {**RECIPE, **EMOD, "emod_ref": 0.2}),
    *(Variant(f"e-mod s = {r:g}, sigma = {g:g}, floor {f:g}", "nf",
              {**RECIPE, "emod_ref": r, "sigma": g, "emod_floor": f})
      for r, g, f in ((0.3, 1e-2, 0.3), (0.5, 1e-2, 0.3), (0.6, 1e-2, 0.3), (0.7, 1e-2, 0.3), (0.85, 1e-2, 0.3),
                      (1.0, 1e-2, 0.3), (0.2, 1e-2, 0.3), (0.7, 1e-2, 0.28), (0.7, 1.2e-2, 0.25), (0.3, 1e-2, 0.35))),
    Variant("bias leak 3e-4 (no e-mod)", "nf", {**RECIPE, "leak": (1.0, 0.3, 3e-4)}),
    Variant("bias leak 1e-4", "nf", {**RECIPE, "leak": (1.0, 0.3, 1e-4)}),
    Variant("A-block leak 0.5", "nf", {**RECIPE, "leak": (1.0, 0.5, 1e-3)}),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_leak", __doc__.splitlines()[0], VARIANTS))
