"""
A sweep heat map
================

``nf-pin sweep SPEC.toml`` runs a grid of payloads, disturbances, gains, ... on a Dask cluster
and writes one Parquet row per point and a summary heat map. Here a small grid (3 payloads × 3
disturbances, two controllers, 6-s runs on the fig3 base scenario) runs **serially** in this
process so that the page builds in seconds; the same spec runs on a LocalCluster or a remote
scheduler unchanged (:doc:`/sweep`). The spec is the TOML file's content as a dict.
"""

# %%
import tempfile
from pathlib import Path

import pyarrow.parquet as pq

from nf_pin.sweep import SweepSpec, run_sweep

spec = SweepSpec.from_dict({
    "name": "gallery",
    "arm": "two_link",
    "scenario": "fig3",
    "duration": 6.0,
    "controllers": ["pd", "slotine-li"],
    "parameters": {
        "payload": {"start": 0.0, "stop": 8.0, "num": 3},  # kg at the tool, unknown to the controllers
        "disturbance": [0.0, 100.0, 200.0],  # N m at every joint, from t = 3 s
    },
    "figure": {"x": "payload", "y": "disturbance"},
})
print(f"{len(spec.points())} points")

out = Path(tempfile.mkdtemp(prefix="nf-pin-sweep-"))
report = run_sweep(spec, out / "sweep", serial=True, progress=False)
print(report)

# %%
# The results table (one row per point): the RMS of ‖q − q_d‖ over the last window (the last
# 10 s of a run; here the whole 6-s run) and each run's status.
table = pq.read_table(out / "sweep" / "results.parquet")
for row in table.select(["controller", "payload", "disturbance", "status", "rms_last10_norm"]).to_pylist():
    print(f"{row['controller']:11s} payload {row['payload']:4.1f} kg  disturbance {row['disturbance']:5.1f} N m  "
          f"{row['status']:4s} {row['rms_last10_norm']:.3g} rad")

# %%
# The summary heat map the sweep wrote (``summary.png``, by :func:`nf_pin.sweep.summary_figure`).
import matplotlib.image

from nf_pin.visual import figure_style, new_figure

image = matplotlib.image.imread(out / "sweep" / "summary.png")
with figure_style():
    fig, axes = new_figure(1, 1, height=6.4 * image.shape[0] / image.shape[1])
    axes[0, 0].imshow(image)
    axes[0, 0].set_axis_off()

# %%
# The sweep's folder was a temporary one.
import shutil

shutil.rmtree(out)
