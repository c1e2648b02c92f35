"""Consequents pulled toward the nominal arm's local model (issue 13): the fit, its weight, the prior, the verdict.

The fit is held against problems with a known answer (an exact symmetric local system; the prior
itself at an infinite weight), the cross-validation against data that do or do not follow the
prior, and the nominal prior against Pinocchio's analytic RNEA derivatives (not the finite
differences the module uses).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from nf_pin import Arm
from nf_pin.controllers.resolve import resolve
from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.prior import LocalPrior, fit_prior_consequents, select_weight
from nf_pin.identification import identify
from nf_pin.identification.design import NDOF_DESIGN, PAPER_ARM_DESIGN, identification_prior
from nf_pin.identification.prior import nominal_prior
from nf_pin.identification.verdict import model_verdict
from nf_pin.league import LeagueSpec
from nf_pin.tasks import make_suite


def _spd(rng, n):
    L = rng.normal(size=(n, n))
    return L @ L.T + n * np.eye(n)


def _system(seed: int, n: int = 3, N: int = 240):
    """One rule (theta = 1) of an exact inverse-form system u = M q'' + N (x - xc) + c."""
    rng = np.random.default_rng(seed)
    x, y = rng.normal(size=(N, 2 * n)), rng.normal(size=(N, n))
    M, Nm, c = _spd(rng, n), rng.normal(size=(n, 2 * n)), rng.normal(size=n)
    xc = rng.normal(size=2 * n)
    u = y @ M.T + (x - xc) @ Nm.T + c
    return np.ones((N, 1)), x, u, y, (M, Nm, c, xc)


def _prior(M, Nm, c, xc) -> LocalPrior:
    return LocalPrior(center=xc[None], M=M[None], N=Nm[None], bias=c[None])


def _forward(M, Nm, c, xc):
    G = np.linalg.inv(M)
    return -G @ Nm, G, -G @ (c - Nm @ xc)


@pytest.mark.parametrize("seed", range(4))
def test_unweighted_fit_recovers_an_exact_symmetric_system(seed):
    theta, x, u, y, truth = _system(seed)
    rng = np.random.default_rng(100 + seed)
    n = u.shape[1]
    wrong = _prior(_spd(rng, n), rng.normal(size=(n, 2 * n)), rng.normal(size=n), truth[3])  # any prior
    A, B, b = fit_prior_consequents(theta, x, u, y, wrong, 0.0)
    A_t, B_t, b_t = _forward(*truth)
    assert np.allclose(B[0], B_t, atol=1e-8) and np.allclose(A[0], A_t, atol=1e-8) and np.allclose(b[0], b_t)


def test_infinite_weight_returns_the_prior():
    theta, x, u, y, _ = _system(0)
    rng = np.random.default_rng(9)
    n = u.shape[1]
    M0, N0, c0, xc = _spd(rng, n), rng.normal(size=(n, 2 * n)), rng.normal(size=n), rng.normal(size=2 * n)
    A, B, b = fit_prior_consequents(theta, x, u, y, _prior(M0, N0, c0, xc), 1e12)
    A_t, B_t, b_t = _forward(M0, N0, c0, xc)
    assert np.allclose(B[0], B_t, rtol=1e-6, atol=1e-9) and np.allclose(A[0], A_t, rtol=1e-6, atol=1e-8)
    assert np.allclose(b[0], b_t, rtol=1e-6, atol=1e-8)


def test_every_g_is_spd_even_from_an_indefinite_fit():
    """Data of an indefinite 'inertia': the projection floors the eigenvalues at 0.2 lambda_min(M0)."""
    rng = np.random.default_rng(3)
    n, N = 3, 200
    x, y = rng.normal(size=(N, 2 * n)), rng.normal(size=(N, n))
    M_bad = np.diag([2.0, -1.0, 0.5])
    u = y @ M_bad.T
    M0 = np.eye(n)
    _, B, _ = fit_prior_consequents(np.ones((N, 1)), x, u, y, _prior(M0, np.zeros((n, 2 * n)), np.zeros(n),
                                                                   np.zeros(2 * n)), 0.0)
    M_fit = np.linalg.inv(B[0])
    assert np.allclose(M_fit, M_fit.T) and np.min(np.linalg.eigvalsh(M_fit)) == pytest.approx(0.2, rel=1e-9)


def _held_out(truth, seed: int, N: int = 200):
    """Another run of the same exact system (other states and accelerations)."""
    M, Nm, c, xc = truth
    rng = np.random.default_rng(seed)
    n = M.shape[0]
    x, y = rng.normal(size=(N, 2 * n)), rng.normal(size=(N, n))
    u = y @ M.T + (x - xc) @ Nm.T + c
    return np.ones((N, 1)), x, u, y


def test_weight_selection_follows_the_held_out_run():
    theta, x, u, y, truth = _system(1, N=300)
    M, Nm, c, xc = truth
    held = _held_out(truth, 50)
    # the prior is the truth: every weight predicts the held-out run, the tie goes to the strongest pull
    w_true, scores = select_weight(theta, x, u, y, _prior(M, Nm, c, xc), held)
    assert w_true == max(scores) and min(scores.values()) > 0.999
    # a wrong prior (inertia x3): the weakest pull predicts the held-out run best
    w_wrong, scores = select_weight(theta, x, u, y, _prior(3 * M, Nm, c, xc), held)
    assert w_wrong == min(scores) and scores[min(scores)] > 0.999 > scores[max(scores)]


def test_bad_inputs_are_one_line():
    theta, x, u, y, truth = _system(0)
    prior = _prior(*truth)
    with pytest.raises(InvalidInputError, match="prior weight"):
        fit_prior_consequents(theta, x, u, y, prior, -1.0)
    with pytest.raises(InvalidInputError, match="positive definite"):
        fit_prior_consequents(theta, x, u, y, _prior(-truth[0], *truth[1:]), 1.0)
    with pytest.raises(InvalidInputError, match="shape"):
        LocalPrior(center=np.zeros((1, 6)), M=np.zeros((1, 2, 2)), N=np.zeros((1, 3, 6)), bias=np.zeros((1, 3)))
    with pytest.raises(InvalidInputError, match="prior weights"):
        select_weight(theta, x, u, y, prior, (theta, x, u, y), weights=(-1.0,))


def test_nominal_prior_is_the_arms_local_model():
    """M(q_c), n(x_c) and dn/dx against Pinocchio's analytic derivatives (computeRNEADerivatives, q'' = 0)."""
    arm = Arm.load("ur5")
    rng = np.random.default_rng(0)
    n = arm.n
    centers = np.hstack([rng.uniform(-1, 1, size=(3, n)), rng.uniform(-2, 2, size=(3, n))])
    prior = nominal_prior(arm, centers, np.full((5, 3), 1 / 3), np.zeros((5, 2 * n)))
    data = arm.model.createData()
    for i, c in enumerate(centers):
        q, v = c[:n], c[n:]
        dq, dv, _ = (a.copy() for a in pin.computeRNEADerivatives(arm.model, data, q, v, np.zeros(n)))
        assert np.allclose(prior.M[i], arm.mass_matrix(q))
        assert np.allclose(prior.bias[i], pin.rnea(arm.model, data, q, v, np.zeros(n)))
        assert np.allclose(prior.N[i], np.hstack([dq, dv]), atol=1e-6, rtol=1e-5)


def test_nominal_prior_with_q_premise_takes_the_rules_mean_velocity():
    arm = Arm.load("two_link")
    x = np.array([[0.1, 0.2, 1.0, -1.0], [0.3, 0.4, 3.0, 1.0]])
    theta = np.array([[1.0, 0.25], [0.0, 0.75]])
    prior = nominal_prior(arm, x[:2, :2], theta, x, premise="q")
    assert np.allclose(prior.center[0, 2:], [1.0, -1.0]) and np.allclose(prior.center[1, 2:], [2.5, 0.5])


def test_designs_and_settings():
    assert PAPER_ARM_DESIGN.consequent_prior == "none" and NDOF_DESIGN.consequent_prior == "nominal"
    two_link = Arm.load("two_link")
    with pytest.raises(InvalidInputError, match="needs fit='local', bias=True"):
        identify(two_link, consequent_prior="nominal", free_run_check=False)  # identify's defaults: global, no b
    with pytest.raises(InvalidInputError, match="consequent_prior must be one of"):
        identify(two_link, consequent_prior="physics", free_run_check=False)


@pytest.mark.slow  # an identification (4 s on the shared machine)
def test_two_link_default_identification_has_no_prior():
    res = identify(Arm.load("two_link"), rules=8, kappa=4.0, fit="local", bias=True, free_run_check=False,
                   samples=200)
    assert res.settings["consequent_prior"] == "none" and "prior_weight" not in res.settings
    assert "prior" not in model_verdict(res).checks


@pytest.mark.slow  # an identification with the cross-validated prior (3-7 s)
def test_two_link_with_the_prior_is_a_grey_box_model():
    res = identify(Arm.load("two_link"), rules=8, kappa=4.0, fit="local", bias=True, free_run_check=False,
                   samples=200, consequent_prior="nominal")
    assert res.settings["consequent_prior"] == "nominal" and res.g_report.positive_definite
    assert res.settings["prior_weight"] in [float(k) for k in res.settings["prior_selection"]]
    v = model_verdict(res)
    assert v.checks["prior"]["kind"] == "nominal" and v.checks["g_inverse_vs_m"]["independent"] is False
    assert "grey-box" in v.line()


def test_identification_prior_says_which_controllers_models_read_the_nominal_arm():
    """The league's information column: nf's model is grey-box on an n-DOF arm (the design's prior), data-only on
    the paper's arm; nf-identified's is data-only everywhere (``consequent_prior = "none"``), and a preset that
    asks for the prior makes it grey-box; nf-paper's global fit never takes it."""
    two_link, ur5 = Arm.load("two_link"), Arm.load("ur5")
    ident = resolve("nf", ur5).identify.to_dict()
    assert identification_prior(ur5, ident) == "nominal"
    assert identification_prior(two_link, resolve("nf", two_link).identify.to_dict()) == "none"
    for arm in (two_link, ur5):
        assert identification_prior(arm, resolve("nf-identified", arm).identify.to_dict()) == "none"
        assert identification_prior(arm, resolve("nf-paper", arm).identify.to_dict()) == "none"
    grey = {"identify": {"consequent_prior": "nominal"}}
    assert identification_prior(ur5, resolve("nf-identified", ur5, preset=grey).identify.to_dict()) == "nominal"
    spec = LeagueSpec(arm="ur5", tasks=tuple(make_suite(ur5, "test", 1, 0)), controllers=("nf-identified", "nf-paper",
                                                                                          "pd"), n=1)
    assert spec.information() == {"nf-identified": "data", "nf-paper": "data", "pd": "data"}


@pytest.mark.slow  # one n-DOF identification (about 10 s)
def test_the_model_records_the_prior_identification_prior_predicts():
    ur5 = Arm.load("ur5")
    for name, prior in (("nf", "nominal"), ("nf-identified", "none")):
        ident = resolve(name, ur5).identify.to_dict()
        res = identify(ur5, **{k: v for k, v in ident.items() if k != "scenario"}, free_run_check=False,
                       excitation=1.0)
        assert res.settings["consequent_prior"] == identification_prior(ur5, ident) == prior
        assert ("grey-box" in model_verdict(res).line()) == (prior == "nominal")
