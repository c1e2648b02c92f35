"""The package's text says what is: no issue numbers, and no docstring naming what does not exist.

History (issue numbers, what was tried, what changed) goes to git, CHANGELOG.md and docs/; the
code's text describes the code as it is. Two checks over every file of ``nf_pin/``:

- no ``issue N`` / ``Issue N`` anywhere in the package's text files;
- every cross-reference in a docstring or a ``#:`` attribute comment resolves: the targets of the
  ``:mod:`` / ``:func:`` / ``:class:`` / ``:meth:`` / ``:attr:`` / ``:data:`` / ``:exc:`` roles
  and every ````nf_pin.x.y```` literal, by import and ``getattr`` (an unqualified target as
  Sphinx looks it up: in the enclosing class, the module, then its packages). A renamed or removed
  function leaves no dangling name behind.

The checkers themselves are tested on small sources, so that they can fail.
"""

from __future__ import annotations

import ast
import builtins
import dataclasses
import importlib
import inspect
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "nf_pin"
ISSUE = re.compile(r"[Ii]ssue [0-9]+")
ROLE = re.compile(r":(?:py:)?(mod|func|class|meth|attr|data|exc|obj):`([^`]+)`")
LITERAL = re.compile(r"``(nf_pin(?:\.[A-Za-z_]\w*)+)``")
TEXT_SUFFIXES = {".py", ".md", ".rst", ".txt", ".toml", ".json", ".js", ".css", ".html", ".cfg", ".ini"}


def _text_files():
    return sorted(p for p in PACKAGE.rglob("*") if p.is_file() and p.suffix in TEXT_SUFFIXES
                  and "__pycache__" not in p.parts)


def issue_references(text: str) -> list[tuple[int, str]]:
    """``(line, text of the line)`` of every issue-number reference in ``text``."""
    return [(i, line.strip()) for i, line in enumerate(text.splitlines(), 1) if ISSUE.search(line)]


def test_no_issue_numbers_in_the_package():
    found = [f"{p.relative_to(PACKAGE.parent)}:{i}: {line}" for p in _text_files()
             for i, line in issue_references(p.read_text(encoding="utf-8", errors="replace"))]
    assert not found, (f"{len(found)} issue-number references in nf_pin/ (history goes to git, CHANGELOG.md "
                       "and docs/; the code says what is):\n" + "\n".join(found))


# ------------------------------------------------------------------ cross-references
def references(source: str):
    """``(line, role, target, enclosing class or "")`` of every cross-reference in the docstrings and
    ``#:`` comments of ``source`` (a module's text)."""
    tree = ast.parse(source)
    texts: list[tuple[int, str, str]] = []

    def visit(node, cls: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                doc = ast.get_docstring(child, clean=False)
                if doc:
                    texts.append((child.body[0].lineno, doc, child.name))
                visit(child, child.name)
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(child, clean=False)
                if doc:
                    texts.append((child.body[0].lineno, doc, cls))
                visit(child, cls)

    doc = ast.get_docstring(tree, clean=False)
    if doc:
        texts.append((tree.body[0].lineno, doc, ""))
    visit(tree, "")
    for i, line in enumerate(source.splitlines(), 1):
        if line.strip().startswith("#:"):
            texts.append((i, line, ""))
    out = []
    for start, text, cls in texts:
        for m in ROLE.finditer(text):
            target = m.group(2)
            if "<" in target and target.endswith(">"):  # :func:`title <target>`
                target = target[target.rindex("<") + 1:-1]
            out.append((start + text[:m.start()].count("\n"), m.group(1), target.strip(), cls))
        for m in LITERAL.finditer(text):
            out.append((start + text[:m.start()].count("\n"), "literal", m.group(1), cls))
    return out


def _instance_attribute(cls: type, name: str) -> bool:
    """``name`` is an attribute of ``cls``'s instances: a dataclass field, an annotation, a slot, or
    assigned as ``self.name`` in a method of the class or a base."""
    for klass in inspect.getmro(cls):
        if dataclasses.is_dataclass(klass) and name in {f.name for f in dataclasses.fields(klass)}:
            return True
        if name in getattr(klass, "__annotations__", {}) or name in getattr(klass, "__slots__", ()):
            return True
        try:
            tree = ast.parse(inspect.getsource(klass).strip() if klass.__module__ != "builtins" else "")
        except (OSError, TypeError, SyntaxError, IndentationError):
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "self" \
                    and node.attr == name and isinstance(node.ctx, ast.Store):
                return True
    return False


def exists(dotted: str) -> bool:
    """The dotted name ``dotted`` is an importable module, or an attribute chain from one."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        rest = parts[i:]
        for j, attr in enumerate(rest):
            if hasattr(obj, attr):
                obj = getattr(obj, attr)
            elif isinstance(obj, type) and j == len(rest) - 1 and _instance_attribute(obj, attr):
                return True
            else:
                return False
        return True
    return len(parts) == 1 and hasattr(builtins, parts[0])


def resolves(target: str, module: str, cls: str = "") -> bool:
    """``target`` (a role's or literal's) names something, looked up as Sphinx does from ``module``
    (and the class ``cls`` whose docstring it is in)."""
    name = target.lstrip("~!.").removesuffix("()")
    if not name:
        return False
    if name.startswith("nf_pin"):
        return exists(name)
    candidates = [f"{module}.{cls}.{name}"] if cls else []
    package = module
    while package:
        candidates.append(f"{package}.{name}")
        package = package.rpartition(".")[0]
    candidates.append(name)
    return any(exists(c) for c in candidates)


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@pytest.mark.slow  # imports every module of the package (dask, matplotlib, meshcat): 3-6 s
def test_docstring_references_resolve():
    dangling = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = _module_name(path)
        for line, role, target, cls in references(path.read_text(encoding="utf-8")):
            if not resolves(target, module, cls):
                where = f"{path.relative_to(PACKAGE.parent)}:{line}"
                dangling.append(f"{where}: {':' + role + ':' if role != 'literal' else 'literal'} {target}")
    assert not dangling, (f"{len(dangling)} docstring references to nothing (renamed or removed?):\n"
                          + "\n".join(dangling))


# ------------------------------------------------------------------ the checkers can fail
def test_the_issue_check_finds_references():
    text = "a\n# see issue 12 for the measurements\nIssue 7: x\nthe issue, 12 rules\n"
    assert [i for i, _ in issue_references(text)] == [2, 3]


SOURCE = '''"""A module: :func:`nf_pin.simulation.simulate` and ``nf_pin.simulation.run_options``."""

from nf_pin.simulation import SimulationResult

#: Holds a :class:`~nf_pin.simulation.RunOptions`, not a :class:`nf_pin.simulation.NoSuchThing`.
X = 1


class Thing:
    """Uses :meth:`run`, :attr:`SimulationResult.q` and :attr:`size`; not :meth:`walk`."""

    def __init__(self):
        self.size = 1

    def run(self):
        """Calls :func:`~nf_pin.simulation.simulate` and ``nf_pin.simulation.gone_function``."""
'''


def test_the_reference_check_resolves_and_refuses(tmp_path):
    found = {(role, target): resolves(target, "nf_pin.simulation.example", cls)
             for _, role, target, cls in references(SOURCE)}
    assert found[("func", "nf_pin.simulation.simulate")] and found[("literal", "nf_pin.simulation.run_options")]
    assert found[("class", "~nf_pin.simulation.RunOptions")] and not found[("class", "nf_pin.simulation.NoSuchThing")]
    assert found[("attr", "SimulationResult.q")]  # a dataclass field without a default
    assert not found[("literal", "nf_pin.simulation.gone_function")]
    # the class context: Thing.run exists only in the module under test, so an unknown module refuses both
    assert not resolves("walk", "nf_pin.simulation.example", "Thing")
    assert {line for line, *_ in references(SOURCE)} == {1, 5, 10, 16}


@pytest.mark.parametrize("target, ok", [
    ("nf_pin.arm.Arm.effort_limits", True), ("nf_pin.arm.Arm.no_such", False), ("numpy.random.default_rng", True),
    ("nf_pin.controllers.base.Kernel.with_dt", True), ("nf_pin.nosuchmodule", False), ("float", True),
])
def test_exists(target, ok):
    assert exists(target) is ok
