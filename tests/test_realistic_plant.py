"""The realistic plant (issue 15): actuator saturation, measurement noise, joint friction.

Each is checked against an independent computation: saturation against a controller that clips
its own command (a second implementation through ``evaluate``), noise by its seed and by the
linear order of its effect, friction by the energy balance of a free (zero-torque) arm.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest

from nf_pin import Arm, Job, paper_scenario, run_job, simulate
from nf_pin.arm import JointFriction
from nf_pin.cli.main import main
from nf_pin.controllers.base import Controller
from nf_pin.controllers.pd import PDGravityController
from nf_pin.exceptions import InvalidInputError
from nf_pin.simulation import PlantSettings, resolve_torque_limit, tracking_metrics, with_friction
from nf_pin.sweep.point import point_job
from nf_pin.sweep.schema import SweepSpecError
from nf_pin.sweep.spec import SweepSpec

LIMIT = np.array([400.0, 150.0])  # two_link on fig3: PD + gravity asks up to (910, 644) N m


class _Clipped(PDGravityController):
    """PD + gravity that saturates its own command: the same physics as the plant's saturation,
    computed in the controller and through ``evaluate`` (no compiled law)."""

    def evaluate(self, t, q, v, ref, z):
        u, dz = super().evaluate(t, q, v, ref, z)
        return np.clip(u, -LIMIT, LIMIT), dz


class _Evaluate(PDGravityController):
    """PD + gravity through ``evaluate`` (a subclass gets no compiled law)."""

    def evaluate(self, t, q, v, ref, z):
        return super().evaluate(t, q, v, ref, z)


class _ZeroTorque(Controller):
    name = "zero"

    def evaluate(self, t, q, v, ref, z):
        return np.zeros(q.shape[0]), z[:0]


@pytest.fixture(scope="module")
def fig3(two_link):
    return paper_scenario("fig3", two_link, duration=3.0)


def test_saturation_clamps_at_the_limits_and_matches_a_clipping_controller(two_link, fig3):
    free = simulate(fig3, PDGravityController(two_link))
    sat = simulate(fig3, PDGravityController(two_link), torque_limit=LIMIT)
    own = simulate(fig3, _Clipped(two_link))  # no plant limit: the controller clips itself
    assert np.all(np.abs(sat.tau) <= LIMIT)  # exactly, no tolerance
    assert np.allclose(np.abs(sat.tau).max(axis=0), LIMIT)  # and the limits are reached
    assert np.all(np.abs(free.tau).max(axis=0) > 1.5 * LIMIT)  # the unlimited run asks for more
    np.testing.assert_allclose(sat.q, own.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sat.tau, own.tau, rtol=0, atol=1e-9)
    m = tracking_metrics(sat)
    direct = np.mean([any(abs(own.tau[i, j]) >= LIMIT[j] - 1e-9 for j in range(2)) for i in range(len(own.t))])
    assert m.saturated_fraction == pytest.approx(direct, abs=1.5 / len(own.t))
    assert 0.05 < m.saturated_fraction < 0.9
    assert m.torque_limit == LIMIT.tolist() and tracking_metrics(free).saturated_fraction is None
    assert np.abs(sat.q - free.q).max() > 1e-3  # saturation changes the run


def test_saturation_and_noise_same_on_the_compiled_and_the_evaluate_path(two_link, fig3):
    for kw in ({"torque_limit": LIMIT}, {"noise": 1e-3, "noise_seed": 4},
               {"torque_limit": LIMIT, "noise": 1e-3, "noise_seed": 4, "control_period": 4e-3}):
        a = simulate(fig3, PDGravityController(two_link), **kw)
        b = simulate(fig3, _Evaluate(two_link), **kw)
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12, err_msg=str(kw))


def test_noise_is_seeded_seen_by_the_controller_only_and_of_linear_order(two_link, fig3):
    clean = simulate(fig3, PDGravityController(two_link))
    runs = {(s, seed): simulate(fig3, PDGravityController(two_link), noise=s, noise_seed=seed)
            for s, seed in ((1e-4, 0), (1e-3, 0), (1e-3, 1))}
    again = simulate(fig3, PDGravityController(two_link), noise=1e-3, noise_seed=0)
    np.testing.assert_array_equal(again.q, runs[(1e-3, 0)].q)  # same seed, same run
    assert np.abs(runs[(1e-3, 1)].q - runs[(1e-3, 0)].q).max() > 1e-7  # another seed differs
    np.testing.assert_array_equal(runs[(1e-3, 0)].q[0], clean.q[0])  # the recording is the true state
    dev = {s: np.abs(runs[(s, 0)].q - clean.q).max() for s in (1e-4, 1e-3)}
    # PD + gravity (K = 100 per joint, r = 12): the noise moves q by far less than its own size ...
    assert 1e-6 < dev[1e-3] < 1e-3
    # ... and linearly: ten times the noise, ten times the deviation (same draws, scaled)
    assert 8.0 < dev[1e-3] / dev[1e-4] < 12.0
    # the torque sees the velocity noise: its RMS rises over the clean run's
    assert np.sqrt(np.mean((runs[(1e-3, 0)].tau - clean.tau) ** 2)) > 1e-3


def test_viscous_and_coulomb_friction_dissipate_what_the_energy_balance_says(two_link):
    """A free arm (u = 0) with F = Fv q' + Fc sign(q'): dE/dt = -sum(Fv q'^2 + Fc |q'|)."""
    friction = JointFriction.per_joint(2, viscous=(20.0, 8.0), coulomb=(5.0, 2.0))
    plant = two_link.with_friction(friction)
    sc = dataclasses.replace(paper_scenario("fig2", two_link, duration=2.0), plant=plant, v0=np.array([1.0, -2.0]))
    res = simulate(sc, _ZeroTorque(), dt=2e-4)
    model, data = plant.model, plant.data

    def energy(q, v):
        return 0.5 * v @ two_link.mass_matrix(q) @ v + pin.computePotentialEnergy(model, data, q)

    E = np.array([energy(q, v) for q, v in zip(res.q, res.v)])
    power = np.sum(np.array(friction.viscous) * res.v ** 2 + np.array(friction.coulomb) * np.abs(res.v), axis=1)
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(res.t))])
    assert dissipated[-1] > 10.0  # friction takes a real share of the energy ...
    np.testing.assert_allclose(E - E[0], -dissipated, rtol=0, atol=2e-3 * dissipated[-1])  # ... as it should
    frictionless = simulate(dataclasses.replace(sc, plant=two_link), _ZeroTorque(), dt=2e-4)
    E0 = np.array([energy(q, v) for q, v in zip(frictionless.q, frictionless.v)])
    assert np.abs(E0 - E0[0]).max() < 1e-6 * abs(E0[0])  # the balance is the friction's, not the integrator's


def test_viscous_friction_matches_the_closed_form_of_a_constant_velocity_drive(two_link):
    """With the joints held on q_d by computed torque of the frictionless model, the plant with
    viscous friction lags: its steady error is closed-form small; here F(q, v) itself is checked."""
    f = JointFriction.per_joint(2, viscous=3.0, coulomb=(1.0, 0.5))
    np.testing.assert_allclose(f(np.zeros(2), np.array([2.0, -0.1])), [3.0 * 2 + 1.0, -0.3 - 0.5])
    np.testing.assert_allclose(f(np.zeros(2), np.zeros(2)), [0.0, 0.0])
    with pytest.raises(InvalidInputError):
        JointFriction.per_joint(2, viscous=-1.0)
    with pytest.raises(InvalidInputError):
        JointFriction.per_joint(2, viscous=(1.0, 2.0, 3.0))


def test_torque_limit_specs(two_link):
    ur10 = Arm.load("ur10")
    np.testing.assert_array_equal(resolve_torque_limit("urdf", ur10), ur10.effort_limits)
    np.testing.assert_array_equal(resolve_torque_limit("300,150", two_link), [300.0, 150.0])
    np.testing.assert_array_equal(resolve_torque_limit(250.0, two_link), [250.0, 250.0])
    assert resolve_torque_limit("none", two_link) is None and resolve_torque_limit(None, two_link) is None
    for bad in ("1,2,3", "-5", "abc", (0.0, 1.0)):
        with pytest.raises(InvalidInputError):
            resolve_torque_limit(bad, two_link)


def test_job_carries_the_plant_to_the_simulator():
    job = Job(arm="two_link", scenario="fig3", controller="pd-gravity", duration=2.0,
              plant=PlantSettings(torque_limit=(400.0, 150.0), noise=1e-3, noise_seed=2, friction_viscous=5.0))
    out = run_job(job)
    assert out.metrics.torque_limit == [400.0, 150.0] and 0 < out.metrics.saturated_fraction < 1
    assert out.result.noise == 1e-3 and out.result.noise_seed == 2
    plain = run_job(dataclasses.replace(job, plant=PlantSettings()))
    assert plain.metrics.saturated_fraction is None and plain.result.noise == 0.0
    assert np.abs(out.result.q - plain.result.q).max() > 1e-3


def test_cli_simulate_plant_options(capsys):
    code = main(["simulate", "two_link", "--scenario", "fig3", "--controller", "pd-gravity", "--duration", "2",
                 "--torque-limit", "400,150", "--noise", "0.001", "--friction", "5:1", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    data = json.loads(out)
    assert data["torque_limit"] == [400.0, 150.0] and data["torque_limit_spec"] == "400,150"
    assert 0.05 < data["saturated_fraction"] < 0.95 and data["noise"] == 0.001
    assert data["friction"] == {"viscous": 5.0, "coulomb": 1.0}
    for bad in (["--torque-limit", "1,2,3"], ["--torque-limit", "lots"], ["--noise", "-1"], ["--friction", "a:b"]):
        try:
            code = main(["simulate", "two_link", "--controller", "pd", "--duration", "0.1", *bad])
        except SystemExit as exc:  # argparse's own exit for a flag it cannot parse
            code = exc.code
        _, err = capsys.readouterr()
        assert code == 2 and len(err.strip().splitlines()) <= 2 and "Traceback" not in err, (bad, err)


def test_plant_settings_refuse_bad_values_in_one_line(two_link):
    """PlantSettings checks its numbers when made and the arm-dependent ones in check(); lists become tuples."""
    for bad in ({"noise": -1.0}, {"noise": float("nan")}, {"noise": "loud"}, {"noise_seed": -1}, {"noise_seed": 1.5}):
        with pytest.raises(InvalidInputError) as exc:
            PlantSettings(**bad)
        assert len(str(exc.value).splitlines()) == 1 and next(iter(bad)) in str(exc.value)
    for bad in ({"torque_limit": (1.0, 2.0, 3.0)}, {"friction_viscous": (1.0, 2.0, 3.0)}):
        with pytest.raises(InvalidInputError):
            PlantSettings(**bad).check(two_link)
    assert PlantSettings(torque_limit=[1.0, 2.0]).torque_limit == (1.0, 2.0)
    assert PlantSettings.of({"noise": 1e-3, "payload": 4.0}) == PlantSettings(noise=1e-3)
    assert PlantSettings(friction_viscous=[2.0, 1.0]).to_dict()["friction_viscous"] == [2.0, 1.0]


def test_friction_and_noise_need_valid_values(two_link, fig3):
    with pytest.raises(InvalidInputError):
        simulate(fig3, PDGravityController(two_link), noise=-1.0)
    with pytest.raises(InvalidInputError):
        simulate(fig3, PDGravityController(two_link), torque_limit=[1.0, -1.0])
    assert with_friction(two_link) is two_link


def test_sweep_spec_takes_the_plant_settings(two_link):
    spec = SweepSpec.from_dict({"arm": "two_link", "scenario": "fig3", "duration": 1.0, "controllers": ["pd-gravity"],
                                "parameters": {"noise": [0.0, 1e-3], "friction_viscous": [[2.0, 1.0]]},
                                "plant": {"torque_limit": "urdf", "noise_seed": 3}})
    points = spec.points()
    assert len(points) == 2 and len({p.point_id for p in points}) == 2
    job = point_job(points[1])
    assert job.plant == PlantSettings(torque_limit="urdf", noise=1e-3, noise_seed=3, friction_viscous=(2.0, 1.0))
    out = run_job(job)
    assert out.metrics.torque_limit == two_link.effort_limits.tolist() and out.result.noise == 1e-3
    assert out.metrics.saturated_fraction == 0.0  # two_link's 5000 N m are never reached on fig3
    plain = SweepSpec.from_dict({"arm": "two_link", "duration": 1.0, "controllers": ["pd"]})
    assert "plant" not in plain.to_dict()  # a spec without [plant] keeps its point ids
    for bad, why in (({"torque_limit": [1.0]}, "one per joint"), ({"torque_limit": -3}, "a number > 0"),
                     ({"torque_lim": 1}, "did you mean 'torque_limit'"), ({"noise_seed": -1}, ">= 0")):
        with pytest.raises(SweepSpecError, match=why):
            SweepSpec.from_dict({"arm": "two_link", "duration": 1.0, "controllers": ["pd"], "plant": bad})
    with pytest.raises(SweepSpecError, match="parameters.noise"):
        SweepSpec.from_dict({"arm": "two_link", "duration": 1.0, "controllers": ["pd"], "parameters": {"noise": -1}})
