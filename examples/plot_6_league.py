"""
A league on a small test split
==============================

Task files (:mod:`nf_pin.tasks`) describe a trajectory, a payload and a disturbance for an arm;
a suite draws tasks of a split (``train`` / ``test``) from a seed, and ``nf-pin bench`` ranks
the controllers on it. Here three tasks of the test split of the two-link arm, each cut to
**8 s** so the page builds in seconds (``nf-pin bench`` runs them at their own length), and
three controllers ranked by their mean last-window RMS error over the suite.
"""

# %%
import numpy as np

from nf_pin import CONTROLLERS, Arm, identify, make_controller, simulate, tracking_metrics
from nf_pin.tasks import make_suite
from nf_pin.visual import controller_color, controller_label, figure_style, new_figure

arm = Arm.load("two_link")
tasks = make_suite(arm, "test", 3, 0)
model = identify(arm, **CONTROLLERS["nf"].variant["identify"])
NAMES = ("nf", "pd", "slotine-li")

errors = {name: [] for name in NAMES}
for task in tasks:
    scenario = task.scenario(arm, duration=8.0)
    for name in NAMES:
        options = {"model": model} if CONTROLLERS[name].needs_model else {}
        result = simulate(scenario, make_controller(name, arm, scenario=scenario, **options))
        errors[name].append(float(np.linalg.norm(tracking_metrics(result).rms_last10)))

# %%
# The ranking: mean over the tasks of the norm of the per-joint last-window RMS error.
ranking = sorted(NAMES, key=lambda name: np.mean(errors[name]))
for place, name in enumerate(ranking, 1):
    print(f"{place}. {name:12s} mean {np.mean(errors[name]):.3g} rad over {len(tasks)} tasks")

with figure_style():
    fig, axes = new_figure(1, 1)
    ax = axes[0, 0]
    ax.bar([controller_label(n) for n in ranking], [np.mean(errors[n]) for n in ranking],
           color=[controller_color(n) for n in ranking])
    ax.set_yscale("log")
    ax.set_ylabel("mean last-window RMS ‖e‖ (rad)")
    ax.set_title(f"{len(tasks)} test tasks of {arm.name}, 8 s each")
