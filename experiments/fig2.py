"""Paper's Fig. 2: the nominal two-link arm.

Writes, through ``nf_pin.reproduce.reproduce`` (the code behind ``nf-pin reproduce``), into
``experiments/out/fig2/``: ``fig2.png`` (the NF controller's tracking error in the paper's layout,
(a) first and (b) last 10 s), ``comparison_fig2.png`` (error norm of every controller),
``torques_fig2.png``, ``metrics.json`` / ``metrics.csv``, ``report.md``, ``fig2.html`` (meshcat
animation of the NF run) and the identified T-S models; prints the RMS table.

    .venv/bin/python experiments/fig2.py [--duration 50] [--out DIR] [--controllers nf pd ...]
"""

import sys

from _common import reproduce_main

if __name__ == "__main__":
    sys.exit(reproduce_main("fig2", __doc__.splitlines()[0], scenarios=("fig2",)))
