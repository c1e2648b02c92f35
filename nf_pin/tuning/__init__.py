"""Fair tuning of any controller of the registry on train tasks (``nf-pin tune``).

- :func:`tune`: Optuna's seeded TPE over the controller's declared search space
  (:mod:`nf_pin.controllers.search_space`), trials in parallel on the batch runner;
- :func:`train_tasks`: the train tasks, a seeded suite of :func:`nf_pin.tasks.make_suite` or a folder of task
  files (:func:`nf_pin.tasks.load_tasks`), test tasks refused;
- :func:`objective`: the tasks' 90th-percentile error, :data:`PENALTY` for a run that did not track;
- :func:`write_preset`: the preset file (``controller``, ``[settings]``) the tuned settings go to.

docs/tuning.md describes the objective, the budget and the search spaces.
"""

from nf_pin.tuning.objective import PENALTY, PERCENTILE, objective, run_error
from nf_pin.tuning.preset import preset_text, write_preset
from nf_pin.tuning.study import TrialResult, TuningResult, factor_text, resolved_defaults, settings_for, tune
from nf_pin.tuning.tasks import DEFAULT_DURATION, SPLITS, run_duration, task_job, train_tasks

__all__ = ["DEFAULT_DURATION", "PENALTY", "PERCENTILE", "SPLITS", "TrialResult", "TuningResult", "factor_text",
           "objective",
           "preset_text", "resolved_defaults", "run_duration", "run_error", "settings_for", "task_job", "train_tasks",
           "tune", "write_preset"]
