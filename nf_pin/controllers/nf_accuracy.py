r"""The NF controller's optional terms built along the task (docs/controller.md, "Accuracy options").

Everything here works along the *task*: the desired trajectory ``x_d`` over the run's window (:func:`task_window`)
with the NF state on it (``\hat x = x_d``, the default ``xhat0 = "desired"``; then ``S_0 = 0`` and
``\hat h = -q_d''``), so that the regressor of Eq. (28) along the task is
``Y_d(t) = (\theta(x_d) \otimes (-q_d''), \theta(x_d) \otimes x_d, \theta(x_d))`` and the torque the
dynamic inversion (24) must give there is ``\tau_d`` with ``-W Y_d \approx \tau_d``.

- :func:`reference_period`: the common period of the reference's sinusoids (2 pi s for Eq. (31));
  :func:`task_window`: the window the task quantities are fitted over, one common period of the run's
  reference when it has one no longer than the run, else the whole run.
- :func:`task_regressor`: ``Y_d`` over the window.
- :func:`nominal_torque`: ``\tau_d`` = the *nominal arm's* inverse dynamics (RNEA) along ``x_d``: prior
  knowledge of the nominal model, as Slotine-Li's ``\theta(0)`` from the nominal parameters.
- :func:`model_torque`: ``\tau_d`` = the torque the *identified T-S model* needs: its
  ``q'' = \sum_i \theta_i (\bar A_i x + \bar B_i u + \bar b_i)`` (Eq. (7)) solved for ``u`` at
  ``(x_d, q_d'')``; inside the paper's information (the model and the task).
- :func:`task_weights`: the constant ``W`` with ``-W Y_d \approx \tau_d``, ridge-regularised towards
  the model's ``\hat W(0)`` on unit-RMS columns (the fit is ill-posed: cond(Y_d) ~ 1e8).
- :func:`task_gamma`: the regressor-side learning gain ``\Gamma`` (whitened task covariance plus a
  gain on the bias block); :func:`block_values`: one value per column block of ``W``.
- :func:`task_stiffness`: the law's fastest rates along ``Y_d`` (the composite memory term's, the learning
  law's integral gain), known before the run; the composite's ``kappa`` is capped from the first.
- :func:`accuracy_settings`: the terms' settings (``initial_weights = "task-nominal"``, ``gamma =
  "whiten"``, ``leak = (1, 0.3, 1e-3)``) turned into the constructor's arrays;
  :func:`constructor_settings` gives them from an :class:`~nf_pin.controllers.settings.NFSettings`,
  :func:`build_nf_controller` builds the controller of one.
- :func:`regressor_condition`: ``cond(Y)`` along a run.
"""

from __future__ import annotations

import math

import numpy as np

from nf_pin.controllers.base import RK4_REAL_LIMIT
from nf_pin.controllers.nf_adaptive import NFAdaptiveController, rate_norm_value, regressor
from nf_pin.controllers.settings import NFSettings, TaskWeights
from nf_pin.controllers.trajectory import paper_trajectory
from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.membership import firing_strengths

__all__ = ["TASK_SAMPLES", "TASK_STEP", "MAX_TASK_SAMPLES", "PERIOD_TOLERANCE", "MAX_PERIOD_MULTIPLE",
           "DEFAULT_RUN_DURATION", "REFERENCE_DT", "KAPPA_MARGIN", "INITIAL_WEIGHTS", "ACCURACY_KEYS",
           "reference_period", "task_window", "task_samples", "task_regressor", "memory_peak", "nominal_torque",
           "model_torque", "task_weights", "task_gamma", "block_values", "task_stiffness", "accuracy_settings",
           "task_inertia", "routh_rate_factors", "RATE_CAP_SAMPLES",
           "regressor_condition", "constructor_settings", "build_nf_controller"]

#: Spacing of the task samples (s), as near as a whole number of samples over the window allows.
TASK_STEP = 5e-3
#: Samples of one period of the paper's trajectory (2 pi s, Eq. (31)) at :data:`TASK_STEP`.
TASK_SAMPLES = 1257
#: At most this many samples over a window (a longer window is sampled more sparsely).
MAX_TASK_SAMPLES = 20_000
#: A sinusoid completes a whole number of cycles in a common period to within this many cycles (6e-4 rad):
#: far above the rounding of a task file's frequencies (6 decimals: below 1e-5 cycles at 0.3 rad/s).
PERIOD_TOLERANCE = 1e-4
#: A common period is looked for among the first this many multiples of the slowest sinusoid's period.
MAX_PERIOD_MULTIPLE = 10_000
#: The run length assumed when a trajectory without a common period comes without its run's duration (s).
DEFAULT_RUN_DURATION = 50.0
#: The RK4 step (s) the composite term's ``kappa`` is capped for: the simulator's default step.
REFERENCE_DT = 1e-3
#: The cap keeps the composite memory term's fastest rate times :data:`REFERENCE_DT` at most this
#: fraction of RK4's real-axis limit (:data:`~nf_pin.controllers.base.RK4_REAL_LIMIT`).
KAPPA_MARGIN = 0.5
#: ``initial_weights`` choices: the model's Eq. (35) weights, or fitted along the task to the torque
#: of the identified model or of the nominal arm.
INITIAL_WEIGHTS = ("identified", "task-model", "task-nominal")
#: The settings :func:`accuracy_settings` resolves (the rest go to the constructor as they are).
ACCURACY_KEYS = ("initial_weights", "task_ridge", "task_floor", "gamma", "gamma_eps", "gamma_bias", "leak", "rate_cap")
#: Configurations along the task at which :func:`routh_rate_factors` reads the inertia (evenly spaced samples).
RATE_CAP_SAMPLES = 500


def reference_period(trajectory, horizon: float, *, tol: float = PERIOD_TOLERANCE) -> float | None:
    r"""The common period (s) of the reference's sinusoids, or None when it has none up to ``horizon``.

    A :class:`~nf_pin.controllers.trajectory.SinusoidTrajectory` with frequencies ``\omega_{jk}`` repeats
    with period ``P`` when every sinusoid completes a whole number of cycles in ``P``:
    ``\omega_{jk} P / (2 \pi) \in \mathbb{N}``. ``P`` is then a multiple of the slowest sinusoid's period,
    ``P = q \, 2 \pi / \omega_{min}``; the smallest ``q >= 1`` (at most :data:`MAX_PERIOD_MULTIPLE`) with
    ``P <= horizon`` and every ``|\omega_{jk} P / (2 \pi) - round(.)| <= tol`` cycles gives it. Eq. (31)
    (frequencies 1, 2, 3, 4 rad/s): ``2 \pi``; the same pattern at frequency scale ``s``: ``2 \pi / s``;
    incommensurate frequencies (ratio ``\sqrt 2``): None. Sinusoids of zero amplitude or frequency take no
    part; a reference without any (a constant) has None.

    Parameters
    ----------
    trajectory : SinusoidTrajectory
        The reference (``omegas`` (n, K) rad/s, ``amplitude`` (n,)).
    horizon : float
        The longest period accepted (s), e.g. the run's duration.
    tol : float
        Tolerance on each sinusoid's number of cycles in the period.

    Returns
    -------
    float or None
        The period (s), or None.
    """
    omegas = np.abs(np.asarray(trajectory.omegas, dtype=float))
    moving = np.asarray(trajectory.amplitude, dtype=float) != 0
    w = omegas[moving].ravel()
    w = w[w > 0]
    if w.size == 0 or not np.all(np.isfinite(w)):
        return None
    base = 2 * math.pi / float(w.min())
    q_max = int(min(MAX_PERIOD_MULTIPLE, math.floor(min(float(horizon) / base * (1 + 1e-12), 1e18))))
    if q_max < 1:
        return None
    ratios = np.unique(w / w.min())
    q = np.arange(1, q_max + 1, dtype=float)
    cycles = q[:, None] * ratios[None, :]
    whole = np.all(np.abs(cycles - np.rint(cycles)) <= tol, axis=1)
    hits = np.flatnonzero(whole)
    return float(q[hits[0]] * base) if hits.size else None


def task_window(trajectory, duration: float | None) -> tuple[float, dict]:
    r"""The window ``[0, T_w)`` the task quantities are fitted over, and its record.

    One common period of the reference (:func:`reference_period`) when it has one no longer than the
    run's ``duration``, else the run itself, ``T_w = duration``: then the fitted quantities (the whitened
    ``\Gamma``, the task-fitted ``\hat W(0)``, the composite's ``\Gamma_c``) hold along the whole run, not
    only along its first part. Eq. (31) on a run of at least 2 pi s: exactly ``2 \pi``. ``duration`` None (a
    controller built without its run): the reference's common period; without one,
    :data:`DEFAULT_RUN_DURATION`.

    Returns
    -------
    window : float
        ``T_w`` (s).
    record : dict
        ``window_s``, ``kind`` (``"period"``, ``"run"``), ``duration_s`` (None when not known), ``note``.
    """
    known = duration is not None
    horizon = math.inf if duration is None else float(duration)
    period = reference_period(trajectory, horizon)
    if period is not None:
        kind, window = "period", period
        note = ("one common period of the run's reference" if known else
                "one common period of the reference (the run's duration is not known)")
    elif known:
        kind, window = "run", horizon
        note = "the whole run (the reference has no common period within it)"
    else:
        kind, window = "run", DEFAULT_RUN_DURATION
        note = (f"the run's duration is not known and the reference has no common period: the default run "
                f"length {DEFAULT_RUN_DURATION:g} s")
    return window, {"window_s": window, "kind": kind, "duration_s": horizon if known else None, "note": note}


def task_samples(window: float) -> int:
    """Samples over ``[0, window)``: :data:`TASK_STEP` apart (1257 over 2 pi s), 100 to :data:`MAX_TASK_SAMPLES`."""
    return int(min(MAX_TASK_SAMPLES, max(100, round(float(window) / TASK_STEP))))


def task_regressor(controller: NFAdaptiveController, trajectory, *, window: float = 2 * np.pi,
                   samples: int | None = None):
    r"""``(q_d, q_d', q_d'', Y_d)`` over ``[0, window)``: Eq. (28) at ``\hat x = x_d`` (``\hat h = -q_d''``).

    ``samples`` None: :func:`task_samples` (5 ms apart up to a cap). The default window is one period of
    Eq. (31); :func:`task_window` gives a run's.
    """
    n_samples = task_samples(window) if samples is None else int(samples)
    t = np.linspace(0.0, float(window), n_samples, endpoint=False)
    qd, vd, ad = trajectory.evaluate(t)
    X = np.concatenate([qd, vd], axis=1)
    zp = X[:, :controller.n] if controller.premise_q_only else X
    theta = firing_strengths(zp, controller.centers, controller.inv_widths)  # Eq. (9)
    return qd, vd, ad, regressor(theta, -ad, X)


def nominal_torque(arm, qd, vd, ad, disturbance=None) -> np.ndarray:
    r"""``\tau_d = M q_d'' + C q_d' + G - d`` of ``arm`` along the samples (RNEA, Pinocchio), (T, n)."""
    tau = np.stack([arm.inverse_dynamics(q, v, a) for q, v, a in zip(qd, vd, ad)])
    return tau if disturbance is None else tau - np.asarray(disturbance, dtype=float)


def model_torque(model, qd, vd, ad) -> np.ndarray:
    r"""The torque the T-S model needs along the samples: Eq. (7) solved for ``u``, (T, n).

    ``u = (\sum_i \theta_i \bar B_i)^{-1} (q_d'' - \sum_i \theta_i (\bar A_i x_d + \bar b_i))``.
    The controller's identified weights (35) give instead ``\sum_i \theta_i G_i^{-1} (q_d'' - \bar A_i x_d -
    \bar b_i)`` (the rule-wise inverses blended), which is not the blended model's inverse.
    """
    X = np.concatenate([qd, vd], axis=1)
    theta = model.firing(model.premise_of(X))
    Bsum = np.einsum("ti,ijk->tjk", theta, model.B_bar)
    rhs = ad - np.einsum("ti,ijk,tk->tj", theta, model.A_bar, X) - theta @ model.b_bar
    return np.linalg.solve(Bsum, rhs[..., None])[..., 0]


def task_weights(controller: NFAdaptiveController, Y: np.ndarray, tau: np.ndarray, *, ridge: float = TaskWeights.ridge,
                 floor: float = TaskWeights.floor, anchor=None) -> tuple[np.ndarray, dict]:
    r"""The constant ``W`` nearest ``anchor`` (default the model's ``\hat W(0)``) with ``-W Y_d \approx \tau_d``.

    ``min_W \sum_k |W Y_d(t_k) + \tau_d(t_k)|^2 + \lambda N \|(W - W_a) D\|_F^2``, ``D`` the RMS of the
    columns of ``Y_d``, floored at ``floor`` times the largest (``ridge`` = ``\lambda`` is relative and
    scale-free). The floor keeps the fit off the columns of rules the task hardly fires: on unit-RMS
    columns alone (``floor = 0``) a rule whose firing along the task is 1e-24 gets a weight near
    1e24 (measured on the UR5's train split: ``max |W|`` 1e10 to 1e100), the torque it does along the
    task is ordinary and any state that fires the rule gets it multiplied; with ``floor = 1e-3`` such a
    column's weight is penalised as if its RMS were 1e-3 of the largest (docs/controller.md Sec. 14).
    Returns ``(W, info)``; ``info``: RMS torque and RMS unexplained torque per joint (of ``W`` and of
    the anchor), ``\|W - W_a\| / \|W_a\|``, ``cond(Y_d)`` on the scaled columns, the columns floored.
    """
    ridge, floor = float(ridge), float(floor)
    if not np.isfinite(ridge) or ridge < 0:
        raise InvalidInputError(f"task_ridge must be a number >= 0, got {ridge}")
    if not (np.isfinite(floor) and 0 <= floor <= 1):
        raise InvalidInputError(f"the task fit's floor must be a number in [0, 1], got {floor}")
    Wa = controller.W_model if anchor is None else np.asarray(anchor, dtype=float)
    N = Y.shape[0]
    D = np.sqrt(np.mean(Y ** 2, axis=0))
    top = float(D.max()) if D.size else 0.0
    floored = int(np.count_nonzero(D < floor * top)) if top > 0 else 0
    D = np.maximum(D, floor * top)
    D = np.where(D > 0, D, 1.0)
    P = Y / D
    # unknown V = W D: min |P V^T + tau|^2 + ridge N |V - Wa D|^2 (normal equations)
    A = P.T @ P + ridge * N * np.eye(P.shape[1])
    W = np.linalg.solve(A, -P.T @ tau + ridge * N * (Wa * D).T).T / D
    sv = np.linalg.svd(P, compute_uv=False)
    info = {"torque_rms": np.sqrt(np.mean(tau ** 2, axis=0)).tolist(),
            "unexplained_rms": np.sqrt(np.mean((Y @ W.T + tau) ** 2, axis=0)).tolist(),
            "unexplained_rms_anchor": np.sqrt(np.mean((Y @ Wa.T + tau) ** 2, axis=0)).tolist(),
            "distance": float(np.linalg.norm(W - Wa) / np.linalg.norm(Wa)),
            "cond_task": float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf"), "ridge": ridge,
            "floor": floor, "columns_floored": floored}
    return W, info


def block_values(controller: NFAdaptiveController, values) -> np.ndarray:
    r"""(n_a,): one value per column block of ``W`` (Eq. (28)): the ``G^{-1}`` block (n m columns), the
    ``A`` block (2n m), the bias block (m)."""
    try:
        a, b, c = (float(v) for v in values)
    except (TypeError, ValueError):
        raise InvalidInputError(f"block values must be three numbers (G^-1, A, bias blocks), got {values!r}") from None
    n, m = controller.n, controller.m
    return np.concatenate([np.full(n * m, a), np.full(2 * n * m, b), np.full(m, c)])


def task_gamma(controller: NFAdaptiveController, Y: np.ndarray, *, eps: float = 1e-3,
               bias_gain: float = 0.0) -> np.ndarray:
    r"""``\Gamma = \Gamma_w + bias\_gain \cdot diag(0 | 0 | 1)``, symmetric positive definite.

    ``\Gamma_w \propto (R + \epsilon \, tr(R)/n_a \, I)^{-1}``, ``R = mean(Y_d Y_d^T)`` (whitening the
    task regressor, regularised), scaled so that ``mean(Y_d^T \Gamma_w Y_d) = mean(Y_d^T Y_d)``: along
    the task the learning loop's integral gain ``\eta Y^T \Gamma Y`` is on average Eq. (29)'s;
    ``\Gamma_w`` only redistributes it over the directions of ``W``. ``bias_gain`` is added on the
    bias block's columns (the constant direction a disturbance torque needs).
    """
    eps, bias_gain = float(eps), float(bias_gain)
    if not (np.isfinite(eps) and eps > 0 and np.isfinite(bias_gain) and bias_gain >= 0):
        raise InvalidInputError(f"gamma_eps must be > 0 and gamma_bias >= 0, got {eps}, {bias_gain}")
    R = Y.T @ Y / Y.shape[0]
    na = R.shape[0]
    G = np.linalg.inv(R + eps * np.trace(R) / na * np.eye(na))
    G = 0.5 * (G + G.T)
    G = G * (np.trace(R) / np.trace(R @ G))
    return G + np.diag(block_values(controller, (0.0, 0.0, bias_gain)))


def task_inertia(arm, model, qd: np.ndarray, vd: np.ndarray, *, samples: int = RATE_CAP_SAMPLES) -> np.ndarray:
    r"""``M_jj`` at up to ``samples`` evenly spaced points of the task's reference, (S, n): the nominal ``arm``'s
    ``M(q_d)`` (Pinocchio), or with ``arm`` None the identified ``model``'s ``(\sum_i \theta_i(x_d) \bar B_i)^{-1}``
    (Eq. (7)'s input matrix inverted: the model's inertia); a point where the model's matrix is singular is left
    out."""
    step = max(1, int(math.ceil(len(qd) / samples)))
    q, v = qd[::step], vd[::step]
    if arm is not None:
        return np.array([np.diag(arm.mass_matrix(qk)) for qk in q])
    theta = model.firing(model.premise_of(np.concatenate([q, v], axis=1)))
    B = np.einsum("ti,ijk->tjk", theta, model.B_bar)
    out = []
    for Bk in B:
        try:
            out.append(np.diag(np.linalg.inv(Bk)))
        except np.linalg.LinAlgError:
            continue
    return np.array(out).reshape(-1, qd.shape[1])


def routh_rate_factors(controller: NFAdaptiveController, Y: np.ndarray, inertia: np.ndarray, *,
                       margin: float) -> tuple[np.ndarray, np.ndarray]:
    r"""``(factors, ratio)``: per joint, the multiplier of the rates that keeps the learning loop ``margin`` inside its
    Routh bound, and the bound's use before it (:class:`~nf_pin.controllers.settings.RateCap`).

    Joint ``j`` alone (the others' coupling neglected) under ``u = -K S_e - \hat W Y``, ``S_e = e' + r e`` and Eq.
    (29): ``\hat W Y`` integrates ``S_e`` at the gain ``k_I = \eta_j Y^T \Gamma Y``, ``\eta_j`` the rate (37)
    (``c_j`` x ``rate_scale`` x the rate factor, over ``rate_norm``'s ``|Y| + 0.5``), so
    ``M s^3 + K s^2 + (K r + k_I) s + k_I r``: Routh's condition ``K (K r + k_I) > M k_I r`` holds for every
    ``k_I`` where ``K \ge M r``, else for ``k_I < B_j = K^2 r / (M r - K)``. ``ratio_j = \max_t k_I(t) / B_j``
    along the task regressor ``Y`` ((T, n_a), at ``\hat x = x_d``) with ``M`` = the largest of ``inertia``'s
    ``M_jj`` ((S, n), :func:`task_inertia`; 0 where ``K \ge M r``); ``factors_j = \min(1, margin / ratio_j)``.
    The warm-up (which only lowers the rates) and the composite term are left out.
    """
    K, r = controller.K, controller.r  # (n,) diagonal gains (pd.gain_matrix)
    n = K.size
    if inertia.size == 0 or Y.shape[0] == 0:
        return np.ones(n), np.zeros(n)
    G = controller.gamma
    energy = np.einsum("ti,ti->t", Y, Y if G is None else Y @ G)  # Y^T Gamma Y per sample
    y_sup = np.zeros(1)  # "sup": the running maximum along the task, as the law keeps it
    norm = np.array([rate_norm_value(y, controller.rate_norm, y_sup) for y in Y])
    gain = float(np.max(energy / (norm + 0.5)))
    eta = controller.rate_scale * controller.rates * controller.rate_factors
    excess = inertia.max(axis=0) * r - K  # M r - K with the joint's largest M_jj
    capped = excess > 0
    ratio = np.zeros(n)
    ratio[capped] = eta[capped] * gain / (K[capped] ** 2 * r[capped] / excess[capped])  # k_I / B_j
    factors = np.ones(n)
    over = ratio > margin
    factors[over] = margin / ratio[over]
    return factors, ratio


def memory_peak(Y: np.ndarray, gamma_c: np.ndarray | None, beta: float, window: float, *, periodic: bool,
                every: float = 0.05, reads: int = 120) -> tuple[float, float]:
    r"""The composite memory's ``\max_t \lambda_{max}(R(t) \Gamma_c)`` and ``\lambda_{max}(\bar R \Gamma_c)``.

    ``R(t)`` is the composite memory the law integrates, ``R' = -\beta R + Y Y^T`` from ``R(0) = 0``, along the
    samples ``Y`` ((T, n_a), ``[0, window)``, equally spaced), read every ``every`` seconds (at most ``reads``
    times over the window: a long window is read more sparsely); ``periodic``: ``Y`` is
    one period, repeated until ``R`` is in its periodic steady state (``e^{-\beta t} < 1e-3``) and the maximum is
    over the last period. ``\bar R = mean(Y Y^T) / \beta`` is the steady memory of the window's average. The memory
    forgets in ``1 / \beta`` (0.67 s for the default), much less than a period: ``R(t)`` follows the local
    excitation and its peak is 1.9-2.7 times ``\bar R``'s on the two-link tasks (measured).
    """
    T = Y.shape[0]
    h = float(window) / T
    Z = Y if gamma_c is None else Y @ _sqrtm(gamma_c)
    mean = float(np.linalg.eigvalsh(Z.T @ Z / T)[-1]) / beta
    block = max(1, int(round(every / h)), int(math.ceil(T / reads)))
    passes = 1 + (int(math.ceil(math.log(1e3) / (beta * window))) if periodic else 0)
    decay = np.exp(-beta * h * np.arange(block)[::-1])  # weight of sample i at the end of its block
    R = np.zeros((Y.shape[1], Y.shape[1]))
    peak = 0.0
    for p in range(passes):
        for k in range(0, T, block):
            Zb = Z[k:k + block]
            w = decay[-len(Zb):]
            R = math.exp(-beta * h * len(Zb)) * R + h * (Zb * w[:, None]).T @ Zb
            if p == passes - 1:
                peak = max(peak, float(np.linalg.eigvalsh(R)[-1]))
    return peak, mean


def _sqrtm(G: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (G + G.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def task_stiffness(controller: NFAdaptiveController, Y: np.ndarray, window: float, *, periodic: bool) -> dict:
    r"""The law's fastest rates along the task's regressor ``Y_d`` ((T, n_a) over ``[0, window)``), in 1/s.

    - ``composite_rate``: the composite term's fastest rate (docs/controller.md Sec. 12;
      :func:`~nf_pin.controllers.nf_adaptive.composite_law`). In the integral form (forgetting rate
      ``\beta`` = the composite's ``memory``, 1/s: the law integrates ``R' = -\beta R + Y_r Y_r^T``), the term
      ``-\kappa g (\hat W R + Q) \Gamma_c`` moves ``\hat W`` at the rates ``\kappa g \lambda(R(t) \Gamma_c)``: the
      fastest is ``\kappa \max_t \lambda_{max}(R(t) \Gamma_c)`` with ``R(t)`` the memory along ``Y_d``
      (:func:`memory_peak`; ``g <= 1``, the warm-up and onset factors, at 1); ``composite_rate_mean`` is the same
      with the steady memory of the average, ``\kappa \lambda_{max}(mean(Y_d Y_d^T) \Gamma_c) / \beta``. The
      gradient form (``memory = 0``): ``\kappa \max_t Y_d^T \Gamma_c Y_d``. RK4 is stable on it while
      ``composite_rate \cdot dt <= 2.785`` (measured on fig2 at two kappas: runs at 2.3 track, at 3.1 diverge).
      0 without the composite term.
    - ``law_rate``: the learning law's largest integral gain on ``S_e`` (Eq. (29) with Eq. (37)'s rates),
      ``\max_t \max_j \eta_j(t) Y_d^T \Gamma Y_d``, ``\eta_j = rate\_scale \, c_j \, rf_j / (\|Y_d\| +
      0.5)`` with the controller's reading of ``\|Y\|`` (``rate_norm``) and the warm-up factor at 1.

    Both are exact for the run when ``\hat x = x_d`` (``xhat0 = "desired"`` with the reference ``\hat x``),
    with the filtered regressor ``Y_r`` read as ``Y_d``.

    Returns
    -------
    dict
        ``composite_rate``, ``composite_rate_mean``, ``law_rate`` (1/s), ``composite_kappa`` (the kappa
        ``composite_rate`` is for).
    """
    Y = np.asarray(Y, dtype=float)
    gamma = controller.gamma
    GY = Y if gamma is None else Y @ gamma
    ygy = np.einsum("ti,ti->t", Y, GY)
    if controller.rate_norm == "max_entry":
        norm = np.max(np.abs(Y), axis=1)
    else:
        norm = np.sqrt(np.einsum("ti,ti->t", Y, Y))
        if controller.rate_norm == "sup":
            norm = np.maximum.accumulate(norm)
    c = controller.rate_scale * controller.rates * controller.rate_factors
    law = float(np.max(ygy / (norm + 0.5)) * np.max(c)) if Y.shape[0] else 0.0
    comp = controller.composite
    rate = mean = kappa = 0.0
    if comp is not None:
        kappa = float(comp["kappa"])
        G = controller.gamma_c
        if comp["memory"] > 0:
            peak, avg = memory_peak(Y, G, float(comp["memory"]), window, periodic=periodic)
            rate, mean = kappa * peak, kappa * avg
        else:
            rate = mean = kappa * float(np.max(np.einsum("ti,ti->t", Y, Y if G is None else Y @ G)))
    return {"composite_rate": rate, "composite_rate_mean": mean, "law_rate": law, "composite_kappa": kappa}


def accuracy_settings(model, arm, trajectory, settings: dict, *, duration: float | None = None) -> dict:
    r"""The NF constructor's settings with the accuracy options resolved along the task.

    ``settings`` are :class:`NFAdaptiveController`'s keyword arguments plus :data:`ACCURACY_KEYS`:
    ``initial_weights`` (:data:`INITIAL_WEIGHTS` or an array; ``"task-nominal"`` fits along
    ``trajectory`` to ``arm``'s inverse dynamics, ``arm`` the *nominal* arm; ``"task-model"`` to the
    torque ``model`` needs), ``task_ridge`` (1e-6), ``gamma`` (``"whiten"`` or an array), ``gamma_eps``
    (1e-3), ``gamma_bias`` (0), ``leak`` (three block values, :func:`block_values`, or an (n_a,) array).
    ``trajectory`` None: the arm's paper trajectory (Eq. (31)); ``duration`` the run's (s; None: not
    known). Every fit is over :func:`task_window` (``trajectory``, ``duration``).

    :func:`task_stiffness` along the window's ``Y_d`` is recorded (``stiffness``); with the composite term on,
    its ``kappa`` is capped so that ``composite_rate \cdot`` :data:`REFERENCE_DT` ``<=`` :data:`KAPPA_MARGIN`
    ``\cdot 2.785`` (RK4's real-axis limit): ``composite_kappa_asked`` / ``composite_kappa_used``.

    Returns the constructor's settings (``accuracy`` records the choices, the window and the stiffness).
    """
    settings = dict(settings)
    spec = {k: settings.pop(k) for k in ACCURACY_KEYS if k in settings}
    comp = settings.get("composite")
    if not spec and comp is None:
        return settings
    base = NFAdaptiveController(model, **{k: v for k, v in settings.items()
                                          if k in ("r", "K", "r0", "premise", "bias0", "xhat0")})
    traj = paper_trajectory(arm) if trajectory is None else trajectory
    window, window_record = task_window(traj, duration)
    qd, vd, ad, Y = task_regressor(base, traj, window=window)
    window_record["samples"] = int(Y.shape[0])
    record: dict = {}
    iw = spec.get("initial_weights", "identified")
    if isinstance(iw, str):
        if iw not in INITIAL_WEIGHTS:
            raise InvalidInputError(f"initial_weights must be one of {', '.join(INITIAL_WEIGHTS)} or an array, "
                                    f"got {iw!r}")
        record["initial_weights"] = iw
        if iw != "identified":
            tau = nominal_torque(arm, qd, vd, ad) if iw == "task-nominal" else model_torque(model, qd, vd, ad)
            W, info = task_weights(base, Y, tau, ridge=spec.get("task_ridge", TaskWeights.ridge),
                                   floor=spec.get("task_floor", TaskWeights.floor))
            settings["initial_weights"] = W
            record.update(task_ridge=info["ridge"], task_floor=info["floor"],
                          task_columns_floored=info["columns_floored"], task_max_weight=float(np.abs(W).max()),
                          task_fit_unexplained_rms=info["unexplained_rms"], task_fit_distance=info["distance"])
    elif iw is not None:
        settings["initial_weights"], record["initial_weights"] = iw, "array"
    g = spec.get("gamma")
    if isinstance(g, str):
        if g not in ("whiten", "identity"):
            raise InvalidInputError(f"gamma must be 'whiten', 'identity', an (n_a, n_a) array or None, got {g!r}")
        eps, bias = spec.get("gamma_eps", 1e-3), spec.get("gamma_bias", 0.0)
        if g == "whiten":
            settings["gamma"] = task_gamma(base, Y, eps=eps, bias_gain=bias)
        else:  # I plus the bias-block gain
            settings["gamma"] = np.eye(base.n_a) + np.diag(block_values(base, (0.0, 0.0, float(bias))))
        record.update(gamma=g, gamma_eps=eps, gamma_bias=bias)
    elif g is not None:
        settings["gamma"], record["gamma"] = g, "array"
    leak = spec.get("leak")
    if leak is not None:
        leak_arr = np.asarray(leak, dtype=float)
        if leak_arr.shape == (3,):
            record["leak_blocks"] = leak_arr.tolist()
            leak_arr = block_values(base, leak_arr)
        settings["leak"] = leak_arr
    if isinstance(comp, dict) and isinstance(comp.get("gamma"), str) and comp["gamma"] == "whiten":
        # the composite law's own Gamma_c: the whitened task covariance without the bias-block gain
        settings["composite"] = {**comp, "gamma": task_gamma(base, Y, eps=spec.get("gamma_eps", 1e-3))}
        record["composite_gamma"] = "whiten"
    cap = spec.get("rate_cap")
    if cap is not None:
        probe = NFAdaptiveController(model, **{k: v for k, v in settings.items() if k != "accuracy"})
        inertia = task_inertia(arm if cap["inertia"] == "arm" else None, model, qd, vd)
        factors, ratio = routh_rate_factors(probe, Y, inertia, margin=float(cap["margin"]))
        settings["rate_factors"] = probe.rate_factors * factors
        record["rate_cap"] = {"margin": float(cap["margin"]), "inertia": cap["inertia"], "ratio": ratio.tolist(),
                              "factors": factors.tolist()}
    record["task"] = "paper trajectory" if trajectory is None else "scenario trajectory"
    record["task_window"] = window_record
    record.update(_stiffness_record(model, settings, Y, window, periodic=window_record["kind"] == "period"))
    settings["accuracy"] = {**record, **settings.get("accuracy", {})}
    return settings


def _stiffness_record(model, settings: dict, Y: np.ndarray, window: float, *, periodic: bool) -> dict:
    """:func:`task_stiffness` of the controller ``settings`` build; with the composite term on, its kappa capped in
    ``settings`` (in place) so that its rate times :data:`REFERENCE_DT` is at most :data:`KAPPA_MARGIN` x 2.785."""
    probe = NFAdaptiveController(model, **{k: v for k, v in settings.items() if k != "accuracy"})
    stiff = task_stiffness(probe, Y, window, periodic=periodic)
    asked = stiff.pop("composite_kappa")
    out = {**stiff, "reference_dt": REFERENCE_DT, "rk4_limit": RK4_REAL_LIMIT}
    if probe.composite is None:
        return {"stiffness": out}
    limit = KAPPA_MARGIN * RK4_REAL_LIMIT / REFERENCE_DT
    used = asked
    if stiff["composite_rate"] > limit:
        used = asked * limit / stiff["composite_rate"]
        out["composite_rate"], out["composite_rate_mean"] = limit, stiff["composite_rate_mean"] * used / asked
        settings["composite"] = {**settings["composite"], "kappa": used}
    return {"stiffness": {**out, "composite_rate_dt_ref": out["composite_rate"] * REFERENCE_DT,
                          "composite_kappa_asked": asked, "composite_kappa_used": used,
                          "composite_kappa_capped": used < asked}}


def constructor_settings(settings: NFSettings) -> dict:
    """The :class:`NFAdaptiveController` keyword arguments plus :data:`ACCURACY_KEYS` of ``settings``.

    The law's fields pass as they are (``rate_factors`` only when set); each present term becomes
    the options :func:`accuracy_settings` resolves along the task: :class:`~nf_pin.controllers.settings.TaskWeights`
    ``initial_weights = "task-" + target``, ``task_ridge``; :class:`~nf_pin.controllers.settings.RegressorGain`
    ``gamma``, ``gamma_eps``, ``gamma_bias``; :class:`~nf_pin.controllers.settings.LeakShaping` ``leak`` (three
    block values); :class:`~nf_pin.controllers.settings.Warmup` ``warmup = (T_w, phi_0)``;
    :class:`~nf_pin.controllers.settings.Composite` the ``composite`` dict (``bracket = "identified"``);
    :class:`~nf_pin.controllers.settings.RateCap` the ``rate_cap`` dict (``margin``, ``inertia``).
    """
    law = settings.law
    out: dict = {k: getattr(law, k) for k in ("rate_scale", "rate_norm", "xhat_dynamics", "xhat0", "premise", "sigma",
                                             "W0", "bias0", "r0")}
    for k in ("K", "r", "rates", "rate_factors"):
        if getattr(law, k) is not None:
            out[k] = getattr(law, k)
    if settings.initial_weights is not None:
        out.update(initial_weights=f"task-{settings.initial_weights.target}", task_ridge=settings.initial_weights.ridge,
                   task_floor=settings.initial_weights.floor)
    if settings.gamma is not None:
        out.update(gamma=settings.gamma.kind, gamma_eps=settings.gamma.eps, gamma_bias=settings.gamma.bias)
    if settings.leak is not None:
        out["leak"] = settings.leak.blocks
    if settings.warmup is not None:
        out["warmup"] = (settings.warmup.time, settings.warmup.phi0)
    c = settings.composite
    if c is not None:
        out["composite"] = {"lam": c.lam, "kappa": c.kappa, "gamma": c.gamma, "scale": c.scale,
                            "bracket": "identified", "memory": c.memory, "onset": c.onset}
    if settings.rate_cap is not None:
        out["rate_cap"] = {"margin": settings.rate_cap.margin, "inertia": settings.rate_cap.inertia}
    return out


def build_nf_controller(model, settings: NFSettings, arm, trajectory=None, *, duration: float | None = None,
                        name: str | None = None, variant: str = "") -> NFAdaptiveController:
    """The NF controller of ``settings`` on ``model``: its terms built along ``trajectory`` on the nominal ``arm``.

    ``trajectory`` None: the arm's paper trajectory (Eq. (31)); ``duration``: the run's (s), which sets the
    window the terms are fitted over (:func:`task_window`; None: not known). The controller keeps
    ``settings`` (:attr:`NFAdaptiveController.resolved_settings`, printed with every run).
    """
    kwargs = accuracy_settings(model, arm, trajectory, constructor_settings(settings), duration=duration)
    controller = NFAdaptiveController(model, name=name or settings.controller, variant=variant, **kwargs)
    controller.resolved_settings = settings
    return controller


def regressor_condition(controller: NFAdaptiveController, result, trajectory) -> float:
    r"""``cond(Y)`` along a run: the (T, n_a) regressor of Eq. (28) on unit-RMS columns.

    ``result`` a :class:`~nf_pin.simulation.SimulationResult` recorded with ``record_controller_state=True``
    (``Y`` from :meth:`NFAdaptiveController.signals` on the recorded ``\hat x``, whatever its dynamics),
    ``trajectory`` the run's desired trajectory (for ``q_d''``). The larger, the slower the weakly
    excited directions of ``W`` learn with one scalar rate per joint (Eq. (37)). NaN for a run that
    stopped (diverged) before two records.
    """
    Z = getattr(result, "controller_states", None)
    if Z is None:
        raise InvalidInputError("regressor_condition needs a run recorded with record_controller_state=True")
    T = min(len(result.t), len(Z))
    if T < 2:
        return float("nan")
    ad = trajectory.evaluate(np.asarray(result.t[:T], dtype=float))[2]
    Y = controller.signals(result.q[:T], result.v[:T], result.q_desired[:T], result.v_desired[:T], ad, Z[:T])["Y"]
    Y = Y[np.all(np.isfinite(Y), axis=1)]
    D = np.sqrt(np.mean(Y ** 2, axis=0))
    sv = np.linalg.svd(Y / np.where(D > 0, D, 1.0), compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
