"""``nf-pin tune``: the search spaces, the train tasks, the objective, the preset, and short real studies.

The studies run real closed loops (Pinocchio plant, the batch runner's processes, a Dask LocalCluster in the
slow tier) on train tasks of :mod:`nf_pin.tasks`; a trial's objective is held against the same runs made
directly (the task's scenario, ``make_controller``, ``simulate``), and a written preset is loaded with
``tomllib`` and handed to ``make_controller``. The train/test disjointness of the suites is tests/test_tasks.py's.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from nf_pin import Arm, make_controller, simulate
from nf_pin.cli.main import main
from nf_pin.controllers.gains import gain_rule, model_gain_rule, nf_gain_rule
from nf_pin.controllers.presets import PRESETS
from nf_pin.controllers.registry import CONTROLLERS, controller_spec
from nf_pin.controllers.resolve import baseline_option_names, resolve
from nf_pin.controllers.search_space import SEARCH_SPACES, Choice, Switch, markdown_table, search_space
from nf_pin.exceptions import InvalidInputError
from nf_pin.identification.models import nf_model
from nf_pin.runner import DaskExecutor, Failure, ProcessExecutor, SerialExecutor, run_job
from nf_pin.simulation import tracking_metrics
from nf_pin.tasks import SuiteOptions, make_suite, write_suite
from nf_pin.tuning import (
    DEFAULT_DURATION,
    PENALTY,
    factor_text,
    objective,
    preset_text,
    resolved_defaults,
    run_error,
    settings_for,
    task_job,
    train_tasks,
    tune,
)

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"


def test_every_search_space_is_a_registry_controller_with_the_default_inside():
    assert set(SEARCH_SPACES) == {"pd", "pd-gravity", "slotine-li", "slotine-li-composite", "rbf-nn", "dnn", "nf",
                                  "nf-identified"}
    assert set(SEARCH_SPACES) <= set(CONTROLLERS)
    for name, space in SEARCH_SPACES.items():
        assert len({f.option for f in space}) == len(space), name
        for f in space:
            if isinstance(f, Choice):
                assert len(set(f.choices)) == len(f.choices) >= 2, (name, f)
            else:
                assert isinstance(f, Switch) or 0 < f.low < 1 < f.high, (name, f)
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
        settings = settings_for({f.option: corner == "high" if isinstance(f, Switch) else getattr(f, corner)
                                 for f in space}, defaults)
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
    np.testing.assert_allclose(d["K_D"], nf_gain_rule(ur5).K)  # the Slotine-Li baselines: the NF rule's K
    np.testing.assert_allclose(d["gamma"], 0.1 * rule.adaptation_scale)  # the arm-scaled adaptation gain
    d = resolved_defaults("slotine-li-composite", two_link, search_space("slotine-li-composite"))
    assert d["gamma"] == 0.1 and d["lambda_f"] == 20.0 and d["R"] == 0.1
    assert settings_for({"K": 2.0, "r": 0.5}, {"K": [100.0, 80.0], "r": [12.0, 12.0]}) == {"K": [200.0, 160.0],
                                                                                         "r": [6.0, 6.0]}


def _suite(arm, n: int, seed: int, duration: float) -> list:
    return make_suite(arm, "train", n, seed, options=SuiteOptions(duration=duration))


def test_train_tasks_are_the_train_suite_or_a_folder_without_test_tasks(tmp_path, two_link):
    """``--split train`` is the suite of ``nf-pin tasks`` drawn for the runs' duration; ``--tasks DIR`` reads the
    files back exactly; a test split, a test task among train tasks and a task the arm cannot run are refused."""
    tasks = train_tasks(two_link, n=3, seed=2, duration=10.0)
    assert tasks == _suite(two_link, 3, 2, 10.0) and {t.split for t in tasks} == {"train"}
    assert all(t.duration == 10.0 for t in tasks)
    assert train_tasks(two_link, n=3, seed=2) == _suite(two_link, 3, 2, DEFAULT_DURATION)
    with pytest.raises(InvalidInputError, match="tune on train tasks only"):
        train_tasks(two_link, split="test", n=2)
    write_suite(tasks, tmp_path / "train")
    assert train_tasks(two_link, tasks_dir=tmp_path / "train") == tasks
    mixed = tmp_path / "mixed"
    write_suite([*tasks[:1], *make_suite(two_link, "test", 1, 0)], mixed)
    with pytest.raises(InvalidInputError, match=r"two_link-test-s0-000 is a test-split task .*tune on train tasks "
                                                r"only"):
        train_tasks(two_link, tasks_dir=mixed)
    (tmp_path / "own").mkdir()  # a hand-written task says no split: tuned on as given
    (tmp_path / "own" / "slow.toml").write_text('[task]\nduration = 12.0\n')
    (own,) = train_tasks(two_link, tasks_dir=tmp_path / "own")
    assert own.split is None and own.name == "slow" and task_job(own, "two_link", "pd", {}).duration == 12.0
    (tmp_path / "own" / "wide.toml").write_text('[initial]\ndq = [0.1, 0.2, 0.3]\n')
    with pytest.raises(InvalidInputError, match="initial.dq: needs 2 values"):
        train_tasks(two_link, tasks_dir=tmp_path / "own")


def test_the_objective_is_the_90th_percentile_with_lost_runs_worst():
    assert objective([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]) == pytest.approx(9.1)
    assert objective([0.01, 0.02]) == pytest.approx(0.019)
    assert run_error(Failure("ValueError: boom")) == (PENALTY, "failed")
    assert objective([0.01, PENALTY]) > 0.5 * PENALTY  # one lost task of two dominates
    # two or more of eight lost: ranked by how many, then by the tracked ones' median (not all worth 100)
    two, three = [0.01] * 6 + [PENALTY] * 2, [0.01] * 5 + [PENALTY] * 3
    assert objective(two) == pytest.approx(PENALTY * 1.25 + 0.01)
    assert objective([0.01] * 7 + [PENALTY]) < PENALTY < objective(two) < objective(three) < objective([PENALTY] * 8)
    assert objective([PENALTY] * 8) == 2 * PENALTY
    assert objective([0.02] * 6 + [PENALTY] * 2) > objective(two)


def _direct_errors(arm, tasks, controller: str, settings: dict, duration: float) -> list:
    """Each task's max-joint last-10 s RMS error made directly, without the batch runner or a Job: the task's
    scenario on the nominal arm, ``make_controller`` with ``settings``, ``simulate``, ``tracking_metrics``."""
    errors = []
    for task in tasks:
        sc = task.scenario(arm, duration=duration)
        m = tracking_metrics(simulate(sc, make_controller(controller, arm, scenario=sc, **settings),
                                      duration=duration))
        assert m.status == "tracking", (task.name, m.status)
        errors.append(float(max(m.rms_last10)))
    return errors


def test_a_diverged_run_scores_the_penalty(two_link):
    task = _suite(two_link, 1, 0, 1.0)[0]
    bad = run_job(task_job(task, "two_link", "pd", {"K": 1e5, "r": 1e3}))  # RK4 at 1 ms blows up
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


@pytest.mark.slow  # 1.4 s: two studies of 3 trials
def test_a_study_is_reproducible_and_its_default_trial_is_the_direct_run(two_link):
    """Three trials x two train tasks, 6 s: the same seed gives the same trials; trial 0 (the defaults) scores what
    the default PD scores when its runs are made directly (the task's scenario, make_controller, simulate)."""
    tasks = _suite(two_link, 2, 0, 6.0)
    runs = [tune("pd", "two_link", tasks, trials=3, seed=5, executor=SerialExecutor()) for _ in range(2)]
    a, b = runs
    assert [t.value for t in a.trials] == [t.value for t in b.trials]
    assert [t.factors for t in a.trials] == [t.factors for t in b.trials]
    assert a.trials[0].factors == {"K": 1.0, "r": 1.0}
    direct = _direct_errors(two_link, tasks, "pd", {}, 6.0)
    assert a.trials[0].errors == pytest.approx(direct, rel=1e-12)
    assert a.trials[0].value == pytest.approx(np.percentile(direct, 90), rel=1e-12)
    assert a.best.value <= a.trials[0].value and a.trusted
    assert len(a.to_dict()["trials"]) == 3 and a.to_dict()["best"]["number"] == a.best.number


def test_tune_cli_on_two_train_tasks_writes_the_preset_of_its_best_trial(tmp_path, capsys, two_link):
    """The acceptance run, shortened to 2 trials: 2 train tasks x 10 s through the CLI; the preset's [settings],
    read with tomllib and given to make_controller, score on the same tasks (run directly) the best trial's errors."""
    out = tmp_path / "pd.toml"
    code = main(["tune", "pd", "two_link", "--trials", "2", "--split", "train", "--n", "2", "--duration", "10",
                 "--out", str(out), "--json"])
    assert code == 0
    captured = capsys.readouterr()
    study = json.loads(captured.out)
    tasks = _suite(two_link, 2, 0, 10.0)
    assert [t["task"]["name"] for t in study["tasks"]] == ["two_link-train-s0-000", "two_link-train-s0-001"]
    assert study["tasks"] == [t.to_dict() for t in tasks]  # the tasks `nf-pin tasks ... --duration 10` writes
    assert study["controller"] == "pd" and len(study["trials"]) == 2 and study["duration"] == 10.0
    assert study["trusted"] and study["out"] == str(out) and study["penalty"] == PENALTY
    best = study["best"]
    assert best["value"] == min(t["value"] for t in study["trials"])
    text = out.read_text()
    data = tomllib.loads(text)
    assert data["controller"] == "pd" and set(data["settings"]) == {"K", "r"} and data["settings"] == best["settings"]
    c = make_controller("pd", two_link, **data["settings"])
    np.testing.assert_allclose(c.K, data["settings"]["K"])
    direct = _direct_errors(two_link, tasks, "pd", data["settings"], 10.0)
    assert best["errors"] == pytest.approx(direct, rel=1e-12)
    assert best["value"] == pytest.approx(np.percentile(direct, 90), rel=1e-12)
    assert 0.15 < study["default"]["value"] < 0.4  # the default PD on these tasks (measured 0.276 rad)
    assert "# command: nf-pin tune pd two_link --trials 2 --split train --n 2 --seed 0 --duration 10" in text
    assert ("x 2 train tasks (nf-pin tasks two_link --split train --n 2 --seed 0 --duration 10), 10 s each"
            in text)
    assert re.search(r"# objective: p90 .*: [0-9.e-]+ \(trial [01]\); defaults [0-9.e-]+", text)
    assert re.search(r"# date: 20\d\d-\d\d-\d\dT", text)
    assert "trial 0: p90 error" in captured.err and "trial 1: p90 error" in captured.err
    # the preset runs in `nf-pin simulate --preset`, with --controller pd and without (the preset's controller)
    for extra in (["--controller", "pd"], []):
        assert main(["simulate", "two_link", "--preset", str(out), *extra, "--duration", "10", "--json"]) in (0, 1)
        run = json.loads(capsys.readouterr().out)
        assert run["controller"] == "pd" and run["settings"] == {"controller": "pd", **data["settings"]}
        np.testing.assert_allclose(run["parameters"]["K"], data["settings"]["K"], rtol=1e-12)


def test_tune_refuses_a_folder_of_test_tasks_in_one_line(tmp_path, capsys):
    assert main(["tasks", "two_link", "--n", "2", "--split", "test", "--seed", "0", "--out",
                 str(tmp_path / "test")]) == 0
    capsys.readouterr()
    out = tmp_path / "pd.toml"
    code = main(["tune", "pd", "two_link", "--trials", "2", "--tasks", str(tmp_path / "test"), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "two_link-test-s0-000 is a test-split task" in err and "tune on train tasks only" in err
    assert not out.exists()


@pytest.mark.parametrize("argv,message", [
    (["tune", "computed-torque", "two_link", "--trials", "2", "--out", "x.toml"], "no search space"),
    (["tune", "pd", "two_link", "--trials", "2", "--tasks", "tasks", "--out", "x.toml"], "not a folder of task files"),
    (["tune", "pd", "two_link", "--trials", "2", "--tasks", "tasks", "--n", "2", "--out", "x.toml"], "not both"),
    (["tune", "pd", "two_link", "--trials", "2", "--duration", "1", "--out", "x.toml"], "not judged"),
    (["tune", "pd", "two_link", "--trials", "2", "--out", "no/such/dir/x.toml"], "does not exist"),
    (["tune", "pd", "two_link", "--trials", "2", "--out", "x.json"], "should end in .toml"),
    (["tune", "pd", "two_link", "--trials", "0", "--out", "x.toml"], "--trials"),
    (["tune", "pd", "two_link", "--trials", "2", "--split", "test", "--out", "x.toml"], "tune on train tasks only"),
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


def test_every_factor_names_a_field_of_the_resolved_settings(two_link):
    """A factor's option is a key of the settings' to_dict() (what `nf-pin config --toml` prints), a nested table's
    field as table.field; the preset tune writes from it resolves to the tuned values, field by field."""
    for name, space in SEARCH_SPACES.items():
        given = resolve(name, two_link).to_dict()
        for f in space:
            *tables, key = f.path
            where = given
            for t in tables:
                where = where[t]
            from_model = controller_spec(name).gains == "model" and key in ("K", "rates")  # filled in when built
            assert key in where or from_model or (not tables and key in baseline_option_names(name)), (name, f.option)
            assert not isinstance(f, Switch) or isinstance(where[key], dict), (name, f.option)  # a switch: a table
            assert not isinstance(f, Choice) or where[key] == f.choices[0], (name, f.option)  # a choice: its default
    space = search_space("nf")
    assert [f.option for f in space] == ["K", "r", "rate_scale", "composite.kappa", "sigma", "gamma", "composite"]
    defaults = resolved_defaults("nf", two_link, space)
    k_rule = nf_gain_rule(two_link).K.tolist()  # nf: its rule, not the paper's (100, 80)
    assert defaults == {"K": k_rule, "r": [36.0, 36.0], "rate_scale": 0.1, "composite.kappa": 135.0,
                        "sigma": 1e-6, "gamma": True, "composite": True}
    defaults = {**defaults, "K": [100.0, 80.0]}
    settings = settings_for({"K": 2.0, "rate_scale": 0.5, "composite.kappa": 0.25, "gamma": False}, defaults)
    assert settings == {"K": [200.0, 160.0], "rate_scale": 0.05, "composite": {"kappa": 33.75}, "gamma": False}
    assert settings_for({"composite": False, "composite.kappa": 2.0}, defaults) == {"composite": False}
    assert "gamma" not in settings_for({"gamma": True}, defaults)  # on: the resolved term as it is
    text = preset_text("nf", settings)
    assert "gamma = false\n" in text and "[settings.composite]\nkappa = 33.75\n" in text
    resolved = resolve("nf", two_link, preset=tomllib.loads(text)["settings"])
    assert resolved.law.K == (200.0, 160.0) and resolved.law.rate_scale == 0.05 and resolved.gamma is None
    assert resolved.composite is not None and resolved.composite.kappa == 33.75 and resolved.composite.lam == 100.0
    assert resolve("nf", two_link).gamma is not None
    # one law on every arm: the terms are on, and searched, off the paper's arm too
    assert set(resolved_defaults("nf", Arm.load("ur5"), space)) == {f.option for f in space}


def test_a_choice_lands_in_its_table_and_resolves(two_link):
    """``nf-identified``'s ``identify.fit_target`` choice: its default is the resolved value (trial 0's), a trial's
    value is written in its table of the preset (``[settings.identify]``), and the preset resolves to it."""
    space = search_space("nf-identified")
    choice = next(f for f in space if isinstance(f, Choice))
    assert choice.option == "identify.fit_target" and choice.choices == ("forward", "inverse")
    defaults = resolved_defaults("nf-identified", two_link, space)
    assert defaults["identify.fit_target"] == "forward" == resolve("nf-identified", two_link).identify.fit_target
    settings = settings_for({"rate_scale": 2.0, "identify.fit_target": "inverse"}, defaults)
    assert settings == {"rate_scale": 2.0 * defaults["rate_scale"], "identify": {"fit_target": "inverse"}}
    text = preset_text("nf-identified", settings)
    assert '[settings.identify]\nfit_target = "inverse"\n' in text
    resolved = resolve("nf-identified", two_link, preset=tomllib.loads(text)["settings"])
    assert resolved.identify.fit_target == "inverse" and resolved.identify.fit == "local"  # the rest as resolved
    assert factor_text({"K": 1.5, "identify.fit_target": "inverse"}) == "K x1.5, identify.fit_target inverse"
    # a trial's factors multiply the gains of the controller with its choice: the inverse-fitted model's rule
    inverse = resolved_defaults("nf-identified", two_link, space, choices={"identify.fit_target": "inverse"})
    identify = {**PRESETS["nf-identified"].identify.to_dict(), "fit_target": "inverse"}
    assert inverse["identify.fit_target"] == "inverse"
    np.testing.assert_allclose(inverse["K"], model_gain_rule(nf_model(two_link, **identify), two_link).K, rtol=1e-12)
    assert not np.allclose(inverse["K"], defaults["K"])  # the forward-fitted model's rule differs


def test_the_docs_list_the_search_spaces():
    page = (REPO / "docs" / "tuning.md").read_text()
    assert markdown_table() in page, "docs/tuning.md's search-space table differs from SEARCH_SPACES"


@pytest.mark.slow
def test_a_study_on_dask_is_the_study_on_processes(tmp_path):
    """A real Dask LocalCluster (two workers): the same trials as on the process pool, and through the CLI's
    ``--scheduler`` the same preset."""
    from distributed import Client, LocalCluster  # dask is loaded by the test that needs a cluster

    tasks = _suite(Arm.load("two_link"), 2, 1, 3.0)  # the suite of the CLI's --n 2 --seed 1 --duration 3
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


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:the T-S model has no arm fingerprint")
def test_an_nf_preset_from_tune_runs_in_simulate_and_bench(tmp_path, capsys, two_link):
    """The NF acceptance run: `nf-pin tune nf two_link --trials 2 --split train --n 1 --duration 12`, then its preset
    in `nf-pin simulate two_link --preset` (the preset's controller) and as a league row `nf@nf` (40 s). 12 s: the
    last-10 s window leaves out the initial transient, which the CLI's 10 ms record would misjudge (5 s: 10 %)."""
    out = tmp_path / "nf.toml"
    assert main(["tune", "nf", "two_link", "--trials", "2", "--split", "train", "--n", "1", "--duration", "12",
                 "--out", str(out), "--json"]) == 0
    study = json.loads(capsys.readouterr().out)
    data = tomllib.loads(out.read_text())
    assert data["controller"] == "nf" and data["settings"] == study["best"]["settings"]
    assert {"K", "r", "rate_scale", "composite"} <= set(data["settings"])  # composite.kappa in its table
    assert main(["tasks", "two_link", "--split", "train", "--n", "1", "--seed", "0", "--duration", "12",
                 "--out", str(tmp_path / "train")]) == 0
    capsys.readouterr()
    task = next((tmp_path / "train").glob("*.toml"))
    assert main(["simulate", "two_link", "--task", str(task), "--preset", str(out), "--json"]) in (0, 1)
    run = json.loads(capsys.readouterr().out)
    assert run["controller"] == "nf"
    c_run, c_preset = run["settings"]["composite"], data["settings"]["composite"]
    if c_preset is False:  # the best trial switched the term off: so does the run
        assert c_run is False
    else:
        assert c_run["kappa"] == pytest.approx(c_preset["kappa"], rel=1e-12)
    np.testing.assert_allclose(run["settings"]["K"], data["settings"]["K"], rtol=1e-12)
    # the preset's train task run by simulate scores the best trial's error (within the CLI's 10 ms record)
    assert max(run["rms_last10"]) == pytest.approx(study["best"]["errors"][0], rel=2e-2)
    assert main(["bench", "two_link", "--split", "test", "--n", "1", "--duration", "5", "--controllers", "nf",
                 "--preset", str(out), "--out", str(tmp_path / "l"), "--json", "--quiet"]) in (0, 1)
    league = json.loads(capsys.readouterr().out)
    assert [c["controller"] for c in league["controllers"]] == ["nf", "nf@nf"]
    assert all(r["status"] != "failed" for r in league["runs"]), league["runs"]
