r"""The T-S model in the loop of its data run, through the one simulator.

A closed-loop free run puts the identified model (Eq. (7)) where the arm was: the controller that
produced the data (PD plus the same seeded excitation, ``data.controller``) tracks the data run's
trajectory from its initial state, the disturbance entering the model as a torque (through
``B_bar``), and the model's ``q`` is compared with the recorded one at the sample times. The run is
:func:`nf_pin.simulation.simulate` on a :class:`ModelPlant` (the model standing in for the arm's
forward dynamics), so it has the simulator's RK4, stage timing and divergence bounds.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from nf_pin.exceptions import InvalidInputError
from nf_pin.identification.data import IdentificationData
from nf_pin.simulation import simulate
from nf_pin.simulation.run_options import POSITION_BOUND, VELOCITY_BOUND

__all__ = ["ModelPlant", "closed_loop_run", "CLOSED_LOOP_STEP"]

#: RK4 step of the closed-loop free run (s) when the data's sampling period is an even multiple of
#: their simulation step: the model is smooth, 2 ms steps are plenty.
CLOSED_LOOP_STEP = 2e-3


class ModelPlant:
    """A T-S model as the simulator's plant: ``q'' = forward_dynamics(q, q', tau)`` by Eq. (7).

    No friction, no effort limits (the model has neither); ``name`` says which model it is.

    Parameters
    ----------
    model : TSModel
        The identified model; its ``acceleration(x, tau)`` is Eq. (7).
    name : str
        What the plant is called in the simulator's messages.
    """

    friction = None

    def __init__(self, model, name: str = "T-S model") -> None:
        self.ts_model = model
        self.n = int(model.n)
        self.name = name
        self.effort_limits = np.full(self.n, np.inf)

    def check_vector(self, value, label: str) -> np.ndarray:
        """``value`` as a float vector of the model's ``n`` entries (as :meth:`nf_pin.arm.Arm.check_vector`).

        Parameters
        ----------
        value : array_like
            A joint vector (``q``, ``q'`` or ``tau``).
        label : str
            Its name in the error message.

        Returns
        -------
        numpy.ndarray
            Shape ``(n,)``.

        Raises
        ------
        InvalidInputError
            If ``value`` does not hold ``n`` entries.
        """
        out = np.asarray(value, dtype=float).reshape(-1)
        if out.shape != (self.n,):
            raise InvalidInputError(f"{label} must have {self.n} entries, got {out.shape}")
        return out

    def forward_dynamics(self, q, v, tau) -> np.ndarray:
        """``q''`` of the model at ``x = (q, q')`` under the torque ``tau`` (Eq. (7)).

        Parameters
        ----------
        q, v : numpy.ndarray
            Joint positions (rad or m) and velocities, shape ``(n,)``.
        tau : numpy.ndarray
            Joint torques (N m), shape ``(n,)``.

        Returns
        -------
        numpy.ndarray
            The model's joint accelerations, shape ``(n,)``.
        """
        return self.ts_model.acceleration(np.concatenate([q, v]), tau)


def closed_loop_run(model, data: IdentificationData):
    """The model driven by the data run's controller, sampled as the data.

    Parameters
    ----------
    model : TSModel
        The identified model (Eq. (7)), in the arm's place.
    data : IdentificationData
        A data run collected by :func:`~nf_pin.identification.collect_data` (it carries its
        controller and scenario).

    Returns
    -------
    t : numpy.ndarray
        The sample times reached (s, from the data's ``start_time``).
    x : numpy.ndarray
        The model's ``(q, q')`` at them, shape ``(len(t), 2 n)``.
    message : str
        Empty unless the model left the simulator's bounds; then ``t`` and ``x`` stop at the last
        sample before it (the data's first sample when no sample was reached).
    t_diverged : float or None
        When the model left the bounds (s); None when it did not.

    Raises
    ------
    InvalidInputError
        If ``data`` has no controller or scenario (it was not collected by ``collect_data``).
    """
    sc, ctrl = data.scenario, data.controller
    if sc is None or ctrl is None:
        raise InvalidInputError("a closed-loop free run needs data collected by collect_data (controller, scenario)")
    h = float(data.simulation_dt)
    per = int(round(float(data.info.get("dt", data.t[1] - data.t[0])) / h))
    if per % 2 == 0 and h < CLOSED_LOOP_STEP:
        h, per = 2 * h, per // 2
    skip = int(round(float(data.info.get("start_time", 0.0)) / (per * h)))
    steps = (skip + data.samples - 1) * per
    # the model stands in for the arm: the simulator reads its forward dynamics, n and (no) friction
    scenario = dataclasses.replace(sc, plant=ModelPlant(model), duration=steps * h)  # type: ignore[arg-type]
    with np.errstate(all="ignore"):
        # at the run's own step, no second run at h / 4 (RunOptions.refine): the free run is checked against the
        # identification's RK4 loop at h, and a model whose loop leaves RK4's region at h is reported there
        res = simulate(scenario, ctrl, dt=h, record_every=per, refine=1)
    t, x = res.t[skip:], np.hstack([res.q, res.v])[skip:]
    if not res.diverged:
        return t, x, "", None
    t_stop = float(2 * res.steps * (h / 2))  # on the half-step grid, as the simulator's times
    if not t.size:
        t, x = data.t[:1].copy(), data.x[:1].copy()
    message = (f"closed-loop free run left the bounds |q| <= {POSITION_BOUND:g}, |q'| <= {VELOCITY_BOUND:g} "
               f"at t = {t_stop:.3g} s")
    return t, x, message, t_stop
