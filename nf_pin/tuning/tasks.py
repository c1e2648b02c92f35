"""The train tasks a controller is tuned on: the one place they come in (:func:`train_tasks`).

A :class:`TrainTask` is one closed-loop case as the batch runner runs it (:meth:`TrainTask.job`). The
tasks are *variants of the paper's scenarios* drawn from a seeded distribution
(:func:`paper_variants`): the reference, the initial state and the nominal arm of Fig. 2, with

- a payload at the tool, unknown to the controller: uniform in ``[0, 2 m_4]`` (``m_4`` the arm's Fig. 4
  payload, :func:`~nf_pin.simulation.scenarios.scenario_payload`; 4 kg on ``two_link``);
- a constant disturbance torque on each joint with probability 1/2: uniform in ``[0, d_j]`` times a random
  sign per joint (``d`` the arm's Fig. 3 disturbance, :func:`~nf_pin.simulation.scenarios.scenario_disturbance`;
  100 N m on ``two_link``), from an onset uniform in ``[1, 5]`` s.

The same ``(arm, split, n, seed)`` gives the same tasks; ``train`` and ``test`` draw from separate
streams of the seed (:class:`numpy.random.SeedSequence` with the split's index), so they share no task.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nf_pin.exceptions import InvalidInputError
from nf_pin.runner import Job, nominal_arm
from nf_pin.simulation.scenarios import scenario_disturbance, scenario_payload

__all__ = ["TrainTask", "train_tasks", "paper_variants", "SPLITS"]

#: The splits a suite is drawn for, and the index each seeds its stream with.
SPLITS = ("train", "test")
#: Probability that a variant carries a disturbance step.
DISTURBANCE_PROBABILITY = 0.5
#: Range of the disturbance's onset (s).
ONSET_RANGE = (1.0, 5.0)


@dataclass(frozen=True)
class TrainTask:
    """One task: the base scenario's plant changes, as a :class:`~nf_pin.runner.Job` takes them.

    Attributes
    ----------
    name : str
    scenario : str
        The base paper scenario (its reference, initial state and nominal arm).
    payload : float
        Extra mass at the tool (kg), unknown to the controller.
    disturbance : tuple of float or None
        Constant torque per joint (N m or N) from ``onset`` on.
    onset : float or None
    """

    name: str
    scenario: str = "fig2"
    payload: float = 0.0
    disturbance: tuple | None = None
    onset: float | None = None

    def job(self, arm: str, controller: str, options: dict, duration: float, lock_joints=()) -> Job:
        """The batch runner's job of ``controller`` (with ``options``) on this task."""
        return Job(arm=arm, scenario=self.scenario, controller=controller, options=dict(options),
                   duration=float(duration), payload=self.payload if self.payload > 0 else None,
                   disturbance=self.disturbance, onset=self.onset if self.disturbance is not None else None,
                   label=self.name, lock_joints=tuple(lock_joints))

    def to_dict(self) -> dict:
        return {"name": self.name, "scenario": self.scenario, "payload": self.payload,
                "disturbance": list(self.disturbance) if self.disturbance is not None else None,
                "onset": self.onset}


def paper_variants(arm: str, split: str, n: int, seed: int, lock_joints=()) -> list[TrainTask]:
    """``n`` variants of the paper's scenarios on ``arm`` for ``split`` (module docstring)."""
    if split not in SPLITS:
        raise InvalidInputError(f"unknown split {split!r}: use one of {', '.join(SPLITS)}")
    if int(n) < 1:
        raise InvalidInputError(f"a suite needs at least one task, got n = {n}")
    nominal = nominal_arm(arm, lock_joints)
    m4 = scenario_payload(nominal)
    d3 = scenario_disturbance(nominal)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS.index(split)]))
    tasks = []
    for i in range(int(n)):
        payload = float(rng.uniform(0.0, 2.0 * m4))
        torque = rng.uniform(0.0, 1.0, nominal.n) * d3 * rng.choice([-1.0, 1.0], nominal.n)
        onset = float(rng.uniform(*ONSET_RANGE))
        disturbed = bool(rng.uniform() < DISTURBANCE_PROBABILITY)
        tasks.append(TrainTask(name=f"{split}-{seed}-{i:03d}", payload=round(payload, 6),
                               disturbance=tuple(round(float(x), 6) for x in torque) if disturbed else None,
                               onset=round(onset, 6) if disturbed else None))
    return tasks


def train_tasks(arm: str, *, split: str = "train", n: int = 8, seed: int = 0, tasks_dir=None,
                lock_joints=()) -> list[TrainTask]:
    """The tasks ``nf-pin tune`` evaluates a trial on: a seeded suite for ``split``, or the task files of
    ``tasks_dir``.

    This build draws the suite from :func:`paper_variants`; task files (``--tasks DIR``) need the task
    reader, which it does not have (a one-line :class:`InvalidInputError` says so).
    """
    if tasks_dir is not None:
        raise InvalidInputError(f"--tasks {tasks_dir}: this nf-pin reads no task files yet; tune on a seeded "
                                "suite with --split train --n N --seed S")
    return paper_variants(arm, split, n, seed, lock_joints)
