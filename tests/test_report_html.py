"""report.html: one offline page, the 3-D arms and the plots on one time cursor (issue 16).

Browser tests drive headless chromium over the DevTools protocol (``tests/browser.py``); they
skip without chromium, except with ``CI=true``. Runs are short (16 s of two-link at dt = 4 ms)
so the fast tier stays fast; the size bound of the default reproduction is a slow test.
"""

from __future__ import annotations

import base64
import gzip
import json
import re
import time

import numpy as np
import pytest

from nf_pin import make_controller, paper_scenario, simulate, tracking_metrics
from nf_pin.visual.report_page import MOTION_RATE, kinematic_tree, motion_samples, plot_envelope, write_report_page
from nf_pin.visual.style import controller_color

from browser import Chromium, find_chromium, read_png

DURATION, DT = 16.0, 4e-3
#: Scene pane of the page at 1280 x 900 (CSS pixels), away from the overlay and meshcat's button.
SCENE = (slice(150, 540), slice(260, 680))


@pytest.fixture(scope="module")
def runs(two_link):
    results, scenarios = {}, {}
    for s, controllers in (("fig2", ("pd", "computed-torque")), ("fig3", ("pd",))):
        sc = paper_scenario(s, two_link, duration=DURATION)
        scenarios[s] = sc
        for c in controllers:
            results[(s, c)] = simulate(sc, make_controller(c, two_link, scenario=sc), dt=DT)
    return results, scenarios


@pytest.fixture(scope="module")
def page_path(two_link, runs, tmp_path_factory):
    results, scenarios = runs
    claims = [{"claim": "A claim for the test.", "verdict": "does not hold", "evidence": "measured"}]
    return write_report_page(tmp_path_factory.mktemp("report") / "report.html", arm=two_link, results=results,
                             scenarios=scenarios, metrics=[tracking_metrics(r) for r in results.values()],
                             claims=claims)


@pytest.fixture(scope="module")
def browser():
    with Chromium(find_chromium(), width=1280, height=900, timeout=120) as b:
        yield b


def _open(browser, url):
    page = browser.open(url)
    assert page.evaluate("nfReport.ready", await_promise=True) is True
    page.next_frames(3)
    return page


@pytest.fixture(scope="module")
def shared(browser, page_path):
    """One tab for the tests that only move the time (hash changes do not reload the page)."""
    return _open(browser, page_path.as_uri() + "#t=0&scenario=fig2")


def _goto(page, url):
    page.navigate(url)
    page.next_frames(3)
    return page


def _payload(text: str) -> tuple[dict, bytes]:
    meta = json.loads(re.search(r'<script id="nf-report-meta" type="application/json">(.*?)</script>', text, re.S)[1])
    data = re.search(r'<script id="nf-report-data" type="application/octet-stream">(.*?)</script>', text, re.S)[1]
    return meta, gzip.decompress(base64.b64decode(data))


def _series(meta, raw, key) -> np.ndarray:
    offset, count = meta["manifest"][key]
    planes = np.frombuffer(raw, dtype=np.uint8, count=4 * count, offset=offset).reshape(4, count)
    return np.ascontiguousarray(planes.T).view("<f4").reshape(-1)


def _only_page_requests(page, url: str) -> None:
    document = url.split("#")[0]
    foreign = [u for u in page.requests if u.split("#")[0] != document and not u.startswith(("data:", "about:"))]
    assert not foreign, f"the page requested {foreign}"


# ---------------------------------------------------------------------------------- no browser
def test_envelope_keeps_every_extreme_on_a_shared_grid():
    t = np.arange(0, 2.0, 1e-3)
    rng = np.random.default_rng(1)
    y = np.column_stack([np.sin(40 * t) + 0.1 * rng.standard_normal(t.size), np.where(t > 1.2345, 5.0, 0.0)])
    y[777, 0] = 9.0  # a one-sample spike
    x, Y = plot_envelope(t, y, bucket=0.02)
    assert x.size == Y.shape[0] == 2 * 100 and np.all(np.diff(x) > 0)
    assert Y[:, 0].max() == 9.0 and Y[:, 0].min() == y[:, 0].min()
    # the step keeps its time to within a bucket, and each point is a sample of its bucket
    jump = x[np.argmax(Y[:, 1] > 2.5)]
    assert abs(jump - 1.2345) < 0.02
    for k in (0, 57, 199):
        bucket = y[(k // 2) * 20:(k // 2 + 1) * 20, 0]
        assert Y[k, 0] in bucket and Y[k, 0] in (bucket.min(), bucket.max())


def test_page_data_are_the_runs(two_link, runs, page_path):
    results, _ = runs
    text = page_path.read_text()
    meta, raw = _payload(text)
    r = results[("fig3", "pd")]
    q = _series(meta, raw, "fig3/pd/q").reshape(-1, two_link.n)
    assert q.shape[0] == int(DURATION * MOTION_RATE) + 1
    assert np.allclose(q, motion_samples(r.t, r.q), atol=1e-6)
    k = int(round(3.2 / DT))  # q at t = 3.2 s, a motion sample and a record sample
    assert np.allclose(q[int(round(3.2 * MOTION_RATE))], r.q[k], atol=1e-6)
    plot = _series(meta, raw, "fig3/pd/plot").reshape(-1, 1 + 2 * two_link.n)
    e = r.q - r.q_desired
    assert np.nanmax(plot[:, 0]) == pytest.approx(np.linalg.norm(e, axis=1).max(), rel=1e-6)
    assert np.nanmax(np.abs(plot[:, 3:])) == pytest.approx(np.abs(r.tau).max(), rel=1e-6)
    [fig3] = [s for s in meta["scenarios"] if s["name"] == "fig3"]
    assert fig3["disturbance"]["onset"] == 3.0 and fig3["disturbance"]["torque"] == [100.0, 100.0]
    assert [c["name"] for c in meta["controllers"]] == ["pd", "computed-torque"]
    assert meta["controllers"][0]["color"] == controller_color("pd")
    # meshcat's viewer bundle and uPlot, each once; no script or style from outside
    from nf_pin.visual.meshcat_export import _viewer_js
    from nf_pin.visual.report_page import ASSETS

    viewer = _viewer_js()
    assert text.count(viewer[:2000]) == 1 and text.count(viewer[-2000:]) == 1
    assert text.count((ASSETS / "uPlot.iife.min.js").read_text()[:2000]) == 1
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.I) and not re.search(r"<link\b", text, re.I)
    assert not re.search(r"\b(?:src|href)\s*=\s*[\"']?(?:https?:)?//", text, re.I)


def test_kinematic_tree_refuses_multi_dof_joints(two_link):
    import types

    import pinocchio as pin

    from nf_pin import NfPinError

    tree = kinematic_tree(two_link)
    assert [j["kind"] for j in tree["joints"]] == ["R", "R"]
    assert all(np.allclose(j["axis"], [0, -1, 0]) for j in tree["joints"])  # two_link.urdf: axis xyz="0 -1 0"
    model = pin.Model()
    ball = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.addFrame(pin.Frame("tool", ball, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(NfPinError, match="revolute and prismatic.*ball"):
        kinematic_tree(types.SimpleNamespace(model=model, tool_frame="tool", name="ball_arm"))


# ------------------------------------------------------------------------------------- browser
@pytest.mark.slow  # 2.8 s in the browser; test_page_seeks_from_the_url keeps a browser test in the fast tier
def test_page_renders_with_no_request_and_no_error(browser, page_path, tmp_path):
    url = page_path.as_uri()
    page = _open(browser, url + "#t=2&scenario=fig2")
    assert page.evaluate("[nfReport.time(), nfReport.scenario(), nfReport.playing(), nfReport.charts()]") == \
        [2, "fig2", False, 4]
    img = read_png(page.screenshot(tmp_path / "report.png"))
    scene = img[SCENE]
    assert scene.std() > 0.03, "blank 3-D scene"
    r, g, b = (scene[..., i] for i in range(3))
    blue = (b - r > 0.35) & (b - g > 0.1)  # PD's ghost arm (#0072B2)
    assert blue.sum() > 100, "PD's arm is not drawn"
    right = img[150:560, 700:1260]
    assert right.std() > 0.05, "no plots"
    tables = page.evaluate("[document.querySelectorAll('#metrics-data tbody tr').length, "
                           "document.getElementById('claim-list').textContent]")
    assert tables[0] == 3 and "does not hold" in tables[1]
    _only_page_requests(page, url)
    assert page.errors == []
    # the request check can fail: a page that loads something is caught
    leaky = tmp_path / "leaky.html"
    leaky.write_text('<!DOCTYPE html><script>fetch("https://cdn.example.invalid/uPlot.js").catch(() => 0)</script>')
    probe = browser.open(leaky.as_uri())
    probe.next_frames()
    with pytest.raises(AssertionError, match="example.invalid"):
        _only_page_requests(probe, leaky.as_uri())


@pytest.mark.slow  # real-time playback; the page's rendering, seeking and data stay in the fast tier
def test_page_plays(browser, page_path, tmp_path):
    page = _open(browser, page_path.as_uri())
    assert page.evaluate("nfReport.playing()") is True
    t1 = page.evaluate("nfReport.time()")
    first = read_png(page.screenshot(tmp_path / "play1.png"))
    time.sleep(0.6)
    page.next_frames(3)
    t2 = page.evaluate("nfReport.time()")
    second = read_png(page.screenshot(tmp_path / "play2.png"))
    assert t2 > t1 + 0.3  # played in real time (0.6 s and three frames, speed 1)
    assert np.abs(first[SCENE] - second[SCENE]).max(axis=2).__gt__(0.1).sum() > 200, "the arm did not move"
    page.evaluate("nfReport.pause()")
    assert page.errors == []


def test_page_seeks_from_the_url(shared, page_path, tmp_path):
    url = page_path.as_uri()
    page = _goto(shared, url + "#t=2")
    early = read_png(page.screenshot(tmp_path / "t2.png"))
    page.navigate(url + "#t=15")  # a hash change seeks too
    page.next_frames(3)
    assert page.evaluate("[nfReport.time(), nfReport.playing()]") == [15, False]
    late = read_png(page.screenshot(tmp_path / "t15.png"))
    assert np.abs(early[SCENE] - late[SCENE]).max(axis=2).__gt__(0.1).sum() > 200
    # the cursor line is at t = 15 s on both plots (x axis: the envelope's first to last point),
    # hidden on panel (a) (first 10 s), shown on panel (b) (last 10 s)
    cursors = page.evaluate("['plot-error', 'plot-torque', 'panel-a', 'panel-b'].map(id => { "
                            "const o = document.querySelector('#' + id + ' .u-over'); "
                            "const c = o.querySelector('.nf-cursor'); "
                            "return [parseFloat(c.style.left) / o.clientWidth, c.style.display]; })")
    x = _series(*_payload(page_path.read_text()), "fig2/x")
    fraction = (15 - x[0]) / (x[-1] - x[0])
    for share, display in cursors[:2]:
        assert share == pytest.approx(fraction, abs=0.01) and display == "block"
    assert cursors[2][1] == "none" and cursors[3][1] == "block"
    # scenario deep link, and fig3's disturbance indicator
    page.navigate(url + "#t=5&scenario=fig3")
    page.next_frames(3)
    assert page.evaluate("[nfReport.time(), nfReport.scenario()]") == [5, "fig3"]
    assert "disturbance ON" in page.evaluate("document.getElementById('overlay').textContent")
    page.navigate(url + "#t=1&scenario=fig3")
    page.next_frames(2)
    assert "disturbance off" in page.evaluate("document.getElementById('overlay').textContent")
    assert page.errors == []


def test_clicking_a_plot_seeks(shared, page_path):
    page = _goto(shared, page_path.as_uri() + "#t=1&scenario=fig2")
    box = page.evaluate("(() => { const r = document.querySelector('#plot-torque .u-over').getBoundingClientRect(); "
                        "return [r.left, r.top, r.width, r.height]; })()")
    x, y = box[0] + 0.75 * box[2], box[1] + 0.5 * box[3]
    for kind in ("mousePressed", "mouseReleased"):
        page.browser.call("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1},
                          session=page.session)
    page.next_frames(2)
    t = page.evaluate("nfReport.time()")
    # the torque plot's x axis spans the run (16 s, envelope points from 5 ms to 15.995 s)
    assert 11.0 < t < 13.0, t
    assert "t=" + f"{t:.2f}" in page.evaluate("location.hash")


def test_page_kinematics_match_pinocchio(shared, page_path, two_link, runs):
    results, _ = runs
    page = _goto(shared, page_path.as_uri() + "#t=0&scenario=fig2")
    r = results[("fig2", "pd")]
    q = motion_samples(r.t, r.q)
    for t in (0.0, 1.0, 7.32, 15.96):
        f = t * MOTION_RATE
        k = min(int(np.floor(f)), len(q) - 2)
        qt = (1 - (f - k)) * q[k] + (f - k) * q[k + 1]
        tip = page.evaluate(f"nfReport.tip('pd', {t})")
        assert np.allclose(tip, two_link.tool_position(qt), atol=2e-6), t


def test_metrics_table_sorts(shared):
    page = shared
    read = "Array.from(document.querySelectorAll('#metrics-data tbody tr')).map(r => r.children[1].textContent)"
    page.evaluate("document.querySelector(\"#metrics-data th[data-key='rms_last10']\").click()")
    ascending = page.evaluate(read)
    page.evaluate("document.querySelector(\"#metrics-data th[data-key='rms_last10']\").click()")
    assert page.evaluate(read) == ascending[::-1]
    expected = sorted(page.evaluate("nfReport.meta.metrics"), key=lambda m: np.linalg.norm(m["rms_last10"]))
    assert ascending == [m["controller"] for m in expected]


# ------------------------------------------------------------------------------------ CLI, size
def test_cli_animate_report(monkeypatch, tmp_path, capsys):
    import nf_pin.cli.main as cli_main

    out = tmp_path / "one.html"
    assert cli_main.main(["animate", "two_link", "--scenario", "fig3", "--controller", "pd", "--duration", "1",
                          "--report", "--out", str(out)]) == 0
    meta, _ = _payload(out.read_text())
    assert [s["name"] for s in meta["scenarios"]] == ["fig3"] and meta["controllers"][0]["name"] == "pd"
    assert meta["metrics"][0]["controller"] == "pd"
    assert str(out) in capsys.readouterr().out


@pytest.mark.slow
def test_default_reproduction_page_is_at_most_8_mb(tmp_path):
    from nf_pin.controllers.registry import CONTROLLER_NAMES
    from nf_pin.reproduce import ReproduceConfig, reproduce

    res = reproduce(ReproduceConfig(out=tmp_path / "r", animate=False, verify_samples=20), progress=False)
    page = res.out / "report.html"
    size = page.stat().st_size
    meta, _ = _payload(page.read_text())
    assert len(meta["controllers"]) == len(CONTROLLER_NAMES) and len(meta["scenarios"]) == 3  # every controller
    assert all(s["duration"] == pytest.approx(50.0) for s in meta["scenarios"])
    assert size <= 8e6, f"report.html is {size / 1e6:.2f} MB"
