"""Build any controller by name, from the settings the resolver gives on the arm.

``make_controller(name, arm, scenario=..., model=..., preset=..., **options)`` is the one place the
CLI, the experiments, reproduce, the sweeps and the tests get a controller. The names and what each
one is come from the registry (:data:`nf_pin.controllers.registry.CONTROLLERS`); its settings come
from the one resolver, :func:`nf_pin.controllers.resolve.resolve` (the gain rule on the arm's
physics, the NF presets, then ``preset`` and ``options`` as partial settings, field by field).

``arm`` is always the *nominal* arm (what the controller is allowed to know). The NF controllers
take a T-S model ``model`` (anything :func:`nf_pin.identification.load_model` reads); without one
they identify it on ``arm`` with the settings' ``identify`` table, through the cache of
:func:`nf_pin.identification.nf_model`. A model given by the caller must have been identified on
``arm``: :func:`check_model` compares the arm fingerprint in its metadata and refuses another
arm's model (unless ``force=True``, ``--force`` in the CLI), and a model identified for the other
NF variant (:func:`suited_controllers`: the paper's fit handed to ``nf``).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from nf_pin.controllers.base import Controller
from nf_pin.controllers.registry import CONTROLLERS, MODEL_CONTROLLERS, controller_spec
from nf_pin.controllers.resolve import resolve
from nf_pin.controllers.settings import IdentifySettings, NFSettings
from nf_pin.exceptions import InvalidInputError, ModelMismatchError
from nf_pin.identification.models import arm_fingerprint, load_model, nf_model

__all__ = ["make_controller", "default_options", "check_model", "suited_controllers"]


#: identify()'s defaults: they stand in for a setting an older model file does not record.
_IDENTIFY_DEFAULTS = IdentifySettings().to_dict()


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
        return a == b
    return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)


def _info(ts) -> dict:
    return ts.info if isinstance(getattr(ts, "info", None), dict) else {}


def _identified(info: dict) -> bool:
    """Whether ``info`` is an identification record (written by identify())."""
    return any(k in info for k in ("kappa", "fit", "rules", "bias"))


def _records(info: dict, settings: dict) -> bool:
    """Whether the record holds every setting of ``settings`` at its value; identify's defaults stand in for
    a setting an older file lacks."""
    return all(_same(info.get(k, _IDENTIFY_DEFAULTS.get(k)), v) for k, v in settings.items())


def _records_method(ts, method: dict) -> bool:
    """True when the T-S model was identified (its record says so) as ``method`` (an
    :meth:`~nf_pin.controllers.settings.IdentifySettings.method` dict) asks."""
    info = _info(ts)
    return _identified(info) and _records(info, method)


def suited_controllers(ts) -> tuple[str, ...]:
    """The NF controllers a T-S model was identified for (empty: custom settings, or no record).

    ``info["for"]`` when ``nf-pin identify --for NAME`` (or the caller) wrote it, with the variants whose
    settings differ from NAME's only where the model records theirs (``nf``'s model on the paper's arm is
    data-only, ``consequent_prior = "none"``: it suits ``nf-identified`` too); else every NF
    variant of the registry whose ``"identify"`` settings (:data:`~nf_pin.controllers.registry.NF_DEFAULT`,
    :data:`~nf_pin.controllers.registry.NF_PAPER`) all equal the model's recorded settings
    (``ts.info``, written by :func:`~nf_pin.identification.identify`; identify's defaults stand in
    for a setting an older file lacks). A model carries its variant's assumptions: ``nf`` on the
    paper's global fit (kappa 9.8, b_i = 0) is another controller than ``nf`` (docs/controller.md).

    Parameters
    ----------
    ts : TSModel
        The T-S model; its ``info`` dict holds the identification record.

    Returns
    -------
    tuple of str
        The names of the NF controllers of the registry the model suits, empty when the model
        records custom settings or no identification at all.
    """
    info = _info(ts)
    named = info.get("for")
    if named in MODEL_CONTROLLERS:  # and the variants identified the same way (nf-identified: nf's data-only model)
        method = (CONTROLLERS[named].variant or {})["identify"]

        def same_way(n: str) -> bool:  # what n asks beyond the named variant's method, the model records
            extra = {k: v for k, v in (CONTROLLERS[n].variant or {})["identify"].items() if method.get(k) != v}
            return n == named or _records(info, extra)
        return tuple(n for n in MODEL_CONTROLLERS if same_way(n))
    if not _identified(info):
        return ()
    return tuple(name for name in MODEL_CONTROLLERS if _records(info, (CONTROLLERS[name].variant or {})["identify"]))


def _settings_text(info: dict) -> str:
    parts = [f"{info[k]} {k}" if k == "rules" else f"{k} {info[k]}" for k in ("rules", "kappa", "fit") if k in info]
    if "bias" in info:
        parts.append("b_i fitted" if info["bias"] else "b_i = 0")
    return ", ".join(str(p) for p in parts)


def check_model(ts, arm, *, controller: str | None = None, force: bool = False) -> None:
    """Refuse a T-S model identified for another NF variant than ``controller``, or on another arm than ``arm``.

    The variant: :func:`suited_controllers`; a model suited to other controllers only (the
    paper's fit handed to ``nf``) raises :class:`ModelMismatchError` naming the fix
    (``nf-pin identify ARM --for CONTROLLER``), or with ``force`` only warns. A model of custom
    settings (suited to no variant) is accepted: the tracking verdict of the run
    (:func:`nf_pin.simulation.metrics.tracking_status`) judges it.

    The arm: the metadata (``ts.info``, written by :func:`~nf_pin.identification.identify`) holds the arm's
    name (``"arm"``) and fingerprint (``"arm_fingerprint"``, :func:`~nf_pin.identification.models.arm_fingerprint`:
    joints, placements, inertias, limits, gravity). A different fingerprint raises
    :class:`ModelMismatchError` (one line), or with ``force`` only warns; a model without one
    (written by an older nf-pin) gives a one-line warning, as it cannot be checked.

    Parameters
    ----------
    ts : TSModel
        The T-S model to check; its ``info`` dict holds the identification record.
    arm : Arm
        The nominal arm the model is to be used on.
    controller : str, optional
        The NF controller the model is for; None skips the variant check.
    force : bool, default False
        Warn instead of raising on a mismatch.

    Raises
    ------
    ModelMismatchError
        The model suits other NF variants only, or its arm fingerprint differs from ``arm``'s,
        and ``force`` is False.
    """
    info = _info(ts)
    suited = suited_controllers(ts)
    if controller is not None and suited and controller not in suited:
        what = (f"the T-S model was identified for {' / '.join(suited)} ({_settings_text(info)}), not for "
                f"{controller}")
        if force:
            warnings.warn(f"{what}: used anyway (forced)", stacklevel=3)
        else:
            arm_arg = arm.builtin or (str(arm.source) if arm.source else "ARM")
            raise ModelMismatchError(f"{what}: identify one with `nf-pin identify {arm_arg} --for {controller} --out "
                                     f"MODEL.npz`, or pass --force (force=True) to use it anyway")
    name, stored = info.get("arm"), info.get("arm_fingerprint")
    if stored is None:
        warnings.warn(f"the T-S model has no arm fingerprint (an older model file"
                      f"{f', identified on {name!r}' if name else ''}): nf-pin cannot check that it suits arm "
                      f"'{arm.name}'; identify it again with `nf-pin identify` to make it checkable", stacklevel=3)
        return
    actual = arm_fingerprint(arm)
    if stored == actual:
        return
    if name == arm.name:  # same name, other dynamics (an edited URDF, another payload, ...)
        what = (f"the T-S model was identified on another arm named {name!r} (fingerprint {stored}; this one's is "
                f"{actual}: other joints, masses, inertias or limits)")
    else:
        what = (f"the T-S model was identified on arm {name!r} (fingerprint {stored}), not on arm '{arm.name}' "
                f"(fingerprint {actual})")
    if force:
        warnings.warn(f"{what}: used anyway (forced)", stacklevel=3)
        return
    raise ModelMismatchError(f"{what}: identify a model of this arm (`nf-pin identify ARM --out MODEL.npz`), "
                             "or pass --force (force=True) to use it anyway")


def default_options(name: str, arm, options: dict | None = None) -> dict:
    """The resolved settings of controller ``name`` on ``arm`` with ``options`` over them, as a dict.

    Baselines: the constructor's options; NF controllers: :meth:`NFSettings.to_dict`.

    Parameters
    ----------
    name : str
        A controller of the registry.
    arm : Arm
        The nominal arm; only its physics are read.
    options : dict, optional
        Partial settings applied over the resolved ones.

    Returns
    -------
    dict
        The settings as :meth:`~nf_pin.controllers.settings.NFSettings.to_dict` or the
        baseline's constructor options give them.

    Raises
    ------
    InvalidInputError
        Unknown controller name or setting.
    """
    return resolve(name, arm, overrides=options).to_dict()


def make_controller(name: str, arm, *, scenario=None, model=None, force: bool = False, preset=None,
                    **options) -> Controller:
    """A controller by name (module docstring), built from ``resolve(name, arm, scenario, preset, options)``.

    ``options`` are partial settings: for a baseline its constructor's keyword names (``K``,
    ``gamma``, ...), for the NF controllers the law's fields (``sigma``, ``rate_scale``, ``xhat0``,
    ...), ``identify`` (a dict) and the terms (:func:`~nf_pin.controllers.resolve.legacy_nf_options`),
    plus ``cache`` (see :func:`~nf_pin.identification.nf_model`). ``preset``: an NF preset's name or
    a partial settings dict (a preset file's ``[settings]``). ``model``: a TSModel, an identification
    result or a path to a saved model, checked by :func:`check_model` (``force`` uses another arm's
    model all the same). The controller keeps its settings in ``resolved_settings``.

    Parameters
    ----------
    name : str
        A controller of the registry (:data:`~nf_pin.controllers.registry.CONTROLLERS`).
    arm : Arm
        The nominal arm (what the controller is allowed to know).
    scenario : Scenario, optional
        The run's scenario; its plant must have as many joints as ``arm``.
    model : TSModel, IdentificationResult or path, optional
        The T-S model of an NF controller (anything :func:`~nf_pin.identification.load_model`
        reads); without one it is identified on ``arm`` through the model cache. A baseline takes
        none.
    force : bool, default False
        Use a model identified on another arm or for another NF variant, with a warning.
    preset : str or dict, optional
        An NF preset's name or a partial settings dict (a preset file's ``[settings]``).
    **options
        Partial settings applied last, plus ``cache`` (bool) for an NF controller's model.

    Returns
    -------
    Controller
        The controller, with its settings in ``resolved_settings``.

    Raises
    ------
    InvalidInputError
        Unknown name or option (the message lists the valid ones), bad values, a scenario or
        model with another number of joints, or a model given to a baseline.
    ModelMismatchError
        ``model`` was identified on another arm or for another NF variant (and ``force`` is
        False).
    """
    spec = controller_spec(name)
    if scenario is not None and scenario.plant.n != arm.n:
        raise InvalidInputError(f"scenario arm has {scenario.plant.n} joints, the nominal arm {arm.n}")
    cache = options.pop("cache", True) if spec.needs_model else True
    settings = resolve(name, arm, scenario, preset=preset, overrides=options)
    if isinstance(settings, NFSettings):
        ts = load_model(model)
        if ts is None:
            ts = nf_model(arm, cache=cache, **settings.identify.to_dict())  # the same keys as identify(settings=...)
        if ts.n != arm.n:
            raise InvalidInputError(f"the T-S model has {ts.n} joints, arm '{arm.name}' has {arm.n}")
        if model is not None:  # a model identified as these settings ask suits them, whatever the variant's own
            check_model(ts, arm, controller=None if _records_method(ts, settings.identify.method()) else name,
                        force=force)
        controller = spec.build(arm, scenario, ts, settings)
    else:
        if model is not None:
            raise InvalidInputError(f"controller {name!r} takes no T-S model (only the NF controllers do)")
        try:
            controller = spec.build(arm, scenario, None, dict(settings.options))
        except TypeError as exc:  # an option the constructor does not take
            raise InvalidInputError(f"bad option for controller {name!r}: {exc}") from None
    if not isinstance(getattr(controller, "resolved_settings", None), NFSettings):  # an NF builder's completed ones
        controller.resolved_settings = settings
    controller.settings_given = _given(preset, options)
    return controller


def _given(preset, options: dict) -> dict:
    """What the caller set over the resolved defaults, flat (``identify.kappa``): the preset's name or
    its fields, then the options; the controller's ``repr`` shows these (scikit-learn style)."""
    given: dict = {}

    def flat(prefix: str, value) -> None:
        if isinstance(value, dict):
            for key, item in value.items():
                flat(f"{prefix}.{key}" if prefix else str(key), item)
        else:
            given[prefix] = value.tolist() if isinstance(value, np.ndarray) else value

    if isinstance(preset, str):
        given["preset"] = preset
    elif preset:
        flat("", dict(preset))
    flat("", {k: v for k, v in options.items() if k not in ("model", "force")})
    return given
