"""The Theorem's gain condition, Eq. (30): ``K_m > M_G + 3/2 V_max (1 + 1/r_m)``.

``K_m`` and ``r_m`` are the minimum eigenvalues of the feedback gain ``K`` of Eq. (25) and of the
metric gain ``r`` of Eq. (13); ``M_G = 1/2 sup ||M'(q)||`` bounds the inertia rate (see
:func:`nf_pin.properties.verify_properties`, entry ``inertia_rate_bound``, which needs a joint
velocity bound); ``V_max = sup_t ||V||`` is the norm of the matrix ``V = sum_i theta_i V_i`` of
Eqs. (27)-(28), ``V_i = G_i^-1 (C A + r C) + A_i``. ``V_max`` is *not* a joint velocity: it is a
property of the fuzzy model along a closed-loop run, measured by the simulation.

In the proof (Appendix A) the condition makes ``alpha = K_m - 3/2 V_max (1 + 1/r_m) - M_G`` of
(A.6) positive. The condition is sufficient, not necessary, for the ultimate boundedness result.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from nf_pin.checks import number
from nf_pin.exceptions import InvalidInputError

__all__ = ["GainCondition", "gain_condition"]


@dataclass(frozen=True)
class GainCondition:
    """Eq. (30) evaluated for one choice of gains.

    Attributes
    ----------
    K_m, r_m : float
        Minimum eigenvalues of ``K`` and ``r``.
    M_G : float
        Inertia-rate bound ``1/2 sup ||M'||`` used.
    V_max : float
        ``sup_t ||V||`` used.
    lhs : float
        ``K_m``.
    rhs : float
        ``M_G + 3/2 V_max (1 + 1/r_m)``.
    holds : bool
        ``lhs > rhs``.
    margin : float
        ``lhs - rhs`` (the ``alpha`` of (A.6)); negative when the condition fails.
    V_max_limit : float
        The largest ``V_max`` for which (30) would hold with these ``K``, ``r`` and ``M_G``,
        ``(K_m - M_G) / (3/2 (1 + 1/r_m))`` (strict inequality); ``<= 0`` means no ``V_max`` does.
    explanation : str
        One line saying what was compared.
    """

    K_m: float
    r_m: float
    M_G: float
    V_max: float
    lhs: float
    rhs: float
    holds: bool
    margin: float
    V_max_limit: float
    explanation: str

    def to_dict(self) -> dict:
        """The condition as JSON-ready fields.

        Returns
        -------
        dict
            Every field of the dataclass.
        """
        return asdict(self)


def gain_condition(K, r, M_G: float, V_max: float) -> GainCondition:
    """Check the Theorem's condition (30), ``K_m > M_G + 3/2 V_max (1 + 1/r_m)``.

    Parameters
    ----------
    K, r : float, sequence of floats or square matrix
        The gains of Eqs. (25) and (13): a scalar (``K = k I``), the diagonal of a diagonal matrix,
        or a symmetric matrix. Only their minimum eigenvalues enter (30).
    M_G : float
        ``1/2 sup ||M'(q)||`` (>= 0) for the velocity bound of the run.
    V_max : float
        ``sup_t ||V||`` (>= 0) along the run, Eqs. (27)-(28).

    Returns
    -------
    GainCondition

    Raises
    ------
    InvalidInputError
        A gain that is not a finite scalar, vector or symmetric matrix; ``r`` not positive
        definite (``1/r_m`` is undefined); ``M_G`` or ``V_max`` negative or not finite.

    Examples
    --------
    The paper's gains ``K = diag(100, 80)``, ``r = 12``: ``K_m = 80`` is far below the right-hand
    side once ``V_max`` is of the order the two-link arm reaches (about 6e3); (30) would hold only
    for ``V_max`` below ``V_max_limit``.

    >>> c = gain_condition([100.0, 80.0], 12.0, M_G=10.0, V_max=6000.0)
    >>> c.holds, round(c.margin, 1), round(c.V_max_limit, 2)
    (False, -9680.0, 43.08)
    """
    K_m = _min_eigenvalue(K, "K")
    r_m = _min_eigenvalue(r, "r")
    if r_m <= 0:
        raise InvalidInputError(
            f"r must be positive definite (Eq. (13): r = r^T > 0), its minimum eigenvalue is {r_m:g}")
    M_G = number(M_G, "M_G", minimum=0)
    V_max = number(V_max, "V_max", minimum=0)
    factor = 1.5 * (1.0 + 1.0 / r_m)
    rhs = M_G + factor * V_max
    holds = bool(K_m > rhs)
    margin = K_m - rhs
    verdict = "holds" if holds else "fails"
    explanation = (f"(30): K_m = {K_m:.6g} {'>' if holds else '<='} M_G + 3/2 V_max (1 + 1/r_m) = {M_G:.6g} + "
                   f"{factor:.6g} * {V_max:.6g} = {rhs:.6g}: {verdict} (margin {margin:.6g})")
    return GainCondition(K_m=K_m, r_m=r_m, M_G=M_G, V_max=V_max, lhs=K_m, rhs=rhs, holds=holds,
                         margin=margin, V_max_limit=(K_m - M_G) / factor, explanation=explanation)


def _min_eigenvalue(gain, label: str) -> float:
    try:
        arr = np.asarray(gain, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"gain {label} must be a number, a vector of diagonal entries or a square matrix") from None
    if arr.size == 0 or arr.ndim > 2 or (arr.ndim == 2 and arr.shape[0] != arr.shape[1]):
        raise InvalidInputError(
            f"gain {label} must be a number, a vector of diagonal entries or a square matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"gain {label} has non-finite entries: {arr.tolist()}")
    if arr.ndim < 2:
        return float(np.min(arr))
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12 * max(1.0, float(np.abs(arr).max()))):
        raise InvalidInputError(
            f"gain matrix {label} must be symmetric for its minimum eigenvalue to bound x^T {label} x")
    return float(np.linalg.eigvalsh(0.5 * (arr + arr.T))[0])
