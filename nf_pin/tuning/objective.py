"""The tuning objective: the train tasks' 90th-percentile error, a run that did not track counting as the worst.

Per run, the error is the largest joint's RMS tracking error over the last 10 s
(``max_j Metrics.rms_last10[j]``, rad or m; the whole run when it is shorter). A run that diverged,
failed (raised, or its worker died), failed to track or was not judged
(:func:`~nf_pin.simulation.metrics.tracking_status`) scores :data:`PENALTY`: finite, and far above any
tracking run (tracking needs the RMS error under 0.75 of the reference's amplitude, at most 0.5 rad on the
paper's arms). A trial's value is :func:`objective` of its tasks' errors: the 90th percentile, and where
that is the penalty (more than a tenth of the tasks lost: two of eight) ``PENALTY (1 + lost / n)`` plus the
median of the tracked tasks' errors, so that the sampler still ranks such trials by how many tasks they
lose, then by how well they track the others (without it every trial that loses two of eight tasks is
worth the same 100, and a search from defaults that lose them is a random one).
"""

from __future__ import annotations

import numpy as np

from nf_pin.runner import Failure

__all__ = ["PENALTY", "PERCENTILE", "run_error", "objective"]

#: The error of a run that did not track (rad): 100 rad, two hundred times the largest reference amplitude.
PENALTY = 100.0
#: The percentile of the tasks' errors a trial is judged on.
PERCENTILE = 90.0


def run_error(outcome) -> tuple[float, str]:
    """``(error, status)`` of one run: a :class:`~nf_pin.runner.JobOutcome` or a :class:`~nf_pin.runner.Failure`.

    Parameters
    ----------
    outcome : JobOutcome or Failure or None
        The batch runner's result of the run; a ``Failure`` or None is a failed run.

    Returns
    -------
    error : float
        The largest joint's RMS tracking error over the last 10 s (rad or m), at most
        :data:`PENALTY`; :data:`PENALTY` for a run that failed, did not track or is not finite.
    status : str
        The run's tracking status (``"tracking"`` for a scored run), ``"failed"`` or ``"not finite"``.
    """
    if isinstance(outcome, Failure) or outcome is None:
        return PENALTY, "failed"
    m = outcome.metrics
    if m.status != "tracking":
        return PENALTY, m.status
    err = float(np.max(m.rms_last10))
    if not np.isfinite(err):
        return PENALTY, "not finite"
    return min(err, PENALTY), m.status


def objective(errors) -> float:
    """The 90th percentile (numpy's linear interpolation) of the tasks' errors; where that is
    :data:`PENALTY`, ``PENALTY (1 + lost / n)`` plus the median error of the tracked tasks (module docstring)."""
    e = np.asarray(errors, dtype=float)
    if not e.size:
        return PENALTY
    p = float(np.percentile(e, PERCENTILE))
    if p < PENALTY:
        return p
    tracked = e[e < PENALTY]
    return PENALTY * (1.0 + float(np.sum(e >= PENALTY)) / e.size) + (float(np.median(tracked)) if tracked.size else 0.0)
