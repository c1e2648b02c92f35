"""``nf-pin verify ARM``: check the paper's assumptions on an arm.

Runs :func:`nf_pin.properties.verify_properties` (Properties 1-2, Remark 2, ``G^-1 = M``) and,
when gains are given, the Theorem's condition (30) with ``M_G`` at the velocity bound::

    nf-pin verify two_link
    nf-pin verify ur5 --samples 500 --velocity-bound 2 --json
    nf-pin verify two_link --K 60 60 --r 5 5 --v-max 3.2
    nf-pin verify urdf/*.urdf --junit-xml verify.xml     # several arms (the pre-commit hook)

``--json`` prints one shape whatever the number of arms: a list with one object per arm, the
report's (:meth:`PropertyReport.to_dict`) or ``{"arm": SPEC, "error": MESSAGE}`` for an arm that
could not be loaded. A continuous joint is read as a revolute one in [-pi, pi] (its angle is one
coordinate of q; Pinocchio itself gives it two, cos and sin): the text report says so.

Exit status: 0 when every property holds, 1 when one does not, 2 on bad input (with several arms:
2 if any could not be loaded, else 1 if a property failed on any). A
``gain_condition`` without ``--v-max`` that could still hold is undecided (``V_max`` is measured
along a controller run, ``nf-pin simulate``) and does not count as a failure.
"""

from __future__ import annotations

import argparse
import sys

from nf_pin.arm.urdf import continuous_joints
from nf_pin.atomic import check_output_path, write_atomically
from nf_pin.cli.common import (
    add_lock_joints,
    load_arm,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
    print_json,
)
from nf_pin.escape import terminal_text
from nf_pin.exceptions import InvalidInputError, NfPinError
from nf_pin.limits import PROPERTY_SAMPLES
from nf_pin.properties import PropertyReport, verify_properties
from nf_pin.properties.junit import junit_xml

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``nf-pin verify``."""
    parser.add_argument("arm", nargs="+",
                        help="built-in arm (two_link, ur5, panda, any example-robot-data arm) or a URDF path; "
                             "several are checked one after the other")
    parser.add_argument("--samples", type=positive_int, default=200, help="random states to test (default: 200)")
    parser.add_argument("--velocity-bound", type=positive_float, default=None, metavar="V",
                        help="bound on every |q'_k| (rad/s or m/s) for the velocities and M_G "
                             "(default: the URDF velocity limits, at most 10)")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="random seed (default: 0)")
    add_lock_joints(parser)
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--K", nargs="+", type=positive_float, default=None, metavar="K_i",
                        help="feedback gain K of Eq. (25): one value or one per joint (diagonal); adds gain_condition")
    parser.add_argument("--r", nargs="+", type=positive_float, default=None, metavar="r_i",
                        help="metric gain r of Eq. (13): one value or one per joint (diagonal)")
    parser.add_argument("--v-max", type=nonnegative_float, default=None, metavar="V_MAX",
                        help="sup_t ||V|| of Eqs. (27)-(28) from a controller run, for condition (30)")
    parser.add_argument("--junit-xml", default=None, metavar="FILE",
                        help="also write the results as JUnit XML (one test case per property) for CI")


def run(args: argparse.Namespace) -> int:
    """Verify, print a table or JSON (and JUnit XML); 0 if everything holds, 1 otherwise, 2 on a bad arm."""
    if (args.K is None) != (args.r is None):
        raise InvalidInputError("condition (30) needs both gains: pass --K and --r together")
    if args.v_max is not None and args.K is None:
        raise InvalidInputError("--v-max is used by condition (30): pass --K and --r with it")
    PROPERTY_SAMPLES.check(args.samples, asked=f"--samples {args.samples}", fix="use fewer --samples")
    junit = check_output_path(args.junit_xml, suffix=".xml") if args.junit_xml else None
    if len(args.arm) == 1 and junit is None and not args.json:  # one arm: its error is the command's error
        report = _verify_one(args.arm[0], args)
        if args.json:
            print_json(report.to_dict())
        else:
            print(format_report(report))
        return 0 if report.all_hold else 1
    results: list[tuple[str, PropertyReport | str]] = []
    reports = []
    for i, spec in enumerate(args.arm):
        try:
            report = _verify_one(spec, args)
        except NfPinError as exc:
            print(f"nf-pin verify: error: {terminal_text(exc)}", file=sys.stderr)
            results.append((spec, str(exc)))
            reports.append({"arm": spec, "error": str(exc)})
            continue
        results.append((spec, report))
        reports.append(report.to_dict())
        if not args.json:
            print(("\n" if i else "") + format_report(report))
    if args.json:
        print_json(reports)
    if junit is not None:
        write_atomically(junit, junit_xml(results))
    if any(isinstance(r, str) for _, r in results):
        return 2
    return 0 if all(r.all_hold for _, r in results if not isinstance(r, str)) else 1  # no str left: returned 2


def _verify_one(spec: str, args: argparse.Namespace):
    arm = load_arm(spec, lock_joints=args.lock_joints)
    report = verify_properties(arm, samples=args.samples, velocity_bound=args.velocity_bound, seed=args.seed)
    if args.K is not None:
        report = report.with_gain_condition(args.K, args.r, args.v_max)
    continuous = sorted(continuous_joints(arm.source) & set(arm.joint_names))
    if continuous and not args.json:
        print(f"note: continuous joint{'s' * (len(continuous) > 1)} {', '.join(continuous)} read as revolute in "
              "[-pi, pi]: the angle is one coordinate of q (Pinocchio's own reading has two, cos and sin, nq > nv), "
              "with no position limit", file=sys.stderr)
    return report


def format_report(report) -> str:
    """The report as an aligned table: name, holds (yes / NO / n/a), value, explanation."""
    bound = ", ".join(f"{v:g}" for v in report.velocity_bound)
    lines = [f"arm '{terminal_text(report.arm)}' (n = {report.n}): {report.samples} samples, seed {report.seed}, "
             f"velocity bound |q'_k| <= [{bound}]", ""]
    rows = [("property", "holds", "value", "explanation")]
    for p in report.properties:
        rows.append((p.name, {True: "yes", False: "NO", None: "n/a"}[p.holds], _format_value(p.value),
                     terminal_text(p.explanation)))
    widths = [max(len(row[i]) for row in rows) for i in range(3)]
    for row in rows:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row[:3], widths)) + "  " + row[3])
    failed = [p.name for p in report.properties if p.holds is False]
    lines.append("")
    lines.append("all properties hold" if not failed else f"does not hold: {', '.join(failed)}")
    return "\n".join(lines)


def _format_value(value, prefix: str = "") -> str:
    if isinstance(value, dict):
        parts = []
        for key, v in value.items():
            if v is None or isinstance(v, bool) or key in ("lhs", "holds"):
                continue  # holds is its own column; lhs repeats K_m
            parts.append(_format_value(v, f"{prefix}{key}.") if isinstance(v, dict) else f"{prefix}{key}={_number(v)}")
        return ", ".join(parts)
    return _number(value)


def _number(v) -> str:
    try:
        return f"{float(v):.4g}"
    except (TypeError, ValueError):
        return str(v)
