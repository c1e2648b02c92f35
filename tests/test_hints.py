"""Every command a hint of the CLI prints runs as printed (in a scratch folder: hints may write files)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import example_robot_data as erd
import pytest

from nf_pin.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def _hints(text: str) -> list[list[str]]:
    """The `nf-pin ...` commands quoted in ``text``, as argument lists (without ``nf-pin``)."""
    return [shlex.split(cmd)[1:] for cmd in re.findall(r"`(nf-pin [^`]+)`", text)]


def _lock_hint(text: str) -> list[str]:
    found = re.search(r"--lock-joints ((?:[\w-]+ ?)+)", text)
    assert found, text
    return found.group(1).split()


@pytest.mark.slow  # two identifications: about 15 s
def test_every_hint_runs_as_printed(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("NF_PIN_CACHE", str(tmp_path / "cache"))
    ran = []

    def run(argv) -> int:
        ran.append(argv)
        code = main(argv)
        capsys.readouterr()
        return code

    # identify on a URDF given by path, with locked joints: its --for hint keeps the path and the locks
    urdf = str(ROOT / "urdf" / "two_link.urdf")
    main(["identify", urdf, "--lock-joints", "joint2", "--samples", "120", "--out", "m.npz"])
    out = capsys.readouterr().out
    [hint] = _hints(out)
    assert hint[:4] == ["identify", urdf, "--lock-joints", "joint2"]
    assert run(hint) in (0, 1)  # ran (a verdict), not refused as bad input (2)

    # simulate --model refused (a model for the other NF variant): its identify hint
    assert main(["simulate", urdf, "--lock-joints", "joint2", "--controller", "nf-paper", "--model", "m.npz",
                 "--duration", "2.5"]) == 2
    err = capsys.readouterr().err
    [hint] = _hints(err)
    assert hint[:4] == ["identify", urdf, "--lock-joints", "joint2"] and run(hint) in (0, 1)

    # a model from the cache: the cache hints; V_max: the verify command that checks condition (30)
    assert main(["simulate", "two_link", "--duration", "2.5"]) == 0
    captured = capsys.readouterr()
    printed = _hints(captured.out)
    [verify] = [h for h in printed if h[0] == "verify"]
    assert verify[:2] == ["verify", "two_link"] and "--v-max" in verify and run(verify) in (0, 1)
    [config] = [h for h in printed if h[0] == "config"]  # the settings line: where the run's settings are printed
    assert config[:2] == ["config", "two_link"] and run(config) == 0
    assert len(printed) == 2, printed
    for hint in _hints(captured.err):
        assert run(hint) == 0

    # the Panda's URDF by path: the mimic finger's lock hint leaves no prismatic joint (verify holds)
    panda = str(Path(erd.getModelPath("panda_description/urdf/panda.urdf")) / "panda_description/urdf/panda.urdf")
    assert main(["verify", panda, "--samples", "3"]) == 2
    locks = _lock_hint(capsys.readouterr().err)
    assert run(["verify", panda, "--samples", "3", "--lock-joints", *locks]) == 0

    # a joint that moves no mass: its lock hint
    text = Path(urdf).read_text()
    massless = tmp_path / "massless.urdf"
    link2 = text.index('<link name="link2"')
    end = text.index("</link>", link2)
    inertial = re.search(r"<inertial>.*?</inertial>", text[link2:end], flags=re.S)
    massless.write_text(text[:link2] + text[link2:end].replace(inertial.group(0), "") + text[end:])
    assert main(["verify", str(massless), "--samples", "3"]) == 2
    locks = _lock_hint(capsys.readouterr().err)
    assert run(["verify", str(massless), "--samples", "3", "--lock-joints", *locks]) in (0, 1)
    assert len(ran) >= 6
