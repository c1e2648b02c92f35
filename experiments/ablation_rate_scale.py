"""Ablation: the learning rates (37) times rate_scale = 1 (paper), 0.3, 0.1 (default), 0.03.

eta_j = rate_scale * c_j / (||Y||_inf + 0.5), c = (222.5, 221.3). The paper's rates
(rate_scale = 1) make the learning loop unstable on the two-link arm (docs/controller.md,
Sec. 4); one change from the default per row, and the paper's method as written (nf-paper)
with its own rates and with the default's 0.1.

    .venv/bin/python experiments/ablation_rate_scale.py [--duration 50] [--out DIR] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

VARIANTS = [
    Variant("nf, rate_scale = 1 (paper)", "nf", {"rate_scale": 1.0}),
    Variant("nf, rate_scale = 0.3", "nf", {"rate_scale": 0.3}),
    Variant("nf (default: rate_scale = 0.1)", "nf"),
    Variant("nf, rate_scale = 0.03", "nf", {"rate_scale": 0.03}),
    Variant("nf-paper (rate_scale = 1, paper as written)", "nf-paper"),
    Variant("nf-paper, rate_scale = 0.1", "nf-paper", {"rate_scale": 0.1}),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_rate_scale", __doc__.splitlines()[0], VARIANTS))
