"""Numerical verification of the paper's assumptions on an arm.

Sec. 2.2 of the paper states two properties of the rigid-body dynamics (3) that the controller's
proof (Appendix A) relies on, Remark 2 claims ``M_G = 1/2 sup ||M'||`` of condition (30) is
bounded, and the Appendix uses ``G^-1 = M(q)``. :func:`verify_properties` checks each of them over
seeded random states of a given arm, with the matrix norm of Eq. (1), ``||A|| = sqrt(tr(A^T A))``
(Frobenius), and where possible against a quantity computed by an independent algorithm:

``symmetry``
    ``M(q) = M(q)^T`` for ``M`` assembled column by column from RNEA (``M e_j = RNEA(q, 0, e_j)``
    without gravity), which, unlike CRBA, does not produce a symmetric matrix by construction;
    it must also agree with CRBA.
``positive_definite``
    Property 1, "positive": the smallest eigenvalue of ``M(q)`` is > 0.
``inertia_bounds``
    Property 1, ``M_m <= ||M(q)|| <= M_M``: the smallest and largest Frobenius norms over the
    samples, with the extreme eigenvalues beside them (``||M||_F >= lambda_max``, so ``M_m`` is
    *not* the eigenvalue bound ``lambda_min`` that (A.6) actually needs).
``skew_symmetry``
    Property 2, ``N = M' - 2C`` skew-symmetric: ``M' = sum_k q'_k dM/dq_k`` by a central finite
    difference of CRBA along ``q'`` with :func:`pinocchio.integrate`, ``C`` from
    :func:`pinocchio.computeCoriolisMatrix`; reports ``max ||N + N^T|| / max(||M'|| + 2||C||)``.
``coriolis_bound``
    Property 2, ``||C(q, q')|| <= C_M ||q'||``. ``C`` is linear in ``q'``, so at one ``q`` the best
    constant is ``C_M(q) = max_{||u||=1} ||C(q, u)||``, the largest singular value of the
    ``n^2 x n`` matrix ``[vec C(q, e_1), ..., vec C(q, e_n)]``. ``C_M`` is its maximum over the
    samples, refined by a local search; the bound is then checked on the random velocities.
``christoffel_identity``
    Property 2, ``C(q, y) x = C(q, x) y`` for random ``x, y``.
``inertia_rate_bound``
    ``M_G = 1/2 sup ||M'||`` of (30). ``M' = sum_k q'_k dM/dq_k`` grows linearly with ``q'``, so
    ``M_G`` is finite only under a velocity bound (Remark 2 leaves it out). ``dM/dq_k`` come
    from Pinocchio's RNEA derivatives (analytic), cross-checked against the finite difference
    above. Reported per unit velocity (largest singular value of ``[vec dM/dq_1, ...]``, over
    ``q``), at the velocity box ``|q'_k| <= V_k`` (exact over ``q'``: a norm of a linear map is
    convex, so its maximum over the box is at a vertex; all ``2^(n-1)`` vertex pairs are tried for
    ``n <= 12``) and for the ball ``||q'|| <= ||V||`` (looser). The box value is the one used for
    condition (30).
``trigonometric_inertia``
    Remark 2's premise that ``M(q)`` contains only trigonometric functions of ``q``: true iff all
    joints are revolute. Shown numerically: ``M(q + 2 pi e_k) = M(q)`` for revolute ``k``; along a
    prismatic coordinate ``M`` is a quadratic polynomial (non-zero second, zero third difference).
``g_inverse_equals_m``
    The Appendix's ``G^-1 = M(q)``: with ``B(x) = [0; M^-1]`` of Eq. (5) and the metric matrix
    ``C = [r, I]`` of Eq. (13), ``G = C B = M^-1`` whatever ``r``. ``M^-1`` is taken from ABA on unit
    torques (zero velocity, no gravity), an algorithm independent of CRBA, ``G`` is formed with a
    random symmetric positive ``r``, and ``G^-1`` is compared with CRBA's ``M``.

Suprema (``C_M``, ``M_G``) are maxima over the samples refined by a bounded Nelder-Mead search
from the best sample: estimates from below of the true suprema, not certified bounds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from nf_pin.checks import whole_number
from nf_pin.exceptions import InvalidInputError
from nf_pin.limits import PROPERTY_SAMPLES, VERIFY_JOINTS
from nf_pin.properties.theorem_condition import gain_condition
from nf_pin.serialize import jsonable

__all__ = ["DEFAULT_VELOCITY_CAP", "PROPERTY_NAMES", "PropertyCheck", "PropertyReport", "verify_properties"]

#: Velocity bound (rad/s, or m/s for prismatic joints) used for a joint whose URDF velocity limit
#: is absent (0 or infinite) or larger than this.
DEFAULT_VELOCITY_CAP = 10.0
#: Names of the entries of a report, in order.
PROPERTY_NAMES = ("symmetry", "positive_definite", "inertia_bounds", "skew_symmetry", "coriolis_bound",
                  "christoffel_identity", "inertia_rate_bound", "trigonometric_inertia", "g_inverse_equals_m")

_FD_STEP = 1e-5          # length of the finite-difference step h ||q'|| in configuration space
_TOL_EXACT = 1e-9        # identities that hold to rounding (symmetry, Christoffel, bounds)
_TOL_FD = 1e-6           # identities checked against a finite difference
_TOL_INVERSE = 1e-8      # G^-1 vs M: inverting M^-1 costs a factor cond(M) of rounding
_MAX_BOX_JOINTS = 12     # above this, 2^(n-1) box vertices are too many; the ball bound is used
_TRIG_SAMPLES = 5        # configurations used to show periodicity / polynomial growth


@dataclass(frozen=True)
class PropertyCheck:
    """One verified property.

    Attributes
    ----------
    name : str
        One of :data:`PROPERTY_NAMES` (or ``gain_condition``).
    holds : bool or None
        Whether the property held on every sample; ``None`` only for a ``gain_condition`` that
        cannot be decided without ``V_max``.
    value : dict or float
        The measured number(s).
    tolerance : float
        Relative tolerance the measured error was held to (0 when the test is a strict inequality).
    explanation : str
        One line: what was measured, against what.
    worst : dict or None
        When the property fails: the sample that broke it most, ``{"q": [...], "qd": [...] or None,
        "violation": float, "measure": str}`` (``to_dict`` includes it only then).
    """

    name: str
    holds: bool | None
    value: dict | float
    tolerance: float
    explanation: str
    worst: dict | None = None

    def to_dict(self) -> dict:
        """JSON-ready fields (numpy scalars and arrays become Python numbers and lists).

        Returns
        -------
        dict
            ``name``, ``holds``, ``value``, ``tolerance``, ``explanation`` and, when known, ``worst``.
        """
        out = {"name": self.name, "holds": self.holds, "value": jsonable(self.value),
               "tolerance": float(self.tolerance), "explanation": self.explanation}
        if self.worst is not None:
            out["worst"] = jsonable(self.worst)
        return out


@dataclass(frozen=True)
class PropertyReport:
    """The result of :func:`verify_properties` on one arm.

    Attributes
    ----------
    arm : str
        Arm name.
    n : int
        Number of joints.
    samples : int
        Number of random states.
    seed : int
        Seed of the random generator.
    velocity_bound : numpy.ndarray
        Per-joint bound ``V_k`` on ``|q'_k|`` the velocities were drawn from (and ``M_G`` is given for).
    properties : list of PropertyCheck
        One entry per property, named as in :data:`PROPERTY_NAMES`.
    """

    arm: str
    n: int
    samples: int
    seed: int
    velocity_bound: np.ndarray
    properties: list[PropertyCheck] = field(default_factory=list)

    @property
    def all_hold(self) -> bool:
        """True when no entry fails (an undecided ``gain_condition``, ``holds is None``, is no failure)."""
        return all(p.holds is not False for p in self.properties)

    def __getitem__(self, name: str) -> PropertyCheck:
        for p in self.properties:
            if p.name == name:
                return p
        raise KeyError(f"no property '{name}' in the report (have: {', '.join(p.name for p in self.properties)})")

    def __repr__(self) -> str:
        failed = [p.name for p in self.properties if p.holds is False]
        verdict = "all hold" if not failed else f"FAIL: {', '.join(failed)}"
        return (f"PropertyReport({self.arm!r}, n={self.n}, {len(self.properties)} properties on {self.samples} "
                f"samples: {verdict})")

    def summary(self) -> str:
        """One line per property: holds / FAILS / undecided and what was measured (``print(report.summary())``).

        Returns
        -------
        str
            The one-line repr, then one line per property.
        """
        marks = {True: "holds    ", False: "FAILS    ", None: "undecided"}
        lines = [repr(self)]
        lines += [f"  {marks[p.holds]} {p.name:<22} {p.explanation}" for p in self.properties]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready report.

        Returns
        -------
        dict
            The arm, its joints, the sampling (samples, seed, velocity bound), ``all_hold`` and each
            property's dict.
        """
        return {"arm": self.arm, "n": self.n, "samples": self.samples, "seed": self.seed,
                "velocity_bound": np.asarray(self.velocity_bound, dtype=float).tolist(),
                "all_hold": self.all_hold, "properties": [p.to_dict() for p in self.properties]}

    def with_gain_condition(self, K, r, V_max: float | None = None) -> PropertyReport:
        """This report plus a ``gain_condition`` entry: Eq. (30) with ``M_G`` at the velocity bound.

        ``V_max = sup_t ||V||`` of Eqs. (27)-(28) is measured along a controller run. Without it
        the entry says whether (30) fails for every ``V_max`` (``K_m <= M_G``, ``holds=False``) or
        else up to which ``V_max`` it would hold (``holds=None``).

        Parameters
        ----------
        K, r : float, (n,) array or (n, n) array
            The controller's gains: one value, the diagonal, or the matrix.
        V_max : float, optional
            ``sup_t ||V||`` measured along a run.

        Returns
        -------
        PropertyReport
            A new report with the ``gain_condition`` entry.

        Raises
        ------
        InvalidInputError
            A gain that is not numbers of one of these shapes.
        """
        K, r = self._gain(K, "K"), self._gain(r, "r")
        rate_bound = self["inertia_rate_bound"].value
        assert isinstance(rate_bound, dict)
        M_G = float(rate_bound["M_G_at_velocity_bound"])
        if V_max is not None:
            gc = gain_condition(K, r, M_G, V_max)
            holds, explanation = gc.holds, gc.explanation
        else:
            gc = gain_condition(K, r, M_G, 0.0)
            if gc.holds:
                holds = None
                explanation = (f"V_max comes from a controller run: pass --v-max or use nf-pin simulate; "
                               f"(30) holds iff V_max < {gc.V_max_limit:.6g}")
            else:
                holds = False
                explanation = f"(30) fails for every V_max: K_m = {gc.K_m:.6g} <= M_G = {gc.M_G:.6g}"
        value = {k: v for k, v in gc.to_dict().items() if k not in ("holds", "explanation")}
        if V_max is None:
            value.update(V_max=None, rhs=None, margin=None)
        entry = PropertyCheck("gain_condition", holds, value, 0.0, explanation)
        kept = [p for p in self.properties if p.name != "gain_condition"]
        return dataclasses.replace(self, properties=kept + [entry])

    def _gain(self, gain, label: str) -> np.ndarray:
        try:
            arr = np.asarray(gain, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"gain {label} must be numbers, got {gain!r}") from None
        ok = arr.ndim == 0 or (arr.ndim == 1 and arr.size in (1, self.n)) or arr.shape == (self.n, self.n)
        if not ok:
            raise InvalidInputError(
                f"gain {label} must be one value, {self.n} diagonal entries or a {self.n}x{self.n} matrix for "
                f"arm '{self.arm}', got shape {arr.shape}")
        return arr


def verify_properties(arm, *, samples: int = 200, velocity_bound=None, seed: int = 0) -> PropertyReport:
    """Check Properties 1-2, Remark 2 and ``G^-1 = M`` on ``arm`` over seeded random states.

    Parameters
    ----------
    arm : nf_pin.arm.Arm
        The arm (its friction term, if any, plays no part: the properties are of ``M`` and ``C``).
    samples : int
        Number of random configurations, drawn uniformly within the joint limits.
    velocity_bound : float or array of n floats, optional
        Bound ``V_k`` on ``|q'_k|``; velocities are drawn uniformly in ``[-V_k, V_k]`` and ``M_G`` is
        reported for this box. Default: the URDF velocity limits, with
        :data:`DEFAULT_VELOCITY_CAP` for a limit that is absent (0 or infinite) or larger.
    seed : int
        Seed of :func:`numpy.random.default_rng`.

    Returns
    -------
    PropertyReport
        One :class:`PropertyCheck` per name of :data:`PROPERTY_NAMES`, in that order.

    Raises
    ------
    InvalidInputError
        ``samples`` not a whole number >= 1, ``seed`` not a whole number >= 0, or a velocity bound
        that is not positive and finite for every joint.
    """
    samples = whole_number(samples, "samples", minimum=1)
    PROPERTY_SAMPLES.check(samples, asked=f"samples {samples}", fix="use fewer samples")
    seed = whole_number(seed, "seed", minimum=0)
    VERIFY_JOINTS.check(arm.n, asked=f"arm '{arm.name}'",
                        fix="check a smaller arm (or lock joints with --lock-joints)")
    V = _resolve_velocity_bound(arm, velocity_bound)
    n = arm.n
    rng = np.random.default_rng(seed)
    Q = arm.random_configurations(samples, rng)
    QD = rng.uniform(-V, V, size=(samples, n))
    X, Y = rng.standard_normal((samples, n)), rng.standard_normal((samples, n))
    A = rng.standard_normal((samples, n, n))
    R = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(n)  # random r = r^T > 0 of Eq. (13)

    k = _Kernels(arm)
    s = _Samples.collect(k, Q, QD, X, Y)
    properties = [
        _symmetry(s), _positive_definite(s), _inertia_bounds(s), _skew_symmetry(s),
        _coriolis_bound(k, s), _christoffel_identity(s), _inertia_rate_bound(k, s, V),
        _trigonometric_inertia(arm, Q[:_TRIG_SAMPLES]), _g_inverse_equals_m(s, R),
    ]
    return PropertyReport(arm=arm.name, n=n, samples=samples, seed=seed, velocity_bound=V, properties=properties)


#: The largest velocity bound V_k accepted (rad/s or m/s): a million, far beyond any actuator.
MAX_VELOCITY_BOUND = 1e6


def _resolve_velocity_bound(arm, velocity_bound=None) -> np.ndarray:
    """The per-joint velocity bound ``V`` of :func:`verify_properties` (see there for the default)."""
    if velocity_bound is None:
        V = np.array(arm.velocity_limits, dtype=float)
        bad = ~np.isfinite(V) | (V <= 0) | (V > DEFAULT_VELOCITY_CAP)
        V[bad] = DEFAULT_VELOCITY_CAP
        return V
    try:
        V = np.broadcast_to(np.asarray(velocity_bound, dtype=float), (arm.n,)).copy()
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"velocity bound must be one positive number or {arm.n} of them (one per joint of '{arm.name}')") from None
    if not np.all(np.isfinite(V)) or np.any(V <= 0):
        raise InvalidInputError(f"velocity bound must be positive and finite, got {V.tolist()}")
    if np.any(V > MAX_VELOCITY_BOUND):
        raise InvalidInputError(f"velocity bound must be at most {MAX_VELOCITY_BOUND:g} rad/s (or m/s) per joint, "
                                f"got {V.max():g}: no arm moves that fast, and the random draws overflow")
    return V


# ---------------------------------------------------------------------- sampling


class _Kernels:
    """Per-configuration quantities from Pinocchio, on the arm's model and a gravity-free copy."""

    def __init__(self, arm) -> None:
        self.arm = arm
        self.n = arm.n
        self.model = arm.model
        self.free = pin.Model(arm.model)
        self.free.gravity = pin.Motion.Zero()
        self.free_data = self.free.createData()
        self.eye = np.eye(self.n)
        self.zero = np.zeros(self.n)

    def mass_rnea(self, q) -> np.ndarray:
        """``M(q)`` column by column, ``M e_j = RNEA(q, 0, e_j)`` without gravity."""
        return np.column_stack([pin.rnea(self.free, self.free_data, q, self.zero, e) for e in self.eye])

    def minverse_aba(self, q) -> np.ndarray:
        """``M(q)^-1`` column by column, ``M^-1 e_j = ABA(q, 0, e_j)`` without gravity."""
        return np.column_stack([pin.aba(self.free, self.free_data, q, self.zero, e) for e in self.eye])

    def inertia_partials(self, q) -> np.ndarray:
        """``D[k] = dM/dq_k``, shape (n, n, n), from RNEA derivatives: d(M(q) e_j)/dq_k = D[k][:, j]."""
        cols = [pin.computeRNEADerivatives(self.free, self.free_data, q, self.zero, e)[0].copy() for e in self.eye]
        return np.stack(cols, axis=2).transpose(1, 0, 2)

    def coriolis_basis(self, q) -> np.ndarray:
        """``C(q, e_k)`` for k = 1..n, shape (n, n, n)."""
        return np.stack([self.arm.coriolis_matrix(q, e) for e in self.eye])

    def mdot_fd(self, q, qd) -> np.ndarray:
        """``M' = dM/dt`` along ``q'`` by a central difference: ``(M(q + h q') - M(q - h q')) / 2h``."""
        speed = float(np.linalg.norm(qd))
        if speed == 0:
            return np.zeros((self.n, self.n))
        h = _FD_STEP / speed
        plus = self.arm.mass_matrix(pin.integrate(self.model, q, h * qd))
        minus = self.arm.mass_matrix(pin.integrate(self.model, q, -h * qd))
        return (plus - minus) / (2 * h)


@dataclass
class _Samples:
    """Everything measured at the random states, stacked along the first axis (S samples)."""

    Q: np.ndarray          # (S, n) configurations
    QD: np.ndarray         # (S, n) velocities
    X: np.ndarray          # (S, n) random directions for the Christoffel identity
    Y: np.ndarray
    M: np.ndarray          # (S, n, n) CRBA
    M_rnea: np.ndarray     # (S, n, n) RNEA columns
    Minv: np.ndarray       # (S, n, n) ABA columns
    D: np.ndarray          # (S, n, n, n) dM/dq_k
    Mdot_fd: np.ndarray    # (S, n, n) finite difference along QD
    C: np.ndarray          # (S, n, n) C(q, q')
    C_basis: np.ndarray    # (S, n, n, n) C(q, e_k)
    Cy_x: np.ndarray       # (S, n) C(q, y) x
    Cx_y: np.ndarray       # (S, n) C(q, x) y

    @classmethod
    def collect(cls, k: _Kernels, Q, QD, X, Y) -> _Samples:
        arm = k.arm
        rows: dict[str, list] = {
            name: [] for name in ("M", "M_rnea", "Minv", "D", "Mdot_fd", "C", "C_basis", "Cy_x", "Cx_y")}
        for q, qd, x, y in zip(Q, QD, X, Y):  # one Pinocchio call per quantity: no batched API
            rows["M"].append(arm.mass_matrix(q))
            rows["M_rnea"].append(k.mass_rnea(q))
            rows["Minv"].append(k.minverse_aba(q))
            rows["D"].append(k.inertia_partials(q))
            rows["Mdot_fd"].append(k.mdot_fd(q, qd))
            rows["C"].append(arm.coriolis_matrix(q, qd))
            rows["C_basis"].append(k.coriolis_basis(q))
            rows["Cy_x"].append(arm.coriolis_matrix(q, y) @ x)
            rows["Cx_y"].append(arm.coriolis_matrix(q, x) @ y)
        return cls(Q=Q, QD=QD, X=X, Y=Y, **{name: np.array(v) for name, v in rows.items()})


# ---------------------------------------------------------------------- Property 1


def _symmetry(s: _Samples) -> PropertyCheck:
    asym = _fro(s.M_rnea - s.M_rnea.transpose(0, 2, 1)) / _fro(s.M_rnea)
    vs_crba = _fro(s.M_rnea - s.M) / _fro(s.M)
    holds = bool(asym.max() <= _TOL_EXACT and vs_crba.max() <= _TOL_EXACT)
    return PropertyCheck("symmetry", holds, {"max_asymmetry": asym.max(), "max_rnea_vs_crba": vs_crba.max()},
                         _TOL_EXACT, "Property 1: M from RNEA columns equals its transpose and CRBA's M "
                                     "(relative Frobenius error)",
                         _worst(holds, s, np.maximum(asym, vs_crba), "relative asymmetry / RNEA-vs-CRBA error",
                                velocity=False))


def _positive_definite(s: _Samples) -> PropertyCheck:
    lam = np.linalg.eigvalsh(s.M)
    holds = bool(np.all(np.isfinite(lam)) and lam[:, 0].min() > 0)
    return PropertyCheck("positive_definite", holds,
                         {"min_eigenvalue": lam[:, 0].min(), "max_condition_number": (lam[:, -1] / lam[:, 0]).max()},
                         0.0, "Property 1: the smallest eigenvalue of M(q) is > 0 at every sample",
                         _worst(holds, s, -lam[:, 0], "smallest eigenvalue of M(q)", velocity=False, sign=-1))


def _inertia_bounds(s: _Samples) -> PropertyCheck:
    norms = _fro(s.M)
    lam = np.linalg.eigvalsh(s.M)
    holds = bool(norms.min() > 0 and np.isfinite(norms.max()))
    value = {"M_m": norms.min(), "M_M": norms.max(), "min_eigenvalue": lam.min(), "max_eigenvalue": lam.max()}
    return PropertyCheck("inertia_bounds", holds, value, 0.0,
                         "Property 1: 0 < M_m <= ||M(q)||_F <= M_M < inf over the samples "
                         "(||M||_F >= lambda_max, so (A.6) needs lambda_min, not M_m)",
                         _worst(holds, s, np.where(np.isfinite(norms), -norms, np.inf), "||M(q)||_F",
                                velocity=False, sign=-1))


# ---------------------------------------------------------------------- Property 2


def _skew_symmetry(s: _Samples) -> PropertyCheck:
    N = s.Mdot_fd - 2 * s.C
    sym = _fro(N + N.transpose(0, 2, 1))
    scale = (_fro(s.Mdot_fd) + 2 * _fro(s.C)).max()
    err = _ratio(sym.max(), scale)
    holds = bool(err <= _TOL_FD)
    return PropertyCheck("skew_symmetry", holds, {"max_relative_symmetric_part": err}, _TOL_FD,
                         "Property 2: N = M' - 2C is skew (M' by central differences with pin.integrate, "
                         "C by computeCoriolisMatrix): ||N + N^T|| / (||M'|| + 2||C||)",
                         _worst(holds, s, sym / scale if scale > 0 else sym, "||N + N^T|| / max(||M'|| + 2||C||)"))


def _coriolis_bound(k: _Kernels, s: _Samples) -> PropertyCheck:
    per_q = _largest_singular_value(s.C_basis)
    C_M = _refined_max(lambda q: _largest_singular_value(k.coriolis_basis(q)[None])[0], s.Q, per_q, k.arm)
    speed = np.linalg.norm(s.QD, axis=1)
    bound = per_q * speed
    normC = _fro(s.C)
    ratio = np.where(bound > 0, normC / np.where(bound > 0, bound, 1.0), np.where(normC > 0, np.inf, 0.0))
    linear = np.einsum("sk,skij->sij", s.QD, s.C_basis)
    lin_err = _ratio(_fro(s.C - linear).max(), bound.max())
    holds = bool(np.isfinite(C_M) and ratio.max() <= 1 + _TOL_EXACT and lin_err <= _TOL_EXACT)
    lin = _fro(s.C - linear) / max(float(bound.max()), 1e-300)
    return PropertyCheck("coriolis_bound", holds,
                         {"C_M": C_M, "max_ratio_to_bound": ratio.max(), "linearity_error": lin_err}, _TOL_EXACT,
                         "Property 2: ||C(q,q')||_F <= C_M ||q'||, "
                         "C_M = sup_q sigma_max[vec C(q,e_1) ... vec C(q,e_n)]",
                         _worst(holds, s, np.maximum(ratio - 1, lin),
                                "max(||C|| / (C_M(q) ||q'||) - 1, linearity error of C in q')"))


def _christoffel_identity(s: _Samples) -> PropertyCheck:
    scale = (_largest_singular_value(s.C_basis) * np.linalg.norm(s.X, axis=1) * np.linalg.norm(s.Y, axis=1)).max()
    per = np.linalg.norm(s.Cy_x - s.Cx_y, axis=1)
    err = _ratio(per.max(), scale)
    holds = bool(err <= _TOL_EXACT)
    worst = _worst(holds, s, per / scale if scale > 0 else per, "||C(q,y) x - C(q,x) y|| / (C_M ||x|| ||y||)",
                   velocity=False)
    if worst is not None:
        worst.update(x=s.X[worst["index"]], y=s.Y[worst["index"]])
    return PropertyCheck("christoffel_identity", holds, {"max_relative_error": err}, _TOL_EXACT,
                         "Property 2: C(q,y) x = C(q,x) y for random x, y (error relative to C_M ||x|| ||y||)", worst)


# ---------------------------------------------------------------------- Remark 2 and Eq. (30)


def _inertia_rate_bound(k: _Kernels, s: _Samples, V: np.ndarray) -> PropertyCheck:
    n = k.n
    unit = 0.5 * _largest_singular_value(s.D)
    M_G_unit = _refined_max(lambda q: 0.5 * _largest_singular_value(k.inertia_partials(q)[None])[0], s.Q, unit, k.arm)
    value = {"M_G_per_unit_velocity": M_G_unit}
    if n <= _MAX_BOX_JOINTS:
        vertices = V[:, None] * _sign_vertices(n)                      # (n, 2^(n-1))

        def box(D):
            return 0.5 * np.linalg.norm(np.einsum("skm,kv->smv", D.reshape(len(D), n, n * n), vertices),
                                        axis=1).max(axis=1)

        M_G_box = _refined_max(lambda q: box(k.inertia_partials(q)[None])[0], s.Q, box(s.D), k.arm)
        value["M_G_at_velocity_bound"] = M_G_box
        where = "box |q'_k| <= V_k (exact at its vertices)"
    ball = M_G_unit * float(np.linalg.norm(V))
    if n > _MAX_BOX_JOINTS:
        value["M_G_at_velocity_bound"] = ball
        where = "ball ||q'|| <= ||V|| (n too large for the box's vertices)"
    value["M_G_ball_bound"] = ball
    Mdot_analytic = np.einsum("sk,skij->sij", s.QD, s.D)
    fd_err = _ratio(_fro(Mdot_analytic - s.Mdot_fd).max(), _fro(s.Mdot_fd).max())
    value["analytic_vs_fd"] = fd_err
    holds = bool(np.isfinite(value["M_G_at_velocity_bound"]) and fd_err <= _TOL_FD)
    per = _fro(Mdot_analytic - s.Mdot_fd) / max(float(_fro(s.Mdot_fd).max()), 1e-300)
    return PropertyCheck("inertia_rate_bound", holds, value, _TOL_FD,
                         f"(30): M_G = 1/2 sup||M'||_F is finite only under a velocity bound (Remark 2 omits it); "
                         f"given per unit ||q'|| and for the {where}",
                         _worst(holds, s, np.where(np.isfinite(per), per, np.inf),
                                "||M'(RNEA derivatives) - M'(finite difference)|| / max ||M'||"))


def _trigonometric_inertia(arm, Q: np.ndarray) -> PropertyCheck:
    revolute = np.asarray(arm.is_revolute, dtype=bool)
    names = arm.joint_names
    eye = np.eye(arm.n)
    M0 = [arm.mass_matrix(q) for q in Q]
    scale = max(float(np.linalg.norm(M)) for M in M0)
    periodic = []
    for k in range(arm.n):  # ||M(q + 2 pi e_k) - M(q)|| / ||M||
        periodic.append(max(float(np.linalg.norm(arm.mass_matrix(q + 2 * np.pi * eye[k]) - M)) for q, M in zip(Q, M0))
                        / scale)
    value: dict = {"revolute_periodicity_defect": max((p for p, r in zip(periodic, revolute) if r), default=0.0)}
    prismatic = {}
    for k in map(int, np.flatnonzero(~revolute)):  # M along q_k at steps of 1 (m): second difference != 0, third = 0
        d2 = d3 = 0.0
        for q in Q:
            Ms = [arm.mass_matrix(q + j * eye[k]) for j in range(4)]
            d2 = max(d2, float(np.linalg.norm(Ms[2] - 2 * Ms[1] + Ms[0])) / scale)
            d3 = max(d3, float(np.linalg.norm(Ms[3] - 3 * Ms[2] + 3 * Ms[1] - Ms[0])) / scale)
        prismatic[names[k]] = {"periodicity_defect": periodic[k], "second_difference": d2, "third_difference": d3}
    if prismatic:
        value["prismatic"] = prismatic
    holds = bool(revolute.all() and value["revolute_periodicity_defect"] <= _TOL_EXACT)
    if revolute.all():
        explanation = "Remark 2: all joints revolute, M(q + 2 pi e_k) = M(q): M is trigonometric in q"
    else:
        explanation = (f"Remark 2 fails: prismatic joint(s) {', '.join(prismatic)} make M(q) polynomial "
                       "(quadratic) in their coordinate, not trigonometric")
    worst = None
    if not holds:
        worst = {"q": Q[0], "qd": None, "measure": "prismatic joints (M polynomial in their coordinate)",
                 "violation": max([d["second_difference"] for d in prismatic.values()]
                                  + [value["revolute_periodicity_defect"]]), "joints": list(prismatic)}
    return PropertyCheck("trigonometric_inertia", holds, value, _TOL_EXACT, explanation, worst)


# ---------------------------------------------------------------------- Appendix A


def _g_inverse_equals_m(s: _Samples, R: np.ndarray) -> PropertyCheck:
    S, n = s.M.shape[:2]
    metric = np.concatenate([R, np.broadcast_to(np.eye(n), (S, n, n))], axis=2)            # C = [r, I], (S, n, 2n)
    B = np.concatenate([np.zeros((S, n, n)), s.Minv], axis=1)                            # B(x) = [0; M^-1], (S, 2n, n)
    G = metric @ B
    err = _fro(np.linalg.inv(G) - s.M) / _fro(s.M)
    asym = _fro(G - G.transpose(0, 2, 1)) / _fro(G)
    lam_min = np.linalg.eigvalsh(0.5 * (G + G.transpose(0, 2, 1)))[:, 0].min()
    holds = bool(err.max() <= _TOL_INVERSE and asym.max() <= _TOL_INVERSE and lam_min > 0)
    return PropertyCheck("g_inverse_equals_m", holds,
                         {"max_relative_error": err.max(), "max_asymmetry_of_G": asym.max(),
                          "min_eigenvalue_of_G": lam_min},
                         _TOL_INVERSE, "Appendix: G = [r, I] B(x) = M^-1 for any r (M^-1 by ABA columns); "
                                       "||G^-1 - M_crba|| / ||M||, G symmetric positive",
                         _worst(holds, s, np.maximum(err, asym), "||G^-1 - M|| / ||M|| (or asymmetry of G)",
                                velocity=False))


# ---------------------------------------------------------------------- helpers


def _worst(holds: bool, s: _Samples, per_sample: np.ndarray, measure: str, *, velocity: bool = True,
           sign: float = 1.0) -> dict | None:
    """For a failed property: the sample with the largest ``per_sample`` (NaN counts as largest)."""
    if holds:
        return None
    per = np.where(np.isnan(per_sample), np.inf, per_sample)
    i = int(np.argmax(per))
    return {"index": i, "q": s.Q[i], "qd": s.QD[i] if velocity else None, "violation": sign * float(per_sample[i]),
            "measure": measure}


def _fro(A: np.ndarray) -> np.ndarray:
    """Frobenius norm of Eq. (1) over the last two axes."""
    return np.sqrt(np.einsum("...ij,...ij->...", A, A))


def _largest_singular_value(stack: np.ndarray) -> np.ndarray:
    """For (S, n, n, n) stacks of n matrices A_k: sigma_max of [vec A_1, ..., vec A_n] = max_{|u|=1} ||sum u_k A_k||."""
    S, n = stack.shape[:2]
    A = stack.reshape(S, n, -1)
    # sigma_max(A) = sqrt(lambda_max(A A^T)): an n x n eigenproblem instead of the SVD of an n x n^2
    # matrix (60 joints: 14 ms instead of 200 ms), accurate for the largest singular value.
    if not np.all(np.isfinite(A)):
        return _svd_max(A)
    with np.errstate(over="ignore", invalid="ignore"):
        # einsum, not BLAS: on a busy machine OpenBLAS's threads on these mid-size products spin (x7 slower)
        gram = np.einsum("sik,sjk->sij", A, A)
    if not np.all(np.isfinite(gram)):  # squares beyond the float range: the SVD itself
        return _svd_max(A)
    return np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[:, -1], 0.0))


def _svd_max(A: np.ndarray) -> np.ndarray:
    """sigma_max per matrix of a stack that may hold NaN or infinity (NaN where the SVD cannot say)."""
    out = np.full(len(A), np.nan)
    ok = np.all(np.isfinite(A.reshape(len(A), -1)), axis=1)
    if ok.any():
        out[ok] = np.linalg.svd(A[ok], compute_uv=False)[:, 0]
    out[np.any(np.isinf(A.reshape(len(A), -1)), axis=1)] = np.inf
    return out


def _sign_vertices(n: int) -> np.ndarray:
    """The 2^(n-1) sign vectors with first entry +1 (one per pair of opposite box vertices), shape (n, 2^(n-1))."""
    bits = (np.arange(2 ** (n - 1))[None, :] >> np.arange(n - 1)[:, None]) & 1
    return np.vstack([np.ones((1, bits.shape[1])), 1 - 2 * bits])


def _refined_max(fun: Callable[[np.ndarray], float], Q: np.ndarray, values: np.ndarray, arm) -> float:
    """max(values), improved by a bounded Nelder-Mead ascent of ``fun`` from the best sample."""
    best = int(np.argmax(values))
    start = float(values[best])
    if not np.isfinite(start):
        return start
    lo, hi = arm.position_limits
    from scipy.optimize import minimize  # only here: scipy.optimize costs 0.3 s to import in every process

    res = minimize(lambda q: -fun(q), Q[best], method="Nelder-Mead", bounds=list(zip(lo, hi)),
                   options={"xatol": 1e-7, "fatol": 1e-12 * max(start, 1e-300), "maxfev": _refine_budget(arm.n)})
    return max(start, float(-res.fun))


def _refine_budget(n: int) -> int:
    """Evaluations of one Nelder-Mead refinement: 300 n up to 12 joints, then 21,600 / n (at least 300).

    One evaluation costs about n^2 (n Pinocchio calls of O(n) work, an n x n eigenproblem over n^2
    columns), so 300 n would grow as n^3 (minutes at 24 joints); past 12 joints the budget shrinks
    as 1/n, keeping a refinement within seconds up to :data:`~nf_pin.limits.VERIFY_JOINTS` joints.
    The refinement only raises the sampled maximum (a lower bound of the supremum either way).
    """
    return 300 * n if n <= 12 else max(300, 21_600 // n)


def _ratio(num: float, den: float) -> float:
    num, den = float(num), float(den)
    if num == 0:
        return 0.0
    return num / den if den > 0 else math.inf


