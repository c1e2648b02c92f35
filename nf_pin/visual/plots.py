"""Figures of simulation runs: the paper's tracking-error panels, comparisons, torques.

Every function takes :class:`~nf_pin.simulation.simulator.SimulationResult` objects and either
writes a PNG (atomically, see :func:`~nf_pin.visual.style.write_atomically`) and returns its
path, or, with ``path=None``, returns the :class:`~matplotlib.figure.Figure`. All use the one
figure style of :mod:`nf_pin.visual.style`.

Long runs (50 s at 1 ms is 50,001 samples per joint) are thinned for drawing by
:func:`envelope_indices`: each line keeps at most ``max_points`` samples, chosen as the minimum
and the maximum of consecutive buckets, so peaks (the max |error|, a torque spike) survive
exactly. A diverged run (shorter than planned) is drawn up to where it stopped, and the stop is
marked. In the torque figure, diverged runs get their own column and scale, and the bounded runs
share a scale set by their torques after the first second (the t = 0 spike of the initial error
is clipped and its peak written on the panel). ``onset`` marks a disturbance's start (Fig. 3's
t = 3 s) on every panel. Legends sit outside the axes, below the panels.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from nf_pin.exceptions import InvalidInputError

if TYPE_CHECKING:
    from nf_pin.simulation import SimulationResult
from nf_pin.visual.style import (
    DIVERGED_COLOR,
    FIGURE_WIDTH,
    check_output_path,
    controller_color,
    controller_label,
    figure_style,
    joint_color,
    joint_label,
    joint_linestyle,
    new_figure,
    save_figure,
)

__all__ = ["MAX_POINTS", "SPIKE_WINDOW", "envelope_indices", "plot_comparison", "plot_torques", "plot_tracking_error"]

#: Default most samples drawn per line.
MAX_POINTS = 5000
#: Floor of the error norm on log axes (an exact zero has no logarithm).
_LOG_FLOOR = 1e-12
#: Seconds at the start of a run whose torques (the spike of the initial error) do not set the
#: torque figure's scale.
SPIKE_WINDOW = 1.0


def envelope_indices(y, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of the samples of ``y`` to draw: a min/max envelope of at most ``max_points``.

    ``y`` is cut into ``max_points // 2`` buckets of consecutive samples; from each bucket the
    index of its minimum and of its maximum are kept (in time order), plus the first and last
    sample. The drawn line therefore reaches every local extreme the full series reaches at the
    plot's resolution, and ``max(y)``, ``min(y)`` (hence ``max |y|``) are kept exactly.

    Parameters
    ----------
    y : (T,) array
    max_points : int
        At least 4.

    Returns
    -------
    (K,) int array, sorted, unique, K <= max_points + 2.
    """
    y = np.asarray(y, dtype=float)
    if y.ndim != 1:
        raise InvalidInputError(f"envelope_indices needs a 1-D series, got shape {y.shape}")
    max_points = int(max_points)
    if max_points < 4:
        raise InvalidInputError(f"max_points must be >= 4, got {max_points}")
    n = y.size
    if n <= max_points:
        return np.arange(n)
    buckets = max_points // 2
    size = -(-n // buckets)  # ceil
    pad = buckets * size - n
    # Pad with the last value: it can only tie with a sample that is already in the last bucket.
    padded = np.concatenate([y, np.full(pad, y[-1])]).reshape(buckets, size)
    bad = ~np.isfinite(padded)  # non-finite samples are never picked as extremes
    i_min = np.where(bad, np.inf, padded).argmin(axis=1)
    i_max = np.where(bad, -np.inf, padded).argmax(axis=1)
    offset = np.arange(buckets) * size
    idx = np.concatenate([[0, n - 1], np.minimum(i_min + offset, n - 1), np.minimum(i_max + offset, n - 1)])
    return np.unique(idx)


# --------------------------------------------------------------------------------------- inputs
#: What may tell two runs of one controller apart, for default labels: (attribute, how it reads).
_DIFFERENCES = (("scenario", "{}"), ("arm", "arm {}"), ("dt", "dt {:g} s"), ("duration", "{:g} s"),
                ("noise", "noise {:g}"), ("torque_limit", "torque limit {}"), ("neurons", "{} neurons"),
                ("control_period", "Ts {}"))


def _setting(r, attr):
    value = getattr(r, attr, None)
    if isinstance(value, np.ndarray):
        return ",".join(f"{v:g}" for v in value.ravel())
    return value


def _default_labels(out) -> list[str]:
    """The controllers' labels, with what differs between runs of the same controller (scenario, arm,
    dt, duration, noise, torque limit, neurons), and ``#k`` when nothing recorded does."""
    names = [getattr(r, "controller", "") for _, r in out]
    labels = []
    for (_, r), name in zip(out, names):
        label = controller_label(name)
        same = [q for (_, q), other in zip(out, names) if other == name]
        if len(same) > 1:
            extra = [fmt.format(_setting(r, attr)) for attr, fmt in _DIFFERENCES
                     if len({str(_setting(q, attr)) for q in same}) > 1 and _setting(r, attr) is not None]
            if extra:
                label = f"{label}, {', '.join(extra)}"
        labels.append(label)
    base = list(labels)
    for i, label in enumerate(base):  # still the same: number them
        if base.count(label) > 1:
            labels[i] = f"{label} #{base[:i + 1].count(label)}"
    return labels


def _as_runs(results, label=None) -> list[tuple[str, SimulationResult]]:
    """(label, result) pairs from one result, a sequence of results, or a mapping label -> result.

    ``label``: one string per run (or one string for one run) overriding the default labels
    (:func:`_default_labels`) and a mapping's keys."""
    pairs: list[tuple[str | None, Any]]  # results are duck-typed: checked for SimulationResult's fields below
    if isinstance(results, Mapping):
        pairs = [(str(k), v) for k, v in results.items()]
    elif isinstance(results, Sequence) and not isinstance(results, (str, bytes)):
        pairs = [(None, r) for r in results]
    else:
        pairs = [(None, results)]
    if not pairs:
        raise InvalidInputError("no simulation result to plot")
    out = []
    for own, r in pairs:
        for attr in ("t", "q", "q_desired", "tau"):
            if not hasattr(r, attr):
                raise InvalidInputError(f"expected SimulationResult objects, got {type(r).__name__}")
        if np.asarray(r.t).size == 0:
            raise InvalidInputError(f"run '{own or getattr(r, 'controller', '')}' has no samples to plot")
        out.append((own, r))
    given = [label] if isinstance(label, str) else None if label is None else [str(x) for x in label]
    if given is not None and len(given) != len(out):
        raise InvalidInputError(f"label= needs one label per run ({len(out)}), got {len(given)}")
    defaults = _default_labels(out)
    return [(given[i] if given is not None else own if own is not None else defaults[i], r)
            for i, (own, r) in enumerate(out)]


def _stop_time(result) -> float | None:
    """Time at which a diverged run stopped (its last sample), else None."""
    return float(result.t[-1]) if getattr(result, "diverged", False) else None


def _mark_stop(ax, t_stop: float, *, label: bool = True) -> None:
    ax.axvline(t_stop, color=DIVERGED_COLOR, lw=0.9, ls=(0, (4, 2)), zorder=3)
    if label:
        lo, hi = ax.get_xlim()
        left = t_stop < lo + 0.5 * (hi - lo)  # text on the side with room
        ax.annotate(f"diverged, stopped\nat t = {t_stop:.3g} s", xy=(t_stop, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(4 if left else -4, -4), textcoords="offset points", ha="left" if left else "right",
                    va="top", color=DIVERGED_COLOR, fontsize=7.5)


def _mark_onset(ax, onset: float | None, *, label: bool = True) -> None:
    """A vertical line at the disturbance onset (Fig. 3's t = 3 s), labelled at the top of the axes."""
    if onset is None:
        return
    lo, hi = ax.get_xlim()
    if not lo <= onset <= hi:
        return
    ax.axvline(onset, color="0.35", lw=0.8, ls=(0, (1, 2)), zorder=2)
    if label:
        ax.annotate(f"disturbance on\nt = {onset:g} s", xy=(onset, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(3, -3), textcoords="offset points", ha="left", va="top", color="0.3", fontsize=7)


def _onset(value) -> float | None:
    if value is None:
        return None
    onset = float(value)
    if not np.isfinite(onset):
        raise InvalidInputError(f"onset must be a finite time in seconds, got {value}")
    return onset


def _line(ax, x, y, **kw):
    """``ax.plot`` that still shows a series of one sample (as a dot)."""
    if len(x) == 1:
        kw.setdefault("marker", "o")
        kw.setdefault("ms", 3)
    return ax.plot(x, y, **kw)


def _check_path(path) -> None:
    """Refuse a path that cannot be written before any drawing (PNG files only)."""
    if path is not None:
        check_output_path(path, suffix=".png")


def _error(result) -> np.ndarray:
    return np.asarray(result.q, dtype=float) - np.asarray(result.q_desired, dtype=float)


def _finish(fig, path):
    if path is None:
        return fig
    return save_figure(fig, path)


def _run_title(result) -> str:
    parts = [controller_label(result.controller)]
    if result.scenario:
        parts.append(f"scenario {result.scenario}")
    if result.arm:
        parts.append(f"arm {result.arm}")
    return ", ".join(parts)


def _where(runs) -> str:
    """``": scenario fig2, arm two_link"`` for what the runs share, else ``""``."""
    parts = []
    for attr, name in (("scenario", "scenario"), ("arm", "arm")):
        values = {getattr(r, attr, "") for _, r in runs}
        if len(values) == 1 and (value := values.pop()):
            parts.append(f"{name} {value}")
    return (": " + ", ".join(parts)) if parts else ""


# --------------------------------------------------------------------------------------- figures
def plot_tracking_error(result, path=None, *, title: str | None = None, window: float = 10.0,
                        max_points: int = MAX_POINTS, unit: str = "rad", onset: float | None = None,
                        label: str | None = None):
    r"""The paper's Figs. 2-4: tracking error of every joint, first and last ``window`` seconds.

    Panel (a) shows :math:`e_j(t) = q_j(t) - q_{d,j}(t)` for :math:`t \le` ``window``, panel (b)
    the last ``window`` seconds of the run; q1 solid, q2 dotted (further joints dashed,
    dash-dot, ...). A run not longer than ``window`` gets one panel. A diverged run's panel (b)
    ends where it stopped, marked in red.

    Parameters
    ----------
    result : SimulationResult
    path : str or Path, optional
        PNG to write; ``None`` returns the figure instead.
    title : str, optional
        Figure title (default: controller, scenario and arm).
    window : float
        Seconds per panel (10 s in the paper).
    max_points : int
        Most samples drawn per line (see :func:`envelope_indices`).
    unit : str
        Unit of the joint coordinates, for the axis label.
    onset : float, optional
        Time (s) a disturbance starts (Fig. 3: 3 s), marked on the panels that contain it.
    label : str, optional
        The run's label in the title (default: controller, scenario and arm).

    Returns
    -------
    pathlib.Path or matplotlib.figure.Figure
        The PNG written, or the figure when ``path`` is None.
    """
    [(run_label, result)] = _as_runs([result], label)
    onset = _onset(onset)
    _check_path(path)
    window = float(window)
    if not np.isfinite(window) or window <= 0:
        raise InvalidInputError(f"window must be a positive number of seconds, got {window}")
    t = np.asarray(result.t, dtype=float)
    e = _error(result)
    n = e.shape[1]
    t0, t_end = float(t[0]), float(t[-1])
    t_stop = _stop_time(result)
    base = controller_color(getattr(result, "controller", ""))
    if t_end - t0 > window:
        panels = [(f"(a) first {window:g} s", t0, t0 + window),
                  (f"(b) last {window:g} s" + (" before the run diverged" if t_stop is not None else ""),
                   t_end - window, t_end)]
    else:
        panels = [(f"(a) whole run, {t_end - t0:.3g} s", t0, t_end)]
    with figure_style():
        fig, axes = new_figure(len(panels), 1, height=2.3 * len(panels) + 0.5)
        for ax, (label, lo, hi) in zip(axes[:, 0], panels):
            sel = np.flatnonzero((t >= lo) & (t <= hi))
            for j in range(n):
                keep = sel[envelope_indices(e[sel, j], max_points)]
                style = joint_linestyle(j)
                _line(ax, t[keep], e[keep, j], ls=style, color=joint_color(base, j, n),
                      lw=1.3 if style == ":" else 1.0, label=_joint_legend(j, style))
            ax.axhline(0.0, color="0.3", lw=0.5)
            ax.set_xlim(lo, hi if hi > lo else lo + 1e-3)
            ax.set_title(label, loc="left")
            ax.set_ylabel(f"$e = q - q_d$ ({unit})")
            if t_stop is not None and lo <= t_stop <= hi:
                _mark_stop(ax, t_stop)
            _mark_onset(ax, onset)
        axes[-1, 0].set_xlabel("time t (s)")
        fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=min(n, 4))
        fig.suptitle(title if title is not None else
                     f"Tracking error: {_run_title(result) if label is None else run_label}", parse_math=False)
    return _finish(fig, path)


def _joint_legend(j: int, style) -> str:
    """``q1 (solid)``, ``q2 (dotted)``, ... as in the paper's captions; the name alone past q4."""
    names = {"-": "solid", ":": "dotted", "--": "dashed", "-.": "dash-dot"}
    return f"{joint_label(j)} ({names[style]})" if isinstance(style, str) and style in names else joint_label(j)


def plot_comparison(results, path=None, *, title: str | None = None, max_points: int = MAX_POINTS,
                    onset: float | None = None, label=None):
    r"""Error norm :math:`\lVert q(t) - q_d(t) \rVert_2` over time, log scale, one line per run.

    Parameters
    ----------
    results : SimulationResult, sequence of them, or mapping label -> SimulationResult
        Runs to compare (labels default to the controllers' names, with what differs between runs of
        one controller: scenario, arm, dt, duration, noise, torque limit, neurons).
    path : str or Path, optional
        PNG to write; ``None`` returns the figure.
    title : str, optional
    max_points : int
        Most samples drawn per line.
    onset : float, optional
        Time (s) a disturbance starts (Fig. 3: 3 s), marked.
    label : str or sequence of str, optional
        The runs' legend labels, one per run (default: see ``results``).

    Returns
    -------
    Path or Figure
    """
    runs = _as_runs(results, label)
    _check_path(path)
    onset = _onset(onset)
    with figure_style():
        fig, axes = new_figure(1, 1, height=3.2 + 0.18 * ((len(runs) + 2) // 3))
        ax = axes[0, 0]
        for label, r in runs:
            t = np.asarray(r.t, dtype=float)
            norm = np.linalg.norm(_error(r), axis=1)
            keep = envelope_indices(norm, max_points)
            shown = np.maximum(norm[keep], _LOG_FLOOR)
            color = controller_color(r.controller)
            t_stop = _stop_time(r)
            if t_stop is not None:
                label = f"{label} (diverged at t = {t_stop:.3g} s)"
            _line(ax, t[keep], shown, color=color, label=label)
            if t_stop is not None:
                ax.plot([t_stop], [shown[-1]], marker="x", ms=7, mew=1.6, color=DIVERGED_COLOR, zorder=4)
                _mark_stop(ax, t_stop, label=False)
        ax.set_yscale("log")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(r"$\Vert q - q_d \Vert_2$")
        _mark_onset(ax, onset)
        fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=min(len(runs), 3))
        if title is None:
            title = "Tracking error norm" + _where(runs)
        ax.set_title(title, loc="left", parse_math=False)  # names shown as written ($, backslashes)
    return _finish(fig, path)


def plot_torques(results_or_result, path=None, *, title: str | None = None, max_points: int = MAX_POINTS,
                 unit: str = "N m", onset: float | None = None, spike_window: float = SPIKE_WINDOW, label=None):
    r"""Control torque :math:`u_j(t)` of every joint, one panel per joint, one line per run.

    The runs that stayed bounded share one scale per joint, set by their torques after the first
    ``spike_window`` seconds: the spike of the initial error at t = 0 (the same in every scenario,
    up to ten times the steady torques) is clipped, and its peak is written on the panel. Diverged
    runs (torques up to 1e5 N m before they stop) are drawn apart, in a right-hand column with its
    own scale, so that they do not flatten the others.

    Parameters
    ----------
    results_or_result : SimulationResult, sequence of them, or mapping label -> SimulationResult
        All runs must be on arms with the same number of joints.
    path : str or Path, optional
        PNG to write; ``None`` returns the figure.
    title : str, optional
    max_points : int
        Most samples drawn per line.
    unit : str
        Unit of the joint efforts, for the axis labels.
    onset : float, optional
        Time (s) a disturbance starts (Fig. 3: 3 s), marked.
    spike_window : float
        Seconds at the start whose torques do not set the bounded runs' scale (1 s).
    label : str or sequence of str, optional
        The runs' legend labels, one per run (default: the controllers' labels, with what differs
        between runs of one controller).

    Returns
    -------
    Path or Figure
    """
    runs = _as_runs(results_or_result, label)
    _check_path(path)
    onset = _onset(onset)
    spike_window = float(spike_window)
    if not np.isfinite(spike_window) or spike_window < 0:
        raise InvalidInputError(f"spike_window must be a number of seconds >= 0, got {spike_window}")
    sizes = {np.asarray(r.tau).shape[1] for _, r in runs}
    if len(sizes) != 1:
        raise InvalidInputError(f"runs have different numbers of joints {sorted(sizes)}: plot them separately")
    n = sizes.pop()
    bounded = [(label, r) for label, r in runs if _stop_time(r) is None]
    diverged = [(label, r) for label, r in runs if _stop_time(r) is not None]
    groups = [g for g in (bounded, diverged) if g]
    with figure_style():
        fig, axes = new_figure(n, len(groups), height=0.6 + 1.45 * n, width=FIGURE_WIDTH, sharex=False)
        for col, group in enumerate(groups):
            apart = group is diverged and len(groups) == 2
            for label, r in group:
                t = np.asarray(r.t, dtype=float)
                tau = np.asarray(r.tau, dtype=float)
                color = controller_color(r.controller)
                t_stop = _stop_time(r)
                for j in range(n):
                    ax = axes[j, col]
                    keep = envelope_indices(tau[:, j], max_points)
                    _line(ax, t[keep], tau[keep, j], color=color, lw=0.9,
                          label=label + (f" (diverged at t = {t_stop:.3g} s)" if t_stop is not None else ""))
                    if t_stop is not None:
                        ax.plot([t_stop], [tau[-1, j]], marker="x", ms=6, mew=1.4, color=DIVERGED_COLOR)
                        _mark_stop(ax, t_stop, label=False)
            for j in range(n):
                ax = axes[j, col]
                t_end = max(float(np.asarray(r.t)[-1]) for _, r in runs)
                ax.set_xlim(0.0, t_end if t_end > 0 else 1e-3)
                if group is bounded:
                    _torque_scale(ax, group, j, spike_window, unit)
                _mark_onset(ax, onset, label=j == 0 and col == 0)
                if j == 0 and len(groups) == 2:
                    ax.set_title("diverged runs (own scale)" if apart else "bounded runs", loc="left", fontsize=8)
            axes[-1, col].set_xlabel("time t (s)")
        for j in range(n):
            axes[j, 0].set_ylabel(f"$u_{{{j + 1}}}$ ({unit})")
        handles, labels = [], []
        for col in range(len(groups)):
            h, lab = axes[0, col].get_legend_handles_labels()
            handles += h
            labels += lab
        fig.legend(handles, labels, loc="outside lower center", ncol=min(len(runs), 3))
        if title is None:
            title = "Control torques" + (f": {_run_title(runs[0][1])}" if len(runs) == 1 else _where(runs))
        fig.suptitle(title, parse_math=False)
    return _finish(fig, path)


def _torque_scale(ax, group, j: int, spike_window: float, unit: str) -> None:
    """The bounded runs' scale of joint ``j``: their torques after ``spike_window`` s, padded; the
    clipped start (t < spike_window) is written on the panel with its peak."""
    late, early = [], []
    for _, r in group:
        t = np.asarray(r.t, dtype=float)
        tau = np.asarray(r.tau, dtype=float)[:, j]
        after = t >= spike_window
        if after.sum() < max(2, 0.2 * t.size):  # a run of little more than the spike: it sets its own scale
            after = np.ones_like(after)
        late.append(tau[after])
        early.append(tau[~after])
    y = np.concatenate(late)
    y = y[np.isfinite(y)]
    if not y.size:
        return
    lo, hi = float(y.min()), float(y.max())
    pad = 0.08 * (hi - lo) if hi > lo else max(1.0, abs(hi)) * 0.1
    lo, hi = lo - pad, hi + pad
    ax.set_ylim(lo, hi)
    spikes = np.concatenate(early) if early else np.zeros(0)
    spikes = spikes[np.isfinite(spikes)]
    off = spikes[(spikes > hi) | (spikes < lo)]
    if off.size:
        peak = float(off[np.argmax(np.abs(off))])
        ax.annotate(f"t < {spike_window:g} s: off scale, up to {peak:.4g} {unit}", xy=(1.0, 0.0),
                    xycoords="axes fraction", xytext=(-3, 3), textcoords="offset points", ha="right", va="bottom",
                    color="0.3", fontsize=7)
