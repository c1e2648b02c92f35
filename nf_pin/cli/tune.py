"""``nf-pin tune CONTROLLER ARM --trials N --split train --n M --out PRESET.toml``: fair tuning (docs/tuning.md).

A seeded TPE search (Optuna) over the controller's declared search space
(:mod:`nf_pin.controllers.search_space`), every trial run on the same train tasks (the seeded train
suite of ``nf-pin tasks``, or ``--tasks DIR``; test tasks are refused) through the batch runner
(``--workers`` processes, or a Dask cluster with ``--scheduler``); the objective is the tasks'
90th-percentile error, a run that did not track counting as :data:`nf_pin.tuning.PENALTY`. Writes the
best trial's settings as a preset (``controller``, ``[settings]``) with a header comment saying how it
was made. Exit status: 0; 1 when even the best trial lost a train task (no preset is written: it
could not be trusted); 2 on bad input.
"""

from __future__ import annotations

import argparse
import contextlib
import shlex
import sys
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

from nf_pin.atomic import check_output_path
from nf_pin.cli.common import ARM_HELP, add_lock_joints, load_arm, positive_float, positive_int, print_json
from nf_pin.controllers.gains import arm_fingerprint
from nf_pin.controllers.search_space import TUNABLE, search_space
from nf_pin.exceptions import InvalidInputError
from nf_pin.limits import LOCAL_WORKERS, check_steps
from nf_pin.runner import DaskExecutor, ProcessExecutor
from nf_pin.simulation.metrics import MIN_JUDGED_DURATION
from nf_pin.tasks import SPLITS
from nf_pin.tuning import (
    DEFAULT_DURATION,
    PENALTY,
    PERCENTILE,
    factor_text,
    run_duration,
    train_tasks,
    tune,
    write_preset,
)


def _version() -> str:
    """The installed nf-pin's version (the package metadata)."""
    try:
        return metadata.version("nf-pin")
    except metadata.PackageNotFoundError:  # a source tree that is not installed
        return "unknown"

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("controller", metavar="CONTROLLER", help=f"the controller to tune: {', '.join(TUNABLE)}")
    parser.add_argument("arm", metavar="ARM", help=ARM_HELP)
    parser.add_argument("--trials", type=positive_int, required=True, metavar="N",
                        help="trial budget (the same for every controller; trial 0 is the default settings)")
    tasks = parser.add_argument_group("train tasks")
    tasks.add_argument("--split", choices=SPLITS, default=None,
                       help="the seeded suite to tune on, as `nf-pin tasks ARM --split train --n M --seed S` "
                            "draws it (train only: the test split is for judging)")
    tasks.add_argument("--n", type=positive_int, default=None, metavar="M", help="train tasks (default 8)")
    tasks.add_argument("--seed", type=int, default=0, metavar="S",
                       help="seed of the train suite and of the TPE sampler (default 0)")
    tasks.add_argument("--tasks", type=Path, metavar="DIR",
                       help="a folder of task files to tune on instead of a seeded suite (no test-split task)")
    parser.add_argument("--duration", type=positive_float, default=None, metavar="T",
                        help=f"simulated seconds per run (default {DEFAULT_DURATION:g} for a suite, each task's own "
                             "with --tasks; the error is over the last 10 s)")
    parser.add_argument("--out", type=Path, required=True, metavar="PRESET.toml", help="the preset file to write")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run the trials on this dask scheduler (tcp://host:8786) instead of local processes")
    parser.add_argument("--workers", type=positive_int, metavar="N",
                        help="local worker processes (default 2): the width of a batch of trials")
    add_lock_joints(parser)
    parser.add_argument("--json", action="store_true", help="print the study (every trial) as JSON")


@contextlib.contextmanager
def _executor(args):
    if not args.scheduler:
        yield ProcessExecutor(args.workers or 2)
        return
    from distributed import Client  # dask.distributed is heavy: loaded only to run on a cluster

    try:
        client = Client(args.scheduler, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise InvalidInputError(f"cannot connect to the dask scheduler at {args.scheduler}: {exc}") from None
    try:
        if not client.scheduler_info().get("workers"):
            client.wait_for_workers(1)
        yield DaskExecutor(client, key_prefix="nf-pin-tune")
    finally:
        client.close()


def _label(value: float) -> str:
    """What a trial's value is: its p90 error, or (lost tasks ranked, nf_pin.tuning.objective) the objective."""
    return f"p{PERCENTILE:g} error" if value < PENALTY else "objective"


def _command(args) -> str:
    """The command line of this run, from its parsed arguments (every default spelled out)."""
    parts = ["nf-pin", "tune", args.controller, args.arm, "--trials", str(args.trials)]
    if args.tasks is not None:
        parts += ["--tasks", str(args.tasks)]
    else:
        parts += ["--split", args.split, "--n", str(args.n)]
    parts += ["--seed", str(args.seed)]
    if args.duration is not None:
        parts += ["--duration", f"{args.duration:g}"]
    parts += ["--out", str(args.out)]
    if args.scheduler:
        parts += ["--scheduler", args.scheduler]
    if args.workers:
        parts += ["--workers", str(args.workers)]
    if args.lock_joints:
        parts += ["--lock-joints", *args.lock_joints]
    return " ".join(shlex.quote(p) for p in parts)


def run(args) -> int:
    search_space(args.controller)  # an unknown or untunable name: one line before any work
    if args.workers is not None and args.scheduler:
        raise InvalidInputError("--workers sizes the local process pool: it does not apply with --scheduler")
    if args.workers is not None:
        LOCAL_WORKERS.check(args.workers, asked=f"--workers {args.workers}", fix="use fewer --workers")
    if args.tasks is not None and (args.n is not None or args.split is not None):
        raise InvalidInputError("give either --tasks DIR or --split/--n/--seed, not both")
    if args.tasks is None:  # a drawn suite: every default spelled out (the preset's command line says them)
        args.split = args.split or "train"
        args.n = args.n if args.n is not None else 8
        args.duration = args.duration if args.duration is not None else DEFAULT_DURATION
    if args.seed < 0:
        raise InvalidInputError(f"--seed must be a whole number >= 0, got {args.seed}")
    out = check_output_path(args.out, suffix=".toml")
    arm = load_arm(args.arm, lock_joints=args.lock_joints)
    tasks = train_tasks(arm, split=args.split or "train", n=args.n or 8, seed=args.seed, tasks_dir=args.tasks,
                        duration=args.duration)
    for task in tasks:  # every run's length, checked before any trial
        length = run_duration(task, args.duration)
        given = f"--duration {length:g}" if args.duration is not None else f"task {task.name}: duration {length:g}"
        if length < MIN_JUDGED_DURATION:
            raise InvalidInputError(f"{given}: a run shorter than {MIN_JUDGED_DURATION:g} s is not judged (the "
                                    "initial error has not settled); give --duration 10 or more")
        check_steps(length, 1e-3, names=("--duration", "--dt"))

    def report(trial) -> None:  # one line per trial on stderr (stdout keeps the JSON clean)
        fac = factor_text(trial.factors)
        lost = sum(s != "tracking" for s in trial.statuses)
        print(f"trial {trial.number}: {_label(trial.value)} {trial.value:.4g}"
              f"{f' ({lost} task(s) lost)' if lost else ''} [{fac}]", file=sys.stderr, flush=True)

    with _executor(args) as executor:
        result = tune(args.controller, args.arm, tasks, trials=args.trials, duration=args.duration, seed=args.seed,
                      executor=executor, lock_joints=args.lock_joints, on_trial=report)
    best, default = result.best, result.default
    command = _command(args)
    if args.json:
        print_json({**result.to_dict(), "command": command, "out": str(out) if result.trusted else None})
    if not result.trusted:
        print(f"nf-pin tune: the best of {args.trials} trials still lost a train task ({_label(best.value)} "
              f"{best.value:.4g}, statuses {', '.join(best.statuses)}): no preset written; give more --trials or "
              "check the controller on these tasks", file=sys.stderr)
        return 1
    date = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    if args.tasks:
        where = f"--tasks {args.tasks}"
    else:
        locked = f" --lock-joints {' '.join(args.lock_joints)}" if args.lock_joints else ""
        where = (f"nf-pin tasks {args.arm} --split {args.split} --n {args.n} --seed {args.seed} "
                 f"--duration {args.duration:g}{locked}")
    each = f"{args.duration:g} s each" if args.duration is not None else "each task's duration"
    header = [f"nf-pin tuned preset: {args.controller} on {args.arm}",
              f"command: {command}",
              f"trial budget: {args.trials} trials (TPE, seed {args.seed}; trial 0 the defaults) x {len(tasks)} train "
              f"tasks ({where}), {each}",
              f"objective: p{PERCENTILE:g} over the tasks of the max-joint last-10 s RMS error (rad; a run that did "
              f"not track = {PENALTY:g}; a p90 at {PENALTY:g} is {PENALTY:g} (1 + lost / n) + the tracked ones' "
              "median): "
              f"{best.value:.6g} (trial {best.number}); defaults {default.value:.6g}",
              "factors on the defaults: " + factor_text(best.factors, digits=4),
              f"date: {date}; nf-pin {_version()}"]
    write_preset(out, args.controller, best.settings, header, arm=arm_fingerprint(arm))
    if not args.json:
        print(f"{args.controller} on {args.arm}: p{PERCENTILE:g} error {best.value:.4g} (trial {best.number} of "
              f"{args.trials}; defaults {default.value:.4g}) in {result.wall_s:.1f} s on {result.workers} "
              f"worker(s); preset written to {out}")
    return 0
