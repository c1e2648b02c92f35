"""``nf-pin tasks ARM --n N --split train|test --seed S --out DIR``: write a seeded suite of task files.

Also the ``--task FILE`` option of ``simulate``, ``animate`` and ``bench`` (:func:`add_task_argument`,
:func:`read_task`): a task file (docs/tasks.md) instead of ``--scenario``.
"""

from __future__ import annotations

import argparse

from nf_pin.cli.common import ARM_HELP, add_lock_joints, load_arm, positive_float, positive_int, print_json
from nf_pin.exceptions import InvalidInputError
from nf_pin.limits import SWEEP_POINTS
from nf_pin.simulation.plant import PlantSettings, describe_torque_limit
from nf_pin.tasks import SPLITS, SuiteOptions, Task, load_task, make_suite, write_suite

__all__ = ["add_arguments", "run", "add_task_argument", "read_task", "settings_json"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("arm", metavar="ARM", help=ARM_HELP)
    p.add_argument("--n", type=positive_int, required=True, metavar="N", help="number of tasks")
    p.add_argument("--split", choices=SPLITS, required=True,
                   help="train or test: two streams of draws that never share a task")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0)")
    p.add_argument("--duration", type=positive_float, default=50.0, metavar="T",
                   help="simulated seconds of each task (default 50)")
    p.add_argument("--plant-effects", action="store_true",
                   help="also draw measurement noise and joint friction (docs/tasks.md, Suites)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder to write the task files into (new, empty, or written by `nf-pin tasks`)")
    add_lock_joints(p)
    p.add_argument("--json", action="store_true", help="print the tasks as JSON")


def run(args) -> int:
    if args.seed < 0:
        raise InvalidInputError(f"--seed must be a whole number >= 0, got {args.seed}")
    SWEEP_POINTS.check(args.n, asked=f"--n {args.n}", fix="draw fewer tasks")
    arm = load_arm(args.arm, lock_joints=args.lock_joints)
    tasks = make_suite(arm, args.split, args.n, args.seed,
                       options=SuiteOptions(duration=args.duration, plant_effects=args.plant_effects))
    for t in tasks:  # the draws respect the limits by construction: checked all the same
        t.check(arm, where=t.name)
    extra = " --plant-effects" if args.plant_effects else ""
    header = (f"nf-pin tasks {args.arm} --n {args.n} --split {args.split} --seed {args.seed} "
              f"--duration {args.duration:g}{extra}")
    files = write_suite(tasks, args.out, header=header)
    if args.json:
        print_json({"tasks": [t.to_dict() for t in tasks], "files": [str(f) for f in files]})
    else:
        print(f"wrote {len(files)} task files into {args.out}/ ({args.split} split, seed {args.seed}, {arm.name})")
    return 0


# ------------------------------------------------------------------ --task on other commands
def add_task_argument(p: argparse.ArgumentParser) -> None:
    """The ``--task FILE`` option (a task file, or a shipped name: fig2, fig3, fig4)."""
    p.add_argument("--task", default=None, metavar="FILE",
                   help="a task file (docs/tasks.md) instead of --scenario; fig2.toml, fig3.toml, fig4.toml are "
                        "shipped (the paper's cases on any arm)")


def read_task(args) -> Task | None:
    """The ``--task`` file of ``args`` (None without one; it replaces ``--scenario``); a bad file is a
    one-line error (exit 2)."""
    if getattr(args, "task", None) is None:
        return None
    return load_task(args.task)


def settings_json(settings: PlantSettings) -> dict:
    """The realistic plant of a run for ``--json``, with the keys of :func:`nf_pin.cli.common.plant_json`."""
    friction = None
    if settings.friction_viscous is not None or settings.friction_coulomb is not None:
        friction = {"viscous": settings.friction_viscous, "coulomb": settings.friction_coulomb}
    return {"torque_limit_spec": describe_torque_limit(settings.torque_limit), "noise": settings.noise or 0.0,
            "noise_seed": settings.noise_seed if settings.noise else None, "friction": friction}
