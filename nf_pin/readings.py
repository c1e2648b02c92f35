"""The readings study: the paper as written, and its ambiguities changed one at a time.

:data:`PAPER` is ``nf-paper`` (:data:`nf_pin.controllers.registry.NF_PAPER`): every point the paper
leaves open at its most literal reading (``docs/readings.md`` quotes the sentence each rests on).
:data:`READINGS` holds the literal reading (``"paper"``), each single change from it, the pairs
that interact, and two rows for comparison (the previous ``nf-paper``, :data:`PREVIOUS`, and the
combination the first readings study reported, docs/readings.md); :data:`EXTENDED` adds the
neighbours of that combination and identification seeds. :func:`run_readings` runs them on the
paper's scenarios through the one batch runner (:func:`nf_pin.runner.run_batch`, a process pool) and returns rows
``{reading, settings, scenario, diverged, t_diverged, rms_first10, rms_last10, tau_max}``;
:func:`write_readings` writes them into an :class:`~nf_pin.atomic.OwnedFolder` as CSV, Markdown
and one figure (house style, :mod:`nf_pin.visual.style`).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from nf_pin.atomic import OwnedFolder, write_atomically
from nf_pin.controllers.registry import NF_PAPER
from nf_pin.exceptions import InvalidInputError, NfPinError
from nf_pin.identification.models import IDENTIFY_OPTIONS, nf_model
from nf_pin.runner import Failure, Job, ProcessExecutor, Progress, nominal_arm, run_batch, run_job
from nf_pin.simulation import SCENARIOS
from nf_pin.visual.style import DIVERGED_COLOR, figure_style, new_figure, save_figure

__all__ = ["PAPER", "PREVIOUS", "READINGS", "EXTENDED", "BASELINE", "ROW_KEYS", "reading_settings", "reading_jobs",
           "run_readings", "write_readings", "markdown_table"]

#: The literal reading: {"identify": {...}, "controller": {...}} (``nf-paper``).
PAPER = {"identify": dict(NF_PAPER["identify"]), "controller": dict(NF_PAPER["controller"])}
#: ``nf-paper`` as it was before the readings study: the division of (12) inside the root, 10 % multisine
#: excitation, ``||Y||_inf`` = the largest entry of Y now, x-hat as the reference model (23).
PREVIOUS = {
    "identify": {**PAPER["identify"], "consequent_weights": "gaussian", "width_formula": "root",
                 "fit_target": "forward", "excitation": 0.1},
    "controller": {**PAPER["controller"], "rate_norm": "max_entry", "xhat_dynamics": "reference"},
}
_PREVIOUS_FLAT = {**PREVIOUS["identify"], **PREVIOUS["controller"]}
_IDENTIFY_KEYS = set(IDENTIFY_OPTIONS) - {"premise"}

#: reading name -> changes from :data:`PAPER` (one flat dict; identification keys are those of
#: :data:`~nf_pin.identification.models.IDENTIFY_OPTIONS` but ``premise``, the rest are the
#: controller's: ``premise`` is the controller's nf|plant, the identification's x|q is not varied).
READINGS: dict[str, dict] = {
    "paper": {},
    # identification, one change each
    "consequent_weights=partition": {"consequent_weights": "partition"},
    "width_formula=root": {"width_formula": "root"},
    "fit_target=inverse": {"fit_target": "inverse"},
    "excitation=0.1": {"excitation": 0.1},
    # controller, one change each
    "rate_norm=l2": {"rate_norm": "l2"},
    "rate_norm=max_entry": {"rate_norm": "max_entry"},
    "xhat_dynamics=reference": {"xhat_dynamics": "reference"},
    "premise=plant": {"premise": "plant"},
    "xhat0=desired": {"xhat0": "desired"},
    "sigma=0": {"sigma": 0.0},
    "sigma=1e-2": {"sigma": 1e-2},
    "W0=zero": {"W0": "zero"},
    # pairs that interact
    "rate_norm=l2 + partition": {"rate_norm": "l2", "consequent_weights": "partition"},
    "rate_norm=max_entry + partition": {"rate_norm": "max_entry", "consequent_weights": "partition"},
    "xhat_dynamics=reference + xhat0=desired": {"xhat_dynamics": "reference", "xhat0": "desired"},
    "width_formula=root + partition": {"width_formula": "root", "consequent_weights": "partition"},
    # for comparison: the first study's combination (the previous nf-paper with partition and sup) and
    # the previous nf-paper itself
    "combination (previous + partition + sup)": {**_PREVIOUS_FLAT, "consequent_weights": "partition",
                                                 "rate_norm": "sup"},
    "previous nf-paper": dict(_PREVIOUS_FLAT),
}
_COMBINATION = READINGS["combination (previous + partition + sup)"]
#: Neighbours of the first study's combination and identification seeds (``nf-pin readings --extended``).
EXTENDED: dict[str, dict] = {
    "previous + sup": {**_PREVIOUS_FLAT, "rate_norm": "sup"},
    "combination + ts_model": {**_COMBINATION, "xhat_dynamics": "ts_model"},
    "combination + printed": {**_COMBINATION, "width_formula": "printed"},
    "combination + excitation=0": {**_COMBINATION, "excitation": 0.0},
    "combination + l2": {**_COMBINATION, "rate_norm": "l2"},
    "combination + max_entry": {**_COMBINATION, "rate_norm": "max_entry"},
    "combination, seed=1": {**_COMBINATION, "seed": 1},
    "combination, seed=2": {**_COMBINATION, "seed": 2},
    "paper, seed=1": {"seed": 1},
    "paper, seed=2": {"seed": 2},
}
#: The yardstick row of the tables (the NF controller's PD part alone; not a reading).
BASELINE = "pd (baseline)"
#: One colour per scenario in the figure (Okabe-Ito, as the house palette).
_SCENARIO_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00")
#: The keys of a row as ``nf-pin readings --json`` prints it.
ROW_KEYS = ("reading", "settings", "scenario", "diverged", "t_diverged", "rms_first10", "rms_last10", "tau_max")


def _all_readings() -> dict[str, dict]:
    return {**READINGS, **EXTENDED}


def reading_settings(name_or_changes) -> dict:
    """The full settings ``{"identify": {...}, "controller": {...}}`` of a reading (a name or a changes dict).

    :data:`BASELINE` has none (``{}``).
    """
    if isinstance(name_or_changes, str):
        if name_or_changes == BASELINE:
            return {}
        known = _all_readings()
        if name_or_changes not in known:
            raise InvalidInputError(f"unknown reading {name_or_changes!r}: use one of {', '.join(known)}")
        changes = known[name_or_changes]
    else:
        changes = dict(name_or_changes)
    out = {"identify": dict(PAPER["identify"]), "controller": dict(PAPER["controller"])}
    for k, v in changes.items():
        out["identify" if k in _IDENTIFY_KEYS else "controller"][k] = v
    return out


def _reading_options(name: str, preset=None) -> dict:
    """The ``nf-paper`` options of reading ``name``: :data:`PAPER`, then ``preset`` (a partial settings table of
    ``nf-paper``, ``--preset FILE``), then the reading's own changes."""
    if not preset:
        s = reading_settings(name)
        return {"identify": s["identify"], **s["controller"]}
    changes = _all_readings()[name]
    preset = dict(preset)
    ident = {**PAPER["identify"], **dict(preset.pop("identify", None) or {}),
             **{k: v for k, v in changes.items() if k in _IDENTIFY_KEYS}}
    return {"identify": ident, **PAPER["controller"], **preset,
            **{k: v for k, v in changes.items() if k not in _IDENTIFY_KEYS}}


def reading_jobs(arm: str, readings, scenarios, duration: float, dt: float = 1e-3, lock_joints=(),
                 preset=None) -> list[Job]:
    """One :class:`~nf_pin.runner.Job` per (reading, scenario), readings outer; :data:`BASELINE` runs ``pd``.
    ``lock_joints``: joints of ``arm`` fixed at their neutral position (every job's); ``preset``: partial
    ``nf-paper`` settings under every reading's changes."""
    jobs = []
    locks = tuple(lock_joints or ())
    for r in readings:
        reading_settings(r)  # an unknown name: one line listing the readings
        for s in scenarios:
            if r == BASELINE:
                jobs.append(Job(arm=arm, scenario=s, controller="pd", duration=duration, dt=dt, label=r,
                                lock_joints=locks))
            else:
                jobs.append(Job(arm=arm, scenario=s, controller="nf-paper", duration=duration, dt=dt, label=r,
                                lock_joints=locks, options=_reading_options(r, preset)))
    return jobs


def _last10_norm(result) -> float:
    """RMS over the last 10 s of ``|q - q_d|`` (Euclidean over the joints) of what was run."""
    e, t = result.error, result.t
    if not len(t):
        return float("nan")
    sel = t >= t[-1] - 10.0
    return float(np.sqrt(np.mean(np.sum(e[sel] ** 2, axis=1))))


def _row(job: Job) -> dict:
    """Run one job and reduce it to a row (top level: the workers pickle it; the trajectory stays there)."""
    out = run_job(job)
    res, m = out.result, out.metrics
    settings = {} if job.controller == "pd" else {
        "identify": dict(job.options.get("identify", {})),
        "controller": {k: v for k, v in job.options.items() if k != "identify"}}
    return {"reading": job.label, "settings": settings, "scenario": job.scenario,
            "diverged": bool(res.diverged), "t_diverged": float(res.t[-1]) if res.diverged and len(res.t) else None,
            "rms_first10": m.rms_first10, "rms_last10": m.rms_last10, "tau_max": m.tau_max,
            "last10_norm": _last10_norm(res), "message": res.message, "wall_s": out.wall_s}


def run_readings(arm: str = "two_link", *, readings=None, scenarios=("fig2", "fig3", "fig4"), duration: float = 50.0,
                 dt: float = 1e-3, executor=None, progress: bool = True, lock_joints=(), preset=None) -> list[dict]:
    """Every (reading, scenario) pair and the PD yardstick; rows in the order readings x scenarios.

    ``lock_joints``: joints of ``arm`` fixed at their neutral position (``--lock-joints``); ``preset``:
    partial ``nf-paper`` settings (``--preset FILE``) under every reading's changes.

    ``readings``: names of :data:`READINGS` / :data:`EXTENDED` (default: all of :data:`READINGS`).
    The distinct T-S models are identified here first (into the model cache, so that the workers
    read them); then the runs go through :func:`~nf_pin.runner.run_batch` on ``executor``
    (default: a 2-process pool), with progress on stderr. A run that raised is an
    :class:`~nf_pin.exceptions.NfPinError` naming it (a diverged run is a row, not an error).
    """
    names = list(readings if readings is not None else READINGS)
    if BASELINE not in names:
        names.append(BASELINE)
    bad = [s for s in scenarios if s not in SCENARIOS]
    if bad:
        raise InvalidInputError(f"unknown scenario(s) {', '.join(bad)}: use {', '.join(SCENARIOS)}")
    jobs = reading_jobs(arm, names, scenarios, duration, dt, lock_joints, preset)
    idents = []
    for job in jobs:
        ident = job.options.get("identify")
        if ident is not None and ident not in idents:
            idents.append(ident)
    bar = Progress(len(idents) + len(jobs), enabled=progress, desc="readings")
    the_arm = nominal_arm(arm, lock_joints)
    for k, ident in enumerate(idents, 1):
        nf_model(the_arm, **ident)
        bar.step(f"T-S model {k} of {len(idents)} identified (or read from the cache)")

    def done(i: int, row) -> None:
        if isinstance(row, Failure):
            raise NfPinError(f"reading {jobs[i].label!r} on {jobs[i].scenario} failed: {row}")
        what = f"diverged at {row['t_diverged']:.1f} s" if row["diverged"] else \
            "last 10 s (" + ", ".join(f"{x:.3g}" for x in row["rms_last10"]) + ") rad"
        bar.step(f"{row['reading']} / {row['scenario']}: {what}")

    try:
        rows = run_batch([(j,) for j in jobs], fn=_row, executor=executor or ProcessExecutor(2), on_result=done)
    finally:
        bar.close()
    return rows


def _fmt(values) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in values) + ")"


def markdown_table(rows: list, key: str = "rms_last10") -> str:
    """One line per reading, one column per scenario: the per-joint ``key``, or ``div. at T s``."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    readings = list(dict.fromkeys(r["reading"] for r in rows))
    cell = {(r["reading"], r["scenario"]): r for r in rows}
    lines = ["| reading | " + " | ".join(scenarios) + " |", "| --- |" + " --- |" * len(scenarios)]
    for name in readings:
        cells = []
        for s in scenarios:
            r = cell.get((name, s))
            if r is None:
                cells.append("")
            elif r["diverged"]:
                cells.append(f"div. at {r['t_diverged']:.1f} s")
            else:
                cells.append(_fmt(r[key]))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _csv(rows: list) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(list(ROW_KEYS) + ["last10_norm"])
    for r in rows:
        w.writerow([r["reading"], json.dumps(r["settings"], sort_keys=True), r["scenario"], r["diverged"],
                    r["t_diverged"], json.dumps(r["rms_first10"]), json.dumps(r["rms_last10"]),
                    json.dumps(r["tau_max"]), r["last10_norm"]])
    return buf.getvalue()


def write_readings(rows: list, out) -> list[Path]:
    """``readings.csv``, ``readings.md`` and ``readings.png`` into ``out`` (an :class:`~nf_pin.atomic.OwnedFolder`
    of kind ``readings``: new, empty or written by ``nf-pin readings`` before); returns the paths."""
    folder = OwnedFolder(out, kind="readings")
    with folder.staging() as tmp:
        write_atomically(tmp / "readings.csv", _csv(rows))
        md = ("# Readings study\n\nLast-10 s RMS tracking error per joint (rad)\n\n" + markdown_table(rows)
              + "\nFirst-10 s RMS per joint (rad)\n\n" + markdown_table(rows, "rms_first10")
              + "\nMax |torque| per joint (N m)\n\n" + markdown_table(rows, "tau_max"))
        write_atomically(tmp / "readings.md", md)
        plot_readings(rows, tmp / "readings.png")
        return folder.commit(tmp)


def plot_readings(rows: list, path) -> Path:
    """One figure: the last-10 s RMS of ``|q - q_d|`` per reading and scenario, log scale, PD dashed,
    diverged runs marked (a cross at the right edge, with the time)."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    readings = [r for r in dict.fromkeys(x["reading"] for x in rows) if r != BASELINE]
    cell = {(r["reading"], r["scenario"]): r for r in rows}
    colors = {s: _SCENARIO_COLORS[k % len(_SCENARIO_COLORS)] for k, s in enumerate(scenarios)}
    with figure_style():
        fig, axes = new_figure(height=0.28 * len(readings) + 1.6, width=8.0)
        ax = axes[0][0]
        y = np.arange(len(readings), dtype=float)
        offsets = np.linspace(-0.25, 0.25, len(scenarios)) if len(scenarios) > 1 else np.zeros(1)
        for k, s in enumerate(scenarios):
            base = cell.get((BASELINE, s))
            if base is not None and not base["diverged"]:
                ax.axvline(base["last10_norm"], color=colors[s], ls="--", lw=0.8)
            vals = [cell.get((name, s)) for name in readings]
            xs = [v["last10_norm"] if v is not None and not v["diverged"] else np.nan for v in vals]
            ax.scatter(xs, y + offsets[k], color=colors[s], s=16, label=f"{s} (dashed: PD)", zorder=3)
            for j, v in enumerate(vals):
                if v is not None and v["diverged"]:
                    ax.plot([1.0], [y[j] + offsets[k]], marker="x", color=DIVERGED_COLOR, ms=5,
                            transform=ax.get_yaxis_transform(), clip_on=False)
                    ax.annotate(f"div. {v['t_diverged']:.2g} s ({s})", (0.985, y[j] + offsets[k]),
                                xycoords=("axes fraction", "data"), ha="right", va="center", fontsize=6,
                                color=DIVERGED_COLOR)
        ax.set_xscale("log")
        ax.set_yticks(y, readings, fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel("last-10 s RMS of |q - q_d| (rad, log scale); x: diverged")
        ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=len(scenarios), frameon=False)
        ax.grid(True, axis="x", which="both", alpha=0.3)
    return save_figure(fig, path)
