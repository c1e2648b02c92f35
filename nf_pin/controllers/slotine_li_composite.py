r"""Composite Slotine-Li adaptive control: the estimate driven by the tracking error and the torque prediction error.

Slotine & Li (1989), "Composite adaptive control of robot manipulators", Automatica 25(4). The
tracking part is :class:`~nf_pin.controllers.slotine_li.SlotineLiController`'s (the paper's metric
(13) as the sliding variable ``s = \dot e + \Lambda e``):

.. math::
    u = Y_s(q, \dot q, \dot q_r, \ddot q_r)\, \hat\pi - K_D s, \qquad
    \dot{\hat\pi} = -\Gamma \big( Y_s^T s + W^T R\, \epsilon \big), \qquad \epsilon = W \hat\pi - \tau_f,

where ``\tau_f`` is the applied torque ``u`` through the first-order filter ``\lambda_f / (p + \lambda_f)``
and ``W`` the regressor of that filtered torque: ``\tau_f = W \pi`` on the exact-structure plant
(``\epsilon = W \tilde\pi``, the prediction error of the filtered torque).

**The filtered regressor without the acceleration.** ``Y(q, \dot q, \ddot q) \pi = M \ddot q + C \dot q + g``
needs ``\ddot q``. With ``\dot M = C + C^T`` (Property 2, the Christoffel ``C``) the dynamics are, in
the momentum form,

.. math::
    \tau = \frac{d}{dt}\big(M(q) \dot q\big) - C(q, \dot q)^T \dot q + g(q)
         = \frac{d}{dt}\big(Y_M(q, \dot q)\, \pi\big) + Y_h(q, \dot q)\, \pi,

``Y_M \pi = M \dot q`` (the momentum's regressor) and ``Y_h \pi = g - C^T \dot q``. The filter of a
derivative needs no derivative: ``\frac{\lambda_f p}{p + \lambda_f}[x] = \lambda_f (x - x_f)`` with
``\dot x_f = \lambda_f (x - x_f)``, ``x_f(0) = x(0)``. Hence

.. math::
    \tau_f = \frac{\lambda_f}{p + \lambda_f}[\tau]
           = \big(\lambda_f (Y_M - Y_{M,f}) + Y_{h,f}\big) \pi = (\lambda_f Y_M - \Phi)\, \pi = W \pi,

    \Phi = \lambda_f Y_{M,f} - Y_{h,f}, \qquad \dot\Phi = \lambda_f (\lambda_f Y_M - Y_h - \Phi), \qquad
    \Phi(0) = \lambda_f Y_M(q_0, \dot q_0), \qquad \dot\tau_f = \lambda_f (u - \tau_f), \quad \tau_f(0) = 0,

exact from ``t = 0`` (``W(0) = 0 = \tau_f(0)``: no initial-condition transient). ``C^T \dot q`` is
``\partial T / \partial q`` (Lagrange's equations against the momentum form), and with body
velocities ``v_i = {}^{i}X_{\lambda} v_{\lambda} + S_i \dot q_i`` one has
``\partial v_i / \partial q_j = {}^{i}X_j (v_j \times S_j)`` for every ancestor ``j`` of ``i``
(``i`` included), so

.. math::
    (C^T \dot q)_j = \sum_{i \succeq j} (I_i v_i)^T\, {}^{i}X_j (v_j \times S_j) = c_j^T H_j, \qquad
    c_j = v_j \times S_j, \quad H_j = \sum_{i \succeq j} {}^{j}X_i^* I_i v_i,

linear in ``\pi`` through ``I_i v_i = Y_b(0, v_i) \pi_i`` (Pinocchio's body regressor at zero
velocity); ``M \dot q = S_j^T H_j`` row by row. ``tests/test_slotine_li_composite.py`` holds
``Y_M \pi``, ``Y_h \pi`` against Pinocchio's ``crba``, ``computeCoriolisMatrix`` and
``computeGeneralizedGravity`` on random inertias.

**Stability.** ``V = \tfrac12 s^T M s + \tfrac12 \tilde\pi^T \Gamma^{-1} \tilde\pi`` gives
``\dot V = -s^T K_D s - \tilde\pi^T W^T R W \tilde\pi \le 0`` on the exact-structure plant without
disturbance: the prediction term adds a second dissipation, which makes ``\tilde\pi`` converge along a
persistently exciting run (plain Slotine-Li only drives ``s`` to zero). ``\tau_f`` filters the controller's
own torque ``u``; a disturbance, a friction the model lacks or the clipped part of a saturated torque enter
the prediction error as model errors.

``\hat\pi(0)`` is the nominal arm's parameters (as for Slotine-Li); ``R = \rho I`` (or per joint) weighs the
prediction error, in (rad/s) / (N m) so that ``W^T R \epsilon`` is commensurate with ``Y_s^T s``. The state
is ``z = (\hat\pi, \tau_f, \Phi)``, ``10 n + n + 10 n^2`` numbers. The simulator runs the compiled form
(:mod:`nf_pin.controllers.kernels.slotine_li_composite`) on arms of revolute and prismatic joints and
:meth:`SlotineLiCompositeController.evaluate` (Pinocchio's regressors and kinematics) on any other.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from nf_pin.controllers.base import Kernel, Reference
from nf_pin.controllers.kernels.regressor import kinematic_tree, regressor_work_size
from nf_pin.controllers.kernels.slotine_li import SLParams, sl_internals
from nf_pin.controllers.kernels.slotine_li_composite import SLCParams, slc_pack, slc_stage
from nf_pin.controllers.pd import PAPER_K, PAPER_R
from nf_pin.controllers.slotine_li import DEFAULT_GAMMA, SlotineLiController, slotine_li_regressor, zero_gravity_model
from nf_pin.exceptions import InvalidInputError

__all__ = ["SlotineLiCompositeController", "momentum_regressor", "bias_regressor", "DEFAULT_LAMBDA_F", "DEFAULT_RHO"]

#: Bandwidth of the torque filter lambda_f / (p + lambda_f) (1/s): 5x the fastest frequency of Eq. (31).
DEFAULT_LAMBDA_F = 20.0
#: Weight R = rho I of the prediction error ((rad/s) / (N m)); on two_link fig4 (20 s) 0.01 / 0.1 / 1 leave
#: 0.058 / 0.037 / 0.067 of the torque-prediction error (plain Slotine-Li 0.12; docs/tuning.md, "Composite Slotine-Li").
DEFAULT_RHO = 0.1


def momentum_regressor(model0: pin.Model, data0: pin.Data, q, v) -> np.ndarray:
    r"""``Y_M`` with ``Y_M \pi = M(q) \dot q``: the zero-gravity model's ``Y(q, 0, \dot q)``, (n, 10 nb)."""
    return pin.computeJointTorqueRegressor(model0, data0, q, np.zeros(model0.nv), v).copy()


def bias_regressor(model: pin.Model, data: pin.Data, q, v) -> np.ndarray:
    r"""``Y_h`` with ``Y_h \pi = g(q) - C(q, \dot q)^T \dot q`` (module docstring), (n, 10 nb).

    ``g``: Pinocchio's ``Y(q, 0, 0)``; ``C^T \dot q``: row ``j`` collects ``c_j^T ({}^{0}X_i^* Y_b(0, v_i))``
    over the bodies ``i`` that joint ``j`` supports, in the world frame (``c_j = v_j \times S_j``).
    """
    zero = np.zeros(model.nv)
    Y = pin.computeJointTorqueRegressor(model, data, q, zero, zero).copy()
    pin.forwardKinematics(model, data, q, v)
    pin.computeJointJacobians(model, data, q)
    S = np.asarray(data.J)  # columns: the joints' motion subspaces S_j in the world frame
    for i in range(1, model.njoints):
        Hi = data.oMi[i].toDualActionMatrix() @ pin.bodyRegressor(pin.Motion.Zero(), data.v[i])
        for j in model.supports[i][1:]:
            jv = model.joints[j].idx_v
            c = data.oMi[j].act(data.v[j]).cross(pin.Motion(S[:, jv]))
            Y[jv, 10 * (i - 1):10 * i] -= c.vector @ Hi
    return Y


class SlotineLiCompositeController(SlotineLiController):
    r"""Composite Slotine-Li adaptive controller on the nominal arm's structure (module docstring).

    Parameters
    ----------
    arm : Arm
        The nominal arm (its structure gives the regressors; its parameters ``\hat\pi(0)``).
    Lambda, K_D, gamma, theta0 :
        As :class:`~nf_pin.controllers.slotine_li.SlotineLiController`.
    lambda_f : float
        Bandwidth of the torque filter ``\lambda_f / (p + \lambda_f)`` (1/s, > 0).
    R : scalar or (n,)
        Diagonal of the prediction-error weight ``R`` (>= 0; 0 is plain Slotine-Li).
    """

    name = "slotine-li-composite"

    def __init__(self, arm, *, Lambda=PAPER_R, K_D=PAPER_K, gamma=DEFAULT_GAMMA, theta0="nominal",
                 lambda_f=DEFAULT_LAMBDA_F, R=DEFAULT_RHO) -> None:
        super().__init__(arm, Lambda=Lambda, K_D=K_D, gamma=gamma, theta0=theta0)
        try:
            lam = float(lambda_f)
        except (TypeError, ValueError):
            lam = float("nan")
        if not np.isfinite(lam) or lam <= 0:
            raise InvalidInputError(f"lambda_f must be a filter bandwidth > 0 (1/s), got {lambda_f!r}")
        self.lambda_f = lam
        try:
            r = np.atleast_1d(np.asarray(R, dtype=float))
        except (TypeError, ValueError):
            r = np.full(1, np.nan)
        if r.size == 1:
            r = np.full(self.n, r[0])
        if r.shape != (self.n,) or not np.all(np.isfinite(r)) or np.any(r < 0):
            raise InvalidInputError(f"R must be a number >= 0 or {self.n} of them (one per joint), got {R!r}")
        self.R = r
        self.model0 = zero_gravity_model(self.model)
        self.data0 = self.model0.createData()

    def initial_state(self, q0, v0, ref0: Reference) -> np.ndarray:
        r"""``(\hat\pi(0), \tau_f(0) = 0, \Phi(0) = \lambda_f Y_M(q_0, \dot q_0))``."""
        YM = momentum_regressor(self.model0, self.data0, np.asarray(q0, float), np.asarray(v0, float))
        return np.concatenate([self.pi0, np.zeros(self.n), (self.lambda_f * YM).ravel()])

    def split(self, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""``(\hat\pi, \tau_f, \Phi)`` of the controller state ``z`` (views)."""
        p, n = self.pi0.size, self.n
        return z[:p], z[p:p + n], z[p + n:].reshape(n, p)

    def evaluate(self, t, q, v, ref: Reference, z):
        pi, tau_f, Phi = self.split(z)
        e, ed = q - ref.q, v - ref.v
        s = ed + self.Lambda * e
        v_r = ref.v - self.Lambda * e
        a_r = ref.a - self.Lambda * ed
        Ys = slotine_li_regressor(self.model, self.data, q, v, v_r, a_r)
        u = Ys @ pi - self.K_D * s
        YM = momentum_regressor(self.model0, self.data0, q, v)
        Yh = bias_regressor(self.model, self.data, q, v)
        lam = self.lambda_f
        W = lam * YM - Phi
        eps = W @ pi - tau_f
        dpi = -self.gamma * (Ys.T @ s + W.T @ (self.R * eps))
        return u, np.concatenate([dpi, lam * (self.applied_torque(u) - tau_f), (lam * (lam * YM - Yh - Phi)).ravel()])

    def kernel(self) -> Kernel | None:
        """The compiled form of :meth:`evaluate` (:mod:`nf_pin.controllers.kernels.slotine_li_composite`) on arms
        of revolute and prismatic joints; None on any other (the simulator calls :meth:`evaluate`)."""
        if not self._evaluates_as(SlotineLiCompositeController):
            return None
        tree = kinematic_tree(self.model)
        if tree is None:
            return None
        n, p = self.n, self.pi0.size
        sl = SLParams(Lambda=self.Lambda, K_D=self.K_D, gamma=self.gamma, tree=tree,
                      work=np.zeros(regressor_work_size(n)))
        params = SLCParams(sl=sl, lambda_f=self.lambda_f, R=self.R, YM=np.zeros((n, p)), Yh=np.zeros((n, p)),
                           axes=np.zeros((n, n, 12)), eps=np.zeros(n),
                           ulim=np.full(n, np.inf) if self.actuator_limits is None else self.actuator_limits.copy())
        return Kernel(law=slc_stage, params=slc_pack(params), internals=sl_internals,  # packed: one array per stage
                      internal_names=("weights_norm", "weights_change"), internal_params=self.pi0)

    def internals(self, z) -> dict[str, float]:
        pi = z[:self.pi0.size]
        return {"weights_norm": float(np.linalg.norm(pi)), "weights_change": float(np.linalg.norm(pi - self.pi0))}

    def parameters(self) -> dict:
        return {**super().parameters(), "name": self.name, "lambda_f": self.lambda_f,
                "R": self.R.tolist() if np.ptp(self.R) else float(self.R[0])}

