"""``nf-pin reproduce``: the paper's Figs. 2-4 with one command."""

from __future__ import annotations

import os
from pathlib import Path

from nf_pin.cli.common import (
    add_lock_joints,
    add_plant_arguments,
    load_arm,
    plant_settings,
    positive_float,
    positive_int,
    print_json,
    resolve_plant_arguments,
    warn_short_runs,
)
from nf_pin.controllers.resolve import load_preset_file
from nf_pin.limits import check_steps
from nf_pin.reproduce import DEFAULT_CONTROLLERS, SCENARIO_NAMES, ReproduceConfig, reproduce
from nf_pin.simulation import SCENARIOS, paper_scenario
from nf_pin.simulation.metrics import status_text, window_label
from nf_pin.tasks import load_task


def add_arguments(p) -> None:
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results/)")
    p.add_argument("--duration", type=positive_float, default=50.0, help="simulated seconds per run (default 50)")
    p.add_argument("--arm", default="two_link", help="built-in arm name or URDF path (default two_link)")
    add_lock_joints(p)
    p.add_argument("--controllers", nargs="+", default=list(DEFAULT_CONTROLLERS), metavar="NAME",
                   help=f"controllers to run (default: {' '.join(DEFAULT_CONTROLLERS)})")
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIO_NAMES), metavar="NAME",
                   help="scenarios to run (default: fig2 fig3 fig4)")
    p.add_argument("--bench", type=positive_int, default=None, metavar="N",
                   help="also run a league of the controllers on N test tasks (nf-pin tasks ARM --split test --n N "
                        "--seed SEED), added to report.md and report.html (docs/league.md)")
    p.add_argument("--task", nargs="+", default=None, metavar="FILE",
                   help="task files (docs/tasks.md) to run instead of --scenarios, each named by its task name")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step in seconds (default 0.001)")
    p.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1,
                   help=f"worker processes (default: the cores of this machine, {os.cpu_count() or 1}, as sweep's "
                        "workers)")
    p.add_argument("--no-animation", action="store_true", help="skip the meshcat HTML animations")
    p.add_argument("--fps", type=positive_float, default=30.0, help="animation frame rate (default 30)")
    p.add_argument("--seed", type=int, default=0, help="identification and verification seed")
    add_plant_arguments(p)
    p.add_argument("--preset", nargs="+", type=Path, default=(), metavar="FILE",
                   help="preset files (`controller = \"NAME\"` and [settings], partial): each one's settings over "
                        "its controller's resolved ones (`nf-pin config ARM --controller NAME --toml` writes one)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--json", action="store_true", help="print the metrics table as JSON")


def run(args) -> int:
    check_steps(args.duration, args.dt, names=("--duration", "--dt"))  # before identifying anything
    tasks = tuple(load_task(f) for f in args.task or ())
    if tasks:
        args.scenarios = [t.name for t in tasks]
    arm = load_arm(args.arm, lock_joints=args.lock_joints)
    resolve_plant_arguments(args, arm)
    warn_short_runs("reproduce", [paper_scenario(s, arm, duration=args.duration) for s in args.scenarios
                                  if s in SCENARIOS], args.duration)
    cfg = ReproduceConfig(out=args.out, duration=args.duration, arm=args.arm, controllers=tuple(args.controllers),
                          scenarios=tuple(args.scenarios), dt=args.dt, jobs=args.jobs,
                          animate=not args.no_animation, fps=args.fps, seed=args.seed,
                          plant=plant_settings(args), lock_joints=tuple(args.lock_joints), tasks=tasks,
                          bench=args.bench or 0,
                          presets={p.controller: dict(p.settings) for p in map(load_preset_file, args.preset)})
    res = reproduce(cfg, progress=not args.quiet)
    if args.json:
        print_json(res.to_dict())
        return 0
    print(f"wrote {len(res.files)} files into {res.out}/ in {res.wall_s:.1f} s")
    w = window_label(res.metrics[0].get("window", 10.0)) if res.metrics else "10 s"
    print(f"{'scenario':8} {'controller':24} {'status':24} {'RMS last ' + w + ' (rad)':>28} "
          f"{'max |tau|, t >= 1 s (N m)':>26}")
    for m in res.metrics:
        rms = "-" if m["diverged"] else ", ".join(f"{x:.3g}" for x in m["rms_last10"])  # a stopped run: no errors
        tau = "-" if m["diverged"] else ", ".join(f"{x:.4g}" for x in m.get("tau_peak_after1") or m["tau_max"])
        print(f"{m['scenario']:8} {m['controller']:24} {status_text(m):24} {rms:>28} {tau:>26}")
    print(f"report: {res.out / 'report.html'} (one page, offline; also report.md)")
    return 0
