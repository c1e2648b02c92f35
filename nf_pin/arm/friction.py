r"""Joint friction, the ``F(q, q')`` term of Eq. (3): viscous plus Coulomb, per joint.

.. math:: F_j(q, \dot q) = F_{v,j} \, \dot q_j + F_{c,j} \, \operatorname{sign}(\dot q_j)

The paper simulates Eq. (3) without it (``F = 0``); ``nf-pin simulate --friction`` and the
plant settings of ``reproduce`` and sweeps add it to the simulated plant only, never to the
nominal arm the controllers are built on. ``sign(0) = 0``: at rest the Coulomb term is zero (no
stiction model). A :class:`JointFriction` is a plain dataclass, so a plant with friction can be
sent to worker processes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nf_pin.exceptions import InvalidInputError

__all__ = ["JointFriction"]


@dataclass(frozen=True)
class JointFriction:
    """``F(q, q') = viscous * q' + coulomb * sign(q')`` per joint (N m s/rad and N m; N s/m and N).

    Build with :meth:`per_joint` (scalars broadcast to every joint, values checked).

    Attributes
    ----------
    viscous : tuple of float
        Viscous coefficient ``F_v`` of each joint.
    coulomb : tuple of float
        Coulomb coefficient ``F_c`` of each joint.
    """

    viscous: tuple
    coulomb: tuple

    @classmethod
    def per_joint(cls, n: int, viscous=0.0, coulomb=0.0) -> JointFriction:
        """Coefficients for ``n`` joints, checked.

        Parameters
        ----------
        n : int
            Joints of the arm.
        viscous, coulomb : float or sequence of float
            A scalar (the same at every joint) or ``n`` numbers, each finite and >= 0; ``None``
            reads as 0.

        Returns
        -------
        JointFriction

        Raises
        ------
        InvalidInputError
            A coefficient that is not a number or ``n`` numbers, negative or not finite.

        Examples
        --------
        >>> f = JointFriction.per_joint(2, viscous=0.5, coulomb=[1.0, 0.0])
        >>> f([0.0, 0.0], [2.0, -1.0]).tolist()
        [2.0, -0.5]
        """
        out = []
        for name, value in (("viscous", viscous), ("coulomb", coulomb)):
            try:
                arr = np.broadcast_to(np.asarray(0.0 if value is None else value, dtype=float), (n,))
            except (TypeError, ValueError):
                raise InvalidInputError(f"friction {name} coefficient must be a number or {n} numbers (one per "
                                        f"joint), got {value!r}") from None
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise InvalidInputError(f"friction {name} coefficients must be finite and >= 0, got {arr.tolist()}")
            out.append(tuple(float(x) for x in arr))
        return cls(*out)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.viscous)

    def __call__(self, q, v) -> np.ndarray:
        """``F(q, q')`` (n,) of Eq. (3)."""
        v = np.asarray(v, dtype=float)
        return np.asarray(self.viscous) * v + np.asarray(self.coulomb) * np.sign(v)

    def to_dict(self) -> dict:
        """The coefficients as JSON-ready lists.

        Returns
        -------
        dict
            ``viscous`` and ``coulomb``, one number per joint.
        """
        return {"viscous": list(self.viscous), "coulomb": list(self.coulomb)}
