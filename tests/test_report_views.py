"""report.html in headless chromium: verdicts in the metrics table, per-scenario divergence, readable axes."""

from __future__ import annotations

import numpy as np
import pytest

from nf_pin.runner import make_controller
from nf_pin.simulation import paper_scenario, simulate, tracking_metrics
from nf_pin.visual.report_page import write_report_page

from browser import Chromium, find_chromium

pytestmark = pytest.mark.slow  # a browser and five runs: about 10 s


@pytest.fixture(scope="module")
def report(two_link, tmp_path_factory):
    results, scenarios = {}, {}
    plan = (("fig2", (("pd", 4e-3), ("computed-torque", 4e-3))), ("fig3", (("pd", 0.4), ("computed-torque", 4e-3))))
    for s, runs in plan:
        sc = paper_scenario(s, two_link, duration=12.0)
        scenarios[s] = sc
        for c, dt in runs:  # pd on fig3 at 0.4 s steps diverges at once (no second run at 0.1 s)
            results[(s, c)] = simulate(sc, make_controller(c, two_link, scenario=sc), dt=dt, refine=1)
    path = write_report_page(tmp_path_factory.mktemp("views") / "report.html", arm=two_link, results=results,
                             scenarios=scenarios, metrics=[tracking_metrics(r) for r in results.values()])
    with Chromium(find_chromium(), width=1280, height=1600, timeout=120) as browser:
        page = browser.open(path.as_uri() + "#t=0&scenario=fig2")
        assert page.evaluate("nfReport.ready", await_promise=True) is True
        page.next_frames(3)
        yield page, results


def _rows(page):
    return page.evaluate("Array.from(document.querySelectorAll('#metrics-data tbody tr')).map(r => "
                         "Array.from(r.children).map(td => td.textContent))")


def test_verdicts_in_the_metrics_table_and_per_scenario_divergence(report):
    page, results = report
    rows = {(r[0], r[1]): r for r in _rows(page)}
    assert rows[("fig2", "pd")][2] == "tracking" and rows[("fig3", "computed-torque")][2] == "tracking"
    stopped = rows[("fig3", "pd")]
    assert stopped[2].startswith("diverged at t = ")
    assert stopped[4:7] == ["(diverged)"] * 3  # no error figures for a diverged run
    assert rows[("fig2", "pd")][-1] == "within"  # the URDF limits column (5000 N m, 50 rad/s)
    [meta] = [m for m in page.evaluate("nfReport.meta.metrics") if m["scenario"] == "fig3" and m["controller"] == "pd"]
    assert meta["rms_last10"] is None and meta["status"] == "diverged"
    note = "Array.from(document.querySelectorAll('.diverged-note')).map(e => [e.dataset.controller, e.textContent])"
    assert dict(page.evaluate(note))["pd"] == ""  # pd tracks on fig2
    page.evaluate("nfReport.setScenario('fig3')")
    page.next_frames(2)
    assert dict(page.evaluate(note)) == {"pd": "(diverged on fig3)", "computed-torque": ""}
    page.evaluate("nfReport.setScenario('fig2')")
    page.next_frames(2)


def test_axes_cover_the_data_with_ticks(report):
    page, results = report
    page.evaluate("(() => { const f = document.getElementById('focus'); f.value = 'computed-torque'; "
                  "f.dispatchEvent(new Event('change')); nfReport.select(['pd', 'computed-torque']); })()")
    page.next_frames(2)
    axes = page.evaluate("nfReport.axes()")
    ct = results[("fig2", "computed-torque")]
    late = ct.t >= 5.0
    # panel (b), the last window of a 1e-9 rad error: a scale with several ticks around the data
    lo, hi, ticks = axes["panel-b"]
    e = ct.error[ct.t >= ct.t[-1] - 10.0]
    assert lo <= e.min() and hi >= e.max() and hi - lo < 1e-7 and len(ticks) >= 3
    # the error norm (log scale) reaches down to computed torque's smallest error
    assert axes["plot-error"][0] <= np.linalg.norm(ct.error[late], axis=1).min() * 1.001
    # torque: scaled to t >= 1 s (the t = 0 spike is off the axis and named in the title)
    selected = [results[("fig2", c)] for c in ("computed-torque", "pd")]  # the axes follow the selection
    after = max(np.abs(r.tau[r.t >= 1.0, 0]).max() for r in selected)
    spike = max(np.abs(r.tau[r.t < 1.0, 0]).max() for r in selected)
    lo, hi, ticks = axes["plot-torque"]
    assert hi >= after * 0.999 and hi < spike and len(ticks) >= 3
    title = page.evaluate("document.querySelectorAll('#right .plot-title')[1].textContent")
    assert "t = 0 spike" in title and "scaled to t" in title
