"""A realistic plant, as options of the simulated arm: actuator saturation, measurement noise, friction.

The paper simulates Eq. (3) as it is: unlimited torques, exact measurements of ``(q, q')``, no
friction. Each effect is an option, applied to the simulated plant only (the controllers are
built on the nominal arm and are not told):

- ``torque_limit``: ``"urdf"`` (the URDF's ``<limit effort>``, :attr:`~nf_pin.arm.Arm.effort_limits`),
  ``"none"``/None, one number for every joint or one per joint: the torque the actuators apply is
  ``clip(u, -limit, limit)`` (:func:`resolve_torque_limit`);
- ``noise``: the standard deviation of a zero-mean Gaussian error on ``q`` and ``q'`` (rad,
  rad/s; m, m/s) seen by the controller only, one draw per instant ``k dt / 2`` of the RK4 grid,
  seeded;
- ``friction``: viscous + Coulomb per joint (:class:`~nf_pin.arm.JointFriction`), the ``F(q, q')``
  term of Eq. (3) (:func:`with_friction`).

The CLI spellings are parsed here once (:func:`parse_torque_limit`, :func:`parse_friction`).
:class:`PlantSettings` holds the four of them for one run: the CLI, ``nf-pin reproduce``'s
config, the batch runner's :class:`~nf_pin.runner.Job` and sweep points all carry this one object.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from nf_pin.arm import JointFriction
from nf_pin.checks import number, whole_number
from nf_pin.exceptions import InvalidInputError

__all__ = ["PlantSettings", "resolve_torque_limit", "parse_torque_limit", "parse_friction", "with_friction",
           "describe_torque_limit"]


def parse_torque_limit(text: str):
    """``urdf`` | ``none`` | ``V`` | ``V1,V2,...`` (the CLI's ``--torque-limit``) -> ``"urdf"``, None, float, tuple.

    Parameters
    ----------
    text : str
        The option's text.

    Returns
    -------
    str, None, float or tuple of float
        ``"urdf"``, None for ``none``, one limit, or one limit per joint (N m or N).

    Raises
    ------
    InvalidInputError
        Text that is none of these.
    """
    text = str(text).strip()
    if text.lower() in ("urdf", "none"):
        return None if text.lower() == "none" else "urdf"
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise InvalidInputError(f"--torque-limit must be urdf, none, a number or one number per joint "
                                f"(V1,V2,...), got {text!r}") from None
    return values[0] if len(values) == 1 else values


def resolve_torque_limit(spec, arm) -> np.ndarray | None:
    """Per-joint limits (n,) for ``spec`` (see the module docstring), or None for no saturation.

    A joint whose URDF gives no positive finite effort is left unlimited (``inf``); ``"urdf"`` on an
    arm with no limit at all is an error (saturation would silently do nothing).

    Parameters
    ----------
    spec : str, float, sequence of float or None
        ``"urdf"``, ``"none"``, None, the text :func:`parse_torque_limit` reads, one limit or one per
        joint.
    arm : Arm
        The plant, whose URDF effort limits ``"urdf"`` reads.

    Returns
    -------
    (n,) array or None
        The limits (N m or N; ``inf``: a joint without one), None for no saturation.

    Raises
    ------
    InvalidInputError
        ``"urdf"`` on an arm without effort limits, the wrong number of values, or a value that is
        not a finite number > 0.
    """
    if spec is None or (isinstance(spec, str) and spec.lower() == "none"):
        return None
    n = arm.n
    if isinstance(spec, str):
        if spec.lower() != "urdf":
            return resolve_torque_limit(parse_torque_limit(spec), arm)
        lim = np.asarray(arm.effort_limits, dtype=float)
        known = np.isfinite(lim) & (lim > 0)
        if not known.any():
            raise InvalidInputError(f"torque_limit 'urdf': arm '{arm.name}' gives no effort limits (<limit effort>); "
                                    "give the limits as numbers")
        return np.where(known, lim, np.inf)
    try:
        values = np.atleast_1d(np.asarray(spec, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise InvalidInputError(f"torque_limit must be 'urdf', 'none' or numbers > 0, got {spec!r}") from None
    if values.size == 1:
        values = np.full(n, values[0])
    if values.shape != (n,):
        raise InvalidInputError(f"torque_limit needs one value or {n} (one per joint of '{arm.name}'), "
                                f"got {values.size}")
    if not np.all(np.isfinite(values) & (values > 0)):
        raise InvalidInputError(f"torque limits must be finite numbers > 0, got {values.tolist()}")
    return values


def describe_torque_limit(spec) -> str:
    """``"urdf"``, ``"none"`` or the numbers, for JSON and reports."""
    if spec is None:
        return "none"
    if isinstance(spec, str):
        return spec.lower()
    return ",".join(f"{float(v):g}" for v in np.atleast_1d(spec))


def parse_friction(text: str) -> tuple:
    """``VISCOUS[:COULOMB]``, each a number or ``V1,V2,...`` (the CLI's ``--friction``) -> (viscous, coulomb).

    Parameters
    ----------
    text : str
        The option's text.

    Returns
    -------
    viscous, coulomb : float or tuple of float
        The coefficients, one or one per joint (``coulomb`` 0 when not given).

    Raises
    ------
    InvalidInputError
        Text not of this form.
    """
    parts = str(text).split(":")
    if len(parts) > 2 or not parts[0].strip():
        raise InvalidInputError(f"--friction must be VISCOUS[:COULOMB] (each a number or V1,V2,...), got {text!r}")
    out = []
    for part in parts + ["0"] * (2 - len(parts)):
        try:
            vals = tuple(float(x) for x in part.split(","))
        except ValueError:
            raise InvalidInputError(f"--friction must be VISCOUS[:COULOMB] (numbers), got {text!r}") from None
        out.append(vals[0] if len(vals) == 1 else vals)
    return out[0], out[1]


def with_friction(arm, viscous=None, coulomb=None):
    """``arm`` with viscous + Coulomb joint friction (None for both: ``arm`` unchanged).

    Parameters
    ----------
    arm : Arm
        The arm.
    viscous : float or sequence of float, optional
        Viscous coefficients, one or one per joint (0 when None).
    coulomb : float or sequence of float, optional
        Coulomb coefficients, one or one per joint (0 when None).

    Returns
    -------
    Arm
        A copy of ``arm`` with the friction (:class:`~nf_pin.arm.JointFriction`), or ``arm``.
    """
    if viscous is None and coulomb is None:
        return arm
    return arm.with_friction(JointFriction.per_joint(arm.n, viscous or 0.0, coulomb or 0.0))


@dataclass(frozen=True)
class PlantSettings:
    """The realistic plant of one run; every field None (or 0) is the paper's plant.

    Attributes
    ----------
    torque_limit : ``"urdf"``, ``"none"``, None, a number or one per joint (N m): actuator saturation.
    noise : float or None, the measurement noise std on ``(q, q')`` seen by the controller.
    noise_seed : int, its seed.
    friction_viscous, friction_coulomb : a number or one per joint, or None: the plant's joint friction.
    """

    torque_limit: str | float | tuple | None = None
    noise: float | None = None
    noise_seed: int = 0
    friction_viscous: float | tuple | None = None
    friction_coulomb: float | tuple | None = None

    def __post_init__(self) -> None:
        if self.noise is not None:
            object.__setattr__(self, "noise", number(self.noise, "noise (a standard deviation)", minimum=0.0))
        object.__setattr__(self, "noise_seed", whole_number(self.noise_seed, "noise_seed"))
        for name in ("torque_limit", "friction_viscous", "friction_coulomb"):
            value = getattr(self, name)
            if isinstance(value, list):  # hashable, as the job that carries it
                object.__setattr__(self, name, tuple(value))

    @classmethod
    def of(cls, mapping) -> PlantSettings:
        """The settings among ``mapping``'s keys (the others are not the plant's).

        Parameters
        ----------
        mapping : mapping
            Keys and values, some of them fields of :class:`PlantSettings`.

        Returns
        -------
        PlantSettings
            The settings from the keys that are fields.
        """
        return cls(**{f.name: mapping[f.name] for f in dataclasses.fields(cls) if f.name in mapping})

    def check(self, arm) -> None:
        """Refuse settings that do not fit ``arm`` (one line), before any work is done.

        Parameters
        ----------
        arm : Arm
            The plant the settings are for.

        Raises
        ------
        InvalidInputError
            A torque limit or friction that does not fit ``arm``.
        """
        resolve_torque_limit(self.torque_limit, arm)
        with_friction(arm, self.friction_viscous, self.friction_coulomb)

    def apply(self, scenario):
        """``(scenario, simulate_keywords)``: the scenario with the friction in its plant, and the run options.

        Parameters
        ----------
        scenario : Scenario
            The run's scenario.

        Returns
        -------
        scenario : Scenario
            The scenario with the friction in its plant (``scenario`` itself without friction).
        simulate_keywords : dict
            The :class:`~nf_pin.simulation.RunOptions` fields for the saturation and the noise, as
            keywords of :func:`~nf_pin.simulation.simulate` (only those set: a paper run has none).
        """
        if self.friction_viscous is not None or self.friction_coulomb is not None:
            scenario = dataclasses.replace(
                scenario, plant=with_friction(scenario.plant, self.friction_viscous, self.friction_coulomb))
        out: dict = {}
        limit = resolve_torque_limit(self.torque_limit, scenario.plant)
        if limit is not None:
            out["torque_limit"] = limit
        if self.noise:
            out.update(noise=float(self.noise), noise_seed=int(self.noise_seed))
        return scenario, out

    def to_dict(self) -> dict:
        """JSON-ready dict of the fields.

        Returns
        -------
        dict
            Every field by name, tuples as lists.
        """
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}
