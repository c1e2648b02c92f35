"""Issue 12: quick sweep of the composite law's settings on the compiled path (fig2/3/4 as `nf-pin simulate`).

    nice -n 10 .venv/bin/python experiments/composite_sweep.py --scenarios fig4 --duration 50 \\
        '{"composite": {"kappa": 100}}' ...

Each argument is a JSON dict of `make_controller("nf", ...)` options (on the default variant); one JSON line per
(options, scenario): first-10 s and last-10 s RMS (rad), peak torque, sum of squares of the last 10 s.
"""

from __future__ import annotations

import json
import time

import numpy as np
from _common import parser

from nf_pin import Arm, make_controller, paper_scenario, simulate, tracking_metrics


def main() -> None:
    ap = parser("composite_sweep", __doc__.splitlines()[0])
    ap.add_argument("options", nargs="+", metavar="JSON", help='make_controller("nf", ...) options, e.g. '
                    '\'{"composite": {"kappa": 100}}\' (one line of output per options and scenario)')
    a = ap.parse_args()
    scen, dur = a.scenarios, a.duration
    try:
        args = [json.loads(o) for o in a.options]
    except json.JSONDecodeError as exc:
        ap.error(f"an option is not JSON: {exc}")
    arm = Arm.load(a.arm)
    for opts in args:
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
