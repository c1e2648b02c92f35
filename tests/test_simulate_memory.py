"""simulate()'s memory does not grow with the run's length when nothing is recorded.

The reference table and the measurement noise live in windows of ``WINDOW_STEPS`` steps; the
recording buffers are sized by the recorded samples, and the controller's state is kept only with
``record_controller_state``. Peaks measured with tracemalloc (numpy reports its buffers to it).
"""

from __future__ import annotations

import tracemalloc

import pytest

from nf_pin.controllers import PDController
from nf_pin.simulation import paper_scenario, simulate, simulator


def _peak(scenario, controller, **options) -> int:
    tracemalloc.start()
    try:
        simulate(scenario, controller, **options)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("options", [{}, {"noise": 1e-3, "torque_limit": 300.0, "control_period": 2e-3}])
def test_peak_memory_is_flat_in_run_length(two_link, options, monkeypatch):
    monkeypatch.setattr(simulator, "WINDOW_STEPS", 256)  # windows of 0.256 s: short runs show the growth
    ctrl = PDController(two_link.n, K=[100.0, 80.0], r=12.0)
    simulate(paper_scenario("fig3", two_link, duration=0.01), ctrl, **options)  # compiled code loaded first
    short, long = (_peak(paper_scenario("fig3", two_link, duration=T), ctrl, record_every=2000, **options)
                   for T in (1.0, 4.0))
    # one table of the whole run would grow by 6000 half-steps x (4 x 2 reference + 4 noise) doubles = 576 kB
    assert long < short + 60_000, f"peak {short / 1e3:.0f} kB over 1 s, {long / 1e3:.0f} kB over 4 s"


def test_the_controller_state_is_recorded_when_asked(two_link):
    ctrl = PDController(two_link.n)
    sc = paper_scenario("fig2", two_link, duration=0.05)
    assert simulate(sc, ctrl, record_every=10).controller_states is None
    states = simulate(sc, ctrl, record_every=10, record_controller_state=True).controller_states
    assert states is not None and states.shape == (6, 0)
