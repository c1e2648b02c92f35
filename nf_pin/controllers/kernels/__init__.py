"""Compiled (numba) laws of the controllers, one module per controller family.

Each module holds a controller's law as a numba function on buffers, its parameters as a
``NamedTuple`` and the thin ``*_stage`` function the simulator calls at an RK4 stage (the
:class:`~nf_pin.controllers.base.Kernel` ``law``). The RK4 arithmetic itself is the
simulator's (:mod:`nf_pin.simulation.integrator`). Every function is ``cache=True``: compiled
once per machine and loaded from ``__pycache__`` afterwards.
"""

from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.kernels.nf import NFParams, nf_internals, nf_law_into, nf_stage, nf_workspace_size
from nf_pin.controllers.kernels.pd import CTParams, PDParams, ct_prepare, pd_gravity_stage, pd_stage
from nf_pin.controllers.kernels.rbf import RBFParams, rbf_internals, rbf_law_into, rbf_stage
from nf_pin.controllers.kernels.regressor import KinematicTree, joint_torque_regressor, kinematic_tree
from nf_pin.controllers.kernels.slotine_li import (
    SLParams,
    SLPinocchioParams,
    sl_internals,
    sl_law_into,
    sl_pinocchio_prepare,
    sl_pinocchio_stage,
    sl_stage,
)

__all__ = [
    "CTParams", "KinematicTree", "NFParams", "PDParams", "RBFParams", "SLParams", "SLPinocchioParams", "ct_prepare",
    "joint_torque_regressor", "kinematic_tree", "nf_internals", "nf_law_into", "nf_stage", "nf_workspace_size",
    "pd_gravity_stage", "pd_stage", "rbf_internals", "rbf_law_into", "rbf_stage", "sl_internals", "sl_law_into",
    "sl_pinocchio_prepare", "sl_pinocchio_stage", "sl_stage", "buffer_size", "stage_buffers",
]
