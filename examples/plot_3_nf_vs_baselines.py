"""
NF against the baselines on Figs. 2–4
=====================================

The three scenarios of the paper's Sec. 4 on the two-link arm: ``fig2`` (the nominal arm),
``fig3`` (a constant 100 N m disturbance at both joints from t = 3 s), ``fig4`` (4 kg more
on the second link, unknown to the controllers). Each controller of the registry that the
paper's comparison asks for runs on the same scenario.

The runs here last **12 s** instead of the paper's 50 s, so that the page builds in seconds:
"last window" below is the last 10 s of a 12-s run, and the numbers are not those of the
50-s runs (those are in :doc:`/claims`, from ``nf-pin reproduce``). In 12 s the adaptive
controllers are still learning: NF's error keeps falling long after that (its 50-s last-10 s
RMS on fig2 is of order 1e-4 rad).
"""

# %%
from nf_pin import CONTROLLERS, Arm, identify, make_controller, paper_scenario, simulate, tracking_metrics
from nf_pin.visual import plot_comparison, plot_tracking_error

DURATION = 12.0
NAMES = ("nf", "pd", "computed-torque-nominal", "slotine-li", "rbf-nn", "dnn")

arm = Arm.load("two_link")
model = identify(arm, **CONTROLLERS["nf"].variant["identify"])  # the model nf is built on

runs = {}
for scenario_name in ("fig2", "fig3", "fig4"):
    scenario = paper_scenario(scenario_name, arm, duration=DURATION)
    runs[scenario_name] = {}
    for name in NAMES:
        options = {"model": model} if CONTROLLERS[name].needs_model else {}
        controller = make_controller(name, arm, scenario=scenario, **options)
        runs[scenario_name][name] = simulate(scenario, controller)

# %%
# The verdict and the RMS error per joint over the last window, controller by controller.
for scenario_name, results in runs.items():
    print(scenario_name)
    for name, result in results.items():
        m = tracking_metrics(result)
        print(f"  {name:24s} {m.status:16s} last-window RMS " + ", ".join(f"{v:.3g}" for v in m.rms_last10) + " rad")

# %%
# The error norm ‖q − q_d‖ of every controller, per scenario (log scale).
fig2 = plot_comparison(runs["fig2"], title=f"fig2, {DURATION:g} s")
fig3 = plot_comparison(runs["fig3"], title=f"fig3, {DURATION:g} s", onset=3.0)
fig4 = plot_comparison(runs["fig4"], title=f"fig4, {DURATION:g} s")

# %%
# The paper's layout for the NF controller on fig3: panel (a) the start, (b) the last window.
nf_fig3 = plot_tracking_error(runs["fig3"]["nf"], onset=3.0)
