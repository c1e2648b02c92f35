"""``nf-pin sweep SPEC.toml --out DIR``: a parameter sweep on a dask cluster (see docs/sweep.md).

Exit status: 0 when every point run completed (a diverged point is a result), 1 when some points
failed (their rows are written, with the message, and the others too; a re-run retries them),
2 on bad input (a bad spec, an --out folder that is not a sweep's, ...).
"""

from __future__ import annotations

import sys
from pathlib import Path

from nf_pin.cli.common import positive_int, print_json
from nf_pin.controllers.resolve import load_preset_file
from nf_pin.exceptions import InvalidInputError
from nf_pin.limits import LOCAL_WORKERS
from nf_pin.sweep import load_spec, run_sweep
from nf_pin.sweep.runner import DEFAULT_SCHEDULER_TIMEOUT


def add_arguments(p) -> None:
    p.add_argument("spec", type=Path, help="sweep spec (TOML), e.g. experiments/sweep_payload_disturbance.toml")
    p.add_argument("--out", type=Path, required=True, help="output folder (re-run into it to resume)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on an existing dask cluster, e.g. tcp://host:8786 (default: a LocalCluster)")
    where.add_argument("--serial", action="store_true",
                       help="run the points one after another in this process (no dask), to measure the speed-up")
    p.add_argument("--workers", type=positive_int, metavar="N",
                   help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--scheduler-timeout", type=float, default=DEFAULT_SCHEDULER_TIMEOUT, metavar="S",
                   help="seconds to wait for the --scheduler to answer and for its first worker (default %(default)g)")
    p.add_argument("--csv", action="store_true", help="also write results.csv")
    p.add_argument("--force", action="store_true", help="reuse an --out folder made by a different spec")
    p.add_argument("--limit", type=positive_int, metavar="N", help="run at most N of the points not done yet")
    p.add_argument("--no-figure", action="store_true", help="do not write summary.png")
    p.add_argument("--preset", nargs="+", type=Path, default=(), metavar="FILE",
                   help="preset files (`controller = \"NAME\"` and [settings], partial): each one's settings under the "
                        "spec's [options.NAME] of its controller")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args) -> int:
    if args.workers is not None and (args.scheduler or args.serial):
        raise InvalidInputError("--workers sizes the LocalCluster: it does not apply with --scheduler or --serial")
    if args.workers is not None:
        LOCAL_WORKERS.check(args.workers, asked=f"--workers {args.workers}", fix="use fewer --workers")
    spec = load_spec(args.spec)
    for preset in map(load_preset_file, args.preset):  # the spec's own options win over a preset's
        if preset.controller not in spec.controllers:
            raise InvalidInputError(f"--preset {preset.path} is for {preset.controller!r}, which the sweep does not "
                                    "run")
        spec.options = {**spec.options, preset.controller: {**dict(preset.settings),
                                                             **spec.options.get(preset.controller, {})}}
    report = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers, serial=args.serial,
                       force=args.force, csv=args.csv, limit=args.limit, figure=not args.no_figure,
                       progress=not args.quiet, scheduler_timeout=args.scheduler_timeout)
    if args.json:
        print_json(report.to_dict())
        return _failed(report)
    if report.computed:
        ppm = report.points_per_minute
        where = "serially" if report.mode == "serial" else f"on {report.workers} worker{'s' * (report.workers != 1)}"
        print(f"{report.computed} points run {where} in {report.compute_s:.1f} s: "
              f"{ppm:.1f} points/min (set-up {report.setup_s:.1f} s); "
              f"{report.ok} ok, {report.diverged} diverged, {report.failed} failed")
        if report.not_tracking or report.over_effort:
            print(f"of the {report.ok} ok points, {report.not_tracking} failed to track and {report.over_effort} "
                  "asked more torque than the URDF effort limits (columns tracking, effort_ratio_max)")
    else:
        print("nothing to run: every point is already done")
    if report.reused:
        print(f"{report.reused} points reused from {report.out}")
    if report.pending:
        print(f"{report.pending} of {report.total} points not done yet: run the same command again to continue")
    for f in report.files:
        print(f"wrote {f}")
    return _failed(report)


def _failed(report) -> int:
    """1 (and one line on stderr) when points of this run failed, else 0."""
    if not report.failed:
        return 0
    print(f"nf-pin sweep: {report.failed} of {report.computed} points failed (the 'message' column of "
          f"{report.out / 'results.parquet'} says why; the command run again retries them)", file=sys.stderr)
    return 1
