"""Extreme numbers, crafted model files, names matplotlib would read as maths, a full stdout:
one line and exit 2 each (or a run that is right), never a traceback.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_reliability_escaping import SHIPPED
from test_testing_plugin import run_pytest

from nf_pin import TSModel
from nf_pin.cli.main import main
from nf_pin.exceptions import ModelFileError
from nf_pin.identification.models import MAX_META_DEPTH, check_model_file

REPO = Path(__file__).resolve().parents[1]


def _one_line(capsys, *argv) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip() and "warning:" not in ln]
    assert "Traceback" not in out + err and len(lines) == 1, err
    return code, lines[0]


# ---------------------------------------------------------------------- extreme numbers on the CLI
@pytest.mark.parametrize("argv, words", [
    ("simulate two_link --controller pd --duration 1e-300 --dt 1e-300", ("--dt", "at least 1e-09")),
    ("simulate two_link --controller pd --duration 1e-6 --dt 1e-12", ("--dt", "at least 1e-09")),
    ("simulate two_link --controller pd --duration 0.2 --control-period 1e9",
     ("control_period", "longer than the run")),
    ("verify two_link --velocity-bound 1e308 --samples 10", ("velocity bound", "at most 1e+06")),
    ("identify two_link --samples 60 --rules 2 --ridge 1e308 --out {tmp}/m.npz", ("ridge", "between 0 and 1e+12")),
])
def test_extreme_numbers_are_one_line(capsys, tmp_path, argv, words):
    code, line = _one_line(capsys, *argv.replace("{tmp}", str(tmp_path)).split())
    assert code == 2 and all(w in line for w in words), line


def test_the_largest_accepted_values_run(capsys, tmp_path):
    """At the edges of the ranges the runs are real: a control period equal to the run, V = 1e6."""
    assert main(["simulate", "two_link", "--controller", "pd", "--duration", "0.05", "--control-period", "0.05"]) == 0
    assert main(["verify", "two_link", "--velocity-bound", "1e6", "--samples", "10"]) == 0
    capsys.readouterr()


# ---------------------------------------------------------------------- crafted model files
def _model(n: int = 2, m: int = 3) -> TSModel:
    rng = np.random.default_rng(0)
    return TSModel(centers=rng.normal(size=(m, 2 * n)), widths=np.ones((m, 2 * n)), A_bar=np.zeros((m, n, 2 * n)),
                   B_bar=np.tile(np.eye(n), (m, 1, 1)), premise="x", info={"arm": "two_link"})


def _rewrite(src: Path, dst: Path, **replace) -> Path:
    """``src`` with some entries replaced: arrays, or raw ``.npy`` bytes (a crafted header)."""
    with np.load(src) as npz:
        arrays = {k: npz[k] for k in npz.files}
    with zipfile.ZipFile(dst, "w") as zf:
        for name, value in {**arrays, **replace}.items():
            if isinstance(value, bytes):
                zf.writestr(f"{name}.npy", value)
            else:
                buf = io.BytesIO()
                np.save(buf, value)
                zf.writestr(f"{name}.npy", buf.getvalue())
    return dst


def _huge_header() -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (2_000_000, 2_000_000)})
    return buf.getvalue() + b"\0" * 64  # 4e12 elements declared (29 TiB), 64 bytes given


@pytest.fixture
def good_model(tmp_path) -> Path:
    return _model().save(tmp_path / "good.npz")


def test_model_files_are_checked_before_allocating(tmp_path, good_model, capsys):
    meta = json.loads(str(np.load(good_model)["meta"]))
    nested = json.dumps(meta)[:-1] + ', "deep": ' + "[" * 100_000 + "]" * 100_000 + "}"
    cases = {
        "huge.npz": (_rewrite(good_model, tmp_path / "huge.npz", A_bar=_huge_header()), "MiB"),
        "complex.npz": (_rewrite(good_model, tmp_path / "complex.npz",
                                 A_bar=np.zeros((3, 2, 4)) + 1j), "complex numbers"),
        "nested.npz": (_rewrite(good_model, tmp_path / "nested.npz", meta=np.array(nested)), "nested more than"),
        "ints.npz": (_rewrite(good_model, tmp_path / "ints.npz", widths=np.ones((3, 4), dtype=np.int64)), "int64"),
    }
    for name, (path, words) in cases.items():
        with pytest.raises(ModelFileError, match=words):
            check_model_file(path)
        code, line = _one_line(capsys, "simulate", "two_link", "--controller", "nf", "--model", path,
                               "--duration", "0.05")
        assert code == 2 and name in line and words in line, line
    check_model_file(good_model)  # the real thing passes
    assert f"{MAX_META_DEPTH} levels" in str(pytest.raises(ModelFileError, check_model_file, cases["nested.npz"][0]))


# ---------------------------------------------------------------------- names matplotlib would parse
@pytest.mark.slow  # ~3 s (a real process, mount, server or run)
def test_names_with_mathtext_are_drawn_literally(tmp_path, capsys):
    """A robot named with ``$`` and ``\\undefinedmacro``: reproduce writes every figure (it used to raise in
    matplotlib's mathtext parser); a sweep's summary.png is written for a spec named so."""
    text = SHIPPED.read_text().replace('robot name="two_link"', 'robot name="$\\undefinedmacro{x}$ 50$ arm"')
    urdf = tmp_path / "math.urdf"
    urdf.write_text(text)
    out = tmp_path / "r"
    assert main(["reproduce", "--arm", str(urdf), "--out", str(out), "--duration", "0.2", "--controllers", "pd",
                 "--scenarios", "fig2", "--no-animation", "--quiet"]) == 0, capsys.readouterr().err
    assert all((out / f).stat().st_size > 1000 for f in ("fig2.png", "comparison_fig2.png", "torques_fig2.png"))
    from test_bad_inputs import SPEC

    spec = tmp_path / "spec.toml"
    spec.write_text('name = "$\\\\undefinedmacro$ sweep"\n' + SPEC.replace("[0.0, 4.0]", "[0.0]"))
    err = capsys.readouterr().err
    code = main(["sweep", str(spec), "--out", str(tmp_path / "s"), "--serial", "--quiet"])
    err = capsys.readouterr().err
    assert code == 0 and "not written" not in err, err
    assert (tmp_path / "s" / "summary.png").stat().st_size > 1000


# ---------------------------------------------------------------------- stdout on a full device
@pytest.mark.slow  # ~3 s (a real process, mount, server or run)
def test_stdout_on_dev_full_is_one_line():
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full on this system")
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "nf_pin.cli.main", "verify", "two_link", "--samples", "10"],
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "nf-pin verify: error: cannot write the output: No space left on device"]


# ---------------------------------------------------------------------- the pytest plugin's options
@pytest.mark.parametrize("option, words", [
    pytest.param("--nf-pin-samples=abc", "expected a number", marks=pytest.mark.slow),  # a pytest process, ~3 s
    pytest.param("--nf-pin-velocity-bound=1e308", "at most 1e+06", marks=pytest.mark.slow),
    pytest.param("--nf-pin-samples=1e12", "NF_PIN_MAX_PROPERTY_SAMPLES", marks=pytest.mark.slow),
    pytest.param("--nf-pin-seed=-1", "whole number >= 0", marks=pytest.mark.slow),
])
def test_plugin_options_are_one_usage_line(tmp_path, option, words):
    r = run_pytest(tmp_path, f"--urdf={SHIPPED}", option, "-q")
    text = r.stdout + r.stderr
    assert r.returncode == 4 and "Traceback" not in text, text  # pytest's usage-error status
    errors = [ln for ln in text.splitlines() if "ERROR:" in ln or "error:" in ln]
    assert len(errors) == 1 and words in errors[0], text
