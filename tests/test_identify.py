"""Sec. 2.4 end to end on the two-link arm: data, GK clustering, least squares, checks, CLI."""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.exceptions import InvalidInputError, NfPinError, OutputError
from nf_pin.fuzzy import TSModel, vaf
from nf_pin.fuzzy.fit import parameter_count, premise_parameters
from nf_pin.identification import collect_data, identify

PYTHON = sys.executable


@pytest.fixture(scope="module")
def arm():
    return Arm.load("two_link")


@pytest.fixture(scope="module")
def runs(arm):
    """The paper's setting: 400 samples every 0.02 s; training seed 0, validation seed 1."""
    return collect_data(arm, seed=0), collect_data(arm, seed=1)


@pytest.fixture(scope="module")
def results(arm, runs):
    data, val = runs
    return {fit: identify(data, arm=arm, validation_data=val, fit=fit, rules=8, kappa=9.8)
            for fit in ("global", "local")}


# ------------------------------------------------------------------ data
def test_collected_data_are_the_simulators(arm, runs):
    data, val = runs
    assert data.samples == 400 and data.n == 2
    np.testing.assert_allclose(np.diff(data.t), 0.02, atol=1e-12)
    np.testing.assert_array_equal(data.xdot[:, :2], data.v)
    # q'' is the arm's forward dynamics at the recorded (x, u)
    k = 123
    np.testing.assert_allclose(data.acceleration[k], arm.forward_dynamics(data.q[k], data.v[k], data.u[k]), rtol=1e-12)
    # another seed, another excitation, same trajectory
    assert not np.allclose(data.u, val.u)
    np.testing.assert_allclose(data.x[0], val.x[0])


def test_estimated_derivatives_follow_the_true_ones(arm):
    est = collect_data(arm, estimate_derivatives=True, samples=200)
    assert est.estimated and est.xdot_true is not None
    after = est.t > 0.5  # Savitzky-Golay cannot follow the start-up kick of the PD at t = 0
    for name, got, true in (("q'", est.v, est.xdot_true[:, :2]), ("q''", est.acceleration, est.acceleration_true)):
        rel = np.std(got[after] - true[after], axis=0) / np.std(true[after], axis=0)
        assert np.all(rel < 0.02), f"{name} estimate off by {rel} (relative)"
    res = identify(est, arm=arm, fit="local", bias=True, free_run_check=False,
                   validation_data=collect_data(arm, seed=1, estimate_derivatives=True, samples=200))
    assert np.all((res.vaf_validation >= 0) & (res.vaf_validation <= 1))
    assert res.vaf_validation_true is not None and np.all(res.vaf_validation_true > 0.5)
    assert res.settings["estimate_derivatives"] is True


# ------------------------------------------------------------------ identification
@pytest.mark.parametrize("fit", ["global", "local"])
def test_two_link_identification_end_to_end(results, fit):
    res = results[fit]
    model = res.model
    assert model.n_rules == 8 and model.neurons == 56 and model.p == 4
    assert model.controller_weights().shape == (2, 56)
    for v in (res.vaf_train, res.vaf_validation):
        assert v.shape == (2,) and np.all((v >= 0) & (v <= 1))
    assert np.all(res.vaf_validation > 0.8), f"{fit} fit: validation VAF {res.vaf_validation}"
    assert np.isfinite(res.g_inverse_vs_m.mean) and np.isfinite(res.g_inverse_vs_m.max)
    assert np.all(model.b_bar == 0)  # Sec. 4.2: b_i left out
    assert res.clustering.converged
    for run in (res.free_run, res.closed_loop):
        assert run is not None and run.rms.shape == (2,)
        assert run.diverged or np.all(np.isfinite(run.rms))
    if fit == "local":  # all G_i positive definite: the PD loop on the model stays bounded (measured)
        assert not res.closed_loop.diverged, res.closed_loop.message
    json.dumps(res.to_dict(), allow_nan=False)


def test_premise_centres_and_widths_follow_eq_12(results):
    res = results["global"]
    U = res.clustering.partition
    z = res.data.x
    c, w = premise_parameters(z, U, 9.8)
    np.testing.assert_allclose(res.model.centers, c)
    np.testing.assert_allclose(res.model.widths, w)
    i, j = 3, 1
    cij = np.sum(U[i] * z[:, j]) / np.sum(U[i])
    dij = 9.8 * np.sqrt(np.sum(U[i] * (z[:, j] - cij) ** 2) / np.sum(U[i]))
    assert c[i, j] == pytest.approx(cij) and w[i, j] == pytest.approx(dij)


def test_bias_is_fitted_on_request(arm, runs):
    data, val = runs
    res = identify(data, arm=arm, validation_data=val, fit="local", bias=True, free_run_check=False)
    assert np.any(res.model.b_bar != 0)
    assert res.g_report.positive_definite  # measured on two_link: local fit with b_i gives PD G_i


def test_same_seed_same_data_and_model(arm, runs, results):
    data, val = runs
    short = collect_data(arm, seed=0, samples=100)  # the same seeded run, stopped earlier
    np.testing.assert_array_equal(short.x, data.x[:100])
    np.testing.assert_array_equal(short.u, data.u[:100])
    ref = results["global"]
    again = identify(data, arm=arm, validation_data=val, fit="global", seed=0, free_run_check=False)
    np.testing.assert_array_equal(again.model.controller_weights(), ref.model.controller_weights())
    np.testing.assert_array_equal(again.vaf_validation, ref.vaf_validation)


def test_vaf():
    y = np.random.default_rng(0).normal(size=(100, 2))
    np.testing.assert_allclose(vaf(y, y), [1.0, 1.0])
    np.testing.assert_allclose(vaf(y, np.zeros_like(y)), [0.0, 0.0], atol=0.05)
    assert np.all(vaf(y, -5 * y) == 0.0)  # clipped at 0


@pytest.mark.parametrize("kwargs, match", [
    (dict(rules=0), "rules"),
    (dict(kappa=0.0), "kappa"),
    (dict(kappa=-9.8), "kappa"),
    (dict(fit="median"), "fit"),
    (dict(m=1.0), "fuzzifier"),
    (dict(samples=40), r"40 samples are fewer than the 48 parameters"),
    (dict(samples=40, fit="global", bias=True), r"56 parameters"),
    (dict(seed=-1), "seed"),
])
def test_bad_settings_fail_before_any_work(arm, kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        identify(arm, **kwargs)


def test_parameter_count():
    assert parameter_count(2, 8) == 48
    assert parameter_count(2, 8, bias=True) == 56
    assert parameter_count(2, 8, fit="local", bias=True) == 7


# ------------------------------------------------------------------ CLI, in process
def _cli(argv):
    from nf_pin.cli import identify as cli

    parser = argparse.ArgumentParser(prog="nf-pin identify")
    cli.add_arguments(parser)
    return cli, parser.parse_args(argv)


@pytest.mark.slow  # a full identification through the CLI (2 s)
def test_cli_json_summary(tmp_path, capsys):
    out = tmp_path / "two_link.npz"
    # nf's settings (the flags alone would sit on nf-paper's literal ones: printed widths, no excitation)
    cli, args = _cli(["two_link", "--out", str(out), "--json", "--for", "nf", "--samples", "200"])
    assert cli.run(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["rules"] == 8 and summary["neurons"] == 56 and summary["fit"] == "local"
    assert len(summary["vaf"]) == 2 and all(0 <= v <= 1 for v in summary["vaf"])
    assert isinstance(summary["g_symmetric"], bool) and isinstance(summary["g_positive_definite"], bool)
    assert np.isfinite(summary["g_inverse_vs_m"]) and summary["out"] == str(out)
    for key in ("vaf_train", "kappa"):
        assert key in summary
    model = TSModel.load(out)
    assert model.neurons == 56 and model.info["fit"] == "local" and model.info["arm"] == "two_link"


def test_cli_checks_out_before_the_work(tmp_path, monkeypatch):
    ident = importlib.import_module("nf_pin.cli.identify")  # the module (the package re-exports names over it)

    monkeypatch.setattr(ident, "identify", lambda *a, **k: pytest.fail("identify ran before --out was checked"))
    cli, args = _cli(["two_link", "--out", str(tmp_path / "missing_dir" / "m.npz")])
    with pytest.raises(OutputError, match="does not exist"):
        cli.run(args)
    cli, args = _cli(["two_link", "--out", str(tmp_path)])
    with pytest.raises(OutputError, match="directory"):
        cli.run(args)


def test_cli_bad_inputs_in_process(tmp_path):
    cli, args = _cli(["two_link", "--for", "nf-paper", "--samples", "40", "--out", str(tmp_path / "m.npz")])
    with pytest.raises(InvalidInputError, match="40 samples are fewer than the 48"):
        cli.run(args)
    cli, args = _cli(["no_such_arm_xyz", "--out", str(tmp_path / "m.npz")])
    with pytest.raises(NfPinError, match="unknown arm"):
        cli.run(args)
    for bad in (["--rules", "0"], ["--kappa", "0"], ["--kappa", "-1"]):
        with pytest.raises(SystemExit) as exc:
            _cli(["two_link", "--out", str(tmp_path / "m.npz"), *bad])
        assert exc.value.code == 2


# ------------------------------------------------------------------ CLI, as a user runs it
def _nf_pin(*argv):
    return subprocess.run([PYTHON, "-m", "nf_pin.cli.main", "identify", *argv], capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).resolve().parents[1])


@pytest.mark.slow
@pytest.mark.parametrize("argv, match", [
    (["--rules", "0"], "--rules"),
    (["--for", "nf-paper", "--samples", "40"], "40 samples are fewer than the 48"),
    (["--out", "/nonexistent_dir_nf_pin/m.npz"], "does not exist"),
])
def test_cli_subprocess_bad_input_exits_2(tmp_path, argv, match):
    args = ["two_link", "--out", str(tmp_path / "m.npz"), *argv]
    proc = _nf_pin(*args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) <= 2 and match in proc.stderr  # argparse adds a usage line; our errors are one line
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_cli_subprocess_unknown_arm(tmp_path):
    proc = _nf_pin("no_such_arm_xyz", "--out", str(tmp_path / "m.npz"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert "unknown arm" in proc.stderr
