r"""Consequents constrained to the physics: every ``G_i^{-1}`` symmetric positive definite.

The controller blends ``G_F^{-1} = sum_i theta_i G_i^{-1}`` (Eq. (22)) and its proof needs every
``G_i = C B_bar_i`` symmetric positive definite ("it is easy to verify that G_i is positive and
symmetric", after Eq. (15); the Appendix uses ``G^{-1} = M(q)``). Least squares does not
guarantee it (reading note 9): on n-DOF arms the unconstrained local fit gives indefinite,
strongly asymmetric ``G_i`` (docs/experiments.md Sec. 4). This module fits the consequents so that
the property holds by construction, from the I/O data alone (q, q', u, q''; never the arm's own
``M(q)``):

1. **Inverse form**, one rule at a time (weighted with ``theta_i``):
   ``u = M_i q'' + N_i x [+ c_i]`` with ``M_i = G_i^{-1}`` **symmetric** (its n(n+1)/2 entries
   are the unknowns), i.e. the parameters of Eq. (22) with ``A_i = -N_i``, ``b_i = -c_i``.
   Each torque row is divided by the RMS of that joint's torque, so that a light wrist weighs
   as much as a heavy base.
2. **Prior**: a single constant ``M_0`` fitted the same way on all the data (one rule), projected
   onto the SPD cone; each rule is pulled toward it by the Tikhonov term
   ``prior sum_t theta_it sum_jk ((M_i - M_0)_jk s_k / sigma_j)^2`` (``s_k`` the RMS of q''_k,
   ``sigma_j`` of u_j: the torque error the deviation would cause at a typical acceleration).
   ``prior = 0`` leaves the rules free.
3. **Projection**: the symmetric matrix is projected onto the SPD cone with its eigenvalues
   floored: in the inverse form at ``eig_floor`` times the smallest eigenvalue of ``M_0``; in the
   forward form (``G_i`` fitted) at ``eig_floor / lambda_max(M_0)``, so that no rule's
   ``G_i^{-1}`` exceeds ``1 / eig_floor`` times the largest inertia of the constant fit.

The result is returned in the forward storage of :class:`~nf_pin.fuzzy.TSModel`:
``B_bar_i = M_i^{-1}``, ``A_bar_i = -M_i^{-1} N_i``, ``b_bar_i = -M_i^{-1} c_i`` (Eq. (6)), so that
``TSModel.controller_weights()`` gives back ``(M_i | -N_i | -c_i)``.
"""

from __future__ import annotations

import numpy as np

from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.fit import consequent_data

__all__ = ["fit_spd_consequents", "project_spd", "CONSEQUENT_CONSTRAINTS", "DEFAULT_PRIOR", "DEFAULT_EIG_FLOOR",
           "SPD_FORMS"]

#: ``"none"``: least squares as fitted; ``"spd"``: this module; ``"auto"``: the unconstrained fit,
#: replaced by the SPD fit when one of its G_i is not positive definite (local fits only).
CONSEQUENT_CONSTRAINTS = ("none", "spd", "auto")
#: What the constrained least squares fits: q'' on (u, x[, 1]) with G_i symmetric (``"forward"``,
#: Eq. (6)), or u on (q'', x[, 1]) with G_i^-1 symmetric (``"inverse"``, the parameters of Eq. (22)).
SPD_FORMS = ("forward", "inverse", "hybrid", "cholesky")
#: Weight of the pull toward the constant prior M_0 (measured: docs/experiments.md Sec. 6).
DEFAULT_PRIOR = 0.0
#: Eigenvalue floor of each M_i, as a fraction of the smallest eigenvalue of M_0.
DEFAULT_EIG_FLOOR = 0.2


def project_spd(M: np.ndarray, floor: float) -> np.ndarray:
    """The nearest (Frobenius) symmetric matrix to ``M`` with every eigenvalue >= ``floor``."""
    S = 0.5 * (M + M.T)
    w, V = np.linalg.eigh(S)
    return (V * np.maximum(w, floor)) @ V.T


def _sym_basis(n: int) -> np.ndarray:
    """(p, n, n) basis of symmetric n x n matrices, p = n(n+1)/2 (E_jk + E_kj for j < k)."""
    idx = [(j, k) for j in range(n) for k in range(j, n)]
    E = np.zeros((len(idx), n, n))
    for a, (j, k) in enumerate(idx):
        E[a, j, k] = E[a, k, j] = 1.0
    return E


def _fit_one(w, x, u, y, bias, sigma, s, M0, prior):
    """Weighted LS of ``u = M y + N x [+ c]`` with M symmetric; returns (M, N, c)."""
    N_s, n = u.shape
    E = _sym_basis(n)
    p = E.shape[0]
    nx = x.shape[1]
    cols = p + n * nx + (n if bias else 0)
    sw = np.sqrt(np.maximum(w, 0.0))
    rows = []
    rhs = []
    for j in range(n):  # torque of joint j, scaled by 1 / sigma_j
        R = np.zeros((N_s, cols))
        R[:, :p] = y @ E[:, j, :].T  # (M y)_j = sum_a m_a (E_a y)_j
        R[:, p + j * nx: p + (j + 1) * nx] = x
        if bias:
            R[:, p + n * nx + j] = 1.0
        rows.append(sw[:, None] * R / sigma[j])
        rhs.append(sw * u[:, j] / sigma[j])
    if M0 is not None and prior > 0:
        wsum = float(np.sum(w))
        # one row per entry (j, k): sqrt(prior sum w) (M - M0)_jk s_k / sigma_j
        for j in range(n):
            for k in range(n):
                r = np.zeros(cols)
                r[:p] = E[:, j, k]
                g = np.sqrt(prior * wsum) * s[k] / sigma[j]
                rows.append(g * r[None, :])
                rhs.append(np.array([g * M0[j, k]]))
    A = np.vstack(rows)
    b = np.concatenate(rhs)
    beta, *_ = np.linalg.lstsq(A, b, rcond=None)
    M = np.einsum("a,ajk->jk", beta[:p], E)
    Nm = beta[p: p + n * nx].reshape(n, nx)
    c = beta[p + n * nx:] if bias else np.zeros(n)
    return M, Nm, c


def _forward_given_g(w, x, u, y, G, bias):
    """Weighted LS of ``q'' - G u = A_bar x [+ b_bar]`` (one rule, G fixed)."""
    R = np.hstack([x, np.ones((x.shape[0], 1))]) if bias else x
    sw = np.sqrt(np.maximum(w, 0.0))[:, None]
    scale = np.sqrt(np.mean(R ** 2, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    beta, *_ = np.linalg.lstsq(sw * R / scale, sw * (y - u @ G.T), rcond=None)
    beta = beta / scale[:, None]
    A = beta[: x.shape[1]].T
    b = beta[x.shape[1]] if bias else np.zeros(G.shape[0])
    return A, b


def _cholesky_fit(w, x, u, y, bias, sigma, floor, B_start):
    r"""``min sum_t w_t ||(q'' - G u - A x [- b]) / sigma||^2`` over ``G = L L^T + floor I`` (L lower triangular).

    ``A``, ``b`` are eliminated (for a given G they are the weighted LS solution), which leaves a
    convex quadratic in G: ``tr(D (Y - U G^T)^T P (Y - U G^T) D)`` with ``P`` the weighted projection
    off ``[x, 1]``; it is minimised over L by L-BFGS from the Cholesky factor of ``B_start``.
    """
    from scipy.optimize import minimize  # scipy is a dependency; imported here to keep import time down

    n = u.shape[1]
    R = np.hstack([x, np.ones((x.shape[0], 1))]) if bias else x
    sw = np.sqrt(np.maximum(w, 0.0))[:, None]
    Q, _ = np.linalg.qr(sw * R / np.where(np.std(R, 0) > 0, np.std(R, 0), 1.0))
    Uw, Yw = sw * u, sw * y
    Ut, Yt = Uw - Q @ (Q.T @ Uw), Yw - Q @ (Q.T @ Yw)
    D2 = 1.0 / sigma ** 2
    Cuu, Cyu = Ut.T @ Ut, Yt.T @ Ut
    cyy = float(np.sum(D2 * np.sum(Yt * Yt, axis=0)))
    scale = max(cyy, 1e-300)
    il = np.tril_indices(n)

    def unpack(p):
        L = np.zeros((n, n))
        L[il] = p
        return L

    def f(p):
        L = unpack(p)
        G = L @ L.T + floor * np.eye(n)
        # sum_j D2_j [Cyy_jj - 2 (Cyu G^T)_jj + (G Cuu G^T)_jj]
        GC = G @ Cuu
        val = cyy - 2 * np.sum(D2 * np.einsum("jk,jk->j", Cyu, G)) + np.sum(D2 * np.einsum("jk,jk->j", GC, G))
        grad_G = 2 * D2[:, None] * (GC - Cyu)
        grad_L = (grad_G + grad_G.T) @ L
        return val / scale, grad_L[il] / scale

    S = 0.5 * (B_start + B_start.T) - floor * np.eye(n)
    lam, V = np.linalg.eigh(S)
    L0 = np.linalg.cholesky((V * np.maximum(lam, 1e-3 * max(lam[-1], floor))) @ V.T)
    opt = minimize(f, L0[il], jac=True, method="L-BFGS-B", options={"maxiter": 2000, "gtol": 1e-10})
    L = unpack(opt.x)
    G = L @ L.T + floor * np.eye(n)
    return 0.5 * (G + G.T)


def fit_spd_consequents(theta, x, u, y, *, bias: bool = False, prior: float = DEFAULT_PRIOR,
                        eig_floor: float = DEFAULT_EIG_FLOOR,
                        form: str = "forward") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local consequents with every ``G_i`` symmetric positive definite (module docstring).

    Parameters
    ----------
    theta : (N, m) array
        Normalised firing strengths along the data.
    x : (N, 2n), u : (N, n), y : (N, n) arrays
        States, torques, accelerations q''.
    bias : bool
        Fit the offsets ``c_i`` (gravity); without them gravity has to be explained by ``N_i x``.
    prior : float
        Weight (>= 0) of the pull of each ``M_i`` toward the constant fit ``M_0``.
    eig_floor : float
        Eigenvalue floor of each ``M_i`` as a fraction (> 0) of the smallest eigenvalue of ``M_0``.

    Returns
    -------
    A_bar (m, n, 2n), B_bar (m, n, n), b_bar (m, n)
        Forward storage: ``B_bar_i = M_i^{-1}`` symmetric positive definite.
    """
    theta, x, u, y = consequent_data(theta, x, u, y, "fit_spd_consequents")
    N, m = theta.shape
    n = u.shape[1]
    if form not in SPD_FORMS:
        raise InvalidInputError(f"form must be one of {', '.join(SPD_FORMS)}, got {form!r}")
    prior, eig_floor = float(prior), float(eig_floor)
    if not np.isfinite(prior) or prior < 0:
        raise InvalidInputError(f"prior weight must be >= 0, got {prior}")
    if not np.isfinite(eig_floor) or eig_floor <= 0:
        raise InvalidInputError(f"eig_floor must be a positive fraction, got {eig_floor}")
    unknowns = n * (n + 1) // 2 + 2 * n * n + (n if bias else 0)
    if N * n < unknowns:
        raise InvalidInputError(f"{N} samples x {n} torques are fewer than the {unknowns} unknowns of a rule's "
                                "SPD fit: collect more samples")
    # inverse form: u = M q'' + N x + c (M = G^-1); forward form: q'' = G u + A x + b (G = B_bar)
    target, regressor = (y, u) if form in ("forward", "cholesky") else (u, y)
    sigma = np.sqrt(np.mean(target ** 2, axis=0))
    sigma = np.where(sigma > 0, sigma, 1.0)
    s = np.sqrt(np.mean(regressor ** 2, axis=0))
    P0, _, _ = _fit_one(np.ones(N), x, target, regressor, bias, sigma, s, None, 0.0)
    w0 = np.linalg.eigvalsh(0.5 * (P0 + P0.T))
    P0 = project_spd(P0, max(1e-6 * abs(w0[-1]), 1e-12))
    if form in ("forward", "cholesky"):
        # G_i^-1 is what the controller uses: bound it through the constant inverse-form inertia M_0,
        # so that no rule's inertia exceeds 1 / eig_floor times M_0's largest eigenvalue
        s_u = np.sqrt(np.mean(u ** 2, axis=0))
        M0, _, _ = _fit_one(np.ones(N), x, u, y, bias, np.where(s_u > 0, s_u, 1.0), s, None, 0.0)
        floor = eig_floor / max(float(np.linalg.eigvalsh(0.5 * (M0 + M0.T))[-1]), 1e-12)
    else:
        floor = eig_floor * float(np.linalg.eigvalsh(P0)[0])
    A_bar = np.empty((m, n, 2 * n))
    B_bar = np.empty((m, n, n))
    b_bar = np.zeros((m, n))
    for i in range(m):
        P, Nm, c = _fit_one(theta[:, i], x, target, regressor, bias, sigma, s, P0, prior)
        P = project_spd(P, floor)
        if form == "cholesky":  # the constrained optimum, through G_i = L L^T + floor I
            P_free, _, _ = _fit_one(theta[:, i], x, target, regressor, bias, sigma, s, None, 0.0)
            G = _cholesky_fit(theta[:, i], x, u, y, bias, sigma, floor, P_free)
            B_bar[i] = G
            A_bar[i], b_bar[i] = _forward_given_g(theta[:, i], x, u, y, G, bias)
        elif form == "inverse":
            G = np.linalg.inv(P)
            G = 0.5 * (G + G.T)
            B_bar[i], A_bar[i], b_bar[i] = G, -G @ Nm, -G @ c
        elif form == "hybrid":  # G_i^-1 from the inverse form, then A_bar_i, b_bar_i by forward LS given G_i
            G = np.linalg.inv(P)
            G = 0.5 * (G + G.T)
            B_bar[i] = G
            A_bar[i], b_bar[i] = _forward_given_g(theta[:, i], x, u, y, G, bias)
        else:
            B_bar[i], A_bar[i], b_bar[i] = P, Nm, c
    return A_bar, B_bar, b_bar
