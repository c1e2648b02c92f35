"""A simulation run as ONE self-contained meshcat HTML page, playable offline in any browser.

The page is built without a meshcat server, the way meshcat's ``Visualizer.static_html()``
builds it from a server's scene: meshcat's viewer (``viewer/dist/main.min.js``, inlined) and the
scene as meshcat commands, each ``command.lower()`` packed with msgpack, base64-encoded, and
handed in order to the viewer's own ``viewer.handle_command_bytearray``. Nothing is fetched:
no ``<script src>``, no ``<link>``, no URL; meshes are embedded in the commands.

What is in the scene (meshcat paths under ``/meshcat/nf-pin/``):

- ``actual/visuals/*``: the arm, drawn by Pinocchio's own meshcat loader
  (:class:`pinocchio.visualize.MeshcatVisualizer`) from its visual model: the URDF's meshes
  (``.dae``, ``.stl``, ``.obj``: the files' contents travel inside the HTML) or its primitives
  (box, cylinder, sphere, capsule: coal shapes). An arm without a visual model is drawn from its
  kinematics: a cylinder per link between joint origins, a sphere per joint
  (:func:`kinematic_geometry`).
- ``desired/visuals/*``: a semi-transparent ghost of the desired configuration ``q_d(t)``;
  it repeats the arm's primitives, or, when the arm is drawn with meshes, is its kinematic
  skeleton (embedding every mesh twice would double the file for little gain).
- ``desired_tip_path``: the tool frame's path along ``q_d``, a line.

Motion is a meshcat :class:`meshcat.animation.Animation`: frames at ``fps`` over the run's real
duration (frames are decimated, time is not: a 50 s run plays in 50 s), configurations linearly
interpolated between the recorded samples (:func:`animation_frames`).

Opening the page at a given time: ``run.html#t=2.5`` (or ``run.html?t=2.5``) seeks the
animation to simulated time 2.5 s and pauses there; changing the hash seeks again. Without it
the animation plays once from the start. Embedding pages can script it through
``window.nfPin`` (``seek(t)``, ``play()``, ``pause()``, ``duration``, ``ready``).

URL-like strings in the file that are never fetched (:data:`INERT_URL_STRINGS`): meshcat's
bundled three.js names the XHTML namespace (``http://www.w3.org/1999/xhtml``) in its
``document.createElementNS`` calls, and its ``Viewer.connect()`` (a websocket to a meshcat
server) builds ``ws://${location.host}``; the page never calls ``connect()``. COLLADA meshes
carry their XML namespace (``http://www.collada.org/2005/11/COLLADASchema``), inside the base64
payload; an XML namespace is a name, not a resource.
"""

from __future__ import annotations

import base64
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from nf_pin.escape import html_text, script_json
from nf_pin.exceptions import InvalidInputError
from nf_pin.visual.style import DESIRED_COLOR, check_output_path, write_atomically

__all__ = ["AnimationFrames", "INERT_URL_STRINGS", "MAX_FPS", "animation_frames", "camera_view", "export_animation",
           "floor_grid", "kinematic_geometry", "pack_commands", "unpack_commands"]

#: URL-like strings the page contains but never loads (see the module docstring).
INERT_URL_STRINGS = ("http://www.w3.org/1999/xhtml", "ws://${location.host}")

#: Scene root of nf-pin's objects, below meshcat's ``/meshcat``.
SCENE_ROOT = "nf-pin"
#: The actual tip's trail, below :data:`SCENE_ROOT`.
TIP_TRAIL = "actual_tip_trail"
_ACTUAL, _DESIRED = "actual", "desired"
#: Opacity of the ghost of the desired configuration.
GHOST_OPACITY = 0.35
#: Colours of a kinematic skeleton (links, joints) when the arm has no visual model.
_SKELETON_LINK_RGBA = (0.30, 0.45, 0.70, 1.0)
_SKELETON_JOINT_RGBA = (0.20, 0.20, 0.20, 1.0)
#: Light page background instead of meshcat's blue, so blue links stand out.
_BACKGROUND_CSS = "linear-gradient(#fbfbfb, #c9ced6)"
#: Camera: meshcat's default perspective camera (75 deg vertical field of view) looks at the
#: world origin; it is placed along this direction, far enough to see every point of the run.
_CAMERA_DIRECTION = np.array([0.45, -1.0, 0.5])
_CAMERA_FOV_DEG = 75.0
#: Highest frame rate accepted (frames per second of simulated time).
MAX_FPS = 240.0


# ------------------------------------------------------------------------------------ geometry
def kinematic_geometry(model: pin.Model, tool_frame: str | None = None, *,
                       link_rgba=_SKELETON_LINK_RGBA, joint_rgba=_SKELETON_JOINT_RGBA) -> pin.GeometryModel:
    """Simple shapes drawn from the kinematics alone: a cylinder per link, a sphere per joint.

    Each joint ``j`` gets a sphere at its origin; each link gets a cylinder from its joint's
    origin to the origin of every child joint (and to ``tool_frame`` for the link carrying the
    tool). Sizes scale with the arm's reach (the sum of the link lengths).

    Parameters
    ----------
    model : pinocchio.Model
        The arm's kinematic model.
    tool_frame : str, optional
        The tool's frame; the link carrying it gets a cylinder to it.
    link_rgba, joint_rgba : sequence of 4 floats
        Colours (RGBA, 0-1) of the links and the joints.

    Returns
    -------
    pinocchio.GeometryModel
        Of coal ``Cylinder`` and ``Sphere`` shapes, with ``meshColor`` set.
    """
    import coal

    segments = []  # (parent joint, start, end) in the parent joint's frame
    for j in range(1, model.njoints):
        p = model.parents[j]
        segments.append((p, np.zeros(3), np.array(model.jointPlacements[j].translation)))
    if tool_frame and model.existFrame(tool_frame):
        f = model.frames[model.getFrameId(tool_frame)]
        segments.append((f.parentJoint, np.zeros(3), np.array(f.placement.translation)))
    lengths = [float(np.linalg.norm(b - a)) for _, a, b in segments]
    reach = max(sum(lengths), 0.1)
    radius = float(np.clip(0.018 * reach, 0.004, 0.05))
    gm = pin.GeometryModel()

    def add(name, joint, placement, shape, rgba):
        frame = _joint_frame(model, joint)
        obj = pin.GeometryObject(name, joint, frame, placement, shape)
        obj.meshColor = np.array(rgba, dtype=float)
        gm.addGeometryObject(obj)

    for j in range(1, model.njoints):
        add(f"joint_{model.names[j]}", j, pin.SE3.Identity(), coal.Sphere(1.7 * radius), joint_rgba)
    for k, ((joint, a, b), length) in enumerate(zip(segments, lengths)):
        if length < 1e-6:
            continue
        axis = (b - a) / length
        rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis).toRotationMatrix()
        add(f"link_{k}_{model.names[joint]}", joint, pin.SE3(rotation, (a + b) / 2),
            coal.Cylinder(radius, length), link_rgba)
    return gm


def _joint_frame(model: pin.Model, joint: int) -> int:
    for fid, f in enumerate(model.frames):
        if f.parentJoint == joint and f.type == pin.FrameType.JOINT:
            return fid
    return 0


def _has_mesh_files(gm: pin.GeometryModel) -> bool:
    import coal

    return any(not isinstance(g.geometry, coal.ShapeBase) for g in gm.geometryObjects)


def _tinted(gm: pin.GeometryModel, rgba) -> pin.GeometryModel:
    """A copy of ``gm`` with every object's colour set to ``rgba``."""
    out = pin.GeometryModel()
    for g in gm.geometryObjects:
        c = pin.GeometryObject(g)
        c.meshColor = np.array(rgba, dtype=float)
        c.overrideMaterial = False
        out.addGeometryObject(c)
    return out


def _scene_geometry(arm, show_desired: bool) -> list[tuple[str, pin.GeometryModel]]:
    """(group name, geometry model) of the arm and, with ``show_desired``, of its ghost."""
    if arm.visual_model is not None and len(arm.visual_model.geometryObjects) > 0:
        actual = arm.visual_model
        meshes = _has_mesh_files(actual)
    else:
        actual = kinematic_geometry(arm.model, arm.tool_frame)
        meshes = False
    groups = [(_ACTUAL, actual)]
    if show_desired:
        ghost_rgba = (*_rgb01(DESIRED_COLOR), GHOST_OPACITY)
        source = kinematic_geometry(arm.model, arm.tool_frame) if meshes else actual
        groups.append((_DESIRED, _tinted(source, ghost_rgba)))
    return groups


def _rgb01(hex_color: str) -> tuple[float, float, float]:
    h = hex_color.lstrip("#")
    r, g, b = (int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4))
    return r, g, b


def _node(group: str, geometry_name: str) -> str:
    """meshcat path (below ``/meshcat``) of a geometry object, as Pinocchio's loader names it."""
    return f"{SCENE_ROOT}/{group}/visuals/{geometry_name}"


# -------------------------------------------------------------------------------------- frames
@dataclass
class AnimationFrames:
    """Frames of an animation: what each scene node does at each frame time.

    Attributes
    ----------
    times : (F,) array
        Simulated time of each frame (s): ``t0 + k / fps``, plus the run's last sample.
    fps : float
    q, q_desired : (F, n) arrays
        Actual and desired configurations at the frame times (linear interpolation).
    nodes : tuple of str
        meshcat paths (below ``/meshcat``) of the animated objects.
    transforms : (F, K, 4, 4) array
        World placement of node k at frame f, mesh scale included.
    tip, tip_desired : (F, 3) arrays
        Tool-frame positions along ``q`` and ``q_desired``.
    groups : list of (str, pinocchio.GeometryModel)
        The geometry drawn for each group (``actual``, ``desired``), whose objects the nodes are.
    """

    times: np.ndarray
    fps: float
    q: np.ndarray
    q_desired: np.ndarray
    nodes: tuple
    transforms: np.ndarray
    tip: np.ndarray
    tip_desired: np.ndarray
    groups: list = field(default_factory=list, repr=False)

    @property
    def duration(self) -> float:
        """Length of the animation (s): the run's simulated duration."""
        return float(self.times[-1] - self.times[0])


def _check_inputs(arm, result, fps) -> float:
    if not hasattr(arm, "model") or not hasattr(arm, "tool_frame"):
        raise InvalidInputError(f"expected an nf_pin Arm, got {type(arm).__name__}")
    for attr in ("t", "q", "q_desired"):
        if not hasattr(result, attr):
            raise InvalidInputError(f"expected a SimulationResult, got {type(result).__name__}")
    t, q = np.asarray(result.t, dtype=float), np.asarray(result.q, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise InvalidInputError("the run has no samples to animate")
    if q.ndim != 2 or q.shape != (t.size, arm.n) or np.asarray(result.q_desired).shape != q.shape:
        raise InvalidInputError(
            f"the run's q has shape {q.shape} but arm '{arm.name}' has {arm.n} joints: "
            "animate a run with the arm it was simulated on")
    if np.any(np.diff(t) <= 0):
        raise InvalidInputError("the run's times are not increasing")
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise InvalidInputError(f"fps must be a number of frames per second, got {fps!r}") from None
    if not np.isfinite(fps) or fps <= 0 or fps > MAX_FPS:
        raise InvalidInputError(f"fps must be in (0, {MAX_FPS:g}], got {fps}")
    return fps


def _interpolate(t: np.ndarray, y: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Linear interpolation of the rows of ``y`` (sampled at ``t``) at ``times``, all columns at once."""
    if t.size == 1:
        return np.repeat(y[:1], times.size, axis=0)
    i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 2)
    w = ((times - t[i]) / (t[i + 1] - t[i]))[:, None]
    return (1 - w) * y[i] + w * y[i + 1]


def animation_frames(arm, result, fps: float = 30, *, show_desired: bool = True) -> AnimationFrames:
    """Frame times and node placements of the animation of ``result`` on ``arm``.

    Frames are taken every ``1 / fps`` seconds of simulated time from the first sample to the
    last (the last sample is always a frame, so the animation lasts exactly as long as the run,
    a diverged run included); the configurations at the frame times are linearly interpolated
    from the recorded ones. Each node's placement is Pinocchio's geometry placement
    ``oMg`` (:func:`pinocchio.updateGeometryPlacements`) with the object's mesh scale applied, as
    :class:`pinocchio.visualize.MeshcatVisualizer` displays it.

    Parameters
    ----------
    arm : Arm
        The arm the run was simulated on (its nominal model: a payload does not change shapes).
    result : SimulationResult
        The run to animate.
    fps : float
        Frames per second of simulated time.
    show_desired : bool
        Include the ghost of the desired configuration.

    Returns
    -------
    AnimationFrames
        The frame times and each node's placement at each frame.

    Raises
    ------
    InvalidInputError
        ``arm`` is not an Arm, ``result`` not a SimulationResult of ``arm`` with increasing times,
        or a bad ``fps``.
    """
    fps = _check_inputs(arm, result, fps)
    t = np.asarray(result.t, dtype=float)
    t0, t_end = float(t[0]), float(t[-1])
    count = int(np.floor((t_end - t0) * fps + 1e-9)) + 1
    times = t0 + np.arange(count) / fps
    if t_end - times[-1] > 1e-9:
        times = np.append(times, t_end)
    q = _interpolate(t, np.asarray(result.q, dtype=float), times)
    qd = _interpolate(t, np.asarray(result.q_desired, dtype=float), times)

    groups = _scene_geometry(arm, show_desired)
    model = arm.model
    data = model.createData()
    tool = model.getFrameId(arm.tool_frame)
    nodes, blocks = [], []
    tip = tip_d = None
    for group, gm in groups:
        gdata = gm.createData()
        scales = [np.diag(np.append(np.asarray(g.meshScale, dtype=float), 1.0)) for g in gm.geometryObjects]
        configs = q if group == _ACTUAL else qd
        out = np.empty((times.size, len(gm.geometryObjects), 4, 4))
        positions = np.empty((times.size, 3))
        for f, qf in enumerate(configs):
            pin.forwardKinematics(model, data, qf)
            pin.updateGeometryPlacements(model, data, gm, gdata)
            for k, oMg in enumerate(gdata.oMg):
                out[f, k] = oMg.homogeneous @ scales[k]
            positions[f] = pin.updateFramePlacement(model, data, tool).translation
        nodes += [_node(group, g.name) for g in gm.geometryObjects]
        blocks.append(out)
        if group == _ACTUAL:
            tip = positions
        else:
            tip_d = positions
    if tip_d is None:  # the desired tip path is drawn even without the ghost
        tip_d = np.empty((times.size, 3))
        for f, qf in enumerate(qd):
            pin.forwardKinematics(model, data, qf)
            tip_d[f] = pin.updateFramePlacement(model, data, tool).translation
    assert tip is not None  # _scene_geometry's first group is always the actual arm
    return AnimationFrames(times=times, fps=fps, q=q, q_desired=qd, nodes=tuple(nodes),
                           transforms=np.concatenate(blocks, axis=1), tip=tip, tip_desired=tip_d, groups=groups)


# ------------------------------------------------------------------------------- meshcat scene
class _CommandRecorder:
    """Stands in for meshcat's ``ViewerWindow``: keeps each command, msgpack-packed, in order.

    ``ViewerWindow.send`` packs ``command.lower()`` with msgpack and sends it to the server,
    which forwards the same bytes to the browser; here the bytes are kept for the page.
    """

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command, **pack_options) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower(), **pack_options))


def _meshcat():
    """``import meshcat``, without the deprecation warning its zmq server module raises on import."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*zmq\.eventloop.*", category=DeprecationWarning)
        import meshcat
    return meshcat


def _build_scene(arm, frames: AnimationFrames, *, tip_color: str = "#0072B2", progress=None) -> list[bytes]:
    meshcat = _meshcat()
    import meshcat.geometry as mg
    from meshcat.animation import Animation
    from meshcat.commands import SetAnimation, SetProperty, SetTransform
    from pinocchio.visualize import MeshcatVisualizer

    say = progress or (lambda text: None)
    recorder = _CommandRecorder()
    vis = meshcat.Visualizer(window=recorder)
    # meshcat's gradient background (a texture) off: the page's CSS gradient shows through the
    # transparent canvas, and renders the same with or without GPU texture support.
    vis["/Background"].set_property("visible", False)

    # The arm (and its ghost) through Pinocchio's own meshcat loader.
    for group, gm in frames.groups:
        if _has_mesh_files(gm):
            files = {g.meshPath for g in gm.geometryObjects if g.meshPath}
            size = sum(Path(f).stat().st_size for f in files if Path(f).is_file())
            say(f"loading {len(gm.geometryObjects)} meshes of '{arm.name}' ({len(files)} files, {size / 1e6:.1f} MB)")
        viz = MeshcatVisualizer(arm.model, collision_model=None, visual_model=gm)
        viz.initViewer(viewer=vis)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            viz.loadViewerModel(rootNodeName=f"{SCENE_ROOT}/{group}")
        for w in caught:
            if "not supported" in str(w.message) or "Error while loading" in str(w.message):
                warnings.warn(f"meshcat export of '{arm.name}': {w.message}", stacklevel=3)

    # The desired tip path, and the actual tip's trail (drawn up to the current time by the page).
    path_points = np.ascontiguousarray(frames.tip_desired.T, dtype=np.float32)
    vis[f"{SCENE_ROOT}/desired_tip_path"].set_object(
        mg.Line(mg.PointsGeometry(path_points), mg.LineBasicMaterial(color=_hex_int(DESIRED_COLOR), linewidth=2)))
    finite = np.all(np.isfinite(frames.tip), axis=1)
    last = frames.tip[finite][-1:] if finite.any() else 0.0
    trail = np.ascontiguousarray(np.where(finite[:, None], frames.tip, last).T, dtype=np.float32)
    vis[f"{SCENE_ROOT}/{TIP_TRAIL}"].set_object(
        mg.Line(mg.PointsGeometry(trail), mg.LineBasicMaterial(color=_hex_int(tip_color), linewidth=2)))

    # Placements at the first frame (scale included), then the animation.
    say(f"animating {len(frames.nodes)} objects over {frames.times.size} frames")
    for k, node in enumerate(frames.nodes):
        recorder.send(SetTransform(frames.transforms[0, k], vis[node].path))
    animation = Animation(default_framerate=frames.fps)
    keys = (frames.times - frames.times[0]) * frames.fps  # meshcat key times are in frames
    moving = [k for k in range(len(frames.nodes))
              if not np.allclose(frames.transforms[:, k], frames.transforms[0, k], atol=1e-9)]
    for f, key in enumerate(keys):
        key = float(round(key)) if abs(key - round(key)) < 1e-6 else float(key)
        with animation.at_frame(vis, key) as frame:
            for k in moving:
                frame[frames.nodes[k]].set_transform(_unscaled(frames.transforms[f, k]))
    if moving:
        # single-precision floats: what the browser's Float32 tracks keep anyway, half the bytes
        recorder.send(SetAnimation(animation, play=True, repetitions=1), force_float_precision="single")

    # Camera framed on the workspace (a planar arm from the side), the floor grid below the arm.
    points = np.concatenate([frames.transforms[:, :, :3, 3].reshape(-1, 3), frames.tip, frames.tip_desired])
    eye, _ = camera_view(points)
    # the camera sits in meshcat's y-up "rotated" frame: world (x, y, z) -> (x, z, -y)
    recorder.send(SetProperty("position", [float(eye[0]), float(eye[2]), float(-eye[1])],
                              vis["/Cameras/default/rotated/<object>"].path))
    vis["/Grid"].set_transform(floor_grid(points))
    return recorder.commands


def camera_view(points: np.ndarray, *, margin: float = 1.12, aspect: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and target that frame ``points`` (the workspace of a run).

    The target is the centre of the points' bounding box. A planar arm (every point in one
    plane, to 1e-6 of the extent) is seen from the side, along the plane's normal (on the side of
    :data:`_CAMERA_DIRECTION`); any other arm along :data:`_CAMERA_DIRECTION`. The distance is the
    smallest that keeps every point inside the 75 degree field of view (``aspect`` = width /
    height of the view), times ``margin``: for a camera at ``c + s u`` looking at ``c``, a point
    ``p`` is in view when its lateral offset is at most ``(s - (p - c) . u) tan(fov / 2)``.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    points = points[np.all(np.isfinite(points), axis=1)]
    if points.size == 0:
        points = np.zeros((1, 3))
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    rel = points - center
    u = _CAMERA_DIRECTION / np.linalg.norm(_CAMERA_DIRECTION)
    if len(rel) >= 3:
        _, sv, vt = np.linalg.svd(rel[:: max(1, len(rel) // 5000)], full_matrices=False)
        if sv[0] > 1e-9 and sv[-1] <= 1e-6 * sv[0]:
            normal = vt[-1] / np.linalg.norm(vt[-1])
            u = normal if normal @ u >= 0 else -normal
            if abs(u[2]) > 0.95:  # a horizontal plane: look down at it, tilted a little towards -y
                u = u + np.array([0.0, -0.35, 0.0])
                u /= np.linalg.norm(u)
    right = np.cross(np.array([0.0, 0.0, 1.0]), u)
    if np.linalg.norm(right) < 1e-9:
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(u, right)
    lateral = np.maximum(np.abs(rel @ right) / max(aspect, 1e-3), np.abs(rel @ up))
    s = np.max(rel @ u + margin * lateral / np.tan(np.radians(_CAMERA_FOV_DEG) / 2))
    return center + max(float(s), 0.5) * u, center


def floor_grid(points: np.ndarray) -> np.ndarray:
    """Placement (4x4, scale included) of meshcat's 20 m floor grid for a run's ``points``.

    The grid is lowered below every point (by 5 % of the extent; never above z = 0, so an arm
    standing on the floor keeps it at its base), centred under the workspace and scaled to about
    twice the workspace's horizontal extent, so it reads as a floor below the arm.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    points = points[np.all(np.isfinite(points), axis=1)]
    if points.size == 0:
        points = np.zeros((1, 3))
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = max(float(np.linalg.norm(hi - lo)), 0.1)
    T = np.eye(4)
    scale = float(np.clip(2.0 * max(hi[0] - lo[0], hi[1] - lo[1], 0.5 * extent) / 20.0, 0.05, 1.0))
    T[:3, :3] *= scale
    T[:3, 3] = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), min(0.0, lo[2] - 0.05 * extent)]
    return T


def _unscaled(T: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, :3] = T[:3, :3] / np.linalg.norm(T[:3, :3], axis=0)
    return out


def _hex_int(hex_color: str) -> int:
    return int(hex_color.lstrip("#"), 16)


# ------------------------------------------------------------------------------------------ page
def _viewer_js() -> str:
    meshcat = _meshcat()
    path = Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js"
    if not path.is_file():  # pragma: no cover - a broken meshcat install
        raise InvalidInputError(f"meshcat's viewer script is missing ({path}); reinstall meshcat")
    # "</script" inside the inlined script would end the element early (there is none today).
    return path.read_text(encoding="utf-8").replace("</script", "<\\/script")


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="nf-pin (meshcat {meshcat_version})">
<title>{title}</title>
<style>
  body {{ margin: 0; background: {background}; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #nf-pin-overlay {{ position: absolute; left: 10px; top: 8px; font: 13px/1.35 sans-serif; color: #222;
    background: rgba(255, 255, 255, 0.78); padding: 4px 8px; border-radius: 4px; pointer-events: none; }}
  #nf-pin-overlay .legend {{ font-size: 11px; color: #444; }}
  #nf-pin-disturbance {{ display: none; margin-top: 3px; padding: 1px 6px; border-radius: 3px; }}
  #nf-pin-disturbance.on {{ background: #C00000; color: #fff; font-weight: 600; }}
  #nf-pin-disturbance.off {{ background: #ddd; color: #444; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="nf-pin-overlay"><div>{title}</div><div id="nf-pin-clock">t = 0.00 s</div>
<div id="nf-pin-error">&#8214;e&#8214; = &#8214;q &minus; q<sub>d</sub>&#8214;</div>
<div id="nf-pin-disturbance"></div>
<div class="legend">{legend}</div></div>
<script>
{viewer_js}
</script>
<script id="nf-pin-scene" type="application/octet-stream">{scene}</script>
<script>
// The scene: meshcat commands (each msgpack, prefixed by its length as 4 bytes little-endian),
// gzip, base64; inflated by the browser's DecompressionStream and applied in order by meshcat's viewer.
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
viewer.gui.open();               // controls visible by default
viewer.animator.folder.open();
(function () {{
  "use strict";
  var T0 = {t0}, DURATION = {duration}, FPS = {fps}, TARGET = {target};
  var ERROR = {error_norm}, DISTURBANCE = {disturbance};
  var animator = viewer.animator, trail = null;
  var clock = document.getElementById("nf-pin-clock"), errorBox = document.getElementById("nf-pin-error");
  var dist = document.getElementById("nf-pin-disturbance");
  var api = window.nfPin = {{ viewer: viewer, duration: DURATION, t0: T0, ready: false }};
  function requested() {{
    var m = /(?:^#|[#&?])t=([-+0-9.eE]+)/.exec(location.hash) || /[?&]t=([-+0-9.eE]+)/.exec(location.search);
    var t = m ? parseFloat(m[1]) : NaN;
    return isFinite(t) ? t : null;
  }}
  function seek(t) {{
    var s = Math.max(0, Math.min(DURATION, t - T0));
    animator.play();
    animator.seek(s);
    animator.pause();
    animator.display_progress(s);
    viewer.set_dirty();
  }}
  function show() {{
    var s = animator.time, f = Math.max(0, Math.min(ERROR.length - 1, s * FPS)), k = Math.floor(f);
    var e = k + 1 < ERROR.length ? ERROR[k] + (f - k) * (ERROR[k + 1] - ERROR[k]) : ERROR[k];
    clock.textContent = "t = " + (T0 + s).toFixed(2) + " s of " + (T0 + DURATION).toFixed(2) + " s";
    errorBox.innerHTML = "&#8214;e&#8214; = &#8214;q &minus; q<sub>d</sub>&#8214; = " + e.toExponential(2) + " rad";
    if (DISTURBANCE) {{
      var on = T0 + s >= DISTURBANCE.onset;
      dist.style.display = "inline-block";
      dist.className = on ? "on" : "off";
      dist.innerHTML = on ? "disturbance ON: &tau;<sub>d</sub> = [" + DISTURBANCE.torque.join(", ") + "] N m"
                          : "disturbance off until t = " + DISTURBANCE.onset + " s";
    }}
    if (trail) {{ trail.geometry.setDrawRange(0, Math.round(s * FPS) + 1); viewer.set_dirty(); }}
    requestAnimationFrame(show);
  }}
  function bytes(text) {{
    var bin = atob(text.trim()), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }}
  var packed = bytes(document.getElementById("nf-pin-scene").textContent);
  var inflated = new Response(new Blob([packed]).stream().pipeThrough(new DecompressionStream("gzip"))).arrayBuffer();
  api.whenReady = inflated.then(function (buffer) {{
    var all = new Uint8Array(buffer), view = new DataView(buffer), at = 0;
    while (at < all.length) {{
      var size = view.getUint32(at, true);
      viewer.handle_command_bytearray(all.subarray(at + 4, at + 4 + size));
      at += 4 + size;
    }}
    var node = viewer.scene_tree.find(["meshcat", "{root}", "{trail}", "<object>"]);
    trail = node.object && node.object.geometry ? node.object : null;
    // the orbit camera looks at the workspace's centre (meshcat's y-up frame: (x, y, z) -> (x, z, -y))
    viewer.controls.target.set(TARGET[0], TARGET[2], -TARGET[1]);
    viewer.controls.update();
    api.seek = seek;
    api.play = function () {{ animator.play(); }};
    api.pause = function () {{ animator.pause(); }};
    var t = requested();
    if (t !== null) seek(t);
    window.addEventListener("hashchange", function () {{ var t = requested(); if (t !== null) seek(t); }});
    show();
    api.ready = true;
    return true;
  }});
}})();
</script>
</body>
</html>
"""


def pack_commands(commands: list[bytes]) -> str:
    """The page's scene: each command prefixed by its length (uint32 LE), gzip, base64."""
    import gzip
    import struct

    raw = b"".join(struct.pack("<I", len(c)) + c for c in commands)
    return base64.b64encode(gzip.compress(raw, compresslevel=9, mtime=0)).decode("ascii")


def unpack_commands(text: str) -> list[bytes]:
    """Inverse of :func:`pack_commands` (for tests and tools)."""
    import gzip
    import struct

    raw = gzip.decompress(base64.b64decode(text))
    out, at = [], 0
    while at < len(raw):
        (size,) = struct.unpack_from("<I", raw, at)
        out.append(raw[at + 4:at + 4 + size])
        at += 4 + size
    return out


def export_animation(arm, result, path, *, fps: float = 30, show_desired: bool = True,
                     title: str | None = None, disturbance=None, progress=None) -> Path:
    """Write ``result`` on ``arm`` as one self-contained, offline meshcat HTML animation.

    The page shows the arm moving along the run's ``q(t)``, a semi-transparent ghost along
    ``q_d(t)``, the desired tip path and the actual tip's trail; an overlay gives the time, the
    error norm ``||q - q_d||`` and, with ``disturbance``, whether the disturbance acts. The camera
    is framed on the workspace (a planar arm seen from the side), the floor grid lies below the
    arm, meshcat's controls are open. It plays in real simulated time; ``path#t=2.5`` opens it
    paused at t = 2.5 s. See the module docstring for how the page is built.

    Parameters
    ----------
    arm : Arm
        The (nominal) arm the run was simulated on.
    result : SimulationResult
        Any run, a diverged one included (the animation ends where the run stopped).
    path : str or Path
        The ``.html`` file to write (atomically).
    fps : float
        Frames per second of simulated time (at most 240).
    show_desired : bool
        Draw the ghost of the desired configuration.
    title : str, optional
        Page title and overlay caption (default: controller, scenario, arm).
    disturbance : ConstantDisturbance, optional
        The scenario's disturbance (``torque``, ``onset``), shown in the overlay (Fig. 3).
    progress : callable, optional
        Called with a line of text at each stage (meshes loaded, frames, compression).

    Returns
    -------
    Path
        The file written.
    """
    from nf_pin.visual.style import controller_color

    out = check_output_path(path, suffix=(".html", ".htm"))
    say = progress or (lambda text: None)
    frames = animation_frames(arm, result, fps, show_desired=show_desired)
    commands = _build_scene(arm, frames, tip_color=controller_color(getattr(result, "controller", "") or "run"),
                            progress=progress)
    meshcat = _meshcat()

    if title is None:
        parts = [getattr(result, "controller", "") or "run"]
        if getattr(result, "scenario", ""):
            parts.append(f"scenario {result.scenario}")
        parts.append(f"arm {arm.name}")
        title = "nf-pin: " + ", ".join(parts)
        if getattr(result, "diverged", False):
            title += f" (diverged at t = {float(result.t[-1]):.3g} s)"
    legend = "arm: actual q(t), its tip's trail"
    if show_desired:
        legend += " &middot; green ghost and line: desired q<sub>d</sub>(t), tip path"
    else:
        legend += " &middot; green line: desired tip path"
    points = np.concatenate([frames.transforms[:, :, :3, 3].reshape(-1, 3), frames.tip, frames.tip_desired])
    _, target = camera_view(points)
    error = np.linalg.norm(frames.q - frames.q_desired, axis=1)
    error = [float(f"{e:.4g}") if np.isfinite(e) else 0.0 for e in error]
    dist = None
    if disturbance is not None:
        dist = {"torque": [float(f"{v:.4g}") for v in np.asarray(disturbance.torque, dtype=float)],
                "onset": float(disturbance.onset)}
    say(f"compressing {len(commands)} scene commands ({sum(map(len, commands)) / 1e6:.1f} MB)")
    page = _PAGE.format(
        title=html_text(title), legend=legend, background=_BACKGROUND_CSS,
        meshcat_version=html_text(_meshcat_version(meshcat)),
        viewer_js=_viewer_js(), scene=pack_commands(commands),
        t0=repr(float(frames.times[0])), duration=repr(frames.duration), fps=repr(float(frames.fps)),
        target=script_json([float(v) for v in target]), error_norm=script_json(error),
        disturbance=script_json(dist), root=SCENE_ROOT, trail=TIP_TRAIL,
    )
    return write_atomically(out, page)


def _meshcat_version(meshcat) -> str:
    try:
        from importlib.metadata import version

        return version("meshcat")
    except Exception:  # pragma: no cover
        return getattr(meshcat, "__version__", "unknown")
