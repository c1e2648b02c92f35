"""Controllers: the paper's dynamic-inversion NF adaptive controller and the baselines."""

from nf_pin.controllers.base import Controller, Reference
from nf_pin.controllers.computed_torque import ComputedTorqueController
from nf_pin.controllers.pd import PDController, PDGravityController

__all__ = ["ComputedTorqueController", "Controller", "PDController", "PDGravityController", "Reference"]
