"""Where results go: device nodes, FIFOs, sockets, link loops, mount points, concurrent runs, reruns.

Each case runs the real CLI (in-process, or as real processes where two runs meet) on real
file-system objects: a character device made with ``mknod`` (root), a FIFO, a bound UNIX socket,
a tmpfs mount (root) and a read-only one.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from nf_pin.atomic import MANIFEST, OwnedFolder, check_output_path, write_atomically
from nf_pin.cli.main import main
from nf_pin.exceptions import OutputError

QUICK = ["--duration", "0.2", "--controllers", "pd", "--scenarios", "fig2", "--no-animation", "--quiet"]


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@contextlib.contextmanager
def _tmpfs(path: Path, *options: str):
    """A tmpfs mounted at ``path`` (root only; the test is skipped where mount is refused)."""
    path.mkdir(exist_ok=True)
    opts = ",".join(("size=64m", *options))
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def _specials(tmp: Path) -> dict:
    """A FIFO, a bound UNIX socket and (as root) a character device like /dev/null, in ``tmp``."""
    made = {}
    os.mkfifo(tmp / "fifo.npz")
    made["fifo.npz"] = stat.S_ISFIFO
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(tmp / "sock.npz"))
    made["sock.npz"] = stat.S_ISSOCK
    try:
        os.mknod(tmp / "devnull.npz", 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        made["devnull.npz"] = stat.S_ISCHR
    except PermissionError:
        pass  # not root: the FIFO and the socket still run
    return made


# ---------------------------------------------------------------------- non-regular targets
def test_device_fifo_socket_are_refused_and_left_as_they_are(tmp_path, capsys):
    """identify --out on each: exit 2 before any work, one line naming the kind; the node is still that node."""
    made = _specials(tmp_path)
    os.symlink(tmp_path / "fifo.npz", tmp_path / "link_to_fifo.npz")
    made["link_to_fifo.npz"] = stat.S_ISFIFO
    kinds = {stat.S_ISFIFO: "a FIFO", stat.S_ISSOCK: "a socket", stat.S_ISCHR: "a character device"}
    for name, is_kind in made.items():
        code, _, err = _run(capsys, "identify", "two_link", "--samples", "60", "--rules", "2",
                            "--out", tmp_path / name)
        line = _one_line(err)
        assert code == 2 and kinds[is_kind] in line and "regular file" in line, line
        assert is_kind(os.stat(tmp_path / name).st_mode), f"{name} was replaced"
        with pytest.raises(OutputError, match="not a regular file"):
            write_atomically(tmp_path / name, b"x")
        assert is_kind(os.stat(tmp_path / name).st_mode)
    code, _, err = _run(capsys, "animate", "two_link", "--duration", "0.1", "--out", tmp_path / "fifo.html") \
        if os.mkfifo(tmp_path / "fifo.html") is None else (0, "", "")
    assert code == 2 and "a FIFO" in _one_line(err)


def test_a_symlink_loop_is_one_line(tmp_path, capsys):
    os.symlink("loop.npz", tmp_path / "loop.npz")
    code, _, err = _run(capsys, "identify", "two_link", "--out", tmp_path / "loop.npz")
    assert code == 2 and "loops" in _one_line(err)
    os.symlink("loopdir", tmp_path / "loopdir")
    code, _, err = _run(capsys, "reproduce", "--out", tmp_path / "loopdir", *QUICK)
    assert code == 2 and "symbolic links" in _one_line(err)


def test_regular_files_and_dangling_links_are_still_written(tmp_path):
    target = tmp_path / "m.npz"
    write_atomically(target, b"one")
    write_atomically(target, b"two")
    assert target.read_bytes() == b"two" and stat.S_ISREG(os.lstat(target).st_mode)
    os.symlink(tmp_path / "nowhere.npz", tmp_path / "dangling.npz")
    assert check_output_path(tmp_path / "dangling.npz") == tmp_path / "dangling.npz"


# ---------------------------------------------------------------------- other file systems
@pytest.mark.slow  # ~3 s (a real process, mount, server or run)
def test_out_on_a_mount_point_is_written_there(tmp_path, capsys):
    """--out an (empty) tmpfs mount point: staged on the mount itself, so the moves never cross devices."""
    with _tmpfs(tmp_path / "mnt") as mnt:
        assert os.stat(mnt).st_dev != os.stat(tmp_path).st_dev
        code, _, err = _run(capsys, "reproduce", "--out", mnt, *QUICK)
        assert code == 0, err
        names = sorted(p.name for p in mnt.iterdir())
        assert {"report.md", "metrics.json", "fig2.png", MANIFEST} <= set(names), names
        assert not [n for n in names if ".partial-" in n], names  # no staging left behind
        code, _, err = _run(capsys, "reproduce", "--out", mnt, *QUICK)  # a rerun into the mount point
        assert code == 0, err
        assert sorted(p.name for p in mnt.iterdir()) == names


def test_a_read_only_mount_is_refused_before_the_work(tmp_path, capsys):
    with _tmpfs(tmp_path / "ro", "ro") as ro:
        start = time.perf_counter()
        code, _, err = _run(capsys, "reproduce", "--out", ro, *QUICK)
        line = _one_line(err)
        assert code == 2 and "cannot write" in line and "Read-only" in line, line
        assert "verified" not in err  # refused before the first step
        code, _, err = _run(capsys, "identify", "two_link", "--out", ro / "m.npz")
        assert code == 2 and "cannot write" in _one_line(err)
        assert time.perf_counter() - start < 30  # (a bound on a hang, not a speed target)


# ---------------------------------------------------------------------- reruns and concurrent runs
def _fill(folder: OwnedFolder, **files: str) -> list[Path]:
    with folder.staging() as tmp:
        for name, text in files.items():
            (tmp / name).write_text(text)
    return folder.commit(tmp)


def test_a_rerun_keeps_the_earlier_runs_other_files(tmp_path):
    """fig3/fig4 of an earlier, larger run stay (and stay listed as nf-pin's); rewritten files are replaced."""
    out = tmp_path / "r"
    _fill(OwnedFolder(out, kind="reproduce"), **{"fig2.png": "a", "fig3.png": "a", "report.md": "a"})
    folder = OwnedFolder(out, kind="reproduce")
    _fill(folder, **{"fig2.png": "b", "report.md": "b"})
    assert folder.kept == ["fig3.png"]
    assert {p.name: p.read_text() for p in out.iterdir() if p.name != MANIFEST} == \
        {"fig2.png": "b", "fig3.png": "a", "report.md": "b"}
    assert json.loads((out / MANIFEST).read_text())["files"] == ["fig2.png", "fig3.png", "report.md"]
    (out / "fig3.png").unlink()  # the user removed a kept file: it leaves the manifest
    _fill(OwnedFolder(out, kind="reproduce"), **{"fig2.png": "c"})
    assert json.loads((out / MANIFEST).read_text())["files"] == ["fig2.png", "report.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no lock file or staging folder left beside it


_HOLDER = """
import sys, time
from nf_pin.atomic import OwnedFolder
folder = OwnedFolder(sys.argv[1], kind="reproduce")
print("locked", flush=True)
time.sleep(60)
"""


@pytest.mark.slow  # ~3 s (a real process, mount, server or run)
def test_a_second_run_into_a_locked_folder_is_refused(tmp_path, capsys):
    """Another process holds DIR (as a run does from its check to its last move): reproduce is refused in one
    line naming that process; once it has gone, the same command runs."""
    out = tmp_path / "r"
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        code, _, err = _run(capsys, "reproduce", "--out", out, *QUICK)
        line = _one_line(err)
        assert code == 2 and "another nf-pin run" in line and f"process {holder.pid}" in line, line
    finally:
        holder.kill()
        holder.wait(timeout=10)
    code, _, err = _run(capsys, "reproduce", "--out", out, *QUICK)
    assert code == 0, err


@pytest.mark.slow  # two real `nf-pin reproduce` processes (~15 s)
def test_two_reproduce_processes_into_one_folder(tmp_path):
    """The first run writes DIR; the second, started while the first is under way, exits 2 with one line and
    the folder holds exactly the first run's files."""
    out = tmp_path / "r"
    first = subprocess.Popen([sys.executable, "-m", "nf_pin.cli.main", "reproduce", "--out", str(out),
                              "--duration", "3", "--controllers", "pd", "pd-gravity", "--scenarios", "fig2", "fig3",
                              "--no-animation", "--quiet", "--jobs", "1"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not list(tmp_path.glob(".r.partial-*")):
            time.sleep(0.1)
        assert list(tmp_path.glob(".r.partial-*")), "the first run never started staging"
        second = subprocess.run([sys.executable, "-m", "nf_pin.cli.main", "reproduce", "--out", str(out), *QUICK],
                                capture_output=True, text=True, timeout=120)
        assert first.poll() is None, "the first run ended before the second could meet it"
        assert second.returncode == 2 and "another nf-pin run" in _one_line(second.stderr)
        assert first.wait(timeout=240) == 0, first.stderr.read()
    finally:
        if first.poll() is None:
            first.kill()
    files = json.loads((out / MANIFEST).read_text())["files"]
    assert "fig3.png" in files and "comparison_fig3.png" in files  # the first run's, whole
