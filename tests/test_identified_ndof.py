"""The grey-box T-S models of n-DOF arms (``nf-identified``'s settings with the n-DOF design's consequent prior
toward the nominal arm, ``consequent_prior = "nominal"``; ``nf-identified`` itself now fits the data alone):
checks, inertia at home, premise coverage.

Pins what docs/identification.md ("nf-identified on n-DOF arms") measures: on the UR10 the model is
usable and its inertia at home is the arm's within a few per cent; on the Kinova every G_i is PD and
its inertia at home is within a factor 2.2 of the arm's, the check that fails is the validation VAF
alone, and the train split's references lie mostly outside the joint range the identification data
visited. The model's inertia is recomputed here from its arrays, independently of
:func:`~nf_pin.controllers.gains.model_gain_rule`.
"""

from __future__ import annotations

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.controllers.gains import model_gain_rule
from nf_pin.controllers.presets import NF_IDENTIFIED
from nf_pin.controllers.trajectory import SinusoidTrajectory, paper_trajectory
from nf_pin.identification import identify
from nf_pin.identification.verdict import MIN_VAF, model_verdict
from nf_pin.tasks.suite import make_suite


def _identified(name: str):
    arm = Arm.load(name)
    return arm, identify(arm, free_run_check=False, **{**NF_IDENTIFIED["identify"], "consequent_prior": "nominal"})


def _home_inertia(model, arm) -> tuple[np.ndarray, np.ndarray]:
    """``(sum_i theta_i(x_h) B_bar_i)^-1`` at the trajectory's home, and the arm's ``M(q_h)``."""
    q_h = np.asarray(paper_trajectory(arm).offset, dtype=float)
    theta = model.firing(model.premise_of(np.concatenate([q_h, np.zeros_like(q_h)]))).reshape(-1)
    inv_m = np.einsum("i,ijk->jk", theta, model.B_bar)
    return np.linalg.inv(0.5 * (inv_m + inv_m.T)), arm.mass_matrix(q_h)


@pytest.mark.slow
def test_ur10_model_is_usable_and_its_inertia_at_home_is_the_arms():
    """~10 s: the UR10's model passes every check; M_jj at home within 10 % of the arm's on every joint."""
    arm, res = _identified("ur10")
    assert model_verdict(res).usable
    M_model, M_arm = _home_inertia(res.model, arm)
    ratio = np.diag(M_model) / np.diag(M_arm)
    assert np.all((ratio > 0.9) & (ratio < 1.1)), ratio
    np.testing.assert_allclose(model_gain_rule(res.model, arm).inertia, np.diag(M_model), rtol=1e-9)


@pytest.mark.slow
def test_kinova_model_fails_on_vaf_alone_and_its_references_leave_the_data():
    """~20 s: Kinova: G_i all PD, inertia at home within 0.4-1.3 x the arm's, only the VAF check fails, and
    more than half of every joint's train-split reference lies outside the data's q range."""
    arm, res = _identified("kinova")
    verdict = model_verdict(res)
    assert res.g_report.positive_definite and not verdict.usable
    assert len(verdict.reasons) == 1 and verdict.reasons[0].startswith("validation VAF below")
    assert 0.8 < float(np.min(res.vaf_validation)) < MIN_VAF
    assert res.g_inverse_vs_m.mean < 0.15
    M_model, M_arm = _home_inertia(res.model, arm)
    ratio = np.diag(M_model) / np.diag(M_arm)
    assert np.all((ratio > 0.4) & (ratio < 1.3)), ratio
    assert not np.allclose(ratio, 1.0, atol=0.05)  # the model's own inertia, not the arm's copied
    lo, hi = res.data.q.min(axis=0), res.data.q.max(axis=0)
    t = np.arange(0.0, 20.0, 0.05)
    outside = []
    for task in make_suite(arm, "train", 8, seed=0):
        r = task.reference
        qd, _, _ = SinusoidTrajectory(offset=np.array(r.offset), amplitude=np.array(r.amplitude),
                                      omegas=np.array(r.omegas), phases=np.array(r.phases)).evaluate(t)
        outside.append(np.mean((qd < lo) | (qd > hi), axis=0))
    assert np.all(np.mean(outside, axis=0) > 0.5), np.mean(outside, axis=0)
