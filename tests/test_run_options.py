"""RunOptions: a run's options in one frozen object, each field checked by its rule; simulate's keywords map onto it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nf_pin.controllers import PDController
from nf_pin.exceptions import InvalidInputError
from nf_pin.simulation import RunOptions, paper_scenario, simulate


@pytest.mark.parametrize("field, value, message", [
    ("dt", 0.0, "dt .* > 0"), ("dt", "1ms", "dt .* must be a number"), ("duration", -1.0, "duration"),
    ("record_every", 0, "record_every must be a whole number >= 1"), ("record_every", 2.5, "record_every"),
    ("position_bound", float("nan"), "position_bound"), ("control_period", 0.0, "control_period"),
    ("torque_limit", [1.0, -1.0], "torque limits must be > 0"), ("torque_limit", "urdf", "torque_limit must be"),
    ("noise", -1e-3, "noise"), ("noise_seed", -1, "noise_seed"), ("record_controller_state", "yes", "True or False"),
])
def test_each_field_is_checked_by_its_rule(field, value, message):
    with pytest.raises(InvalidInputError, match=message):
        RunOptions(**{field: value})


def test_the_control_period_is_a_whole_multiple_of_dt():
    assert RunOptions(dt=1e-3, control_period=0.02).hold == 20
    with pytest.raises(InvalidInputError, match="whole multiple of dt = 0.001 s, got 0.0025"):
        RunOptions(dt=1e-3, control_period=0.0025)


@given(dt=st.sampled_from([5e-4, 1e-3, 2e-3]), every=st.integers(1, 50), noise=st.floats(0, 0.1),
       seed=st.integers(0, 2**32), limit=st.one_of(st.none(), st.floats(1e-3, 1e4)),
       period=st.one_of(st.none(), st.integers(1, 20)))
def test_to_dict_round_trips_through_json(dt, every, noise, seed, limit, period):
    opts = RunOptions(dt=dt, record_every=every, noise=noise, noise_seed=seed, torque_limit=limit,
                      control_period=None if period is None else period * dt)
    again = RunOptions(**json.loads(json.dumps(opts.to_dict())))
    assert again == opts
    assert opts.acts_on_plant == (noise > 0 or limit is not None or period is not None)


def test_keywords_and_an_options_object_are_the_same_run(two_link):
    sc = paper_scenario("fig3", two_link, duration=0.3)
    ctrl = PDController(two_link.n, K=[100.0, 80.0], r=12.0)
    a = simulate(sc, ctrl, dt=2e-3, record_every=5, noise=1e-3, noise_seed=4, torque_limit=(300.0, 100.0))
    opts = RunOptions(dt=2e-3, record_every=5, noise=1e-3, noise_seed=4, torque_limit=(300.0, 100.0))
    b = simulate(sc, ctrl, opts)
    c = simulate(sc, ctrl, RunOptions(dt=2e-3, record_every=7), record_every=5, noise=1e-3, noise_seed=4,
                 torque_limit=[300.0, 100.0])  # keywords replace the object's fields
    for other in (b, c):
        np.testing.assert_array_equal(other.q, a.q)
        np.testing.assert_array_equal(other.tau, a.tau)
    assert len(a.t) == 31 and np.abs(a.tau).max(axis=0).tolist() <= [300.0, 100.0]
    with pytest.raises(TypeError, match="unexpected keyword argument.* recrd_every"):
        simulate(sc, ctrl, recrd_every=5)
    with pytest.raises(InvalidInputError, match="torque_limit must be one number > 0 or 2"):
        simulate(sc, ctrl, torque_limit=(1.0, 2.0, 3.0))
