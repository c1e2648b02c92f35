r"""The dynamic-inversion neuro-fuzzy (NF) adaptive controller, Sec. 3 of the paper, Eqs. (20)-(29).

Notation (``n`` joints, ``m`` rules; ``r``, ``r_0``, ``K``, ``eta`` diagonal, stored as vectors):

- plant state ``x = (q, q')``, desired ``x_d = (q_d, q_d')``, ``C = [r, I]`` (n x 2n),
  ``\bar A = [[0, I], [0, 0]]`` (Eqs. (5), (13));
- NF-system state ``\hat x = (\hat q, \hat q')`` (Eq. (20)), its tracking metric
  ``S_0 = C (\hat x - x_d) = r (\hat q - q_d) + (\hat q' - q_d')`` (Eq. (21));
- ``\hat h = C \bar A \hat x + r_0 S_0 - C \dot x_d = r (\hat q' - q_d') + r_0 S_0 - q_d''``
  (after Eq. (22); ``C \bar A \hat x = r \hat q'``);
- firing strengths ``\theta = \theta(z)`` of the identified T-S model (Eq. (9)), with the premise
  ``z`` taken from ``\hat x`` (``premise="nf"``, the paper's "input to the nonlinear components
  is its own state") or from ``x`` (``premise="plant"``);
- regressor ``Y = (\theta \otimes \hat h, \theta \otimes \hat x, \theta)`` of length
  ``n_a = (3n+1) m`` (Eq. (28), ordered to match ``W``, see below);
- weights ``\hat W = (\hat G_1^{-1} .. \hat G_m^{-1} | \hat A_1 .. \hat A_m | \hat b_1 .. \hat b_m)``
  (n x n_a, Eq. (28)), so that
  ``\hat W Y = \sum_i \theta_i \hat G_i^{-1} \hat h + \sum_i \theta_i (\hat A_i \hat x + \hat b_i)``.

The controller, equation by equation:

- Dynamic inversion, Eq. (24): ``u_I = -\hat W Y``.
- Control law, Eq. (25): ``u = u_I - K C \tilde x`` with ``\tilde x = x - \hat x``; the PD part
  is ``u_p = -K S_e`` with ``S_e = C \tilde x`` (Eq. (26)).
- NF system, Eqs. (20)-(23): the NF system is driven by ``u - u_p = u_I``; then Eq. (22) reads
  ``G_F^{-1} \tilde S_0 = \hat W Y + u_I = 0``, i.e. ``\dot S_0 = -r_0 S_0`` (Eq. (23)), whatever
  ``\hat W`` is. With the robot structure of (20) (upper block ``d/dt \hat q = \hat q'``) this
  is, exactly, ``d/dt \hat q = \hat q'``, ``d/dt \hat q' = q_d'' - r (\hat q' - q_d') - r_0 S_0
  = -\hat h``. That is ``xhat_dynamics="reference"``: exact for (22)-(24), but (22) blends
  ``\hat G_i^{-1}`` where the T-S system (20) that defines ``\hat x`` blends ``\hat B_i = \hat G_i``,
  so it is not (20) unless one rule fires. ``xhat_dynamics="ts_model"`` (``nf-paper``, the literal
  reading) integrates (20) itself, driven by ``u_I`` (:func:`ts_model_acceleration`); then
  ``\hat x`` depends on ``\hat W``. Under "reference", ``\hat q - q_d`` obeys
  ``e'' + (r + r_0) e' + r r_0 e = 0`` (poles ``-r``, ``-r_0``): with ``r_0 = 0.12`` the
  NF reference reaches ``x_d`` with an 8.3 s time constant.
- Learning law, Eq. (29): ``d/dt \hat W = \eta (S_e Y^T + \sigma (W_0 - \hat W))``, ``\eta``
  multiplying from the left, with Eq. (37) ``\eta_j = c_j / (\|Y\|_\infty + 0.5)`` (times
  ``rate_scale``; ``\|Y\|_\infty`` per ``rate_norm``: ``"sup"``, Eq. (2)'s running supremum of the
  Euclidean ``|Y|`` (``nf-paper``), ``"l2"`` the instantaneous ``|Y|``, ``"max_entry"`` the largest
  ``|Y_k|`` at the current instant; :func:`rate_norm_value`). The sign
  is the one that cancels ``S_e^T \tilde W Y`` in the Lyapunov derivative (A.2), with
  ``\tilde W = W - \hat W``: ``d/dt \tfrac12 tr(\tilde W^T \eta^{-1} \tilde W) =
  -tr(\dot{\hat W}^T \eta^{-1} \tilde W) = -S_e^T \tilde W Y - \sigma tr((W_0 - \hat W)^T \tilde W)``.

The controller state is ``z = (\hat x, vec(\hat W))`` (2n + n n_a numbers, ``vec`` row-major).
The arithmetic of one evaluation lives in :func:`nf_law`, a pure function over arrays (ready for
a JIT); :class:`NFAdaptiveController` only holds the parameters. The simulator runs the same arithmetic
compiled (numba, ``nf_pin/controllers/kernels/nf.py``, citing the same equations) through
:meth:`NFAdaptiveController.kernel`; ``tests/test_kernels.py`` holds the two (and :meth:`NFAdaptiveController.signals`)
together at seeded random models, states and weights.

The composite law (docs/controller.md Sec. 12; a term of the ``nf`` preset on the paper's arm) adds a
torque-prediction-error term to (29): :func:`composite_law`, its filters appended to ``z``.

Choices the paper leaves open are parameters: ``sigma``, ``xhat0``, ``premise``,
``rate_scale``, ``W0``, ``bias0``, ``rate_norm``, ``xhat_dynamics``; see :class:`NFAdaptiveController`,
``docs/controller.md`` and ``docs/readings.md`` (the quote and the literal value of each).
The constructor takes the arrays of one variant; the variants themselves are data, the settings of
:mod:`nf_pin.controllers.settings` (the presets ``nf-paper``, the paper as written, and ``nf``, in
:mod:`nf_pin.controllers.presets`), which :func:`nf_pin.controllers.nf_accuracy.build_nf_controller`
turns into a controller and :func:`nf_pin.controllers.resolve.resolve` decides on an arm.

Quantities along a run (the Lyapunov function (A.1), the gain condition (30) for a run, ``\hat x(t)``
in closed form) need the simulator and live above it, in :mod:`nf_pin.simulation.nf_analysis`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from nf_pin.checks import number
from nf_pin.controllers.base import RK4_REAL_LIMIT, Controller, Kernel, Reference
from nf_pin.controllers.kernels.nf import (
    RATE_NORM_CODES,
    NFBasisParams,
    NFParams,
    NFPlainParams,
    composite_workspace_size,
    nf_after_step,
    nf_basis_stage,
    nf_internals,
    nf_internals_basis,
    nf_pack,
    nf_plain_stage,
    nf_stage,
    nf_workspace_size,
    onset_factor,
    warmup_factor,
)
from nf_pin.controllers.pd import PAPER_K, PAPER_R, gain_matrix
from nf_pin.controllers.settings import PaperLaw
from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.membership import firing_strengths

__all__ = [
    "NFAdaptiveController", "nf_law", "nf_signals", "firing_strengths", "PAPER_R0", "PAPER_RATES", "DEFAULT_SIGMA",
    "DEFAULT_RATE_SCALE", "DEFAULT_XHAT0", "CONSTRUCTOR_LAW", "XHAT0_CHOICES", "PREMISE_CHOICES", "RATE_NORMS",
    "XHAT_DYNAMICS", "W0_CHOICES", "rate_norm_value", "ts_model_acceleration", "regressor", "shaped_bracket",
    "premise_rate",
    "composite_law", "composite_filters0", "composite_sizes", "COMPOSITE_SCALES", "COMPOSITE_KEYS",
]

#: Eq. (36): r_0 = 0.12 I.
PAPER_R0 = 0.12
#: Eq. (37): eta_j = c_j / (||Y||_inf + 0.5), c = (222.5, 221.3) for the two-link arm.
PAPER_RATES = (222.5, 221.3)
#: Eq. (37)'s offset in the rate normalisation.
RATE_OFFSET = 0.5
#: The constructor's defaults, as one law: Eq. (29) as written (no added term) with sigma = 1e-3 (not given by
#: the paper), the rates (37) x0.1 (the paper's make the learning loop unstable on the two-link arm with the
#: instantaneous ||Y||: docs/controller.md Sec. 4), x-hat(0) = x_d(0), the reference x-hat (23), the largest
#: entry of Y and the model's b_i. The named variants are the presets (nf_pin.controllers.presets).
CONSTRUCTOR_LAW = PaperLaw(rate_scale=0.1, rate_norm="max_entry", xhat_dynamics="reference", xhat0="desired",
                           premise="nf", sigma=1e-3, W0="initial", bias0="model", r0=PAPER_R0)
DEFAULT_SIGMA = CONSTRUCTOR_LAW.sigma
DEFAULT_RATE_SCALE = CONSTRUCTOR_LAW.rate_scale
DEFAULT_XHAT0 = CONSTRUCTOR_LAW.xhat0
XHAT0_CHOICES = ("plant", "desired")
#: Readings of ``||Y||_inf`` in Eq. (37) (docs/readings.md): Eq. (2)'s running sup of the
#: Euclidean |Y| (the paper's), the instantaneous Euclidean |Y|, the instantaneous largest entry.
RATE_NORMS = ("sup", "l2", "max_entry")
#: How x-hat is integrated: Eq. (20) driven by u_I (the paper's), or Eq. (23) imposed (a reference model).
XHAT_DYNAMICS = ("ts_model", "reference")
#: The sigma-modification anchor W_0 of Eq. (29): W-hat(0), or zero (the classic leak).
W0_CHOICES = ("initial", "zero")
PREMISE_CHOICES = ("nf", "plant")
BIAS0_CHOICES = ("zero", "model")
#: The composite law's row gain ``g_j``: the warm-up ``\phi(t)`` of the rates, or 1.
COMPOSITE_SCALES = ("warmup", "none")
#: The keys of the ``composite`` dict (:class:`NFAdaptiveController`, :func:`composite_law`).
COMPOSITE_KEYS = ("lam", "kappa", "gamma", "scale", "bracket", "memory", "onset")


# ---------------------------------------------------------------------------------------------
# the arithmetic: pure functions over arrays
# ---------------------------------------------------------------------------------------------
def rate_norm_value(Y: np.ndarray, rate_norm: str, y_sup: np.ndarray | None = None) -> float:
    r"""``\|Y\|_\infty`` of Eq. (37) under the reading ``rate_norm``.

    - ``"sup"``: Eq. (2), ``\|f\|_\infty = \mathrm{ess\,sup}_t |f(t)|`` with ``|.|`` the Euclidean
      norm (Eq. (1)), read causally: the running maximum of ``|Y|`` over every evaluation so far,
      carried in ``y_sup`` ((1,) array, updated in place; the RK4 stages lie within one step of
      the accepted states);
    - ``"l2"``: the Euclidean ``|Y(t)|`` at the current instant;
    - ``"max_entry"``: ``\max_k |Y_k(t)|`` at the current instant.
    """
    if rate_norm == "max_entry":
        return float(np.max(np.abs(Y)))
    norm = float(np.sqrt(Y @ Y))
    if rate_norm == "sup":
        if y_sup is None:
            raise InvalidInputError("rate_norm='sup' needs the running maximum y_sup (a (1,) array)")
        y_sup[0] = max(float(y_sup[0]), norm)
        return float(y_sup[0])
    return norm


def ts_model_acceleration(W: np.ndarray, theta: np.ndarray, xhat: np.ndarray, uI: np.ndarray) -> np.ndarray:
    r"""``d/dt \hat q'`` of the dynamic NF system, Eq. (20), driven by ``u - u_p = u_I``.

    Eq. (20) blended over the rules (as (7)): ``\dot{\hat x} = \bar A \hat x + \sum_i \theta_i
    (\hat A_i \hat x + \hat b_i + \hat B_i u_I)``. For a robot the estimates have zero upper
    blocks, and the definitions after (22) (``\hat G_i = C \hat B_i``, ``\hat A_i^{(22)} =
    \hat G_i^{-1} C \hat A_i^{(20)}``, ``\hat b_i^{(22)} = \hat G_i^{-1} C \hat b_i^{(20)}``) give
    the lower blocks ``\hat B_i = \hat G_i``, ``\hat A_i^{(20)} = \hat G_i \hat A_i``,
    ``\hat b_i^{(20)} = \hat G_i \hat b_i`` from the current weights ``\hat W``. So

    ``d/dt \hat q' = \sum_i \theta_i \hat G_i (\hat A_i \hat x + \hat b_i + u_I)``

    with ``\hat G_i = (\hat G_i^{-1})^{-1}`` (a solve per rule). It equals ``-\hat h`` (the
    ``"reference"`` reading, Eq. (23)) when one rule fires or all ``\hat G_i`` are equal, not in general.
    """
    n = xhat.shape[0] // 2
    m = theta.shape[0]
    nm = n * m
    acc = np.zeros(n)
    for i in range(m):
        Ginv = W[:, i * n:(i + 1) * n]
        Ai = W[:, nm + 2 * n * i: nm + 2 * n * (i + 1)]
        rhs = Ai @ xhat + W[:, 3 * nm + i] + uI
        acc += theta[i] * np.linalg.solve(Ginv, rhs)
    return acc


def nf_law(q: np.ndarray, v: np.ndarray, qd: np.ndarray, vd: np.ndarray, ad: np.ndarray,
           xhat: np.ndarray, W: np.ndarray, W0: np.ndarray, centers: np.ndarray, inv_widths: np.ndarray,
           r: np.ndarray, r0: np.ndarray, K: np.ndarray, rates: np.ndarray, sigma: float,
           premise_plant: bool, premise_q_only: bool, learn: float = 1.0, gamma: np.ndarray | None = None,
           leak: np.ndarray | None = None, rate_factor: float = 1.0, *,
           rate_norm: str = "max_entry", y_sup: np.ndarray | None = None, xhat_dynamics: str = "reference"):
    r"""One evaluation of the NF controller: torque and the derivatives of its state.

    Parameters
    ----------
    q, v : (n,) plant position and velocity.
    qd, vd, ad : (n,) desired position, velocity, acceleration.
    xhat : (2n,) NF-system state ``(\hat q, \hat q')``.
    W, W0 : (n, n_a) current weights ``\hat W`` and the sigma-modification anchor ``W_0``.
    centers, inv_widths : (m, p) membership centres and reciprocal widths.
    r, r0, K, rates : (n,) diagonals of ``r``, ``r_0``, ``K`` and the ``c_j`` of Eq. (37)
        (``rate_scale`` already applied).
    sigma : float, Eq. (29).
    premise_plant : bool, premise from ``x`` (True) or from ``\hat x`` (False).
    premise_q_only : bool, premise is the position part only (a T-S model with ``premise="q"``).
    learn : float, multiplies ``d/dt \hat W`` (1 = Eq. (29); -1 flips the law's sign, for tests;
        0 freezes the weights).
    rate_norm : "sup", "l2" or "max_entry", the reading of ``\|Y\|_\infty`` in (37)
        (:func:`rate_norm_value`).
    y_sup : (1,) array or None, the running maximum of ``|Y|`` so far (updated in place; "sup" only).
    xhat_dynamics : "reference" (``d/dt \hat q' = -\hat h``, Eq. (23) imposed) or "ts_model"
        (Eq. (20) driven by ``u_I``, :func:`ts_model_acceleration`).
    gamma, leak, rate_factor : the optional terms (docs/controller.md, "Accuracy options"):
        the regressor-side learning gain ``\Gamma`` (n_a, n_a) SPD, the diagonal (n_a,) of the leak
        ``\Sigma`` (:func:`shaped_bracket`; None: ``I``, Eq. (29)) and the warm-up ``\phi(t)`` multiplying ``\eta``.

    Returns
    -------
    u : (n,) torque, Eq. (25).
    xhat_dot : (2n,) ``(\hat q', d/dt \hat q')``, Eqs. (20), (23).
    W_dot : (n, n_a) Eq. (29).
    """
    sig = nf_signals(q, v, qd, vd, ad, xhat, W, centers, inv_widths, r, r0, K, rates, premise_plant,
                     premise_q_only, rate_norm, y_sup)
    vh, Se, hhat, theta, Y, uI, u, eta = (sig[k] for k in ("vh", "Se", "hhat", "theta", "Y", "uI", "u", "eta"))
    if gamma is None and leak is None and rate_factor == 1.0:
        W_dot = (learn * eta)[:, None] * (np.outer(Se, Y) + sigma * (W0 - W))  # Eq. (29)
    else:                                                # Eq. (29) with Gamma, Sigma and the warm-up
        W_dot = (learn * eta * rate_factor)[:, None] * shaped_bracket(Se, Y, W0, W, sigma, gamma, leak)
    if xhat_dynamics == "ts_model":                      # Eq. (20) driven by u - u_p = u_I
        xhat_dot = np.concatenate((vh, ts_model_acceleration(W, theta, xhat, uI)))
    else:                                                # Eqs. (20), (23): S0' = -r0 S0 imposed
        xhat_dot = np.concatenate((vh, -hhat))
    return u, xhat_dot, W_dot


def nf_signals(q, v, qd, vd, ad, xhat, W, centers, inv_widths, r, r0, K, rates, premise_plant: bool,
               premise_q_only: bool, rate_norm: str = "max_entry", y_sup: np.ndarray | None = None) -> dict:
    r"""The signals of the law, vectorised over leading axes: Eqs. (21), (22), (26), (9), (28), (24), (25), (37).

    ``S_0 = r (\hat q - q_d) + (\hat q' - q_d')`` (21), ``\hat h = r (\hat q' - q_d') + r_0 S_0 - q_d''``
    (after (22)), ``S_e = r (q - \hat q) + (q' - \hat q')`` (26), ``\theta`` at the premise (9),
    ``Y = (\theta \otimes \hat h, \theta \otimes \hat x, \theta)`` (28), ``u_I = -\hat W Y`` (24),
    ``u = u_I - K S_e`` (25), ``\eta_j = c_j / (\|Y\|_\infty + 0.5)`` (37) with ``c = rates``.

    Inputs (..., n), ``xhat`` (..., 2n), ``W`` (..., n, n_a). ``rate_norm="sup"``: one sample updates
    the running maximum ``y_sup`` ((1,) array, :func:`rate_norm_value`); a stack (T, ...) takes the
    running maximum over its samples in order (``y_sup`` not read). Returns a dict of arrays: ``qh``,
    ``vh``, ``S0``, ``hhat``, ``Se``, ``theta``, ``Y``, ``uI``, ``u``, ``eta``.
    """
    n = q.shape[-1]
    qh, vh = xhat[..., :n], xhat[..., n:]
    S0 = r * (qh - qd) + (vh - vd)                       # Eq. (21)
    hhat = r * (vh - vd) + r0 * S0 - ad                  # h-hat after Eq. (22)
    Se = r * (q - qh) + (v - vh)                         # Eq. (26)
    zfull = np.concatenate((q, v), axis=-1) if premise_plant else xhat
    z = zfull[..., :n] if premise_q_only else zfull
    theta = firing_strengths(z, centers, inv_widths)     # Eq. (9)
    Y = regressor(theta, hhat, xhat)                     # Eq. (28)
    uI = -(W @ Y) if Y.ndim == 1 else -np.einsum("...ij,...j->...i", W, Y)  # Eq. (24)
    u = uI - K * Se                                      # Eq. (25)
    ynorm: float | np.ndarray
    if Y.ndim == 1:                                      # Eqs. (37), (2)
        ynorm = rate_norm_value(Y, rate_norm, y_sup)
    elif rate_norm == "max_entry":
        ynorm = np.max(np.abs(Y), axis=-1, keepdims=True)
    else:
        ynorm = np.linalg.norm(Y, axis=-1, keepdims=True)
        if rate_norm == "sup":  # on the given samples: the running max up to each one
            ynorm = np.maximum.accumulate(ynorm, axis=0)
    eta = rates / (ynorm + RATE_OFFSET)
    return {"qh": qh, "vh": vh, "S0": S0, "hhat": hhat, "Se": Se, "theta": theta, "Y": Y, "uI": uI, "u": u,
            "eta": eta}


def shaped_bracket(Se, Y, W0, W, sigma: float, gamma=None, leak=None) -> np.ndarray:
    r"""Eq. (29)'s bracket, the gain and the leak shaped: ``(S_e Y^T + \sigma (W_0 - \hat W) \Sigma) \Gamma``.

    ``\Gamma`` (n_a, n_a) symmetric positive definite acts on the regressor side and ``\Sigma = diag(leak)``
    (positive) shapes the leak; None is the identity. Then ``V_W = \tfrac12 tr(\tilde W^T \eta^{-1} \tilde W
    \Gamma^{-1})`` has ``-S_e^T \tilde W Y - \sigma tr((W_0 - \hat W) \Sigma \tilde W^T)`` as its derivative (A.2) and
    the Appendix's argument goes through (docs/controller.md, "Accuracy options").
    """
    leak_term = W0 - W if leak is None else (W0 - W) * leak
    G = np.outer(Se, Y) + sigma * leak_term
    return G if gamma is None else G @ gamma


#: The largest entry of ``\hat W(0)`` and ``W_0`` with which the kernel runs in Gamma's basis
#: (:meth:`NFAdaptiveController.uses_basis`). ``\hat W Y = Z (T^{-1} Y)`` rounds at ``eps \|\hat W\| \|T\| \|T^{-1}\|
#: \|Y\|`` where ``\hat W Y`` itself rounds at ``eps \sum_l |\hat W_l Y_l|``: the same for weights of the size a
#: tracking run has (``\|\hat W\|_F`` 10-10^3 on the arms here), not for a task ``W(0)`` whose rules the task never
#: fires (``\theta_i = 0``): panda-test-s1-007's has entries of 1.6e24 on them, which ``T`` spreads over every column
#: (its first torque 3e7 N m instead of 1e3).
BASIS_WEIGHT_LIMIT = 1e6


def gamma_basis(gamma: np.ndarray, leak: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""``(T, T^{-1}, \Lambda)`` with ``\Sigma \Gamma = T \Lambda T^{-1}``: the basis in which Eq. (29)'s shaped law is
    diagonal.

    ``\Sigma^{1/2} \Gamma \Sigma^{1/2} = U \Lambda U^T`` (symmetric, eigen-decomposed), ``T = \Sigma^{1/2} U``,
    ``T^{-1} = U^T \Sigma^{-1/2}``. With ``Z = \hat W T`` the law of :func:`shaped_bracket`,
    ``\dot{\hat W}_j = g_j (S_{e,j} Y^T + \sigma (W_0 - \hat W)_j \Sigma - \kappa \epsilon_j Y_r^T) \Gamma``, reads
    ``\dot Z_j = g_j (S_{e,j} \tilde Y^T + \sigma (Z_0 - Z)_j - \kappa \epsilon_j \tilde Y_r^T) \Lambda`` with
    ``\tilde Y = T^{-1} Y`` (``\Gamma T = \Sigma^{-1} T \Lambda``), and ``\hat W Y = Z \tilde Y``: one product with
    ``T^{-1}`` per evaluation (n_a^2; ``\tilde Y_r = H[\tilde Y]``, the filter being linear, is held in the basis by
    the kernel) instead of the rows times ``\Gamma`` (n n_a^2). ``leak`` None: ``\Sigma = I`` (``T`` orthogonal).
    """
    G = np.asarray(gamma, dtype=float)
    s = np.ones(G.shape[0]) if leak is None else np.sqrt(np.asarray(leak, dtype=float))
    S = s[:, None] * G * s[None, :]
    lam, U = scipy.linalg.eigh(0.5 * (S + S.T), driver="evr")  # numpy's (LAPACK syevd, OpenBLAS) fails to converge
    return s[:, None] * U, U.T / s[None, :], lam                  # on some whitened Gammas (z1-test-s1-028's)


def basis_internal_params(T: np.ndarray, T_inv: np.ndarray, W_init: np.ndarray) -> np.ndarray:
    r"""What :func:`~nf_pin.controllers.kernels.nf.nf_internals_basis` reads, packed: ``n_a``, the upper triangle of
    ``L^T`` row by row (``T^{-1} T^{-T} = L L^T``), ``\hat W(0) T``, ``\hat W(0) T^{-T}``, ``\|\hat W(0)\|_F^2``,
    n n_a of scratch."""
    na = T.shape[0]
    L = np.linalg.cholesky(T_inv @ T_inv.T)
    return np.concatenate([[float(na)], L.T[np.triu_indices(na)], (W_init @ T).ravel(), (W_init @ T_inv.T).ravel(),
                           [float(np.sum(W_init * W_init))], np.zeros(W_init.size)])


def premise_rate(z: np.ndarray, zdot: np.ndarray, centers: np.ndarray, inv_widths: np.ndarray):
    r"""``(\theta(z), d\theta/dt)`` for a premise moving as ``z'`` (the composite law).

    ``\theta = softmax(\log \mu)``, ``\log \mu_i = -\sum_k ((z_k - c_{ik}) / \delta_{ik})^2`` (Eqs. (9), (11)), so
    ``d/dt \log \mu_i = -2 \sum_k (z_k - c_{ik}) z'_k / \delta_{ik}^2`` and
    ``\theta'_i = \theta_i (d/dt \log \mu_i - \sum_l \theta_l d/dt \log \mu_l)``.
    """
    theta = firing_strengths(z, centers, inv_widths)
    lmu_dot = -2.0 * np.sum((z - centers) * inv_widths ** 2 * zdot, axis=1)
    return theta, theta * (lmu_dot - theta @ lmu_dot)


def composite_sizes(n: int, m: int, memory: bool = False) -> tuple[int, ...]:
    r"""Sizes of the composite law's states ``(F_1, F_2, F_x, F_\theta, F_u, F_h, F_{\hat x})``:
    ``(nm, nm, 2nm, m, n, nm, 2nm)``; with ``memory`` also ``(R, Q)``: ``(n_a (n_a + 1) / 2, n n_a)`` (``R`` symmetric,
    its upper triangle packed row by row)."""
    na = (3 * n + 1) * m
    return (n * m, n * m, 2 * n * m, m, n, n * m, 2 * n * m) + ((na * (na + 1) // 2, n * na) if memory else ())


def composite_filters0(theta0: np.ndarray, v0: np.ndarray, memory: bool = False) -> np.ndarray:
    r"""The composite law's states at ``t = 0``: ``F_1(0) = \theta(0) \otimes q'(0)``, the others 0 (zero-state ``H``,
    an empty memory)."""
    n, m = v0.shape[0], theta0.shape[0]
    F = np.zeros(sum(composite_sizes(n, m, memory)))
    F[:n * m] = np.outer(theta0, v0).ravel()
    return F


def composite_law(q, v, u, W, F, theta, theta_dot, hhat, xhat, lam: float, kappa: float, gamma_c, gain, W_c,
                  beta: float = 0.0):
    r"""The torque-prediction-error term of the composite law (Slotine & Li 1989) and its filters.

    The structure claims ``u + d = M q'' + C q' + g = -W Y_p``, ``Y_p = (\theta \otimes (-q''), \theta \otimes x,
    \theta)`` (Eq. (28)'s order; ``\theta`` at the NF state). Filtered by ``H = \lambda / (s + \lambda)``
    (zero initial state, which commutes with a constant ``W``), without ``q''``: with ``P = \theta \otimes q'``,
    ``F_1' = \lambda (P - F_1)``, ``F_1(0) = P(0)``, ``F_2' = \lambda (\theta' \otimes q' - F_2)``, ``F_2(0) = 0``,
    ``H[\theta \otimes q''] = \lambda (P - F_1) - F_2`` exactly. ``F_x = H[\theta \otimes x]``,
    ``F_\theta = H[\theta]``,
    ``F_u = H[u]``; ``Y_f = (-(\lambda (P - F_1) - F_2), F_x, F_\theta)`` is ``H[Y_p]``, and ``Y_l = (F_h, F_{\hat x},
    F_\theta)`` with ``F_h = H[\theta \otimes \hat h]``, ``F_{\hat x} = H[\theta \otimes \hat x]`` is ``H[Y]``, the
    law's own
    regressor (28) filtered.

    ``W_c`` is a constant (n, n_a) "bracket model" (the identified weights (35)):
    ``\epsilon = F_u + \hat W Y_l + W_c (Y_f - Y_l)``, the update along ``Y_r = Y_l``: the torque the law's
    regressor needs, estimated from the plant's with ``W_c`` carrying the difference ``H[Y_p - Y]`` (the
    error dynamics).

    Returns ``(\Delta \dot{\hat W}, F', \epsilon)``: the term ``-\kappa g_j \epsilon_j (\Gamma_c Y_r)^T`` to add to
    row ``j`` of Eq. (29)'s ``\dot{\hat W}`` (``gain`` = ``g``, (n,)), and the filters' derivatives.
    ``gamma_c`` None: ``\Gamma_c = I``. ``F`` is the filters of :func:`composite_sizes`, flat.

    ``beta`` > 0: the integral (memory) form instead of the instantaneous ``\epsilon``:
    ``R' = -\beta R + Y_r Y_r^T``,
    ``Q' = -\beta Q + \tau_r Y_r^T`` with ``\tau_r = \epsilon - \hat W Y_r`` (the estimated torque), and the term
    ``-\kappa g_j (\hat W R + Q)_j \Gamma_c``: the gradient of
    ``\int e^{-\beta (t - s)} |\hat W(t) Y_r(s) + \tau_r(s)|^2 ds``, so that the estimate moves toward the
    least-squares fit over the memory, not after each instant's error (``F`` then ends with ``R``, ``Q``,
    row-major).
    """
    n, m = q.shape[0], theta.shape[0]
    memory = beta > 0
    ends = np.cumsum(composite_sizes(n, m, memory))
    parts = np.split(F, ends[:-1])
    F1, F2, Fx, Fth, Fu, Fh, Fxh = parts[:7]
    P = np.outer(theta, v).ravel()
    Yf = np.concatenate((-(lam * (P - F1) - F2), Fx, Fth))
    Yr = np.concatenate((Fh, Fxh, Fth))
    eps = Fu + W @ Yr + W_c @ (Yf - Yr)
    GY = Yr if gamma_c is None else gamma_c @ Yr
    x = np.concatenate((q, v))
    F_dot = [lam * (P - F1), lam * (np.outer(theta_dot, v).ravel() - F2),
             lam * (np.outer(theta, x).ravel() - Fx), lam * (theta - Fth), lam * (u - Fu),
             lam * (np.outer(theta, hhat).ravel() - Fh), lam * (np.outer(theta, xhat).ravel() - Fxh)]
    if memory:
        na = Yr.shape[0]
        iu = np.triu_indices(na)
        R = np.zeros((na, na))
        R[iu] = parts[-2]
        R = R + np.triu(R, 1).T
        Q = parts[-1].reshape(n, na)
        E = W @ R + Q
        dW = -(kappa * np.asarray(gain))[:, None] * (E if gamma_c is None else E @ gamma_c)
        F_dot += [(-beta * R + np.outer(Yr, Yr))[iu], (-beta * Q + np.outer(eps - W @ Yr, Yr)).ravel()]
    else:
        g = kappa * np.asarray(gain)
        dW = -(g * eps)[:, None] * GY[None, :]
    return dW, np.concatenate(F_dot), eps


def regressor(theta: np.ndarray, hhat: np.ndarray, xhat: np.ndarray) -> np.ndarray:
    r"""``Y = (\theta \otimes \hat h, \theta \otimes \hat x, \theta)``, Eq. (28) in ``W``'s order.

    Vectorised over leading axes: ``theta`` (..., m), ``hhat`` (..., n), ``xhat`` (..., 2n).
    """
    lead = theta.shape[:-1]
    a = (theta[..., :, None] * hhat[..., None, :]).reshape(lead + (-1,))
    b = (theta[..., :, None] * xhat[..., None, :]).reshape(lead + (-1,))
    return np.concatenate((a, b, theta), axis=-1)


# ---------------------------------------------------------------------------------------------
# the controller
# ---------------------------------------------------------------------------------------------
class NFAdaptiveController(Controller):
    r"""Dynamic-inversion NF adaptive controller, Eqs. (20)-(29), on any n-joint arm.

    Parameters
    ----------
    model : nf_pin.fuzzy.TSModel
        The identified dynamic T-S model: its antecedents (centres, widths) are the NF system's,
        and :meth:`~nf_pin.fuzzy.TSModel.controller_weights` gives ``\hat W(0)`` (Eq. (35)).
    r, K : diagonal gains of Eqs. (13), (25); the paper's (12, 12) and (100, 80) by default
        (two values are extended to n joints by repeating the last).
    r0 : diagonal of ``r_0`` (Eq. (23)); 0.12 (Eq. (36)).
    rates : the ``c_j`` of Eq. (37), ``\eta_j = rate_scale \cdot c_j / (\|Y\|_\infty + 0.5)``;
        (222.5, 221.3), extended to n joints by repeating the last value.
    rate_scale : float
        Multiplies every ``\eta_j``: 1 = the paper; default 0.1 (the paper's rates destabilise
        the learning loop on the two-link arm, see ``docs/controller.md``).
    sigma : float
        The sigma-modification of Eq. (29) (the paper gives no value; 1e-3, see ``docs/controller.md``).
    W0 : "initial", "zero" or (n, n_a) array
        The anchor of the sigma-modification; ``"initial"`` = ``\hat W(0)`` (reading note 5),
        ``"zero"`` = 0 (the classic leak).
    rate_norm : "max_entry" (default), "l2" or "sup"
        The reading of ``\|Y\|_\infty`` in (37) (:func:`rate_norm_value`); ``"sup"`` is Eq. (2)'s
        (``nf-paper``), ``docs/readings.md``.
    xhat_dynamics : "reference" (default) or "ts_model"
        How ``\hat x`` moves: Eq. (23) imposed (a reference model, independent of ``\hat W``) or
        the T-S system (20) driven by ``u_I`` (:func:`ts_model_acceleration`; ``nf-paper``).
    bias0 : "model" or "zero"
        ``\hat b_i(0)``: the model's identified ``b_i`` (default; zeros for a model identified
        without them, as the paper's is), or zeros whatever the model says (Sec. 4.2).
    xhat0 : "desired" or "plant"
        ``\hat x(0) = x_d(0)`` (default; then ``\hat x \equiv x_d`` and ``r_0`` plays no role) or
        ``\hat x(0) = x(0)`` (smooth start; ``r_0`` then shapes how ``\hat x`` reaches ``x_d``,
        the paper's reading, ``nf-paper``).
    premise : "nf" or "plant"
        Premise variables of ``\theta``: the NF system's own state ``\hat x`` or the plant's ``x``.
    name : str
        Name in tables (``nf`` or ``nf-paper`` from the factory).
    variant : str
        The variant's name (``"paper"`` / ``"default"`` from the registry), recorded in :meth:`parameters`.
    initial_weights, gamma, leak, warmup : the optional terms (docs/controller.md "Accuracy options";
        :mod:`nf_pin.controllers.nf_accuracy` builds them along the task from the settings): ``\hat W(0)``
        (n, n_a) instead of the model's Eq. (35) weights (``W0 = "initial"`` follows it); the
        regressor-side learning gain ``\Gamma`` (n_a, n_a) SPD; the diagonal of the leak ``\Sigma``
        (n_a,) positive; the rate warm-up ``(T_w, \phi_0)``,
        ``\eta(t) = \phi(t) \eta``, ``\phi = \phi_0 + (1 - \phi_0) \min(1, t / T_w)``. None: Eq. (29) as written.
    rate_factors : per joint, multiply the rates ``c_j`` (Eq. (37) leaves their normalisation open; the
        last value repeats); None: 1.
    composite : None or a dict, the composite law (docs/controller.md Sec. 12; :func:`composite_law`):
        ``lam`` (the filter ``H = lam / (s + lam)``, 20), ``kappa`` (0), ``gamma``
        (``"law"``: the law's Gamma, which the proof needs; ``"identity"``; or an (n_a, n_a) SPD array),
        ``scale`` (the row gain: ``"warmup"`` phi(t) or ``"none"``),
        ``bracket`` (the model of the error dynamics: ``"identified"``, the identified weights (35), or an
        (n, n_a) array),
        ``memory`` (beta > 0: the integral form with forgetting rate beta, 1/s; 0: the gradient form),
        ``onset`` (``(t0, t1)``: the term is 0 before t0 and full from t1; None: from 0). Needs the premise at
        the NF state (``premise="nf"``). Its filters (and memory) are appended to the controller state.
    accuracy : dict, how those arrays were made (recorded in :meth:`parameters`).

    Notes
    -----
    :attr:`neurons` is ``n_a = (3n + 1) m`` (56 for the two-link arm with 8 rules, Sec. 4.2).
    """

    name = "nf"

    def __init__(self, model, *, r=PAPER_R, K=PAPER_K, r0=CONSTRUCTOR_LAW.r0, rates=PAPER_RATES,
                 rate_scale=CONSTRUCTOR_LAW.rate_scale, sigma=CONSTRUCTOR_LAW.sigma, W0=CONSTRUCTOR_LAW.W0,
                 bias0=CONSTRUCTOR_LAW.bias0, xhat0=CONSTRUCTOR_LAW.xhat0, premise=CONSTRUCTOR_LAW.premise,
                 rate_norm=CONSTRUCTOR_LAW.rate_norm, xhat_dynamics=CONSTRUCTOR_LAW.xhat_dynamics,
                 name: str = "nf", variant: str = "default",
                 initial_weights=None, gamma=None, leak=None, warmup=None, rate_factors=None, composite=None,
                 accuracy: dict | None = None) -> None:
        for attr in ("n", "n_rules", "centers", "widths", "controller_weights"):
            if not hasattr(model, attr):
                raise InvalidInputError(
                    f"model must be a T-S model (nf_pin.fuzzy.TSModel); it has no '{attr}'")
        n, m = int(model.n), int(model.n_rules)
        self.model = model
        self.n, self.m = n, m
        self.r = gain_matrix(r, n, "r")
        self.K = gain_matrix(K, n, "K")
        self.r0 = gain_matrix(r0, n, "r0")
        self.rates = gain_matrix(rates, n, "rates")
        self.rate_scale = number(rate_scale, "rate_scale", minimum=0.0)
        self.sigma = number(sigma, "sigma", minimum=0.0)
        if xhat0 not in XHAT0_CHOICES:
            raise InvalidInputError(f"xhat0 must be one of {', '.join(XHAT0_CHOICES)}, got {xhat0!r}")
        if premise not in PREMISE_CHOICES:
            raise InvalidInputError(f"premise must be one of {', '.join(PREMISE_CHOICES)}, got {premise!r}")
        if bias0 not in BIAS0_CHOICES:
            raise InvalidInputError(f"bias0 must be one of {', '.join(BIAS0_CHOICES)}, got {bias0!r}")
        if rate_norm not in RATE_NORMS:
            raise InvalidInputError(f"rate_norm must be one of {', '.join(RATE_NORMS)}, got {rate_norm!r}")
        if xhat_dynamics not in XHAT_DYNAMICS:
            raise InvalidInputError(f"xhat_dynamics must be one of {', '.join(XHAT_DYNAMICS)}, got {xhat_dynamics!r}")
        self.xhat0, self.premise, self.bias0 = xhat0, premise, bias0
        self.rate_norm, self.xhat_dynamics = rate_norm, xhat_dynamics
        self._y_sup = np.zeros(1)  # running max of |Y| (rate_norm="sup"), reset by initial_state
        self.name, self.variant = str(name), str(variant)
        self.n_a = (3 * n + 1) * m
        self.neurons = self.n_a

        self.centers = np.ascontiguousarray(model.centers, dtype=float)
        widths = np.asarray(model.widths, dtype=float)
        p = self.centers.shape[1]
        if p == 2 * n:
            self.premise_q_only = False
        elif p == n:
            self.premise_q_only = True
        else:
            raise InvalidInputError(f"the T-S model has {p} premise variables; the NF controller takes "
                                    f"z = x (2n = {2 * n}) or z = q (n = {n})")
        self.inv_widths = np.ascontiguousarray(1.0 / widths)

        W_init = np.array(model.controller_weights(), dtype=float)
        if W_init.shape != (n, self.n_a):
            raise InvalidInputError(f"model.controller_weights() has shape {W_init.shape}, expected {(n, self.n_a)}")
        if not np.all(np.isfinite(W_init)):
            raise InvalidInputError("the T-S model's controller weights are not finite (a singular G_i?)")
        if bias0 == "zero":
            W_init[:, 3 * n * m:] = 0.0  # Sec. 4.2: b_i(0) = 0, learned on line
        self.W_model = W_init.copy()  # the model's weights (Eq. (35)), whatever initial_weights says
        self._accuracy_options(initial_weights, gamma, leak, warmup, rate_factors, accuracy)
        self._composite_option(composite)
        W_init = self.W_init
        self.W0_choice = W0 if isinstance(W0, str) else "array"
        if isinstance(W0, str):
            if W0 not in W0_CHOICES:
                raise InvalidInputError(f"W0 must be 'initial', 'zero' or an array of shape {(n, self.n_a)}, "
                                        f"got {W0!r}")
            self.W0 = W_init.copy() if W0 == "initial" else np.zeros_like(W_init)
        else:
            W0 = np.array(W0, dtype=float)
            if W0.shape != (n, self.n_a) or not np.all(np.isfinite(W0)):
                raise InvalidInputError(f"W0 must be a finite array of shape {(n, self.n_a)}, got shape {W0.shape}")
            self.W0 = W0
        self._learn = 1.0  # -1 flips the learning law's sign (tests); 0 freezes the weights

    def _accuracy_options(self, initial_weights, gamma, leak, warmup, rate_factors, accuracy) -> None:
        """Check and store the optional terms' arrays (constructor docstring)."""
        shape = (self.n, self.n_a)
        self.rate_factors = np.ones(self.n) if rate_factors is None else gain_matrix(rate_factors, self.n,
                                                                                     "rate_factors")
        self.W_init = self.W_model.copy()
        if initial_weights is not None:
            W = np.array(initial_weights, dtype=float)
            if W.shape != shape or not np.all(np.isfinite(W)):
                raise InvalidInputError(f"initial_weights must be a finite array of shape {shape}")
            self.W_init = W
        self.gamma = None
        if gamma is not None:
            G = np.array(gamma, dtype=float)
            if G.shape != (self.n_a, self.n_a) or not np.all(np.isfinite(G)):
                raise InvalidInputError(f"gamma must be a finite array of shape {(self.n_a, self.n_a)}")
            G = 0.5 * (G + G.T)
            if np.linalg.eigvalsh(G)[0] <= 0:
                raise InvalidInputError("gamma (the regressor-side learning gain) must be positive definite")
            self.gamma = np.ascontiguousarray(G)
        self.leak = None
        if leak is not None:
            L = np.array(leak, dtype=float)
            if L.shape != (self.n_a,) or not np.all(np.isfinite(L)) or np.any(L <= 0):
                raise InvalidInputError(f"leak must be {self.n_a} positive numbers (the diagonal of Sigma)")
            self.leak = L
        self.warmup = None
        if warmup is not None:
            try:
                tw, phi0 = (float(a) for a in warmup)
            except (TypeError, ValueError):
                raise InvalidInputError(f"warmup must be (T_w, phi_0), got {warmup!r}") from None
            if not (np.isfinite(tw) and tw > 0 and 0 < phi0 <= 1):
                raise InvalidInputError(f"warmup must be (T_w > 0 s, 0 < phi_0 <= 1), got {warmup!r}")
            self.warmup = (tw, phi0)
        self.accuracy = dict(accuracy or {})

    def _composite_option(self, composite) -> None:
        """Check and store the composite law's settings (:func:`composite_law`)."""
        self.composite: dict | None = None
        self.gamma_c = None
        self.W_c: np.ndarray | None = None  # the bracket model
        if composite is None:
            return
        if not isinstance(composite, dict) or not set(composite) <= set(COMPOSITE_KEYS):
            raise InvalidInputError(f"composite must be a dict with keys among {', '.join(COMPOSITE_KEYS)}, "
                                    f"got {composite!r}")
        if self.premise == "plant":
            raise InvalidInputError("the composite law needs the premise at the NF state (premise='nf'): "
                                    "theta(x) would need q''")
        c = {"lam": number(composite.get("lam", 20.0), "composite lam", minimum=0.0, strict=True),
             "kappa": number(composite.get("kappa", 0.0), "composite kappa", minimum=0.0),
             "gamma": composite.get("gamma", "law"), "scale": composite.get("scale", "warmup"),
             "bracket": composite.get("bracket", "identified"),
             "memory": number(composite.get("memory", 0.0), "composite memory", minimum=0.0), "onset": None}
        if composite.get("onset") is not None:
            try:
                t0, t1 = (float(a) for a in composite["onset"])
            except (TypeError, ValueError):
                raise InvalidInputError(f"composite onset must be (t0, t1), got {composite['onset']!r}") from None
            if not (np.isfinite(t1) and 0 <= t0 < t1):
                raise InvalidInputError(f"composite onset must be 0 <= t0 < t1, got {composite['onset']!r}")
            c["onset"] = (t0, t1)
        b = c["bracket"]
        if isinstance(b, str):
            if b != "identified":
                raise InvalidInputError(f"composite bracket must be 'identified' or an array, got {b!r}")
            self.W_c = self.W_model.copy()
        else:
            Wc = np.array(b, dtype=float)
            if Wc.shape != (self.n, self.n_a) or not np.all(np.isfinite(Wc)):
                raise InvalidInputError(f"composite bracket must be a finite array of shape {(self.n, self.n_a)}")
            self.W_c, c["bracket"] = Wc, "array"
        if c["scale"] not in COMPOSITE_SCALES:
            raise InvalidInputError(f"composite scale must be one of {', '.join(COMPOSITE_SCALES)}, got {c['scale']!r}")
        g = c["gamma"]
        if isinstance(g, str):
            if g not in ("law", "identity"):
                raise InvalidInputError(f"composite gamma must be 'law', 'identity' or an array, got {g!r}")
            self.gamma_c = self.gamma if g == "law" else None
        else:
            G = np.array(g, dtype=float)
            if G.shape != (self.n_a, self.n_a) or not np.all(np.isfinite(G)):
                raise InvalidInputError(f"composite gamma must be a finite array of shape {(self.n_a, self.n_a)}")
            G = 0.5 * (G + G.T)
            if np.linalg.eigvalsh(G)[0] <= 0:
                raise InvalidInputError("composite gamma must be positive definite")
            self.gamma_c, c["gamma"] = np.ascontiguousarray(G), "array"
        self.composite = c

    def rate_factor(self, t: float) -> float:
        r"""The warm-up ``\phi(t)`` of the rates (1 without one; ``kernels.nf.warmup_factor``).

        ``\phi(t) = \phi_0 + (1 - \phi_0) \min(1, t / T_w)`` for the warm-up ``(T_w, \phi_0)``.

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        float
            ``\phi(t)``, the factor multiplying the rates ``\eta`` of Eq. (37).
        """
        return 1.0 if self.warmup is None else float(warmup_factor(float(t), *self.warmup))

    def max_stable_dt(self) -> float:
        r"""``2.785 / composite_rate``: the longest RK4 step for the composite term's fastest rate along the task.

        Returns
        -------
        float
            From ``accuracy["stiffness"]`` (:func:`nf_pin.controllers.nf_accuracy.task_stiffness`, recorded at
            build); inf without the composite term or without the record.
        """
        rate = float((self.accuracy.get("stiffness") or {}).get("composite_rate", 0.0))
        return RK4_REAL_LIMIT / rate if rate > 0 else float("inf")

    def check_step(self, dt: float) -> None:
        """Refuse a step at which the composite term's fastest rate leaves RK4's stability region (one line).

        Parameters
        ----------
        dt : float
            The RK4 step (s).

        Raises
        ------
        InvalidInputError
            ``dt > max_stable_dt()``: the message names the rate, ``kappa`` and what to do.
        """
        limit = self.max_stable_dt()
        if dt > limit:
            st = self.accuracy["stiffness"]
            raise InvalidInputError(
                f"dt = {dt:g} s is too long for controller {self.name!r}: its composite term's fastest rate along "
                f"the reference is {st['composite_rate']:.4g} /s (kappa {st['composite_kappa_used']:.4g}), so "
                f"rate x dt = {st['composite_rate'] * dt:.3g} > {RK4_REAL_LIMIT} (RK4's limit): use --dt "
                f"{limit:.2g} or smaller, or a smaller composite kappa")

    def check_duration(self, duration: float) -> None:
        """Refuse a run longer than the window the task quantities were fitted over, when that window is a run's.

        The build fits the whitened Gamma, the task W(0) and the composite's Gamma_c over one common period of
        the reference, or over the whole run when the reference has none within it
        (:func:`nf_pin.controllers.nf_accuracy.task_window`): a controller built for a 0.2 s run of fig2 has
        seen 0.2 s of its reference, and a 2 s run with it diverges at 1 s.

        Parameters
        ----------
        duration : float
            The run's simulated seconds.

        Raises
        ------
        InvalidInputError
            The window is a run's (``kind == "run"``) and ``duration`` exceeds it.
        """
        w = self.accuracy.get("task_window") or {}
        if w.get("kind") == "run" and float(duration) > float(w["window_s"]) * (1 + 1e-9):
            raise InvalidInputError(
                f"controller {self.name!r} was fitted over the first {w['window_s']:g} s of its reference (the run "
                f"it was built for), this run is {float(duration):g} s: build it for this run "
                f"(make_controller(..., scenario=<this run's scenario>))")

    # ------------------------------------------------------------------ Controller interface
    @property
    def state_size(self) -> int:
        """``2n + n n_a``: the NF state ``\\hat x`` then ``vec(\\hat W)`` (row-major); then the composite law's
        filters (:func:`composite_sizes`) when it is on."""
        c = self.composite
        if c is None:
            return 2 * self.n + self.n * self.n_a
        return 2 * self.n + self.n * self.n_a + sum(composite_sizes(self.n, self.m, c["memory"] > 0))

    def initial_state(self, q0, v0, ref0: Reference) -> np.ndarray:
        r"""Controller state ``z(0)``: ``\hat x(0)``, then ``vec(\hat W(0))``, then the composite law's filters.

        ``\hat x(0) = x_d(0)`` (``xhat0="desired"``) or ``x(0)`` (``"plant"``); ``\hat W(0)`` the
        initial weights (Eq. (35) by default); the filters at ``t = 0`` by :func:`composite_filters0`.
        Resets the running maximum of ``|Y|`` (``rate_norm="sup"``).

        Parameters
        ----------
        q0, v0 : (n,) arrays
            The arm's initial joint positions and velocities.
        ref0 : Reference
            The desired trajectory at t = 0.

        Returns
        -------
        array
            ``z(0)``, (``state_size``,).
        """
        self._y_sup = np.zeros(1)
        if self.xhat0 == "plant":
            xhat = np.concatenate([q0, v0])
        else:
            xhat = np.concatenate([ref0.q, ref0.v])
        if self.composite is None:
            return np.concatenate([xhat, self.W_init.ravel()])
        theta0 = firing_strengths(xhat[:self.n] if self.premise_q_only else xhat, self.centers, self.inv_widths)
        c = self.composite
        F0 = composite_filters0(theta0, np.asarray(v0, dtype=float), c["memory"] > 0)
        return np.concatenate([xhat, self.W_init.ravel(), F0])

    def split_state(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(\\hat x, \\hat W)`` from the state ``z`` (views); also for (T, nz) stacks.

        Parameters
        ----------
        z : array
            The controller's state, (nz,) or (T, nz).

        Returns
        -------
        xhat : array
            The NF system's state ``\\hat x``, (..., 2n).
        W : array
            The weights ``\\hat W``, (..., n, n_a).
        """
        z = np.asarray(z)
        two_n = 2 * self.n
        return z[..., :two_n], z[..., two_n:two_n + self.n * self.n_a].reshape(z.shape[:-1] + (self.n, self.n_a))

    def evaluate(self, t, q, v, ref: Reference, z):
        r"""Torque ``u`` (Eq. (25)) and the state's derivative (Eqs. (20), (23), (29)) at time ``t``: :func:`nf_law`.

        With the composite law on, its term is added to ``d/dt \hat W`` and its filters' derivatives
        are appended (:func:`composite_law`).

        Parameters
        ----------
        t : float
            Time (s).
        q, v : (n,) arrays
            Joint positions and velocities.
        ref : Reference
            Desired position, velocity and acceleration at ``t``.
        z : array
            The controller's state, (nz,).

        Returns
        -------
        u : (n,) array
            The torque (N m or N).
        z_dot : array
            ``z'``, (nz,): ``(\hat x', vec(d/dt \hat W))``, then the filters' derivatives.
        """
        xhat, W = self.split_state(z)
        u, xhat_dot, W_dot = nf_law(q, v, ref.q, ref.v, ref.a, xhat, W, self.W0, self.centers, self.inv_widths,
                                    self.r, self.r0, self.K, self.rate_scale * self.rates * self.rate_factors,
                                    self.sigma, self.premise == "plant", self.premise_q_only, self._learn, self.gamma,
                                    self.leak, self.rate_factor(t), rate_norm=self.rate_norm, y_sup=self._y_sup,
                                    xhat_dynamics=self.xhat_dynamics)
        if self.composite is None:
            return u, np.concatenate([xhat_dot, W_dot.ravel()])
        dW, F_dot, _ = self._composite(t, q, v, ref, z, xhat, W, u, xhat_dot)
        return u, np.concatenate([xhat_dot, (W_dot + dW).ravel(), F_dot])

    def _composite(self, t, q, v, ref: Reference, z, xhat, W, u, xhat_dot):
        """:func:`composite_law` at one evaluation, with the row gains of ``composite["scale"]``."""
        c, n = self.composite, self.n
        assert c is not None and self.W_c is not None
        zp, zp_dot = (xhat[:n], xhat_dot[:n]) if self.premise_q_only else (xhat, xhat_dot)
        theta, theta_dot = premise_rate(zp, zp_dot, self.centers, self.inv_widths)
        gain = np.full(n, self._learn)
        if c["scale"] != "none":
            gain = gain * self.rate_factor(t)
        if c["onset"] is not None:
            gain = gain * float(onset_factor(float(t), *c["onset"]))
        S0 = self.r * (xhat[:n] - ref.q) + (xhat[n:] - ref.v)
        hhat = self.r * (xhat[n:] - ref.v) + self.r0 * S0 - ref.a
        F = np.asarray(z)[2 * n + n * self.n_a:]
        return composite_law(q, v, self.applied_torque(u), W, F, theta, theta_dot, hhat, xhat, c["lam"], c["kappa"],
                             self.gamma_c, gain, self.W_c, c["memory"])

    def kernel(self) -> Kernel | None:
        r"""The compiled form of :meth:`evaluate` for the simulator (:class:`~nf_pin.controllers.base.Kernel`).

        The same arithmetic as :func:`nf_law` (Eqs. (20)-(29), (37)), compiled with numba in
        :func:`nf_pin.controllers.kernels.nf.nf_law_into`, on the parameters as they are now
        (``_learn`` included). The kernel's ``params`` are the :class:`~nf_pin.controllers.kernels.nf.NFParams`
        (or ``NFPlainParams`` without an optional term); ``with_dt`` gives them packed into one array
        (:func:`~nf_pin.controllers.kernels.nf.nf_pack`), the form the simulator hands to every stage.

        Returns
        -------
        Kernel or None
            The compiled law; None for a subclass with its own ``evaluate``.
        """
        if not self._evaluates_as(NFAdaptiveController):
            return None
        if self.gamma is None and self.leak is None and self.warmup is None and self.composite is None:
            plain = NFPlainParams(  # no optional term: the kernel without them (it pays for none)
                W0=np.ascontiguousarray(self.W0, dtype=float), centers=self.centers, inv_widths=self.inv_widths,
                gains=np.stack([self.r, self.r0, self.K,
                                self.rate_scale * self.rates * self.rate_factors]).astype(float),
                sigma=self.sigma, learn=float(self._learn), premise_plant=self.premise == "plant",
                rate_offset=RATE_OFFSET, rate_norm=RATE_NORM_CODES[self.rate_norm],
                ts_model=self.xhat_dynamics == "ts_model", state=np.zeros(1),
                work=np.zeros(nf_workspace_size(self.n, self.m)))
            return Kernel(law=nf_plain_stage, params=plain, internals=nf_internals,
                          with_dt=lambda dt: nf_pack(plain._replace(half_dt=0.5 * float(dt))),  # packed: one array
                          internal_names=("weights_norm", "weights_change"),
                          internal_params=np.ascontiguousarray(self.W_init, dtype=float))
        params: Any = NFParams(
            W0=np.ascontiguousarray(self.W0, dtype=float), centers=self.centers, inv_widths=self.inv_widths,
            gains=np.stack([self.r, self.r0, self.K, self.rate_scale * self.rates * self.rate_factors]).astype(float),
            sigma=self.sigma, learn=float(self._learn), premise_plant=self.premise == "plant", rate_offset=RATE_OFFSET,
            rate_norm=RATE_NORM_CODES[self.rate_norm], ts_model=self.xhat_dynamics == "ts_model",
            state=np.array([0.0, 1.0, 1.0, 0.0]),  # sup |Y| so far, phi(t), the composite onset's factor, the stage
            work=np.zeros(nf_workspace_size(self.n, self.m)), **self._accuracy_params())
        memory = self.composite is not None and self.composite["memory"] > 0  # (R, Q): discrete, once per step
        internals, internal_params = nf_internals, np.ascontiguousarray(self.W_init, dtype=float)
        encode = decode = None
        law = nf_stage
        basis = None
        if self.uses_basis():  # the weights in Gamma's basis, Z = W T (gamma_basis): n_a^2 per stage, not n n_a^2
            assert self.gamma is not None
            try:
                basis = gamma_basis(self.gamma, self.leak)
            except np.linalg.LinAlgError:  # no eigen-decomposition: the same law on the weights themselves
                pass
        if basis is not None:
            T, T_inv, lam = basis
            wct = np.eye(1)
            if self.composite is not None:  # W_c Y_r on the blocks of F_h, F_x-hat from T^-1 Y_r (its theta block 0)
                assert self.W_c is not None
                wct = np.ascontiguousarray(np.where(np.arange(self.n_a) < 3 * self.n * self.m, self.W_c, 0.0) @ T)
            params = NFBasisParams(*params._replace(W0=np.ascontiguousarray(self.W0 @ T), gamma=np.eye(1),
                                                    leak=np.ones(1), c_gamma=np.eye(1)),
                                   b_tinv=np.ascontiguousarray(T_inv), b_lam=lam, b_work=np.zeros(2 * self.n_a),
                                   b_wct=wct)
            law = nf_basis_stage
            internals, internal_params = nf_internals_basis, basis_internal_params(T, T_inv, self.W_init)
            encode, decode = self._basis_map(T, T_inv.T), self._basis_map(T_inv, T.T)
        return Kernel(law=law, params=params, internals=internals,
                      after_step=nf_after_step if memory else None,
                      discrete=sum(composite_sizes(self.n, self.m, True)[7:]) if memory else 0,
                      stage_state=not memory,  # the memory's discrete state: the simulator forms the stage state
                      with_dt=lambda dt: nf_pack(params._replace(half_dt=0.5 * float(dt))),  # packed: one array
                      internal_names=("weights_norm", "weights_change"), internal_params=internal_params,
                      encode=encode, decode=decode)

    def uses_basis(self) -> bool:
        r"""Whether the kernel runs the weights in Gamma's basis (:func:`gamma_basis`, ``Z = \hat W T``).

        It does where that is exact and cheaper: a dense ``\Gamma`` on an arm of 2 or more joints (one product
        with ``T^{-1}`` per stage instead of n products with ``\Gamma``; measured on the two-link arm's default
        ``nf``, 15.5 -> 14.6 us per RK4 step), ``\hat x`` by Eq. (23) (Eq. (20) reads the weights' blocks), and the
        composite term off or in its gradient form with ``\Gamma_c = \Gamma``; and where it rounds as the weights do:
        no entry of ``\hat W(0)`` or ``W_0`` above :data:`BASIS_WEIGHT_LIMIT`.

        Returns
        -------
        bool
        """
        c = self.composite
        return (self.gamma is not None and self.n >= 2 and self.xhat_dynamics == "reference"
                and (c is None or (c["memory"] == 0 and self.gamma_c is self.gamma))
                and max(float(np.abs(self.W_init).max()), float(np.abs(self.W0).max())) <= BASIS_WEIGHT_LIMIT)

    def _basis_map(self, T: np.ndarray, F: np.ndarray):
        r"""``z -> z`` with the weights' rows times ``T`` and, with the composite term, the law's filtered regressor
        ``Y_r = (F_h, F_{\hat x}, F_\theta)`` (gathered from where they are in ``z``, written back there) times ``F``
        (for (..., nz) stacks; the other entries as they are). Into Gamma's basis: ``(T, T^{-T})``; back: ``(T^{-1},
        T^T)`` (``kernels.nf._composite_basis_into``)."""
        lo, hi, n, na = 2 * self.n, 2 * self.n + self.n * self.n_a, self.n, self.n_a
        nm, m = self.n * self.m, self.m
        ft = hi + 4 * nm                   # F_theta in z, then F_u (n), then F_h, F_x-hat (3 nm)
        yr = np.r_[ft + m + n:ft + m + n + 3 * nm, ft:ft + m]

        def apply(z):
            out = np.array(z, dtype=float)
            out[..., lo:hi] = (out[..., lo:hi].reshape(out.shape[:-1] + (n, na)) @ T).reshape(out.shape[:-1] + (-1,))
            if self.composite is not None:
                out[..., yr] = out[..., yr] @ F
            return out
        return apply

    def _accuracy_params(self) -> dict:
        """The :class:`NFParams` fields of the optional terms (their defaults: Eq. (29))."""
        out: dict = {}
        shaped = self.gamma is not None or self.leak is not None
        if shaped:
            out.update(shaped=True, gamma=np.eye(1) if self.gamma is None else self.gamma,  # 1 x 1: Gamma = I
                       leak=np.ones(self.n_a) if self.leak is None else self.leak, rows=np.zeros((self.n, self.n_a)))
        if self.warmup is not None:
            out.update(warmup_time=self.warmup[0], warmup_phi0=self.warmup[1])
        c = self.composite
        if c is not None:
            out.update(composite=True, c_lam=c["lam"], c_kappa=c["kappa"],
                       c_gamma=np.eye(1) if self.gamma_c is None else self.gamma_c,
                       c_warmup=c["scale"] == "warmup",
                       c_work=np.zeros(composite_workspace_size(self.n, self.m)), c_beta=c["memory"],
                       c_merge=shaped and self.gamma_c is self.gamma,  # one product with Gamma for both terms
                       **({"c_onset0": c["onset"][0], "c_onset1": c["onset"][1]} if c["onset"] else {}),
                       c_Wc=np.ascontiguousarray(self.W_c),
                       c_ulim=np.zeros(0) if self.actuator_limits is None else self.actuator_limits.copy())
        return out

    def internals(self, z) -> dict[str, float]:
        r"""The weights' norm and their change from ``\hat W(0)``, from the state ``z``.

        Parameters
        ----------
        z : array
            The controller's state.

        Returns
        -------
        dict of str -> float
            ``weights_norm`` (``\|\hat W\|_F``) and ``weights_change`` (``\|\hat W - \hat W(0)\|_F``).
        """
        _, W = self.split_state(z)
        return {"weights_norm": float(np.linalg.norm(W)),
                "weights_change": float(np.linalg.norm(W - self.W_init))}

    def parameters(self) -> dict:
        """JSON-ready description of the controller's settings.

        Returns
        -------
        dict
            ``name``, ``variant``, the gains ``r``, ``K``, ``r0``, ``rates``, ``rate_scale``, ``sigma``,
            the readings (``xhat0``, ``premise``, ``bias0``, ``rate_norm``, ``xhat_dynamics``, ``W0``),
            ``accuracy`` (the optional terms), ``rules``, ``neurons`` and the model's ``info``.
        """
        return {"name": self.name, "variant": self.variant, "r": self.r.tolist(), "K": self.K.tolist(),
                "r0": self.r0.tolist(), "rates": self.rates.tolist(), "rate_scale": self.rate_scale,
                "sigma": self.sigma, "xhat0": self.xhat0, "premise": self.premise, "bias0": self.bias0,
                "rate_norm": self.rate_norm, "xhat_dynamics": self.xhat_dynamics, "W0": self.W0_choice,
                "accuracy": {**self.accuracy, "warmup": self.warmup, "rate_factors": self.rate_factors.tolist(),
                             **({"composite": dict(self.composite)} if self.composite else {}),
                             "initial_weights_change": float(np.linalg.norm(self.W_init - self.W_model))},
                "rules": self.m, "neurons": self.neurons,
                "model": dict(getattr(self.model, "info", {}) or {})}

    def settings(self) -> dict:
        """Every reading of the controller and of its model's identification (docs/readings.md).

        ``{"controller": {...}, "identify": {...}}``; the identification settings are those the
        model recorded (``model.info``; empty for a model built by hand).

        Returns
        -------
        dict
            ``controller``: the law's readings and gains; ``identify``: the model's identification settings.
        """
        info = dict(getattr(self.model, "info", {}) or {})
        ident_keys = ("rules", "kappa", "fit", "bias", "ridge", "m", "seed", "samples", "dt", "clustering_space",
                      "consequent_weights", "width_formula", "fit_target", "consequent_constraint", "spd_fit",
                      "design", "premise", "excitation", "estimate_derivatives", "scenario")
        return {"controller": {"rate_scale": self.rate_scale, "rate_norm": self.rate_norm,
                               "xhat_dynamics": self.xhat_dynamics, "xhat0": self.xhat0, "premise": self.premise,
                               "sigma": self.sigma, "W0": self.W0_choice, "bias0": self.bias0,
                               "r": self.r.tolist(), "r0": self.r0.tolist(), "K": self.K.tolist(),
                               "rates": self.rates.tolist()},
                "identify": {k: info[k] for k in ident_keys if k in info}}

    # ------------------------------------------------------------------ quantities along a run
    def signals(self, q, v, qd, vd, ad, Z):
        r"""``S_0``, ``S_e``, ``\theta``, ``\hat h``, ``Y``, ``\eta`` along a run: :func:`nf_signals` of the law.

        All inputs are stacked over time: (T, n) and ``Z`` (T, nz).

        Parameters
        ----------
        q, v : (T, n) arrays
            Plant positions and velocities.
        qd, vd, ad : (T, n) arrays
            Desired positions, velocities and accelerations.
        Z : (T, nz) array
            The controller's states.

        Returns
        -------
        dict of str -> array
            ``xhat``, ``W``, ``S0``, ``Se``, ``hhat``, ``theta``, ``Y``, ``eta`` (without the warm-up
            ``\phi(t)``) and the errors ``q_e = q - \hat q``, ``v_e = v - \hat q'``.
        """
        xhat, W = self.split_state(Z)
        sig = nf_signals(q, v, qd, vd, ad, xhat, W, self.centers, self.inv_widths, self.r, self.r0, self.K,
                         self.rate_scale * self.rates * self.rate_factors, self.premise == "plant",
                         self.premise_q_only, self.rate_norm)  # the law's own signals, Eqs. (21)-(28), (37)
        out = {k: sig[k] for k in ("S0", "Se", "hhat", "theta", "Y", "eta")}
        return {"xhat": xhat, "W": W, **out, "q_e": q - sig["qh"], "v_e": v - sig["vh"]}
