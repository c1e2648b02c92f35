"""The interface every controller implements, so that one simulator runs them all.

A controller is a continuous-time system with its own state ``z`` (the NF system's x-hat and
weights W, adaptive parameter estimates, ...; empty for PD). The simulator integrates the arm's
state and ``z`` together with RK4, calling :meth:`Controller.evaluate` at every stage.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = ["Controller", "Reference"]


class Reference:
    """Desired joint position, velocity and acceleration at one instant (views, not copies)."""

    __slots__ = ("q", "v", "a")

    def __init__(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        self.q, self.v, self.a = q, v, a


class Controller(ABC):
    """Base class of the controllers.

    Subclasses set :attr:`name` and implement :meth:`initial_state` and :meth:`evaluate`.

    Attributes
    ----------
    name : str
        Short name used by the CLI and in tables (``nf``, ``pd``, ...).
    neurons : int or None
        Number of adaptive basis functions ("neurons") for NN/NF controllers, else ``None``.
    """

    name: str = "controller"
    neurons: int | None = None

    def initial_state(self, q0: np.ndarray, v0: np.ndarray, ref0: Reference) -> np.ndarray:
        """Controller state ``z(0)`` for the arm starting at (q0, v0); empty by default."""
        return np.zeros(0)

    @abstractmethod
    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference,
                 z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Torque ``u`` and controller-state derivative ``z'`` at time ``t``.

        Must not modify ``q``, ``v``, ``ref`` or ``z`` in place.
        """

    def internals(self, z: np.ndarray) -> dict[str, float]:
        """Scalars worth recording along a run (e.g. ``weights_norm``), from the state ``z``."""
        return {}

    def parameters(self) -> dict:
        """JSON-ready description of the controller's settings (gains, rates, ...)."""
        return {"name": self.name}
