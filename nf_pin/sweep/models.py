"""The T-S models of a sweep: identified once per (arm, identification settings), on the client.

Each model is cached in ``out/models/`` (by :func:`nf_pin.identification.nf_model`, keyed
by the arm's dynamics and the settings), so a resumed sweep loads it instead of identifying
again, and handed to the workers once (``client.scatter``), not recomputed per point.
"""

from __future__ import annotations

import time
from pathlib import Path

from nf_pin.escape import terminal_text
from nf_pin.identification import nf_model
from nf_pin.runner import nominal_arm

__all__ = ["sweep_models"]


def sweep_models(points, models_dir: Path, *, log=print) -> tuple[dict, dict]:
    """The T-S models of the points that need one (NF controllers).

    Each is :func:`nf_pin.identification.nf_model` on the nominal arm with the point's
    identification settings, cached in ``models_dir``: identified and saved there the first
    time, read back by a resumed sweep.

    Returns
    -------
    models : dict
        model key -> TSModel.
    errors : dict
        model key -> one-line message, for the identifications that failed (their points are
        ``failed`` rows; the other points still run).
    """
    needed = {}
    for p in points:
        if p.model_key is not None and p.model_key not in needed:
            needed[p.model_key] = p
    if not needed:
        return {}, {}
    models, errors = {}, {}
    for key, p in needed.items():
        settings = ", ".join(f"{k}={v}" for k, v in p.identification.items())
        try:
            start = time.perf_counter()
            models[key] = nf_model(nominal_arm(p.arm, p.lock_joints), cache=Path(models_dir), **p.identification)
            log(f"T-S model of {terminal_text(p.arm)} ready in {time.perf_counter() - start:.1f} s ({settings})")
        except Exception as exc:  # one bad identification must not stop the other points
            text = " ".join(str(exc).split())  # one line, whatever the message held
            errors[key] = terminal_text(f"identification ({settings}) failed: {type(exc).__name__}: {text}")
            log(errors[key])
    return models, errors
