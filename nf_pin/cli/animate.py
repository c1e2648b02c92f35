"""``nf-pin animate``: simulate one controller on one scenario and write a meshcat HTML animation.

::

    nf-pin animate two_link --scenario fig2 --controller pd --duration 20 --out run.html

The page is self-contained (open it offline in any browser); ``run.html#t=2.5`` opens it
paused at t = 2.5 s. See :mod:`nf_pin.visual.meshcat_export`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from nf_pin.cli.common import load_arm, positive_float
from nf_pin.exceptions import InvalidInputError, ModelFileError

__all__ = ["add_arguments", "run", "build_controller"]

#: Controllers this command builds itself when ``nf_pin.controllers.make_controller`` is absent.
BUILTIN_CONTROLLERS = ("pd", "pd-gravity", "computed-torque")


def add_arguments(p) -> None:
    from nf_pin.simulation import SCENARIOS

    p.add_argument("arm", metavar="ARM", help="built-in arm (two_link, ur5, panda) or a URDF path")
    p.add_argument("--scenario", choices=SCENARIOS, default="fig2", help="the paper's experiment (default fig2)")
    p.add_argument("--controller", default="pd", metavar="NAME",
                   help="controller: nf, pd, pd-gravity, computed-torque, slotine-li, rbf-nn (default pd)")
    p.add_argument("--duration", type=positive_float, default=None,
                   help="simulated seconds (default: the scenario's, 50 s)")
    p.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step in seconds (default 0.001)")
    p.add_argument("--fps", type=positive_float, default=30.0, help="animation frames per second (default 30)")
    p.add_argument("--model", type=Path, default=None, metavar="PATH",
                   help="saved T-S model (.npz from `nf-pin identify`) for the NF controller")
    p.add_argument("--no-desired", action="store_true", help="do not draw the ghost of the desired configuration")
    p.add_argument("--title", default=None, help="page title (default: controller, scenario, arm)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.html", help="HTML file to write")


def build_controller(name: str, arm, *, scenario=None, model=None):
    """Controller ``name`` on the nominal ``arm``.

    Uses :func:`nf_pin.controllers.make_controller` when this install has it (it knows every
    controller); otherwise builds the baselines ``pd``, ``pd-gravity`` and ``computed-torque``
    directly and reports any other name as not available.
    """
    import nf_pin.controllers as controllers

    make = getattr(controllers, "make_controller", None)
    if make is not None:
        return make(name, arm, scenario=scenario, model=model)
    if model is not None:
        raise InvalidInputError(f"--model is for the NF controller; controller '{name}' takes no model")
    if name == "pd":
        return controllers.PDController(arm.n)
    if name == "pd-gravity":
        return controllers.PDGravityController(arm)
    if name == "computed-torque":
        return controllers.ComputedTorqueController(arm)
    raise InvalidInputError(
        f"controller {name} is not available in this install (available: {', '.join(BUILTIN_CONTROLLERS)})")


def _load_model(path: Path | None):
    if path is None:
        return None
    if not path.is_file():
        raise ModelFileError(f"model file '{path}' not found (write one with `nf-pin identify`)")
    try:
        from nf_pin.fuzzy import TSModel
    except ImportError:
        raise ModelFileError("this install cannot read T-S model files (nf_pin.fuzzy.TSModel is missing)") from None
    return TSModel.load(path)


def run(args) -> int:
    from nf_pin.simulation import paper_scenario, simulate
    from nf_pin.visual.meshcat_export import MAX_FPS, export_animation
    from nf_pin.visual.style import check_output_path

    out = check_output_path(args.out, suffix=(".html", ".htm"))  # before minutes of simulation
    if args.fps > MAX_FPS:
        raise InvalidInputError(f"--fps must be at most {MAX_FPS:g}, got {args.fps:g}")
    arm = load_arm(args.arm)
    if args.duration is None:
        scenario = paper_scenario(args.scenario, arm)
    else:
        scenario = paper_scenario(args.scenario, arm, duration=args.duration)
    model = _load_model(args.model)
    controller = build_controller(args.controller, arm, scenario=scenario, model=model)
    if args.dt > scenario.duration:
        raise InvalidInputError(f"--dt {args.dt:g} s is longer than the run ({scenario.duration:g} s)")
    result = simulate(scenario, controller, dt=args.dt)
    path = export_animation(arm, result, out, fps=args.fps, show_desired=not args.no_desired, title=args.title)
    size = path.stat().st_size / 1e6
    print(f"wrote {path} ({size:.1f} MB, {float(result.t[-1]):g} s of {arm.name} / {args.scenario} / "
          f"{result.controller or args.controller} at {args.fps:g} fps); open {path.name}#t=SECONDS to start paused")
    if result.diverged:
        print(f"note: {result.message}; the animation ends there", file=sys.stderr)
    return 0

