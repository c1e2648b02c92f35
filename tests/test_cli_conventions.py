"""CLI conventions: --version, "did you mean", one JSON shape, shared defaults."""

from __future__ import annotations

import json
import os

import pytest

import nf_pin
from nf_pin.cli.main import build_parser, main


def _exit(capsys, *argv) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    captured = capsys.readouterr()
    return info.value.code, captured.out, captured.err


def test_version(capsys):
    code, out, _ = _exit(capsys, "--version")
    assert code == 0 and out.strip() == f"nf-pin {nf_pin.__version__}"


@pytest.mark.parametrize(("argv", "named", "suggested"), [
    (["simulate", "two_link", "--controler", "pd"], "nf-pin simulate: error:", "did you mean --controller?"),
    (["simulate", "two_link", "--controller", "PD"], "nf-pin simulate: error:", "did you mean pd?"),
    (["reproduce", "--jbos", "2"], "nf-pin reproduce: error:", "did you mean --jobs?"),
    (["animate", "two_link", "--out", "x.html", "--scenaro", "fig2"], "nf-pin animate: error:", "--scenario?"),
    (["simulat", "two_link"], "nf-pin: error:", "did you mean simulate?"),
])
def test_did_you_mean_names_the_sub_command(capsys, argv, named, suggested):
    code, _, err = _exit(capsys, *argv)
    assert code == 2 and err.startswith(named) and suggested in err and len(err.strip().splitlines()) == 1


def test_shared_defaults():
    parser = build_parser()
    sim = parser.parse_args(["simulate", "two_link"])
    ani = parser.parse_args(["animate", "two_link", "--out", "a.html"])
    rep = parser.parse_args(["reproduce"])
    assert sim.controller == ani.controller == "nf"
    assert sim.torque_limit == ani.torque_limit == rep.torque_limit == "auto"
    assert rep.jobs == (os.cpu_count() or 1)


def test_verify_json_is_one_shape(capsys, tmp_path):
    """A list, one entry per arm, whether one arm or several; an arm that fails is listed with its error."""
    code = main(["verify", "two_link", "--samples", "3", "--json"])
    one = json.loads(capsys.readouterr().out)
    assert code == 0 and isinstance(one, list) and [d["arm"] for d in one] == ["two_link"]
    code = main(["verify", "two_link", str(tmp_path / "missing.urdf"), "--samples", "3", "--json"])
    two = json.loads(capsys.readouterr().out)
    assert code == 2 and [d["arm"] for d in two] == ["two_link", str(tmp_path / "missing.urdf")]
    assert "not found" in two[1]["error"] and two[0]["all_hold"] is True


def test_default_identify_makes_what_default_simulate_uses():
    from nf_pin.cli.identify import variant_settings
    from nf_pin.controllers.registry import CONTROLLERS

    args = build_parser().parse_args(["identify", "two_link", "--out", "m.npz"])
    sim = build_parser().parse_args(["simulate", "two_link"])
    assert variant_settings(args) == CONTROLLERS[sim.controller].variant["identify"]


@pytest.mark.slow
def test_identify_then_simulate_with_defaults_chain(capsys, tmp_path):
    """`nf-pin identify two_link --out m.npz` then `nf-pin simulate two_link --model m.npz`: both exit 0 (about 8 s)."""
    model = tmp_path / "m.npz"
    assert main(["identify", "two_link", "--out", str(model)]) == 0
    assert "the controller nf-pin simulate runs by default" in capsys.readouterr().out
    assert main(["simulate", "two_link", "--model", str(model), "--duration", "3"]) == 0


@pytest.mark.slow  # an identification and two NF runs: about 6 s
def test_a_model_marked_not_usable_is_refused_without_force(capsys, tmp_path, monkeypatch):
    """The verdict written by identify travels with the file; simulate --model refuses a model marked not
    usable (exit 2, one line) and runs it with --force, saying so in --json; the cache is listed and cleared."""
    from nf_pin.arm import Arm
    from nf_pin.identification import identify
    from nf_pin.identification.verdict import model_verdict, record_verdict

    monkeypatch.setenv("NF_PIN_CACHE", str(tmp_path / "cache"))
    res = identify(Arm.load("two_link"), samples=120, free_run_check=False)  # paper settings, few samples
    verdict = model_verdict(res)
    assert not verdict.usable
    record_verdict(res.model, verdict)
    res.model.save(tmp_path / "bad.npz")
    argv = ["simulate", "two_link", "--controller", "nf-paper", "--model", str(tmp_path / "bad.npz"),
            "--duration", "2.5", "--json"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "marked NOT usable by its identify verdict" in err and "--force" in err and len(err.splitlines()) == 1
    main([*argv, "--force"])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["model_usable"] is False and out["model_reasons"] == verdict.reasons and "warning" in captured.err
    # without --model: identified once, cached, said so; listed and cleared by `nf-pin cache`
    assert main(["simulate", "two_link", "--duration", "2.5", "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["model_usable"] is True and out["model_source"]["cached"] and "identified the T-S model" in captured.err
    assert main(["cache", "--list", "--json"]) == 0
    [entry] = json.loads(capsys.readouterr().out)["models"]
    assert entry["path"] == out["model_source"]["path"] and entry["usable"] is True
    assert main(["cache", "--clear"]) == 0 and "removed 1 cached model" in capsys.readouterr().out
    assert not list((tmp_path / "cache").glob("*.npz"))


def test_diagnostics_a_user_can_read():
    from nf_pin.cli.identify import _free_run_text
    from nf_pin.cli.readings import _verdict
    from nf_pin.cli.simulate import condition_note

    assert "not identified" in condition_note(1.65e52) and "nothing to do" in condition_note(1.65e52)
    assert "excited" in condition_note(4.66e8)
    stopped = _free_run_text({"diverged": True, "t_diverged": 2.05, "rms": [0.0] * 6}, "{:.3g}")
    assert "diverged at t = 2.05 s" in stopped and "RMS" not in stopped and " 0 " not in stopped
    row = {"reading": "paper", "scenario": "fig2", "diverged": False, "t_diverged": None, "last10_norm": 0.1}
    rows = [row, {**row, "reading": "pd (baseline)", "last10_norm": 0.2}]
    assert _verdict(rows, 5.0)[0].startswith("verdicts withheld: 5 s runs are too short")
    assert "last-10 s" in _verdict(rows, 50.0)[0]


def test_traps_short_runs_and_the_noise_wording(capsys):
    from pathlib import Path

    from nf_pin.arm import Arm
    from nf_pin.cli.common import warn_short_runs
    from nf_pin.simulation import paper_scenario

    code = main(["simulate", "two_link", "--scenario", "fig3", "--controller", "pd", "--duration", "2", "--json"])
    err = capsys.readouterr().err
    assert code == 0 and "fig3's disturbance starts at t = 3 s, after the end of the 2 s run" in err
    arm = Arm.load("two_link")
    warn_short_runs("reproduce", [paper_scenario(s, arm, duration=4.0) for s in ("fig2", "fig3", "fig4")], 4.0)
    assert capsys.readouterr().err == ""
    sim = build_parser()._subparsers._group_actions[0].choices["simulate"]
    [noise] = [a for a in sim._actions if "--noise" in a.option_strings]
    phrase = "one draw per instant t = k dt/2 of the RK4 grid (each stage time)"
    docs = (Path(__file__).resolve().parents[1] / "docs" / "plant.md").read_text()
    assert phrase in noise.help and phrase in docs and "zero-mean Gaussian" in noise.help and "zero-mean" in docs


@pytest.mark.slow  # a pytest subprocess: about 6 s
def test_pytest_urdf_on_a_negative_mass_is_one_failure(tmp_path):
    from pathlib import Path

    from test_testing_plugin import outcomes, run_pytest

    text = (Path(__file__).resolve().parents[1] / "urdf" / "two_link.urdf").read_text()
    i = text.index('<mass value="')
    j = text.index('"', i + len('<mass value="'))
    (tmp_path / "negative.urdf").write_text(text[:i] + '<mass value="-1.0' + text[j:])
    r = run_pytest(tmp_path, "--urdf=negative.urdf", "--nf-pin-samples", "5", "-rA")
    out = outcomes(r.stdout)
    assert r.returncode == 1 and [k for k, v in out.items() if v == "FAILED"] == ["negative.urdf::physical"], r.stdout
    assert all(v == "SKIPPED" for k, v in out.items() if not k.endswith("::physical"))
