"""Every public name has a numpydoc docstring: numpydoc's own validator over the public API.

The public API is ``nf_pin.__all__`` and the ``__all__`` of each subpackage of nf_pin (found by
walking the package, so a new subpackage is checked from the day it exists), and the public
methods and properties of each public class. Each is checked with
:func:`numpydoc.validate.validate` for the errors in :data:`CHECKS` (a missing docstring, no
summary, unknown or misordered sections, parameters not documented or documented but absent, a
missing Returns / Yields section). A dataclass may document its fields under Attributes instead
of Parameters.

:data:`NOT_YET_VALID` lists the names whose docstrings do not pass yet; it may only shrink: a
listed name that now validates (or no longer exists) fails :func:`test_allowlist_only_shrinks`,
so its line is deleted when its docstring is fixed.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re

import numpydoc.validate
import pytest
from numpydoc.docscrape import NumpyDocString

import nf_pin

#: numpydoc validation codes that fail the test (numpydoc.validate.ERROR_MSGS has their texts).
CHECKS = {
    "GL08",  # no docstring
    "SS01",  # no summary
    "GL06",  # unknown section
    "GL07",  # sections in the wrong order
    "PR01",  # parameters not documented
    "PR02",  # documented parameters that do not exist
    "RT01",  # no Returns section for a function that returns a value
    "YD01",  # no Yields section for a generator
}


def _public_packages() -> list[str]:
    return ["nf_pin"] + sorted(f"nf_pin.{m.name}" for m in pkgutil.iter_modules(nf_pin.__path__) if m.ispkg)


def _is_own(obj) -> bool:
    module = getattr(inspect.unwrap(obj), "__module__", "") or ""
    return module == "nf_pin" or module.startswith("nf_pin.")


def public_names() -> list[str]:
    """Fully qualified names of the public functions, classes and their public methods, each once."""
    names: dict[int, str] = {}
    for package in _public_packages():
        module = importlib.import_module(package)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or inspect.isroutine(obj)) or not _is_own(obj):
                continue
            names.setdefault(id(obj), f"{package}.{name}")
            if inspect.isclass(obj):
                for attr, value in vars(obj).items():
                    if attr.startswith("_"):
                        continue
                    target = value.fget if isinstance(value, property) else getattr(value, "__func__", value)
                    if inspect.isfunction(target) and _is_own(target):
                        names.setdefault(id(value), f"{package}.{name}.{attr}")
    return sorted(names.values())


def _dataclass_fields_documented(obj, missing: set[str]) -> bool:
    """True when a dataclass documents every missing parameter under Attributes."""
    if not (inspect.isclass(obj) and dataclasses.is_dataclass(obj)):
        return False
    documented: set[str] = set()
    for section in ("Attributes", "Parameters"):
        for item in NumpyDocString(inspect.getdoc(obj) or "")[section]:
            documented.update(n.strip().lstrip("*") for n in item.name.split(","))
    return missing <= documented


def problems(name: str) -> list[str]:
    """The errors of :data:`CHECKS` numpydoc finds in ``name``'s docstring, as ``CODE message`` lines."""
    result = numpydoc.validate.validate(name)
    found = []
    for code, message in result["errors"]:
        if code not in CHECKS:
            continue
        if code == "PR01":
            missing = set(re.findall(r"'\*{0,2}(\w+)'", message))
            if _dataclass_fields_documented(numpydoc.validate.Validator._load_obj(name), missing):
                continue
        found.append(f"{code} {message}")
    return found


#: Public names whose docstrings do not pass :data:`CHECKS` yet: none. Never add one.
NOT_YET_VALID: set[str] = set()

NAMES = public_names()


def _undocumented(x, y):
    return x + y


def _documented(x, y):
    """Sum of two numbers.

    Parameters
    ----------
    x, y : float
        The numbers.

    Returns
    -------
    float
    """
    return x + y


@dataclasses.dataclass
class _Fields:
    """A result with documented fields.

    Attributes
    ----------
    a : float
        A number.
    """

    a: float
    b: float = 0.0


def test_the_check_finds_what_it_is_for():
    # the validator runs on this module's own objects: a wrong CHECKS or problems() fails here
    here = __name__
    codes = {line.split()[0] for line in problems(f"{here}._undocumented")}
    assert codes == {"GL08"}
    assert problems(f"{here}._documented") == []
    found = problems(f"{here}._Fields")  # a field missing from Attributes is a missing parameter
    assert len(found) == 1 and found[0].startswith("PR01") and "'b'" in found[0]


@pytest.mark.parametrize("name", [n for n in NAMES if n not in NOT_YET_VALID])
def test_docstring_is_valid(name):
    found = problems(name)
    assert not found, f"{name}: " + "; ".join(found)


def test_allowlist_only_shrinks():
    stale = sorted(n for n in NOT_YET_VALID if n not in NAMES or not problems(n))
    assert not stale, "these names validate now (or are gone): delete them from NOT_YET_VALID: " + ", ".join(stale)


def test_every_public_package_is_checked():
    # the walk finds the subpackages, so the test cannot silently check nothing
    assert {"nf_pin.arm", "nf_pin.controllers", "nf_pin.simulation"} <= set(_public_packages())
    assert "nf_pin.Arm.mass_matrix" in NAMES and len(NAMES) > 200
