r"""The NF controller along a run: its state recorded, the Lyapunov function (A.1), condition (30).

These analyses simulate (:func:`simulate_recording`) or read a finished run, so they sit above the
simulator; the controller itself (:mod:`nf_pin.controllers.nf_adaptive`) knows nothing of them.

- :func:`simulate_recording`: :func:`~nf_pin.simulation.simulate` with ``z(t)`` recorded;
- :func:`lyapunov_along`: the terms of Eq. (A.1) along a run, with :func:`fit_true_weights`
  standing in for the unknown true ``W``;
- :func:`nf_reference`: ``\hat x(t)`` in closed form;
- :func:`v_matrix`, :func:`v_max_along`, :func:`gain_condition_for_run`: the Theorem's condition (30).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nf_pin.controllers.base import Controller
from nf_pin.controllers.nf_adaptive import NFAdaptiveController, regressor
from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.membership import firing_strengths
from nf_pin.properties import gain_condition, verify_properties
from nf_pin.simulation.scenarios import Scenario
from nf_pin.simulation.simulator import SimulationResult, simulate

__all__ = ["RecordedRun", "simulate_recording", "LyapunovTrace", "fit_true_weights", "lyapunov_along",
           "v_matrix", "nf_reference", "v_max_along", "gain_condition_for_run"]


# ---------------------------------------------------------------------------------------------
# runs with the controller state recorded
# ---------------------------------------------------------------------------------------------
@dataclass
class RecordedRun:
    """A simulation with the controller's state ``z`` recorded on the same grid as the result.

    Attributes
    ----------
    result : SimulationResult
    states : (T, nz) array
        ``z`` at ``result.t``.
    scenario : Scenario
    """

    result: SimulationResult
    states: np.ndarray
    scenario: Scenario


def simulate_recording(scenario, controller: Controller, **simulate_options) -> RecordedRun:
    """:func:`~nf_pin.simulation.simulate` with the controller state ``z(t)`` recorded too (compiled path).

    Parameters
    ----------
    scenario : Scenario
        The run's scenario.
    controller : Controller
        The controller.
    **simulate_options
        Further keywords of :func:`~nf_pin.simulation.simulate`.

    Returns
    -------
    RecordedRun
        The result with ``z`` at its times (an empty (T, 0) array for a controller without state).
    """
    result = simulate(scenario, controller, record_controller_state=True, **simulate_options)
    states = result.controller_states if result.controller_states is not None else np.zeros((len(result.t), 0))
    return RecordedRun(result=result, states=states, scenario=scenario)


# ---------------------------------------------------------------------------------------------
# the Lyapunov function of Eq. (A.1)
# ---------------------------------------------------------------------------------------------
@dataclass
class LyapunovTrace:
    r"""The terms of Eq. (A.1) along a run.

    ``V = \tfrac12 S_e^T M(q) S_e + \tfrac12 S_0^T S_0 + q_e^T K r q_e
    + \tfrac12 tr(\tilde W^T \eta^{-1} \tilde W \Gamma^{-1})`` with ``G^{-1} = M(q)`` (the Appendix, "from
    (5)"), ``\tilde W = W - \hat W``, ``\eta`` of Eq. (37) at each instant (times the controller's
    ``rate_factors`` and warm-up ``\phi(t)``) and ``\Gamma`` its regressor-side gain (``I`` without one).

    Attributes
    ----------
    t : (T,) times.
    se, s0, qe, weights : (T,) the four terms, in the order of (A.1).
    total : (T,) their sum ``V``.
    W_ref : (n, n_a) the ``W`` used for the (unknown) true weights.
    W_ref_kind : str, how ``W_ref`` was obtained.
    """

    t: np.ndarray
    se: np.ndarray
    s0: np.ndarray
    qe: np.ndarray
    weights: np.ndarray
    total: np.ndarray
    W_ref: np.ndarray
    W_ref_kind: str

    def to_dict(self) -> dict:
        """JSON-ready dict of the terms.

        Returns
        -------
        dict
            ``t``, the four terms, ``total`` (lists) and ``W_ref_kind``; ``W_ref`` is left out.
        """
        return {"t": self.t.tolist(), "se": self.se.tolist(), "s0": self.s0.tolist(), "qe": self.qe.tolist(),
                "weights": self.weights.tolist(), "total": self.total.tolist(), "W_ref_kind": self.W_ref_kind}


def _desired_acceleration(run: RecordedRun) -> np.ndarray:
    _, _, ad = run.scenario.trajectory.evaluate(run.result.t)
    return ad


def fit_true_weights(controller: NFAdaptiveController, run: RecordedRun, *, ridge: float = 1e-3) -> np.ndarray:
    r"""The constant ``W`` that best explains the plant along the run, in the NF structure.

    For the real robot, Eqs. (16)-(19) with ``G^{-1} = M(q)`` and ``\sum \theta_i (A_i x + b_i)
    = -C(q, q') q' - G(q) + d`` (plant dynamics plus the scenario's disturbance ``d``): ``W`` is
    the least-squares solution of
    ``W (\theta \otimes h, \theta \otimes x, \theta) = M(q) h - C(q, q') q' - G(q) + d`` over the
    run's samples, ``h = C \bar A x + r S - C \dot x_d``, ``\theta`` at the controller's premise,
    regularised towards the identified weights ``\hat W(0)`` (ridge ``ridge`` relative to the
    mean squared regressor entry: the regressor columns are nearly collinear when rules overlap,
    and the plain least-squares ``W`` is then huge and arbitrary). This is the "true W" of the
    Theorem restricted to the states the run visited, the one nearest the model; the paper
    presupposes such a ``W`` but cannot give it.
    """
    res, sc = run.result, run.scenario
    plant = sc.plant
    q, v, qd, vd = res.q, res.v, res.q_desired, res.v_desired
    ad = _desired_acceleration(run)
    sig = controller.signals(q, v, qd, vd, ad, run.states)
    r = controller.r
    S = r * (q - qd) + (v - vd)
    h = r * (v - vd) + r * S - ad
    X = np.concatenate([q, v], axis=1)
    Phi = regressor(sig["theta"], h, X)
    target = np.empty_like(q)
    for k in range(len(q)):
        target[k] = plant.mass_matrix(q[k]) @ h[k] - plant.nonlinear_effects(q[k], v[k])
    if plant.friction is not None:
        target -= np.stack([plant.external_torque(a, b) for a, b in zip(q, v)])
    if sc.disturbance is not None:
        target += sc.disturbance.at(res.t)
    lam = ridge * float(np.mean(Phi ** 2)) * len(Phi)
    A = Phi.T @ Phi + lam * np.eye(Phi.shape[1])
    return np.linalg.solve(A, Phi.T @ target + lam * controller.W_init.T).T


def lyapunov_along(controller: NFAdaptiveController, run: RecordedRun, *, W_ref="fit") -> LyapunovTrace:
    r"""Eq. (A.1) along a recorded run.

    The true ``W`` is unknown. ``W_ref`` chooses its proxy: ``"fit"`` (default) the least-squares
    ``W`` of :func:`fit_true_weights` (the best constant weights for the plant on the run's
    states), ``"final"`` the last ``\hat W`` of the run (the weight term then ends at 0 by
    construction), or an (n, n_a) array (e.g. the final ``\hat W`` of a longer run).

    Parameters
    ----------
    controller : NFAdaptiveController
        The NF controller of the run.
    run : RecordedRun
        The run, with the controller's state recorded (:func:`simulate_recording`).
    W_ref : {"fit", "final"} or (n, n_a) array
        The proxy of the true weights (above).

    Returns
    -------
    LyapunovTrace
        The four terms of (A.1) and their sum at the run's times.

    Raises
    ------
    InvalidInputError
        An unknown ``W_ref`` or an array of the wrong shape.
    """
    res = run.result
    q, v, qd, vd = res.q, res.v, res.q_desired, res.v_desired
    ad = _desired_acceleration(run)
    sig = controller.signals(q, v, qd, vd, ad, run.states)
    if isinstance(W_ref, str):
        if W_ref == "fit":
            Wr, kind = fit_true_weights(controller, run), "least-squares fit of the plant on the run"
        elif W_ref == "final":
            Wr, kind = sig["W"][-1].copy(), "final W-hat of the run"
        else:
            raise InvalidInputError(f"W_ref must be 'fit', 'final' or an array, got {W_ref!r}")
    else:
        Wr, kind = np.asarray(W_ref, dtype=float), "given"
        if Wr.shape != (controller.n, controller.n_a):
            raise InvalidInputError(f"W_ref must have shape {(controller.n, controller.n_a)}, got {Wr.shape}")
    plant = run.scenario.plant
    Se, S0, qe = sig["Se"], sig["S0"], sig["q_e"]
    M = np.stack([plant.mass_matrix(qk) for qk in q])
    se_term = 0.5 * np.einsum("ti,tij,tj->t", Se, M, Se)
    s0_term = 0.5 * np.sum(S0 ** 2, axis=1)
    qe_term = np.sum(qe * controller.K * controller.r * qe, axis=1)
    Wt = Wr[None] - sig["W"]
    eta = sig["eta"]
    if controller.warmup is not None:  # the warm-up phi(t) of the rates
        eta = eta * np.array([controller.rate_factor(t) for t in res.t])[:, None]
    if controller.gamma is None:
        w_term = 0.5 * np.sum(np.sum(Wt ** 2, axis=2) / eta, axis=1)
    else:  # the regressor-side gain: 1/2 tr(W~^T eta^-1 W~ Gamma^-1), docs/controller.md Sec. 11
        w_term = 0.5 * np.sum(np.einsum("tja,ab,tjb->tj", Wt, np.linalg.inv(controller.gamma), Wt) / eta, axis=1)
    return LyapunovTrace(t=res.t.copy(), se=se_term, s0=s0_term, qe=qe_term, weights=w_term,
                         total=se_term + s0_term + qe_term + w_term, W_ref=Wr, W_ref_kind=kind)


# ---------------------------------------------------------------------------------------------
# the gain condition (30)
# ---------------------------------------------------------------------------------------------
def v_matrix(controller: NFAdaptiveController, theta: np.ndarray, W: np.ndarray) -> np.ndarray:
    r"""``V = \sum_i \theta_i V_i``, ``V_i = G_i^{-1} (C \bar A + r C) + A_i`` (Eqs. (27)-(28)).

    ``C \bar A + r C = [r^2, 2r]`` for diagonal ``r``. ``theta`` (T, m), ``W`` (n, n_a) or
    (T, n, n_a) (the estimates ``\hat G_i^{-1}``, ``\hat A_i`` read from it). Returns (T, n, 2n).
    """
    n, m = controller.n, controller.m
    W = np.asarray(W, dtype=float)
    if W.ndim == 2:
        W = W[None]
    Ginv = W[:, :, : n * m].reshape(W.shape[0], n, m, n).transpose(0, 2, 1, 3)          # (T|1, m, n, n)
    A = W[:, :, n * m: 3 * n * m].reshape(W.shape[0], n, m, 2 * n).transpose(0, 2, 1, 3)  # (T|1, m, n, 2n)
    CA_rC = np.concatenate([np.diag(controller.r ** 2), np.diag(2 * controller.r)], axis=1)  # (n, 2n)
    Vi = Ginv @ CA_rC + A
    return np.einsum("ti,tijk->tjk", theta, np.broadcast_to(Vi, (theta.shape[0],) + Vi.shape[1:]))


def nf_reference(controller: NFAdaptiveController, t, q_desired, v_desired, xhat_start) -> np.ndarray:
    r"""The NF state ``\hat x(t)`` in closed form, from ``\hat x(0)`` and the desired trajectory.

    Eq. (23) with (20) makes ``e = \hat q - q_d`` obey ``e'' + (r + r_0) e' + r r_0 e = 0`` per
    joint, whatever the plant and the weights do, so ``\hat x`` of a run is known from
    ``\hat x(0)`` (``x(0)`` or ``x_d(0)``, per ``xhat0``) alone: ``e = a e^{-r t} + b e^{-r_0 t}``
    (``(e_0 + (e_0' + r e_0) t) e^{-r t}`` when ``r = r_0``). ``t`` (T,), ``q_desired``,
    ``v_desired`` (T, n), ``xhat_start`` (2n,). Returns (T, 2n). Only for
    ``xhat_dynamics="reference"``: under ``"ts_model"`` (Eq. (20) driven by ``u_I``) ``\hat x``
    depends on the weights and is known only from the recorded run (:func:`simulate_recording`).

    Parameters
    ----------
    controller : NFAdaptiveController
        The NF controller (its ``r``, ``r0`` and ``xhat_dynamics`` are read).
    t : (T,) array
        Times (s), from the run's start.
    q_desired, v_desired : (T, n) arrays
        The desired trajectory at ``t``.
    xhat_start : (2n,) array
        ``\hat x`` at ``t[0]``.

    Returns
    -------
    (T, 2n) array
        ``\hat x(t) = (\hat q, \hat q')``.

    Raises
    ------
    InvalidInputError
        The controller's ``xhat_dynamics`` is not ``"reference"``.
    """
    if controller.xhat_dynamics != "reference":
        raise InvalidInputError("x-hat in closed form holds for xhat_dynamics='reference' only; for a "
                                f"{controller.xhat_dynamics!r} controller record the run (simulate_recording, or "
                                "simulate(..., record_controller_state=True))")
    t = np.asarray(t, dtype=float)[:, None] - float(np.asarray(t, dtype=float)[0])
    n = controller.n
    e0 = xhat_start[:n] - q_desired[0]
    de0 = xhat_start[n:] - v_desired[0]
    l1, l2 = -controller.r, -controller.r0
    same = np.isclose(l1, l2)
    diff = np.where(same, 1.0, l1 - l2)
    a = np.where(same, 0.0, (de0 - l2 * e0) / diff)
    b = e0 - a
    e = a * np.exp(l1 * t) + b * np.exp(l2 * t)
    de = a * l1 * np.exp(l1 * t) + b * l2 * np.exp(l2 * t)
    if np.any(same):  # repeated root -r
        c = de0 - l1 * e0
        e_r = (e0 + c * t) * np.exp(l1 * t)
        de_r = (c + l1 * (e0 + c * t)) * np.exp(l1 * t)
        e = np.where(same, e_r, e)
        de = np.where(same, de_r, de)
    return np.concatenate([q_desired + e, v_desired + de], axis=1)


def _premise_and_weights(controller: NFAdaptiveController, run_or_states, weights: str):
    """Firing strengths along a run (T, m) and the weights to read V_i from."""
    if weights not in ("initial", "current", "final"):
        raise InvalidInputError(f"weights must be 'initial', 'current' or 'final', got {weights!r}")
    if isinstance(run_or_states, RecordedRun):
        res = run_or_states.result
        ad = _desired_acceleration(run_or_states)
        sig = controller.signals(res.q, res.v, res.q_desired, res.v_desired, ad, run_or_states.states)
        W = {"initial": controller.W_init, "current": sig["W"], "final": sig["W"][-1]}[weights]
        return sig["theta"], W
    if hasattr(run_or_states, "q_desired") and getattr(run_or_states, "controller_states", None) is not None \
            and controller.xhat_dynamics != "reference":  # a result with its states recorded: as a RecordedRun
        res = run_or_states
        xhat, Ws = controller.split_state(res.controller_states)
        X = np.concatenate([res.q, res.v], axis=1) if controller.premise == "plant" else xhat
        W = {"initial": controller.W_init, "current": Ws, "final": Ws[-1]}[weights]
        zp = X[:, : controller.n] if controller.premise_q_only else X
        return firing_strengths(zp, controller.centers, controller.inv_widths), W
    if hasattr(run_or_states, "q_desired"):  # a SimulationResult: x-hat in closed form
        res = run_or_states
        if weights == "current":
            raise InvalidInputError("weights='current' needs a RecordedRun (simulate_recording)")
        x0 = (np.concatenate([res.q[0], res.v[0]]) if controller.xhat0 == "plant"
              else np.concatenate([res.q_desired[0], res.v_desired[0]]))
        if controller.premise == "plant":
            X = np.concatenate([res.q, res.v], axis=1)
        else:
            X = nf_reference(controller, res.t, res.q_desired, res.v_desired, x0)
        W = controller.W_init
        if weights == "final":
            if res.final_state is None:
                raise InvalidInputError("the result has no final state to read the final weights from")
            W = controller.split_state(res.final_state[2 * controller.n:])[1]
    else:
        X = np.atleast_2d(np.asarray(run_or_states, dtype=float))
        if X.ndim != 2 or X.shape[1] != 2 * controller.n:
            raise InvalidInputError(f"states must have shape (T, {2 * controller.n}), got {X.shape}")
        if weights != "initial":
            raise InvalidInputError("an array of premise states only goes with weights='initial'")
        W = controller.W_init
    zp = X[:, : controller.n] if controller.premise_q_only else X
    return firing_strengths(zp, controller.centers, controller.inv_widths), W


def v_max_along(controller: NFAdaptiveController, run_or_states, *, weights: str = "initial") -> float:
    r"""``V_max = \max_t \|V(t)\|_F`` of Eq. (30) along a run.

    ``run_or_states``: a :class:`RecordedRun`, a plain
    :class:`~nf_pin.simulation.SimulationResult` (``\hat x(t)`` then comes from
    :func:`nf_reference`, exact), or an array (T, 2n) of premise states. ``weights``:
    ``"initial"`` = ``\hat W(0)`` (the identified model), ``"current"`` = the recorded
    ``\hat W(t)`` (RecordedRun only), ``"final"`` = the last ``\hat W``. The Theorem's ``V`` is
    built from the true, unknown ``G_i^{-1}``, ``A_i``; the estimates stand in for them.

    Parameters
    ----------
    controller : NFAdaptiveController
        The NF controller of the run.
    run_or_states : RecordedRun, SimulationResult or (T, 2n) array
        The run, or its premise states (above).
    weights : {"initial", "current", "final"}
        Which ``\hat W`` stands in ``V`` (above).

    Returns
    -------
    float
        ``V_max``.

    Raises
    ------
    InvalidInputError
        An unknown ``weights``, or one the given run cannot provide, or states of the wrong shape.
    """
    theta, W = _premise_and_weights(controller, run_or_states, weights)
    V = v_matrix(controller, theta, W)
    return float(np.max(np.linalg.norm(V, axis=(1, 2))))


def gain_condition_for_run(arm, controller: NFAdaptiveController, run, *, weights: str = "initial",
                           samples: int = 100):
    r"""Eq. (30) for one run: ``K_m > M_G + 3/2 V_max (1 + 1/r_m)``.

    ``run`` is a :class:`RecordedRun` or a plain ``SimulationResult``. ``V_max`` from
    :func:`v_max_along`; ``M_G = \tfrac12 \sup \|\dot M\|`` from
    :func:`nf_pin.properties.verify_properties` (entry ``inertia_rate_bound``) on ``arm`` under
    the run's velocity bound ``\max_t |q'_j|`` (Remark 2 needs one, reading note 8); then
    :func:`nf_pin.properties.gain_condition`.

    Parameters
    ----------
    arm : Arm
        The plant of the run (its ``M_G`` is estimated).
    controller : NFAdaptiveController
        The NF controller of the run.
    run : RecordedRun or SimulationResult
        The run.
    weights : {"initial", "current", "final"}
        Which ``\hat W`` stands in ``V`` (:func:`v_max_along`).
    samples : int, default 100
        Random states of the ``M_G`` estimate (:func:`~nf_pin.properties.verify_properties`).

    Returns
    -------
    GainCondition
        Both sides of (30) and whether it holds.
    """
    result = run.result if isinstance(run, RecordedRun) else run
    v_bound = np.max(np.abs(result.v), axis=0)
    v_bound = np.where(v_bound > 0, v_bound, 1e-9)
    report = verify_properties(arm, samples=samples, velocity_bound=v_bound)
    rate_bound = report["inertia_rate_bound"].value
    assert isinstance(rate_bound, dict)
    M_G = float(rate_bound["M_G_at_velocity_bound"])
    V_max = v_max_along(controller, run, weights=weights)
    return gain_condition(controller.K, controller.r, M_G, V_max)
