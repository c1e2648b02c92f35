r"""The nominal arm's local model at each rule's centre: the prior of ``consequent_prior="nominal"``.

At a rule's centre ``x_c = (q_c, q'_c)`` the arm's inverse dynamics
``u = M(q) q'' + n(q, q')``, ``n = C(q, q') q' + g(q)``, linearised in x with ``q''`` entering
through ``M(q_c)``:

.. math:: u \approx M(q_c)\, q'' + \frac{\partial n}{\partial x}(x_c)\,(x - x_c) + n(x_c)

(``\partial n / \partial x`` by central differences of Pinocchio's RNEA, step 1e-6). That is the
local model a T-S rule about ``x_c`` would have if it were the arm, and it satisfies what Eq. (22)
needs (``G_i^{-1} = M(q_c)`` symmetric positive definite, the Appendix's ``G^{-1} = M``).

The identification uses it as a *prior* (:mod:`nf_pin.fuzzy.prior`): the arm is the nominal model
(what the controller may know, as the default ``nf`` variant's W(0) and Slotine-Li's theta(0) already
do), and the data pull the consequents away from it as far as the cross-validation allows. A model
identified this way is a grey-box model: its ``G^{-1}`` vs ``M(q)`` check is not independent of the
arm (the verdict says so).

With ``premise="q"`` the centres have no velocity: ``q'_c`` is the theta-weighted mean velocity of
the rule's data.
"""

from __future__ import annotations

import numpy as np

from nf_pin.fuzzy.prior import LocalPrior

__all__ = ["nominal_prior", "CONSEQUENT_PRIORS", "DERIVATIVE_STEP"]

#: ``consequent_prior`` choices: none (the data alone), or the nominal arm's local model.
CONSEQUENT_PRIORS = ("none", "nominal")
#: Central-difference step of dn/dx (rad, rad/s).
DERIVATIVE_STEP = 1e-6


def nominal_prior(arm, centers, theta, x, premise: str = "x") -> LocalPrior:
    """:class:`~nf_pin.fuzzy.prior.LocalPrior` of ``arm`` at the rules' centres (module docstring).

    Parameters
    ----------
    arm : Arm
        The nominal arm.
    centers : (m, p) array
        The rules' centres in the premise (p = 2n for ``premise="x"``, n for ``"q"``).
    theta : (N, m) array, x : (N, 2n) array
        Firing strengths and states of the training data (for the centres' velocities when
        ``premise="q"``).
    """
    n = arm.n
    centers = np.atleast_2d(np.asarray(centers, dtype=float))
    m = centers.shape[0]
    if premise == "q":
        w = theta / np.maximum(theta.sum(axis=0, keepdims=True), 1e-300)
        xc = np.hstack([centers, w.T @ x[:, n:]])
    else:
        xc = centers.copy()
    M = np.empty((m, n, n))
    N = np.empty((m, n, 2 * n))
    c = np.empty((m, n))
    h = DERIVATIVE_STEP
    for i in range(m):
        q, v = xc[i, :n], xc[i, n:]
        M[i] = arm.mass_matrix(q)
        c[i] = arm.nonlinear_effects(q, v)
        for k in range(2 * n):
            d = np.zeros(2 * n)
            d[k] = h
            N[i, :, k] = (arm.nonlinear_effects(q + d[:n], v + d[n:])
                          - arm.nonlinear_effects(q - d[:n], v - d[n:])) / (2 * h)
    return LocalPrior(center=xc, M=M, N=N, bias=c, source=f"nominal arm '{arm.name}' at the rules' centres")
