"""``nf-pin tune``: the search spaces, the train suite, the objective, the preset, and short real studies.

The studies run real closed loops (Pinocchio plant, the batch runner's processes, a Dask LocalCluster in the
slow tier); a trial's objective is held against the same runs made directly with ``make_controller`` and
``simulate``, and a written preset is loaded with ``tomllib`` and handed to ``make_controller``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import tomllib

from nf_pin import Arm, make_controller, simulate
from nf_pin.cli.main import main
from nf_pin.controllers.gains import gain_rule
from nf_pin.controllers.registry import CONTROLLERS
from nf_pin.controllers.search_space import SEARCH_SPACES, markdown_table, search_space
from nf_pin.exceptions import InvalidInputError
from nf_pin.runner import DaskExecutor, Failure, ProcessExecutor, SerialExecutor, job_scenario, run_job
from nf_pin.simulation import tracking_metrics
from nf_pin.simulation.scenarios import scenario_disturbance, scenario_payload
from nf_pin.tuning import (
    PENALTY,
    objective,
    paper_variants,
    preset_text,
    resolved_defaults,
    run_error,
    settings_for,
    train_tasks,
    tune,
)

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"


def test_every_search_space_is_a_registry_controller_with_the_default_inside():
    assert set(SEARCH_SPACES) == {"pd", "pd-gravity", "slotine-li", "slotine-li-composite", "rbf-nn", "dnn", "nf"}
    assert set(SEARCH_SPACES) <= set(CONTROLLERS)
    for name, space in SEARCH_SPACES.items():
        assert len({f.option for f in space}) == len(space), name
        for f in space:
            assert 0 < f.low < 1 < f.high, (name, f)
    with pytest.raises(InvalidInputError, match="no search space.*pd, pd-gravity"):
        search_space("computed-torque")


@pytest.mark.filterwarnings("ignore:the T-S model has no arm fingerprint")
@pytest.mark.parametrize("name", ["pd", "pd-gravity", "slotine-li", "slotine-li-composite", "rbf-nn", "dnn",
                                  pytest.param("nf", marks=pytest.mark.slow)])  # nf: 3 s (two NF builds)
def test_every_factor_is_an_option_the_controller_takes(name, two_link):
    """The corners of the space build: every option name is a real constructor option, and it lands."""
    space = search_space(name)
    defaults = resolved_defaults(name, two_link, space)
    model = DATA / "reference_nf_model.npz" if name == "nf" else None
    for corner in ("low", "high"):
        settings = settings_for({f.option: getattr(f, corner) for f in space}, defaults)
        c = make_controller(name, two_link, model=model, **settings)
        params = c.parameters()
        for f in space:
            if f.option in params:  # what the controller reports of itself is the tuned value
                np.testing.assert_allclose(np.asarray(params[f.option], float).ravel(),
                                           np.asarray(settings[f.option], float).ravel(), rtol=1e-12)


def test_the_defaults_are_the_gain_rules(two_link):
    ur5 = Arm.load("ur5")
    d = resolved_defaults("pd", two_link, search_space("pd"))
    assert d == {"K": [100.0, 80.0], "r": [12.0, 12.0]}  # the paper's gains
    d = resolved_defaults("slotine-li", ur5, search_space("slotine-li"))
    rule = gain_rule(ur5)
    np.testing.assert_allclose(d["K_D"], rule.K)
    np.testing.assert_allclose(d["gamma"], 0.1 * rule.adaptation_scale)  # the arm-scaled adaptation gain
    d = resolved_defaults("slotine-li-composite", two_link, search_space("slotine-li-composite"))
    assert d["gamma"] == 0.1 and d["lambda_f"] == 20.0 and d["R"] == 0.1
    assert settings_for({"K": 2.0, "r": 0.5}, {"K": [100.0, 80.0], "r": [12.0, 12.0]}) == {"K": [200.0, 160.0],
                                                                                         "r": [6.0, 6.0]}


def test_the_suite_is_seeded_split_and_inside_its_distribution(two_link):
    a = paper_variants("two_link", "train", 20, 3)
    assert a == paper_variants("two_link", "train", 20, 3)  # the same (arm, split, n, seed), the same tasks
    assert a[:5] == paper_variants("two_link", "train", 5, 3)
    test = paper_variants("two_link", "test", 20, 3)
    assert not {t.to_dict().__repr__() for t in a} & {t.to_dict().__repr__() for t in test}
    assert a != paper_variants("two_link", "train", 20, 4)
    m4, d3 = scenario_payload(two_link), scenario_disturbance(two_link)
    assert m4 == 4.0 and np.allclose(d3, 100.0)
    payloads = np.array([t.payload for t in a])
    assert payloads.min() >= 0 and payloads.max() <= 2 * m4 and payloads.max() > m4  # spread over [0, 8] kg
    disturbed = [t for t in a if t.disturbance is not None]
    assert 4 <= len(disturbed) <= 16
    for t in disturbed:
        assert np.all(np.abs(t.disturbance) <= d3) and 1.0 <= t.onset <= 5.0
    signs = np.sign(np.concatenate([t.disturbance for t in disturbed]))
    assert (signs > 0).any() and (signs < 0).any()
    with pytest.raises(InvalidInputError, match="task files"):
        train_tasks("two_link", tasks_dir="tasks/")
    with pytest.raises(InvalidInputError, match="unknown split"):
        paper_variants("two_link", "validation", 2, 0)


def test_the_objective_is_the_90th_percentile_with_lost_runs_worst():
    assert objective([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]) == pytest.approx(9.1)
    assert objective([0.01, 0.02]) == pytest.approx(0.019)
    assert run_error(Failure("ValueError: boom")) == (PENALTY, "failed")
    assert objective([0.01, PENALTY]) > 0.5 * PENALTY  # one lost task of two dominates


def test_a_diverged_run_scores_the_penalty(two_link):
    task = paper_variants("two_link", "train", 1, 0)[0]
    bad = run_job(task.job("two_link", "pd", {"K": 1e5, "r": 1e3}, 1.0))  # RK4 at 1 ms blows up
    assert bad.metrics.status == "diverged"
    assert run_error(bad) == (PENALTY, "diverged")


def test_the_preset_text_is_toml_make_controller_takes(two_link):
    text = preset_text("slotine-li-composite", {"K_D": [150.0, 120.5], "gamma": 0.25, "R": 1e-3,
                                                 "nested": {"a": 1.5, "b": "x"}}, ["made by a test", ""])
    data = tomllib.loads(text)
    assert text.startswith("# made by a test\n#\n")
    assert data == {"controller": "slotine-li-composite",
                    "settings": {"K_D": [150.0, 120.5], "gamma": 0.25, "R": 1e-3, "nested": {"a": 1.5, "b": "x"}}}
    settings = {k: v for k, v in data["settings"].items() if k != "nested"}
    c = make_controller(data["controller"], two_link, **settings)
    np.testing.assert_array_equal(c.K_D, [150.0, 120.5])
    assert c.R.tolist() == [1e-3, 1e-3] and c.gamma[0] == 0.25


def test_a_study_is_reproducible_and_its_default_trial_is_the_direct_run():
    """Three trials x two tasks, 6 s: the same seed gives the same trials; trial 0 (the defaults) scores what the
    default PD scores when its runs are made directly (scenario from the job, make_controller, simulate)."""
    tasks = paper_variants("two_link", "train", 2, 0)
    runs = [tune("pd", "two_link", tasks, trials=3, duration=6.0, seed=5, executor=SerialExecutor())
            for _ in range(2)]
    a, b = runs
    assert [t.value for t in a.trials] == [t.value for t in b.trials]
    assert [t.factors for t in a.trials] == [t.factors for t in b.trials]
    assert a.trials[0].factors == {"K": 1.0, "r": 1.0}
    arm = Arm.load("two_link")
    direct = []
    for task in tasks:
        sc = job_scenario(task.job("two_link", "pd", {}, 6.0))
        m = tracking_metrics(simulate(sc, make_controller("pd", arm, scenario=sc), duration=6.0))
        assert m.status == "tracking"
        direct.append(max(m.rms_last10))
    assert a.trials[0].errors == pytest.approx(direct, rel=1e-12)
    assert a.trials[0].value == pytest.approx(np.percentile(direct, 90), rel=1e-12)
    assert a.best.value <= a.trials[0].value and a.trusted
    assert len(a.to_dict()["trials"]) == 3 and a.to_dict()["best"]["number"] == a.best.number


def test_tune_cli_writes_a_preset_make_controller_takes(tmp_path, capsys):
    out = tmp_path / "pd.toml"
    code = main(["tune", "pd", "two_link", "--trials", "2", "--split", "train", "--n", "2", "--duration", "6",
                 "--out", str(out), "--json"])
    assert code == 0
    captured = capsys.readouterr()
    study = json.loads(captured.out)
    assert study["controller"] == "pd" and len(study["trials"]) == 2 and len(study["tasks"]) == 2
    assert study["trusted"] and study["out"] == str(out) and study["penalty"] == PENALTY
    assert study["best"]["value"] == min(t["value"] for t in study["trials"])
    text = out.read_text()
    data = tomllib.loads(text)
    assert data["controller"] == "pd" and set(data["settings"]) == {"K", "r"}
    assert "# command: nf-pin tune pd two_link --trials 2 --split train --n 2 --seed 0 --duration 6" in text
    assert re.search(r"# trial budget: 2 trials .* x 2 train tasks", text)
    assert re.search(r"# objective: p90 .*: [0-9.e-]+ \(trial [01]\); defaults [0-9.e-]+", text)
    assert re.search(r"# date: 20\d\d-\d\d-\d\dT", text)
    c = make_controller("pd", Arm.load("two_link"), **data["settings"])
    np.testing.assert_allclose(c.K, data["settings"]["K"])
    assert data["settings"] == study["best"]["settings"]
    assert "trial 0: p90 error" in captured.err and "trial 1: p90 error" in captured.err


@pytest.mark.parametrize("argv,message", [
    (["tune", "computed-torque", "two_link", "--trials", "2", "--out", "x.toml"], "no search space"),
    (["tune", "pd", "two_link", "--trials", "2", "--tasks", "tasks", "--out", "x.toml"], "task files"),
    (["tune", "pd", "two_link", "--trials", "2", "--duration", "1", "--out", "x.toml"], "not judged"),
    (["tune", "pd", "two_link", "--trials", "2", "--out", "no/such/dir/x.toml"], "does not exist"),
    (["tune", "pd", "two_link", "--trials", "2", "--out", "x.json"], "should end in .toml"),
    (["tune", "pd", "two_link", "--trials", "0", "--out", "x.toml"], "--trials"),
    (["tune", "pd", "two_link", "--trials", "2", "--split", "test", "--out", "x.toml"], "invalid choice"),
])
def test_bad_tune_arguments_are_one_line_errors(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.toml").exists()


def test_the_docs_list_the_search_spaces():
    page = (REPO / "docs" / "tuning.md").read_text()
    assert markdown_table() in page, "docs/tuning.md's search-space table differs from SEARCH_SPACES"


@pytest.mark.slow
def test_a_study_on_dask_is_the_study_on_processes(tmp_path):
    """A real Dask LocalCluster (two workers): the same trials as on the process pool, and through the CLI's
    ``--scheduler`` the same preset."""
    from distributed import Client, LocalCluster  # dask is loaded by the test that needs a cluster

    tasks = paper_variants("two_link", "train", 2, 1)
    local = tune("slotine-li", "two_link", tasks, trials=2, duration=3.0, seed=2, executor=ProcessExecutor(2))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        dask = tune("slotine-li", "two_link", tasks, trials=2, duration=3.0, seed=2, executor=DaskExecutor(client))
        for where, extra in (("dask", ["--scheduler", cluster.scheduler_address]), ("local", [])):
            assert main(["tune", "slotine-li", "two_link", "--trials", "2", "--n", "2", "--seed", "1",
                         "--duration", "3", "--out", str(tmp_path / f"{where}.toml"), *extra]) == 0
    assert dask.workers == 2
    presets = [tomllib.loads((tmp_path / f"{w}.toml").read_text()) for w in ("dask", "local")]
    assert presets[0] == presets[1] and presets[0]["controller"] == "slotine-li"
    assert [t.value for t in dask.trials] == pytest.approx([t.value for t in local.trials], rel=1e-12)
