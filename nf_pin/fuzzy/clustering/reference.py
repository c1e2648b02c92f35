r"""The readable twin of :func:`~nf_pin.fuzzy.clustering.gustafson_kessel`: GK written as the formulas.

Plain NumPy, one cluster at a time, every quantity formed explicitly (the centred data
:math:`Z - v_i`, the covariance :math:`F_i`, the norm-inducing matrix :math:`A_i` through
``det`` and ``inv``). It is the reference the compiled passes of :mod:`nf_pin.fuzzy.clustering.kernels` are tested
against, and the "straightforward NumPy GK" that ``benchmarks/run.py`` times beside them.
It does not guard against degenerate data (empty or singular clusters, samples on a centre,
denormal weights); :func:`~nf_pin.fuzzy.clustering.gustafson_kessel` does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ReferenceGK", "reference_gustafson_kessel"]


@dataclass(frozen=True)
class ReferenceGK:
    """Partition (c, N), centres (c, d) and covariances (c, d, d) of the returned partition, and the
    objective after each iteration."""

    partition: np.ndarray
    centers: np.ndarray
    covariances: np.ndarray
    objective: np.ndarray

    def to_dict(self) -> dict:
        return {k: getattr(self, k).tolist() for k in ("partition", "centers", "covariances", "objective")}


def _prototypes(Z, U, m, gamma, beta, g0, rho):
    """Steps 1-4 of :func:`reference_gustafson_kessel`: centres, covariances, norm matrices."""
    c, d = U.shape[0], Z.shape[1]
    W = U**m
    V = np.empty((c, d))
    F = np.empty((c, d, d))
    A = np.empty((c, d, d))
    for i in range(c):
        V[i] = W[i] @ Z / W[i].sum()  # Eq. (1): prototype
        X = Z - V[i]
        Fi = (W[i][:, None] * X).T @ X / W[i].sum()  # fuzzy covariance
        Fi = (1.0 - gamma) * Fi + gamma * g0 * np.eye(d)  # identity mixing
        lam, Q = np.linalg.eigh(Fi)
        lam = np.maximum(lam, lam.max() / beta)  # condition number at most beta
        F[i] = (Q * lam) @ Q.T
        A[i] = (rho[i] * np.linalg.det(F[i])) ** (1.0 / d) * np.linalg.inv(F[i])  # det A_i = rho_i
    return V, F, A


def reference_gustafson_kessel(Z, U0, n_iter: int, *, m: float = 2.0, rho=None, gamma: float = 0.0,
                               beta: float = np.inf) -> ReferenceGK:
    r"""``n_iter`` GK iterations from the partition ``U0`` (Babuška 1998, Alg. 4.2; Babuška, van der
    Veen & Kaymak 2002).

    Per iteration, with :math:`w_{ik} = u_{ik}^m`:

    1. :math:`v_i = \sum_k w_{ik} z_k / \sum_k w_{ik}`;
    2. :math:`F_i = \sum_k w_{ik} (z_k - v_i)(z_k - v_i)^T / \sum_k w_{ik}`;
    3. :math:`F_i \leftarrow (1-\gamma) F_i + \gamma \det(F_0)^{1/d} I`, then its eigenvalues
       below :math:`\lambda_{\max}/\beta` are raised to :math:`\lambda_{\max}/\beta`;
    4. :math:`A_i = (\rho_i \det F_i)^{1/d} F_i^{-1}`,
       :math:`D_{ik}^2 = (z_k - v_i)^T A_i (z_k - v_i)`;
    5. :math:`u_{ik} = 1 / \sum_j (D_{ik}^2 / D_{jk}^2)^{1/(m-1)}`.

    The centres and covariances returned are steps 1-3 of the returned partition.
    """
    Z = np.asarray(Z, dtype=float)
    U = np.asarray(U0, dtype=float)
    U = U / U.sum(axis=0)
    c, d = U.shape[0], Z.shape[1]
    rho = np.ones(c) if rho is None else np.broadcast_to(np.asarray(rho, dtype=float), (c,))
    F0 = np.atleast_2d(np.cov(Z, rowvar=False))
    g0 = np.linalg.det(F0) ** (1.0 / d)
    objective = []
    for _ in range(n_iter):
        V, _, A = _prototypes(Z, U, m, gamma, beta, g0, rho)
        D2 = np.array([np.einsum("kj,jl,kl->k", Z - V[i], A[i], Z - V[i]) for i in range(c)])
        U = 1.0 / ((D2[:, None, :] / D2[None, :, :]) ** (1.0 / (m - 1.0))).sum(axis=1)
        objective.append(float(np.sum(U**m * D2)))
    V, F, _ = _prototypes(Z, U, m, gamma, beta, g0, rho)
    return ReferenceGK(partition=U, centers=V, covariances=F, objective=np.asarray(objective))
