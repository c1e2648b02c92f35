"""Declarative checks of a sweep spec: :class:`Rule`, :func:`rule` and the one walker :func:`read_table`.

A TOML table is described by a dataclass whose fields carry a :class:`Rule` in their metadata
(``field(metadata={"rule": Rule(...)})``, written ``rule(...)``): the kind of value, its bounds,
its allowed values, and what to do when it is missing. :func:`read_table` walks the fields, rejects
unknown keys, and checks every value against its rule; :meth:`Rule.check` checks one value. Every
problem is one :class:`SweepSpecError` line ``<file>: <key>: <rule>, got <value>``, e.g.
``spec.toml: parameters.payload[1]: must be a number >= 0, got -1.0``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NoReturn

from nf_pin.checks import is_number, suggest
from nf_pin.exceptions import InvalidInputError

__all__ = ["REQUIRED", "Rule", "SweepSpecError", "fail", "read_table", "rule", "suggest"]

#: Default of a field that must be given.
REQUIRED: Any = dataclasses.MISSING


class SweepSpecError(InvalidInputError):
    """A sweep spec file is unreadable or describes an invalid sweep."""


def fail(where: str, key: str, problem: str) -> NoReturn:
    """Raise the one-line :class:`SweepSpecError` ``<where>: <key>: <problem>`` (line breaks in a
    problem, e.g. from a URDF parser, become spaces)."""
    raise SweepSpecError(f"{where}: {key}: " + " ".join(str(problem).splitlines()))




@dataclass(frozen=True)
class Rule:
    """What one value must be.

    Attributes
    ----------
    kind : str
        ``number`` (finite, returned as float), ``whole`` (int, not bool), ``name`` (non-empty
        string), ``text`` (any string), ``bool``, ``list``, ``table`` (dict), ``choice`` (one
        of ``choices``), ``choices`` (a non-empty list of distinct ``choices``; a single string
        is a list of one), ``names`` (a list of distinct non-empty strings, e.g. joint names;
        returned as a tuple), ``plain`` (a number, string, boolean or list of numbers: a controller
        or identification option).
    low : float or None
        Lower bound of a number (``strict``: excluded).
    unit : str
        Unit named after the bound, e.g. ``s``.
    choices : tuple or None
    what : str
        The expected value in words where the kind alone does not say it (e.g. ``a table
        [parameters] of name = values``); for ``choice``/``choices``, the noun (``controller``).
    missing : str
        What to do when a required value is absent (e.g. ``give ..., e.g. duration = 20.0``).
    """

    kind: str
    low: float | None = None
    strict: bool = False
    unit: str = ""
    choices: tuple | None = None
    what: str = ""
    missing: str = ""

    def describe(self) -> str:
        """The rule in words: ``a number > 0 (s)``, ``a whole number >= 1``, ..."""
        base = {"number": "a number", "whole": "a whole number", "name": "a non-empty string", "text": "a string",
                "list": "a list", "names": "a list of distinct non-empty strings", "bool": "true or false",
                "table": "a table", "plain": "a number, string, boolean or list of numbers"}.get(self.kind, "")
        if self.what and self.kind not in ("choice", "choices"):
            return self.what
        if self.low is not None:
            base += f" {'>' if self.strict else '>='} {self.low:g}"
        return base + (f" ({self.unit})" if self.unit else "")

    def check(self, where: str, key: str, value):
        """``value`` checked (numbers as float, whole numbers as int); :class:`SweepSpecError` if not."""
        kind = self.kind
        if kind in ("choice", "choices"):
            return self._check_choices(where, key, value)
        ok = {"number": is_number(value) and math.isfinite(float(value)),
              "whole": isinstance(value, int) and not isinstance(value, bool),
              "name": isinstance(value, str) and bool(value),
              "text": isinstance(value, str),
              "list": isinstance(value, list),
              "names": isinstance(value, list) and all(isinstance(x, str) and x for x in value)
              and len(set(value)) == len(value),
              "bool": isinstance(value, bool),
              "table": isinstance(value, dict),
              "plain": isinstance(value, (str, bool)) or is_number(value)
              or (isinstance(value, list) and all(is_number(x) for x in value))}[kind]
        if ok and self.low is not None:
            ok = value > self.low or (not self.strict and value == self.low)
        if not ok:
            expected = self.describe()
            if kind == "number" and is_number(value) and not math.isfinite(value):
                expected = expected.replace("a number", "a finite number", 1)
            fail(where, key, f"must be {expected}, got {value!r}")
        return float(value) if kind == "number" else tuple(value) if kind == "names" else value

    def _check_choices(self, where: str, key: str, value):
        known, noun = self.choices or (), self.what or "name"
        if self.kind == "choice":
            if not isinstance(value, str) or value not in known:
                fail(where, key, f"unknown {noun} {value!r}{suggest(value, known)}; use one of {', '.join(known)}")
            return value
        values = [value] if isinstance(value, str) else value
        if not isinstance(values, list) or not values:
            fail(where, key, f"must be a non-empty list of {noun}s (known: {', '.join(known)}), got {value!r}")
        for i, v in enumerate(values):
            if not isinstance(v, str) or v not in known:
                fail(where, f"{key}[{i}]", f"unknown {noun} {v!r}{suggest(v, known)}; known: {', '.join(known)}")
        if len(set(values)) != len(values):
            fail(where, key, f"a {noun} is listed twice: {values}")
        return tuple(values)


def rule(default: Any = REQUIRED, **kwargs) -> Any:
    """A dataclass field checked by ``Rule(**kwargs)``; a dict default is copied per instance."""
    meta = {"rule": Rule(**kwargs)}
    if isinstance(default, dict):
        return dataclasses.field(default_factory=lambda: dict(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def read_table(cls, data, where: str, prefix: str = ""):
    """``cls(**data)`` with every field checked by its rule (see the module docstring).

    Unknown keys and missing required ones are one-line errors; an absent optional key takes the
    field's default unchecked (so ``None`` can mean "not given").
    """
    if not isinstance(data, dict):
        fail(where, prefix.rstrip(".") or "spec", "must be a TOML table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            fail(where, prefix + key, f"unknown key{suggest(key, fields)}; known keys: {', '.join(fields)}")
    values = {}
    for name, f in fields.items():
        r: Rule = f.metadata["rule"]
        if name in data:
            values[name] = r.check(where, prefix + name, data[name])
        elif f.default is REQUIRED and f.default_factory is REQUIRED:
            fail(where, prefix + name, f"missing: {r.missing or 'give ' + r.describe()}")
    return cls(**values)
