"""Computed torque with a Pinocchio model: the reference a perfect model gives."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from nf_pin.controllers.base import Controller, Kernel, Reference
from nf_pin.controllers.kernels.pd import CTParams, ct_prepare
from nf_pin.controllers.pd import PAPER_R, gain_matrix

__all__ = ["ComputedTorqueController"]


class ComputedTorqueController(Controller):
    r"""Computed torque (inverse dynamics) control.

    .. math:: u = \mathrm{RNEA}(q, \dot q, \ddot q_d - K_d \dot e - K_p e) + F(q, \dot q)

    with ``Kp = r^2`` and ``Kd = 2 r`` (critically damped error dynamics at rate r, the paper's
    r = 12 by default). ``model_arm`` is the arm whose model the controller uses: the plant itself
    for the "exact model" reference, or the nominal arm to see what model error costs.

    Parameters
    ----------
    model_arm : Arm
        The arm whose model the controller inverts.
    r : float or sequence of float
        The error dynamics' rate (1/s), the paper's 12 by default; gives ``Kp = r^2``, ``Kd = 2 r``.
    kp, kd : float or sequence of float, optional
        Diagonals of ``Kp`` and ``Kd``, replacing those ``r`` gives.
    name : str, optional
        The controller's name in tables (``computed-torque`` by default).

    Raises
    ------
    InvalidInputError
        A gain that is not positive and finite, or of the wrong length.
    """

    name = "computed-torque"

    def __init__(self, model_arm, *, r=PAPER_R, kp=None, kd=None, name: str | None = None) -> None:
        if name is not None:
            self.name = str(name)
        self.arm = model_arm
        rr = gain_matrix(r, model_arm.n, "r")
        self.kp = gain_matrix(kp, model_arm.n, "kp") if kp is not None else rr ** 2
        self.kd = gain_matrix(kd, model_arm.n, "kd") if kd is not None else 2 * rr

    def evaluate(self, t, q, v, ref: Reference, z):
        """The computed torque ``RNEA(q, q', a) + F(q, q')`` with ``a = q_d'' - Kd e' - Kp e``; no state.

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
        a = ref.a - self.kd * (v - ref.v) - self.kp * (q - ref.q)
        u = pin.rnea(self.arm.model, self.arm.data, q, v, a).copy()
        if self.arm.friction is not None:
            u += self.arm.external_torque(q, v)
        return u, z[:0]

    def kernel(self) -> Kernel | None:
        """The compiled form of :meth:`evaluate`: ``a`` compiled (:func:`~nf_pin.controllers.kernels.pd.ct_prepare`),
        then ``RNEA(q, q', a)`` (plus the model's friction) from Pinocchio at each stage: the torque itself.

        Returns
        -------
        Kernel or None
            None when a subclass overrides :meth:`evaluate` (the simulator then calls it).
        """
        if not self._evaluates_as(ComputedTorqueController):
            return None
        params = CTParams(kp=self.kp, kd=self.kd, a_cmd=np.zeros(self.arm.n))
        arm, model, data, rnea, a_cmd = self.arm, self.arm.model, self.arm.data, pin.rnea, params.a_cmd
        if arm.friction is None:
            def dynamics(q, v):
                return rnea(model, data, q, v, a_cmd)
        else:
            def dynamics(q, v):
                u = rnea(model, data, q, v, a_cmd).copy()
                u += arm.external_torque(q, v)
                return u
        return Kernel(law=None, params=params, prepare=ct_prepare, dynamics=dynamics)  # a torque kernel

    def parameters(self) -> dict:
        """JSON-ready description of the gains and the model.

        Returns
        -------
        dict
            ``name``, ``kp``, ``kd`` (lists) and ``model`` (the model arm's name and payload).
        """
        return {"name": self.name, "kp": self.kp.tolist(), "kd": self.kd.tolist(),
                "model": f"{self.arm.name} (payload {self.arm.payload:g} kg)"}
