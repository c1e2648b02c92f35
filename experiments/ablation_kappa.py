"""Ablation: the width scale kappa of the premise Gaussians, Eq. (12) (paper 9.8, default 4).

kappa multiplies each rule's weighted standard deviation to give its Gaussian width: 9.8 (the
paper) makes every rule fire almost equally; smaller kappa makes the rules local. One change
from the default at a time (kappa = 2, 9.8; local least squares with b kept), and the paper's
method as written (nf-paper, kappa = 9.8 with global least squares) for reference.

    .venv/bin/python experiments/ablation_kappa.py [--duration 50] [--out DIR] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

VARIANTS = [
    Variant("nf, kappa = 2", "nf", {"identify": {"kappa": 2.0}}),
    Variant("nf (default: kappa = 4)", "nf"),
    Variant("nf, kappa = 9.8 (paper)", "nf", {"identify": {"kappa": 9.8}}),
    Variant("nf-paper (kappa = 9.8, global LS, paper as written)", "nf-paper"),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_kappa", __doc__.splitlines()[0], VARIANTS))
