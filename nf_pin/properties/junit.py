"""Property reports as JUnit XML, so CI systems show each property of each arm as a test case.

One ``<testsuite>`` per arm (named by the arm as given on the command line), one ``<testcase>``
per property: a failed property is a ``<failure>`` whose message names the worst sample
``(q, q')`` and the size of the violation; an undecided ``gain_condition`` is ``<skipped>``; an arm
that could not be loaded is one ``<testcase name="load">`` with an ``<error>``.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from nf_pin.properties.verify import PropertyReport

__all__ = ["junit_xml"]


#: Characters XML 1.0 cannot hold, even as a character reference (C0 controls but tab, LF, CR;
#: surrogates; U+FFFE, U+FFFF).
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def _xml(text) -> str:
    """``text`` with the characters XML cannot hold written as visible ``\\xNN`` escapes; the rest intact
    (ElementTree escapes ``& < > "`` and line breaks in attributes)."""
    return _NOT_XML.sub(lambda m: f"\\x{ord(m.group(0)):02x}" if ord(m.group(0)) < 0x100 else
                        f"\\u{ord(m.group(0)):04x}", str(text))


def _vector(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v, dtype=float).ravel()) + "]"


def _failure_text(check) -> str:
    text = f"property '{check.name}' does not hold"
    w = check.worst
    if w:
        where = f"q = {_vector(w['q'])}" + (f", q' = {_vector(w['qd'])}" if w.get("qd") is not None else "")
        text += f" at {where}: {w['measure']} = {w['violation']:.6g}"
    return text + f" ({check.explanation})"


def junit_xml(results: Sequence[tuple[str, PropertyReport | str]]) -> str:
    """JUnit XML for ``[(label, PropertyReport or the error message of a failed load), ...]``."""
    suites = ET.Element("testsuites", name="nf-pin verify")
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for label, result in results:
        label = _xml(label)
        suite = ET.SubElement(suites, "testsuite", name=label)
        counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
        if isinstance(result, str):
            case = ET.SubElement(suite, "testcase", classname=label, name="load")
            ET.SubElement(case, "error", message=_xml(result), type="URDFError").text = _xml(result)
            counts.update(tests=1, errors=1)
        else:
            for check in result.properties:
                case = ET.SubElement(suite, "testcase", classname=label, name=_xml(check.name))
                counts["tests"] += 1
                if check.holds is False:
                    text = _xml(_failure_text(check))
                    ET.SubElement(case, "failure", message=text, type="PropertyFailure").text = text
                    counts["failures"] += 1
                elif check.holds is None:
                    ET.SubElement(case, "skipped", message=_xml(check.explanation))
                    counts["skipped"] += 1
                ET.SubElement(case, "system-out").text = _xml(check.explanation)
        for key, value in counts.items():
            suite.set(key, str(value))
            totals[key] += value
    for key, value in totals.items():
        suites.set(key, str(value))
    ET.indent(suites)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(suites, encoding="unicode") + "\n"
