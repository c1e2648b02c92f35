"""Helpers shared by the sub-commands: arm resolution, JSON output, positive numbers."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path

import numpy as np

from nf_pin.arm import Arm
from nf_pin.controllers.resolve import PresetFile, load_preset_file
from nf_pin.exceptions import InvalidInputError
from nf_pin.serialize import dumps
from nf_pin.simulation.plant import PlantSettings, describe_torque_limit, parse_friction, parse_torque_limit

__all__ = ["arm_words", "positive_float", "positive_int", "nonnegative_int", "nonnegative_float", "load_arm",
           "print_json", "warn_short_runs",
           "add_lock_joints", "add_plant_arguments", "plant_settings", "default_torque_limit", "ACTUATOR_RATIO",
           "resolve_plant_arguments", "plant_from_arguments", "plant_json",
           "add_preset_argument", "preset_from_arguments", "preset_controller", "settings_line"]


#: The ARM argument's help, shared by every command that takes an arm.
ARM_HELP = ("an arm: two_link (shipped), ur5, panda, another example-robot-data arm (ur10, kinova, talos_arm, "
            "xarm7, z1, ...), or a path to a URDF file")


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'")
    return value


def nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got '{text}'")
    return value


def _whole_number(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got '{text}'")
    return value


def positive_int(text: str) -> int:
    return _whole_number(text, 1)


def nonnegative_int(text: str) -> int:
    return _whole_number(text, 0)


def add_lock_joints(parser: argparse.ArgumentParser) -> None:
    """The ``--lock-joints NAME ...`` option every sub-command that loads an arm takes."""
    parser.add_argument("--lock-joints", nargs="+", default=(), metavar="NAME",
                        help="fix these joints at their neutral position (e.g. a gripper's fingers); the arm keeps "
                             "the other joints")


def arm_words(spec: str, lock_joints=()) -> str:
    """The arm as the user gave it, for a hint's command: ``ARM [--lock-joints A B]``, shell-quoted."""
    words = [str(spec)] + (["--lock-joints", *map(str, lock_joints)] if lock_joints else [])
    return shlex.join(words)


def load_arm(spec: str, lock_joints=()):
    """A built-in arm name or a path to a URDF file -> :class:`~nf_pin.arm.Arm`, with ``lock_joints`` fixed.

    :meth:`Arm.load`'s ``locked_joints``: added to the joints the name locks already (the Panda's
    fingers). A joint the arm does not have, or locking every joint, is a one-line
    :class:`~nf_pin.exceptions.URDFError` (exit 2) listing the arm's joints.
    """
    return Arm.load(spec, locked_joints=tuple(lock_joints or ()))


def warn_short_runs(command: str, scenarios, duration: float) -> None:
    """One stderr line per scenario whose disturbance starts at or after the end of a ``duration`` s run
    (fig3's starts at 3 s): the run is then the nominal one."""
    for sc in scenarios:
        onset = getattr(getattr(sc, "disturbance", None), "onset", None)
        if onset is not None and duration <= onset:
            print(f"nf-pin {command}: warning: {sc.name}'s disturbance starts at t = {onset:g} s, after the end of "
                  f"the {duration:g} s run: {sc.name} is then the nominal run (use --duration more than {onset:g})",
                  file=sys.stderr)


def print_json(obj) -> None:
    """``obj`` as JSON on stdout (the one encoder, :func:`nf_pin.serialize.dumps`)."""
    sys.stdout.write(dumps(obj) + "\n")


# ------------------------------------------------------------------ the realistic plant (nf_pin.simulation.plant)
def _torque_limit_arg(text: str):
    if str(text).strip().lower() == "auto":
        return "auto"
    try:
        return parse_torque_limit(text)
    except InvalidInputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--torque-limit ")) from None


def _friction_arg(text: str):
    try:
        return parse_friction(text)
    except InvalidInputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--friction ")) from None


def add_plant_arguments(parser: argparse.ArgumentParser) -> None:
    """``--torque-limit``, ``--noise``, ``--noise-seed``, ``--friction``: the realistic plant, none by default."""
    parser.add_argument("--torque-limit", type=_torque_limit_arg, default="auto", metavar="auto|urdf|none|V1,V2,...",
                        help="actuator saturation: auto (default: the URDF effort limits when they are an "
                             "actuator's, at most 10 x the arm's largest gravity torque, else none: the shipped "
                             "two_link's 5000 N m are 22.7 x, its runs stay the paper's), urdf, none (the paper's "
                             "ideal plant), one value for every joint or one per joint (N m)")
    parser.add_argument("--noise", type=nonnegative_float, default=None, metavar="STD",
                        help="measurement noise: std of a zero-mean Gaussian error on q (rad) and q' (rad/s) seen "
                             "by the controller only, one draw per instant t = k dt/2 of the RK4 grid (each stage "
                             "time), seeded (default none)")
    parser.add_argument("--noise-seed", type=nonnegative_int, default=0, metavar="SEED",
                        help="seed of the measurement noise (default 0)")
    parser.add_argument("--friction", type=_friction_arg, default=None, metavar="VISCOUS[:COULOMB]",
                        help="joint friction F(q, q') = Fv q' + Fc sign(q') of Eq. (3) in the plant only, each a "
                             "number or V1,V2,... per joint (N m s/rad, N m; default none)")


#: An effort limit above this many times the largest gravity torque the arm exerts on itself is not
#: an actuator's rating but a placeholder (real arms: ur5 2.5, ur10 2.8, panda 1.6, kinova 3.9,
#: xarm7 1.5, z1 3.2; the shipped two_link's 5000 N m: 22.7).
ACTUATOR_RATIO = 10.0


def default_torque_limit(arm) -> str | None:
    """``--torque-limit auto`` on ``arm``: ``"urdf"`` when its URDF gives positive finite effort limits
    that are an actuator's (at most :data:`ACTUATOR_RATIO` times the largest gravity torque
    ``max_j max_q |G_j(q)|`` over 200 seeded configurations; an arm gravity does not load keeps
    them too), else None: no saturation, the paper's ideal plant.

    Decided from the limits and the arm's physics, not from its name: the shipped two_link's
    5000 N m are 22.7 times its gravity torque (a placeholder: its runs stay the paper's), a
    UR5's 150 N m 2.5 times.
    """
    lim = np.asarray(arm.effort_limits, dtype=float)
    known = np.isfinite(lim) & (lim > 0)
    if not known.any():
        return None
    Q = arm.random_configurations(200, np.random.default_rng(0))
    gravity = max(float(np.max(np.abs(arm.gravity(q)))) for q in Q)
    if gravity > 1e-9 and float(np.max(lim[known])) > ACTUATOR_RATIO * gravity:
        return None
    return "urdf"


def resolve_plant_arguments(args, arm) -> None:
    """Replace ``args.torque_limit == "auto"`` by what it means on ``arm`` (:func:`default_torque_limit`);
    ``args.torque_limit_default`` records whether the default decided it."""
    args.torque_limit_default = args.torque_limit == "auto"
    if args.torque_limit_default:
        args.torque_limit = default_torque_limit(arm)


def plant_settings(args) -> PlantSettings:
    """The :class:`~nf_pin.simulation.PlantSettings` of ``--torque-limit``, ``--noise(-seed)``, ``--friction``
    (after :func:`resolve_plant_arguments`)."""
    viscous, coulomb = args.friction if args.friction is not None else (None, None)
    return PlantSettings(torque_limit=args.torque_limit, noise=args.noise, noise_seed=args.noise_seed,
                         friction_viscous=viscous, friction_coulomb=coulomb)


def plant_from_arguments(args, scenario):
    """``(scenario, simulate_keywords)``: the scenario's plant with ``--friction``, and the keyword
    arguments of :func:`~nf_pin.simulation.simulate` for ``--torque-limit`` and ``--noise``."""
    return plant_settings(args).apply(scenario)


def plant_json(args) -> dict:
    """The plant settings for ``--json``: ``torque_limit_spec`` (``urdf``, ``none`` or the numbers),
    ``noise``, ``noise_seed``, ``friction`` (``{"viscous", "coulomb"}`` or None)."""
    viscous, coulomb = args.friction if args.friction is not None else (None, None)
    return {"torque_limit_spec": describe_torque_limit(args.torque_limit),
            "torque_limit_default": bool(getattr(args, "torque_limit_default", False)), "noise": args.noise or 0.0,
            "noise_seed": args.noise_seed if args.noise else None,
            "friction": None if args.friction is None else {"viscous": viscous, "coulomb": coulomb}}


# ------------------------------------------------------------------ preset files (nf_pin.controllers.resolve)
def add_preset_argument(parser: argparse.ArgumentParser) -> None:
    """``--preset FILE``: a controller's settings from a preset file (``nf-pin config ... --toml`` writes one)."""
    parser.add_argument("--preset", type=Path, default=None, metavar="FILE",
                        help="the controller's settings from a preset file: TOML with `controller = \"NAME\"` and a "
                             "[settings] table (partial: it overrides the resolved settings field by field; "
                             "`nf-pin config ARM --controller NAME --toml` writes a whole one)")


def preset_from_arguments(args) -> PresetFile | None:
    """The ``--preset`` file read (one-line errors), or None without one."""
    return None if getattr(args, "preset", None) is None else load_preset_file(args.preset)


def preset_controller(args, preset: PresetFile | None, *, default: str = "nf") -> str:
    """The run's controller: ``--controller``, or the preset file's; a preset for another controller is refused.

    ``default``: ``--controller``'s default, which the preset file's controller replaces.
    """
    given = args.controller
    if preset is None:
        return given
    if given not in (None, preset.controller, default):
        raise InvalidInputError(f"--preset {preset.path} is for controller {preset.controller!r}, not {given!r}: "
                                f"drop --controller or use a preset of {given}")
    return preset.controller



def settings_line(controller) -> str:
    """One line naming the settings a run used (``nf-pin config`` prints them in full)."""
    settings = getattr(controller, "resolved_settings", None)
    return "" if settings is None else f"settings: {dumps(settings.to_dict(), indent=None)}"
