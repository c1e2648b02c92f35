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
import re
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import nf_pin.controllers.trajectory
import nf_pin.fuzzy
import nf_pin.identification.data
import nf_pin.identification.design
import nf_pin.identification.pipeline
import nf_pin.identification.prior
from nf_pin.controllers.settings import IdentifySettings
from nf_pin.exceptions import InvalidInputError, ModelFileError, OutputError
from nf_pin.fuzzy.ts_model import TSModel
from nf_pin.identification.pipeline import IdentificationResult, arm_fingerprint, identify
from nf_pin.identification.verdict import model_verdict, record_verdict

__all__ = ["load_model", "check_model_file", "nf_model", "cache_dir", "cached_models", "clear_cache", "CacheEntry",
           "CACHE_ENV", "IDENTIFY_OPTIONS", "arm_fingerprint", "MAX_MODEL_BYTES", "MAX_META_DEPTH"]

#: Largest model file content read (bytes the arrays declare): a 64-joint arm with 1,000 rules needs ~100 MB.
MAX_MODEL_BYTES = 256 * 2 ** 20
#: Deepest nesting of the metadata JSON (what nf-pin writes is 4 levels deep).
MAX_META_DEPTH = 32
_ARRAYS = ("centers", "widths", "A_bar", "B_bar", "b_bar")

#: Environment variable overriding the model cache folder.
CACHE_ENV = "NF_PIN_CACHE"
#: Bumped when identification changes in a way that invalidates cached models.
_CACHE_VERSION = 3
#: A cache entry's file name, as :func:`nf_model` writes it (the arm's name made safe, at most 40
#: characters, and the first 20 hex digits of the key's SHA-256).
_CACHE_NAME = re.compile(r"ts-[A-Za-z0-9_-]{0,40}-[0-9a-f]{20}\.npz")
#: The keyword options of :func:`~nf_pin.identification.identify` a cached model is keyed by.
IDENTIFY_OPTIONS = ("rules", "kappa", "fit", "bias", "ridge", "m", "seed", "samples", "dt", "clustering_space",
                    "consequent_weights", "premise", "consequent_constraint", "excitation", "excitation_signal",
                    "estimate_derivatives",
                    "scenario", "width_formula", "fit_target", "consequent_prior", "prior_weight")


def load_model(model) -> TSModel | None:
    """The T-S model in ``model``: a TSModel, an IdentificationResult, a path to a saved model, or None.

    Parameters
    ----------
    model : TSModel, IdentificationResult, str, Path or None
        The model, a result holding one, or the path of a saved model (checked by
        :func:`check_model_file` before it is read).

    Returns
    -------
    TSModel or None
        The model; None when ``model`` is None.

    Raises
    ------
    ModelFileError
        A missing or unreadable file.
    InvalidInputError
        ``model`` is of any other type.
    """
    if model is None or isinstance(model, TSModel):
        return model
    if isinstance(model, IdentificationResult):
        return model.model
    if isinstance(model, (str, Path)):
        check_model_file(model)
        try:
            return TSModel.load(model)
        except (ModelFileError, InvalidInputError):
            raise
        except Exception as exc:  # whatever numpy raises on a file that passed the header checks: one line
            raise ModelFileError(f"{model} is not a readable nf-pin T-S model file ({type(exc).__name__}: "
                                 f"{' '.join(str(exc).split())})") from None
    raise InvalidInputError(f"model must be a TSModel, an identification result or a path to a saved model, "
                            f"got {type(model).__name__}")


def check_model_file(path) -> None:
    """Check a saved model's arrays from their ``.npy`` headers, before anything is allocated.

    Every array must be real floating point (``meta`` a string), the sizes the headers declare must
    add up to at most :data:`MAX_MODEL_BYTES`, and the metadata JSON must be nested at most
    :data:`MAX_META_DEPTH` deep. A missing file is left to :meth:`TSModel.load` (its message says how
    to write one). Raises a one-line :class:`~nf_pin.exceptions.ModelFileError`.
    """
    path = Path(path)
    if not path.is_file():
        return
    declared = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    read = {(1, 0): np.lib.format.read_array_header_1_0,
                            (2, 0): np.lib.format.read_array_header_2_0}.get(version)
                    if read is None:
                        raise ModelFileError(f"{path}: array '{name}' has .npy format version {version}, "
                                             "not one numpy's savez writes")
                    shape, _, dtype = read(fh)
                count = int(np.prod(shape, dtype=object)) if shape else 1
                declared += count * dtype.itemsize
                if declared > MAX_MODEL_BYTES:
                    raise ModelFileError(f"{path}: its arrays declare more than {MAX_MODEL_BYTES // 2 ** 20} MiB "
                                         f"('{name}' has shape {shape}): not a T-S model nf-pin wrote")
                if name in _ARRAYS and dtype.kind != "f":
                    what = "complex numbers" if dtype.kind == "c" else f"values of type {dtype}"
                    raise ModelFileError(f"{path}: '{name}' holds {what}; a T-S model's arrays are real numbers")
                if name == "meta" and (dtype.kind != "U" or count * dtype.itemsize > 4 * 2 ** 20):
                    raise ModelFileError(f"{path}: 'meta' is not a text entry of at most 4 MiB (type {dtype}, "
                                         f"shape {shape})")
            if "meta.npy" in zf.namelist():
                with np.load(path, allow_pickle=False) as npz:
                    text = str(npz["meta"])
                _check_json_depth(path, text)
    except ModelFileError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, OverflowError) as exc:
        raise ModelFileError(f"{path} is not a readable nf-pin T-S model file ({type(exc).__name__}: "
                             f"{' '.join(str(exc).split())})") from None


def _check_json_depth(path, text: str) -> None:
    """Refuse JSON whose ``[``/``{`` nesting (outside strings) passes :data:`MAX_META_DEPTH`, without recursion."""
    depth, in_string, escaped = 0, False, False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > MAX_META_DEPTH:
                raise ModelFileError(f"{path}: the model's metadata is nested more than {MAX_META_DEPTH} levels "
                                     "deep: not a model nf-pin wrote")
        elif ch in "]}":
            depth -= 1


def cache_dir() -> Path:
    """Folder of cached T-S models: ``$NF_PIN_CACHE``, else ``$XDG_CACHE_HOME/nf-pin``, else ``~/.cache/nf-pin``.

    Returns
    -------
    Path
        The folder (not created here).
    """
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


def _canonical(identify_options: dict) -> dict:
    """The options without those at identify's defaults: one cache entry per model, however it was asked for."""
    defaults = IdentifySettings()
    return {k: identify_options[k] for k in sorted(identify_options)
            if not (hasattr(defaults, k) and getattr(defaults, k) == identify_options[k])}


def nf_model(arm, *, cache: bool | str | Path = True, **identify_options) -> TSModel:
    """The T-S model of ``arm`` for the NF controller: identified, or read from the cache.

    ``identify_options`` go to :func:`~nf_pin.identification.identify` (names in
    :data:`IDENTIFY_OPTIONS`). ``cache``: True (the folder :func:`cache_dir`), False (always
    identify), or a folder. A friction callable cannot be fingerprinted; an arm with one is
    identified afresh each time. An unreadable cache entry is identified again and replaced; an
    unwritable cache folder is not an error (the model is returned all the same).

    Parameters
    ----------
    arm : Arm
        The nominal arm.
    cache : bool, str or Path, default True
        True: the folder :func:`cache_dir`; False: always identify; else the cache folder.
    **identify_options
        Settings of :func:`~nf_pin.identification.identify`, by name.

    Returns
    -------
    TSModel
        The model; ``info["cache"]`` says where it came from (``path``, ``hit``, ``identify_s``).

    Raises
    ------
    InvalidInputError
        An unknown identification option, or bad settings.
    """
    unknown = set(identify_options) - set(IDENTIFY_OPTIONS)
    if unknown:
        raise InvalidInputError(f"unknown identification option(s) {', '.join(sorted(unknown))}: "
                                f"use {', '.join(IDENTIFY_OPTIONS)}")
    path = None
    if cache is not False and arm.friction is None:
        folder = cache_dir() if cache is True else Path(cache)
        key = json.dumps({"v": _CACHE_VERSION, "arm": arm_fingerprint(arm), "code": _code_fingerprint(),
                          "identify": _canonical(identify_options)},
                         sort_keys=True, default=str)
        digest = hashlib.sha256(key.encode()).hexdigest()[:20]
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(arm.name))[:40]
        path = folder / f"ts-{safe}-{digest}.npz"  # the name _CACHE_NAME matches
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
    out = []
    for path in sorted(_cache_files(folder), key=lambda p: p.stat().st_mtime, reverse=True):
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


def _cache_files(folder) -> list[Path]:
    """The files of the cache folder named as :func:`nf_model` names its entries (``ts-ARM-DIGEST.npz``, a
    20-digit hex digest): nothing else in a folder the user chose (``NF_PIN_CACHE``) is listed or deleted."""
    folder = Path(folder) if folder is not None else cache_dir()
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.glob("ts-*.npz") if _CACHE_NAME.fullmatch(p.name) and p.is_file())


def clear_cache(folder: str | Path | None = None) -> list[Path]:
    """Delete the cached models (:func:`nf_model`'s own entries only) of the cache folder; the removed paths."""
    removed = []
    for path in _cache_files(folder):
        try:
            path.unlink()
            removed.append(path)
        except FileNotFoundError:
            pass
    return removed
