"""Figs. 3-4 carried to other arms: the paper's 100 N m and 4 kg on two_link, scaled per arm elsewhere."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from nf_pin.arm import Arm
from nf_pin.controllers import PDController
from nf_pin.controllers.gains import default_gains
from nf_pin.controllers.trajectory import paper_trajectory
from nf_pin.exceptions import InvalidInputError
from nf_pin.simulation import paper_scenario, simulate
from nf_pin.simulation.scenarios import (
    FIG3_SCALINGS,
    FIG4_SCALINGS,
    paper_inertia_ratio,
    scenario_disturbance,
    scenario_payload,
    task_peak_torque,
)


@pytest.mark.parametrize("scaling", FIG3_SCALINGS)
def test_two_link_keeps_the_papers_100_nm(two_link, scaling):
    d = paper_scenario("fig3", two_link, disturbance_scaling=scaling).disturbance
    assert d is not None and d.onset == 3.0
    np.testing.assert_array_equal(d.torque, [100.0, 100.0])


def test_peak_task_torque_is_rnea_along_the_trajectory():
    """Against pinocchio's RNEA called directly, on a grid of its own (finer than the function's)."""
    arm = Arm.load("ur5")
    traj = paper_trajectory(arm)
    t = np.linspace(0.0, 2 * np.pi, 2400, endpoint=False)
    q, v, a = traj.evaluate(t)
    data = arm.model.createData()
    tau = np.stack([pin.rnea(arm.model, data, qq, vv, aa).copy() for qq, vv, aa in zip(q, v, a)])
    peak = np.max(np.abs(tau), axis=0)
    got = task_peak_torque(arm)
    assert np.all(got <= peak + 1e-9)  # a coarser grid cannot find a larger maximum
    np.testing.assert_allclose(got, peak, rtol=2e-3)


def test_task_scaling_caps_light_joints_and_effort_scaling_is_the_old_rule():
    arm = Arm.load("z1")
    effort = scenario_disturbance(arm, "effort")
    np.testing.assert_allclose(effort, np.minimum(100.0, 0.2 * arm.effort_limits))  # 6, 12, 6, ... N m
    task = scenario_disturbance(arm)
    peak = task_peak_torque(arm)
    np.testing.assert_allclose(task, np.minimum(effort, peak))
    assert task[-1] < 0.02 * effort[-1]  # the gripper-side joint: 0.06 instead of 6 N m


def test_bad_scaling_is_one_line(two_link):
    with pytest.raises(InvalidInputError, match="fig3 disturbance scaling must be one of task, effort"):
        paper_scenario("fig2", two_link, disturbance_scaling="torque")


def test_finger_edu_pd_diverges_at_the_onset_with_the_effort_scaling_only():
    """The URDF's placeholder 1000 N m limits: 20 % of them on 0.005 kg m^2 joints diverge PD at 3.0 s."""
    arm = Arm.load("finger_edu")
    K, r = default_gains(arm)
    runs = {s: simulate(paper_scenario("fig3", arm, duration=4.0, disturbance_scaling=s), PDController(arm.n, K=K, r=r))
            for s in FIG3_SCALINGS}
    assert runs["effort"].diverged and 3.0 <= runs["effort"].t[-1] < 3.1
    assert not runs["task"].diverged


# ------------------------------------------------------------------ fig4's payload
@pytest.mark.parametrize("scaling", FIG4_SCALINGS)
def test_two_link_keeps_the_papers_4_kg(two_link, scaling):
    sc = paper_scenario("fig4", two_link, payload_scaling=scaling)
    assert scenario_payload(two_link, scaling) == 4.0 and sc.plant.payload == 4.0
    assert paper_inertia_ratio() == pytest.approx(1.639, abs=1e-3)  # joint 2: M_22 6.26 -> 10.26 kg m^2


@pytest.mark.parametrize("name", ["ur10", "kinova"])
def test_inertia_scaling_gives_the_papers_largest_inertia_increase(name):
    """Independent of the linearity the function assumes: the scaled mass, put on the arm, gives the ratio."""
    arm = Arm.load(name)
    p = scenario_payload(arm)
    assert 0.0 < p < 4.0 and scenario_payload(arm, "fixed") == 4.0
    home = paper_trajectory(arm).offset
    ratio = np.diag(arm.with_payload(p).mass_matrix(home)) / np.diag(arm.mass_matrix(home))
    assert np.max(ratio) == pytest.approx(paper_inertia_ratio(), rel=1e-9)
    assert paper_scenario("fig4", arm).plant.payload == pytest.approx(p)


def test_bad_payload_scaling_is_one_line(two_link):
    with pytest.raises(InvalidInputError, match="fig4 payload scaling must be one of inertia, fixed"):
        paper_scenario("fig4", two_link, payload_scaling="mass")
