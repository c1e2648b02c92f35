"""The closed-loop simulator, the paper's scenarios and the one metrics function."""

from nf_pin.simulation.metrics import Metrics, tracking_metrics
from nf_pin.simulation.scenarios import SCENARIOS, ConstantDisturbance, Scenario, paper_scenario
from nf_pin.simulation.simulator import SimulationResult, simulate
from nf_pin.simulation.trajectory import SinusoidTrajectory, paper_initial_state, paper_trajectory

__all__ = [
    "ConstantDisturbance", "Metrics", "SCENARIOS", "Scenario", "SimulationResult", "SinusoidTrajectory",
    "paper_initial_state", "paper_scenario", "paper_trajectory", "simulate", "tracking_metrics",
]
