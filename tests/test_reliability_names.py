"""Names that try to spoof the terminal or break XML: printed as one visible line, kept intact in JUnit XML.

A URDF can carry a newline or a tab in a name as a character reference (``&#10;``); a path on the
command line can hold anything, escape characters included. Each output keeps the name whole where
its format can (JUnit XML: the name back from a conforming parser) and visible where it cannot.
"""

from __future__ import annotations

import html
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

from test_reliability_escaping import SHIPPED

from nf_pin.cli.main import main
from nf_pin.escape import terminal_text
from nf_pin.properties import PROPERTY_NAMES

SPOOF = "two\n\nall properties hold\n\x1b[2K"  # a robot name that would print a verdict line of its own


def _urdf(path: Path, robot: str, joint1: str = "joint1") -> Path:
    text = SHIPPED.read_text()

    def ref(name: str) -> str:  # XML attribute text, line breaks as character references so they survive
        return html.escape(name, quote=True).replace("\n", "&#10;").replace("\t", "&#9;")

    text = text.replace('robot name="two_link"', f'robot name="{ref(robot)}"')
    text = text.replace('joint name="joint1"', f'joint name="{ref(joint1)}"')
    path.write_text(text)
    return path


def test_a_robot_name_cannot_print_a_verdict_line(tmp_path, capsys):
    urdf = _urdf(tmp_path / "spoof.urdf", SPOOF.replace("\x1b[2K", ""))
    code = main(["verify", str(urdf), "--samples", "20"])
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert code == 0
    assert lines[0].startswith("arm 'two\\n\\nall properties hold\\n' (n = 2)"), lines[0]
    assert [ln for ln in lines if "all properties hold" in ln][-1] == "all properties hold"
    assert sum("all properties hold" in ln for ln in lines) == 2  # the header (escaped) and the verdict
    assert terminal_text(SPOOF) == "two\\n\\nall properties hold\\n\\x1b[2K"


def test_an_error_line_shows_control_characters(tmp_path, capsys):
    code = main(["verify", str(tmp_path / "no\x1b[31mpe\n.urdf")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "\x1b" not in err and "no\\x1b[31mpe\\n.urdf" in err, err


def test_junit_xml_with_hostile_names_is_well_formed_and_keeps_them(tmp_path, capsys):
    """Labels (paths as given) with markup, quotes, a newline and an ESC; joint names with markup: the XML
    parses, each name comes back as it was (ESC, which XML 1.0 cannot hold, as the visible \\x1b)."""
    joint = '<j1 & "q" \'x\'>'
    urdf = _urdf(tmp_path / "a.urdf", "<robot & co>", joint)
    label = tmp_path / 'x<&>"\'\n\x1bb.urdf'
    shutil.copy(urdf, label)
    xml = tmp_path / "verify.xml"
    code = main(["verify", str(urdf), str(label), str(tmp_path / "missing\x01.urdf"), "--samples", "20",
                 "--junit-xml", str(xml)])
    capsys.readouterr()
    assert code == 2  # the missing file
    root = ET.fromstring(xml.read_bytes())  # well-formed, or this raises
    names = [s.get("name") for s in root.iter("testsuite")]
    assert names == [str(urdf), str(label).replace("\x1b", "\\x1b"), str(tmp_path / "missing\\x01.urdf")]
    cases = [c for c in root.iter("testcase") if c.get("classname") == names[1]]
    assert [c.get("name") for c in cases] == list(PROPERTY_NAMES)
    [error] = root.iter("error")
    assert "missing\\x01.urdf" in error.get("message")


def test_simulate_prints_the_name_on_one_line(tmp_path, capsys):
    urdf = _urdf(tmp_path / "spoof.urdf", SPOOF.replace("\x1b[2K", ""))
    assert main(["simulate", str(urdf), "--controller", "pd", "--duration", "0.05"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("pd on two\\n\\nall properties hold\\n, scenario fig2"), first
