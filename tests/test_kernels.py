"""The compiled controller laws against the readable ones.

- every controller's :meth:`Controller.kernel` evaluated once on buffers (prepare, the Pinocchio
  calls, the law) against :meth:`Controller.evaluate` at seeded random states;
- the NF kernel against ``nf_law`` at seeded random T-S models, states and weights (every term of
  Eqs. (20)-(29), (37) is switched on: sigma, W0 != W, per-joint rates, both premises), and
  against ``NFAdaptiveController.signals``;
- the RBF-NN kernel's stages and step (its weights a discrete state) against RK4 of ``rbf_law``;
- the Slotine-Li kernel's two-regressor form against ``slotine_li_regressor``;
- compiled runs against ``evaluate`` runs over short simulations, continuous and sampled-data;
- the RBF-NN, DNN and composite Slotine-Li kernels' fig2 runs against those their previous kernels made.
"""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_rbf_support import _rk4_step

from nf_pin import (
    Arm,
    ComputedTorqueController,
    Controller,
    NFAdaptiveController,
    PDController,
    PDGravityController,
    RBFNNController,
    Reference,
    SlotineLiController,
    TSModel,
    make_controller,
    paper_scenario,
    simulate,
)
from nf_pin.controllers.dnn import DNNController
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.nf_adaptive import RATE_OFFSET, nf_law
from nf_pin.controllers.slotine_li import slotine_li_regressor, zero_gravity_model
from nf_pin.controllers.slotine_li_composite import SlotineLiCompositeController
from nf_pin.simulation import simulator

from conftest import Evaluated

DATA = Path(__file__).resolve().parent / "data"
ARMS = ("two_link", "ur5", "panda")


def kernel_evaluate(controller: Controller, q, v, ref: Reference, z, d=None):
    """One evaluation through the controller's kernel, as the simulator does it at stage 1, half-step 1."""
    ker = controller.kernel()
    n = q.size
    x = np.concatenate([q, v, z if ker.encode is None else ker.encode(z)])  # the kernel's coordinates
    R = np.zeros((3, 4, n))
    R[1] = np.stack([ref.q, ref.v, ref.a, np.zeros(n) if d is None else d])
    B = np.full(buffer_size(n, x.size), np.nan)
    _, Xs, K, U, tau = stage_buffers(B, n)
    Xs[:] = x
    p = ker.params
    if ker.prepare is not None:
        ker.prepare(1, 1, B, R, p)
    dyn = np.zeros(0) if ker.dynamics is None else ker.dynamics(Xs[:n], Xs[n:2 * n])
    if ker.law is not None:
        ker.law(1, 1, B, R, dyn, p)
    else:  # a torque kernel: dyn is the torque, the simulator applies it
        U[1], tau[:] = dyn, dyn + R[1, 3]
    internals = None
    if ker.internals is not None:
        internals = np.full(len(ker.internal_names), np.nan)
        ker.internals(x, n, internals, ker.internal_params)
    np.testing.assert_array_equal(Xs, x)  # the law leaves the stage state alone
    dz = K[1, 2 * n:].copy()
    return U[1].copy(), dz if ker.decode is None else ker.decode(dz), tau.copy(), internals, ker


def random_tsmodel(rng, n: int, m: int, premise: str = "x") -> TSModel:
    """A T-S model with random antecedents and consequents (B_bar well conditioned, so G_i^-1 exists)."""
    p = 2 * n if premise == "x" else n
    B = np.array([np.eye(n) * rng.uniform(0.5, 2.0) + 0.2 * rng.normal(size=(n, n)) for _ in range(m)])
    return TSModel(centers=rng.normal(size=(m, p)), widths=rng.uniform(0.5, 2.0, size=(m, p)),
                   A_bar=rng.normal(size=(m, n, 2 * n)), B_bar=B, b_bar=rng.normal(size=(m, n)), premise=premise)


def nf_controllers():
    """NF controllers on saved and random T-S models, both premises, q-only premises, all learn signs."""
    rng = np.random.default_rng(20)
    out = []
    for model in (TSModel.load(DATA / "reference_nf_model.npz"), TSModel.load(DATA / "reference_nf_model_panda.npz"),
                  random_tsmodel(rng, 3, 5), random_tsmodel(rng, 2, 4, premise="q")):
        for premise in ("nf", "plant"):
            for learn in (1.0, -1.0, 0.0):
                c = NFAdaptiveController(model, premise=premise, sigma=0.05, rate_scale=0.3,
                                         rates=rng.uniform(50, 300, size=model.n), r0=rng.uniform(0.1, 2, model.n))
                c.W0 = c.W_init * (1 + 0.2 * rng.normal(size=c.W_init.shape))  # W0 != W(0): sigma term is seen
                c._learn = learn
                out.append(c)
    return out


def _nf_id(c) -> str:
    return f"n{c.n}m{c.m}-{c.premise}-q{c.premise_q_only}-{c._learn}"


@pytest.mark.parametrize("c", nf_controllers(), ids=_nf_id)
def test_the_nf_kernel_is_nf_law(c):
    n = c.n
    rng = np.random.default_rng(7)
    for trial in range(4):
        q, v, qd, vd, ad = (rng.normal(size=n) for _ in range(5))
        xhat = rng.normal(size=2 * n)
        W = c.W_init * (1 + 0.3 * rng.normal(size=c.W_init.shape)) + 0.1 * rng.normal(size=c.W_init.shape)
        u, xhat_dot, W_dot = nf_law(q, v, qd, vd, ad, xhat, W, c.W0, c.centers, c.inv_widths, c.r, c.r0, c.K,
                                    c.rate_scale * c.rates, c.sigma, c.premise == "plant", c.premise_q_only, c._learn)
        z = np.concatenate([xhat, W.ravel()])
        d = rng.normal(size=n)
        uk, dz, tau, internals, _ = kernel_evaluate(c, q, v, Reference(qd, vd, ad), z, d)
        where = f"trial {trial}"
        np.testing.assert_allclose(uk, u, rtol=1e-12, atol=1e-12 * np.abs(u).max(), err_msg=where)
        np.testing.assert_allclose(tau, u + d, rtol=1e-12, atol=1e-12 * np.abs(u).max(), err_msg=where)
        np.testing.assert_allclose(dz[:2 * n], xhat_dot, rtol=1e-13, atol=1e-13, err_msg=where)
        scale = max(np.abs(W_dot).max(), 1e-300)
        np.testing.assert_allclose(dz[2 * n:], W_dot.ravel(), rtol=1e-12, atol=1e-12 * scale, err_msg=where)
        np.testing.assert_allclose(internals, [np.linalg.norm(W), np.linalg.norm(W - c.W_init)], rtol=1e-12)
        # the same through evaluate (the simulator's other path)
        ue, dze = c.evaluate(0.0, q, v, Reference(qd, vd, ad), z)
        np.testing.assert_allclose(uk, ue, rtol=1e-12, atol=1e-12 * np.abs(u).max())
        np.testing.assert_allclose(dz, dze, rtol=1e-12, atol=1e-12 * max(scale, 1.0))


def test_the_nf_kernel_sees_every_term():
    """Changing any one parameter changes the kernel's output: no term is silently dropped."""
    rng = np.random.default_rng(3)
    c = NFAdaptiveController(random_tsmodel(rng, 2, 3), sigma=0.05, rate_scale=0.5)
    c.W0 = c.W_init + 0.3
    q, v, qd, vd, ad = (rng.normal(size=2) for _ in range(5))
    z = np.concatenate([rng.normal(size=4), (c.W_init + 0.1 * rng.normal(size=c.W_init.shape)).ravel()])
    ref = Reference(qd, vd, ad)
    u0, dz0, *_ = kernel_evaluate(c, q, v, ref, z)
    u0, dz0 = u0.copy(), dz0.copy()
    for attr, value in (("r", c.r * 1.1), ("r0", c.r0 * 1.5), ("K", c.K * 1.1), ("rates", c.rates * 1.1),
                        ("sigma", 0.1), ("W0", c.W0 + 0.1), ("centers", c.centers + 0.1),
                        ("inv_widths", c.inv_widths * 1.1), ("premise", "plant")):
        old = getattr(c, attr)
        setattr(c, attr, value)
        u1, dz1, *_ = kernel_evaluate(c, q, v, ref, z)
        setattr(c, attr, old)
        changed = not (np.allclose(u1, u0, rtol=1e-9, atol=0) and np.allclose(dz1, dz0, rtol=1e-9, atol=0))
        assert changed, f"{attr} does not reach the kernel"


def test_signals_agree_with_the_kernel():
    """``signals`` (vectorised, for the analyses) gives the kernel's torque and learning law."""
    rng = np.random.default_rng(5)
    for premise in ("nf", "plant"):
        c = NFAdaptiveController(TSModel.load(DATA / "reference_nf_model.npz"), premise=premise, sigma=0.02)
        c.W0 = c.W_init * 1.1
        n, T = c.n, 6
        q, v, qd, vd, ad = (rng.normal(size=(T, n)) for _ in range(5))
        Z = np.concatenate([rng.normal(size=(T, 2 * n)), (c.W_init[None] * (1 + 0.2 * rng.normal(
            size=(T,) + c.W_init.shape))).reshape(T, -1)], axis=1)
        sig = c.signals(q, v, qd, vd, ad, Z)
        for t in range(T):
            uk, dz, *_ = kernel_evaluate(c, q[t], v[t], Reference(qd[t], vd[t], ad[t]), Z[t])
            W = sig["W"][t]
            u_sig = -(W @ sig["Y"][t]) - c.K * sig["Se"][t]
            Wdot_sig = sig["eta"][t][:, None] * (np.outer(sig["Se"][t], sig["Y"][t]) + c.sigma * (c.W0 - W))
            np.testing.assert_allclose(uk, u_sig, rtol=1e-12, atol=1e-12 * np.abs(u_sig).max())
            np.testing.assert_allclose(dz[2 * n:], Wdot_sig.ravel(), rtol=1e-12, atol=1e-12 * np.abs(Wdot_sig).max())
            np.testing.assert_allclose(dz[n:2 * n], -sig["hhat"][t], rtol=1e-13, atol=1e-13)
            Y = sig["Y"][t]
            np.testing.assert_allclose(sig["eta"][t], c.rate_scale * c.rates / (np.abs(Y).max() + RATE_OFFSET))


def _rbf_rk4_step(c, dt, W, stage_states, R, ks, ran=4, held=None):
    """One RK4 step of the weights as the simulator integrates ``rbf_law`` (``test_rbf_support._rk4_step``, its
    count of kept centres dropped): the stages' torques, the step's end and the last derivative."""
    return _rk4_step(c, dt, W, stage_states, R, ks, ran, held)[:3]


def test_the_rbf_kernel_is_rbf_law():
    """The compiled stages and ``after_step`` (the weights advanced once per step in closed form) against RK4 of
    ``rbf_law``: every stage's torque and the step's weights, continuous, at a sampling instant and held."""
    rng = np.random.default_rng(11)
    for arm_name in ("two_link", "ur5"):
        arm = Arm.load(arm_name)
        n = arm.n
        c = RBFNNController(arm, centers=rng.normal(size=(17, n)), width=rng.uniform(0.5, 2), gamma=30.0, sigma=0.3,
                            K=rng.uniform(1, 10, n), r=rng.uniform(1, 10, n))
        dt = 0.01  # gamma dt and gamma sigma dt large enough that every coefficient of the closed form shows
        ker = c.kernel()
        assert ker.discrete == c.n * c.neurons * c.L
        p = ker.with_dt(dt)
        for trial in range(3):
            W = rng.normal(size=c.shape)
            R = rng.normal(size=(3, 4, n))
            ks = (0, 1, 1, 2)
            states = [(rng.normal(size=n), rng.normal(size=n)) for _ in range(4)]
            B = np.full(buffer_size(n, 2 * n + W.size), np.nan)
            X, Xs, _, U, tau = stage_buffers(B, n)
            X[:2 * n] = np.concatenate(states[0])
            X[2 * n:] = W.ravel()
            held = None
            for ran in (4, 1, 0):  # continuous, the sampling instant of sampled control, a held step
                us, W_end, held = _rbf_rk4_step(c, dt, W, states, R, ks, ran, held)
                for s in range(ran):
                    Xs[:2 * n] = np.concatenate(states[s])
                    ker.law(s, ks[s], B, R, None, p)
                    where = f"{arm_name}, trial {trial}, {ran} stages ran, stage {s}"
                    np.testing.assert_allclose(U[s], us[s], rtol=1e-12, atol=1e-12 * np.abs(us[s]).max(),
                                               err_msg=where)
                    np.testing.assert_allclose(tau, us[s] + R[ks[s], 3], rtol=1e-12,
                                               atol=1e-12 * np.abs(us[s]).max())
                ker.after_step(2, B, R, p)
                np.testing.assert_allclose(X[2 * n:], W_end.ravel(), rtol=1e-12, atol=1e-12 * np.abs(W_end).max(),
                                           err_msg=f"{arm_name}, trial {trial}, {ran} stages ran: the step's weights")
                W = W_end
            internals = np.full(2, np.nan)
            ker.internals(X, n, internals, ker.internal_params)
            np.testing.assert_allclose(internals, [np.linalg.norm(W)] * 2, rtol=1e-12)


@pytest.mark.parametrize("arm_name", ARMS)
def test_the_two_regressor_slotine_li_form_is_the_three_regressor_one(arm_name):
    """Y(q, (v + v_r)/2, a_r) - Y_0(q, (v - v_r)/2, 0) = Y(q, 0, a_r) + [Y(q, v + v_r, 0) - Y(q, v - v_r, 0)] / 4."""
    arm = Arm.load(arm_name).with_payload(1.5)
    model, data = arm.model, arm.model.createData()
    model0 = zero_gravity_model(model)
    data0 = model0.createData()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v, v_r, a_r = (rng.normal(size=arm.n) for _ in range(4))
        three = slotine_li_regressor(model, data, q, v, v_r, a_r)
        two = (pin.computeJointTorqueRegressor(model, data, q, 0.5 * (v + v_r), a_r)
               - pin.computeJointTorqueRegressor(model0, data0, q, 0.5 * (v - v_r), np.zeros(arm.n)))
        np.testing.assert_allclose(two, three, rtol=1e-11, atol=1e-11 * np.abs(three).max())
        # and it is M a_r + C(q, v) v_r + g (a closed form from the arm's own matrices)
        pi = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])
        expected = arm.mass_matrix(q) @ a_r + arm.coriolis_matrix(q, v) @ v_r + arm.gravity(q)
        np.testing.assert_allclose(two @ pi, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def baseline_controllers(arm_name: str):
    arm = Arm.load(arm_name)
    nominal = arm.with_payload(0.7)
    rng = np.random.default_rng(2)
    n = arm.n
    return [
        PDController(n, K=rng.uniform(1, 10, n), r=rng.uniform(1, 10, n)),
        PDGravityController(nominal, K=rng.uniform(1, 10, n), r=rng.uniform(1, 10, n)),
        ComputedTorqueController(nominal, r=rng.uniform(1, 10, n)),
        ComputedTorqueController(nominal.with_friction(lambda q, v: 0.3 * v + 0.1 * np.tanh(q)), r=5.0),
        SlotineLiController(nominal, Lambda=rng.uniform(1, 10, n), K_D=rng.uniform(1, 10, n),
                            gamma=rng.uniform(0.01, 1.0, 10 * n)),
    ]


@pytest.mark.parametrize("arm_name", ARMS)
def test_every_baseline_kernel_is_its_evaluate(arm_name):
    rng = np.random.default_rng(9)
    for c in baseline_controllers(arm_name):
        n = c.arm.n if hasattr(c, "arm") else c.n
        for trial in range(3):
            q, v, qd, vd, ad, d = (rng.normal(size=n) for _ in range(6))
            ref = Reference(qd, vd, ad)
            z = c.initial_state(q, v, ref) * (1 + 0.1 * rng.normal(size=c.initial_state(q, v, ref).size))
            u, dz = c.evaluate(0.0, q, v, ref, z)
            uk, dzk, tau, internals, _ = kernel_evaluate(c, q, v, ref, z, d)
            where = f"{c.name} on {arm_name}, trial {trial}"
            np.testing.assert_allclose(uk, u, rtol=1e-10, atol=1e-10 * np.abs(u).max(), err_msg=where)
            np.testing.assert_allclose(tau, u + d, rtol=1e-10, atol=1e-10 * np.abs(u).max(), err_msg=where)
            np.testing.assert_allclose(dzk, dz, rtol=1e-10, atol=1e-10 * max(np.abs(dz).max(initial=0), 1.0),
                                       err_msg=where)
            if internals is not None:
                np.testing.assert_allclose(internals, list(c.internals(z).values()), rtol=1e-12, err_msg=where)


def _run_pairs():
    arm = Arm.load("two_link")
    heavy = arm.with_payload(4.0)
    model = TSModel.load(DATA / "reference_nf_model.npz")
    return [
        ("pd", PDController(2)), ("pd-gravity", PDGravityController(arm)),
        ("computed-torque", ComputedTorqueController(arm)), ("slotine-li", SlotineLiController(arm)),
        ("computed-torque-nominal", ComputedTorqueController(heavy)), ("nf", NFAdaptiveController(model)),
        ("rbf-nn", RBFNNController(arm)),
    ]


@pytest.mark.parametrize("scenario", ["fig3", pytest.param("fig4", marks=pytest.mark.slow)])
@pytest.mark.parametrize("control_period", [None, 0.005])
@pytest.mark.parametrize("tag,controller", _run_pairs(), ids=[t for t, _ in _run_pairs()])
def test_the_compiled_run_is_the_evaluate_run(tag, controller, scenario, control_period):
    """Short closed-loop runs (fig3: a disturbance; fig4: a payload the model does not know)."""
    sc = paper_scenario(scenario, Arm.load("two_link"), duration=0.3)
    fast = simulate(sc, controller, record_every=5, control_period=control_period, record_internals=True)
    slow = simulate(sc, Evaluated(controller), record_every=5, control_period=control_period, record_internals=True)
    # (rbf-nn held for 5 ms diverges: then both paths stop at the same step with the same message)
    assert fast.diverged == slow.diverged == (tag == "rbf-nn" and control_period is not None)
    assert fast.steps == slow.steps and fast.message == slow.message
    for key in ("q", "v", "tau"):
        ref = getattr(slow, key)
        np.testing.assert_allclose(getattr(fast, key), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max(),
                                   err_msg=f"{tag} {scenario} {key}")
    if not slow.diverged:
        np.testing.assert_allclose(fast.final_state, slow.final_state, rtol=1e-9, atol=1e-9)
    assert set(fast.internals) == set(slow.internals)
    for key, val in slow.internals.items():
        np.testing.assert_allclose(fast.internals[key], val, rtol=1e-9, atol=1e-12)


def test_the_sampled_run_holds_the_compiled_torque():
    """With a control period of 10 steps, the recorded torque changes only at sampling instants."""
    arm = Arm.load("two_link")
    sc = paper_scenario("fig2", arm, duration=0.2)
    res = simulate(sc, PDGravityController(arm), control_period=0.01)
    jumps = np.flatnonzero(np.any(np.diff(res.tau, axis=0) != 0, axis=1)) + 1
    assert jumps.size > 10 and np.all(jumps % 10 == 0)
    continuous = simulate(sc, PDGravityController(arm))
    assert np.abs(continuous.tau - res.tau).max() > 1e-3  # holding does change the torque


def test_a_subclass_with_its_own_evaluate_runs_through_it():
    """The compiled law is the class's own: a subclass that changes ``evaluate`` is not given it."""

    class HalfPD(PDController):
        def evaluate(self, t, q, v, ref, z):
            u, dz = super().evaluate(t, q, v, ref, z)
            return 0.5 * u, dz

    arm = Arm.load("two_link")
    assert PDController(2).kernel() is not None and HalfPD(2).kernel() is None
    sc = paper_scenario("fig2", arm, duration=0.05)
    full, half = simulate(sc, PDController(2)), simulate(sc, HalfPD(2))
    np.testing.assert_allclose(half.tau[0], 0.5 * full.tau[0], rtol=1e-12)


PIN_CLASSES = {"rbf-nn": RBFNNController, "dnn": DNNController, "slotine-li-composite": SlotineLiCompositeController}


@pytest.mark.parametrize("arm_name", ["two_link", "panda"])
@pytest.mark.parametrize("name", list(PIN_CLASSES))
def test_the_baseline_kernels_run_as_their_previous_kernels(name, arm_name):
    """``tests/data/baseline_kernel_pins.npz``: fig2, 5 s, recorded (every 25 steps) with the kernels before their
    weights became a discrete state advanced in closed form (``benchmarks/baseline_trajectories.py --pins``, commit
    4bc38a7), from the controllers' resolved options stored beside the records. The runs agree to 1e-12 of each
    quantity's largest magnitude (measured: <= 1.6e-15; composite Slotine-Li: equal)."""
    pins = np.load(DATA / "baseline_kernel_pins.npz")
    key = f"{arm_name}/{name}"
    options = json.loads(str(pins[f"{key}/options"]))
    arm = Arm.load(arm_name)
    sc = paper_scenario("fig2", arm, duration=float(pins["duration"]))
    res = simulate(sc, PIN_CLASSES[name](arm, **options), record_every=int(pins["every"]))
    assert not res.diverged, res.message
    for what in ("q", "v", "tau"):
        ref = pins[f"{key}/{what}"]
        rel = np.abs(getattr(res, what) - ref).max() / np.abs(ref).max()
        assert rel <= 1e-12, f"{key} {what}: {rel:.2e} of its largest magnitude from the previous kernel's run"


@pytest.mark.parametrize("name", ["rbf-nn", "dnn"])
def test_the_closed_form_kernels_keep_memory_flat_in_run_length(name, two_link, monkeypatch):
    """Their parameters depend on the step (``Kernel.with_dt``) but not on the time: the reference table stays a
    window (``reads_time`` False), so the peak does not grow with the run (``tests/test_simulate_memory.py``'s
    measure)."""
    monkeypatch.setattr(simulator, "WINDOW_STEPS", 256)  # windows of 0.256 s: short runs show the growth
    options = {"n_centers": 5} if name == "rbf-nn" else {"hidden": 4}
    ctrl = make_controller(name, two_link, **options)
    assert ctrl.kernel().with_dt is not None and not ctrl.kernel().reads_time
    simulate(paper_scenario("fig3", two_link, duration=0.01), ctrl)  # compiled code loaded first
    peaks = []
    for T in (1.0, 4.0):
        tracemalloc.start()
        try:
            simulate(paper_scenario("fig3", two_link, duration=T), ctrl, record_every=2000)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    # one table of the whole run would grow by 6000 half-steps x 4 x 2 doubles = 384 kB
    assert peaks[1] < peaks[0] + 60_000, f"peak {peaks[0] / 1e3:.0f} kB over 1 s, {peaks[1] / 1e3:.0f} kB over 4 s"
