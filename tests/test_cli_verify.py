"""``nf-pin verify``: exit status, table, JSON schema, one-line errors.

Most tests run the real dispatcher :func:`nf_pin.cli.main.main` in-process with only the
``verify`` sub-command registered, so they do not depend on the other sub-commands' modules. The
tests at the end run the installed ``nf-pin`` console script and ``python -m nf_pin.cli.main``;
they are skipped while a module that ``main`` imports is missing.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

import nf_pin.cli.main as cli_main
from nf_pin.properties import PROPERTY_NAMES

FAST = ["--samples", "6"]
CONSOLE_SCRIPT = Path(sys.executable).with_name("nf-pin")

# The dispatcher with only `verify`, for a subprocess that behaves like the console script.
HARNESS = ("import sys, nf_pin.cli.main as m; m.COMMANDS = {'verify': m.COMMANDS['verify']}; "
           "sys.exit(m.main(sys.argv[1:]))")


@pytest.fixture
def verify(monkeypatch, capsys):
    """Run ``nf-pin verify ARGS`` in-process; returns (exit status, stdout, stderr)."""
    monkeypatch.setattr(cli_main, "COMMANDS", {"verify": cli_main.COMMANDS["verify"]})

    def run(*args):
        try:
            code = cli_main.main(["verify", *map(str, args)])
        except SystemExit as exc:  # argparse errors
            code = exc.code
        out, err = capsys.readouterr()
        return code, out, err

    return run


def assert_one_line_error(code, out, err, fragment):
    assert code == 2, (out, err)
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and fragment in err, err


# ---------------------------------------------------------------------- success and failure


@pytest.mark.parametrize("arm", ["two_link", pytest.param("ur5", marks=pytest.mark.slow)])
def test_all_hold(verify, arm):
    code, out, err = verify(arm, *FAST)
    assert code == 0, out + err
    assert "all properties hold" in out
    rows = [line.split() for line in out.splitlines() if line.split() and line.split()[0] in PROPERTY_NAMES]
    assert [row[0] for row in rows] == list(PROPERTY_NAMES) and all(row[1] == "yes" for row in rows)


def test_json_schema(verify):
    code, out, _ = verify("two_link", "--samples", "5", "--seed", "3", "--velocity-bound", "2", "--json")
    assert code == 0
    [d] = json.loads(out)  # one shape: a list, one entry per arm
    got = (d["arm"], d["n"], d["samples"], d["seed"], d["velocity_bound"], d["all_hold"])
    assert got == ("two_link", 2, 5, 3, [2.0, 2.0], True)
    assert [p["name"] for p in d["properties"]] == list(PROPERTY_NAMES)
    for p in d["properties"]:
        assert set(p) == {"name", "holds", "value", "tolerance", "explanation"}
        assert p["holds"] is True and isinstance(p["explanation"], str)


def test_prismatic_arm_exits_1(verify, prismatic_urdf):
    code, out, _ = verify(prismatic_urdf, *FAST)
    assert code == 1
    assert any(line.split()[:2] == ["trigonometric_inertia", "NO"] for line in out.splitlines() if line.strip())
    assert "does not hold: trigonometric_inertia" in out
    code, out, _ = verify(prismatic_urdf, *FAST, "--json")
    holds = {p["name"]: p["holds"] for p in json.loads(out)[0]["properties"]}
    assert code == 1 and holds.pop("trigonometric_inertia") is False and all(holds.values())


# ---------------------------------------------------------------------- condition (30)


def test_gain_condition_with_v_max(verify):
    code, out, _ = verify("two_link", *FAST, "--velocity-bound", "3.5", "--K", "100", "80", "--r", "12", "12",
                          "--v-max", "2", "--json")
    entry = json.loads(out)[0]["properties"][-1]
    assert code == 0 and entry["name"] == "gain_condition" and entry["holds"] is True
    assert entry["value"]["K_m"] == 80 and entry["value"]["r_m"] == 12 and entry["value"]["V_max"] == 2


def test_gain_condition_without_v_max_is_pending(verify):
    code, out, _ = verify("two_link", *FAST, "--velocity-bound", "3.5", "--K", "100", "80", "--r", "12")
    assert code == 0
    line = next(line for line in out.splitlines() if line.startswith("gain_condition"))
    assert line.split()[1] == "n/a"
    assert "V_max comes from a controller run: pass --v-max or use nf-pin simulate" in line


def test_gain_condition_failing_exits_1(verify):
    code, out, _ = verify("two_link", *FAST, "--K", "1", "--r", "1", "--v-max", "0")
    assert code == 1 and "does not hold: gain_condition" in out


# ---------------------------------------------------------------------- bad input


@pytest.mark.parametrize("args, fragment", [
    (["no_such_arm"], "unknown arm 'no_such_arm'"),
    (["/nonexistent/arm.urdf"], "URDF file not found"),
    (["two_link", "--samples", "0"], "--samples"),
    (["two_link", "--samples", "many"], "--samples"),
    (["two_link", "--velocity-bound", "-1"], "--velocity-bound"),
    (["two_link", "--seed", "-3"], "--seed"),
    (["two_link", "--K", "10"], "pass --K and --r together"),
    (["two_link", "--v-max", "1"], "pass --K and --r with it"),
    (["two_link", "--K", "1", "2", "3", "--r", "1"], "2 diagonal entries"),
    (["two_link", "--K", "nan", "--r", "1"], "--K"),
])
def test_bad_input_exits_2(verify, args, fragment):
    assert_one_line_error(*verify(*args), fragment)


@pytest.mark.parametrize("filename, fragment", [("not_xml.urdf", "not a URDF"), ("not_a_robot.urdf", "not a URDF"),
                                                ("missing_child_link.urdf", "which is not defined")])
def test_bad_urdf_exits_2(verify, data_dir, filename, fragment):
    assert_one_line_error(*verify(data_dir / filename), fragment)


# ---------------------------------------------------------------------- real processes


@pytest.mark.slow
def test_subprocess_dispatcher():
    ok = subprocess.run([sys.executable, "-c", HARNESS, "verify", "two_link", *FAST], capture_output=True, text=True)
    assert ok.returncode == 0 and "all properties hold" in ok.stdout, ok.stderr
    bad = subprocess.run([sys.executable, "-c", HARNESS, "verify", "no_such_arm"], capture_output=True, text=True)
    assert_one_line_error(bad.returncode, bad.stdout, bad.stderr, "unknown arm")


# the two-link run stays in the fast tier: it catches a broken console script or CLI import
@pytest.mark.parametrize("arm", ["two_link", pytest.param("ur5", marks=pytest.mark.slow)])
def test_console_script(arm):
    done = subprocess.run([str(CONSOLE_SCRIPT), "verify", arm, *FAST, "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    [d] = json.loads(done.stdout)
    assert d["arm"] == arm and [p["name"] for p in d["properties"]] == list(PROPERTY_NAMES) and d["all_hold"]


@pytest.mark.slow
def test_python_m_main(prismatic_urdf, data_dir):
    base = [sys.executable, "-m", "nf_pin.cli.main", "verify"]
    assert subprocess.run(base + ["two_link", *FAST], capture_output=True).returncode == 0
    assert subprocess.run(base + [str(prismatic_urdf), *FAST], capture_output=True).returncode == 1
    for args in (["no_such_arm"], [str(data_dir / "not_xml.urdf")], ["two_link", "--samples", "-1"]):
        done = subprocess.run(base + args, capture_output=True, text=True)
        assert_one_line_error(done.returncode, done.stdout, done.stderr, "error")
