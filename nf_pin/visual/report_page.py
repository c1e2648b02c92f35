"""``report.html``: one offline page per reproduction, the 3-D arms and the plots on one time cursor.

The page (:func:`write_report_page`) holds, per scenario (tabs ``fig2``, ``fig3``, ``fig4``):

- meshcat's viewer (its bundle ``viewer/dist/main.min.js``, inlined once) with the arm of every
  selected controller as a coloured ghost, the desired arm, the desired tip path and each
  controller's actual tip trail (its last 3 s), all placed by the page itself from ``q(t)``: the forward
  kinematics of the arm's joints (revolute or prismatic, Pinocchio's ``oMi = oMi[parent] *
  jointPlacement * exp(S q)``) run in the browser, so each trajectory is sent once, as joint
  positions, not as one transform per link and frame;
- the tracking error and torque of the same controllers (uPlot), with a time cursor that moves
  with the animation; clicking or dragging on a plot seeks;
- the paper's layout (panels (a) first 10 s and (b) last 10 s of the per-joint error), the
  metrics table (sortable), the property checks, the gain condition (30) per NF run and the
  claim verdicts, all as computed by ``nf-pin reproduce`` for ``report.md``.

Deep links: ``report.html#t=5&scenario=fig3`` opens fig3 paused at 5 s; ``&controllers=nf,pd``
selects controllers, ``&speed=2`` the playback speed. Embedding pages and tests can script it
through ``window.nfReport`` (``ready`` is a promise; ``seek(t)``, ``play()``, ``pause()``,
``setScenario(name)``, ``time()``, ``tip(controller, t)``).

Data, sent once and compressed: joint positions at :data:`MOTION_RATE` Hz (linearly interpolated
in the page), the error and torque on a shared grid of :data:`PLOT_BUCKET` s buckets as a min/max
envelope (each bucket keeps its minimum and maximum in time order, so every peak of the
1 kHz record survives), float32, byte-shuffled (the four bytes of the floats stored as four
planes, which gzip compresses far better), gzip-compressed, base64 in the page and inflated by
the browser's own ``DecompressionStream``. Nothing is fetched: no ``src``, no ``href``, no URL.
The plotting library is uPlot (MIT, ``nf_pin/visual/assets/uPlot.iife.min.js``, 51 kB): the
smallest well-kept library that draws tens of thousands of points per chart at animation speed
(Plotly's smallest bundle is over 1 MB, Vega-Lite with Vega about 800 kB).
"""

from __future__ import annotations

import base64
import gzip
from pathlib import Path

import numpy as np
import pinocchio as pin

from nf_pin.escape import html_text, script_json
from nf_pin.exceptions import InvalidInputError
from nf_pin.serialize import jsonable
from nf_pin.visual.meshcat_export import (
    SCENE_ROOT,
    _CommandRecorder,
    _has_mesh_files,
    _meshcat,
    _rgb01,
    _tinted,
    _viewer_js,
    camera_view,
    floor_grid,
    kinematic_geometry,
)
from nf_pin.visual.style import DESIRED_COLOR, check_output_path, controller_color, controller_label, write_atomically

__all__ = ["MOTION_RATE", "PLOT_BUCKET", "kinematic_tree", "plot_envelope", "report_payload", "write_report_page"]

#: Joint positions are sent at this rate (Hz) and interpolated linearly in the page.
MOTION_RATE = 25.0
#: Width (s) of the buckets of the plots' min/max envelope (two points per bucket).
PLOT_BUCKET = 0.02
#: The tip trails of the page show the last this many seconds (seven full trails hide the arms).
TRAIL_SECONDS = 3.0
#: Opacity of the controllers' ghost arms and of the desired arm.
ARM_OPACITY, DESIRED_OPACITY = 0.75, 0.3
ASSETS = Path(__file__).resolve().parent / "assets"
_DESIRED = "desired"


# ---------------------------------------------------------------------------------- kinematics
def kinematic_tree(arm) -> dict:
    """The arm's kinematics as the page's forward kinematics reads it.

    Each joint ``j`` (Pinocchio order, universe excluded) is ``{"parent", "placement", "kind",
    "axis"}``: the placement ``jointPlacements[j]`` as a column-major 4x4, ``kind`` ``"R"``
    (rotation about ``axis`` by q) or ``"P"`` (translation along ``axis`` by q), read from the
    joint's motion subspace ``S`` (constant for these joints, so the joint motion is ``exp(S q)``).
    The tool frame is ``{"joint", "placement"}``.

    Raises
    ------
    InvalidInputError
        For a joint with more than one coordinate (spherical, free flyer, continuous).
    """
    model = arm.model
    data = model.createData()
    q0 = pin.neutral(model)
    pin.computeJointJacobians(model, data, q0)
    joints = []
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1 or jm.nv != 1:
            raise InvalidInputError(
                f"report.html draws revolute and prismatic joints; joint '{model.names[j]}' of '{arm.name}' is "
                f"{jm.shortname()} (nq = {jm.nq}): use the PNG figures and report.md for this arm")
        S = np.asarray(data.joints[j].S, dtype=float).reshape(6)
        lin, ang = S[:3], S[3:]
        if np.linalg.norm(ang) > 1e-9 and np.linalg.norm(lin) < 1e-9:
            kind, axis = "R", ang / np.linalg.norm(ang)
        elif np.linalg.norm(lin) > 1e-9 and np.linalg.norm(ang) < 1e-9:
            kind, axis = "P", lin / np.linalg.norm(lin)
        else:
            raise InvalidInputError(f"joint '{model.names[j]}' of '{arm.name}' is a screw joint: not drawn by "
                                    "report.html")
        joints.append({"name": model.names[j], "parent": int(model.parents[j]),
                       "placement": _colmajor(model.jointPlacements[j].homogeneous), "kind": kind,
                       "axis": [float(a) for a in axis]})
    f = model.frames[model.getFrameId(arm.tool_frame)]
    return {"joints": joints, "tool": {"joint": int(f.parentJoint), "placement": _colmajor(f.placement.homogeneous)}}


def _colmajor(T) -> list:
    return [float(x) for x in np.asarray(T, dtype=float).T.reshape(16)]


def _report_geometry(arm) -> tuple[pin.GeometryModel, bool]:
    """What each controller's ghost is drawn with: the URDF's primitives, or the kinematic skeleton
    when the arm is drawn with mesh files (seven copies of a mesh arm would not fit the page)."""
    gm = arm.visual_model
    if gm is not None and len(gm.geometryObjects) > 0 and not _has_mesh_files(gm):
        return gm, False
    return kinematic_geometry(arm.model, arm.tool_frame), True


# ----------------------------------------------------------------------------------- sampling
def _interp_rows(t: np.ndarray, y: np.ndarray, times: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(times, t, y[:, j]) for j in range(y.shape[1])], axis=1)


def motion_samples(t, q, rate: float = MOTION_RATE) -> np.ndarray:
    """``q`` linearly interpolated at ``k / rate`` s from ``t[0]``, up to the run's last sample."""
    t = np.asarray(t, dtype=float)
    count = int(np.floor((t[-1] - t[0]) * rate + 1e-9)) + 1
    return _interp_rows(t, np.asarray(q, dtype=float), t[0] + np.arange(count) / rate)


def plot_envelope(t, y, bucket: float = PLOT_BUCKET) -> tuple[np.ndarray, np.ndarray]:
    """Min/max envelope of the columns of ``y`` on a grid shared by every run of a scenario.

    The record (uniform steps ``dt``) is cut into buckets of ``m = round(bucket / dt)`` samples;
    each bucket gives two points, its minimum and its maximum in the order they occur, at a
    quarter and three quarters of the bucket. The drawn line so reaches every extreme of the
    full record (``max |y|`` exactly), shifted in time by less than a bucket. With ``m <= 1`` the
    samples themselves are returned.

    Returns
    -------
    x : (P,) array, times of the points; Y : (P, k) array.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    dt = float(np.median(np.diff(t))) if t.size > 1 else bucket
    m = int(round(bucket / dt))
    if m <= 1 or t.size < 2 * m:
        return t.copy(), y.copy()
    blocks = int(np.ceil(t.size / m))
    pad = blocks * m - t.size
    yp = np.concatenate([y, np.repeat(y[-1:], pad, axis=0)]) if pad else y
    yb = yp.reshape(blocks, m, y.shape[1])
    imin, imax = yb.argmin(axis=1), yb.argmax(axis=1)
    vmin, vmax = yb.min(axis=1), yb.max(axis=1)
    first = np.where(imin <= imax, vmin, vmax)
    second = np.where(imin <= imax, vmax, vmin)
    Y = np.empty((2 * blocks, y.shape[1]))
    Y[0::2], Y[1::2] = first, second
    h = m * dt
    starts = t[0] + np.arange(blocks) * h
    x = np.empty(2 * blocks)
    x[0::2], x[1::2] = starts + 0.25 * h, starts + 0.75 * h
    return x, Y


class _Blob:
    """float32 arrays, byte-shuffled, concatenated; ``manifest[key] = [byte offset, count]``."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.offset = 0
        self.manifest: dict[str, list[int]] = {}

    def add(self, key: str, a) -> None:
        a = np.ascontiguousarray(np.asarray(a, dtype="<f4").reshape(-1))
        planes = a.view(np.uint8).reshape(-1, 4).T.tobytes()  # byte k of every float, then byte k + 1
        self.manifest[key] = [self.offset, int(a.size)]
        self.parts.append(planes)
        self.offset += len(planes)

    def encoded(self) -> str:
        return base64.b64encode(gzip.compress(b"".join(self.parts), compresslevel=9, mtime=0)).decode("ascii")


# ------------------------------------------------------------------------------------ payload
def _tips(model, data, tool: int, Q: np.ndarray) -> np.ndarray:
    out = np.empty((Q.shape[0], 3))
    for k, qk in enumerate(Q):
        pin.forwardKinematics(model, data, qk)
        out[k] = pin.updateFramePlacement(model, data, tool).translation
    return out


def _joint_origins(model, data, Q: np.ndarray) -> np.ndarray:
    out: list[np.ndarray] = []
    for qk in Q:
        pin.forwardKinematics(model, data, qk)
        out.extend(np.array(M.translation) for M in data.oMi[1:])
    return np.array(out).reshape(-1, 3)


def report_payload(arm, results: dict, *, scenarios: dict | None = None, metrics=(), properties=None,
                   claims=(), extras=None, identification=None, title: str = "") -> tuple[dict, _Blob]:
    """What the page shows: the metadata (JSON) and the binary series (:class:`_Blob`).

    ``results`` maps ``(scenario, controller)`` to a SimulationResult; ``scenarios`` maps a
    scenario name to its :class:`~nf_pin.simulation.Scenario` (description, disturbance,
    payload); ``metrics`` are the runs' Metrics; ``properties`` the PropertyReport; ``claims``
    the verdicts of :func:`nf_pin.report.claim_verdicts`; ``extras[(s, c)]["gain_condition"]``
    the gain condition (30) of the NF runs: all as ``nf-pin reproduce`` computed them.
    """
    if not results:
        raise InvalidInputError("no runs to report")
    scenarios = scenarios or {}
    extras = extras or {}
    tree = kinematic_tree(arm)
    model, data = arm.model, arm.model.createData()
    tool = model.getFrameId(arm.tool_frame)
    scen_names = list(dict.fromkeys(s for s, _ in results))
    controllers = list(dict.fromkeys(c for _, c in results))
    blob = _Blob()
    points = []
    scen_meta = []
    for s in scen_names:
        runs = {c: results[(s, c)] for c in controllers if (s, c) in results}
        longest = max(runs.values(), key=lambda r: float(np.asarray(r.t)[-1]))
        qd = motion_samples(longest.t, longest.q_desired)
        blob.add(f"{s}/qd", qd)
        points += [_tips(model, data, tool, qd), _joint_origins(model, data, qd[:: max(1, len(qd) // 200)])]
        x_ref, _ = plot_envelope(np.asarray(longest.t), np.zeros(len(longest.t)))
        blob.add(f"{s}/x", x_ref)
        run_meta = {}
        for c, r in runs.items():
            t = np.asarray(r.t, dtype=float)
            q = motion_samples(t, r.q)
            blob.add(f"{s}/{c}/q", q)
            if not getattr(r, "diverged", False):  # a diverged arm flails: frame the camera on the others
                points += [_tips(model, data, tool, q)]
            e = np.asarray(r.q, dtype=float) - np.asarray(r.q_desired, dtype=float)
            series = np.column_stack([np.linalg.norm(e, axis=1), e, np.asarray(r.tau, dtype=float)])
            x, Y = plot_envelope(t, series)
            full = np.full((x_ref.size, Y.shape[1]), np.nan)
            k = min(x.size, x_ref.size)
            if np.allclose(x[:k], x_ref[:k]):
                full[:k] = Y[:k]
            else:  # a run too short for buckets (diverged at once): its samples, on the scenario's grid
                inside = (x_ref >= x[0]) & (x_ref <= x[-1])
                full[inside] = _interp_rows(x, Y, x_ref[inside])
            blob.add(f"{s}/{c}/plot", full)
            run_meta[c] = {"samples": int(q.shape[0]), "diverged": bool(getattr(r, "diverged", False)),
                           "message": str(getattr(r, "message", "")), "end": float(t[-1])}
        sc = scenarios.get(s)
        dist = getattr(sc, "disturbance", None) if sc is not None else None
        plant = getattr(sc, "plant", None) if sc is not None else None
        scen_meta.append({
            "name": s, "description": str(getattr(sc, "description", "")) if sc is not None else "",
            "duration": float(np.asarray(longest.t)[-1] - np.asarray(longest.t)[0]),
            "t0": float(np.asarray(longest.t)[0]), "motion_samples": int(qd.shape[0]),
            "plot_points": int(x_ref.size), "runs": run_meta,
            "disturbance": None if dist is None else {"torque": np.asarray(dist.torque, dtype=float).tolist(),
                                                      "onset": float(dist.onset)},
            "payload": None if plant is None else float(getattr(plant, "payload", 0.0) - getattr(arm, "payload", 0.0)),
        })
    pts = np.concatenate([p for p in points if p.size] + [np.zeros((1, 3))])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    eye, target = camera_view(pts)
    gm, skeleton = _report_geometry(arm)
    geoms = [{"node": g.name, "joint": int(g.parentJoint),
              "placement": _colmajor(g.placement.homogeneous @ np.diag(np.append(np.asarray(g.meshScale, float), 1)))}
             for g in gm.geometryObjects]
    gains = {f"{s}/{c}": ex.get("gain_condition") for (s, c), ex in extras.items() if ex.get("gain_condition")}
    meta = {
        "title": title or f"nf-pin report: {arm.name}", "arm": arm.name, "n": arm.n,
        "joint_names": [j["name"] for j in tree["joints"]], "tree": tree, "geoms": geoms, "skeleton": skeleton,
        "root": SCENE_ROOT, "motion_rate": MOTION_RATE, "plot_bucket": PLOT_BUCKET, "trail_seconds": TRAIL_SECONDS,
        "camera": {"eye": [float(v) for v in eye], "target": [float(v) for v in target]},
        "floor": _colmajor(floor_grid(pts)),
        "controllers": [{"name": c, "label": controller_label(c), "color": controller_color(c)} for c in controllers],
        "desired_color": DESIRED_COLOR, "scenarios": scen_meta,
        "metrics": [m.to_dict() if hasattr(m, "to_dict") else m for m in metrics],
        "properties": properties.to_dict() if hasattr(properties, "to_dict") else properties,
        "claims": list(claims), "gain_conditions": gains, "identification": identification or {},
        "settings": {c: ex["settings"] for (_, c), ex in extras.items() if ex.get("settings")},
        "manifest": blob.manifest,
    }
    return jsonable(meta), blob


def _scene_commands(arm, controllers: list[str], floor: list) -> list[bytes]:
    """meshcat commands: one ghost arm per controller and the desired arm (Pinocchio's loader)."""
    meshcat = _meshcat()
    import warnings

    from pinocchio.visualize import MeshcatVisualizer

    recorder = _CommandRecorder()
    vis = meshcat.Visualizer(window=recorder)
    vis["/Background"].set_property("visible", False)
    vis["/Grid"].set_transform(np.asarray(floor, dtype=float).reshape(4, 4).T)
    gm, _ = _report_geometry(arm)
    groups = [(c, (*_rgb01(controller_color(c)), ARM_OPACITY)) for c in controllers]
    groups.append((_DESIRED, (*_rgb01(DESIRED_COLOR), DESIRED_OPACITY)))
    for group, rgba in groups:
        viz = MeshcatVisualizer(arm.model, collision_model=None, visual_model=_tinted(gm, rgba))
        viz.initViewer(viewer=vis)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            viz.loadViewerModel(rootNodeName=f"{SCENE_ROOT}/arms/{group}")
    return recorder.commands


# --------------------------------------------------------------------------------------- page
def _asset(name: str) -> str:
    path = ASSETS / name
    if not path.is_file():  # pragma: no cover - a broken install
        raise InvalidInputError(f"report asset {path} is missing; reinstall nf-pin")
    return path.read_text(encoding="utf-8").replace("</script", "<\\/script")


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="nf-pin (meshcat viewer, uPlot)">
<title>{title}</title>
<style>
{uplot_css}
{report_css}
</style>
</head>
<body>
<header>
  <h1>{title}</h1>
  <nav id="tabs" role="tablist"></nav>
  <p id="scenario-description"></p>
</header>
<section id="player">
  <div id="left">
    <div id="scene-wrap"><div id="scene"></div><div id="overlay"></div></div>
    <div id="transport">
      <button id="play" type="button" title="play / pause (space)">&#9654;</button>
      <label>speed <select id="speed"><option>0.25</option><option>0.5</option><option selected>1</option>
        <option>2</option><option>4</option><option>8</option></select>&times;</label>
      <input id="slider" type="range" min="0" max="1" step="0.001" value="0" aria-label="time">
      <span id="clock">t = 0.00 s</span>
    </div>
    <div id="selection"></div>
  </div>
  <div id="right">
    <div class="plot-controls"><label>signal <select id="signal"></select></label>
      <label><input id="logscale" type="checkbox" checked> log scale (error norm)</label></div>
    <div class="plot-title">tracking error e = q &minus; q<sub>d</sub> (rad)</div>
    <div id="plot-error" class="plot"></div>
    <div class="plot-title">control torque &tau; (N m)</div><div id="plot-torque" class="plot"></div>
    <p class="hint">Click or drag on a plot to seek. Plots are min/max envelopes of the 1 kHz record.</p>
  </div>
</section>
<section id="paper">
  <h2>The paper's layout: per-joint error, (a) first 10 s, (b) last 10 s</h2>
  <label>controller <select id="focus"></select></label>
  <div class="panels"><div><div class="plot-title">(a)</div><div id="panel-a" class="plot"></div></div>
  <div><div class="plot-title">(b)</div><div id="panel-b" class="plot"></div></div></div>
</section>
<section id="metrics"><h2>Metrics <small>(click a column to sort)</small></h2><div id="metrics-table"></div></section>
<section id="checks"><h2>The paper's assumptions on this arm</h2><div id="properties"></div>
  <h3>Gain condition (30) along the NF runs</h3><div id="gains"></div></section>
<section id="claims"><h2>The paper's claims, measured</h2><div id="claim-list"></div></section>
<footer>Written by nf-pin. 3-D: meshcat's viewer (three.js); plots: uPlot (MIT). Everything is in this file.</footer>
<script>
{viewer_js}
</script>
<script>
{uplot_js}
</script>
<script id="nf-report-meta" type="application/json">{meta}</script>
<script id="nf-report-scene" type="application/json">{commands}</script>
<script id="nf-report-data" type="application/octet-stream">{data}</script>
<script>
{report_js}
</script>
</body>
</html>
"""


def write_report_page(path, *, arm, results: dict, scenarios: dict | None = None, metrics=(), properties=None,
                      claims=(), extras=None, identification=None, title: str | None = None) -> Path:
    """Write ``report.html`` (atomically): the runs of ``results`` on one page, offline.

    Parameters
    ----------
    path : str or Path
        The page to write; it must end in ``.html`` (or ``.htm``).
    arm : Arm
        The nominal arm of the runs.
    results : dict
        ``(scenario, controller)`` to SimulationResult.
    scenarios : dict, optional
        Scenario name to its :class:`~nf_pin.simulation.Scenario` (description, disturbance,
        payload).
    metrics : sequence of Metrics
        The runs' metrics.
    properties : PropertyReport, optional
        The arm's property report.
    claims : sequence
        The verdicts of :func:`nf_pin.report.claim_verdicts`.
    extras : dict, optional
        ``extras[(s, c)]["gain_condition"]``: the gain condition (30) of the NF runs.
    identification : dict, optional
        The JSON-ready summary of the identification, shown with the runs.
    title : str, optional
        The page's title.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    InvalidInputError
        No runs to report.
    OutputError
        A path that does not end in ``.html`` or cannot be written.
    """
    out = check_output_path(path, suffix=(".html", ".htm"))
    meta, blob = report_payload(arm, results, scenarios=scenarios, metrics=metrics, properties=properties,
                                claims=claims, extras=extras, identification=identification, title=title or "")
    commands = _scene_commands(arm, [c["name"] for c in meta["controllers"]], meta["floor"])
    page = _PAGE.format(
        title=html_text(meta["title"]), uplot_css=_asset("uPlot.min.css"), report_css=_asset("report.css"),
        viewer_js=_viewer_js(), uplot_js=_asset("uPlot.iife.min.js"), meta=script_json(meta),
        commands=script_json([base64.b64encode(c).decode("ascii") for c in commands]),
        data=blob.encoded(), report_js=_asset("report.js"))
    return write_atomically(out, page)
