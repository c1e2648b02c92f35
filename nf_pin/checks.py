"""Checks of scalar arguments, one wording for all: the error names the argument and the rule.

Used by every layer for keyword arguments of the Python API (the CLI parses its own flags with
:mod:`nf_pin.cli.common` first). Each returns the value converted (``float`` / ``int``) or raises
:class:`~nf_pin.exceptions.InvalidInputError` with one line: ``kappa must be a number > 0, got -1``.
"""

from __future__ import annotations

import difflib
import functools
import inspect
import math
from collections.abc import Callable, Iterable
from typing import ParamSpec, TypeGuard, TypeVar

import numpy as np

from nf_pin.exceptions import InvalidInputError

__all__ = ["is_number", "number", "bounded_number", "time_step", "whole_number", "one_of", "suggest", "known_names",
           "keywords_checked", "MIN_TIME_STEP"]

_P = ParamSpec("_P")
_R = TypeVar("_R")


def is_number(x) -> TypeGuard[int | float]:
    """A plain int or float (not a bool, not a string): the test the declarative sweep rules share."""
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def number(value, label: str, *, minimum: float | None = None, strict: bool = False, unit: str = "") -> float:
    """``value`` as a finite float, ``>= minimum`` (``> minimum`` with ``strict``) when given."""
    if isinstance(value, bool):
        raise InvalidInputError(f"{label} must be a number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{label} must be a number, got {value!r}") from None
    bad = not math.isfinite(out) or (minimum is not None and (out <= minimum if strict else out < minimum))
    if bad:
        rule = "" if minimum is None else f" {'>' if strict else '>='} {minimum:g}"
        raise InvalidInputError(f"{label} must be a finite number{rule}{f' ({unit})' if unit else ''}, got {value!r}")
    return out


def bounded_number(value, label: str, *, low: float, high: float, unit: str = "", hint: str = "") -> float:
    """``value`` as a finite float in ``[low, high]``, else one line naming ``label``, the range and ``hint``.

    For options whose extremes break the arithmetic downstream (a ridge of 1e308 overflows the
    least-squares solve; a velocity bound of 1e308 the random draws): the range says what is
    meaningful, ``hint`` why.
    """
    out = number(value, label, unit=unit)
    if not (low <= out <= high):
        u = f" {unit}" if unit else ""
        raise InvalidInputError(f"{label} must be between {low:g} and {high:g}{u}{f' ({hint})' if hint else ''}, "
                                f"got {value!r}")
    return out


#: The shortest time step nf-pin integrates with (s): below a nanosecond the clock ``t + dt`` loses
#: its digits and the step counts overflow, and no arm needs it.
MIN_TIME_STEP = 1e-9


def time_step(value, label: str = "dt") -> float:
    """``value`` as a time step: finite, at least :data:`MIN_TIME_STEP` s."""
    out = number(value, label, minimum=0, strict=True, unit="s")
    if out < MIN_TIME_STEP:
        raise InvalidInputError(f"{label} must be at least {MIN_TIME_STEP:g} s (a nanosecond), got {value!r}")
    return out


def whole_number(value, label: str, *, minimum: int = 0) -> int:
    """``value`` as an int ``>= minimum``; floats with a fraction, bools and strings are refused."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InvalidInputError(f"{label} must be a whole number >= {minimum}, got {value!r}")
    return int(value)


def one_of(value, label: str, choices: Iterable) -> object:
    """``value`` if it is one of ``choices``, else a one-line error listing them."""
    choices = tuple(choices)
    if value not in choices:
        raise InvalidInputError(f"{label} must be one of {', '.join(map(str, choices))}, got {value!r}")
    return value


def suggest(word, known) -> str:
    """`` (did you mean 'x'?)`` for the known word closest to ``word``, or ``""`` when none is close.

    Parameters
    ----------
    word : object
        What was given (compared as text).
    known : iterable
        The valid words.

    Returns
    -------
    str
        The suggestion, with its leading space, ready to append to a message.

    Examples
    --------
    >>> suggest("kapa", ["kappa", "rules"])
    " (did you mean 'kappa'?)"
    """
    close = difflib.get_close_matches(str(word), [str(k) for k in known], n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def known_names(names: Iterable[str], known: Iterable[str], what: str) -> None:
    """Refuse names that are not among ``known``: one line naming each, the closest known name, and all of them.

    Parameters
    ----------
    names : iterable of str
        The names given (keyword arguments, keys of a file).
    known : iterable of str
        The valid names.
    what : str
        What a name is, for the message (e.g. ``"keyword argument of identify()"``).

    Raises
    ------
    InvalidInputError
        If a name is not known.

    Examples
    --------
    >>> known_names(["kapa"], ["kappa"], "option")
    Traceback (most recent call last):
    ...
    nf_pin.exceptions.InvalidInputError: unknown option 'kapa' (did you mean 'kappa'?): use one of kappa
    """
    valid = sorted(set(known))
    unknown = [n for n in names if n not in valid]
    if not unknown:
        return
    said = [f"{name!r}{suggest(name, valid)}" for name in unknown]
    raise InvalidInputError(f"unknown {what} {', '.join(said)}: use one of {', '.join(valid)}")


def keywords_checked(function: Callable[_P, _R]) -> Callable[_P, _R]:
    """Decorate ``function`` so that an unknown keyword argument is nf-pin's one-line error, not a TypeError.

    The error (:func:`known_names`) names the keyword, the closest valid one and every valid one,
    read from the function's signature.

    Parameters
    ----------
    function : callable
        A function without ``**kwargs``.

    Returns
    -------
    callable
        The same function, checking its keyword arguments first.
    """
    parameters = inspect.signature(function).parameters.values()
    known = [p.name for p in parameters if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
    what = f"keyword argument of {function.__name__}()"

    @functools.wraps(function)
    def checked(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        known_names(kwargs, known, what)
        return function(*args, **kwargs)

    return checked
