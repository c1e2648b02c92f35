"""Honest labels: nf-pin's variant is nf-pin's, the paper's method is Sun et al.'s; runs told apart."""

from __future__ import annotations

import pytest

from nf_pin.controllers.registry import CONTROLLERS
from nf_pin.exceptions import InvalidInputError
from nf_pin.visual.style import controller_label


def test_attribution_of_the_two_nf_variants():
    nf, paper = controller_label("nf"), controller_label("nf-paper")
    assert "nf-pin" in nf and "Sun" not in nf
    assert "Sun et al." in paper and "nf-pin" not in paper
    others = [controller_label(name) for name in CONTROLLERS if name not in ("nf", "nf-paper")]
    assert not any("Sun et al." in label for label in others)


def test_plot_labels_tell_runs_apart(two_link):
    import dataclasses

    import matplotlib.pyplot as plt

    from nf_pin.runner import make_controller
    from nf_pin.simulation import paper_scenario, simulate
    from nf_pin.visual.plots import plot_comparison, plot_torques, plot_tracking_error

    sc = paper_scenario("fig2", two_link, duration=1.0)
    fine = simulate(sc, make_controller("pd", two_link, scenario=sc), dt=1e-3)
    coarse = simulate(sc, make_controller("pd", two_link, scenario=sc), dt=4e-3)
    twin = dataclasses.replace(fine)

    def legend(fig) -> list[str]:
        texts = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
        plt.close(fig)
        return texts

    assert legend(plot_comparison([fine, coarse])) == ["PD, dt 0.001 s", "PD, dt 0.004 s"]
    assert legend(plot_comparison([fine, twin])) == ["PD #1", "PD #2"]
    assert legend(plot_comparison([fine, coarse], label=["K = 60", "K = 90"])) == ["K = 60", "K = 90"]
    fig = plot_torques([fine, coarse], label=("a", "b"))
    assert {"a", "b"} <= {t.get_text() for leg in fig.legends for t in leg.get_texts()} | {
        line.get_label() for ax in fig.axes for line in ax.get_lines()}
    plt.close(fig)
    fig = plot_tracking_error(fine, label="my run")
    assert fig._suptitle.get_text() == "Tracking error: my run"
    plt.close(fig)
    with pytest.raises(InvalidInputError, match="one label per run"):
        plot_comparison([fine, coarse], label=["only one"])
