"""Reading and validating a user's URDF with yourdfpy before Pinocchio sees it.

Pinocchio's URDF parser answers a broken file with a C++ message on stderr and a generic
``ValueError``; here every problem becomes a one-line :class:`~nf_pin.exceptions.URDFError` that
names the file and what to fix.
"""

from __future__ import annotations

import logging
import os
import xml.etree.ElementTree as ET
from pathlib import Path

from nf_pin.arm.physical import check_physical
from nf_pin.exceptions import URDFError
from nf_pin.limits import URDF_BYTES, URDF_LINKS

__all__ = ["validate_urdf", "continuous_joints", "package_search_dirs", "PACKAGE_DIRS_ENV"]

#: Extra folders for ``package://`` meshes (``os.pathsep``-separated), searched first: the CLI's
#: ``--package-dir DIR`` sets it, so that worker processes search them too.
PACKAGE_DIRS_ENV = "NF_PIN_PACKAGE_DIRS"

_SUPPORTED_JOINTS = {"revolute", "prismatic", "fixed", "continuous"}


def validate_urdf(path: str | Path):
    """Parse ``path`` with yourdfpy and check that it describes a fixed-base serial arm.

    Checks, in order: the file exists and is XML with a ``<robot>`` root; yourdfpy parses it;
    every joint's parent and child link exist; no link has two parent joints; there is at least
    one movable joint; joint types are ones an arm can have (no ``floating``/``planar``).

    Parameters
    ----------
    path : str or Path
        The URDF file.

    Returns
    -------
    yourdfpy.URDF
        The parsed description (no meshes loaded).

    Raises
    ------
    URDFError
        With a one-line message naming the file and the problem.
    """
    import yourdfpy

    p = Path(path)
    if not p.exists():
        raise URDFError(f"URDF file not found: {p} (give a path to an existing .urdf file or a built-in arm name)")
    if not p.is_file():
        raise URDFError(f"{p} is not a file (give a path to a .urdf file)")
    URDF_BYTES.check(p.stat().st_size, asked=f"{p}", fix="give a URDF without huge comments or inline data")
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        raise URDFError(f"{p} is not a URDF: not well-formed XML ({exc})") from None
    except OSError as exc:
        raise URDFError(f"cannot read {p}: {exc.strerror}") from None
    if root.tag != "robot":
        raise URDFError(f"{p} is not a URDF: its root element is <{root.tag}>, expected <robot>")
    URDF_LINKS.check(sum(1 for _ in root.iter("link")), asked=f"{p}", fix="give a smaller URDF")
    check_physical(root, p)  # NaN, negative mass, non-physical inertia, zero axis, inverted limits, ...

    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    try:
        urdf = yourdfpy.URDF.load(str(p), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except Exception as exc:  # yourdfpy raises assorted types on malformed content
        raise URDFError(f"{p} could not be parsed as URDF: {exc}") from None

    robot = urdf.robot
    links = {link.name for link in robot.links}
    if not links:
        raise URDFError(f"{p} defines no <link>: a URDF arm needs links and joints")
    children: dict[str, str] = {}
    for joint in robot.joints:
        if joint.parent not in links:
            raise URDFError(f"{p}: joint '{joint.name}' has parent link '{joint.parent}', which is not defined")
        if joint.child not in links:
            raise URDFError(f"{p}: joint '{joint.name}' has child link '{joint.child}', which is not defined")
        if joint.child in children:
            raise URDFError(
                f"{p}: link '{joint.child}' is the child of two joints ('{children[joint.child]}' and "
                f"'{joint.name}'): a URDF must be a tree")
        children[joint.child] = joint.name
        if joint.type not in _SUPPORTED_JOINTS:
            raise URDFError(
                f"{p}: joint '{joint.name}' is of type '{joint.type}'; nf-pin handles fixed-base arms "
                "with revolute, continuous, prismatic and fixed joints")
    roots = links - set(children)
    if len(roots) != 1:
        raise URDFError(f"{p}: expected one root link, found {len(roots)} ({', '.join(sorted(roots))})")
    if not any(j.type != "fixed" for j in robot.joints):
        raise URDFError(f"{p} has no movable joint: nothing to control")
    return urdf


def continuous_joints(path: str | Path | None) -> frozenset[str]:
    """Names of the ``continuous`` joints of the URDF at ``path`` (empty when there is none or no file).

    nf-pin reads a continuous joint as a revolute one in [-pi, pi] (one angle coordinate); it has
    no position limit to respect, which the limit checks need to know.
    """
    if path is None:
        return frozenset()
    try:
        root = ET.parse(Path(path)).getroot()
    except (ET.ParseError, OSError):
        return frozenset()
    return frozenset(j.get("name", "") for j in root.iter("joint") if j.get("type") == "continuous")


def _example_robot_data_share() -> list[Path]:
    try:
        import example_robot_data as erd
    except ImportError:  # pragma: no cover - a dependency of nf-pin
        return []
    robots = Path(erd.getModelPath("ur_description/urdf/ur5_robot.urdf"))  # .../share/example-robot-data/robots
    return [robots.parent.parent, robots.parent, robots]


def package_search_dirs(path: str | Path, extra=()) -> list[Path]:
    """The folders a ``package://PKG/...`` mesh of the URDF at ``path`` is looked up in, in order.

    As Pinocchio's ``package_dirs`` (``PKG/...`` under each folder): ``extra`` (the CLI's
    ``--package-dir``, and ``$NF_PIN_PACKAGE_DIRS``), the URDF's own folder and each of its
    ancestors (a URDF inside its ROS package, e.g. ``share/example-robot-data/robots/ur_description/urdf``),
    ``$ROS_PACKAGE_PATH``, ``$AMENT_PREFIX_PATH``'s ``share`` folders, and example-robot-data's
    ``share`` folder. Only existing folders, without repeats.
    """
    env = [d for d in os.environ.get(PACKAGE_DIRS_ENV, "").split(os.pathsep) if d]
    here = Path(path).resolve().parent
    dirs = [Path(d) for d in (*extra, *env)] + [here, *here.parents]
    dirs += [Path(d) for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    dirs += [Path(d) / "share" for d in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if d]
    dirs += _example_robot_data_share()
    out: list[Path] = []
    for d in dirs:
        d = d.expanduser()
        if d.is_dir() and d not in out:
            out.append(d)
    return out
