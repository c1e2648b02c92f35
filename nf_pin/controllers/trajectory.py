"""Desired joint trajectories: the paper's Eq. (31) and its n-joint generalisation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nf_pin.exceptions import InvalidInputError

__all__ = ["SinusoidTrajectory", "paper_trajectory", "paper_initial_state", "VELOCITY_FRACTION"]

#: The paper trajectory on an arm asks at most this fraction of each joint's URDF velocity limit
#: (the rest is left to the feedback closing the initial error).
VELOCITY_FRACTION = 0.5

# Eq. (31): q1d = 0.5 (sin t + sin 2t), q2d = 0.5 (cos 3t + cos 4t); cos x = sin(x + pi/2).
_PATTERN_OMEGAS = np.array([[1.0, 2.0], [3.0, 4.0]])
_PATTERN_PHASES = np.array([[0.0, 0.0], [np.pi / 2, np.pi / 2]])
# Eq. (32) as deviations from the desired state at t = 0, per pattern (per unit amplitude 0.5).
_PATTERN_DQ0 = np.array([1.0, -0.5])
_PATTERN_DV0 = np.array([-2.0, -2.0])


@dataclass(frozen=True)
class SinusoidTrajectory:
    r"""Per-joint sum of sinusoids.

    .. math:: q_{d,j}(t) = o_j + a_j \sum_k \sin(\omega_{jk} t + \phi_{jk})

    with velocity and acceleration in closed form.

    Attributes
    ----------
    offset, amplitude : (n,) arrays
        Per-joint offset ``o_j`` (rad or m) and amplitude ``a_j``.
    omegas, phases : (n, K) arrays
        Angular frequencies ``omega_jk`` (rad/s) and phases ``phi_jk`` (rad) of the sinusoids.
    """

    offset: np.ndarray
    amplitude: np.ndarray
    omegas: np.ndarray
    phases: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints.

        Returns
        -------
        int
            The length of :attr:`offset`.
        """
        return int(np.asarray(self.offset).shape[0])

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired (q, v, a) at times ``t``: arrays of shape (n,) for a scalar ``t``, else (T, n).

        Parameters
        ----------
        t : float or (T,) array
            Time or times (s).

        Returns
        -------
        q, v, a : (n,) or (T, n) arrays
            Desired joint positions, velocities and accelerations.
        """
        t_arr = np.asarray(t, dtype=float)
        tt = np.atleast_1d(t_arr)[:, None, None]
        arg = self.omegas[None] * tt + self.phases[None]
        amp = self.amplitude[None, :]
        q = self.offset[None, :] + amp * np.sin(arg).sum(-1)
        v = amp * (self.omegas[None] * np.cos(arg)).sum(-1)
        a = -amp * (self.omegas[None] ** 2 * np.sin(arg)).sum(-1)
        if t_arr.ndim == 0:
            return q[0], v[0], a[0]
        return q, v, a

    def to_dict(self) -> dict:
        """JSON-ready dict of the trajectory.

        Returns
        -------
        dict
            ``offset``, ``amplitude``, ``omegas`` and ``phases`` as lists.
        """
        return {"offset": self.offset.tolist(), "amplitude": self.amplitude.tolist(),
                "omegas": self.omegas.tolist(), "phases": self.phases.tolist()}


def _pattern_peak_speed() -> np.ndarray:
    """Per pattern of Eq. (31), ``max_t |sum_k omega_k cos(omega_k t + phi_k)|``: the peak speed per unit amplitude."""
    t = np.linspace(0.0, 2 * np.pi, 200_001)  # every pattern is 2 pi periodic
    speed = (_PATTERN_OMEGAS[:, :, None] * np.cos(_PATTERN_OMEGAS[:, :, None] * t + _PATTERN_PHASES[:, :, None]))
    return np.abs(speed.sum(axis=1)).max(axis=1)


#: 3 for ``sin t + sin 2t``, 6.84 for ``cos 3t + cos 4t``.
_PATTERN_PEAK_SPEED = _pattern_peak_speed()


def _home_and_amplitude(lower: np.ndarray, upper: np.ndarray, velocity_limits: np.ndarray | None = None,
                        pattern: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    span = upper - lower
    home = np.clip(0.0, lower + 0.25 * span, upper - 0.25 * span)
    amplitude = np.minimum(0.5, 0.125 * span)
    if velocity_limits is not None and pattern is not None:
        vmax = np.asarray(velocity_limits, dtype=float)
        known = np.isfinite(vmax) & (vmax > 0)
        cap = np.where(known, VELOCITY_FRACTION * np.where(known, vmax, 1.0) / _PATTERN_PEAK_SPEED[pattern], np.inf)
        amplitude = np.minimum(amplitude, cap)
    return home, amplitude


def paper_trajectory(arm) -> SinusoidTrajectory:
    """Eq. (31) for the two-link arm; the same form per joint for any arm.

    Joint ``j`` follows pattern ``j mod 2`` of Eq. (31) (``sin t + sin 2t`` or
    ``cos 3t + cos 4t``) about a home configuration, the joint-range midpoint pulled to 0 when 0
    lies in the middle half of the range, with amplitude
    ``min(0.5, span/8, VELOCITY_FRACTION v_max / peak)`` so that the trajectory stays in the
    middle half of the range and asks at most half (:data:`VELOCITY_FRACTION`) of the joint's
    URDF velocity limit ``v_max`` (``peak``: the pattern's peak speed per unit amplitude, 3 and
    6.84 rad/s; the amplitude scales the initial error of Eq. (32) too,
    :func:`paper_initial_state`). For ``two_link`` (limits +-pi, 50 rad/s) this is exactly Eq. (31).

    Parameters
    ----------
    arm : Arm
        The arm; its position and velocity limits set the home and the amplitudes.

    Returns
    -------
    SinusoidTrajectory
        The desired trajectory, two sinusoids per joint.
    """
    lower, upper = arm.position_limits
    pattern = np.arange(arm.n) % 2
    home, amp = _home_and_amplitude(lower, upper, arm.velocity_limits, pattern)
    return SinusoidTrajectory(offset=home, amplitude=amp, omegas=_PATTERN_OMEGAS[pattern].copy(),
                              phases=_PATTERN_PHASES[pattern].copy())


def paper_initial_state(arm, trajectory: SinusoidTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (32) for the two-link arm: q(0) = (1.0, 0.5), q'(0) = (-0.5, -2.0).

    For any arm, the same deviation from the desired state at t = 0 per joint pattern, scaled by
    the joint's amplitude (``amplitude / 0.5``) and clipped to the joint limits.

    Parameters
    ----------
    arm : Arm
        The arm; its position limits clip ``q(0)``.
    trajectory : SinusoidTrajectory
        The desired trajectory (:func:`paper_trajectory`), with as many joints as ``arm``.

    Returns
    -------
    q0, v0 : (n,) arrays
        Initial joint positions and velocities.

    Raises
    ------
    InvalidInputError
        The trajectory and the arm have different numbers of joints.
    """
    if trajectory.n != arm.n:
        raise InvalidInputError(f"trajectory has {trajectory.n} joints, arm '{arm.name}' has {arm.n}")
    qd0, vd0, _ = trajectory.evaluate(0.0)
    pattern = np.arange(arm.n) % 2
    scale = trajectory.amplitude / 0.5
    lower, upper = arm.position_limits
    q0 = np.clip(qd0 + _PATTERN_DQ0[pattern] * scale, lower, upper)
    v0 = vd0 + _PATTERN_DV0[pattern] * scale
    return q0, v0
