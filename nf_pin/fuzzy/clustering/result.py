"""The data model of the clustering results: :class:`GKResult` (GK and FCM alike)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["GKResult"]


@dataclass(frozen=True)
class GKResult:
    r"""Result of :func:`gustafson_kessel` or :func:`fuzzy_c_means`.

    The dataclass is frozen and its arrays are made read-only.

    Attributes
    ----------
    centers : ndarray, shape (c, d)
        Cluster prototypes :math:`v_i`, computed from the returned partition.
    partition : ndarray, shape (c, N)
        Fuzzy partition matrix :math:`U = [u_{ik}]`; every column sums to 1.
    covariances : ndarray, shape (c, d, d)
        Fuzzy covariance matrices :math:`F_i` computed from the returned
        partition (for GK after the improved estimation: mixing with the data
        covariance and eigenvalue clipping; for FCM the raw fuzzy
        covariances).
    n_iter : int
        Number of iterations performed.
    converged : bool
        Whether :math:`\max_{ik} |u^{(l)}_{ik} - u^{(l-1)}_{ik}| < \text{tol}`
        was reached within ``max_iter`` iterations.
    objective : ndarray, shape (n_iter,)
        History of the objective
        :math:`J = \sum_i \sum_k u_{ik}^m D_{ik}^2` evaluated after each
        membership update.
    m : float
        Fuzziness exponent used.
    method : str
        ``"gk"`` or ``"fcm"``.
    rho : ndarray, shape (c,), or None
        The cluster volumes :math:`\rho_i = \det A_i` of GK; None for FCM.
    """

    centers: np.ndarray
    partition: np.ndarray
    covariances: np.ndarray
    n_iter: int
    converged: bool
    objective: np.ndarray
    m: float = 2.0
    method: str = "gk"
    rho: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        for name in ("centers", "partition", "covariances", "objective", "rho"):
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False

    @property
    def n_clusters(self) -> int:
        """Number of clusters ``c``."""
        return int(self.centers.shape[0])

    @property
    def labels(self) -> np.ndarray:
        """Hard assignment ``argmax_i u_ik`` of every sample, shape (N,)."""
        return np.argmax(self.partition, axis=0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary (arrays as nested lists).

        Returns
        -------
        dict
            The method, the fuzzifier, the number of clusters and the fields' arrays as lists.
        """
        return {
            "method": self.method,
            "m": float(self.m),
            "n_clusters": self.n_clusters,
            "centers": self.centers.tolist(),
            "partition": self.partition.tolist(),
            "covariances": self.covariances.tolist(),
            "n_iter": int(self.n_iter),
            "converged": bool(self.converged),
            "objective": self.objective.tolist(),
            "rho": None if self.rho is None else self.rho.tolist(),
        }
