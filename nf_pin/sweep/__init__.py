"""Parameter sweeps on a dask.distributed cluster: spec (TOML), runner, results table, summary figure.

- :func:`load_spec` / :class:`SweepSpec`: the sweep described in a TOML file, validated whole;
- :func:`run_sweep`: run its points on a LocalCluster, an existing cluster, or serially, writing
  one Parquet row per finished point (resumable);
- :func:`run_point`: one point, as a worker runs it;
- :func:`summary_figure`: the last-10 s RMS error heat maps.
"""

from nf_pin.sweep.figure import summary_figure
from nf_pin.sweep.point import run_point
from nf_pin.sweep.runner import SweepReport, SweepRunError, run_sweep
from nf_pin.sweep.spec import PARAMETERS, SweepPoint, SweepSpec, SweepSpecError, load_spec
from nf_pin.sweep.store import ResultStore, table_schema

__all__ = [
    "PARAMETERS", "ResultStore", "SweepPoint", "SweepReport", "SweepRunError", "SweepSpec", "SweepSpecError",
    "load_spec", "run_point", "run_sweep", "summary_figure", "table_schema",
]
