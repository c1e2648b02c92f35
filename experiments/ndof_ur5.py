"""n-DOF demonstration: the NF controller identified and run on the UR5 (6 DOF).

The arm comes from example-robot-data; the scenarios are the paper's Figs. 2-4 carried over to
it (nf_pin.simulation.paper_scenario: the trajectory (31) per joint about the home
configuration, the Fig. 3 disturbance capped at 20 % of each joint's effort limit, 4 kg at the
tool for Fig. 4). Gains are the arm's defaults (nf_pin.controllers.gains: K_j = 12.78 M_jj,
r = 12, learning rates scaled with K). Runs through nf_pin.reproduce.reproduce: writes the
NF figure per scenario (paper's layout), the comparison with the baselines, torques, metrics,
report.md, meshcat animations (figN.html) and the identified T-S models into
experiments/out/ndof_ur5/, and prints the table and the identification quality.

    .venv/bin/python experiments/ndof_ur5.py [--duration 50] [--out DIR] [--controllers nf pd ...]
"""

import sys

from _common import reproduce_main

CONTROLLERS = ("nf", "nf-paper", "pd", "pd-gravity", "computed-torque", "slotine-li", "rbf-nn")

if __name__ == "__main__":
    sys.exit(reproduce_main("ndof_ur5", __doc__.splitlines()[0], arm="ur5", controllers=CONTROLLERS))
