r"""Slotine-Li adaptive control with Pinocchio's joint-torque regressor: a model-based baseline.

Slotine & Li (1987), with the paper's metric (13) as the sliding variable:

.. math::
    e = q - q_d, \quad s = \dot e + \Lambda e, \quad \dot q_r = \dot q_d - \Lambda e, \quad
    \ddot q_r = \ddot q_d - \Lambda \dot e,

    u = Y_s(q, \dot q, \dot q_r, \ddot q_r)\, \hat\pi - K_D s, \qquad
    \dot{\hat\pi} = -\Gamma Y_s^T s,

where ``Y_s \pi = M(q) \ddot q_r + C(q, \dot q) \dot q_r + g(q)`` and ``\pi`` stacks the 10
dynamic parameters of every body (``pinocchio.Inertia.toDynamicParameters``: m, m c, I).
Pinocchio's :func:`pinocchio.computeJointTorqueRegressor` gives ``Y(q, v, a)`` with
``Y \pi = M a + C(q, v) v + g``. The Christoffel form ``C(q, x) y = \Gamma_q(x, y)`` is a
symmetric bilinear form (Property 2), so with ``h(w) = C(q, w) w``,
``C(q, v) v_r = \tfrac14 [h(v + v_r) - h(v - v_r)]`` and

.. math::
    Y_s = Y(q, 0, \ddot q_r) + \tfrac14 [Y(q, v + \dot q_r, 0) - Y(q, v - \dot q_r, 0)]

(the ``g`` parts cancel in the difference). ``V = \tfrac12 s^T M s + \tfrac12 \tilde\pi^T
\Gamma^{-1} \tilde\pi`` gives ``\dot V = -s^T K_D s`` on the exact-structure plant.

``\hat\pi(0)`` is the nominal arm's parameters: the controller knows the nominal model and, in
Fig. 4's scenario, adapts to the payload it is not told about. Works on any URDF arm. The
simulator runs the compiled form (:meth:`SlotineLiController.kernel`): on arms of revolute and
prismatic joints the whole law in one numba call on the compiled regressor
(:mod:`nf_pin.controllers.kernels.regressor`), on any other model Pinocchio's regressors.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from nf_pin.controllers.base import Controller, Kernel, Reference
from nf_pin.controllers.kernels.regressor import kinematic_tree
from nf_pin.controllers.kernels.slotine_li import (
    SLParams,
    SLPinocchioParams,
    sl_internals,
    sl_pinocchio_prepare,
    sl_pinocchio_stage,
    sl_stage,
    sl_work_size,
)
from nf_pin.controllers.pd import PAPER_K, PAPER_R, gain_matrix
from nf_pin.exceptions import InvalidInputError

__all__ = ["SlotineLiController", "dynamic_parameters", "slotine_li_regressor", "zero_gravity_model", "DEFAULT_GAMMA"]

#: Adaptation gain Gamma = gamma I (best of 0.03, 0.1, 0.3 on fig2-4 at 20 s; docs/controller.md).
DEFAULT_GAMMA = 0.1


def dynamic_parameters(model: pin.Model) -> np.ndarray:
    """The stacked dynamic parameters ``pi`` (10 per body) of a Pinocchio model."""
    return np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])


def zero_gravity_model(model: pin.Model) -> pin.Model:
    """A copy of ``model`` with zero gravity (its regressor ``Y(q, w, 0)`` is ``C(q, w) w``'s)."""
    out = pin.Model(model)
    out.gravity = pin.Motion.Zero()
    return out


def slotine_li_regressor(model: pin.Model, data: pin.Data, q, v, v_r, a_r) -> np.ndarray:
    r"""``Y_s`` with ``Y_s \pi = M(q) a_r + C(q, v) v_r + g(q)``, (n, 10 nb)."""
    zero = np.zeros(model.nv)
    Y = pin.computeJointTorqueRegressor(model, data, q, zero, a_r).copy()
    Yp = pin.computeJointTorqueRegressor(model, data, q, v + v_r, zero).copy()
    Ym = pin.computeJointTorqueRegressor(model, data, q, v - v_r, zero)
    Y += 0.25 * (Yp - Ym)
    return Y


class SlotineLiController(Controller):
    r"""Slotine-Li adaptive controller on the nominal arm's structure (module docstring).

    Parameters
    ----------
    arm : Arm
        The nominal arm (its structure gives the regressor; its parameters ``\hat\pi(0)``).
    Lambda : diagonal of ``\Lambda`` (the paper's ``r``, (12, 12) by default).
    K_D : diagonal of ``K_D`` (the paper's ``K``, (100, 80) by default), so that
        ``-K_D s`` is the NF controller's PD part.
    gamma : scalar or (10 nb,) diagonal of ``\Gamma``.
    theta0 : "nominal" (``\hat\pi(0)`` = the nominal arm's parameters), "zeros", or an array.
    """

    name = "slotine-li"

    def __init__(self, arm, *, Lambda=PAPER_R, K_D=PAPER_K, gamma=DEFAULT_GAMMA, theta0="nominal") -> None:
        self.arm = arm
        self.model = arm.model
        self.data = arm.model.createData()  # own workspace: the plant may be this very arm
        n = arm.n
        self.n = n
        self.Lambda = gain_matrix(Lambda, n, "Lambda")
        self.K_D = gain_matrix(K_D, n, "K_D")
        self.pi_nominal = dynamic_parameters(self.model)
        p = self.pi_nominal.size
        g = np.atleast_1d(np.asarray(gamma, dtype=float))
        if g.size == 1:
            g = np.full(p, g[0])
        if g.shape != (p,) or not np.all(np.isfinite(g)) or np.any(g < 0):
            raise InvalidInputError(f"gamma must be a number >= 0 or {p} of them (one per dynamic parameter)")
        self.gamma = g
        if isinstance(theta0, str):
            if theta0 == "nominal":
                self.pi0 = self.pi_nominal.copy()
            elif theta0 == "zeros":
                self.pi0 = np.zeros(p)
            else:
                raise InvalidInputError(f"theta0 must be 'nominal', 'zeros' or an array of {p} numbers, got {theta0!r}")
        else:
            t0 = np.asarray(theta0, dtype=float)
            if t0.shape != (p,) or not np.all(np.isfinite(t0)):
                raise InvalidInputError(f"theta0 must have {p} finite entries (10 per body), got shape {t0.shape}")
            self.pi0 = t0.copy()
        self.theta0_kind = theta0 if isinstance(theta0, str) else "given"

    def initial_state(self, q0, v0, ref0: Reference) -> np.ndarray:
        """The initial parameter estimate ``pi_hat(0)``.

        Parameters
        ----------
        q0, v0 : (n,) arrays
            The arm's initial joint positions and velocities.
        ref0 : Reference
            The desired trajectory at t = 0.

        Returns
        -------
        array
            A copy of ``pi_hat(0)``, (10 nb,).
        """
        return self.pi0.copy()

    def evaluate(self, t, q, v, ref: Reference, z):
        """Torque ``u = Y_s pi_hat - K_D s`` and the adaptation law ``pi_hat' = -Gamma Y_s^T s``.

        Parameters
        ----------
        t : float
            Time (s).
        q, v : (n,) arrays
            Joint positions and velocities.
        ref : Reference
            Desired position, velocity and acceleration at ``t``.
        z : array
            The parameter estimate ``pi_hat``, (10 nb,).

        Returns
        -------
        u : (n,) array
            The torque (N m or N).
        z_dot : array
            ``pi_hat'``, (10 nb,).
        """
        e, ed = q - ref.q, v - ref.v
        s = ed + self.Lambda * e
        v_r = ref.v - self.Lambda * e
        a_r = ref.a - self.Lambda * ed
        Ys = slotine_li_regressor(self.model, self.data, q, v, v_r, a_r)
        u = Ys @ z - self.K_D * s
        return u, -self.gamma * (Ys.T @ s)

    def kernel(self) -> Kernel | None:
        r"""The compiled form of :meth:`evaluate` (``nf_pin/controllers/kernels/slotine_li.py``).

        ``Y_s = Y(q, (v + v_r)/2, a_r) - Y_0(q, (v - v_r)/2, 0)`` with ``Y_0`` the regressor without
        gravity (the polarisation of ``C(q, w) w``; equal to :func:`slotine_li_regressor` to rounding,
        ``tests/test_kernels.py``). Two ways, chosen here on the nominal arm's joints:

        - every joint revolute or prismatic (what :class:`~nf_pin.arm.Arm` builds from a URDF;
          :data:`~nf_pin.controllers.kernels.regressor.SUPPORTED_JOINTS`): the whole law in one
          compiled call on the compiled regressor (:func:`~nf_pin.controllers.kernels.slotine_li.sl_stage`);
        - any other joint (:func:`~nf_pin.controllers.kernels.regressor.kinematic_tree` returns None):
          the two regressors from Pinocchio at every stage (:meth:`pinocchio_kernel`).

        Returns
        -------
        Kernel or None
            None when a subclass overrides :meth:`evaluate` (the simulator then calls it).
        """
        if not self._evaluates_as(SlotineLiController):
            return None
        tree = kinematic_tree(self.model)
        if tree is None:  # a joint the compiled regressor does not handle: Pinocchio's regressors
            return self.pinocchio_kernel()
        params = SLParams(Lambda=self.Lambda, K_D=self.K_D, gamma=self.gamma, tree=tree,
                          work=np.zeros(sl_work_size(self.n)))
        return Kernel(law=sl_stage, params=params, internals=sl_internals,
                      internal_names=("weights_norm", "weights_change"), internal_params=self.pi0)

    def pinocchio_kernel(self) -> Kernel:
        """The compiled law on Pinocchio's regressors: two ``computeJointTorqueRegressor`` calls per stage
        from the kernel's ``dynamics`` (:meth:`kernel` for a model with joints the compiled regressor does
        not handle; any model works).

        Returns
        -------
        Kernel
            The law with its Pinocchio ``dynamics`` and the ``weights_norm`` / ``weights_change`` internals.
        """
        n = self.n
        params = SLPinocchioParams(Lambda=self.Lambda, K_D=self.K_D, gamma=self.gamma, s=np.zeros(n),
                                   v_sum=np.zeros(n), v_diff=np.zeros(n), a_r=np.zeros(n), zero=np.zeros(n))
        model, data = self.model, self.data
        model0 = zero_gravity_model(model)
        data0 = model0.createData()
        regressor = pin.computeJointTorqueRegressor
        v_sum, v_diff, a_r, zero = params.v_sum, params.v_diff, params.a_r, params.zero

        def dynamics(q, v):
            return regressor(model, data, q, v_sum, a_r), regressor(model0, data0, q, v_diff, zero)

        return Kernel(law=sl_pinocchio_stage, params=params, prepare=sl_pinocchio_prepare, dynamics=dynamics,
                      internals=sl_internals, internal_names=("weights_norm", "weights_change"),
                      internal_params=self.pi0)

    def internals(self, z) -> dict[str, float]:
        """The size of the parameter estimate and how far it moved.

        Parameters
        ----------
        z : array
            The controller's state.

        Returns
        -------
        dict of str -> float
            ``weights_norm`` (``|z|``) and ``weights_change`` (``|z - pi_hat(0)|``).
        """
        return {"weights_norm": float(np.linalg.norm(z)),
                "weights_change": float(np.linalg.norm(z - self.pi0))}

    def parameters(self) -> dict:
        """JSON-ready description of the gains and the estimate's start.

        Returns
        -------
        dict
            ``name``, ``Lambda``, ``K_D``, ``gamma`` (a list, or one number when all are equal),
            ``theta0`` and the number of ``parameters``.
        """
        return {"name": self.name, "Lambda": self.Lambda.tolist(), "K_D": self.K_D.tolist(),
                "gamma": self.gamma.tolist() if np.ptp(self.gamma) else float(self.gamma[0]),
                "theta0": self.theta0_kind, "parameters": int(self.pi0.size)}
