"""`nf-pin reproduce` end to end on a short duration: every file, and atomic replacement."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc

import pytest

from nf_pin.arm import Arm
from nf_pin.cli.main import main
from nf_pin.fuzzy import TSModel
from nf_pin.reproduce import _run
from nf_pin.runner import Job, make_controller, run_job
from nf_pin.simulation import paper_scenario

EXPECTED = ["fig2.png", "fig3.png", "fig4.png", "comparison_fig2.png", "comparison_fig3.png",
            "comparison_fig4.png", "torques_fig2.png", "torques_fig3.png", "torques_fig4.png",
            "metrics.json", "metrics.csv", "report.md", "report.html", "fig2.html", "fig3.html", "fig4.html",
            "model_nf.npz", "model_nf-paper.npz"]


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "nf_pin.cli.main", *args], capture_output=True, text=True,
                          timeout=kw.pop("timeout", 600), **kw)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "results"
    proc = _cli("reproduce", "--out", str(out), "--duration", "2", "--fps", "10")
    assert proc.returncode == 0, proc.stderr
    return out, proc


@pytest.mark.slow
def test_reproduce_writes_every_file(short_run):
    out, proc = short_run
    names = sorted(p.name for p in out.iterdir())
    for name in EXPECTED:
        assert name in names, f"{name} missing from {names}"
    for name in EXPECTED:
        assert (out / name).stat().st_size > 0, name
    for png in [n for n in EXPECTED if n.endswith(".png")]:
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # no temporary folder left beside the results
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(".results")]
    assert leftovers == []


@pytest.mark.slow
def test_metrics_cover_every_scenario_and_controller(short_run):
    out, _ = short_run
    data = json.loads((out / "metrics.json").read_text())
    pairs = {(r["scenario"], r["controller"]) for r in data["runs"]}
    from nf_pin.reproduce import DEFAULT_CONTROLLERS

    assert pairs == {(s, c) for s in ("fig2", "fig3", "fig4") for c in DEFAULT_CONTROLLERS}
    for r in data["runs"]:
        assert len(r["rms_last10"]) == 2 and all(x >= 0 for x in r["rms_last10"])
    rows = (out / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(pairs)
    report = (out / "report.md").read_text()
    for needle in ("## Metrics", "## The paper's claims, measured", "Gain condition (30)", "fig2.png", "56"):
        assert needle in report, needle


@pytest.mark.slow
def test_interrupted_run_leaves_previous_results_intact(short_run):
    out, _ = short_run
    before = {p.name: (p.stat().st_mtime_ns, p.stat().st_size) for p in out.iterdir()}
    # Ctrl-C as at a terminal: a suite started in the background by a non-interactive shell inherits SIGINT
    # ignored, and an ignored SIGINT stays ignored in the child (Python then installs no KeyboardInterrupt)
    proc = subprocess.Popen([sys.executable, "-m", "nf_pin.cli.main", "reproduce", "--out", str(out),
                             "--duration", "200", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.time() + 120
        partial = []
        while time.time() < deadline and not partial:
            partial = [p for p in out.parent.iterdir() if p.name.startswith(".results.partial-")]
            time.sleep(0.2)
        assert partial, "the run never started writing its temporary folder"
        time.sleep(1.0)
        assert proc.poll() is None, "the run finished before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)  # measured: 0.7-0.8 s with an empty numba cache
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    after = {p.name: (p.stat().st_mtime_ns, p.stat().st_size) for p in out.iterdir()}
    assert after == before
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".results.partial-")]


@pytest.mark.slow
def test_bad_input_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for args in (["--arm", "no_such_arm"], ["--duration", "-1"], ["--controllers", "bogus"],
                 ["--out", str(blocker)]):
        proc = _cli("reproduce", "--out", str(tmp_path / "r"), *args, timeout=120) if "--out" not in args else \
            _cli("reproduce", *args, timeout=120)
        assert proc.returncode == 2, (args, proc.stderr)
        assert "Traceback" not in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


QUICK = ["--duration", "2", "--controllers", "pd", "--scenarios", "fig2", "--no-animation", "--quiet"]


def test_refuses_a_folder_it_did_not_write_in_process(tmp_path, capsys):
    """The fast tier's `nf-pin reproduce` (in process; the same refusal as a real process is slow below)."""
    d = tmp_path / "d"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    assert main(["reproduce", "--out", str(d), *QUICK]) == 2
    err = capsys.readouterr().err
    assert "not empty and was not written by nf-pin" in err and "thesis.tex" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert sorted(p.name for p in d.iterdir()) == ["thesis.tex"]
    assert (d / "thesis.tex").read_text() == "precious"


@pytest.mark.slow
def test_refuses_a_folder_it_did_not_write(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    proc = _cli("reproduce", "--out", str(d), *QUICK, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "not empty and was not written by nf-pin" in proc.stderr and "thesis.tex" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert sorted(p.name for p in d.iterdir()) == ["thesis.tex"]
    assert (d / "thesis.tex").read_text() == "precious"


@pytest.mark.slow
def test_rerun_replaces_only_its_own_files(tmp_path):
    d = tmp_path / "results"
    assert _cli("reproduce", "--out", str(d), *QUICK, timeout=300).returncode == 0
    first = sorted(p.name for p in d.iterdir())
    assert ".nf-pin-manifest.json" in first and "metrics.json" in first
    (d / "notes.txt").write_text("mine")  # a user's file beside the results
    (d / "fig2.png").write_bytes(b"stale")
    proc = _cli("reproduce", "--out", str(d), *QUICK, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (d / "notes.txt").read_text() == "mine"
    assert (d / "fig2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in d.iterdir()) == sorted(first + ["notes.txt"])


@pytest.mark.slow
def test_sigkill_leaves_no_worker_and_the_next_run_cleans_up(tmp_path):
    psutil = pytest.importorskip("psutil")  # installed with dask.distributed
    d = tmp_path / "results"
    proc = subprocess.Popen([sys.executable, "-m", "nf_pin.cli.main", "reproduce", "--out", str(d), "--duration", "40",
                             "--no-animation", "--quiet", "--jobs", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        parent = psutil.Process(proc.pid)
        deadline = time.time() + 240
        workers = []
        while time.time() < deadline and len(workers) < 2:
            workers = [c for c in parent.children(recursive=True) if "python" in c.name().lower()]
            time.sleep(0.2)
        assert len(workers) >= 2, "the run never started its worker processes"
        partial = [p for p in tmp_path.iterdir() if p.name.startswith(".results.partial-")]
        assert partial, "no staging folder while the run is under way"
        proc.kill()
        proc.wait(timeout=30)
        gone, alive = psutil.wait_procs(workers, timeout=20)
        assert not alive, f"worker processes outlived their parent: {[p.pid for p in alive]}"
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not d.exists() or not any(p.name.endswith(".json") for p in d.iterdir())  # nothing half-written
    assert _cli("reproduce", "--out", str(d), *QUICK, timeout=300).returncode == 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".results.partial-")]


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:the T-S model has no arm fingerprint")
def test_default_nf_run_records_no_state_and_keeps_condition_30():
    # the default nf's x-hat follows the reference: condition (30) from the plain result (x-hat in
    # closed form) equals the one read from the recorded states, and the run allocates no state record
    job = Job(arm="two_link", scenario="fig3", controller="nf", duration=1.0,
              model="tests/data/reference_nf_model.npz", gain_condition=True)
    _run(job)  # kernels loaded
    peaks, outcomes = [], []
    for fn in (_run, run_job):
        tracemalloc.start()
        outcomes.append(fn(job))
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    mine, recorded = (o.gain_condition for o in outcomes)
    assert mine["holds"] == recorded["holds"] and mine["K_m"] == recorded["K_m"]
    for key in ("V_max", "rhs", "margin", "M_G"):
        assert mine[key] == pytest.approx(recorded[key], rel=1e-10), key
    # run_job records z at every one of the 1000 steps: at least 0.8 x 1000 x the state's numbers x 8 bytes more
    # than the plain run (the default's 242 numbers on this arm: 1.9 MB; measured 3.4 MB)
    arm = Arm.load("two_link")
    nz = make_controller("nf", arm, model=TSModel.load(job.model), scenario=paper_scenario("fig3", arm)).state_size
    assert peaks[1] - peaks[0] > 0.8 * 1000 * nz * 8, (peaks, nz)
    assert outcomes[0].result.controller_states is None


@pytest.mark.parametrize("controller", ["nf", "slotine-li"])
def test_the_recorded_settings_are_what_the_run_builds(two_link, reference_model, controller):
    """report.md's "settings" line: the job's make_controller(c, arm, **options) resolves the shipped preset of
    the arm under the run's options (its values, e.g. nf-two_link's K and composite.memory = 0), not the
    controller's own preset alone."""
    from nf_pin.reproduce import ReproduceConfig, _options, _settings

    config = ReproduceConfig(out="unused", controllers=(controller,))
    built = make_controller(controller, two_link, scenario=paper_scenario("fig2", two_link, duration=1.0),
                            model=reference_model if controller == "nf" else None, **_options(config, controller))
    assert _settings(config, two_link, controller).to_dict() == built.resolved_settings.to_dict()
    if controller == "nf":
        assert _settings(config, two_link, controller).composite.memory == 0.0  # the preset's gradient form


def test_the_first_batch_compiles_each_shared_kernel_in_one_worker(monkeypatch, tmp_path):
    """The order of the first batch (a fresh install's compilations): the identification of the NF kernel with
    terms first (it compiles the identification's kernels and the law's shared parts), then the first scenario's
    runs without a model, then the other NF kernel's identification, then the rest; an identification whose kernel
    an earlier one compiles after every run."""
    import nf_pin.reproduce as rep

    seen: list = []

    class Stop(Exception):
        pass

    def capture(calls, **kw):
        seen.extend(calls)
        raise Stop

    monkeypatch.setattr(rep, "run_batch", capture)
    config = rep.ReproduceConfig(out=tmp_path / "out", duration=1.0)
    with pytest.raises(Stop):
        rep._batches(config, tmp_path, rep.Progress(1, enabled=False))
    what = [(kind, arg.controller + "/" + arg.scenario if kind == "run" else (arg[2] if kind == "identify" else ""))
            for kind, arg in seen]
    first_free = [w for k, w in what if k == "run" and w.endswith("/" + config.scenarios[0])]
    assert what[0] == ("identify", "nf")  # the default: the law with terms
    assert [w for _, w in what[1:1 + len(first_free)]] == first_free
    assert what[1 + len(first_free)] == ("identify", "nf-paper")  # the law without terms
    assert what[-1] == ("identify", "nf-identified")  # nf's kernel, compiled by then
    assert sum(k == "verify" for k, _ in what) == 1
    assert len([w for k, w in what if k == "run"]) == len(config.scenarios) * sum(
        not rep.CONTROLLERS[c].needs_model for c in config.controllers)
