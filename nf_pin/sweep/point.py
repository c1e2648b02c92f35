"""One point of a sweep, run where it lands (a dask worker or the client): :func:`run_point`.

A point is one :class:`~nf_pin.runner.Job` of the one batch runner (:func:`point_job`): the base
paper scenario on the nominal arm with the point's ``payload`` (a new plant, unknown to the
controller), ``disturbance`` and ``onset``; the controller built on the nominal arm (and the
shared T-S model for NF controllers) by the factory, simulated by the one simulator and measured
by the one metrics function; :func:`run_point` turns the outcome into a table row.
"""

from __future__ import annotations

import math
import time

import numpy as np

from nf_pin.runner import Job, job_scenario, run_job
from nf_pin.runner.batch import where
from nf_pin.simulation import PlantSettings
from nf_pin.sweep.spec import OPTION_NAMES, PLANT_PARAMETERS, SweepPoint
from nf_pin.sweep.store import utc_now

__all__ = ["run_point", "failed_row", "point_job", "point_scenario"]

def point_job(point: SweepPoint) -> Job:
    """The point as a :class:`~nf_pin.runner.Job` of the one batch runner.

    Its controller options are the spec's ``[options.<controller>]`` and the point's controller
    parameters (renamed per :data:`~nf_pin.sweep.spec.OPTION_NAMES`); its plant parameters
    (``payload``, ``disturbance``, ``onset``) replace the base scenario's.
    """
    names = OPTION_NAMES.get(point.controller, {})
    options = dict(point.options)
    plant: dict = {}
    for k, v in point.parameters.items():
        if k in PLANT_PARAMETERS:
            plant[k] = tuple(v) if isinstance(v, list) else v
        elif k != "identification_seed":
            options[names.get(k, k)] = list(v) if isinstance(v, tuple) else v
    plant.update(point.plant)  # [plant]: torque_limit, noise_seed
    settings = PlantSettings.of(plant)  # saturation, noise, friction; the rest changes the scenario
    changes = {k: v for k, v in plant.items() if k not in settings.to_dict()}
    return Job(arm=point.arm, lock_joints=tuple(point.lock_joints), scenario=point.scenario,
               controller=point.controller, options=options, duration=point.duration, dt=point.dt,
               plant=settings, **changes)


def point_scenario(point: SweepPoint):
    """The scenario of ``point``: the base scenario with its plant parameters."""
    return job_scenario(point_job(point))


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
        ``message``, ``tracking`` (the verdict of :func:`~nf_pin.simulation.metrics.tracking_status`:
        a point that ran to the end may still have ``failed to track``) and ``tracking_reason``,
        ``effort_ratio_max`` (largest ``max |tau_j| / effort limit_j``; above 1 the arm cannot apply
        the torque; null without URDF limits), ``saturated_fraction`` (with a torque limit),
        the metrics of :func:`~nf_pin.simulation.tracking_metrics`, their norms over
        the joints, ``sim_wall_s`` (integration loop), ``wall_s`` (the whole point),
        ``cpu_s`` (CPU seconds of the worker process over the point), ``worker``,
        ``finished_at``, ``dt_run`` (the RK4 step the run was integrated at) and ``refinement``
        (why it is smaller than ``dt``: RK4 diverged at ``dt``; empty otherwise).
    """
    start, cpu = time.perf_counter(), time.process_time()
    try:
        outcome = run_job(point_job(point), model)
    except Exception as exc:  # a failed point is a row, never a crashed sweep
        row = failed_row(point, f"{type(exc).__name__}: {exc}", worker=where(), wall_s=time.perf_counter() - start)
        row["cpu_s"] = time.process_time() - cpu
        return row
    m, worker = outcome.metrics, outcome.worker
    row = _base_row(point)
    w = m.weights_norm_end
    row.update(
        status="diverged" if m.diverged else "ok", message=m.message,
        tracking=m.status, tracking_reason=m.status_reason,
        effort_ratio_max=None if not m.effort_ratio or all(r is None for r in m.effort_ratio)
        else float(max(r for r in m.effort_ratio if r is not None)),
        saturated_fraction=m.saturated_fraction,
        rms_last10_norm=_norm(m.rms_last10), rms_first10_norm=_norm(m.rms_first10),
        rms_last10=list(m.rms_last10), max_last10=list(m.max_last10), rms_first10=list(m.rms_first10),
        max_first10=list(m.max_first10), tau_rms=list(m.tau_rms), tau_max=list(m.tau_max),
        weights_norm_end=None if w is None or not math.isfinite(w) else float(w), neurons=m.neurons,
        steps=m.steps, sim_wall_s=m.wall_s, wall_s=time.perf_counter() - start,
        cpu_s=time.process_time() - cpu, worker=worker,
        finished_at=utc_now(), dt_run=m.dt, refinement=m.refinement)
    return row
