r"""Gaussian memberships and normalised firing strengths of the T-S rules, Eqs. (9) and (11).

The one implementation used by :class:`~nf_pin.fuzzy.TSModel`, the NF controller's law and the
analyses along a run (the numba kernel of the NF law is tested against it).
"""

from __future__ import annotations

import numpy as np

__all__ = ["log_memberships", "firing_strengths"]


def log_memberships(z: np.ndarray, centers: np.ndarray, inv_widths: np.ndarray) -> np.ndarray:
    r"""``\log \mu_i(z) = -\sum_j (z_j - c_{ij})^2 / \delta_{ij}^2``, Eq. (11).

    Parameters
    ----------
    z : (..., p) array
        Premise variables.
    centers : (m, p) array
        Rule centres ``c_i``.
    inv_widths : (m, p) array
        ``1 / \delta``, the inverse widths.

    Returns
    -------
    (..., m) array
    """
    d = (z[..., None, :] - centers) * inv_widths
    return -np.sum(d * d, axis=-1)


def firing_strengths(z: np.ndarray, centers: np.ndarray, inv_widths: np.ndarray) -> np.ndarray:
    r"""Normalised firing strengths ``\theta_i(z) = \mu_i / \sum_k \mu_k``, Eq. (9).

    Computed as a softmax of :func:`log_memberships`, so it is never 0/0 far from every centre
    (there the nearest rule in the width-scaled norm wins).

    Parameters
    ----------
    z : (..., p) array
        Premise variables, vectorised over the leading axes.
    centers : (m, p) array
        Rule centres ``c_i``.
    inv_widths : (m, p) array
        ``1 / \delta``, the inverse widths.

    Returns
    -------
    (..., m) array
        Non-negative, summing to 1 over the rules.

    Examples
    --------
    >>> import numpy as np
    >>> centers, inv_widths = np.array([[0.0], [1.0]]), np.ones((2, 1))
    >>> firing_strengths(np.array([0.5]), centers, inv_widths).tolist()  # half-way: equal strengths
    [0.5, 0.5]
    >>> firing_strengths(np.array([1e3]), centers, inv_widths).tolist()  # far away: the nearest rule
    [0.0, 1.0]
    """
    logmu = log_memberships(z, centers, inv_widths)
    e = np.exp(logmu - np.max(logmu, axis=-1, keepdims=True))
    return e / np.sum(e, axis=-1, keepdims=True)
