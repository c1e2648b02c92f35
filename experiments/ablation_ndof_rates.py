"""Ablation on an n-DOF arm: the learning rates (37) scaled with K (default) vs the paper's c.

On arms other than two_link, nf_pin.controllers.gains scales the paper's c = (222.5, 221.3)
with each joint's K (hence inertia) and with the trajectory's share of ||Y||^2, so that
k_I / M stays at the paper's joint-2 value. Rows: that default, the paper's c unscaled on every
joint, and both with rate_scale = 1 (the paper's eta) instead of 0.1. UR5 by default; --arm panda.

    .venv/bin/python experiments/ablation_ndof_rates.py [--arm ur5|panda] [--duration 50] [--out DIR]
"""

import sys

from _common import Variant, ablation_main

PAPER_C = (222.5, 221.3)
VARIANTS = [
    Variant("nf (default: c scaled with K)", "nf"),
    Variant("nf, paper's c unscaled", "nf", {"rates": PAPER_C}),
    Variant("nf, c scaled, rate_scale = 1", "nf", {"rate_scale": 1.0}),
    Variant("nf, paper's c unscaled, rate_scale = 1", "nf", {"rates": PAPER_C, "rate_scale": 1.0}),
]

if __name__ == "__main__":
    sys.exit(ablation_main("ablation_ndof_rates", __doc__.splitlines()[0], VARIANTS, arm="ur5"))
