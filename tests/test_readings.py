"""The readings of issue 11 (docs/readings.md): each option checked against an independent computation.

- identification: Eq. (12) as printed by explicit loops; the inverse fit recovers the parameters
  of (22) from data made by them; the G_i positive-definite count and the sum theta G_i^-1 vs M
  error of the literal and the default fits held in bands;
- controller: the running-sup rate norm; the ``ts_model`` x-hat against ``TSModel.acceleration``
  of the model the weights came from (a second code path); the compiled kernel equals the
  readable law for every reading (as ``tests/test_kernels.py`` does for the default ones), and a
  closed-loop run agrees through both paths;
- runs: the literal reading on fig2 (bounded, not tracking) in a band; the default NF controller
  with an identified (not oracle) model against PD; the Lyapunov function (A.1) non-increasing
  outside the residual set along a run, and the check failing for the sign-flipped law;
- ``nf-pin readings --json`` rows and ``nf-pin simulate --json`` settings.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nf_pin import NFAdaptiveController, TSModel, make_controller, paper_scenario, simulate
from nf_pin.controllers.base import Reference
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.nf_adaptive import RATE_NORMS, XHAT_DYNAMICS, nf_law, ts_model_acceleration
from nf_pin.controllers.registry import NF_DEFAULT, NF_PAPER
from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.fit import fit_inverse_consequents, premise_parameters
from nf_pin.identification import identify
from nf_pin.simulation import lyapunov_along, simulate_recording

DATA = Path(__file__).resolve().parent / "data"


def _model(rng, m=3, n=2, same=False, premise="x"):
    p = 2 * n if premise == "x" else n
    centers = rng.normal(size=(m, p))
    widths = rng.uniform(0.5, 2.0, size=(m, p))
    B = np.stack([np.eye(n) * rng.uniform(0.5, 2) + 0.1 * rng.normal(size=(n, n)) for _ in range(m)])
    A = rng.normal(size=(m, n, 2 * n))
    b = rng.normal(size=(m, n))
    if same:
        B[:], A[:], b[:] = B[0], A[0], b[0]
    return TSModel(centers=centers, widths=widths, A_bar=A, B_bar=B, b_bar=b, premise=premise)


def _law(c, q, v, qd, vd, ad, xhat, W, y_sup=None):
    return nf_law(q, v, qd, vd, ad, xhat, W, c.W0, c.centers, c.inv_widths, c.r, c.r0, c.K, c.rate_scale * c.rates,
                  c.sigma, c.premise == "plant", c.premise_q_only, c._learn, rate_norm=c.rate_norm,
                  y_sup=y_sup, xhat_dynamics=c.xhat_dynamics)


# ------------------------------------------------------------------------------ identification
def test_printed_width_formula_divides_outside_the_root():
    """Eq. (12) as typeset, delta = kappa sqrt(sum mu (z - c)^2) / sum mu, by explicit loops."""
    rng = np.random.default_rng(0)
    z = rng.normal(size=(60, 3))
    U = rng.dirichlet(np.ones(4), size=60).T  # (m, N), columns sum to 1 like a GK partition
    c, d = premise_parameters(z, U, 9.8, width_formula="printed")
    _, d_root = premise_parameters(z, U, 9.8, width_formula="root")
    for i in range(4):
        for j in range(3):
            ci = sum(U[i, t] * z[t, j] for t in range(60)) / sum(U[i])
            num = np.sqrt(sum(U[i, t] * (z[t, j] - ci) ** 2 for t in range(60)))
            assert c[i, j] == pytest.approx(ci, rel=1e-12)
            assert d[i, j] == pytest.approx(9.8 * num / sum(U[i]), rel=1e-12)
            assert d_root[i, j] == pytest.approx(9.8 * num / np.sqrt(sum(U[i])), rel=1e-12)
    with pytest.raises(InvalidInputError, match="width_formula"):
        premise_parameters(z, U, 9.8, width_formula="typeset")


@pytest.mark.parametrize("fit", ["global", "local"])
def test_inverse_fit_recovers_the_parameters_of_eq_22(fit):
    """Data made exactly by u = sum theta_i (G_i^-1 q'' - A_i x - b_i): the fit gives them back."""
    rng = np.random.default_rng(1)
    true = _model(rng, m=1 if fit == "local" else 3)
    N = 300
    X = rng.normal(size=(N, 4))
    Y = rng.normal(size=(N, 2))
    theta = true.firing(X)
    Ginv, A, b = true.G_inv, true.A, true.b
    U = np.einsum("ti,tij->tj", theta, np.einsum("ijk,tk->tij", Ginv, Y) - np.einsum("ijk,tk->tij", A, X) - b)
    A_bar, B_bar, b_bar = fit_inverse_consequents(theta, X, U, Y, fit=fit, bias=True)
    fitted = TSModel(centers=true.centers, widths=true.widths, A_bar=A_bar, B_bar=B_bar, b_bar=b_bar)
    np.testing.assert_allclose(fitted.controller_weights(), true.controller_weights(), rtol=1e-8, atol=1e-8)


def test_bad_identification_readings_are_refused_before_any_work(two_link):
    for kwargs in ({"width_formula": "typeset"}, {"fit_target": "backward"}):
        with pytest.raises(InvalidInputError, match=next(iter(kwargs))):
            identify(two_link, **kwargs)


@pytest.mark.slow
def test_g_i_and_g_inverse_vs_m_of_the_literal_and_default_fits(two_link):
    """two_link, seed 0 (measured): the literal fit (nf-paper) has 5 of 8 G_i positive definite and
    sum theta_i G_i^-1 off M(q) by 65 % on average; the root width formula alone 2 of 8 and 98 %
    (the two width readings are told apart); nf-pin's default fit 8 of 8 and 9 %."""
    lit = identify(two_link, free_run_check=False, **NF_PAPER["identify"])
    root = identify(two_link, free_run_check=False, **dict(NF_PAPER["identify"], width_formula="root"))
    dflt = identify(two_link, free_run_check=False, **NF_DEFAULT["identify"])
    assert int(lit.g_report.positive_definite_rules.sum()) in (4, 5, 6)
    assert 0.45 < lit.g_inverse_vs_m.mean < 0.85
    # without excitation the validation is the next window of the same run (a second seed would repeat
    # the training data): the literal fit explains its training window but not the next one
    assert "after the training window" in lit.settings["validation"]
    assert min(lit.vaf_train) > 0.98 and 0.4 < min(lit.vaf_validation) < 0.7 and max(lit.vaf_validation) < 0.9
    assert int(root.g_report.positive_definite_rules.sum()) <= 3
    assert root.g_inverse_vs_m.mean > 0.9
    assert int(dflt.g_report.positive_definite_rules.sum()) == 8
    assert dflt.g_inverse_vs_m.mean < 0.2


# ------------------------------------------------------------------------------ controller readings
def test_ts_model_xhat_is_the_forward_ts_system_driven_by_u_i():
    """Eq. (20): x-hat'' from the weights equals TSModel.acceleration(x-hat, u_I) of the model the
    weights came from (a second code path), and differs from the reference -h-hat."""
    rng = np.random.default_rng(2)
    model = _model(rng)
    c = NFAdaptiveController(model, bias0="model", xhat_dynamics="ts_model")
    W = model.controller_weights()
    for _ in range(5):
        q, v, qd, vd, ad = (rng.normal(size=2) for _ in range(5))
        xhat = rng.normal(size=4)
        u, xdot, _ = _law(c, q, v, qd, vd, ad, xhat, W)
        uI = u + c.K * (c.r * (q - xhat[:2]) + (v - xhat[2:]))
        np.testing.assert_allclose(xdot[2:], model.acceleration(xhat, uI), rtol=1e-9, atol=1e-9)
        c.xhat_dynamics = "reference"
        _, xref, _ = _law(c, q, v, qd, vd, ad, xhat, W)
        c.xhat_dynamics = "ts_model"
        assert np.max(np.abs(xdot[2:] - xref[2:])) > 1e-3 * np.max(np.abs(xref[2:]))


def test_ts_model_xhat_equals_the_reference_when_the_rules_agree():
    """With identical rules the blends of G_i and G_i^-1 are inverse: Eq. (23) then holds exactly."""
    rng = np.random.default_rng(3)
    model = _model(rng, same=True)
    W = model.controller_weights()
    qd, vd, ad = (rng.normal(size=2) for _ in range(3))
    xhat = rng.normal(size=4)
    theta = model.firing(xhat)
    r, r0 = np.full(2, 12.0), np.full(2, 0.12)
    S0 = r * (xhat[:2] - qd) + (xhat[2:] - vd)
    hhat = r * (xhat[2:] - vd) + r0 * S0 - ad
    Y = np.concatenate([np.outer(theta, hhat).ravel(), np.outer(theta, xhat).ravel(), theta])
    np.testing.assert_allclose(ts_model_acceleration(W, theta, xhat, -(W @ Y)), -hhat, rtol=1e-10, atol=1e-10)


def test_sup_rate_norm_is_the_running_maximum_of_the_euclidean_norm():
    """eta_1 recovered from W' = eta Se Y^T (sigma = 0) at a large |Y| then a small one."""
    rng = np.random.default_rng(4)
    model = _model(rng)
    rates = {}
    for norm in RATE_NORMS:
        c = NFAdaptiveController(model, rate_norm=norm, rate_scale=1.0, sigma=0.0)
        ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
        z = c.initial_state(np.zeros(2), np.zeros(2), ref)
        out = []
        for scale in (3.0, 0.1):
            z = z.copy()
            z[:4] = scale * np.array([1.0, -1.0, 2.0, 0.5])
            q = z[:2] + 0.01
            _, dz = c.evaluate(0.0, q, z[2:4], ref, z)
            sig = c.signals(q[None], z[2:4][None], np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)), z[None])
            Se, Y = sig["Se"][0], sig["Y"][0]
            out += [dz[4:].reshape(2, -1)[0, -1] / (Se[0] * Y[-1]), np.linalg.norm(Y), np.max(np.abs(Y))]
        rates[norm] = out
    c1 = 222.5
    s = rates["sup"]
    assert s[0] == pytest.approx(c1 / (s[1] + 0.5), rel=1e-9)
    assert s[4] < s[1] and s[3] == pytest.approx(c1 / (s[1] + 0.5), rel=1e-9)  # the first |Y| persists
    assert rates["l2"][3] == pytest.approx(c1 / (rates["l2"][4] + 0.5), rel=1e-9)
    assert rates["max_entry"][3] == pytest.approx(c1 / (rates["max_entry"][5] + 0.5), rel=1e-9)
    # initial_state starts the supremum afresh
    c = NFAdaptiveController(model, rate_norm="sup")
    c._y_sup[0] = 1e9
    c.initial_state(np.zeros(2), np.zeros(2), Reference(np.zeros(2), np.zeros(2), np.zeros(2)))
    assert c._y_sup[0] == 0.0


def test_bad_controller_readings_are_refused():
    model = _model(np.random.default_rng(5))
    for kwargs in ({"rate_norm": "linf"}, {"xhat_dynamics": "plant"}, {"W0": "random"}):
        with pytest.raises(InvalidInputError, match=next(iter(kwargs))):
            NFAdaptiveController(model, **kwargs)
    c = NFAdaptiveController(model, W0="zero")
    assert c.W0_choice == "zero" and not np.any(c.W0)


def test_nf_paper_is_the_literal_reading_and_nf_keeps_its_own(two_link):
    oracle = TSModel.load(DATA / "reference_nf_model.npz")
    paper = make_controller("nf-paper", two_link, model=oracle, force=True)  # a model identified for nf
    assert (paper.rate_norm, paper.xhat_dynamics, paper.W0_choice, paper.xhat0, paper.rate_scale, paper.bias0) == \
        ("sup", "ts_model", "initial", "plant", 1.0, "zero")
    assert NF_PAPER["identify"] == {"rules": 8, "kappa": 9.8, "fit": "global", "bias": False,
                                    "consequent_weights": "gaussian", "width_formula": "printed",
                                    "fit_target": "forward", "excitation": 0.0, "excitation_signal": "multisine"}
    dflt = make_controller("nf", two_link, model=oracle, force=True)
    assert (dflt.rate_norm, dflt.xhat_dynamics) == ("max_entry", "reference")
    s = paper.settings()
    assert set(s) == {"controller", "identify"}
    names = {"rate_norm", "xhat_dynamics", "xhat0", "premise", "sigma", "W0", "bias0", "rate_scale"}
    assert names <= set(s["controller"])


# ------------------------------------------------------------------------------ kernel == readable law
def _kernel_once(c, q, v, ref, z, p):
    """One evaluation through the kernel ``law`` with the given (persistent) params, at stage 1, half-step 1."""
    ker = c.kernel()
    n = q.size
    x = np.concatenate([q, v, z if ker.encode is None else ker.encode(z)])  # the kernel's coordinates
    R = np.zeros((3, 4, n))
    R[1] = np.stack([ref.q, ref.v, ref.a, np.zeros(n)])
    B = np.full(buffer_size(n, x.size), np.nan)
    _, Xs, K, U, _ = stage_buffers(B, n)
    Xs[:] = x
    ker.law(1, 1, B, R, np.zeros(0), p)
    dz = K[1, 2 * n:].copy()
    return U[1].copy(), dz if ker.decode is None else ker.decode(dz)


def _reading_controllers():
    rng = np.random.default_rng(21)
    models = (TSModel.load(DATA / "reference_nf_model.npz"), TSModel.load(DATA / "reference_nf_model_panda.npz"),
              _model(rng, m=4, n=3), _model(rng, m=3, n=2, premise="q"))
    out = []
    for k, model in enumerate(models):
        for norm in RATE_NORMS:
            for dyn in XHAT_DYNAMICS:
                for premise in ("nf", "plant"):
                    c = NFAdaptiveController(model, premise=premise, sigma=0.05, rate_scale=0.3, rate_norm=norm,
                                             xhat_dynamics=dyn, W0="zero" if k % 2 else "initial",
                                             rates=rng.uniform(50, 300, size=model.n))
                    out.append(c)
    return out


@pytest.mark.parametrize("c", _reading_controllers(),
                         ids=lambda c: f"n{c.n}m{c.m}-{c.rate_norm}-{c.xhat_dynamics}-{c.premise}-{c.W0_choice}")
def test_the_nf_kernel_is_nf_law_for_every_reading(c):
    """Kernel against nf_law at seeded random states and weights, the running sup carried by both
    (the kernel in its params, the law in its y_sup), and against evaluate."""
    n = c.n
    rng = np.random.default_rng(7)
    p = c.kernel().params
    y_sup = np.zeros(1)
    c.initial_state(np.zeros(n), np.zeros(n), Reference(np.zeros(n), np.zeros(n), np.zeros(n)))
    for trial in range(5):
        q, v, qd, vd, ad = (rng.normal(size=n) for _ in range(5))
        xhat = rng.normal(size=2 * n) * (0.2 if trial % 2 else 1.0)  # the sup is not always the current |Y|
        W = c.W_init * (1 + 0.1 * rng.normal(size=c.W_init.shape))
        u, xhat_dot, W_dot = _law(c, q, v, qd, vd, ad, xhat, W, y_sup)
        z = np.concatenate([xhat, W.ravel()])
        uk, dz = _kernel_once(c, q, v, Reference(qd, vd, ad), z, p)
        ue, dze = c.evaluate(0.0, q, v, Reference(qd, vd, ad), z)
        where = f"trial {trial}"
        np.testing.assert_allclose(uk, u, rtol=1e-12, atol=1e-10 * np.abs(u).max(), err_msg=where)
        np.testing.assert_allclose(dz[:2 * n], xhat_dot, rtol=1e-11, atol=1e-11 * np.abs(xhat_dot).max(),
                                   err_msg=where)
        np.testing.assert_allclose(dz[2 * n:], W_dot.ravel(), rtol=1e-12, atol=1e-12 * np.abs(W_dot).max(),
                                   err_msg=where)
        np.testing.assert_allclose(dze, dz, rtol=1e-11, atol=1e-11 * np.abs(dz).max(), err_msg=where)
        np.testing.assert_allclose(ue, uk, rtol=1e-12, atol=1e-10 * np.abs(u).max(), err_msg=where)
        if c.rate_norm == "sup":
            assert p.state[0] == pytest.approx(y_sup[0], rel=1e-13) and c._y_sup[0] == y_sup[0] > 0


class _Evaluated(NFAdaptiveController):
    """The same controller without its kernel: the simulator then calls evaluate."""

    def kernel(self):
        return None


@pytest.mark.parametrize("rate_norm, xhat_dynamics", [("sup", "ts_model"), ("l2", "reference")])
def test_compiled_and_evaluated_runs_agree_for_the_readings(two_link, rate_norm, xhat_dynamics):
    """The running sup lives in the kernel's params and in the controller: a closed-loop run (1 s of
    fig2) gives the same trajectory through either path."""
    model = TSModel.load(DATA / "reference_nf_model.npz")
    sc = paper_scenario("fig2", two_link, duration=1.0)
    kw = dict(rate_norm=rate_norm, xhat_dynamics=xhat_dynamics, xhat0="plant", rate_scale=1.0)
    fast, slow = simulate(sc, NFAdaptiveController(model, **kw)), simulate(sc, _Evaluated(model, **kw))
    assert not fast.diverged and not slow.diverged
    np.testing.assert_allclose(fast.q, slow.q, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(fast.final_state, slow.final_state, rtol=1e-8, atol=1e-10)


def test_gain_condition_of_a_ts_model_run_needs_its_recorded_states(two_link):
    """Under xhat_dynamics="ts_model" x-hat has no closed form: V_max from a plain result is refused with
    one line, and a result with its controller states gives the RecordedRun's value."""
    from nf_pin.simulation import v_max_along

    model = TSModel.load(DATA / "reference_nf_model.npz")
    sc = paper_scenario("fig2", two_link, duration=0.3)
    c = NFAdaptiveController(model, xhat_dynamics="ts_model", xhat0="plant")
    with pytest.raises(InvalidInputError, match="record_controller_state"):
        v_max_along(c, simulate(sc, c))
    recorded = simulate(sc, c, record_controller_state=True)
    assert v_max_along(c, recorded) == pytest.approx(v_max_along(c, simulate_recording(sc, c)), rel=1e-12)
    reference = NFAdaptiveController(model, xhat0="plant")  # closed form and recorded states agree
    assert v_max_along(reference, simulate(sc, reference)) == pytest.approx(
        v_max_along(reference, simulate_recording(sc, reference)), rel=1e-8)


# ------------------------------------------------------------------------------ runs
@pytest.mark.slow
def test_the_literal_reading_is_bounded_but_does_not_track_fig2(two_link):
    """nf-paper (every point literal, identified model) on fig2 for 50 s: no divergence, but the
    last-10 s RMS above PD's (0.185, 0.071) rad on every joint, with torques of tens of kN m
    (measured (0.288, 0.461) rad, 1.6e4 N m). The loop is chaotic under the literal x-hat
    dynamics: models equal to this one up to 1e-13 to 1e-8 relative gave (0.680, 0.452), (0.552, 2.31)
    and (2.73, 1.32) rad, and so do two compilations of the law: the same model gave (3.14, 4.79) rad with
    the kernels compiled into an empty numba cache and (0.347, 1.36) with those of a cache filled by earlier
    runs, on the same machine and code (2026-12-25). The band holds them all, and seeds 1 and 2 (norms 3.1, 3.0
    rad), not a reading that tracks (xhat_dynamics="reference": (0.121, 0.050), below PD) or diverges
    (rate_norm="max_entry": 11.1 s)."""
    sc = paper_scenario("fig2", two_link, duration=50.0)
    res = simulate(sc, make_controller("nf-paper", two_link, scenario=sc))
    pd = simulate(sc, make_controller("pd", two_link, scenario=sc))
    late, late_pd = res.t >= 40.0, pd.t >= 40.0
    rms = np.sqrt(np.mean(res.error[late] ** 2, axis=0))
    rms_pd = np.sqrt(np.mean(pd.error[late_pd] ** 2, axis=0))
    assert not res.diverged
    assert 0.4 < np.linalg.norm(rms) < 10.0, rms
    assert np.all(rms > rms_pd), (rms, rms_pd)
    assert 5e3 < np.max(np.abs(res.tau)) < 1e6


@pytest.mark.slow
def test_the_default_controller_with_an_identified_model_beats_pd(two_link):
    """nf (nf-pin's default) with the model identified on the arm (not the oracle) on fig4 for 20 s:
    last-10 s RMS below PD's on both joints."""
    sc = paper_scenario("fig4", two_link, duration=20.0)
    nf = make_controller("nf", two_link, scenario=sc)
    assert nf.model.info.get("arm") == "two_link" and nf.model.info.get("fit") == "local"
    res = simulate(sc, nf)
    pd = simulate(sc, make_controller("pd", two_link, scenario=sc))
    late = res.t >= 10.0
    rms = np.sqrt(np.mean(res.error[late] ** 2, axis=0))
    rms_pd = np.sqrt(np.mean(pd.error[pd.t >= 10.0] ** 2, axis=0))
    assert not res.diverged
    assert np.all(rms < 0.8 * rms_pd), (rms, rms_pd)


def _lyapunov_windows(c, sc, window: float = 2.0):
    """V of (A.1) along a run (true W: the least-squares fit), and over windows of ``window`` s from
    every sample where V lies outside the residual set: the fraction of windows in which V grew,
    the fraction of samples with dV/dt > 0 there, and V(end) / V(0). The residual set is the
    sublevel set {V <= V_res} the run ends in (V_res = the largest V over its last quarter), as
    (A.8), V' <= -(P/P_max) V + gamma, describes it."""
    run = simulate_recording(sc, c, dt=2e-3, record_every=5)
    assert not run.result.diverged
    L = lyapunov_along(c, run, W_ref="fit")
    t, V = L.t, L.total
    k = int(round(window / (t[1] - t[0])))
    v_res = V[t >= 0.75 * t[-1]].max()
    outside = V[:-k] > 1.05 * v_res
    grew = (V[k:] - V[:-k])[outside] > 0
    dV = np.gradient(V, t)[:-k][outside]
    return float(outside.mean()), float(grew.mean()), float((dV > 0).mean()), float(V[-1] / V[0])


@pytest.mark.slow
def test_lyapunov_function_outside_the_residual_set(two_link):
    """(A.8) along a 10 s fig2 run of the oracle NF controller (x-hat(0) = x(0), rates x 0.1).

    Measured: V leaves the residual set for good (V(end) = 0.2 V(0)) and over 2 s windows it falls
    in 95 % of the windows that start outside the set, but dV/dt > 0 at 45 % of those samples: the
    pointwise V' <= 0 the proof claims does not hold on this arm ((30) fails, and (A.2) drops
    d/dt eta^-1 although (37) makes eta vary: docs/controller.md Sec. 9, items 7-8). The
    sign-flipped learning law makes V grow (x 15 in 10 s), so the check tells the law from its flip."""
    oracle = TSModel.load(DATA / "reference_nf_model.npz")
    sc = paper_scenario("fig2", two_link, duration=10.0)
    c = NFAdaptiveController(oracle, bias0="model", rate_scale=0.1, xhat0="plant")
    frac, grew, pointwise, ratio = _lyapunov_windows(c, sc)
    assert frac > 0.3  # the check covers a third of the run, not a few samples
    assert grew < 0.1, grew
    assert 0.3 < pointwise < 0.6, pointwise
    assert ratio < 0.3, ratio
    flipped = NFAdaptiveController(oracle, bias0="model", rate_scale=0.1, xhat0="plant")
    flipped._learn = -1.0
    run = simulate_recording(sc, flipped, dt=2e-3, record_every=5)
    L = lyapunov_along(flipped, run, W_ref="fit")
    assert L.total[-1] > 5 * L.total[0], (L.total[0], L.total[-1])


# ------------------------------------------------------------------------------ CLI
def _cli(*args, env_cache):
    env = {"NF_PIN_CACHE": str(env_cache), "PATH": "/usr/bin:/bin"}
    return subprocess.run([sys.executable, "-m", "nf_pin.cli.main", *args], capture_output=True, text=True,
                          env=env, timeout=600)


@pytest.mark.slow
def test_cli_readings_json_rows_and_simulate_settings(tmp_path):
    out = _cli("readings", "two_link", "--scenarios", "fig2", "--duration", "1", "--readings", "paper",
               "rate_norm=max_entry", "--json", "--quiet", "--out", str(tmp_path / "r"), env_cache=tmp_path)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [r["reading"] for r in rows] == ["paper", "rate_norm=max_entry", "pd (baseline)"]
    assert set(rows[0]) == {"reading", "settings", "scenario", "diverged", "t_diverged", "rms_first10", "rms_last10",
                            "tau_max"}
    assert rows[0]["settings"]["controller"]["rate_norm"] == "sup"
    assert rows[1]["settings"]["controller"]["rate_norm"] == "max_entry"
    assert {"readings.csv", "readings.md", "readings.png"} <= {p.name for p in (tmp_path / "r").iterdir()}
    bad = _cli("readings", "two_link", "--readings", "nonsense", env_cache=tmp_path)
    assert bad.returncode == 2 and "unknown reading" in bad.stderr and "Traceback" not in bad.stderr
    sim = _cli("simulate", "two_link", "--controller", "nf-paper", "--duration", "0.5", "--json", env_cache=tmp_path)
    s = json.loads(sim.stdout)["settings"]
    assert s["controller"] == "nf-paper" and s["rate_norm"] == "sup" and s["xhat_dynamics"] == "ts_model"
    assert s["identify"]["width_formula"] == "printed" and s["identify"]["excitation"] == 0.0
    assert s["composite"] is False and s["warmup"] is False  # the paper's law has none of the added terms


def test_report_verdict_on_the_method_as_written():
    """report.md's verdict for nf-paper against PD: each scenario classified from the metrics."""
    from types import SimpleNamespace

    from nf_pin.report import _as_written

    def m(s, c, rms, diverged=False):
        return SimpleNamespace(scenario=s, controller=c, rms_last10=rms, diverged=diverged, tau_max=[2e4, 5e3],
                               duration=50.0, window=10.0, t_diverged=36.8 if diverged else None, message="")

    runs = [m("fig2", "nf-paper", [0.68, 0.45]), m("fig2", "pd", [0.185, 0.071]),
            m("fig3", "nf-paper", [9.0, 9.0], True), m("fig3", "pd", [0.126, 0.073]),
            m("fig4", "nf-paper", [0.1, 0.05]), m("fig4", "pd", [0.289, 0.129])]
    v = _as_written({(r.scenario, r.controller): r for r in runs})
    assert v["verdict"] == ("does not hold: bounded but does not track in fig2; diverged in fig3; "
                            "tracks better than PD in fig4")
    assert "0.68, 0.45" in v["evidence"] and "36.8" in v["evidence"]
    good = _as_written({(r.scenario, r.controller): r for r in runs[4:]})
    assert good["verdict"] == "holds"
    assert _as_written({})["verdict"] == "not run"
