"""``nf-pin simulate``: JSON keys, human output, exit codes 0 / 1 (diverged) / 2 (bad input)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nf_pin.cli.main import main
from nf_pin.fuzzy import TSModel

JSON_KEYS = {"scenario", "controller", "duration", "steps", "wall_s", "rms_first10", "rms_last10", "max_last10",
             "tau_rms", "tau_max", "neurons", "diverged", "message"}


def _run(capsys, *argv):
    code = main(["simulate", *argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def model_file(two_link, tmp_path_factory):
    """A small valid T-S model (8 rules; every rule the arm's inverse inertia at q = 0, no drift)."""
    m, n = 8, 2
    rng = np.random.default_rng(0)
    Minv = np.linalg.inv(two_link.mass_matrix(np.zeros(n)))
    model = TSModel(centers=rng.normal(size=(m, 2 * n)), widths=np.ones((m, 2 * n)),
                    A_bar=np.zeros((m, n, 2 * n)), B_bar=np.tile(Minv, (m, 1, 1)), premise="x")
    return str(model.save(tmp_path_factory.mktemp("model") / "ts.npz"))


def test_json_output_of_a_baseline(capsys):
    code, out, err = _run(capsys, "two_link", "--scenario", "fig3", "--controller", "pd", "--duration", "0.5",
                          "--json")
    assert code == 0, err
    data = json.loads(out)
    assert JSON_KEYS <= set(data)
    assert data["scenario"] == "fig3" and data["controller"] == "pd" and data["duration"] == 0.5
    assert data["steps"] == 500 and data["neurons"] is None and data["diverged"] is False
    assert data["wall_s"] > 0
    for key in ("rms_first10", "rms_last10", "max_last10", "tau_rms", "tau_max"):
        assert isinstance(data[key], list) and len(data[key]) == 2


def test_nf_with_a_model_file(capsys, model_file):
    code, out, err = _run(capsys, "two_link", "--controller", "nf", "--model", model_file, "--duration", "0.2",
                          "--dt", "0.002", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["neurons"] == 56 and data["controller"] == "nf" and data["steps"] == 100
    assert data["weights_norm_end"] > 0


def test_human_output(capsys):
    code, out, _ = _run(capsys, "two_link", "--controller", "rbf-nn", "--duration", "0.1")
    assert code == 0
    assert "rbf-nn on two_link" in out and "neurons 142" in out
    assert "RMS |e|, last 0.1 s" in out  # the window follows the run length


def test_a_diverged_run_exits_1_and_still_prints_json(capsys):
    # RK4 with 0.4 s steps cannot follow the PD loop: the state explodes in the first step (no second run)
    code, out, err = _run(capsys, "two_link", "--controller", "pd", "--duration", "5", "--dt", "0.4", "--json",
                          "--refine", "1")
    assert code == 1
    data = json.loads(out)
    assert data["diverged"] is True and "diverged" in data["message"]
    assert "diverged" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv", [
    ("no_such_arm", "--duration", "0.1"),
    ("two_link", "--duration", "-1"),
    ("two_link", "--duration", "0.1", "--dt", "1"),
    ("two_link", "--controller", "fuzzy"),
    ("two_link", "--scenario", "fig9"),
    ("two_link", "--model", "/no/such/model.npz", "--duration", "0.1"),
])
def test_bad_input_exits_2_with_one_line(capsys, argv):
    try:
        code = main(["simulate", *argv])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    _, err = capsys.readouterr()
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
