"""The closed-loop free run of a T-S model goes through the one simulator, with the numbers of its own loop.

``tests/data/closed_loop_pins.npz`` holds what the identification's own RK4 loop
(``pipeline._closed_loop`` at commit 96758d6: ``rk4_step`` on ``(model, controller)`` in numpy)
gave on three data runs of the two-link arm (fig2 multisine; fig3 sampled from 2.8 s, the
disturbance on; fig4 with step excitation) and on a model whose ``G_i`` are negated (it runs away
in 0.1 s). :func:`nf_pin.identification.closed_loop.closed_loop_run` runs the model as the
simulator's plant and must give the same states at rtol 1e-12 and the same divergence.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy import TSModel
from nf_pin.identification import IdentificationData
from nf_pin.identification.closed_loop import ModelPlant, closed_loop_run
from nf_pin.identification.data import collect_data

DATA = Path(__file__).resolve().parent / "data"
RUNS = {"fig2": dict(samples=60, seed=3), "fig3_skip": dict(samples=40, scenario="fig3", start_time=2.8, seed=1),
        "fig4_steps": dict(samples=30, scenario="fig4", excitation_signal_kind="steps", seed=2)}


@pytest.fixture(scope="module")
def pins():
    with np.load(DATA / "closed_loop_pins.npz") as npz:
        return {k: npz[k] for k in npz.files}


@pytest.fixture(scope="module")
def model():
    return TSModel.load(DATA / "reference_nf_model.npz")


@pytest.mark.parametrize("tag", sorted(RUNS))
def test_the_closed_loop_run_reproduces_the_identification_loop(tag, pins, model, two_link):
    data = collect_data(two_link, **RUNS[tag])
    t, x, message, t_stop = closed_loop_run(model, data)
    assert message == "" and t_stop is None
    np.testing.assert_allclose(t, pins[f"{tag}/t"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(x, pins[f"{tag}/x"], rtol=1e-12, atol=1e-12 * np.abs(pins[f"{tag}/x"]).max())
    np.testing.assert_allclose(t, data.t, rtol=1e-12)  # the model's states at the data's sample times
    # the model tracks like the arm did (an independent check of what is compared): within 0.1 rad
    assert 1e-4 < np.abs(x[:, :2] - data.q).max() < 0.1


def test_a_runaway_model_is_reported_where_the_loop_stopped(pins, model, two_link):
    bad = dataclasses.replace(model, B_bar=-model.B_bar)  # G_i negative definite: the loop runs away
    data = collect_data(two_link, **RUNS["fig2"])
    t, x, message, t_stop = closed_loop_run(bad, data)
    assert t_stop == pytest.approx(float(pins["diverging/t_left"][0]), rel=1e-12)
    assert message == f"closed-loop free run left the bounds |q| <= 100, |q'| <= 1000 at t = {t_stop:.3g} s"
    np.testing.assert_allclose(x, pins["diverging/x"], rtol=1e-12, atol=1e-12 * np.abs(pins["diverging/x"]).max())
    np.testing.assert_array_equal(t, pins["diverging/t"])


def test_the_model_plant_is_eq7(model):
    plant = ModelPlant(model)
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=4), rng.normal(size=2) * 50
    np.testing.assert_array_equal(plant.forward_dynamics(x[:2], x[2:], u), model.state_derivative(x, u)[2:])
    with pytest.raises(InvalidInputError, match="q0 must have 2 entries"):
        plant.check_vector([1.0, 2.0, 3.0], "q0")


def test_data_without_their_run_are_refused(model):
    data = IdentificationData(t=np.arange(3.0), x=np.zeros((3, 4)), u=np.zeros((3, 2)), xdot=np.zeros((3, 4)))
    with pytest.raises(InvalidInputError, match="collect_data"):
        closed_loop_run(model, data)


def test_the_arm_itself_as_plant_is_what_the_data_recorded(two_link):
    """With the arm's own dynamics in the loop, the simulator gives back the recorded run exactly."""
    data = collect_data(two_link, **RUNS["fig2"])

    class ArmAsModel:  # the arm's ABA behind the model's interface
        n = 2

        def acceleration(self, x, u):
            return two_link.forward_dynamics(x[:2], x[2:], u)

    t, x, message, _ = closed_loop_run(ArmAsModel(), data)
    assert message == ""
    assert np.abs(x[:, :2] - data.q).max() < 1e-6  # RK4 at 2 ms against the data's 1 ms: the step's error only
