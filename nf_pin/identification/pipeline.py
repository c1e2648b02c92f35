r"""Sec. 2.4 on any arm, end to end: GK product-space clustering, Eq. (12) premises, Eq. (10) least squares.

Steps (``docs/identification.md`` has the equations and our readings):

1. **Data** (:func:`~nf_pin.identification.data.collect_data`): N samples of ``x = (q, q')``, ``u`` and
   ``q''``.
2. **Clustering**: Gustafson-Kessel with fuzzifier ``m`` (the paper's w = 2) in the product
   space ``Z = [x, u, q'']`` (Babuska & Verbruggen 1997: clusters are local linear regimes of
   the regression ``q'' = f(x, u)``, the hyper-planes the consequents then fit), columns
   standardised (GK is scale-invariant; this only conditions the numerics).
   ``clustering_space="premise"`` clusters ``z`` alone.
3. **Premise, Eq. (12)**: the partition ``mu_it`` projected onto the premise ``z`` (= x):
   ``c_ij = sum_t mu_it z_j(t) / sum_t mu_it``,
   ``delta_ij = kappa sqrt(sum_t mu_it (z_j(t) - c_ij)^2 / sum_t mu_it)`` (the division inside
   the root: a weighted standard deviation; ``width_formula="printed"`` puts it outside, as
   typeset), Gaussians of Eq. (11).
4. **Consequents**: ``theta_i(z(t))`` from those Gaussians (so that the model fitted is the
   model used), then global least squares, Eq. (10), on the rows
   ``(theta (x) x, theta (x) u[, theta])`` -> ``q''`` for all rules at once (``fit="global"``),
   or weighted least squares one rule at a time with weights ``theta_i`` (``fit="local"``).
   ``bias=False`` (default) leaves ``b_bar_i = 0`` as Sec. 4.2 does. ``ridge`` adds Tikhonov
   regularisation on unit-RMS columns. ``consequent_weights="partition"`` uses the GK
   memberships instead of the Gaussians (the order of Sec. 2.4: LS first, premise after).
   ``fit_target="inverse"`` fits the parameters of Eq. (22) directly (u on
   ``(theta (x) q'', theta (x) x[, theta])``).
5. **Checks**: VAF on the training data and on a separate validation run (another excitation
   seed), the G_i report, ``sum theta_i G_i^{-1}`` vs ``M(q)`` on the validation states, and a
   free run of the model driven by the recorded torques.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field

import numpy as np

from nf_pin.checks import bounded_number, keywords_checked, number, one_of, whole_number
from nf_pin.controllers.settings import IdentifySettings
from nf_pin.exceptions import InvalidInputError
from nf_pin.fuzzy.clustering import GKResult, gustafson_kessel
from nf_pin.fuzzy.fit import (
    FIT_TARGETS,
    FITS,
    PAPER_FUZZIFIER,
    PAPER_KAPPA,
    PAPER_RULES,
    WIDTH_FORMULAS,
    fit_consequents,
    fit_inverse_consequents,
    parameter_count,
    premise_parameters,
    vaf,
)
from nf_pin.fuzzy.prior import fit_prior_consequents, select_weight
from nf_pin.fuzzy.spd import CONSEQUENT_CONSTRAINTS, fit_spd_consequents
from nf_pin.fuzzy.ts_model import GInverseDeviation, GReport, TSModel
from nf_pin.identification.closed_loop import closed_loop_run
from nf_pin.identification.data import EXCITATION_SIGNALS, IdentificationData, collect_data
from nf_pin.identification.design import applied_prior, design_for, resolve_design
from nf_pin.identification.prior import CONSEQUENT_PRIORS, nominal_prior
from nf_pin.limits import IDENTIFICATION_SAMPLES
from nf_pin.simulation.integrator import integrate

__all__ = ["IdentificationResult", "FreeRunResult", "identify", "free_run", "arm_fingerprint", "FREE_RUN_MODES",
           "CLUSTERING_SPACES", "CONSEQUENT_WEIGHTS"]

CLUSTERING_SPACES = ("product", "premise")
CONSEQUENT_WEIGHTS = ("gaussian", "partition")
#: ``consequent_constraint="auto"`` keeps the SPD fit unless its smallest validation VAF is below the
#: unconstrained fit's by more than this.
AUTO_VAF_MARGIN = 0.05
#: The n-DOF design prefers a candidate with PD G_i only when it predicts: smallest validation VAF >= this.
DESIGN_MIN_VAF = 0.8
#: GK iteration cap (its own default, 200, stops two-link runs just short of tol = 1e-6).
GK_MAX_ITER = 1000
#: Free-run divergence bounds (as the simulator's).
_FREE_RUN_Q_BOUND = 100.0
_FREE_RUN_V_BOUND = 1000.0


# ---------------------------------------------------------------------------- free run
@dataclass
class FreeRunResult:
    """The T-S model integrated open loop with the recorded torques, against the arm's run.

    Attributes
    ----------
    t : (T,) array
        Times reached (up to divergence).
    q_model : (T, n) array
        The model's joint positions.
    q_arm : (T, n) array
        The recorded positions of the arm.
    rms : (n,) array
        RMS of ``q_model - q_arm`` over ``t`` (over the part run before a divergence).
    replay_rms : (n,) array or None
        Same for the true arm replayed with the same (interpolated) torques: the error the
        open-loop replay itself causes, a floor for :attr:`rms`.
    diverged : bool
        True when the model's state left the bounds before the end.
    t_diverged : float or None
        When the model's state left the bounds (|q| <= 100, |q'| <= 1000) or became non-finite.
    message : str
        Why the free run stopped early (empty when it completed).
    """

    t: np.ndarray
    q_model: np.ndarray
    q_arm: np.ndarray
    rms: np.ndarray
    replay_rms: np.ndarray | None = None
    diverged: bool = False
    t_diverged: float | None = None
    message: str = ""

    def to_dict(self) -> dict:
        """JSON-ready summary of the free run (the series are left out).

        Returns
        -------
        dict
            ``rms``, ``replay_rms`` (lists or None), ``diverged``, ``t_diverged``, ``message`` and
            the ``duration`` reached (s).
        """
        return {"rms": self.rms.tolist(), "replay_rms": None if self.replay_rms is None else self.replay_rms.tolist(),
                "diverged": self.diverged, "t_diverged": self.t_diverged, "message": self.message,
                "duration": float(self.t[-1] - self.t[0]) if self.t.size else 0.0}


def _bounds_left(n: int):
    """The free runs' divergence test (as the simulator's bounds).

    For :func:`~nf_pin.simulation.integrator.integrate`.
    """
    def stop(x: np.ndarray) -> str:
        if not np.all(np.isfinite(x)) or np.max(np.abs(x[:n])) > _FREE_RUN_Q_BOUND \
                or np.max(np.abs(x[n:2 * n])) > _FREE_RUN_V_BOUND:
            return f"left the bounds |q| <= {_FREE_RUN_Q_BOUND:g}, |q'| <= {_FREE_RUN_V_BOUND:g}"
        return ""
    return stop


def _integrate(f, x0: np.ndarray, t: np.ndarray, u: np.ndarray, substeps: int):
    """The one RK4 with ``u`` linear between samples; stops on divergence."""
    run = integrate(lambda _t, x, uu: f(x, uu), x0, t, substeps=substeps, u=u, stop=_bounds_left(u.shape[1]))
    message = f"free run {run.message} at t = {run.t_stop:.3g} s" if run.stopped else ""
    return run.x, message, run.t_stop


FREE_RUN_MODES = ("open-loop", "closed-loop")


def free_run(model: TSModel, data: IdentificationData, *, arm=None, mode: str = "open-loop",
             substeps: int = 4) -> FreeRunResult:
    """Simulate the T-S model (Eq. (7)) against the arm's recorded run ``data``.

    ``mode="open-loop"``: integrate from ``x(0)`` with the recorded torques ``u`` (linear
    between samples, RK4 with ``substeps`` per sample period). With ``arm`` given, the arm is
    replayed the same way (``replay_rms``): an arm under gravity is a (chaotic) multiple
    pendulum, so even the exact model drifts open loop; that drift is the floor.

    ``mode="closed-loop"``: run the controller that produced the data (PD + the same seeded
    excitation, ``data.controller``) on the model instead of the arm, RK4 at 2 ms (or the
    data's simulation step) from the scenario's initial state, and compare q at the sample times. This is the
    free run that stays meaningful over seconds.

    A diverging model is reported (``diverged``, ``t_diverged``), never raised.

    Parameters
    ----------
    model : TSModel
        The identified model.
    data : IdentificationData
        The arm's recorded run.
    arm : Arm, optional
        The arm, replayed open loop for the ``replay_rms`` floor.
    mode : {"open-loop", "closed-loop"}
        Which free run (above).
    substeps : int, default 4
        RK4 steps per sample period of the open-loop run.

    Returns
    -------
    FreeRunResult
        The model's and the arm's positions and the RMS of their difference.

    Raises
    ------
    InvalidInputError
        The data and the model have different numbers of joints, an unknown ``mode``, or a
        closed-loop run on data that do not record their controller and scenario.
    """
    if data.n != model.n:
        raise InvalidInputError(f"data have {data.n} joints, the model {model.n}")
    if mode not in FREE_RUN_MODES:
        raise InvalidInputError(f"free-run mode must be one of {', '.join(FREE_RUN_MODES)}, got {mode!r}")
    n = model.n
    t, u = data.t, data.u
    if mode == "closed-loop":
        if data.controller is None or data.scenario is None:
            raise InvalidInputError(
                "a closed-loop free run needs data collected by collect_data (controller, scenario)")
        with np.errstate(all="ignore"):
            ts, xs, message, t_left = closed_loop_run(model, data)
        T = xs.shape[0]
        err = xs[:, :n] - data.q[:T]
        diverged = bool(message)
        return FreeRunResult(t=ts, q_model=xs[:, :n], q_arm=data.q[:T].copy(),
                             rms=np.sqrt(np.mean(err ** 2, axis=0)), diverged=diverged,
                             t_diverged=t_left, message=message)

    def f_model(x, uu):
        return model.state_derivative(x, uu)

    with np.errstate(all="ignore"):
        xs, message, t_left = _integrate(f_model, data.x[0], t, u, substeps)
    T = xs.shape[0]
    err = xs[:, :n] - data.q[:T]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    replay = None
    if arm is not None:
        def f_arm(x, uu):
            return np.concatenate([x[n:], arm.forward_dynamics(x[:n], x[n:], uu)])

        try:
            xa, _, _ = _integrate(f_arm, data.x[0], t, u, substeps)
            replay = np.sqrt(np.mean((xa[:, :n] - data.q[: xa.shape[0]]) ** 2, axis=0))
        except InvalidInputError:  # the replay itself went non-finite
            replay = None
    diverged = bool(message)
    return FreeRunResult(t=t[:T].copy(), q_model=xs[:, :n], q_arm=data.q[:T].copy(), rms=rms, replay_rms=replay,
                         diverged=diverged, t_diverged=t_left, message=message)


# ---------------------------------------------------------------------------- identify
def arm_fingerprint(arm) -> str:
    """A hash of what identification sees: joint structure, placements, inertias, limits, friction.

    Written into a model's metadata (``info["arm_fingerprint"]``) by :func:`identify`, so that a
    model is not used on another arm (:func:`nf_pin.runner.factory.check_model`); it also keys
    the model cache (:func:`nf_pin.identification.nf_model`).
    """
    model = arm.model
    h = hashlib.sha256()
    h.update(str(arm.name).encode())
    for j in range(1, model.njoints):
        h.update(model.joints[j].shortname().encode())
        h.update(np.asarray(model.jointPlacements[j].homogeneous, dtype=float).tobytes())
        h.update(np.asarray(model.inertias[j].toDynamicParameters(), dtype=float).tobytes())
    lo, hi = arm.position_limits
    h.update(lo.tobytes() + hi.tobytes() + arm.effort_limits.tobytes())
    h.update(np.asarray(model.gravity.linear, dtype=float).tobytes())
    h.update(b"friction" if arm.friction is not None else b"")
    return h.hexdigest()[:16]


@dataclass
class IdentificationResult:
    """What :func:`identify` found, and how good it is.

    Attributes
    ----------
    model : TSModel
        The identified T-S model.
    data, validation : IdentificationData
        Training data and the separate validation run (None when not available).
    clustering : GKResult
        The Gustafson-Kessel clustering the rules come from.
    vaf_train, vaf_validation : (n,) arrays
        VAF of each joint acceleration, on the training and validation data (against the
        derivatives the data carry: true, or estimated from q).
    vaf_validation_true : (n,) array or None
        Validation VAF against the simulator's true q'' (when the data know it).
    g_report : GReport
        The checks of the consequent matrices G_i (symmetry, positive definiteness).
    g_inverse_vs_m : GInverseDeviation or None
        On the validation states (needs the arm).
    free_run : FreeRunResult or None
        Open-loop free run on the validation run (recorded torques).
    closed_loop : FreeRunResult or None
        Closed-loop free run on the validation run (the data's controller driving the model).
    firing : dict
        How selective theta is along the training data: mean of ``max_i theta_i`` and the mean
        effective number of rules ``exp(entropy(theta))`` (m when theta is uniform, 1 when one
        rule fires alone).
    settings : dict
        The identification settings used.
    wall_s : float
        Wall-clock seconds the identification took.
    """

    model: TSModel
    data: IdentificationData
    validation: IdentificationData | None
    clustering: GKResult
    vaf_train: np.ndarray
    vaf_validation: np.ndarray | None
    vaf_validation_true: np.ndarray | None
    g_report: GReport
    g_inverse_vs_m: GInverseDeviation | None
    free_run: FreeRunResult | None
    closed_loop: FreeRunResult | None = None
    firing: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    wall_s: float = 0.0

    def __repr__(self) -> str:
        s = self.settings
        vaf = self.vaf_validation if self.vaf_validation is not None else self.vaf_train
        which = "validation" if self.vaf_validation is not None else "train"
        pd = int(np.sum(self.g_report.positive_definite_rules))
        return (f"IdentificationResult({self.model.info.get('arm')!r}: {self.model.n_rules} rules, {s.get('fit')} fit, "
                f"kappa {s.get('kappa', float('nan')):g}; VAF {which} ({', '.join(f'{v:.3f}' for v in vaf)}); "
                f"G_i PD {pd}/{self.model.n_rules})")

    def summary(self) -> str:
        """A few readable lines: settings, VAF, the G_i checks, G^-1 vs M, the free runs (``print(res.summary())``).

        Returns
        -------
        str
            The one-line repr, then one line per check.
        """
        def nums(values) -> str:
            return ", ".join(f"{v:.3g}" for v in values)

        s, g = self.settings, self.g_report
        lines = [repr(self),
                 f"  {s.get('samples')} samples every {s.get('dt')} s, b_i {'fitted' if s.get('bias') else '= 0'}, "
                 f"{self.model.neurons} neurons, GK {'converged' if self.clustering.converged else 'NOT converged'} "
                 f"in {int(self.clustering.n_iter)} iterations, {self.wall_s:.1f} s",
                 f"  VAF of q'': train ({', '.join(f'{v:.4f}' for v in self.vaf_train)})"
                 + (f", validation ({', '.join(f'{v:.4f}' for v in self.vaf_validation)})"
                    if self.vaf_validation is not None else ""),
                 f"  G_i symmetric {'yes' if g.symmetric else 'no'}, positive definite in "
                 f"{int(np.sum(g.positive_definite_rules))} of {self.model.n_rules} rules"]
        if self.g_inverse_vs_m is not None:
            lines.append(f"  sum theta_i G_i^-1 vs M: mean {100 * self.g_inverse_vs_m.mean:.1f} % "
                         f"(relative Frobenius error on the validation states)")
        for label, run in (("closed loop", self.closed_loop), ("recorded u", self.free_run)):
            if run is not None:
                lines.append(f"  free run, {label}: RMS q error ({nums(run.rms)}) rad"
                             + (f", diverged at t = {run.t_diverged:.3g} s" if run.diverged else ""))
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready summary.

        Returns
        -------
        dict
            The settings, the VAFs, the checks, the free runs, the clustering's convergence, the
            data's and the model's dicts and the wall time.
        """
        return {
            "settings": self.settings, "rules": self.model.n_rules, "n": self.model.n, "neurons": self.model.neurons,
            "vaf_train": self.vaf_train.tolist(),
            "vaf_validation": None if self.vaf_validation is None else self.vaf_validation.tolist(),
            "vaf_validation_true": None if self.vaf_validation_true is None else self.vaf_validation_true.tolist(),
            "g_report": self.g_report.to_dict(),
            "g_inverse_vs_m": None if self.g_inverse_vs_m is None else self.g_inverse_vs_m.to_dict(),
            "free_run": None if self.free_run is None else self.free_run.to_dict(),
            "closed_loop": None if self.closed_loop is None else self.closed_loop.to_dict(),
            "firing": self.firing,
            "clustering": {"method": self.clustering.method, "n_iter": int(self.clustering.n_iter),
                           "converged": bool(self.clustering.converged),
                           "objective": (float(self.clustering.objective[-1])
                                         if self.clustering.objective.size else None)},
            "data": self.data.to_dict(), "validation": None if self.validation is None else self.validation.to_dict(),
            "model": self.model.to_dict(), "wall_s": self.wall_s,
        }


def _firing_stats(theta: np.ndarray) -> dict:
    with np.errstate(divide="ignore", invalid="ignore"):
        ent = -np.sum(np.where(theta > 0, theta * np.log(theta), 0.0), axis=1)
    return {"mean_max_theta": float(np.mean(theta.max(axis=1))), "effective_rules": float(np.mean(np.exp(ent))),
            "rules": int(theta.shape[1])}


#: The heaviest Tikhonov weight (beyond it the consequents are zero to every digit, and 1e308 overflows the solve).
MAX_RIDGE = 1e12


def _check_settings(rules, kappa, fit, m, ridge, clustering_space, consequent_weights, premise, seed):
    rules = whole_number(rules, "rules", minimum=1)
    kappa = number(kappa, "kappa (the width scale of Eq. (12))", minimum=0, strict=True)
    one_of(fit, "fit", FITS)
    m = number(m, "fuzzifier m (the paper's w)", minimum=1, strict=True)
    ridge = bounded_number(ridge, "ridge", low=0, high=MAX_RIDGE, hint="a heavier weight only zeroes the consequents")
    one_of(clustering_space, "clustering_space", CLUSTERING_SPACES)
    one_of(consequent_weights, "consequent_weights", CONSEQUENT_WEIGHTS)
    whole_number(seed, "seed", minimum=0)
    one_of(premise, "premise", ("x", "q"))
    return rules, kappa, m, ridge


@keywords_checked
def identify(arm_or_data, *, rules: int = PAPER_RULES, kappa: float = PAPER_KAPPA, fit: str = "global",
             bias: bool = False, ridge: float = 0.0, m: float = PAPER_FUZZIFIER, seed: int = 0,
             samples: int = 400, dt: float = 0.02, clustering_space: str | None = None,
             consequent_weights: str = "gaussian", premise: str = "x", excitation: float | None = None,
             excitation_signal: str = "multisine", width_formula: str = "root", fit_target: str = "forward",
             consequent_constraint: str | None = None,
             estimate_derivatives: bool = False, scenario: str = "fig2", arm=None,
             validation_data: IdentificationData | None = None, free_run_check: bool = True,
             gk_options: dict | None = None, consequent_prior: str | None = None,
             prior_weight: float | None = None, settings: IdentifySettings | None = None) -> IdentificationResult:
    """Identify the dynamic T-S model of Sec. 2.4 (module docstring for the steps).

    The settings come as one :class:`~nf_pin.controllers.settings.IdentifySettings` (``settings``; the
    keywords of the same names are then not read), or as the keywords below.

    Parameters
    ----------
    arm_or_data : Arm or IdentificationData
        An arm (data are collected with :func:`collect_data`, seed ``seed``; validation with
        seed ``seed + 1``), or ready-made data (pass ``arm=`` for the G^-1 vs M check and the
        validation run).
    rules : int
        Number of rules m (8 in Sec. 4.1).
    kappa : float
        Width scale of Eq. (12) (9.8 in Sec. 4.1).
    fit : {"global", "local"}
        Eq. (10) global least squares, or local weighted least squares.
    bias : bool
        Fit ``b_bar_i`` (the paper does not, Sec. 4.2).
    ridge : float
        Tikhonov weight on unit-RMS regressor columns.
    m : float
        GK fuzzifier (the paper's w = 2).
    seed : int
        Seed of the excitation and of the GK initialisation.
    samples, dt, excitation, estimate_derivatives, scenario
        Passed to :func:`collect_data`; ``excitation=None`` (default): the arm's design (0.1 on the
        paper's arm, :data:`~nf_pin.identification.design.NDOF_EXCITATION` elsewhere).
    excitation_signal : {"multisine", "steps"}
        The excitation torque's signal (:func:`~nf_pin.identification.data.excitation_signal`): a
        multisine in [0.1, 5] Hz (default), or random levels held over each sampling period, which
        the PD loop has not yet answered when a sample is taken (the torque then varies
        independently of the state at the samples; docs/identification.md, "Excitation signal").
    clustering_space : {"product", "premise"} or None
        Cluster ``[x, u, q'']`` or the premise ``z`` alone. None (default): the arm's design
        (:mod:`nf_pin.identification.design`: product on the paper's arm, premise on other arms).
    consequent_weights : {"gaussian", "partition"}
        Weights of the least squares: theta from the fitted Gaussians (default), or the GK
        partition itself.
    premise : {"x", "q"}
        Premise variables: the state (default, Sec. 4.1) or the joint positions.
    width_formula : {"root", "printed"}
        Eq. (12) with the division inside the root (default) or as printed, outside it (docs/readings.md).
    fit_target : {"forward", "inverse"}
        Fit Eq. (10) and invert ``B_bar_i`` (default), or the parameters of Eq. (22) directly
        (:func:`~nf_pin.fuzzy.fit.fit_inverse_consequents`).
    consequent_constraint : {"none", "spd", "auto"} or None
        ``"spd"``: every G_i symmetric positive definite by construction
        (:func:`~nf_pin.fuzzy.spd.fit_spd_consequents`, local forward fits only); ``"auto"``: the
        least squares, replaced by the SPD fit when one of its G_i is not positive definite (local
        forward fits; otherwise as ``"none"``). None (default): the arm's design (``"none"`` on
        the paper's arm, ``"auto"`` elsewhere).
    validation_data : IdentificationData, optional
        Overrides the validation run.
    free_run_check : bool
        Run the open-loop free run on the validation data.
    gk_options : dict, optional
        Extra keyword arguments of :func:`gustafson_kessel` (``gamma``, ``beta``, ``tol``, ...).
    consequent_prior : {"none", "nominal"} or None
        ``"nominal"``: the consequents are fitted in the inverse form of Eq. (22) with each ``G_i^{-1}``
        symmetric positive definite and pulled toward the nominal arm's local model at the rule's
        centre (:mod:`nf_pin.identification.prior`, :mod:`nf_pin.fuzzy.prior`; local fits with b only;
        ``consequent_constraint`` is then moot). None (default): the arm's design.
    prior_weight : float, optional
        The pull's weight; None (default): the one whose fit predicts a third run (excitation seed
        ``seed + 2``; the validation run ``seed + 1`` stays for the checks) best
        (:func:`~nf_pin.fuzzy.prior.select_weight`).
    arm : Arm, optional
        The arm, when ``arm_or_data`` is data: for the G^-1 vs M check and the validation run.
    settings : IdentifySettings, optional
        All the settings above as one object; the keywords of the same names are then not read.

    Returns
    -------
    IdentificationResult
        The model, its data, and the checks of its quality.

    Raises
    ------
    InvalidInputError
        Bad settings, or fewer samples than parameters to fit.
    """
    if settings is not None:
        if not isinstance(settings, IdentifySettings):
            raise InvalidInputError(f"settings must be an IdentifySettings, got {type(settings).__name__}")
        return identify(arm_or_data, **settings.to_dict(), arm=arm, validation_data=validation_data,
                        free_run_check=free_run_check, gk_options=gk_options)
    call = dict(locals())  # the arguments as given, for the n-DOF design's excitation candidates
    call.pop("settings")
    start = time.perf_counter()
    if (excitation is None and not isinstance(arm_or_data, IdentificationData)
            and design_for(arm_or_data).excitation_candidates):
        # the n-DOF design: one identification per candidate excitation (strongest first); the strongest
        # whose model passes the data checks (every G_i PD, smallest validation VAF >= DESIGN_MIN_VAF) is
        # kept; if none passes, the best smallest validation VAF (data-only criteria: the G_i themselves
        # and the VAF on the run with the other seed)
        tried = []
        for level in design_for(arm_or_data).excitation_candidates:
            res = identify(**{**call, "excitation": level})
            score = float(np.min(res.vaf_validation)) if res.vaf_validation is not None else -1.0
            tried.append((score, level, res))
        if all(item[2].settings.get("prior_selection_score") is not None for item in tried):
            # consequents near the physics: every G_i is PD by construction; keep the level whose model predicts
            # its selection run (seed + 2) best, the score that chose its weight (the stronger level on a tie)
            best = max(tried, key=lambda item: (item[2].settings["prior_selection_score"], item[1]))[2]
        else:
            passing = [item for item in tried if item[2].g_report.positive_definite and item[0] >= DESIGN_MIN_VAF]
            best = max(passing, key=lambda item: item[1])[2] if passing else max(tried, key=lambda item: item[0])[2]
        best.settings["excitation_candidates"] = {f"{lv:g}": sc for sc, lv, _ in tried}
        if best.settings.get("prior_selection_score") is not None:
            best.settings["excitation_selection"] = {f"{lv:g}": r.settings["prior_selection_score"]
                                                     for _, lv, r in tried}
        best.model.info["excitation_candidates"] = best.settings["excitation_candidates"]
        best.wall_s = time.perf_counter() - start
        return best
    # unset settings from the arm: the paper's on its arm, the n-DOF design elsewhere (identification/design.py)
    prior_given = consequent_prior is not None
    excitation, clustering_space, consequent_constraint, consequent_prior, design = resolve_design(
        arm if isinstance(arm_or_data, IdentificationData) else arm_or_data, excitation=excitation,
        clustering_space=clustering_space, consequent_constraint=consequent_constraint,
        consequent_prior=consequent_prior)
    one_of(consequent_prior, "consequent_prior", CONSEQUENT_PRIORS)
    one_of(excitation_signal, "excitation_signal", EXCITATION_SIGNALS)
    # the design's prior is for local fits with b (as its "auto" constraint)
    consequent_prior = applied_prior(consequent_prior, given=prior_given, fit=fit, bias=bias, fit_target=fit_target)
    if consequent_prior == "nominal":
        if arm is None and isinstance(arm_or_data, IdentificationData):
            raise InvalidInputError("consequent_prior='nominal' needs the arm (pass arm=)")
        if fit != "local" or not bias or fit_target != "forward":
            raise InvalidInputError("consequent_prior='nominal' needs fit='local', bias=True and fit_target='forward'")
    if prior_weight is not None:
        prior_weight = number(prior_weight, "prior_weight", minimum=0)
    if consequent_constraint not in CONSEQUENT_CONSTRAINTS:
        raise InvalidInputError(f"consequent_constraint must be one of {', '.join(CONSEQUENT_CONSTRAINTS)}, "
                                f"got {consequent_constraint!r}")
    if consequent_constraint == "spd" and (fit != "local" or fit_target != "forward"):
        raise InvalidInputError("consequent_constraint='spd' needs fit='local' and fit_target='forward'")
    rules, kappa, m, ridge = _check_settings(rules, kappa, fit, m, ridge, clustering_space, consequent_weights,
                                             premise, seed)
    if fit_target not in FIT_TARGETS:
        raise InvalidInputError(f"fit_target must be one of {', '.join(FIT_TARGETS)}, got {fit_target!r}")
    if width_formula not in WIDTH_FORMULAS:
        raise InvalidInputError(f"width_formula must be one of {', '.join(WIDTH_FORMULAS)}, got {width_formula!r}")
    if isinstance(arm_or_data, IdentificationData):
        data = arm_or_data
        n = data.n
    else:
        arm = arm_or_data
        n = arm.n
        data = None
    if arm is not None and arm.n != n:
        raise InvalidInputError(f"arm '{arm.name}' has {arm.n} joints, the data {n}")
    N = data.samples if data is not None else int(samples)
    IDENTIFICATION_SAMPLES.check(N, asked=f"samples {N}", fix="use fewer samples")
    need = parameter_count(n, rules, fit=fit, bias=bias)
    if N < need:
        raise InvalidInputError(f"{N} samples are fewer than the {need} parameters to fit per joint acceleration "
                                f"({fit} fit, {rules} rules, n = {n}{', bias' if bias else ''}): use more samples "
                                "or fewer rules")
    if N < rules:
        raise InvalidInputError(f"{N} samples are fewer than the {rules} rules to cluster")
    def collect(run_seed: int) -> IdentificationData:
        return collect_data(arm, seed=run_seed, samples=samples, dt=dt, excitation=excitation, scenario=scenario,
                            estimate_derivatives=estimate_derivatives, excitation_signal_kind=excitation_signal)

    if data is None:
        data = collect(seed)
    validation = validation_data
    validation_source = "given" if validation is not None else None
    if validation is None and arm is not None:
        if float(data.info.get("excitation", 1.0)) > 0.0 or np.any(np.asarray(data.info.get("excitation_rms", 1.0))):
            validation, validation_source = collect(seed + 1), f"a second excited run (seed {seed + 1})"
        else:  # no excitation: the PD process is deterministic and another seed would repeat the training run
            validation = collect_data(arm, seed=seed, samples=samples, dt=dt, excitation=0.0, scenario=scenario,
                                      estimate_derivatives=estimate_derivatives, start_time=data.samples * dt)
            validation_source = (f"the {data.samples} samples after the training window of the same run (no "
                                 "excitation: a second seed would repeat the training data)")

    # 2. clustering
    if premise == "x":
        z = data.x
    else:
        z = data.q
    y = data.acceleration
    Zc = np.hstack([data.x, data.u, y]) if clustering_space == "product" else z
    mu, sd = Zc.mean(axis=0), Zc.std(axis=0)
    Zs = (Zc - mu) / np.where(sd > 0, sd, 1.0)
    gk_kwargs = {"max_iter": GK_MAX_ITER}
    gk_kwargs.update(gk_options or {})
    gk = gustafson_kessel(Zs, rules, m=m, seed=seed, **gk_kwargs)

    # 3. premise, Eq. (12)
    centers, widths = premise_parameters(z, gk.partition, kappa, width_formula=width_formula)
    model0 = TSModel(centers=centers, widths=widths, A_bar=np.zeros((rules, n, 2 * n)),
                     B_bar=np.broadcast_to(np.eye(n), (rules, n, n)).copy(), premise=premise)
    theta_model = model0.firing(z)
    theta_fit = theta_model if consequent_weights == "gaussian" else gk.partition.T

    # 4. consequents, Eq. (10) or local
    fitter = fit_consequents if fit_target == "forward" else fit_inverse_consequents
    A_bar, B_bar, b_bar = fitter(theta_fit, data.x, data.u, y, fit=fit, bias=bias, ridge=ridge)
    free = TSModel(centers=centers, widths=widths, A_bar=A_bar, B_bar=B_bar, b_bar=b_bar, premise=premise)
    prior_info: dict = {}
    if consequent_prior == "nominal":  # near the nominal arm's local model at each centre (identification/prior.py)
        prior = nominal_prior(arm, centers, theta_fit, data.x, premise)
        scores = None
        if prior_weight is None:  # chosen on a third run (seed + 2): the validation run (seed + 1) only judges
            sel = collect(seed + 2)
            theta_sel = model0.firing(sel.x if premise == "x" else sel.q)
            prior_weight, scores = select_weight(theta_fit, data.x, data.u, y, prior,
                                                 (theta_sel, sel.x, sel.u, sel.acceleration))
        A_bar, B_bar, b_bar = fit_prior_consequents(theta_fit, data.x, data.u, y, prior, prior_weight)
        prior_info = {"prior_weight": float(prior_weight), "prior_source": prior.source,
                      "prior_selection": None if scores is None else {f"{w:g}": v for w, v in scores.items()},
                      "prior_selection_score": None if scores is None else float(scores[prior_weight])}
    constrained = consequent_prior == "none" and (consequent_constraint == "spd" or (
        consequent_constraint == "auto" and fit == "local" and fit_target == "forward"
        and not free.g_report().positive_definite))
    if constrained:  # G_i symmetric positive definite by construction (fuzzy/spd.py)
        spd = fit_spd_consequents(theta_fit, data.x, data.u, y, bias=bias)
        if consequent_constraint == "auto" and validation is not None:
            # auto keeps the SPD fit unless it predicts the validation run clearly worse than the free fit
            spd_model = TSModel(centers=centers, widths=widths, A_bar=spd[0], B_bar=spd[1], b_bar=spd[2],
                                premise=premise)
            worst_free = float(np.min(vaf(validation.acceleration, free.acceleration(validation.x, validation.u))))
            worst_spd = float(np.min(vaf(validation.acceleration,
                                         spd_model.acceleration(validation.x, validation.u))))
            constrained = worst_spd >= worst_free - AUTO_VAF_MARGIN
        if constrained:
            A_bar, B_bar, b_bar = spd
    used = {"rules": rules, "kappa": kappa, "fit": fit, "bias": bool(bias), "ridge": ridge, "m": m,
                "seed": int(seed), "samples": N, "dt": float(data.info.get("dt", dt)),
                "clustering_space": clustering_space, "consequent_weights": consequent_weights,
                "width_formula": width_formula, "fit_target": fit_target,
                "consequent_constraint": consequent_constraint, "spd_fit": bool(constrained), "design": design,
                "consequent_prior": consequent_prior, **prior_info,
                "premise": premise, "excitation": data.info.get("excitation", excitation),
                "excitation_signal": data.info.get("excitation_signal", excitation_signal),
                "estimate_derivatives": bool(data.estimated), "scenario": data.info.get("scenario", scenario),
                "validation": validation_source}
    info = dict(used)
    info.update(arm=(arm.name if arm is not None else data.info.get("arm")), training=data.source,
                validation=None if validation is None else validation.source)
    if arm is not None:  # identified on a known arm: say which, so that another arm refuses the model
        info["arm_fingerprint"] = arm_fingerprint(arm)
    model = TSModel(centers=centers, widths=widths, A_bar=A_bar, B_bar=B_bar, b_bar=b_bar, premise=premise,
                    info=info)

    # 5. checks
    vaf_train = vaf(y, model.acceleration(data.x, data.u))
    vaf_val = vaf_val_true = ginv = fr = fr_closed = None
    if validation is not None:
        pred = model.acceleration(validation.x, validation.u)
        vaf_val = vaf(validation.acceleration, pred)
        if validation.acceleration_true is not None:
            vaf_val_true = vaf(validation.acceleration_true, pred)
        if arm is not None:
            ginv = model.g_inverse_vs_m(arm, validation.x)
        if free_run_check:
            fr = free_run(model, validation, arm=arm, mode="open-loop")
            if validation.controller is not None:
                fr_closed = free_run(model, validation, mode="closed-loop")
    model.info["vaf_train"] = vaf_train.tolist()
    if vaf_val is not None:
        model.info["vaf_validation"] = vaf_val.tolist()
    return IdentificationResult(model=model, data=data, validation=validation, clustering=gk, vaf_train=vaf_train,
                                vaf_validation=vaf_val, vaf_validation_true=vaf_val_true, g_report=model.g_report(),
                                g_inverse_vs_m=ginv, free_run=fr, closed_loop=fr_closed,
                                firing=_firing_stats(theta_model),
                                settings=used, wall_s=time.perf_counter() - start)
