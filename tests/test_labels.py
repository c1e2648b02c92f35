"""Honest labels: nf-pin's variant is nf-pin's, the paper's method is Sun et al.'s; runs told apart."""

from __future__ import annotations

from nf_pin.controllers.registry import CONTROLLERS
from nf_pin.visual.style import controller_label


def test_attribution_of_the_two_nf_variants():
    nf, paper = controller_label("nf"), controller_label("nf-paper")
    assert "nf-pin" in nf and "Sun" not in nf
    assert "Sun et al." in paper and "nf-pin" not in paper
    others = [controller_label(name) for name in CONTROLLERS if name not in ("nf", "nf-paper")]
    assert not any("Sun et al." in label for label in others)
