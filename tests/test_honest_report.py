"""Honest figures and report (issue 15): windows follow the run, diverged runs say where they stopped,
torques after the t = 0 spike, short runs get no claim verdicts, fig4's computed torque comparators."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from nf_pin import make_controller, paper_scenario, simulate
from nf_pin.report import _metrics_table, claim_verdicts, plant_description
from nf_pin.reproduce import ReproduceConfig, _write_csv
from nf_pin.simulation import PlantSettings, tracking_metrics
from nf_pin.visual.plots import plot_torques


@pytest.fixture(scope="module")
def short_runs(two_link):
    """5 s runs of PD + gravity and Slotine-Li on fig2 and fig3, and a run stopped by a small velocity bound."""
    out = {}
    for s in ("fig2", "fig3"):
        sc = paper_scenario(s, two_link, duration=5.0)
        for c in ("pd-gravity", "slotine-li"):
            out[(s, c)] = simulate(sc, make_controller(c, two_link, scenario=sc), dt=2e-3)
    sc = paper_scenario("fig2", two_link, duration=5.0)
    stopped = simulate(sc, make_controller("pd", two_link, scenario=sc), dt=2e-3, velocity_bound=5.0)
    assert stopped.diverged and 0 < stopped.t[-1] < 5.0
    out[("fig2", "pd")] = stopped
    return out


def test_metrics_windows_follow_the_run_and_torques_skip_the_spike(short_runs):
    r = short_runs[("fig2", "pd-gravity")]
    m = tracking_metrics(r)
    assert m.window == 5.0
    tau = np.abs(r.tau)
    np.testing.assert_allclose(m.tau_peak_after1, tau[r.t >= 1.0].max(axis=0))
    np.testing.assert_allclose(m.tau_max_last10, tau.max(axis=0))  # a 5 s run: the last window is the run
    np.testing.assert_allclose(m.tau_rms_last10, np.sqrt(np.mean(r.tau ** 2, axis=0)))
    # the whole run's max is the spike of the initial error at t ~ 0, well above the torque after 1 s
    assert np.all(np.array(m.tau_max) > 1.5 * np.array(m.tau_peak_after1))
    assert float(r.t[np.argmax(tau[:, 0])]) < 0.5
    assert m.t_diverged is None
    stopped = tracking_metrics(short_runs[("fig2", "pd")])
    assert stopped.t_diverged == pytest.approx(float(short_runs[("fig2", "pd")].t[-1]))


def test_table_and_csv_say_diverged_at_and_label_the_window(short_runs, tmp_path):
    metrics = [tracking_metrics(r) for r in short_runs.values()]
    table = "\n".join(_metrics_table(metrics, 2))
    assert "last 5 s" in table and "last 10 s" not in table
    t_stop = float(short_runs[("fig2", "pd")].t[-1])
    row = next(line for line in table.splitlines() if "| pd |" in line)
    assert f"diverged at t = {t_stop:.4g} s" in row
    stopped = tracking_metrics(short_runs[("fig2", "pd")])
    assert f"{stopped.rms_last10[0]:.3g}" not in row  # no RMS numbers of a stopped run
    path = _write_csv(tmp_path / "metrics.csv", metrics, 2)
    rows = list(csv.DictReader(open(path)))
    pd_row = next(r for r in rows if r["controller"] == "pd")
    assert pd_row["rms_last10_q1"].startswith("diverged at t = ") and pd_row["status"].startswith("diverged at")
    assert float(pd_row["t_diverged"]) == pytest.approx(t_stop, rel=1e-5)
    ok = next(r for r in rows if r["controller"] == "pd-gravity")
    assert ok["window_s"] == "5" and float(ok["rms_last10_q1"]) > 0 and float(ok["tau_peak_after1_q1"]) > 0


def test_claims_withheld_for_short_runs_and_the_ratio_named(short_runs):
    metrics = [tracking_metrics(r) for (s, c), r in short_runs.items()]
    for m in metrics:  # the NF controller's place taken by Slotine-Li, for the verdict logic
        if m.controller == "slotine-li":
            m.controller = "nf"
    verdicts = {v["claim"][:40]: v for v in claim_verdicts(metrics)}
    robust = next(v for k, v in verdicts.items() if "constant disturbances" in v["claim"])
    assert robust["verdict"].startswith("not judged") and "5 s runs are too short" in robust["verdict"]
    assert "ratio of error norms" in robust["evidence"] and "last 5 s" in robust["evidence"]


def test_fig4_computed_torque_exact_equals_fig2_nominal_does_not(two_link):
    errors = {}
    for s in ("fig2", "fig4"):
        sc = paper_scenario(s, two_link, duration=3.0)
        for c in ("computed-torque", "computed-torque-nominal"):
            r = simulate(sc, make_controller(c, two_link, scenario=sc), dt=2e-3)
            assert r.controller == c
            errors[(s, c)] = r.error
    # the exact model (knows the payload): the error dynamics e'' + 2r e' + r^2 e = 0 whatever the plant
    assert np.abs(errors[("fig4", "computed-torque")] - errors[("fig2", "computed-torque")]).max() < 1e-9
    # on fig2 the nominal model is the plant: the same run
    assert np.abs(errors[("fig2", "computed-torque-nominal")] - errors[("fig2", "computed-torque")]).max() < 1e-12
    # the nominal model does not know the 4 kg: its fig4 error differs
    assert np.abs(errors[("fig4", "computed-torque-nominal")] - errors[("fig2", "computed-torque")]).max() > 1e-2


def test_torque_figure_draws_diverged_runs_apart_on_a_readable_scale(short_runs):
    runs = [short_runs[("fig3", "pd-gravity")], short_runs[("fig3", "slotine-li")], short_runs[("fig2", "pd")]]
    big = runs[2]
    runs[2] = type(big)(**{**big.__dict__, "tau": big.tau * 100.0})  # a diverged run's huge torques
    fig = plot_torques(runs, onset=3.0)
    axes = np.array(fig.axes).reshape(2, 2)
    for j in range(2):
        lo, hi = axes[j, 0].get_ylim()
        after = max(float(np.abs(r.tau[r.t >= 1.0, j]).max()) for r in runs[:2])
        assert after <= max(abs(lo), abs(hi)) < 1.3 * after  # the bounded runs' scale, not the spike's
        assert max(abs(v) for v in axes[j, 1].get_ylim()) > 50 * after  # the diverged run on its own
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any("off scale" in t for t in texts) and any("disturbance on" in t for t in texts)
    assert not any(ax.get_legend() for ax in fig.axes)  # the legend is the figure's, outside the axes


def test_report_says_which_plant_was_simulated():
    paper = plant_description(ReproduceConfig().plant)
    assert "no actuator saturation" in paper and "no measurement noise" in paper and "no friction" in paper
    assert "the paper's setting" in paper
    real = plant_description(PlantSettings(torque_limit="urdf", noise=1e-3, friction_viscous=2.0))
    assert "URDF effort limits" in real and "std 0.001" in real and "F_v = 2.0" in real
    assert "the paper's setting" not in real
