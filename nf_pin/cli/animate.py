"""``nf-pin animate``: simulate one controller on one scenario and write a meshcat HTML animation.

::

    nf-pin animate two_link --scenario fig2 --controller pd --duration 20 --out run.html

The page is self-contained (open it offline in any browser); ``run.html#t=2.5`` opens it
paused at t = 2.5 s. See :mod:`nf_pin.visual.meshcat_export`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from nf_pin.atomic import check_output_path
from nf_pin.cli.common import (
    ARM_HELP,
    add_lock_joints,
    add_plant_arguments,
    add_preset_argument,
    arm_words,
    load_arm,
    plant_from_arguments,
    plant_settings,
    positive_float,
    preset_controller,
    preset_from_arguments,
    resolve_plant_arguments,
    settings_line,
)
from nf_pin.cli.simulate import DEFAULT_CONTROLLER, check_model_file
from nf_pin.cli.tasks import add_task_argument, read_task
from nf_pin.controllers.registry import CONTROLLER_NAMES, CONTROLLERS
from nf_pin.escape import terminal_text
from nf_pin.exceptions import InvalidInputError
from nf_pin.limits import check_steps
from nf_pin.runner import make_controller
from nf_pin.simulation import SCENARIOS, paper_scenario, simulate, tracking_metrics
from nf_pin.visual.meshcat_export import MAX_FPS, export_animation
from nf_pin.visual.report_page import write_report_page

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("arm", metavar="ARM", help=ARM_HELP)
    add_lock_joints(p)
    p.add_argument("--scenario", choices=SCENARIOS, default="fig2", help="the paper's experiment (default fig2)")
    add_task_argument(p)
    p.add_argument("--controller", default=DEFAULT_CONTROLLER, choices=CONTROLLER_NAMES, metavar="NAME",
                   help=f"controller: {', '.join(CONTROLLER_NAMES)} (default {DEFAULT_CONTROLLER}, as simulate's)")
    p.add_argument("--duration", type=positive_float, default=None,
                   help="simulated seconds (default: the scenario's, 50 s)")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step in seconds (default 0.001)")
    p.add_argument("--fps", type=positive_float, default=30.0, help="animation frames per second (default 30)")
    p.add_argument("--model", type=Path, default=None, metavar="PATH",
                   help="saved T-S model (.npz from `nf-pin identify`) for the NF controller")
    p.add_argument("--force", action="store_true",
                   help="use a --model identified on another arm, for the other NF variant, or marked not usable "
                        "by its identify verdict (refused by default)")
    add_plant_arguments(p)
    p.add_argument("--no-desired", action="store_true", help="do not draw the ghost of the desired configuration")
    p.add_argument("--title", default=None, help="page title (default: controller, scenario, arm)")
    p.add_argument("--report", action="store_true",
                   help="write the one-page report (3-D arm beside its error and torque plots) instead of the "
                        "animation")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.html", help="HTML file to write")
    add_preset_argument(p)


def run(args) -> int:
    out = check_output_path(args.out, suffix=(".html", ".htm"))  # before minutes of simulation
    if args.fps > MAX_FPS:
        raise InvalidInputError(f"--fps must be at most {MAX_FPS:g}, got {args.fps:g}")
    if args.duration is not None:
        check_steps(args.duration, args.dt, names=("--duration", "--dt"))  # before loading or identifying anything
    task = read_task(args)
    arm = load_arm(args.arm, lock_joints=args.lock_joints)
    resolve_plant_arguments(args, arm)
    if task is not None:
        scenario = task.scenario(arm, duration=args.duration, where=args.task)
    elif args.duration is None:
        scenario = paper_scenario(args.scenario, arm)
    else:
        scenario = paper_scenario(args.scenario, arm, duration=args.duration)
    if args.dt > scenario.duration:
        raise InvalidInputError(f"--dt {args.dt:g} s is longer than the run ({scenario.duration:g} s)")
    check_steps(scenario.duration, args.dt, names=("--duration", "--dt"))
    preset = preset_from_arguments(args)
    name = preset_controller(args, preset, default=DEFAULT_CONTROLLER)
    if args.model is not None and CONTROLLERS[name].needs_model:  # the hints name the arm as given
        check_model_file(args.model, arm, name, force=args.force, words=arm_words(args.arm, args.lock_joints))
    controller = make_controller(name, arm, scenario=scenario, model=args.model, force=args.force,
                                 preset=None if preset is None else preset.settings)
    print(settings_line(controller), file=sys.stderr)
    if task is not None:  # the task's realistic plant, the flags given over it, unknown to the controller
        scenario, plant = task.plant_settings(plant_settings(args)).apply(scenario)
    else:
        scenario, plant = plant_from_arguments(args, scenario)  # the realistic plant, unknown to the controller
    result = simulate(scenario, controller, dt=args.dt, **plant)
    if args.report:  # the one-page report of this run
        path = write_report_page(out, arm=arm, results={(scenario.name, result.controller or name): result},
                                 scenarios={scenario.name: scenario}, metrics=[tracking_metrics(result)],
                                 title=args.title)
    else:
        path = export_animation(arm, result, out, fps=args.fps, show_desired=not args.no_desired, title=args.title,
                                disturbance=scenario.disturbance, progress=lambda text: print(text, file=sys.stderr))
    size = path.stat().st_size / 1e6
    print(f"wrote {path} ({size:.1f} MB, {float(result.t[-1]):g} s of {terminal_text(arm.name)} / {scenario.name} / "
          f"{result.controller or name} at {args.fps:g} fps); open {path.name}#t=SECONDS to start paused")
    if result.diverged:
        print(f"note: {result.message}; the animation ends there", file=sys.stderr)
    return 0

