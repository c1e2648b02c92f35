"""The one simulator against closed-form trajectories, and its divergence detection."""

from __future__ import annotations

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.controllers import ComputedTorqueController, Controller, PDController
from nf_pin.exceptions import InvalidInputError
from nf_pin.simulation import (
    ConstantDisturbance,
    Scenario,
    SinusoidTrajectory,
    paper_scenario,
    simulate,
    tracking_metrics,
)

# A 1-DOF arm turning about the vertical axis: gravity does no work, q'' = u / I_zz exactly.
_TURNTABLE = """<?xml version="1.0"?>
<robot name="turntable">
  <link name="base"/>
  <joint name="yaw" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="100" velocity="10"/>
  </joint>
  <link name="arm">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
</robot>
"""
#: I_zz about the joint: m l^2 + I_c = 2 * 0.25 + 0.01.
_TURNTABLE_INERTIA = 0.51


class _ConstantTorque(Controller):
    name = "constant"

    def __init__(self, tau) -> None:
        self.tau = np.asarray(tau, dtype=float)

    def evaluate(self, t, q, v, ref, z):
        return self.tau.copy(), z[:0]


class _PositiveFeedback(Controller):
    """A huge negative PD gain: u = +k (q - q_d)."""

    name = "unstable"

    def evaluate(self, t, q, v, ref, z):
        return 1e6 * (q - ref.q), z[:0]


def _still_trajectory(n: int) -> SinusoidTrajectory:
    return SinusoidTrajectory(offset=np.zeros(n), amplitude=np.zeros(n), omegas=np.ones((n, 1)),
                              phases=np.zeros((n, 1)))


@pytest.fixture(scope="module")
def turntable(tmp_path_factory) -> Arm:
    path = tmp_path_factory.mktemp("urdf") / "turntable.urdf"
    path.write_text(_TURNTABLE)
    return Arm.load(str(path))


def test_constant_torque_gives_the_parabola(turntable):
    """q(t) = q0 + v0 t + u t^2 / (2 I): RK4 is exact on polynomials of degree <= 4."""
    assert turntable.mass_matrix([0.3])[0, 0] == pytest.approx(_TURNTABLE_INERTIA, rel=1e-12)
    sc = Scenario(name="parabola", plant=turntable, trajectory=_still_trajectory(1), q0=np.array([0.2]),
                  v0=np.array([-0.5]), duration=2.0)
    res = simulate(sc, _ConstantTorque([0.3]), dt=1e-2)
    t = res.t
    q_exact = 0.2 - 0.5 * t + 0.3 * t ** 2 / (2 * _TURNTABLE_INERTIA)
    v_exact = -0.5 + 0.3 * t / _TURNTABLE_INERTIA
    assert not res.diverged and res.steps == 200 and t[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(res.q[:, 0], q_exact, atol=1e-12)
    np.testing.assert_allclose(res.v[:, 0], v_exact, atol=1e-12)


def test_disturbance_switches_on_at_its_onset(turntable):
    """d = 0.4 N m from t >= 1 s on top of zero torque: q'' = d / I after the onset, 0 before.

    The onset falls on a step boundary. The disturbance is right-continuous and sampled at the
    RK4 stage times, so the last stage of the step that ends at the onset already sees it: that
    step gains the velocity ``dt d / (6 I)`` (an impulse error ``d dt / 6``, 0.017 N m s for
    Fig. 3's 100 N m at 1 ms). After it the motion is exactly the parabola plus that drift.
    """
    I, d, dt = _TURNTABLE_INERTIA, 0.4, 1e-2
    sc = Scenario(name="kick", plant=turntable, trajectory=_still_trajectory(1), q0=np.zeros(1), v0=np.zeros(1),
                  duration=2.0, disturbance=ConstantDisturbance(np.array([d]), onset=1.0))
    res = simulate(sc, _ConstantTorque([0.0]), dt=dt)
    t, q, v = res.t, res.q[:, 0], res.v[:, 0]
    before, after = t < 1.0 - 1e-9, t >= 1.0 - 1e-9
    np.testing.assert_array_equal(q[before], 0.0)
    np.testing.assert_array_equal(v[before], 0.0)
    kick = dt * d / (6 * I)
    s = t[after] - 1.0
    np.testing.assert_allclose(q[after], d * s ** 2 / (2 * I) + kick * s, atol=1e-13)
    np.testing.assert_allclose(v[after], d * s / I + kick, atol=1e-12)
    np.testing.assert_array_equal(res.tau, 0.0)  # tau is the control torque, without the disturbance


def test_computed_torque_follows_the_exact_error_dynamics(two_link):
    """Exact model: e'' + 2 r e' + r^2 e = 0, e(t) = (e0 + (e0' + r e0) t) exp(-r t), per joint."""
    sc = paper_scenario("fig2", two_link, duration=2.0)
    r = 12.0
    res = simulate(sc, ComputedTorqueController(sc.plant, r=r), dt=1e-3, record_every=5)
    qd0, vd0, _ = sc.trajectory.evaluate(0.0)
    e0, de0 = sc.q0 - qd0, sc.v0 - vd0
    t = res.t[:, None]
    e_exact = (e0 + (de0 + r * e0) * t) * np.exp(-r * t)
    np.testing.assert_allclose(res.error, e_exact, atol=1e-9)


def test_recording_grid_and_internals(two_link):
    sc = paper_scenario("fig2", two_link, duration=0.5)
    res = simulate(sc, PDController(2), dt=1e-3, record_every=7)
    assert res.steps == 500
    np.testing.assert_allclose(np.diff(res.t), 7e-3, atol=1e-12)
    assert len(res.t) == len(res.q) == len(res.tau) == 500 // 7 + 1
    np.testing.assert_allclose(res.q_desired, sc.trajectory.evaluate(res.t)[0], atol=1e-12)


@pytest.mark.parametrize("arm_name", ["two_link", "panda"])  # panda: the weights in Gamma's basis
def test_the_internals_are_recorded_when_asked_and_at_the_end_always(arm_name):
    """``record_internals`` off: no series, the norms of the final weights (decoded, recomputed here) at the end;
    on: the series on the grid, its last sample the same numbers, and the run itself unchanged."""
    from nf_pin import make_controller

    arm = Arm.load(arm_name)
    sc = paper_scenario("fig2", arm, duration=0.3)
    c = make_controller("nf", arm, scenario=sc)
    off = simulate(sc, c, record_every=10)
    on = simulate(sc, c, record_every=10, record_internals=True)
    assert off.internals == {} and set(on.internals) == {"weights_norm", "weights_change"}
    assert len(on.internals["weights_norm"]) == len(on.t) == 31
    np.testing.assert_array_equal(off.q, on.q)
    np.testing.assert_array_equal(off.final_state, on.final_state)
    W = c.split_state(off.final_state[2 * arm.n:])[1]
    expect = {"weights_norm": np.linalg.norm(W), "weights_change": np.linalg.norm(W - c.W_init)}
    assert expect["weights_change"] > 1e-6 * expect["weights_norm"]  # the weights moved
    for k, v in expect.items():
        np.testing.assert_allclose(off.final_internals[k], v, rtol=1e-9)
        np.testing.assert_allclose(on.internals[k][-1], v, rtol=1e-9)
        assert on.final_internals[k] == off.final_internals[k]
    assert tracking_metrics(off).weights_norm_end == off.final_internals["weights_norm"]
    assert off.to_dict()["final_internals"] == off.final_internals


@pytest.mark.parametrize("arm_name, options", [("two_link", {}), ("panda", {}),
                                               ("two_link", {"noise": 1e-3, "torque_limit": 200.0})])
def test_a_law_forming_its_own_stage_state_runs_as_the_simulator_forming_it(arm_name, options, monkeypatch):
    """``Kernel.stage_state`` (the default nf: stages 1-3's state formed inside the law from the q'' it is handed)
    against the same kernel with the simulator's own stage-state call: the same run on the paper's plant (the law's
    path) and with the plant options (whose stage forms the noisy state itself), to the last bits (the law is
    compiled once per type of its q'' argument, an array or None, and the two compilations may fuse other
    multiply-adds: 1e-16 measured)."""
    import dataclasses

    from nf_pin import make_controller

    arm = Arm.load(arm_name)
    sc = paper_scenario("fig3", arm, duration=0.3)
    c = make_controller("nf", arm, scenario=sc)
    assert c.kernel().stage_state
    own = simulate(sc, c, record_every=10, **options)
    kernel = type(c).kernel
    monkeypatch.setattr(c, "kernel", lambda: dataclasses.replace(kernel(c), stage_state=False))
    apart = simulate(sc, c, record_every=10, **options)
    assert not own.diverged and own.steps == apart.steps == 300
    for key in ("q", "v", "tau", "final_state"):
        ref = getattr(apart, key)
        np.testing.assert_allclose(getattr(own, key), ref, rtol=0, atol=1e-13 * np.abs(ref).max(), err_msg=key)
    W = c.split_state(own.final_state[2 * arm.n:])[1]
    assert np.linalg.norm(W - c.W_init) > 1e-6 * np.linalg.norm(W)  # the weights learned along the run


def test_only_a_law_without_discrete_state_or_pinocchio_calls_forms_its_stage_state():
    from nf_pin.controllers.base import Kernel

    law = object()
    assert Kernel(law=law, stage_state=True).stage_state
    for bad in ({"discrete": 3}, {"dynamics": abs}, {"prepare": law}, {"law": None}):
        with pytest.raises(ValueError, match="stage_state"):
            Kernel(**{"law": law, "stage_state": True, **bad})


def test_a_diverging_run_is_detected_and_reported(two_link):
    sc = paper_scenario("fig2", two_link, duration=5.0)
    res = simulate(sc, _PositiveFeedback(), dt=1e-3)
    assert res.diverged
    assert "diverged" in res.message and "bound" in res.message or "non-finite" in res.message
    assert res.steps < 5000
    assert np.all(np.isfinite(res.q)) and len(res.t) == len(res.q)  # what was run, up to the blow-up


def test_bad_steps_are_refused(two_link):
    sc = paper_scenario("fig2", two_link, duration=1.0)
    for dt in (0.0, -1e-3, float("nan"), 2.0):
        with pytest.raises(InvalidInputError):
            simulate(sc, PDController(2), dt=dt)
    with pytest.raises(InvalidInputError):
        simulate(sc, PDController(2), record_every=0)


def test_sampled_data_controller_holds_its_torque_over_the_control_period():
    """control_period: one evaluation per period, torque held (ZOH); close to continuous time."""
    from nf_pin import Arm, PDController, paper_scenario, simulate, tracking_metrics

    arm = Arm.load("two_link")
    sc = paper_scenario("fig2", arm, duration=2.0)
    cont = simulate(sc, PDController(2))
    samp = simulate(sc, PDController(2), control_period=0.02)
    tau = samp.tau[:60]
    for start in (0, 20, 40):
        assert np.all(tau[start:start + 20] == tau[start]), f"torque not held over samples {start}..{start + 19}"
    assert np.any(tau[20] != tau[19]) and np.any(tau[40] != tau[39])
    # a sampling period equal to dt is close to (not equal to) the continuous-time controller
    fine = simulate(sc, PDController(2), control_period=sc.duration / 2000)
    e_c, e_f = np.array(tracking_metrics(cont).rms_last10), np.array(tracking_metrics(fine).rms_last10)
    assert np.allclose(e_c, e_f, rtol=2e-2)
    assert not np.allclose(e_c, tracking_metrics(samp).rms_last10, rtol=1e-6)


def test_control_period_must_be_a_multiple_of_dt():
    from nf_pin import Arm, InvalidInputError, PDController, paper_scenario, simulate

    sc = paper_scenario("fig2", Arm.load("two_link"), duration=0.1)
    for bad in (0.0015, -0.02, 0.0, float("nan")):
        with pytest.raises(InvalidInputError, match="control_period"):
            simulate(sc, PDController(2), control_period=bad)


def _stiff_pd_scenario(turntable, duration=1.0):
    """PD on the turntable with ``a = K / I = 4000 /s``, ``r = 1``: poles near ``-a`` and ``-r``. RK4's real-axis
    limit is ``|lambda| h = 2.785``: ``a h = 4`` at 1 ms leaves it, ``a h = 1`` at 0.25 ms is inside."""
    sc = Scenario(name="stiff", plant=turntable, trajectory=_still_trajectory(1), q0=np.array([0.3]),
                  v0=np.zeros(1), duration=duration)
    return sc, PDController(1, K=4000.0 * _TURNTABLE_INERTIA, r=1.0)


def test_a_run_outside_rk4s_region_is_integrated_again_at_a_quarter_step(turntable):
    sc, pd = _stiff_pd_scenario(turntable)
    once = simulate(sc, pd, dt=1e-3, record_every=10, refine=1)
    assert once.diverged and once.refined_from is None and once.steps < 100
    res = simulate(sc, pd, dt=1e-3, record_every=10)
    assert not res.diverged and res.dt == 2.5e-4 and res.steps == 4000
    assert res.refined_from == {"dt": 1e-3, "t_diverged": pytest.approx(once.steps * 1e-3), "message": once.message}
    assert res.refinement.startswith("RK4 at dt = 0.001 s diverged at t = ")
    # the second run is the run at dt / 4 with the same recording grid, bit for bit
    direct = simulate(sc, pd, dt=2.5e-4, record_every=40, refine=1)
    np.testing.assert_array_equal(res.q, direct.q)
    np.testing.assert_array_equal(res.tau, direct.tau)
    np.testing.assert_allclose(res.t, np.arange(101) * 1e-2, atol=1e-12)
    # and the continuous-time loop's: e'' + a e' + a r e = 0 from e(0) = 0.3, e'(0) = 0 (closed form)
    a, r = 4000.0, 1.0
    l1, l2 = np.roots([1.0, a, a * r])
    c1 = -l2 * 0.3 / (l1 - l2)
    e = c1 * np.exp(l1 * res.t) + (0.3 - c1) * np.exp(l2 * res.t)
    np.testing.assert_allclose(res.q[:, 0], e, atol=1e-7)
    # the metrics say it
    m = tracking_metrics(res)
    assert m.dt == 2.5e-4 and "integrated again at dt = 0.00025 s" in m.refinement
    assert "note: RK4 at dt = 0.001 s diverged" in m.summary()


def test_a_run_inside_rk4s_region_is_the_same_with_any_refine(two_link):
    sc = paper_scenario("fig2", two_link, duration=0.5)
    one, four = simulate(sc, PDController(2), refine=1), simulate(sc, PDController(2))
    assert one.refined_from is None and four.refined_from is None and four.dt == 1e-3
    np.testing.assert_array_equal(one.q, four.q)


def test_the_second_run_keeps_the_control_period(turntable):
    sc, pd = _stiff_pd_scenario(turntable, duration=0.2)
    res = simulate(sc, pd, dt=1e-3, control_period=2e-3)
    direct = simulate(sc, pd, dt=2.5e-4, control_period=2e-3, refine=1)
    assert res.refined_from is not None and res.dt == 2.5e-4
    np.testing.assert_array_equal(res.q, direct.q[::4])
    np.testing.assert_array_equal(res.tau, direct.tau[::4])


def test_a_loop_that_diverges_at_the_smaller_step_too_is_a_divergence(two_link):
    sc = paper_scenario("fig2", two_link, duration=5.0)
    res = simulate(sc, _PositiveFeedback(), dt=1e-3)
    assert res.diverged and res.dt == 2.5e-4 and res.refined_from["dt"] == 1e-3
    assert "diverged" in res.message and "diverged" in res.refined_from["message"]
    assert res.refinement.endswith("integrated again at dt = 0.00025 s, it diverges there too")
    with pytest.raises(InvalidInputError, match="refine"):
        simulate(sc, _PositiveFeedback(), refine=0)
