"""Issue 12: quick sweep of the composite law's settings on the compiled path (fig2/3/4 as `nf-pin simulate`).

    PYTHONPATH=. nice -n 10 .venv/bin/python experiments/composite_sweep.py '{"composite": {"kappa": 100}}' ...

Each argument is a JSON dict of `make_controller("nf", ...)` options (on the default variant); one JSON line per
(options, scenario): first-10 s and last-10 s RMS (rad), peak torque, sum of squares of the last 10 s.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from nf_pin import Arm, make_controller, paper_scenario, simulate, tracking_metrics


def main() -> None:
    args = sys.argv[1:]
    scen = ["fig2", "fig3", "fig4"]
    dur = 50.0
    while args and args[0].startswith("--"):
        key, val = args.pop(0).split("=", 1)
        if key == "--scen":
            scen = val.split(",")
        elif key == "--dur":
            dur = float(val)
    arm = Arm.load("two_link")
    for a in args:
        opts = json.loads(a)
        for s in scen:
            sc = paper_scenario(s, arm, duration=dur)
            c = make_controller("nf", arm, scenario=sc, **opts)
            t0 = time.perf_counter()
            res = simulate(sc, c, record_every=10)
            m = tracking_metrics(res)
            last = np.asarray(m.rms_last10)
            print(json.dumps({"opts": opts, "scenario": s, "first": [float(f"{x:.3g}") for x in m.rms_first10],
                              "last": [float(f"{x:.3g}") for x in last], "ss": float(f"{np.sum(last ** 2):.3g}"),
                              "peak": [round(float(x)) for x in np.max(np.abs(res.tau), axis=0)],
                              "div": bool(res.diverged), "t_end": round(float(res.t[-1]), 2),
                              "wall": round(time.perf_counter() - t0, 1)}), flush=True)


if __name__ == "__main__":
    main()
