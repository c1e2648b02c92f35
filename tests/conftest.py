"""Shared fixtures (paths to the test URDFs, the shipped two-link arm) and test helpers."""

from pathlib import Path

import pytest

from nf_pin.arm import Arm
from nf_pin.controllers.base import Controller

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """``tests/data``: small URDFs, some deliberately broken."""
    return REPO / "tests" / "data"


@pytest.fixture(scope="session")
def prismatic_urdf() -> Path:
    """The RP test arm (revolute then prismatic) of ``urdf/prismatic_arm.urdf``."""
    return REPO / "urdf" / "prismatic_arm.urdf"


@pytest.fixture(scope="session")
def two_link() -> Arm:
    """The project's two-link arm (``urdf/two_link.urdf``)."""
    return Arm.load("two_link")


@pytest.fixture(scope="session")
def reference_model():
    """The T-S model of ``tests/data/reference_nf_model.npz`` (identified on the two-link arm)."""
    from nf_pin.fuzzy import TSModel

    return TSModel.load(REPO / "tests" / "data" / "reference_nf_model.npz")


class Evaluated(Controller):
    """A controller seen only through ``evaluate`` / ``internals``: the simulator's other path
    (no compiled law), to hold the compiled path against."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.neurons = inner, inner.name, inner.neurons

    def initial_state(self, q0, v0, ref0):
        return self.inner.initial_state(q0, v0, ref0)

    def evaluate(self, t, q, v, ref, z):
        return self.inner.evaluate(t, q, v, ref, z)

    def internals(self, z):
        return self.inner.internals(z)

    def set_actuator_limits(self, limits):
        self.inner.set_actuator_limits(limits)
