"""A catalogue of bad URDFs through the real CLI, and a property-based test that mutates a valid one.

Every entry is ``urdf/two_link.urdf`` changed by ONE edit (a text replacement), run through
``nf-pin verify FILE`` (the real dispatcher :func:`nf_pin.cli.main.main`, stdout and stderr captured
at the file-descriptor level, so C++ messages of urdfdom/Pinocchio would show). A bad file must
give exit 2 and exactly one stderr line containing the listed words, no traceback; a file that is
unusual but valid (another encoding, a continuous joint, a missing mesh) must verify.

Run as a script (``python tests/test_urdf_catalogue.py``) to classify every entry in subprocesses
(clear / traceback / hang / silent) against whichever nf_pin is on the path.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest

import nf_pin.cli.main as cli_main
from nf_pin import Arm

REPO = Path(__file__).resolve().parents[1]
VALID = (REPO / "urdf" / "two_link.urdf").read_text()
LIMIT = '<limit lower="-3.141592653589793" upper="3.141592653589793" effort="5000" velocity="50"/>'
LINK2_INERTIA = '<mass value="6.25"/>\n      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
JOINT2 = '<joint name="joint2" type="revolute">'
J2_AXIS = '<origin xyz="1.0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 -1 0"/>'
L2_VISUAL = '<geometry><cylinder radius="0.025" length="1.0"/></geometry>'


def _last(old: str, new: str):
    """Replace the LAST occurrence of ``old`` (joint2 / link2 come after joint1 / link1)."""
    def edit(text: str) -> str:
        i = text.rindex(old)
        return text[:i] + new + text[i + len(old):]
    return edit


def _first(old: str, new: str):
    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)
    return edit


def _latin1(text: str) -> bytes:
    return text.replace('<?xml version="1.0"?>', '<?xml version="1.0" encoding="ISO-8859-1"?>').replace(
        "<robot", "<!-- bras à deux segments, réglé -->\n<robot", 1).encode("latin-1")


# id -> (edit, expected exit code, words the stderr line must contain)
CATALOGUE = {
    "nan_mass": (_last('<mass value="6.25"/>', '<mass value="nan"/>'), 2, ["link 'link2'", "mass", "not finite"]),
    "inf_mass": (_last('<mass value="6.25"/>', '<mass value="inf"/>'), 2, ["link 'link2'", "not finite"]),
    "negative_mass": (_last('<mass value="6.25"/>', '<mass value="-6.25"/>'), 2, ["link 'link2'", "negative"]),
    "mass_not_a_number": (_last('<mass value="6.25"/>', '<mass value="heavy"/>'), 2, ["link 'link2'", "mass"]),
    "nan_inertia": (_last('iyy="0.01"', 'iyy="nan"'), 2, ["link 'link2'", "iyy", "not finite"]),
    "inertia_not_pd": (_last('ixx="0.01"', 'ixx="-0.01"'), 2, ["link 'link2'", "not positive definite"]),
    "inertia_triangle": (_last('izz="0.01"', 'izz="0.5"'), 2, ["link 'link2'", "triangle inequality"]),
    "inertia_missing_attribute": (_last(' iyz="0"', ''), 2, ["link 'link2'", "iyz"]),
    "zero_mass_with_inertia": (_first('<mass value="10.0"/>', '<mass value="0"/>'), 2, ["link 'link1'", "mass 0"]),
    "nan_inertial_origin": (_last('<origin xyz="1.0 0 0" rpy="0 0 0"/>\n      <mass',
                                  '<origin xyz="nan 0 0" rpy="0 0 0"/>\n      <mass'), 2,
                            ["link 'link2' inertial", "origin", "not finite"]),
    "inf_joint_origin": (_last(J2_AXIS, '<origin xyz="1.0 inf 0" rpy="0 0 0"/>\n    <axis xyz="0 -1 0"/>'), 2,
                         ["joint 'joint2'", "origin", "not finite"]),
    "nan_visual_rpy": (_last('<origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>',
                             '<origin xyz="0.5 0 0" rpy="0 nan 0"/>'), 2, ["link 'link2' visual", "not finite"]),
    "massless_last_link": (_last(LINK2_INERTIA, '<mass value="0"/>\n      '
                                 '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'), 2,
                           ["joint 'joint2'", "moves no mass", "singular"]),
    "no_inertial_last_link": (lambda t: re.sub(r"(<link name=\"link2\">)\s*<inertial>.*?</inertial>", r"\1", t,
                                               flags=re.S), 2, ["joint 'joint2'", "moves no mass"]),
    "point_mass_on_axis": (_last('<origin xyz="1.0 0 0" rpy="0 0 0"/>\n      <mass value="6.25"/>\n      '
                                 '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>',
                                 '<origin xyz="0 0 0" rpy="0 0 0"/>\n      <mass value="6.25"/>\n      '
                                 '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'), 2,
                           ["singular", "joint 'joint2'"]),
    "zero_axis": (_last('<axis xyz="0 -1 0"/>', '<axis xyz="0 0 0"/>'), 2, ["joint 'joint2'", "zero length"]),
    "axis_two_numbers": (_last('<axis xyz="0 -1 0"/>', '<axis xyz="0 -1"/>'), 2, ["joint 'joint2'", "three numbers"]),
    "nan_axis": (_last('<axis xyz="0 -1 0"/>', '<axis xyz="0 nan 0"/>'), 2, ["joint 'joint2'", "axis", "not finite"]),
    "inverted_limits": (_last(LIMIT, '<limit lower="1" upper="-1" effort="5000" velocity="50"/>'), 2,
                        ["joint 'joint2'", "inverted", "lower 1 > upper -1"]),
    "nan_limit": (_last(LIMIT, '<limit lower="nan" upper="1" effort="5000" velocity="50"/>'), 2,
                  ["joint 'joint2'", "lower", "not finite"]),
    "limit_without_effort": (_last(' effort="5000" velocity="50"', ' velocity="50"'), 2, ["joint 'joint2'", "effort"]),
    "negative_velocity_limit": (_last('velocity="50"', 'velocity="-50"'), 2, ["joint 'joint2'", "negative"]),
    "revolute_without_limit": (_last("    " + LIMIT + "\n", ""), 2, ["joint 'joint2'", "no <limit", "continuous"]),
    "duplicate_joint_names": (_first(JOINT2, '<joint name="joint1" type="revolute">'), 2,
                              ["joint 'joint1'", "defined twice"]),
    "mimic_joint": (_last(LIMIT, LIMIT + '\n    <mimic joint="joint1" multiplier="1" offset="0"/>'), 2,
                    ["joint 'joint2'", "mimic", "--lock-joints joint2"]),
    "floating_joint": (_first(JOINT2, '<joint name="joint2" type="floating">'), 2, ["joint 'joint2'", "floating"]),
    "unknown_child_link": (_last('<child link="link2"/>', '<child link="link3"/>'), 2, ["link3", "not defined"]),
    # valid but unusual: must give a correct result (exit 0, all properties hold)
    "latin1_encoding": (_latin1, 0, []),
    "continuous_joint": (_first(JOINT2, '<joint name="joint2" type="continuous">'), 0,
                         ["note", "continuous joint joint2", "read as revolute"]),
    "missing_relative_mesh": (_last(L2_VISUAL, '<geometry><mesh filename="meshes/forearm.stl"/></geometry>'), 0,
                              ["warning", "meshes/forearm.stl", "not found"]),
    "missing_package_mesh": (_last(L2_VISUAL, '<geometry><mesh filename="package://nowhere/forearm.dae"/></geometry>'),
                             0, ["warning", "package://nowhere/forearm.dae", "not found"]),
}


def make_urdf(entry: str, directory: Path) -> Path:
    edit = CATALOGUE[entry][0]
    content = edit(VALID)
    path = directory / f"{entry}.urdf"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        assert content != VALID, f"edit of {entry} changed nothing"
        path.write_text(content)
    return path


@pytest.fixture
def cli(capfd):
    """``nf-pin ARGS`` in-process, captured at fd level -> (exit code, stdout, stderr)."""
    def run(*args):
        capfd.readouterr()
        with warnings.catch_warnings():  # as outside pytest: warnings go to stderr
            warnings.simplefilter("default")
            warnings.showwarning = _show_on_stderr
            try:
                code = cli_main.main([str(a) for a in args])
            except SystemExit as exc:
                code = exc.code
        out, err = capfd.readouterr()
        return code, out, err
    return run


def _show_on_stderr(message, category, filename, lineno, file=None, line=None):
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


@pytest.mark.parametrize("entry", sorted(CATALOGUE))
def test_catalogue(entry, tmp_path, cli):
    _, expected, words = CATALOGUE[entry]
    path = make_urdf(entry, tmp_path)
    code, out, err = cli("verify", path, "--samples", "3")
    assert "Traceback" not in err + out
    assert code == expected, (out, err)
    if expected == 2:
        assert len(err.strip().splitlines()) == 1, err
        assert err.startswith("nf-pin verify: error: "), err
    else:
        assert "all properties hold" in out
        assert len(err.strip().splitlines()) == (1 if words else 0), err
    for w in words:
        assert w in err, (w, err)


def test_missing_mesh_keeps_the_primitives(tmp_path):
    """Pinocchio drops every visual when one mesh is missing; the arm keeps the 4 primitives it can draw."""
    path = make_urdf("missing_relative_mesh", tmp_path)
    with pytest.warns(UserWarning, match="1 mesh file"):
        arm = Arm.from_urdf(path)
    full = Arm.from_urdf(REPO / "urdf" / "two_link.urdf")
    assert len(full.visual_model.geometryObjects) == 5
    assert len(arm.visual_model.geometryObjects) == 4


def test_latin1_reads_as_declared(tmp_path):
    path = make_urdf("latin1_encoding", tmp_path)
    with pytest.raises(UnicodeDecodeError):
        path.read_text(encoding="utf-8")  # the file really is not UTF-8
    arm = Arm.from_urdf(path)
    ref = Arm.load("two_link")
    q = np.array([0.3, -0.7])
    np.testing.assert_allclose(arm.mass_matrix(q), ref.mass_matrix(q), rtol=1e-14)


@pytest.mark.parametrize("name", [pytest.param("kinova", marks=pytest.mark.slow), "double_pendulum_continuous"])
def test_continuous_by_name_equals_by_path(name):
    """Arms with continuous joints load by name as by path (continuous read as revolute in [-pi, pi])."""
    import example_robot_data as erd

    by_name = Arm.load(name)
    by_path = Arm.from_urdf(erd.load(name).urdf, package_dirs=[])
    assert by_name.n == by_path.n == by_name.model.nq
    rng = np.random.default_rng(1)
    for q in by_name.random_configurations(3, rng):
        np.testing.assert_allclose(by_name.mass_matrix(q), by_path.mass_matrix(q), rtol=1e-12, atol=1e-12)


def test_massless_gripper_by_name_is_refused_clearly():
    from nf_pin.exceptions import URDFError

    with pytest.raises(URDFError, match="joint 'bravo_finger1_joint' moves no mass.*--lock-joints"):
        Arm.load("bravo7_gripper")


# ---------------------------------------------------------------------- property-based

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_NUMBER_SITES = [(m.start(1), m.end(1)) for m in re.finditer(r'(?:value|ixx|ixy|ixz|iyy|iyz|izz|lower|upper|effort|'
                                                              r'velocity|xyz|rpy)="([^"]*)"', VALID)]
_ELEMENTS = ["inertial", "mass", "inertia", "axis", "limit", "origin", "visual", "joint", "link", "child", "parent"]
_numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32).map(repr),
                     st.sampled_from(["0", "-0", "1e308", "-1e-300", "", "x", "1 2", "0 0 0", "nan nan nan"]),
                     st.lists(st.floats(-10, 10, width=16), min_size=1, max_size=4).map(
                         lambda v: " ".join(f"{x:g}" for x in v)))


@st.composite
def mutated_urdf(draw) -> str:
    text = VALID
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):  # replace one number (or number list) attribute
            sites = [(m.start(1), m.end(1)) for m in re.finditer(
                r'(?:value|ixx|ixy|ixz|iyy|iyz|izz|lower|upper|effort|velocity|xyz|rpy)="([^"]*)"', text)]
            if not sites:
                continue
            a, b = draw(st.sampled_from(sites))
            text = text[:a] + draw(_numbers) + text[b:]
        else:  # delete or duplicate one element
            tag = draw(st.sampled_from(_ELEMENTS))
            matches = list(re.finditer(rf"<{tag}\b[^>]*/>|<{tag}\b[^>]*>.*?</{tag}>", text, flags=re.S))
            if not matches:
                continue
            m = draw(st.sampled_from(matches))
            repl = "" if draw(st.booleans()) else m.group(0) * 2
            text = text[:m.start()] + repl + text[m.end():]
    return text


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=mutated_urdf())
def test_mutations_give_a_clear_error_or_a_physical_model(text, capfd):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "robot.urdf"
        path.write_text(text)
        capfd.readouterr()
        try:
            code = cli_main.main(["verify", str(path), "--samples", "2"])
        except SystemExit as exc:
            code = exc.code
        out, err = capfd.readouterr()
        assert "Traceback" not in out + err
        event(f"exit {code}")
        if code == 2:
            assert len(err.strip().splitlines()) == 1 and "error:" in err, err
            return
        assert code in (0, 1), (code, out, err)
        assert all(line.startswith("nf-pin: warning:") for line in err.strip().splitlines()), err
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            arm = Arm.from_urdf(path)
        rng = np.random.default_rng(0)
        for q in arm.random_configurations(4, rng):
            M = arm.mass_matrix(q)
            assert np.all(np.isfinite(M))
            assert np.linalg.eigvalsh(M)[0] > 0, M


# ---------------------------------------------------------------------- classification script


def classify(timeout: float = 60.0) -> dict:
    """Run every entry in a subprocess; count clear / traceback / hang / silent (see the module docstring)."""
    counts = {"tried": 0, "clear": 0, "correct": 0, "traceback": 0, "hang": 0, "silent": 0}
    harness = "import sys, nf_pin.cli.main as m; sys.exit(m.main(sys.argv[1:]))"
    with tempfile.TemporaryDirectory() as d:
        for entry in sorted(CATALOGUE):
            _, expected, words = CATALOGUE[entry]
            path = make_urdf(entry, Path(d))
            counts["tried"] += 1
            try:
                r = subprocess.run([sys.executable, "-c", harness, "verify", str(path), "--samples", "3"],
                                   capture_output=True, text=True, timeout=timeout, env=dict(os.environ))
            except subprocess.TimeoutExpired:
                counts["hang"] += 1
                print(f"{entry:28s} hang")
                continue
            err = r.stderr.strip()
            if "Traceback" in err:
                kind = "traceback"
            elif r.returncode == 2 and len(err.splitlines()) == 1 and expected == 2:
                kind = "clear"
            elif expected == 0 and r.returncode == 0 and all(w in err for w in words):
                kind = "correct"
            elif r.returncode == 2 and expected == 2:
                kind = "clear" if len(err.splitlines()) == 1 else "traceback"  # C++ lines leaking
            else:
                kind = "silent"
            counts[kind] += 1
            print(f"{entry:28s} {kind:9s} exit {r.returncode}: {err.splitlines()[-1][:110] if err else ''}")
    return counts


if __name__ == "__main__":
    print(classify())
