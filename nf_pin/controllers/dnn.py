r"""A dynamical-neural-network (DNN) controller by dynamic inversion: the paper's comparator [18].

The paper compares its NF controller (56 neurons) with a dynamic NN controller of the same
authors, [18] (F. C. Sun, Z. Q. Sun, N. Li, L. B. Zhang, "Robot adaptive control based on dynamic
inversion using dynamical neural networks", 1999, 154 neurons), described only by its title, its
neuron count and "the initial weights in the static and dynamic NN-based controllers are totally
unknown" (Sec. 4.2). This module reconstructs it (``docs/dnn.md`` says what is the paper's, what
comes from [11]-[13] and what is our choice): the NF controller's scheme, Eqs. (20)-(29), with the
T-S blend replaced by a dynamical neural network of the Poznyak et al. [11] /
Rovithakis-Christodoulou [12, 13] form

.. math::
    \dot{\hat x} = A \hat x + W_1 \sigma(\hat x) + W_2 \phi(\hat x) u,

``\sigma`` and ``\phi`` layers of sigmoid units of the network's own state ``\hat x`` (the paper's
"true dynamic system", Sec. 1; ``premise="plant"`` feeds them the plant's ``x`` as [12, 13] do).

**Inverse form** ("by the same derivation as that of (19)", Eq. (22)). With the robot structure
``d/dt \hat q = \hat q'`` and ``G = C B = W_2 \phi(\hat x)`` the network's input gain, multiplying
the metric dynamics by ``G^{-1}`` gives ``G^{-1} \tilde S_0 = G^{-1} \hat h + G^{-1} C A \hat x +
G^{-1} C W_1 \sigma(\hat x) + u``. As the paper does with ``\hat G_i^{-1}``, ``\hat A_i =
\hat G_i^{-1} C \hat A_i``, ``\hat b_i`` (Eq. (22)), the products are the learned weights:

.. math::
    \hat G^{-1}(\hat x) = \sum_k \phi_k(\hat x) \hat\Gamma_k, \qquad
    G_F^{-1} \tilde S_0 = \hat W Y + u - u_p, \qquad
    \hat W = (\hat\Gamma_1 \dots \hat\Gamma_{L_2} \mid \hat A \mid \hat W_1), \qquad
    Y = (\phi(\hat x) \otimes \hat h,\ \hat x,\ \sigma(\hat x)),

``\hat\Gamma_k`` (n x n), ``\hat A`` (n x 2n), ``\hat W_1`` (n x L_1), ``\hat W`` (n x n_a),
``n_a = n L_2 + 2n + L_1`` (:func:`dnn_neurons`; 154 on the two-link arm with
``L_1 = L_2 = 50``, counted as the paper counts its 56, the length of the regressor of Eq. (28)).

The controller, equation by equation (``S_0``, ``\hat h``, ``S_e`` exactly as the NF controller's):

- ``S_0 = r (\hat q - q_d) + (\hat q' - q_d')`` (Eq. (21)), ``\hat h = r (\hat q' - q_d') + r_0 S_0
  - q_d''`` (after Eq. (22)), ``S_e = r (q - \hat q) + (q' - \hat q')`` (Eq. (26));
- sigmoid units ``s_k = 1 / (1 + e^{-a_k}) - offset``, ``a_k = V_k \cdot \hat x + c_k`` (the logistic
  function, computed from ``e^{-|a_k|}``: no overflow), ``\phi = s_{1..L_2}``,
  ``\sigma = s_{L_2+1..L_2+L_1}``;
- dynamic inversion, Eq. (24): ``u_I = -\hat W Y``; control law, Eq. (25): ``u = u_I - K S_e``;
- network state, Eq. (23) with the robot structure: driven by ``u - u_p = u_I`` the inverse form
  gives ``\dot S_0 = -r_0 S_0`` whatever ``\hat W`` is, i.e. ``d/dt \hat q = \hat q'``,
  ``d/dt \hat q' = -\hat h`` (as ``nf_adaptive``);
- learning law, Eq. (29), with Eq. (37): ``d/dt \hat W = \eta (S_e Y^T + \sigma_m (W_0 - \hat W))``,
  ``\eta_j = c_j / (\|Y\|_\infty + 0.5)`` (times ``rate_scale``). The sign is the one that cancels
  ``S_e^T \tilde W Y`` in ``d/dt [\tfrac12 S_e^T M S_e + \tfrac12 tr(\tilde W^T \eta^{-1} \tilde W)]``
  (the Appendix's argument, Eqs. (A.1)-(A.2), with this ``Y``); ``tests/test_dnn.py`` checks it in
  closed loop (learning beats frozen weights, the flipped law diverges).

The units' input weights are fixed (the learned weights are the output layer, as in [11]-[13]):
unit ``k``'s hyperplane passes through a point of the desired path, ``V_k \cdot (\hat x -
x_d(t_k)) = 0`` (``t_k`` evenly over one period, as the RBF network's centres), with a seeded
random unit direction scaled by ``slope`` over the path's spread per coordinate, so that every
unit switches somewhere along the path (:func:`sigmoid_layer`). ``\hat W(0) = 0`` ("totally
unknown" weights), ``W_0 = \hat W(0)``.

The controller state is ``z = (\hat x, vec \hat W)`` (2n + n n_a numbers, row-major).
:func:`dnn_law` is the readable reference; :func:`nf_pin.controllers.kernels.dnn.dnn_law_into`
the compiled twin (``tests/test_dnn.py`` holds them equal).
"""

from __future__ import annotations

import numpy as np

from nf_pin.checks import number
from nf_pin.controllers.base import Controller, Kernel, Reference
from nf_pin.controllers.kernels.dnn import dnn_after_step, dnn_internals, dnn_params, dnn_stage
from nf_pin.controllers.nf_adaptive import PAPER_R0, PAPER_RATES, RATE_OFFSET, XHAT0_CHOICES
from nf_pin.controllers.pd import PAPER_K, PAPER_R, gain_matrix
from nf_pin.controllers.trajectory import paper_trajectory
from nf_pin.exceptions import InvalidInputError

__all__ = ["DNNController", "dnn_law", "dnn_neurons", "sigmoid_layer", "DEFAULT_HIDDEN", "DEFAULT_SLOPE",
           "DEFAULT_RATE_SCALE", "DEFAULT_SIGMA", "DEFAULT_SEED", "DEFAULT_OFFSET", "PREMISE_CHOICES"]

#: Sigmoid units per layer (L_1 = L_2): n_a = (n + 1) L + 2n = 154 on the two-link arm (n = 2).
DEFAULT_HIDDEN = 50
#: Slope of a unit per standard deviation of the desired path (see :func:`sigmoid_layer`).
DEFAULT_SLOPE = 2.0
#: Multiplier of the rates (37), chosen by measurement on fig2 (docs/dnn.md); the NF default 0.1 diverges.
DEFAULT_RATE_SCALE = 0.001
#: sigma-modification of Eq. (29) (the NF controller's default).
DEFAULT_SIGMA = 1e-3
#: Shift of the units: s = logistic - offset (0: the logistic in (0, 1); 0.5: bipolar, tanh/2).
DEFAULT_OFFSET = 0.0
#: Seed of the units' directions.
DEFAULT_SEED = 0
#: One period of the paper's trajectory (31) (as the RBF network's centres).
DEFAULT_SPAN = 2 * np.pi
#: "dnn": the units see the network's own state x-hat ([11], the paper's Sec. 1); "plant": x ([12, 13]).
PREMISE_CHOICES = ("dnn", "plant")


def dnn_neurons(n: int, hidden_phi: int, hidden_sigma: int) -> int:
    """``n_a = n L_2 + 2n + L_1``: the entries of ``Y = (\\phi \\otimes \\hat h, \\hat x, \\sigma)``."""
    return int(n) * int(hidden_phi) + 2 * int(n) + int(hidden_sigma)


def sigmoid_layer(trajectory, n_units: int, *, slope: float = DEFAULT_SLOPE, seed: int = DEFAULT_SEED,
                  span: float = DEFAULT_SPAN) -> tuple[np.ndarray, np.ndarray]:
    r"""Fixed input weights ``(V, c)`` of ``n_units`` sigmoid units on the desired path: (L, 2n), (L,).

    Unit ``k``: ``s_k(x) = logistic(V_k \cdot x + c_k)`` with ``V_k = slope \cdot d_k / \delta``
    (``d_k`` a seeded random unit vector in R^{2n}, ``\delta`` the standard deviation of each
    coordinate of ``x_d`` over ``[0, span)``, 1 where it is 0) and ``c_k = -V_k \cdot x_d(t_k)``,
    ``t_k = k \cdot span / L``: the unit is at 1/2 on the path point ``x_d(t_k)``.
    """
    L = int(n_units)
    t = np.arange(L) * (float(span) / L)
    q, v, _ = trajectory.evaluate(t)
    xs = np.concatenate([np.asarray(q, dtype=float), np.asarray(v, dtype=float)], axis=1)   # (L, 2n)
    tt = np.linspace(0.0, float(span), 400, endpoint=False)
    qq, vv, _ = trajectory.evaluate(tt)
    spread = np.concatenate([np.asarray(qq, dtype=float), np.asarray(vv, dtype=float)], axis=1).std(axis=0)
    spread = np.where(spread > 1e-9, spread, 1.0)
    d = np.random.default_rng(int(seed)).standard_normal((L, xs.shape[1]))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    V = float(slope) * d / spread[None, :]
    c = -np.sum(V * xs, axis=1)
    return np.ascontiguousarray(V), np.ascontiguousarray(c)


def dnn_law(q, v, qd, vd, ad, xhat, W, W0, V, c, hidden_phi: int, r, r0, K, rates, sigma: float,
            premise_plant: bool, offset: float = 0.0, learn: float = 1.0):
    r"""One evaluation of the DNN controller (module docstring): torque and state derivatives.

    Parameters
    ----------
    q, v, qd, vd, ad : (n,) plant state and desired position, velocity, acceleration.
    xhat : (2n,) the network's state ``(\hat q, \hat q')``.
    W, W0 : (n, n_a) weights ``\hat W`` and the sigma-modification anchor ``W_0``.
    V, c : (L_2 + L_1, 2n), (L_2 + L_1,) the units' input weights; the first ``hidden_phi`` are ``\phi``.
    r, r0, K, rates : (n,) diagonals (``rate_scale`` already applied to ``rates``).
    sigma : float, Eq. (29). premise_plant : units fed ``x`` (True) or ``\hat x`` (False).
    offset : the units' shift, ``s_k = logistic(V_k \cdot z + c_k) - offset`` ([11]'s ``a/(1+e^{-bx}) - c``).
    learn : multiplies ``d/dt \hat W`` (1 = Eq. (29), -1 flipped, 0 frozen; for tests).

    Returns
    -------
    u : (n,) Eq. (25). xhat_dot : (2n,) ``(\hat q', -\hat h)``, Eq. (23). W_dot : (n, n_a) Eq. (29).
    """
    n = q.shape[0]
    qh, vh = xhat[:n], xhat[n:]
    S0 = r * (qh - qd) + (vh - vd)                                   # Eq. (21)
    hhat = r * (vh - vd) + r0 * S0 - ad                              # h-hat after Eq. (22)
    Se = r * (q - qh) + (v - vh)                                     # Eq. (26)
    zin = np.concatenate((q, v)) if premise_plant else xhat
    a = V @ zin + c
    e = np.exp(-np.abs(a))                                           # logistic units, overflow-free
    s = np.where(a >= 0, 1.0 / (1.0 + e), e / (1.0 + e)) - offset
    phi, sig = s[:hidden_phi], s[hidden_phi:]
    Y = np.concatenate((np.outer(phi, hhat).ravel(), xhat, sig))     # (phi (x) h-hat, x-hat, sigma)
    u = -(W @ Y) - K * Se                                            # Eqs. (24), (25)
    eta = rates / (np.max(np.abs(Y)) + RATE_OFFSET)                  # Eq. (37)
    W_dot = (learn * eta)[:, None] * (np.outer(Se, Y) + sigma * (W0 - W))  # Eq. (29)
    xhat_dot = np.concatenate((vh, -hhat))                           # Eqs. (20), (23)
    return u, xhat_dot, W_dot


class DNNController(Controller):
    r"""Dynamic-inversion DNN adaptive controller (module docstring), zero initial weights.

    Parameters
    ----------
    arm : Arm
        The nominal arm (only its number of joints is used: the network knows no model).
    trajectory : object with ``evaluate(t) -> (q, v, a)``, optional
        The desired path the units are placed on (the scenario's; the factory passes it; the
        paper's trajectory (31) of ``arm`` when omitted).
    hidden : int
        Sigmoid units per layer, ``L_1 = L_2`` (50: 154 neurons on the two-link arm).
    hidden_phi, hidden_sigma : int, optional
        ``L_2`` (input-gain layer ``\phi``) and ``L_1`` (drift layer ``\sigma``) separately.
    slope, seed : the units' slope per path standard deviation and the seed of their directions.
    offset : the units' shift (0: logistic in (0, 1); 0.5: bipolar in (-1/2, 1/2)), [11]'s ``c``.
    r, K, r0, rates : the NF controller's gains (Eqs. (36)-(37)); on arms other than the paper's the
        factory gives the gain rule's (``nf_pin.controllers.gains``).
    rate_scale : multiplies every ``\eta_j`` (0.001, measured in docs/dnn.md; the NF default 0.1 diverges;
        1 = Eq. (37) as printed).
    sigma : Eq. (29)'s sigma-modification (1e-3).
    xhat0 : "desired" (``\hat x(0) = x_d(0)``, the NF default) or "plant" (``\hat x(0) = x(0)``).
    premise : "dnn" (units fed ``\hat x``) or "plant" (fed ``x``).
    W_init : "zero" or an (n, n_a) array, ``\hat W(0)`` (also the anchor ``W_0``).
    """

    name = "dnn"

    def __init__(self, arm, *, trajectory=None, hidden: int = DEFAULT_HIDDEN, hidden_phi=None, hidden_sigma=None,
                 slope=DEFAULT_SLOPE, seed: int = DEFAULT_SEED, r=PAPER_R, K=PAPER_K, r0=PAPER_R0,
                 rates=PAPER_RATES, rate_scale=DEFAULT_RATE_SCALE, sigma=DEFAULT_SIGMA, xhat0="desired",
                 premise="dnn", offset=DEFAULT_OFFSET, W_init="zero") -> None:
        n = int(arm.n)
        self.n = n
        self.r = gain_matrix(r, n, "r")
        self.K = gain_matrix(K, n, "K")
        self.r0 = gain_matrix(r0, n, "r0")
        self.rates = gain_matrix(rates, n, "rates")
        self.rate_scale = number(rate_scale, "rate_scale", minimum=0)
        self.sigma = number(sigma, "sigma", minimum=0)
        self.slope = number(slope, "slope", minimum=0)
        self.offset = number(offset, "offset", minimum=0)
        if self.slope <= 0:
            raise InvalidInputError(f"slope must be a positive number, got {slope!r}")
        self.hidden_phi = _count(hidden if hidden_phi is None else hidden_phi, "hidden_phi")
        self.hidden_sigma = _count(hidden if hidden_sigma is None else hidden_sigma, "hidden_sigma")
        if xhat0 not in XHAT0_CHOICES:
            raise InvalidInputError(f"xhat0 must be one of {', '.join(XHAT0_CHOICES)}, got {xhat0!r}")
        if premise not in PREMISE_CHOICES:
            raise InvalidInputError(f"premise must be one of {', '.join(PREMISE_CHOICES)}, got {premise!r}")
        self.xhat0, self.premise = xhat0, premise
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise InvalidInputError(f"seed must be a whole number, got {seed!r}")
        self.seed = int(seed)
        if trajectory is None:
            trajectory = paper_trajectory(arm)
        if not callable(getattr(trajectory, "evaluate", None)):
            raise InvalidInputError("trajectory must be a desired trajectory (an object with evaluate(t))")
        self.V, self.c = sigmoid_layer(trajectory, self.hidden_phi + self.hidden_sigma, slope=self.slope,
                                       seed=self.seed)
        if self.V.shape[1] != 2 * n:
            raise InvalidInputError(f"trajectory has {self.V.shape[1] // 2} joints, the arm {n}")
        self.n_a = dnn_neurons(n, self.hidden_phi, self.hidden_sigma)
        self.neurons = self.n_a
        if isinstance(W_init, str):
            if W_init != "zero":
                raise InvalidInputError(f"W_init must be 'zero' or an array of shape {(n, self.n_a)}, got {W_init!r}")
            W = np.zeros((n, self.n_a))
        else:
            W = np.array(W_init, dtype=float)
            if W.shape != (n, self.n_a) or not np.all(np.isfinite(W)):
                raise InvalidInputError(f"W_init must be a finite array of shape {(n, self.n_a)}, got {W.shape}")
        self.W_init = W
        self.W0 = W.copy()
        self._learn = 1.0  # -1 flips the learning law's sign (tests); 0 freezes the weights

    @property
    def state_size(self) -> int:
        """``2n + n n_a``: ``\\hat x`` then ``vec \\hat W`` (row-major)."""
        return 2 * self.n + self.n * self.n_a

    def initial_state(self, q0, v0, ref0: Reference) -> np.ndarray:
        xhat = np.concatenate([q0, v0]) if self.xhat0 == "plant" else np.concatenate([ref0.q, ref0.v])
        return np.concatenate([np.asarray(xhat, dtype=float), self.W_init.ravel()])

    def split_state(self, z):
        """``(\\hat x, \\hat W)`` from ``z`` (views); also for (T, nz) stacks."""
        z = np.asarray(z)
        return z[..., :2 * self.n], z[..., 2 * self.n:].reshape(z.shape[:-1] + (self.n, self.n_a))

    def evaluate(self, t, q, v, ref: Reference, z):
        xhat, W = self.split_state(z)
        u, xhat_dot, W_dot = dnn_law(q, v, ref.q, ref.v, ref.a, xhat, W, self.W0, self.V, self.c, self.hidden_phi,
                                     self.r, self.r0, self.K, self.rate_scale * self.rates, self.sigma,
                                     self.premise == "plant", self.offset, self._learn)
        return u, np.concatenate([xhat_dot, W_dot.ravel()])

    def kernel(self) -> Kernel:
        """The compiled form of :meth:`evaluate` (:func:`nf_pin.controllers.kernels.dnn.dnn_law_into`, same law),
        on the parameters as they are now (``_learn`` included); the weights advanced once per step by
        :func:`~nf_pin.controllers.kernels.dnn.dnn_after_step` (RK4's step of their linear law in closed form)."""
        def params(dt: float) -> np.ndarray:
            return dnn_params(W0=self.W0, VcT=np.concatenate([self.V, self.c[:, None]], axis=1).T,
                              hidden_phi=self.hidden_phi,
                              gains=np.stack([self.r, self.r0, self.K, self.rate_scale * self.rates]),
                              sigma=self.sigma, learn=self._learn, premise_plant=self.premise == "plant",
                              offset=self.offset, rate_offset=RATE_OFFSET, h=dt)

        # the weights are the kernel's discrete state: dnn_after_step advances them once per step (RK4 exactly)
        return Kernel(law=dnn_stage, params=params(np.nan), with_dt=params, reads_time=False,
                      after_step=dnn_after_step, discrete=self.n * self.n_a, internals=dnn_internals,
                      internal_names=("weights_norm", "weights_change"),
                      internal_params=np.ascontiguousarray(self.W_init if np.any(self.W_init) else np.zeros((0, 0)),
                                                           dtype=float))

    def internals(self, z) -> dict[str, float]:
        _, W = self.split_state(z)
        return {"weights_norm": float(np.linalg.norm(W)), "weights_change": float(np.linalg.norm(W - self.W_init))}

    def parameters(self) -> dict:
        return {"name": self.name, "r": self.r.tolist(), "K": self.K.tolist(), "r0": self.r0.tolist(),
                "rates": self.rates.tolist(), "rate_scale": self.rate_scale, "sigma": self.sigma,
                "xhat0": self.xhat0, "premise": self.premise, "hidden_phi": self.hidden_phi,
                "hidden_sigma": self.hidden_sigma, "slope": self.slope, "offset": self.offset, "seed": self.seed,
                "neurons": self.neurons, "weights": self.n * self.n_a,
                "W_init": "zero" if not np.any(self.W_init) else "given"}


def _count(value, label: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
        raise InvalidInputError(f"{label} must be a whole number >= 1, got {value!r}")
    return int(value)
