"""PD baselines: the NF controller's feedback part alone, and with gravity compensation.

The class defaults are the paper's two-link gains (36); :func:`nf_pin.runner.make_controller`
passes every arm its own (:func:`nf_pin.controllers.gains.default_gains`: the paper's on
``two_link``, scaled by inertia elsewhere, since K = 80 on a 0.02 kg m^2 wrist is beyond RK4 at 1 ms).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from nf_pin.controllers.base import Controller, Kernel, Reference
from nf_pin.controllers.kernels.pd import PDParams, pd_gravity_stage, pd_stage
from nf_pin.exceptions import InvalidInputError

__all__ = ["PDController", "PDGravityController", "gain_matrix"]

#: Sec. 4, Eq. (36): r = diag(12, 12), K = diag(100, 80) for the two-link arm.
PAPER_R = (12.0, 12.0)
PAPER_K = (100.0, 80.0)


def gain_matrix(value, n: int, label: str) -> np.ndarray:
    """A diagonal gain as an (n,) vector of positive numbers.

    ``value`` may be a scalar, a length-n sequence, or None-free; the paper's two-joint gains are
    extended to n joints by repeating their last entry.
    """
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1:
        raise InvalidInputError(f"{label} must be a scalar or a vector of {n} diagonal entries")
    if arr.size == 1:
        arr = np.full(n, arr[0])
    elif arr.size != n:
        if arr.size == 2 and n != 2:  # the paper's values, repeated
            arr = np.concatenate([arr, np.full(n - 2, arr[-1])]) if n > 2 else arr[:n]
        else:
            raise InvalidInputError(f"{label} must have {n} diagonal entries, got {arr.size}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidInputError(f"{label} must be positive and finite, got {arr.tolist()}")
    return arr


class PDController(Controller):
    r"""PD on the tracking error, the feedback part of Eq. (25) alone.

    .. math:: u = -K (r e + \dot e), \quad e = q - q_d

    i.e. ``u = -K C (x - x_d)`` with ``C = [r, I]``: Kp = K r, Kd = K. ``K``, ``r`` default to
    the paper's two-link values; use :func:`nf_pin.controllers.gains.default_gains` (what
    ``make_controller("pd", arm)`` does) for any other arm.

    Parameters
    ----------
    n : int
        Number of joints.
    K : float or sequence of float
        Diagonal of ``K`` (:func:`gain_matrix`), the paper's (100, 80) by default.
    r : float or sequence of float
        Diagonal of ``r`` (1/s), the paper's (12, 12) by default.

    Raises
    ------
    InvalidInputError
        A gain that is not positive and finite, or of the wrong length.
    """

    name = "pd"

    def __init__(self, n: int, *, K=PAPER_K, r=PAPER_R) -> None:
        self.n = n
        self.K = gain_matrix(K, n, "K")
        self.r = gain_matrix(r, n, "r")

    def evaluate(self, t, q, v, ref: Reference, z):
        """The PD torque ``u = -K (r e + e')``; no controller state.

        Parameters
        ----------
        t : float
            Time (s).
        q, v : (n,) arrays
            Joint positions and velocities.
        ref : Reference
            Desired position, velocity and acceleration at ``t``.
        z : array
            The (empty) controller state.

        Returns
        -------
        u : (n,) array
            The torque (N m or N).
        z_dot : array
            Empty: PD has no state.
        """
        s = self.r * (q - ref.q) + (v - ref.v)
        return -self.K * s, z[:0]

    def kernel(self) -> Kernel | None:
        """The compiled form of :meth:`evaluate` (:func:`nf_pin.controllers.kernels.pd.pd_stage`).

        Returns
        -------
        Kernel or None
            None when a subclass overrides :meth:`evaluate` (the simulator then calls it).
        """
        if not self._evaluates_as(PDController):
            return None
        return Kernel(law=pd_stage, params=PDParams(r=self.r, K=self.K))

    def parameters(self) -> dict:
        """JSON-ready description of the gains.

        Returns
        -------
        dict
            ``name``, ``K`` and ``r`` (lists).
        """
        return {"name": self.name, "K": self.K.tolist(), "r": self.r.tolist()}


class PDGravityController(PDController):
    r"""PD plus gravity compensation from the nominal model: ``u = G_hat(q) - K (r e + e')``.

    Parameters
    ----------
    arm : Arm
        The nominal arm whose gravity torque ``G_hat(q)`` is compensated.
    K : float or sequence of float
        Diagonal of ``K``, the paper's (100, 80) by default.
    r : float or sequence of float
        Diagonal of ``r`` (1/s), the paper's (12, 12) by default.

    Raises
    ------
    InvalidInputError
        A gain that is not positive and finite, or of the wrong length.
    """

    name = "pd-gravity"

    def __init__(self, arm, *, K=PAPER_K, r=PAPER_R) -> None:
        super().__init__(arm.n, K=K, r=r)
        self.arm = arm

    def evaluate(self, t, q, v, ref: Reference, z):
        """The PD torque plus the nominal gravity torque ``G_hat(q)``; no controller state.

        Parameters
        ----------
        t : float
            Time (s).
        q, v : (n,) arrays
            Joint positions and velocities.
        ref : Reference
            Desired position, velocity and acceleration at ``t``.
        z : array
            The (empty) controller state.

        Returns
        -------
        u : (n,) array
            The torque (N m or N).
        z_dot : array
            Empty: no state.
        """
        u, dz = super().evaluate(t, q, v, ref, z)
        # Pinocchio directly: q comes from the simulator, already checked (Arm.gravity re-validates).
        return u + pin.computeGeneralizedGravity(self.arm.model, self.arm.data, q), dz

    def kernel(self) -> Kernel | None:
        """The compiled form of :meth:`evaluate`: the PD law compiled, ``G_hat(q)`` from Pinocchio at each stage.

        Returns
        -------
        Kernel or None
            None when a subclass overrides :meth:`evaluate` (the simulator then calls it).
        """
        if not self._evaluates_as(PDGravityController):
            return None
        model, data, gravity = self.arm.model, self.arm.data, pin.computeGeneralizedGravity

        def dynamics(q, v):
            return gravity(model, data, q)

        return Kernel(law=pd_gravity_stage, params=PDParams(r=self.r, K=self.K), dynamics=dynamics)
