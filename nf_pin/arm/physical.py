"""Physical checks of an arm description, and Pinocchio builds that keep C++ messages off stderr.

A URDF can be well-formed XML and still describe no physical arm: urdfdom drops an ``<inertial>``
it cannot parse and Pinocchio goes on, a NaN propagates into every torque, a link without mass
makes ``M(q)`` of Eq. (3) singular (Property 1 fails). The checks here run on the XML before
Pinocchio sees it, so each problem is one line naming the link or joint:

- ``<mass>``, ``<inertia>`` and every ``<origin>``: finite numbers; mass >= 0;
- the inertia tensor of a link with mass: positive semi-definite with principal moments obeying
  the triangle inequality ``I_1 + I_2 >= I_3`` (true of every rigid body; zero for a point mass);
  a link with zero mass and a non-zero inertia is refused too;
- joints: unique names; revolute and prismatic joints have a ``<limit>`` with ``lower <= upper``
  and finite numbers; ``<axis xyz>`` is three finite numbers, not all zero.

Mimic joints are not unphysical but unsupported: :func:`check_mimic` refuses those not locked.

:func:`check_model_physical` then checks the built model: every movable joint moves some mass and
``M(q)`` is positive definite at the neutral and a few seeded configurations.

Missing meshes do not stop an arm from being simulated: :func:`build_visual_model` keeps the
visuals it can draw and reports the files it could not find (:func:`missing_meshes`).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from nf_pin.exceptions import URDFError

__all__ = ["build_model", "build_visual_model", "check_mimic", "check_model_physical", "check_physical",
           "missing_meshes", "physical_problems", "quiet_stderr", "read_urdf_root", "urdf_text"]

_MOVABLE = ("revolute", "prismatic", "continuous")
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_REL_TOL = 1e-6           # relative tolerance of the inertia tests (CAD exports round to ~6 digits)
_PD_CONFIGS = 3           # seeded random configurations (plus neutral) at which M(q) must be PD


# ---------------------------------------------------------------------- reading


def read_urdf_root(path: str | Path) -> ET.Element:
    """The ``<robot>`` element of ``path``, decoded as its XML declaration says (UTF-8, latin-1, ...)."""
    p = Path(path)
    try:
        return ET.parse(p).getroot()
    except ET.ParseError as exc:
        raise URDFError(f"{p} is not a URDF: not well-formed XML ({exc})") from None
    except OSError as exc:
        raise URDFError(f"cannot read {p}: {exc.strerror}") from None


def urdf_text(path: str | Path) -> str:
    """The URDF as a Python string, decoded by the XML parser (so a latin-1 file reads as latin-1)."""
    return ET.tostring(read_urdf_root(path), encoding="unicode")


# ---------------------------------------------------------------------- XML checks


def physical_problems(root: ET.Element) -> list[str]:
    """Every physical problem of the URDF ``root``, one line each naming the link or joint (empty: none)."""
    problems: list[str] = []
    seen_links: set[str] = set()
    for link in root.findall("link"):
        name = link.get("name", "?")
        if name in seen_links:
            problems.append(f"link '{name}' is defined twice: link names must be unique")
        seen_links.add(name)
        problems += _link_problems(link, f"link '{name}'")
    seen_joints: set[str] = set()
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        if name in seen_joints:
            problems.append(f"joint '{name}' is defined twice: joint names must be unique")
        seen_joints.add(name)
        problems += _joint_problems(joint, f"joint '{name}'")
    return problems


def check_physical(root: ET.Element, path: str | Path) -> None:
    """Raise a one-line :class:`URDFError` for the first of :func:`physical_problems` (if any)."""
    problems = physical_problems(root)
    if problems:
        more = f" (and {len(problems) - 1} more problem{'s' if len(problems) > 2 else ''})" if len(problems) > 1 else ""
        raise URDFError(f"{path}: {problems[0]}{more}")


def _numbers(text: str | None, count: int | None = None) -> list[float] | None:
    if text is None:
        return None
    try:
        values = [float(t) for t in text.split()]
    except ValueError:
        return None
    if count is not None and len(values) != count:
        return None
    return values


def _origin_problems(element: ET.Element | None, where: str) -> list[str]:
    if element is None:
        return []
    out = []
    for attr in ("xyz", "rpy"):
        text = element.get(attr)
        if text is None:
            continue
        values = _numbers(text, 3)
        if values is None:
            out.append(f"{where}: <origin {attr}=\"{text}\"> must be three numbers")
        elif not all(math.isfinite(v) for v in values):
            out.append(f"{where}: <origin {attr}=\"{text}\"> is not finite")
    return out


def _link_problems(link: ET.Element, where: str) -> list[str]:
    out = []
    for tag in ("visual", "collision"):
        for el in link.findall(tag):
            out += _origin_problems(el.find("origin"), f"{where} {tag}")
    inertial = link.find("inertial")
    if inertial is None:
        return out
    out += _origin_problems(inertial.find("origin"), f"{where} inertial")
    mass_el = inertial.find("mass")
    text = None if mass_el is None else mass_el.get("value")
    mass = _numbers(text, 1)
    if mass is None:
        out.append(f"{where}: <inertial> needs <mass value=\"...\"> with one number, got {text!r}")
        return out
    m = mass[0]
    if not math.isfinite(m):
        out.append(f"{where}: mass {text} is not finite")
        return out
    if m < 0:
        out.append(f"{where}: mass {m:g} kg is negative")
        return out
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        out.append(f"{where}: <inertial> has no <inertia ixx=.. ixy=.. ixz=.. iyy=.. iyz=.. izz=../>")
        return out
    values = {}
    for key in _INERTIA_KEYS:
        v = _numbers(inertia_el.get(key), 1)
        if v is None:
            out.append(f"{where}: <inertia {key}=...> is missing or not a number")
            return out
        if not math.isfinite(v[0]):
            out.append(f"{where}: inertia {key}={inertia_el.get(key)} is not finite")
            return out
        values[key] = v[0]
    I = np.array([[values["ixx"], values["ixy"], values["ixz"]],
                  [values["ixy"], values["iyy"], values["iyz"]],
                  [values["ixz"], values["iyz"], values["izz"]]])
    lam = np.linalg.eigvalsh(I)
    scale = max(float(np.abs(lam).max()), 1e-300)
    if m == 0:
        if float(np.abs(I).max()) > 0:
            out.append(f"{where}: mass 0 with a non-zero inertia: a body with inertia has mass (give its mass, "
                       "or set the inertia to 0)")
        return out
    if lam[0] < -_REL_TOL * scale:
        out.append(f"{where}: inertia is not positive definite (principal moments "
                   f"{', '.join(f'{x:.4g}' for x in lam)} kg m^2)")
    elif lam[0] + lam[1] < lam[2] * (1 - _REL_TOL):
        out.append(f"{where}: inertia violates the triangle inequality I1 + I2 >= I3 of a rigid body "
                   f"(principal moments {', '.join(f'{x:.4g}' for x in lam)} kg m^2)")
    return out


def _joint_problems(joint: ET.Element, where: str) -> list[str]:
    out = _origin_problems(joint.find("origin"), where)
    kind = joint.get("type", "")
    if kind not in _MOVABLE:
        return out
    axis = joint.find("axis")
    if axis is not None:
        text = axis.get("xyz")
        values = _numbers(text, 3)
        if values is None:
            out.append(f"{where}: <axis xyz=\"{text}\"> must be three numbers")
        elif not all(math.isfinite(v) for v in values):
            out.append(f"{where}: <axis xyz=\"{text}\"> is not finite")
        elif math.sqrt(sum(v * v for v in values)) < 1e-12:
            out.append(f"{where}: <axis xyz=\"{text}\"> has zero length: give the direction the joint moves along")
    limit = joint.find("limit")
    if kind in ("revolute", "prismatic") and limit is None:
        out.append(f"{where} is {kind} but has no <limit lower=.. upper=.. effort=.. velocity=../> "
                   "(add one, or make a revolute joint 'continuous')")
        return out
    if limit is None:
        return out
    parsed = {}
    for attr in ("lower", "upper", "effort", "velocity"):
        text = limit.get(attr)
        if text is None:
            continue
        v = _numbers(text, 1)
        if v is None:
            out.append(f"{where}: <limit {attr}=\"{text}\"> is not a number")
        elif not math.isfinite(v[0]):
            out.append(f"{where}: <limit {attr}=\"{text}\"> is not finite")
        else:
            parsed[attr] = v[0]
    if kind in ("revolute", "prismatic"):
        for attr in ("effort", "velocity"):
            if limit.get(attr) is None:
                out.append(f"{where}: <limit> has no {attr}=\"...\" (the URDF format requires it)")
        lo, hi = parsed.get("lower", 0.0), parsed.get("upper", 0.0)
        if lo > hi:
            out.append(f"{where}: limits are inverted (lower {lo:g} > upper {hi:g})")
    for attr in ("effort", "velocity"):
        if parsed.get(attr, 0.0) < 0:
            out.append(f"{where}: <limit {attr}=\"{parsed[attr]:g}\"> is negative")
    return out


def check_mimic(root: ET.Element, path: str | Path, locked_joints: Sequence[str] = ()) -> None:
    """One-line :class:`URDFError` for a movable ``<mimic>`` joint not in ``locked_joints``.

    Pinocchio 3-4 builds mimic joints (``mimic=True``) but its ABA refuses them (measured with
    pinocchio 4.1: "This algorithm does not support Joint Mimic type"), and read as independent
    joints they would be simulated wrongly; so they are locked or refused.
    """
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        mimic = joint.find("mimic")
        if mimic is not None and joint.get("type") in _MOVABLE and name not in locked_joints:
            master = mimic.get("joint", "?")
            types = {j.get("name"): j.get("type") for j in root.findall("joint")}
            movable = [j for j, kind in types.items() if kind in _MOVABLE and j not in locked_joints]
            # a gripper's fingers (the joint followed is prismatic too): lock both, if the arm keeps a joint
            both = types.get(master) == "prismatic" and master not in locked_joints and len(movable) > 2
            lock = [master, name] if both else [name]
            what = "it and the joint it follows" if both else "it"
            raise URDFError(
                f"{path}: joint '{name}' is a mimic joint (of '{master}'), which nf-pin does not simulate: lock "
                f"{what} with --lock-joints {' '.join(lock)} (Python: Arm.from_urdf(path, locked_joints={lock!r}))")


# ---------------------------------------------------------------------- model checks


def check_model_physical(model: pin.Model, name: str, lower=None, upper=None) -> None:
    """One-line :class:`URDFError` when a movable joint of ``model`` moves no mass or ``M(q)`` is singular.

    ``M(q)`` (CRBA) must be finite and positive definite (Property 1) at the neutral configuration
    and at a few seeded configurations within ``[lower, upper]`` (default [-pi, pi]); when it is
    not, the joint named is the one with the largest share of the eigenvector of the smallest
    eigenvalue.
    """
    subtree_mass = np.array([float(model.inertias[j].mass) for j in range(model.njoints)])
    for j in range(model.njoints - 1, 0, -1):
        subtree_mass[model.parents[j]] += subtree_mass[j]
    for j in range(1, model.njoints):
        if model.joints[j].nv > 0 and not subtree_mass[j] > 0:
            raise URDFError(
                f"arm '{name}': joint '{model.names[j]}' moves no mass (every link beyond it has zero mass), so "
                f"the mass matrix M(q) is singular: give those links an <inertial>, or lock the joint with "
                f"--lock-joints {model.names[j]}")
    if model.nv == 0:
        return
    lo = np.full(model.nq, -np.pi) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full(model.nq, np.pi) if upper is None else np.asarray(upper, dtype=float)
    rng = np.random.default_rng(0)
    data = model.createData()
    configurations = [np.clip(pin.neutral(model), lo, hi)] + [rng.uniform(lo, hi) for _ in range(_PD_CONFIGS)]
    movable = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv > 0]
    for q in configurations:
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        if not np.all(np.isfinite(M)):
            raise URDFError(f"arm '{name}': the mass matrix M(q) is not finite at q = {np.round(q, 4).tolist()}")
        lam, vec = np.linalg.eigh(M)
        if not lam[0] > 1e-12 * max(float(lam[-1]), 1e-300):
            joint = movable[int(np.argmax(np.abs(vec[:, 0])))] if len(movable) == model.nv else "?"
            raise URDFError(
                f"arm '{name}': the mass matrix M(q) is singular at q = {np.round(q, 4).tolist()} (smallest "
                f"eigenvalue {lam[0]:.3g}, mostly joint '{joint}'): the links beyond joint '{joint}' have no "
                "inertia about its axis; give them a mass or inertia, or lock the joint")


# ---------------------------------------------------------------------- quiet Pinocchio builds


@contextlib.contextmanager
def quiet_stderr() -> Iterator[list[str]]:
    """Redirect file descriptor 2 (C++ ``std::cerr``, urdfdom's console) to a buffer.

    Yields a list that holds the captured text (one string) once the block ends.
    """
    captured: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real fd 2 (embedded interpreters): nothing to silence
        yield captured
        return
    with tempfile.TemporaryFile() as buf:
        os.dup2(buf.fileno(), 2)
        try:
            yield captured
        finally:
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            buf.seek(0)
            captured.append(buf.read().decode("utf-8", "replace"))


def _first_line(text: str) -> str:
    for line in text.splitlines():
        if line.strip():
            return line.strip()
    return ""


def build_model(xml: str, path: str | Path) -> pin.Model:
    """``pinocchio.buildModelFromXML(xml)`` with urdfdom's stderr captured; failure -> one-line URDFError."""
    with quiet_stderr() as err:
        try:
            model = pin.buildModelFromXML(xml)
            failure = None
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with a generic text
            failure = str(exc)
    if failure is not None:
        detail = _first_line(err[0] if err else "") or _first_line(failure)
        raise URDFError(f"Pinocchio could not build a model from {path}: {detail}")
    return model


def _mesh_filename(visual: ET.Element) -> str | None:
    mesh = visual.find("geometry/mesh")
    return None if mesh is None else mesh.get("filename")


def _resolve_mesh(filename: str, base: Path, package_dirs: Sequence[str | Path]) -> Path | None:
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        dirs = [Path(d) for d in package_dirs]
        dirs += [Path(d) for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
        for d in dirs:
            for cand in (d / rest, d.parent / rest, d / rest.split("/", 1)[-1]):
                if cand.is_file():
                    return cand
        return None
    if filename.startswith("file://"):
        filename = filename[len("file://"):]
    p = Path(filename)
    p = p if p.is_absolute() else base / p
    return p if p.is_file() else None


def missing_meshes(root: ET.Element, path: str | Path, package_dirs: Sequence[str | Path] = ()) -> list[str]:
    """The ``<visual>`` mesh file names of ``root`` that cannot be found (relative to the URDF's folder,
    or ``package://`` in ``package_dirs`` and ``ROS_PACKAGE_PATH``), in document order, without repeats."""
    base = Path(path).resolve().parent
    out: list[str] = []
    for visual in root.iter("visual"):
        name = _mesh_filename(visual)
        if name and name not in out and _resolve_mesh(name, base, package_dirs) is None:
            out.append(name)
    return out


def build_visual_model(model: pin.Model, xml: str, path: str | Path,
                       package_dirs: Sequence[str | Path]) -> tuple[pin.GeometryModel | None, list[str]]:
    """The visual geometry, keeping what can be drawn, and the mesh files that could not be found.

    Pinocchio drops every visual (primitives included) when one mesh is missing; here the visuals
    whose mesh is missing are removed from the XML and the rest is built.
    """
    dirs = [str(d) for d in package_dirs]
    root = ET.fromstring(xml)
    missing = missing_meshes(root, path, dirs)
    if missing:
        for link in root.iter("link"):
            for visual in list(link.findall("visual")):
                if _mesh_filename(visual) in missing:
                    link.remove(visual)
        xml = ET.tostring(root, encoding="unicode")
    with quiet_stderr():
        try:
            return pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL, package_dirs=dirs), missing
        except Exception:  # a mesh we resolved but Pinocchio did not (or could not read)
            pass
        for link in root.iter("link"):  # last resort: primitives only
            for visual in list(link.findall("visual")):
                name = _mesh_filename(visual)
                if name is not None:
                    link.remove(visual)
                    if name not in missing:
                        missing.append(name)
        try:
            return pin.buildGeomFromUrdfString(model, ET.tostring(root, encoding="unicode"), pin.GeometryType.VISUAL,
                                               package_dirs=dirs), missing
        except Exception:
            return None, missing
