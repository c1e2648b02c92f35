r"""Consequents regularised toward a prior local model: every ``G_i^{-1}`` SPD and near the physics.

Each rule's consequent, in the inverse form of Eq. (22), is fitted around the rule's centre
``x_{c,i}``:

.. math::

    u \approx M_i \ddot q + N_i (x - x_{c,i}) + n_i, \qquad M_i = M_i^T \ (= G_i^{-1}),

by weighted least squares (weights ``theta_i``, each torque row divided by that joint's RMS torque
``sigma_j``) plus a Tikhonov pull toward a prior local model ``(M_i^0, N_i^0, n_i^0)``:

.. math::

    \lambda \sum_t \theta_{it} \Big( \sum_{jk} \big((M_i - M_i^0)_{jk} s_k / \sigma_j\big)^2
    + \sum_{jl} \big((N_i - N_i^0)_{jl} \varsigma_l / \sigma_j\big)^2
    + \sum_j \big((n_i - n_i^0)_j / \sigma_j\big)^2 \Big)

(``s_k`` the RMS of ``q''_k``, ``varsigma_l`` the standard deviation of ``x_l``: each term is the
torque error the deviation causes at a typical sample, so ``lambda`` weighs the prior against the
data in the data's own units; ``lambda = 0`` is the unregularised symmetric fit, ``lambda -> inf``
the prior itself). ``M_i`` is then projected onto the SPD cone with its eigenvalues floored at
``eig_floor`` times the smallest eigenvalue of ``M_i^0``.

The prior the toolkit builds (``nf_pin.identification.prior``) is the nominal arm's local model at
the centre: ``M_i^0 = M(q_{c,i})``, ``N_i^0 = \partial n / \partial x`` and ``n_i^0 = n(x_{c,i})``
with ``n = C(q, q') q' + g(q)``; this module only sees arrays. :func:`select_weight` picks
``lambda`` on a held-out run (the smallest VAF of any joint; ``identify`` uses a third excitation
seed, so that the validation run that judges the model did not choose it).

Returned in the forward storage of :class:`~nf_pin.fuzzy.TSModel` (Eq. (6)):
``B_bar_i = M_i^{-1}``, ``A_bar_i = -M_i^{-1} N_i``, ``b_bar_i = -M_i^{-1} (n_i - N_i x_{c,i})``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.fit import consequent_data, vaf
from nf_pin.fuzzy.spd import _sym_basis, project_spd

__all__ = ["LocalPrior", "fit_prior_consequents", "select_weight", "PRIOR_WEIGHTS", "PRIOR_EIG_FLOOR"]

#: The weights :func:`select_weight` tries (relative to the data, module docstring).
PRIOR_WEIGHTS = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0)
#: Eigenvalue floor of each M_i as a fraction of the smallest eigenvalue of its prior M_i^0.
PRIOR_EIG_FLOOR = 0.2


@dataclass(frozen=True)
class LocalPrior:
    """A prior local model per rule: ``u ~ M q'' + N (x - center) + bias``.

    Attributes
    ----------
    center : (m, 2n) array
        Where each local model is taken (the rule's centre in x).
    M : (m, n, n) array
        Symmetric positive definite inertias.
    N : (m, n, 2n) array
        Slopes of the non-inertial torque in x.
    bias : (m, n) array
        The non-inertial torque at the centre.
    source : str
        What the prior is (for the model's metadata).
    """

    center: np.ndarray
    M: np.ndarray
    N: np.ndarray
    bias: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        m, n2 = np.shape(self.center)
        n = n2 // 2
        shapes = {"M": (m, n, n), "N": (m, n, 2 * n), "bias": (m, n)}
        for name, shape in shapes.items():
            got = np.shape(getattr(self, name))
            if got != shape:
                raise InvalidInputError(f"LocalPrior.{name} must have shape {shape}, got {got}")


def _rule_system(w, x, u, y, xc, sigma):
    """The data rows (scaled) of one rule: unknowns (sym(M) p, N n*2n, bias n)."""
    N_s, n = u.shape
    E = _sym_basis(n)
    p = E.shape[0]
    nx = x.shape[1]
    cols = p + n * nx + n
    sw = np.sqrt(np.maximum(w, 0.0))
    dx = x - xc
    A = np.zeros((n, N_s, cols))
    b = np.empty((n, N_s))
    for j in range(n):  # torque of joint j, scaled by 1 / sigma_j
        A[j, :, :p] = y @ E[:, j, :].T  # (M y)_j = sum_a m_a (E_a y)_j
        A[j, :, p + j * nx: p + (j + 1) * nx] = dx
        A[j, :, p + n * nx + j] = 1.0
        A[j] *= sw[:, None] / sigma[j]
        b[j] = sw * u[:, j] / sigma[j]
    return A.reshape(n * N_s, cols), b.reshape(-1)


def _prior_rows(M0, N0, c0, sigma, s, sx):
    """Rows ``P beta = P beta_0`` of the Tikhonov term (without the weight), and their targets."""
    n = M0.shape[0]
    E = _sym_basis(n)
    p = E.shape[0]
    nx = 2 * n
    cols = p + n * nx + n
    P = np.zeros((n * n + n * nx + n, cols))
    t = np.empty(P.shape[0])
    r = 0
    for j in range(n):
        for k in range(n):
            g = s[k] / sigma[j]
            P[r, :p] = g * E[:, j, k]
            t[r] = g * M0[j, k]
            r += 1
    for j in range(n):
        for l in range(nx):
            g = sx[l] / sigma[j]
            P[r, p + j * nx + l] = g
            t[r] = g * N0[j, l]
            r += 1
        P[r, p + n * nx + j] = 1.0 / sigma[j]
        t[r] = c0[j] / sigma[j]
        r += 1
    return P, t


def _normal_system(A, b, P, t):
    """The normal equations' blocks ``(A^T A, A^T b, P^T P, P^T t)`` of one rule (small: unknowns squared)."""
    return A.T @ A, A.T @ b, P.T @ P, P.T @ t


def _solve(blocks, weight, wsum):
    """``min |A beta - b|^2 + weight wsum |P beta - t|^2`` through the normal equations, Jacobi-scaled.

    (One small solve per weight instead of a least squares on every data row: the cross-validation
    makes hundreds of them.)
    """
    AtA, Atb, PtP, Ptt = blocks
    g2 = float(weight) * float(wsum)
    H = AtA + g2 * PtP
    r = Atb + g2 * Ptt
    d = np.sqrt(np.diag(H))
    d = np.where(d > 0, d, 1.0)
    beta, *_ = np.linalg.lstsq(H / d[:, None] / d[None, :], r / d, rcond=1e-13)
    return beta / d


def _unpack(beta, n, xc, M0, eig_floor):
    """beta -> forward storage (B_bar, A_bar, b_bar) of one rule, M projected onto the SPD cone."""
    E = _sym_basis(n)
    p = E.shape[0]
    nx = 2 * n
    M = project_spd(np.einsum("a,ajk->jk", beta[:p], E), eig_floor * float(np.linalg.eigvalsh(M0)[0]))
    Nm = beta[p: p + n * nx].reshape(n, nx)
    c = beta[p + n * nx:] - Nm @ xc
    G = np.linalg.inv(M)
    G = 0.5 * (G + G.T)
    return G, -G @ Nm, -G @ c


def _check(theta, x, u, y, prior):
    theta, x, u, y = consequent_data(theta, x, u, y, "prior fit")
    m, n = theta.shape[1], u.shape[1]
    if prior.M.shape != (m, n, n):
        raise InvalidInputError(f"the prior has {prior.M.shape[0]} rules of {prior.M.shape[1]} joints, the data "
                                f"{m} rules of {n} joints")
    if np.any(np.linalg.eigvalsh(0.5 * (prior.M + prior.M.transpose(0, 2, 1)))[:, 0] <= 0):
        raise InvalidInputError("the prior inertias M_i^0 must be positive definite")
    return theta, x, u, y


def _scales(x, u, y):
    def rms(a):
        r = np.sqrt(np.mean(a ** 2, axis=0))
        return np.where(r > 0, r, 1.0)
    sx = np.std(x, axis=0)
    return rms(u), rms(y), np.where(sx > 0, sx, 1.0)


def fit_prior_consequents(theta, x, u, y, prior: LocalPrior, weight: float, *,
                          eig_floor: float = PRIOR_EIG_FLOOR) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local consequents pulled toward ``prior`` with ``weight`` (module docstring).

    Parameters
    ----------
    theta : (N, m) array
        Normalised firing strengths along the data.
    x : (N, 2n), u : (N, n), y : (N, n) arrays
        States, torques, accelerations q''.
    prior : LocalPrior
        One local model per rule.
    weight : float
        ``lambda >= 0``.
    eig_floor : float
        Eigenvalue floor of each ``M_i`` as a fraction (> 0) of the smallest eigenvalue of ``M_i^0``.

    Returns
    -------
    A_bar (m, n, 2n), B_bar (m, n, n), b_bar (m, n)
        Forward storage; every ``B_bar_i`` symmetric positive definite.
    """
    theta, x, u, y = _check(theta, x, u, y, prior)
    weight, eig_floor = float(weight), float(eig_floor)
    if not np.isfinite(weight) or weight < 0:
        raise InvalidInputError(f"prior weight must be >= 0, got {weight}")
    if not np.isfinite(eig_floor) or eig_floor <= 0:
        raise InvalidInputError(f"eig_floor must be a positive fraction, got {eig_floor}")
    N, m = theta.shape
    n = u.shape[1]
    sigma, s, sx = _scales(x, u, y)
    A_bar, B_bar, b_bar = np.empty((m, n, 2 * n)), np.empty((m, n, n)), np.empty((m, n))
    for i in range(m):
        A, b = _rule_system(theta[:, i], x, u, y, prior.center[i], sigma)
        P, t = _prior_rows(prior.M[i], prior.N[i], prior.bias[i], sigma, s, sx)
        beta = _solve(_normal_system(A, b, P, t), weight, float(np.sum(theta[:, i])))
        B_bar[i], A_bar[i], b_bar[i] = _unpack(beta, n, prior.center[i], prior.M[i], eig_floor)
    return A_bar, B_bar, b_bar


def select_weight(theta, x, u, y, prior: LocalPrior, held_out, *, weights=PRIOR_WEIGHTS,
                  eig_floor: float = PRIOR_EIG_FLOOR) -> tuple[float, dict]:
    """The weight of :data:`PRIOR_WEIGHTS` whose fit predicts a held-out run best.

    For each weight the consequents are fitted on ``(theta, x, u, y)`` and the held-out run
    ``held_out = (theta_h, x_h, u_h, y_h)`` (another excitation of the same task, never the run
    the model is later judged on) is predicted with the forward model of Eq. (7); the score is the
    smallest VAF of any joint. Returns ``(weight, {weight: score})``; ties go to the larger weight
    (closer to the prior).
    """
    theta, x, u, y = _check(theta, x, u, y, prior)
    if len(held_out) != 4:
        raise InvalidInputError("held_out must be (theta, x, u, q'') of the held-out run")
    theta_h, x_h, u_h, y_h = _check(held_out[0], held_out[1], held_out[2], held_out[3], prior)
    weights = tuple(float(w) for w in weights)
    if not weights or any(not np.isfinite(w) or w < 0 for w in weights):
        raise InvalidInputError(f"prior weights must be numbers >= 0, got {weights}")
    m = theta.shape[1]
    n = u.shape[1]
    sigma, s, sx = _scales(x, u, y)
    pred = np.zeros((len(weights),) + y_h.shape)
    for i in range(m):
        A, b = _rule_system(theta[:, i], x, u, y, prior.center[i], sigma)
        P, t = _prior_rows(prior.M[i], prior.N[i], prior.bias[i], sigma, s, sx)
        blocks = _normal_system(A, b, P, t)
        wsum = float(np.sum(theta[:, i]))
        for k, w in enumerate(weights):
            G, Ab, bb = _unpack(_solve(blocks, w, wsum), n, prior.center[i], prior.M[i], eig_floor)
            pred[k] += theta_h[:, i][:, None] * (x_h @ Ab.T + u_h @ G.T + bb)
    scores = {w: float(np.min(vaf(y_h, pred[k]))) for k, w in enumerate(weights)}
    best = max(weights, key=lambda w: (scores[w], w))
    return best, scores
