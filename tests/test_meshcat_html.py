"""The meshcat HTML animation: self-contained, offline, on simulated time, and it renders.

Browser tests drive headless chromium over the DevTools protocol (``tests/browser.py``): they
skip without chromium, except with ``CI=true``, where a missing browser is a failure.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from nf_pin import Arm, ComputedTorqueController, OutputError, PDController, paper_scenario, simulate
from nf_pin.visual.meshcat_export import (
    INERT_URL_STRINGS,
    animation_frames,
    export_animation,
    kinematic_geometry,
    unpack_commands,
)

from browser import Chromium, find_chromium, read_png

FPS = 30


# ------------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def two_link_run(two_link):
    return simulate(paper_scenario("fig2", two_link, duration=3.0), PDController(two_link.n))


@pytest.fixture(scope="module")
def two_link_html(two_link, two_link_run, tmp_path_factory) -> Path:
    return export_animation(two_link, two_link_run, tmp_path_factory.mktemp("anim") / "two_link.html", fps=FPS)


@pytest.fixture(scope="module")
def ur5():
    return Arm.load("ur5")


@pytest.fixture(scope="module")
def ur5_html(ur5, tmp_path_factory) -> Path:
    run = simulate(paper_scenario("fig2", ur5, duration=2.0), ComputedTorqueController(ur5), record_every=5)
    return export_animation(ur5, run, tmp_path_factory.mktemp("anim") / "ur5.html", fps=FPS)


def _commands(html_text: str) -> list[dict]:
    """The page's meshcat commands, decoded as the viewer decodes them (gzip, then msgpack)."""
    m = re.search(r'<script id="nf-pin-scene" type="application/octet-stream">(.*?)</script>', html_text, re.S)
    assert m, "no scene in the page"
    return [umsgpack.unpackb(c) for c in unpack_commands(m.group(1))]


def _urls(text: str) -> set[str]:
    return set(re.findall(r"(?:https?|wss?)://[^\s\"'`<>)\\]*", text))


# ------------------------------------------------------------------------- frames, no browser
def test_frames_are_on_simulated_time(two_link, two_link_run):
    frames = animation_frames(two_link, two_link_run, fps=FPS)
    assert frames.times[0] == 0.0 and frames.times[-1] == pytest.approx(3.0)
    assert np.allclose(np.diff(frames.times), 1 / FPS)
    assert frames.duration == pytest.approx(two_link_run.t[-1])
    assert frames.transforms.shape == (frames.times.size, len(frames.nodes), 4, 4)
    # frame 30 is t = 1.0 s, a recorded sample: the configuration and every placement are exact
    k, i = 30, int(np.argmin(np.abs(two_link_run.t - 1.0)))
    assert np.allclose(frames.q[k], two_link_run.q[i]) and np.allclose(frames.q_desired[k], two_link_run.q_desired[i])
    data, gdata = two_link.model.createData(), two_link.visual_model.createData()
    pin.forwardKinematics(two_link.model, data, two_link_run.q[i])
    pin.updateGeometryPlacements(two_link.model, data, two_link.visual_model, gdata)
    for g, oMg in zip(two_link.visual_model.geometryObjects, gdata.oMg):
        node = frames.nodes.index(f"nf-pin/actual/visuals/{g.name}")
        assert np.allclose(frames.transforms[k, node], oMg.homogeneous), g.name
    assert np.allclose(frames.tip_desired[k], two_link.tool_position(two_link_run.q_desired[i]))
    assert any(n.startswith("nf-pin/desired/") for n in frames.nodes)
    assert not any(n.startswith("nf-pin/desired/") for n in animation_frames(
        two_link, two_link_run, fps=FPS, show_desired=False).nodes)


def test_frames_interpolate_between_samples(two_link, two_link_run):
    sparse = dataclasses.replace(two_link_run, t=two_link_run.t[::250], q=two_link_run.q[::250],
                                 q_desired=two_link_run.q_desired[::250])
    frames = animation_frames(two_link, sparse, fps=8)  # frame 1 at 0.125 s: halfway between 0 and 0.25 s
    assert np.allclose(frames.q[1], 0.5 * (sparse.q[0] + sparse.q[1]))


def test_diverged_run_animates_up_to_where_it_stopped(two_link, two_link_run, tmp_path):
    stop = 1234
    short = dataclasses.replace(two_link_run, t=two_link_run.t[:stop], q=two_link_run.q[:stop],
                                v=two_link_run.v[:stop], q_desired=two_link_run.q_desired[:stop],
                                v_desired=two_link_run.v_desired[:stop], tau=two_link_run.tau[:stop],
                                diverged=True, message="simulation diverged at t = 1.234 s")
    frames = animation_frames(two_link, short, fps=FPS)
    assert frames.times[-1] == pytest.approx(short.t[-1])
    out = export_animation(two_link, short, tmp_path / "diverged.html")
    text = out.read_text()
    assert "diverged at t = 1.23 s" in text
    [anim] = [c for c in _commands(text) if c["type"] == "set_animation"]
    assert max(k["time"] for a in anim["animations"] for tr in a["clip"]["tracks"]
               for k in tr["keys"]) / FPS == pytest.approx(short.t[-1], abs=1e-4)


def test_arm_without_visual_model_is_drawn_from_its_kinematics(two_link, two_link_run, tmp_path):
    bare = Arm(model=two_link.model, name="bare", visual_model=None, tool_frame=two_link.tool_frame)
    gm = kinematic_geometry(bare.model, bare.tool_frame)
    names = [g.name for g in gm.geometryObjects]
    assert sum(n.startswith("joint_") for n in names) == 2 and sum(n.startswith("link_") for n in names) == 2
    # the link cylinders run between the joint origins: link 1 is centred 0.5 m out along x
    link1 = next(g for g in gm.geometryObjects if g.name.startswith("link_") and g.parentJoint == 1)
    assert np.allclose(link1.placement.translation, [0.5, 0, 0]) and link1.geometry.halfLength == pytest.approx(0.5)
    text = export_animation(bare, two_link_run, tmp_path / "bare.html").read_text()
    kinds = {g["type"] for c in _commands(text) if c["type"] == "set_object" for g in c["object"].get("geometries", [])}
    assert {"CylinderGeometry", "SphereGeometry"} <= kinds


def test_bad_inputs_are_one_line_errors(two_link, two_link_run, tmp_path, ur5):
    from nf_pin import NfPinError

    with pytest.raises(NfPinError, match="fps"):
        animation_frames(two_link, two_link_run, fps=0)
    with pytest.raises(NfPinError, match="joints"):
        animation_frames(ur5, two_link_run)
    with pytest.raises(OutputError, match="does not exist"):
        export_animation(two_link, two_link_run, tmp_path / "missing" / "x.html")
    with pytest.raises(OutputError, match=r"\.html"):
        export_animation(two_link, two_link_run, tmp_path / "x.png")


# --------------------------------------------------------------------- the file, no browser
def test_page_loads_nothing_from_the_network(two_link_html):
    text = two_link_html.read_text()
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.I), "external script"
    assert not re.search(r"<link\b", text, re.I) and "@import" not in text
    assert not re.search(r"\b(?:src|href)\s*=\s*[\"']?(?:https?:)?//", text, re.I)
    assert "//cdn" not in text.lower() and "cdn." not in text.lower()
    assert _urls(text) <= {"http://www.w3.org/1999/xhtml", "ws://${location.host}"}, _urls(text)
    assert set(INERT_URL_STRINGS) >= _urls(text)
    # the scene itself (decoded) names no URL at all
    assert not _urls(json.dumps(_commands(text), default=str))


def test_animation_runs_in_simulated_time(two_link_html):
    commands = _commands(two_link_html.read_text())
    [anim] = [c for c in commands if c["type"] == "set_animation"]
    assert anim["options"] == {"play": True, "repetitions": 1}
    clips = [a["clip"] for a in anim["animations"]]
    assert clips and all(c["fps"] == FPS for c in clips)
    key_times = sorted({k["time"] for c in clips for tr in c["tracks"] for k in tr["keys"]})
    assert key_times[0] == 0 and key_times[-1] / FPS == pytest.approx(3.0)  # a 3 s run lasts 3 s
    assert len(key_times) == 3 * FPS + 1
    # the primitives of two_link.urdf, the ghost, the desired tip path
    objects = [c for c in commands if c["type"] == "set_object"]
    kinds = {g["type"] for c in objects for g in c["object"].get("geometries", [])}
    assert {"BoxGeometry", "CylinderGeometry", "SphereGeometry", "BufferGeometry"} <= kinds
    paths = {c["path"] for c in objects}
    assert "/meshcat/nf-pin/desired_tip_path" in paths
    assert any(p.startswith("/meshcat/nf-pin/desired/visuals/") for p in paths)
    ghost = [m for c in objects if "/desired/" in c["path"] for m in c["object"]["materials"]]
    assert ghost and all(m["transparent"] and m["opacity"] < 1 for m in ghost)


@pytest.mark.slow  # the UR5's meshes: a 2 s simulation and a 5 s page (the two-link page stays fast)
def test_ur5_meshes_are_embedded(ur5, ur5_html):
    text = ur5_html.read_text()
    commands = _commands(text)
    meshes = {c["path"]: c["object"]["object"] for c in commands
              if c["type"] == "set_object" and c["object"]["object"].get("type") == "_meshfile_object"}
    files = [g.meshPath for g in ur5.visual_model.geometryObjects]
    assert len(meshes) == len(files)
    for g in ur5.visual_model.geometryObjects:
        obj = meshes[f"/meshcat/nf-pin/actual/visuals/{g.name}"]
        assert obj["format"] == "dae" and obj["data"] == Path(g.meshPath).read_text(), g.name
    raw = sum(Path(f).stat().st_size for f in files)
    size = ur5_html.stat().st_size
    # compressed: the meshes' text takes less room in the page than in the files
    assert size < 0.6 * raw + 1.5e6, f"{size / 1e6:.1f} MB for {raw / 1e6:.1f} MB of meshes"
    # COLLADA's XML namespace is the only URL inside the embedded meshes; none is loaded
    assert _urls(json.dumps(commands, default=str)) <= {"http://www.collada.org/2005/11/COLLADASchema"}
    assert _urls(text) <= set(INERT_URL_STRINGS)


def test_stl_meshes_are_embedded_with_their_scale(tmp_path, two_link_run):
    import example_robot_data

    knee = "cassie_description/meshes/knee.stl"
    stl = Path(example_robot_data.getModelPath(knee)) / knee
    if not stl.is_file():
        pytest.skip(f"no STL mesh to test with at {stl}")
    urdf = tmp_path / "stl_arm.urdf"
    urdf.write_text(f"""<robot name="stl_arm">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/></joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
    </inertial><visual><geometry><mesh filename="{stl}" scale="0.5 0.5 0.5"/></geometry></visual></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="tool"/><origin xyz="0.3 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="10"/></joint>
  <link name="tool"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
    </inertial></link>
</robot>""")
    arm = Arm.from_urdf(urdf)
    assert arm.visual_model is not None and arm.n == 2
    html_path = export_animation(arm, two_link_run, tmp_path / "stl.html")  # any 2-joint run will do
    commands = _commands(html_path.read_text())
    [mesh] = [c for c in commands if c["type"] == "set_object" and "/actual/" in c["path"]]
    [geometry] = mesh["object"]["geometries"]
    assert geometry["format"] == "stl" and bytes(geometry["data"].data) == stl.read_bytes()
    first = next(c for c in commands if c["type"] == "set_transform" and c["path"] == mesh["path"])
    matrix = np.array(first["matrix"]).reshape(4, 4).T
    assert np.allclose(np.linalg.norm(matrix[:3, :3], axis=0), 0.5)  # the URDF's mesh scale


# --------------------------------------------------------------------------------- browser
def _arm_pixels(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of two_link's blue link 1 and orange link 2 (URDF colours, lit)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    blue = (b - r > 0.25) & (b - g > 0.15)
    orange = (r - b > 0.35) & (r - g > 0.15) & (g > 0.2)
    return blue, orange


def _only_page_requests(page, url: str) -> None:
    """The page fetched itself and embedded data: URLs, nothing else."""
    document = url.split("#")[0]
    foreign = [u for u in page.requests
               if u.split("#")[0] != document and not u.startswith(("data:", "blob:", "about:"))]
    assert not foreign, f"the page requested {foreign}"


@pytest.mark.slow  # 5-6 s: the fast tier keeps its minute (the full suite runs it)
def test_two_link_renders_and_seeks(two_link_html, tmp_path):
    exe = find_chromium()
    url = two_link_html.as_uri()
    with Chromium(exe, width=800, height=600, timeout=90) as browser:
        page = browser.open(url + "#t=0.5")
        assert page.evaluate("!!document.createElement('canvas').getContext('webgl')"), "no WebGL in chromium"
        assert page.evaluate("nfPin.whenReady", await_promise=True) is True
        page.next_frames()
        assert page.evaluate("[nfPin.ready, nfPin.duration, viewer.animator.time]") == [True, 3, 0.5]
        # meshcat's controls are open by default; closed here so that only the scene is in the pictures
        assert page.evaluate("[viewer.gui.closed, viewer.animator.folder.closed]") == [False, False]
        page.evaluate("viewer.gui.close(); true")
        page.next_frames()
        early = read_png(page.screenshot(tmp_path / "t0.5.png"))
        page.navigate(url + "#t=2.5")  # the hook follows hash changes too
        page.next_frames()
        assert page.evaluate("viewer.animator.time") == 2.5
        late = read_png(page.screenshot(tmp_path / "t2.5.png"))
        # hide the arm (and its tip's trail, drawn in PD's blue): what changes is the arm
        page.evaluate("viewer.scene_tree.find(['meshcat', 'nf-pin', 'actual']).object.visible = false; "
                      "viewer.scene_tree.find(['meshcat', 'nf-pin', 'actual_tip_trail']).object.visible = false; "
                      "viewer.set_dirty(); true")
        page.next_frames()
        hidden = read_png(page.screenshot(tmp_path / "hidden.png"))
        _only_page_requests(page, url)
        assert page.errors == []
        # the request check can fail: a page that does load something from the network is caught
        leaky = tmp_path / "leaky.html"
        leaky.write_text('<!DOCTYPE html><img src="http://example.invalid/x.png"><script>'
                         'fetch("https://cdn.example.invalid/three.js").catch(() => 0)</script>')
        probe = browser.open(leaky.as_uri())
        probe.next_frames()
        with pytest.raises(AssertionError, match="example.invalid"):
            _only_page_requests(probe, leaky.as_uri())
    assert early.shape == (600, 800, 3)
    assert early.std() > 0.03, "blank page"
    for img in (early, late):
        blue, orange = _arm_pixels(img)
        assert blue.sum() > 150 and orange.sum() > 150, "arm colours missing"
    # with the arm hidden, its colours go (what is left: the thin x and z axes at the origin)
    for shown_mask, hidden_mask in zip(_arm_pixels(late), _arm_pixels(hidden)):
        assert hidden_mask.sum() < 0.4 * shown_mask.sum()
    arm_early = np.logical_or(*_arm_pixels(early))
    arm_late = np.logical_or(*_arm_pixels(late))
    moved = np.logical_xor(arm_early, arm_late).sum() / max(arm_early.sum(), arm_late.sum())
    assert moved > 0.5, f"the arm barely moved between t = 0.5 s and 2.5 s ({moved:.2f})"


@pytest.mark.slow  # the UR5's meshes: a 2 s simulation and a 5 s page (the two-link page stays fast)
def test_ur5_with_meshes_renders(ur5_html, tmp_path):
    exe = find_chromium()
    url = ur5_html.as_uri()
    with Chromium(exe, width=800, height=600, timeout=120) as browser:
        url += "?t=1.0"  # the query form of the hook
        page = browser.open(url)
        assert page.evaluate("nfPin.whenReady", await_promise=True) is True
        page.next_frames()
        assert page.evaluate("viewer.animator.time") == 1.0
        shown = read_png(page.screenshot(tmp_path / "ur5.png"))
        page.evaluate("viewer.scene_tree.find(['meshcat', 'nf-pin']).object.visible = false; viewer.set_dirty(); true")
        page.next_frames()
        hidden = read_png(page.screenshot(tmp_path / "ur5_hidden.png"))
        _only_page_requests(page, url)
        assert page.errors == []
    changed = np.abs(shown - hidden).max(axis=2) > 0.08
    assert changed.sum() > 3000, f"the UR5 covers only {changed.sum()} pixels"


def test_missing_chromium_skips_locally_and_fails_on_ci(monkeypatch):
    import browser

    monkeypatch.setattr(browser, "CANDIDATES", ("/nonexistent/chromium",))
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="chromium not found"):
        browser.find_chromium()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI=true"):
        browser.find_chromium()


# -------------------------------------------------------------------------------------- CLI
def _cli(monkeypatch, *argv) -> int:
    import nf_pin.cli.main as cli_main

    monkeypatch.setattr(cli_main, "COMMANDS", {"animate": cli_main.COMMANDS["animate"]})
    return cli_main.main(["animate", *map(str, argv)])


def test_cli_writes_an_animation(monkeypatch, tmp_path, capsys):
    out = tmp_path / "run.html"
    assert _cli(monkeypatch, "two_link", "--scenario", "fig3", "--controller", "pd-gravity", "--duration", "1",
                "--fps", "10", "--out", out) == 0
    [anim] = [c for c in _commands(out.read_text()) if c["type"] == "set_animation"]
    assert anim["animations"][0]["clip"]["fps"] == 10
    assert str(out) in capsys.readouterr().out


def test_cli_refuses_an_unwritable_output_before_simulating(monkeypatch, tmp_path, capsys):
    import nf_pin.simulation

    def boom(*a, **k):
        raise AssertionError("simulated before checking --out")

    monkeypatch.setattr(nf_pin.simulation, "simulate", boom)
    assert _cli(monkeypatch, "two_link", "--out", tmp_path / "no" / "such" / "dir" / "run.html") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "does not exist" in err


def test_cli_unknown_controller(monkeypatch, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        _cli(monkeypatch, "two_link", "--controller", "no-such-law", "--duration", "0.5", "--out", tmp_path / "x.html")
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'no-such-law'" in err and "slotine-li" in err and "Traceback" not in err
    assert not (tmp_path / "x.html").exists()
