"""The learning rates capped by the learning loop's Routh condition along the task (``rate_cap``, RateCap).

The cap's bound is checked against the roots of the joint's cubic ``M s^3 + K s^2 + (K r + k_I) s + k_I r``
(numpy.roots: an independent computation of the stability the Routh condition states), the inertia against
Pinocchio's and the model's matrices, and the term's settings through the preset format.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from nf_pin import InvalidInputError, make_controller, paper_scenario
from nf_pin.controllers.nf_accuracy import routh_rate_factors, task_inertia, task_regressor
from nf_pin.controllers.presets import PRESETS
from nf_pin.controllers.settings import NFSettings, RateCap, toml_text


@pytest.fixture(scope="module")
def model(reference_model):
    return reference_model


@pytest.fixture(scope="module")
def arm(two_link):
    return two_link


def _loop_roots(M, K, r, kI):
    return np.roots([M, K, K * r + kI, kI * r])


def _build(arm, model, **options):
    sc = paper_scenario("fig2", arm, duration=20.0)
    return sc, make_controller("nf", arm, scenario=sc, model=model, **options)


def test_the_capped_rates_keep_each_joints_learning_loop_inside_its_routh_bound(arm, model):
    # a low K (K < M r on both joints along fig2): the default rates would destabilise the learning loop
    sc, c = _build(arm, model, K=[20.0, 4.0], r=[36.0, 36.0], rate_scale=1.0)
    rec = c.accuracy["rate_cap"]
    margin = 0.1
    assert rec["margin"] == margin and rec["inertia"] == "arm"
    ratio, factors = np.array(rec["ratio"]), np.array(rec["factors"])
    assert np.all(ratio > margin) and np.allclose(factors, margin / ratio)
    np.testing.assert_allclose(c.rate_factors, factors)
    # the loop's gain along the task, computed here from the law's definition (Eq. (29) with (37))
    qd, vd, _, Y = task_regressor(c, sc.trajectory, window=c.accuracy["task_window"]["window_s"])
    G = c.gamma if c.gamma is not None else np.eye(Y.shape[1])
    gain = np.max(np.einsum("ti,ij,tj->t", Y, G, Y) / (np.abs(Y).max(axis=1) + 0.5))
    M = np.array([np.diag(arm.mass_matrix(q)) for q in qd]).max(axis=0)
    eta_uncapped = c.rate_scale * c.rates
    for j in range(2):
        kI = eta_uncapped[j] * gain
        K, r = float(c.K[j]), float(c.r[j])
        assert np.max(_loop_roots(M[j], K, r, kI).real) > 0  # the uncapped rate: unstable
        assert np.max(_loop_roots(M[j], K, r, kI * factors[j]).real) < 0  # capped: stable ...
        assert np.max(_loop_roots(M[j], K, r, kI * factors[j] / margin * 0.98).real) < 0  # ... below the bound
        assert np.max(_loop_roots(M[j], K, r, kI * factors[j] / margin * 1.02).real) > 0  # unstable above it


def test_no_cap_where_k_is_at_least_m_r(arm, model):
    # K >= M r on both joints along the task (M_11 <= 35.02 + payload-free swing): any rate is stable
    _, c = _build(arm, model, K=[5000.0, 1000.0], r=[12.0, 12.0])
    assert c.accuracy["rate_cap"]["ratio"] == [0.0, 0.0]
    np.testing.assert_array_equal(c.rate_factors, [1.0, 1.0])
    _, off = _build(arm, model, K=[5000.0, 1000.0], r=[12.0, 12.0], rate_cap=False)
    assert "rate_cap" not in off.accuracy
    np.testing.assert_array_equal(off.rates, c.rates)


def test_the_inertia_along_the_task(arm, model):
    sc = paper_scenario("fig2", arm, duration=5.0)
    qd, vd, _ = sc.trajectory.evaluate(np.linspace(0, 5, 1000))
    M = task_inertia(arm, model, qd, vd, samples=100)
    assert M.shape == (100, 2)
    np.testing.assert_allclose(M[3], np.diag(arm.mass_matrix(qd[30])), rtol=1e-12)
    Mm = task_inertia(None, model, qd, vd, samples=100)
    theta = model.firing(model.premise_of(np.concatenate([qd[30:31], vd[30:31]], axis=1)))[0]
    np.testing.assert_allclose(Mm[3], np.diag(np.linalg.inv(np.einsum("i,ijk->jk", theta, model.B_bar))),
                               rtol=1e-10)


def test_routh_factors_are_one_below_the_margin(arm, model):
    _, c = _build(arm, model)
    Y = np.ones((10, c.n_a)) * 1e-6  # almost no excitation: k_I far below any bound
    factors, ratio = routh_rate_factors(c, Y, np.full((3, 2), 1e3), margin=0.5)
    np.testing.assert_array_equal(factors, [1.0, 1.0])
    assert np.all(ratio < 0.5)


def test_the_term_in_the_presets_and_its_checks():
    assert PRESETS["nf"].rate_cap == RateCap(margin=0.1, inertia="arm")
    assert PRESETS["nf-identified"].rate_cap is None  # its model-inertia form lost panda's train tasks
    assert PRESETS["nf-paper"].rate_cap is None
    text = toml_text(PRESETS["nf"].to_dict())
    back = NFSettings.from_dict(tomllib.loads(text))
    assert back.rate_cap == PRESETS["nf"].rate_cap
    for bad in ({"margin": 0.0}, {"margin": -1.0}, {"inertia": "plant"}):
        with pytest.raises(InvalidInputError, match="rate_cap"):
            PRESETS["nf"].override({"rate_cap": bad})
