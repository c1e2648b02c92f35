"""Paper's Fig. 4: 4 kg extra payload at the tool tip, unknown to the controllers.

Writes, through ``nf_pin.reproduce.reproduce`` (the code behind ``nf-pin reproduce``), into
``experiments/out/fig4/``: ``fig4.png`` (the NF controller's tracking error in the paper's layout,
(a) first and (b) last 10 s), ``comparison_fig4.png`` (error norm of every controller),
``torques_fig4.png``, ``metrics.json`` / ``metrics.csv``, ``report.md``, ``fig4.html`` (meshcat
animation of the NF run) and the identified T-S models; prints the RMS table.

    .venv/bin/python experiments/fig4.py [--duration 50] [--out DIR] [--controllers nf pd ...]
"""

import sys

from _common import reproduce_main

if __name__ == "__main__":
    sys.exit(reproduce_main("fig4", __doc__.splitlines()[0], scenarios=("fig4",)))
