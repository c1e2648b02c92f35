"""``nf-pin bench ARM --split test --n N --seed S --controllers C ... --out DIR``: the league.

Every controller on every task (a folder of task files, ``--task`` files, or a suite drawn as
``nf-pin tasks`` draws it), through the batch runner (two processes, or ``--scheduler`` a Dask
cluster), resumable (the same command continues an interrupted league), with a progress bar. Writes
``league.md``, ``league.csv`` and ``league.png`` into ``--out`` (docs/league.md); ``--json`` prints
``{"controllers": [...], "runs": [...]}``. Exit status 0; 1 when a run failed (an error, not a
result) or is not done; 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys

from nf_pin.cli.common import ARM_HELP, add_lock_joints, load_arm, positive_float, positive_int, print_json
from nf_pin.controllers.registry import CONTROLLER_NAMES, CONTROLLERS
from nf_pin.controllers.resolve import resolve
from nf_pin.exceptions import InvalidInputError
from nf_pin.league import DEFAULT_CONTROLLERS, SHIPPED_PRESETS, LeagueSpec, league_preset, run_league, write_league
from nf_pin.limits import LOCAL_WORKERS, SWEEP_POINTS, check_steps
from nf_pin.runner import make_controller
from nf_pin.tasks import SPLITS, SuiteOptions, load_task, load_tasks, make_suite

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("arm", metavar="ARM", help=ARM_HELP)
    p.add_argument("--tasks", default=None, metavar="DIR", help="a folder of task files (e.g. from `nf-pin tasks`)")
    p.add_argument("--task", nargs="+", default=None, metavar="FILE",
                   help="task files (fig2.toml, fig3.toml, fig4.toml are shipped)")
    p.add_argument("--split", choices=SPLITS, default=None,
                   help="draw the suite here, as `nf-pin tasks ARM --split SPLIT --n N --seed S` writes it")
    p.add_argument("--n", type=positive_int, default=None, metavar="N", help="tasks of the drawn suite")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the drawn suite (default 0)")
    p.add_argument("--controllers", nargs="+", default=list(DEFAULT_CONTROLLERS), choices=CONTROLLER_NAMES,
                   metavar="NAME", help=f"controllers (default: {' '.join(DEFAULT_CONTROLLERS)})")
    p.add_argument("--preset", nargs="+", default=(), metavar="FILE",
                   help="preset files (controller = NAME, [settings], as `simulate --preset` reads them; any "
                        f"controller) or a shipped preset's name CONTROLLER-ARM ({len(SHIPPED_PRESETS)} shipped, e.g. "
                        "pd-two_link; docs/tuning.md): a row NAME@FILE-STEM per preset beside the defaults")
    p.add_argument("--duration", type=positive_float, default=None, metavar="T",
                   help="simulated seconds of every run (default: each task's; a drawn suite's tasks are drawn "
                        "for it, 50 s by default)")
    p.add_argument("--plant-effects", action="store_true",
                   help="a drawn suite also draws measurement noise and joint friction (as `nf-pin tasks`)")
    p.add_argument("--dt", type=positive_float, default=1e-3, metavar="DT", help="RK4 step in s (default 0.001)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (new, empty, or this league's: resumes)")
    p.add_argument("--workers", type=positive_int, default=2, metavar="K", help="worker processes (default 2)")
    p.add_argument("--scheduler", default=None, metavar="ADDR", help="run on this Dask scheduler (tcp://host:8786)")
    p.add_argument("--force", action="store_true", help="take over an --out folder of a different league")
    add_lock_joints(p)
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--json", action="store_true", help='print {"controllers": [...], "runs": [...]} as JSON')


def _tasks(args, arm) -> list:
    given = [x for x in (args.tasks, args.task, args.split) if x is not None]
    if len(given) != 1:
        raise InvalidInputError("give one source of tasks: --tasks DIR, --task FILE ..., or --split SPLIT --n N")
    if args.split is not None:
        if args.n is None:
            raise InvalidInputError("--split needs --n N (the number of tasks to draw)")
        if args.seed < 0:
            raise InvalidInputError(f"--seed must be a whole number >= 0, got {args.seed}")
        # the suite `nf-pin tasks ARM --split S --n N --seed S --duration T` writes: drawn for the runs' length,
        # so that its disturbances start and end inside the run
        duration = args.duration if args.duration is not None else SuiteOptions().duration
        return make_suite(arm, args.split, args.n, args.seed,
                          options=SuiteOptions(duration=duration, plant_effects=args.plant_effects))
    if args.n is not None:
        raise InvalidInputError("--n is for a drawn suite (--split); with --tasks or --task every file runs")
    if args.plant_effects:
        raise InvalidInputError("--plant-effects is for a drawn suite (--split); a task file says its own plant")
    return load_tasks(args.tasks) if args.tasks is not None else [load_task(f) for f in args.task]


def run(args) -> int:
    LOCAL_WORKERS.check(args.workers, asked=f"--workers {args.workers}", fix="use fewer workers")
    if args.n is not None:
        SWEEP_POINTS.check(args.n * (len(args.controllers) + len(args.preset)), asked=f"--n {args.n} tasks x "
                           f"{len(args.controllers) + len(args.preset)} controllers", fix="draw fewer tasks")
    arm = load_arm(args.arm, lock_joints=args.lock_joints)
    tasks = _tasks(args, arm)
    for t in tasks:
        t.check(arm, where=t.name, duration=args.duration)
        check_steps(args.duration if args.duration is not None else t.duration, args.dt,
                    names=("--duration", "--dt"))
    presets = tuple(league_preset(f) for f in args.preset)
    for p in presets:  # a setting the controller does not take: one line now, not a failed run per task
        try:
            scenario = tasks[0].scenario(arm)
            resolve(p.controller, arm, scenario, preset=p.settings)  # every field checked, NF settings included
            if not CONTROLLERS[p.controller].needs_model:  # a baseline's values are checked when it is built
                make_controller(p.controller, arm, scenario=scenario, preset=p.settings)
        except InvalidInputError as exc:
            raise InvalidInputError(f"{p.source}: {exc}") from None
    spec = LeagueSpec(arm=args.arm, tasks=tuple(tasks), controllers=tuple(args.controllers), n=arm.n,
                      duration=args.duration, dt=args.dt, presets=presets,
                      lock_joints=tuple(args.lock_joints))
    res = run_league(spec, args.out, workers=args.workers, scheduler=args.scheduler, force=args.force,
                     progress=not args.quiet, write=write_league)
    if args.json:
        print_json({"controllers": res.controllers, "runs": res.runs, "files": [str(f) for f in res.files],
                    "computed": res.computed, "reused": res.reused, "compute_s": res.compute_s})
    else:
        print(f"{len(spec.rows)} controllers x {len(tasks)} tasks on {arm.name}: {res.computed} runs in "
              f"{res.compute_s:.1f} s on {res.workers} worker(s), {res.reused} reused; wrote {res.out}/league.md")
        print(f"{'controller':24} {'info':8} {'tracking':>8} {'diverged':>8} {'median':>9} {'p90':>9} {'worst':>9}")
        def f(v):
            return f"{'-':>9}" if v is None else f"{v:9.3g}"

        def pct(v):  # None: the row has no finished run yet
            return f"{'-':>8}" if v is None else f"{100 * v:7.0f}%"

        for c in res.controllers:
            print(f"{c['controller']:24} {c['information']:8} {pct(c['tracking_fraction'])} "
                  f"{pct(c['diverged_fraction'])} {f(c['median'])} {f(c['p90'])} {f(c['worst'])}")
    code = 0
    if res.failed:
        print(f"nf-pin bench: {res.failed} run(s) failed (errors, see league.csv's message column)", file=sys.stderr)
        code = 1
    if res.pending:
        print(f"nf-pin bench: {res.pending} of {res.total} runs not done: run the same command again",
              file=sys.stderr)
        code = 1
    return code
