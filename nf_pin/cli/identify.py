"""``nf-pin identify ARM --out MODEL.npz``: Sec. 2.4's T-S model of an arm, with its checks.

Collects excited-PD data with the one simulator, clusters them (Gustafson-Kessel), fits the
consequents by least squares (Eq. (10) global, or local) with the settings of the NF variant
``--for`` names (default: the controller ``nf-pin simulate`` runs by default, so that
``identify`` then ``simulate --model`` chain), writes the model (``.npz``, see
:class:`nf_pin.fuzzy.TSModel`) and prints the VAF, the G_i checks, G^-1 vs M and the verdict
(:func:`nf_pin.identification.verdict.model_verdict`). Exit status: 0 when the model is usable for
the NF controller, 1 when it is not (the model is still written; the reasons are printed and in the
JSON's ``verdict``), 2 on bad input.
"""

from __future__ import annotations

import argparse

import numpy as np

from nf_pin.atomic import check_output_path
from nf_pin.cli.common import (
    ARM_HELP,
    add_lock_joints,
    arm_words,
    load_arm,
    nonnegative_float,
    positive_float,
    positive_int,
    print_json,
)
from nf_pin.cli.simulate import DEFAULT_CONTROLLER
from nf_pin.controllers.registry import CONTROLLERS, MODEL_CONTROLLERS
from nf_pin.escape import terminal_text
from nf_pin.fuzzy.fit import FITS, PAPER_KAPPA
from nf_pin.fuzzy.spd import CONSEQUENT_CONSTRAINTS
from nf_pin.identification import identify
from nf_pin.identification.data import EXCITATION_SIGNALS, SIMULATION_DT
from nf_pin.identification.pipeline import CLUSTERING_SPACES
from nf_pin.identification.prior import CONSEQUENT_PRIORS
from nf_pin.identification.verdict import model_verdict, record_verdict
from nf_pin.limits import IDENTIFICATION_SAMPLES, STEPS
from nf_pin.runner import suited_controllers

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("arm", metavar="ARM", help=ARM_HELP)
    parser.add_argument("--out", required=True, metavar="PATH", help="where to write the model (.npz)")
    parser.add_argument("--for", dest="variant", choices=MODEL_CONTROLLERS, default=None,
                        help="the NF controller the model is for: its identification settings (nf: local fit, "
                             "kappa 4, b_i fitted; nf-paper: the paper's global fit, kappa 9.8, b_i = 0); the flags "
                             f"below override them (default: {DEFAULT_CONTROLLER}'s settings, the controller "
                             "`nf-pin simulate` runs by default, and the model is marked for the variant its "
                             "settings match)")
    parser.add_argument("--rules", type=positive_int, default=None, help="number of rules m (default 8)")
    parser.add_argument("--samples", type=positive_int, default=400, help="identification samples N (default 400)")
    parser.add_argument("--dt", type=positive_float, default=0.02, help="sampling period in s (default 0.02)")
    parser.add_argument("--kappa", type=positive_float, default=None,
                        help=f"width scale of Eq. (12) (default {PAPER_KAPPA:g}, nf's 4 with --for nf)")
    parser.add_argument("--fit", choices=FITS, default=None,
                        help="consequents by global least squares, Eq. (10), or local weighted LS (default global, "
                             "local with --for nf)")
    parser.add_argument("--bias", action=argparse.BooleanOptionalAction, default=None,
                        help="fit the offsets b_i too (the paper leaves them out; default: not fitted, fitted with "
                             "--for nf)")
    parser.add_argument("--ridge", type=nonnegative_float, default=0.0, help="Tikhonov weight (default 0)")
    parser.add_argument("--excitation", type=nonnegative_float, default=None,
                        help="excitation torque RMS as a fraction of the task torque RMS (default: 0.1 on the "
                             "paper's arm, the n-DOF design's on other arms; docs/identification.md)")
    parser.add_argument("--excitation-signal", choices=EXCITATION_SIGNALS, default=None,
                        help="the excitation torque's signal: a multisine in 0.1-5 Hz, or random levels held over "
                             "each sampling period (default: the --for variant's; docs/identification.md)")
    parser.add_argument("--estimate-derivatives", action="store_true",
                        help="estimate q' and q'' from the sampled q (Savitzky-Golay) instead of the simulator's")
    parser.add_argument("--seed", type=int, default=0, help="seed of the excitation and of GK (default 0)")
    parser.add_argument("--clustering-space", choices=CLUSTERING_SPACES, default=None,
                        help="cluster [x, u, q''] (product) or the premise x alone (default: product on the paper's "
                             "arm, premise on other arms; docs/identification.md)")
    parser.add_argument("--consequent-constraint", choices=CONSEQUENT_CONSTRAINTS, default=None,
                        help="G_i as least squares gives them (none), symmetric positive definite by construction "
                             "(spd), or spd only when a G_i is not PD (auto) (default: none on the paper's arm, auto "
                             "on other arms with a local fit)")
    parser.add_argument("--consequent-prior", choices=CONSEQUENT_PRIORS, default=None,
                        help="fit the consequents from the data alone (none) or pulled toward the nominal arm's local "
                             "model at each rule's centre, G_i^-1 toward M(c_i) (nominal; a grey-box model) (default: "
                             "none on the paper's arm, the n-DOF design's on other arms; docs/identification.md)")
    parser.add_argument("--prior-weight", type=nonnegative_float, default=None,
                        help="weight of the pull toward the prior (default: chosen by cross-validation on the "
                             "training data)")
    add_lock_joints(parser)
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of text")


def variant_settings(args: argparse.Namespace) -> dict:
    """The ``--for`` variant's identification settings (default: those of simulate's default controller,
    :data:`~nf_pin.cli.simulate.DEFAULT_CONTROLLER`), the flags given overriding them.

    Only flags without a default value (``None`` unless given) override: ``--rules``, ``--kappa``,
    ``--fit``, ``--bias``, ``--excitation``, ``--excitation-signal``, ``--clustering-space``,
    ``--consequent-constraint``, ``--consequent-prior``, ``--prior-weight``.
    """
    settings = dict(CONTROLLERS[args.variant or DEFAULT_CONTROLLER].variant["identify"])  # type: ignore[index]
    given = {"rules": args.rules, "kappa": args.kappa, "fit": args.fit, "bias": args.bias,
             "excitation": args.excitation, "excitation_signal": args.excitation_signal,
             "clustering_space": args.clustering_space,
             "consequent_constraint": args.consequent_constraint, "consequent_prior": args.consequent_prior,
             "prior_weight": args.prior_weight}
    settings.update({k: v for k, v in given.items() if v is not None})
    return settings


def check_sizes(samples: int, dt: float) -> None:
    """``--samples`` and the simulated time ``--samples x --dt`` within :mod:`nf_pin.limits` (before any work)."""
    IDENTIFICATION_SAMPLES.check(samples, asked=f"--samples {samples}", fix="use fewer --samples")
    STEPS.check(samples * dt / SIMULATION_DT, fix="use fewer --samples or a shorter --dt",
                asked=f"--samples {samples} x --dt {dt:g} s ({samples * dt:g} s of data, simulated at "
                      f"{SIMULATION_DT * 1e3:g} ms)")


def run(args: argparse.Namespace) -> int:
    out = check_output_path(args.out)
    check_sizes(args.samples, args.dt)
    arm = load_arm(args.arm, lock_joints=args.lock_joints)
    options = dict(ridge=args.ridge, seed=args.seed, samples=args.samples, dt=args.dt, excitation=args.excitation,
                   estimate_derivatives=args.estimate_derivatives, clustering_space=args.clustering_space,
                   consequent_constraint=args.consequent_constraint)
    res = identify(arm, **{**options, **variant_settings(args)})
    # what the model is for: the variant asked (--for), else the one its settings match (none: custom);
    # simulate / animate / reproduce refuse it for another variant (nf_pin.runner.check_model)
    suited = (args.variant,) if args.variant else suited_controllers(res.model)
    if len(suited) == 1 or DEFAULT_CONTROLLER in suited:  # nf and nf-identified are identified the same way
        res.model.info["for"] = DEFAULT_CONTROLLER if DEFAULT_CONTROLLER in suited else suited[0]
    record_verdict(res.model, model_verdict(res))  # simulate --model refuses a model marked not usable
    res.model.save(out)
    summary = summarize(res, out)
    summary["arm_spec"] = arm_words(args.arm, args.lock_joints)  # what the hints repeat
    if args.json:
        print_json(summary)
    else:
        print(format_summary(summary))
    # like `nf-pin verify` for a property: a model the NF controller cannot use is a failure
    return 0 if summary["verdict"]["usable"] else 1


def summarize(res, out) -> dict:
    """The JSON summary of an :class:`~nf_pin.identification.IdentificationResult`."""
    g = res.g_report
    gi = res.g_inverse_vs_m
    return {
        "arm": res.model.info.get("arm"), "n": res.model.n, "rules": res.model.n_rules, "neurons": res.model.neurons,
        "fit": res.settings["fit"], "bias": res.settings["bias"], "kappa": res.settings["kappa"],
        "ridge": res.settings["ridge"], "samples": res.settings["samples"], "dt": res.settings["dt"],
        "seed": res.settings["seed"], "estimate_derivatives": res.settings["estimate_derivatives"],
        "vaf": None if res.vaf_validation is None else res.vaf_validation.tolist(),
        "vaf_train": res.vaf_train.tolist(),
        "vaf_noise_free": None if res.vaf_validation_true is None else res.vaf_validation_true.tolist(),
        "g_inverse_vs_m": None if gi is None else gi.mean,
        "g_inverse_vs_m_max": None if gi is None else gi.max,
        "g_symmetric": g.symmetric, "g_positive_definite": g.positive_definite,
        "g_max_asymmetry": float(np.max(g.asymmetry)),
        "g_positive_definite_rules": int(np.sum(g.positive_definite_rules)),
        "effective_rules": res.firing["effective_rules"], "mean_max_theta": res.firing["mean_max_theta"],
        "free_run": None if res.free_run is None else res.free_run.to_dict(),
        "closed_loop": None if res.closed_loop is None else res.closed_loop.to_dict(),
        "gk_converged": bool(res.clustering.converged), "gk_iterations": int(res.clustering.n_iter),
        "wall_s": res.wall_s, "out": str(out), "for": res.model.info.get("for"),
        "suited": list(suited_controllers(res.model)),
        "clustering_space": res.settings.get("clustering_space"),
        "consequent_constraint": res.settings.get("consequent_constraint"),
        "excitation": res.settings.get("excitation"),
        "consequent_prior": res.settings.get("consequent_prior"),
        "prior_weight": res.settings.get("prior_weight"),
        "verdict": model_verdict(res).to_dict(),
    }


def _nums(values, fmt="{:.3f}") -> str:
    return " ".join(fmt.format(v) for v in values)


def _free_run_text(run: dict, fmt: str) -> str:
    """A free run of the model: its RMS q error, or where it diverged (a stopped run's errors are no figures)."""
    if run["diverged"]:
        return (f"the model's simulation diverged at t = {run['t_diverged']:.3g} s (no error figures): the model "
                "alone does not reproduce the arm's motion (the verdict's checks judge what the controller uses)")
    return f"RMS q error {_nums(run['rms'], fmt)} rad"


def format_summary(s: dict) -> str:
    """Readable lines of :func:`summarize`'s dict."""
    lines = [
        f"{terminal_text(s['arm'])}: {s['rules']} rules, {s['fit']} fit, kappa {s['kappa']:g}, "
        f"{'b_i fitted' if s['bias'] else 'b_i = 0 (not fitted, Sec. 4.2)'}; {s['samples']} samples every {s['dt']:g} s"
        + (" (derivatives estimated from q)" if s["estimate_derivatives"] else ""),
        f"neurons (3n+1)m        : {s['neurons']}",
        f"VAF of q'' (train)     : {_nums(s['vaf_train'])}",
    ]
    if s["vaf"] is not None:
        lines.append(f"VAF of q'' (validation): {_nums(s['vaf'])}")
    lines.append(f"G_i symmetric          : {'yes' if s['g_symmetric'] else 'no'} "
                 f"(max relative asymmetry {s['g_max_asymmetry']:.3g})")
    lines.append(f"G_i positive definite  : {'yes' if s['g_positive_definite'] else 'no'} "
                 f"({s['g_positive_definite_rules']} of {s['rules']} rules)")
    if s["g_inverse_vs_m"] is not None:
        lines.append(f"sum theta_i G_i^-1 vs M: mean {100 * s['g_inverse_vs_m']:.1f} %, "
                     f"max {100 * s['g_inverse_vs_m_max']:.1f} % (relative Frobenius error, validation states)")
    lines.append(f"firing theta           : {s['effective_rules']:.2f} effective rules of {s['rules']} "
                 f"(mean max theta {s['mean_max_theta']:.3f})")
    cl, fr = s["closed_loop"], s["free_run"]
    if cl is not None:
        lines.append("free run, closed loop  : " + _free_run_text(cl, "{:.4g}"))
    if fr is not None:
        floor = f"; the arm replayed: {_nums(fr['replay_rms'], '{:.3g}')} rad" if fr["replay_rms"] is not None else ""
        lines.append("free run, recorded u   : " + _free_run_text(fr, "{:.3g}") + floor)
    if s.get("consequent_prior") == "nominal":
        lines.append(f"consequent prior       : the nominal arm's local model at each centre (G_i^-1 toward M(c_i)), "
                     f"weight {s['prior_weight']:g}: a grey-box model, G^-1 vs M is not independent of the arm")
    v = s["verdict"]
    lines.append("verdict                : " + ("usable for the NF controller" if v["usable"] else
                                               "NOT usable for the NF controller: " + "; ".join(v["reasons"])))
    if s.get("for"):
        other = [c for c in MODEL_CONTROLLERS if c not in s.get("suited", (s["for"],))]
        default = " (the controller nf-pin simulate runs by default)" if s["for"] == DEFAULT_CONTROLLER else ""
        lines.append(f"model for              : {s['for']}{default}; simulate refuses it for "
                     f"{' / '.join(other)}: `nf-pin identify {s.get('arm_spec') or s['arm']} --for {other[0]} "
                     f"--out {other[0]}-model.npz` makes one for that")
    else:
        lines.append("model for              : no NF variant's settings exactly (custom); accepted by nf and nf-paper")
    lines.append(f"wrote {s['out']}")
    return "\n".join(lines)
