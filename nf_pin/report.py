"""``report.md`` of ``nf-pin reproduce``: what was run, the table, the figures, and the claims.

The comparison with the paper's claims is computed from the measured metrics; each claim gets a
verdict ("holds", "does not hold", "not testable here") and the numbers behind it.
"""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

import numpy as np

from nf_pin.atomic import write_atomically
from nf_pin.escape import markdown_code, markdown_text
from nf_pin.simulation.metrics import limit_notes, limits_broken, window_label

__all__ = ["write_report", "claim_verdicts", "MIN_CLAIM_DURATION", "plant_description"]

_BASELINES = ("pd", "pd-gravity", "computed-torque-nominal", "slotine-li", "rbf-nn")
#: Runs shorter than this (s) are too short to judge adaptation: the claims' verdicts are withheld.
#: (The NF weights and the Slotine-Li / RBF-NN estimates are still moving at 10-20 s on two_link;
#: the paper's figures show 50 s.)
MIN_CLAIM_DURATION = 30.0


def _last(m) -> str:
    """``"last 10 s"`` (``"last 5 s"`` for a 5 s run): the label of a run's last window."""
    return "last " + window_label(getattr(m, "window", 10.0))


def _first(m) -> str:
    return "first " + window_label(getattr(m, "window", 10.0))


def _diverged_at(m) -> str:
    t = getattr(m, "t_diverged", None)
    return f"diverged at t = {t:.4g} s" if t is not None else "diverged"


def _rms_or_stop(m, values) -> str:
    """The per-joint values of a run, or ``diverged at t = ... s`` for a run that stopped."""
    return _diverged_at(m) if m.diverged else _fmt(values)


def _norm(values) -> float:
    return float(np.linalg.norm(np.asarray(values, dtype=float)))


def _fmt(values, digits: int = 3) -> str:
    return ", ".join(f"{v:.{digits}g}" for v in values)


def _index(metrics) -> dict:
    return {(m.scenario, m.controller): m for m in metrics}


def _as_written(idx: dict) -> dict:
    """The verdict on the method as written: ``nf-paper`` (every open point at its most literal
    reading, docs/readings.md) against PD in each scenario run: diverged, bounded but not
    tracking (its last-10 s RMS error norm at or above PD's), or tracking better than PD."""
    claim = ("The method as written (nf-paper: every point the paper leaves open at its most literal reading, "
             "docs/readings.md) tracks the desired trajectory (Figs. 2-4).")
    scen = [s for s in ("fig2", "fig3", "fig4") if (s, "nf-paper") in idx and (s, "pd") in idx]
    if not scen:
        return {"claim": claim, "verdict": "not run", "evidence": "needs nf-paper and pd in the same scenarios."}
    status, ev = {}, []
    for s in scen:
        m, pd = idx[(s, "nf-paper")], idx[(s, "pd")]
        if m.diverged:
            status[s] = "diverged"
        elif m.duration < MIN_CLAIM_DURATION:
            status[s] = f"not judged ({m.duration:g} s runs are too short)"
        elif _norm(m.rms_last10) < _norm(pd.rms_last10):
            status[s] = "tracks better than PD"
        else:
            status[s] = "bounded but does not track"
        ev.append(f"{s}: nf-paper {_rms_or_stop(m, m.rms_last10)} vs pd {_rms_or_stop(pd, pd.rms_last10)} rad "
                  f"{_last(pd)}, max |torque| {_fmt(m.tau_max)} N m" + (" before it stopped" if m.diverged else ""))
    verdict = ("holds" if all(v == "tracks better than PD" for v in status.values()) else "does not hold: "
               + "; ".join(f"{v} in {', '.join(s for s in scen if status[s] == v)}"
                           for v in dict.fromkeys(status.values())))
    return {"claim": claim, "verdict": verdict,
            "evidence": "; ".join(ev) + ". `nf-pin readings` runs every other reading (docs/readings.md)."}


def claim_verdicts(metrics, *, nf: str = "nf") -> list[dict]:
    """The paper's claims checked against the measured metrics.

    The paper's two NN comparators are judged by their stand-ins, each when it was run: ``rbf-nn``
    for the static NN of [20] (142 neurons), ``dnn`` for the dynamic NN of [18] (154 neurons,
    reconstructed in docs/dnn.md).

    Returns a list of ``{"claim", "verdict", "evidence"}`` dicts.
    """
    idx = _index(metrics)
    out = [_as_written(idx)]
    nf_runs = [m for m in metrics if m.controller == nf]
    neurons = nf_runs[0].neurons if nf_runs else None
    # the paper's comparators: (our stand-in, what it stands for)
    comparators = (("rbf-nn", "static NN [20]"), ("dnn", "dynamic NN [18]"))
    counts = {c: next((m.neurons for m in metrics if m.controller == c and m.neurons), None) for c, _ in comparators}
    out.append({
        "claim": "The NF controller needs 56 neurons, fewer than the 142 (static NN [20]) and 154 (dynamic NN [18]).",
        "verdict": "holds (count)" if neurons is not None and neurons < 142 else "does not hold",
        "evidence": (f"NF basis functions n_a = (3n+1)m = {neurons}. "
                     + "".join(f"Our {c} stand-in for the {what} uses {counts[c]} neurons. "
                               for c, what in comparators if counts[c])
                     + "The NN controllers of [18], [20] are described in the paper only by their neuron counts "
                       "and titles; ours are reconstructions, and the count itself is arithmetic."),
    })
    baselines = _BASELINES + tuple(c for c, _ in comparators if c not in _BASELINES)
    duration = min((m.duration for m in metrics), default=0.0)
    short = duration < MIN_CLAIM_DURATION
    withheld = (f"not judged: {duration:g} s runs are too short to judge adaptation (the claims need "
                f"{MIN_CLAIM_DURATION:g} s or more; the paper shows 50 s)")

    def robust(scen: str, what: str) -> dict:
        base = idx.get(("fig2", nf))
        cur = idx.get((scen, nf))
        if base is None or cur is None:
            return {"claim": f"Robustness against {what}.", "verdict": "not run", "evidence": ""}
        others = {c: idx[(scen, c)] for c in baselines if (scen, c) in idx}
        better = [c for c, m in others.items() if not m.diverged and _norm(m.rms_last10) < _norm(cur.rms_last10)]
        if cur.diverged or base.diverged:
            ev = (f"{scen}: NF {_rms_or_stop(cur, cur.rms_last10)}; fig2: NF {_rms_or_stop(base, base.rms_last10)}. ")
        else:
            ratio = _norm(cur.rms_last10) / max(_norm(base.rms_last10), 1e-15)
            ev = (f"{scen}: NF {_last(cur)} RMS error ({_fmt(cur.rms_last10)}) rad; ratio of error norms "
                  f"||RMS {scen}|| / ||RMS fig2|| = {ratio:.2f} (fig2: {_fmt(base.rms_last10)} rad). ")
        ev += (f"Baselines in {scen}, {_last(cur)} RMS error: "
               + "; ".join(f"{c} {_rms_or_stop(m, m.rms_last10)}" for c, m in others.items()) + ".")
        if cur.diverged:
            verdict = "does not hold (NF diverged)"
        elif short:
            verdict = withheld
        elif better:
            verdict = f"does not hold against {', '.join(better)}"
        else:
            verdict = "holds against the baselines run here"
        return {"claim": f"'The dynamic NF controller has a better robustness against {what}' (Figs. 3-4).",
                "verdict": verdict, "evidence": ev}

    out.append(robust("fig3", "constant disturbances"))
    out.append(robust("fig4", "payload variations"))

    claim = ("'The control results shown in Fig. 2 are superior to those of the adaptive controllers using "
             "static and dynamic NNs [20, 18]'.")
    nf2 = idx.get(("fig2", nf))
    run = [(c, what, idx[("fig2", c)]) for c, what in comparators if ("fig2", c) in idx]
    missing = [f"{c} ({what})" for c, what in comparators if ("fig2", c) not in idx]
    if nf2 is None or not run:
        out.append({"claim": claim, "verdict": "not run",
                    "evidence": "fig2 needs the NF controller and rbf-nn (for [20]) or dnn (for [18])."})
        return out
    parts, evidence, wins = [], [], 0
    first_w, last_w = _first(nf2), _last(nf2)
    for c, what, m in run:
        if m.diverged:
            first = last = True
        else:
            first = _norm(nf2.rms_first10) < _norm(m.rms_first10)
            last = _norm(nf2.rms_last10) < _norm(m.rms_last10)
        wins += first and last
        part = (f"holds against {c} ({what}) in both windows" if first and last else
                f"holds against {c} ({what}) in the " + (first_w if first else last_w) + " only"
                if first or last else f"does not hold against {c} ({what})")
        parts.append(part)
        if m.diverged:
            evidence.append(f"NF vs {c}: {c} {_diverged_at(m)}")
        else:
            evidence.append(f"NF vs {c}: {first_w} {_fmt(nf2.rms_first10)} vs {_fmt(m.rms_first10)}, "
                            f"{last_w} {_fmt(nf2.rms_last10)} vs {_fmt(m.rms_last10)} rad")
    verdict = "; ".join(parts)
    if nf2.diverged:
        verdict = "does not hold (NF diverged)"
    elif short:
        verdict = withheld + " (measured: " + verdict + ")"
    elif missing:
        verdict += f"; not judged against {' and '.join(missing)} (not run)"
    elif wins == len(run):
        verdict = "holds against both comparators: " + verdict
    out.append({
        "claim": claim,
        "verdict": verdict,
        "evidence": ("fig2 RMS error (joint norms decide): " + "; ".join(evidence) + ". "
                     "rbf-nn stands in for [20], dnn for [18] (docs/dnn.md); the paper specifies neither, "
                     "so the verdict is about these reconstructions."),
    })
    return out


def _metrics_table(metrics, n: int) -> list[str]:
    """The Markdown table: error windows labelled by the run's length (``last 5 s`` for a 5 s run),
    torques after the t = 0 spike, and ``diverged at t = ... s`` in place of a stopped run's numbers."""
    windows = sorted({window_label(getattr(m, "window", 10.0)) for m in metrics}) or ["10 s"]
    w = windows[0] if len(windows) == 1 else "window"
    lines = [f"| scenario | controller | neurons | RMS error first {w} (rad) | RMS error last {w} (rad) "
             f"| max error last {w} (rad) | max torque, whole run (N m) | peak torque t >= 1 s (N m) "
             f"| RMS / peak torque last {w} (N m) | saturated | status |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in metrics:
        neurons = m.neurons if m.neurons is not None else "-"
        status = getattr(m, "status", "diverged" if m.diverged else "completed")
        if m.diverged:
            stop = _diverged_at(m)
            errors = f"{stop} | {stop} | {stop}"
            torques = f"{_fmt(m.tau_max, 4)} | {stop} | {stop}"
        else:
            own = "" if len(windows) == 1 else f" ({window_label(m.window)})"
            errors = f"{_fmt(m.rms_first10)}{own} | {_fmt(m.rms_last10)}{own} | {_fmt(m.max_last10)}{own}"
            torques = (f"{_fmt(m.tau_max, 4)} | {_fmt(m.tau_peak_after1 or [], 4) or '-'} | "
                       f"{_fmt(m.tau_rms_last10 or [], 4)} / {_fmt(m.tau_max_last10 or [], 4)}")
        sat = "-" if getattr(m, "saturated_fraction", None) is None else f"{100 * m.saturated_fraction:.3g} %"
        lines.append(f"| {m.scenario} | {m.controller} | {neurons} | {errors} | {torques} | {sat} | "
                     f"{_diverged_at(m) if m.diverged else status} |")
    return lines


def plant_description(settings) -> str:
    """One line on the simulated plant beyond Eq. (3)'s rigid body (a
    :class:`~nf_pin.simulation.PlantSettings`): saturation, noise, friction."""
    limit, noise = settings.torque_limit, settings.noise
    viscous, coulomb = settings.friction_viscous, settings.friction_coulomb
    parts = [("no actuator saturation" if limit in (None, "none") else
              f"actuator saturation at {'the URDF effort limits' if limit == 'urdf' else str(limit) + ' N m'}"),
             "no measurement noise" if not noise else f"measurement noise std {noise:g} (rad, rad/s) on q, q'",
             "no friction (F = 0 in Eq. (3))" if viscous is None and coulomb is None else
             f"friction F = F_v q' + F_c sign(q') with F_v = {viscous or 0}, F_c = {coulomb or 0}"]
    default = limit in (None, "none") and not noise and viscous is None and coulomb is None
    return ("Plant: " + ", ".join(parts) + "."
            + (" This is the paper's setting (it simulates Eq. (3) without these effects); "
               "`--torque-limit`, `--noise`, `--friction` add them." if default else ""))


def _effort_lines(metrics) -> list[str]:
    """The runs that went beyond the URDF's effort, velocity or position limits
    (:func:`~nf_pin.simulation.metrics.limit_notes`)."""
    over = [(m, notes) for m in metrics if (notes := limit_notes(m.to_dict() if hasattr(m, "to_dict") else m))]
    if not over:
        return ["Every run stayed within the URDF effort, velocity and position limits.", ""]
    lines = ["**Runs beyond the URDF limits** (a real arm cannot execute them as simulated; the velocity and "
             "position limits are checked, not enforced):", ""]
    for m, notes in over:
        broken = limits_broken(m.to_dict() if hasattr(m, "to_dict") else m)
        lines.append(f"- {m.scenario} / {m.controller}{'' if broken else ' (reported, not a failure)'}: "
                     + "; ".join(notes) + ".")
    lines.append("")
    return lines


def _locks(config) -> str:
    """`` --lock-joints A B`` when the run locked joints, else ``""``."""
    locks = getattr(config, "lock_joints", ()) or ()
    return f" --lock-joints {' '.join(locks)}" if locks else ""


def write_report(path: Path, *, config, arm, metrics, extras, properties, identification) -> Path:
    """Write ``report.md`` (atomically) and return its path."""
    path = Path(path)
    d = arm.describe()
    L: list[str] = []
    L.append(f"# nf-pin reproduction of Sun, Sun, Li & Li (2003) on {markdown_code(arm.name)}")
    L.append("")
    command = f"nf-pin reproduce --out {config.out} --duration {config.duration:g} --arm {config.arm}{_locks(config)}"
    L.append(f"Produced by {markdown_code(command)} on {_dt.date.today().isoformat()}.")
    L.append("")
    L.append("## What was run")
    L.append("")
    joints = ", ".join(map(markdown_text, d["joint_names"]))
    L.append(f"- Arm: {markdown_code(arm.name)}, n = {arm.n} joints ({joints}), "
             f"link masses {_fmt(d['link_masses'], 4)} kg, tool frame {markdown_code(arm.tool_frame)}, "
             f"source {markdown_code(d['source'])}.")
    L.append(f"- Scenarios: {', '.join(config.scenarios)}; {config.duration:g} s each, RK4 at dt = {config.dt:g} s.")
    for s in config.scenarios:
        L.append(f"  - `{s}`: {config.scenario(s, arm).description}.")
    L.append(f"- Controllers: {', '.join(config.controllers)}.")
    L.append(f"- {plant_description(config.plant)}")
    for c, ident in identification.items():
        st = ident.get("settings", {})
        vaf = ident.get("vaf_validation")
        gm = ident.get("g_inverse_vs_m") or {}
        gr = ident.get("g_report") or {}
        L.append(f"- T-S model of `{c}` (Sec. 4.1): {st.get('rules')} rules, kappa = {st.get('kappa')}, "
                 f"fit = {st.get('fit')}, bias = {st.get('bias')}, {ident.get('neurons')} neurons; validation VAF "
                 f"{_fmt(vaf) if vaf else '-'}; ||sum theta G_i^-1 - M|| / ||M|| "
                 f"mean {gm.get('mean', float('nan')):.3g}, "
                 f"max {gm.get('max', float('nan')):.3g}; G_i symmetric: {gr.get('symmetric', '-')}, "
                 f"positive definite: {gr.get('positive_definite', '-')}.")
    for key, ex in sorted(extras.items()):  # the resolved settings, the object `nf-pin config` prints
        if key[0] == config.scenarios[0] and ex.get("settings"):
            L.append(f"- `{key[1]}` settings: `{json.dumps(ex['settings'], separators=(', ', ': '))}`.")
    L.append("")
    L.append("## Metrics")
    L.append("")
    L.extend(_metrics_table(metrics, arm.n))
    L.append("")
    L.append("Per joint values are listed q1, q2, ...; `metrics.csv` and `metrics.json` hold the same numbers. "
             "The whole run's max torque is the t = 0 spike of the initial error (the same in every scenario); "
             "the peak after the first second and the last window's torques show the effort of tracking. "
             "A diverged run shows where it stopped instead of the numbers of a stopped run.")
    L.append("")
    L.extend(_effort_lines(metrics))
    L.append("`report.html` beside this file shows every run of this table on one offline page: the arms in 3-D "
             "beside their error and torque plots on one time cursor (`report.html#t=5&scenario=fig3` links to a "
             "moment).")
    L.append("")
    L.append("## Figures")
    L.append("")
    for s in config.scenarios:
        L.append(f"### {s}")
        L.append("")
        panels = ("(a) first 10 s, (b) last 10 s" if config.duration > 10.0 else
                  f"the whole {config.duration:g} s run")
        L.append(f"![{s}: NF tracking error, {panels}]({s}.png)")
        L.append("")
        L.append(f"![{s}: error norm of every controller]({'comparison_' + s}.png)")
        L.append("")
        L.append(f"![{s}: torques]({'torques_' + s}.png)")
        L.append("")
        if config.animate:
            L.append(f"Animation (offline, self-contained): [{s}.html]({s}.html)")
            L.append("")
    L.append("## The paper's assumptions on this arm")
    L.append("")
    L.append("| property | holds | explanation |")
    L.append("|---|---|---|")
    for p in properties.to_dict()["properties"]:
        L.append(f"| {markdown_text(p['name'])} | {'yes' if p['holds'] else '**no**'} | "
                 f"{markdown_text(p.get('explanation', ''))} |")
    L.append("")
    L.append("### Gain condition (30) along the NF runs")
    L.append("")
    any_gc = False
    for (s, c), ex in sorted(extras.items()):
        gc = ex.get("gain_condition")
        if not gc:
            continue
        any_gc = True
        if "error" in gc:
            L.append(f"- {s} / {c}: could not be evaluated ({markdown_text(gc['error'])}).")
        else:
            L.append(f"- {s} / {c}: K_m = {gc.get('K_m', float('nan')):.4g} vs M_G + 3/2 V_max (1 + 1/r_m) = "
                     f"{gc.get('rhs', float('nan')):.4g} (M_G = {gc.get('M_G', float('nan')):.4g}, V_max = "
                     f"{gc.get('V_max', float('nan')):.4g}): **{'holds' if gc.get('holds') else 'does not hold'}**.")
    if not any_gc:
        L.append("- No NF run in this reproduction.")
    L.append("")
    L.append("## The paper's claims, measured")
    L.append("")
    for v in claim_verdicts(metrics):
        L.append(f"- {v['claim']} **{v['verdict']}.** {v['evidence']}")
    L.append("")
    return write_atomically(path, "\n".join(L) + "\n")
