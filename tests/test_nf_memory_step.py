"""The composite law's memory as a discrete state of the compiled loop (``Kernel.after_step``, ``Kernel.discrete``).

The compiled NF law holds the memory ``(R, Q)`` over an RK4 step's stages and advances it once per step by the
exact exponential of its forgetting, from the input ``(Y_r, tau_r)`` of the step's midpoint stage
(``nf_after_step``); ``evaluate`` (the readable law) integrates ``R' = -beta R + Y_r Y_r^T``,
``Q' = -beta Q + tau_r Y_r^T`` inside the RK4 state. Held here:

- ``nf_memory_step`` against the same ODE with the input held, integrated independently (numpy RK4, 200 sub-steps);
- ``nf_after_step`` on a controller's own kernel: it writes ``X`` and ``X_s`` alike, from the input of the last
  stage 0 or 1 the law ran (a stage 2 or 3 does not overwrite it), and moves nothing else;
- the closed loop, compiled (discrete memory) against ``evaluate`` (RK4-integrated memory), default ``nf`` on
  two_link, fig4, 2 s: the two differ (the memory update is not the same arithmetic) but within bands measured
  (dt = 1 ms: ``|q - q'|`` 1.1e-4 rad, memory 4.3e-4 relative, weights 5.1e-4 relative), and the gap halves
  when dt halves (first order: the stages read the memory held at the step's start);
- the mechanism on a toy kernel (PD with a step counter as its discrete state): the stages read it held, it
  advances once per step, RK4 leaves it alone.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
from test_nf_accuracy import random_spd, random_tsmodel

from nf_pin import Arm, NFAdaptiveController, Reference, make_controller, paper_scenario, simulate
from nf_pin.controllers.base import Controller, Kernel
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.kernels.nf import nf_memory_step
from nf_pin.controllers.nf_adaptive import composite_sizes
from nf_pin.simulation.integrator import integrate

from conftest import Evaluated


@pytest.mark.parametrize("seed", range(4))
def test_the_memory_step_is_the_held_input_ode(seed):
    rng = np.random.default_rng(seed)
    na, n = int(rng.integers(3, 12)), int(rng.integers(1, 4))
    beta, h = rng.uniform(0.1, 5.0), rng.uniform(1e-4, 0.05)
    y, tau = rng.normal(size=na), rng.normal(size=n)
    R0 = random_spd(rng, na)
    Q0 = rng.normal(size=(n, na))
    iu = np.triu_indices(na)
    Xm = np.concatenate([R0[iu], Q0.ravel()])
    decay = np.exp(-beta * h)
    nf_memory_step(Xm, np.concatenate([y, tau]), na, n, decay, (1 - decay) / beta)

    def f(_t, s):  # R' = -beta R + y y^T, Q' = -beta Q + tau y^T, the input held
        R, Q = s[:na * na].reshape(na, na), s[na * na:].reshape(n, na)
        return np.concatenate([(-beta * R + np.outer(y, y)).ravel(), (-beta * Q + np.outer(tau, y)).ravel()])

    ref = integrate(f, np.concatenate([R0.ravel(), Q0.ravel()]), [0.0, h], substeps=200).x[-1]
    R1, Q1 = ref[:na * na].reshape(na, na), ref[na * na:].reshape(n, na)
    np.testing.assert_allclose(Xm[:iu[0].size], R1[iu], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(Xm[iu[0].size:], Q1.ravel(), rtol=1e-12, atol=1e-13)
    assert np.abs(R1 - R0).max() > 1e-6  # the step moved the memory



@pytest.mark.parametrize("seed", range(3))
def test_the_memory_step_writes_its_copy_with_the_same_numbers(seed):
    """``Xcopy`` (the stage state's copy, written in the same pass) gets exactly what ``Xm`` gets, and ``Xm`` is
    the same with or without it; each entry is ``decay * old + (gain y_k) y_l``, recomputed here in numpy."""
    rng = np.random.default_rng(10 + seed)
    na, n = int(rng.integers(3, 60)), int(rng.integers(1, 4))
    Xm = rng.normal(size=na * (na + 1) // 2 + n * na)
    keep = rng.normal(size=na + n)
    decay, gain = float(np.exp(-rng.uniform(1e-4, 0.1))), float(rng.uniform(1e-4, 0.1))
    alone, both, copy = Xm.copy(), Xm.copy(), np.full(Xm.size, np.nan)
    nf_memory_step(alone, keep, na, n, decay, gain)
    nf_memory_step(both, keep, na, n, decay, gain, copy)
    np.testing.assert_array_equal(both, alone)
    np.testing.assert_array_equal(copy, alone)
    iu = np.triu_indices(na)
    y, tau = keep[:na], keep[na:]
    expect = np.concatenate([decay * Xm[:iu[0].size] + (gain * y[iu[0]]) * y[iu[1]],
                             (decay * Xm[iu[0].size:].reshape(n, na) + (gain * tau)[:, None] * y).ravel()])
    np.testing.assert_allclose(alone, expect, rtol=1e-14, atol=1e-15)

def test_the_after_step_advances_the_memory_from_the_midpoint_stage():
    rng = np.random.default_rng(5)
    model = random_tsmodel(rng, 2, 3)
    na = NFAdaptiveController(model).n_a
    beta, dt = 0.8, 1e-3
    c = NFAdaptiveController(model, gamma=random_spd(rng, na),
                             composite={"lam": 30.0, "kappa": 1.5, "memory": beta, "bracket": "identified"})
    ker = c.kernel()
    n, m = c.n, c.m
    npk, nq = composite_sizes(n, m, True)[7:]
    assert ker.discrete == npk + nq and ker.after_step is not None
    p = ker.with_dt(dt)
    z = np.concatenate([rng.normal(size=2 * n), c.W_init.ravel(), rng.normal(size=c.state_size - 2 * n - n * na)])
    x = np.concatenate([rng.normal(size=2 * n), z])
    N = x.size
    B = np.zeros(buffer_size(n, N))
    X, Xs, _, _, _ = stage_buffers(B, n)
    R = np.zeros((4, 4, n))
    R[:, :3] = rng.normal(size=(4, 3, n))

    def kept(stage_x, s):  # the law at stage s on the state stage_x; the input (Y_r, tau_r) it keeps
        Xs[:] = stage_x
        ker.law(s, 1, B, R, None, p)

    x1 = x + 0.01 * rng.normal(size=N)   # the "midpoint" stage's state
    x1[N - ker.discrete:] = x[N - ker.discrete:]
    kept(x, 0)
    kept(x1, 1)
    kept(x + 0.02 * rng.normal(size=N), 2)  # stages 2 and 3 do not overwrite the kept input
    X[:] = x
    Xs[:] = x
    ker.after_step(2, B, R, p)
    # the input of stage 1, from the readable law: Y_r = (F_h, F_x-hat, F_theta), tau_r = eps - W Y_r
    ends = np.cumsum(composite_sizes(n, m))
    F = x1[4 * n + n * na:]
    Yr = np.concatenate([F[ends[4]:ends[5]], F[ends[5]:ends[6]], F[ends[2]:ends[3]]])
    W = x1[4 * n:4 * n + n * na].reshape(n, na)
    ref1 = Reference(R[1, 0], R[1, 1], R[1, 2])
    from_ev = c._composite(0.0, x1[:n], x1[n:2 * n], ref1, x1[2 * n:], x1[2 * n:4 * n], W, np.zeros(n), np.zeros(2 * n))
    tau_r = from_ev[2] - W @ Yr
    a = np.exp(-beta * dt)
    iu = np.triu_indices(na)
    mem = x[N - ker.discrete:]
    R0 = np.zeros((na, na))
    R0[iu] = mem[:npk]
    expect = np.concatenate([(a * R0 + (1 - a) / beta * np.outer(Yr, Yr))[iu],
                             (a * mem[npk:].reshape(n, na) + (1 - a) / beta * np.outer(tau_r, Yr)).ravel()])
    np.testing.assert_allclose(X[N - ker.discrete:], expect, rtol=1e-10, atol=1e-12 * np.abs(expect).max())
    np.testing.assert_array_equal(Xs[N - ker.discrete:], X[N - ker.discrete:])
    np.testing.assert_array_equal(X[:N - ker.discrete], x[:N - ker.discrete])  # nothing else moves


def _gap(dt: float):
    arm = Arm.load("two_link")
    sc = paper_scenario("fig4", arm, duration=2.0)
    c = make_controller("nf", arm, scenario=sc, composite={"memory": 1.5})  # the integral form (the law's own)
    assert c.composite is not None and c.composite["memory"] == 1.5
    a = simulate(sc, c, dt=dt)
    b = simulate(sc, Evaluated(c), dt=dt)
    assert not a.diverged and not b.diverged
    n, na = c.n, c.n_a
    mem = 4 * n + n * na + sum(composite_sizes(n, c.m)[:7])
    W = slice(4 * n, 4 * n + n * na)
    rel = lambda u, v: float(np.abs(u - v).max() / np.abs(v).max())  # noqa: E731
    return (float(np.abs(a.q - b.q).max()), rel(a.final_state[mem:], b.final_state[mem:]),
            rel(a.final_state[W], b.final_state[W]), float(np.abs(b.error[-500:]).max()))


@pytest.mark.slow
def test_the_discrete_memory_tracks_the_rk4_integrated_one():
    dq, dmem, dW, err = _gap(1e-3)
    assert 1e-7 < dq < 5e-4, dq           # measured 1.1e-4 rad, against a tracking error of 0.07 rad
    assert dq < 0.01 * err
    assert 1e-6 < dmem < 2e-3, dmem       # measured 4.3e-4
    assert dW < 2e-3, dW                  # measured 5.1e-4
    dq2, dmem2, _, _ = _gap(5e-4)  # first order: the stages read the memory of the step's start
    assert 0.4 < dq2 / dq < 0.6 and 0.4 < dmem2 / dmem < 0.6, (dq2, dq, dmem2, dmem)  # measured 0.50, 0.50


# ---------------------------------------------------------------------------------------------
# the mechanism itself, on a toy controller: PD with a step counter as its discrete state
# ---------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _counter_law(s, k, B, R, dyn, p):
    """u = -10 (q - q_d) - 2 (q' - q_d'); the counter z[-1] the stage reads is logged in p[s]; its K entry is junk."""
    n = R.shape[2]
    _, Xs, K, U, tau = stage_buffers(B, n)
    K[s, K.shape[1] - 1] = 1e3  # a "derivative" of the discrete state that RK4 must not integrate
    for j in range(n):
        U[s, j] = -10.0 * (Xs[j] - R[k, 0, j]) - 2.0 * (Xs[n + j] - R[k, 1, j])
        tau[j] = U[s, j] + R[k, 3, j]
    p[s] = Xs[Xs.shape[0] - 1]
    p[4] += 1.0 if p[s] == p[5] else 0.0  # stages that saw the counter held at the steps taken so far


@nb.njit(cache=True)
def _counter_after(k, B, R, p):
    n = R.shape[2]
    X, Xs, _, _, _ = stage_buffers(B, n)
    N = X.shape[0]
    X[N - 1] += 1.0
    Xs[N - 1] = X[N - 1]
    p[5] += 1.0


class _Counter(Controller):
    name = "counter"
    neurons = None

    def initial_state(self, q0, v0, ref0):
        return np.zeros(1)

    def evaluate(self, t, q, v, ref, z):
        return -10.0 * (q - ref.q) - 2.0 * (v - ref.v), np.zeros(1)

    def kernel(self):
        self.p = np.zeros(6)
        return Kernel(law=_counter_law, params=self.p, after_step=_counter_after, discrete=1)


def test_a_discrete_state_is_held_over_the_stages_and_advanced_once_per_step():
    arm = Arm.load("two_link")
    sc = paper_scenario("fig2", arm, duration=0.05)
    c = _Counter()
    res = simulate(sc, c, dt=1e-3)
    steps = res.steps
    assert res.final_state[-1] == steps == 50  # after_step once per step, RK4 did not integrate it
    assert c.p[5] == steps
    assert c.p[4] == 4 * steps + 1  # every stage (and the final record's) read the counter held
    ref = simulate(sc, Evaluated(c), dt=1e-3)  # the same torque law through evaluate: the same run
    np.testing.assert_allclose(res.q, ref.q, rtol=1e-12, atol=1e-14)
