r"""Default gains for any arm: the paper's (36)-(37) on its arm, carried over by inertia elsewhere.

The paper's gains ``r = diag(12, 12)``, ``K = diag(100, 80)`` (Eq. (36)) and learning rates
``c = (222.5, 221.3)`` (Eq. (37)) are numbers for its two-link arm (``M_11 = 35.02``,
``M_22 = 6.26 kg m^2`` at ``q = 0`` for the shipped ``urdf/two_link.urdf``). On a UR5 or Panda
wrist (``M_jj ~ 0.01 kg m^2``) ``K = 80`` makes the velocity loop ``K/M ~ 5000 /s``: RK4 at 1 ms
is unstable (``|\lambda| h > 2.785``) and even PD diverges within a few steps.

**The rule.** Decoupled, joint ``j`` under the PD part ``u = -K (\dot e + r e)`` obeys
``M_jj \ddot e + K_j \dot e + K_j r_j e = 0``, i.e. ``\lambda^2 + a_j \lambda + a_j r_j = 0``
with ``a_j = K_j / M_jj`` (1/s): the loop depends on the arm only through ``a_j`` and ``r_j``.
Every joint of another arm gets the same ``a`` and ``r``:

.. math::

    K_j = \min\Big(\bar a \, \max\big(M_{jj}(q_h),\ m_{min}\big),\ \frac{\rho}{h\,(M^{-1}(q_h))_{jj}}\Big),
    \qquad \bar a = \frac{K^{paper}_2}{M^{paper}_{22}} = \frac{80}{6.26} = 12.78\ /s, \qquad r_j = 12,

- ``q_h`` = ``paper_trajectory(arm).offset``, the home configuration the trajectory (31) swings
  about; ``M_jj(q_h)`` the joint's inertia with the others locked.
- ``\bar a`` is the paper's joint-2 design: poles ``-6.4 \pm 10.7j`` (natural frequency
  ``\sqrt{\bar a r} = 12.4`` rad/s, three times the trajectory's fastest 4 rad/s; damping 0.52).
  It satisfies ``K \ge M r`` (``\bar a \ge r``), under which the NF learning loop
  ``M s^3 + K s^2 + (K r + k_I) s + k_I r`` is stable for *any* learning gain ``k_I``
  (Routh, ``docs/controller.md`` Sec. 4). The paper's joint 1 (``a = 100/35.02 = 2.86 < r``,
  damping 0.24) is the joint on which the paper's rates destabilise the learning; copying it
  to every joint of a UR5 or Panda leaves PD tracking errors of 0.5-1 rad (measured, 30 s).
- ``m_{min} = 10^{-3} \max_k M_{kk}(q_h)``: a floor, so that a (nearly) massless joint still
  gets a gain at most 1000 times below the stiffest joint's (the cap wins over the floor).
- the cap ``K_j (M^{-1})_{jj} h \le \rho = 0.25``: ``K_j (M^{-1})_{jj}`` is the joint's fastest
  velocity-loop rate with the other joints free (``h`` = 1 ms, the simulator's step). On the
  Panda at home joints 1 and 3 are coaxial (``1/(M^{-1})_{11} = 0.037`` against
  ``M_11 = 0.73 kg m^2``) and the cap is what keeps them in check. With it, the coupled PD loop
  linearised along the trajectory has ``\max |\lambda| h`` = 0.11 (UR5) and 0.56 (Panda): a
  factor of 5 or more inside RK4's stability region (real-axis limit 2.785).
- ``r_j = 12`` on every arm: ``r`` is the rate (1/s) of the sliding variable ``s = \dot e + r e``,
  independent of inertia, and the trajectory has the same frequencies on every arm. Its own RK4
  constraint, ``\sqrt{a r} h \ll 2.8`` (complex poles) or ``a h \ll 2.8`` (real poles), holds by
  a factor > 100 for ``a \le 250 /s``: nothing to change.

**The paper's arm.** An arm whose dynamics are those of the paper's two-link arm
(:func:`is_paper_arm`: two joints, ``M(q)`` and ``G(q)`` of :func:`paper_arm_dynamics` at three
configurations, the payload at the tip counted in ``m_2``; however the arm was loaded) gets exactly
the paper's ``K = (100, 80)``, ``r = (12, 12)`` and ``c = (222.5, 221.3)``. This is an override, not
the rule: the rule would give its joint 1 ``K_1 = 12.78 \cdot 35.02 = 447.6``. Every other arm
(another URDF, or a rescaled copy of the two-link) follows the rule, which is proportional to
inertia (``K_j`` to ``M_jj``, the cap to ``1/(M^{-1})_{jj}``) and therefore monotone in it.
``gain_rule(arm, paper_override=False)`` applies the rule on the paper's arm too (the ``nf``
default's gains on every arm).

**The NF default** (:func:`nf_gain_rule`). The same rule with ``\bar a =`` :data:`NF_RATIO` ``= 4 \cdot 12.78
= 51.1 /s`` and ``r_j =`` :data:`NF_SLOPE` ``= 36 /s`` on every arm, the paper's included, its caps taken over
the workspace ``Q`` = ``q_h`` and :data:`WORKSPACE_SAMPLES` configurations uniform (seed 0) in the middle half of
each joint's range (:func:`workspace_configurations`; where a task suite's references swing): per joint
``\rho_{nf}`` = :data:`NF_JOINT_MARGIN` ``= 1``, and on the coupled velocity loop ``M \ddot e = -K \dot e``
``\rho_c`` = :data:`COUPLED_MARGIN` ``= 2`` (RK4's real-axis limit: 2.785):

.. math::

    K_j = \min\big(51.1 \max(M_{jj}(q_h), m_{min}),\ \rho_{nf} / (h \max_{q \in Q} (M^{-1}(q))_{jj})\big),
    \qquad \max_{q \in Q} \lambda_{max}(M^{-1}(q) K) h \le \rho_c \ \text{(else one factor on every } K_j\text{)}.

- ``\bar a = 12.78 /s`` leaves the PD part too slow for the 6/7-DOF arms' train tasks (z1: PD at it tracks
  none of 8); every tuned ``nf`` preset runs ``K`` x3.4-4.0 and ``r`` x1.1-3.7 of that rule
  (``docs/controller.md`` Sec. 14, where the train-split measurements are). ``\bar a = 51.1 \ge r = 36``
  keeps ``K \ge M r`` on the joints no cap binds (the learning loop stable for any rate): poles of
  ``\lambda^2 + \bar a \lambda + \bar a r`` at natural frequency 42.9 rad/s, damping 0.60.
- The caps over ``Q``, not at ``q_h`` alone: a task starts away from home, and on kinova
  ``(M^{-1}(q(0)))_{44}`` is up to 50 times its home value (70 over ``Q``). The margins are those of the tuned
  presets (about 0.95 per joint, 1.9-2.0 coupled at home on the Panda and the xArm7). They bind on the Panda's
  joints 1 and 3, the UR10's 1 and 6, kinova's 1 and 4, the xArm7's 1 and 3; ``\max_Q \lambda_{max}(M^{-1} K) h``
  (:attr:`GainRule.coupled_rate`) is 0.21 (talos_arm) to 1.83 (Panda) on the eight built-in arms, so the
  coupled cap binds on none of them: it is a guard for a user's arm.
- The learning rates are those of the ``\bar a = 12.78`` rule (below) with its caps, whatever ``\bar a``:
  ``c_j`` is the paper's joint-2 rate per unit of ``12.78 M_jj`` (capped at 0.25 per joint at ``q_h``). A
  shipped preset stores ``K`` and ``r``, not the rates, and the rates do not depend on the NF ``\bar a``.
- The Slotine-Li baselines (``slotine-li``, ``slotine-li-composite``, the comparators an NF claim is judged
  against) take this rule's ``K``, ``r`` as their ``K_D``, ``Lambda`` on every arm but the paper's: the same PD
  part as ``nf``. Measured on the train splits (8 tasks, seed 0, 20 s): the default Slotine-Li tracks 100 % of
  the tasks on ur5, panda, ur10 and talos_arm, 88 % on xarm7, 75 % on kinova and z1 with it, against 88, 88,
  100, 12, 38, 38 and 25 % with the paper-ratio rule's (below), which no tuning trial made track z1. The other
  baselines (PD, PD + gravity, the networks) keep the paper's joint-2 ``\bar a``, ``r = 12`` and the caps of
  0.25 at ``q_h`` (:func:`gain_rule`). The adaptation scale (below) is that of the ``\bar a = 12.78`` rule
  whatever ``\bar a``, as the rates. :func:`model_gain_rule` (``nf-identified``) applies the NF ``\bar a``
  and ``r`` with the caps of 0.25 at ``q_h`` (the model's inertia there; the model gives no other ``M(q)``).

**The identified model's inertia.** :func:`model_gain_rule` applies the same rule to the inertia
of an identified T-S model, ``(\sum_i \theta_i(x_h) G_i)^{-1}`` at home, instead of the arm's
``M(q_h)``: the gains of a controller that knows no nominal arm (``nf-identified``).

**The arm's fingerprint.** :func:`arm_fingerprint` records ``M(q)`` and ``G(q)`` at three fixed
configurations inside the joint limits; a tuned preset carries it, and :func:`fingerprint_matches`
tells whether an arm has those dynamics (as :func:`is_paper_arm` does for the paper's arm).

**Learning rates (37).** The learning law adds to joint ``j`` an integral of ``S_e`` with gain
``k_I \approx \eta_j \|Y\|^2``; the loop above depends on the arm through ``K/M`` and ``k_I/M``.
Keeping ``k_I/M`` at the paper's joint-2 value needs ``\eta_j \propto K_j`` (``\propto M_jj``), and
``\|Y\|^2 = \|\theta\|^2 (\|\hat h\|^2 + \|\hat x\|^2 + 1)`` grows with the number of joints (the
regressor stacks every joint's signals; ``\|Y\|_\infty`` in (37) does not). Hence

.. math::

    c_j = \frac{c^{paper}_2}{K^{paper}_2} K_j \, \frac{\Phi^{paper}}{\Phi(arm)}, \qquad
    \Phi = \overline{\|\ddot q_d\|^2 + \|q_d\|^2 + \|\dot q_d\|^2 + 1}

with ``\Phi`` the mean over one 2 pi s period of the desired trajectory (``\|Y\|^2 / \|\theta\|^2``
along ``\hat x = x_d``): UR5 ``\Phi^{paper}/\Phi = 0.34``, Panda 0.43. ``rate_scale`` multiplies
these as it multiplies the paper's. This is the conservative choice: with ``K \ge M r`` the
learning loop tolerates any rate, but where a capped joint has ``K < M r`` along the path (the
Panda's joints 1 and 3) larger rates can diverge (``docs/experiments.md``,
``experiments/ablation_ndof_rates.py``, compares the unscaled rates).

**Adaptation gains of the baselines.** The same argument applies to the RBF network's ``Γ``
(``-K s`` plus an integral ``Γ \|\phi\psi\|^2 \int s``) and to Slotine-Li's ``Γ`` (``Γ Y_s Y_s^T``):
stable ``Γ`` scales with the inertia, and both take one scalar, so the lightest joint decides:
:attr:`GainRule.adaptation_scale` ``= \min_j K_j / K^{paper}_2`` (UR5 2.7e-3, Panda 1.1e-3; 1 for
the paper's arm) multiplies their defaults (``Γ = 100``, ``0.1``); unscaled, they diverge on the
Panda's and the UR5's light wrists (``docs/experiments.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from nf_pin.arm import Arm
from nf_pin.controllers.nf_adaptive import PAPER_RATES
from nf_pin.controllers.pd import PAPER_K, PAPER_R
from nf_pin.controllers.trajectory import paper_trajectory

__all__ = ["GainRule", "default_gains", "default_learning_rates", "gain_rule", "model_gain_rule", "is_paper_arm",
           "paper_arm_dynamics", "arm_fingerprint", "fingerprint_matches", "PAPER_ARM", "FINGERPRINT_FRACTIONS",
           "FINGERPRINT_RTOL",
           "RATIO", "RK4_MARGIN", "INERTIA_FLOOR", "DEFAULT_DT", "NF_STIFFNESS", "NF_RATIO", "NF_SLOPE",
           "COUPLED_MARGIN", "NF_JOINT_MARGIN", "WORKSPACE_SAMPLES", "nf_gain_rule", "coupled_rate",
           "workspace_configurations"]

#: ``a = K / M`` of the paper's joint 2 (1/s), given to every joint of another arm.
RATIO = 80.0 / 6.26
#: ``K_j (M^{-1})_{jj} h <= RK4_MARGIN``.
RK4_MARGIN = 0.25
#: RK4 step the cap is computed for (the simulator's default, s).
DEFAULT_DT = 1e-3
#: ``m_min = INERTIA_FLOOR * max_k M_kk(q_home)``.
INERTIA_FLOOR = 1e-3
#: The NF default's ``a`` as a multiple of :data:`RATIO` (the tuned presets' ``K`` factor on the train splits).
NF_STIFFNESS = 4.0
#: ``a = K / M`` of the NF default (1/s): ``4 * 80 / 6.26 = 51.1``.
NF_RATIO = NF_STIFFNESS * RATIO
#: ``r`` of the NF default (1/s): three times the paper's 12, below ``NF_RATIO`` (``K >= M r``).
NF_SLOPE = 36.0
#: The NF default's per-joint cap ``K_j (M^{-1}(q))_{jj} h <= NF_JOINT_MARGIN`` over the workspace.
NF_JOINT_MARGIN = 1.0
#: The NF default's ``\lambda_{max}(M^{-1}(q) K) h <= COUPLED_MARGIN`` over the workspace (the coupled velocity
#: loop; RK4's real-axis limit 2.785).
COUPLED_MARGIN = 2.0
#: Configurations the NF rule's caps are taken over besides ``q_h``: uniform (seed 0) in the middle half of each
#: joint's range, where a suite's references swing (``nf_pin.tasks.suite``).
WORKSPACE_SAMPLES = 64


@dataclass(frozen=True)
class GainRule:
    """The default gains of one arm and the quantities behind them ((n,) arrays unless said).

    Attributes
    ----------
    K, r : the PD part's gains (``u_p = -K (\\dot e + r e)``).
    rates : the learning-rate constants ``c_j`` of Eq. (37).
    adaptation_scale : float
        Multiplier of the RBF network's and Slotine-Li's default adaptation gains.
    inertia : ``M_jj(q_home)``.
    free_inertia : ``1 / (M^{-1}(q_home))_jj``.
    cap : the RK4 cap on ``K_j``.
    bound : per joint ``"floor"``, ``"cap"``, ``"paper"`` (the paper's arm) or ``""`` (the rule).
    trajectory_factor : float
        ``Phi^paper / Phi(arm)``.
    q_home : the configuration the inertias are taken at.
    paper_arm : bool
        True for an arm with the paper's two-link dynamics (:func:`is_paper_arm`: the paper's gains).
    ratio : float
        The ``a = K_j / M_jj`` the rule asked (1/s) before the floor and the caps.
    coupled_rate : float
        ``\\lambda_{max}(M^{-1}(q_h) K) h`` of the gains (the coupled velocity loop's fastest rate times the step).
    """

    K: np.ndarray
    r: np.ndarray
    rates: np.ndarray
    adaptation_scale: float
    inertia: np.ndarray
    free_inertia: np.ndarray
    cap: np.ndarray
    bound: tuple
    trajectory_factor: float
    q_home: np.ndarray
    paper_arm: bool
    ratio: float = RATIO
    coupled_rate: float = 0.0

    def to_dict(self) -> dict:
        """JSON-ready dict of every field.

        Returns
        -------
        dict
            Each field by name, arrays as lists.
        """
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}


def _trajectory_power(trajectory) -> float:
    """``Phi``: mean of ``|q_d''|^2 + |q_d|^2 + |q_d'|^2 + 1`` over one 2 pi s period."""
    t = np.linspace(0.0, 2 * np.pi, 400, endpoint=False)
    q, v, a = trajectory.evaluate(t)
    return float(np.mean(np.sum(a * a, 1) + np.sum(q * q, 1) + np.sum(v * v, 1) + 1.0))


@lru_cache(maxsize=1)
def _paper_power() -> float:
    return _trajectory_power(paper_trajectory(Arm.load("two_link")))


#: The paper's two-link arm as nf-pin fixes it (urdf/two_link.urdf): link lengths (m), the point masses
#: at the end of each link (kg), their centroidal inertia about the joint axes (kg m^2), gravity (m/s^2).
PAPER_ARM = {"l1": 1.0, "l2": 1.0, "m1": 10.0, "m2": 6.25, "I1": 0.01, "I2": 0.01, "g": 9.81}
#: Configurations (rad) at which an arm's M(q) and G(q) are compared with the paper arm's.
_PROBES = ((0.0, 0.0), (0.7, -1.1), (-2.3, 2.9))
#: Relative tolerance of that comparison (the URDF's numbers are exact decimals: only rounding differs).
_PROBE_RTOL = 1e-9


def paper_arm_dynamics(q, payload: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    r"""``(M(q), G(q))`` of the paper's two-link arm (:data:`PAPER_ARM`, ``m_2`` plus ``payload`` at the tip).

    Point masses at the link ends plus a centroidal inertia ``I_k`` about the (parallel) joint axes:
    ``M_{11} = I_1 + I_2 + m_1 l_1^2 + m_2 (l_1^2 + l_2^2 + 2 l_1 l_2 \cos q_2)``,
    ``M_{12} = I_2 + m_2 (l_2^2 + l_1 l_2 \cos q_2)``, ``M_{22} = I_2 + m_2 l_2^2``;
    ``G = ((m_1 + m_2) g l_1 \cos q_1 + m_2 g l_2 \cos(q_1 + q_2),\ m_2 g l_2 \cos(q_1 + q_2))``.
    """
    p = PAPER_ARM
    l1, l2, m1, m2, g = p["l1"], p["l2"], p["m1"], p["m2"] + float(payload), p["g"]
    q1, q2 = float(q[0]), float(q[1])
    c2 = np.cos(q2)
    m12 = p["I2"] + m2 * (l2 ** 2 + l1 * l2 * c2)
    M = np.array([[p["I1"] + p["I2"] + m1 * l1 ** 2 + m2 * (l1 ** 2 + l2 ** 2 + 2 * l1 * l2 * c2), m12],
                  [m12, p["I2"] + m2 * l2 ** 2]])
    G = np.array([(m1 + m2) * g * l1 * np.cos(q1) + m2 * g * l2 * np.cos(q1 + q2), m2 * g * l2 * np.cos(q1 + q2)])
    return M, G


def is_paper_arm(arm) -> bool:
    """True when ``arm``'s dynamics are the paper's two-link arm's: the paper's gains apply.

    Decided from the physics alone: two joints, and ``M(q)``, ``G(q)`` (Pinocchio's CRBA and
    gravity) equal to :func:`paper_arm_dynamics` with ``m_2`` plus the arm's payload at three
    configurations (relative tolerance 1e-9). ``Arm.load("two_link")``, a copy of its URDF loaded
    by path and either with a payload agree; a rescaled or edited copy does not. Friction (not
    part of the model the gains are designed for) is not looked at.
    """
    if getattr(arm, "n", None) != 2:
        return False
    payload = float(getattr(arm, "payload", 0.0) or 0.0)
    for q in _PROBES:
        qa = np.array(q, dtype=float)
        M, G = paper_arm_dynamics(qa, payload)
        if not (np.allclose(arm.mass_matrix(qa), M, rtol=_PROBE_RTOL, atol=1e-9 * float(np.max(np.abs(M))))
                and np.allclose(arm.gravity(qa), G, rtol=_PROBE_RTOL, atol=1e-9 * float(np.max(np.abs(G))))):
            return False
    return True


def workspace_configurations(arm, samples: int = WORKSPACE_SAMPLES) -> np.ndarray:
    """``(samples, n)`` configurations uniform (seed 0) in the middle half of each joint's range."""
    lo, hi = (np.asarray(x, dtype=float) for x in arm.position_limits)
    span = hi - lo
    u = np.random.default_rng(0).uniform(size=(int(samples), int(arm.n)))
    return lo + span / 4 + u * span / 2


def gain_rule(arm, *, dt: float = DEFAULT_DT, paper_override: bool = True, ratio: float = RATIO,
              slope: float = float(PAPER_R[0]), workspace: bool = False) -> GainRule:
    """The default gains of ``arm`` with the quantities behind them (module docstring).

    Parameters
    ----------
    arm : Arm
        The *nominal* arm (what the controller may know).
    dt : float
        RK4 step the cap is computed for (1 ms).
    paper_override : bool
        True: an arm with the paper arm's dynamics (:func:`is_paper_arm`) gets the paper's gains
        (36)-(37); False: every arm, the paper's included, follows the rule.
    ratio, slope : float
        The rule's ``a = K_j / M_jj`` and ``r_j`` (1/s): the paper's joint 2 (:data:`RATIO`, 12) for the
        baselines, :data:`NF_RATIO`, :data:`NF_SLOPE` for the NF default (:func:`nf_gain_rule`). The
        learning rates are the paper's joint-2 rates per unit of the ``a =`` :data:`RATIO` stiffness
        whatever ``ratio`` is.
    workspace : bool
        True (the NF default): the caps on ``K`` are :data:`NF_JOINT_MARGIN` per joint and
        :data:`COUPLED_MARGIN` on the coupled loop, at ``q_h`` and at :func:`workspace_configurations`;
        False: :data:`RK4_MARGIN` per joint at ``q_h``, no coupled cap. The rates keep the latter.

    Returns
    -------
    GainRule
        The gains ``K``, ``r``, the adaptation rates and the quantities they come from.
    """
    traj = paper_trajectory(arm)
    q_home = np.asarray(traj.offset, dtype=float)
    M = arm.mass_matrix(q_home)
    if paper_override and is_paper_arm(arm):
        n = arm.n
        free = 1.0 / np.diag(np.linalg.inv(M))
        K = np.array(PAPER_K, dtype=float)
        return GainRule(K=K, r=np.array(PAPER_R, dtype=float),
                        rates=np.array(PAPER_RATES, dtype=float), adaptation_scale=1.0, inertia=np.diag(M).copy(),
                        free_inertia=free, cap=RK4_MARGIN * free / float(dt), bound=("paper",) * n,
                        trajectory_factor=1.0, q_home=q_home, paper_arm=True, ratio=RATIO,
                        coupled_rate=coupled_rate(M, K, dt))
    if not workspace:
        return _rule_from_inertia(M, traj, q_home, dt, paper_arm=is_paper_arm(arm), ratio=ratio, slope=slope)
    extra = np.array([arm.mass_matrix(q) for q in workspace_configurations(arm)])
    return _rule_from_inertia(M, traj, q_home, dt, paper_arm=is_paper_arm(arm), ratio=ratio, slope=slope,
                              workspace=extra, margin=NF_JOINT_MARGIN, coupled=COUPLED_MARGIN)


def nf_gain_rule(arm, *, dt: float = DEFAULT_DT) -> GainRule:
    """The NF default's gains on ``arm``: the rule with ``a =`` :data:`NF_RATIO`, ``r =`` :data:`NF_SLOPE` on every
    arm, the paper's included (module docstring, "The NF default")."""
    return gain_rule(arm, dt=dt, paper_override=False, ratio=NF_RATIO, slope=NF_SLOPE, workspace=True)


def coupled_rate(M: np.ndarray, K: np.ndarray, dt: float = DEFAULT_DT) -> float:
    r"""``\lambda_{max}(M^{-1} K) h``: the coupled velocity loop's fastest rate (``M \ddot e = -K \dot e``), times
    the step ``h``."""
    return float(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(M, np.diag(np.asarray(K, dtype=float))))))) * float(dt)


def _capped(K: np.ndarray, inertia: np.ndarray, cap: np.ndarray, m_min: float) -> tuple[np.ndarray, tuple]:
    n = K.shape[0]
    bound = tuple("cap" if K[j] > cap[j] else ("floor" if inertia[j] < m_min else "") for j in range(n))
    return np.minimum(K, cap), bound


def _rule_from_inertia(M: np.ndarray, traj, q_home: np.ndarray, dt: float, *, paper_arm: bool = False,
                       ratio: float = RATIO, slope: float = float(PAPER_R[0]),
                       workspace: np.ndarray | None = None, margin: float = RK4_MARGIN,
                       coupled: float | None = None) -> GainRule:
    """The rule (module docstring) for the inertia matrix ``M`` at ``q_home`` and the trajectory ``traj``;
    ``workspace`` (``(m, n, n)`` inertia matrices, or None) adds configurations the caps on ``K`` hold at,
    ``margin`` is the per-joint cap's, ``coupled`` the coupled loop's (None: no coupled cap)."""
    n = M.shape[0]
    inertia = np.diag(M).copy()
    free = 1.0 / np.diag(np.linalg.inv(M))
    home_cap = float(margin) * free / float(dt)
    Ms = np.concatenate([M[None], workspace]) if workspace is not None else M[None]
    cap = home_cap if workspace is None else np.minimum(home_cap, float(margin) / (
        float(dt) * np.max(np.diagonal(np.linalg.inv(workspace), axis1=1, axis2=2), axis=0)))
    r = np.full(n, float(slope))
    m_min = INERTIA_FLOOR * float(np.max(inertia))
    K, bound = _capped(float(ratio) * np.maximum(inertia, m_min), inertia, cap, m_min)
    rate = max(coupled_rate(Mq, K, dt) for Mq in Ms)
    if coupled is not None and rate > coupled:  # the coupled loop: one factor on every joint keeps their ratios
        K = K * (float(coupled) / rate)
        bound = tuple(b or "coupled" for b in bound)
        rate = max(coupled_rate(Mq, K, dt) for Mq in Ms)
    K_learn, _ = _capped(RATIO * np.maximum(inertia, m_min), inertia, RK4_MARGIN * free / float(dt), m_min)
    factor = _paper_power() / _trajectory_power(traj)
    rates = (PAPER_RATES[1] / PAPER_K[1]) * K_learn * factor
    return GainRule(K=K, r=r, rates=rates, adaptation_scale=float(np.min(K_learn) / PAPER_K[1]), inertia=inertia,
                    free_inertia=free, cap=cap, bound=bound, trajectory_factor=float(factor), q_home=q_home,
                    paper_arm=paper_arm, ratio=float(ratio), coupled_rate=rate)


def model_gain_rule(model, arm, *, dt: float = DEFAULT_DT, ratio: float = NF_RATIO,
                    slope: float = NF_SLOPE) -> GainRule:
    r"""The rule of :func:`gain_rule` with the identified T-S model's inertia instead of the arm's ``M(q)``.

    The model's lower block predicts ``\ddot q = \sum_i \theta_i (\bar A_i x + \bar B_i u + \bar b_i)``
    (Eq. (7)): at rest at ``q_h`` the torque-to-acceleration map is ``\sum_i \theta_i(x_h) G_i`` with
    ``G_i = \bar B_i`` (Eq. (16)), the model's ``M^{-1}(q_h)``. Its inverse (symmetrised) is the model's
    ``M(q_h)``: ``M_jj`` and ``1 / (M^{-1})_{jj}`` enter the rule exactly as the arm's do. ``arm`` gives
    only what is not its dynamics: the number of joints and the joint limits the trajectory (31)
    swings inside (``q_h``, the trajectory's share of ``\|Y\|^2``); ``M(q)`` is not read.

    A model whose map is not positive definite at ``q_h`` (a poor identification) has its
    eigenvalues floored at ``10^{-6}`` of the largest, so that the gains stay finite and positive.
    """
    traj = paper_trajectory(arm)
    q_home = np.asarray(traj.offset, dtype=float)
    x_h = np.concatenate([q_home, np.zeros_like(q_home)])
    theta = np.asarray(model.firing(model.premise_of(x_h)), dtype=float).reshape(-1)
    inv_m = np.einsum("i,ijk->jk", theta, np.asarray(model.G, dtype=float))
    inv_m = 0.5 * (inv_m + inv_m.T)
    w, v = np.linalg.eigh(inv_m)
    w = np.maximum(w, 1e-6 * float(np.max(np.abs(w))))
    return _rule_from_inertia((v / w) @ v.T, traj, q_home, dt, ratio=ratio, slope=slope)


#: Where :func:`arm_fingerprint` samples ``M(q)`` and ``G(q)``: each joint at these fractions of its range.
FINGERPRINT_FRACTIONS = ((0.5, 0.3, 0.7), (0.35, 0.6, 0.45), (0.8, 0.45, 0.25))
#: Relative tolerance of :func:`fingerprint_matches` (of each quantity's largest entry).
FINGERPRINT_RTOL = 1e-6


def _fingerprint_probes(arm) -> np.ndarray:
    lo, hi = arm.position_limits
    n = int(arm.n)
    return np.array([[lo[j] + fr[j % 3] * (hi[j] - lo[j]) for j in range(n)] for fr in FINGERPRINT_FRACTIONS])


def arm_fingerprint(arm) -> dict:
    """The arm's physics at three fixed configurations: ``{"joints", "probes", "mass_matrix", "gravity"}``.

    ``probes`` are three configurations inside the joint limits (joint ``j`` at
    :data:`FINGERPRINT_FRACTIONS` of its range); ``mass_matrix`` and ``gravity`` are Pinocchio's
    ``M(q)`` and ``G(q)`` there (the payload counted). Two arms with the same dynamics have the same
    fingerprint however they were loaded (by name, from a copy of the URDF); a changed mass changes it.
    A tuned preset records its arm's fingerprint (``[arm]``); :func:`fingerprint_matches` compares.
    """
    probes = _fingerprint_probes(arm)
    return {"joints": int(arm.n), "probes": probes.tolist(),
            "mass_matrix": [np.asarray(arm.mass_matrix(q), dtype=float).tolist() for q in probes],
            "gravity": [np.asarray(arm.gravity(q), dtype=float).tolist() for q in probes]}


def fingerprint_matches(arm, fingerprint, rtol: float = FINGERPRINT_RTOL) -> bool:
    """True when ``arm``'s ``M(q)`` and ``G(q)`` at the fingerprint's probes equal its recorded ones.

    Each quantity is compared entry by entry to ``rtol`` times its largest entry (a URDF's decimals
    read back bit-exact; a mass changed by 1e-6 of itself or more does not match). A fingerprint of
    another joint count, or malformed, does not match.
    """
    try:
        if int(fingerprint["joints"]) != int(arm.n):
            return False
        probes = np.asarray(fingerprint["probes"], dtype=float)
        Ms = np.asarray(fingerprint["mass_matrix"], dtype=float)
        Gs = np.asarray(fingerprint["gravity"], dtype=float)
    except (KeyError, TypeError, ValueError):
        return False
    n = int(arm.n)
    if probes.ndim != 2 or probes.shape[1] != n or Ms.shape != (len(probes), n, n) or Gs.shape != (len(probes), n):
        return False
    M = np.array([arm.mass_matrix(q) for q in probes], dtype=float)
    G = np.array([arm.gravity(q) for q in probes], dtype=float)
    tol_m = rtol * max(float(np.max(np.abs(Ms))), 1e-300)
    tol_g = rtol * max(float(np.max(np.abs(Gs))), 1e-12)
    return bool(np.all(np.abs(M - Ms) <= tol_m) and np.all(np.abs(G - Gs) <= tol_g))


def default_gains(arm) -> tuple[np.ndarray, np.ndarray]:
    """``(K, r)`` of the PD part for ``arm``: the paper's (100, 80), (12, 12) on ``two_link``,
    ``K_j = 12.78 M_jj(q_home)`` (capped for RK4) and ``r = 12`` on any other arm (module
    docstring; :func:`gain_rule` for the quantities behind them)."""
    rule = gain_rule(arm)
    return rule.K, rule.r


def default_learning_rates(arm) -> np.ndarray:
    """The ``c_j`` of Eq. (37) for ``arm``: (222.5, 221.3) on ``two_link``, proportional to
    ``K_j`` and to the trajectory's share of ``\\|Y\\|^2`` on any other arm (module docstring)."""
    return gain_rule(arm).rates
