"""Ablation: initial weights from global (the paper's Eq. (10)) vs local least squares.

The NF controller's W(0) comes from the identified T-S model. nf-pin's default fits each rule
by weighted (local) least squares with offsets b_i; the paper fits all rules at once (global
least squares, Eq. (10)). One change from the default (fit = global, everything else as the
default, offsets kept), and the paper's method as written (nf-paper) for reference.

    .venv/bin/python experiments/ablation_fit.py [--duration 50] [--out DIR] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

VARIANTS = [
    Variant("nf (default: local LS with b)", "nf"),
    Variant("nf, global LS (Eq. (10)) with b", "nf", {"identify": {"fit": "global"}}),
    Variant("nf-paper (global LS, no b, paper as written)", "nf-paper"),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_fit", __doc__.splitlines()[0], VARIANTS))
