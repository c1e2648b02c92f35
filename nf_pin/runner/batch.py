"""The one batch runner: a :class:`Job` is one closed-loop run, :func:`run_batch` runs many.

``nf-pin reproduce``, the experiment scripts and every sweep point go through :func:`run_job`
(nominal arm -> scenario with the job's plant changes -> :func:`make_controller` ->
:func:`~nf_pin.simulation.simulate` -> :func:`~nf_pin.simulation.tracking_metrics`), and many jobs
go through :func:`run_batch` on one of three executors:

- :class:`SerialExecutor`: one after another in this process;
- :class:`ProcessExecutor`: a process pool on this machine (both cores by default); its workers
  die with the parent (``PR_SET_PDEATHSIG`` on Linux), so a killed run leaves no process behind, and
  an interrupted batch (Ctrl-C) stops them rather than waiting for their running calls;
- :class:`DaskExecutor`: a ``dask.distributed`` client (a LocalCluster or any scheduler), with
  retries of tasks whose worker died.

Results come back as they complete, through ``on_result(index, outcome)``.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import os
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field

import numpy as np

from nf_pin.arm import Arm
from nf_pin.controllers.base import Controller
from nf_pin.controllers.nf_adaptive import NFAdaptiveController
from nf_pin.identification.models import load_model
from nf_pin.runner.factory import make_controller
from nf_pin.serialize import jsonable
from nf_pin.simulation import (
    ConstantDisturbance,
    Metrics,
    PlantSettings,
    RecordedRun,
    Scenario,
    SimulationResult,
    gain_condition_for_run,
    paper_scenario,
    simulate,
    tracking_metrics,
)
from nf_pin.simulation.metrics import joint_limits
from nf_pin.tasks import Task

__all__ = ["Job", "JobOutcome", "run_job", "job_scenario", "job_plant", "run_batch", "SerialExecutor",
           "ProcessExecutor", "DaskExecutor", "Failure", "nominal_arm", "where", "DEFAULT_ONSET"]

#: Disturbance onset when a job sets ``disturbance`` on a base scenario without one (Fig. 3's 3 s).
DEFAULT_ONSET = 3.0


@dataclass(frozen=True)
class Job:
    """One closed-loop run.

    Attributes
    ----------
    arm : str
        Built-in arm name or URDF path (the nominal arm, what the controller may know).
    lock_joints : tuple of str
        Joints of ``arm`` fixed at their neutral position (:meth:`Arm.load`'s ``locked_joints``,
        the CLI's ``--lock-joints``), added to those the name locks already.
    scenario : str
        Base scenario (``fig2``, ``fig3``, ``fig4``; :func:`~nf_pin.simulation.paper_scenario`), or the
        task's name when ``task`` is set.
    controller : str
        A name of the controller registry.
    options : dict
        Controller options for :func:`~nf_pin.runner.make_controller` (``identify`` included).
    duration, dt : float
        Simulated seconds and RK4 step.
    model : str or None
        Path to a saved T-S model (NF controllers); None identifies through the cache.
    payload, disturbance, onset : optional
        Plant changes replacing the base scenario's: extra payload mass (kg, a new plant unknown
        to the controller), constant disturbance torque (scalar or per joint) and its onset (s).
    label : str
        A name for tables (an ablation's variant); the controller name when empty.
    gain_condition : bool
        Also evaluate the Theorem's condition (30) along the run (NF controllers).
    simulate_options : dict
        Further keyword arguments of :func:`~nf_pin.simulation.simulate` (``control_period``, ...).
    plant : PlantSettings
        The realistic plant (:class:`~nf_pin.simulation.PlantSettings`: actuator saturation,
        measurement noise seen by the controller, joint friction in the plant only), none of it by
        default (the paper's setting). With a ``task``, the fields set here override the task's.
    task : dict or None
        A task file's content (:meth:`nf_pin.tasks.Task.to_dict`): the base scenario is
        :meth:`Task.scenario <nf_pin.tasks.Task.scenario>` on the nominal arm instead of ``scenario``'s,
        and the task's noise, friction and torque limit are the plant (:func:`job_plant`).
    """

    arm: str
    scenario: str
    controller: str
    options: dict = field(default_factory=dict)
    duration: float = 50.0
    dt: float = 1e-3
    model: str | None = None
    payload: float | None = None
    disturbance: float | tuple | None = None
    onset: float | None = None
    label: str = ""
    gain_condition: bool = False
    simulate_options: dict = field(default_factory=dict)
    plant: PlantSettings = field(default_factory=PlantSettings)
    lock_joints: tuple = ()
    task: dict | None = None

    @property
    def name(self) -> str:
        """The job's name in tables: its ``label``, else its controller's name."""
        return self.label or self.controller


@dataclass
class JobOutcome:
    """What one :class:`Job` gave.

    Attributes
    ----------
    job : Job
    result : SimulationResult
    metrics : Metrics
    parameters : dict
        The controller's settings (JSON-ready).
    gain_condition : dict or None
        Condition (30) along the run (``{"error": ...}`` when it could not be evaluated).
    wall_s, cpu_s : float
        Seconds of the whole job, and CPU seconds of the process over it.
    worker : str
        Where it ran.
    """

    job: Job
    result: SimulationResult
    metrics: Metrics
    parameters: dict
    gain_condition: dict | None = None
    wall_s: float = 0.0
    cpu_s: float = 0.0
    worker: str = ""


@dataclass
class Failure:
    """A job that raised (or whose worker died): the one-line reason.

    Attributes
    ----------
    message : str
        ``ExceptionType: message`` of what went wrong.
    """

    message: str

    def __str__(self) -> str:
        return self.message


def nominal_arm(spec: str, lock_joints=()) -> Arm:
    """``Arm.load(spec, locked_joints=lock_joints)``, once per process and (spec, joints).

    Workers run many jobs on one arm, so the arm is loaded once and cached.

    Parameters
    ----------
    spec : str
        A built-in arm's name or a URDF path.
    lock_joints : sequence of str
        Joints fixed at their neutral position.

    Returns
    -------
    Arm
        The nominal arm (the same object for the same arguments).
    """
    return _nominal_arm(spec, tuple(lock_joints or ()))


@functools.lru_cache(maxsize=8)
def _nominal_arm(spec: str, lock_joints: tuple) -> Arm:
    return Arm.load(spec, locked_joints=lock_joints)


@functools.lru_cache(maxsize=16)
def _base_scenario(arm: str, lock_joints: tuple, scenario: str, duration: float) -> Scenario:
    return paper_scenario(scenario, nominal_arm(arm, lock_joints), duration=duration)


def job_scenario(job: Job) -> Scenario:
    """The job's scenario: the base paper scenario (or the job's task) on the nominal arm.

    The job's payload and disturbance are applied over it (the realistic plant's friction comes
    in :func:`run_job`, through :func:`job_plant`).

    Parameters
    ----------
    job : Job
        The job.

    Returns
    -------
    Scenario
        The scenario the job runs.
    """
    arm = nominal_arm(job.arm, job.lock_joints)
    if job.task is not None:
        base = Task.from_dict(job.task).scenario(arm, duration=float(job.duration))
    else:
        base = _base_scenario(job.arm, tuple(job.lock_joints), job.scenario, float(job.duration))
    changes: dict = {}
    if job.payload is not None:
        changes["plant"] = arm.with_payload(job.payload)
    if job.disturbance is not None or job.onset is not None:
        old = base.disturbance
        torque = job.disturbance if job.disturbance is not None else (old.torque if old is not None else 0.0)
        onset = job.onset if job.onset is not None else (old.onset if old is not None else DEFAULT_ONSET)
        changes["disturbance"] = ConstantDisturbance(np.broadcast_to(np.asarray(torque, float), (arm.n,)).copy(),
                                                     float(onset))
    return dataclasses.replace(base, **changes) if changes else base


def job_plant(job: Job) -> PlantSettings:
    """The job's realistic plant: ``job.plant``, over the task's when the job has one
    (:meth:`nf_pin.tasks.Task.plant_settings`: a field of ``job.plant`` that is set wins)."""
    return job.plant if job.task is None else Task.from_dict(job.task).plant_settings(job.plant)


def where() -> str:
    """Where this process runs: the dask worker address, or ``local:host:pid``."""
    try:
        from distributed import get_worker  # only inside a dask worker; dask is optional here

        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{socket.gethostname()}:{os.getpid()}"


def build_controller(job: Job, scenario: Scenario | None = None, model=None) -> Controller:
    """The job's controller on its nominal arm (``model`` overrides ``job.model``)."""
    model = load_model(model) if model is not None else (job.model or None)
    return make_controller(job.controller, nominal_arm(job.arm, job.lock_joints),
                           scenario=scenario or job_scenario(job), model=model, **job.options)


def run_job(job: Job, model=None) -> JobOutcome:
    """Run one job (module docstring).

    Parameters
    ----------
    job : Job
        The run to make.
    model : TSModel, optional
        A T-S model object overriding ``job.model``.

    Returns
    -------
    JobOutcome
        The run's result, metrics, controller parameters, gain condition (when asked for) and
        timings.
    """
    start, cpu = time.perf_counter(), time.process_time()
    scenario, plant_keywords = job_plant(job).apply(job_scenario(job))
    controller = build_controller(job, scenario, model)
    # condition (30) reads the NF state along the run (x-hat, W-hat): record it for those jobs only
    record = job.gain_condition and isinstance(controller, NFAdaptiveController)
    result = simulate(scenario, controller, dt=job.dt, duration=job.duration, **plant_keywords,
                      record_controller_state=record, **job.simulate_options)
    gc = None
    if job.gain_condition:
        try:
            if not isinstance(controller, NFAdaptiveController):
                raise TypeError(f"condition (30) is defined for the NF controllers, not {job.controller!r}")
            assert result.controller_states is not None
            run = RecordedRun(result=result, states=result.controller_states, scenario=scenario)
            gc = gain_condition_for_run(scenario.plant, controller, run).to_dict()
        except Exception as exc:  # the report says why the condition could not be evaluated
            gc = {"error": f"{type(exc).__name__}: {exc}"}
        result.controller_states = None  # tens of MB per 50 s run: not sent back to the parent
    metrics = tracking_metrics(result, **joint_limits(scenario.plant))  # effort, velocity and range checks of every run
    return JobOutcome(job=job, result=result, metrics=metrics, parameters=jsonable(controller.parameters()),
                      gain_condition=gc, wall_s=time.perf_counter() - start, cpu_s=time.process_time() - cpu,
                      worker=where())


# --------------------------------------------------------------------------------- executors
def _die_with_parent() -> None:
    """Worker initializer: on Linux, SIGKILL this worker when its parent dies (no orphans)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """SIGTERM the pool's worker processes: a worker inside a compiled call (a numba compilation takes up to
    10 s) reads no signal until the call returns, and the pool's shutdown would wait for it. The workers write
    nothing but their results (numba writes its cache through a temporary file and a rename)."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()


class SerialExecutor:
    """Run the calls one after another in this process."""

    name = "serial"
    workers = 1

    def scatter(self, obj):
        """The object itself (nothing to send in one process).

        Parameters
        ----------
        obj : object
            The object the calls share.

        Returns
        -------
        object
            ``obj``.
        """
        return obj

    def run(self, fn: Callable, calls: Sequence[tuple]) -> Iterator[tuple[int, object]]:
        """Run ``fn(*args)`` for each ``args`` of ``calls`` in order.

        Parameters
        ----------
        fn : callable
            The function run for each call.
        calls : sequence of tuple
            The positional arguments of each call.

        Yields
        ------
        index : int
            The call's index in ``calls``.
        value : object
            What ``fn`` returned, or a :class:`Failure` when it raised.
        """
        for i, args in enumerate(calls):
            try:
                yield i, fn(*args)
            except Exception as exc:
                yield i, Failure(f"{type(exc).__name__}: {exc}")


class ProcessExecutor:
    """A process pool of ``workers`` processes on this machine; results in completion order.

    Parameters
    ----------
    workers : int, optional
        Number of processes (at least 1); the machine's CPU count by default.
    """

    name = "process"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, int(workers or os.cpu_count() or 1))

    def scatter(self, obj):
        """The object itself (each call pickles it to its worker).

        Parameters
        ----------
        obj : object
            The object the calls share.

        Returns
        -------
        object
            ``obj``.
        """
        return obj

    def run(self, fn: Callable, calls: Sequence[tuple]) -> Iterator[tuple[int, object]]:
        """Run the calls on the pool (in this process for one worker or one call).

        Parameters
        ----------
        fn : callable
            The function run for each call.
        calls : sequence of tuple
            The positional arguments of each call.

        Yields
        ------
        index : int
            The call's index in ``calls``.
        value : object
            What ``fn`` returned, or a :class:`Failure` when it raised.
        """
        if self.workers == 1 or len(calls) <= 1:
            yield from SerialExecutor().run(fn, calls)
            return
        with ProcessPoolExecutor(max_workers=min(self.workers, len(calls)), initializer=_die_with_parent) as pool:
            futures = {pool.submit(fn, *args): i for i, args in enumerate(calls)}
            finished = False
            try:
                pending = set(futures)
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        exc = fut.exception()
                        yield futures[fut], (Failure(f"{type(exc).__name__}: {exc}") if exc else fut.result())
                finished = True
            finally:
                if not finished:  # interrupted (Ctrl-C) or abandoned: the running calls are not waited for (the
                    _stop_workers(pool)  # pool then fails every call left, which nobody reads)


class DaskExecutor:
    """A ``distributed.Client``: each call a task with ``retries`` (a lost worker's task runs again).

    Parameters
    ----------
    client : distributed.Client
        The client of the Dask cluster.
    retries : int, default 2
        How often a task lost with its worker runs again.
    key_prefix : str, default "nf-pin"
        Prefix of the tasks' keys.
    """

    name = "dask"

    def __init__(self, client, *, retries: int = 2, key_prefix: str = "nf-pin") -> None:
        self.client, self.retries, self.key_prefix = client, int(retries), key_prefix

    @property
    def workers(self) -> int:
        """Number of workers the scheduler knows now."""
        return len(self.client.scheduler_info().get("workers", {}))

    def scatter(self, obj):
        """Send ``obj`` to every worker once.

        Parameters
        ----------
        obj : object
            The object the calls share.

        Returns
        -------
        object
            The future of ``obj`` to pass in the calls.
        """
        return self.client.scatter(obj, broadcast=True, hash=False)

    def run(self, fn: Callable, calls: Sequence[tuple], keys: Sequence[str] | None = None
            ) -> Iterator[tuple[int, object]]:
        """Submit each call as a task, yielding the results as they complete.

        Parameters
        ----------
        fn : callable
            The function run for each call.
        calls : sequence of tuple
            The positional arguments of each call.
        keys : sequence of str, optional
            The calls' task keys (after ``key_prefix``); their indices by default.

        Yields
        ------
        index : int
            The call's index in ``calls``.
        value : object
            What ``fn`` returned, or a :class:`Failure` when it raised.
        """
        from distributed import as_completed  # dask is loaded only when a cluster is used

        futures = {}
        for i, args in enumerate(calls):
            key = f"{self.key_prefix}-{keys[i] if keys is not None else i}"
            futures[self.client.submit(fn, *args, key=key, retries=self.retries, pure=False)] = i
        try:
            for fut in as_completed(list(futures)):
                i = futures[fut]
                if fut.status == "finished":
                    yield i, fut.result()
                else:  # the worker died more often than the scheduler allows, the task was cancelled, ...
                    try:
                        exc = fut.exception()
                        why = f"{type(exc).__name__}: {exc}"
                    except BaseException as err:  # CancelledError
                        why = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
                    yield i, Failure(why)
                fut.release()
        finally:
            left = [f for f in futures if f.status == "pending"]
            if left:
                self.client.cancel(left)


def run_batch(calls: Sequence[tuple], *, fn: Callable = run_job, executor=None,
              on_result: Callable[[int, object], None] | None = None, keys: Sequence[str] | None = None) -> list:
    """Run ``fn(*args)`` for every ``args`` of ``calls`` on ``executor`` (default: a 2-process pool).

    ``on_result(index, value)`` is called as each call completes (``value`` is a
    :class:`Failure` when it raised).

    Parameters
    ----------
    calls : sequence of tuple
        The positional arguments of each call.
    fn : callable, default run_job
        The function run for each call.
    executor : SerialExecutor, ProcessExecutor or DaskExecutor, optional
        Where the calls run; a 2-process pool by default.
    on_result : callable, optional
        ``on_result(index, value)``, called as each call completes.
    keys : sequence of str, optional
        Task keys of the calls (a :class:`DaskExecutor` only).

    Returns
    -------
    list
        The values in the order of ``calls`` (a :class:`Failure` for a call that raised).
    """
    executor = executor or ProcessExecutor(2)
    out: list = [None] * len(calls)
    it = executor.run(fn, calls, keys) if isinstance(executor, DaskExecutor) else executor.run(fn, calls)
    for i, value in it:
        out[i] = value
        if on_result is not None:
            on_result(i, value)
    return out
