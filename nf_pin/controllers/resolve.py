r"""The one resolver of a controller's settings: ``resolve(name, arm, scenario, preset) -> settings``.

It is the only code that looks at the arm to decide a setting, and it looks at the arm's physics
only (:func:`nf_pin.controllers.gains.gain_rule`, :func:`nf_pin.controllers.gains.is_paper_arm`),
never at how the arm was named or loaded: ``two_link`` by name and ``urdf/two_link.urdf`` by path
resolve to the same settings.

- NF controllers (:class:`~nf_pin.controllers.settings.NFSettings`): the named preset
  (:data:`~nf_pin.controllers.presets.PRESETS`: ``nf-paper`` the literal reading of every open
  point, docs/readings.md; ``nf`` nf-pin's default, docs/controller.md; ``nf-identified`` the
  default law on the identified model only), the same structure on every arm; the gains ``K``,
  ``r``, ``rates`` from the gain rule as the registry says (``nf``: :func:`~nf_pin.controllers.gains.nf_gain_rule`;
  :attr:`ControllerSpec.gains
  <nf_pin.controllers.registry.ControllerSpec.gains>`); with no preset given, for ``nf`` and
  ``nf-identified``, the ``[settings]`` of a shipped preset tuned on an arm of the same dynamics
  (:func:`matched_preset`: its ``[arm]`` fingerprint matches, never its name); then the preset
  file's and the caller's partial settings, field by field.
- Baselines (:class:`~nf_pin.controllers.settings.BaselineSettings`): their constructor options,
  the PD part's gains and the adaptation gains from the gain rule, then the partial settings.
"""

from __future__ import annotations

import inspect
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from pathlib import Path

from nf_pin.controllers.gains import NF_SLOPE, fingerprint_matches, gain_rule, is_paper_arm, nf_gain_rule
from nf_pin.controllers.presets import PRESETS, preset_settings
from nf_pin.controllers.registry import controller_spec
from nf_pin.controllers.settings import TERMS, BaselineSettings, PaperLaw, check_setting_names, toml_text
from nf_pin.exceptions import InvalidInputError

__all__ = ["resolve", "baseline_option_names", "option_names", "check_option_names", "legacy_nf_options",
           "PresetFile", "PresetMatch", "load_preset_file", "preset_file_text", "preset_path", "matched_preset",
           "SHIPPED_PRESETS", "SHIPPED_PRESETS_DIR"]

#: The tuned presets nf-pin ships (``nf_pin/presets/NAME-ARM.toml``, docs/tuning.md): ``--preset NAME-ARM``.
SHIPPED_PRESETS_DIR = Path(__file__).resolve().parents[1] / "presets"
SHIPPED_PRESETS = tuple(sorted(f.stem for f in SHIPPED_PRESETS_DIR.glob("*.toml")))

#: Option names of ``make_controller`` for the NF controllers that are not settings: the model cache.
_NOT_SETTINGS = ("cache",)


def baseline_option_names(name: str) -> tuple[str, ...]:
    """The constructor options of baseline ``name`` (the keyword names ``make_controller`` takes)."""
    spec = controller_spec(name)
    if spec.constructor is None:
        return ()
    names = [p.name for p in inspect.signature(spec.constructor).parameters.values()
             if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
             and p.name not in ("self", "arm", "model_arm", "n", "name")]
    return tuple(names)


#: ``make_controller``'s NF options in the constructor's spelling that :func:`legacy_nf_options` folds into a term.
_LEGACY_NF_NAMES = ("task_ridge", "task_floor", "gamma_eps", "gamma_bias")


def option_names(name: str) -> tuple[str, ...]:
    """The option names ``make_controller(name, arm, **options)`` takes (empty: not known, none refused).

    Parameters
    ----------
    name : str
        A controller of the registry.

    Returns
    -------
    tuple of str
        A baseline's constructor options (:func:`baseline_option_names`); for an NF controller the
        law's fields, ``identify``, the terms, the constructor spellings :func:`legacy_nf_options`
        reads, and ``cache``.

    Raises
    ------
    InvalidInputError
        If ``name`` is not a controller of the registry.
    """
    if not controller_spec(name).needs_model:
        return baseline_option_names(name)
    return (*(f.name for f in fields(PaperLaw)), "identify", *TERMS, *_LEGACY_NF_NAMES, *_NOT_SETTINGS)


def check_option_names(name: str, options) -> None:
    """Refuse an option controller ``name`` does not take, with the resolver's one line.

    Only the names are checked (no value is read), so a caller can check a spec's options before
    any controller is built.

    Parameters
    ----------
    name : str
        A controller of the registry.
    options : iterable of str
        Option names (a mapping's keys).

    Raises
    ------
    InvalidInputError
        ``unknown setting 'NAME' of CONTROLLER: use one of ...`` (:func:`option_names`), or an
        unknown controller.

    Examples
    --------
    >>> check_option_names("pd", {"K": [100.0, 100.0]})
    >>> check_option_names("pd", {"Kp": 5.0})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    nf_pin.exceptions.InvalidInputError: unknown setting 'Kp' of pd: use one of ...
    """
    known = option_names(name)
    if known:
        check_setting_names(name, list(options), known)


def legacy_nf_options(options: Mapping) -> dict:
    """``make_controller``'s NF keyword options as a partial
    :meth:`~nf_pin.controllers.settings.NFSettings.override` dict.

    The law's fields and ``identify`` (a dict) pass as they are; the terms take their settings' form
    or the constructor's older spelling: ``initial_weights`` ``"task-nominal"`` / ``"task-model"`` /
    ``"identified"`` (absent) with ``task_ridge``; ``gamma`` ``"whiten"`` / ``"identity"`` / None with
    ``gamma_eps``, ``gamma_bias``; ``leak`` three block values or None; ``warmup`` ``(T_w, phi_0)`` or
    None; ``composite`` a dict or None.
    """
    out: dict = {}
    opts = dict(options)
    terms: dict = {}
    if "initial_weights" in opts:
        iw = opts.pop("initial_weights")
        if iw in (None, False, "identified"):
            terms["initial_weights"] = False
        elif isinstance(iw, str) and iw.startswith("task-"):
            terms["initial_weights"] = {"target": iw[len("task-"):]}
        elif isinstance(iw, (Mapping, bool)):
            terms["initial_weights"] = iw
        else:
            raise InvalidInputError(f"setting initial_weights must be 'identified', 'task-nominal', 'task-model' or a "
                                    f"table, got {iw!r}")
    for legacy, field_name in (("task_ridge", "ridge"), ("task_floor", "floor")):
        if legacy in opts:
            terms.setdefault("initial_weights", {})
            if isinstance(terms["initial_weights"], dict):
                terms["initial_weights"] = {**terms["initial_weights"], field_name: opts.pop(legacy)}
    if "gamma" in opts:
        g = opts.pop("gamma")
        terms["gamma"] = False if g in (None, False) else ({"kind": g} if isinstance(g, str) else g)
    for old, new in (("gamma_eps", "eps"), ("gamma_bias", "bias")):
        if old in opts:
            value = opts.pop(old)
            if terms.get("gamma", {}) is not False:
                terms["gamma"] = {**(terms.get("gamma") or {}), new: value}
    if "leak" in opts:
        leak = opts.pop("leak")
        terms["leak"] = False if leak in (None, False) else (leak if isinstance(leak, (Mapping, bool))
                                                              else {"blocks": leak})
    if "warmup" in opts:
        w = opts.pop("warmup")
        if w in (None, False) or isinstance(w, (Mapping, bool)):
            terms["warmup"] = False if w is None else w
        else:
            try:
                tw, phi0 = w
            except (TypeError, ValueError):
                raise InvalidInputError(f"setting warmup must be (T_w, phi_0) or a table, got {w!r}") from None
            terms["warmup"] = {"time": tw, "phi0": phi0}
    if "composite" in opts:
        c = opts.pop("composite")
        terms["composite"] = False if c is None else c
    out.update(opts)
    out.update(terms)
    return out


def resolve(name: str, arm, scenario=None, preset=None, overrides: Mapping | None = None):
    """The settings of controller ``name`` on the nominal ``arm`` (module docstring).

    Parameters
    ----------
    name : a controller of the registry (:data:`~nf_pin.controllers.registry.CONTROLLERS`).
    arm : the nominal arm (what the controller may know); only its physics are read.
    scenario : the run's scenario or task, or None. No default depends on it: the trajectory-fitted
        terms are built along it when the controller is (the settings name them).
    preset : None (the controller's default: for ``nf`` and ``nf-identified`` a shipped preset of an
        arm of the same dynamics when there is one, :func:`matched_preset`), the name of an NF preset
        (:data:`~nf_pin.controllers.presets.PRESETS`), or a partial settings dict (a preset
        file's ``[settings]`` table) applied over the controller's own preset (``{}``: the
        controller's own preset and gain rule, no shipped preset).
    overrides : a partial settings dict applied last (``make_controller``'s keyword options).

    Returns :class:`~nf_pin.controllers.settings.NFSettings` or
    :class:`~nf_pin.controllers.settings.BaselineSettings`.
    """
    spec = controller_spec(name)
    if spec.gains == "rule" or (spec.gains == "rule-paper" and not is_paper_arm(arm)):
        rule = nf_gain_rule(arm)
    else:
        rule = gain_rule(arm, paper_override=spec.gains in ("paper", "rule-paper"))
    partial: list[Mapping] = []
    base_name = name
    if isinstance(preset, str):
        base_name = preset
    elif isinstance(preset, Mapping):
        partial.append(preset)
    elif preset is not None:
        raise InvalidInputError(f"preset must be a preset name or a settings table, got {preset!r}")
    if overrides:
        partial.append(overrides)
    if spec.needs_model:
        settings = preset_settings(base_name if base_name in PRESETS else name)
        if settings.controller != name:
            settings = replace(settings, controller=name)
        gains: dict = {}
        if spec.gains == "model":  # K and rates from the identified model when built (registry); r the NF rule's
            gains["r"] = (NF_SLOPE,) * int(arm.n)
        else:
            if spec.gain_names is not None:
                gains.update(K=tuple(rule.K.tolist()), r=tuple(rule.r.tolist()))
            if spec.learning_rates:
                gains["rates"] = tuple(rule.rates.tolist())
        settings = settings.override(gains)
        match = matched_preset(name, arm) if preset is None and spec.shipped_defaults else None
        if match is not None:
            settings = replace(settings.override(legacy_nf_options(match.settings)), source=match.reason)
        for part in partial:
            settings = settings.override(legacy_nf_options({k: v for k, v in part.items() if k not in _NOT_SETTINGS}))
        return settings
    if isinstance(preset, str) and preset != name:
        raise InvalidInputError(f"controller {name!r} has no preset {preset!r} (the NF presets are "
                                f"{', '.join(PRESETS)})")
    options: dict = {}
    if spec.gain_names is not None:
        k_name, r_name = spec.gain_names
        options.update({k_name: rule.K, r_name: rule.r})
    if spec.learning_rates:
        options["rates"] = rule.rates
    if spec.adaptation_gain is not None and not rule.paper_arm:
        options["gamma"] = spec.adaptation_gain * rule.adaptation_scale
    settings_b = BaselineSettings(name, options, baseline_option_names(name))
    for part in partial:
        settings_b = settings_b.override(part)
    return settings_b



@dataclass(frozen=True)
class PresetFile:
    """A preset file: ``controller = "NAME"``, a ``[settings]`` table of partial settings (``to_dict()`` form)
    and, when ``nf-pin tune`` wrote it, an ``[arm]`` table: the fingerprint of the arm it was tuned on
    (:func:`~nf_pin.controllers.gains.arm_fingerprint`)."""

    controller: str
    settings: Mapping
    path: str = ""
    arm: Mapping | None = None

    def to_dict(self) -> dict:
        out: dict = {"controller": self.controller, "settings": dict(self.settings)}
        if self.arm is not None:
            out["arm"] = dict(self.arm)
        return out

    def text(self) -> str:
        """The file's TOML text (:func:`~nf_pin.controllers.settings.toml_text`)."""
        return toml_text(self.to_dict())


def preset_file_text(settings) -> str:
    """The preset file of resolved ``settings``: ``nf-pin config ARM --controller NAME --toml`` prints it."""
    table = {k: v for k, v in settings.to_dict().items() if k not in ("controller", "source")}
    return PresetFile(settings.controller, table).text()


def preset_path(name) -> Path:
    """The preset file that ``name`` means: a file, or a shipped preset's name.

    Parameters
    ----------
    name : str or path-like
        A preset file's path, or the name of a shipped preset (:data:`SHIPPED_PRESETS`:
        ``pd-two_link`` or ``pd-two_link.toml``).

    Returns
    -------
    pathlib.Path
        ``name`` when it is a file; else the shipped preset of that name when there is one;
        otherwise ``name`` as given (reading it is then the one-line error).
    """
    p = Path(name)
    if p.is_file():
        return p
    shipped = SHIPPED_PRESETS_DIR / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    return shipped if p.parent == Path() and shipped.is_file() else p


def load_preset_file(path) -> PresetFile:
    """Read a preset file (TOML), or a shipped preset by name (:func:`preset_path`): one-line errors for a
    missing or unreadable file, a bad layout, an unknown controller.

    The settings' values are checked when they are applied (:func:`resolve`), field by field.
    """
    p = preset_path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"cannot read preset file {p}: {exc.strerror if isinstance(exc, OSError) else exc}") \
            from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"preset file {p} is not valid TOML: {exc}") from None
    unknown = [k for k in doc if k not in ("controller", "settings", "arm")]
    if unknown:
        raise InvalidInputError(f"preset file {p}: unknown key {unknown[0]!r} (a preset holds `controller = \"NAME\"`, "
                                "a [settings] table and the [arm] it was tuned on)")
    name = doc.get("controller")
    if not isinstance(name, str):
        raise InvalidInputError(f"preset file {p} needs a top-level `controller = \"NAME\"`")
    controller_spec(name)  # an unknown name: one line listing the controllers
    table = doc.get("settings", {})
    if not isinstance(table, Mapping):
        raise InvalidInputError(f"preset file {p}: `settings` must be a table ([settings])")
    arm = doc.get("arm")
    needed = {"joints", "probes", "mass_matrix", "gravity"}
    if arm is not None and not (isinstance(arm, Mapping) and needed <= set(arm)):
        raise InvalidInputError(f"preset file {p}: `arm` must be a table with joints, probes, mass_matrix and gravity "
                                "(what nf-pin tune records)")
    return PresetFile(name, table, str(p), arm)


@dataclass(frozen=True)
class PresetMatch:
    """A shipped preset applied as a controller's default: its file and why (:func:`matched_preset`)."""

    name: str
    path: str
    settings: Mapping

    @property
    def reason(self) -> str:
        """``preset nf-ur5: the arm's dynamics match``."""
        return f"preset {self.name}: the arm's dynamics match"

    def to_dict(self) -> dict:
        return {"name": self.name, "path": self.path, "reason": self.reason}


@lru_cache(maxsize=256)
def _read_shipped(path: str, mtime_ns: int, size: int) -> PresetFile | None:
    """A shipped preset file, read once per version of it (None: not readable as a preset)."""
    try:
        return load_preset_file(path)
    except InvalidInputError:
        return None


def _shipped_candidates(name: str, folder: Path) -> list[PresetFile]:
    out = []
    for f in sorted(folder.glob(f"{name}-*.toml")):
        try:
            st = f.stat()
        except OSError:
            continue
        pf = _read_shipped(str(f), st.st_mtime_ns, st.st_size)
        if pf is not None and pf.controller == name and pf.arm is not None:
            out.append(pf)
    return out


def matched_preset(name: str, arm, folder=None) -> PresetMatch | None:
    """The shipped preset of controller ``name`` tuned on an arm with ``arm``'s dynamics, or None.

    Looks at ``folder`` (default :data:`SHIPPED_PRESETS_DIR`) for ``NAME-*.toml`` files whose
    ``controller`` is ``name`` and whose ``[arm]`` fingerprint matches ``arm``
    (:func:`~nf_pin.controllers.gains.fingerprint_matches`: ``M(q)``, ``G(q)`` at the recorded
    configurations, relative tolerance 1e-6). A file without ``[arm]`` is never matched; of several
    matches the first by file name is taken. The files are read once (cached by path, time and size).
    """
    where = Path(folder) if folder is not None else SHIPPED_PRESETS_DIR
    for pf in _shipped_candidates(name, where):
        if fingerprint_matches(arm, pf.arm):
            return PresetMatch(Path(pf.path).stem, pf.path, pf.settings)
    return None
