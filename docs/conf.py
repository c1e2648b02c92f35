"""Sphinx configuration of the nf-pin documentation site.

Build (offline, warnings as errors): ``sphinx-build -W -b html docs docs/_build/html``.
The API pages are generated from the packages' ``__all__``, the CLI reference from
``nf_pin.cli.main.build_parser``, the sweep-spec and task-file schemas from the code that reads
them (``docs/_ext/nfpin_docs.py``); the gallery scripts in ``examples/`` and the quickstart
notebook are executed at every build.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))

os.environ.setdefault("MPLBACKEND", "Agg")  # figures to files, no display

import sphinx.ext.autosummary  # noqa: E402
import sphinx_gallery.gen_gallery  # noqa: E402

import nf_pin  # noqa: E402

project = "nf-pin"
author = "the nf-pin developers"
copyright = "the nf-pin developers, BSD-3-Clause"  # noqa: A001
release = version = nf_pin.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",  # the Markdown pages (myst-parser) and the quickstart notebook, executed
    "sphinx_gallery.gen_gallery",
    "nfpin_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
templates_path = ["_templates"]
# Not documentation: the build output, the notebook's execution by-products, sphinx-gallery's
# intermediate files.
exclude_patterns = [
    "_build", "**.ipynb_checkpoints", "jupyter_execute", "auto_examples/*.ipynb", "auto_examples/*.py",
    "auto_examples/*.zip", "auto_examples/*.json", "auto_examples/*.md5", "auto_examples/*.codeobj.json",
    "sg_execution_times.rst",
]

# -- cross-references: a broken one fails the build (-W) -------------------------------------------
nitpicky = True
# Third-party types named in signatures and docstrings: no inventory is fetched (the build is
# offline), so these cannot resolve; every nf_pin name must.
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|npt|pinocchio|pin|pandas|pd|dask|distributed|matplotlib|mpl|pathlib|os|typing"
               r"|collections|argparse|pytest|_pytest|scipy|pyarrow|concurrent|multiprocessing|io|enum|dataclasses"
               r"|numba|meshcat|yourdfpy|types|abc)(\..*)?"),
    (r"py:.*", r"(Path|ndarray|ArrayLike|NDArray|Figure|Axes|Any|Callable|Iterable|Iterator|Sequence|Mapping"
               r"|Literal|NoReturn|Self|Generator|Hashable|PathLike|TextIO|IO|Client|Future|Executor|Namespace"
               r"|ArgumentParser|Enum|Generic|TypeVar|ClassVar|Protocol)"),
    (r"py:class", r"(optional|default.*|callable|array[-_]like|array|arrays|scalar|sequence|iterable|mapping"
                  r"|dict|list|tuple|set|str|int|float|bool|None|bytes|object|complex|file|path|type)"),
]

# Markdown links to files of the repository outside docs/ (``nf_pin/simulation/plant.py``, as the
# CHANGELOG and the pages write them so that they work on GitHub) are not documents of the site:
# accepted when the file exists, a broken reference when it does not.
_REPO_FILES = [p.relative_to(ROOT).as_posix() for top in ("nf_pin", "experiments", "benchmarks", "examples",
                                                          "tests", "urdf", ".ci")
               for p in (ROOT / top).rglob("*") if p.is_file() and "__pycache__" not in p.parts]
nitpick_ignore = [("myst", prefix + f) for f in _REPO_FILES + [t for t in ("nf_pin", "experiments", "benchmarks",
                                                                        "examples", "tests", "urdf")]
                  for prefix in ("", "../", "/")]

# -- autodoc / autosummary / numpydoc ------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "inherited-members": False, "show-inheritance": False}
autodoc_typehints = "none"  # types are written in the numpydoc sections
autodoc_member_order = "bysource"
numpydoc_show_class_members = False  # the class template lists the methods (autosummary)
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False  # no inventories offline: types as text
numpydoc_validation_checks: set[str] = set()  # validated by tests/test_docstrings.py

# The one-line summaries of the API tables end at the first full stop, not at the abbreviations the
# docstrings cite the paper with ("Eq. (3)", "Sec. 2.4", "Fig. 4", "e.g. ...").
sphinx.ext.autosummary.periods_re = re.compile(
    r"(?<!\bEq)(?<!\bEqs)(?<!\bSec)(?<!\bSecs)(?<!\bFig)(?<!\bFigs)(?<!\bRef)(?<!\be\.g)(?<!\bi\.e)(?<!\bvs)"
    r"\.(?:\s+)")

# -- Markdown (myst) and the notebook (myst-nb) ---------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = "force"  # the quickstart is run at every build
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# -- the gallery: examples/*.py run at build ----------------------------------------------------------
_ignored = r"(__init__|conftest|test_.*)\.py$"
sphinx_gallery_conf = {
    "examples_dirs": "../examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r".*\.py$",  # every script runs
    "ignore_pattern": _ignored,  # examples/urdf-repo's test files are not gallery items
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "capture_repr": ("_repr_html_", "__repr__"),
    "matplotlib_animations": False,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "image_scrapers": ("matplotlib", "nfpin_scraper.nf_pin_figures"),
    "reset_modules": ("matplotlib",),
    "min_reported_time": 1,
    "write_computation_times": False,
}

# examples/urdf-repo is an example repository (docs/check_your_robot.md), not a gallery section,
# though its README.md looks like a section header to sphinx-gallery: leave it out.
_get_subsections = sphinx_gallery.gen_gallery.get_subsections
sphinx_gallery.gen_gallery.get_subsections = lambda *a, **k: [
    s for s in _get_subsections(*a, **k) if s != "urdf-repo"]

# -- HTML -------------------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"nf-pin {release}"
html_static_path = ["img"]
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "navbar_align": "left",
    "header_links_before_dropdown": 7,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_show_sourcelink = False
