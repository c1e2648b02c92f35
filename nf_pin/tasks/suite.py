"""Seeded suites of tasks: :func:`make_suite` draws ``n`` tasks of a split from one distribution.

The distribution (docs/tasks.md, "Suites"), per task, on the arm's own scales:

- frequencies: one scale ``s`` log-uniform in [0.3, 2] times the arm's Eq. (31) pattern
  (``omegas = s * [[1, 2], [3, 4], ...]``, the pattern's phases);
- amplitudes: ``a_j`` uniform in [0.3, 1] times ``min(0.5, span_j / 8, 0.9 v_max,j / (s sum_k omega_jk))``
  (``v_max``: the URDF velocity limit), so the reference stays under 90 % of the velocity limit;
- offsets: uniform such that ``offset_j +- 2 a_j`` stays in the middle half of the joint range;
- initial error: Eq. (32)'s pattern (per unit amplitude 0.5) times ``a_j / 0.5`` times one ``u``
  uniform in [0, 1.5];
- payload: uniform in [0, 2] times the arm's Fig. 4 payload (:func:`scenario_payload`);
- mass scale: one number log-uniform in [0.8, 1.25] for every link;
- 0, 1 or 2 disturbance steps (equally likely), each with per-joint torque ``+-U[0, 1]`` times the arm's
  Fig. 3 magnitude (:func:`scenario_disturbance`, a random sign per joint), onset uniform in
  [0, 0.8 T], and, one time in two, an end uniform in ``onset + [0.1, 1] (T - onset)`` (else none);
- with ``plant_effects``: measurement noise std uniform in [0, 1e-3] (its seed drawn too), viscous
  friction uniform in [0, 0.05] and Coulomb friction in [0, 0.05] times the Fig. 3 magnitude per joint.

Task ``i`` of a split is drawn from its own stream, ``SeedSequence(seed, spawn_key=(split, i))``: the
train and test streams differ for every pair of seeds, so the splits never share a task, and a
suite of ``n`` tasks is the first ``n`` of a larger one. Each task says its split (``[task] split``), so
that a test task is known as one wherever its file goes. Values are rounded to 6 decimals, so the
files read well and hold exactly the numbers simulated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nf_pin.atomic import OwnedFolder
from nf_pin.checks import number, one_of, whole_number

# Eq. (32)'s deviation pattern per unit amplitude 0.5: the one the paper's initial state is built from.
from nf_pin.controllers.trajectory import _PATTERN_DQ0, _PATTERN_DV0, paper_trajectory
from nf_pin.simulation.scenarios import scenario_disturbance, scenario_payload
from nf_pin.tasks.task import SPLITS, DisturbanceStep, Task, TaskInitial, TaskPlant, TaskReference

__all__ = ["SPLITS", "SuiteOptions", "make_suite", "write_suite", "FREQUENCY_SCALE", "AMPLITUDE_FRACTION",
           "INITIAL_SCALE", "PAYLOAD_SCALE", "MASS_SCALE", "MAX_STEPS", "VELOCITY_FRACTION"]

#: The splits' keys in the seed sequences (never equal: the streams of the two splits differ).
_SPLIT_KEY = {"train": 0, "test": 1}
FREQUENCY_SCALE = (0.3, 2.0)
AMPLITUDE_FRACTION = (0.3, 1.0)
VELOCITY_FRACTION = 0.9
INITIAL_SCALE = (0.0, 1.5)
PAYLOAD_SCALE = (0.0, 2.0)
MASS_SCALE = (0.8, 1.25)
MAX_STEPS = 2
NOISE_STD = (0.0, 1e-3)
FRICTION_FRACTION = 0.05
_DIGITS = 6


@dataclass(frozen=True)
class SuiteOptions:
    """What a suite draws besides the split and seed: the tasks' duration and the optional plant effects.

    Attributes
    ----------
    duration : float
        Every task's simulated seconds (s), > 0; default 50.
    plant_effects : bool
        Also draw measurement noise and joint friction (module docstring); default False.

    Raises
    ------
    InvalidInputError
        If ``duration`` is not a finite number > 0.
    """

    duration: float = 50.0
    plant_effects: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration", number(self.duration, "duration", minimum=0, strict=True, unit="s"))

    def to_dict(self) -> dict:
        """The options as a dict.

        Returns
        -------
        dict
            ``duration`` (s) and ``plant_effects``.
        """
        return {"duration": self.duration, "plant_effects": self.plant_effects}


def _r(x):
    return round(float(x), _DIGITS) + 0.0  # + 0.0: no -0.0 in a file


def _log_uniform(rng, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def make_suite(arm, split: str, n: int, seed: int, *, options: SuiteOptions | None = None) -> list[Task]:
    """``n`` tasks of ``split`` (``train`` or ``test``) on ``arm``, drawn with ``seed`` (module docstring).

    The same (arm, split, n, seed, options) give the same tasks; the first ``n`` tasks of a larger
    suite are the suite of ``n``; a train and a test suite never share a task.

    Parameters
    ----------
    arm : Arm
        The nominal arm: its Eq. (31) pattern, joint and velocity limits, and Fig. 3 / Fig. 4
        magnitudes set the scales of the draws.
    split : str
        ``"train"`` or ``"test"`` (:data:`SPLITS`).
    n : int
        Number of tasks, >= 1.
    seed : int
        Seed of the suite, >= 0.
    options : SuiteOptions or None
        Duration and plant effects; None: :class:`SuiteOptions`'s defaults.

    Returns
    -------
    list of Task
        Named ``<arm>-<split>-s<seed>-<i>``, each with its split, reference, initial error and plant.

    Raises
    ------
    InvalidInputError
        If ``split`` is not one of :data:`SPLITS` or ``n`` / ``seed`` is not a whole number in range.

    Examples
    --------
    >>> from nf_pin.arm import Arm
    >>> arm = Arm.load("two_link")
    >>> tasks = make_suite(arm, "train", 3, seed=0)
    >>> [t.name for t in tasks]
    ['two_link-train-s0-000', 'two_link-train-s0-001', 'two_link-train-s0-002']
    >>> make_suite(arm, "train", 2, seed=0) == tasks[:2]
    True
    """
    one_of(split, "split", SPLITS)
    n = whole_number(n, "n", minimum=1)
    seed = whole_number(seed, "seed")
    options = options or SuiteOptions()
    T = options.duration
    base = paper_trajectory(arm)
    lower, upper = arm.position_limits
    span = upper - lower
    vlim = arm.velocity_limits
    vlim = np.where(np.isfinite(vlim) & (vlim > 0), vlim, np.inf)
    pattern = np.arange(arm.n) % 2
    dq_pattern, dv_pattern = _PATTERN_DQ0[pattern], _PATTERN_DV0[pattern]
    terms = base.omegas.shape[1]
    fig4 = scenario_payload(arm)
    fig3 = scenario_disturbance(arm)
    tasks = []
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_SPLIT_KEY[split], i)))
        s = _log_uniform(rng, *FREQUENCY_SCALE)
        omegas = s * base.omegas
        a_max = np.minimum(np.minimum(0.5, span / 8), VELOCITY_FRACTION * vlim / np.abs(omegas).sum(axis=1))
        amplitude = rng.uniform(*AMPLITUDE_FRACTION, size=arm.n) * a_max
        room = span / 4 - terms * amplitude  # offset +- K a inside the middle half [lower + span/4, upper - span/4]
        offset = (lower + upper) / 2 + rng.uniform(-1.0, 1.0, size=arm.n) * np.maximum(room, 0.0)
        u = rng.uniform(*INITIAL_SCALE)
        dq, dv = dq_pattern * (amplitude / 0.5) * u, dv_pattern * (amplitude / 0.5) * u
        payload = rng.uniform(*PAYLOAD_SCALE) * fig4
        mass_scale = _log_uniform(rng, *MASS_SCALE)
        steps = []
        for _ in range(int(rng.integers(0, MAX_STEPS + 1))):
            torque = rng.choice([-1.0, 1.0], size=arm.n) * rng.uniform(0.0, 1.0, size=arm.n) * fig3
            onset = rng.uniform(0.0, 0.8 * T)
            until = onset + rng.uniform(0.1, 1.0) * (T - onset) if rng.uniform() < 0.5 else math.inf
            steps.append(DisturbanceStep(torque=tuple(_r(x) for x in torque), onset=_r(onset),
                                         until=until if math.isinf(until) else max(_r(until), _r(onset) + 1e-6)))
        noise, noise_seed = 0.0, 0
        viscous: float | tuple = 0.0
        coulomb: float | tuple = 0.0
        if options.plant_effects:
            noise = _r(rng.uniform(*NOISE_STD))
            noise_seed = int(rng.integers(0, 2 ** 31))
            viscous = tuple(_r(x) for x in rng.uniform(0.0, FRICTION_FRACTION, size=arm.n) * fig3)
            coulomb = tuple(_r(x) for x in rng.uniform(0.0, FRICTION_FRACTION, size=arm.n) * fig3)
        reference = TaskReference(offset=tuple(_r(x) for x in offset), amplitude=tuple(_r(x) for x in amplitude),
                                  omegas=tuple(tuple(_r(x) for x in row) for row in omegas),
                                  phases=tuple(tuple(_r(x) for x in row) for row in base.phases))
        plant = TaskPlant(payload=_r(payload), mass_scale=_r(mass_scale), noise=noise, noise_seed=noise_seed,
                          friction_viscous=viscous, friction_coulomb=coulomb, disturbance=tuple(steps))
        tasks.append(Task(name=f"{arm.name}-{split}-s{seed}-{i:03d}", arm=arm.name, duration=T, split=split,
                          reference=reference, plant=plant,
                          initial=TaskInitial(dq=tuple(_r(x) for x in dq), dv=tuple(_r(x) for x in dv))))
    return tasks


def write_suite(tasks, out, *, header: str = "") -> list[Path]:
    """Write one ``<name>.toml`` per task into the folder ``out``.

    The folder is new, empty, or one ``nf-pin tasks`` wrote (:class:`~nf_pin.atomic.OwnedFolder`):
    the files are written in a staging folder and each is moved in whole.

    Parameters
    ----------
    tasks : iterable of Task
        The tasks (their names are the files' stems).
    out : str or os.PathLike
        The folder.
    header : str
        A comment line written on top of every file; empty: none.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    OutputError
        If ``out`` cannot be written, is not a folder, or holds files that ``nf-pin tasks`` did not
        write.
    """
    folder = OwnedFolder(out, kind="tasks")
    with folder.staging() as tmp:
        for task in tasks:
            text = (f"# {header}\n" if header else "") + task.to_toml()
            (tmp / f"{task.name}.toml").write_text(text, encoding="utf-8")
        return folder.commit(tmp)
