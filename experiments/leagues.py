"""Test-split leagues of every arm: tune every compared controller with one budget, judge on test splits.

Three steps, each resumable, each a plain call of the ``nf-pin`` command line (recorded verbatim):

``tune``
    For each arm and each controller of ``--tune``: ``nf-pin tune CONTROLLER ARM --trials 20 --split
    train --n 8 --seed 0 --duration 20 --out OUT/presets/CONTROLLER-ARM.toml`` (one budget for every
    controller, recorded with the wall time in ``OUT/tune.json``). A preset already written is kept (one
    tuned elsewhere, a shipped one with ``--presets nf_pin/presets``, is recorded from its header: status ``kept``);
    a controller the registry does not know (or has no search space) is skipped with a note.
``judge``
    For each arm: the test split ``nf-pin tasks ARM --split test --n 50 --seed 1 --duration 50 --out
    OUT/tasks/ARM`` (on ``two_link`` also the shipped ``fig2``, ``fig3``, ``fig4`` task files, so that
    the paper's cases are three test tasks), then ``nf-pin bench ARM --tasks OUT/tasks/ARM
    --controllers ... --preset OUT/presets/*-ARM.toml --duration 50 --out OUT/bench/ARM --json``
    (resumable through the league's store; its JSON kept as ``OUT/bench/ARM.json``).
``confirm``
    For each arm: the tuned presets against their alternatives on a larger train split, ``nf-pin
    tasks ARM --split train --n 50 --seed 0 --duration 50`` (the train distribution, never a test task):
    ``nf`` and ``nf-identified``, the preset in the composite term's other two forms, which the tuner's factors
    do not reach (:func:`composite_forms`: the term off, its gradient form ``composite.memory = 0`` and its
    integral form, the law's beta; a form switched on keeps the preset's other values), and the preset with the
    regressor-side gain switched (:func:`gamma_flip`: the whitened ``Gamma`` or ``Gamma = I``), four candidates;
    the Slotine-Li baselines, their preset against their defaults (two each, four for the family). The best
    candidate tracks the most tasks, then has the lowest p90 (then the lowest median); the preset stays where it
    is as good as the best. ``--write`` puts a winning form into the nf presets (one header line says so); a
    baseline whose defaults win is judged by its default row (``report``). Every tuned controller's candidates
    run on the same split (``OUT/confirm.json``).
``report``
    From the leagues' JSON: per arm the league table and the criteria of a default law that holds on
    tasks it was not tuned on (:func:`criteria`), each PASS or FAIL with its numbers, into
    ``OUT/report.md`` (and ``docs/test_leagues.md`` with ``--docs``); exit status 1 when a criterion
    fails or an arm has no league, so that the result cannot look met.

The error of a run is the league's (:func:`nf_pin.league.league.run_error`: the largest joint's RMS
over the last 10 s, infinite for a run that did not track); the table's quantiles are the league's
(:func:`nf_pin.league.league.summarise`). ``--scheduler ADDRESS`` runs the tuning and the leagues on
a Dask cluster.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import pyarrow.parquet as pq  # the league store's table format (a dependency of nf-pin)

from nf_pin.arm import Arm
from nf_pin.atomic import write_atomically
from nf_pin.controllers.presets import PRESETS
from nf_pin.controllers.registry import CONTROLLERS
from nf_pin.controllers.resolve import resolve
from nf_pin.controllers.search_space import TUNABLE
from nf_pin.identification.design import identification_prior
from nf_pin.league.league import run_error, summarise
from nf_pin.serialize import dumps
from nf_pin.tasks import shipped_task_path

EXPERIMENTS = Path(__file__).resolve().parent
REPO = EXPERIMENTS.parent
OUT_DEFAULT = EXPERIMENTS / "out" / "leagues"
DOCS_PAGE = REPO / "docs" / "test_leagues.md"

ARMS = ("two_link", "ur5", "panda", "ur10", "kinova", "talos_arm", "xarm7", "z1")
TUNED = ("nf", "nf-identified", "slotine-li", "slotine-li-composite")
JUDGED = ("nf", "nf-identified", "pd", "slotine-li", "slotine-li-composite", "rbf-nn", "dnn")
#: The paper's cases: test tasks of the two-link arm (the shipped task files).
PAPER_TASKS = ("fig2", "fig3", "fig4")
PAPER_ARM = "two_link"
#: Test-split size the criteria ask for.
MIN_TEST_TASKS = 50
#: nf-identified must beat PD on at least this fraction of the tasks.
NFI_BEATS_PD = 0.95
#: nf's p90 within this factor of the better tuned Slotine-Li's.
P90_FACTOR = 2.0
#: Seconds per run of the full-size judging.
FULL_DURATION = 50.0
#: The paper's cases: nf's per-joint last-10 s RMS at most this (rad).
PAPER_RMS = 1e-3


# ------------------------------------------------------------------------------ the budget and the commands
@dataclass(frozen=True)
class Budget:
    """The one tuning budget of every controller: trials x train tasks x seconds per run."""

    trials: int = 20
    n_train: int = 8
    seed: int = 0
    duration: float = 20.0

    def to_dict(self) -> dict:
        return {"trials": self.trials, "n_train": self.n_train, "seed": self.seed, "duration": self.duration}

    def text(self) -> str:
        return (f"{self.trials} trials x {self.n_train} train tasks (split train, seed {self.seed}) x "
                f"{self.duration:g} s")


def nf_pin_executable() -> str:
    """The ``nf-pin`` beside this interpreter (a venv's), else the one on ``PATH``."""
    beside = Path(sys.executable).with_name("nf-pin")
    if beside.is_file():
        return str(beside)
    found = shutil.which("nf-pin")
    if found is None:
        raise SystemExit("leagues.py: no nf-pin command beside this python or on PATH: pip install -e .")
    return found


def shown(cmd: list) -> str:
    """A command line as recorded: ``nf-pin`` for the executable's full path."""
    return shlex.join(["nf-pin", *map(str, cmd[1:])])


def run_command(cmd: list, log: Path) -> tuple[int, float, str]:
    """Run ``cmd`` with stderr into ``log``; returns (exit status, wall seconds, stdout)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(log, "w", encoding="utf-8") as err:
        proc = subprocess.run([str(c) for c in cmd], stdout=subprocess.PIPE, stderr=err, text=True)
    return proc.returncode, time.perf_counter() - t0, proc.stdout


def tail(path: Path, lines: int = 3) -> str:
    try:
        return " | ".join(path.read_text(encoding="utf-8", errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return ""


def read_json(path: Path) -> dict:
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except ValueError:
        raise SystemExit(f"leagues.py: {path} is not JSON: remove it only if this script wrote it") from None


def save(path: Path, text: str) -> Path:
    """Write ``path`` whole (:func:`nf_pin.atomic.write_atomically`), its folder made when missing."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return write_atomically(path, text)


def write_json(path: Path, obj) -> None:
    save(path, dumps(obj) + "\n")


def record_entry(path: Path, record: dict, section: str, key: str, value) -> None:
    """``record[section][key] = value``, written to ``path`` over the file's current content: another command
    writing the same record (a judge of another arm) keeps its entries."""
    fresh = dict(read_json(path) or record)  # a copy: ``record`` is cleared below
    fresh[section] = {**(fresh.get(section) or {}), key: value}
    record.clear()
    record.update(fresh)
    write_json(path, record)


def utc_now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def known(controllers, *, tunable: bool = False) -> list:
    """The controllers the registry knows (and, with ``tunable``, that have a search space); a note per other."""
    out = []
    for c in controllers:
        if c not in CONTROLLERS:
            print(f"note: {c} is not in the controller registry here: skipped")
        elif tunable and c not in TUNABLE:
            print(f"note: {c} has no search space (nf_pin/controllers/search_space.py): not tuned")
        else:
            out.append(c)
    return out


# ------------------------------------------------------------------------------ tune
def tune(args) -> int:
    out = Path(args.out)
    budget = Budget(trials=args.trials, n_train=args.n_train, seed=args.seed, duration=args.duration)
    log_path = out / "tune.json"
    record = read_json(log_path) or {"budget": budget.to_dict(), "runs": {}}
    if record.get("budget") != budget.to_dict():
        print(f"leagues.py: {log_path} records the budget {record.get('budget')}, this call asks "
              f"{budget.to_dict()}: one budget for every controller; use another --out", file=sys.stderr)
        return 2
    exe = nf_pin_executable()
    presets = Path(args.presets) if args.presets else out / "presets"
    presets.mkdir(parents=True, exist_ok=True)
    controllers = known(args.tune, tunable=True)
    code = 0
    for arm in args.arms:
        for c in controllers:
            key = f"{c}-{arm}"
            preset = presets / f"{key}.toml"
            entry = record["runs"].get(key, {})
            if preset.is_file():
                print(f"{key}: preset {preset} exists: kept")
                if entry.get("status") not in ("written", "kept"):  # a preset tuned elsewhere (a shipped one, also
                    # where this record's own tuning found none): its header is the record
                    head = preset_header(preset)
                    record_entry(log_path, record, "runs", key, {
                        "controller": c, "arm": arm, "command": head.get("command", ""), "status": "kept",
                        "returncode": 0, "wall_s": None, "preset": str(preset), "study": None, "log": None,
                        "message": "tuned before this record: command and objective from the preset's header",
                        "train_p90": head.get("best"), "train_p90_defaults": head.get("defaults"),
                        "finished_at": head.get("date")})
                continue
            if entry.get("status") == "untrusted" and not args.retry:
                print(f"{key}: the same budget lost a train task before (no preset; seeded, so again): skipped; "
                      "--retry runs it again")
                code = 1
                continue
            cmd = [exe, "tune", c, arm, "--trials", budget.trials, "--split", "train", "--n", budget.n_train,
                   "--seed", budget.seed, "--duration", f"{budget.duration:g}", "--out", preset, "--json"]
            cmd += ["--scheduler", args.scheduler] if args.scheduler else ["--workers", args.jobs]
            print(f"{key}: {shown(cmd)}", flush=True)
            rc, wall, stdout = run_command(cmd, out / "logs" / f"tune-{key}.log")
            study = out / "tune" / f"{key}.json"
            if stdout.strip():
                save(study, stdout)
            status = {0: "written", 1: "untrusted"}.get(rc, "error")
            try:
                result = json.loads(stdout) if stdout.strip() else {}
            except ValueError:
                result = {}
            objective = {k: (result.get(k) or {}).get("value") for k in ("best", "default")}
            record_entry(log_path, record, "runs", key, {
                "controller": c, "arm": arm, "command": shown(cmd), "status": status, "returncode": rc,
                "wall_s": wall, "preset": str(preset) if rc == 0 else None, "study": str(study),
                "log": str(out / "logs" / f"tune-{key}.log"),
                "message": "" if rc == 0 else tail(out / "logs" / f"tune-{key}.log"),
                "train_p90": objective["best"], "train_p90_defaults": objective["default"],
                "finished_at": utc_now()})
            print(f"{key}: {status} in {wall:.1f} s" + (f": {record['runs'][key]['message']}" if rc else ""),
                  flush=True)
            code = max(code, 1 if rc else 0)
    return code


# ------------------------------------------------------------------------------ judge
def suite_header(arm: str, n: int, seed: int, duration: float) -> str:
    """The first line ``nf-pin tasks`` writes on top of each task file of the split."""
    return f"# nf-pin tasks {arm} --n {n} --split test --seed {seed} --duration {duration:g}"


def split_ready(folder: Path, arm: str, n: int, seed: int, duration: float) -> bool:
    """Whether ``folder`` holds this test split already (every file's header is this split's); a folder
    holding another split is refused (one line)."""
    if not folder.exists():
        return False
    files = sorted(folder.glob(f"{arm}-test-*.toml"))
    if not files:  # new, or an interrupted start: this script's copies of the paper's tasks go, nf-pin tasks writes
        for name in PAPER_TASKS:
            copy, src = folder / f"{name}.toml", shipped_task_path(name)
            if copy.is_file() and src is not None and copy.read_bytes() == src.read_bytes():
                copy.unlink()
        return False
    header = suite_header(arm, n, seed, duration)
    heads = {f.read_text(encoding="utf-8").splitlines()[0] for f in files} if files else set()
    if len(files) == n and heads == {header}:
        return True
    raise SystemExit(f"leagues.py: {folder} holds another test split ({len(files)} files, {sorted(heads)[:1]}), "
                     f"not `{header[2:]}`: use another --out")


def judge(args) -> int:
    out = Path(args.out)
    exe = nf_pin_executable()
    presets_dir = Path(args.presets) if args.presets else out / "presets"
    controllers = known(args.controllers)
    log_path = out / "judge.json"
    record = read_json(log_path) or {"arms": {}}
    code = 0
    for arm in args.arms:
        tasks = out / "tasks" / arm
        entry: dict = {"arm": arm, "n": args.n, "seed": args.seed, "duration": args.duration, "commands": []}
        tasks_cmd = [exe, "tasks", arm, "--split", "test", "--n", args.n, "--seed", args.seed,
                     "--duration", f"{args.duration:g}", "--out", tasks]
        entry["commands"].append(shown(tasks_cmd))
        if not split_ready(tasks, arm, args.n, args.seed, args.duration):
            rc, wall, _ = run_command(tasks_cmd, out / "logs" / f"tasks-{arm}.log")
            if rc:
                print(f"{arm}: {shown(tasks_cmd)} failed: {tail(out / 'logs' / f'tasks-{arm}.log')}", file=sys.stderr)
                code = max(code, rc)
                continue
        entry["paper_tasks"] = []
        if not args.no_paper_tasks:  # the paper's three cases are test tasks on every arm (carried as --scenario does)
            for name in PAPER_TASKS:  # the shipped files, copied beside the split: their names differ from its
                src = shipped_task_path(name)
                if src is None:
                    raise SystemExit(f"leagues.py: no shipped task {name} in nf_pin/tasks/shipped/")
                dest = tasks / f"{name}.toml"
                if not dest.is_file() or dest.read_text(encoding="utf-8") != src.read_text(encoding="utf-8"):
                    save(dest, src.read_text(encoding="utf-8"))
                entry["paper_tasks"].append(name)
            entry["commands"].append(f"cp nf_pin/tasks/shipped/{{{','.join(PAPER_TASKS)}}}.toml {tasks}/")
        rows_presets = [presets_dir / f"{c}-{arm}.toml" for c in CONTROLLERS if c in args.preset_controllers]
        rows_presets = [p for p in rows_presets if p.is_file()]
        missing = [c for c in TUNED if c in CONTROLLERS and c in args.preset_controllers
                   and not (presets_dir / f"{c}-{arm}.toml").is_file()]
        for c in missing:
            print(f"note: {arm}: no tuned preset {presets_dir / f'{c}-{arm}.toml'} (run `tune`): {c} has its "
                  "default row only")
        bench_out = out / "bench" / arm
        cmd = [exe, "bench", arm, "--tasks", tasks, "--controllers", *controllers]
        if rows_presets:
            cmd += ["--preset", *rows_presets]
        cmd += ["--duration", f"{args.duration:g}", "--out", bench_out, "--json", "--quiet"]
        if args.force:  # rows added to a league already run: its finished runs are reused
            cmd += ["--force"]
        cmd += ["--scheduler", args.scheduler] if args.scheduler else ["--workers", args.jobs]
        print(f"{arm}: {shown(cmd)}", flush=True)
        rc, wall, stdout = run_command(cmd, out / "logs" / f"bench-{arm}.log")
        if stdout.strip():
            save(out / "bench" / f"{arm}.json", stdout)
        entry.update(commands=entry["commands"] + [shown(cmd)], returncode=rc, wall_s=wall,
                     presets=[str(p) for p in rows_presets], controllers=controllers,
                     message="" if rc == 0 else tail(out / "logs" / f"bench-{arm}.log"), finished_at=utc_now())
        data = read_json(out / "bench" / f"{arm}.json") if stdout.strip() else {}
        entry["computed"], entry["reused"], entry["compute_s"] = (data.get("computed"), data.get("reused"),
                                                                 data.get("compute_s"))
        record_entry(log_path, record, "arms", arm, entry)
        print(f"{arm}: bench exit {rc} in {wall:.1f} s ({entry['computed']} runs computed, {entry['reused']} reused)"
              + (f": {entry['message']}" if rc else ""), flush=True)
        code = max(code, 1 if rc else 0)
    return code


# ------------------------------------------------------------------------------ confirm
@dataclass(frozen=True)
class Confirmation:
    """The confirming train split: more tasks and longer runs than the tuning's, the same distribution."""

    n: int = 50
    seed: int = 0
    duration: float = 50.0

    def command(self, arm: str, out: Path) -> list:
        return ["tasks", arm, "--split", "train", "--n", self.n, "--seed", self.seed,
                "--duration", f"{self.duration:g}", "--out", out]

    def text(self, arm: str) -> str:
        return f"nf-pin tasks {arm} --split train --n {self.n} --seed {self.seed} --duration {self.duration:g}"


#: The NF laws whose composite term has three forms: off, gradient (``composite.memory = 0``), integral (beta > 0).
COMPOSITE_FORMS = ("nf", "nf-identified")
#: What a baseline's alternative is (its row the registry name alone), as ``confirm.json`` records it.
DEFAULTS = "the defaults"
#: The marker of the header line ``--write`` puts into a preset.
CONFIRMED = "# NF form confirmed on the train split"
#: The same line as ``--write`` put it before the regressor-side gain was a candidate (replaced like it).
CONFIRMED_BEFORE = "# composite form confirmed on the train split"


def composite_memory(text: str) -> float | None:
    """The composite term's ``memory`` (beta, 1/s) a preset's text runs with; None when the term is off."""
    settings = tomllib.loads(text).get("settings", {})
    comp = settings.get("composite", {})
    law = PRESETS["nf"].composite
    if comp is False or (law is None and not comp):
        return None
    return float(comp.get("memory", law.memory if law is not None else 0.0))


def with_memory(text: str, memory: float) -> str:
    """The preset's text with ``[settings.composite] memory = ...`` set (added to the table, or the value replaced)."""
    lines = text.splitlines()
    if "[settings.composite]" not in lines:  # the table, before the [arm] table (or at the end)
        at = lines.index("[arm]") if "[arm]" in lines else len(lines)
        lines = lines[:at] + ["[settings.composite]", ""] + lines[at:]
    start = lines.index("[settings.composite]")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    body = [ln for ln in lines[start + 1:end] if not ln.startswith("memory =")]
    while body and not body[-1].strip():
        body.pop()
    new = lines[:start + 1] + body + [f"memory = {memory!r}", ""] + lines[end:]
    return "\n".join(new).rstrip("\n") + "\n"


def composite_on(text: str) -> str:
    """The preset's text with its composite term on, in the gradient form (``composite = false`` dropped, ``memory
    = 0``); its other values the law's (a switched-off term keeps none of its factors)."""
    lines = [ln for ln in text.splitlines() if ln.strip() != "composite = false"]
    return with_memory("\n".join(lines) + "\n", 0.0)


def term_off(text: str, term: str, *, off: bool = True) -> str:
    """The preset's text with ``term``'s ``[settings.TERM]`` table and any ``TERM = false`` line dropped, and
    (``off``) ``TERM = false`` put first in ``[settings]``: the term off, or (not ``off``) the law's own term;
    every other value the preset's."""
    out: list = []
    inside = False
    for ln in text.splitlines():
        if ln.strip() == f"[settings.{term}]":
            inside = True
            continue
        if inside and ln.startswith("["):
            inside = False
        if inside or ln.strip() == f"{term} = false":
            continue
        out.append(ln)
        if ln.strip() == "[settings]" and off:
            out.append(f"{term} = false")
    while out and not out[-1].strip():
        out.pop()
    return "\n".join(out) + "\n"


def composite_off(text: str) -> str:
    """The preset's text with its composite term off (:func:`term_off`)."""
    return term_off(text, "composite")


def gamma_flip(text: str, stem: str) -> tuple:
    """The preset with the regressor-side gain switched, ``(what, row stem, text)``: the whitened ``Gamma`` (the
    law's, ``gamma = false`` dropped) where the preset has ``Gamma = I``, else ``gamma = false`` (``Gamma = I``; a
    ``[settings.gamma]`` table dropped); every other value the preset's (the composite term's ``Gamma_c`` is the
    law's ``Gamma``)."""
    off = tomllib.loads(text).get("settings", {}).get("gamma") is False
    what = "the whitened Gamma against Gamma = I" if off else "Gamma = I against the whitened Gamma"
    return what, f"{stem}-gamma-{'whiten' if off else 'identity'}", term_off(text, "gamma", off=not off)


def _form(memory: float | None) -> str:
    return "composite off" if memory is None else f"composite.memory = {memory:g}"


def composite_forms(text: str, stem: str) -> list:
    """The preset's other two forms of the composite term, ``(what, row stem, text)`` each, in the order off,
    gradient (``memory = 0``), integral (the law's beta), the preset's own form left out. A form switched on from
    off has the law's values but ``memory``; one of a preset with the term on keeps its ``kappa`` and the rest."""
    law = PRESETS["nf"].composite
    integral = law.memory if law is not None and law.memory > 0 else 1.5
    mine = composite_memory(text)
    on = text if mine is not None else composite_on(text)
    out = []
    forms = ((None, composite_off(text)), (0.0, with_memory(on, 0.0)), (integral, with_memory(on, integral)))
    for memory, alt in forms:
        same = memory == mine or (memory is not None and mine is not None and memory > 0 and mine > 0)
        if same:
            continue
        tag = "composite-off" if memory is None else f"memory{memory:g}"
        out.append((f"{_form(memory)} against {_form(mine)}", f"{stem}-{tag}", alt))
    return out


def _said(v: dict) -> str:
    return f"tracks {v['tracking_fraction']:.0%}, p90 {_g(v['p90'])}, median {_g(v['median'])}"


def _compared(summaries: list) -> str:
    """``tracks a / b / c, p90 ..., median ...`` of the candidates in that order (the header ``--write`` adds)."""
    tracks = " / ".join(f"{v['tracking_fraction']:.0%}" for v in summaries)
    p90 = " / ".join(_g(v["p90"]) for v in summaries)
    median = " / ".join(_g(v["median"]) for v in summaries)
    return f"tracks {tracks}, p90 {p90}, median {median}"


def _score(summary: dict) -> tuple:
    """Order of the candidates: more tasks tracked, then a lower p90, then a lower median."""
    return (-(summary["tracking_fraction"] or 0.0), summary["p90"], summary["median"])


def chosen_row(entry: dict) -> str | None:
    """The candidate ``confirm`` chose in one controller's record (``chosen``; a record of one alternative:
    ``alternative`` where ``alternative_wins``, else ``preset``)."""
    if entry.get("chosen"):
        return entry["chosen"]
    return entry.get("alternative") if entry.get("alternative_wins") else entry.get("preset")


def candidate_label(entry: dict, row: str | None) -> str:
    """What a candidate row of one controller's record is: ``preset``, or its ``what``."""
    if row == entry.get("preset"):
        return "preset"
    return (entry.get("whats") or {}).get(row, entry.get("what", str(row)))


def confirmed_defaults(record: dict, arm: str) -> frozenset:
    """The baselines whose defaults beat their preset on ``arm`` in ``confirm`` (its ``confirm.json`` record)."""
    entry = (record.get("arms") or {}).get(arm) or {}
    def defaults_won(c: str, x: dict) -> bool:  # the default row is the registry name; an older record says so
        return x["chosen"] == c if "chosen" in x else bool(x.get("alternative_wins") and x.get("what") == DEFAULTS)
    return frozenset(c for c, x in (entry.get("controllers") or {}).items() if defaults_won(c, x))


def _inf(v):
    """A quantile of the JSON: ``null`` is a non-finite one (a task not tracked)."""
    return math.inf if v is None else v


def unconfirmed(record: dict, judged: dict, arms) -> list:
    """The tuned presets the leagues of ``arms`` judge (``judged``: ``judge.json``'s arms) that the ``confirm``
    record has no entry for, as ``(stem, whether the file's header carries an earlier confirmation)``."""
    out = []
    for arm in arms:
        done = ((record.get("arms") or {}).get(arm) or {}).get("controllers") or {}
        for f in map(Path, (judged.get(arm) or {}).get("presets") or []):
            controller = f.stem.removesuffix(f"-{arm}")
            if controller in TUNED and controller not in done:
                out.append((f.stem, preset_header(f).get("confirmed", False)))
    return out


def confirmation_table(record: dict, arms, judged: dict | None = None) -> list:
    """The lines of the report's table of ``confirm``: per arm and tuned controller, both candidates' numbers;
    with ``judged`` (``judge.json``'s arms), a line naming the judged tuned presets the record does not confirm."""
    split = record.get("split") or {}
    lines = [f"Confirmation (`leagues.py confirm`): each tuned preset against its alternatives on the train "
             f"split of {split.get('n')} tasks (seed {split.get('seed')}, {split.get('duration')} s); the chosen "
             "candidate is the row the criteria judge (the NF forms are written into the presets).", "",
             "| arm | controller | candidate | tracks | p90 | median | chosen |", "|---|---|---|---:|---:|---:|---|"]
    for arm in arms:
        for c, x in ((record["arms"].get(arm) or {}).get("controllers") or {}).items():
            chosen = chosen_row(x)
            for row, v in x["numbers"].items():
                tracks = v.get("tracking_fraction")
                lines.append(f"| {arm} | {c} | {candidate_label(x, row)} | "
                             f"{'-' if tracks is None else f'{100 * tracks:.0f} %'} | {_g(_inf(v.get('p90')))} | "
                             f"{_g(_inf(v.get('median')))} | {'yes' if row == chosen else ''} |")
    missing = unconfirmed(record, judged or {}, arms)
    if missing:
        earlier = [stem for stem, said in missing if said]
        lines += ["", f"Not confirmed in this record ({len(missing)} tuned presets of the leagues): "
                  + ", ".join(stem for stem, _ in missing) + "."
                  + (f" An earlier confirmation's line heads {len(earlier)} of them ({', '.join(earlier)}: the "
                     "NF form it chose is the preset's)." if earlier else "")]
    return lines + [""]


def confirm(args) -> int:
    out = Path(args.out)
    exe = nf_pin_executable()
    presets_dir = Path(args.presets) if args.presets else out / "presets"
    split = Confirmation(n=args.n, seed=args.seed, duration=args.duration)
    log_path = out / "confirm.json"
    record = read_json(log_path) or {"split": {"n": split.n, "seed": split.seed, "duration": split.duration},
                                     "arms": {}}
    controllers = known(args.controllers)
    code = 0
    for arm in args.arms:
        tasks = out / "confirm" / "tasks" / arm
        if not sorted(tasks.glob(f"{arm}-train-*.toml")):
            rc, _, _ = run_command([exe, *split.command(arm, tasks)], out / "logs" / f"confirm-tasks-{arm}.log")
            if rc:
                print(f"{arm}: {split.text(arm)} failed: {tail(out / 'logs' / f'confirm-tasks-{arm}.log')}",
                      file=sys.stderr)
                code = max(code, rc)
                continue
        # controller -> (preset row, [(alternative row, what it is, its preset text or None)])
        pairs: dict = {}
        files: list = []
        defaults: list = []
        for c in controllers:
            preset = presets_dir / f"{c}-{arm}.toml"
            if not preset.is_file():
                continue
            text = preset.read_text(encoding="utf-8")
            if c in COMPOSITE_FORMS:
                files.append(preset)
                alts = []
                for what, stem, alt_text in composite_forms(text, preset.stem) + [gamma_flip(text, preset.stem)]:
                    files.append(save(out / "confirm" / "candidates" / f"{stem}.toml", alt_text))
                    alts.append((f"{c}@{stem}", what, alt_text))
                pairs[c] = (f"{c}@{preset.stem}", alts)
            elif c in TUNABLE:
                files.append(preset)
                defaults.append(c)
                pairs[c] = (f"{c}@{preset.stem}", [(c, DEFAULTS, None)])
        if not pairs:
            print(f"{arm}: no tuned preset in {presets_dir} to confirm")
            continue
        bench_out = out / "confirm" / "bench" / arm
        cmd = [exe, "bench", arm, "--tasks", tasks, "--controllers", *(defaults or ["pd"]), "--preset", *files,
               "--out", bench_out, "--json", "--quiet", "--force"]
        cmd += ["--scheduler", args.scheduler] if args.scheduler else ["--workers", args.jobs]
        print(f"{arm}: {shown(cmd)}", flush=True)
        rc, wall, stdout = run_command(cmd, out / "logs" / f"confirm-{arm}.log")
        if rc or not stdout.strip():
            print(f"{arm}: bench exit {rc}: {tail(out / 'logs' / f'confirm-{arm}.log')}", file=sys.stderr)
            code = max(code, 1)
            continue
        runs = json.loads(stdout).get("runs") or []
        summary = {s["controller"]: s for s in summarise(league_rows(runs), row_names(runs), task_names(runs))}
        entry: dict = {"command": shown(cmd), "wall_s": wall, "split": split.text(arm), "controllers": {}}
        for c, (mine, alts) in pairs.items():
            rows = [mine] + [row for row, _, _ in alts]
            best = min(rows, key=lambda row: _score(summary[row]))  # min keeps the first of equals: the preset
            whats = {row: what for row, what, _ in alts}
            entry["controllers"][c] = {
                "preset": mine, "candidates": rows[1:], "whats": whats, "chosen": best,
                "numbers": {row: {k: summary[row][k] for k in ("tracking_fraction", "median", "p90", "worst")}
                            for row in rows}}
            print(f"{arm}: {c}: preset {_said(summary[mine])}; "
                  + "; ".join(f"{w}: {_said(summary[r])}" for r, w, _ in alts)
                  + f": {'the preset' if best == mine else whats[best]} wins", flush=True)
            alt_text = next((t for row, _, t in alts if row == best), None)
            if best != mine and alt_text is not None and args.write:  # the candidate's text, with one header line
                order = [best, mine] + [row for row in rows if row not in (best, mine)]
                named = [whats[best].split(" against ")[0] + " (chosen)", whats[best].split(" against ")[1]
                         + " (the preset)"] + [whats[r].split(" against ")[0] for r in order[2:]]
                head = (f"{CONFIRMED} ({split.text(arm)}): {' / '.join(named)}: "
                        + _compared([summary[r] for r in order]))
                lines = [ln for ln in alt_text.splitlines() if not ln.startswith((CONFIRMED, CONFIRMED_BEFORE))]
                at = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
                preset = save(presets_dir / f"{c}-{arm}.toml", "\n".join(lines[:at] + [head] + lines[at:]) + "\n")
                entry["controllers"][c]["written"] = str(preset)
                print(f"{arm}: {c}: wrote {whats[best]} into {preset}")
        old = ((read_json(log_path) or record).get("arms", {}).get(arm) or {}).get("controllers") or {}
        entry["controllers"] = {**{c: x for c, x in old.items() if c not in entry["controllers"]},
                                **entry["controllers"]}
        record_entry(log_path, record, "arms", arm, entry)
    return code


# ------------------------------------------------------------------------------ the criteria
@dataclass
class Criterion:
    """One criterion of one arm's league: its verdict and the numbers behind it."""

    name: str
    passed: bool
    detail: str
    numbers: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "passed": self.passed, "detail": self.detail, "numbers": self.numbers}


def _error(run: dict | None) -> float:
    """The league's error of a run of the JSON (``null`` RMS entries are non-finite), ``inf`` when absent."""
    if run is None:
        return math.inf
    rms = run.get("rms_last10")
    row = dict(run, rms_last10=[math.inf if v is None else v for v in rms] if rms else rms)
    return run_error(row)


def league_rows(runs: list) -> list:
    """The JSON's runs as rows of the store's table (``scenario`` for ``task``), for :func:`summarise`."""
    return [dict(r, scenario=r["task"], rms_last10=[math.inf if v is None else v for v in r["rms_last10"]]
                 if r.get("rms_last10") else r.get("rms_last10")) for r in runs]


def row_names(runs: list) -> list:
    """The league's rows in the order of first appearance."""
    return list(dict.fromkeys(r["controller"] for r in runs))


def task_names(runs: list) -> list:
    return list(dict.fromkeys(r["task"] for r in runs))


def tuned_row(rows, controller: str, arm: str) -> str | None:
    """The row of ``controller``'s preset tuned on ``arm`` (``CONTROLLER@CONTROLLER-ARM``), else None."""
    label = f"{controller}@{controller}-{arm}"
    return label if label in rows else None


def compared_row(rows, controller: str, arm: str) -> tuple[str | None, str]:
    """The tuned row when there is one, else the default row; and which it is (``tuned`` / ``default``)."""
    label = tuned_row(rows, controller, arm)
    if label is not None:
        return label, "tuned"
    return (controller, "default") if controller in rows else (None, "absent")


def _g(v) -> str:
    if v is None:
        return "-"
    return "inf" if math.isinf(v) else f"{v:.3g}"


def _listed(items, limit: int = 8) -> str:
    items = list(items)
    return ", ".join(items[:limit]) + (f" and {len(items) - limit} more" if len(items) > limit else "")


def nf_identified_prior(arm: str) -> str:
    """``"nominal"`` when ``nf-identified``'s identification on ``arm`` takes the nominal arm's consequent prior."""
    a = Arm.load(arm)
    return identification_prior(a, resolve("nf-identified", a).identify.to_dict())


def criteria(arm: str, runs: list, *, paper_tasks=PAPER_TASKS, min_tasks: int = MIN_TEST_TASKS,
             expected_tasks: int | None = None, confirmed_defaults=frozenset()) -> list:
    """The criteria of ``arm``'s league (the JSON's ``runs`` of ``nf-pin bench``), each a :class:`Criterion`.

    - the league is complete (every row on every task, no failed run, ``expected_tasks`` test-split tasks
      when given: the split ``judge`` wrote) on >= ``min_tasks`` test tasks;
    - ``nf`` never diverges and tracks every task;
    - ``nf`` beats PD (the default ``pd`` row) on every task (max-joint last-10 s RMS, strictly below);
    - ``nf``'s median below the tuned ``slotine-li``'s and ``slotine-li-composite``'s (their ``@`` rows; the
      default row of one in ``confirmed_defaults``, whose defaults beat its preset in ``confirm``);
    - ``nf``'s p90 within 2x of the better of those two's p90;
    - ``nf-identified`` knows no nominal arm (its identification takes no consequent prior);
    - ``nf-identified`` beats PD on >= 95 % of the tasks;
    - ``nf-identified``'s median below ``rbf-nn``'s and ``dnn``'s (the tuned rows where they exist);
    - on the two-link arm, on ``fig2``, ``fig3``, ``fig4``: ``nf``'s RMS over the last 10 s <= 1e-3 rad on
      every joint and below the (tuned) ``slotine-li``'s and ``rbf-nn``'s on every joint.
    """
    rows, tasks = row_names(runs), task_names(runs)
    by = {(r["task"], r["controller"]): r for r in runs}
    table = {c["controller"]: c for c in summarise(league_rows(runs), rows, tasks)}
    out: list[Criterion] = []

    missing = [f"{t}/{c}" for t in tasks for c in rows if (t, c) not in by]
    failed = [f"{r['task']}/{r['controller']}" for r in runs if r["status"] == "failed"]
    n_split = len([t for t in tasks if t not in paper_tasks])
    short = expected_tasks is not None and n_split != expected_tasks
    out.append(Criterion(
        f"complete league on >= {min_tasks} test tasks",
        not missing and not failed and not short and n_split >= min_tasks,
        f"{n_split} test-split tasks" + (f" of {expected_tasks} written" if short else "")
        + (f" + {len(tasks) - n_split} paper tasks" if len(tasks) > n_split else "")
        + f" x {len(rows)} rows; {len(missing)} runs missing, {len(failed)} failed"
        + (f" ({_listed(failed or missing)})" if failed or missing else ""),
        {"split_tasks": n_split, "tasks": len(tasks), "rows": len(rows), "missing": missing, "failed": failed}))

    nf_err = {t: _error(by.get((t, "nf"))) for t in tasks}
    lost = [t for t in tasks if not math.isfinite(nf_err[t])]
    diverged = [t for t in tasks if by.get((t, "nf"), {}).get("status") == "diverged"]
    out.append(Criterion(
        "nf never diverges and tracks every task", "nf" in rows and not lost,
        f"tracks {len(tasks) - len(lost)}/{len(tasks)}, diverged on {len(diverged)}"
        + (f"; lost: {_listed(lost)}" if lost else ""),
        {"tracked": len(tasks) - len(lost), "tasks": len(tasks), "diverged": diverged, "lost": lost}))

    pd_err = {t: _error(by.get((t, "pd"))) for t in tasks}
    not_beaten = [t for t in tasks if not nf_err[t] < pd_err[t]]
    out.append(Criterion(
        "nf beats PD on every task", "nf" in rows and "pd" in rows and not not_beaten,
        f"not below PD on {len(not_beaten)} of {len(tasks)} tasks"
        + (": " + _listed(f"{t} ({_g(nf_err[t])} vs {_g(pd_err[t])})" for t in not_beaten) if not_beaten else ""),
        {"not_beaten": not_beaten, "tasks": len(tasks)}))

    nf_row = table.get("nf", {})
    sl = {c: c if c in confirmed_defaults and c in rows else tuned_row(rows, c, arm)
          for c in ("slotine-li", "slotine-li-composite")}  # a baseline whose defaults won `confirm`: them
    absent = [c for c, label in sl.items() if label is None]
    med = {c: table[label]["median"] for c, label in sl.items() if label is not None}
    p90 = {c: table[label]["p90"] for c, label in sl.items() if label is not None}
    nf_med, nf_p90 = nf_row.get("median"), nf_row.get("p90")
    ok = not absent and nf_med is not None and math.isfinite(nf_med) and all(nf_med < m for m in med.values())
    out.append(Criterion(
        "nf median below the tuned slotine-li's and slotine-li-composite's", ok,
        f"nf {_g(nf_med)}; " + "; ".join(f"{sl[c]} {_g(m)}" for c, m in med.items())
        + (f"; no tuned row for {', '.join(absent)} (run `tune`)" if absent else ""),
        {"nf": nf_med, **{sl[c]: m for c, m in med.items()}, "absent": absent}))
    better = min(p90.values()) if p90 else None
    ok = (not absent and nf_p90 is not None and better is not None and math.isfinite(nf_p90)
          and nf_p90 <= P90_FACTOR * better)
    out.append(Criterion(
        f"nf p90 within {P90_FACTOR:g}x of the better tuned Slotine-Li's p90", ok,
        f"nf {_g(nf_p90)}; better {_g(better)}"
        + (f" ({min(p90, key=lambda c: p90[c])}), ratio {_g(nf_p90 / better)}"
           if better and nf_p90 is not None and better > 0 and math.isfinite(better) else "")
        + (f"; no tuned row for {', '.join(absent)} (run `tune`)" if absent else ""),
        {"nf": nf_p90, "better": better, "absent": absent}))

    if "nf-identified" in rows:
        nominal = nf_identified_prior(arm) == "nominal"
        out.append(Criterion(
            "nf-identified knows no nominal arm", not nominal,
            "its T-S model takes the n-DOF design's consequent prior (each rule pulled toward the nominal arm's "
            "local model): a grey-box model" if nominal else "its T-S model is fitted to the data alone",
            {"consequent_prior": "nominal" if nominal else "none"}))
        nfi_err = {t: _error(by.get((t, "nf-identified"))) for t in tasks}
        beats = [t for t in tasks if nfi_err[t] < pd_err[t]]
        frac = len(beats) / len(tasks) if tasks else 0.0
        out.append(Criterion(
            f"nf-identified beats PD on >= {100 * NFI_BEATS_PD:g} % of the tasks", frac >= NFI_BEATS_PD,
            f"{len(beats)}/{len(tasks)} ({100 * frac:.1f} %)"
            + (": not on " + _listed(t for t in tasks if t not in beats) if len(beats) < len(tasks) else ""),
            {"beats": len(beats), "tasks": len(tasks), "fraction": frac}))
        nfi_med = table["nf-identified"]["median"]
        comp = {c: compared_row(rows, c, arm) for c in ("rbf-nn", "dnn")}
        gone = [c for c, (label, _) in comp.items() if label is None]
        meds = {label: table[label]["median"] for label, _ in comp.values() if label is not None}
        ok = not gone and math.isfinite(nfi_med) and all(nfi_med < m for m in meds.values())
        out.append(Criterion(
            "nf-identified median below rbf-nn's and dnn's", ok,
            f"nf-identified {_g(nfi_med)}; " + "; ".join(f"{label} ({kind}) {_g(table[label]['median'])}"
                                                         for label, kind in comp.values() if label is not None)
            + (f"; not in the league: {', '.join(gone)}" if gone else ""),
            {"nf-identified": nfi_med, **meds, "rows": {c: v[1] for c, v in comp.items()}}))
    else:
        for name in (f"nf-identified beats PD on >= {100 * NFI_BEATS_PD:g} % of the tasks",
                     "nf-identified median below rbf-nn's and dnn's"):
            out.append(Criterion(name, False, "nf-identified is not in the league (not registered here?)"))

    if arm == PAPER_ARM:
        refs = {c: compared_row(rows, c, arm) for c in ("slotine-li", "rbf-nn")}
        bad, parts = [], []
        for t in paper_tasks:
            nf_run = by.get((t, "nf"))
            if nf_run is None or not math.isfinite(_error(nf_run)):
                bad.append(t)
                parts.append(f"{t}: nf {'absent' if nf_run is None else 'did not track'}")
                continue
            nf_rms = [math.inf if v is None else v for v in nf_run["rms_last10"]]
            why = [] if all(v <= PAPER_RMS for v in nf_rms) else [f"above {PAPER_RMS:g}"]
            for c, (label, kind) in refs.items():
                ref = by.get((t, label)) if label else None
                ref_rms = [math.inf if v is None else v for v in ref["rms_last10"]] \
                    if ref and ref.get("rms_last10") and ref["status"] == "ok" else None
                if ref_rms is None:
                    if label is None or ref is None:
                        why.append(f"no {c} run")
                elif not all(a < b for a, b in zip(nf_rms, ref_rms)):
                    why.append(f"not below {label} ({kind}) {'/'.join(_g(v) for v in ref_rms)}")
            if why:
                bad.append(t)
            parts.append(f"{t}: nf {'/'.join(_g(v) for v in nf_rms)}" + (f" ({'; '.join(why)})" if why else ""))
        out.append(Criterion(
            f"paper tasks: nf per-joint last-10 s RMS <= {PAPER_RMS:g} rad and below slotine-li's and rbf-nn's",
            not bad, "; ".join(parts), {"failed": bad, "rows": {c: v[1] for c, v in refs.items()}}))
    return out


def preset_header(path: Path) -> dict:
    """What ``nf-pin tune`` writes on top of a preset: ``command``, ``budget``, ``date`` (text) and the objective's
    ``best`` and ``defaults`` (floats), and ``confirmed`` (True) where ``confirm --write`` added its line; a key is
    absent where its line is (an unreadable file: empty)."""
    out: dict = {}
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError:
        return out
    for line in lines:
        if not line.startswith("#"):
            break
        if line.startswith((CONFIRMED, CONFIRMED_BEFORE)):
            out["confirmed"] = True
        key, _, value = line.removeprefix("#").strip().partition(":")
        value = value.strip()
        if key in ("command", "date"):
            out[key] = value.split(";")[0].strip() if key == "date" else value
        elif key == "trial budget":
            out["budget"] = value
        elif key == "objective":  # "p90 over ... = 100): 0.00306583 (trial 19); defaults 100"
            best, _, defaults = value.rpartition(": ")[2].partition("; defaults ")
            for name, text in (("best", best.split(" (")[0]), ("defaults", defaults)):
                try:
                    out[name] = float(text)
                except ValueError:
                    pass
    return out


def preset_budget(path: Path) -> str | None:
    """The ``# trial budget: ...`` line ``nf-pin tune`` writes on top of a preset, None when it has none."""
    return preset_header(path).get("budget")


def one_budget(presets, rows) -> Criterion:
    """Whether the tuned Slotine-Li rows (and every other preset of the league) were tuned with one budget, as
    their files' headers say."""
    budgets = {p.stem: preset_budget(p) for p in presets}
    tuned = [r for r in rows if r.split("@")[0] in ("slotine-li", "slotine-li-composite") and "@" in r]
    ok = len(tuned) == 2 and len(set(budgets.values())) == 1 and None not in budgets.values()
    if len(set(budgets.values())) == 1:
        detail = f"{next(iter(budgets.values())) or 'no budget line'} ({', '.join(budgets)})"
    else:
        detail = "; ".join(f"{k}: {v or 'no budget line'}" for k, v in budgets.items()) or "no preset in the league"
    if len(tuned) < 2:
        detail += "; a tuned Slotine-Li row is missing"
    return Criterion("every tuned row has the same trial budget", ok, detail, {"budgets": budgets})


# ------------------------------------------------------------------------------ report
def machine() -> str:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{platform.node() or 'unknown host'}: {os.cpu_count()} CPUs{f' ({model})' if model else ''}, "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}")


def git_commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def effort_ratios(bench_dir: Path) -> dict:
    """Row label -> ``{"whole": [...], "after1": [...]}``: the runs' ``effort_ratio_max`` (max_j max_t |tau_j| /
    effort_j) and ``effort_ratio_after1_max`` (the same over t >= 1 s; absent from stores written before the
    column existed) from the league's store table."""
    table = bench_dir / "results.parquet"
    if not table.is_file():
        return {}
    names = set(pq.read_schema(table).names)
    columns = {"whole": "effort_ratio_max", "after1": "effort_ratio_after1_max"}
    columns = {k: c for k, c in columns.items() if c in names}
    t = pq.read_table(table, columns=["controller", *columns.values()]).to_pydict()
    out: dict = {}
    for i, label in enumerate(t["controller"]):
        entry = out.setdefault(label, {"whole": [], "after1": []})
        for kind, column in columns.items():
            value = t[column][i]
            if isinstance(value, (int, float)) and math.isfinite(value):
                entry[kind].append(float(value))
    return out


def _median_max(values: list) -> str:
    v = sorted(values)
    return f"{_g(v[len(v) // 2])}, {_g(v[-1])}" if v else "-"


def league_table(runs: list, effort: dict | None = None) -> list:
    """The league's rows (:func:`summarise`) as Markdown lines; ``effort``: :func:`effort_ratios`."""
    rows, tasks = row_names(runs), task_names(runs)
    lines = ["| row | tracks | diverged | beats PD | median | p90 | worst | peak torque / URDF effort (median, max) "
             "| after 1 s (median, max) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    # max |tau_j| / effort_j over the whole run (the t = 0 transient included) and over t >= 1 s: the suites'
    # plants do not saturate (torque_limit "none"), so this is the torque the controller asked for
    effort = effort or {}
    for c in summarise(league_rows(runs), rows, tasks):
        n = c["runs"]
        tracked = round(c["tracking_fraction"] * n) if n else 0
        div = round(c["diverged_fraction"] * n) if n else 0
        beats = "-" if c["beats_pd_fraction"] is None else f"{100 * c['beats_pd_fraction']:.0f} %"
        e = effort.get(c["controller"], {})
        lines.append(f"| {c['controller']} | {tracked}/{n} | {div} | {beats} | {_g(c['median'])} | {_g(c['p90'])} | "
                     f"{_g(c['worst'])} | {_median_max(e.get('whole', []))} | {_median_max(e.get('after1', []))} |")
    return lines


def _wall(seconds) -> str:
    return "-" if seconds is None else f"{seconds:.0f} s"


def report(args) -> int:
    out = Path(args.out)
    judged = read_json(out / "judge.json").get("arms", {})
    tuned = read_json(out / "tune.json")
    confirmed = read_json(out / "confirm.json")
    arms = args.arms or list(judged)
    verdicts: dict = {}
    sections: list = []
    for arm in arms:
        data = read_json(out / "bench" / f"{arm}.json")
        runs = data.get("runs") or []
        entry = judged.get(arm, {})
        table: list = []
        if not runs:
            crit = [Criterion("league exists", False, f"no league output {out / 'bench' / f'{arm}.json'} "
                                                      "(run `judge`)")]
        else:
            crit = criteria(arm, runs, min_tasks=args.min_tasks, expected_tasks=entry.get("n"),
                            confirmed_defaults=confirmed_defaults(confirmed, arm))
            crit.append(one_budget([Path(f) for f in entry.get("presets", [])], row_names(runs)))
            table = league_table(runs, effort_ratios(out / "bench" / arm))
        verdicts[arm] = crit
        sections += [f"## {arm}", ""]
        if entry:
            sections += [f"{entry.get('n')} test tasks (seed {entry.get('seed')}, {entry.get('duration')} s)"
                         + (f" + {', '.join(entry.get('paper_tasks') or [])}" if entry.get("paper_tasks") else "")
                         + f"; bench wall time {entry.get('wall_s', 0):.0f} s (exit {entry.get('returncode')}, "
                         f"{entry.get('computed')} runs computed, {entry.get('reused')} reused).", ""]
        sections += table + ([""] if table else [])
        sections += ["| criterion | verdict | numbers |", "|---|---|---|"]
        sections += [f"| {c.name} | {'PASS' if c.passed else '**FAIL**'} | {c.detail.replace('|', '/')} |"
                     for c in crit]
        sections.append("")
    failed = {a: [c.name for c in cs if not c.passed] for a, cs in verdicts.items()}
    n_fail = sum(map(len, failed.values()))
    head = ["# Test-split leagues per arm", "",
            "<!-- written by `python experiments/leagues.py report --docs`; do not edit by hand -->", "",
            f"Verdict: **{'every criterion met' if arms and not n_fail else f'{n_fail} criteria not met'}** on "
            f"{len(arms)} arm(s): {', '.join(arms) or 'none'}. Error of a run: the largest joint's RMS over the "
            "last 10 s (rad), infinite for a run that did not track (`nf_pin.league.league.run_error`); "
            "medians and p90 as the league's (`summarise`). Test splits were never tuned on.", "",
            f"Machine: {machine()}; nf-pin at commit {git_commit()}; report written {utc_now()}.", ""]
    small = [f"{a}: {e.get('n')} test tasks of {e.get('duration')} s" for a, e in judged.items()
             if a in arms and (e.get("n", 0) < MIN_TEST_TASKS or e.get("duration") != FULL_DURATION)]
    budget = tuned.get("budget")
    if budget and budget != Budget().to_dict():
        small.append(f"tuning budget {Budget(**budget).text()}")
    if small:
        head += [f"**Not the full-size run** ({'; '.join(small)}): an example of the page, not a verdict.", ""]
    head += ["The criteria judge the `nf` row (what `nf` resolves to on the arm) and the tuned rows "
             "`CONTROLLER@CONTROLLER-ARM` of Slotine-Li (the same budget; the default row where its defaults beat "
             "the preset in the confirmation below); the other `@` rows are shown only.", ""]
    if budget:
        b = Budget(**budget)
        head += [f"Tuning budget (every tuned controller, every arm): {b.text()}.", ""]
    if tuned.get("runs"):
        head += ["| tuned | status | train p90 (best / defaults) | wall time | command |", "|---|---|---|---:|---|"]
        head += [f"| {k} | {v['status']} | {_g(v.get('train_p90'))} / {_g(v.get('train_p90_defaults'))} | "
                 f"{_wall(v.get('wall_s'))} | `{v['command']}` |" for k, v in sorted(tuned["runs"].items())]
        walls = [v["wall_s"] for v in tuned["runs"].values() if v.get("wall_s") is not None]
        head += [f"| total | | | {sum(walls):.0f} s | |", ""]
        kept = sum(v.get("status") == "kept" for v in tuned["runs"].values())
        if kept:
            head += [f"{kept} of these presets were tuned before this record (status `kept`): their command "
                     "and objective are their headers'; the header keeps no wall time, so the total counts the "
                     "tunings run for this page only.", ""]
    if confirmed.get("arms"):
        head += confirmation_table(confirmed, arms, judged)
    if judged:
        head += ["Judging commands:", "", "```sh"]
        head += [c for a in arms for c in judged.get(a, {}).get("commands", [])]
        walls = {a: judged[a].get("wall_s", 0.0) for a in arms if a in judged}
        head += ["```", "", f"Judging wall time: {sum(walls.values()):.0f} s ("
                 + ", ".join(f"{a} {w:.0f} s" for a, w in walls.items()) + ").", ""]
    text = "\n".join(head + sections)
    save(out / "report.md", text)
    if args.docs:
        save(Path(args.docs_path), text)
    for arm, crit in verdicts.items():
        print(f"{arm}: {sum(c.passed for c in crit)}/{len(crit)} criteria met")
        for c in crit:
            print(f"  {'PASS' if c.passed else 'FAIL'}  {c.name}: {c.detail}")
    print(f"wrote {out / 'report.md'}" + (f" and {args.docs_path}" if args.docs else ""))
    if n_fail or not arms:
        print(f"leagues.py: {n_fail} criteria not met" + ("" if arms else " (no arm judged)"), file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------------------------ command line
def _common(p: argparse.ArgumentParser, *, arms_default) -> None:
    p.add_argument("--arms", nargs="+", default=arms_default, metavar="ARM",
                   help=f"arms (default: {' '.join(arms_default) if arms_default else 'every judged arm'})")
    p.add_argument("--out", default=str(OUT_DEFAULT), metavar="DIR", help=f"output folder (default {OUT_DEFAULT})")


def _runs(p: argparse.ArgumentParser) -> None:
    p.add_argument("--presets", default=None, metavar="DIR", help="folder of the tuned presets (default OUT/presets)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on this Dask scheduler (tcp://host:8786)")
    p.add_argument("--jobs", type=int, default=2, metavar="K", help="local worker processes without --scheduler (2)")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="leagues.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="tune|judge|confirm|report")
    t = sub.add_parser("tune", help="tune every controller of --tune on every arm's train split, one budget")
    _common(t, arms_default=list(ARMS))
    t.add_argument("--tune", nargs="+", default=list(TUNED), metavar="NAME", help=f"(default: {' '.join(TUNED)})")
    t.add_argument("--trials", type=int, default=Budget.trials, metavar="N", help="trials per controller (20)")
    t.add_argument("--n-train", type=int, default=Budget.n_train, metavar="M", help="train tasks (8)")
    t.add_argument("--seed", type=int, default=Budget.seed, metavar="S", help="train split and TPE seed (0)")
    t.add_argument("--duration", type=float, default=Budget.duration, metavar="T", help="seconds per run (20)")
    t.add_argument("--retry", action="store_true", help="run again a tuning whose best trial lost a train task")
    _runs(t)
    j = sub.add_parser("judge", help="every controller on every arm's test split (nf-pin bench ARM --tasks DIR)")
    _common(j, arms_default=list(ARMS))
    j.add_argument("--controllers", nargs="+", default=list(JUDGED), metavar="NAME",
                   help=f"(default: {' '.join(JUDGED)})")
    j.add_argument("--preset-controllers", nargs="+", default=list(CONTROLLERS), metavar="NAME",
                   help="whose presets OUT/presets/NAME-ARM.toml join the league (default: any found)")
    j.add_argument("--n", type=int, default=MIN_TEST_TASKS, metavar="N", help=f"test tasks ({MIN_TEST_TASKS})")
    j.add_argument("--seed", type=int, default=1, metavar="S", help="seed of the test split (1)")
    j.add_argument("--duration", type=float, default=FULL_DURATION, metavar="T", help="seconds per run (50)")
    j.add_argument("--no-paper-tasks", action="store_true", help="not the shipped fig2/fig3/fig4 (on every arm)")
    j.add_argument("--force", action="store_true",
                   help="bench --force: take over the arm's league folder when the rows changed (finished runs reused)")
    _runs(j)
    c = sub.add_parser("confirm", help="the tuned presets against their alternatives on a 50-task train split")
    _common(c, arms_default=list(ARMS))
    c.add_argument("--controllers", nargs="+", default=list(TUNED), metavar="NAME",
                   help=f"(default: {' '.join(TUNED)})")
    c.add_argument("--n", type=int, default=Confirmation.n, metavar="N", help=f"train tasks ({Confirmation.n})")
    c.add_argument("--seed", type=int, default=Confirmation.seed, metavar="S", help="seed of the split (0)")
    c.add_argument("--duration", type=float, default=Confirmation.duration, metavar="T", help="seconds per run (50)")
    c.add_argument("--write", action="store_true", help="put a winning NF form into the nf presets")
    _runs(c)
    r = sub.add_parser("report", help="the league tables and the criteria per arm; exit 1 when one fails")
    _common(r, arms_default=None)
    r.add_argument("--docs", action="store_true", help=f"also write {DOCS_PAGE.relative_to(REPO)}")
    r.add_argument("--docs-path", default=str(DOCS_PAGE), metavar="FILE", help=argparse.SUPPRESS)
    r.add_argument("--min-tasks", type=int, default=MIN_TEST_TASKS, metavar="N",
                   help=f"test-split tasks a league needs to count ({MIN_TEST_TASKS})")
    p.epilog = "commands:\n" + "".join(f"  {s.format_usage().removeprefix('usage: ')}"
                                       for s in (t, j, c, r)) + (
        "\njudge runs `nf-pin tasks ARM --split test ...` and `nf-pin bench ARM --tasks OUT/tasks/ARM ...`")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    for name in ("trials", "n_train", "n", "jobs"):
        if getattr(args, name, 1) < 1:
            print(f"leagues.py: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    if getattr(args, "duration", 1.0) <= 0:
        print("leagues.py: --duration must be > 0", file=sys.stderr)
        return 2
    return {"tune": tune, "judge": judge, "confirm": confirm, "report": report}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
