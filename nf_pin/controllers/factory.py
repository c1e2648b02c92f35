"""Build any controller by name: the one place the CLI, the experiments and the tests get them.

``make_controller(name, arm, scenario=..., model=..., **options)``:

- ``nf``: :class:`NFAdaptiveController`, nf-pin's default variant (:data:`NF_DEFAULT`);
- ``nf-paper``: the same controller with the paper's method as written (:data:`NF_PAPER`);
- ``pd``, ``pd-gravity``: the PD part of Eq. (25) alone, and with the nominal gravity;
- ``computed-torque``: inverse dynamics with the *exact* model, ``scenario.plant`` when a scenario
  is given (payload included: the reference a perfect model gives), else ``arm``;
- ``slotine-li``: Slotine-Li adaptive control from the nominal arm's parameters;
- ``rbf-nn``: the structured RBF network with zero initial weights.

``arm`` is always the *nominal* arm (what the controller is allowed to know). Gains the caller does
not give come from :func:`nf_pin.controllers.gains.default_gains` on ``arm`` (the paper's
``K = (100, 80)``, ``r = (12, 12)`` on ``two_link``, scaled by inertia on other arms): ``K``, ``r``
for ``pd``, ``pd-gravity``, ``nf``, ``nf-paper`` and ``rbf-nn``, ``K_D``, ``Lambda`` for
``slotine-li``, the learning-rate constants ``rates`` (Eq. (37)) of the NF controllers, and on
arms other than ``two_link`` the adaptation gain ``gamma`` of ``rbf-nn`` and ``slotine-li``
(their default times :attr:`~nf_pin.controllers.gains.GainRule.adaptation_scale`; unscaled they
diverge on the Panda's and UR5's light wrists). ``computed-torque`` keeps its
``Kp = r^2``, ``Kd = 2r`` with ``r = 12`` (its loop is normalised by the model's inertia). The NF controllers
take a T-S model ``model`` (a :class:`~nf_pin.fuzzy.TSModel` or a path to a saved one); without
one they identify it on ``arm`` with the variant's identification settings, and cache the result
under :func:`cache_dir` keyed by the arm's dynamics and those settings.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from nf_pin.controllers.computed_torque import ComputedTorqueController
from nf_pin.controllers.gains import gain_rule
from nf_pin.controllers.nf_adaptive import NFAdaptiveController
from nf_pin.controllers.pd import PDController, PDGravityController
from nf_pin.controllers.rbf_nn import RBFNNController
from nf_pin.controllers.slotine_li import SlotineLiController
from nf_pin.exceptions import InvalidInputError

__all__ = ["CONTROLLERS", "NF_DEFAULT", "NF_PAPER", "make_controller", "nf_model", "cache_dir", "CACHE_ENV"]

#: Names accepted by :func:`make_controller` (and ``nf-pin simulate --controller``).
CONTROLLERS = ("nf", "nf-paper", "pd", "pd-gravity", "computed-torque", "slotine-li", "rbf-nn")

#: The paper's method as written (Secs. 4.1-4.2): global least squares, kappa = 9.8, 8 rules,
#: b_i(0) = 0, the rates (37) as given, x-hat(0) = x(0), premise = the NF state.
NF_PAPER = {
    "identify": {"rules": 8, "kappa": 9.8, "fit": "global", "bias": False},
    "controller": {"rate_scale": 1.0, "xhat0": "plant", "premise": "nf", "bias0": "zero"},
}
#: nf-pin's default (see docs/controller.md for the measurements behind every deviation).
NF_DEFAULT = {
    "identify": {"rules": 8, "kappa": 4.0, "fit": "local", "bias": True},
    "controller": {"rate_scale": 0.1, "xhat0": "desired", "premise": "nf", "bias0": "model"},
}
_VARIANTS = {"nf": ("default", NF_DEFAULT), "nf-paper": ("paper", NF_PAPER)}
#: Environment variable overriding the model cache folder.
CACHE_ENV = "NF_PIN_CACHE"
#: Bumped when identification changes in a way that invalidates cached models.
_CACHE_VERSION = 1
_IDENTIFY_KEYS = ("rules", "kappa", "fit", "bias", "ridge", "m", "seed", "samples", "dt", "clustering_space",
                  "consequent_weights", "premise", "excitation", "estimate_derivatives", "scenario")


def cache_dir() -> Path:
    """Folder of cached T-S models: ``$NF_PIN_CACHE``, else ``$XDG_CACHE_HOME/nf-pin``, else ``~/.cache/nf-pin``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "nf-pin"


def _arm_fingerprint(arm) -> str:
    """A hash of what identification sees: joint structure, placements, inertias, friction."""
    model = arm.model
    h = hashlib.sha256()
    h.update(str(arm.name).encode())
    for j in range(1, model.njoints):
        h.update(model.joints[j].shortname().encode())
        h.update(np.asarray(model.jointPlacements[j].homogeneous, dtype=float).tobytes())
        h.update(np.asarray(model.inertias[j].toDynamicParameters(), dtype=float).tobytes())
    lo, hi = arm.position_limits
    h.update(lo.tobytes() + hi.tobytes() + arm.effort_limits.tobytes())
    h.update(np.asarray(model.gravity.linear, dtype=float).tobytes())
    h.update(b"friction" if arm.friction is not None else b"")
    return h.hexdigest()[:16]


def _identification_fingerprint() -> str:
    """A hash of the identification code (data, clustering, least squares, model), so that a
    changed nf-pin identifies again instead of reusing a model the old code made."""
    import importlib

    h = hashlib.sha256()
    for name in ("clustering", "data", "identify", "ts_model"):
        # import_module: ``nf_pin.fuzzy.identify`` is also the name of a function
        module = importlib.import_module(f"nf_pin.fuzzy.{name}")
        try:
            h.update(Path(module.__file__).read_bytes())
        except (OSError, TypeError, AttributeError):
            h.update(name.encode())
    return h.hexdigest()[:16]


def nf_model(arm, *, cache: bool | str | Path = True, **identify_options):
    """The T-S model of ``arm`` for the NF controller: identified, or read from the cache.

    ``identify_options`` go to :func:`nf_pin.fuzzy.identify.identify`. ``cache``: True (the
    default folder :func:`cache_dir`), False (always identify), or a folder. The cache key hashes
    the arm's dynamics, the settings and the identification code itself. A friction callable
    cannot be fingerprinted; an arm with one is identified afresh each time.
    """
    from nf_pin.fuzzy.identify import identify
    from nf_pin.fuzzy.ts_model import TSModel

    unknown = set(identify_options) - set(_IDENTIFY_KEYS)
    if unknown:
        raise InvalidInputError(f"unknown identification option(s) {', '.join(sorted(unknown))}: "
                                f"use {', '.join(_IDENTIFY_KEYS)}")
    path = None
    if cache is not False and arm.friction is None:
        folder = cache_dir() if cache is True else Path(cache)
        key = json.dumps({"v": _CACHE_VERSION, "arm": _arm_fingerprint(arm), "code": _identification_fingerprint(),
                          "identify": {k: identify_options[k] for k in sorted(identify_options)}},
                         sort_keys=True, default=str)
        digest = hashlib.sha256(key.encode()).hexdigest()[:20]
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(arm.name))[:40]
        path = folder / f"ts-{safe}-{digest}.npz"
        if path.is_file():
            try:
                return TSModel.load(path)
            except Exception:  # a stale or broken cache entry: identify again
                pass
    model = identify(arm, free_run_check=False, **identify_options).model
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            model.save(path)
        except Exception:  # an unwritable cache is not an error: the model is still good
            pass
    return model


def _load_model(model):
    if model is None or hasattr(model, "controller_weights"):
        return model
    if isinstance(model, (str, Path)):
        from nf_pin.fuzzy.ts_model import TSModel

        return TSModel.load(model)
    raise InvalidInputError(f"model must be a TSModel or a path to a saved one, got {type(model).__name__}")


#: Option names of the PD part's gains (K, r) per controller; the NF controllers also take ``rates``,
#: the adaptive baselines ``gamma``.
_GAIN_NAMES = {"pd": ("K", "r"), "pd-gravity": ("K", "r"), "nf": ("K", "r"), "nf-paper": ("K", "r"),
               "rbf-nn": ("K", "r"), "slotine-li": ("K_D", "Lambda")}


def _with_default_gains(name: str, arm, options: dict) -> dict:
    """``options`` completed with the arm's default gains (:mod:`nf_pin.controllers.gains`)."""
    if name not in _GAIN_NAMES:
        return options
    k_name, r_name = _GAIN_NAMES[name]
    rule = gain_rule(arm)
    defaults = {k_name: rule.K, r_name: rule.r}
    if name in _VARIANTS:
        defaults["rates"] = rule.rates
    elif not rule.paper_arm:  # the baselines' adaptation gains, scaled by the lightest joint
        from nf_pin.controllers import rbf_nn, slotine_li

        module = rbf_nn if name == "rbf-nn" else slotine_li if name == "slotine-li" else None
        if module is not None:
            defaults["gamma"] = module.DEFAULT_GAMMA * rule.adaptation_scale
    return {**{k: v for k, v in defaults.items() if k not in options}, **options}


def make_controller(name: str, arm, *, scenario=None, model=None, **options):
    """A controller by name (module docstring); ``options`` go to its constructor.

    For ``nf`` / ``nf-paper``, ``options`` may also hold ``identify`` (a dict overriding the
    variant's identification settings) and ``cache`` (see :func:`nf_model`); the other options
    override the variant's controller settings (``sigma``, ``rate_scale``, ``xhat0``, ...).

    Raises
    ------
    InvalidInputError
        Unknown name (the message lists the valid ones), or bad options.
    """
    if name not in CONTROLLERS:
        raise InvalidInputError(f"unknown controller {name!r}: use one of {', '.join(CONTROLLERS)}")
    if scenario is not None and scenario.plant.n != arm.n:
        raise InvalidInputError(f"scenario arm has {scenario.plant.n} joints, the nominal arm {arm.n}")
    options = _with_default_gains(name, arm, options)
    try:
        if name in _VARIANTS:
            variant, spec = _VARIANTS[name]
            ident = dict(spec["identify"])
            ident.update(options.pop("identify", None) or {})
            cache = options.pop("cache", True)
            settings = dict(spec["controller"])
            settings.update(options)
            ts = _load_model(model)
            if ts is None:
                ts = nf_model(arm, cache=cache, **ident)
            if ts.n != arm.n:
                raise InvalidInputError(f"the T-S model has {ts.n} joints, arm '{arm.name}' has {arm.n}")
            return NFAdaptiveController(ts, name=name, variant=variant, **settings)
        if name == "pd":
            return PDController(arm.n, **options)
        if name == "pd-gravity":
            return PDGravityController(arm, **options)
        if name == "computed-torque":
            return ComputedTorqueController(scenario.plant if scenario is not None else arm, **options)
        if name == "slotine-li":
            return SlotineLiController(arm, **options)
        # rbf-nn
        if "trajectory" not in options and "centers" not in options and scenario is not None:
            options["trajectory"] = scenario.trajectory
        return RBFNNController(arm, **options)
    except TypeError as exc:  # an option the constructor does not take
        raise InvalidInputError(f"bad option for controller {name!r}: {exc}") from None
