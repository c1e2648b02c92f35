r"""An adaptive RBF neural-network controller: the kind of static-NN baseline the paper compares to.

The paper compares against a static NN controller ([20], 142 neurons) and a dynamic NN one
([18], 154 neurons), described only by their neuron counts; both start from "totally unknown"
weights. This baseline is a Ge-Lee-Harris-style structured RBF network (S. S. Ge, T. H. Lee,
C. J. Harris, *Adaptive Neural Network Control of Robotic Manipulators*, 1998, ch. 4), on the
paper's metric (13) as the sliding variable:

.. math::
    e = q - q_d, \quad s = \dot e + r e, \quad \dot q_r = \dot q_d - r e, \quad
    \ddot q_r = \ddot q_d - r \dot e,

The network approximates ``M(q) \ddot q_r + C(q, \dot q) \dot q_r + G(q)``. Each entry of
``M``, of the Christoffel array ``\Gamma_{ijk}`` (``C(q, \dot q) \dot q_r = \sum_{jk}
\Gamma_{ijk}(q) \dot q_j \dot q_{r,k}``, Property 2) and of ``G`` is a function of ``q``, each
expanded on the same ``N`` Gaussian RBFs ``\phi_k(q) = \exp(-\|q - c_k\|^2 / w^2)``. So, with
``\psi = (\ddot q_r, \dot q \otimes \dot q_r, 1)`` (length ``L = n + n^2 + 1``),

.. math::
    u_j = \sum_k \phi_k(q)\, \hat w_{jk}^T \psi - K_j s_j, \qquad
    \dot{\hat w}_{jk} = -\Gamma (\phi_k(q) \psi\, s_j + \sigma \hat w_{jk}),

with ``\hat w(0) = 0``. The Lyapunov function ``\tfrac12 s^T M s + \tfrac1{2\Gamma} \|\tilde w\|^2``
gives ``\dot V = -s^T K s - \sigma \dots`` plus the network's approximation error (the usual
sigma-modification argument). The attribute ``neurons`` is the number of RBF centres ``N`` (default 142,
the size of the paper's static NN [20]; the NF controller has 56).

Centres lie on the desired path: ``N`` samples of ``q_d(t)`` over one period, so that the
network covers where the arm is asked to go on any n-joint arm (a tensor grid would need
``N^{1/n}`` points per joint); width ``w`` defaults to twice the mean spacing of consecutive
centres, at least 0.05.

The Gaussians are cut off: ``\phi_k = 0`` where ``\|q - c_k\|^2 / w^2`` exceeds ``support``
(:data:`DEFAULT_SUPPORT` = 30, so every value left out is below ``e^{-30} = 9.4e-14`` of a Gaussian's peak;
``inf``: none), the same in :func:`rbf_law` and in the compiled kernel. Then a stage's torque and the
weights' learning term involve only the centres near ``q`` (about 30 of the 142 over fig2's first 0.2 s,
50-75 on average over 5 s, on the two-link arm, the UR5 and the Panda); the others' weights only leak
(``\dot{\hat w}_{jk} = -\Gamma \sigma \hat w_{jk}``). A 5 s fig2 run with the cut-off is the run without it
to 1e-13 of the largest ``q``, ``\dot q`` and torque on the two-link arm and the Panda
(``tests/test_rbf_support.py``).
"""

from __future__ import annotations

import numpy as np

from nf_pin.checks import number
from nf_pin.controllers.base import Controller, Kernel, Reference
from nf_pin.controllers.kernels.rbf import (
    RBFParams,
    rbf_after_step,
    rbf_index_size,
    rbf_internals,
    rbf_pack,
    rbf_stage,
    rbf_workspace_size,
    rk4_coefficients,
)
from nf_pin.controllers.pd import PAPER_K, PAPER_R, gain_matrix
from nf_pin.controllers.trajectory import paper_trajectory
from nf_pin.exceptions import InvalidInputError

__all__ = ["RBFNNController", "rbf_law", "path_centers", "DEFAULT_CENTERS", "DEFAULT_GAMMA", "DEFAULT_SIGMA",
           "DEFAULT_SUPPORT"]

#: Neurons of the paper's static NN controller [20].
DEFAULT_CENTERS = 142
#: Adaptation gain (from 10, 30, 100, 300 the error falls with gamma; 100 is the documented
#: choice, docs/controller.md) and sigma-modification.
DEFAULT_GAMMA = 100.0
DEFAULT_SIGMA = 1e-3
#: The Gaussians' cut-off (module docstring): ``\phi_k = 0`` where ``\|q - c_k\|^2 / w^2 > 30``, so every value left
#: out is below ``e^{-30} = 9.4e-14`` of a Gaussian's peak (1). The runs' difference from the uncut ones grows as
#: ``e^{-support}``: 30 keeps 5 s fig2 runs within 1e-13 of them (at 28: 9e-13 of the two-link arm's torque).
DEFAULT_SUPPORT = 30.0
#: One period of the paper's trajectory (31) (integer angular frequencies).
DEFAULT_SPAN = 2 * np.pi


def path_centers(trajectory, count: int, *, span: float = DEFAULT_SPAN) -> np.ndarray:
    """``count`` RBF centres ``q_d(t_k)``, ``t_k`` evenly over ``[0, span)``: (count, n)."""
    t = np.arange(int(count)) * (float(span) / int(count))
    q, _, _ = trajectory.evaluate(t)
    return np.asarray(q, dtype=float)


def rbf_law(q, v, qd, vd, ad, W, centers, inv_width2, lam, K, gamma, sigma, support=DEFAULT_SUPPORT):
    r"""One evaluation: torque and ``d/dt \hat W`` (W: (n, N, L)). Pure function over arrays.

    ``\phi_k = 0`` where ``a_k = \|q - c_k\|^2 / w^2`` exceeds ``support`` (the cut-off, module docstring; ``inf``:
    none)."""
    e = q - qd
    ed = v - vd
    s = ed + lam * e
    vr = vd - lam * e
    ar = ad - lam * ed
    d = q[None, :] - centers
    a = np.sum(d * d, axis=1) * inv_width2
    phi = np.where(a <= support, np.exp(-a), 0.0)                    # (N,)
    psi = np.concatenate((ar, np.outer(v, vr).ravel(), np.ones(1)))  # (L,)
    basis = np.outer(phi, psi)                                       # (N, L)
    u = np.einsum("jkl,kl->j", W, basis) - K * s
    W_dot = -gamma * (s[:, None, None] * basis[None] + sigma * W)
    return u, W_dot


class RBFNNController(Controller):
    r"""Structured adaptive RBF network controller (module docstring), zero initial weights.

    Parameters
    ----------
    arm : Arm
        The nominal arm (only its number of joints is used: the network knows no model).
    centers : (N, n) array, optional
        RBF centres; default :func:`path_centers` of ``trajectory``.
    trajectory : SinusoidTrajectory, optional
        Where to put the default centres (the paper's trajectory (31) of ``arm`` when omitted).
    n_centers : int
        Number of default centres (142).
    width : float, optional
        Gaussian width ``w`` (rad).
    K, r : the paper's gains (100, 80) and (12, 12): ``-K s`` is the NF controller's PD part.
    gamma, sigma : adaptation gain and sigma-modification.
    support : float
        The Gaussians' cut-off (module docstring): ``\phi_k = 0`` where ``\|q - c_k\|^2 / w^2 > support``;
        :data:`DEFAULT_SUPPORT` (30), ``inf`` for none.
    """

    name = "rbf-nn"

    def __init__(self, arm, *, centers=None, trajectory=None, n_centers: int = DEFAULT_CENTERS, width=None,
                 K=PAPER_K, r=PAPER_R, gamma=DEFAULT_GAMMA, sigma=DEFAULT_SIGMA, support=DEFAULT_SUPPORT) -> None:
        n = arm.n
        self.n = n
        self.K = gain_matrix(K, n, "K")
        self.r = gain_matrix(r, n, "r")
        if centers is None:
            if isinstance(n_centers, bool) or int(n_centers) < 1:
                raise InvalidInputError(f"n_centers must be a whole number >= 1, got {n_centers!r}")
            if trajectory is None:
                trajectory = paper_trajectory(arm)
            centers = path_centers(trajectory, int(n_centers))
        centers = np.array(centers, dtype=float)
        if centers.ndim != 2 or centers.shape[1] != n or centers.shape[0] < 1 or not np.all(np.isfinite(centers)):
            raise InvalidInputError(f"centers must be a finite (N, {n}) array, got shape {centers.shape}")
        self.centers = centers
        if width is None:
            gaps = np.linalg.norm(np.diff(centers, axis=0), axis=1) if len(centers) > 1 else np.ones(1)
            width = max(2.0 * float(np.mean(gaps)), 0.05)
        width = float(width)
        if not np.isfinite(width) or width <= 0:
            raise InvalidInputError(f"width must be a positive number, got {width}")
        self.width = width
        self.inv_width2 = 1.0 / width ** 2
        self.gamma = float(gamma)
        self.sigma = float(sigma)
        if not (np.isfinite(self.gamma) and self.gamma >= 0 and np.isfinite(self.sigma) and self.sigma >= 0):
            raise InvalidInputError(f"gamma and sigma must be numbers >= 0, got {gamma!r}, {sigma!r}")
        no_cut = isinstance(support, (float, np.floating)) and support == np.inf
        self.support = np.inf if no_cut else number(support, "support (the Gaussians' cut-off; inf: none)",
                                                    minimum=0.0, strict=True)
        self.L = n + n * n + 1
        self.neurons = int(centers.shape[0])
        self.shape = (n, self.neurons, self.L)

    def initial_state(self, q0, v0, ref0: Reference) -> np.ndarray:
        """Zero initial weights (the 'totally unknown' start).

        Parameters
        ----------
        q0, v0 : (n,) arrays
            The arm's initial joint positions and velocities.
        ref0 : Reference
            The desired trajectory at t = 0.

        Returns
        -------
        array
            Zeros, (n N L,).
        """
        return np.zeros(int(np.prod(self.shape)))  # "totally unknown" initial weights

    def evaluate(self, t, q, v, ref: Reference, z):
        """Torque and weight derivative of the RBF law (module docstring).

        Parameters
        ----------
        t : float
            Time (s).
        q, v : (n,) arrays
            Joint positions and velocities.
        ref : Reference
            Desired position, velocity and acceleration at ``t``.
        z : array
            The weights ``W_hat`` flattened, (n N L,).

        Returns
        -------
        u : (n,) array
            The torque (N m or N).
        z_dot : array
            ``d/dt W_hat`` flattened, (n N L,).
        """
        W = z.reshape(self.shape)
        u, W_dot = rbf_law(q, v, ref.q, ref.v, ref.a, W, self.centers, self.inv_width2, self.r, self.K,
                           self.gamma, self.sigma, self.support)
        return u, W_dot.ravel()

    def kernel(self) -> Kernel | None:
        """The compiled form of :meth:`evaluate` (:func:`nf_pin.controllers.kernels.rbf.rbf_law_into`, same law), the
        weights advanced once per step by :func:`~nf_pin.controllers.kernels.rbf.rbf_after_step` (RK4's step of
        their linear law in closed form; ``params`` for the run's step from ``with_dt``).

        Returns
        -------
        Kernel or None
            None when a subclass overrides :meth:`evaluate` (the simulator then calls it).
        """
        if not self._evaluates_as(RBFNNController):
            return None
        n, Nc, L = self.n, self.centers.shape[0], self.L

        def params(dt: float) -> np.ndarray:
            return rbf_pack(RBFParams(
                centers=np.ascontiguousarray(self.centers.T, dtype=float), lam=self.r, K=self.K,
                inv_width2=self.inv_width2, gamma=self.gamma, sigma=self.sigma, support=self.support,
                rk4=rk4_coefficients(dt, self.gamma, self.sigma), stages=np.zeros((4, Nc + L + n + 1)),
                held=np.zeros(n * Nc * L),
                work=np.zeros(rbf_workspace_size(n, Nc)), ibits=np.zeros(rbf_index_size(Nc), dtype=np.int64)))

        # the weights are the kernel's discrete state: rbf_after_step advances them once per step (RK4 exactly)
        return Kernel(law=rbf_stage, params=params(np.nan), with_dt=params, reads_time=False,
                      after_step=rbf_after_step, discrete=n * Nc * L, internals=rbf_internals,
                      internal_names=("weights_norm", "weights_change"),
                      internal_params=np.zeros(0))

    def internals(self, z) -> dict[str, float]:
        """The size of the weights (zero at the start, so also how far they moved).

        Parameters
        ----------
        z : array
            The controller's state.

        Returns
        -------
        dict of str -> float
            ``weights_norm`` and ``weights_change``, both ``|z|``.
        """
        w = float(np.linalg.norm(z))
        return {"weights_norm": w, "weights_change": w}

    def parameters(self) -> dict:
        """JSON-ready description of the gains and the network.

        Returns
        -------
        dict
            ``name``, ``K``, ``r``, ``neurons``, ``width``, ``gamma``, ``sigma``, ``support`` (the cut-off;
            ``inf``, written ``null`` in JSON: none), ``basis_per_neuron`` and the number of ``weights``.
        """
        return {"name": self.name, "K": self.K.tolist(), "r": self.r.tolist(), "neurons": self.neurons,
                "width": self.width, "gamma": self.gamma, "sigma": self.sigma, "support": self.support,
                "basis_per_neuron": self.L, "weights": int(np.prod(self.shape))}
