"""Default gains for any arm (nf_pin.controllers.gains): the paper's on two_link, scaled elsewhere."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from nf_pin import make_controller
from nf_pin.arm import Arm
from nf_pin.controllers.gains import (
    RATIO,
    RK4_MARGIN,
    _rule_from_inertia,
    coupled_rate,
    default_gains,
    default_learning_rates,
    gain_rule,
    is_paper_arm,
    model_gain_rule,
    nf_gain_rule,
)
from nf_pin.fuzzy import TSModel
from nf_pin.runner import run_job
from nf_pin.simulation import paper_scenario, paper_trajectory, simulate, tracking_metrics
from nf_pin.tuning.objective import run_error
from nf_pin.tuning.tasks import task_job, train_tasks

from conftest import REPO


@pytest.fixture(scope="module")
def arms():
    return {name: Arm.load(name) for name in ("two_link", "ur5", "panda")}


def _scaled(arm: Arm, factor: float) -> Arm:
    """``arm`` with every body's mass and inertia multiplied by ``factor`` (M scales by it)."""
    model = pin.Model(arm.model)
    for j in range(1, model.njoints):
        I = model.inertias[j]
        model.inertias[j] = pin.Inertia(factor * I.mass, I.lever.copy(), factor * I.inertia)
    return Arm(model=model, name=f"{arm.name}x{factor:g}", tool_frame=arm.tool_frame)


def _closed_loop_radius(arm, K, r, q) -> float:
    """Spectral radius of the PD loop linearised at q: x' = [[0, I], [-M^-1 K r, -M^-1 K]] x."""
    n = arm.n
    Minv = np.linalg.inv(arm.mass_matrix(q))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ np.diag(K * r), -Minv @ np.diag(K)]])
    return float(np.abs(np.linalg.eigvals(A)).max())


def test_two_link_gets_exactly_the_papers_gains_and_rates(arms):
    K, r = default_gains(arms["two_link"])
    assert K.tolist() == [100.0, 80.0] and r.tolist() == [12.0, 12.0]
    assert default_learning_rates(arms["two_link"]).tolist() == [222.5, 221.3]
    rule = gain_rule(arms["two_link"])
    assert rule.paper_arm and rule.adaptation_scale == 1.0
    # the payload of Fig. 4 does not change them (the paper keeps its gains)
    assert default_gains(arms["two_link"].with_payload(4.0))[0].tolist() == [100.0, 80.0]
    # ... and so does every controller the factory builds for it
    arm = arms["two_link"]
    model = TSModel.load(REPO / "tests" / "data" / "reference_nf_model.npz")
    for name in ("pd", "pd-gravity", "rbf-nn"):
        c = make_controller(name, arm, n_centers=5) if name == "rbf-nn" else make_controller(name, arm)
        assert c.K.tolist() == [100.0, 80.0] and c.r.tolist() == [12.0, 12.0], name
    assert make_controller("rbf-nn", arm, n_centers=5).gamma == 100.0
    sl = make_controller("slotine-li", arm)
    assert sl.K_D.tolist() == [100.0, 80.0] and sl.Lambda.tolist() == [12.0, 12.0]
    assert sl.gamma.tolist() == [0.1] * 20
    with warnings.catch_warnings():  # the model was identified for nf: nf-paper takes it only when forced
        warnings.simplefilter("ignore")
        c = make_controller("nf-paper", arm, model=model, force=True)
        nf = make_controller("nf", arm, model=model, preset={})  # its own default, no shipped preset
    assert c.K.tolist() == [100.0, 80.0] and c.r.tolist() == [12.0, 12.0] and c.rates.tolist() == [222.5, 221.3]
    # nf follows its rule on every arm, its paper's included (nf_gain_rule: a = 4 x 80 / 6.26, r = 36)
    free = nf_gain_rule(arm)
    assert free.paper_arm and free.bound == ("", "")  # recognised, but not overridden
    assert nf.K.tolist() == pytest.approx([4 * 80.0 / 6.26 * 35.02, 320.0]) and nf.r.tolist() == [36.0, 36.0]
    # the rates stay the paper's joint-2 rates per unit of the a = 80 / 6.26 stiffness
    np.testing.assert_allclose(nf.rates, [221.3 / 80.0 * RATIO * 35.02, 221.3], rtol=1e-12)
    ct = make_controller("computed-torque", arm)
    assert ct.kp.tolist() == [144.0, 144.0] and ct.kd.tolist() == [24.0, 24.0]


def test_explicit_gains_override_the_defaults(arms):
    arm = arms["ur5"]
    c = make_controller("pd", arm, K=3.0)
    assert c.K.tolist() == [3.0] * 6 and c.r.tolist() == [12.0] * 6
    sl = make_controller("slotine-li", arm, Lambda=5.0)
    np.testing.assert_array_equal(sl.K_D, nf_gain_rule(arm).K)  # the Slotine-Li baselines: the NF rule's K
    assert sl.Lambda.tolist() == [5.0] * 6


@pytest.mark.parametrize("name", ["slotine-li", "slotine-li-composite"])
def test_the_slotine_li_baselines_take_the_nf_defaults_pd_part_and_the_paper_ratio_adaptation_gain(arms, name):
    """On an arm other than the paper's, K_D and Lambda are the NF default's K and r (nf_gain_rule: the same
    PD part as the controller they are compared with), Gamma = 0.1 x the adaptation scale of the a = 80 / 6.26
    stiffness (min_j K_j / 80 of gain_rule, not of the 4x stiffer NF rule); on the paper's arm the paper's."""
    ur5 = arms["ur5"]
    c = make_controller(name, ur5)
    nf = nf_gain_rule(ur5)
    np.testing.assert_allclose(c.K_D, nf.K, rtol=1e-12)
    np.testing.assert_allclose(c.Lambda, [36.0] * 6)
    np.testing.assert_allclose(c.K_D, make_controller("nf", ur5, preset={}).K, rtol=1e-12)
    scale = gain_rule(ur5).K.min() / 80.0
    assert nf.adaptation_scale == pytest.approx(scale, rel=1e-12)
    np.testing.assert_allclose(c.gamma, 0.1 * scale, rtol=1e-12)
    paper = make_controller(name, arms["two_link"])
    assert paper.K_D.tolist() == [100.0, 80.0] and paper.Lambda.tolist() == [12.0, 12.0]


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_other_arms_get_the_papers_joint_2_loop_within_the_rk4_cap(arms, name):
    """K_j = (80 / 6.26) M_jj(q_home) unless the RK4 cap binds; r = 12; rates and gammas follow K."""
    arm = arms[name]
    rule = gain_rule(arm)
    assert not rule.paper_arm and not is_paper_arm(arm)
    home = paper_trajectory(arm).offset
    np.testing.assert_array_equal(rule.q_home, home)
    M = arm.mass_matrix(home)
    free = [j for j in range(arm.n) if rule.bound[j] == ""]
    capped = [j for j in range(arm.n) if rule.bound[j] == "cap"]
    assert len(free) >= arm.n - 2, rule.bound
    np.testing.assert_allclose(rule.K[free], RATIO * np.diag(M)[free], rtol=1e-12)
    np.testing.assert_allclose(rule.K[capped], rule.cap[capped], rtol=1e-12)
    assert RATIO == pytest.approx(80.0 / 6.26) and RATIO > 12.0  # K >= M r: learning loop stable for any rate
    assert rule.r.tolist() == [12.0] * arm.n
    # the cap: fastest velocity-loop rate with the other joints free <= 0.25 / (1 ms)
    assert np.all(rule.K / rule.free_inertia * 1e-3 <= RK4_MARGIN * (1 + 1e-12))
    # the coupled PD loop stays well inside RK4's stability region (|lambda| h < 2.785) along the path
    t = np.linspace(0.0, 2 * np.pi, 60)
    qd, _, _ = paper_trajectory(arm).evaluate(t)
    worst = max(_closed_loop_radius(arm, rule.K, rule.r, q) for q in qd) * 1e-3
    assert worst < 0.7, f"{name}: max |lambda| dt = {worst:.3f} along the trajectory"
    # the paper's gains are not: that is why the rule exists
    paper_K = np.where(np.arange(arm.n) % 2 == 0, 100.0, 80.0)
    assert _closed_loop_radius(arm, paper_K, rule.r, home) * 1e-3 > 2.785
    # learning rates proportional to K (paper's c_2 / K_2), times the trajectory's share of ||Y||^2
    np.testing.assert_allclose(rule.rates, 221.3 / 80.0 * rule.K * rule.trajectory_factor, rtol=1e-12)
    # the paper's ||Y||^2 over the arm's trajectory's: 1.25 (ur5), 1.90 (panda) since the trajectory asks at most
    # half the velocity limits (0.2-0.6 before: larger amplitudes)
    assert 1.0 < rule.trajectory_factor < 2.2
    np.testing.assert_array_equal(make_controller("nf", arm, model=_fake_model(arm)).rates, rule.rates)
    assert make_controller("rbf-nn", arm, n_centers=5).gamma == pytest.approx(100.0 * rule.adaptation_scale)
    assert make_controller("slotine-li", arm).gamma[0] == pytest.approx(0.1 * rule.adaptation_scale)
    assert rule.adaptation_scale == pytest.approx(rule.K.min() / 80.0)


def _fake_model(arm):
    """The smallest T-S model the NF controller accepts: one rule, G = I, no A, b (no identification)."""
    n = arm.n
    return TSModel(centers=np.zeros((1, 2 * n)), widths=np.ones((1, 2 * n)), A_bar=np.zeros((1, n, 2 * n)),
                   B_bar=np.eye(n)[None], b_bar=np.zeros((1, n)))


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_pd_with_default_gains_does_not_diverge_on_fig2(arms, name):
    arm = arms[name]
    sc = paper_scenario("fig2", arm, duration=2.0)
    res = simulate(sc, make_controller("pd", arm, scenario=sc), record_every=10)
    assert not res.diverged, f"{name}: {res.message}"
    m = tracking_metrics(res)
    assert max(m.max_first10) < 3.0, f"{name}: max |e| = {m.max_first10}"
    # the paper's gains leave RK4's stability region at 1 ms within a fraction of a second (the reason for
    # default_gains) ...
    stiff = make_controller("pd", arm, scenario=sc, K=(100.0, 80.0), r=12.0)
    bad = simulate(sc, stiff, duration=0.2, refine=1)
    assert bad.diverged, f"{name}: the paper's gains were expected to diverge at 1 ms"
    # ... the simulator integrates such a run again at dt / 4: on the UR5 a numerical blow-up (bounded at 0.25 ms with
    # the same gains), on the Panda's lighter wrist still outside RK4's region
    again = simulate(sc, stiff, duration=0.2)
    assert again.diverged == (name == "panda") and again.dt == 2.5e-4
    assert again.refined_from["dt"] == 1e-3 and 0 < again.refined_from["t_diverged"] <= 0.2
    assert "integrated again at dt = 0.00025 s" in again.refinement


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
def test_the_rule_is_monotone_in_inertia(arms, name):
    """Rescaled arms (the two-link too: a rescaled copy has other dynamics than the paper's arm) scale K and the
    rates; an unscaled copy has the paper arm's physics and its gains, whatever its name."""
    assert gain_rule(_scaled(arms[name], 1.0)).paper_arm == (name == "two_link")
    arm = _scaled(arms[name], 1.01)  # 1 % heavier: another arm, the rule, not the paper's override
    base = gain_rule(arm)
    assert not base.paper_arm
    previous = None
    for factor in (0.25, 0.5, 1.0, 2.0, 4.0):
        rule = gain_rule(_scaled(arm, factor))
        if previous is not None:
            assert np.all(rule.K > previous.K), f"{name} x{factor}: K {rule.K} vs {previous.K}"
            assert np.all(rule.rates > previous.rates), f"{name} x{factor}"
        # scaling every inertia scales K and the rates by the same factor (no bound binds)
        np.testing.assert_allclose(rule.K, factor * base.K, rtol=1e-9, err_msg=f"{name} x{factor}")
        np.testing.assert_allclose(rule.rates, factor * base.rates, rtol=1e-9, err_msg=f"{name} x{factor}")
        assert rule.adaptation_scale == pytest.approx(factor * base.adaptation_scale, rel=1e-9)
        np.testing.assert_array_equal(rule.r, base.r)
        previous = rule
    # more payload (M grows in the positive semidefinite order): no gain decreases
    for mass in (1.0, 4.0):
        heavier = gain_rule(arm.with_payload(mass))
        assert np.all(heavier.K >= base.K - 1e-12), f"{name} +{mass} kg: {heavier.K} < {base.K}"


def test_floor_and_cap_bind_when_they_should(arms):
    """A near-massless last body gets the floor, and the cap keeps its loop RK4-stable."""
    arm = arms["ur5"]
    model = pin.Model(arm.model)
    j = model.njoints - 1
    I = model.inertias[j]
    model.inertias[j] = pin.Inertia(1e-6 * I.mass, I.lever.copy(), 1e-6 * I.inertia)
    light = Arm(model=model, name="ur5-light-wrist", tool_frame=arm.tool_frame)
    rule = gain_rule(light)
    assert rule.K[-1] > 0
    assert rule.bound[-1] == "cap"
    assert rule.K[-1] / rule.free_inertia[-1] * 1e-3 <= RK4_MARGIN * (1 + 1e-12)


def _crba(arm, q) -> np.ndarray:
    M = pin.crba(arm.model, arm.model.createData(), np.asarray(q, dtype=float))
    return np.triu(M) + np.triu(M, 1).T


def _workspace_by_hand(arm) -> list:
    """64 configurations uniform (numpy seed 0) in the middle half of each joint's range, written out again."""
    lo, hi = (np.asarray(x, dtype=float) for x in arm.position_limits)
    u = np.random.default_rng(0).uniform(size=(64, arm.n))
    return [_crba(arm, lo + (hi - lo) / 4 + uk * (hi - lo) / 2) for uk in u]


def _nf_rule_by_hand(M: np.ndarray, workspace=(), margin: float = 1.0, coupled: float = 2.0) -> np.ndarray:
    """The NF default's K from its formula (module docstring), written out again: a = 4 x 80 / 6.26, the
    inertia floor 1e-3 of the largest M_jj(q_h), the cap 1 / (1 ms max_q (M^-1(q))_jj) over q_h and the
    workspace configurations, then one factor on every joint if max_q lambda_max(M^-1(q) K) 1 ms > 2."""
    d = np.diag(M)
    Ms = [M, *workspace]
    worst = np.max([np.diag(np.linalg.inv(Mq)) for Mq in Ms], axis=0)
    K = np.minimum(4.0 * 80.0 / 6.26 * np.maximum(d, 1e-3 * d.max()), margin / (1e-3 * worst))
    rate = max(float(np.max(np.abs(np.linalg.eigvals(np.linalg.inv(Mq) @ np.diag(K))))) * 1e-3 for Mq in Ms)
    return K * min(1.0, coupled / rate)


@pytest.mark.slow  # 1.5 s: the rule over z1's workspace samples
def test_the_nf_default_on_z1_is_its_formula():
    """z1 (no shipped preset): K from the formula on Pinocchio's CRBA at home and over the workspace, r = 36, the
    rates of the a = 80 / 6.26 rule; no cap binds, the floor does on the wrist; the coupled loop inside RK4."""
    arm = Arm.load("z1")
    M = _crba(arm, paper_trajectory(arm).offset)
    workspace = _workspace_by_hand(arm)
    K = _nf_rule_by_hand(M, workspace)
    rule = nf_gain_rule(arm)
    np.testing.assert_allclose(rule.K, K, rtol=1e-10)
    # pinned: 51.1 M_jj(q_h) = 4.34, 16.9, 15.4, 2.72, 1.13, 0.042, 0.017 (the floored wrist: 51.1 x 3.3e-4)
    np.testing.assert_allclose(rule.K, [4.335, 16.895, 15.381, 2.7195, 1.1333, 0.04175, 0.016895], rtol=2e-3)
    assert rule.bound == ("", "", "", "", "", "", "floor") and rule.r.tolist() == [36.0] * 7
    worst = max(coupled_rate(Mq, K) for Mq in [M, *workspace])
    assert rule.coupled_rate == pytest.approx(worst, rel=1e-9) and 1.1 < rule.coupled_rate < 1.35
    assert coupled_rate(M, K) == pytest.approx(0.605, abs=0.01)  # at home
    # the baselines' caps (0.25 per joint, at home) would cut joints 3 and 4 (z1's rule of before: 12.0, 2.18)
    assert _nf_rule_by_hand(M, margin=0.25)[2] == pytest.approx(11.973, rel=2e-3)
    old = gain_rule(arm)  # the baselines' rule: a = 80 / 6.26, r = 12
    np.testing.assert_allclose(rule.rates, old.rates, rtol=1e-12)
    np.testing.assert_allclose(old.rates, 221.3 / 80.0 * old.K * old.trajectory_factor, rtol=1e-12)
    assert old.r.tolist() == [12.0] * 7 and old.coupled_rate < 0.2
    nf = make_controller("nf", arm, preset={})  # what the untuned default runs with
    np.testing.assert_allclose(nf.K, K, rtol=1e-10)
    assert nf.r.tolist() == [36.0] * 7


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda", "ur10", "kinova", "talos_arm", "xarm7", "z1"])
def test_the_nf_rule_keeps_a_above_r_and_the_coupled_loop_inside_rk4(name):
    arm = Arm.load(name)
    rule = nf_gain_rule(arm)
    M = arm.mass_matrix(rule.q_home)
    # no built-in arm needs the coupled cap
    np.testing.assert_allclose(rule.K, _nf_rule_by_hand(M, _workspace_by_hand(arm)), rtol=1e-10)
    assert rule.ratio == pytest.approx(4 * RATIO) and rule.ratio > rule.r.max()  # K >= M r on unbounded joints
    assert 0.2 < rule.coupled_rate <= 2.0 + 1e-9 and coupled_rate(M, rule.K) < 1.75  # at home
    if name in ("ur5", "kinova", "z1"):  # x100 the inertia: x100 the gains, the same coupled rate
        heavy = nf_gain_rule(_scaled(arm, 100.0))
        np.testing.assert_allclose(heavy.K, 100.0 * rule.K, rtol=1e-6)
        assert heavy.coupled_rate == pytest.approx(rule.coupled_rate, rel=1e-6)


def test_the_coupled_cap_scales_every_joint_alike():
    """An inertia whose free-joint caps leave the coupled loop above 1: one factor brings it to 1."""
    traj = paper_trajectory(Arm.load("ur5"))
    # six joints nearly locked together: M = I - (1 - eps) u u^T, u = 1 / sqrt(6); M^-1 nearly rank one, so that
    # each joint at its own cap leaves the coupled rate near 6 x 0.25
    u = np.full(6, 1.0 / np.sqrt(6.0))
    M = np.eye(6) - (1.0 - 1e-3) * np.outer(u, u)
    K = _nf_rule_by_hand(M, margin=0.25, coupled=np.inf)
    assert 1.3 < coupled_rate(M, K) < 1.5
    rule = _rule_from_inertia(M, traj, np.zeros(6), 1e-3, ratio=4 * RATIO, slope=36.0, coupled=1.0)
    assert rule.coupled_rate == pytest.approx(1.0, rel=1e-9)
    np.testing.assert_allclose(rule.K / K, rule.K[0] / K[0], rtol=1e-12)
    assert all("coupled" in b or b == "cap" for b in rule.bound)


@pytest.mark.slow
@pytest.mark.parametrize("name, index", [("z1", 0), ("z1", 3), ("kinova", 0), ("kinova", 1)])
def test_the_untuned_nf_default_tracks_train_tasks_on_arms_without_a_preset(name, index):
    """On train tasks (seed 0, 20 s) of the two arms without a shipped preset the generic default tracks, where
    the gains of the paper-ratio rule (a = 12.78 /s, r = 12, the caps at home) on the same law do not."""
    arm = Arm.load(name)
    task = train_tasks(arm, n=8, seed=0, duration=20.0)[index]
    new = run_error(run_job(task_job(task, name, "nf", {}, 20.0)))
    old_rule = gain_rule(arm)
    old = run_error(run_job(task_job(task, name, "nf", {"K": old_rule.K.tolist(), "r": old_rule.r.tolist()}, 20.0)))
    assert new[1] == "tracking" and new[0] < 0.05, (name, index, new)
    assert old[1] != "tracking" or old[0] > 3 * new[0], (name, index, old, new)


def test_the_identified_models_rule_has_the_nf_gains_and_the_old_rates(arms):
    """nf-identified: K at a = 51.1 /s on the model's inertia (caps at home), r = 36; the rates of the a = 12.78 /s
    rule on the same inertia, so that its shipped presets (K, r stored, rates not) resolve as before."""
    arm = arms["two_link"]
    rule = model_gain_rule(TSModel.load(REPO / "tests" / "data" / "reference_nf_model.npz"), arm)
    d, free = rule.inertia, rule.free_inertia
    floor = 1e-3 * d.max()
    np.testing.assert_allclose(rule.K, np.minimum(4 * 80.0 / 6.26 * np.maximum(d, floor), 0.25 * free / 1e-3),
                               rtol=1e-12)
    old_K = np.minimum(80.0 / 6.26 * np.maximum(d, floor), 0.25 * free / 1e-3)
    np.testing.assert_allclose(rule.rates, 221.3 / 80.0 * old_K * rule.trajectory_factor, rtol=1e-12)
    assert rule.r.tolist() == [36.0, 36.0] and 0.0 < rule.coupled_rate < 0.5
