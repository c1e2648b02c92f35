"""The user's path on real arms: default actuator saturation, joint velocity and position limits."""

from __future__ import annotations

import json

import numpy as np

from nf_pin.cli.main import main


def _json(capsys, *argv) -> tuple[int, dict]:
    code = main(["simulate", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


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


def test_two_link_default_is_the_paper_run(capsys):
    """The shipped arm's 5000 N m limits are never reached: the default run is the ideal plant's, bit for bit."""
    code, sat = _json(capsys, "two_link", "--controller", "pd", "--duration", "3")
    assert code == 0 and sat["saturated_fraction"] == 0.0 and sat["torque_limit"] == [5000.0, 5000.0]
    code, free = _json(capsys, "two_link", "--controller", "pd", "--duration", "3", "--torque-limit", "none")
    assert code == 0 and free["torque_limit"] is None
    for key in ("rms_first10", "rms_last10", "max_last10", "tau_rms", "tau_max"):
        assert sat[key] == free[key], key
