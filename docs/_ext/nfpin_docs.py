"""Sphinx extension of the nf-pin site: pages generated from the code, so they cannot drift from it.

- ``builder-inited``: one API page per package (``docs/api/<package>.rst``) listing the package's
  ``__all__`` with autosummary, each object on the page of the first package (in layer order)
  that exports it; the quickstart notebook copied from ``examples/`` into ``docs/tutorials/``.
- ``optional-toctree``: a toctree whose entries that do not exist (yet) are left out, for the pages
  other branches add (``tasks``, ``league``, ``tuning``, ``your_task``, ...).
- ``sweep-spec-schema``: the keys of a sweep spec and the sweepable parameters, read from the
  dataclasses and :class:`~nf_pin.sweep.schema.Rule` metadata that ``nf_pin.sweep.spec`` checks a
  file with, and from :data:`~nf_pin.sweep.parameters.PARAMETER_TABLE`.
- ``task-file-schema``: the keys of each table of a task file, read from the dataclasses and
  :class:`~nf_pin.tasks.task.Key` metadata that ``nf_pin.tasks.task`` checks a file with.
- ``source-read`` of ``changelog``: the top-level ``CHANGELOG.md`` when it exists.
- ``build-finished``: the notebook's by-products (its meshcat page) copied next to its HTML page.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import pkgutil
import re
import shutil
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.directives.other import TocTree
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import make_refnode

import nf_pin

DOCS = Path(__file__).resolve().parent.parent
ROOT = DOCS.parent

#: The packages whose ``__all__`` the reference documents, in the order of the layers.
PACKAGES = ("nf_pin", "nf_pin.exceptions", "nf_pin.arm", "nf_pin.properties", "nf_pin.fuzzy",
            "nf_pin.controllers", "nf_pin.simulation", "nf_pin.identification", "nf_pin.runner",
            "nf_pin.visual", "nf_pin.sweep", "nf_pin.sweep.schema", "nf_pin.testing", "nf_pin.tasks",
            "nf_pin.league", "nf_pin.tuning")


# --------------------------------------------------------------------------------- API pages
def public_names() -> dict[str, list[str]]:
    """Package -> the names of its ``__all__`` documented on its page (the others: where first exported).

    Packages that do not exist in this install (``nf_pin.tasks`` before it is merged) are skipped.
    """
    pages: dict[str, list[str]] = {}
    seen: dict[int, str] = {}
    for package in PACKAGES:
        try:
            module = importlib.import_module(package)
        except ModuleNotFoundError:
            continue
        exported = getattr(module, "__all__", None)
        if exported is None:  # a module without __all__ (nf_pin.exceptions): the classes and functions it defines
            exported = [n for n, v in vars(module).items() if not n.startswith("_")
                        and (inspect.isclass(v) or inspect.isfunction(v)) and v.__module__ == package]
        names = []
        for name in sorted(exported, key=str.lower):
            obj = getattr(module, name)
            documented = inspect.isclass(obj) or inspect.isroutine(obj)
            if documented and id(obj) in seen:
                continue
            if documented:
                seen[id(obj)] = f"{package}.{name}"
            names.append(name)
        pages[package] = names
    return pages


def _write_if_changed(path: Path, text: str) -> None:
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def write_api_pages(app: Sphinx, config=None) -> None:
    """``docs/api/<package>.rst`` for every package, and ``docs/api/packages.rst``, their toctree."""
    api = DOCS / "api"
    api.mkdir(exist_ok=True)  # every file in it is generated (git-ignored), so a fresh clone has no folder
    pages = public_names()
    for package, names in pages.items():
        lines = [f"``{package}``", "=" * (len(package) + 4), "", f".. automodule:: {package}",
                 "   :no-members:", "", f".. currentmodule:: {package}", ""]
        if package != "nf_pin":
            lines += [f"Names of ``{package}.__all__`` that :mod:`nf_pin` also exports are documented "
                      "there (and on the page of the package that exports them first).", ""]
        lines += [".. autosummary::", "   :toctree: generated", "   :nosignatures:", ""]
        lines += [f"   {name}" for name in names]
        _write_if_changed(api / f"{package}.rst", "\n".join(lines) + "\n")
    modules = ["Modules", "=======", "", "The modules of nf-pin, each with its own description; their public names "
               "are documented on the pages of the packages that export them.", ""]
    # a module that its package's __all__ shadows with a name of its own (``nf_pin.tuning.objective``
    # the function, not the module) is described here without a second index entry
    shadowed = {f"{package}.{name}" for package, names in pages.items() for name in names}
    for info in sorted(pkgutil.walk_packages(nf_pin.__path__, "nf_pin."), key=lambda m: m.name):
        if info.name in pages or info.name.rsplit(".", 1)[-1].startswith("_"):
            continue
        modules += [f"``{info.name}``", "-" * (len(info.name) + 4), "", f".. automodule:: {info.name}",
                    "   :no-members:", *(["   :no-index:"] if info.name in shadowed else []), ""]
    _write_if_changed(api / "nf_pin-modules.rst", "\n".join(modules) + "\n")
    toc = ["Packages", "========", "", "Every public name, package by package, in the order of the layers "
           "(each imports only the ones above it).", "", ".. toctree::", "   :maxdepth: 1", ""]
    toc += [f"   {package}" for package in pages] + ["   nf_pin-modules"]
    _write_if_changed(api / "packages.rst", "\n".join(toc) + "\n")


#: The pages whose toctrees make the site's navigation.
SECTION_PAGES = ("index", "getting_started", "tutorials", "howto", "explanation", "reference", "changelog")


def write_more_page(app: Sphinx, config=None) -> None:
    """``docs/more.md``: the Markdown pages in docs/ that no section lists (a page another branch added).

    Every page is then reachable from the navigation (and the build does not fail on an orphan);
    the page is removed when every page has its place in a section.
    """
    listed: set[str] = set()
    for name in SECTION_PAGES:
        page = DOCS / f"{name}.md"
        if not page.exists():
            continue
        in_toc = False
        for line in page.read_text(encoding="utf-8").splitlines():
            if line.startswith("```{") and "toctree" in line:
                in_toc = True
            elif line.startswith("```"):
                in_toc = False
            elif in_toc and line.strip() and not line.startswith(":"):
                listed.add(line.strip())
    others = sorted(p.stem for p in DOCS.glob("*.md")
                    if p.stem not in listed and p.stem not in SECTION_PAGES and p.stem != "more")
    more = DOCS / "more.md"
    if others:
        text = "# More pages\n\n```{toctree}\n:maxdepth: 1\n\n" + "\n".join(others) + "\n```\n"
        _write_if_changed(more, text)
    elif more.exists():
        more.unlink()


def copy_notebook(app: Sphinx, config=None) -> None:
    """``examples/quickstart.ipynb`` into ``docs/tutorials/`` (executed there by myst-nb)."""
    source, target = ROOT / "examples" / "quickstart.ipynb", DOCS / "tutorials" / "quickstart.ipynb"
    target.parent.mkdir(exist_ok=True)
    if not target.exists() or target.read_bytes() != source.read_bytes():
        shutil.copyfile(source, target)


def copy_notebook_outputs(app: Sphinx, exception: Exception | None) -> None:
    """The HTML pages the notebook wrote (its meshcat animation) next to its page, for its IFrame."""
    if exception is not None or app.builder.format != "html":
        return
    out = Path(app.outdir) / "tutorials"
    for page in (DOCS / "tutorials").glob("*.html"):
        out.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(page, out / page.name)


# --------------------------------------------------------------------------------- directives
class OptionalTocTree(TocTree):
    """A ``toctree`` that leaves out the entries whose document does not exist in this checkout."""

    def run(self):
        found = self.env.found_docs
        kept = []
        for line in self.content:
            entry = line.strip()
            target = entry.rsplit("<", 1)[-1].rstrip(">").strip() if entry.endswith(">") else entry
            if not entry or entry.startswith(":") or target in found:
                kept.append(line)
        self.content = StringList(kept, source=self.content.source(0) if self.content else "")
        if not any(line.strip() for line in kept):
            return []
        return super().run()


def _parse_rst(directive: SphinxDirective, lines: list[str]) -> list[nodes.Node]:
    """Nodes of reST text, in a reST or a Markdown (myst) page alike."""
    if directive.state.document.settings.env.doc2path(directive.env.docname).suffix == ".md":
        lines = ["```{eval-rst}", *lines, "```"]
    return directive.parse_text_to_nodes("\n".join(lines))


def _rst_table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = [".. list-table::", "   :header-rows: 1", ""]
    for row in [header, *rows]:
        lines.append(f"   * - {row[0]}")
        lines += [f"     - {cell}" for cell in row[1:]]
    return lines + [""]


def _literal(value) -> str:
    if value is dataclasses.MISSING:
        return "required"
    return f"``{value!r}``"


def _rule_rows(cls) -> list[list[str]]:
    rows = []
    for f in dataclasses.fields(cls):
        rule = f.metadata["rule"]
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        what = rule.describe()
        if rule.kind in ("choice", "choices"):
            what = ("one of " if rule.kind == "choice" else "a list of ") + ", ".join(
                f"``{c}``" for c in rule.choices or ())
        rows.append([f"``{f.name}``", what.replace("*", r"\*"), _literal(default)])
    return rows


class SweepSpecSchema(SphinxDirective):
    """The sweep-spec schema: the rules of ``nf_pin.sweep.spec``'s tables and the parameter table."""

    has_content = False

    def run(self):
        spec = importlib.import_module("nf_pin.sweep.spec")
        parameters = importlib.import_module("nf_pin.sweep.parameters")
        lines = [".. rubric:: Top-level keys", ""]
        lines += _rst_table(["key", "value", "default"], _rule_rows(spec._SpecFile))
        for title, cls in (("``[plant]``", spec._Plant), ("``[figure]``", spec._Figure),
                           ("A grid range ``{start, stop, num | step}``", spec._Grid),
                           ("A random range ``{low, high, log}``", spec._Uniform),
                           ("A random choice ``{choices}``", spec._Choices)):
            lines += [f".. rubric:: {title}", "", (inspect.getdoc(cls) or "").split("\n\n")[0], ""]
            lines += _rst_table(["key", "value", "default"], _rule_rows(cls))
        lines += [".. rubric:: Parameters (``[parameters]``)", "",
                  "From :data:`nf_pin.sweep.parameters.PARAMETER_TABLE`; *per joint*: a value may be a list "
                  "of one number per joint; *used by*: the controllers that read it (all: a parameter of the "
                  "simulated plant).", ""]
        rows = []
        for name, p in parameters.PARAMETER_TABLE.items():
            users = "all" if p.users is None else ", ".join(f"``{u}``" for u in p.users)
            rows.append([f"``{name}``", p.meaning, p.value.describe(), "yes" if p.per_joint else "no", users])
        lines += _rst_table(["name", "meaning", "value", "per joint", "used by"], rows)
        lines += [".. rubric:: Identification settings (``[identification]``)", "",
                  "The keywords of :func:`nf_pin.identify` after the arm: "
                  + ", ".join(f"``{s}``" for s in parameters.IDENTIFICATION_SETTINGS) + ".", ""]
        return _parse_rst(self, lines)


class TaskFileSchema(SphinxDirective):
    """The task-file schema: each table's keys, from the fields of ``nf_pin.tasks.task``'s dataclasses.

    Each field that a file may set carries its rule (:class:`nf_pin.tasks.task.Key`) in its
    metadata; the table below lists the key, the rule's own description and the default.
    """

    has_content = False

    #: The tables of a task file, their dataclass in ``nf_pin.tasks.task`` and what they hold.
    TABLES = (("[task]", "Task", "the run: a label, the arm it was written for, its length and its split"),
              ("[reference]", "TaskReference", "the desired trajectory, a sum of sinusoids of Eq. (31)'s form; "
               "absent: the arm's Eq. (31) pattern"),
              ("[initial]", "TaskInitial", "the initial error; an absent key: Eq. (32)'s pattern"),
              ("[plant]", "TaskPlant", "what the simulated plant is (the controllers keep the nominal arm)"),
              ("[[plant.disturbance]]", "DisturbanceStep", "a torque step added at the joints; the steps add up"))

    def run(self):
        module = importlib.import_module("nf_pin.tasks.task")
        lines = ["A task file is a TOML file read by :func:`nf_pin.tasks.load_task`; every key is checked by "
                 "the rule of its field (:class:`nf_pin.tasks.task.Key`), listed here from the dataclasses. "
                 "A key not listed is refused, naming the key. How to write one: :doc:`tasks`.", ""]
        for table, name, what in self.TABLES:
            lines += [f".. rubric:: ``{table}``", "",
                      f"{what[0].upper()}{what[1:]} (:class:`nf_pin.tasks.{name}`).", ""]
            rows = []
            for f in dataclasses.fields(getattr(module, name)):
                if "key" not in f.metadata:
                    continue
                default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
                rows.append([f"``{f.name}``", f.metadata["key"].describe().replace("*", r"\*"), _literal(default)])
            lines += _rst_table(["key", "value", "default"], rows)
        return _parse_rst(self, lines)


class CommandLine(SphinxDirective):
    """The reference of ``nf-pin``, from :func:`nf_pin.cli.main.build_parser`: every sub-command and option.

    Help texts are shown as written (plain text, no markup), so a ``|q'|`` or ``*`` in them is
    what the user sees in ``--help``.
    """

    has_content = False

    def run(self):
        main = importlib.import_module("nf_pin.cli.main")
        parser = main.build_parser()
        registry = importlib.import_module("nf_pin.controllers.registry")
        names = nodes.paragraph()
        names += nodes.Text("Controllers (NAME): ")
        for i, name in enumerate(registry.CONTROLLER_NAMES):
            names += nodes.literal(text=name)
            names += nodes.Text(", " if i < len(registry.CONTROLLER_NAMES) - 1 else ".")
        out = [names, self._usage(parser)]
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        helps = {a.dest: a.help for a in sub._choices_actions}
        for name, subparser in sub.choices.items():
            section = nodes.section(ids=[f"nf-pin-{name}"], names=[f"nf-pin {name}"])
            section += nodes.title(text=f"nf-pin {name}")
            section += nodes.paragraph(text=helps.get(name) or subparser.description or "")
            section += self._usage(subparser)
            section += self._options(subparser)
            out.append(section)
        return out

    @staticmethod
    def _usage(parser) -> nodes.literal_block:
        usage = parser.format_usage().strip()
        return nodes.literal_block(usage, usage, language="text")

    @staticmethod
    def _options(parser) -> nodes.Node:
        formatter = parser._get_formatter()
        table = nodes.table()
        group = nodes.tgroup(cols=3)
        table += group
        for width in (30, 55, 15):
            group += nodes.colspec(colwidth=width)
        head = nodes.thead()
        group += head
        body = nodes.tbody()
        group += body

        def row(cells, parent):
            r = nodes.row()
            for cell in cells:
                entry = nodes.entry()
                entry += cell if isinstance(cell, nodes.Node) else nodes.paragraph(text=cell)
                r += entry
            parent += r

        row(["option", "meaning", "default"], head)
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS:
                continue
            names = ", ".join(action.option_strings) or action.metavar or action.dest
            if action.option_strings and action.nargs != 0:
                metavar = formatter._format_args(action, formatter._get_default_metavar_for_optional(action))
                names = f"{names} {metavar}"
            default = action.default
            shown = "" if default in (None, argparse.SUPPRESS, False) or action.nargs == 0 else repr(default)
            try:
                help_text = formatter._expand_help(action) if action.help else ""
            except (KeyError, TypeError, ValueError):
                help_text = action.help or ""
            row([nodes.paragraph("", "", nodes.literal(text=names)), " ".join(help_text.split()), shown], body)
        return table


# --------------------------------------------------------------------------------- cross-references
def _resolve_object(target: str):
    """The object a dotted name ``nf_pin.x.y.Z.attr`` names, or None."""
    parts = target.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def resolve_by_object(app: Sphinx, env, node, contnode):
    """A Python reference to an nf-pin name: linked where the site documents it, else checked to exist.

    Docstrings name an object where it is defined, or by its short name in the module that
    defines it (``Arm.load``, ``Job``); the site documents each public object once, where the
    first package exports it. The reference is linked to that page when the object it names is
    documented there (or exactly one documented name ends with it). A name that exists in nf_pin
    but has no page (a private helper, a compiled kernel) is shown as code without a link; a name
    that exists nowhere stays a broken reference, which fails the build (``-W``).
    """
    if node.get("refdomain") != "py":
        return None
    objects = env.get_domain("py").objects
    target = node["reftarget"].lstrip("~.")
    prefixes = []
    for module, cls in ((node.get("py:module"), node.get("py:class")),):
        if module and cls:
            prefixes.append(f"{module}.{cls}")
        if module:
            prefixes.append(module)
    where = re.search(r"docstring of ([\w.]+)", str(node.source or ""))
    if where:  # the object whose docstring holds the reference, the modules around it, where it is defined
        parts = where.group(1).split(".")
        prefixes += [".".join(parts[:i]) for i in range(len(parts), 0, -1)]
        holder = _resolve_object(where.group(1))
        defined_in = getattr(inspect.unwrap(holder), "__module__", None) if holder is not None else None
        if isinstance(holder, property):
            defined_in = getattr(holder.fget, "__module__", None)
        if defined_in:
            prefixes.append(defined_in)
    names = [f"{p}.{target}" for p in prefixes if p] + [target]
    for name in names:
        if name in objects:
            return _link(app, node, contnode, objects, name)
    for name in names:
        if not name.startswith("nf_pin"):
            continue
        obj = _resolve_object(name)
        if obj is None:
            continue
        documented = _documented_ids(env).get(id(obj)) if not isinstance(obj, (int, float, str, bool)) else None
        if documented:
            return _link(app, node, contnode, objects, documented)
        return contnode  # exists, has no page of its own
    if "." in target:  # Class.field of a dataclass field without a default (not a class attribute)
        owner, field_name = target.rsplit(".", 1)
        for name in names:
            cls = _resolve_object(name.rsplit(".", 1)[0]) if name.startswith("nf_pin") else None
            if inspect.isclass(cls) and dataclasses.is_dataclass(cls) and field_name in {
                    f.name for f in dataclasses.fields(cls)}:
                documented = _documented_ids(env).get(id(cls))
                if documented and f"{documented}.{field_name}" in objects:
                    return _link(app, node, contnode, objects, f"{documented}.{field_name}")
                return contnode
    suffix = "." + target
    candidates = [name for name in objects if name.endswith(suffix)]
    if len(candidates) == 1:
        return _link(app, node, contnode, objects, candidates[0])
    if "." not in target and (target in _module_level_names() or node.get("reftype") == "attr"):
        # a bare name defined in some nf_pin module (it cannot say which), or an instance
        # attribute (set in __init__, not visible on the class)
        return contnode
    return None


def _module_level_names() -> set[str]:
    """Every name defined at the top level of some nf_pin module."""
    global _NAMES
    if _NAMES is None:
        _NAMES = set()
        for info in pkgutil.walk_packages(nf_pin.__path__, "nf_pin."):
            try:
                _NAMES.update(vars(importlib.import_module(info.name)))
            except Exception:  # a module that needs an optional dependency: its names are not offered
                continue
    return _NAMES


_NAMES: set[str] | None = None


def _link(app, node, contnode, objects, name):
    entry = objects[name]
    return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, name)


def _documented_ids(env) -> dict[int, str]:
    cache = getattr(env, "_nfpin_documented_ids", None)
    if cache is None:
        cache = {}
        for name, entry in env.get_domain("py").objects.items():
            if entry.objtype in ("class", "exception", "function", "method", "module"):
                obj = _resolve_object(name)
                if obj is not None:
                    cache.setdefault(id(obj), name)
        env._nfpin_documented_ids = cache
    return cache


#: ``|x|`` (an absolute value or norm in a docstring's text) is not a reST substitution in nf-pin.
_BARS = re.compile(r"(?<![\\|`])\|(?=[^|\s`])([^|`]*?[^|\s`\\]|[^|\s`])\|(?![|`])")


def escape_bars(app: Sphinx, what: str, name: str, obj, options, lines: list[str]) -> None:
    """Escape the ``|x|`` of docstrings, which reST would read as substitution references."""
    for i, line in enumerate(lines):
        if "|" in line and not line.lstrip().startswith(("|", "+")):
            lines[i] = _BARS.sub(r"\\|\1\\|", line)


# --------------------------------------------------------------------------------- changelog
def include_changelog(app: Sphinx, docname: str, source: list[str]) -> None:
    """The page ``changelog``: the top-level CHANGELOG.md when present, else a line saying there is none."""
    if docname != "changelog":
        return
    if (ROOT / "CHANGELOG.md").exists():
        source[0] = "```{include} ../CHANGELOG.md\n:relative-docs: docs/\n:relative-images:\n```\n"
    else:
        source[0] = "# Changelog\n\nNo CHANGELOG.md in this checkout yet: the history is in `git log`.\n"


def changelog_outdated(app: Sphinx, env, added, changed, removed) -> list[str]:
    """Read ``changelog`` at every build: whether CHANGELOG.md exists is not a file Sphinx tracks."""
    return ["changelog"] if "changelog" in env.found_docs else []


def setup(app: Sphinx) -> dict:
    # before the environment lists the sources (autosummary generates stubs from that list)
    app.connect("config-inited", write_api_pages)
    app.connect("config-inited", copy_notebook)
    app.connect("config-inited", write_more_page)
    app.add_directive("nf-pin-cli", CommandLine)
    app.connect("build-finished", copy_notebook_outputs)
    app.connect("source-read", include_changelog)
    app.connect("env-get-outdated", changelog_outdated)
    app.connect("missing-reference", resolve_by_object)
    app.connect("autodoc-process-docstring", escape_bars, priority=100)
    app.add_directive("optional-toctree", OptionalTocTree)
    app.add_directive("sweep-spec-schema", SweepSpecSchema)
    app.add_directive("task-file-schema", TaskFileSchema)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
