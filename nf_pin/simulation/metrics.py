"""The one metrics function: tracking and torque figures of a run."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from nf_pin.arm.urdf import continuous_joints

__all__ = ["Metrics", "WINDOWED", "status_text", "tracking_metrics", "window_label", "saturation", "joint_limits",
           "velocity_check",
           "position_check", "limit_notes", "limits_broken", "TRANSIENT",
           "effort_check", "tracking_status", "STATUSES", "TRACKING_FRACTION"]


#: The per-joint figures over a window, withheld (None) in a diverged run's :meth:`Metrics.to_dict`.
WINDOWED = ("rms_first10", "max_first10", "rms_last10", "max_last10", "tau_peak_after1", "tau_rms_last10",
            "tau_max_last10")


@dataclass
class Metrics:
    """Per-joint figures of a run (lists, one value per joint).

    ``*_first10`` cover t < 10 s, ``*_last10`` cover t >= T - 10 s (the windows of the paper's
    panels (a) and (b)); for runs shorter than 10 s both windows are the whole run. A run that
    breaks a limit is not one the real arm can execute (:func:`limit_notes`).

    Attributes
    ----------
    scenario, controller, arm : str
        Names of the run's scenario, controller and arm.
    duration : float
        The run's length (s).
    steps : int
        RK4 steps taken.
    wall_s : float
        Wall-clock seconds of the integration.
    diverged : bool
        True when the simulator stopped the run.
    neurons : int or None
        Neurons of a neural controller, None for the others.
    rms_first10, max_first10, rms_last10, max_last10 : list of float
        RMS and max of ``|q_j - q_d,j|`` per joint over the first and the last window (rad or m).
    tau_rms, tau_max : list of float
        RMS and max of ``|u_j|`` per joint over the whole run (N m or N); the max is the t = 0
        spike of the initial error, the same in every scenario.
    weights_norm_end : float or None
        The controller's ``weights_norm`` where the run ended (:attr:`SimulationResult.final_internals`), None when
        it records none.
    message : str
        Why the run stopped early (empty when it completed).
    effort_ratio : list or None
        Per joint, ``max |tau_j| / effort_limit_j`` (the URDF's ``<limit effort>``; None for a
        joint without a positive finite limit, and when the limits are unknown).
    effort_limit_exceeded : dict or None
        None when every ratio is at most 1, else ``{"joints": [1-based joint numbers above their
        limit], "max_ratio": the largest ratio}``: the run asked for torques the real arm cannot
        apply.
    status, status_reason : str
        The verdict of :func:`tracking_status` (one of :data:`STATUSES`) and why.
    tracking_ratio : float or None
        ``max_j RMS_j / A_j`` of :func:`tracking_status` (None for a diverged run).
    window : float
        The length (s) of the windows actually used, ``min(10, T)``: a 5 s run's "last 10 s" is
        its last 5 s, and tables label it so (:func:`window_label`).
    tau_peak_after1 : list or None
        Per-joint max ``|u|`` over t >= 1 s.
    tau_rms_last10, tau_max_last10 : list or None
        RMS and max of ``|u_j|`` over the last window.
    t_diverged : float or None
        When a diverged run stopped (its last sample, s), else None.
    torque_limit : list or None
        The actuator limits the run was saturated at (per joint; None: no saturation).
    saturated_fraction : float or None
        The fraction of the recorded samples at which some joint's applied torque sat on its limit.
    saturated_fraction_joints : list or None
        The same fraction per joint.
    velocity_ratio : list or None
        Per joint, ``max |q'_j| / velocity_limit_j`` (the URDF's ``<limit velocity>``; None
        without a positive finite limit).
    velocity_limit_exceeded : dict or None
        As ``effort_limit_exceeded``, for the velocities.
    position_excess : list or None
        Per joint, how far (rad or m) ``q_j`` went beyond its URDF range (0 inside it; None for a
        joint without one, such as a continuous joint).
    position_limit_exceeded : dict or None
        None, or ``{"joints": [...], "max_excess": ...}``.
    dt : float or None
        The RK4 step the run was integrated at (s).
    refinement : str
        Empty, or why the run was integrated at a smaller step than asked
        (:attr:`~nf_pin.simulation.SimulationResult.refinement`: RK4 diverged at the asked one).
    """

    scenario: str
    controller: str
    arm: str
    duration: float
    steps: int
    wall_s: float
    diverged: bool
    neurons: int | None
    rms_first10: list
    max_first10: list
    rms_last10: list
    max_last10: list
    tau_rms: list
    tau_max: list
    weights_norm_end: float | None
    message: str = ""
    effort_ratio: list | None = None
    effort_limit_exceeded: dict | None = None
    status: str = "tracking"
    status_reason: str = ""
    tracking_ratio: float | None = None
    window: float = 10.0
    tau_peak_after1: list | None = None
    tau_rms_last10: list | None = None
    tau_max_last10: list | None = None
    t_diverged: float | None = None
    torque_limit: list | None = None
    saturated_fraction: float | None = None
    saturated_fraction_joints: list | None = None
    velocity_ratio: list | None = None
    velocity_limit_exceeded: dict | None = None
    position_excess: list | None = None
    position_limit_exceeded: dict | None = None
    dt: float | None = None
    refinement: str = ""

    def to_dict(self) -> dict:
        """The fields as a dict; a diverged run's windowed figures (:data:`WINDOWED`) are None.

        The numbers of a stopped run are not errors of the method (its ``t_diverged`` and
        whole-run torques stay).

        Returns
        -------
        dict
            Every field by name.
        """
        d = asdict(self)
        if self.diverged:
            d.update({k: None for k in WINDOWED})
        return d

    def __repr__(self) -> str:
        if self.diverged:
            at = f" at t = {self.t_diverged:.4g} s" if self.t_diverged is not None else ""
            return f"Metrics({self.controller} on {self.arm}/{self.scenario}, {self.duration:g} s: diverged{at})"
        last = ", ".join(f"{v:.3g}" for v in self.rms_last10)
        return (f"Metrics({self.controller} on {self.arm}/{self.scenario}, {self.duration:g} s: {self.status}; "
                f"RMS |e| last window ({last}) rad)")

    def summary(self) -> str:
        """A few readable lines: the verdict and its reason, the error windows, the torques.

        Returns
        -------
        str
            The one-line repr, then the verdict's reason, the errors, the torques and the limit notes.
        """
        def nums(values) -> str:
            return " ".join(f"{v:.4g}" for v in values)

        lines = [repr(self)]
        if self.status_reason:
            lines.append(f"  {self.status}: {self.status_reason}")
        if not self.diverged:  # a stopped run's windows are no errors of the method
            lines.append(f"  RMS |e| first / last window: ({nums(self.rms_first10)}) / ({nums(self.rms_last10)}) rad")
        lines.append(f"  RMS / max |torque|: ({nums(self.tau_rms)}) / ({nums(self.tau_max)}) N m")
        lines += [f"  {note}" for note in limit_notes(self.to_dict())]
        if self.refinement:
            lines.append(f"  note: {self.refinement}")
        return "\n".join(lines)


#: The verdicts of :func:`tracking_status` (``Metrics.status``).
STATUSES = ("tracking", "failed to track", "diverged", "not judged")
#: Runs shorter than this (s) are "not judged": measured at 1 s on two_link, PD, nf and the dynamic
#: NN are still closing the initial error (ratios 0.77-1.7), at 2 s every controller is below 0.64.
MIN_JUDGED_DURATION = 2.0
#: A run fails to track when some joint's RMS error over the judged window exceeds this fraction of
#: its reference's amplitude (see :func:`tracking_status` for the measurements behind 0.75).
TRACKING_FRACTION = 0.75


def tracking_status(t, error, q_desired, *, diverged: bool = False, message: str = "",
                    window: float = 10.0) -> tuple[str, str, float | None]:
    """``(status, reason, tracking_ratio)``: did the run track its reference?

    - ``"diverged"``: the simulator stopped the run (bounds left or non-finite state).
    - ``"failed to track"``: bounded, but over the judged window (the last ``window`` seconds,
      at most the second half of the run) some joint's RMS error exceeds
      :data:`TRACKING_FRACTION` (0.75) of that joint's amplitude ``A_j``, the RMS of
      ``q_d,j - mean(q_d,j)`` over the run: the arm misses its path by the better part of the
      path's own size, little better than standing still at its centre. ``A_j`` is floored at
      a tenth of the largest joint's amplitude (a joint whose reference barely moves is judged
      on the arm's scale); for a constant reference (a regulation task) ``A_j`` is the largest
      initial error ``max_k |e_k(0)|`` (floor 1e-3): the run fails unless it closes a quarter of it.
    - ``"not judged"``: a run shorter than :data:`MIN_JUDGED_DURATION` (2 s), still closing its
      initial error (at 1 s, PD on fig2 is at ratio 1.08 though it tracks at 50 s).
    - ``"tracking"``: otherwise.

    ``tracking_ratio`` is ``max_j RMS_j / A_j`` (None for a diverged run); it fails above 0.75.
    The threshold lies between the good and the bad runs, measured at 50 s on two_link, scenarios
    fig2 / fig3 / fig4: nf 0.0003 / 0.002 / 0.017, PD 0.37 / 0.25 / 0.58 (the worst good run),
    PD + gravity 0.24 / 0.27 / 0.50, computed torque 0 / 0.44 / 0, Slotine-Li 0.009 / 0.094 /
    0.013, RBF-NN 0.012 / 0.007 / 0.016, dynamic NN 0.23 / 0.13 / 0.31: all tracking; nf with
    the literal fit 0.007 / 0.029 / 0.69, tracking. Bad runs: nf-paper as written (its most
    literal reading, docs/readings.md) 1.36 on fig2 and 4.83 on fig4 (failed to track), diverged
    at 36.8 s on fig3. Other arms, 10 s: PD, PD + gravity, Slotine-Li, computed torque track on ur5 fig2 / fig4 (at most
    0.50) and panda fig2; on panda fig4 (a 4 kg payload, above the Panda's 3 kg) PD and PD +
    gravity miss joint 6 by more than its motion (1.13, 1.09: failed to track), Slotine-Li 0.42.
    """
    if diverged:
        return "diverged", message or "the run left the simulator's bounds", None
    t = np.asarray(t, dtype=float)
    e = np.asarray(error, dtype=float)
    qd = np.asarray(q_desired, dtype=float)
    t_end = float(t[-1]) if len(t) else 0.0
    if t_end < MIN_JUDGED_DURATION:
        return ("not judged", f"a {t_end:.3g} s run is too short to judge tracking (it takes {MIN_JUDGED_DURATION:g} s "
                "or more: the initial error has not settled)", None)
    judged = t >= t_end - min(window, t_end / 2)
    rms = np.sqrt(np.mean(e[judged] ** 2, axis=0))
    amp = np.sqrt(np.mean((qd - qd.mean(axis=0)) ** 2, axis=0))
    if amp.max() > 1e-9:
        scale = np.maximum(amp, 0.1 * amp.max())
        what = "its reference's amplitude"
    else:
        scale = np.full(amp.shape, max(float(np.max(np.abs(e[0]))), 1e-3))
        what = "the initial error (constant reference)"
    ratios = rms / scale
    worst = int(np.argmax(ratios))
    ratio = float(ratios[worst])
    if not np.isfinite(ratio) or ratio > TRACKING_FRACTION:
        span = t_end - max(t_end - min(window, t_end / 2), float(t[0]))
        return ("failed to track",
                f"joint {worst + 1}'s RMS error over the last {span:.3g} s is {rms[worst]:.3g}, {ratio:.3g} x {what} "
                f"{scale[worst]:.3g} (tracking needs <= {TRACKING_FRACTION:g} x)", ratio)
    return "tracking", "", ratio


def _rms(x: np.ndarray) -> list:
    return np.sqrt(np.mean(x ** 2, axis=0)).tolist() if len(x) else [float("nan")] * x.shape[1]


def _max(x: np.ndarray) -> list:
    return np.max(np.abs(x), axis=0).tolist() if len(x) else [float("nan")] * x.shape[1]


def effort_check(tau_max, effort_limits) -> tuple[list | None, dict | None]:
    """``(effort_ratio, effort_limit_exceeded)`` of :class:`Metrics` from the per-joint max |torque|."""
    if effort_limits is None:
        return None, None
    limits = np.asarray(effort_limits, dtype=float).ravel()
    tau_max = np.asarray(tau_max, dtype=float).ravel()
    if limits.shape != tau_max.shape:
        return None, None
    known = np.isfinite(limits) & (limits > 0)
    ratio = np.full(tau_max.shape, np.nan)
    ratio[known] = tau_max[known] / limits[known]
    over = known & (ratio > 1.0)  # a nan torque (diverged run) is not counted as over
    ratios = [float(r) if k else None for r, k in zip(ratio, known)]
    if not over.any():
        return ratios, None
    return ratios, {"joints": [int(j) + 1 for j in np.flatnonzero(over)], "max_ratio": float(np.max(ratio[over]))}


def joint_limits(arm) -> dict:
    """The limits of ``arm`` the metrics check, as keyword arguments of :func:`tracking_metrics`:
    ``effort_limits``, ``velocity_limits`` (the URDF's, per joint) and ``position_limits``
    (``(lower, upper)``, NaN for a joint without a range: a continuous joint, or none given)."""
    model = arm.model
    lo = np.array(model.lowerPositionLimit, dtype=float)
    hi = np.array(model.upperPositionLimit, dtype=float)
    free = ~np.isfinite(lo) | ~np.isfinite(hi) | (hi <= lo) | (np.abs(lo) > 1e6) | (np.abs(hi) > 1e6)
    continuous = continuous_joints(getattr(arm, "source", None))
    free |= np.array([name in continuous for name in arm.joint_names], dtype=bool)
    lo[free], hi[free] = np.nan, np.nan
    return {"effort_limits": np.asarray(arm.effort_limits, dtype=float),
            "velocity_limits": np.asarray(arm.velocity_limits, dtype=float), "position_limits": (lo, hi)}


#: Limit excess before this time (s) is the initial transient: the feedback closing the initial
#: error of Eq. (32), as the t = 0 torque spike (``tau_peak_after1``). It is reported; only an
#: excess at or after it breaks the run's verdict (:func:`limits_broken`).
TRANSIENT = 1.0


def _last_over(t, over) -> float | None:
    rows = np.flatnonzero(np.asarray(over).any(axis=1))
    return float(np.asarray(t, dtype=float)[rows[-1]]) if rows.size and t is not None else None


def velocity_check(v, velocity_limits, t=None) -> tuple[list | None, dict | None]:
    """``(velocity_ratio, velocity_limit_exceeded)`` of :class:`Metrics` from the joint velocities ``v`` (T, n)
    at times ``t``: ``{"joints", "max_ratio", "until"}``, ``until`` the last time a joint was above its limit."""
    v = np.asarray(v, dtype=float)
    if velocity_limits is None or v.ndim != 2 or not len(v):
        return None, None
    lim = np.asarray(velocity_limits, dtype=float).ravel()
    if lim.shape != (v.shape[1],):
        return None, None
    with np.errstate(invalid="ignore"):
        peak = np.nanmax(np.where(np.isfinite(v), np.abs(v), np.nan), axis=0, initial=0.0)
    ratios, exceeded = effort_check(peak, lim)
    if exceeded is not None:
        known = np.isfinite(lim) & (lim > 0)
        exceeded["until"] = _last_over(t, known & (np.abs(v) > np.where(known, lim, np.inf)))
    return ratios, exceeded


def position_check(q, position_limits, t=None, *, tolerance: float = 1e-6) -> tuple[list | None, dict | None]:
    """``(position_excess, position_limit_exceeded)`` of :class:`Metrics` from the joint positions ``q`` (T, n).

    ``position_limits`` is ``(lower, upper)``; a NaN bound is a joint without a range. An excess
    above ``tolerance`` counts; ``until`` is the last time ``t`` a joint was out of its range.
    """
    q = np.asarray(q, dtype=float)
    if position_limits is None or q.ndim != 2 or not len(q):
        return None, None
    lo, hi = (np.asarray(b, dtype=float).ravel() for b in position_limits)
    if lo.shape != (q.shape[1],) or hi.shape != lo.shape:
        return None, None
    known = np.isfinite(lo) & np.isfinite(hi)
    with np.errstate(invalid="ignore"):
        out_by = np.where(known & np.isfinite(q), np.maximum(lo - q, q - hi), 0.0)
    excess = np.maximum(out_by.max(axis=0), 0.0)
    values = [float(x) if k else None for x, k in zip(excess, known)]
    over = known & (excess > tolerance)
    if not over.any():
        return values, None
    return values, {"joints": [int(j) + 1 for j in np.flatnonzero(over)], "max_excess": float(np.max(excess[over])),
                    "until": _last_over(t, out_by > tolerance)}


def _joints(joints) -> str:
    return f"joint{'s' * (len(joints) > 1)} {', '.join(str(j) for j in joints)}"


def _transient(ex: dict) -> bool:
    return ex.get("until") is not None and ex["until"] < TRANSIENT


def limits_broken(metrics: dict) -> bool:
    """Did the run (a :meth:`Metrics.to_dict`) ask what the real arm cannot do: a torque above the
    URDF effort limits (unless ``effort_limits_placeholder``: limits that are not an actuator's, reported only),
    or a velocity or joint range left at or after :data:`TRANSIENT`?"""
    if metrics.get("effort_limit_exceeded") and not metrics.get("effort_limits_placeholder"):
        return True
    return any(ex and not _transient(ex) for ex in (metrics.get("velocity_limit_exceeded"),
                                                    metrics.get("position_limit_exceeded")))


def limit_notes(metrics: dict) -> list[str]:
    """One line per limit a run broke (a :meth:`Metrics.to_dict`): effort, velocity, position. Empty: none."""
    notes = []
    if ex := metrics.get("effort_limit_exceeded"):
        what = ("a placeholder rather than an actuator's (above 10 x the arm's gravity torque), so the plant is "
                "ideal there; --torque-limit urdf saturates at it" if metrics.get("effort_limits_placeholder")
                else "a real arm cannot apply it")
        notes.append(f"max |torque| is {ex['max_ratio']:.3g} x the URDF effort limit ({_joints(ex['joints'])}): {what}")
    if ex := metrics.get("velocity_limit_exceeded"):
        when = (f"only in the initial transient (until t = {ex['until']:.2g} s, closing the initial error)"
                if _transient(ex) else f"until t = {ex['until']:.4g} s" if ex.get("until") is not None else "")
        notes.append(f"max |q'| is {ex['max_ratio']:.3g} x the URDF velocity limit ({_joints(ex['joints'])}) {when}"
                     f"{'' if _transient(ex) else ': a real arm cannot move that fast'}")
    if ex := metrics.get("position_limit_exceeded"):
        when = f" (until t = {ex['until']:.4g} s)" if ex.get("until") is not None else ""
        notes.append(f"q leaves the URDF joint range by up to {ex['max_excess']:.3g} ({_joints(ex['joints'])})"
                     f"{when}: a real arm stops at its limits")
    return notes


def tracking_metrics(result, *, window: float = 10.0, effort_limits=None, velocity_limits=None,
                     position_limits=None) -> Metrics:
    """Metrics of a :class:`~nf_pin.simulation.simulator.SimulationResult`.

    RMS and max of ``|q - q_d|`` over the first and the last ``window`` seconds, RMS and max
    of the control torque over the whole run, and the NF weights' norm at the end (when the
    controller records ``weights_norm``). A diverged run's windows are taken on what was run.
    ``effort_limits`` (per joint, N m or N) default to the run's own (``result.effort_limits``,
    the plant's URDF limits) for the effort check (:func:`effort_check`); ``velocity_limits``
    and ``position_limits`` (``(lower, upper)``) for the velocity and range checks
    (:func:`velocity_check`, :func:`position_check`; :func:`joint_limits` gives all three of an arm).

    Parameters
    ----------
    result : SimulationResult
        The run.
    window : float, default 10.0
        Length of the first and last windows (s).
    effort_limits : (n,) array, optional
        Effort limits per joint (N m or N); the run's own by default.
    velocity_limits : (n,) array, optional
        Velocity limits per joint (rad/s or m/s); no velocity check without them.
    position_limits : tuple of two (n,) arrays, optional
        ``(lower, upper)`` joint ranges; no range check without them.

    Returns
    -------
    Metrics
        The run's figures and its tracking verdict.
    """
    t, e, tau = result.t, result.error, result.tau
    t_end = float(t[-1]) if len(t) else 0.0
    first = t < min(window, max(t_end, 1e-12)) if t_end > window else np.ones_like(t, dtype=bool)
    last = t >= t_end - window if t_end > window else np.ones_like(t, dtype=bool)
    w_end = getattr(result, "final_internals", {}).get("weights_norm")
    if w_end is None:  # a result without final internals: the last recorded sample
        w = result.internals.get("weights_norm")
        w_end = float(w[-1]) if w is not None and len(w) else None
    tau_max = _max(tau)
    if effort_limits is None:
        effort_limits = getattr(result, "effort_limits", None)
    effort_ratio, exceeded = effort_check(tau_max, effort_limits)
    v_ratio, v_exceeded = velocity_check(result.v, velocity_limits, t)
    q_excess, q_exceeded = position_check(result.q, position_limits, t)
    sat_fraction, sat_joints, limit = saturation(tau, getattr(result, "torque_limit", None))
    after1 = t >= 1.0
    status, reason, ratio = tracking_status(t, e, result.q_desired, diverged=result.diverged, message=result.message,
                                            window=window)
    return Metrics(
        scenario=result.scenario, controller=result.controller, arm=result.arm, duration=result.duration,
        steps=result.steps, wall_s=result.wall_s, diverged=result.diverged, neurons=result.neurons,
        rms_first10=_rms(e[first]), max_first10=_max(e[first]),
        rms_last10=_rms(e[last]), max_last10=_max(e[last]),
        tau_rms=_rms(tau), tau_max=tau_max,
        weights_norm_end=w_end, message=result.message,
        effort_ratio=effort_ratio, effort_limit_exceeded=exceeded,
        status=status, status_reason=reason, tracking_ratio=ratio,
        window=min(float(window), float(result.duration) if result.duration else t_end),  # the planned run
        tau_peak_after1=_max(tau[after1]), tau_rms_last10=_rms(tau[last]), tau_max_last10=_max(tau[last]),
        t_diverged=t_end if result.diverged else None,
        torque_limit=limit, saturated_fraction=sat_fraction, saturated_fraction_joints=sat_joints,
        velocity_ratio=v_ratio, velocity_limit_exceeded=v_exceeded,
        position_excess=q_excess, position_limit_exceeded=q_exceeded,
        dt=float(result.dt), refinement=getattr(result, "refinement", ""),
    )


def status_text(metrics: dict) -> str:
    """The verdict of a run for tables (a :meth:`Metrics.to_dict`): ``tracking``, ``failed to track``,
    ``diverged at t = 2.05 s`` or ``too short to judge``."""
    if metrics.get("diverged"):
        t = metrics.get("t_diverged")
        return "diverged" + (f" at t = {t:.4g} s" if t is not None else "")
    status = str(metrics.get("status") or "tracking")
    return "too short to judge" if status == "not judged" else status


def window_label(seconds: float) -> str:
    """``"10 s"``, ``"5 s"``, ``"2.5 s"``: the length of a metrics window for labels (``last 5 s``)."""
    return f"{float(seconds):.3g} s"


def saturation(tau, torque_limit) -> tuple[float | None, list | None, list | None]:
    """``(fraction, per_joint_fractions, limits)`` of the recorded torques sitting on their limits.

    ``tau`` (T, n) are the applied (already saturated) torques, ``torque_limit`` the per-joint
    limits (inf: none) or None (no saturation: ``(None, None, None)``). A sample counts as
    saturated when ``|tau_j| >= limit_j`` (the simulator clips to exactly the limit).
    """
    if torque_limit is None:
        return None, None, None
    lim = np.asarray(torque_limit, dtype=float).ravel()
    tau = np.asarray(tau, dtype=float)
    if tau.ndim != 2 or tau.shape[1] != lim.size or not len(tau):
        return None, None, [float(x) for x in lim]
    on = np.abs(tau) >= lim
    return float(np.mean(on.any(axis=1))), np.mean(on, axis=0).tolist(), [float(x) for x in lim]
