"""The NF task quantities are fitted over the run's own reference, and the law's stiffness is checked at build.

- :func:`reference_period` (hypothesis): a reference of sinusoids at integer multiples of a frequency gives its
  true period, incommensurate frequencies give none (then the window is the run);
- the window of a train task at frequency scale ~0.6 is ``2 pi / scale``, and the whitened Gamma fitted on it
  keeps its normalisation (``mean Y^T Gamma_w Y = mean |Y|^2``) along the whole run, where the old fixed
  window ``[0, 2 pi)`` misses it by orders of magnitude;
- the composite memory term's rate along ``Y_d`` against an independent computation, the findings'
  measurement (docs/robust_nf_findings.md) reproduced in a band, the build-time cap of kappa, and the
  simulator's refusal of a step outside RK4's stability region;
- a 30 s run of the default ``nf`` on that task (it diverged at 6.9 s with the ``[0, 2 pi)`` window).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nf_pin import Arm, InvalidInputError, make_controller, paper_scenario, simulate, tracking_metrics
from nf_pin.cli.main import main
from nf_pin.controllers.nf_accuracy import (
    KAPPA_MARGIN,
    MAX_TASK_SAMPLES,
    REFERENCE_DT,
    block_values,
    reference_period,
    task_gamma,
    task_regressor,
    task_samples,
    task_window,
)
from nf_pin.controllers.trajectory import SinusoidTrajectory
from nf_pin.tasks.suite import make_suite

RK4 = 2.785


@pytest.fixture(scope="module")
def arm():
    return Arm.load("two_link")


@pytest.fixture(scope="module")
def task(arm):
    """Train task 001 of ``nf-pin tasks two_link --split train --n 12 --seed 0`` (frequency scale 0.599)."""
    return make_suite(arm, "train", 12, 0)[1]


@pytest.fixture(scope="module")
def run30(arm, task):
    scenario = task.scenario(arm, duration=30.0)
    return scenario, make_controller("nf", arm, scenario=scenario, preset={})


def sinusoids(omegas) -> SinusoidTrajectory:
    omegas = np.asarray(omegas, dtype=float)
    n = omegas.shape[0]
    return SinusoidTrajectory(offset=np.zeros(n), amplitude=np.full(n, 0.3), omegas=omegas,
                              phases=np.zeros_like(omegas))


# ------------------------------------------------------------------ the common period
@settings(max_examples=80, deadline=None)
@given(w0=st.floats(0.05, 8.0), ks=st.lists(st.integers(1, 40), min_size=2, max_size=6),
       slack=st.floats(1.0, 20.0))
def test_a_periodic_reference_gives_its_true_period(w0, ks, slack):
    true = 2 * math.pi / (w0 * math.gcd(*ks))
    omegas = np.array(ks, dtype=float).reshape(-1, 2) if len(ks) % 2 == 0 else np.array([ks], dtype=float)
    traj = sinusoids(w0 * omegas)
    assert reference_period(traj, true * slack) == pytest.approx(true, rel=1e-9)
    window, record = task_window(traj, true * slack)
    assert window == pytest.approx(true, rel=1e-9) and record["kind"] == "period"
    # a run shorter than the period: the whole run
    assert reference_period(traj, 0.9 * true) is None
    assert task_window(traj, 0.9 * true) == (0.9 * true, pytest.approx(task_window(traj, 0.9 * true)[1]))
    assert task_window(traj, 0.9 * true)[1]["kind"] == "run"


IRRATIONAL = (math.sqrt(2) - 1, math.pi - 3, math.e - 2, (math.sqrt(5) - 1) / 2, math.sqrt(3) - 1)


@settings(max_examples=60, deadline=None)
@given(w0=st.floats(0.1, 5.0), k=st.integers(1, 6), irr=st.sampled_from(IRRATIONAL),
       periods=st.floats(0.2, 100.0))
def test_incommensurate_frequencies_give_the_runs_duration(w0, k, irr, periods):
    """Up to 100 periods of the slowest sinusoid: none of these ratios is within PERIOD_TOLERANCE of a fraction
    with denominator <= 100 (their best: 70 sqrt 2 ~ 99 to 5e-3 cycles, 7 pi ~ 22 to 9e-3)."""
    duration = periods * 2 * math.pi / w0
    traj = sinusoids([[w0, w0 * (k + irr)], [2 * w0, 3 * w0]])
    assert reference_period(traj, duration) is None
    window, record = task_window(traj, duration)
    assert window == duration and record["kind"] == "run" and record["duration_s"] == duration


def test_the_paper_reference_keeps_its_2pi_window_and_sampling(arm):
    traj = paper_scenario("fig2", arm).trajectory
    assert reference_period(traj, 50.0) == 2 * math.pi  # exactly: fig2/3/4 keep their numbers
    assert task_samples(2 * math.pi) == 1257
    assert task_samples(1e4) == MAX_TASK_SAMPLES  # a long run: the stride grows, the cost does not
    window, record = task_window(traj, None)  # no run known: the reference's period, and it says so
    assert window == 2 * math.pi and record["duration_s"] is None and "not known" in record["note"]
    c = make_controller("nf", arm, preset={})
    rec = c.parameters()["accuracy"]["task_window"]
    assert rec["window_s"] == 2 * math.pi and rec["duration_s"] is None and rec["samples"] == 1257


# ------------------------------------------------------------------ the run's window on a slow task
def test_the_window_of_a_slow_task_is_its_period_and_gamma_holds_along_the_run(arm, task, run30):
    scale = task.reference.omegas[0][0]  # the file's frequencies, rounded to 6 digits: 3 x 0.599357 != 1.798072
    assert 0.55 < scale < 0.65
    scenario, c = run30
    rec = c.parameters()["accuracy"]["task_window"]
    assert rec["kind"] == "period" and rec["window_s"] == pytest.approx(2 * math.pi / scale, rel=1e-12)
    assert rec["duration_s"] == 30.0 and rec["samples"] == round(rec["window_s"] / 5e-3)
    # the law's whitened Gamma without its bias-block gain, along the whole 30 s run (5 ms apart)
    Gw = c.gamma - np.diag(block_values(c, (0.0, 0.0, 30.0)))
    Y_run = task_regressor(c, scenario.trajectory, window=30.0, samples=6000)[3]
    ratio = np.mean(np.einsum("ti,ij,tj->t", Y_run, Gw, Y_run)) / np.mean(np.sum(Y_run ** 2, axis=1))
    assert 0.8 < ratio < 1.25  # 30 s = 2.86 periods: exact over whole periods, near 1 over the run
    Y_2p = task_regressor(c, scenario.trajectory, window=2 * rec["window_s"], samples=2 * rec["samples"])[3]
    exact = np.mean(np.einsum("ti,ij,tj->t", Y_2p, Gw, Y_2p)) / np.mean(np.sum(Y_2p ** 2, axis=1))
    assert exact == pytest.approx(1.0, rel=1e-6)
    # the fixed [0, 2 pi) window's Gamma misses the run by orders of magnitude
    G_old = task_gamma(c, task_regressor(c, scenario.trajectory)[3], eps=1e-3)
    old = np.mean(np.einsum("ti,ij,tj->t", Y_run, G_old, Y_run)) / np.mean(np.sum(Y_run ** 2, axis=1))
    assert old > 20


def composite_rate(c, Y, gamma_c) -> float:
    """kappa lambda_max(mean(Y Y^T) Gamma_c) / beta, beta the memory's forgetting rate (1/s), from scratch:
    the largest eigenvalue of the symmetric Gamma_c^1/2 R Gamma_c^1/2."""
    R = Y.T @ Y / len(Y)
    w, V = np.linalg.eigh(gamma_c)
    half = V @ np.diag(np.sqrt(w)) @ V.T
    return c.composite["kappa"] * np.linalg.eigvalsh(half @ R @ half)[-1] / c.composite["memory"]


def memory_peak_rate(c, Y, window: float) -> float:
    """kappa max_t lambda_max(R(t) Gamma_c), R' = -beta R + Y Y^T integrated sample by sample (trapezoid-free
    exact decay, one sample at a time) over 4 periods from R = 0, the peak over the last one, read every 10th."""
    h, beta = window / len(Y), c.composite["memory"]
    L = np.linalg.cholesky(c.gamma_c)
    Z = Y @ L  # lambda(R Gamma) = lambda(L^T R L)
    R = np.zeros((Y.shape[1],) * 2)
    peak = 0.0
    for p in range(4):
        for k, z in enumerate(Z):
            R = math.exp(-beta * h) * R + h * np.outer(z, z)
            if p == 3 and k % 10 == 0:
                peak = max(peak, np.linalg.eigvalsh(R)[-1])
    return c.composite["kappa"] * peak


def test_the_composite_rate_along_the_run_is_the_findings_measurement(arm, task, run30):
    """docs/robust_nf_findings.md, task 001: "composite memory rate x dt" 1.04 with Gamma whitened over the run,
    54.3 with the [0, 2 pi) window, computed with R = mean(Y Y^T) x memory (memory read as 1 / beta). The law
    integrates R' = -beta R + Y Y^T with beta = memory = 1.5 /s, and its memory follows the local excitation:
    the recorded rate is the peak of that R(t) (1.28 here), the mean-memory one is theirs / memory^2."""
    scenario, c = run30
    st_ = c.parameters()["accuracy"]["stiffness"]
    rec = c.parameters()["accuracy"]["task_window"]
    Y = task_regressor(c, scenario.trajectory, window=rec["window_s"])[3]
    assert st_["composite_rate_mean"] == pytest.approx(composite_rate(c, Y, c.gamma_c), rel=1e-8)
    assert st_["composite_rate"] == pytest.approx(memory_peak_rate(c, Y, rec["window_s"]), rel=0.02)
    m2 = c.composite["memory"] ** 2
    assert 0.9 < st_["composite_rate_mean"] * REFERENCE_DT * m2 < 1.3  # the findings' convention: 1.04
    assert 1.0 < st_["composite_rate_dt_ref"] < KAPPA_MARGIN * RK4  # 1.28: under the cap
    assert not st_["composite_kappa_capped"] and st_["composite_kappa_used"] == 135.0
    # the old window: the same rate with Gamma whitened over [0, 2 pi), along the run
    Y_run = task_regressor(c, scenario.trajectory, window=30.0, samples=6000)[3]
    G_old = task_gamma(c, task_regressor(c, scenario.trajectory)[3], eps=1e-3, bias_gain=30.0)
    assert 40 < composite_rate(c, Y_run, G_old) * REFERENCE_DT * m2 < 70  # the findings: 54.3
    # the learning law's largest integral gain, max_t max_j eta_j rf_j Y^T Gamma Y (the findings: 1.03e6 /s
    # with the old window; the run's window brings it to 1.6e3 /s under the default's gain rule on every arm,
    # no per-joint rate factor: measured 1579 /s)
    c_max = np.max(c.rate_scale * c.rates * c.rate_factors)
    law = c_max * np.max(np.einsum("ti,ij,tj->t", Y, c.gamma, Y) / (np.max(np.abs(Y), axis=1) + 0.5))
    assert st_["law_rate"] == pytest.approx(law, rel=1e-9)
    assert 1e3 < st_["law_rate"] < 3e3


@pytest.mark.slow  # four 8 s runs of fig2
def test_rk4s_edge_is_where_the_recorded_composite_rate_puts_it(arm):
    """The recorded rate is the one RK4 sees: at two kappas (the cap's and 0.7 of it) a run with composite_rate x dt
    = 2.3 tracks as the one at a small step does, one at 3.1 diverges (measured: the mean-memory rate would put
    the edge at 0.9-1.2, not at 2.785)."""
    sc = paper_scenario("fig2", arm, duration=8.0)
    for kappa in (2000.0, 300.0):
        comp = {"lam": 100.0, "kappa": kappa, "gamma": "law", "memory": 1.5, "onset": (1.0, 3.0), "scale": "warmup"}
        c = make_controller("nf", arm, scenario=sc, preset={}, composite=comp)
        rate = c.parameters()["accuracy"]["stiffness"]["composite_rate"]
        with pytest.raises(InvalidInputError):
            simulate(sc, c, dt=3.1 / rate)
        assert not simulate(sc, c, dt=2.3 / rate).diverged
        c.check_step = lambda dt: None  # past the refusal: the run it refuses does diverge
        assert simulate(sc, c, dt=3.1 / rate, refine=1).diverged  # at that step (no second run)


def test_kappa_is_capped_at_build_for_rk4_and_recorded(arm, task, run30):
    scenario, c = run30
    rate_per_kappa = c.parameters()["accuracy"]["stiffness"]["composite_rate"] / 135.0
    asked = 4.0 * RK4 / REFERENCE_DT / rate_per_kappa  # 4 x RK4's limit at 1 ms
    composite = {"lam": 100.0, "kappa": asked, "gamma": "law", "memory": 1.5, "onset": (1.0, 3.0), "scale": "warmup"}
    strong = make_controller("nf", arm, scenario=scenario, preset={}, composite=composite)
    st_ = strong.parameters()["accuracy"]["stiffness"]
    assert st_["composite_kappa_capped"] and st_["composite_kappa_asked"] == pytest.approx(asked)
    used = asked * KAPPA_MARGIN / 4.0
    assert st_["composite_kappa_used"] == pytest.approx(used, rel=1e-9) and strong.composite["kappa"] == st_[
        "composite_kappa_used"]
    assert st_["composite_rate_dt_ref"] == pytest.approx(KAPPA_MARGIN * RK4, rel=1e-9)
    assert strong.max_stable_dt() == pytest.approx(REFERENCE_DT / KAPPA_MARGIN, rel=1e-9)


def test_a_step_outside_rk4s_region_is_refused_in_one_line(arm, capsys):
    sc = paper_scenario("fig2", arm, duration=1.0)
    c = make_controller("nf", arm, scenario=sc, preset={})
    limit = c.max_stable_dt()
    st_ = c.parameters()["accuracy"]["stiffness"]
    assert limit == pytest.approx(RK4 / st_["composite_rate"]) and 2e-3 < limit < 2e-2  # fig2: 6.4 ms
    dt = 1.05 * limit
    with pytest.raises(InvalidInputError) as err:
        simulate(sc, c, dt=dt)
    text = str(err.value)
    assert "\n" not in text and "--dt" in text and "kappa" in text and f"{st_['composite_rate']:.4g}" in text
    assert make_controller("pd", arm).max_stable_dt() == math.inf
    # the command line's default on the two-link arm is the shipped preset nf-two_link (its own kappa, limit)
    limit_default = make_controller("nf", arm, scenario=sc).max_stable_dt()
    dt_cli = f"{1.05 * limit_default:.6f}"
    code = main(["simulate", "two_link", "--controller", "nf", "--duration", "1", "--dt", dt_cli])
    out = capsys.readouterr()
    assert code == 2 and "composite" in out.err and "Traceback" not in out.err


def test_a_run_longer_than_the_window_the_controller_was_fitted_over_is_refused(arm):
    """Built for 0.2 s of fig2 (no common period within it: the window is the run), the controller has seen 0.2 s
    of its reference: a 2 s run with it is refused in one line (it diverged at 1.014 s); built for the 50 s fig2
    (window one period, 2 pi s) any run length goes."""
    short = make_controller("nf", arm, scenario=paper_scenario("fig2", arm, duration=0.2), preset={})
    window = short.parameters()["accuracy"]["task_window"]
    assert window["kind"] == "run" and window["window_s"] == pytest.approx(0.2)
    with pytest.raises(InvalidInputError) as err:
        simulate(paper_scenario("fig2", arm, duration=2.0), short)
    assert "0.2 s" in str(err.value) and "2 s" in str(err.value) and "\n" not in str(err.value)
    assert simulate(paper_scenario("fig2", arm, duration=0.2), short).steps == 200
    full = make_controller("nf", arm, scenario=paper_scenario("fig2", arm), preset={})
    assert full.parameters()["accuracy"]["task_window"]["kind"] == "period"
    full.check_duration(1000.0)  # a periodic window holds for any run
    make_controller("pd", arm).check_duration(1e9)


@pytest.mark.slow  # a 30 s run of the default nf (~10 s)
def test_the_default_nf_no_longer_diverges_on_the_slow_task(arm, task, run30):
    """With the [0, 2 pi) window it diverged at 6.93 s (docs/robust_nf_findings.md)."""
    scenario, c = run30
    result = simulate(scenario, c)
    assert not result.diverged, result.message
    m = tracking_metrics(result)
    pd = tracking_metrics(simulate(scenario, make_controller("pd", arm, scenario=scenario)))
    assert max(m.rms_last10) < max(pd.rms_last10)
