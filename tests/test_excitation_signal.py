"""The identification's excitation signal (``identify(excitation_signal=...)``, docs/identification.md,
"Excitation signal").

In closed loop the PD answers a slow multisine before a 20 ms sample sees it: along the xArm7's light
direction (joints 1 and 3 nearly coaxial at home, ``(M^{-1})_{11}`` about 100) the torque at the samples
is then a function of the state, and the least squares cannot tell ``B_i`` from ``A_i``. Levels held over
each sampling period are unanswered at the sample that sees them. The model's ``M^{-1}`` at home is
compared here with Pinocchio's, computed independently of the identification.
"""

from __future__ import annotations

import numpy as np
import pytest

from nf_pin.arm import Arm
from nf_pin.controllers.presets import NF_IDENTIFIED
from nf_pin.controllers.search_space import search_space
from nf_pin.controllers.settings import IdentifySettings
from nf_pin.controllers.trajectory import paper_trajectory
from nf_pin.exceptions import InvalidInputError
from nf_pin.identification import identify


def _home_inverse_inertia(model, arm) -> tuple[np.ndarray, np.ndarray]:
    """diag of ``sum_i theta_i(x_h) B_bar_i`` and of Pinocchio's ``M^{-1}(q_h)`` at the trajectory's home."""
    q_h = np.asarray(paper_trajectory(arm).offset, dtype=float)
    theta = model.firing(model.premise_of(np.concatenate([q_h, np.zeros_like(q_h)]))).reshape(-1)
    return np.diag(np.einsum("i,ijk->jk", theta, model.B_bar)), np.diag(np.linalg.inv(arm.mass_matrix(q_h)))


@pytest.mark.slow
def test_held_levels_identify_the_xarm7s_light_joints_the_multisine_does_not():
    """~10 s: nf-identified's data-only fit at excitation 1.0 on the xArm7: with the multisine the model's
    ``(M^{-1})_{jj}`` at home on joints 1 and 3 is below 2 % of the arm's; with held levels it is 0.3-2x on
    every joint and every ``G_i`` is positive definite."""
    arm = Arm.load("xarm7")
    base = {**NF_IDENTIFIED["identify"], "excitation": 1.0}
    ratios = {}
    for signal in ("multisine", "steps"):
        res = identify(arm, free_run_check=False, **{**base, "excitation_signal": signal})
        assert res.model.info["excitation_signal"] == signal
        model_diag, arm_diag = _home_inverse_inertia(res.model, arm)
        ratios[signal] = model_diag / arm_diag
        if signal == "steps":
            assert res.g_report.positive_definite
    assert np.all(ratios["multisine"][[0, 2]] < 0.02), ratios["multisine"]
    assert np.all((ratios["steps"] > 0.3) & (ratios["steps"] < 2.0)), ratios["steps"]


def test_the_signal_is_a_named_setting_checked_where_it_is_given():
    """The identify table takes ``multisine`` or ``steps`` and nothing else; every variant defaults to the
    multisine, and ``nf-pin tune`` chooses the signal for ``nf-identified``; a two-link identification records it."""
    assert IdentifySettings().excitation_signal == "multisine"
    assert NF_IDENTIFIED["identify"]["excitation_signal"] == "multisine"
    choice = next(o for o in search_space("nf-identified") if o.option == "identify.excitation_signal")
    assert choice.choices == ("multisine", "steps")
    assert not any(o.option == "identify.excitation_signal" for o in search_space("nf"))
    with pytest.raises(InvalidInputError, match="excitation_signal"):
        IdentifySettings.from_dict({"excitation_signal": "chirp"})
    with pytest.raises(InvalidInputError, match="excitation_signal must be one of multisine, steps"):
        identify(Arm.load("two_link"), excitation_signal="chirp")
    res = identify(Arm.load("two_link"), excitation_signal="steps", samples=200, free_run_check=False)
    assert res.model.info["excitation_signal"] == "steps"
    assert "steps excitation" in res.model.info["training"]
