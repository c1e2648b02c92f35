"""Figures: valid PNGs written atomically, diverged runs, decimation that keeps the peaks."""

from __future__ import annotations

import dataclasses
import os
import struct

import numpy as np
import pytest
from matplotlib.figure import Figure

from nf_pin import ComputedTorqueController, InvalidInputError, OutputError, PDController, paper_scenario, simulate
from nf_pin.visual.plots import envelope_indices, plot_comparison, plot_torques, plot_tracking_error
from nf_pin.visual.style import (
    CONTROLLER_COLORS,
    controller_color,
    joint_linestyle,
    write_atomically,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_size(path) -> tuple[int, int]:
    data = open(path, "rb").read()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    assert data[-8:-4] == b"IEND", "truncated PNG"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def runs(two_link):
    scenario = paper_scenario("fig2", two_link, duration=12.0)
    return [simulate(scenario, PDController(two_link.n), dt=2e-3),
            simulate(scenario, ComputedTorqueController(two_link), dt=2e-3)]


@pytest.fixture(scope="module")
def diverged(runs):
    """A run cut at t = 4.2 s and flagged as diverged, as the simulator returns one."""
    r = runs[0]
    k = int(np.searchsorted(r.t, 4.2))
    return dataclasses.replace(r, t=r.t[:k], q=r.q[:k], v=r.v[:k], q_desired=r.q_desired[:k],
                               v_desired=r.v_desired[:k], tau=r.tau[:k], diverged=True,
                               message="simulation diverged at t = 4.2 s", controller="rbf-nn")


@pytest.mark.parametrize("which", ["tracking", "comparison", "torques"])
def test_each_plot_writes_a_png(runs, tmp_path, which):
    path = tmp_path / f"{which}.png"
    if which == "tracking":
        out = plot_tracking_error(runs[0], path, title="PD on fig2")
    elif which == "comparison":
        out = plot_comparison(runs, path)
    else:
        out = plot_torques(runs, path)
    assert out == path
    w, h = _png_size(path)
    assert 600 < w < 2000 and 300 < h < 2000, (w, h)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")], "temporary file left behind"


def test_tracking_error_has_the_papers_two_panels(runs):
    fig = plot_tracking_error(runs[0])  # no path: the figure
    assert isinstance(fig, Figure)
    a, b = fig.axes
    assert a.get_xlim() == pytest.approx((0.0, 10.0)) and b.get_xlim() == pytest.approx((2.0, 12.0))
    assert [ln.get_linestyle() for ln in a.get_lines()[:2]] == ["-", ":"]  # q1 solid, q2 dotted
    assert "(a)" in a.get_title(loc="left") and "(b)" in b.get_title(loc="left")


def test_diverged_runs_are_drawn_up_to_the_stop(runs, diverged, tmp_path):
    _png_size(plot_tracking_error(diverged, tmp_path / "d.png"))
    _png_size(plot_comparison([runs[1], diverged], tmp_path / "c.png"))
    _png_size(plot_torques([runs[1], diverged], tmp_path / "t.png"))
    fig = plot_tracking_error(diverged)
    [ax] = fig.axes  # 4.2 s is shorter than one 10 s window: one panel
    stop_lines = [ln for ln in ax.get_lines() if np.allclose(ln.get_xdata(), diverged.t[-1])]
    assert stop_lines, "the stop is not marked"
    assert "diverged" in " ".join(t.get_text() for t in ax.texts)
    fig = plot_comparison([runs[1], diverged])
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert any("diverged at t = 4.2 s" in lab for lab in labels)
    long_diverged = dataclasses.replace(diverged, t=runs[0].t, q=runs[0].q, q_desired=runs[0].q_desired,
                                        tau=runs[0].tau)  # stopped at 12 s, after one window
    a, b = plot_tracking_error(long_diverged).axes
    assert "diverged" in b.get_title(loc="left")


def test_decimation_keeps_the_peaks():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 50, 50_001)
    y = 1e-3 * np.sin(3 * t) + 1e-4 * rng.standard_normal(t.size)
    y[31_337] = 0.25  # one-sample spike
    y[7] = -0.3
    idx = envelope_indices(y, 5000)
    assert idx.size <= 5002 and np.all(np.diff(idx) > 0)
    assert idx[0] == 0 and idx[-1] == y.size - 1
    assert np.max(np.abs(y[idx])) == np.max(np.abs(y)) == 0.3
    assert y[idx].max() == y.max() and y[idx].min() == y.min()
    assert np.array_equal(envelope_indices(y[:100], 5000), np.arange(100))  # short series untouched


def test_plots_keep_max_error_of_a_long_run(runs):
    r = runs[0]
    fig = plot_tracking_error(r, max_points=400)
    a, b = fig.axes
    drawn = np.concatenate([np.abs(ln.get_ydata()) for ax in (a, b) for ln in ax.get_lines()[:2]])
    assert max(len(ln.get_ydata()) for ln in a.get_lines()[:2]) <= 402
    assert drawn.max() == pytest.approx(np.abs(r.error).max())


def test_one_style_everywhere(runs):
    assert set(CONTROLLER_COLORS) >= {"nf", "pd", "pd-gravity", "computed-torque", "slotine-li", "rbf-nn"}
    assert len(set(CONTROLLER_COLORS.values())) == len(CONTROLLER_COLORS)
    assert controller_color("someone-new") == controller_color("someone-new")
    assert (joint_linestyle(0), joint_linestyle(1), joint_linestyle(2), joint_linestyle(3)) == ("-", ":", "--", "-.")
    fig = plot_comparison(runs)
    assert [ln.get_color() for ln in fig.axes[0].get_lines()[:2]] == [CONTROLLER_COLORS["pd"],
                                                                      CONTROLLER_COLORS["computed-torque"]]
    assert fig.axes[0].get_yscale() == "log"


def test_bad_inputs(runs, tmp_path):
    with pytest.raises(InvalidInputError):
        plot_comparison([])
    with pytest.raises(InvalidInputError):
        plot_torques(["not a result"])
    with pytest.raises(OutputError, match="does not exist"):
        plot_torques(runs, tmp_path / "missing" / "t.png")
    with pytest.raises(OutputError, match=r"\.png"):
        plot_comparison(runs, tmp_path / "c.jpg")


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path):
    target = tmp_path / "f.png"
    target.write_bytes(b"old")

    def fail(fh):
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_atomically(target, fail)
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["f.png"]
