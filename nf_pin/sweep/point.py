"""One point of a sweep, run where it lands (a dask worker or the client): :func:`run_point`.

The point's scenario is the base paper scenario (:func:`~nf_pin.simulation.paper_scenario`) on
the nominal arm, with the point's ``payload`` (a new plant, unknown to the controller),
``disturbance`` and ``onset`` replacing the base scenario's. The controller is built on the
nominal arm (and the shared T-S model for NF controllers), simulated by the one simulator,
and measured by the one metrics function, :func:`~nf_pin.simulation.tracking_metrics`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import socket
import time

import numpy as np

from nf_pin.sweep.spec import OPTION_NAMES, PLANT_PARAMETERS, SweepPoint, make_controller_function
from nf_pin.sweep.store import utc_now

__all__ = ["run_point", "failed_row", "build_controller", "point_scenario"]

#: Disturbance onset when the spec sweeps ``disturbance`` on a base scenario without one (Fig. 3's 3 s).
DEFAULT_ONSET = 3.0


@functools.lru_cache(maxsize=8)
def _nominal_arm(name: str):
    from nf_pin.arm import Arm

    return Arm.load(name)


@functools.lru_cache(maxsize=16)
def _base_scenario(arm_name: str, scenario: str, duration: float):
    from nf_pin.simulation import paper_scenario

    return paper_scenario(scenario, _nominal_arm(arm_name), duration=duration)


def point_scenario(point: SweepPoint):
    """The scenario of ``point``: the base scenario with its plant parameters (see the module docstring)."""
    from nf_pin.simulation import ConstantDisturbance

    arm = _nominal_arm(point.arm)
    base = _base_scenario(point.arm, point.scenario, point.duration)
    p = point.parameters
    changes = {}
    if "payload" in p:
        changes["plant"] = arm.with_payload(p["payload"])
    if "disturbance" in p or "onset" in p:
        old = base.disturbance
        torque = p.get("disturbance", old.torque if old is not None else 0.0)
        onset = p.get("onset", old.onset if old is not None else DEFAULT_ONSET)
        changes["disturbance"] = ConstantDisturbance(np.broadcast_to(np.asarray(torque, float), (arm.n,)).copy(),
                                                     float(onset))
    return dataclasses.replace(base, **changes) if changes else base


def build_controller(point: SweepPoint, model=None, scenario=None):
    """The point's controller, by :func:`nf_pin.controllers.make_controller`, on the nominal arm.

    Its options are the spec's ``[options.<controller>]`` and the point's controller parameters
    (renamed per :data:`~nf_pin.sweep.spec.OPTION_NAMES`); ``scenario`` (default:
    :func:`point_scenario`) is passed on as ``nf-pin simulate`` and ``nf-pin reproduce`` do.
    """
    arm = _nominal_arm(point.arm)
    names = OPTION_NAMES.get(point.controller, {})
    options = dict(point.options)
    for k, v in point.parameters.items():
        if k in PLANT_PARAMETERS or k == "identification_seed":
            continue
        options[names.get(k, k)] = list(v) if isinstance(v, tuple) else v
    scenario = point_scenario(point) if scenario is None else scenario
    make = make_controller_function()
    return make(point.controller, arm, scenario=scenario, model=model, **options)


def _where() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{socket.gethostname()}:{os.getpid()}"


def _norm(values) -> float | None:
    """Norm over the joints of per-joint RMS values: the RMS of ||e|| over the window."""
    arr = np.asarray(values, dtype=float)
    return float(np.sqrt(np.sum(arr ** 2))) if arr.size else None


def _base_row(point: SweepPoint) -> dict:
    row = {"point_id": point.point_id, "index": point.index, "controller": point.controller, "arm": point.arm,
           "scenario": point.scenario, "duration": point.duration, "dt": point.dt}
    row.update(point.parameters)
    return row


def failed_row(point: SweepPoint, message: str, *, worker: str = "", wall_s: float | None = None) -> dict:
    """The row of a point that could not be run (an error, a worker that died too often, ...)."""
    row = _base_row(point)
    row.update(status="failed", message=" ".join(str(message).split())[:2000], worker=worker, wall_s=wall_s,
               finished_at=utc_now())
    return row


def run_point(point: SweepPoint, model=None) -> dict:
    """Run one point and return its table row; never raises (an error is a ``failed`` row).

    Parameters
    ----------
    point : SweepPoint
    model : TSModel, optional
        The identified T-S model for NF controllers (shared by the client, not recomputed).

    Returns
    -------
    dict
        The row: point id and parameters, ``status`` (``ok``, ``diverged``, ``failed``),
        ``message``, the metrics of :func:`~nf_pin.simulation.tracking_metrics`, their norms over
        the joints, ``sim_wall_s`` (integration loop), ``wall_s`` (the whole point),
        ``cpu_s`` (CPU seconds of the worker process over the point), ``worker`` and
        ``finished_at``.
    """
    from nf_pin.simulation import simulate, tracking_metrics

    start, cpu = time.perf_counter(), time.process_time()
    worker = _where()
    try:
        scenario = point_scenario(point)
        controller = build_controller(point, model, scenario)
        result = simulate(scenario, controller, dt=point.dt, duration=point.duration)
        m = tracking_metrics(result)
    except Exception as exc:  # a failed point is a row, never a crashed sweep
        row = failed_row(point, f"{type(exc).__name__}: {exc}", worker=worker, wall_s=time.perf_counter() - start)
        row["cpu_s"] = time.process_time() - cpu
        return row
    row = _base_row(point)
    w = m.weights_norm_end
    row.update(
        status="diverged" if m.diverged else "ok", message=m.message,
        rms_last10_norm=_norm(m.rms_last10), rms_first10_norm=_norm(m.rms_first10),
        rms_last10=list(m.rms_last10), max_last10=list(m.max_last10), rms_first10=list(m.rms_first10),
        max_first10=list(m.max_first10), tau_rms=list(m.tau_rms), tau_max=list(m.tau_max),
        weights_norm_end=None if w is None or not math.isfinite(w) else float(w), neurons=m.neurons,
        steps=m.steps, sim_wall_s=m.wall_s, wall_s=time.perf_counter() - start,
        cpu_s=time.process_time() - cpu, worker=worker,
        finished_at=utc_now())
    return row
