"""Paper's Fig. 3: a constant 100 N m disturbance at both joints from t >= 3 s.

Writes, through ``nf_pin.reproduce.reproduce`` (the code behind ``nf-pin reproduce``), into
``experiments/out/fig3/``: ``fig3.png`` (the NF controller's tracking error in the paper's layout,
(a) first and (b) last 10 s), ``comparison_fig3.png`` (error norm of every controller),
``torques_fig3.png``, ``metrics.json`` / ``metrics.csv``, ``report.md``, ``fig3.html`` (meshcat
animation of the NF run) and the identified T-S models; prints the RMS table.

    .venv/bin/python experiments/fig3.py [--duration 50] [--out DIR] [--controllers nf pd ...]
"""

import sys

from _common import reproduce_main

if __name__ == "__main__":
    sys.exit(reproduce_main("fig3", __doc__.splitlines()[0], scenarios=("fig3",)))
