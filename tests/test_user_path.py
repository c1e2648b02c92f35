"""The user's path (issue 15): a model records what it is for, a run that does not track fails, short reprs.

- ``nf-pin identify --for nf|nf-paper`` picks the variant's identification settings (flags override);
  ``simulate`` refuses a model identified for the other variant (exit 2, one line naming
  ``identify --for``) unless ``--force``;
- :func:`nf_pin.simulation.metrics.tracking_status`: bands on synthetic signals, then real runs:
  the mismatched model (nf with the paper's fit) and the paper's method fail (exit 1), PD and the
  default NF track (exit 0);
- ``repr`` / ``summary()`` of Arm, PropertyReport, IdentificationResult and Metrics stay short and
  say what matters.
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np
import pytest

import nf_pin
from nf_pin import Arm, TSModel, identify, make_controller, nf_model, paper_scenario, simulate, tracking_metrics
from nf_pin.cli import identify as identify_cli
from nf_pin.cli.main import main
from nf_pin.controllers.registry import NF_DEFAULT, NF_PAPER
from nf_pin.exceptions import ModelMismatchError
from nf_pin.identification.models import arm_fingerprint
from nf_pin.properties.verify import PropertyCheck, PropertyReport
from nf_pin.runner import suited_controllers
from nf_pin.simulation.metrics import MIN_JUDGED_DURATION, TRACKING_FRACTION, tracking_status


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _small_model(arm: Arm, **info) -> TSModel:
    """One rule, B = M(0)^-1, no drift: cheap, and its metadata says whatever the test needs."""
    n = arm.n
    Minv = np.linalg.inv(arm.mass_matrix(np.zeros(n)))
    return TSModel(centers=np.zeros((1, 2 * n)), widths=np.ones((1, 2 * n)), A_bar=np.zeros((1, n, 2 * n)),
                   B_bar=Minv[None], b_bar=np.zeros((1, n)),
                   info={"arm": arm.name, "arm_fingerprint": arm_fingerprint(arm), **info})


# ------------------------------------------------------------------ what a model is for
def test_suited_controllers_reads_for_then_the_settings(two_link):
    assert suited_controllers(_small_model(two_link, **NF_PAPER["identify"])) == ("nf-paper",)
    # nf-identified is identified as nf is, from the data alone: nf's model suits both where identify applied no
    # consequent prior (the paper's arm), nf only where it pulled the rules toward the nominal arm (n-DOF design)
    data_only = {**NF_DEFAULT["identify"], "consequent_prior": "none"}
    assert suited_controllers(_small_model(two_link, **data_only)) == ("nf", "nf-identified")
    assert suited_controllers(_small_model(two_link, **{**data_only, "consequent_prior": "nominal"})) == ("nf",)
    assert suited_controllers(_small_model(two_link, **NF_DEFAULT["identify"])) == ("nf",)  # no record of it
    # a recorded "for" wins over the settings (identify --for nf --kappa 5)
    assert suited_controllers(_small_model(two_link, **{**data_only, "kappa": 5.0}, **{"for": "nf"})) \
        == ("nf", "nf-identified")
    assert suited_controllers(_small_model(two_link, **{**data_only, "kappa": 5.0, "consequent_prior": "nominal"},
                                           **{"for": "nf"})) == ("nf",)
    # custom settings, or no record at all: suited to no variant in particular
    assert suited_controllers(_small_model(two_link, **{**NF_DEFAULT["identify"], "kappa": 5.0})) == ()
    assert suited_controllers(_small_model(two_link)) == ()
    # a setting an older file lacks is identify()'s default (rules 8, global fit, no bias, ...)
    paper_but_rules = {k: v for k, v in NF_PAPER["identify"].items() if k != "rules"}
    assert suited_controllers(_small_model(two_link, **paper_but_rules)) == ("nf-paper",)
    assert suited_controllers(_small_model(two_link, **{**paper_but_rules, "rules": 5})) == ()


def test_the_factory_refuses_the_other_variants_model(two_link):
    paper = _small_model(two_link, **NF_PAPER["identify"])
    with pytest.raises(ModelMismatchError, match=r"identified for nf-paper .*`nf-pin identify two_link --for nf "):
        make_controller("nf", two_link, model=paper)
    assert make_controller("nf-paper", two_link, model=paper).name == "nf-paper"
    with pytest.warns(UserWarning, match="used anyway"):
        assert make_controller("nf", two_link, model=paper, force=True).name == "nf"
    default = _small_model(two_link, **NF_DEFAULT["identify"])
    with pytest.raises(ModelMismatchError, match="--for nf-paper"):
        make_controller("nf-paper", two_link, model=default)
    custom = _small_model(two_link, **{**NF_DEFAULT["identify"], "kappa": 5.0})
    for name in ("nf", "nf-paper"):
        assert make_controller(name, two_link, model=custom).name == name


def test_a_model_identified_as_the_resolved_settings_ask_suits_them(two_link):
    """A preset that changes the identification (here the nominal prior) gets the model it asks for, even where
    that model's record is another variant's method (nf's); without the preset the same model is refused."""
    grey = _small_model(two_link, **{**NF_DEFAULT["identify"], "consequent_prior": "nominal"})
    assert suited_controllers(grey) == ("nf",)
    with pytest.raises(ModelMismatchError, match="not for nf-identified"):
        make_controller("nf-identified", two_link, model=grey)
    ctrl = make_controller("nf-identified", two_link, model=grey, preset={"identify": {"consequent_prior": "nominal"}})
    assert ctrl.name == "nf-identified" and ctrl.resolved_settings.identify.consequent_prior == "nominal"
    other_arm = Arm.load("two_link").with_payload(1.0)
    with pytest.raises(ModelMismatchError, match="identified on another arm"):  # the arm is still checked
        make_controller("nf-identified", other_arm, model=grey, preset={"identify": {"consequent_prior": "nominal"}})


def _identify_args(*argv) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    identify_cli.add_arguments(parser)
    return parser.parse_args(["two_link", "--out", "m.npz", *argv])


def test_identify_for_picks_the_variants_settings_and_flags_override():
    assert identify_cli.variant_settings(_identify_args()) == NF_DEFAULT["identify"]  # simulate's default, nf
    assert identify_cli.variant_settings(_identify_args("--for", "nf-paper")) == NF_PAPER["identify"]
    assert identify_cli.variant_settings(_identify_args("--for", "nf")) == NF_DEFAULT["identify"]
    assert identify_cli.variant_settings(_identify_args("--for", "nf", "--kappa", "5", "--no-bias")) == \
        {**NF_DEFAULT["identify"], "kappa": 5.0, "bias": False}
    assert identify_cli.variant_settings(_identify_args("--fit", "global", "--no-bias", "--excitation", "0.3")) == \
        {**NF_DEFAULT["identify"], "fit": "global", "bias": False, "excitation": 0.3}


def test_simulate_refuses_a_mismatched_model_with_the_hint(capsys, tmp_path, two_link):
    path = str(_small_model(two_link, **NF_PAPER["identify"]).save(tmp_path / "paper.npz"))
    code, out, err = _run(capsys, "simulate", "two_link", "--model", path, "--duration", "0.1")
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert "identified for nf-paper" in err and "nf-pin identify two_link --for nf" in err and "--force" in err
    # animate builds through the same factory
    code, out, err = _run(capsys, "animate", "two_link", "--controller", "nf", "--model", path, "--duration", "0.1",
                          "--out", str(tmp_path / "run.html"))
    assert code == 2 and "--for nf" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run.html").exists()


@pytest.mark.slow  # compiles the NF kernel
def test_simulate_accepts_the_model_for_its_variant_or_forced(capsys, tmp_path, two_link):
    path = str(_small_model(two_link, **NF_PAPER["identify"]).save(tmp_path / "paper.npz"))
    code, out, err = _run(capsys, "simulate", "two_link", "--controller", "nf-paper", "--model", path,
                          "--duration", "0.1", "--json")
    assert code == 0, err
    with pytest.warns(UserWarning, match="used anyway"):  # the CLI prints it as one line on stderr
        code, out, err = _run(capsys, "simulate", "two_link", "--model", path, "--duration", "0.1", "--force", "--json")
    assert code == 0, err
    assert json.loads(out)["controller"] == "nf" and json.loads(out)["status"] == "not judged"


@pytest.mark.slow
def test_identify_for_nf_writes_a_model_marked_for_nf(capsys, tmp_path):
    out_file = tmp_path / "nf.npz"
    code, out, err = _run(capsys, "identify", "two_link", "--for", "nf", "--samples", "200", "--out", str(out_file),
                          "--json")
    assert code in (0, 1), err  # 1: the model verdict, not this test's business
    summary = json.loads(out)
    assert summary["for"] == "nf" and summary["kappa"] == 4.0 and summary["fit"] == "local" and summary["bias"]
    info = TSModel.load(out_file).info
    assert info["for"] == "nf" and info["kappa"] == 4.0 and info["fit"] == "local" and info["bias"] is True
    # without --for: the settings of simulate's default controller (nf), marked for nf, and the text says so
    code, out, err = _run(capsys, "identify", "two_link", "--samples", "200", "--out", str(tmp_path / "p.npz"))
    assert "model for              : nf (the controller nf-pin simulate runs by default)" in out
    assert "--for nf-paper" in out and TSModel.load(tmp_path / "p.npz").info["for"] == "nf"


# ------------------------------------------------------------------ the tracking verdict
def _signals(duration=20.0, dt=0.01, k=0.5, amp=(0.5, 0.5)):
    """Reference ``amp_j sin(t)`` (RMS amplitude amp_j / sqrt 2) and an error of RMS k x that amplitude."""
    t = np.arange(0.0, duration + dt / 2, dt)
    a = np.asarray(amp)
    qd = a * np.sin(t)[:, None]
    e = k * a * np.sin(3.0 * t)[:, None]
    return t, e, qd


@pytest.mark.parametrize("k", [0.3, 0.7, 0.8, 2.0])
def test_tracking_status_bands_on_synthetic_signals(k):
    t, e, qd = _signals(k=k)
    status, reason, ratio = tracking_status(t, e, qd)
    assert ratio == pytest.approx(k, rel=0.03)  # RMS error / RMS amplitude, independently known here
    if k < TRACKING_FRACTION:
        assert status == "tracking" and reason == ""
    else:
        assert status == "failed to track"
        assert "joint" in reason and f"{TRACKING_FRACTION:g} x" in reason and "last 10 s" in reason


def test_tracking_status_judges_each_joint_and_floors_a_still_joint():
    t, e, qd = _signals(k=0.1)
    e[:, 1] = 0.9 * 0.5 * np.sin(3.0 * t)  # joint 2 alone misses by 0.9 of its amplitude
    status, reason, ratio = tracking_status(t, e, qd)
    assert status == "failed to track" and reason.startswith("joint 2") and ratio == pytest.approx(0.9, rel=0.03)
    # a joint whose reference does not move is judged on a tenth of the arm's largest amplitude
    qd[:, 1] = 0.3
    e[:, 1] = 0.02  # 0.02 / (0.1 x 0.354) = 0.57
    assert tracking_status(t, e, qd)[0] == "tracking"
    e[:, 1] = 0.03  # 0.85
    assert tracking_status(t, e, qd)[0] == "failed to track"


def test_tracking_status_regulation_short_and_diverged_runs():
    t = np.arange(0.0, 10.0, 0.01)
    qd = np.zeros((t.size, 2))
    settles = np.exp(-t)[:, None] * np.array([1.0, 0.5])
    assert tracking_status(t, settles, qd)[0] == "tracking"
    stuck = np.ones((t.size, 2)) * np.array([0.9, 0.1])  # never closes any of its initial error
    status, reason, ratio = tracking_status(t, stuck, qd)
    assert status == "failed to track" and "initial error" in reason and ratio == pytest.approx(1.0)
    short = t < MIN_JUDGED_DURATION * 0.9
    assert tracking_status(t[short], stuck[short], qd[short])[0] == "not judged"
    assert tracking_status(t, stuck, qd, diverged=True, message="left the bounds at t = 3 s") == \
        ("diverged", "left the bounds at t = 3 s", None)


@pytest.fixture(scope="module")
def paper_fit_file(two_link, tmp_path_factory):
    """A real model with the paper's identification settings (cached by nf_model)."""
    model = nf_model(two_link, **NF_PAPER["identify"])
    return str(model.save(tmp_path_factory.mktemp("paper") / "paper.npz"))


@pytest.mark.slow
def test_a_bounded_run_that_does_not_track_exits_1(capsys, paper_fit_file):
    # the paper's method with its own model: bounded, but missing by more than the path's own size
    # its identify verdict (recorded by nf_model) marks it not usable: refused, run with --force
    code, out, err = _run(capsys, "simulate", "two_link", "--controller", "nf-paper", "--model", paper_fit_file,
                          "--duration", "3", "--json")
    assert code == 2 and "marked NOT usable" in err
    code, out, err = _run(capsys, "simulate", "two_link", "--controller", "nf-paper", "--model", paper_fit_file,
                          "--duration", "3", "--json", "--force")
    data = json.loads(out)
    assert code == 1 and data["status"] == "failed to track" and not data["diverged"], err
    assert data["model_usable"] is False
    assert data["tracking_ratio"] > 1.0 and "nf-pin simulate: failed to track: joint" in err
    code, out, err = _run(capsys, "simulate", "two_link", "--controller", "nf-paper", "--model", paper_fit_file,
                          "--duration", "3", "--force")
    assert code == 1 and "FAILED TO TRACK" in out
    # the path, nf with the paper's fit (forced past the refusal): the exit code follows the verdict
    with pytest.warns(UserWarning, match="used anyway"):
        code, out, err = _run(capsys, "simulate", "two_link", "--model", paper_fit_file, "--force", "--duration", "3",
                              "--dt", "0.002", "--json")
    assert code == (1 if json.loads(out)["status"] in ("failed to track", "diverged") else 0), err


def test_good_short_runs_track_and_exit_0(capsys):
    for controller, scenario in (("pd", "fig4"), ("computed-torque", "fig3"), ("slotine-li", "fig2")):
        code, out, err = _run(capsys, "simulate", "two_link", "--controller", controller, "--scenario", scenario,
                              "--duration", "2.5", "--dt", "0.002", "--json")
        data = json.loads(out)
        assert code == 0 and data["status"] == "tracking" and data["tracking_ratio"] < TRACKING_FRACTION, \
            (controller, err)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["nf", "pd", "slotine-li"])
def test_good_controllers_track_at_50_s_in_every_scenario(two_link, controller):
    ratios = []
    for scenario in ("fig2", "fig3", "fig4"):
        sc = paper_scenario(scenario, two_link, duration=50.0)
        m = tracking_metrics(simulate(sc, make_controller(controller, two_link, scenario=sc), record_every=10))
        assert m.status == "tracking", (scenario, m.status_reason)
        ratios.append(m.tracking_ratio)
    assert max(ratios) < 0.65  # measured worst: PD on fig4, 0.58 (metrics.tracking_status)


# ------------------------------------------------------------------ reprs and summaries
def test_arm_repr_and_summary_are_short_and_informative(two_link):
    text = repr(two_link)
    assert "\n" not in text and len(text) < 100
    assert "two_link" in text and "n=2" in text and "16.25 kg" in text
    assert "payload=4 kg" in repr(two_link.with_payload(4.0))
    lines = two_link.summary().splitlines()
    assert len(lines) == two_link.n + 2
    assert "joint1" in lines[2] and "revolute" in lines[2] and "5000" in lines[2] and "10 kg" in lines[2]


def test_property_report_repr_names_the_failures():
    ok = PropertyCheck("symmetry", True, {"error": 1e-15}, 1e-9, "M = M^T")
    bad = PropertyCheck("positive_definite", False, {"min_eig": -1.0}, 0.0, "smallest eigenvalue > 0")
    report = PropertyReport("toy", 2, 10, 0, np.ones(2), [ok, bad])
    assert "\n" not in repr(report) and "FAIL: positive_definite" in repr(report) and "symmetry" not in repr(report)
    assert "all hold" in repr(PropertyReport("toy", 2, 10, 0, np.ones(2), [ok]))
    lines = report.summary().splitlines()
    assert len(lines) == 3 and "FAILS" in lines[2] and "positive_definite" in lines[2]


def test_metrics_repr_and_summary(two_link):
    sc = paper_scenario("fig2", two_link, duration=2.5)
    m = tracking_metrics(simulate(sc, make_controller("pd", two_link, scenario=sc), dt=0.002))
    assert "\n" not in repr(m) and "pd on two_link/fig2" in repr(m) and "tracking" in repr(m)
    assert 3 <= len(m.summary().splitlines()) <= 5


@pytest.mark.slow
def test_identification_result_prints_in_a_line_not_148_kB(two_link):
    res = identify(two_link, samples=200, **NF_DEFAULT["identify"])
    text = str(res)
    assert "\n" not in text and len(text) < 200
    assert "'two_link'" in text and "8 rules" in text and "local fit" in text and "kappa 4" in text
    lines = res.summary().splitlines()
    assert 4 <= len(lines) <= 9 and any("VAF" in line for line in lines)
    # make_controller takes the result itself (it suits nf: identified with nf's settings)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert make_controller("nf", two_link, model=res).neurons == 56
    with pytest.raises(ModelMismatchError):
        make_controller("nf-paper", two_link, model=res)


def test_verify_is_an_alias_of_verify_properties():
    assert nf_pin.verify is nf_pin.verify_properties and "verify" in nf_pin.__all__


def test_ts_model_repr_is_one_line(two_link):
    model = _small_model(two_link, **NF_DEFAULT["identify"], **{"for": "nf"})
    text = repr(model)
    assert text == "TSModel(1 rules, n=2, premise x, kappa 4.0, fit local, identified on 'two_link', for nf)"


@pytest.mark.slow  # matplotlib's import and a figure
def test_simulation_result_repr_summary_fields_and_plot(two_link, tmp_path):
    from nf_pin.visual import plot_tracking_error  # matplotlib: loaded by the test that plots only

    sc = paper_scenario("fig3", two_link, duration=2.5)
    result = simulate(sc, make_controller("pd", two_link, scenario=sc), dt=0.002)
    assert repr(result) == "SimulationResult(pd on two_link/fig3: 2.5 s, 1251 samples x 2 joints, completed)"
    lines = result.summary().splitlines()
    assert 3 <= len(lines) <= 6 and lines[0] == repr(result) and "tracking" in lines[1]
    assert result.q_d is result.q_desired and result.v_d is result.v_desired  # the README's names
    np.testing.assert_array_equal(result.error, result.q - result.q_d)
    fig = plot_tracking_error(result, onset=3.0)  # the visual layer draws a result (simulation sits below it)
    assert type(fig).__name__ == "Figure" and len(fig.axes) == 1  # a run within one 10 s window: one panel
    assert [len(line.get_xdata()) > 0 for line in fig.axes[0].get_lines()].count(True) >= 2  # q1 and q2
    png = plot_tracking_error(result, tmp_path / "e.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow  # a fresh interpreter importing nf_pin
def test_import_nf_pin_does_not_load_matplotlib():
    """``import nf_pin`` does not load the visual layer's matplotlib: a plot call does."""
    import subprocess
    import sys

    code = "import sys, nf_pin; print('matplotlib' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() \
        == "False"


def test_unknown_keywords_are_nf_pins_error_naming_the_valid_ones(two_link):
    """``make_controller(..., unknown=1)`` and ``identify(arm, kapa=4)``: InvalidInputError, not TypeError."""
    from nf_pin import identify, make_controller
    from nf_pin.exceptions import InvalidInputError

    with pytest.raises(InvalidInputError, match=r"unknown setting 'unknown' of pd: use one of K, r"):
        make_controller("pd", two_link, unknown=1)
    said = r"'kapa' \(did you mean 'kappa'\?\): use one of .*\bkappa\b.*\brules\b"
    with pytest.raises(InvalidInputError, match=said):
        identify(two_link, kapa=4)


def test_controller_reprs_show_what_differs_from_the_resolved_defaults(two_link):
    from nf_pin import make_controller

    assert repr(make_controller("pd", two_link)) == "PDController('pd')"
    tuned = make_controller("pd", two_link, K=[150.0, 90.0])
    assert repr(tuned) == "PDController('pd', K=[150.0, 90.0])"
    assert repr(make_controller("pd", two_link, preset={"K": [150.0, 90.0]})) == repr(tuned)


def test_cache_clear_deletes_only_the_caches_own_entries(tmp_path):
    """A cache folder the user chose may hold their own files: only names ``nf_model`` writes are listed and deleted."""
    from nf_pin.identification.models import cached_models, clear_cache

    entry = tmp_path / f"ts-two_link-{'0123456789abcdef0123'}.npz"
    entry.write_bytes(b"an entry")
    theirs = [tmp_path / "ts-my-notes.npz", tmp_path / "ts-two_link-0123.npz", tmp_path / "model.npz"]
    for path in theirs:
        path.write_bytes(b"the user's")
    assert [e.path for e in cached_models(tmp_path)] == [entry]
    assert clear_cache(tmp_path) == [entry]
    assert not entry.exists() and all(p.read_bytes() == b"the user's" for p in theirs)
