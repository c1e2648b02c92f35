"""experiments/leagues.py: the criteria on hand-made leagues whose answers are known, the report's exit
status, and (slow) tune -> judge -> report end to end on the two-link arm at small size."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO

SCRIPT = REPO / "experiments" / "leagues.py"
INF = math.inf


def _load():
    spec = importlib.util.spec_from_file_location("leagues", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("leagues", module)  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


leagues = _load()


def _run(task: str, controller: str, value) -> dict:
    """A run of `nf-pin bench --json`: ``value`` the max-joint RMS (joint 2 at half of it), or "diverged" /
    "lost" (bounded, failed to track), or a per-joint list."""
    if value == "diverged":
        return {"task": task, "controller": controller, "status": "diverged", "tracking": None, "error": None,
                "rms_last10": None, "us_per_step": None, "message": "diverged at t = 3 s"}
    rms = list(value) if isinstance(value, (list, tuple)) else [1.0 if value == "lost" else value,
                                                                 (1.0 if value == "lost" else value) / 2]
    tracking = "failed to track" if value == "lost" else "tracking"
    return {"task": task, "controller": controller, "status": "ok", "tracking": tracking,
            "error": None if value == "lost" else max(rms), "rms_last10": rms, "us_per_step": 5.0, "message": ""}


ARM = "two_link"
SL, SLC = "slotine-li@slotine-li-two_link", "slotine-li-composite@slotine-li-composite-two_link"
SPLIT = [f"two_link-test-s1-{i:03d}" for i in range(20)]
PAPER = ["fig2", "fig3", "fig4"]


def _passing() -> dict:
    """A league that meets every criterion: {(task, row): value}."""
    values = {}
    for i, t in enumerate(SPLIT + PAPER):
        paper = t in PAPER
        values[(t, "nf")] = [5e-4, 2e-4] if paper else 0.01 * (1 + i / 20)
        values[(t, "pd")] = 0.1
        values[(t, SL)] = [1e-3, 1e-3] if paper else 0.02
        values[(t, SLC)] = 0.03
        values[(t, "nf-identified")] = 0.05 if i else 0.2  # loses to PD on one task of 23: 95.7 %
        values[(t, "rbf-nn")] = [2e-3, 2e-3] if paper else 0.08
        values[(t, "dnn")] = 0.001  # the default row, better than nf-identified ...
        values[(t, "dnn@dnn-two_link")] = 0.09  # ... but the tuned row is the one compared
    return values


def _runs(values: dict) -> list:
    return [_run(t, c, v) for (t, c), v in values.items()]


def _verdicts(values: dict, **kw) -> dict:
    return {c.name: c for c in leagues.criteria(ARM, _runs(values), min_tasks=kw.pop("min_tasks", 20), **kw)}


def _by_start(verdicts: dict, start: str):
    (c,) = [c for name, c in verdicts.items() if name.startswith(start)]
    return c


def test_a_league_meeting_every_criterion_passes_each_and_compares_the_tuned_rows():
    v = _verdicts(_passing())
    assert len(v) == 9 and all(c.passed for c in v.values()), {n: c.detail for n, c in v.items() if not c.passed}
    assert v["nf-identified knows no nominal arm"].numbers == {"consequent_prior": "none"}  # the paper's arm
    nfi = _by_start(v, "nf-identified beats PD")
    assert nfi.numbers["beats"] == 22 and nfi.numbers["tasks"] == 23
    rows = _by_start(v, "nf-identified median").numbers["rows"]
    assert rows == {"rbf-nn": "default", "dnn": "tuned"}
    # the league's quantiles (linear interpolation), held against numpy's
    nf = [0.01 * (1 + i / 20) for i in range(20)] + [5e-4] * 3
    med = _by_start(v, "nf median").numbers
    assert med["nf"] == pytest.approx(np.median(nf)) and med[SL] == pytest.approx(0.02)
    p90 = _by_start(v, "nf p90").numbers
    assert p90["nf"] == pytest.approx(np.percentile(nf, 90)) and p90["better"] == pytest.approx(0.02)


def test_nf_against_pd_is_judged_task_by_task():
    values = _passing()
    values[(SPLIT[3], "nf")] = 0.2  # above PD's 0.1
    values[(SPLIT[7], "nf")] = "diverged"
    values[(SPLIT[7], "pd")] = "diverged"  # inf vs inf: not beaten
    values[(SPLIT[9], "nf")] = 0.1  # equal to PD: not below
    values[(SPLIT[11], "pd")] = "lost"  # PD failed to track: any finite nf beats it
    v = _verdicts(values)
    beats = _by_start(v, "nf beats PD")
    assert not beats.passed and beats.numbers["not_beaten"] == [SPLIT[3], SPLIT[7], SPLIT[9]]
    assert "not below PD on 3 of 23 tasks" in beats.detail and f"{SPLIT[3]} (0.2 vs 0.1)" in beats.detail
    tracks = _by_start(v, "nf never diverges")
    assert not tracks.passed and tracks.numbers["diverged"] == [SPLIT[7]] and tracks.numbers["tracked"] == 22


def test_the_95_percent_rule_and_the_p90_factor_at_their_edges():
    values = _passing()
    values[(SPLIT[1], "nf-identified")] = 0.2  # 2 losses of 23: 91 % (1 loss: 95.7 %, passing above)
    assert not _by_start(_verdicts(values), "nf-identified beats PD").passed
    values = _passing()
    # nf's p90 just above twice the better Slotine-Li's (0.02): the nf errors of the top 10 % raised
    for t in SPLIT[14:]:
        values[(t, "nf")] = 0.0405
    crit = _by_start(_verdicts(values), "nf p90")
    assert crit.numbers["nf"] > 2 * 0.02 and not crit.passed
    for t in SPLIT[14:]:
        values[(t, "nf")] = 0.0395
    assert _by_start(_verdicts(values), "nf p90").passed


def test_missing_tuned_rows_small_splits_and_the_paper_tasks_fail_with_their_reason():
    values = {k: v for k, v in _passing().items() if k[1] != SLC}
    v = _verdicts(values)
    med = _by_start(v, "nf median")
    assert not med.passed and "no tuned row for slotine-li-composite" in med.detail
    assert not _by_start(v, "nf p90").passed
    assert not _by_start(_verdicts(_passing(), min_tasks=50), "complete league").passed
    short = _by_start(_verdicts(_passing(), expected_tasks=21), "complete league")  # a task of the split not run
    assert not short.passed and "20 test-split tasks of 21 written" in short.detail
    assert _by_start(_verdicts(_passing(), expected_tasks=20), "complete league").passed
    values = _passing()
    values[("fig3", "nf")] = [5e-4, 1.2e-3]  # joint 2 above 1e-3 rad and above Slotine-Li's 1e-3
    paper = _by_start(_verdicts(values), "paper tasks")
    assert not paper.passed and paper.numbers["failed"] == ["fig3"] and "above 0.001" in paper.detail
    assert f"not below {SL} (tuned)" in paper.detail
    # the paper's tasks are judged on the two-link arm only
    assert not any(c.name.startswith("paper") for c in leagues.criteria("ur5", _runs(_passing()), min_tasks=20))


BUDGET = "# trial budget: 20 trials (TPE, seed 0; trial 0 the defaults) x 8 train tasks (...), 20 s each"


def _presets(folder, budgets: dict) -> list:
    """Preset files as `nf-pin tune` heads them: {stem: budget line}."""
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for stem, line in budgets.items():
        files.append(folder / f"{stem}.toml")
        files[-1].write_text(f"# nf-pin tuned preset: ...\n{line}\ncontroller = \"{stem.rsplit('-', 1)[0]}\"\n")
    return files


def _write_league(out, values, *, n=20) -> None:
    (out / "bench").mkdir(parents=True)
    (out / "bench" / f"{ARM}.json").write_text(json.dumps({"controllers": [], "runs": _runs(values)}))
    presets = _presets(out / "presets", {"slotine-li-two_link": BUDGET, "slotine-li-composite-two_link": BUDGET})
    (out / "judge.json").write_text(json.dumps({"arms": {ARM: {"n": n, "seed": 1, "duration": 50.0,
                                                               "paper_tasks": PAPER, "commands": ["nf-pin bench"],
                                                               "presets": [str(p) for p in presets],
                                                               "wall_s": 1.0, "returncode": 0}}}))


def test_one_budget_is_read_from_the_presets_headers(tmp_path):
    rows = ["nf", SL, SLC]
    same = _presets(tmp_path / "a", {"slotine-li-two_link": BUDGET, "slotine-li-composite-two_link": BUDGET})
    assert leagues.one_budget(same, rows).passed
    other = _presets(tmp_path / "b", {"slotine-li-two_link": BUDGET,
                                      "slotine-li-composite-two_link": BUDGET.replace("20 trials", "40 trials")})
    crit = leagues.one_budget(other, rows)
    assert not crit.passed and "40 trials" in crit.detail
    assert not leagues.one_budget(same[:1], ["nf", SL]).passed  # the composite's tuned row missing


def test_every_shipped_presets_header_is_read_as_tune_writes_it():
    import re

    shipped = sorted((REPO / "nf_pin" / "presets").glob("*.toml"))
    assert len(shipped) > 30
    for path in shipped:
        head, text = leagues.preset_header(path), path.read_text()
        controller, arm = re.search(r'^# nf-pin tuned preset: (\S+) on (\S+)$', text, re.M).groups()
        assert head["command"].startswith(f"nf-pin tune {controller} {arm} --trials 20"), path.name
        assert f"--out nf_pin/presets/{path.name}" in head["command"]
        assert head["budget"] == leagues.preset_budget(path) and head["budget"].startswith("20 trials")
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", head["date"]), path.name
        best, defaults = re.search(r"^# objective: .*: (\S+) \(trial \d+\); defaults (\S+)$", text, re.M).groups()
        assert (head["best"], head["defaults"]) == (float(best), float(defaults)), path.name
        assert 0 < head["best"] <= head["defaults"], path.name  # trial 0 is the defaults: the best is no worse
    assert leagues.preset_header(REPO / "no-such.toml") == {}


def test_tune_records_a_preset_tuned_elsewhere_from_its_header_and_the_page_says_so(tmp_path):
    out = tmp_path / "lg"
    (out / "presets").mkdir(parents=True)
    shipped = REPO / "nf_pin" / "presets" / "slotine-li-z1.toml"
    (out / "presets" / shipped.name).write_text(shipped.read_text())
    assert leagues.main(["tune", "--arms", "z1", "--tune", "slotine-li", "--out", str(out)]) == 0  # nothing runs
    entry = json.loads((out / "tune.json").read_text())["runs"]["slotine-li-z1"]
    head = leagues.preset_header(shipped)
    assert entry["status"] == "kept" and entry["wall_s"] is None
    assert (entry["command"], entry["train_p90"], entry["train_p90_defaults"]) == (
        head["command"], head["best"], head["defaults"])
    _write_league(out, _passing())
    leagues.main(["report", "--out", str(out), "--min-tasks", "20", "--arms", ARM])
    text = (out / "report.md").read_text()
    assert f"| slotine-li-z1 | kept | {head['best']:.3g} / 100 | - | `{head['command']}` |" in text
    assert "1 of these presets were tuned before this record" in text
    # where this record's own tuning found no preset and one is shipped since, the shipped one is recorded
    log = json.loads((out / "tune.json").read_text())
    log["runs"]["slotine-li-z1"] = {**entry, "status": "untrusted", "train_p90": 100.0, "wall_s": 12.0}
    (out / "tune.json").write_text(json.dumps(log))
    assert leagues.main(["tune", "--arms", "z1", "--tune", "slotine-li", "--out", str(out)]) == 0
    again = json.loads((out / "tune.json").read_text())["runs"]["slotine-li-z1"]
    assert (again["status"], again["train_p90"], again["wall_s"]) == ("kept", head["best"], None)


def test_report_writes_the_page_and_its_exit_status_says_whether_every_criterion_holds(tmp_path, capsys):
    ok, bad = tmp_path / "ok", tmp_path / "bad"
    _write_league(ok, _passing())
    values = _passing()
    values[(SPLIT[5], "nf")] = 0.5
    _write_league(bad, values)
    page = tmp_path / "page.md"
    assert leagues.main(["report", "--out", str(ok), "--min-tasks", "20", "--docs", "--docs-path", str(page)]) == 0
    text = page.read_text()
    assert text == (ok / "report.md").read_text() and "every criterion met" in text and "**FAIL**" not in text
    assert "| nf | 23/23 | 0 | 100 % |" in text
    assert leagues.main(["report", "--out", str(bad), "--min-tasks", "20"]) == 1
    out = capsys.readouterr().out
    assert f"FAIL  nf beats PD on every task: not below PD on 1 of 23 tasks: {SPLIT[5]} (0.5 vs 0.1)" in out
    # the default size asks for 50 test tasks; an arm without a league fails
    assert leagues.main(["report", "--out", str(ok)]) == 1
    assert leagues.main(["report", "--out", str(ok), "--arms", ARM, "ur5", "--min-tasks", "20"]) == 1
    assert "no league output" in (ok / "report.md").read_text()


@pytest.mark.slow  # about a minute: a tiny tuning and a league of 5 tasks x 4 rows on the two-link arm
def test_tune_judge_report_end_to_end_and_resumable(tmp_path):
    out = tmp_path / "lg"

    def run(*args):
        return subprocess.run([sys.executable, str(SCRIPT), *args, "--out", str(out)], capture_output=True,
                              text=True, timeout=600, cwd=REPO)

    tune = ("tune", "--arms", ARM, "--tune", "slotine-li", "no-such-controller", "--trials", "2", "--n-train", "2",
            "--duration", "3")
    p = run(*tune)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "note: no-such-controller is not in the controller registry here: skipped" in p.stdout
    preset = out / "presets" / "slotine-li-two_link.toml"
    assert 'controller = "slotine-li"' in preset.read_text()
    record = json.loads((out / "tune.json").read_text())
    assert record["budget"] == {"trials": 2, "n_train": 2, "seed": 0, "duration": 3.0}
    assert record["runs"]["slotine-li-two_link"]["status"] == "written"
    assert run(*tune).stdout.count("exists: kept") == 1  # resumable
    other = run(*tune[:-1], "4")  # another budget into the same folder: refused
    assert other.returncode == 2 and "one budget for every controller" in other.stderr

    judge = ("judge", "--arms", ARM, "--controllers", "nf", "pd", "slotine-li", "--n", "2", "--duration", "3")
    p = run(*judge)
    assert p.returncode == 0, p.stdout + p.stderr
    data = json.loads((out / "bench" / f"{ARM}.json").read_text())
    tasks = sorted({r["task"] for r in data["runs"]})
    assert tasks == ["fig2", "fig3", "fig4", "two_link-test-s1-000", "two_link-test-s1-001"]
    assert {r["controller"] for r in data["runs"]} == {"nf", "pd", "slotine-li", "slotine-li@slotine-li-two_link"}
    assert data["computed"] == 20
    again = run(*judge)
    assert again.returncode == 0 and json.loads((out / "bench" / f"{ARM}.json").read_text())["computed"] == 0
    p = run("report", "--docs-path", str(tmp_path / "page.md"))
    assert p.returncode == 1  # 2 test tasks, not 50; nf-identified and the composite's tuned row absent
    text = (out / "report.md").read_text()
    assert "**Not the full-size run**" in text and "nf-pin bench two_link --tasks" in text
    assert "FAIL  complete league on >= 50 test tasks: 2 test-split tasks + 3 paper tasks x 4 rows" in p.stdout


def test_a_tasks_folder_is_reused_only_when_it_holds_this_split(tmp_path):
    folder = tmp_path / "tasks"
    assert not leagues.split_ready(folder, ARM, 2, 1, 50.0)  # new
    folder.mkdir()
    (folder / "fig2.toml").write_bytes(leagues.shipped_task_path("fig2").read_bytes())  # an interrupted start
    (folder / "mine.toml").write_text("# a user's file\n")
    assert not leagues.split_ready(folder, ARM, 2, 1, 50.0)
    assert sorted(p.name for p in folder.iterdir()) == ["mine.toml"]  # only the script's own copy went
    header = leagues.suite_header(ARM, 2, 1, 50.0)
    assert header == "# nf-pin tasks two_link --n 2 --split test --seed 1 --duration 50"
    for i in range(2):
        (folder / f"two_link-test-s1-{i:03d}.toml").write_text(header + "\n[task]\n")
    assert leagues.split_ready(folder, ARM, 2, 1, 50.0)
    with pytest.raises(SystemExit, match="holds another test split"):
        leagues.split_ready(folder, ARM, 2, 1, 20.0)  # another duration
    with pytest.raises(SystemExit, match="holds another test split"):
        leagues.split_ready(folder, ARM, 3, 1, 50.0)  # another size


def test_nf_identified_with_the_prior_is_judged_to_know_the_nominal_arm(monkeypatch):
    """Where nf-identified's identification takes the n-DOF design's consequent prior (a grey-box model, e.g. a
    preset asking for it), criterion 3's "no nominal arm anywhere" fails, whatever its errors."""
    runs = [_run(t, c, 0.01 if c != "pd" else 0.1) for t in ("a", "b") for c in ("nf", "nf-identified", "pd")]
    v = {c.name: c for c in leagues.criteria("ur5", runs, min_tasks=2)}
    assert v["nf-identified knows no nominal arm"].passed  # its default: the data alone
    monkeypatch.setattr(leagues, "nf_identified_prior", lambda arm: "nominal")
    v = {c.name: c for c in leagues.criteria("ur5", runs, min_tasks=2)}
    assert not v["nf-identified knows no nominal arm"].passed
    assert "grey-box" in v["nf-identified knows no nominal arm"].detail
    assert v["nf-identified beats PD on >= 95 % of the tasks"].passed


def test_confirm_reads_and_sets_the_composite_form_of_a_preset_and_orders_candidates_by_tracking_then_p90():
    import tomllib

    from nf_pin.controllers.presets import PRESETS

    shipped = (REPO / "nf_pin" / "presets" / "nf-ur5.toml").read_text(encoding="utf-8")
    before = tomllib.loads(shipped)
    law = PRESETS["nf"].composite.memory
    memory = before["settings"]["composite"].get("memory", law)
    assert leagues.composite_memory(shipped) == memory
    gradient = leagues.with_memory(shipped, 0.0)
    after = tomllib.loads(gradient)
    assert leagues.composite_memory(gradient) == 0.0
    # every other value and table is the preset's: only the memory differs
    after["settings"]["composite"].pop("memory")
    before["settings"]["composite"].pop("memory", None)
    assert after == before
    assert leagues.composite_memory(leagues.with_memory(gradient, 1.5)) == 1.5
    assert leagues.with_memory(leagues.with_memory(gradient, 1.5), 0.0) == gradient  # the value replaced, not added
    off = "controller = \"nf\"\n\n[settings]\ncomposite = false\n"
    assert leagues.composite_memory(off) is None
    assert leagues.composite_memory("controller = \"nf\"\n") == law  # the law's own form
    # a preset with the term off: on, in the gradient form, the table added before [arm]; nothing else changes
    off_preset = "controller = \"nf\"\n\n[settings]\nK = 1.0\ncomposite = false\n\n[arm]\njoints = 2\n"
    on = leagues.composite_on(off_preset)
    assert leagues.composite_memory(off_preset) is None and leagues.composite_memory(on) == 0.0
    parsed = tomllib.loads(on)
    assert parsed["settings"] == {"K": 1.0, "composite": {"memory": 0.0}} and parsed["arm"] == {"joints": 2}

    # the three forms: a preset's other two, its own left out; every value but the form is the preset's
    forms = {stem: (what, tomllib.loads(t)) for what, stem, t in leagues.composite_forms(gradient, "nf-ur5")}
    assert list(forms) == ["nf-ur5-composite-off", "nf-ur5-memory1.5"]
    off_form = forms["nf-ur5-composite-off"][1]
    assert off_form["settings"]["composite"] is False
    assert leagues.composite_memory(leagues.composite_off(gradient)) is None
    off_form["settings"].pop("composite")
    kept = tomllib.loads(gradient)
    kept["settings"].pop("composite")
    assert off_form == kept
    assert forms["nf-ur5-memory1.5"][0] == "composite.memory = 1.5 against composite.memory = 0"
    assert forms["nf-ur5-memory1.5"][1]["settings"]["composite"]["kappa"] == before["settings"]["composite"]["kappa"]
    assert [stem for _, stem, _ in leagues.composite_forms(off_preset, "p")] == ["p-memory0", "p-memory1.5"]
    assert [leagues.composite_memory(t) for *_, t in leagues.composite_forms(off_preset, "p")] == [0.0, 1.5]
    assert [stem for _, stem, _ in leagues.composite_forms(shipped, "s")] == (
        ["s-composite-off", "s-memory1.5"] if memory == 0 else ["s-composite-off", "s-memory0"])

    # the regressor-side gain switched, nothing else: Gamma = I where the preset whitens, and back
    what, stem, identity = leagues.gamma_flip(shipped, "nf-ur5")
    assert (what, stem) == ("Gamma = I against the whitened Gamma", "nf-ur5-gamma-identity")
    flipped = tomllib.loads(identity)
    assert flipped["settings"].pop("gamma") is False and flipped == tomllib.loads(shipped)
    what, stem, whiten = leagues.gamma_flip(identity, "x")
    assert (what, stem) == ("the whitened Gamma against Gamma = I", "x-gamma-whiten")
    assert tomllib.loads(whiten) == tomllib.loads(shipped)
    table = "controller = \"nf\"\n\n[settings]\nK = 1.0\n\n[settings.gamma]\neps = 0.01\n\n[arm]\njoints = 2\n"
    assert tomllib.loads(leagues.gamma_flip(table, "t")[2]) == {"controller": "nf", "settings": {
        "gamma": False, "K": 1.0}, "arm": {"joints": 2}}

    def s(tracking, p90, median):
        return {"tracking_fraction": tracking, "p90": p90, "median": median}
    ranked = sorted([s(0.98, 1e-4, 1e-5), s(1.0, 5e-3, 1e-3), s(1.0, 5e-4, 2e-3), s(1.0, 5e-4, 1e-4)],
                    key=leagues._score)
    assert ranked == [s(1.0, 5e-4, 1e-4), s(1.0, 5e-4, 2e-3), s(1.0, 5e-3, 1e-3), s(0.98, 1e-4, 1e-5)]


def test_a_baseline_whose_defaults_won_the_confirmation_is_compared_by_its_default_row():
    values = _passing()
    for t in SPLIT + PAPER:
        values[(t, "slotine-li")] = 0.005  # the default row: below nf's 0.01-0.02
    record = {"arms": {ARM: {"controllers": {
        "slotine-li": {"alternative_wins": True, "what": "the defaults"},
        "slotine-li-composite": {"alternative_wins": False, "what": "the defaults"},
        "nf": {"alternative_wins": True, "what": "composite.memory = 0"}}}}}
    assert leagues.confirmed_defaults(record, ARM) == {"slotine-li"}
    assert leagues.confirmed_defaults(record, "ur5") == frozenset()
    median = "nf median below"
    assert _by_start(_verdicts(values), median).passed  # the tuned row (0.02) is above nf's median
    crit = _by_start(_verdicts(values, confirmed_defaults=leagues.confirmed_defaults(record, ARM)), median)
    assert not crit.passed and "slotine-li 0.005" in crit.detail, crit.detail
    lines = leagues.confirmation_table({"split": {"n": 50, "seed": 0, "duration": 50.0}, "arms": {ARM: {"controllers": {
        "slotine-li": {"preset": SL, "alternative": "slotine-li", "what": "the defaults", "alternative_wins": True,
                       "numbers": {SL: {"tracking_fraction": 0.9, "median": 0.01, "p90": None},
                                   "slotine-li": {"tracking_fraction": 1.0, "median": 0.02, "p90": 0.03}}}}}}},
        [ARM])
    assert "| two_link | slotine-li | preset | 90 % | inf | 0.01 |  |" in lines
    assert "| two_link | slotine-li | the defaults | 100 % | 0.03 | 0.02 | yes |" in lines
    # a record of three candidates: the chosen one marked, each labelled by what it is
    nf = {"preset": "nf@nf-two_link", "candidates": ["nf@a", "nf@b"], "chosen": "nf@b",
          "whats": {"nf@a": "composite off against composite.memory = 0",
                    "nf@b": "composite.memory = 1.5 against composite.memory = 0"},
          "numbers": {r: {"tracking_fraction": 1.0, "median": m, "p90": m} for r, m in
                      (("nf@nf-two_link", 0.02), ("nf@a", 0.03), ("nf@b", 0.01))}}
    lines = leagues.confirmation_table({"split": {}, "arms": {ARM: {"controllers": {"nf": nf}}}}, [ARM])
    assert "| two_link | nf | preset | 100 % | 0.02 | 0.02 |  |" in lines
    assert "| two_link | nf | composite off against composite.memory = 0 | 100 % | 0.03 | 0.03 |  |" in lines
    assert ("| two_link | nf | composite.memory = 1.5 against composite.memory = 0 | 100 % | 0.01 | 0.01 | yes |"
            in lines)
    new_form = {"slotine-li": {"preset": SL, "candidates": ["slotine-li"], "chosen": "slotine-li"},
                "slotine-li-composite": {"preset": "x", "candidates": ["slotine-li-composite"], "chosen": "x"}}
    assert leagues.confirmed_defaults({"arms": {ARM: {"controllers": new_form}}}, ARM) == {"slotine-li"}
    assert leagues.chosen_row(nf) == "nf@b" and leagues.confirmed_defaults({"arms": {ARM: {"controllers": {
        "nf": nf}}}}, ARM) == frozenset()


def test_the_page_names_the_judged_tuned_presets_its_confirmation_record_does_not_hold(tmp_path):
    confirmed = REPO / "nf_pin" / "presets" / "nf-two_link.toml"  # its header carries an earlier confirmation
    assert leagues.CONFIRMED_BEFORE in confirmed.read_text()  # the older wording of the line
    plain = _presets(tmp_path, {"slotine-li-composite-two_link": BUDGET, "dnn-two_link": BUDGET})
    judged = {ARM: {"presets": [str(confirmed), *map(str, plain)]}}
    record = {"split": {"n": 50, "seed": 0, "duration": 50.0}, "arms": {ARM: {"controllers": {"slotine-li": {
        "preset": SL, "candidates": ["slotine-li"], "chosen": SL,
        "numbers": {SL: {"tracking_fraction": 1.0, "median": 0.01, "p90": 0.02}}}}}}}
    # dnn is not a tuned row of the leagues; slotine-li is in the record
    assert leagues.unconfirmed(record, judged, [ARM]) == [("nf-two_link", True), ("slotine-li-composite-two_link",
                                                                                   False)]
    text = "\n".join(leagues.confirmation_table(record, [ARM], judged))
    assert ("Not confirmed in this record (2 tuned presets of the leagues): nf-two_link, "
            "slotine-li-composite-two_link. An earlier confirmation's line heads 1 of them (nf-two_link") in text
    assert "Not confirmed" not in "\n".join(leagues.confirmation_table(record, [ARM]))


def test_a_record_entry_keeps_what_another_command_wrote_to_the_same_file_meanwhile(tmp_path):
    path = tmp_path / "judge.json"
    mine = {"arms": {}}
    leagues.write_json(path, {"arms": {"panda": {"wall_s": 931.5}}})  # another judge, after this one read the file
    leagues.record_entry(path, mine, "arms", "xarm7", {"wall_s": 3167.7})
    assert leagues.read_json(path) == {"arms": {"panda": {"wall_s": 931.5}, "xarm7": {"wall_s": 3167.7}}}
    assert mine == leagues.read_json(path)
