"""Shared fixtures: paths to the test URDFs and the shipped two-link arm."""

from pathlib import Path

import pytest

from nf_pin.arm import Arm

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
