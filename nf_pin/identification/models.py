"""T-S models for the NF controllers: the one loader and the identification cache.

- :func:`load_model`: a :class:`~nf_pin.fuzzy.TSModel`, an
  :class:`~nf_pin.identification.IdentificationResult` or a path to a saved model -> TSModel
  (used by the factory, ``nf-pin simulate/animate --model``, reproduce, sweeps);
- :func:`nf_model`: the model of an arm for given identification settings, identified once and
  cached under :func:`cache_dir`, keyed by the arm's dynamics, the settings and the
  identification code itself (so a changed nf-pin identifies again).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import nf_pin.controllers.trajectory
import nf_pin.fuzzy
import nf_pin.identification.data
import nf_pin.identification.design
import nf_pin.identification.pipeline
import nf_pin.identification.prior
from nf_pin.exceptions import InvalidInputError, ModelFileError, OutputError
from nf_pin.fuzzy.ts_model import TSModel
from nf_pin.identification.pipeline import IdentificationResult, arm_fingerprint, identify
from nf_pin.identification.verdict import model_verdict, record_verdict

__all__ = ["load_model", "nf_model", "cache_dir", "cached_models", "clear_cache", "CacheEntry", "CACHE_ENV",
           "IDENTIFY_OPTIONS", "arm_fingerprint"]

#: Environment variable overriding the model cache folder.
CACHE_ENV = "NF_PIN_CACHE"
#: Bumped when identification changes in a way that invalidates cached models.
_CACHE_VERSION = 3
#: The keyword options of :func:`~nf_pin.identification.identify` a cached model is keyed by.
IDENTIFY_OPTIONS = ("rules", "kappa", "fit", "bias", "ridge", "m", "seed", "samples", "dt", "clustering_space",
                    "consequent_weights", "premise", "consequent_constraint", "excitation", "estimate_derivatives",
                    "scenario", "width_formula", "fit_target", "consequent_prior", "prior_weight")


def load_model(model) -> TSModel | None:
    """The T-S model in ``model``: a TSModel, an IdentificationResult, a path to a saved model, or None.

    Raises :class:`~nf_pin.exceptions.ModelFileError` for a missing or unreadable file and
    :class:`~nf_pin.exceptions.InvalidInputError` for anything else.
    """
    if model is None or isinstance(model, TSModel):
        return model
    if isinstance(model, IdentificationResult):
        return model.model
    if isinstance(model, (str, Path)):
        return TSModel.load(model)
    raise InvalidInputError(f"model must be a TSModel, an identification result or a path to a saved model, "
                            f"got {type(model).__name__}")


def cache_dir() -> Path:
    """Folder of cached T-S models: ``$NF_PIN_CACHE``, else ``$XDG_CACHE_HOME/nf-pin``, else ``~/.cache/nf-pin``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "nf-pin"


def _code_fingerprint() -> str:
    """A hash of the identification code (the fuzzy package, data collection, identify, the paper trajectory
    its data runs follow)."""
    h = hashlib.sha256()
    files = sorted(Path(nf_pin.fuzzy.__file__).parent.rglob("*.py"))
    files += [Path(str(mod.__file__)) for mod in (nf_pin.identification.data, nf_pin.identification.design,
                                                  nf_pin.identification.pipeline, nf_pin.identification.prior,
                                                  nf_pin.controllers.trajectory)]
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def nf_model(arm, *, cache: bool | str | Path = True, **identify_options) -> TSModel:
    """The T-S model of ``arm`` for the NF controller: identified, or read from the cache.

    ``identify_options`` go to :func:`~nf_pin.identification.identify` (names in
    :data:`IDENTIFY_OPTIONS`). ``cache``: True (the folder :func:`cache_dir`), False (always
    identify), or a folder. A friction callable cannot be fingerprinted; an arm with one is
    identified afresh each time. An unreadable cache entry is identified again and replaced; an
    unwritable cache folder is not an error (the model is returned all the same).
    """
    unknown = set(identify_options) - set(IDENTIFY_OPTIONS)
    if unknown:
        raise InvalidInputError(f"unknown identification option(s) {', '.join(sorted(unknown))}: "
                                f"use {', '.join(IDENTIFY_OPTIONS)}")
    path = None
    if cache is not False and arm.friction is None:
        folder = cache_dir() if cache is True else Path(cache)
        key = json.dumps({"v": _CACHE_VERSION, "arm": arm_fingerprint(arm), "code": _code_fingerprint(),
                          "identify": {k: identify_options[k] for k in sorted(identify_options)}},
                         sort_keys=True, default=str)
        digest = hashlib.sha256(key.encode()).hexdigest()[:20]
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(arm.name))[:40]
        path = folder / f"ts-{safe}-{digest}.npz"
        if path.is_file():
            try:
                cached = TSModel.load(path)
                cached.info["cache"] = {"path": str(path), "hit": True, "identify_s": None}
                return cached
            except ModelFileError:  # a stale or broken cache entry: identify again
                pass
    start = time.perf_counter()
    res = identify(arm, free_run_check=False, **identify_options)
    model = res.model
    record_verdict(model, model_verdict(res))
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            model.save(path)
        except (OSError, OutputError):  # an unwritable cache is not an error: the model is still good
            path = None
    # where it came from, for the caller to say so (not saved: the file itself is the cache entry)
    model.info["cache"] = {"path": None if path is None else str(path), "hit": False,
                           "identify_s": time.perf_counter() - start}
    return model


@dataclass(frozen=True)
class CacheEntry:
    """One cached T-S model: its file, size (bytes), arm, settings and recorded verdict."""

    path: Path
    size: int
    arm: str
    rules: int | None
    fit: str | None
    kappa: float | None
    usable: bool | None

    def to_dict(self) -> dict:
        return {"path": str(self.path), "size": self.size, "arm": self.arm, "rules": self.rules, "fit": self.fit,
                "kappa": self.kappa, "usable": self.usable}


def cached_models(folder: str | Path | None = None) -> list[CacheEntry]:
    """The models in the cache folder (default :func:`cache_dir`), newest first; an unreadable file is listed
    with what its name says."""
    folder = Path(folder) if folder is not None else cache_dir()
    out = []
    for path in sorted(folder.glob("ts-*.npz"), key=lambda p: p.stat().st_mtime, reverse=True) if folder.is_dir() \
            else []:
        try:
            info = TSModel.load(path).info
        except ModelFileError:
            info = {}
        found = info.get("verdict")
        verdict: dict = found if isinstance(found, dict) else {}
        out.append(CacheEntry(path=path, size=path.stat().st_size, arm=str(info.get("arm", path.stem.split("-")[1])),
                              rules=info.get("rules"), fit=info.get("fit"), kappa=info.get("kappa"),
                              usable=verdict.get("usable")))
    return out


def clear_cache(folder: str | Path | None = None) -> list[Path]:
    """Delete the cached models (``ts-*.npz``, nf-pin's own files only) of the cache folder; the removed paths."""
    folder = Path(folder) if folder is not None else cache_dir()
    removed = []
    for path in sorted(folder.glob("ts-*.npz")) if folder.is_dir() else []:
        try:
            path.unlink()
            removed.append(path)
        except FileNotFoundError:
            pass
    return removed
