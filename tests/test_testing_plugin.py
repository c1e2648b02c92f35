"""nf_pin.testing, its pytest plugin, ``nf-pin verify --junit-xml`` and the pre-commit hook, on real URDFs.

The shipped arms pass; URDFs broken by one edit (singular mass matrix, non-positive-definite
inertia, zero axis) and an Arm subclass whose Coriolis matrix is wrong on purpose fail with the
right property named. The plugin runs in a pytest subprocess in a scratch project, the hook
through ``pre-commit try-repo`` on a scratch git repository.
"""

from __future__ import annotations

import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from test_urdf_catalogue import make_urdf

import nf_pin.cli.main as cli_main
from nf_pin import Arm
from nf_pin.properties import PROPERTY_NAMES
from nf_pin.testing import assert_physical, assert_properties

REPO = Path(__file__).resolve().parents[1]
TWO_LINK = REPO / "urdf" / "two_link.urdf"
PRISMATIC = REPO / "urdf" / "prismatic_arm.urdf"
BROKEN = {  # catalogue entry -> (property named by the plugin, words of the message)
    "point_mass_on_axis": ("physical", ["singular", "joint 'joint2'"]),
    "massless_last_link": ("physical", ["joint 'joint2'", "moves no mass"]),
    "inertia_not_pd": ("physical", ["link 'link2'", "not positive definite"]),
    "zero_axis": ("physical", ["joint 'joint2'", "zero length"]),
}
EPS = 0.1


class WrongCoriolis(Arm):
    """The two-link arm with C scaled by 1 + EPS: M' - 2C is then no longer skew-symmetric."""

    def coriolis_matrix(self, q, v):
        return (1 + EPS) * super().coriolis_matrix(q, v)


def _plugin_args() -> list[str]:
    """``-p nf_pin.testing.plugin`` unless the installed nf-pin registers the pytest11 entry point."""
    names = {ep.value for ep in importlib.metadata.entry_points(group="pytest11")}
    return [] if "nf_pin.testing.plugin" in names else ["-p", "nf_pin.testing.plugin"]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


def run_pytest(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *_plugin_args(), *args],
                          cwd=cwd, env=_env(), capture_output=True, text=True, timeout=600)


def outcomes(stdout: str) -> dict[str, str]:
    """``{nodeid: PASSED/FAILED}`` from ``pytest -rA`` short summary lines."""
    return {m.group(2): m.group(1) for m in re.finditer(r"^(PASSED|FAILED|ERROR|SKIPPED) (\S+)", stdout, re.M)}


# ---------------------------------------------------------------------- assertions


def test_assert_properties_passes_on_the_shipped_arm():
    report = assert_properties(TWO_LINK, samples=10)
    assert report.all_hold and [p.name for p in report.properties] == list(PROPERTY_NAMES)


def test_wrong_coriolis_names_skew_symmetry_with_its_configuration():
    arm = WrongCoriolis.from_urdf(TWO_LINK)
    with pytest.raises(AssertionError) as err:
        assert_properties(arm, properties=("symmetry", "skew_symmetry", "christoffel_identity"), samples=20)
    message = str(err.value)
    assert len(message.splitlines()) == 1, message  # only skew_symmetry fails: C(q,.) stays linear and Christoffel
    m = re.search(r"property 'skew_symmetry' does not hold; at q = \[(.*?)\], q' = \[(.*?)\]: .* = ([0-9.e+-]+);",
                  message)
    assert m, message
    q, qd = (np.array(m.group(i).split(", "), float) for i in (1, 2))
    violation = float(m.group(3))
    # Independent: with C~ = (1 + eps) C and M' = C + C^T, N + N^T = -2 eps (C + C^T) = -2 eps M'.
    ref = Arm.from_urdf(TWO_LINK)
    h = 1e-6
    mdot = (ref.mass_matrix(q + h * qd) - ref.mass_matrix(q - h * qd)) / (2 * h)
    C = arm.coriolis_matrix(q, qd)
    N = mdot - 2 * C
    np.testing.assert_allclose(N + N.T, -2 * EPS * mdot, atol=1e-4 * np.linalg.norm(mdot))
    assert 1e-3 < violation < 2 * EPS  # ||N + N^T|| / max(||M'|| + 2||C||) over the samples, far above 1e-6


@pytest.mark.slow
def test_wrong_coriolis_through_the_plugin_report(tmp_path):
    """A user's test file asserting on an Arm subclass, run by pytest: the failure names the property."""
    (tmp_path / "test_mine.py").write_text(
        "from nf_pin import Arm\nfrom nf_pin.testing import assert_properties\n"
        "class Wrong(Arm):\n    def coriolis_matrix(self, q, v):\n        return 1.1 * super().coriolis_matrix(q, v)\n"
        f"def test_coriolis():\n    assert_properties(Wrong.from_urdf({str(TWO_LINK)!r}), samples=10)\n")
    r = run_pytest(tmp_path, "-q")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "property 'skew_symmetry' does not hold; at q = [" in r.stdout


@pytest.mark.parametrize("entry", sorted(BROKEN))
def test_assert_physical_names_the_problem(entry, tmp_path):
    path = make_urdf(entry, tmp_path)
    with pytest.raises(AssertionError) as err:
        assert_physical(path)
    for word in BROKEN[entry][1]:
        assert word in str(err.value), str(err.value)
    with pytest.raises(AssertionError, match="cannot check"):
        assert_properties(path, samples=2)


def test_assert_physical_lists_every_problem(tmp_path):
    text = TWO_LINK.read_text().replace('<axis xyz="0 -1 0"/>', '<axis xyz="0 0 0"/>').replace(
        '<mass value="6.25"/>', '<mass value="-1"/>')
    path = tmp_path / "many.urdf"
    path.write_text(text)
    with pytest.raises(AssertionError, match=r"\(3 problems\)") as err:
        assert_physical(path)
    for where in ("link 'link2'", "joint 'joint1'", "joint 'joint2'"):
        assert where in str(err.value)


def test_shipped_arms_are_physical():
    for path in (TWO_LINK, PRISMATIC):
        assert_physical(path)
    assert_physical(Arm.load("ur5"))


def test_unknown_property_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown property 'skew'"):
        assert_properties(TWO_LINK, properties=("skew",))


# ---------------------------------------------------------------------- pytest plugin


@pytest.mark.slow
def test_plugin_urdf_option_one_item_per_property(tmp_path):
    shutil.copy(TWO_LINK, tmp_path / "two_link.urdf")
    for entry in BROKEN:
        make_urdf(entry, tmp_path)
    args = ["--urdf=two_link.urdf", "--urdf=" + str(PRISMATIC), "--nf-pin-samples", "5", "-rA"]
    args += [f"--urdf={e}.urdf" for e in BROKEN]
    r = run_pytest(tmp_path, *args)
    assert r.returncode == 1, r.stdout + r.stderr
    out = outcomes(r.stdout)
    for prop in ["physical", *PROPERTY_NAMES]:
        assert out[f"two_link.urdf::{prop}"] == "PASSED", r.stdout
    prismatic = {k.rsplit("::", 1)[1]: v for k, v in out.items() if "prismatic_arm.urdf" in k}
    assert {k for k, v in prismatic.items() if v == "FAILED"} == {"trigonometric_inertia"}, prismatic
    for entry, (prop, words) in BROKEN.items():
        assert out[f"{entry}.urdf::{prop}"] == "FAILED"
        lines = [line for line in r.stdout.splitlines() if line.startswith(f"{entry}.urdf: {prop}: ")]
        assert len(lines) == 1 and all(w in lines[0] for w in words), r.stdout
    assert "Traceback" not in r.stdout
    # a URDF that is not physical fails once ("physical"); its properties are skipped, not failed again
    assert sum(v in ("PASSED", "FAILED") for v in out.values()) == 2 * (1 + len(PROPERTY_NAMES)) + len(BROKEN)


@pytest.mark.slow
def test_plugin_ini_option_and_junitxml(tmp_path):
    (tmp_path / "urdf").mkdir()
    shutil.copy(TWO_LINK, tmp_path / "urdf" / "two_link.urdf")
    (tmp_path / "pytest.ini").write_text("[pytest]\nnf_pin_urdfs =\n    urdf/*.urdf\nnf_pin_samples = 4\n"
                                         "nf_pin_properties = positive_definite skew_symmetry\n")
    r = run_pytest(tmp_path, "-rA", "--junitxml", "report.xml")
    assert r.returncode == 0, r.stdout + r.stderr
    assert set(outcomes(r.stdout)) == {f"urdf/two_link.urdf::{p}" for p in ("physical", "positive_definite",
                                                                          "skew_symmetry")}
    cases = ET.parse(tmp_path / "report.xml").getroot().iter("testcase")
    assert sorted(c.get("name") for c in cases) == ["physical", "positive_definite", "skew_symmetry"]
    r = run_pytest(tmp_path, "-rA", "-k", "skew")
    assert set(outcomes(r.stdout)) == {"urdf/two_link.urdf::skew_symmetry"}, r.stdout


def test_plugin_is_registered_in_pyproject():
    text = (REPO / "pyproject.toml").read_text()
    assert '[project.entry-points.pytest11]\nnf_pin = "nf_pin.testing.plugin"' in text


@pytest.mark.slow
def test_example_urdf_repo_tests_pass(tmp_path):
    """examples/urdf-repo: its own tests plus the plugin's items, as a user of the layout would run them."""
    example = tmp_path / "urdf-repo"
    shutil.copytree(REPO / "examples" / "urdf-repo", example)
    r = run_pytest(example, "-rA", "-q")
    assert r.returncode == 0, r.stdout + r.stderr
    out = outcomes(r.stdout)
    assert out["urdf/planar_3link.urdf::skew_symmetry"] == "PASSED"
    assert out["tests/test_robots.py::test_a_wrong_coriolis_is_caught"] == "PASSED"
    assert len(out) == 2 * (1 + len(PROPERTY_NAMES)) + 6


# ---------------------------------------------------------------------- nf-pin verify --junit-xml


def _verify(capfd, *args):
    capfd.readouterr()
    code = cli_main.main(["verify", *map(str, args)])
    return (code, *capfd.readouterr())


def test_verify_junit_xml(tmp_path, capfd):
    bad = make_urdf("zero_axis", tmp_path)
    out = tmp_path / "verify.xml"
    code, stdout, stderr = _verify(capfd, TWO_LINK, PRISMATIC, bad, "--samples", "3", "--junit-xml", out)
    assert code == 2  # a bad file outranks a failed property
    assert stderr.strip().count("\n") == 0 and "zero length" in stderr and "Traceback" not in stderr
    root = ET.parse(out).getroot()
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == [str(TWO_LINK), str(PRISMATIC), str(bad)]
    assert [c.get("name") for c in suites[0].iter("testcase")] == list(PROPERTY_NAMES)
    assert [c.get("name") for c in suites[1].iter("testcase") if c.find("failure") is not None] == \
        ["trigonometric_inertia"]
    failure = next(c for c in suites[1].iter("testcase") if c.find("failure") is not None).find("failure")
    assert "q = [" in failure.get("message")
    assert suites[2].find("testcase/error") is not None and "zero length" in suites[2].find("testcase/error").text
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == (str(2 * len(PROPERTY_NAMES) + 1), "1", "1")
    assert not list(tmp_path.glob(".verify.xml.*"))  # atomic: no temporary file left


def test_verify_several_arms_exit_codes(capfd):
    assert _verify(capfd, TWO_LINK, TWO_LINK, "--samples", "2")[0] == 0
    assert _verify(capfd, TWO_LINK, PRISMATIC, "--samples", "2")[0] == 1


def test_verify_junit_xml_unwritable(tmp_path, capfd):
    code, _, stderr = _verify(capfd, TWO_LINK, "--junit-xml", tmp_path / "no" / "dir.xml")
    assert code == 2 and "does not exist" in stderr and len(stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------------- pre-commit hook


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_pre_commit_try_repo(tmp_path):
    """``pre-commit try-repo <nf-pin> nf-pin-verify --files ...`` on a scratch repository, offline.

    The hook is ``language: system``: it runs the ``nf-pin`` on PATH (here this checkout's, via
    PYTHONPATH), so pre-commit builds no environment and needs no network. try-repo takes the
    committed hook manifest of the nf-pin repository plus its uncommitted changes to tracked files.
    """
    pre_commit = Path(sys.executable).with_name("pre-commit")
    if not pre_commit.exists():
        pytest.skip("pre-commit is not installed (pip install nf-pin[test])")
    scratch = tmp_path / "robots"
    (scratch / "urdf").mkdir(parents=True)
    shutil.copy(TWO_LINK, scratch / "urdf" / "two_link.urdf")
    make_urdf("inertia_not_pd", scratch / "urdf")
    git = ["git", "-c", "user.email=ci@example.org", "-c", "user.name=ci"]
    subprocess.run(git + ["init", "-q"], cwd=scratch, check=True)
    subprocess.run(git + ["add", "urdf"], cwd=scratch, check=True)
    subprocess.run(git + ["commit", "-qm", "robots"], cwd=scratch, check=True)
    env = _env() | {"PRE_COMMIT_HOME": str(tmp_path / "pre-commit-home")}

    def try_repo(*files):
        return subprocess.run([str(pre_commit), "try-repo", str(REPO), "nf-pin-verify", "--files", *files],
                              cwd=scratch, env=env, capture_output=True, text=True, timeout=600)

    ok = try_repo("urdf/two_link.urdf")
    assert ok.returncode == 0 and "Passed" in ok.stdout, ok.stdout + ok.stderr
    bad = try_repo("urdf/two_link.urdf", "urdf/inertia_not_pd.urdf")
    assert bad.returncode == 1 and "Failed" in bad.stdout, bad.stdout + bad.stderr
    assert "- exit code: 2" in bad.stdout and "link 'link2': inertia is not positive definite" in bad.stdout
