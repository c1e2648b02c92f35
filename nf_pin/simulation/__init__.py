"""The closed-loop simulator, the paper's scenarios and the one metrics function."""

from nf_pin.controllers.trajectory import SinusoidTrajectory, paper_initial_state, paper_trajectory
from nf_pin.simulation.metrics import Metrics, tracking_metrics
from nf_pin.simulation.nf_analysis import (
    LyapunovTrace,
    RecordedRun,
    gain_condition_for_run,
    lyapunov_along,
    nf_reference,
    simulate_recording,
    v_max_along,
)
from nf_pin.simulation.plant import (
    PlantSettings,
    parse_friction,
    parse_torque_limit,
    resolve_torque_limit,
    with_friction,
)
from nf_pin.simulation.run_options import RunOptions
from nf_pin.simulation.scenarios import SCENARIOS, ConstantDisturbance, Scenario, paper_scenario
from nf_pin.simulation.simulator import SimulationResult, simulate

__all__ = [
    "ConstantDisturbance", "LyapunovTrace", "Metrics", "RecordedRun", "RunOptions", "SCENARIOS", "Scenario",
    "SimulationResult",
    "SinusoidTrajectory", "gain_condition_for_run", "lyapunov_along", "nf_reference", "paper_initial_state",
    "PlantSettings", "paper_scenario", "parse_friction", "parse_torque_limit", "resolve_torque_limit", "with_friction",
    "paper_trajectory", "simulate", "simulate_recording", "tracking_metrics", "v_max_along",
]
