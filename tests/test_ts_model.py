"""The dynamic T-S model (Eqs. (6)-(9), (11), (16)-(17)) and its least-squares fits (Eq. (10))."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from nf_pin.exceptions import InvalidInputError, ModelFileError, OutputError
from nf_pin.fuzzy import TSModel, fit_consequents
from nf_pin.fuzzy.ts_model import FORMAT_NAME


def random_model(rng, m=3, n=2, *, spread=1.0, width=1.0, bias=True, premise="x"):
    """A T-S model with SPD-ish G_i = B_bar_i and random A_bar_i, b_bar_i."""
    p = 2 * n if premise == "x" else n
    Q = rng.normal(size=(m, n, n))
    B = Q @ np.swapaxes(Q, 1, 2) + n * np.eye(n)  # symmetric positive definite
    return TSModel(centers=spread * rng.normal(size=(m, p)), widths=width * rng.uniform(0.5, 1.5, size=(m, p)),
                   A_bar=rng.normal(size=(m, n, 2 * n)), B_bar=B,
                   b_bar=rng.normal(size=(m, n)) if bias else None, premise=premise)


# ------------------------------------------------------------------ membership and firing, Eqs. (9), (11)
def test_memberships_are_products_of_gaussians():
    rng = np.random.default_rng(1)
    model = random_model(rng)
    z = rng.normal(size=4)
    expected = np.prod(np.exp(-((z - model.centers) ** 2) / model.widths ** 2), axis=1)
    np.testing.assert_allclose(model.memberships(z), expected, rtol=1e-12)


def test_firing_is_vectorized_and_normalised():
    rng = np.random.default_rng(2)
    model = random_model(rng, m=5)
    Z = rng.normal(size=(50, 4)) * 2
    theta = model.firing(Z)
    assert theta.shape == (50, 5)
    np.testing.assert_allclose(theta.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(theta >= 0)
    loop = np.stack([model.firing(z) for z in Z])
    np.testing.assert_allclose(theta, loop, rtol=1e-12, atol=1e-15)
    mu = model.memberships(Z)
    np.testing.assert_allclose(theta, mu / mu.sum(axis=1, keepdims=True), rtol=1e-10)
    assert model.memberships(Z[0]).shape == (5,)


@pytest.mark.parametrize("scale", [1e3, 1e6, 1e150])
def test_firing_far_away_has_no_nan(scale):
    rng = np.random.default_rng(3)
    model = random_model(rng)
    Z = scale * rng.normal(size=(7, 4))
    theta = model.firing(Z)
    assert np.all(np.isfinite(theta)), f"NaN firing at |z| ~ {scale:g}"
    np.testing.assert_allclose(theta.sum(axis=1), 1.0)
    assert np.all(np.isfinite(model.firing(Z[0])))
    assert np.all(np.isfinite(model.acceleration(np.full(4, scale), np.zeros(2))))


def test_premise_q_option():
    rng = np.random.default_rng(4)
    model = random_model(rng, premise="q")
    assert model.p == 2
    x = rng.normal(size=(10, 4))
    np.testing.assert_allclose(model.firing(model.premise_of(x)), model.firing(x[:, :2]))
    # only q matters: changing v does not change theta
    x2 = x.copy()
    x2[:, 2:] += 5.0
    np.testing.assert_allclose(model.firing(model.premise_of(x)), model.firing(model.premise_of(x2)))


# ------------------------------------------------------------------ the model, Eq. (7)
def test_acceleration_vectorized_and_state_derivative():
    rng = np.random.default_rng(5)
    model = random_model(rng)
    X, U = rng.normal(size=(20, 4)), rng.normal(size=(20, 2))
    acc = model.acceleration(X, U)
    theta = model.firing(X)
    per_rule = np.einsum("ijk,tk->tij", model.A_bar, X) + np.einsum("ijk,tk->tij", model.B_bar, U) + model.b_bar
    np.testing.assert_allclose(acc, np.einsum("ti,tij->tj", theta, per_rule), rtol=1e-12)
    np.testing.assert_allclose(acc, np.stack([model.acceleration(x, u) for x, u in zip(X, U)]), rtol=1e-12)
    xd = model.state_derivative(X, U)
    np.testing.assert_array_equal(xd[:, :2], X[:, 2:])  # upper block [0 I] x exactly
    np.testing.assert_allclose(xd[:, 2:], acc)


def test_shape_errors_are_invalid_input():
    rng = np.random.default_rng(6)
    model = random_model(rng)
    with pytest.raises(InvalidInputError):
        model.firing(np.zeros(3))
    with pytest.raises(InvalidInputError):
        model.acceleration(np.zeros(4), np.zeros(3))
    with pytest.raises(InvalidInputError, match="widths"):
        TSModel(centers=model.centers, widths=-model.widths, A_bar=model.A_bar, B_bar=model.B_bar)
    with pytest.raises(InvalidInputError, match="B_bar"):
        TSModel(centers=model.centers, widths=model.widths, A_bar=model.A_bar, B_bar=model.B_bar[:, :1])


# ------------------------------------------------------------------ recovering known consequents
def _data_for(model, rng, N, *, near_centers=False):
    if near_centers:
        idx = rng.integers(model.n_rules, size=N)
        X = model.centers[idx] + 0.3 * rng.normal(size=(N, model.p))
    else:
        X = 1.5 * rng.normal(size=(N, 2 * model.n))
    U = 3.0 * rng.normal(size=(N, model.n))
    return X, U, model.acceleration(X, U)


@pytest.mark.parametrize("bias", [False, True])
def test_global_least_squares_recovers_known_consequents(bias):
    rng = np.random.default_rng(7)
    true = random_model(rng, m=4, spread=1.0, width=1.5, bias=bias)
    X, U, Y = _data_for(true, rng, 500)
    A, B, b = fit_consequents(true.firing(X), X, U, Y, fit="global", bias=bias)
    np.testing.assert_allclose(A, true.A_bar, atol=1e-7)
    np.testing.assert_allclose(B, true.B_bar, atol=1e-7)
    np.testing.assert_allclose(b, true.b_bar, atol=1e-7)


@pytest.mark.parametrize("bias", [False, True])
def test_local_least_squares_recovers_separated_rules(bias):
    # rules far apart relative to their widths: theta is ~crisp where the data are, so each
    # rule's weighted fit sees (almost) its own linear system only
    rng = np.random.default_rng(8)
    true = random_model(rng, m=3, spread=8.0, width=1.0, bias=bias)
    X, U, Y = _data_for(true, rng, 600, near_centers=True)
    A, B, b = fit_consequents(true.firing(X), X, U, Y, fit="local", bias=bias)
    np.testing.assert_allclose(A, true.A_bar, atol=1e-4)
    np.testing.assert_allclose(B, true.B_bar, atol=1e-4)
    np.testing.assert_allclose(b, true.b_bar, atol=1e-4)


def test_ridge_shrinks_and_sample_count_is_checked():
    rng = np.random.default_rng(9)
    true = random_model(rng, m=2)
    X, U, Y = _data_for(true, rng, 200)
    A0, B0, _ = fit_consequents(true.firing(X), X, U, Y)
    A1, B1, _ = fit_consequents(true.firing(X), X, U, Y, ridge=10.0)
    assert np.linalg.norm(B1) < np.linalg.norm(B0)
    with pytest.raises(InvalidInputError, match=r"11 samples are fewer than the 12 parameters"):
        fit_consequents(true.firing(X[:11]), X[:11], U[:11], Y[:11], fit="global")
    with pytest.raises(InvalidInputError, match="ridge"):
        fit_consequents(true.firing(X), X, U, Y, ridge=-1.0)


# ------------------------------------------------------------------ controller quantities, Eqs. (16)-(17), (28)
def test_controller_quantities_and_weights_layout():
    rng = np.random.default_rng(10)
    m, n = 8, 2
    model = random_model(rng, m=m, n=n)
    assert model.neurons == 56
    np.testing.assert_array_equal(model.G, model.B_bar)
    np.testing.assert_allclose(model.G_inv @ model.G, np.broadcast_to(np.eye(n), (m, n, n)), atol=1e-12)
    np.testing.assert_allclose(model.A, np.linalg.solve(model.G, model.A_bar), atol=1e-12)
    np.testing.assert_allclose(model.b, np.linalg.solve(model.G, model.b_bar[:, :, None])[:, :, 0], atol=1e-12)
    W = model.controller_weights()
    assert W.shape == (n, (3 * n + 1) * m) == (2, 56)
    for i in range(m):
        np.testing.assert_array_equal(W[:, i * n:(i + 1) * n], model.G_inv[i])
        np.testing.assert_array_equal(W[:, m * n + 2 * n * i: m * n + 2 * n * (i + 1)], model.A[i])
        np.testing.assert_array_equal(W[:, 3 * n * m + i], model.b[i])
    # W Y with Y = (theta (x) h, theta (x) x, theta) is the blended Eq. (22) right-hand side
    x, h = rng.normal(size=2 * n), rng.normal(size=n)
    theta = model.firing(x)
    Y = np.concatenate([np.kron(theta, h), np.kron(theta, x), theta])
    expected = sum(theta[i] * (model.G_inv[i] @ h + model.A[i] @ x + model.b[i]) for i in range(m))
    np.testing.assert_allclose(W @ Y, expected, rtol=1e-10)


def test_g_report_detects_asymmetric_and_indefinite_G():
    rng = np.random.default_rng(11)
    model = random_model(rng, m=3)
    rep = model.g_report()
    assert rep.symmetric and rep.positive_definite
    assert np.all(rep.asymmetry < 1e-12) and np.all(rep.min_eig_symmetric > 0)

    B = model.B_bar.copy()
    B[1] = B[1] + np.array([[0.0, 2.0], [-2.0, 0.0]])  # skew part: PD symmetric part kept, asymmetric
    rep = TSModel(centers=model.centers, widths=model.widths, A_bar=model.A_bar, B_bar=B).g_report()
    assert not rep.symmetric and rep.positive_definite
    assert rep.symmetric_rules.tolist() == [True, False, True]

    B = model.B_bar.copy()
    B[2] = np.diag([1.0, -0.5])  # symmetric, indefinite
    rep = TSModel(centers=model.centers, widths=model.widths, A_bar=model.A_bar, B_bar=B).g_report()
    assert rep.symmetric and not rep.positive_definite
    assert rep.positive_definite_rules.tolist() == [True, True, False]
    assert rep.min_eig_symmetric[2] == pytest.approx(-0.5)
    json.dumps(rep.to_dict(), allow_nan=False)


def test_g_inverse_vs_m_is_zero_for_the_true_inverse_mass_matrix():
    from nf_pin.arm import Arm

    arm = Arm.load("two_link")
    q = np.array([0.3, -0.7])
    Minv = np.linalg.inv(arm.mass_matrix(q))
    model = TSModel(centers=np.zeros((1, 4)), widths=np.ones((1, 4)), A_bar=np.zeros((1, 2, 4)), B_bar=Minv[None])
    err = model.g_inverse_vs_m(arm, np.concatenate([q, [1.0, 2.0]])[None])
    assert err.max < 1e-12
    # elsewhere M(q) differs (it depends on q2): a single constant rule cannot match it
    err = model.g_inverse_vs_m(arm, np.array([[0.3, 2.0, 0.0, 0.0]]))
    assert err.max > 0.05


# ------------------------------------------------------------------ file format
def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(12)
    model = random_model(rng, m=4, premise="q")
    model.info = {"arm": "two_link", "kappa": 9.8, "fit": "local"}
    path = model.save(tmp_path / "model.npz")
    back = TSModel.load(path)
    for name in ("centers", "widths", "A_bar", "B_bar", "b_bar"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    assert back.premise == "q" and back.info == model.info
    np.testing.assert_array_equal(back.controller_weights(), model.controller_weights())
    assert [p.name for p in tmp_path.iterdir()] == ["model.npz"]  # no temporary file left
    json.dumps(back.to_dict(parameters=True), allow_nan=False)


def test_load_errors(tmp_path):
    with pytest.raises(ModelFileError, match="does not exist"):
        TSModel.load(tmp_path / "missing.npz")
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(b"this is not a zip archive")
    with pytest.raises(ModelFileError, match="not a readable"):
        TSModel.load(bad)
    rng = np.random.default_rng(13)
    model = random_model(rng)
    good = model.save(tmp_path / "good.npz")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ModelFileError):
        TSModel.load(truncated)
    other = tmp_path / "version.npz"
    meta = json.dumps({"format": FORMAT_NAME, "format_version": 99, "n": 2, "n_rules": 3})
    np.savez(other, centers=model.centers, widths=model.widths, A_bar=model.A_bar, B_bar=model.B_bar,
             b_bar=model.b_bar, meta=np.array(meta))
    with pytest.raises(ModelFileError, match="version 99"):
        TSModel.load(other)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(ModelFileError, match="no 'meta'"):
        TSModel.load(foreign)


def test_save_to_unwritable_place_is_output_error(tmp_path):
    model = random_model(np.random.default_rng(14))
    with pytest.raises(OutputError):
        model.save(tmp_path / "no_such_dir" / "model.npz")
    if os.geteuid() != 0:  # root can write anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(OutputError):
                model.save(ro / "model.npz")
        finally:
            ro.chmod(0o700)
