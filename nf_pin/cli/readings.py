"""``nf-pin readings ARM``: the paper as written, and each of its ambiguities changed (docs/readings.md).

Prints the table of last-10 s RMS tracking errors per reading and scenario (or, with ``--json``,
the rows ``{reading, settings, scenario, diverged, t_diverged, rms_first10, rms_last10,
tau_max}``), and a verdict line for the literal reading against PD. ``--out`` writes
``readings.csv``, ``readings.md`` and ``readings.png``. Exit status 0 when the study ran (which
readings diverge is its result, printed), 2 on bad input or a run that raised.
"""

from __future__ import annotations

import os
from pathlib import Path

from nf_pin.atomic import OwnedFolder
from nf_pin.cli.common import (
    ARM_HELP,
    add_lock_joints,
    add_preset_argument,
    load_arm,
    positive_float,
    positive_int,
    preset_from_arguments,
    print_json,
)
from nf_pin.escape import terminal_text
from nf_pin.exceptions import InvalidInputError
from nf_pin.readings import BASELINE, EXTENDED, READINGS, ROW_KEYS, markdown_table, run_readings, write_readings
from nf_pin.report import MIN_CLAIM_DURATION
from nf_pin.runner import ProcessExecutor
from nf_pin.simulation import SCENARIOS
from nf_pin.simulation.metrics import window_label

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("arm", metavar="ARM", help=ARM_HELP)
    add_lock_joints(p)
    p.add_argument("--scenarios", nargs="+", default=["fig2", "fig3", "fig4"], metavar="NAME",
                   help="scenarios to run (default: fig2 fig3 fig4)")
    p.add_argument("--duration", type=positive_float, default=50.0, help="simulated seconds per run (default 50)")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step in seconds (default 0.001)")
    p.add_argument("--readings", nargs="+", default=None, metavar="NAME",
                   help="readings to run (default: the literal one, each single change, the interacting pairs, "
                        "the previous nf-paper and the first readings study's combination)")
    p.add_argument("--extended", action="store_true",
                   help="also the neighbours of the first readings study's combination and identification seeds 1, 2")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for readings.csv, readings.md, readings.png")
    p.add_argument("--jobs", type=positive_int, default=min(2, os.cpu_count() or 1),
                   help="worker processes (default: both cores)")
    add_preset_argument(p)
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")


def _verdict(rows: list, duration: float = 50.0) -> list[str]:
    """One line per scenario: the literal reading against PD (withheld for runs too short to judge, as
    ``reproduce`` withholds its claims: :data:`nf_pin.report.MIN_CLAIM_DURATION`)."""
    if duration < MIN_CLAIM_DURATION:
        return [f"verdicts withheld: {duration:g} s runs are too short to judge adaptation (they need "
                f"{MIN_CLAIM_DURATION:g} s or more; the paper shows 50 s)"]
    w = window_label(min(10.0, duration))
    cell = {(r["reading"], r["scenario"]): r for r in rows}
    lines = []
    for s in dict.fromkeys(r["scenario"] for r in rows):
        paper, pd = cell.get(("paper", s)), cell.get((BASELINE, s))
        if paper is None or pd is None:
            continue
        if paper["diverged"]:
            lines.append(f"{s}: the paper as written DIVERGES at {paper['t_diverged']:.1f} s")
        elif pd["diverged"] or paper["last10_norm"] < pd["last10_norm"]:
            lines.append(f"{s}: the paper as written tracks better than PD "
                         f"({paper['last10_norm']:.3g} vs {pd['last10_norm']:.3g} rad, last-{w} RMS |e|)")
        else:
            lines.append(f"{s}: the paper as written is bounded but does NOT track: last-{w} RMS |e| "
                         f"{paper['last10_norm']:.3g} rad vs PD {pd['last10_norm']:.3g} rad")
    return lines


def run(args) -> int:
    load_arm(args.arm, lock_joints=args.lock_joints)  # one clear line for a bad arm, before any work
    bad = [s for s in args.scenarios if s not in SCENARIOS]
    if bad:
        raise InvalidInputError(f"unknown scenario(s) {', '.join(bad)}: use {', '.join(SCENARIOS)}")
    names = args.readings
    if names is not None:
        known = {**READINGS, **EXTENDED}
        unknown = [r for r in names if r not in known and r != BASELINE]
        if unknown:
            raise InvalidInputError(f"unknown reading(s) {', '.join(unknown)}: use {', '.join(known)}")
        if args.extended:
            names = list(names) + [r for r in EXTENDED if r not in names]
    elif args.extended:
        names = list(READINGS) + list(EXTENDED)
    preset = preset_from_arguments(args)
    if preset is not None and preset.controller != "nf-paper":
        raise InvalidInputError(f"--preset {preset.path} is for {preset.controller!r}: the readings run nf-paper "
                                "(a preset of nf-paper sets what every reading starts from)")
    if args.out is not None:
        OwnedFolder(args.out, kind="readings")  # refuse a folder we may not write, before the runs
    rows = run_readings(args.arm, readings=names, scenarios=tuple(args.scenarios), duration=args.duration,
                        dt=args.dt, executor=ProcessExecutor(args.jobs), progress=not args.quiet,
                        lock_joints=tuple(args.lock_joints), preset=None if preset is None else preset.settings)
    files = write_readings(rows, args.out) if args.out is not None else []
    if args.json:
        print_json([{k: r[k] for k in ROW_KEYS} for r in rows])
        return 0
    print(f"{terminal_text(args.arm)}: last-{window_label(min(10.0, args.duration))} RMS tracking error per joint "
          f"(rad), {args.duration:g} s runs")
    print(markdown_table(rows), end="")
    for line in _verdict(rows, args.duration):
        print(line)
    if files:
        print("wrote " + ", ".join(str(f) for f in files))
    return 0
