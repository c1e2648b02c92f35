"""Tasks as data: task files (:mod:`nf_pin.tasks.task`) and seeded train/test suites (:mod:`nf_pin.tasks.suite`).

A :class:`Task` is one TOML file (docs/tasks.md): the reference, the initial error, the plant
(payload, mass scale, noise, friction, torque limit) and its disturbance steps. ``Task.scenario(arm)``
builds the simulator's :class:`~nf_pin.simulation.Scenario`; :func:`make_suite` draws a suite of
tasks from the documented distribution, the same for the same (arm, split, seed, n).
"""

from nf_pin.tasks.suite import SPLITS, SuiteOptions, make_suite, write_suite
from nf_pin.tasks.task import (
    SHIPPED_TASKS,
    DisturbanceStep,
    Task,
    TaskFileError,
    TaskInitial,
    TaskPlant,
    TaskReference,
    load_task,
    load_tasks,
    parse_task,
    shipped_task_path,
)

__all__ = ["DisturbanceStep", "SHIPPED_TASKS", "SPLITS", "SuiteOptions", "Task", "TaskFileError", "TaskInitial",
           "TaskPlant", "TaskReference", "load_task", "load_tasks", "make_suite", "parse_task", "shipped_task_path",
           "write_suite"]
