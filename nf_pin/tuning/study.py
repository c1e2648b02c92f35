r"""Fair tuning: one trial budget, one objective, a seeded TPE search over a declared space, trials in parallel.

:func:`tune` searches the factors of :data:`~nf_pin.controllers.search_space.SEARCH_SPACES` ``[controller]``
with Optuna's TPE sampler (seeded; ``constant_liar`` so that the trials of one batch spread out). Trial 0
is the default controller (every factor 1). The trials go out in batches as wide as the executor
(:class:`~nf_pin.runner.ProcessExecutor` or :class:`~nf_pin.runner.DaskExecutor`): ``study.ask()`` for the
batch, every (trial, task) pair as one job of :func:`~nf_pin.runner.run_batch` carrying the task
(:func:`~nf_pin.tuning.tasks.task_job`: the task's scenario and plant on the nominal arm), then ``study.tell`` with
:func:`~nf_pin.tuning.objective.objective` of the trial's task errors. The same ``trials`` for every
controller is the fairness: each gets the same number of evaluations of the same tasks.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from nf_pin.controllers.gains import model_gain_rule
from nf_pin.controllers.registry import controller_spec
from nf_pin.controllers.resolve import resolve
from nf_pin.controllers.search_space import Choice, Option, Switch, search_space
from nf_pin.exceptions import InvalidInputError
from nf_pin.identification.models import nf_model
from nf_pin.runner import ProcessExecutor, nominal_arm, run_batch
from nf_pin.serialize import jsonable
from nf_pin.tasks import Task
from nf_pin.tuning.objective import PENALTY, objective, run_error
from nf_pin.tuning.tasks import task_job

__all__ = ["TrialResult", "TuningResult", "tune", "resolved_defaults", "settings_for", "factor_text"]


@dataclass
class TrialResult:
    """One trial: its factors, the settings they give, each task's error and status, the objective.

    Attributes
    ----------
    number : int
        The Optuna trial number; 0 is the default controller.
    factors : dict
        Option name -> its multiplier on the resolved default (float), or whether an optional
        term is on (bool).
    settings : dict
        The partial settings the factors give (:func:`settings_for`).
    errors : list of float
        Each task's error (:func:`~nf_pin.tuning.objective.run_error`, rad or m), in the order of the tasks.
    statuses : list of str
        Each task's run status, in the same order.
    value : float
        The trial's objective (:func:`~nf_pin.tuning.objective.objective` of ``errors``).
    """

    number: int
    factors: dict
    settings: dict
    errors: list
    statuses: list
    value: float

    def to_dict(self) -> dict:
        """The trial as JSON-ready data.

        Returns
        -------
        dict
            ``number``, ``factors``, ``settings``, ``errors``, ``statuses`` and ``value``.
        """
        return jsonable({"number": self.number, "factors": self.factors, "settings": self.settings,
                         "errors": self.errors, "statuses": self.statuses, "value": self.value})


@dataclass
class TuningResult:
    """What :func:`tune` found.

    Attributes
    ----------
    controller : str
        The controller's registry name.
    arm : str
        The arm's built-in name or URDF path.
    trials : list of TrialResult
        In the order they were asked; ``trials[0]`` is the default controller.
    tasks : list of Task
        The train tasks (:func:`~nf_pin.tuning.train_tasks`), each trial run on every one.
    duration : float or None
        Simulated seconds of every run; None: each task's own.
    seed : int
        Seed of the TPE sampler.
    space : tuple of Factor, Switch or Choice
        The factors searched: those of the declared space with a default on the arm.
    wall_s : float
        Wall-clock seconds of the search.
    workers : int
        Width of a batch of trials (the executor's workers).
    defaults : dict
        Each tuned option's default on the arm (:func:`resolved_defaults`).
    """

    controller: str
    arm: str
    trials: list
    tasks: list
    duration: float | None
    seed: int
    space: tuple = ()
    wall_s: float = 0.0
    workers: int = 1
    defaults: dict = field(default_factory=dict)

    @property
    def best(self) -> TrialResult:
        """The trial of the lowest objective (the earliest of equal ones)."""
        return min(self.trials, key=lambda t: (t.value, t.number))

    @property
    def default(self) -> TrialResult:
        """The default controller's trial, ``trials[0]`` (every factor 1).

        Returns
        -------
        TrialResult
            The first trial.
        """
        return self.trials[0]

    @property
    def trusted(self) -> bool:
        """False when the best trial still lost a task (its objective carries :data:`PENALTY`)."""
        return self.best.value < PENALTY * 0.1 and all(s == "tracking" for s in self.best.statuses)

    def __repr__(self) -> str:
        return (f"TuningResult({self.controller} on {self.arm}: {len(self.trials)} trials x {len(self.tasks)} tasks, "
                f"best {self.best.value:.4g} (default {self.default.value:.4g}))")

    def summary(self) -> str:
        """The result and one line per trial (its objective and factors), the best one marked.

        Returns
        -------
        str
            The lines joined by newlines.
        """
        lines = [repr(self)]
        for t in self.trials:
            mark = " <- best" if t.number == self.best.number else ""
            fac = factor_text(t.factors)
            lines.append(f"  trial {t.number}: {t.value:.4g} ({fac}){mark}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The result as JSON-ready data.

        Returns
        -------
        dict
            The search's setup (controller, arm, duration, seed, workers, wall_s, objective, penalty,
            space, tasks, defaults), the best and default trials, every trial and ``trusted``.
        """
        return jsonable({"controller": self.controller, "arm": self.arm, "duration": self.duration, "seed": self.seed,
                         "workers": self.workers, "wall_s": self.wall_s, "objective": "p90 of max-joint last-10 s RMS",
                         "penalty": PENALTY, "space": [f.to_dict() for f in self.space],
                         "tasks": [t.to_dict() for t in self.tasks], "defaults": self.defaults,
                         "best": self.best.to_dict(), "default": self.default.to_dict(),
                         "trials": [t.to_dict() for t in self.trials], "trusted": self.trusted})


def resolved_defaults(controller: str, arm, space: tuple[Option, ...], choices: dict | None = None) -> dict:
    """Each tuned option's default on ``arm``, keyed by the factor's ``option``: the resolved settings'
    value (:func:`~nf_pin.controllers.resolve.resolve` with ``preset={}``: the controller's own default, not a
    shipped preset; ``to_dict()`` names; ``table.field`` read in its table; the gains of a controller whose
    gains come from its identified model, :func:`~nf_pin.controllers.gains.model_gain_rule`, from that model),
    or the factor's :attr:`~nf_pin.controllers.search_space.Factor.fallback` for a top-level option the
    settings leave unset; a :class:`~nf_pin.controllers.search_space.Switch` is ``True`` (on), a
    :class:`~nf_pin.controllers.search_space.Choice` its resolved value, or its value in ``choices``. A nested option
    or a switch whose table is off on ``arm`` is left out: it is not searched.

    With ``choices`` (a choice's option -> a value), the defaults are those of the controller with these values:
    the gains of a controller whose gains come from its identified model are the rule of the model identified with
    the chosen ``identify.*`` values (a factor multiplies what that controller would use).

    Parameters
    ----------
    controller : str
        The controller's registry name.
    arm : Arm
        The nominal arm the settings are resolved on.
    space : tuple of Factor, Switch or Choice
        The declared search space.
    choices : dict, optional
        Values of the space's choices (default: their resolved values).

    Returns
    -------
    dict
        Option name -> its default (a list of floats, or a float), ``True`` for a switch, the value for a choice.
    """
    choices = dict(choices or {})
    given = resolve(controller, arm, preset={}).to_dict()  # the controller's own default, no shipped preset
    spec = controller_spec(controller)
    if spec.gains == "model" and (given.get("K") is None or given.get("rates") is None):
        identify = {**(spec.variant or {})["identify"],
                    **{k.split(".", 1)[1]: v for k, v in choices.items() if k.startswith("identify.")}}
        rule = model_gain_rule(nf_model(arm, **identify), arm)  # as the builder does
        given = {**given, "K": rule.K.tolist(), "rates": rule.rates.tolist()}
    out: dict = {}
    for f in space:
        *tables, key = f.path
        where: object = given
        for t in tables:
            where = where.get(t) if isinstance(where, dict) else None
        if not isinstance(where, dict):
            continue  # the term is off on this arm
        if isinstance(f, Switch):
            if isinstance(where.get(key), dict):
                out[f.option] = True
            continue
        if isinstance(f, Choice):  # the resolved value (the first choice where the settings name another)
            out[f.option] = choices.get(f.option, where.get(key) if where.get(key) in f.choices else f.choices[0])
            continue
        value = where.get(key)
        if value is None:
            if tables:
                continue
            value = f.fallback
        out[f.option] = np.asarray(value, dtype=float).tolist()
    return out


def settings_for(factors: dict, defaults: dict) -> dict:
    """The partial settings of the factors: ``factor * default`` (a list for a per-joint default, else a
    float), a ``table.field`` option in its nested table (the preset file's ``[settings.table]``); a switch
    (a bool) off is ``table = false`` (its table's factors dropped), on leaves the term as resolved; a choice (a
    str) is its value, in its table.

    Parameters
    ----------
    factors : dict
        Option name -> its multiplier (float), whether its term is on (bool) or its value (str, a choice).
    defaults : dict
        Option name -> its resolved default (:func:`resolved_defaults`).

    Returns
    -------
    dict
        The partial settings, as the preset file's ``[settings]`` table holds them.
    """
    out: dict = {}
    off = {name for name, f in factors.items() if isinstance(f, bool) and not f}
    for name, f in factors.items():
        if isinstance(f, bool):
            if not f:
                out[name] = False
            continue
        *tables, key = name.split(".")
        if tables and tables[0] in off:
            continue
        where = out
        for t in tables:
            where = where.setdefault(t, {})
        if isinstance(f, str):
            where[key] = f
            continue
        value = np.asarray(defaults[name], dtype=float) * float(f)
        where[key] = value.tolist() if value.ndim else float(value)
    return out


def factor_text(factors: dict, digits: int = 3) -> str:
    """A trial's factors in one line, e.g. ``K x1.14, r x1.82, gamma off``.

    Parameters
    ----------
    factors : dict
        Option name -> its multiplier on the resolved default (float), or whether an optional
        term is on (bool, a :class:`~nf_pin.controllers.search_space.Switch`).
    digits : int
        Significant digits of the multipliers.

    Returns
    -------
    str
        The factors in their order, comma-separated.
    """
    return ", ".join(f"{k} {'on' if v else 'off'}" if isinstance(v, bool) else f"{k} {v}" if isinstance(v, str)
                     else f"{k} x{v:.{digits}g}" for k, v in factors.items())


def _suggest(trial, f: Option):
    if isinstance(f, Switch):
        return trial.suggest_categorical(f.option, [True, False])
    if isinstance(f, Choice):
        return trial.suggest_categorical(f.option, list(f.choices))
    return trial.suggest_float(f.option, f.low, f.high, log=True)


def tune(controller: str, arm: str, tasks: list[Task], *, trials: int, duration: float | None = None, seed: int = 0,
         executor=None, lock_joints=(), on_trial: Callable[[TrialResult], None] | None = None) -> TuningResult:
    """Tune ``controller`` on ``arm`` (a built-in name or URDF path) over ``tasks`` with ``trials`` trials
    (module docstring).

    Parameters
    ----------
    controller : str
        The controller's registry name; its search space is ``SEARCH_SPACES[controller]``.
    arm : str
        The arm's built-in name or URDF path.
    tasks : list of Task
        The train tasks; every trial runs on each.
    trials : int
        Number of trials, at least 1; trial 0 is the default controller.
    duration : float or None
        Simulated seconds of every run (s); None: each task's own.
    seed : int
        Seed of the TPE sampler.
    executor : ProcessExecutor or DaskExecutor or None
        The batch runner's executor (default: two processes); its workers set a batch's width.
    lock_joints : sequence
        Joints locked on the arm.
    on_trial : callable or None
        Called with each :class:`TrialResult` as it is told to the study.

    Returns
    -------
    TuningResult
        Every trial, the tasks and the search's setup.

    Raises
    ------
    InvalidInputError
        When ``trials`` is below 1 or ``tasks`` is empty.
    """
    import optuna  # heavy (0.6 s to import): loaded only when tuning

    declared = search_space(controller)
    if int(trials) < 1:
        raise InvalidInputError(f"--trials must be at least 1, got {trials}")
    if not tasks:
        raise InvalidInputError("no train tasks to tune on")
    spec = controller_spec(controller)
    nominal = nominal_arm(arm, lock_joints)
    defaults = resolved_defaults(controller, nominal, declared)
    space = tuple(f for f in declared if f.option in defaults)
    chosen = [f.option for f in space if isinstance(f, Choice)]
    by_choice = {tuple(defaults[o] for o in chosen): defaults}

    def defaults_for(fac: dict) -> dict:
        """The defaults a trial's factors multiply: those of the controller with the trial's choices."""
        key = tuple(fac[o] for o in chosen)
        if key not in by_choice:  # (identifies that model here, once, not in every worker)
            by_choice[key] = resolved_defaults(controller, nominal, declared, choices=dict(zip(chosen, key)))
        return by_choice[key]

    if spec.needs_model:  # identify once here (or find it in the cache), not in every worker at once
        nf_model(nominal, **(spec.variant or {})["identify"])
    executor = executor or ProcessExecutor(2)
    width = max(1, int(executor.workers or 1))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=int(seed), constant_liar=True)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial({f.option: True if isinstance(f, Switch) else defaults[f.option] if isinstance(f, Choice)
                         else 1.0 for f in space})  # trial 0: the defaults
    start = time.perf_counter()
    results: list[TrialResult] = []
    while len(results) < int(trials):
        batch = [study.ask() for _ in range(min(width, int(trials) - len(results)))]
        factors = [{f.option: _suggest(trial, f) for f in space} for trial in batch]
        settings = [settings_for(fac, defaults_for(fac)) for fac in factors]
        calls = [(task_job(task, arm, controller, s, duration, lock_joints),) for s in settings for task in tasks]
        keys = [f"tune-{controller}-{trial.number}-{i}" for trial in batch for i in range(len(tasks))]
        outcomes = run_batch(calls, executor=executor, keys=keys)
        for b, trial in enumerate(batch):
            runs = [run_error(o) for o in outcomes[b * len(tasks):(b + 1) * len(tasks)]]
            errors = [e for e, _ in runs]
            res = TrialResult(number=trial.number, factors=factors[b], settings=settings[b], errors=errors,
                              statuses=[s for _, s in runs], value=objective(errors))
            study.tell(trial, res.value)
            results.append(res)
            if on_trial is not None:
                on_trial(res)
    return TuningResult(controller=controller, arm=arm, trials=results, tasks=list(tasks),
                        duration=None if duration is None else float(duration),
                        seed=int(seed), space=space, wall_s=time.perf_counter() - start, workers=width,
                        defaults=defaults)
