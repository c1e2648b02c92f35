"""The package's layers, held from its source: every ``nf_pin`` module's imports parsed with ``ast``.

Layers import downward only (house style: when a lower layer needs something from a higher one,
the thing is in the wrong layer). The order, lowest first:

- the base: the top-level modules every layer may use (:mod:`nf_pin.checks`,
  :mod:`nf_pin.exceptions`, :mod:`nf_pin.escape`, :mod:`nf_pin.atomic`, :mod:`nf_pin.serialize`, :mod:`nf_pin.limits`);
- ``arm`` -> ``properties`` / ``fuzzy`` -> ``controllers`` -> ``simulation`` -> ``identification``
  (and ``tasks``) -> ``runner`` -> ``visual`` (and :mod:`nf_pin.report`, the text report of a
  run, which reads results only) -> ``sweep`` (and :mod:`nf_pin.readings`, which runs readings
  through the runner and draws them) -> ``league`` / ``tuning`` (many jobs on tasks; the league
  keeps its runs in the sweep's result store) -> ``reproduce`` (which adds a league to its report)
  -> ``cli`` (and ``testing``, the pytest plugin, a front end on ``arm`` and ``properties``).

A unit (a subpackage, or a top-level module) imports from a lower layer or from itself, never
from a unit of its own layer or above; the package's ``__init__`` (the public names) sits above
everything and nothing imports it. Function-level ``nf_pin`` imports hide a layer's real
dependencies: at most :data:`MAX_FUNCTION_LEVEL` in the package (house style: for a heavy
optional dependency only).
"""

from __future__ import annotations

import ast
import functools
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "nf_pin"

BASE = ("checks", "exceptions", "escape", "atomic", "serialize", "limits")
#: The layers above the base, lowest first; a unit imports only from the base, a lower layer or itself.
LAYERS = (
    ("arm",),
    ("properties", "fuzzy"),
    ("controllers",),
    ("simulation",),
    ("identification", "tasks"),
    ("runner",),
    ("visual", "report"),
    ("sweep", "readings"),
    ("league", "tuning"),
    ("reproduce",),
    ("cli", "testing"),
)
#: The base's own order (a base module imports only those before it).
BASE_ORDER = ("exceptions", "escape", "checks", "limits", "atomic", "serialize")
MAX_FUNCTION_LEVEL = 2


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path):
    """``(imported module, line, function-level)`` for every ``nf_pin`` import of the file at ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    inside_functions: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            inside_functions.update(id(n) for n in ast.walk(node) if n is not node)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolved against the importing module's package
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # ``from nf_pin.x import y`` may name a submodule y: the unit is x either way
            targets = [module] if module != "nf_pin" else [f"nf_pin.{alias.name}" for alias in node.names]
        else:
            continue
        for target in targets:
            if target == "nf_pin" or target.startswith("nf_pin."):
                yield target, node.lineno, id(node) in inside_functions


def _unit(module: str) -> str:
    """The layer unit of a module name: its subpackage, or the top-level module; "" for the package itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _rank(unit: str) -> float:
    if unit in BASE:
        return -1 + BASE_ORDER.index(unit) / len(BASE_ORDER)
    for i, layer in enumerate(LAYERS):
        if unit in layer:
            return i
    raise AssertionError(f"nf_pin.{unit} is in no layer: add it to LAYERS in tests/test_layers.py, where its "
                         "imports and its importers put it")


def _modules():
    return sorted(PACKAGE.rglob("*.py"))


@functools.cache
def _parsed(package: Path) -> tuple:
    """``((path, module, imports), ...)`` of every module under ``package``, parsed once per test session."""
    return tuple((path, _module_name(path), tuple(_imports(path))) for path in sorted(package.rglob("*.py")))


def _graph():
    """``{unit: {imported unit: [(module, line), ...]}}`` over the package, the package's __init__ left out."""
    graph: dict[str, dict[str, list]] = {}
    for _, module, imports in _parsed(PACKAGE):
        src = _unit(module)
        if not src:
            continue
        for target, line, _ in imports:
            dst = _unit(target)
            graph.setdefault(src, {}).setdefault(dst, []).append((module, line))
    return graph


def test_every_unit_has_a_layer():
    units = {_unit(_module_name(p)) for p in _modules()} - {""}
    for unit in sorted(units):
        _rank(unit)


def test_layers_import_downward_only():
    wrong = []
    for src, targets in sorted(_graph().items()):
        for dst, where in sorted(targets.items()):
            if dst == src:
                continue
            if dst == "":
                wrong.append(f"{where[0][0]}:{where[0][1]} imports the package nf_pin itself (its public names "
                             "sit above every layer)")
            elif _rank(dst) >= _rank(src):
                wrong += [f"{m}:{line} (layer of nf_pin.{src}) imports nf_pin.{dst}, which is not below it"
                          for m, line in where]
    assert not wrong, "imports against the layers:\n" + "\n".join(wrong)


def test_no_import_cycle_between_units():
    graph = {src: set(targets) - {src} for src, targets in _graph().items()}
    state: dict[str, int] = {}  # 1 on the path, 2 done

    def visit(unit, path):
        state[unit] = 1
        for nxt in sorted(graph.get(unit, ())):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                pytest.fail("import cycle: " + " -> ".join(f"nf_pin.{u}" for u in cycle))
            if not state.get(nxt):
                visit(nxt, path + [nxt])
        state[unit] = 2

    for unit in sorted(graph):
        if not state.get(unit):
            visit(unit, [unit])


def test_function_level_imports_are_few():
    found = [f"{module}:{line} imports {target}" for _, module, imports in _parsed(PACKAGE)
             for target, line, in_function in imports if in_function]
    assert len(found) <= MAX_FUNCTION_LEVEL, (
        f"{len(found)} function-level nf_pin imports (at most {MAX_FUNCTION_LEVEL}); move the code to the "
        "layer it belongs to:\n" + "\n".join(found))


@pytest.mark.parametrize("source, expected", [
    ("from nf_pin.visual.plots import plot_tracking_error\n", [("nf_pin.visual.plots", 1, False)]),
    ("def f():\n    import nf_pin.runner\n", [("nf_pin.runner", 2, True)]),
    ("from nf_pin import simulation, checks\n", [("nf_pin.simulation", 1, False), ("nf_pin.checks", 1, False)]),
    ("import numpy\nfrom . import plots\n", [("nf_pin.visual", 2, False)]),
    ("class A:\n    def m(self):\n        from ..runner import batch\n", [("nf_pin.runner", 3, True)]),
])
def test_the_parser_finds_the_imports(tmp_path, source, expected, monkeypatch):
    """The checks above can fail: the parser sees module-, function-level, relative and package imports."""
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", tmp_path / "nf_pin")
    path = tmp_path / "nf_pin" / "visual" / "example.py"
    path.parent.mkdir(parents=True)
    path.write_text(source)
    assert list(_imports(path)) == expected


def test_a_upward_import_is_reported(tmp_path, monkeypatch):
    """A simulation module importing the visual layer (what ``SimulationResult.plot`` did) fails the check."""
    package = tmp_path / "nf_pin"
    for rel, text in {"simulation/__init__.py": "", "simulation/simulator.py": "from nf_pin.visual import plots\n",
                      "visual/__init__.py": "", "visual/plots.py": "from nf_pin.simulation import simulator\n"}.items():
        (package / rel).parent.mkdir(parents=True, exist_ok=True)
        (package / rel).write_text(text)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", package)
    with pytest.raises(AssertionError, match="simulation.simulator:1 .* imports nf_pin.visual"):
        test_layers_import_downward_only()
    with pytest.raises(pytest.fail.Exception, match="import cycle"):
        test_no_import_cycle_between_units()
