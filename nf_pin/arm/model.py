"""The arm: a fixed-base URDF manipulator whose dynamics Pinocchio computes.

Eq. (3) of the paper, ``M(q) q'' + C(q, q') q' + G(q) + F(q, q') = u``, with every term from
Pinocchio: ``M`` by CRBA, ``C`` by :func:`pinocchio.computeCoriolisMatrix` (the
Christoffel-consistent factorisation of Property 2), ``G`` by
:func:`pinocchio.computeGeneralizedGravity`, forward dynamics by ABA and inverse dynamics by
RNEA. ``F`` is an optional user term (friction, unmodelled effects) added on top.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from nf_pin.arm.physical import (
    build_model,
    build_visual_model,
    check_mimic,
    check_model_physical,
    quiet_stderr,
    read_urdf_root,
    urdf_text,
)
from nf_pin.arm.urdf import package_search_dirs, validate_urdf
from nf_pin.checks import number
from nf_pin.exceptions import InvalidInputError, UnknownArmError, URDFError

__all__ = ["Arm", "BUILTIN_ARMS"]

#: The URDF files installed with the package (``nf_pin/arm/shipped``; the repository's top-level ``urdf/``
#: links to them, so a non-editable install finds them too).
SHIPPED_URDF_DIR = Path(__file__).resolve().parent / "shipped"
#: Arms shipped with nf-pin, by name -> URDF file.
SHIPPED_URDFS = {"two_link": SHIPPED_URDF_DIR / "two_link.urdf"}
#: example-robot-data models whose extra (non-arm) joints are locked at their neutral value.
_LOCKED_BY_DEFAULT = {"panda": ("panda_finger_joint1", "panda_finger_joint2")}
#: Built-in names documented for users (any other example-robot-data name works too).
BUILTIN_ARMS = ("two_link", "ur5", "panda")
_TOOL_FRAME_CANDIDATES = ("tool", "tool0", "panda_hand_tcp", "panda_hand", "ee_link", "end_effector")

Friction = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(eq=False)
class Arm:
    """A fixed-base n-DOF arm with its Pinocchio model.

    Build one with :meth:`Arm.from_urdf` or :meth:`Arm.load`; do not call the constructor.

    Attributes
    ----------
    model : pinocchio.Model
        The kinematic/dynamic model (``nq == nv == n``).
    name : str
        A short name (built-in name or URDF robot name).
    visual_model : pinocchio.GeometryModel or None
        Visual geometry (meshes or primitives) when the URDF's geometry could be loaded.
    tool_frame : str
        The frame at the tool tip (payloads attach there).
    friction : callable or None
        Optional ``F(q, v) -> (n,)`` term of Eq. (3), e.g. viscous friction or a disturbance.
    source : Path or None
        The URDF file the arm was read from.
    payload : float
        Extra point mass (kg) added at the tool frame by :meth:`with_payload`.
    builtin : str or None
        The built-in name the arm was loaded by (``Arm.load("two_link")`` gives ``"two_link"``,
        kept by :meth:`with_payload`); None for an arm read from a user's URDF path. The default
        gains of the paper's arm key on it (:func:`nf_pin.controllers.gains.gain_rule`).
    """

    model: pin.Model
    name: str
    visual_model: pin.GeometryModel | None = None
    tool_frame: str = ""
    friction: Friction | None = None
    source: Path | None = None
    payload: float = 0.0
    builtin: str | None = None
    data: pin.Data = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.model.nq != self.model.nv:
            raise URDFError(
                f"arm '{self.name}' has nq={self.model.nq} != nv={self.model.nv} (a continuous, spherical "
                "or free-flyer joint): nf-pin handles fixed-base arms with revolute and prismatic joints")
        if self.model.nv == 0:
            raise URDFError(f"arm '{self.name}' has no movable joint: nothing to control")
        self.data = self.model.createData()
        if not self.tool_frame:
            self.tool_frame = _guess_tool_frame(self.model)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path: str | Path, *, locked_joints: Sequence[str] = (),
                  package_dirs: Sequence[str | Path] | None = None, name: str | None = None) -> Arm:
        """Load an arm from a URDF file.

        The file is validated with yourdfpy first (see :func:`nf_pin.arm.urdf.validate_urdf`), so a
        broken file gives a one-line :class:`URDFError` instead of a parser trace. ``continuous``
        joints are read as ``revolute`` joints with limits [-pi, pi] (their angle is one
        coordinate, as the paper's q is).

        Parameters
        ----------
        path : str or Path
            The URDF file.
        locked_joints : sequence of str
            Joints fixed at their neutral position (for example a gripper's fingers).
        package_dirs : sequence of str or Path, optional
            Folders where ``package://`` mesh paths are looked up (the file's folder is always one).
        name : str, optional
            The arm's name (default: the URDF's robot name, else the file name).

        Returns
        -------
        Arm

        Raises
        ------
        URDFError
            The file is missing, unreadable, not a fixed-base arm of revolute and prismatic joints,
            or not physical (a massless subtree, M(q) not positive definite).
        """
        path = Path(path)
        urdf = validate_urdf(path)
        check_mimic(read_urdf_root(path), path, locked_joints)
        xml = _revolute_xml(urdf, path)
        dirs = [str(d) for d in package_search_dirs(path, package_dirs or ())]  # Pinocchio's package_dirs
        model = build_model(xml, path)  # urdfdom's C++ messages captured, one-line URDFError
        visual, missing = build_visual_model(model, xml, path, dirs)
        if missing:  # the arm still works; the visuals that can be drawn are kept
            warnings.warn(f"{path}: {len(missing)} mesh file(s) not found ({', '.join(missing[:3])}"
                          f"{', ...' if len(missing) > 3 else ''}): drawing the other visuals", stacklevel=2)
        robot_name = name or urdf.robot.name or path.stem
        return cls._finish(model, visual, robot_name, locked_joints, source=path)

    @classmethod
    def load(cls, name: str, *, locked_joints: Sequence[str] = ()) -> Arm:
        """Load a built-in arm by name, or any URDF when ``name`` is a path to one.

        ``two_link`` is the arm shipped in ``urdf/two_link.urdf`` (the project's version of the
        paper's arm); ``ur5``, ``panda`` (arm only: finger joints locked) and any other fixed-base
        example-robot-data model are loaded from example-robot-data.

        Parameters
        ----------
        name : str or Path
            A built-in name (:data:`BUILTIN_ARMS`), another example-robot-data arm, or a URDF path.
        locked_joints : sequence of str
            The CLI's ``--lock-joints NAME ...``: joints fixed at their neutral position, **in
            addition to** the ones the name locks by default (the Panda's two fingers stay locked;
            an arm loaded by path locks only these).

        Returns
        -------
        Arm

        Raises
        ------
        UnknownArmError
            ``name`` is neither a known arm nor an existing file (the message suggests close names).
        URDFError
            A locked joint the arm does not have, every joint locked, or a URDF that is not a
            physical fixed-base arm.

        Examples
        --------
        >>> arm = Arm.load("two_link")
        >>> arm.n, arm.joint_names
        (2, ['joint1', 'joint2'])
        """
        if not isinstance(name, (str, Path)) or not str(name):
            raise UnknownArmError("arm name must be a non-empty string (a built-in name or a URDF path)")
        if isinstance(locked_joints, str):  # one name, not its letters
            locked_joints = (locked_joints,)
        extra = tuple(dict.fromkeys(str(j) for j in locked_joints or ()))
        key = str(name)
        if key in SHIPPED_URDFS:
            arm = cls.from_urdf(SHIPPED_URDFS[key], name=key, locked_joints=extra)
            arm.builtin = key
            return arm
        if key.endswith(".urdf") or Path(key).is_file():  # a folder named like an arm is not its URDF
            return cls.from_urdf(key, locked_joints=extra)
        import example_robot_data as erd

        if key not in erd.robots_loader.ROBOTS:
            import difflib

            close = difflib.get_close_matches(key, list(erd.robots_loader.ROBOTS) + list(SHIPPED_URDFS), n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise UnknownArmError(
                f"unknown arm '{key}'{hint}: use a path to a .urdf file, one of {', '.join(BUILTIN_ARMS)}, or another "
                "example-robot-data arm name (e.g. ur3, ur10, xarm7, z1, kinova)")
        with quiet_stderr():
            robot = erd.load(key)
        model = robot.model
        if model.njoints > 1 and model.joints[1].shortname() in ("JointModelFreeFlyer", "JointModelPlanar"):
            raise UnknownArmError(f"'{key}' is a floating-base robot; nf-pin needs a fixed-base arm (try ur5, panda)")
        urdf_path = getattr(robot, "urdf", None)
        if model.nq != model.nv and urdf_path:  # continuous joints: read them as revolute, as from_urdf does
            model = build_model(_revolute_xml(validate_urdf(urdf_path), Path(urdf_path)), urdf_path)
        locks = tuple(dict.fromkeys(_LOCKED_BY_DEFAULT.get(key, ()) + extra))
        arm = cls._finish(model, robot.visual_model, key, locks, source=Path(urdf_path) if urdf_path else None)
        arm.builtin = key
        return arm

    @classmethod
    def _finish(cls, model, visual, name, locked_joints, *, source) -> Arm:
        locked_joints = tuple(dict.fromkeys(locked_joints))
        if locked_joints:
            movable = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv > 0]
            unknown = [j for j in locked_joints if not model.existJointName(j)]
            if unknown:
                raise URDFError(f"cannot lock joint(s) {', '.join(map(repr, unknown))}: arm '{name}' has the joints "
                                f"{', '.join(movable)}")
            if all(j in locked_joints for j in movable):
                raise URDFError(f"cannot lock every joint of arm '{name}' ({', '.join(movable)}): at least one "
                                "must move")
            ids = [model.getJointId(j) for j in locked_joints]
            q_ref = pin.neutral(model)
            if visual is not None:
                model, visual = pin.buildReducedModel(model, visual, ids, q_ref)
            else:
                model = pin.buildReducedModel(model, ids, q_ref)
        arm = cls(model=model, name=name, visual_model=visual, source=source)
        check_model_physical(arm.model, name, *arm.position_limits)  # no massless subtree, M(q) positive definite
        return arm

    def with_payload(self, mass: float, *, frame: str | None = None) -> Arm:
        """A new arm with an extra point mass at a frame (the payload of Fig. 4).

        Parameters
        ----------
        mass : float
            The point mass (kg), >= 0.
        frame : str, optional
            The frame it is attached to (default: the tool frame).

        Returns
        -------
        Arm
            A copy of this arm with the mass added; :attr:`payload` sums the masses added.

        Raises
        ------
        InvalidInputError
            A negative or non-numeric mass, or a frame the arm does not have.

        Examples
        --------
        For ``two_link`` the mass is added at the tip of link 2, so 4 kg gives the paper's
        m2 = 10.25 kg case (Fig. 4):

        >>> Arm.load("two_link").with_payload(4.0)
        Arm('two_link', n=2 (RR), mass=20.25 kg, payload=4 kg)
        """
        mass = number(mass, "payload mass", unit="kg")
        if mass < 0:
            raise InvalidInputError(f"payload mass must be >= 0 kg, got {mass}")
        frame = frame or self.tool_frame
        if not self.model.existFrame(frame):
            raise InvalidInputError(f"arm '{self.name}' has no frame '{frame}' to attach a payload to")
        model = pin.Model(self.model)
        f = model.frames[model.getFrameId(frame)]
        point = pin.Inertia(mass, f.placement.translation.copy(), np.zeros((3, 3)))
        model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + point
        return Arm(model=model, name=self.name, visual_model=self.visual_model, tool_frame=self.tool_frame,
                   friction=self.friction, source=self.source, payload=self.payload + mass, builtin=self.builtin)

    def with_mass_scale(self, scale) -> Arm:
        """A new arm whose links' masses and rotational inertias about their COM are times ``scale``.

        ``scale``: one number for every link, or one per joint (the link the joint moves, with the
        bodies fixed to it). The COM stays where it is: link ``i``'s spatial inertia becomes
        ``(s_i m_i, c_i, s_i I_i)``; a payload already added (:meth:`with_payload`) is part of its
        link and is scaled too, so scale first.

        Parameters
        ----------
        scale : float or array_like of n floats
            Factor (> 0) of every link's mass and rotational inertia, or one factor per joint.

        Returns
        -------
        Arm
            The scaled arm (same name, visuals, tool frame, friction and payload record).

        Raises
        ------
        InvalidInputError
            If ``scale`` has neither one nor ``n`` values, or a value is not finite and > 0.

        Examples
        --------
        >>> arm = Arm.load("two_link")
        >>> round(arm.with_mass_scale(2.0).total_mass / arm.total_mass, 6)
        2.0
        """
        values = np.atleast_1d(np.asarray(scale, dtype=float)).ravel()
        if values.size == 1:
            values = np.full(self.n, values[0])
        if values.shape != (self.n,):
            raise InvalidInputError(f"mass scale needs one value or {self.n} (one per link of '{self.name}'), "
                                    f"got {values.size}")
        if not np.all(np.isfinite(values) & (values > 0)):
            raise InvalidInputError(f"mass scale must be finite numbers > 0, got {values.tolist()}")
        model = pin.Model(self.model)
        for j in range(1, model.njoints):
            if model.joints[j].nv == 0:
                continue
            s = float(values[model.joints[j].idx_v])
            old = model.inertias[j]
            model.inertias[j] = pin.Inertia(s * old.mass, old.lever.copy(), s * old.inertia.copy())
        return Arm(model=model, name=self.name, visual_model=self.visual_model, tool_frame=self.tool_frame,
                   friction=self.friction, source=self.source, payload=self.payload, builtin=self.builtin)

    def with_friction(self, friction: Friction | None) -> Arm:
        """A new arm whose Eq. (3) includes a term ``F(q, v)``.

        Parameters
        ----------
        friction : callable or None
            ``F(q, v) -> (n,)`` torques (e.g. :class:`nf_pin.arm.JointFriction`); ``None`` removes
            the term.

        Returns
        -------
        Arm

        Raises
        ------
        InvalidInputError
            ``friction`` is neither callable nor ``None``.
        """
        if friction is not None and not callable(friction):
            raise InvalidInputError("friction must be a callable F(q, v) -> array of n torques, or None")
        return Arm(model=self.model, name=self.name, visual_model=self.visual_model, tool_frame=self.tool_frame,
                   friction=friction, source=self.source, payload=self.payload, builtin=self.builtin)

    # ------------------------------------------------------------------ description
    @property
    def n(self) -> int:
        """Number of joints (degrees of freedom)."""
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        """Names of the movable joints, in the order of q."""
        return [self.model.names[j] for j in range(1, self.model.njoints) if self.model.joints[j].nv > 0]

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint limits; unbounded or absent limits read as [-pi, pi]."""
        lo = np.array(self.model.lowerPositionLimit, dtype=float)
        hi = np.array(self.model.upperPositionLimit, dtype=float)
        bad = ~np.isfinite(lo) | ~np.isfinite(hi) | (hi <= lo) | (np.abs(lo) > 1e6) | (np.abs(hi) > 1e6)
        lo[bad], hi[bad] = -np.pi, np.pi
        return lo, hi

    @property
    def velocity_limits(self) -> np.ndarray:
        """Joint velocity limits from the URDF (rad/s or m/s)."""
        return np.array(self.model.velocityLimit, dtype=float)

    @property
    def effort_limits(self) -> np.ndarray:
        """Joint effort limits from the URDF (N m or N)."""
        return np.array(self.model.effortLimit, dtype=float)

    @property
    def is_revolute(self) -> np.ndarray:
        """Boolean per joint: True for revolute joints, False for prismatic ones."""
        out = []
        for j in range(1, self.model.njoints):
            jm = self.model.joints[j]
            if jm.nv == 0:
                continue
            out.append("JointModelP" not in jm.shortname())
        return np.array(out, dtype=bool)

    def random_configurations(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Configurations drawn uniformly within the joint limits (:attr:`position_limits`).

        Parameters
        ----------
        count : int
            How many.
        rng : numpy.random.Generator
            The generator drawn from.

        Returns
        -------
        (count, n) array
        """
        lo, hi = self.position_limits
        return rng.uniform(lo, hi, size=(int(count), self.n))

    def check_vector(self, value, label: str) -> np.ndarray:
        """A vector of one number per joint, checked.

        Parameters
        ----------
        value : array_like
            The vector.
        label : str
            Its name in the error message (``q``, ``tau``, ...).

        Returns
        -------
        (n,) float array

        Raises
        ------
        InvalidInputError
            ``value`` is not n finite numbers.
        """
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"{label} must be a vector of {self.n} numbers") from None
        if arr.shape != (self.n,):
            raise InvalidInputError(
                f"{label} must have {self.n} entries (one per joint of '{self.name}'), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{label} has non-finite entries: {arr.tolist()}")
        return arr

    # ------------------------------------------------------------------ dynamics, Eq. (3)
    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia matrix ``M(q)`` of Eq. (3) (CRBA), full and symmetric.

        Parameters
        ----------
        q : (n,) array_like
            Joint positions.

        Returns
        -------
        (n, n) array
            Symmetric positive definite (Property 1).

        Raises
        ------
        InvalidInputError
            ``q`` is not n finite numbers.

        Examples
        --------
        The two-link arm stretched out: ``M11 = m1 l1^2 + m2 (l1 + l2)^2 + I1 + I2``.

        >>> Arm.load("two_link").mass_matrix([0.0, 0.0]).round(2)
        array([[35.02, 12.51],
               [12.51,  6.26]])
        """
        q = self.check_vector(q, "q")
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T

    def coriolis_matrix(self, q, v) -> np.ndarray:
        """Coriolis matrix ``C(q, v)`` of Eq. (3), built from the Christoffel symbols.

        With this choice ``M'(q) - 2 C(q, v)`` is skew-symmetric (Property 2).

        Parameters
        ----------
        q, v : (n,) array_like
            Joint positions and velocities.

        Returns
        -------
        (n, n) array

        Raises
        ------
        InvalidInputError
            ``q`` or ``v`` is not n finite numbers.

        Examples
        --------
        >>> Arm.load("two_link").coriolis_matrix([0.0, 0.5], [1.0, 0.0]).round(3)
        array([[ 0.   , -2.996],
               [ 2.996,  0.   ]])
        """
        q, v = self.check_vector(q, "q"), self.check_vector(v, "v")
        return pin.computeCoriolisMatrix(self.model, self.data, q, v).copy()

    def gravity(self, q) -> np.ndarray:
        """Gravity torque ``G(q)`` of Eq. (3).

        Parameters
        ----------
        q : (n,) array_like
            Joint positions.

        Returns
        -------
        (n,) array

        Raises
        ------
        InvalidInputError
            ``q`` is not n finite numbers.

        Examples
        --------
        The two-link arm horizontal: ``G1 = (m1 + m2) g l1 + m2 g l2``, ``G2 = m2 g l2``.

        >>> Arm.load("two_link").gravity([0.0, 0.0]).round(2)
        array([220.73,  61.31])
        """
        q = self.check_vector(q, "q")
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def nonlinear_effects(self, q, v) -> np.ndarray:
        """``C(q, v) v + G(q)`` (RNEA with zero acceleration), without ``F``.

        Parameters
        ----------
        q, v : (n,) array_like
            Joint positions and velocities.

        Returns
        -------
        (n,) array

        Raises
        ------
        InvalidInputError
            ``q`` or ``v`` is not n finite numbers.
        """
        q, v = self.check_vector(q, "q"), self.check_vector(v, "v")
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def external_torque(self, q, v) -> np.ndarray:
        """The ``F(q, v)`` term of Eq. (3) (zeros when the arm has none).

        Parameters
        ----------
        q, v : (n,) array_like
            Joint positions and velocities.

        Returns
        -------
        (n,) array

        Raises
        ------
        InvalidInputError
            The arm's friction callable returned something else than n torques.
        """
        if self.friction is None:
            return np.zeros(self.n)
        f = np.asarray(self.friction(q, v), dtype=float)
        if f.shape != (self.n,):
            raise InvalidInputError(f"friction F(q, v) must return {self.n} torques, got shape {f.shape}")
        return f

    def forward_dynamics(self, q, v, tau) -> np.ndarray:
        """Joint accelerations ``q''`` of Eq. (3) for a torque (ABA).

        Parameters
        ----------
        q, v : (n,) array_like
            Joint positions and velocities.
        tau : (n,) array_like
            Joint torques ``u``.

        Returns
        -------
        (n,) array
            ``M(q)^-1 (tau - C(q, v) v - G(q) - F(q, v))``.

        Raises
        ------
        InvalidInputError
            An argument is not n finite numbers.

        Examples
        --------
        Holding the arm against gravity leaves it at rest:

        >>> arm = Arm.load("two_link")
        >>> q = [0.3, -0.7]
        >>> bool(abs(arm.forward_dynamics(q, [0.0, 0.0], arm.gravity(q))).max() < 1e-9)
        True
        """
        q, v, tau = self.check_vector(q, "q"), self.check_vector(v, "v"), self.check_vector(tau, "tau")
        if self.friction is not None:
            tau = tau - self.external_torque(q, v)
        return pin.aba(self.model, self.data, q, v, tau).copy()

    def inverse_dynamics(self, q, v, a) -> np.ndarray:
        """Torque ``u`` of Eq. (3) that produces an acceleration at a state (RNEA, plus ``F``).

        Parameters
        ----------
        q, v : (n,) array_like
            Joint positions and velocities.
        a : (n,) array_like
            Joint accelerations.

        Returns
        -------
        (n,) array
            ``M(q) a + C(q, v) v + G(q) + F(q, v)``.

        Raises
        ------
        InvalidInputError
            An argument is not n finite numbers.
        """
        q, v, a = self.check_vector(q, "q"), self.check_vector(v, "v"), self.check_vector(a, "a")
        tau = pin.rnea(self.model, self.data, q, v, a).copy()
        if self.friction is not None:
            tau += self.external_torque(q, v)
        return tau

    def state_derivative(self, x, u) -> np.ndarray:
        """State form of Eqs. (4)-(5): ``x' = A x + f(x) + B(x) u`` with ``x = (q, q')``.

        Parameters
        ----------
        x : (2n,) array_like
            The state, positions then velocities.
        u : (n,) array_like
            Joint torques.

        Returns
        -------
        (2n,) array
            ``(q', q'')``.

        Raises
        ------
        InvalidInputError
            ``x`` is not 2n numbers or ``u`` not n finite numbers.
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (2 * self.n,):
            raise InvalidInputError(f"state x must have {2 * self.n} entries (q then v), got shape {x.shape}")
        q, v = x[: self.n], x[self.n:]
        return np.concatenate([self.check_vector(v, "v"), self.forward_dynamics(q, v, u)])

    def tool_position(self, q) -> np.ndarray:
        """Position of the tool frame in the world (forward kinematics).

        Parameters
        ----------
        q : (n,) array_like
            Joint positions.

        Returns
        -------
        (3,) array
            Metres, in the world frame.

        Raises
        ------
        InvalidInputError
            ``q`` is not n finite numbers.

        Examples
        --------
        >>> Arm.load("two_link").tool_position([0.0, 0.0]).round(3)
        array([2., 0., 0.])
        """
        q = self.check_vector(q, "q")
        fid = self.model.getFrameId(self.tool_frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].translation.copy()

    def __repr__(self) -> str:
        kinds = "".join("R" if r else "P" for r in self.is_revolute)
        extra = f", payload={self.payload:g} kg" if self.payload else ""
        extra += ", friction" if self.friction is not None else ""
        return f"Arm({self.name!r}, n={self.n} ({kinds}), mass={self.total_mass:.4g} kg{extra})"

    @property
    def total_mass(self) -> float:
        """Sum of the link masses (payload included), kg."""
        return float(sum(self.model.inertias[j].mass for j in range(1, self.model.njoints)))

    def summary(self) -> str:
        """A few readable lines: source, joints with limits, link masses, tool frame.

        Returns
        -------
        str
            For ``print(arm.summary())``; ``repr(arm)`` is its first line.
        """
        lo, hi = self.position_limits
        src = str(Path(self.source).resolve()) if self.source else "built in"
        lines = [f"{self!r}", f"  source: {src}; tool frame {self.tool_frame!r}"]
        masses = [float(self.model.inertias[j].mass) for j in range(1, self.model.njoints)]
        for k, name in enumerate(self.joint_names):
            kind = "revolute" if self.is_revolute[k] else "prismatic"
            lines.append(f"  {name:<12} {kind:<9} [{lo[k]:+.3g}, {hi[k]:+.3g}]  |tau| <= {self.effort_limits[k]:.4g}"
                         f"  link mass {masses[k]:.4g} kg")
        return "\n".join(lines)

    def describe(self) -> dict:
        """A JSON-ready summary of the arm.

        Returns
        -------
        dict
            ``name``, ``n``, ``joint_names``, ``position_limits``, ``link_masses``, ``payload``,
            ``tool_frame``, ``source``.
        """
        lo, hi = self.position_limits
        return {
            "name": self.name, "n": self.n, "joint_names": self.joint_names,
            "position_limits": [lo.tolist(), hi.tolist()],
            "link_masses": [float(self.model.inertias[j].mass) for j in range(1, self.model.njoints)],
            "payload": self.payload, "tool_frame": self.tool_frame,
            "source": str(self.source) if self.source else None,
        }


def _guess_tool_frame(model: pin.Model) -> str:
    for cand in _TOOL_FRAME_CANDIDATES:
        if model.existFrame(cand):
            return cand
    return model.frames[len(model.frames) - 1].name


def _revolute_xml(urdf, path: Path) -> str:
    """The URDF as XML, with ``continuous`` joints turned into ``revolute`` ones in [-pi, pi]."""
    text = urdf_text(path)  # decoded as the XML declaration says
    if not any(j.type == "continuous" for j in urdf.robot.joints):
        return text
    import yourdfpy

    for joint in urdf.robot.joints:
        if joint.type == "continuous":
            joint.type = "revolute"
            limit = joint.limit or yourdfpy.Limit(effort=1e3, velocity=1e2)
            limit.lower, limit.upper = -np.pi, np.pi
            joint.limit = limit
    return urdf.write_xml_string()
