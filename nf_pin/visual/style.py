"""The one figure style of nf-pin, and the one way its visual outputs are written.

Every figure (the CLI's, the experiments', the tests') is drawn inside :func:`figure_style` on a
:func:`new_figure`, so fonts, sizes, resolution, controller colours and joint line styles are the
same everywhere:

- one colour per controller (:data:`CONTROLLER_COLORS`, Okabe-Ito colour-blind-safe palette),
  the desired trajectory in :data:`DESIRED_COLOR`;
- one line style per joint, as in the paper's Figs. 2-4: q1 solid, q2 dotted, then dashed,
  dash-dot and finer dash patterns (:func:`joint_linestyle`);
- figures are :class:`matplotlib.figure.Figure` objects rendered by the Agg canvas, never pyplot,
  so plotting works headless, in threads, and leaves the user's pyplot backend alone.

Outputs are written atomically (:func:`write_atomically`: a temporary file in the target
directory, then :func:`os.replace`), so a reader never sees half a PNG or half an HTML page, and
:func:`check_output_path` lets a command refuse an unwritable path before it simulates anything.
"""

from __future__ import annotations

import colorsys
import contextlib
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_hex, to_rgb
from matplotlib.figure import Figure

from nf_pin.atomic import check_output_path, write_atomically
from nf_pin.controllers.registry import CONTROLLERS

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

__all__ = [
    "CONTROLLER_COLORS", "DESIRED_COLOR", "DIVERGED_COLOR", "DPI", "FIGURE_WIDTH", "RC_PARAMS",
    "check_output_path", "controller_color", "controller_label", "figure_style", "joint_color",
    "joint_label", "joint_linestyle", "new_figure", "save_figure", "write_atomically",
]

#: Colour of each controller, by the name the CLI and the tables use (from the controller registry).
CONTROLLER_COLORS = {name: spec.color for name, spec in CONTROLLERS.items()}
#: Labels used in legends (the paper's and the literature's names; from the controller registry).
CONTROLLER_LABELS = {name: spec.label for name, spec in CONTROLLERS.items()}
#: The desired trajectory: reference lines in plots, ghost arm and tip path in animations.
DESIRED_COLOR = "#009E73"
#: Where a diverged run stopped.
DIVERGED_COLOR = "#C00000"
#: Colours for controllers not listed above, picked by a stable hash of the name.
_EXTRA_COLORS = ("#882255", "#117733", "#332288", "#999933", "#44AA99", "#AA4499", "#661100")

#: Joint line styles: the paper's q1 solid, q2 dotted, then further joints.
_JOINT_LINESTYLES = ("-", ":", "--", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (8, 2)), (0, (1, 3)),
                     (0, (3, 1, 3, 1, 1, 1)))

#: Resolution of saved PNGs, and the width of a one-column figure (inches).
DPI = 150
FIGURE_WIDTH = 6.4

RC_PARAMS: dict[RcKeyType, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 7.5,
    "legend.frameon": False,
    "figure.titlesize": 10.5,
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.05,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.35,
    "axes.linewidth": 0.7,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.1,
    "xtick.direction": "out",
    "ytick.direction": "out",
    "axes.formatter.limits": (-3, 4),
    "axes.formatter.use_mathtext": True,
    "mathtext.default": "regular",
    "path.simplify": True,
    "agg.path.chunksize": 10000,
}


@contextlib.contextmanager
def figure_style() -> Iterator[None]:
    """Context in which every nf-pin figure is built and saved (:data:`RC_PARAMS`).

    Matplotlib reads rcParams when artists are created and when a figure is drawn, so both the
    plotting and the saving happen inside this context.

    Yields
    ------
    None
        Inside the context the house rcParams are in force.
    """
    with matplotlib.rc_context(RC_PARAMS):
        yield


def new_figure(nrows: int = 1, ncols: int = 1, *, height: float = 3.0, width: float = FIGURE_WIDTH,
               sharex: bool = False, squeeze: bool = False):
    """A :class:`~matplotlib.figure.Figure` on the Agg canvas and its axes (call inside :func:`figure_style`).

    Parameters
    ----------
    nrows, ncols : int, default 1
        The grid of axes.
    height : float, default 3.0
        Figure height (inches).
    width : float, default FIGURE_WIDTH
        Figure width (inches).
    sharex : bool, default False
        Share the x axis between the axes.
    squeeze : bool, default False
        As :meth:`matplotlib.figure.Figure.subplots`: False gives a 2-D array of axes always.

    Returns
    -------
    fig : Figure
        The figure, with the constrained layout.
    axes : array of Axes or Axes
        Its axes.
    """
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=squeeze)
    return fig, axes


def controller_color(name: str) -> str:
    """Colour of controller ``name`` (a stable colour for names not in :data:`CONTROLLER_COLORS`).

    Parameters
    ----------
    name : str
        The controller's name.

    Returns
    -------
    str
        A Matplotlib colour.
    """
    name = str(name)
    if name in CONTROLLER_COLORS:
        return CONTROLLER_COLORS[name]
    return _EXTRA_COLORS[zlib.crc32(name.encode()) % len(_EXTRA_COLORS)]


def controller_label(name: str) -> str:
    """Legend label of controller ``name``.

    Parameters
    ----------
    name : str
        The controller's name.

    Returns
    -------
    str
        Its label of :data:`CONTROLLER_LABELS`, else the name itself (``controller`` when empty).
    """
    return CONTROLLER_LABELS.get(str(name), str(name) or "controller")


def joint_linestyle(j: int):
    """Line style of joint ``j`` (0-based): q1 solid, q2 dotted, q3 dashed, q4 dash-dot, ...

    Parameters
    ----------
    j : int
        The joint's index, from 0.

    Returns
    -------
    str or tuple
        A Matplotlib line style (the styles repeat past the last).
    """
    return _JOINT_LINESTYLES[int(j) % len(_JOINT_LINESTYLES)]


def joint_color(base: str, j: int, n: int) -> str:
    """Colour of joint ``j`` of ``n`` on a plot of one controller.

    Two joints (the paper's arm) share the controller's colour and differ by line style alone;
    with more joints, the colour's lightness also steps from dark (q1) to light (qn), so the
    joints stay apart once the line styles repeat.
    """
    if n <= 2:
        return to_hex(base)
    h, l, s = colorsys.rgb_to_hls(*to_rgb(base))
    lo, hi = max(0.12, l - 0.25), min(0.78, l + 0.3)
    lightness = lo + (hi - lo) * j / (n - 1)
    return to_hex(colorsys.hls_to_rgb(h, lightness, s))


def joint_label(j: int) -> str:
    """Axis/legend label of joint ``j`` (0-based): ``q1``, ``q2``, ..."""
    return f"$q_{{{j + 1}}}$"


def save_figure(fig: Figure, path) -> Path:
    """Save ``fig`` as a PNG at ``path``, atomically, with the house resolution.

    Parameters
    ----------
    fig : Figure
        The figure.
    path : str or Path
        The PNG file to write.

    Returns
    -------
    Path
        The path written.
    """
    def _write(fh) -> None:
        with figure_style():
            fig.savefig(fh, format="png", dpi=DPI)

    return write_atomically(path, _write)
