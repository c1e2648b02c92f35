"""Assertions for a user's own test suite: the paper's properties and physical URDF checks.

::

    from nf_pin.testing import assert_physical, assert_properties

    def test_my_arm_is_physical():
        assert_physical("urdf/my_arm.urdf")

    def test_my_arm_satisfies_properties_1_and_2():
        assert_properties("urdf/my_arm.urdf", properties=("symmetry", "positive_definite", "skew_symmetry"),
                          samples=100, velocity_bound=2.0, seed=0)

A failure is one :class:`AssertionError` whose message names the property, the configuration
``(q, q')`` that broke it and the size of the violation. The pytest plugin
(:mod:`nf_pin.testing.plugin`, ``pytest --urdf FILE``) builds one test item per URDF and property
on the same functions.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from nf_pin.arm import Arm
from nf_pin.arm.physical import check_model_physical, physical_problems, read_urdf_root
from nf_pin.arm.urdf import validate_urdf
from nf_pin.exceptions import NfPinError, URDFError
from nf_pin.properties import PROPERTY_NAMES, PropertyCheck, PropertyReport, verify_properties

__all__ = ["PROPERTY_NAMES", "assert_physical", "assert_properties", "failure_message", "load_for_testing",
           "physical_report"]


def load_for_testing(arm_or_path) -> Arm:
    """An :class:`Arm` as given, or loaded from a URDF path / built-in name (mesh warnings silenced).

    Parameters
    ----------
    arm_or_path : Arm, str or Path
        An arm, a URDF path or a built-in arm's name.

    Returns
    -------
    Arm
        The arm.

    Raises
    ------
    NfPinError
        The URDF cannot be loaded (the loader's one-line message).
    """
    if isinstance(arm_or_path, Arm):
        return arm_or_path
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # missing meshes do not matter to the dynamics
        return Arm.load(str(arm_or_path))


def _vector(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v, dtype=float).ravel()) + "]"


def failure_message(arm_name: str, check: PropertyCheck) -> str:
    """One readable line for a failed property: name, where (q, q'), how much, against what.

    Parameters
    ----------
    arm_name : str
        The arm's name.
    check : PropertyCheck
        The failed check (its ``worst`` sample says where, when known).

    Returns
    -------
    str
        The line, its parts joined by ``"; "``.
    """
    parts = [f"arm '{arm_name}': property '{check.name}' does not hold"]
    w = check.worst
    if w:
        where = f"q = {_vector(w['q'])}"
        if w.get("qd") is not None:
            where += f", q' = {_vector(w['qd'])}"
        for key in ("x", "y"):
            if w.get(key) is not None:
                where += f", {key} = {_vector(w[key])}"
        if w.get("joints"):
            where += f" (joints {', '.join(w['joints'])})"
        parts.append(f"at {where}: {w['measure']} = {w['violation']:.6g}")
    if check.tolerance:
        parts.append(f"tolerance {check.tolerance:g}")
    parts.append(check.explanation)
    return "; ".join(parts)


def assert_properties(arm_or_path, properties: Iterable[str] = PROPERTY_NAMES, *, samples: int = 50,
                      velocity_bound=None, seed: int = 0) -> PropertyReport:
    """Assert that the listed properties of :func:`nf_pin.verify_properties` hold on an arm.

    Parameters
    ----------
    arm_or_path : Arm, str or Path
        An :class:`~nf_pin.Arm` (a subclass with its own ``coriolis_matrix`` too), a URDF path or
        a built-in arm name. A URDF that cannot be loaded (not physical, unsupported) fails the
        assertion with the loader's one-line message.
    properties : iterable of str
        Names from :data:`~nf_pin.properties.PROPERTY_NAMES` (default: all of them).
    samples, velocity_bound, seed
        As in :func:`~nf_pin.verify_properties`.

    Returns
    -------
    PropertyReport
        The full report, when every listed property holds.

    Raises
    ------
    AssertionError
        Naming each failed property with the worst ``(q, q')`` and the size of the violation.
    """
    wanted = _property_names(properties)
    try:
        arm = load_for_testing(arm_or_path)
    except NfPinError as exc:
        raise AssertionError(f"{arm_or_path}: cannot check {', '.join(wanted)}: {exc}") from None
    report = verify_properties(arm, samples=samples, velocity_bound=velocity_bound, seed=seed)
    failed = [report[name] for name in wanted if report[name].holds is False]
    if failed:
        raise AssertionError("\n".join(failure_message(report.arm, c) for c in failed))
    return report


def _property_names(properties) -> list[str]:
    names = [properties] if isinstance(properties, str) else list(properties)
    unknown = [p for p in names if p not in PROPERTY_NAMES]
    if unknown or not names:
        raise ValueError(f"unknown propert{'y' if len(unknown) == 1 else 'ies'} {', '.join(map(repr, unknown))}: "
                         f"choose from {', '.join(PROPERTY_NAMES)}")
    return names


def physical_report(urdf: str | Path, *, locked_joints: Sequence[str] = ()) -> list[str]:
    """Every physical problem of the URDF file ``urdf``, one line each (empty: it is physical).

    The XML checks of :func:`nf_pin.arm.physical.physical_problems` (all of them, not only the
    first), then -- when those pass -- loading as :meth:`Arm.from_urdf` does: tree structure,
    Pinocchio's parser, mimic joints, no massless movable subtree, ``M(q)`` positive definite.

    Parameters
    ----------
    urdf : str or Path
        The URDF file.
    locked_joints : sequence of str
        Joints fixed at their neutral position when the arm is loaded.

    Returns
    -------
    list of str
        One line per problem; empty when the arm is physical.
    """
    path = Path(urdf)
    try:
        problems = physical_problems(read_urdf_root(path))
    except URDFError as exc:
        return [str(exc)]
    if problems:
        return problems
    try:
        validate_urdf(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            arm = Arm.from_urdf(path, locked_joints=locked_joints)
        check_model_physical(arm.model, arm.name, *arm.position_limits)
    except NfPinError as exc:
        return [str(exc)]
    return []


def assert_physical(urdf, *, locked_joints: Sequence[str] = ()) -> None:
    """Assert that a URDF describes a physical arm nf-pin can load (see :func:`physical_report`).

    Checks: finite masses >= 0, inertias positive (semi-)definite with the triangle inequality,
    finite origins, non-zero axes of three numbers, ordered finite limits, unique joint names, no
    unlocked mimic joint, every movable joint moving some mass and ``M(q)`` positive definite.
    ``urdf`` is a path, or an :class:`Arm` (its source URDF is checked, or only its model when it
    has none).

    Parameters
    ----------
    urdf : str, Path or Arm
        The URDF file, or an arm.
    locked_joints : sequence of str
        Joints fixed at their neutral position when the arm is loaded.

    Raises
    ------
    AssertionError
        The arm is not physical; the message lists every problem.
    """
    if isinstance(urdf, Arm):
        if urdf.source is None:
            try:
                check_model_physical(urdf.model, urdf.name, *urdf.position_limits)
            except URDFError as exc:
                raise AssertionError(str(exc)) from None
            return
        urdf = urdf.source
    problems = physical_report(urdf, locked_joints=locked_joints)
    if len(problems) == 1:
        raise AssertionError(f"{urdf} is not a physical arm: {problems[0]}")
    if problems:
        raise AssertionError(f"{urdf} is not a physical arm ({len(problems)} problems):\n  "
                             + "\n  ".join(problems))
