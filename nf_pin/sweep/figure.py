r"""The summary figure of a sweep: last-10 s RMS tracking error over the two main parameters.

One heat map per controller (NF controllers first, the baselines beside them), on a shared
colour scale. The value of a cell is ``rms_last10_norm``, the norm over the joints of the
per-joint RMS errors of the last 10 s,

.. math:: \|e\|_{\mathrm{RMS}} = \Big(\sum_j \mathrm{RMS}(q_j - q_{d,j})^2\Big)^{1/2}
          = \Big(\tfrac{1}{T}\int_{t_f - 10}^{t_f} \|q - q_d\|^2\, dt\Big)^{1/2},

and, when other parameters are swept too, the worst (largest) value over them. Diverged cells
are grey with "div", failed ones are marked "fail", points not run yet are left blank. An axis
parameter a controller does not use (``K`` for computed torque) is collapsed to one cell. A
random-mode sweep is drawn as a scatter plot coloured the same way (a per-joint value at its
mean over the joints).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.colors import LogNorm, Normalize

from nf_pin.controllers.registry import MODEL_CONTROLLERS
from nf_pin.sweep.spec import CONTROLLER_PARAMETERS, PLANT_PARAMETERS, SweepSpec
from nf_pin.visual.style import controller_label, figure_style, new_figure, save_figure

__all__ = ["summary_figure"]

_LABELS = {"payload": "payload (kg)", "disturbance": "disturbance (N m)", "onset": "onset (s)",
           "K": "K", "r": "r", "r0": "$r_0$", "rate_scale": "learning-rate scale", "sigma": r"$\sigma$",
           "identification_seed": "identification seed"}


def _key(v, n: int):
    """A value as the table stores it: per-joint columns hold n entries, a scalar repeated."""
    if isinstance(v, (list, tuple)):
        return tuple(float(a) for a in v)
    return v if n == 0 else (float(v),) * n


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"
    return f"{v:g}" if isinstance(v, float) else str(v)


def summary_figure(spec: SweepSpec, table, path: Path) -> Path:
    """Write the summary heat map of a results table (PNG, atomically, house style).

    Parameters
    ----------
    spec : SweepSpec
        The sweep (its ``figure_axes`` and controllers).
    table : pyarrow.Table
        The results table (:meth:`~nf_pin.sweep.ResultStore.consolidate`).
    path : Path
        The PNG file to write.

    Returns
    -------
    Path
        The path written.
    """
    rows = table.to_pylist()
    x, y = spec.figure_axes()
    ctrls = sorted(spec.controllers, key=lambda c: (c not in MODEL_CONTROLLERS, spec.controllers.index(c)))
    ctrls = [c for c in ctrls if any(r["controller"] == c for r in rows)]
    good = [r["rms_last10_norm"] for r in rows if r["status"] == "ok" and r["rms_last10_norm"] is not None
            and math.isfinite(r["rms_last10_norm"])]
    vmin, vmax = (min(good), max(good)) if good else (0.0, 1.0)
    norm: Normalize
    if good and vmin > 0 and vmax / vmin > 20:
        norm = LogNorm(vmin, vmax)
    else:
        norm = Normalize(vmin, vmax if vmax > vmin else vmin + 1e-9)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="#dddddd")

    with figure_style():
        fig, axes = new_figure(1, len(ctrls), width=3.2 * len(ctrls) + 1.0, height=3.0)
        image = None
        for ax, ctrl in zip(axes[0], ctrls):
            mine = [r for r in rows if r["controller"] == ctrl]
            cx, cy = (a if a is not None and _uses(ctrl, a) else None for a in (x, y))
            if spec.mode == "random" and cx is not None:
                image = _scatter(ax, mine, cx, cy, cmap, norm)
            else:
                image = _heatmap(ax, spec, mine, cx, cy, cmap, norm)
            ax.set_title(controller_label(ctrl))
            ax.set_xlabel(_axis_label(x, cx, ctrl))
            ax.set_ylabel(_axis_label(y, cy, ctrl))
        if image is not None:
            fig.colorbar(image, ax=list(axes[0]), label=r"last-10 s RMS of $\|q - q_d\|$ (rad)")
        others = [k for k in spec.swept_parameters() if k not in (x, y)]
        title = f"{spec.name or 'sweep'}: {spec.arm}, {spec.scenario} base, {spec.duration:g} s"
        if others and spec.mode == "grid":
            title += f" (worst over {', '.join(others)})"
        fig.suptitle(title, parse_math=False)  # a spec's or arm's name as written ($, backslashes)
    return save_figure(fig, path)


def _uses(ctrl: str, name: str) -> bool:
    return name in PLANT_PARAMETERS or name in CONTROLLER_PARAMETERS[ctrl]


def _axis_label(name, used, ctrl) -> str:
    if name is None:
        return ""
    label = _LABELS.get(name, name)
    return label if used else f"{label}: not used by {ctrl}"


def _heatmap(ax, spec, rows, x, y, cmap, norm):
    xs = list(spec.parameters[x].values) if x else [None]
    ys = list(spec.parameters[y].values) if y else [None]
    vec = spec.vector_parameters()
    nx, ny = (spec.n if a in vec else 0 for a in (x, y))
    xkeys, ykeys = [_key(v, nx) for v in xs], [_key(v, ny) for v in ys]
    value = np.full((len(ys), len(xs)), np.nan)
    state = np.full((len(ys), len(xs)), "", dtype=object)
    for r in rows:
        try:
            i = ykeys.index(_key(r.get(y), ny)) if y else 0
            j = xkeys.index(_key(r.get(x), nx)) if x else 0
        except ValueError:
            continue
        if r["status"] == "ok" and r["rms_last10_norm"] is not None:
            if state[i, j] == "" or state[i, j] == "ok":
                value[i, j] = np.nanmax([value[i, j], r["rms_last10_norm"]])
                state[i, j] = "ok"
        elif r["status"] == "diverged":
            value[i, j], state[i, j] = np.nan, "div"
        elif state[i, j] != "div":
            value[i, j], state[i, j] = np.nan, "fail"
    ax.grid(False)
    masked = np.ma.masked_invalid(value)
    image = ax.imshow(masked, origin="lower", aspect="auto", cmap=cmap, norm=norm, interpolation="nearest")
    if len(xs) * len(ys) <= 225:
        for i in range(len(ys)):
            for j in range(len(xs)):
                if state[i, j] == "ok":
                    text = f"{value[i, j]:.2g}"
                    color = "white" if norm(value[i, j]) < 0.5 else "black"
                else:
                    text, color = {"div": "div", "fail": "fail"}.get(state[i, j], ""), "black"
                ax.text(j, i, text, ha="center", va="center", fontsize="x-small", color=color)
    ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs], fontsize="small")
    ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys], fontsize="small")
    return image


def _scatter(ax, rows, x, y, cmap, norm):
    def scalar(v):  # a per-joint value is placed at its mean over the joints
        return float(np.mean(v)) if isinstance(v, list) else (np.nan if v is None else float(v))

    ok = [r for r in rows if r["status"] == "ok" and r["rms_last10_norm"] is not None]
    bad = [r for r in rows if r["status"] != "ok"]
    image = ax.scatter([scalar(r.get(x)) for r in ok], [scalar(r.get(y)) if y else 0.0 for r in ok],
                       c=[r["rms_last10_norm"] for r in ok], cmap=cmap, norm=norm, s=36, edgecolors="none")
    if bad:
        ax.scatter([scalar(r.get(x)) for r in bad], [scalar(r.get(y)) if y else 0.0 for r in bad],
                   marker="x", color="red", s=36, label="diverged / failed")
        ax.legend(fontsize="x-small", loc="best")
    return image
