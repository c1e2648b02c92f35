"""experiments/: every script parses its command line; three of them run end to end on 0.5-1 s."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

EXPERIMENTS = REPO / "experiments"
SCRIPTS = sorted(p.name for p in EXPERIMENTS.glob("*.py") if not p.name.startswith("_"))
PNG = b"\x89PNG\r\n\x1a\n"
#: The one script whose ``--help`` runs in the fast tier (each is a 2-6 s subprocess): it catches a
#: broken import of the shared experiment code; the other scripts' ``--help`` runs are slow.
FAST_HELP = "fig2.py"


def _run(script: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(EXPERIMENTS / script), *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


def test_every_paper_figure_and_ablation_has_a_script():
    expected = {"fig2.py", "fig3.py", "fig4.py", "ablation_fit.py", "ablation_kappa.py", "ablation_xhat0.py",
                "ablation_premise.py", "ablation_rate_scale.py", "ndof_ur5.py", "ndof_panda.py"}
    assert expected <= set(SCRIPTS), sorted(expected - set(SCRIPTS))
    readme = (EXPERIMENTS / "README.md").read_text()
    for name in SCRIPTS:
        assert name in readme, f"experiments/README.md does not list {name}"


@pytest.mark.parametrize("script", [pytest.param(s, marks=() if s == FAST_HELP else pytest.mark.slow)
                                    for s in SCRIPTS])
def test_script_parses_help(script):
    proc = _run(script, "--help", timeout=60)
    assert proc.returncode == 0, proc.stderr
    for option in ("--duration", "--out", "--jobs"):
        assert option in proc.stdout, f"{script} --help lacks {option}"
    # what it runs on: the paper's scenarios, or a folder of task files (nf-pin tasks)
    assert "--scenarios" in proc.stdout or "--tasks" in proc.stdout, f"{script} --help lacks --scenarios/--tasks"


def _assert_png(path: Path) -> None:
    assert path.is_file(), f"{path} missing"
    assert path.read_bytes()[:8] == PNG, f"{path} is not a PNG"


@pytest.mark.slow
def test_ablation_writes_table_figures_and_json(tmp_path):
    out = tmp_path / "xhat0"
    proc = _run("ablation_xhat0.py", "--duration", "1", "--scenarios", "fig2", "fig4", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for s in ("fig2", "fig4"):
        _assert_png(out / f"comparison_{s}.png")
    data = json.loads((out / "results.json").read_text())
    labels = [v["label"] for v in data["variants"]]
    assert len(labels) == 4 and labels[0].startswith("nf (default")
    assert len(data["runs"]) == 4 * 2
    for run in data["runs"]:
        assert len(run["metrics"]["rms_first10"]) == 2 and run["metrics"]["duration"] == 1.0
    options = {r["label"]: r["parameters"]["xhat0"] for r in data["runs"]}
    assert options["nf, xhat(0) = x(0)"] == "plant" and options["nf-paper, xhat(0) = x_d(0)"] == "desired"
    assert len(data["models"]) == 2  # nf's and nf-paper's identification settings
    table = (out / "table.md").read_text()
    assert "| nf (default: xhat(0) = x_d(0)) |" in table and "fig4 last 10 s" in table
    assert "| variant |" in proc.stdout  # the table is printed too


@pytest.mark.slow
def test_figure_script_writes_the_papers_figure_comparison_metrics_and_animation(tmp_path):
    out = tmp_path / "fig3"
    proc = _run("fig3.py", "--duration", "1", "--controllers", "nf", "pd", "--fps", "5", "--jobs", "1",
                "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for name in ("fig3.png", "comparison_fig3.png", "torques_fig3.png"):
        _assert_png(out / name)
    assert (out / "fig3.html").stat().st_size > 1000
    metrics = json.loads((out / "metrics.json").read_text())
    assert {(r["scenario"], r["controller"]) for r in metrics["runs"]} == {("fig3", "nf"), ("fig3", "pd")}
    assert "| controller |" in (out / "table.md").read_text()
    assert json.loads((out / "model_quality.json").read_text())["model_nf.npz"]["rules"] == 8


@pytest.mark.slow
def test_ndof_script_runs_on_the_ur5(tmp_path):
    out = tmp_path / "ur5"
    proc = _run("ndof_ur5.py", "--duration", "0.5", "--scenarios", "fig2", "--controllers", "nf", "pd",
                "--no-animation", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    _assert_png(out / "fig2.png")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["arm"] == "ur5"
    for run in metrics["runs"]:
        assert len(run["rms_first10"]) == 6 and not run["diverged"], run["controller"]
    quality = json.loads((out / "model_quality.json").read_text())
    assert quality["model_nf.npz"]["rules"] == 8
