r"""Sec. 2.4's arithmetic on data: Eq. (12) premises, Eq. (10) least squares, VAF.

Pure functions on arrays; :func:`nf_pin.identification.identify` runs them on an arm's data
(``docs/identification.md`` has the equations and our readings).
"""

from __future__ import annotations

import numpy as np

from nf_pin.exceptions import InvalidInputError

__all__ = ["fit_consequents", "fit_inverse_consequents", "premise_parameters", "vaf", "parameter_count", "FITS",
           "WIDTH_FORMULAS", "FIT_TARGETS", "PAPER_RULES", "PAPER_KAPPA", "PAPER_FUZZIFIER"]

FITS = ("global", "local")
#: Eq. (12) with the division by sum_t mu_it inside the root (a weighted standard deviation) or
#: as printed, outside it (docs/readings.md).
WIDTH_FORMULAS = ("root", "printed")
#: What the least squares fits (docs/readings.md): the forward consequents of Eq. (10), then
#: G_i^-1 = (C B_bar_i)^-1, or the parameters of Eq. (22) directly (u on (theta (x) q'', theta (x) x, theta)).
FIT_TARGETS = ("forward", "inverse")
#: Sec. 4.1: 8 rules, w = 2, kappa = 9.8, 400 samples every 0.02 s.
PAPER_RULES = 8
PAPER_KAPPA = 9.8
PAPER_FUZZIFIER = 2.0


def vaf(y, yhat) -> np.ndarray:
    """Variance accounted for, per column: ``max(0, 1 - var(y - yhat) / var(y))`` in [0, 1].

    Parameters
    ----------
    y : (N,) or (N, k) array_like
        Measured values.
    yhat : array_like
        Predicted values, of the same shape.

    Returns
    -------
    (k,) array
        One VAF per column; 0 for a constant column.

    Raises
    ------
    InvalidInputError
        The two arrays differ in shape.

    Examples
    --------
    >>> import numpy as np
    >>> y = np.array([[0.0, 1.0], [1.0, 3.0], [2.0, 5.0]])
    >>> vaf(y, y + np.array([0.0, 0.5])).tolist()  # an offset leaves the variance of the error 0
    [1.0, 1.0]
    >>> vaf(y, np.zeros_like(y)).round(3).tolist()
    [0.0, 0.0]
    """
    y = np.atleast_2d(np.asarray(y, dtype=float))
    yhat = np.atleast_2d(np.asarray(yhat, dtype=float))
    if y.shape != yhat.shape:
        raise InvalidInputError(f"vaf needs arrays of the same shape, got {y.shape} and {yhat.shape}")
    var_y = np.var(y, axis=0)
    ratio = np.var(y - yhat, axis=0) / np.where(var_y > 0, var_y, np.inf)
    out = np.clip(1.0 - ratio, 0.0, 1.0)
    return np.where(np.isfinite(out), out, 0.0)


def parameter_count(n: int, rules: int, *, fit: str = "global", bias: bool = False) -> int:
    """Unknowns of one least-squares problem per joint acceleration.

    Global, Eq. (10): ``m (3n [+1])`` columns of the regressor; local: ``3n [+1]`` per rule.
    Each problem needs at least as many samples as unknowns.

    Parameters
    ----------
    n : int
        Joints of the arm.
    rules : int
        Rules ``m`` of the T-S model.
    fit : {"global", "local"}
        Eq. (10) over all rules at once, or one weighted problem per rule.
    bias : bool
        Whether the consequents have offsets ``b_bar_i``.

    Returns
    -------
    int

    Examples
    --------
    The paper's two-link model, 8 rules: the 56 weights of its count ``(3n + 1) m``.

    >>> parameter_count(2, 8, fit="global", bias=True)
    56
    >>> parameter_count(2, 8, fit="local", bias=True)
    7
    """
    per_rule = 3 * n + (1 if bias else 0)
    return rules * per_rule if fit == "global" else per_rule


def premise_parameters(z, partition, kappa: float, *, width_formula: str = "root") -> tuple[np.ndarray, np.ndarray]:
    """Eq. (12): centres and widths of the Gaussians (11) from memberships ``mu_it``.

    ``width_formula="root"``: ``delta_ij = kappa sqrt(sum_t mu_it (z_j - c_ij)^2 / sum_t mu_it)``
    (a weighted standard deviation); ``"printed"``: Eq. (12) as typeset,
    ``delta_ij = kappa sqrt(sum_t mu_it (z_j - c_ij)^2) / sum_t mu_it`` (the root form divided by
    ``sqrt(sum_t mu_it)``).

    Parameters
    ----------
    z : (N, p) array
        Premise variables along the data.
    partition : (m, N) array
        Memberships ``mu_it`` (the GK partition).
    kappa : float
        Width scale factor (9.8 in Sec. 4.1).
    width_formula : {"root", "printed"}
        See above.

    Returns
    -------
    centers, widths : (m, p) arrays
        Widths floored at ``1e-6`` of the data's spread (or 1e-12), so that a rule whose
        samples share one value of ``z_j`` still has a proper Gaussian.
    """
    z = np.asarray(z, dtype=float)
    U = np.asarray(partition, dtype=float)
    w = U / U.sum(axis=1, keepdims=True)
    centers = w @ z
    var = np.einsum("it,itj->ij", w, (z[None, :, :] - centers[:, None, :]) ** 2)
    widths = kappa * np.sqrt(np.maximum(var, 0.0))
    if width_formula == "printed":  # Eq. (12) as typeset: the division by sum_t mu_it outside the root
        widths = widths / np.sqrt(U.sum(axis=1))[:, None]
    elif width_formula != "root":
        raise InvalidInputError(f"width_formula must be one of {', '.join(WIDTH_FORMULAS)}, got {width_formula!r}")
    floor = np.maximum(1e-6 * np.std(z, axis=0), 1e-12)
    return centers, np.maximum(widths, floor)


def _regressor(theta: np.ndarray, x: np.ndarray, u: np.ndarray, bias: bool) -> np.ndarray:
    """Rows ``(theta (x) x, theta (x) u[, theta])`` of Eq. (8)-(10), shape (N, m (3n [+1]))."""
    N, m = theta.shape
    blocks = [(theta[:, :, None] * x[:, None, :]).reshape(N, -1), (theta[:, :, None] * u[:, None, :]).reshape(N, -1)]
    if bias:
        blocks.append(theta)
    return np.hstack(blocks)


def _solve(Phi: np.ndarray, Y: np.ndarray, ridge: float) -> np.ndarray:
    """Least squares on unit-RMS columns, with Tikhonov term ``ridge N ||beta_scaled||^2``."""
    N, k = Phi.shape
    scale = np.sqrt(np.mean(Phi ** 2, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    P = Phi / scale
    if ridge > 0:
        P = np.vstack([P, np.sqrt(ridge * N) * np.eye(k)])
        Y = np.vstack([Y, np.zeros((k, Y.shape[1]))])
    beta, *_ = np.linalg.lstsq(P, Y, rcond=None)
    return beta / scale[:, None]


def consequent_data(theta, x, u, y, who: str):
    """``(theta, x, u, y)`` as 2-D float arrays of the shapes every consequent fit needs,
    ``(N, m), (N, 2n), (N, n), (N, n)``, or a one-line error naming ``who``."""
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    x, u, y = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (x, u, y))
    N, n = theta.shape[0], u.shape[1]
    if x.shape != (N, 2 * n) or u.shape != (N, n) or y.shape != (N, n):
        raise InvalidInputError(f"{who}: shapes theta {theta.shape}, x {x.shape}, u {u.shape}, y {y.shape} "
                                "disagree (expected (N, m), (N, 2n), (N, n), (N, n))")
    return theta, x, u, y


def fit_consequents(theta, x, u, y, *, fit: str = "global", bias: bool = False,
                    ridge: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Consequent parameters of the lower block of Eq. (6) from data.

    ``fit="global"``: Eq. (10), one least-squares problem
    ``q''(t) ~ sum_i theta_i(t) (A_bar_i x(t) + B_bar_i u(t) [+ b_bar_i])`` for all rules.
    ``fit="local"``: for each rule ``i`` separately,
    ``min sum_t theta_i(t) ||q''(t) - A_bar_i x(t) - B_bar_i u(t) [- b_bar_i]||^2``.

    Parameters
    ----------
    theta : (N, m) array
        Normalised firing strengths along the data.
    x : (N, 2n) array
        States.
    u : (N, n) array
        Torques.
    y : (N, n) array
        Accelerations.
    fit : {"global", "local"}
        See above.
    bias : bool
        Fit the offsets ``b_bar_i`` (else they are 0).
    ridge : float
        Ridge penalty ``>= 0`` (on unit-RMS regressor columns).

    Returns
    -------
    A_bar : (m, n, 2n) array
    B_bar : (m, n, n) array
    b_bar : (m, n) array

    Raises
    ------
    InvalidInputError
        Shapes that do not match, too few samples for the unknowns, or an unknown ``fit``.
    """
    theta, x, u, y = consequent_data(theta, x, u, y, "fit_consequents")
    N, m = theta.shape
    n = u.shape[1]
    if fit not in FITS:
        raise InvalidInputError(f"fit must be one of {', '.join(FITS)}, got {fit!r}")
    ridge = float(ridge)
    if not np.isfinite(ridge) or ridge < 0:
        raise InvalidInputError(f"ridge must be >= 0, got {ridge}")
    need = parameter_count(n, m, fit=fit, bias=bias)
    if N < need:
        raise InvalidInputError(f"{N} samples are fewer than the {need} parameters to fit per joint acceleration "
                                f"({fit} fit, {m} rules, n = {n}{', bias' if bias else ''}): collect more samples "
                                "or use fewer rules")
    A_bar = np.empty((m, n, 2 * n))
    B_bar = np.empty((m, n, n))
    b_bar = np.zeros((m, n))
    if fit == "global":
        beta = _solve(_regressor(theta, x, u, bias), y, ridge)  # (cols, n)
        A_bar[:] = beta[: 2 * n * m].reshape(m, 2 * n, n).transpose(0, 2, 1)
        B_bar[:] = beta[2 * n * m: 3 * n * m].reshape(m, n, n).transpose(0, 2, 1)
        if bias:
            b_bar[:] = beta[3 * n * m:]
    else:
        cols = [x, u] + ([np.ones((N, 1))] if bias else [])
        R = np.hstack(cols)
        for i in range(m):
            sw = np.sqrt(theta[:, i])[:, None]
            beta = _solve(sw * R, sw * y, ridge)
            A_bar[i] = beta[: 2 * n].T
            B_bar[i] = beta[2 * n: 3 * n].T
            if bias:
                b_bar[i] = beta[3 * n]
    return A_bar, B_bar, b_bar


def fit_inverse_consequents(theta, x, u, y, *, fit: str = "global", bias: bool = False,
                            ridge: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The parameters of Eq. (22) fitted directly (``fit_target="inverse"``, Sec. 4.1).

    For the robot, Eq. (19) with ``\tilde S - h = C \dot x - C \bar A x = q''`` reads
    ``u = \sum_i \theta_i (G_i^{-1} q'' - A_i x - b_i)``: least squares of ``u`` on the rows
    ``(\theta \otimes q'', \theta \otimes x[, \theta])`` (global, all rules at once, or one rule
    at a time with weights ``theta_i``) gives ``G_i^{-1}``, ``-A_i``, ``-b_i``. Returned in the
    forward storage of :class:`~nf_pin.fuzzy.TSModel` (``B_bar_i = G_i``, ``A_bar_i = G_i A_i``,
    ``b_bar_i = G_i b_i``), so that ``TSModel.controller_weights()`` gives back the fitted
    ``(G_i^{-1} | A_i | b_i)``. Raises :class:`InvalidInputError` for a singular fitted ``G_i^{-1}``.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    x, u, y = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (x, u, y))
    # the same regression as fit_consequents with the roles of u and q'' swapped
    negA, Ginv, negb = fit_consequents(theta, x, y, u, fit=fit, bias=bias, ridge=ridge)
    try:
        G = np.linalg.inv(Ginv)
    except np.linalg.LinAlgError:
        raise InvalidInputError("the inverse fit gave a singular G_i^-1: use fit_target='forward'") from None
    return G @ -negA, G, np.einsum("ijk,ik->ij", G, -negb)
