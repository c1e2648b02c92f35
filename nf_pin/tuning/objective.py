"""The tuning objective: the train tasks' 90th-percentile error, a run that did not track counting as the worst.

Per run, the error is the largest joint's RMS tracking error over the last 10 s
(``max_j Metrics.rms_last10[j]``, rad or m; the whole run when it is shorter). A run that diverged,
failed (raised, or its worker died), failed to track or was not judged
(:func:`~nf_pin.simulation.metrics.tracking_status`) scores :data:`PENALTY`: finite, so that the
sampler can still rank trials by how many tasks they lose, and far above any tracking run (tracking
needs the RMS error under 0.75 of the reference's amplitude, at most 0.5 rad on the paper's arms).
A trial's value is :func:`objective` of its tasks' errors.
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
    """The 90th percentile (numpy's linear interpolation) of the tasks' errors."""
    e = np.asarray(errors, dtype=float)
    return float(np.percentile(e, PERCENTILE)) if e.size else PENALTY
