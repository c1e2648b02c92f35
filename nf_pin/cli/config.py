"""``nf-pin config``: the resolved settings of a controller on an arm (what a run of it uses).

    nf-pin config two_link --controller nf [--json | --toml] [--preset FILE]

The settings come from the one resolver (:func:`nf_pin.controllers.resolve.resolve`): for the NF
controllers the law's readings, the gains, each optional term and the identification settings; for
a baseline its constructor options. ``--json`` prints the object ``nf-pin simulate --json`` records
under ``"settings"``; ``--toml`` prints a preset file (``controller = "NAME"`` and ``[settings]``)
that ``--preset FILE`` reads back.
"""

from __future__ import annotations

import argparse

from nf_pin.cli.common import (
    ARM_HELP,
    add_lock_joints,
    add_preset_argument,
    load_arm,
    preset_controller,
    preset_from_arguments,
    print_json,
)
from nf_pin.controllers.registry import CONTROLLER_NAMES
from nf_pin.controllers.resolve import preset_file_text, resolve
from nf_pin.controllers.settings import NFSettings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("arm", metavar="ARM", help=ARM_HELP)
    parser.add_argument("--controller", default="nf", choices=CONTROLLER_NAMES, metavar="NAME",
                        help=f"controller: {', '.join(CONTROLLER_NAMES)} (default nf)")
    add_preset_argument(parser)
    add_lock_joints(parser)
    form = parser.add_mutually_exclusive_group()
    form.add_argument("--json", action="store_true", help="print the settings as JSON (simulate --json's \"settings\")")
    form.add_argument("--toml", action="store_true", help="print a preset file (TOML) of the settings")


def run(args: argparse.Namespace) -> int:
    preset = preset_from_arguments(args)
    name = preset_controller(args, preset)
    arm = load_arm(args.arm, lock_joints=args.lock_joints)
    settings = resolve(name, arm, preset=None if preset is None else preset.settings)
    if args.json:
        print_json(settings.to_dict())
    elif args.toml:
        print(preset_file_text(settings), end="")
    else:
        print(f"# {name} on {arm.name} ({arm.n} joints): the settings a run uses (`--toml` writes a preset file)")
        if isinstance(settings, NFSettings) and preset is None:
            print(f"# defaults from {settings.source}" if settings.source else
                  "# no shipped preset matches this arm's dynamics: the controller's own default and gain rule")
        if isinstance(settings, NFSettings) and settings.law.K is None:
            print("# K and rates: the gain rule on the identified T-S model's inertia, set when the controller is "
                  "built (the arm's M(q) is not read)")
        print(preset_file_text(settings), end="")
    return 0
