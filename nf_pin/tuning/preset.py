"""The preset file ``nf-pin tune`` writes: TOML, ``controller = "NAME"`` and a partial ``[settings]`` table.

::

    # nf-pin tune pd two_link --trials 4 --split train --n 2 --duration 10 --out pd.toml
    # ...
    controller = "pd"

    [settings]
    K = [150.2, 120.1]
    r = [9.81, 9.81]

    [arm]
    joints = 2
    probes = [[...], [...], [...]]
    mass_matrix = [[[...]]]
    gravity = [[...]]

``[settings]`` holds ``make_controller`` option names with their values (nested dicts become
``[settings.NAME]`` tables); ``[arm]`` the fingerprint of the arm it was tuned on
(:func:`~nf_pin.controllers.gains.arm_fingerprint`: ``M(q)``, ``G(q)`` at three configurations), by which
the resolver applies it as the default on an arm of the same dynamics
(:func:`~nf_pin.controllers.resolve.matched_preset`); the header comment says how the preset was made.
Written atomically (:func:`nf_pin.atomic.write_atomically`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from nf_pin.atomic import write_atomically
from nf_pin.exceptions import InvalidInputError

__all__ = ["preset_text", "write_preset", "toml_value"]


def toml_value(value) -> str:
    """One TOML value: a number, a bool, a string or a (nested) list of them."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: the same escapes
    if isinstance(value, (list, tuple, np.ndarray)):
        items = value.tolist() if isinstance(value, np.ndarray) else value
        return "[" + ", ".join(toml_value(v) for v in items) + "]"
    raise InvalidInputError(f"cannot write {type(value).__name__} {value!r} to a preset")


def _table(name: str, values: dict) -> list[str]:
    lines = [f"[{name}]"]
    nested = []
    for key, val in values.items():
        if isinstance(val, dict):
            nested.append((key, val))
        else:
            lines.append(f"{key} = {toml_value(val)}")
    for key, val in nested:
        lines += ["", *_table(f"{name}.{key}", val)]
    return lines


def preset_text(controller: str, settings: dict, header: Sequence[str] = (), arm: dict | None = None) -> str:
    """The preset's text: ``header`` as comments, ``controller``, then ``[settings]``.

    Parameters
    ----------
    controller : str
        The controller's registry name, written as ``controller = "NAME"``.
    settings : dict
        ``make_controller`` option names and their values; a nested dict becomes a
        ``[settings.NAME]`` table.
    header : sequence of str
        Comment lines written first, each prefixed with ``#``.
    arm : dict or None
        The tuned arm's fingerprint (:func:`~nf_pin.controllers.gains.arm_fingerprint`), written as ``[arm]``.

    Returns
    -------
    str
        The TOML text, ending in a newline.

    Raises
    ------
    InvalidInputError
        When a value is not a number, a bool, a string or a (nested) list of them.
    """
    lines = [f"# {h}" if h else "#" for h in header]
    lines += [f"controller = {toml_value(controller)}", "", *_table("settings", settings)]
    if arm is not None:
        lines += ["", *_table("arm", arm)]
    return "\n".join(lines) + "\n"


def write_preset(path, controller: str, settings: dict, header: Sequence[str] = (), arm: dict | None = None) -> Path:
    """Write the preset to ``path`` atomically (:func:`preset_text`).

    Parameters
    ----------
    path : str or Path
        The preset file to write.
    controller : str
        The controller's registry name.
    settings : dict
        ``make_controller`` option names and their values.
    header : sequence of str
        Comment lines written first.
    arm : dict or None
        The tuned arm's fingerprint, written as ``[arm]``.

    Returns
    -------
    Path
        The path written (:func:`nf_pin.atomic.write_atomically`).

    Raises
    ------
    InvalidInputError
        When a value cannot be written to TOML.
    """
    return write_atomically(Path(path), preset_text(controller, settings, header, arm))
