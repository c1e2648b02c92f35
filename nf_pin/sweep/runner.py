"""Run a sweep on a dask.distributed cluster (or serially): :func:`run_sweep`.

Without a scheduler address a :class:`distributed.LocalCluster` is started (one single-threaded
worker process per core) and closed at the end; with one, the sweep runs on that cluster.
Points are submitted with ``retries=2`` (a point whose worker died is run again elsewhere),
and every finished point is written at once as its own Parquet part (see
:mod:`nf_pin.sweep.store`), so an interrupted sweep loses nothing computed and a re-run skips
the points done. The T-S models of NF controllers are identified once on the client
(:mod:`nf_pin.sweep.models`) and scattered to the workers.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

from nf_pin.checks import number
from nf_pin.exceptions import InvalidInputError, NfPinError
from nf_pin.runner import DaskExecutor, Failure, Progress, SerialExecutor, nominal_arm, run_batch
from nf_pin.sweep.figure import summary_figure
from nf_pin.sweep.models import sweep_models
from nf_pin.sweep.point import failed_row, run_point
from nf_pin.sweep.spec import SweepSpec
from nf_pin.sweep.store import ResultStore

__all__ = ["SweepReport", "SweepRunError", "run_sweep"]


class SweepRunError(NfPinError):
    """The sweep could not run: no cluster, workers without nf-pin, ..."""


@dataclass
class SweepReport:
    """What a sweep did.

    Attributes
    ----------
    out : Path
    total : int
        Points of the spec.
    reused : int
        Points found done in ``out`` (resume) and not run again.
    computed : int
        Points run by this call (ok + diverged + failed).
    ok, diverged, failed : int
        Status counts of the points run by this call.
    not_tracking, over_effort : int
        Of the ``ok`` points run by this call: those that ran to the end but failed to track, and
        those whose torque went above the URDF effort limits (results a user cannot trust).
    pending : int
        Points of the spec still not done (``--limit``, or failed ones to retry).
    compute_s : float
        Seconds from the first point submitted to the last one written.
    setup_s : float
        Seconds of cluster start-up (or connection) and model identification.
    workers : int
        Worker processes used (1 when serial).
    mode : str
        ``local-cluster``, ``scheduler`` or ``serial``.
    files : list of Path
    """

    out: Path
    total: int
    reused: int = 0
    computed: int = 0
    ok: int = 0
    diverged: int = 0
    failed: int = 0
    not_tracking: int = 0
    over_effort: int = 0
    pending: int = 0
    compute_s: float = 0.0
    setup_s: float = 0.0
    workers: int = 0
    mode: str = ""
    files: list = field(default_factory=list)

    @property
    def points_per_minute(self) -> float:
        """Throughput of this call: points computed per minute of computing (set-up excluded)."""
        return 60.0 * self.computed / self.compute_s if self.compute_s > 0 else float("nan")

    def to_dict(self) -> dict:
        """JSON-ready dict of the report.

        Returns
        -------
        dict
            The folder, the point counts, the timings, the workers and mode, the points per minute
            (None when nothing was computed) and the files written.
        """
        return {"out": str(self.out), "total": self.total, "reused": self.reused, "computed": self.computed,
                "ok": self.ok, "diverged": self.diverged, "failed": self.failed,
                "not_tracking": self.not_tracking, "over_effort": self.over_effort, "pending": self.pending,
                "compute_s": self.compute_s, "setup_s": self.setup_s, "workers": self.workers, "mode": self.mode,
                "points_per_minute": self.points_per_minute if self.compute_s > 0 else None,
                "files": [str(f) for f in self.files]}


#: Seconds to wait for a dask scheduler to answer, and for its first worker (``--scheduler-timeout``).
DEFAULT_SCHEDULER_TIMEOUT = 60.0

#: The forms of a scheduler address, for the one-line error.
SCHEDULER_FORMS = "tcp://HOST:PORT (also tls://, ws://, wss://), or HOST:PORT; an IPv6 host in brackets: tcp://[::1]:8786"
_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def scheduler_address(text) -> str:
    """``text`` as a dask scheduler address (``tcp://`` added to ``HOST:PORT``), or a one-line error.

    An empty text, an ``http://`` address (a dashboard's, not a scheduler's), a missing port or a
    malformed host (``tcp://[::1``) is an :class:`~nf_pin.exceptions.InvalidInputError` naming the
    accepted forms (:data:`SCHEDULER_FORMS`).
    """
    raw = str(text)
    s = raw.strip()

    def bad(why: str) -> InvalidInputError:
        return InvalidInputError(f"--scheduler {raw!r} {why}: give a dask scheduler's address, {SCHEDULER_FORMS}")

    if not s:
        raise bad("is empty")
    full = s if "://" in s else f"tcp://{s}"
    try:
        parts = urlsplit(full)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        raise bad(f"is not an address ({exc})") from None
    if parts.scheme not in _SCHEMES:
        why = " (that is a web address, e.g. the dashboard's)" if parts.scheme in ("http", "https") else ""
        raise bad(f"has the protocol {parts.scheme}://, not a dask scheduler's{why}")
    if not host or port is None:
        raise bad("names no host and port")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise bad("has a path or query after the port")
    return full


def run_sweep(spec: SweepSpec, out, *, scheduler: str | None = None, workers: int | None = None, client=None,
              serial: bool = False, force: bool = False, csv: bool = False, limit: int | None = None,
              figure: bool = True, progress: bool | None = None, log: Callable[[str], None] | None = None,
              on_row: Callable[[dict], None] | None = None,
              scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT) -> SweepReport:
    """Run the points of ``spec`` not yet done in ``out`` and write the results table.

    Parameters
    ----------
    spec : SweepSpec
    out : path
        Output folder (created; reopened to resume; refused if made by another spec unless ``force``).
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:8786``); default: a LocalCluster.
    workers : int, optional
        LocalCluster worker processes (default: one per core).
    client : distributed.Client, optional
        Run on this client instead (neither started nor closed here).
    serial : bool
        Run the points one after another in this process (no dask), e.g. to measure the speed-up.
    force : bool
        Take over a folder made by a different spec.
    csv : bool
        Also write ``results.csv``.
    limit : int, optional
        Run at most this many of the points not done (the rest stays for a later run).
    figure : bool
        Write ``summary.png``.
    progress : bool, optional
        Progress output on stderr: a tqdm bar on a terminal, plain lines otherwise (default:
        on); False for none.
    log : callable, optional
        Receives one-line messages (default: print to stderr).
    on_row : callable, optional
        Called on the client with every row as soon as it is written.
    scheduler_timeout : float
        Seconds to wait for the ``scheduler`` to answer, and then for its first worker (finite).

    Returns
    -------
    SweepReport
    """
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    if scheduler is not None:
        scheduler = scheduler_address(scheduler)
    scheduler_timeout = number(scheduler_timeout, "--scheduler-timeout", minimum=0, strict=True, unit="s")
    t_setup = time.perf_counter()
    store = ResultStore.open(out, spec, force=force)
    try:
        return _run_in(store, spec, t_setup, scheduler=scheduler, workers=workers, client=client, serial=serial,
                       csv=csv, limit=limit, figure=figure, progress=progress, log=log, on_row=on_row,
                       scheduler_timeout=scheduler_timeout)
    finally:
        store.close()


def _run_in(store, spec, t_setup, *, scheduler, workers, client, serial, csv, limit, figure, progress, log, on_row,
            scheduler_timeout) -> SweepReport:
    """The body of :func:`run_sweep` once ``store`` is open (and locked)."""
    points = spec.points()
    done = store.done(points)
    pending = [p for p in points if p.point_id not in done]
    if limit is not None:
        pending = pending[:max(0, int(limit))]
    report = SweepReport(out=store.out, total=len(points), reused=len(done))
    if done:
        log(f"resuming in {store.out}: {len(done)} of {len(points)} points already done")

    bar = Progress(len(points), initial=len(done), unit="pt", desc="sweep", interval=2.0,
                   enabled=progress is not False and bool(pending))
    counts = {"ok": 0, "diverged": 0, "failed": 0}
    untrusted = {"not_tracking": 0, "over_effort": 0}

    def finished(row: dict) -> None:
        store.write_row(row)
        counts[row["status"]] = counts.get(row["status"], 0) + 1
        if row["status"] == "ok":
            untrusted["not_tracking"] += row.get("tracking") == "failed to track"
            untrusted["over_effort"] += (row.get("effort_ratio_max") or 0.0) > 1.0
        bar.step(f"point {row.get('index', '')}", failed=counts["failed"], diverged=counts["diverged"])
        if on_row is not None:
            on_row(row)

    def run_all(cl) -> None:  # identification on the client, then every pending point (cl None: here)
        nonlocal pending
        models, errors = sweep_models(pending, store.models, log=log)
        for p in [p for p in pending if p.model_key in errors]:
            finished(failed_row(p, errors[p.model_key]))
        pending = [p for p in pending if p.model_key not in errors]
        report.setup_s = time.perf_counter() - t_setup
        t0 = time.perf_counter()
        if pending:
            _run_points(SerialExecutor() if cl is None else DaskExecutor(cl, retries=2), pending, models, finished)
        report.compute_s = time.perf_counter() - t0

    try:
        if pending and serial:
            report.mode, report.workers = "serial", 1
            run_all(None)
        elif pending:
            with _dask_client(scheduler, workers, client, scheduler_timeout) as (cl, mode):
                _prepare_workers(cl, spec.arm, log, spec.lock_joints, timeout=scheduler_timeout)
                report.mode = mode
                report.workers = len(cl.scheduler_info().get("workers", {}))
                run_all(cl)
    finally:
        bar.close()
        report.ok, report.diverged, report.failed = counts["ok"], counts["diverged"], counts["failed"]
        report.computed = sum(counts.values())
        report.not_tracking, report.over_effort = untrusted["not_tracking"], untrusted["over_effort"]
        table = store.consolidate(points, csv_too=csv)
        report.files = [store.out / "results.parquet"] + ([store.out / "results.csv"] if csv else [])
        statuses = table.column("status").to_pylist()
        report.pending = len(points) - sum(s in ("ok", "diverged") for s in statuses)
    if figure and table.num_rows:
        try:
            report.files.append(summary_figure(spec, table, store.out / "summary.png"))
        except Exception as exc:  # the table is safe; a figure problem must not hide it
            log(f"summary figure not written: {type(exc).__name__}: {exc}")
    return report


def _run_points(executor, pending, models, finished) -> None:
    """Every pending point through the batch runner's ``executor``; each row written as it completes."""
    shared = {key: executor.scatter(m) for key, m in models.items()}
    calls = [(p, shared.get(p.model_key)) for p in pending]

    def done(i: int, value) -> None:
        finished(failed_row(pending[i], str(value)) if isinstance(value, Failure) else value)

    run_batch(calls, fn=run_point, executor=executor, on_result=done,
              keys=[f"sweep-{p.point_id}" for p in pending])


@contextlib.contextmanager
def _dask_client(scheduler, workers, client, timeout: float = DEFAULT_SCHEDULER_TIMEOUT):
    """Yield (client, mode): the given client, one connected to ``scheduler``, or a LocalCluster's."""
    if client is not None:
        yield client, "client"
        return
    from distributed import Client, LocalCluster  # dask.distributed is heavy: loaded only to run on a cluster

    if scheduler:
        cl = _connect(Client, scheduler, timeout)
        try:
            yield cl, "scheduler"
        finally:
            cl.close()
        return
    n = int(workers or os.cpu_count() or 1)
    # The workers start with SIGINT ignored (Python keeps an inherited SIG_IGN): a Ctrl-C reaches the whole
    # process group, and only this process should answer it ("interrupted"), not each worker with a traceback.
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is threading.main_thread() \
        else None
    try:
        # the workers' own logs at CRITICAL: a point's failure reaches the sweep through its future (a row with
        # the error), and a Ctrl-C that closes the scheduler while a worker's heartbeat is on its way makes that
        # worker log "Failed to communicate with scheduler during heartbeat" at ERROR with a traceback (a race in
        # distributed's shutdown, seen once in CI), which is not the user's business
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.CRITICAL)
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    # SIGTERM (kill, a batch system's stop) ends the run as Ctrl-C does: the cluster is closed, the rows
    # written stay, and the command says "interrupted" instead of dying with leaked worker resources.
    term = signal.signal(signal.SIGTERM, _terminate) if old is not None else None
    # The scheduler runs in this process: when a signal ends the workers, its comms log their closing at
    # INFO with a traceback ("Batched Comm Closed"). Only errors are the user's business here.
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        cl = Client(cluster)
        try:
            yield cl, "local-cluster"
        finally:
            cl.close()
    finally:
        cluster.close()
        log.setLevel(level)
        if term is not None:
            signal.signal(signal.SIGTERM, term)


def _terminate(signum, frame) -> None:
    raise KeyboardInterrupt  # the CLI's one line ("interrupted"); the finally blocks close the cluster


def _connect(Client, scheduler: str, timeout: float):
    """A Client of ``scheduler``, within ``timeout`` seconds whatever answers there (a web server's socket
    accepts and then never speaks: dask's own timeout does not end that wait), else a one-line error."""
    box: dict = {}

    def connect() -> None:
        try:
            box["client"] = Client(scheduler, timeout=f"{timeout}s")
        except BaseException as exc:  # handed to the caller below
            box["error"] = exc

    thread = threading.Thread(target=connect, name="nf-pin-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout + 1.0)
    if "client" in box:
        return box["client"]
    if thread.is_alive():
        raise SweepRunError(f"no dask scheduler answered at {scheduler} in {timeout:g} s: is it a running "
                            "scheduler's address (`dask scheduler` prints it)? --scheduler-timeout sets the wait")
    exc = box.get("error")
    text = str(exc).strip().splitlines()[0] if exc is not None and str(exc).strip() else type(exc).__name__
    raise SweepRunError(f"cannot connect to the dask scheduler at {scheduler}: {text}")


def _prepare_workers(client, arm: str, log, lock_joints=(), *, timeout: float = DEFAULT_SCHEDULER_TIMEOUT) -> None:
    """Wait for a first worker; check that the workers run nf-pin and load the arm there once.

    Loading the arm first (URDF parsing, imports: a few seconds per process) keeps set-up out
    of the measured throughput.
    """
    if not client.scheduler_info().get("workers"):
        log(f"the scheduler has no worker yet: waiting up to {timeout:g} s for one "
            "(start `dask worker <scheduler address>`)")
        try:
            client.wait_for_workers(1, timeout=timeout)
        except (TimeoutError, OSError):
            raise SweepRunError(f"no dask worker joined the scheduler in {timeout:g} s: start `dask worker "
                                f"{client.scheduler.address}`, or give a longer --scheduler-timeout") from None
    try:
        client.run(_worker_ready, arm, tuple(lock_joints))
    except Exception as exc:
        raise SweepRunError(f"the dask workers cannot run nf-pin ({type(exc).__name__}: {exc}): install nf-pin "
                            "in the workers' environment") from None


def _worker_ready(arm: str, lock_joints: tuple = ()) -> bool:
    nominal_arm(arm, lock_joints)
    return True
