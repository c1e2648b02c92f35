"""Task files: schema, checks (one line, exit 2), the simulated scenario, the shipped fig tasks, suites."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nf_pin.cli.main import main
from nf_pin.controllers.trajectory import SinusoidTrajectory
from nf_pin.runner import Job, job_scenario, make_controller
from nf_pin.runner.batch import job_plant
from nf_pin.simulation import PlantSettings, Scenario, paper_scenario, simulate, tracking_metrics
from nf_pin.simulation.scenarios import StepDisturbance, scenario_disturbance, scenario_payload
from nf_pin.tasks import (
    SHIPPED_TASKS,
    Task,
    TaskFileError,
    load_task,
    load_tasks,
    make_suite,
    parse_task,
    write_suite,
)

#: A task written by hand in the schema of docs/tasks.md, every table used (a "held-back" file).
HELD_BACK_FILE = Path(__file__).resolve().parent / "data" / "tasks" / "slow-heavy.toml"
HELD_BACK = HELD_BACK_FILE.read_text()


def _cli_json(capsys, argv) -> dict:
    code = main(argv)
    out = capsys.readouterr().out
    assert code in (0, 1), out
    return json.loads(out)


class _Steps:
    """The held-back file's two steps written out independently of StepDisturbance."""

    def at(self, t):
        t = np.asarray(t, dtype=float)
        a = ((t >= 0.5) & (t < 2.0)).astype(float)[..., None] * np.array([40.0, -20.0])
        b = (t >= 1.0).astype(float)[..., None] * np.array([10.0, 10.0])
        return a + b

    def to_dict(self):
        return {}


@pytest.mark.slow
def test_held_back_task_file_runs_as_the_same_task_built_in_python(tmp_path, capsys, two_link):
    path = tmp_path / "slow-heavy.toml"
    path.write_text(HELD_BACK)
    fig = _cli_json(capsys, ["simulate", "two_link", "--task", str(path), "--controller", "pd", "--json"])
    # the same task built by hand: trajectory, initial state, plant, disturbance, realistic plant
    traj = SinusoidTrajectory(offset=np.array([0.2, -0.3]), amplitude=np.array([0.4, 0.3]),
                              omegas=np.array([[0.7, 1.9], [2.1, 3.3]]),
                              phases=np.array([[0.0, 0.5], [1.5708, 1.5708]]))
    qd0, vd0, _ = traj.evaluate(0.0)
    plant = two_link.with_mass_scale([1.2, 0.9]).with_payload(1.5)
    scenario = Scenario(name="slow-heavy", plant=plant, trajectory=traj, q0=qd0 + np.array([0.6, -0.3]),
                        v0=vd0 + np.array([-1.0, 0.5]), duration=3.0, disturbance=_Steps())
    controller = make_controller("pd", two_link, scenario=scenario)
    settings_ = PlantSettings(torque_limit=(900.0, 300.0), noise=1e-4, noise_seed=7, friction_viscous=2.0,
                              friction_coulomb=(1.0, 0.5))
    scenario, keywords = settings_.apply(scenario)
    result = simulate(scenario, controller, dt=1e-3, record_every=10, **keywords)
    m = tracking_metrics(result, effort_limits=scenario.plant.effort_limits)
    assert fig["rms_last10"] == m.rms_last10
    assert fig["tau_max"] == m.tau_max
    assert fig["saturated_fraction"] == m.saturated_fraction
    assert fig["scenario"] == "slow-heavy" and fig["duration"] == 3.0
    assert fig["noise"] == 1e-4 and fig["noise_seed"] == 7 and fig["torque_limit_spec"] == "900,300"
    assert fig["friction"] == {"viscous": 2.0, "coulomb": [1.0, 0.5]}


@pytest.mark.parametrize("name", SHIPPED_TASKS)
def test_shipped_fig_tasks_give_the_scenario_numbers_on_two_link(capsys, name):
    argv = ["simulate", "two_link", "--controller", "pd", "--duration", "2", "--json"]
    by_scenario = _cli_json(capsys, argv + ["--scenario", name])
    by_task = _cli_json(capsys, argv + ["--task", f"{name}.toml"])
    for key in ("rms_last10", "rms_first10", "max_last10", "tau_max", "tau_rms"):
        assert by_task[key] == by_scenario[key], key


@pytest.mark.slow
@pytest.mark.parametrize("name", ("fig3", "fig4"))
def test_shipped_fig_tasks_carry_to_ur5_as_the_scenarios_do(capsys, name):
    argv = ["simulate", "ur5", "--controller", "pd-gravity", "--duration", "1", "--json"]
    by_scenario = _cli_json(capsys, argv + ["--scenario", name])
    by_task = _cli_json(capsys, argv + ["--task", f"{name}.toml"])
    assert by_task["rms_last10"] == by_scenario["rms_last10"]
    assert by_task["tau_max"] == by_scenario["tau_max"]


def test_fig_tasks_build_the_paper_scenarios(two_link):
    t = np.linspace(0.0, 10.0, 2001)
    for name in SHIPPED_TASKS:
        a, b = load_task(name).scenario(two_link), paper_scenario(name, two_link)
        assert np.array_equal(a.q0, b.q0) and np.array_equal(a.v0, b.v0)
        assert np.array_equal(a.plant.mass_matrix(a.q0), b.plant.mass_matrix(b.q0))
        if b.disturbance is not None:
            assert np.array_equal(a.disturbance.at(t), b.disturbance.at(t))
    assert load_task("fig4").scenario(two_link).plant.payload == 4.0
    assert scenario_disturbance(two_link).tolist() == [100.0, 100.0]


def test_task_round_trips_through_toml_and_dict():
    task = parse_task(HELD_BACK)
    assert parse_task(task.to_toml()) == task
    assert Task.from_dict(task.to_dict()) == task
    assert Task.from_dict(json.loads(json.dumps(task.to_dict()))) == task
    assert task.plant.disturbance[0].until == 2.0 and math.isinf(task.plant.disturbance[1].until)
    assert Task() == parse_task("")  # every key has its default


def test_job_with_a_task_runs_the_task(two_link):
    task = parse_task(HELD_BACK)
    job = Job(arm="two_link", scenario=task.name, controller="pd", duration=3.0, task=task.to_dict())
    a, b = job_scenario(job), task.scenario(two_link)
    assert np.array_equal(a.q0, b.q0) and np.array_equal(a.trajectory.omegas, b.trajectory.omegas)
    assert a.plant.payload == 1.5
    assert job_plant(job) == task.plant_settings()
    # a field the job sets wins over the task's
    noisy = Job(arm="two_link", scenario=task.name, controller="pd", task=task.to_dict(),
                plant=PlantSettings(noise=0.01, noise_seed=3))
    assert job_plant(noisy).noise == 0.01 and job_plant(noisy).noise_seed == 3
    assert job_plant(noisy).torque_limit == (900.0, 300.0)


def test_step_disturbance_adds_up_steps_with_ends():
    d = StepDisturbance(torques=np.array([[1.0, 2.0], [10.0, 20.0]]), onsets=np.array([1.0, 2.0]),
                        untils=np.array([3.0, np.inf]))
    t = np.array([0.0, 1.0, 2.5, 3.0, 100.0])
    expected = np.array([[0, 0], [1, 2], [11, 22], [10, 20], [10, 20]], dtype=float)
    assert np.array_equal(d.at(t), expected)
    assert np.array_equal(d.at(2.5), [11.0, 22.0])


def test_mass_scale_scales_mass_matrix_and_gravity(two_link):
    q = np.array([0.3, -0.7])
    scaled = two_link.with_mass_scale(1.3)
    np.testing.assert_allclose(scaled.mass_matrix(q), 1.3 * two_link.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(scaled.gravity(q), 1.3 * two_link.gravity(q), rtol=1e-12)
    one = two_link.with_mass_scale([1.0, 2.0])  # link 2 alone: its mass and inertia about its COM doubled
    i1, i2 = two_link.model.inertias[2], one.model.inertias[2]
    assert i2.mass == pytest.approx(2 * i1.mass) and np.allclose(i2.lever, i1.lever)
    assert np.allclose(i2.inertia, 2 * i1.inertia)
    assert one.model.inertias[1].mass == two_link.model.inertias[1].mass
    # M(q) is linear in the link inertias, M(s1, s2) = s1 M_1 + s2 M_2: M(1, 2) = 3 M(1, 1) - M(2, 1)
    np.testing.assert_allclose(one.mass_matrix(q), 3 * two_link.mass_matrix(q)
                               - two_link.with_mass_scale([2.0, 1.0]).mass_matrix(q), rtol=1e-12, atol=1e-12)
    assert not np.allclose(one.mass_matrix(q), two_link.mass_matrix(q))
    with pytest.raises(Exception, match="one value or 2"):
        two_link.with_mass_scale([1.0, 1.0, 1.0])


# ------------------------------------------------------------------ bad files: one line, exit 2
BAD = {
    "wrong length": ("[reference]\noffset = [0.0, 0.0, 0.0]\namplitude = [0.5, 0.5]\nomegas = [[1.0], [2.0]]\n",
                     "reference.offset", "needs 2 values"),
    "non-finite": ("[plant]\npayload = nan\n", "plant.payload", "finite"),
    "non-finite in a list": ("[initial]\ndq = [1.0, inf]\n", "initial.dq[1]", "finite"),
    "unknown key": ("[plant]\npaylod = 1.0\n", "plant.paylod", "did you mean 'payload'"),
    "unknown table": ("[plnt]\npayload = 1.0\n", "plnt", "did you mean 'plant'"),
    "outside the joint limits": ("[reference]\noffset = [3.0, 0.0]\namplitude = [0.5, 0.5]\n"
                                 "omegas = [[1.0], [1.0]]\n", "reference", "outside its limits"),
    "above the velocity limit": ("[reference]\noffset = [0.0, 0.0]\namplitude = [0.5, 0.5]\n"
                                 "omegas = [[200.0], [1.0]]\n", "reference", "velocity limit"),
    "negative mass scale": ("[plant]\nmass_scale = -1.0\n", "plant.mass_scale", "> 0"),
    "until before onset": ("[[plant.disturbance]]\ntorque = 1.0\nonset = 5.0\nuntil = 2.0\n", "plant.disturbance",
                           "after onset"),
    "bad torque limit": ('[plant]\ntorque_limit = "max"\n', "plant.torque_limit", "urdf"),
    "bad TOML": ("[plant\n", "invalid TOML", ""),
    "unknown split": ('[task]\nsplit = "validation"\n', "task.split", '"train" or "test"'),
    "ragged omegas": ("[reference]\noffset = [0.0, 0.0]\namplitude = [0.5, 0.5]\nomegas = [[1.0, 2.0], [1.0]]\n",
                      "reference.omegas", "same number"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_task_file_is_one_line_naming_the_key_and_exit_2(tmp_path, capsys, case):
    text, key, words = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code = main(["simulate", "two_link", "--task", str(path), "--controller", "pd", "--duration", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert key in err and words in err and str(path) in err, err
    assert "Traceback" not in err


def test_a_missing_task_file_is_one_line(capsys):
    assert main(["simulate", "two_link", "--task", "no-such-task.toml"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "does not exist" in err


# ------------------------------------------------------------------ suites
def test_suite_is_deterministic_and_a_prefix_of_a_larger_one(two_link):
    a, b = make_suite(two_link, "test", 4, 3), make_suite(two_link, "test", 4, 3)
    assert [t.to_toml() for t in a] == [t.to_toml() for t in b]
    assert [t.to_toml() for t in make_suite(two_link, "test", 6, 3)[:4]] == [t.to_toml() for t in a]
    assert a != make_suite(two_link, "test", 4, 4)


def _content(task: Task) -> str:
    d = task.to_dict()
    d["task"].pop("name")
    d["task"].pop("split")  # what was drawn, not the label the split gives it
    return json.dumps(d, sort_keys=True)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 2 ** 32 - 1), st.integers(0, 2 ** 32 - 1))
def test_train_and_test_never_share_a_task(two_link, seed_train, seed_test):
    train = {_content(t) for t in make_suite(two_link, "train", 3, seed_train)}
    test = {_content(t) for t in make_suite(two_link, "test", 3, seed_test)}
    assert not train & test


def test_suite_follows_its_distribution(two_link):
    tasks = make_suite(two_link, "train", 40, 11)
    fig3, fig4 = scenario_disturbance(two_link), scenario_payload(two_link)
    pattern = np.array([[1.0, 2.0], [3.0, 4.0]])
    scales, counts = [], []
    for t in tasks:
        t.check(two_link)  # inside the joint and velocity limits
        s = np.array(t.reference.omegas) / pattern
        assert np.allclose(s, s[0, 0], rtol=1e-5)
        scales.append(s[0, 0])
        assert 0.0 <= t.plant.payload <= 2 * fig4 and 0.8 <= t.plant.mass_scale <= 1.25
        counts.append(len(t.plant.disturbance))
        for step in t.plant.disturbance:
            assert np.all(np.abs(step.torque) <= fig3 + 1e-6) and step.onset <= 0.8 * t.duration
        q, _, _ = t.reference.trajectory().evaluate(np.linspace(0, 50, 5001))
        assert np.all(np.abs(q) <= np.pi / 2 + 1e-6)  # the middle half of +-pi
        dq = np.array(t.initial.dq) / (np.array(t.reference.amplitude) / 0.5) / np.array([1.0, -0.5])
        assert np.allclose(dq, dq[0], rtol=1e-4, atol=1e-5) and 0.0 <= dq[0] <= 1.5 + 1e-5
    assert 0.3 <= min(scales) and max(scales) <= 2.0 and max(scales) / min(scales) > 3
    assert set(counts) == {0, 1, 2}


def test_nf_pin_tasks_writes_the_same_bytes_twice(tmp_path, capsys):
    for out in ("a", "b"):
        assert main(["tasks", "two_link", "--n", "3", "--split", "test", "--seed", "5", "--out",
                     str(tmp_path / out)]) == 0
    names = sorted(p.name for p in (tmp_path / "a").glob("*.toml"))
    assert len(names) == 3
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
        assert load_task(tmp_path / "a" / name) == load_task(tmp_path / "b" / name)
        assert 'split = "test"' in (tmp_path / "a" / name).read_text()  # the file says its split
    capsys.readouterr()
    # a folder of someone else's files is refused, one line
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    assert main(["tasks", "two_link", "--n", "1", "--split", "test", "--out", str(tmp_path / "other")]) == 2
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"


def test_write_suite_reads_back_the_tasks(tmp_path, two_link):
    tasks = make_suite(two_link, "train", 2, 0)
    files = write_suite(tasks, tmp_path / "s")
    assert [load_task(f) for f in files] == tasks
    assert [t.split for t in load_tasks(tmp_path / "s")] == ["train", "train"]
    assert load_tasks(tmp_path / "s") == tasks
    (tmp_path / "dup").mkdir()
    for name in ("a.toml", "b.toml"):
        (tmp_path / "dup" / name).write_text(tasks[0].to_toml())
    with pytest.raises(TaskFileError, match="names must differ"):
        load_tasks(tmp_path / "dup")


_finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
_positive = st.floats(min_value=1e-6, max_value=1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(offset=st.lists(_finite, min_size=2, max_size=2), omegas=st.lists(_positive, min_size=2, max_size=2),
       payload=_positive, scale=st.one_of(_positive, st.lists(_positive, min_size=2, max_size=2)),
       torque=st.lists(_finite, min_size=2, max_size=2), onset=_positive, length=_positive)
def test_any_task_round_trips_exactly_through_its_file(offset, omegas, payload, scale, torque, onset, length):
    task = Task.from_dict({
        "task": {"name": "t", "duration": 10.0},
        "reference": {"offset": offset, "amplitude": [0.1, 0.2], "omegas": [[w] for w in omegas]},
        "plant": {"payload": payload, "mass_scale": scale,
                  "disturbance": [{"torque": torque, "onset": onset, "until": onset + length}]}})
    again = parse_task(task.to_toml())
    assert again == task
    assert again.plant.disturbance[0].torque == tuple(torque) and again.reference.offset == tuple(offset)


@pytest.mark.slow
def test_animate_runs_a_task_file(tmp_path, capsys):
    out = tmp_path / "run.html"
    code = main(["animate", "two_link", "--task", str(HELD_BACK_FILE), "--controller", "pd", "--duration", "1",
                 "--fps", "5", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and out.stat().st_size > 10_000
    assert "two_link / slow-heavy / pd" in text and "1 s of" in text
