"""The league's files: ``league.csv`` (a row per task x controller), ``league.md`` (a row per controller)
and ``league.png`` (per controller the distribution of the per-task error, log scale, a marker per run
that did not track: :func:`league_figure`). Each is written atomically (:func:`nf_pin.atomic.write_atomically`)."""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from pathlib import Path

import numpy as np

from nf_pin.atomic import write_atomically
from nf_pin.visual.style import (
    DIVERGED_COLOR,
    controller_color,
    controller_label,
    figure_style,
    new_figure,
    save_figure,
)

__all__ = ["write_league", "league_csv", "league_markdown", "league_figure", "league_html", "CSV_COLUMNS"]

CSV_COLUMNS = ("task", "controller", "information", "status", "tracking", "error", "rms_last10", "us_per_step",
               "message", "dt_run")


def _num(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return repr(float(v)) if isinstance(v, float) else str(v)


def league_csv(result) -> str:
    """The runs, one row per task x controller (``error``: :func:`~nf_pin.league.league.run_error`, rad)."""
    info = {c["controller"]: c["information"] for c in result.controllers}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in result.runs:
        w.writerow([r["task"], r["controller"], info.get(r["controller"], ""), r["status"], r.get("tracking") or "",
                    _num(r["error"]), json.dumps(r["rms_last10"]) if r.get("rms_last10") is not None else "",
                    _num(r["us_per_step"]), r["message"], _num(r.get("dt_run"))])
    return buf.getvalue()


def _fmt(v, pct: bool = False) -> str:
    if v is None:
        return "-"
    if pct:
        return f"{100 * v:.0f} %"
    if math.isinf(v):
        return "inf"
    return f"{v:.3g}"


def _rank(c: dict) -> tuple:
    return (c["median"] is None, c["median"] if c["median"] is not None else 0.0,
            c["p90"] if c["p90"] is not None else 0.0)


def _ranked(result) -> list:
    """The rows, best median first; a controller's preset rows (``NAME@stem``) right after its default row (the
    group ranked by its best row), so that default and tuned settings read side by side."""
    groups: dict[str, list] = {}
    for c in result.controllers:
        groups.setdefault(c["controller"].split("@")[0], []).append(c)
    return [c for g in sorted(groups.values(), key=lambda g: min(_rank(c) for c in g)) for c in g]


def league_html(spec, result, png: Path) -> str:
    """The league table and figure as an HTML section (the PNG inline), for a report page."""
    head = ("controller", "information", "tracking", "diverged", "beats PD", "median", "p90", "worst", "us/step")
    rows = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in (
            c["controller"], c["information"], _fmt(c["tracking_fraction"], True), _fmt(c["diverged_fraction"], True),
            _fmt(c["beats_pd_fraction"], True), _fmt(c["median"]), _fmt(c["p90"]), _fmt(c["worst"]),
            _fmt(c["us_per_step"]))) + "</tr>" for c in _ranked(result))
    image = base64.b64encode(Path(png).read_bytes()).decode()
    return (f'<section id="league"><h2>League: {len(spec.rows)} controllers x {len(spec.tasks)} test tasks '
            f"on {html.escape(spec.arm)}</h2><p>Error: the largest joint's RMS tracking error over the last 10 s "
            "(rad); a run that did not track counts as infinite (docs/league.md).</p><table><thead><tr>"
            + "".join(f"<th>{h}</th>" for h in head) + f"</tr></thead><tbody>{rows}</tbody></table>"
            f'<img alt="per-task errors" src="data:image/png;base64,{image}"></section>')


def league_markdown(spec, result) -> str:
    """The league table: a row per controller, best median first (ties: the order given), a controller's preset
    rows beside its default row (:func:`_ranked`)."""
    tasks = len(spec.tasks)
    dur = f"{spec.duration:g} s" if spec.duration is not None else "each task's duration"
    lines = [f"# League on {spec.arm}: {len(spec.rows)} controllers x {tasks} tasks", "",
             f"Runs of {dur} at dt = {spec.dt:g} s. Error: the largest joint's RMS tracking error over the last "
             "10 s (rad); a run that did not track (diverged, failed to track, failed) counts as infinite. "
             "`beats PD`: the fraction of tasks where the error is below PD's on the same task. "
             "`information`: what the controller knows (data, nominal arm, exact plant).", "",
             "| controller | information | tracking | diverged | beats PD | median | p90 | worst | us/step |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for c in _ranked(result):
        lines.append(f"| {c['controller']} | {c['information']} | {_fmt(c['tracking_fraction'], True)} | "
                     f"{_fmt(c['diverged_fraction'], True)} | {_fmt(c['beats_pd_fraction'], True)} | "
                     f"{_fmt(c['median'])} | {_fmt(c['p90'])} | {_fmt(c['worst'])} | {_fmt(c['us_per_step'])} |")
    failed = [r for r in result.runs if r["status"] == "failed"]
    if failed:
        lines += ["", f"**{len(failed)} run(s) failed** (an error, not a result): "
                      + "; ".join(f"{r['task']} / {r['controller']}: {r['message'][:120]}" for r in failed[:5])]
    refined = [r for r in result.runs if r.get("refinement")]
    if refined:
        again = sum(r["status"] == "diverged" for r in refined)
        lines += ["", f"{len(refined)} run(s) diverged at dt = {spec.dt:g} s and were integrated again at "
                      f"dt = {_fmt(refined[0].get('dt_run'))} s (`RunOptions.refine`; {again} of them diverge there "
                      "too, the others left RK4's stability region at the larger step): "
                      + ", ".join(f"{r['task']} / {r['controller']}" for r in refined[:8])
                  + (f" and {len(refined) - 8} more" if len(refined) > 8 else "")]
    if result.pending:
        lines += ["", f"**{result.pending} of {result.total} runs are not done**: run the same command again."]
    lines += ["", "![per-task errors](league.png)", ""]
    return "\n".join(lines)


def _missed(run) -> float | None:
    """The max-joint RMS of a bounded run that failed to track (drawn at its value), else None."""
    rms = run.get("rms_last10")
    if run["status"] == "ok" and run.get("tracking") == "failed to track" and rms:
        value = float(max(rms))
        return value if math.isfinite(value) and value > 0 else None
    return None


def league_figure(spec, result, path: Path) -> Path:
    """Per controller the per-task errors (log scale): a dot per task that tracked and a box of their
    quartiles, an open red circle at its error per run that failed to track, a red cross above the axis
    per run that diverged or failed."""
    runs: dict = {c: [] for c in spec.rows}
    for r in result.runs:
        runs.setdefault(r["controller"], []).append(r)
    values = [e for rs in runs.values() for r in rs for e in (r["error"], _missed(r))
              if e is not None and math.isfinite(e) and e > 0]
    lo, hi = (min(values), max(values)) if values else (1e-3, 1.0)
    top = hi * 3.0
    with figure_style():
        fig, axes = new_figure(height=3.2, width=max(6.4, 0.8 * len(runs) + 1.5))
        ax = axes[0, 0]
        rng = np.random.default_rng(0)  # horizontal jitter of the dots only
        for i, (c, rs) in enumerate(runs.items()):
            good = np.array([r["error"] for r in rs if math.isfinite(r["error"]) and r["error"] > 0])
            missed = np.array([m for m in map(_missed, rs) if m is not None])
            lost = sum(r["status"] in ("diverged", "failed") for r in rs)
            color = controller_color(c.split("@")[0])
            if good.size:
                ax.boxplot([good], positions=[i], widths=0.5, showfliers=False,
                           medianprops={"color": color}, boxprops={"color": "#444444"})
                ax.scatter(i + rng.uniform(-0.15, 0.15, good.size), good, s=10, color=color, alpha=0.8, zorder=3)
            if missed.size:
                ax.scatter(i + rng.uniform(-0.15, 0.15, missed.size), missed, s=22, facecolors="none",
                           edgecolors=DIVERGED_COLOR, linewidths=0.9, zorder=4)
            if lost:
                ax.scatter(i + np.linspace(-0.15, 0.15, lost) if lost > 1 else [i], [top] * lost, marker="x",
                           color=DIVERGED_COLOR, s=25, zorder=4)
        ax.set_yscale("log")
        ax.set_ylim(lo / 3.0, top * 2.0)
        ax.axhline(top, color=DIVERGED_COLOR, lw=0.5, ls=":")
        ax.text(len(runs) - 0.5, top, "x diverged / failed;  o failed to track", color=DIVERGED_COLOR, ha="right",
                va="bottom", fontsize=7)
        labels = [controller_label(c) if "@" not in c else f"{controller_label(c.split('@')[0])} ({c.split('@')[1]})"
                  for c in runs]
        ax.set_xticks(range(len(runs)), labels, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel("max-joint RMS |e|, last 10 s (rad)")
        ax.set_title(f"League on {spec.arm}: {len(spec.tasks)} tasks", fontsize=9)
        return save_figure(fig, path)


def write_league(spec, result, out) -> list[Path]:
    """Write league.csv, league.md and league.png into ``out``; returns their paths.

    Parameters
    ----------
    spec : LeagueSpec
        What the league ran.
    result : LeagueResult
        Its rows per controller and per run.
    out : str or Path
        The folder written into.

    Returns
    -------
    list of Path
        The files written, each atomically.
    """
    out = Path(out)
    files = [write_atomically(out / "league.csv", league_csv(result)),
             write_atomically(out / "league.md", league_markdown(spec, result))]
    files.append(league_figure(spec, result, out / "league.png"))
    return files
