"""The compiled joint-torque regressor (``nf_pin/controllers/kernels/regressor.py``) against Pinocchio's.

- the body regressor and its two products (``Y_b pi``, ``Y_b^T m``) against ``pin.bodyRegressor``;
- ``Y(q, v, a)`` against ``pin.computeJointTorqueRegressor`` on the three arms, the RP test arm and a
  synthetic branching tree with every supported joint type, a tilted gravity and random placements
  and inertias (seeded; and a hypothesis test on the inputs);
- the compiled Slotine-Li law (one call on the compiled regressor) against
  ``SlotineLiController.evaluate`` (Pinocchio's regressors) on those models, and the explicit
  fallback to Pinocchio's regressors for a model with another joint, at one state and over a run.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nf_pin import Arm, Reference, SlotineLiController, paper_scenario, simulate
from nf_pin.controllers.kernels.regressor import (
    SUPPORTED_JOINTS,
    body_features,
    body_force,
    body_regressor,
    body_regressor_transpose,
    joint_torque_regressor,
    kinematic_tree,
)
from nf_pin.controllers.kernels.slotine_li import sl_law_into, sl_pinocchio_stage

from conftest import REPO, Evaluated

ARMS = ("two_link", "ur5", "panda")


def _random_se3(rng) -> pin.SE3:
    return pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))


def _random_inertia(rng) -> pin.Inertia:
    L = rng.normal(size=(3, 3))
    return pin.Inertia(float(rng.uniform(0.5, 3.0)), rng.normal(scale=0.3, size=3), L @ L.T + 0.1 * np.eye(3))


def synthetic_model(seed: int = 0, extra_joint=None) -> pin.Model:
    """A branching tree with every joint type of ``SUPPORTED_JOINTS`` (three branches off joint 1),
    random placements and inertias, and a gravity that is not along z (angular part too).

    ``extra_joint``: a further joint model appended at the end (an unsupported one for the fallback).
    """
    rng = np.random.default_rng(seed)

    def unit():
        k = rng.normal(size=3)
        return k / np.linalg.norm(k)

    model = pin.Model()
    # (joint, parent index in the model): 1 RZ at the base; 2-3-6 one branch, 4-5 another, 7-8 a third
    spec = [(pin.JointModelRZ(), 0), (pin.JointModelPrismaticUnaligned(unit()), 1),
            (pin.JointModelRevoluteUnaligned(unit()), 2), (pin.JointModelPX(), 1), (pin.JointModelRY(), 4),
            (pin.JointModelPY(), 3), (pin.JointModelRX(), 1), (pin.JointModelPZ(), 7)]
    if extra_joint is not None:
        spec.append((extra_joint, 8))
    for k, (joint, parent) in enumerate(spec, start=1):
        jid = model.addJoint(parent, joint, _random_se3(rng), f"joint{k}")
        model.appendBodyToJoint(jid, _random_inertia(rng), pin.SE3.Identity())
    model.gravity = pin.Motion(np.array([0.7, -1.3, -9.6, 0.05, -0.02, 0.1]))
    return model


#: Every model the compiled regressor must match Pinocchio on, by label (loaded when a test asks,
#: not when pytest collects this file).
MODEL_LABELS = (*ARMS, "panda+payload", "prismatic_arm", "synthetic")


@functools.cache
def model_of(label: str) -> pin.Model:
    if label in ARMS:
        return Arm.load(label).model
    if label == "panda+payload":
        return Arm.load("panda").with_payload(1.5).model
    if label == "prismatic_arm":
        return Arm.from_urdf(REPO / "urdf" / "prismatic_arm.urdf").model
    return synthetic_model(1) if label == "synthetic-1" else synthetic_model()


def _close(got, expected, rtol=1e-10, what=""):
    scale = max(np.abs(expected).max(), 1e-300)
    np.testing.assert_allclose(got, expected, rtol=0, atol=rtol * scale, err_msg=what)


@pytest.mark.slow  # 1.4 s: loads every shipped arm
def test_the_trees_cover_every_arm_and_refuse_other_joints():
    for label in MODEL_LABELS:
        model = model_of(label)
        tree = kinematic_tree(model)
        assert tree is not None, label
        assert tree.joints.shape == (model.njoints - 1, 3)
        np.testing.assert_array_equal(tree.joints[:, 0], np.asarray(model.parents[1:]) - 1)
    names = {synthetic_model().joints[j].shortname() for j in range(1, 9)}
    assert names == set(SUPPORTED_JOINTS)  # the synthetic tree has every supported joint type
    for extra in (pin.JointModelSphericalZYX(), pin.JointModelRUBX(), pin.JointModelHX(0.1),
                  pin.JointModelTranslation()):
        assert kinematic_tree(synthetic_model(extra_joint=extra)) is None, extra.shortname()
    free = pin.Model()
    free.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    assert kinematic_tree(free) is None and kinematic_tree(pin.Model()) is None


def test_the_body_regressor_and_its_products_are_pinocchios():
    rng = np.random.default_rng(3)
    for trial in range(20):
        v, a = rng.normal(scale=3, size=6), rng.normal(scale=10, size=6)
        Yb = pin.bodyRegressor(pin.Motion(v), pin.Motion(a))
        _close(body_regressor(v, a), Yb, 1e-14, f"trial {trial}")
        phi = body_features(tuple(v), tuple(a))
        pi, m = rng.normal(size=10), rng.normal(size=6)
        _close(np.array(body_force(phi, pi, 0)), Yb @ pi, 1e-13, f"Y_b pi, trial {trial}")
        out = np.zeros(13)
        body_regressor_transpose(phi, tuple(m), out, 3)
        _close(out[3:], Yb.T @ m, 1e-13, f"Y_b^T m, trial {trial}")
        assert not out[:3].any()


@pytest.mark.parametrize("label", MODEL_LABELS)
def test_the_compiled_regressor_is_pinocchios(label):
    model = model_of(label)
    tree, data = kinematic_tree(model), model.createData()
    rng = np.random.default_rng(7)
    for trial in range(10):
        q, v, a = rng.uniform(-np.pi, np.pi, model.nv), rng.normal(scale=2, size=model.nv), \
            rng.normal(scale=5, size=model.nv)
        expected = pin.computeJointTorqueRegressor(model, data, q, v, a)
        _close(joint_torque_regressor(tree, q, v, a), expected, 1e-10, f"{label}, trial {trial}")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(which=st.sampled_from(["synthetic", "panda"]), data=st.data())
def test_the_compiled_regressor_is_pinocchios_at_any_state(which, data):
    model = model_of("synthetic-1" if which == "synthetic" else "panda")
    n = model.nv
    vec = st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=n, max_size=n).map(np.array)
    q = data.draw(st.lists(st.floats(-50, 50, allow_nan=False), min_size=n, max_size=n).map(np.array), "q")
    v, a = data.draw(vec, "v"), data.draw(vec, "a")
    expected = pin.computeJointTorqueRegressor(model, model.createData(), q, v, a)
    _close(joint_torque_regressor(kinematic_tree(model), q, v, a), expected, 1e-10, which)


def _sl_arm(name: str) -> Arm:
    return {"two_link": lambda: Arm.load("two_link").with_payload(0.7), "panda": lambda: Arm.load("panda"),
            "prismatic_arm": lambda: Arm.from_urdf(REPO / "urdf" / "prismatic_arm.urdf"),
            "synthetic": lambda: Arm(model=synthetic_model(2), name="synthetic")}[name]()


@pytest.mark.parametrize("name", ["two_link", "panda", "prismatic_arm", "synthetic"])
def test_the_compiled_slotine_li_law_is_evaluate(name):
    """The one-call law on the compiled regressor against evaluate (three Pinocchio regressors)."""
    arm = _sl_arm(name)
    n = arm.n
    rng = np.random.default_rng(11)
    c = SlotineLiController(arm, Lambda=rng.uniform(1, 10, n), K_D=rng.uniform(1, 10, n),
                            gamma=rng.uniform(0.01, 1.0, 10 * n))
    ker = c.kernel()
    assert ker.law is not None and ker.dynamics is None and ker.prepare is None  # no Pinocchio call per stage
    for trial in range(5):
        q, v, qd, vd, ad = (rng.normal(size=n) for _ in range(5))
        z = c.pi0 * (1 + 0.2 * rng.normal(size=c.pi0.size))
        u, dz = c.evaluate(0.0, q, v, Reference(qd, vd, ad), z)
        uk, dzk = np.zeros(n), np.zeros(z.size)
        sl_law_into(np.concatenate([q, v, z]), np.stack([qd, vd, ad]), ker.params, uk, dzk)
        _close(uk, u, 1e-10, f"u, {arm.name} trial {trial}")
        _close(dzk, dz, 1e-10, f"pi', {arm.name} trial {trial}")


def _unsupported_arm() -> Arm:
    """An arm whose last joint (a spherical one, nq = nv = 3) the compiled regressor does not handle."""
    return Arm(model=synthetic_model(4, extra_joint=pin.JointModelSphericalZYX()), name="spherical")


def test_a_model_with_another_joint_runs_on_pinocchios_regressors():
    arm = _unsupported_arm()
    c = SlotineLiController(arm)
    ker = c.kernel()
    assert ker.law is sl_pinocchio_stage and ker.dynamics is not None  # the explicit fallback
    sc = paper_scenario("fig2", arm, duration=0.03)
    fast = simulate(sc, c)
    slow = simulate(sc, Evaluated(c))
    assert fast.steps == slow.steps == 30
    for key in ("q", "v", "tau"):
        _close(getattr(fast, key), getattr(slow, key), 1e-9, key)


def test_both_compiled_forms_run_the_same_closed_loop():
    """On two_link the compiled-regressor law and the Pinocchio-regressor law (the fallback) give one run."""
    arm = Arm.load("two_link")
    sc = paper_scenario("fig4", arm, duration=0.3)
    c = SlotineLiController(arm)

    class PinocchioPath(SlotineLiController):
        def kernel(self):
            return self.pinocchio_kernel()

    ours, theirs = simulate(sc, c), simulate(sc, PinocchioPath(arm))
    for key in ("q", "v", "tau"):
        _close(getattr(ours, key), getattr(theirs, key), 1e-9, key)
    _close(ours.final_state, theirs.final_state, 1e-9, "final state")
