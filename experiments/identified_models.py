"""The T-S models ``nf-identified`` starts from on n-DOF arms: which check fails, and the model's inertia.

For each arm: the model of ``nf-identified`` (``NF_IDENTIFIED["identify"]``; the n-DOF design of
``nf_pin/identification/design.py`` fills what it leaves unset), identified once in this process by
:func:`nf_pin.identification.identify` with the checks the verdict of ``nf-pin identify`` reads
(every G_i PD, ``sum theta_i G_i^-1`` vs ``M(q)`` along the validation states, validation VAF per
joint), and the excitation levels the design tried. Then the inertia the controller's gains are
computed from, ``(sum_i theta_i(x_h) G_i)^-1`` at home (:func:`nf_pin.controllers.gains.model_gain_rule`),
against the arm's ``M(q_h)`` (:func:`~nf_pin.controllers.gains.nf_gain_rule`): per joint the ratio of
``M_jj`` (K's inertia), of ``1 / (M^-1)_jj`` (the free inertia that sets the RK4 cap on K) and of K.
Last, the premise coverage on the train split (``nf-pin tasks ARM --split train --n 8 --seed 0``,
never the test split): per joint, the share of each task's reference ``q_d(t)`` outside the range of
``q`` the identification data visited, and the model's torque error along ``q_d`` (Eq. (7) solved for
``u``, :func:`nf_pin.controllers.nf_accuracy.model_torque`) relative to the nominal arm's RNEA.

Writes ``experiments/out/identified_models/models.json``; ``docs/identification.md`` quotes the table.

    nice -n 10 .venv/bin/python experiments/identified_models.py [--arms z1 kinova xarm7 ur10] [--extra JSON]
        [--tasks DIR] [--duration T] [--jobs K]

``--extra '{"rules": 16}'`` overrides identification settings (the trials in docs/identification.md);
``nf-identified`` fits its model to the data alone, and ``--extra '{"consequent_prior": "nominal"}'`` gives
the grey-box models (the n-DOF design's prior) that docs/identification.md's n-DOF section measured.
``--tasks DIR`` takes the coverage tasks from a folder of task files instead of the drawn train split,
``--duration`` the length of reference they are judged over (20 s), ``--jobs`` measures arms in parallel.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from nf_pin.arm import Arm
from nf_pin.atomic import write_atomically
from nf_pin.controllers.gains import model_gain_rule, nf_gain_rule
from nf_pin.controllers.nf_accuracy import model_torque
from nf_pin.controllers.presets import NF_IDENTIFIED
from nf_pin.controllers.trajectory import SinusoidTrajectory
from nf_pin.identification import identify
from nf_pin.identification.verdict import model_verdict
from nf_pin.serialize import dumps
from nf_pin.tasks import load_tasks
from nf_pin.tasks.suite import make_suite

OUT = Path(__file__).parent / "out" / "identified_models"


def task_trajectory(task) -> SinusoidTrajectory:
    r = task.reference
    return SinusoidTrajectory(offset=np.array(r.offset), amplitude=np.array(r.amplitude),
                              omegas=np.array(r.omegas), phases=np.array(r.phases))


def measure(name: str, extra: dict, tasks_dir: Path | None = None, duration: float = 20.0) -> dict:
    arm = Arm.load(name)
    start = time.perf_counter()
    res = identify(arm, free_run_check=False, **{**NF_IDENTIFIED["identify"], **extra})
    wall = time.perf_counter() - start
    model, verdict = res.model, model_verdict(res)
    rm, rt = model_gain_rule(model, arm), nf_gain_rule(arm)  # the same NF ratio and slope on both sides
    q_lo, q_hi = res.data.q.min(axis=0), res.data.q.max(axis=0)
    t = np.arange(0.0, duration, 0.02)
    outside, torque_err = [], []
    tasks = load_tasks(tasks_dir) if tasks_dir is not None else make_suite(arm, "train", 8, seed=0)
    for task in tasks:
        qd, vd, ad = task_trajectory(task).evaluate(t)
        outside.append(np.mean((qd < q_lo) | (qd > q_hi), axis=0))
        tau = np.stack([arm.inverse_dynamics(qd[k], vd[k], ad[k]) for k in range(t.size)])
        err = np.sqrt(np.mean((model_torque(model, qd, vd, ad) - tau) ** 2, axis=0))
        torque_err.append(err / np.sqrt(np.mean(tau ** 2, axis=0)))
    return {"arm": name, "n": arm.n, "extra": extra, "identify_s": wall, "usable": verdict.usable,
            "reasons": verdict.reasons, "rules": model.n_rules,
            "excitation": res.settings.get("excitation"),
            "excitation_selection": res.settings.get("excitation_selection"),
            "prior_weight": res.settings.get("prior_weight"),
            "g_pd": int(np.sum(res.g_report.positive_definite_rules)),
            "g_inverse_vs_m": res.g_inverse_vs_m.mean, "vaf_validation": res.vaf_validation.tolist(),
            "inertia_model": rm.inertia.tolist(), "inertia_arm": rt.inertia.tolist(),
            "inertia_ratio": (rm.inertia / rt.inertia).tolist(),
            "free_inertia_ratio": (rm.free_inertia / rt.free_inertia).tolist(),
            "K_ratio": (rm.K / rt.K).tolist(), "K_bound_model": list(rm.bound), "K_bound_arm": list(rt.bound),
            "data_q_span": (q_hi - q_lo).tolist(),
            "train_outside_data": np.mean(outside, axis=0).tolist(),
            "train_torque_error_median": np.median(np.array(torque_err), axis=0).tolist()}


def fmt(values, digits: int = 2) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--arms", nargs="+", default=["z1", "kinova", "xarm7", "ur10"])
    p.add_argument("--extra", default="{}", help="identification settings overriding NF_IDENTIFIED's (JSON)")
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--tasks", type=Path, default=None,
                   help="task files for the coverage (default: nf-pin tasks ARM --split train --n 8 --seed 0)")
    p.add_argument("--duration", type=float, default=20.0, help="seconds of each task's reference judged (20)")
    p.add_argument("--jobs", type=int, default=1, help="arms measured in parallel processes (1)")
    args = p.parse_args()
    extra = json.loads(args.extra)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = list(pool.map(measure, args.arms, [extra] * len(args.arms), [args.tasks] * len(args.arms),
                             [args.duration] * len(args.arms)))
    for name, r in zip(args.arms, rows):
        print(f"== {name} (n = {r['n']}, {r['rules']} rules, identified in {r['identify_s']:.0f} s): "
              f"{'usable' if r['usable'] else 'NOT usable'}; excitation {r['excitation']:g} "
              f"(selection {r['excitation_selection']}), prior weight {r['prior_weight']}")
        for line in r["reasons"]:
            print(f"   reason: {line}")
        print(f"   G_i PD {r['g_pd']}/{r['rules']}; G^-1 vs M {100 * r['g_inverse_vs_m']:.0f} %; "
              f"validation VAF ({fmt(r['vaf_validation'], 3)})")
        print(f"   M_jj at home: model ({fmt(r['inertia_model'], 4)}), arm ({fmt(r['inertia_arm'], 4)})")
        print(f"   ratio model / arm: M_jj ({fmt(r['inertia_ratio'])}); 1/(M^-1)_jj ({fmt(r['free_inertia_ratio'])}); "
              f"K ({fmt(r['K_ratio'])}); K bound model {r['K_bound_model']}, arm {r['K_bound_arm']}")
        print(f"   train split: share of q_d outside the data's q range ({fmt(r['train_outside_data'])}); "
              f"median relative torque error of the model along q_d ({fmt(r['train_torque_error_median'])})")
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomically(args.out / "models.json", dumps(rows))
    print(f"wrote {args.out / 'models.json'}")


if __name__ == "__main__":
    main()
