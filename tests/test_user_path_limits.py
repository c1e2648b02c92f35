"""The user's path on real arms: default actuator saturation, joint velocity and position limits."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.cli.common import default_torque_limit
from nf_pin.cli.main import main
from nf_pin.controllers.trajectory import VELOCITY_FRACTION, SinusoidTrajectory, paper_trajectory
from nf_pin.runner import make_controller
from nf_pin.simulation import paper_scenario, simulate, tracking_metrics
from nf_pin.simulation.metrics import joint_limits, limit_notes, limits_broken, position_check


def _json(capsys, *argv) -> tuple[int, dict]:
    code = main(["simulate", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


@pytest.mark.slow  # two ur5 runs with their compiled kernels: about 5 s
def test_default_saturates_a_real_arm_at_its_effort_limits(capsys):
    """ur5 fig3 under PD: the ideal plant asks 3.7 x the effort limit at t = 0 (exit 1); the default
    plant saturates there, reports the time at the limits and exits 0 when it tracks."""
    code, free = _json(capsys, "ur5", "--scenario", "fig3", "--controller", "pd", "--duration", "4",
                       "--torque-limit", "none")
    assert code == 1 and free["effort_limit_exceeded"]["max_ratio"] > 2.0 and free["saturated_fraction"] is None
    code, sat = _json(capsys, "ur5", "--scenario", "fig3", "--controller", "pd", "--duration", "4")
    limits = np.array([150, 150, 150, 28, 28, 28.0])
    assert sat["torque_limit_spec"] == "urdf" and sat["torque_limit_default"] is True
    np.testing.assert_allclose(sat["torque_limit"], limits)
    assert sat["status"] == "tracking" and sat["effort_limit_exceeded"] is None and code == 0
    assert np.all(np.array(sat["tau_max"]) <= limits + 1e-9)
    assert 0.0 < sat["saturated_fraction"] < 0.2  # the t = 0 spike only
    assert len(sat["velocity_ratio"]) == 6 and len(sat["position_excess"]) == 6
    ex = sat["velocity_limit_exceeded"]  # closing Eq. (32)'s initial error: reported, not a failure
    assert ex is None or ex["until"] < 1.0


def test_two_link_default_is_the_paper_run(capsys, tmp_path):
    """The shipped arm's 5000 N m are 22.7 x its largest gravity torque, a placeholder: the default runs the
    ideal plant (nf-paper reaches 5000 N m on fig2); the same arm with 300 N m limits (1.4 x) is saturated."""
    code, run = _json(capsys, "two_link", "--controller", "pd", "--duration", "3")
    assert code == 0 and run["torque_limit"] is None and run["saturated_fraction"] is None
    assert run["torque_limit_spec"] == "none" and run["torque_limit_default"] is True
    arm = Arm.load("two_link")
    gravity = max(np.abs(arm.gravity(q)).max() for q in arm.random_configurations(200, np.random.default_rng(0)))
    assert 20 < arm.effort_limits.max() / gravity < 25 and default_torque_limit(arm) is None
    text = (Path(__file__).resolve().parents[1] / "urdf" / "two_link.urdf").read_text()
    rated = tmp_path / "rated.urdf"
    rated.write_text(text.replace('effort="5000"', 'effort="300"'))
    assert default_torque_limit(Arm.load(str(rated))) == "urdf"
    code, run = _json(capsys, str(rated), "--controller", "pd", "--duration", "3")
    assert run["torque_limit"] == [300.0, 300.0] and run["saturated_fraction"] > 0


def test_paper_trajectory_respects_the_velocity_limits():
    """Amplitude scaling: the reference asks at most half of each URDF velocity limit; two_link keeps Eq. (31)."""
    t = np.arange(0.0, 2 * np.pi, 1e-3)
    for name in ("ur5", "panda"):
        arm = Arm.load(name)
        _, v, _ = paper_trajectory(arm).evaluate(t)
        ratio = np.abs(v).max(axis=0) / arm.velocity_limits
        assert ratio.max() <= VELOCITY_FRACTION + 1e-6 and ratio.max() >= VELOCITY_FRACTION - 0.01, name
    two = Arm.load("two_link")
    q, _, _ = paper_trajectory(two).evaluate(t)
    np.testing.assert_allclose(q[:, 0], 0.5 * (np.sin(t) + np.sin(2 * t)), atol=1e-15)
    np.testing.assert_allclose(q[:, 1], 0.5 * (np.cos(3 * t) + np.cos(4 * t)), atol=1e-12)


def test_velocity_and_position_checks_against_an_independent_computation():
    arm = Arm.load("ur5")
    sc = paper_scenario("fig2", arm, duration=3.0)
    fast = SinusoidTrajectory(sc.trajectory.offset, sc.trajectory.amplitude, 3 * sc.trajectory.omegas,
                              sc.trajectory.phases)
    sc = dataclasses.replace(sc, trajectory=fast)
    result = simulate(sc, make_controller("pd", arm, scenario=sc))
    m = tracking_metrics(result, **joint_limits(arm))
    expected = np.abs(result.v).max(axis=0) / arm.velocity_limits
    np.testing.assert_allclose(m.velocity_ratio, expected, rtol=1e-12)
    ex = m.velocity_limit_exceeded
    assert ex["joints"] == [int(j) + 1 for j in np.flatnonzero(expected > 1)] and ex["until"] > 2.0
    assert limits_broken(m.to_dict()) and any("velocity limit" in n for n in limit_notes(m.to_dict()))
    # the position check on arrays: joint 1 leaves [-1, 1] by 0.25 at t = 2 s, joint 2 has no range
    t = np.array([0.0, 1.0, 2.0, 3.0])
    q = np.array([[0.0, 9.0], [0.5, 9.0], [1.25, -9.0], [0.0, 9.0]])
    excess, exceeded = position_check(q, (np.array([-1.0, np.nan]), np.array([1.0, np.nan])), t)
    assert excess == [pytest.approx(0.25), None] and exceeded == {"joints": [1], "max_excess": pytest.approx(0.25),
                                                                  "until": 2.0}
    assert limits_broken({"position_limit_exceeded": exceeded})
    assert not limits_broken({"velocity_limit_exceeded": {"joints": [1], "max_ratio": 2.0, "until": 0.2}})


@pytest.mark.slow  # two 10 s two_link runs: about 6 s
def test_a_placeholder_effort_limit_is_reported_not_failed(capsys):
    """The shipped two_link's 5000 N m are 22.7 x its gravity torque, a placeholder (auto: the ideal plant): the
    tuned default nf's 12.6 x them at t = 0 (stiff gains on Eq. (32)'s 1 rad initial error) is a note, exit 0;
    saturated at them (--torque-limit urdf) the run tracks. An actuator's limit (ur5, above) still fails the run."""
    code = main(["simulate", "two_link", "--duration", "10", "--json"])
    out, err = capsys.readouterr()
    data = json.loads(out)
    ex = data["effort_limit_exceeded"]
    assert code == 0 and data["status"] == "tracking" and 5 < ex["max_ratio"] < 30, err
    assert "note: max |torque|" in err and "a placeholder rather than an actuator's" in err and "limit:" not in err
    assert max(data["tau_peak_after1"]) < 5000.0
    code = main(["simulate", "two_link", "--duration", "10", "--torque-limit", "urdf", "--json"])
    sat = json.loads(capsys.readouterr()[0])
    assert code == 0 and sat["status"] == "tracking" and sat["saturated_fraction"] > 0


def test_continuous_joints_have_no_position_limit(tmp_path):
    text = (Path(__file__).resolve().parents[1] / "urdf" / "two_link.urdf").read_text()
    path = tmp_path / "cont.urdf"
    path.write_text(text.replace('type="revolute"', 'type="continuous"', 1))
    arm = Arm.load(str(path))
    lo, hi = joint_limits(arm)["position_limits"]
    assert np.isnan(lo[0]) and np.isnan(hi[0]) and np.isfinite(lo[1])


def test_report_md_lists_velocity_and_range_excess():
    from nf_pin.report import _effort_lines
    from nf_pin.simulation.metrics import Metrics

    def metrics(controller, **limits):
        return Metrics(scenario="fig2", controller=controller, arm="ur5", duration=10.0, steps=1, wall_s=0.0,
                       diverged=False, neurons=None, rms_first10=[0.0], max_first10=[0.0], rms_last10=[0.0],
                       max_last10=[0.0], tau_rms=[0.0], tau_max=[0.0], weights_norm_end=None, **limits)

    lines = _effort_lines([metrics("pd", velocity_limit_exceeded={"joints": [3], "max_ratio": 2.5, "until": 0.16}),
                           metrics("nf", velocity_limit_exceeded={"joints": [2], "max_ratio": 1.4, "until": 7.0},
                                   position_limit_exceeded={"joints": [1], "max_excess": 0.2, "until": 8.0})])
    pd = next(ln for ln in lines if "/ pd" in ln)
    nf = next(ln for ln in lines if "/ nf" in ln)
    assert "reported, not a failure" in pd and "initial transient" in pd
    assert "reported" not in nf and "1.4 x the URDF velocity limit" in nf and "joint range by up to 0.2" in nf
