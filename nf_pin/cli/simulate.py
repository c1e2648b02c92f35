"""``nf-pin simulate ARM --scenario fig2 --controller nf``: one controller on one scenario.

Prints the tracking figures of the run (the one metrics function,
:func:`nf_pin.simulation.tracking_metrics`), as text or as JSON (``--json``). Exit status: 0 when
the run tracked, 1 when it diverged or failed to track (``"status"`` in the JSON: ``"diverged"`` or
``"failed to track"``, the criterion of :func:`nf_pin.simulation.metrics.tracking_status`; the
message goes to stderr; the JSON is still printed), 2 on bad input (a run longer than
:data:`nf_pin.limits.STEPS`, a T-S model identified on another arm or for the other NF variant
without ``--force``, a ``--model`` its identify verdict marks not usable without ``--force``: with
it, one warning line and ``"model_usable": false`` in the JSON, ...). Without ``--model`` the NF
controllers identify a model once and cache it: one stderr line says whether it was identified
(and how long it took) or read from the cache, its verdict and the cache file (``nf-pin cache
--list`` / ``--clear``).

The plant is saturated at the URDF effort limits by default (``--torque-limit auto``) on an arm
whose URDF gives finite ones: the run is one the arm can execute, and the text and the JSON give
the fraction of the time spent at the limits (``saturated_fraction``). ``--torque-limit none`` runs
the ideal plant of the paper; a run whose torque then goes above the URDF effort limits is not a
result a real arm can give: it is reported (``effort_limit_exceeded`` in the JSON, a line in the
text, one line on stderr) and exits 1 too, as a run whose joint velocities or positions leave
the URDF's velocity limits or joint ranges does (``velocity_limit_exceeded``,
``position_limit_exceeded``; :func:`nf_pin.simulation.metrics.limit_notes`) after the
initial transient (t >= 1 s, :data:`~nf_pin.simulation.metrics.TRANSIENT`; an excess while
closing the initial error is reported, as the t = 0 torque spike is).
"""

from __future__ import annotations

import argparse
import re
import sys
import time

import numpy as np

from nf_pin.cli.common import (
    ARM_HELP,
    add_lock_joints,
    add_plant_arguments,
    add_preset_argument,
    arm_words,
    load_arm,
    plant_from_arguments,
    plant_json,
    plant_settings,
    positive_float,
    positive_int,
    preset_controller,
    preset_from_arguments,
    print_json,
    resolve_plant_arguments,
    warn_short_runs,
)
from nf_pin.cli.tasks import add_task_argument, read_task, settings_json
from nf_pin.controllers.nf_accuracy import regressor_condition
from nf_pin.controllers.nf_adaptive import NFAdaptiveController
from nf_pin.controllers.registry import CONTROLLER_NAMES, CONTROLLERS
from nf_pin.controllers.settings import NFSettings
from nf_pin.escape import terminal_text
from nf_pin.exceptions import ModelMismatchError
from nf_pin.identification.models import load_model
from nf_pin.identification.verdict import recorded_verdict
from nf_pin.limits import check_steps
from nf_pin.runner import check_model, make_controller
from nf_pin.simulation import SCENARIOS, paper_scenario, simulate, tracking_metrics
from nf_pin.simulation.metrics import joint_limits, limit_notes, limits_broken, status_text, window_label
from nf_pin.simulation.nf_analysis import RecordedRun, v_max_along
from nf_pin.simulation.run_options import REFINE
from nf_pin.simulation.scenarios import FIG3_SCALINGS, FIG4_SCALINGS

__all__ = ["add_arguments", "run", "DEFAULT_CONTROLLER"]

#: The controller of ``simulate`` and ``animate`` when ``--controller`` is not given.
DEFAULT_CONTROLLER = "nf"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("arm", metavar="ARM", help=ARM_HELP)
    parser.add_argument("--scenario", choices=SCENARIOS, default="fig2",
                        help="fig2: nominal arm; fig3: +100 N m at every joint from t >= 3 s (capped per joint, "
                             "see --disturbance-scaling); fig4: 4 kg payload unknown to the controller (scaled per "
                             "arm, see --payload-scaling) (default fig2)")
    parser.add_argument("--disturbance-scaling", choices=FIG3_SCALINGS, default="task",
                        help="fig3's disturbance on other arms: at most 20 %% of the effort limit and the joint's "
                             "peak task torque (task, default) or the effort cap alone (effort)")
    parser.add_argument("--payload-scaling", choices=FIG4_SCALINGS, default="inertia",
                        help="fig4's payload on other arms: the mass that raises the largest joint inertia at home "
                             "as the paper's 4 kg does on its arm, at most 4 kg (inertia, default), or 4 kg (fixed)")
    parser.add_argument("--controller", choices=CONTROLLER_NAMES, default=DEFAULT_CONTROLLER,
                        help=f"controller (default {DEFAULT_CONTROLLER})")
    add_task_argument(parser)
    parser.add_argument("--duration", type=positive_float, default=None, metavar="T",
                        help="simulated seconds (default 50, or the task's)")
    parser.add_argument("--dt", type=positive_float, default=1e-3, metavar="DT", help="RK4 step in s (default 0.001)")
    parser.add_argument("--refine", type=positive_int, default=REFINE, metavar="F",
                        help=f"a run that diverges at --dt is integrated again at dt / F: RK4 outside its stability "
                             f"region or the loop's own divergence (default {REFINE}; 1: no second run)")
    parser.add_argument("--model", metavar="PATH",
                        help="T-S model file from `nf-pin identify` for nf / nf-paper (default: identify one, cached)")
    parser.add_argument("--control-period", type=positive_float, default=None, metavar="TS",
                        help="sampled-data controller: evaluate every TS s (a multiple of --dt), hold the torque "
                             "(default: continuous-time, evaluated at every RK4 stage)")
    add_plant_arguments(parser)
    parser.add_argument("--force", action="store_true",
                        help="use a --model identified on another arm, for the other NF variant, or marked not "
                             "usable by its identify verdict (refused by default)")
    add_lock_joints(parser)
    add_preset_argument(parser)
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _figures(result, metrics, scenario, controller, setup_s: float) -> dict:
    out = metrics.to_dict()
    out.update(scenario=scenario.name, controller=controller.name, arm=scenario.plant.name,
               duration=result.duration, dt=result.dt, steps=result.steps, wall_s=result.wall_s,
               setup_s=setup_s, neurons=controller.neurons, diverged=bool(result.diverged),
               message=result.message, parameters=controller.parameters(),
               scenario_description=scenario.description)
    if controller.resolved_settings is not None:  # what the run used: `nf-pin config` prints the same object
        out["settings"] = controller.resolved_settings.to_dict()
    if isinstance(controller, NFAdaptiveController):  # cond(Y) along the run (docs/controller.md)
        out["regressor_condition"] = regressor_condition(controller, result, scenario.trajectory)
        if result.controller_states is not None and len(result.t):  # Eq. (30)'s V_max, for verify --v-max
            out["v_max"] = v_max_along(controller, RecordedRun(result=result, states=result.controller_states,
                                                               scenario=scenario))
            out["v_max_gains"] = {k: [float(x) for x in np.diag(np.atleast_2d(getattr(controller, k)))
                                      if np.ndim(getattr(controller, k)) == 2]
                                  or [float(x) for x in np.atleast_1d(getattr(controller, k))] for k in ("K", "r")}
    return out


def _print_text(fig: dict) -> None:
    def fmt(values):
        return "  ".join(f"{v:10.3e}" for v in values)

    w = window_label(fig.get("window", 10.0))

    status = {"diverged": "DIVERGED" + status_text(fig)[len("diverged"):], "failed to track": "FAILED TO TRACK",
              "not judged": "too short to judge tracking"}.get(fig.get("status", ""), "tracking")
    neurons = "-" if fig["neurons"] is None else str(fig["neurons"])
    print(f"{fig['controller']} on {terminal_text(fig['arm'])}, scenario {fig['scenario']} "
          f"({fig['scenario_description']})")
    print(f"  {fig['duration']:g} s, {fig['steps']} RK4 steps of {fig['dt']:g} s, {status}; "
          f"loop {fig['wall_s']:.1f} s wall; neurons {neurons}")
    if fig.get("refinement"):
        print(f"  note: {fig['refinement']}")
    print(" " * 28 + "  ".join(f"{'joint ' + str(j + 1):>10}" for j in range(len(fig["tau_rms"]))))
    rows = [(f"RMS |e|, first {w}", fig["rms_first10"], "rad"), (f"RMS |e|, last {w}", fig["rms_last10"], "rad"),
            (f"max |e|, last {w}", fig["max_last10"], "rad"), ("RMS torque, whole run", fig["tau_rms"], "N m"),
            ("max |torque|, whole run", fig["tau_max"], "N m")]  # its max: the t = 0 spike of the initial error
    if fig.get("tau_peak_after1") or fig.get("diverged"):
        rows.append(("max |torque|, t >= 1 s", fig["tau_peak_after1"], "N m"))
    rows += [(f"RMS torque, last {w}", fig["tau_rms_last10"], "N m"),
             (f"max |torque|, last {w}", fig["tau_max_last10"], "N m")]
    for label, values, unit in rows:
        if values is None:  # a diverged run's windows: withheld (Metrics.to_dict)
            print(f"  {label:<24}: (withheld: {status_text(fig)})")
        else:
            print(f"  {label:<24}: {fmt(values)}  {unit}")
    if fig.get("saturated_fraction") is not None:
        print(f"  {'saturated':<24}: {100 * fig['saturated_fraction']:.3g} % of the time at the torque limits "
              f"{fig['torque_limit_spec']} ({', '.join(f'{v:g}' for v in fig['torque_limit'])} N m)")
    if fig.get("weights_norm_end") is not None:
        print(f"  ||W|| at the end     : {fig['weights_norm_end']:.4g}")
    if fig.get("regressor_condition") is not None:
        cond = fig["regressor_condition"]
        print(f"  cond(Y) along the run: {cond:.3g} ({condition_note(cond)})")
    if fig.get("v_max") is not None:
        gains = " ".join(f"--{k} " + " ".join(f"{x:g}" for x in v) for k, v in fig["v_max_gains"].items())
        print(f"  V_max along the run  : {fig['v_max']:.4g} (sup ||V|| of Eqs. (27)-(28), with the identified "
              f"W(0): `nf-pin verify {fig.get('arm_spec', fig['arm'])} {gains} --v-max {fig['v_max']:.6g}` checks "
              "condition (30))")
    for note in limit_notes(fig):
        label = ("limit, t < 1 s" if "initial transient" in note else "limit, reported" if _is_note(note)
                 else "LIMIT EXCEEDED")
        print(f"  {label}: {note}")


def _is_note(note: str) -> bool:
    """A limit note that does not break the run (:func:`~nf_pin.simulation.metrics.limits_broken`): the initial
    transient's, or a placeholder effort limit's."""
    return "initial transient" in note or "a placeholder rather than an actuator's" in note


def _settings_summary(controller) -> str:
    """The settings a run used in a few words: the NF variant's terms, or a baseline's options."""
    settings = controller.resolved_settings
    if settings is None:
        return "built by hand"
    if isinstance(settings, NFSettings):
        return f"{settings.controller}, terms: {', '.join(settings.terms) or 'none (the paper law)'}"
    return ", ".join(f"{k} = {v}" for k, v in settings.options.items())


def condition_note(cond: float) -> str:
    """What ``cond(Y)``, the condition number of the NF regressor (28) along the run, means for the user."""
    if not cond < 1e12:
        return ("the run does not excite every NF weight (some regressor columns are combinations of others): "
                "the weights are not identified from it, which tracking does not need; nothing to do unless "
                "you read the weights as the arm's dynamics (docs/controller.md, Diagnostics)")
    return "every NF weight is excited by the run (unit-RMS columns; docs/controller.md, Diagnostics)"


def check_model_file(path, arm, controller: str, *, force: bool, words: str = "ARM") -> None:
    """Refuse a ``--model`` identified on another arm or for another variant (:func:`nf_pin.runner.check_model`),
    or whose identify verdict (recorded in the file) marks it not usable, unless ``force`` (then one warning
    line). The hints name the arm as the user gave it (``words``: the spec and its ``--lock-joints``)."""
    ts = load_model(path)
    try:
        check_model(ts, arm, controller=controller, force=force)
    except ModelMismatchError as exc:  # its hint, with the arm as given on this command line
        raise ModelMismatchError(re.sub(r"`nf-pin identify \S+", f"`nf-pin identify {words}", str(exc))) from None
    arm = words
    verdict = recorded_verdict(ts)
    if verdict is None or verdict["usable"]:
        return
    what = f"the T-S model {path} is marked NOT usable by its identify verdict ({'; '.join(verdict['reasons'])})"
    if not force:
        raise ModelMismatchError(f"{what}: identify a usable one (`nf-pin identify {arm} --out MODEL.npz`), or pass "
                                 "--force to run it anyway")
    print(f"nf-pin simulate: warning: {what}; running it (--force): its result is not to be trusted", file=sys.stderr)


def describe_model_source(controller) -> str:
    """One stderr line on where an NF controller's T-S model came from when no ``--model`` was given: identified
    now (how long) or read from the cache, its verdict and the cache file; ``""`` for other controllers."""
    ts = getattr(controller, "model", None) if isinstance(controller, NFAdaptiveController) else None
    cache = getattr(ts, "info", {}).get("cache") if ts is not None else None
    if not cache:
        return ""
    verdict = recorded_verdict(ts)
    said = ("verdict not recorded" if verdict is None else "verdict: usable" if verdict["usable"] else
            "verdict: NOT usable: " + "; ".join(verdict["reasons"]))
    where = f"cached in {cache['path']}" if cache["path"] else "not cached"
    how = ("read the T-S model from the cache" if cache["hit"] else
           f"identified the T-S model (no --model given) in {cache['identify_s']:.1f} s")
    line = f"nf-pin simulate: {how} ({said}); {where} (`nf-pin cache --list`, `nf-pin cache --clear`)"
    print(line, file=sys.stderr)
    return line


def model_json(controller, model_path) -> dict:
    """``model_usable`` (the recorded identify verdict; None: not recorded or no T-S model) and ``model_source``."""
    ts = getattr(controller, "model", None) if isinstance(controller, NFAdaptiveController) else None
    if ts is None:
        return {"model_usable": None, "model_source": None}
    verdict = recorded_verdict(ts)
    cache = getattr(ts, "info", {}).get("cache") or {}
    source = {"path": str(model_path), "cached": False} if model_path is not None else \
        {"path": cache.get("path"), "cached": True, "cache_hit": cache.get("hit"),
         "identify_s": cache.get("identify_s")}
    return {"model_usable": None if verdict is None else verdict["usable"],
            "model_reasons": [] if verdict is None else verdict["reasons"], "model_source": source}


def run(args: argparse.Namespace) -> int:
    task = read_task(args)
    duration = args.duration if args.duration is not None else task.duration if task is not None else 50.0
    check_steps(duration, args.dt, names=("--duration", "--dt"))  # before loading or identifying anything
    start = time.perf_counter()
    arm = load_arm(args.arm, lock_joints=args.lock_joints)
    resolve_plant_arguments(args, arm)
    if task is not None:
        scenario = task.scenario(arm, duration=duration, where=args.task)
    else:
        scenario = paper_scenario(args.scenario, arm, duration=duration,
                                  disturbance_scaling=args.disturbance_scaling, payload_scaling=args.payload_scaling)
    warn_short_runs("simulate", [scenario], duration)
    preset = preset_from_arguments(args)
    name = preset_controller(args, preset)
    options = {}
    if args.model is not None:
        if not CONTROLLERS[name].needs_model:
            print(f"nf-pin simulate: note: --model is used by nf / nf-paper only, not by {name}",
                  file=sys.stderr)
        else:
            options["model"] = args.model
    if "model" in options:
        options["force"] = args.force
        check_model_file(args.model, arm, name, force=args.force, words=arm_words(args.arm, args.lock_joints))
    controller = make_controller(name, arm, scenario=scenario, preset=None if preset is None else preset.settings,
                                 **options)
    if task is not None:  # the task's realistic plant, the flags given over it
        settings = task.plant_settings(plant_settings(args))
        scenario, plant = settings.apply(scenario)
    else:
        # the realistic plant: after the controller, unknown to it
        scenario, plant = plant_from_arguments(args, scenario)
    setup = time.perf_counter() - start
    result = simulate(scenario, controller, dt=args.dt, record_every=max(1, int(round(1e-2 / args.dt))),
                      control_period=args.control_period, refine=args.refine,
                      record_controller_state=isinstance(controller, NFAdaptiveController), **plant)
    describe_model_source(controller)  # after the run: a bad input stays one line
    metrics = tracking_metrics(result, **joint_limits(scenario.plant))  # effort, velocity and range checks
    fig = _figures(result, metrics, scenario, controller, setup)
    if task is not None:
        fig.update(settings_json(settings), task=task.to_dict())
    else:
        fig.update(plant_json(args))
    fig.update(model_json(controller, args.model))
    fig["arm_spec"] = arm_words(args.arm, args.lock_joints)
    if args.torque_limit_default and args.torque_limit is None and fig.get("effort_limit_exceeded"):
        # --torque-limit auto found the URDF's effort limits a placeholder (above ACTUATOR_RATIO x gravity: the
        # shipped two_link's 5000 N m), not an actuator's: the ideal plant runs, a torque above them is reported
        fig["effort_limits_placeholder"] = True
    if args.json:
        print_json(fig)
    else:
        _print_text(fig)
        print(f"  settings: {_settings_summary(controller)}; `nf-pin config {args.arm} --controller {name}"
              f"{' --preset ' + str(args.preset) if preset is not None else ''}` prints them")
    code = 0
    if result.diverged:
        print(f"nf-pin simulate: {result.message}", file=sys.stderr)
        code = 1
    elif fig["status"] == "failed to track":  # bounded but not tracking (metrics.tracking_status): not a usable result
        print(f"nf-pin simulate: failed to track: {fig['status_reason']}", file=sys.stderr)
        code = 1
    for note in limit_notes(fig):  # a torque, speed or angle the arm cannot produce: not a usable result either
        hint = " (the default --torque-limit auto saturates it)" if note.endswith("a real arm cannot apply it") else ""
        print(f"nf-pin simulate: {'note' if _is_note(note) else 'limit'}: {note}{hint}", file=sys.stderr)
    if limits_broken(fig):
        code = 1
    return code
