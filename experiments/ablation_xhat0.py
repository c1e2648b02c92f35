"""Ablation: the NF system's start, x-hat(0) = x_d(0) (default) vs x-hat(0) = x(0).

With x-hat(0) = x(0) the NF reference starts at the plant's state and reaches x_d with the
r_0 = 0.12 time constant (8.3 s), the reading in which the paper's r_0 matters (nf-paper);
with x-hat(0) = x_d(0) it is x_d from the start. One change from the default, and both
starts of the paper's method as written.

    .venv/bin/python experiments/ablation_xhat0.py [--duration 50] [--out DIR] [--scenarios fig2 ...]
"""

import sys

from _common import Variant, ablation_main

VARIANTS = [
    Variant("nf (default: xhat(0) = x_d(0))", "nf"),
    Variant("nf, xhat(0) = x(0)", "nf", {"xhat0": "plant"}),
    Variant("nf-paper (xhat(0) = x(0), paper as written)", "nf-paper"),
    Variant("nf-paper, xhat(0) = x_d(0)", "nf-paper", {"xhat0": "desired"}),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_xhat0", __doc__.splitlines()[0], VARIANTS))
