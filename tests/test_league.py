"""The league (`nf-pin bench`): files and row counts, numbers equal to direct simulate() calls, resume,
the per-controller summary, the JSON, Dask."""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import nf_pin.controllers.resolve as resolve_module
from nf_pin import Arm
from nf_pin.cli import bench
from nf_pin.cli.main import main
from nf_pin.controllers.registry import CONTROLLERS as REGISTRY
from nf_pin.controllers.resolve import load_preset_file, resolve
from nf_pin.league import (
    DEFAULT_CONTROLLERS,
    INFORMATION,
    SHIPPED_PRESETS,
    LeagueSpec,
    league_preset,
    run_error,
    run_league,
    summarise,
    write_league,
)
from nf_pin.league.league import SHIPPED_PRESETS_DIR, LeaguePreset, _effort_ratio_after1
from nf_pin.league.outputs import league_markdown
from nf_pin.reproduce import DEFAULT_CONTROLLERS as REPRODUCE_CONTROLLERS
from nf_pin.runner import SerialExecutor, make_controller, run_job
from nf_pin.simulation import paper_scenario, simulate, tracking_metrics
from nf_pin.tasks import SuiteOptions, load_task, make_suite

REPO = Path(__file__).resolve().parents[1]
CONTROLLERS = ("pd", "slotine-li")


def _direct(two_link, task, controller: str, duration: float):
    """The run as a user writes it by hand: the task's scenario, the controller on the nominal arm, simulate()."""
    scenario = task.scenario(two_link, duration=duration)
    ctrl = make_controller(controller, two_link, scenario=scenario)
    scenario, keywords = task.plant_settings().apply(scenario)
    result = simulate(scenario, ctrl, dt=1e-3, **keywords)
    return tracking_metrics(result, effort_limits=scenario.plant.effort_limits)


@pytest.mark.slow
def test_bench_writes_the_three_files_with_the_numbers_of_direct_runs(tmp_path, capsys, two_link):
    out = tmp_path / "league"
    argv = ["bench", "two_link", "--split", "test", "--n", "2", "--seed", "4", "--controllers", *CONTROLLERS,
            "--duration", "2.5", "--out", str(out), "--json", "--quiet"]
    code = main(argv)
    data = json.loads(capsys.readouterr().out)
    assert code == 0
    for name in ("league.md", "league.csv", "league.png"):
        assert (out / name).stat().st_size > 0
    assert (out / "league.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(out / "league.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * len(CONTROLLERS)
    assert len(data["runs"]) == 4 and [c["controller"] for c in data["controllers"]] == list(CONTROLLERS)
    tasks = make_suite(two_link, "test", 2, 4, options=SuiteOptions(duration=2.5))
    for row in rows:
        task = next(t for t in tasks if t.name == row["task"])
        m = _direct(two_link, task, row["controller"], 2.5)
        assert json.loads(row["rms_last10"]) == m.rms_last10
        assert row["tracking"] == m.status
        expected = max(m.rms_last10) if m.status != "failed to track" else math.inf
        assert float(row["error"]) == expected
        assert row["information"] == INFORMATION[row["controller"]]
    md = (out / "league.md").read_text()
    assert all(f"| {c} |" in md for c in CONTROLLERS)
    # resumable: the same command computes nothing again and writes the same table
    before = (out / "league.csv").read_bytes()
    assert main(argv) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["computed"] == 0 and again["reused"] == 4
    assert (out / "league.csv").read_bytes() == before
    # the suite nf-pin tasks writes (with the runs' duration) is the suite bench draws: its files are this
    # league, nothing to run
    assert main(["tasks", "two_link", "--split", "test", "--n", "2", "--seed", "4", "--duration", "2.5",
                 "--out", str(tmp_path / "s")]) == 0
    capsys.readouterr()
    files = ["bench", "two_link", "--tasks", str(tmp_path / "s"), "--controllers", *CONTROLLERS, "--duration", "2.5",
             "--out", str(out), "--json", "--quiet"]
    assert main(files) == 0
    assert json.loads(capsys.readouterr().out)["computed"] == 0


def test_a_league_resumes_the_runs_it_has_not_done(tmp_path, two_link):
    tasks = tuple(make_suite(two_link, "train", 2, 0))
    first = LeagueSpec(arm="two_link", tasks=tasks[:1], controllers=("pd",), n=2, duration=0.5)
    spec = LeagueSpec(arm="two_link", tasks=tasks, controllers=("pd",), n=2, duration=0.5)
    run_league(first, tmp_path / "l", executor=SerialExecutor(), progress=False)
    with pytest.raises(Exception, match="different spec"):  # another league in the folder: refused
        run_league(spec, tmp_path / "l", executor=SerialExecutor(), progress=False)
    res = run_league(spec, tmp_path / "l", executor=SerialExecutor(), progress=False, force=True, write=write_league)
    assert res.reused == 1 and res.computed == 1 and len(res.runs) == 2
    assert {f.name for f in res.files} >= {"league.md", "league.csv", "league.png"}


def test_a_divergence_stored_before_the_second_run_at_a_smaller_step_is_computed_again(tmp_path, two_link):
    """A ``diverged`` part without ``dt_run`` predates RunOptions.refine: not done (the loop may track at dt / 4);
    an ``ok`` part without it is (a run that did not diverge is the same with any refine)."""
    tasks = tuple(make_suite(two_link, "train", 2, 0))
    spec = LeagueSpec(arm="two_link", tasks=tasks, controllers=("pd",), n=2, duration=0.5)
    first = run_league(spec, tmp_path / "l", executor=SerialExecutor(), progress=False)
    assert first.computed == 2 and all(r["dt_run"] == 1e-3 and r["refinement"] == "" for r in first.runs)
    parts = sorted((tmp_path / "l" / "parts").glob("*.parquet"))
    for path, status in zip(parts, ("diverged", "ok")):  # as an older nf-pin wrote them
        t = pq.read_table(path).drop_columns(["dt_run", "refinement"])
        t = t.set_column(t.column_names.index("status"), "status", pa.array([status]))
        pq.write_table(t, path)
    again = run_league(spec, tmp_path / "l", executor=SerialExecutor(), progress=False)
    assert again.reused == 1 and again.computed == 1


def _row(task, controller, status="ok", tracking="tracking", rms=(0.1, 0.2), steps=1000, wall=0.02):
    return {"scenario": task, "controller": controller, "status": status, "tracking": tracking,
            "rms_last10": list(rms), "steps": steps, "sim_wall_s": wall}


def test_summary_counts_runs_that_did_not_track_as_infinite():
    rows = [_row("a", "pd", rms=(0.3, 0.1)), _row("b", "pd", tracking="failed to track", rms=(2.0, 1.0)),
            _row("c", "pd", rms=(0.5, 0.4)), _row("d", "pd", status="diverged", tracking="diverged"),
            _row("a", "nf", rms=(0.01, 0.02)), _row("b", "nf", rms=(0.05, 0.01)),
            _row("c", "nf", status="diverged", tracking="diverged"), _row("d", "nf", status="failed", tracking=None,
                                                                          rms=())]
    assert run_error(rows[0]) == 0.3 and math.isinf(run_error(rows[1])) and math.isinf(run_error(rows[3]))
    pd, nf = summarise(rows, ("pd", "nf"), ["a", "b", "c", "d"])
    assert pd["tracking_fraction"] == 0.5 and pd["diverged_fraction"] == 0.25 and pd["beats_pd_fraction"] is None
    # pd's errors sorted: 0.3, 0.5, inf, inf -> median between 0.5 and inf
    assert math.isinf(pd["median"]) and math.isinf(pd["p90"]) and math.isinf(pd["worst"])
    assert nf["tracking_fraction"] == 0.5 and nf["diverged_fraction"] == 0.25 and nf["failed_fraction"] == 0.25
    # nf beats pd on a (0.02 < 0.3) and b (0.05 < inf), not on c (inf vs 0.5) nor d (inf vs inf)
    assert nf["beats_pd_fraction"] == 0.5
    assert nf["us_per_step"] == pytest.approx(20.0)
    assert nf["information"] == "nominal" and pd["information"] == "data"
    finite = summarise([_row(t, "pd", rms=(v, 0.0)) for t, v in zip("abcde", (1.0, 2.0, 3.0, 4.0, 5.0))],
                       ("pd",), list("abcde"))[0]
    assert finite["median"] == pytest.approx(float(np.median([1, 2, 3, 4, 5])))
    assert finite["p90"] == pytest.approx(float(np.percentile([1, 2, 3, 4, 5], 90)))
    assert finite["worst"] == 5.0


def test_information_names_only_the_three_levels():
    assert set(INFORMATION.values()) == {"data", "nominal", "exact"}
    assert INFORMATION["computed-torque"] == "exact" and INFORMATION["nf"] == "nominal"
    assert set(INFORMATION) == set(REGISTRY)  # every registry controller says what it knows, and only they
    assert INFORMATION["slotine-li-composite"] == INFORMATION["slotine-li"] == "nominal"


def test_composite_slotine_li_runs_by_default_in_the_league_and_reproduce():
    assert "slotine-li-composite" in DEFAULT_CONTROLLERS and "nf-paper" not in DEFAULT_CONTROLLERS
    assert "slotine-li-composite" in REPRODUCE_CONTROLLERS and set(REPRODUCE_CONTROLLERS) == set(REGISTRY)


@pytest.mark.parametrize("argv, words", [
    (["--preset", "no-such-preset.toml", "--split", "test", "--n", "1"], "cannot read preset file no-such-preset"),
    (["--task", "fig2.toml", "--plant-effects"], "--plant-effects is for a drawn suite"),
    (["--n", "1"], "one source of tasks"),
    (["--split", "test"], "--split needs --n"),
    (["--tasks", "no-such-folder"], "not a folder"),
])
def test_bad_bench_arguments_are_one_line(tmp_path, capsys, argv, words):
    code = main(["bench", "two_link", *argv, "--controllers", "pd", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_bench_runs_on_a_dask_scheduler(tmp_path, capsys, two_link):
    from distributed import LocalCluster  # a real scheduler and worker process

    held_back = REPO / "tests" / "data" / "tasks" / "slow-heavy.toml"  # every table: noise, friction, saturation, steps
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        code = main(["bench", "two_link", "--task", str(held_back), "fig3.toml", "--controllers", "pd",
                     "--duration", "1", "--out", str(tmp_path / "d"), "--scheduler", cluster.scheduler_address,
                     "--json", "--quiet"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and len(data["runs"]) == 2
    for run in data["runs"]:
        task = load_task(held_back if run["task"] == "slow-heavy" else f"{run['task']}.toml")
        m = _direct(two_link, task, "pd", 1.0)
        assert run["rms_last10"] == m.rms_last10


@pytest.mark.slow
def test_reproduce_runs_task_files_and_adds_a_league_to_the_reports(tmp_path, capsys, two_link):
    out = tmp_path / "r"
    code = main(["reproduce", "--task", "fig3.toml", "--controllers", "pd", "slotine-li", "--duration", "2.5",
                 "--no-animation", "--bench", "2", "--out", str(out), "--quiet", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0
    runs = {m["controller"]: m for m in data["metrics"]}
    assert {m["scenario"] for m in data["metrics"]} == {"fig3"}
    assert runs["pd"]["rms_last10"] == _direct(two_link, load_task("fig3"), "pd", 2.5).rms_last10
    md = (out / "report.md").read_text()
    assert "## League on two_link: 2 controllers x 2 tasks" in md and "| slotine-li | nominal |" in md
    assert md.count('id="league"') == 0 and (out / "report.html").read_text().count('id="league"') == 1
    with open(out / "league.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    task = make_suite(two_link, "test", 2, 0)[0]
    row = next(r for r in rows if r["task"] == task.name and r["controller"] == "slotine-li")
    assert json.loads(row["rms_last10"]) == _direct(two_link, task, "slotine-li", 2.5).rms_last10
    assert not any(p.name.startswith(".league") for p in out.iterdir())


@pytest.mark.parametrize("text, words", [
    ('controller = "pd"\n[settings]\nKk = 1.0\n', "unknown setting 'Kk'"),
    ('controller = "nf"\n[settings]\nsigmaa = 1e-6\n', "unknown setting 'sigmaa'"),
    ('controller = "nf"\n[settings.composite]\nkapa = 1.0\n', "unknown setting composite.kapa"),
    ('controller = "nf"\n[settings]\nsigma = -1.0\n', "sigma"),
    ('controller = "pdd"\n[settings]\n', "unknown controller 'pdd'"),
    ('controler = "pd"\n', "unknown key 'controler'"),
])
def test_a_bad_preset_is_one_line_before_any_run(tmp_path, capsys, text, words):
    preset = tmp_path / "p.toml"
    preset.write_text(text)
    code = main(["bench", "two_link", "--split", "test", "--n", "1", "--controllers", "pd", "--preset", str(preset),
                 "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and words in err and str(preset) in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_a_preset_is_a_row_beside_the_defaults_with_its_settings(tmp_path, two_link):
    preset = tmp_path / "pd-tuned.toml"
    preset.write_text('controller = "pd"\n[settings]\nK = [150.0, 120.0]\nr = [10.0, 10.0]\n')
    tasks = tuple(make_suite(two_link, "test", 1, 0))
    spec = LeagueSpec(arm="two_link", tasks=tasks, controllers=("pd",), n=2, duration=1.5,
                      presets=(league_preset(preset),))
    res = run_league(spec, tmp_path / "l", executor=SerialExecutor(), progress=False)
    assert [c["controller"] for c in res.controllers] == ["pd", "pd@pd-tuned"]
    runs = {r["controller"]: r for r in res.runs}
    scenario = tasks[0].scenario(two_link, duration=1.5)
    tuned = make_controller("pd", two_link, scenario=scenario, K=[150.0, 120.0], r=[10.0, 10.0])
    m = tracking_metrics(simulate(scenario, tuned, dt=1e-3))
    assert runs["pd@pd-tuned"]["rms_last10"] == m.rms_last10 != runs["pd"]["rms_last10"]


def test_a_preset_row_runs_as_simulate_preset_runs_it(tmp_path, capsys, two_link):
    """bench --preset and simulate --preset read the file with the one reader and hand its [settings] to the one
    resolver: the league's preset row is the run `nf-pin simulate --task T --preset P` makes."""
    preset = tmp_path / "pd-stiff.toml"
    preset.write_text('controller = "pd"\n[settings]\nK = [160.0, 90.0]\n')  # partial: r stays the gain rule's
    assert main(["tasks", "two_link", "--split", "test", "--n", "1", "--seed", "2", "--duration", "3",
                 "--out", str(tmp_path / "t")]) == 0
    capsys.readouterr()
    assert main(["bench", "two_link", "--tasks", str(tmp_path / "t"), "--controllers", "pd", "--preset", str(preset),
                 "--out", str(tmp_path / "l"), "--json", "--quiet", "--workers", "1"]) == 0
    league = json.loads(capsys.readouterr().out)
    assert [c["controller"] for c in league["controllers"]] == ["pd", "pd@pd-stiff"]
    runs = {r["controller"]: r for r in league["runs"]}
    task_file = next((tmp_path / "t").glob("*.toml"))
    task = load_task(task_file)
    scenario = task.scenario(two_link)  # simulate --preset's path: make_controller(..., preset=[settings])
    ctrl = make_controller("pd", two_link, scenario=scenario, preset=load_preset_file(preset).settings)
    scenario, keywords = task.plant_settings().apply(scenario)
    m = tracking_metrics(simulate(scenario, ctrl, dt=1e-3, **keywords))
    assert runs["pd@pd-stiff"]["rms_last10"] == m.rms_last10
    main(["simulate", "two_link", "--task", str(task_file), "--preset", str(preset), "--json"])
    cli = json.loads(capsys.readouterr().out)
    assert cli["settings"] == {"controller": "pd", "K": [160.0, 90.0], "r": [12.0, 12.0]}
    # the CLI judges its 10 ms record, the league every step: the same run within 1 %; the preset moves it by 30 %
    np.testing.assert_allclose(cli["rms_last10"], m.rms_last10, rtol=1e-2)
    assert abs(runs["pd"]["rms_last10"][0] / m.rms_last10[0] - 1) > 0.2


def test_nf_presets_are_rows_whose_model_follows_their_identify_table(tmp_path, two_link):
    """An NF preset is a row like any other: its runs carry the preset's settings, and its T-S model is identified
    with the resolved identify table (shared with the default row when the preset leaves it alone)."""
    law = tmp_path / "nf-slow.toml"
    law.write_text('controller = "nf"\n[settings]\nrate_scale = 0.05\n[settings.composite]\nkappa = 60.0\n')
    ident = tmp_path / "nf-k6.toml"
    ident.write_text('controller = "nf"\n[settings.identify]\nkappa = 6.0\n')
    spec = LeagueSpec(arm="two_link", tasks=tuple(make_suite(two_link, "test", 1, 0)), controllers=("nf",), n=2,
                      presets=(league_preset(law), league_preset(ident)))
    assert spec.rows == ("nf", "nf@nf-slow", "nf@nf-k6")
    points = {p.controller: p for p in spec.points()}
    # over nf's own default, as simulate --preset and the tuner read the file: no shipped preset under it
    assert points["nf@nf-slow"].job.options == {"preset": {"rate_scale": 0.05, "composite": {"kappa": 60.0}}}
    assert points["nf@nf-slow"].job.controller == "nf" and points["nf"].job.options == {}
    assert points["nf"].identification == resolve("nf", two_link).identify.to_dict()
    assert points["nf@nf-slow"].model_key == points["nf"].model_key
    assert points["nf@nf-k6"].identification["kappa"] == 6.0 != points["nf"].identification["kappa"]
    assert points["nf@nf-k6"].model_key != points["nf"].model_key
    built = resolve("nf", two_link, preset=points["nf@nf-slow"].job.options["preset"])
    assert built.law.rate_scale == 0.05 and built.composite is not None and built.composite.kappa == 60.0
    assert built.law.K == resolve("nf", two_link, preset={}).law.K != resolve("nf", two_link).law.K


def test_an_empty_nf_preset_row_is_the_generic_default_not_the_shipped_preset(tmp_path, two_link):
    """On an arm with a shipped nf preset (two_link), a preset file that sets nothing is the rule's default, as
    ``nf-pin config --preset`` prints it: its runs differ from the default row's (which is the shipped preset),
    so the two rows have different keys (the same key would keep one of them only)."""
    empty = tmp_path / "generic.toml"
    empty.write_text('controller = "nf"\n')
    spec = LeagueSpec(arm="two_link", tasks=tuple(make_suite(two_link, "test", 1, 0)), controllers=("nf",), n=1,
                      presets=(league_preset(empty),))
    points = {p.controller: p for p in spec.points()}
    assert points["nf@generic"].job.options == {"preset": {}}
    assert points["nf@generic"].point_id != points["nf"].point_id
    generic = resolve("nf", two_link, preset=points["nf@generic"].job.options["preset"])
    default = resolve("nf", two_link)
    assert "nf-two_link" in str(default.to_dict().get("source")) and generic.to_dict().get("source") is None
    assert list(generic.law.K) != list(default.law.K)


def test_a_drawn_suite_is_drawn_for_the_runs_duration(two_link):
    """bench --split --duration T draws the suite `nf-pin tasks --duration T` writes: every disturbance step starts
    inside the run (drawn for 50 s, most would start after a 20 s run ends)."""
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["two_link", "--split", "test", "--n", "6", "--seed", "1", "--duration", "20",
                              "--out", "x"])
    tasks = bench._tasks(args, two_link)
    assert tasks == make_suite(two_link, "test", 6, 1, options=SuiteOptions(duration=20.0))
    steps = [d for t in tasks for d in t.plant.disturbance]
    assert steps and all(d.onset < 20.0 for d in steps) and all(t.duration == 20.0 for t in tasks)
    default = bench._tasks(parser.parse_args(["two_link", "--split", "test", "--n", "6", "--seed", "1", "--out", "x"]),
                           two_link)
    assert default == make_suite(two_link, "test", 6, 1) and all(t.duration == 50.0 for t in default)


@pytest.mark.slow  # loads every shipped preset's arm (11 s)
def test_the_shipped_presets_were_tuned_with_one_budget_and_resolve_on_their_arm():
    """nf_pin/presets/CONTROLLER-ARM.toml: each says the command that made it, the same budget for every one, and
    its settings resolve on its arm; bench takes a shipped preset by name."""
    files = sorted(SHIPPED_PRESETS_DIR.glob("*.toml"))
    names = {f.stem for f in files}
    assert {f"{c}-two_link" for c in ("pd", "slotine-li", "slotine-li-composite", "rbf-nn", "dnn", "nf")} <= names
    budgets = set()
    for f in files:
        text = f.read_text()
        command = re.search(r"^# command: (nf-pin tune .*)$", text, re.M)
        assert command, f
        words = command.group(1).split()
        controller, arm = words[2], words[3]
        assert f.stem == f"{controller}-{arm}" and words[words.index("--out") + 1] == f"nf_pin/presets/{f.name}"
        flags = words[4:]
        for option in ("--out", "--workers", "--scheduler"):  # where it ran and wrote, not the budget
            if option in flags:
                i = flags.index(option)
                flags = flags[:i] + flags[i + 2:]
        budgets.add(" ".join(flags))
        preset = league_preset(f.stem)
        assert preset.controller == controller and preset.label == f"{controller}@{f.stem}"
        assert Path(preset.source) == f
        resolve(controller, Arm.load(arm), preset=preset.settings)  # every field a setting of the controller
    assert len(budgets) == 1, budgets
    assert set(SHIPPED_PRESETS) == names


def test_a_controllers_preset_rows_stand_beside_its_default_row(tmp_path, two_link):
    """Default and tuned rows side by side: in the spec's rows (JSON, CSV, CLI) and in league.md, where each group is
    ranked by its best row."""
    for name, text in (("sl-x", 'controller = "slotine-li"\n'), ("pd-y", 'controller = "pd"\n'),
                       ("dnn-z", 'controller = "dnn"\n')):
        (tmp_path / f"{name}.toml").write_text(text)
    spec = LeagueSpec(arm="two_link", tasks=tuple(make_suite(two_link, "test", 1, 0)), controllers=("pd", "slotine-li"),
                      n=2, presets=tuple(league_preset(tmp_path / f"{n}.toml") for n in ("sl-x", "pd-y", "dnn-z")))
    assert spec.rows == ("pd", "pd@pd-y", "slotine-li", "slotine-li@sl-x", "dnn@dnn-z")
    rows = [_row("a", "pd", rms=(0.3, 0.1)), _row("a", "pd@pd-y", rms=(0.01, 0.0)),
            _row("a", "slotine-li", rms=(0.02, 0.01)), _row("a", "slotine-li@sl-x", rms=(0.05, 0.0)),
            _row("a", "dnn@dnn-z", rms=(0.015, 0.0))]
    result = SimpleNamespace(controllers=summarise(rows, spec.rows, ["a"]), runs=[], pending=0, total=5)
    md = league_markdown(SimpleNamespace(arm="two_link", rows=spec.rows, tasks=("a",), duration=1.0, dt=1e-3), result)
    order = [line.split("|")[1].strip() for line in md.splitlines()
             if line.startswith("| ") and not line.startswith("| controller")]
    # pd's group (best 0.01) first, then dnn's (0.015), then slotine-li's (0.02): each default before its preset
    assert order == ["pd", "pd@pd-y", "dnn@dnn-z", "slotine-li", "slotine-li@sl-x"]


def test_the_effort_ratio_after_the_transient_is_the_torque_over_t_ge_1s_per_urdf_effort():
    arm = Arm.load("ur5")
    sc = paper_scenario("fig3", arm, duration=2.0)  # the disturbance from 3 s is outside: the t = 0 spike dominates
    res = simulate(sc, make_controller("pd", arm))
    m = tracking_metrics(res)
    after = res.t >= 1.0
    expected = float(np.max(np.max(np.abs(res.tau[after]), axis=0) / arm.effort_limits))
    whole = float(np.max(np.max(np.abs(res.tau), axis=0) / arm.effort_limits))
    assert _effort_ratio_after1(m) == pytest.approx(expected, rel=1e-12)
    assert max(m.effort_ratio) == pytest.approx(whole, rel=1e-12)
    assert expected < 0.5 * whole  # the initial transient's peak is not what the arm asks after it
    short = tracking_metrics(simulate(paper_scenario("fig2", arm, duration=0.5), make_controller("pd", arm)))
    assert _effort_ratio_after1(short) is None  # no sample after 1 s: unknown, not 0


def test_the_league_store_keeps_the_effort_ratio_after_the_transient(tmp_path, two_link):
    """The store's column (not dropped by its schema) equals the run's torque over t >= 1 s per URDF effort."""
    tasks = tuple(make_suite(two_link, "train", 1, 0))
    spec = LeagueSpec(arm="two_link", tasks=tasks, controllers=("pd",), n=1, duration=2.0)
    res = run_league(spec, tmp_path / "l", executor=SerialExecutor(), progress=False)
    (row,) = pq.read_table(res.out / "results.parquet").to_pylist()
    m = tracking_metrics(run_job(spec.points()[0].job).result)
    expected = max(a / e for a, e in zip(m.tau_peak_after1, two_link.effort_limits))
    assert row["effort_ratio_after1_max"] == pytest.approx(expected, rel=1e-9)
    assert row["effort_ratio_after1_max"] < row["effort_ratio_max"]


def test_a_runs_key_follows_the_settings_it_resolves_to_not_the_options_spelling(two_link, monkeypatch):
    """A league run's key holds its row's resolved settings: when a default under an unchanged row changes (the
    gain rule, a shipped preset), the run gets a new key and is redone, not reused from the store; a preset row
    whose settings equal the default's is still its own run."""
    tasks = tuple(make_suite(two_link, "test", 1, 0))
    spec = LeagueSpec(arm="two_link", tasks=tasks, controllers=("pd", "slotine-li"), n=1)
    before = {p.controller: p.point_id for p in spec.points()}
    assert before == {p.controller: p.point_id for p in spec.points()}  # deterministic
    rule = resolve_module.gain_rule

    def stiffer(arm, **kw):
        r = rule(arm, **kw)
        return type(r)(**{**r.__dict__, "K": 2.0 * r.K})

    monkeypatch.setattr(resolve_module, "gain_rule", stiffer)
    after = {p.controller: p.point_id for p in spec.points()}
    assert after["pd"] != before["pd"] and after["slotine-li"] != before["slotine-li"]
    monkeypatch.undo()
    same = dict(resolve("pd", two_link).to_dict())
    same.pop("controller")
    preset = LeaguePreset(label="pd@same", controller="pd", settings=same, source="same.toml")
    spec2 = LeagueSpec(arm="two_link", tasks=tasks, controllers=("pd",), n=1, presets=(preset,))
    ids = {p.controller: p.point_id for p in spec2.points()}
    assert ids["pd"] == before["pd"] and ids["pd@same"] != ids["pd"]
