"""The T-S models of a sweep: identified once per (arm, identification settings), on the client.

Each model is saved as ``out/models/ts_<key>.npz`` (:meth:`TSModel.save`), so a resumed sweep
loads it instead of identifying again, and handed to the workers once (``client.scatter``), not
recomputed per point.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["sweep_models", "identify_function"]


def identify_function():
    """:func:`nf_pin.fuzzy.identify`, or None when this install has no identification."""
    import importlib
    import inspect

    import nf_pin.fuzzy as fuzzy

    fn = getattr(fuzzy, "identify", None)
    if callable(fn) and not inspect.ismodule(fn):
        return fn
    try:
        return importlib.import_module("nf_pin.fuzzy.identify").identify
    except (ImportError, AttributeError):
        return None


def sweep_models(points, models_dir: Path, *, log=print) -> tuple[dict, dict]:
    """The T-S models of the points that need one (NF controllers).

    Loads ``models_dir/ts_<key>.npz`` when it exists, else runs
    :func:`nf_pin.fuzzy.identify` on the nominal arm with the point's identification settings
    and saves the model there.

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
    from nf_pin.arm import Arm
    from nf_pin.fuzzy import TSModel

    identify = identify_function()
    models, errors = {}, {}
    models_dir = Path(models_dir)
    models_dir.mkdir(parents=True, exist_ok=True)
    for key, p in needed.items():
        path = models_dir / f"ts_{key}.npz"
        settings = ", ".join(f"{k}={v}" for k, v in p.identification.items())
        try:
            if path.exists():
                models[key] = TSModel.load(path)
                continue
            log(f"identifying the T-S model of {p.arm} ({settings}) ...")
            model = identify(Arm.load(p.arm), **p.identification).model
            model.save(path)
            models[key] = model
        except Exception as exc:  # one bad identification must not stop the other points
            errors[key] = f"identification ({settings}) failed: {type(exc).__name__}: {exc}"
            log(errors[key])
    return models, errors
