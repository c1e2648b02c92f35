"""The paper's three experiments (Figs. 2-4) as scenarios on any arm."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from nf_pin.arm import Arm
from nf_pin.checks import number, one_of
from nf_pin.controllers.trajectory import SinusoidTrajectory, paper_initial_state, paper_trajectory
from nf_pin.exceptions import InvalidInputError

__all__ = ["ConstantDisturbance", "StepDisturbance", "Scenario", "paper_scenario", "scenario_disturbance",
           "scenario_payload", "task_peak_torque", "paper_inertia_ratio", "SCENARIOS", "FIG3_DISTURBANCE", "FIG3_ONSET",
           "FIG3_SCALINGS", "FIG3_TASK_FRACTION", "FIG4_EXTRA_PAYLOAD", "FIG4_SCALINGS"]

SCENARIOS = ("fig2", "fig3", "fig4")
#: Fig. 3: 100 N m added at both joints from t >= 3 s.
FIG3_DISTURBANCE = 100.0
FIG3_ONSET = 3.0
#: How Fig. 3's disturbance is carried to another arm (:func:`scenario_disturbance`): ``"task"`` (default)
#: caps it at the joint's peak task torque as well as at 20 % of its effort limit; ``"effort"`` at the
#: effort limit only.
FIG3_SCALINGS = ("task", "effort")
#: ``"task"`` scaling: the disturbance is at most this fraction of the joint's peak task torque. The
#: paper's 100 N m is 0.30 and 0.91 of the two-link arm's peaks (338, 110 N m): the cap does not bind there.
FIG3_TASK_FRACTION = 1.0
#: Samples of one 2 pi s period of the trajectory (31) for the peak task torque.
_TASK_SAMPLES = 600
#: Fig. 4: m2 = 10.25 kg instead of 6.25 kg, i.e. 4 kg more at the tool tip.
FIG4_EXTRA_PAYLOAD = 4.0
#: How Fig. 4's payload is carried to another arm (:func:`scenario_payload`): ``"inertia"`` (default) the mass
#: that raises the arm's joint inertias at home as much as the paper's 4 kg raises the two-link's (at most
#: 4 kg); ``"fixed"``: 4 kg on every arm.
FIG4_SCALINGS = ("inertia", "fixed")


@dataclass(frozen=True)
class ConstantDisturbance:
    """A constant torque ``torque`` added to the applied torque from ``onset`` on (Fig. 3).

    Attributes
    ----------
    torque : (n,) array
        The disturbance torque per joint (N m or N).
    onset : float
        The time it starts (s); zero before.
    """

    torque: np.ndarray
    onset: float = 0.0

    def at(self, t):
        """Disturbance torque at time(s) ``t``: (n,) or (T, n).

        Parameters
        ----------
        t : float or (T,) array
            Time or times (s).

        Returns
        -------
        (n,) or (T, n) array
            ``torque`` where ``t >= onset``, zero before.
        """
        t = np.asarray(t, dtype=float)
        on = (t >= self.onset).astype(float)
        return on[..., None] * self.torque if t.ndim else on * self.torque

    def to_dict(self) -> dict:
        """JSON-ready dict of the disturbance.

        Returns
        -------
        dict
            ``torque`` (list) and ``onset`` (s).
        """
        return {"torque": self.torque.tolist(), "onset": self.onset}


@dataclass(frozen=True)
class StepDisturbance:
    """Torque steps that add up: step ``s`` adds ``torques[s]`` for ``onsets[s] <= t < untils[s]`` (a task's
    ``[[plant.disturbance]]`` entries; one step without an end is :class:`ConstantDisturbance`'s torque)."""

    torques: np.ndarray
    onsets: np.ndarray
    untils: np.ndarray

    def at(self, t):
        """Disturbance torque at time(s) ``t``: (n,) or (T, n)."""
        t = np.asarray(t, dtype=float)
        total = None
        for torque, onset, until in zip(self.torques, self.onsets, self.untils):
            on = ((t >= onset) & (t < until)).astype(float)
            term = on[..., None] * torque if t.ndim else on * torque
            total = term if total is None else total + term
        if total is None:
            return np.zeros(t.shape + (self.torques.shape[-1],))
        return total

    @property
    def onset(self) -> float:
        """The first step's onset (s): what a display marks as "disturbance on"."""
        return float(np.min(self.onsets))

    @property
    def torque(self) -> np.ndarray:
        """The torque of the step that starts first (N m), for displays."""
        return np.asarray(self.torques[int(np.argmin(self.onsets))], dtype=float)

    def to_dict(self) -> dict:
        return {"steps": [{"torque": np.asarray(tq).tolist(), "onset": float(on),
                           "until": float(un) if np.isfinite(un) else None}
                          for tq, on, un in zip(self.torques, self.onsets, self.untils)]}


@dataclass
class Scenario:
    """What is simulated: the real arm (payload included), the task and the disturbances.

    Attributes
    ----------
    name : str
        The scenario's name (``fig2``, ``fig3``, ``fig4`` or a task's).
    plant : Arm
        The arm actually simulated. Controllers are built on a nominal arm and are not told
        about a payload change (Fig. 4).
    trajectory : SinusoidTrajectory
        The desired trajectory.
    q0, v0 : (n,) arrays
        Initial state (Eq. (32) for the two-link arm).
    duration : float
        Simulated seconds.
    disturbance : ConstantDisturbance, StepDisturbance or None
        Any object with ``at(t)`` (vectorised over ``t``) and ``to_dict()``.
    description : str
        One line saying what the scenario changes.
    extra : dict
        Further facts of the scenario carried along (empty by default).
    """

    name: str
    plant: Arm
    trajectory: SinusoidTrajectory
    q0: np.ndarray
    v0: np.ndarray
    duration: float
    disturbance: ConstantDisturbance | StepDisturbance | None = None
    description: str = ""
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready dict of the scenario.

        Returns
        -------
        dict
            The name, the plant's name and payload, the duration, ``q0``, ``v0``, the trajectory's
            and the disturbance's dicts (None: no disturbance) and the description.
        """
        return {"name": self.name, "arm": self.plant.name, "payload": self.plant.payload,
                "duration": self.duration, "q0": self.q0.tolist(), "v0": self.v0.tolist(),
                "trajectory": self.trajectory.to_dict(),
                "disturbance": self.disturbance.to_dict() if self.disturbance else None,
                "description": self.description}


def task_peak_torque(arm, trajectory=None) -> np.ndarray:
    """``max_t |tau_d,j(t)|``: the peak torque the task needs per joint, (n,).

    ``tau_d = M(q_d) q_d'' + C(q_d, q_d') q_d' + g(q_d)`` (RNEA of the nominal arm) along the
    desired trajectory (default :func:`paper_trajectory`) over one 2 pi s period (the period of Eq. (31)).
    """
    traj = paper_trajectory(arm) if trajectory is None else trajectory
    t = np.linspace(0.0, 2 * np.pi, _TASK_SAMPLES, endpoint=False)
    q, v, a = traj.evaluate(t)
    tau = np.stack([arm.inverse_dynamics(qq, vv, aa) for qq, vv, aa in zip(q, v, a)])
    return np.max(np.abs(tau), axis=0)


def scenario_disturbance(arm, scaling: str = "task") -> np.ndarray:
    """Fig. 3's constant disturbance per joint: 100 N m, capped at 20 % of the effort limit and
    (``scaling="task"``, the default) at the joint's peak task torque (:func:`task_peak_torque`).

    For ``two_link`` (effort limits 5000 N m, peak task torques 338 and 110 N m) this is the paper's
    100 N m at both joints. Why the task cap: a URDF's effort limit says what the motor can give,
    not what the joint carries; on light wrists (and on URDFs with placeholder limits, e.g. 1000 N m
    on finger_edu's 0.005 kg m^2 joints) 20 % of it accelerates the joint at 10^4-10^5 rad/s^2, and
    PD with the arm's gains diverges at the onset as NF does (z1, bravo7_no_ee, finger_edu;
    docs/experiments.md Sec. 6). Capped at the task's own peak, the disturbance is as hard for each
    joint as the paper's is for its joint 2 (0.91 of the peak).
    """
    one_of(scaling, "fig3 disturbance scaling", FIG3_SCALINGS)
    effort = arm.effort_limits
    cap = np.where(np.isfinite(effort) & (effort > 0), 0.2 * effort, FIG3_DISTURBANCE)
    d = np.minimum(FIG3_DISTURBANCE, cap)
    if scaling == "task":
        d = np.minimum(d, FIG3_TASK_FRACTION * task_peak_torque(arm))
    return d


def _largest_inertia_ratio(arm, mass: float) -> float:
    """``max_j M_jj(q_h)`` with ``mass`` at the tool over ``M_jj(q_h)`` without (q_h: the trajectory's home)."""
    q_home = paper_trajectory(arm).offset
    return float(np.max(np.diag(arm.with_payload(mass).mass_matrix(q_home)) / np.diag(arm.mass_matrix(q_home))))


@lru_cache(maxsize=1)
def paper_inertia_ratio() -> float:
    """How much the paper's 4 kg raises the two-link arm's largest joint inertia at home: 1.639 (joint 2)."""
    return _largest_inertia_ratio(Arm.load("two_link"), FIG4_EXTRA_PAYLOAD)


def scenario_payload(arm, scaling: str = "inertia") -> float:
    """Fig. 4's extra payload at the tool (kg): 4 kg on ``two_link``.

    ``scaling="inertia"`` (default): the mass ``p <= 4 kg`` whose largest relative increase of a joint inertia
    at home, ``max_j M_jj(q_h; p) / M_jj(q_h)``, is the paper's (1.64, its joint 2; a point mass adds
    ``p J^T J`` to ``M``, so ``p = 4 (1.64 - 1) / (r_4 - 1)`` with ``r_4`` the ratio 4 kg gives). Why: 4 kg
    multiplies a joint inertia at home by 1.8 on the UR5 but by 6.6 on the UR10's wrist, 25 on kinova's,
    166 on finger_edu's (0.34 kg of arm), where both PD and NF lose track (kinova's joint 6 spins: 3.6 rad
    RMS under PD) and which joint NF still wins is chaotic (docs/experiments.md Sec. 6).
    ``scaling="fixed"``: 4 kg on every arm.
    """
    one_of(scaling, "fig4 payload scaling", FIG4_SCALINGS)
    if scaling == "fixed":
        return FIG4_EXTRA_PAYLOAD
    r4 = _largest_inertia_ratio(arm, FIG4_EXTRA_PAYLOAD)
    target = paper_inertia_ratio()
    if r4 <= target:
        return FIG4_EXTRA_PAYLOAD
    return FIG4_EXTRA_PAYLOAD * (target - 1.0) / (r4 - 1.0)


def paper_scenario(name: str, arm, *, duration: float = 50.0, disturbance_scaling: str = "task",
                   payload_scaling: str = "inertia") -> Scenario:
    """Scenario ``fig2``, ``fig3`` or ``fig4`` on ``arm`` (the nominal arm).

    - ``fig2``: the nominal arm (two_link: m2 = 6.25 kg);
    - ``fig3``: as fig2 plus a constant disturbance torque at every joint from t >= 3 s
      (two_link: 100 N m; other arms: :func:`scenario_disturbance` with ``disturbance_scaling``);
    - ``fig4``: a payload at the tool tip unknown to the controller (two_link: 4 kg, m2 = 10.25 kg; other arms:
      :func:`scenario_payload` with ``payload_scaling``).

    Trajectory and initial state: :func:`paper_trajectory`, :func:`paper_initial_state`.

    Parameters
    ----------
    name : str
        ``fig2``, ``fig3`` or ``fig4``.
    arm : Arm
        The nominal arm.
    duration : float, default 50.0
        Simulated seconds.
    disturbance_scaling : str, default "task"
        How fig3's disturbance is scaled on an arm other than two_link
        (:func:`scenario_disturbance`).
    payload_scaling : str, default "inertia"
        How fig4's payload is scaled on an arm other than two_link (:func:`scenario_payload`).

    Returns
    -------
    Scenario
        The scenario, its plant carrying fig4's payload.

    Raises
    ------
    InvalidInputError
        Unknown scenario name or scaling, or a duration that is not a positive number.
    """
    if name not in SCENARIOS:
        raise InvalidInputError(f"unknown scenario '{name}': use one of {', '.join(SCENARIOS)}")
    duration = number(duration, "duration", minimum=0, strict=True, unit="s")
    one_of(disturbance_scaling, "fig3 disturbance scaling", FIG3_SCALINGS)
    one_of(payload_scaling, "fig4 payload scaling", FIG4_SCALINGS)
    traj = paper_trajectory(arm)
    q0, v0 = paper_initial_state(arm, traj)
    plant, disturbance = arm, None
    if name == "fig2":
        desc = f"nominal arm (payload {arm.payload:g} kg extra)"
    elif name == "fig3":
        disturbance = ConstantDisturbance(scenario_disturbance(arm, disturbance_scaling), FIG3_ONSET)
        desc = (f"constant disturbance {np.round(disturbance.torque, 3).tolist()} N m at the joints "
                f"from t >= {FIG3_ONSET:g} s")
    else:
        mass = scenario_payload(arm, payload_scaling)
        plant = arm.with_payload(mass)
        desc = f"{mass:.4g} kg extra payload at '{arm.tool_frame}', unknown to the controller"
    return Scenario(name=name, plant=plant, trajectory=traj, q0=q0, v0=v0, duration=duration,
                    disturbance=disturbance, description=desc)
