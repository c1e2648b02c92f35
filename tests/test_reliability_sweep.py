"""Sweeps: a spec's relative arm, deep nesting, options a controller does not take, scheduler addresses,
schedulers that never answer or have no worker, and Ctrl-C on a LocalCluster.

Every "server" here listens on 127.0.0.1 only: a real HTTP server (http.server) where a scheduler
is expected, and a real dask scheduler with no worker.
"""

from __future__ import annotations

import http.server
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from test_bad_inputs import SPEC
from test_reliability_sizes import chain_urdf

from nf_pin.cli.main import main
from nf_pin.exceptions import InvalidInputError
from nf_pin.sweep import SweepSpecError, load_spec
from nf_pin.sweep.runner import SCHEDULER_FORMS, scheduler_address

ROOT = Path(__file__).resolve().parents[1]


def _cli(capsys, *argv) -> tuple[int, list[str]]:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, [ln for ln in err.splitlines() if ln.strip()]


# ---------------------------------------------------------------------- the spec
def test_a_relative_arm_is_the_specs_not_the_working_folders(tmp_path, monkeypatch):
    """``arm = "arm.urdf"`` is read beside the spec even when the working folder has an arm.urdf of its own."""
    (tmp_path / "specs").mkdir()
    (tmp_path / "specs" / "arm.urdf").write_text(chain_urdf(3))
    (tmp_path / "arm.urdf").write_text(chain_urdf(2))  # the decoy, in the working folder
    spec_path = tmp_path / "specs" / "spec.toml"
    spec_path.write_text(SPEC.replace('"two_link"', '"arm.urdf"').replace("[0.0, 4.0]", "[0.0]"))
    monkeypatch.chdir(tmp_path)
    spec = load_spec(spec_path)
    assert spec.n == 3 and spec.arm == str((tmp_path / "specs" / "arm.urdf").resolve())
    (tmp_path / "specs" / "arm.urdf").unlink()
    with pytest.raises(SweepSpecError, match="specs/arm.urdf"):  # the spec's, named; not the decoy
        load_spec(spec_path)


@pytest.mark.parametrize("depth", [17, 10_000])
def test_deeply_nested_specs_are_one_line(tmp_path, capsys, depth):
    path = tmp_path / "deep.toml"
    path.write_text(SPEC + "\n[options.pd]\nK = " + "[" * depth + "1.0" + "]" * depth + "\n")
    code, lines = _cli(capsys, "sweep", path, "--out", tmp_path / "out", "--serial", "--quiet")
    assert code == 2 and len(lines) == 1 and "nested" in lines[0] and "16" in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("table, key, words", [
    # no such option of the PD controller: the resolver's line, with the names it takes
    ("[options.pd]\nKp = 5.0", "options.pd.Kp", "unknown setting 'Kp' of pd: use one of K, r"),
    ("[options.pd]\nscenario = 1.0", "options.pd.scenario", "sweep itself"),   # the factory's own keyword
    ("[options.pd-gravity]\nmodel = 1.0", "options.pd-gravity.model", "sweep itself"),
])
def test_options_a_controller_does_not_take_are_the_specs_error(tmp_path, capsys, table, key, words):
    """Caught by the spec check (exit 2, one line naming the key), not as half the points failing."""
    path = tmp_path / "spec.toml"
    path.write_text(SPEC + "\n" + table + "\n")
    code, lines = _cli(capsys, "sweep", path, "--out", tmp_path / "out", "--serial", "--quiet", "--no-figure")
    assert code == 2 and len(lines) == 1 and key in lines[0] and words in lines[0], lines
    assert not (tmp_path / "out").exists()  # before any point ran


def test_an_nf_option_is_checked_against_the_controller():
    spec = SPEC.replace('controllers = ["pd", "pd-gravity"]', 'controllers = ["pd", "nf"]')
    import tomllib

    from nf_pin.sweep import SweepSpec

    data = tomllib.loads(spec + "\n[options.nf]\nsigmaa = 0.1\n")
    with pytest.raises(SweepSpecError, match=r"options\.nf\.sigmaa.*sigma"):
        SweepSpec.from_dict(data)
    SweepSpec.from_dict(tomllib.loads(spec + "\n[options.nf]\nsigma = 0.1\n"))  # a real option passes


# ---------------------------------------------------------------------- scheduler addresses
@pytest.mark.parametrize("address", ["", "   ", "notaurl", "http://127.0.0.1:1", "https://host:8787/status",
                                     "tcp://[::1", "tcp://host", "tcp://host:99999", "tcp://host:8786/path"])
def test_bad_scheduler_addresses_are_one_line(address, tmp_path, capsys):
    with pytest.raises(InvalidInputError, match="accepted|give a dask scheduler"):
        scheduler_address(address)
    (tmp_path / "spec.toml").write_text(SPEC)
    code, lines = _cli(capsys, "sweep", tmp_path / "spec.toml", "--out", tmp_path / "out", "--scheduler", address,
                       "--quiet")
    assert code == 2 and len(lines) == 1 and SCHEDULER_FORMS in lines[0], lines


def test_good_scheduler_addresses():
    assert scheduler_address("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert scheduler_address("tcp://[::1]:8786") == "tcp://[::1]:8786"
    assert scheduler_address(" tls://host.example:8786 ") == "tls://host.example:8786"


@pytest.mark.parametrize("value", ["nan", "inf", "0", "-1"])
def test_scheduler_timeout_must_be_finite_and_positive(value, tmp_path, capsys):
    (tmp_path / "spec.toml").write_text(SPEC)
    code, lines = _cli(capsys, "sweep", tmp_path / "spec.toml", "--out", tmp_path / "out", "--scheduler",
                       "127.0.0.1:1", "--scheduler-timeout", value, "--quiet")
    assert code == 2 and len(lines) == 1 and "--scheduler-timeout" in lines[0], lines


# ---------------------------------------------------------------------- schedulers that do not serve
@pytest.fixture
def http_server():
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args) -> None:  # dask's handshake is a "bad request" line per try
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.slow  # ~3 s (a real process, mount, server or run)
def test_a_web_server_as_scheduler_is_refused_within_the_timeout(http_server, tmp_path, capsys):
    (tmp_path / "spec.toml").write_text(SPEC)
    start = time.perf_counter()
    code, lines = _cli(capsys, "sweep", tmp_path / "spec.toml", "--out", tmp_path / "out", "--scheduler",
                       http_server, "--scheduler-timeout", "2", "--quiet")
    took = time.perf_counter() - start
    assert code == 2 and len(lines) == 1 and http_server in lines[0], lines
    assert took < 30, f"{took:.1f} s"  # bounded by --scheduler-timeout (+1 s), far from the old hang


@pytest.mark.slow  # ~3 s (a real process, mount, server or run)
def test_a_scheduler_without_workers_is_refused_within_the_timeout(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, host="127.0.0.1", protocol="tcp://",
                                  dashboard_address=":0") as cluster:
        (tmp_path / "spec.toml").write_text(SPEC)
        code, lines = _cli(capsys, "sweep", tmp_path / "spec.toml", "--out", tmp_path / "out", "--scheduler",
                           cluster.scheduler_address, "--scheduler-timeout", "2")
    assert code == 2 and "no dask worker joined" in lines[-1] and "2 s" in lines[-1], lines
    assert sum("error" in ln for ln in lines) == 1


# ---------------------------------------------------------------------- Ctrl-C
@pytest.mark.slow  # a real LocalCluster of 2 workers in a real process (~15 s)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_ctrl_c_on_a_local_cluster_sweep_prints_one_line(tmp_path, sig):
    """SIGINT (what a terminal's Ctrl-C does) or SIGTERM to the whole process group while the workers run
    points: "interrupted", exit 130, and no traceback or leaked-resource warning from any worker."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace("duration = 1.0", "duration = 200.0"))
    proc = subprocess.Popen([sys.executable, "-m", "nf_pin.cli.main", "sweep", str(spec), "--out", str(tmp_path / "o"),
                             "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, cwd=ROOT)
    try:
        deadline = time.time() + 120
        parts = tmp_path / "o" / "parts"
        while time.time() < deadline and not (parts.is_dir() and any(parts.iterdir())) and proc.poll() is None:
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        assert parts.is_dir() and any(parts.iterdir()), "no point finished"
        os.killpg(proc.pid, sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err and "Warning" not in err, err
    assert err.strip().splitlines()[-1].endswith("interrupted"), err


_HOLDER = """
import sys, time
from pathlib import Path
from nf_pin.atomic import lock_folder
lock_folder(sys.argv[1], Path(sys.argv[1]) / ".nf-pin-lock")
print("locked", flush=True)
time.sleep(60)
"""


def test_a_second_sweep_into_a_locked_folder_is_refused(tmp_path, capsys):
    """While another process holds the folder (as a sweep does from its start to its end), a sweep into it is
    refused in one line naming that process; once it has gone, the sweep runs and leaves no lock file."""
    (tmp_path / "spec.toml").write_text(SPEC.replace("[0.0, 4.0]", "[0.0]"))
    out = tmp_path / "out"
    argv = ["sweep", tmp_path / "spec.toml", "--out", out, "--serial", "--quiet", "--no-figure"]
    assert _cli(capsys, *argv, "--limit", "1")[0] == 0  # a first, partial run: the folder is a sweep's
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        code, lines = _cli(capsys, *argv)
        assert code == 2 and len(lines) == 1 and f"another nf-pin run (process {holder.pid})" in lines[0], lines
    finally:
        holder.kill()
        holder.wait(timeout=10)
    assert _cli(capsys, *argv)[0] == 0
    assert not (out / ".nf-pin-lock").exists()
