"""A sphinx-gallery image scraper for the matplotlib Figures nf-pin returns.

nf-pin's plotting functions build :class:`matplotlib.figure.Figure` objects on the Agg canvas,
not through pyplot, so sphinx-gallery's own matplotlib scraper does not see them. This one saves,
after each code block, every Figure bound to a name of the example that it has not saved yet
(in nf-pin's figure style), and shows them below the block.
"""

from __future__ import annotations

from matplotlib.figure import Figure
from sphinx_gallery.scrapers import figure_rst

from nf_pin.visual import figure_style

_SAVED: dict[str, set[int]] = {}


def _figures(value) -> list[Figure]:
    if isinstance(value, Figure):
        return [value]
    if isinstance(value, (list, tuple)):
        return [v for v in value if isinstance(v, Figure)]
    if isinstance(value, dict):
        return [v for v in value.values() if isinstance(v, Figure)]
    return []


def nf_pin_figures(block, block_vars, gallery_conf) -> str:
    """Save the example's new Figures as PNGs; return the reST that shows them."""
    saved = _SAVED.setdefault(str(block_vars["src_file"]), set())
    paths = []
    for name, value in list(block_vars["example_globals"].items()):
        if name.startswith("_"):
            continue
        for fig in _figures(value):
            if id(fig) in saved:
                continue
            saved.add(id(fig))
            path = next(block_vars["image_path_iterator"])
            with figure_style():
                fig.savefig(path)
            paths.append(path)
    return figure_rst(paths, gallery_conf["src_dir"])
