"""JSON-ready copies of results: numpy arrays and scalars to lists and numbers."""

from __future__ import annotations

import numpy as np

__all__ = ["jsonable"]


def jsonable(obj):
    """``obj`` with dicts, lists, tuples, numpy arrays and numpy scalars made JSON-serialisable.

    Anything else that is not a JSON type becomes its ``str``.
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)
