"""The train tasks a controller is tuned on: the one place they come in (:func:`train_tasks`).

The tasks are :class:`nf_pin.tasks.Task` objects from one of two sources:

- a seeded suite, :func:`nf_pin.tasks.make_suite` ``(arm, "train", n, seed)`` drawn with the runs'
  duration: the very tasks ``nf-pin tasks ARM --split train --n N --seed S --duration T`` writes
  (docs/tasks.md, "Suites");
- a folder of task files, :func:`nf_pin.tasks.load_tasks`, each checked against the arm (one value per
  joint, the reference inside the joint limits and under the velocity limits) over the time it runs.

Tuning sees train tasks only: the ``test`` split is refused, and so is a task file whose ``[task]``
table says ``split = "test"`` (every file of ``nf-pin tasks --split test``). A task without a split
(written by hand) is tuned on as given. Each (trial, task) run is one :class:`~nf_pin.runner.Job`
carrying the task (:func:`task_job`).
"""

from __future__ import annotations

from pathlib import Path

from nf_pin.controllers.registry import controller_spec
from nf_pin.exceptions import InvalidInputError
from nf_pin.runner import Job
from nf_pin.tasks import SPLITS, SuiteOptions, Task, load_tasks, make_suite

__all__ = ["SPLITS", "DEFAULT_DURATION", "train_tasks", "task_job", "run_duration"]

#: Simulated seconds of a suite's task (and of each run on it) when no duration is given.
DEFAULT_DURATION = 50.0
_TRAIN_ONLY = "tune on train tasks only"


def train_tasks(arm, *, split: str = "train", n: int = 8, seed: int = 0, tasks_dir=None,
                duration: float | None = None) -> list[Task]:
    """The tasks a trial is run on (module docstring): the seeded suite of ``split`` on ``arm`` (an
    :class:`~nf_pin.Arm`, the nominal arm), or the task files of ``tasks_dir``.

    Parameters
    ----------
    arm : Arm
        The nominal arm the tasks are drawn for or checked against.
    split : str
        The suite's split; only ``"train"`` is accepted.
    n : int
        Number of tasks of the seeded suite.
    seed : int
        Seed of the suite.
    tasks_dir : str or Path or None
        A folder of task files to load instead of the suite.
    duration : float or None
        The runs' simulated seconds (s): a suite's tasks are drawn for it (default
        :data:`DEFAULT_DURATION`); a task file's own duration when None.

    Returns
    -------
    list of Task
        The train tasks.

    Raises
    ------
    InvalidInputError
        For a test split or a test-split task file (one line), or a task that does not fit ``arm``.
    """
    if tasks_dir is None:
        if split != "train":
            raise InvalidInputError(f"--split {split}: the {split} split is for judging (nf-pin bench); "
                                    f"{_TRAIN_ONLY} (--split train)")
        return make_suite(arm, split, n, seed, options=SuiteOptions(
            duration=DEFAULT_DURATION if duration is None else duration))
    tasks = load_tasks(tasks_dir)
    for task in tasks:
        where = f"{Path(tasks_dir) / task.name}"
        if task.split is not None and task.split != "train":
            raise InvalidInputError(f"--tasks {tasks_dir}: task {task.name} is a {task.split}-split task "
                                    f'([task] split = "{task.split}"): {_TRAIN_ONLY}')
        task.check(arm, where=where, duration=duration)
    return tasks


def run_duration(task: Task, duration: float | None) -> float:
    """The simulated seconds of a run on ``task``: ``duration``, or the task's own.

    Parameters
    ----------
    task : Task
        The task run on.
    duration : float or None
        The run's simulated seconds (s); None: ``task.duration``.

    Returns
    -------
    float
        The run's duration (s).
    """
    return float(task.duration if duration is None else duration)


def task_job(task: Task, arm: str, controller: str, options: dict, duration: float | None = None,
             lock_joints=()) -> Job:
    """The batch runner's job of ``controller`` (with ``options``) on ``task``.

    Parameters
    ----------
    task : Task
        The task; the job carries ``task.to_dict()`` and is labelled with its name.
    arm : str
        The nominal arm's name or URDF path.
    controller : str
        The controller's registry name.
    options : dict
        ``make_controller`` options of the run: partial settings over the controller's own default (for a
        controller with shipped defaults they go as ``preset``, so that no shipped preset is under them).
    duration : float or None
        The run's simulated seconds (s); None: the task's own (:func:`run_duration`).
    lock_joints : sequence
        Joints locked on the arm.

    Returns
    -------
    Job
        The job for :func:`~nf_pin.runner.run_batch`.
    """
    if controller_spec(controller).shipped_defaults:  # over the controller's own default, not a shipped preset
        options = {"preset": dict(options)}
    return Job(arm=arm, scenario=task.name, controller=controller, options=dict(options),
               duration=run_duration(task, duration), task=task.to_dict(), label=task.name,
               lock_joints=tuple(lock_joints))
