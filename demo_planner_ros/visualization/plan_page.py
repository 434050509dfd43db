"""A saved manipulation path as one self-contained, animated HTML page.

The page is meshcat's three.js viewer (its `main.min.js`, embedded) fed with meshcat's own scene
commands (msgpack, base64 in the page): furniture, objects and robot meshes, and one animation clip
per moving node with keyframes at the path's waypoints (those interpolation cannot stand in for,
`keyframe_indices`). A small control bar (play/pause, time slider)
drives the clips' time; `page.html#t=2.5` or `#t=end` opens the page at that time. Nothing is
fetched: no server, no network.

Timing: the saved path has no times, so the page plays each joint-space segment at the slowest
joint's velocity limit and spends FINGER_MOTION_S on each grasp or release (fingers closing to the
held object's width), the same limits the trajectory's time parameterization uses without its
accelerations; its clock is a little faster than the published trajectory's.
"""

from __future__ import annotations

import base64
import html
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.segmentation import SegmentationParams, debounce
from demo_planner_ros.geometry import se3_from_xyzquat, slerp_xyzw
from demo_planner_ros.planning.path import ManipulationPath
from demo_planner_ros.planning.timing import TimingParams
from demo_planner_ros.scene.objects import grasp_width
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task
from demo_planner_ros.visualization.meshes import TriangleMesh, robot_visuals, shape_mesh

FINGER_MOTION_S = TimingParams().finger_motion_time   # the trajectory's own grasp/release time
MIN_SEGMENT_S = 0.01          # a zero-length motion still gets a keyframe of its own
TRAIL_POINTS = 400            # demonstration trajectories are thinned to this many points per object
# Keyframes dropped while the viewer's interpolation stays this close (invisible at any zoom that
# shows the robot). With single-precision packing they cut a 122 s waiter page (kmr_iiwa, 2622
# waypoints) from 10.9 MB to 4.7 MB and a shelf_3 page from 2.7 MB to 1.9 MB.
KEYFRAME_POSITION_TOL = 5e-4  # m
KEYFRAME_ANGLE_TOL = 3e-3     # rad
MAX_KEYFRAME_GAP = 200        # waypoints: bounds the greedy search's cost

COLORS = {                    # 0xRRGGBB per kind of thing shown
    "furniture": 0xA07850, "robot_base_box": 0x707070, "object": 0xE08C1A,
    "grasp": 0x1ACC1A, "release": 0x1A4CE6, "gripper_path": 0x1AB333,
}
DEMO_COLORS = (0xD62728, 0x9467BD, 0x17BECF, 0x8C564B, 0xE377C2)


@dataclass(frozen=True)
class Timeline:
    """What the page animates, per path waypoint."""

    times: np.ndarray          # (n,) seconds from the start
    q: np.ndarray              # (n, nq) with the fingers closed on held objects
    object_poses: np.ndarray   # (n, k, 7) x y z qx qy qz qw of each of path.object_ids

    @property
    def duration(self) -> float:
        return float(self.times[-1])


@dataclass(frozen=True)
class PageInfo:
    out: Path
    size_bytes: int
    duration: float
    waypoints: int
    mesh_faces: int
    keyframes: int


def path_timeline(path: ManipulationPath, scene) -> Timeline:
    """Waypoint times (module docstring) and configurations with the fingers as the plan holds them."""
    robot = scene.robot
    _check_waypoints(path, robot.model.nq, robot.spec.name)
    q = path.configurations()
    fingers = list(robot.finger_q_indices)
    arm = np.ones(robot.model.nq, dtype=bool)
    arm[fingers] = False
    vmax = np.maximum(robot.velocity_limits, 1e-3)
    handles = _held_handles(path)
    lo, hi = robot.spec.finger_range
    for k, w in enumerate(path.waypoints):
        if w.held and handles[k]:
            width = grasp_width(scene.object_types[w.held], handles[k])
            q[k, fingers] = float(np.clip(width / 2.0, lo, hi))
    times = np.zeros(len(q))
    for k in range(1, len(q)):
        if path.waypoints[k].state != path.waypoints[k - 1].state:
            dt = FINGER_MOTION_S
        else:
            dt = max(MIN_SEGMENT_S, float(np.max(np.abs(q[k, arm] - q[k - 1, arm]) / vmax[arm])))
        times[k] = times[k - 1] + dt
    poses = np.array([w.objects for w in path.waypoints], dtype=float).reshape(len(q), len(path.object_ids), 7)
    return Timeline(times, q, poses)


def _check_waypoints(path: ManipulationPath, nq: int, robot: str) -> None:
    """A clear error naming the first malformed waypoint (a hand-edited or truncated file)."""
    k_objects = len(path.object_ids)
    for k, w in enumerate(path.waypoints):
        q, objects = w.q, w.objects
        if q.shape != (nq,) or not np.all(np.isfinite(q)):
            raise ValueError(f"path: waypoint {k} needs {nq} finite joint values for robot {robot}, "
                             f"got {q.size}")
        if objects.shape != (k_objects, 7) or not np.all(np.isfinite(objects)):
            raise ValueError(f"path: waypoint {k} needs a pose (x y z qx qy qz qw) for each of the "
                             f"{k_objects} objects {', '.join(path.object_ids)}")


def _held_handles(path: ManipulationPath) -> list[str]:
    """Handle name held at each waypoint ('' when nothing is held), from the path's steps."""
    out = [""] * len(path.waypoints)
    for s in path.steps:
        if s.action in ("grasp", "transfer", "release") and s.handle:
            for k in range(max(0, s.first), min(len(out), s.last + 1)):
                if path.waypoints[k].held == s.object_id:
                    out[k] = s.handle
    return out


# ------------------------------------------------------------------------------------ commands
def _import_meshcat() -> None:
    """Import meshcat once without its import-time DeprecationWarning (its zmq server module, unused
    here, imports a pyzmq API deprecated since pyzmq 17)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat  # noqa: F401


def _node(path: str):
    """meshcat's Path of a scene-tree node given as "a/b/c"."""
    from meshcat.path import Path as MeshcatPath

    return MeshcatPath(tuple(path.strip("/").split("/")))


class _Commands:
    """meshcat scene commands, msgpack-encoded in the order the page replays them."""

    def __init__(self) -> None:
        _import_meshcat()
        import meshcat.geometry as g

        self.g = g
        self.packed: list[bytes] = []
        self.faces = 0

    def send(self, command) -> None:
        import umsgpack

        # Single-precision floats: keyframes are most of the page, and float32 is what WebGL draws.
        self.packed.append(umsgpack.packb(command.lower(), force_float_precision="single"))

    def mesh(self, path: str, mesh: TriangleMesh, color: int, opacity: float = 1.0) -> None:
        from meshcat.commands import SetObject

        geometry = self.g.TriangularMeshGeometry(mesh.vertices, mesh.faces)
        # Flat shading for the few-faced hulls (boxes keep sharp edges), smooth for robot meshes.
        material = self.g.MeshLambertMaterial(color=color, opacity=opacity, flatShading=mesh.num_faces < 200)
        self.send(SetObject(geometry, material, _node(path)))
        self.faces += mesh.num_faces

    def line(self, path: str, points: np.ndarray, color: int) -> None:
        from meshcat.commands import SetObject

        geometry = self.g.PointsGeometry(np.asarray(points, dtype=np.float32).T)
        self.send(SetObject(self.g.Line(geometry, self.g.LineBasicMaterial(color=color, linewidth=2)),
                            path=_node(path)))

    def transform(self, path: str, pose: pin.SE3) -> None:
        from meshcat.commands import SetTransform

        self.send(SetTransform(pose.homogeneous, _node(path)))

    def property(self, path: str, key: str, value) -> None:
        from meshcat.commands import SetProperty

        self.send(SetProperty(key, value, _node(path)))


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "_-." else "_" for c in name)


def _robot_tracks(scene, timeline: Timeline) -> tuple[list, dict[str, np.ndarray]]:
    """Visual geometries of the robot and their (n, 4, 4) world poses along the timeline."""
    model, visuals = robot_visuals(scene.robot.spec.name)
    data = model.createData()
    base = scene.robot.base_pose
    tracks = {v.name: np.empty((len(timeline.q), 4, 4)) for v in visuals}
    for k, q in enumerate(timeline.q):
        pin.forwardKinematics(model, data, q)
        for v in visuals:
            tracks[v.name][k] = (base * data.oMi[v.parent_joint] * v.placement).homogeneous
    return list(visuals), tracks


def _object_tracks(path: ManipulationPath, timeline: Timeline) -> dict[str, np.ndarray]:
    return {oid: np.array([se3_from_xyzquat(v, f"waypoint object {oid}").homogeneous
                           for v in timeline.object_poses[:, i]])
            for i, oid in enumerate(path.object_ids)}


def keyframe_indices(times: np.ndarray, positions: np.ndarray, quaternions: np.ndarray) -> list[int]:
    """The waypoints a node's clip needs: a keyframe is dropped when interpolating its neighbours (as
    the viewer does: positions linearly, rotations by slerp on the shorter arc, in time) puts the node within
    KEYFRAME_POSITION_TOL and KEYFRAME_ANGLE_TOL of it. Greedy: each kept keyframe reaches as far
    as it can, at most MAX_KEYFRAME_GAP waypoints."""
    n = len(times)
    keep, a, k = [0], 0, 2
    while k < n:
        j = np.arange(a + 1, k)
        s = (times[j] - times[a]) / max(times[k] - times[a], 1e-12)
        position_error = np.linalg.norm(positions[a] + s[:, None] * (positions[k] - positions[a]) - positions[j],
                                        axis=1)
        dots = np.abs(np.einsum("ij,ij->i", slerp_xyzw(quaternions[a], quaternions[k], s), quaternions[j]))
        angle_error = 2 * np.arccos(np.clip(dots, 0.0, 1.0))
        if (position_error.max() > KEYFRAME_POSITION_TOL or angle_error.max() > KEYFRAME_ANGLE_TOL
                or k - a > MAX_KEYFRAME_GAP):
            keep.append(k - 1)
            a, k = k - 1, k + 1
        else:
            k += 1
    if n > 1:
        keep.append(n - 1)
    return keep


def _animation(tracks: dict[str, np.ndarray], times: np.ndarray):
    """One meshcat clip per node, with the keyframes `keyframe_indices` keeps."""
    from meshcat.animation import Animation, AnimationClip
    from scipy.spatial.transform import Rotation

    animation = Animation(default_framerate=1)   # keyframe "frames" are seconds
    keyframes = 0
    for node, poses in tracks.items():
        positions = poses[:, :3, 3]
        quaternions = Rotation.from_matrix(poses[:, :3, :3]).as_quat()   # x y z w, three.js order
        clip = AnimationClip(fps=1)
        for k in keyframe_indices(times, positions, quaternions):
            t = round(float(times[k]), 4)
            clip.set_property(t, "position", "vector3", [float(x) for x in positions[k]])
            clip.set_property(t, "quaternion", "quaternion", [float(x) for x in quaternions[k]])
            keyframes += 1
        animation.clips[_node(node)] = clip
    return animation, keyframes


def _demonstration(commands: _Commands, demo, scene) -> None:
    """Each object's demonstrated trajectory as a line, its poses at grasp and release as ghosts."""
    params = SegmentationParams()
    for i, oid in enumerate(demo.object_ids):
        poses = demo.poses[i]
        valid = np.all(np.isfinite(poses), axis=1)
        points = poses[valid, :3]
        if len(points) >= 2:
            step = max(1, len(points) // TRAIL_POINTS)
            commands.line(f"plan/demonstration/{_safe(oid)}/trajectory", points[::step],
                          DEMO_COLORS[i % len(DEMO_COLORS)])
        if oid not in scene.object_types:
            continue
        flags = debounce(demo.grasped[i], params.min_contact_frames, params.min_release_frames)[0] & valid
        edges = np.flatnonzero(np.diff(np.r_[0, flags.astype(np.int8), 0]))
        for n, (a, b) in enumerate(zip(edges[::2], edges[1::2] - 1)):
            for action, frame in (("grasp", a), ("release", b)):
                node = f"plan/demonstration/{_safe(oid)}/{action}_{n}"
                for shape in scene.object_types[oid].shapes:
                    commands.mesh(f"{node}/{_safe(shape.name)}", shape_mesh(shape), COLORS[action], opacity=0.35)
                commands.transform(node, se3_from_xyzquat(poses[frame], f"demonstration {oid}"))


# meshcat's camera: 75 degrees of vertical field of view; the page is wider than tall, so the
# vertical one bounds what fits.
CAMERA_FOV_DEG = 75.0
# Link origins stand for the robot's meshes: the sphere around them grows by a link's reach.
LINK_MARGIN_M = 0.12


def _camera(commands: _Commands, scene, framed: np.ndarray) -> dict[str, list[float]]:
    """Orbit target at the centre of everything the plan shows (furniture, robot links and objects
    over the whole motion, the gripper path), from the robot's side, far enough that the sphere
    around it all fits the view (the page cut the arm off at the top); a light background, no axes.
    Returns the target and the eye in the world frame, which the page's script gives the camera:
    meshcat's orbit controls look at the world origin whatever the camera's parent frames."""
    lo, hi = framed.min(axis=0), framed.max(axis=0)
    centre = (lo + hi) / 2
    radius = float(np.linalg.norm(framed - centre, axis=1).max()) + LINK_MARGIN_M
    away = centre - scene.robot.base_pose.translation
    away[2] = 0.0
    away = away / (np.linalg.norm(away) or 1.0)
    side = np.array([-away[1], away[0], 0.0])
    # From the robot's side and a little behind, about 34 degrees above the horizon.
    direction = 0.75 * side - 0.35 * away + np.array([0.0, 0.0, 0.55])
    distance = radius / np.sin(np.radians(CAMERA_FOV_DEG / 2))
    eye = distance * direction / np.linalg.norm(direction)
    commands.property("Background", "top_color", [1.0, 1.0, 1.0])
    commands.property("Background", "bottom_color", [0.78, 0.82, 0.88])
    commands.property("Axes", "visible", False)
    return {"target": [float(v) for v in centre], "eye": [float(v) for v in centre + eye]}


def load_path_scene(path: ManipulationPath, task_path: str | None = None):
    """The Scene a saved path was planned in (its task, robot and stored base pose)."""
    task = load_task(task_path or path.task)
    scene = Scene(task, path.robot, int(path.robot_pose_id))
    missing = [o for o in path.object_ids if o not in scene.object_types]
    if missing:
        raise ValueError(f"path objects {', '.join(missing)} are not in task {task.name}")
    return scene


def render_page(path: ManipulationPath, scene, demonstration=None, title: str | None = None) -> tuple[str, dict]:
    _import_meshcat()
    from meshcat.commands import SetAnimation

    timeline = path_timeline(path, scene)
    commands = _Commands()
    framed = []     # what the camera must keep in view
    for piece in scene.furniture:
        category = "robot_base_box" if piece.name == "robot_base_box" else "furniture"
        for shape in piece.shapes:
            if shape.name not in piece.robot_ignored:
                mesh = shape_mesh(shape)
                framed.append(mesh.vertices)
                commands.mesh(f"plan/scene/{_safe(piece.name)}/{_safe(shape.name)}", mesh,
                              COLORS[category], opacity=0.85 if category == "furniture" else 1.0)
    tracks: dict[str, np.ndarray] = {}
    visuals, robot = _robot_tracks(scene, timeline)
    for v in visuals:
        r, g, b, _ = v.color
        color = (int(r * 255) << 16) | (int(g * 255) << 8) | int(b * 255)
        node = f"plan/robot/{_safe(v.name)}"
        commands.mesh(node, v.mesh, color)
        tracks[node] = robot[v.name]
    for oid, poses in _object_tracks(path, timeline).items():
        node = f"plan/objects/{_safe(oid)}"
        for shape in scene.object_types[oid].shapes:
            commands.mesh(f"{node}/{_safe(shape.name)}", shape_mesh(shape), COLORS["object"])
        tracks[node] = poses
    gripper = np.array([scene.gripper_pose(q).translation for q in timeline.q])
    if len(gripper) >= 2:
        commands.line("plan/gripper_path", gripper, COLORS["gripper_path"])
    if demonstration is not None:
        _demonstration(commands, demonstration, scene)
    framed += [track[:, :3, 3] for track in tracks.values()] + [gripper]
    camera = _camera(commands, scene, np.vstack(framed))
    animation, keyframes = _animation(tracks, timeline.times)
    commands.send(SetAnimation(animation, play=False, repetitions=1))
    summary = {"duration": timeline.duration, "waypoints": len(timeline.times), "mesh_faces": commands.faces,
               "keyframes": keyframes}
    steps = [{"action": s.action, "object_id": s.object_id,
              "start": float(timeline.times[min(s.first, len(timeline.times) - 1)]),
              "end": float(timeline.times[min(s.last, len(timeline.times) - 1)])} for s in path.steps]
    heading = title or f"{path.task}: {path.robot} pose {path.robot_pose_id}"
    return _html(heading, commands.packed, timeline.duration, steps, camera), summary


def write_plan_page(path: ManipulationPath | str | Path, out: str | Path, demonstration=None,
                    title: str | None = None, task_path: str | None = None) -> PageInfo:
    """Write the page of a path (a ManipulationPath or its JSON file); `demonstration` is a
    Demonstration whose object trajectories and grasp/release poses are drawn too."""
    if not isinstance(path, ManipulationPath):
        path = ManipulationPath.load(path)
    if not path.waypoints:
        raise ValueError("path has no waypoints")
    scene = load_path_scene(path, task_path)
    text, summary = render_page(path, scene, demonstration, title)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out)   # a reader never sees half a page
    return PageInfo(out, out.stat().st_size, summary["duration"], summary["waypoints"], summary["mesh_faces"],
                    summary["keyframes"])


# ----------------------------------------------------------------------------------------- HTML
def _viewer_js() -> str:
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<link rel="icon" href="data:,">
<style>
  html, body {{ margin: 0; height: 100%; overflow: hidden; font: 14px sans-serif; }}
  #meshcat-pane {{ position: absolute; top: 0; left: 0; right: 0; bottom: 48px; }}
  #bar {{ position: absolute; left: 0; right: 0; bottom: 0; height: 48px; display: flex; gap: 12px;
          align-items: center; padding: 0 12px; background: #222; color: #eee; box-sizing: border-box; }}
  #bar button {{ width: 72px; height: 30px; }}
  #time {{ flex: 1; }}
  #clock {{ width: 150px; font-variant-numeric: tabular-nums; }}
  #step {{ width: 260px; overflow: hidden; white-space: nowrap; }}
  #title {{ position: absolute; top: 8px; left: 12px; color: #222; background: rgba(255,255,255,.7);
            padding: 2px 6px; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="title">{title}</div>
<div id="bar">
  <button id="play" type="button">Play</button>
  <input id="time" type="range" min="0" max="{duration}" step="0.01" value="0" aria-label="time">
  <span id="clock"></span>
  <span id="step"></span>
</div>
<script>
{viewer_js}
</script>
<script>
(function () {{
  "use strict";
  var COMMANDS = {commands};
  var STEPS = {steps};
  var DURATION = {duration};
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  COMMANDS.forEach(function (b64) {{
    var raw = atob(b64), bytes = new Uint8Array(raw.length);
    for (var i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
    viewer.handle_command_bytearray(bytes);
  }});
  viewer.gui.close();
  // The camera orbits the middle of the plan. Its parent frames (the z-up scene, then meshcat's
  // "rotated" frame) cancel out, so its own coordinates are three.js's y-up world: (x, y, z) -> (x, z, -y).
  // The orbit controls' target is in those coordinates too (meshcat leaves it at the origin).
  (function (camera) {{
    function yUp(p) {{ return [p[0], p[2], -p[1]]; }}
    var eye = yUp(camera.eye), target = yUp(camera.target);
    viewer.camera.position.set(eye[0], eye[1], eye[2]);
    viewer.controls.target.set(target[0], target[1], target[2]);
    viewer.controls.update();
    viewer.set_dirty();
  }})({camera});
  var animator = viewer.animator;
  // The bar drives the clips' time itself: every action is active (so a seek shows its pose) but
  // the animator's own clock never runs.
  animator.actions.forEach(function (a) {{
    a.setLoop(MeshCat.THREE.LoopOnce, 1); a.clampWhenFinished = true; a.play();
  }});
  var playButton = document.getElementById("play"), slider = document.getElementById("time");
  var clock = document.getElementById("clock"), stepLabel = document.getElementById("step");
  var state = {{ time: 0, playing: false, last: null }};

  function show(t) {{
    t = Math.max(0, Math.min(DURATION, t));
    state.time = t;
    animator.seek(t);
    slider.value = t;
    clock.textContent = t.toFixed(2) + " / " + DURATION.toFixed(2) + " s";
    var step = STEPS.filter(function (s) {{ return s.start <= t && t <= s.end; }}).pop();
    stepLabel.textContent = step ? step.action + (step.object_id ? " " + step.object_id : "") : "";
  }}
  function pause() {{ state.playing = false; playButton.textContent = "Play"; }}
  function play() {{
    if (state.time >= DURATION) show(0);
    state.playing = true; state.last = null; playButton.textContent = "Pause";
    requestAnimationFrame(tick);
  }}
  function tick(now) {{
    if (!state.playing) return;
    if (state.last !== null) show(state.time + (now - state.last) / 1000);
    state.last = now;
    if (state.time >= DURATION) {{ pause(); return; }}
    requestAnimationFrame(tick);
  }}
  function fromFragment() {{
    var m = /(?:^|[#&])t=([^&]*)/.exec(window.location.hash);
    if (!m) return false;
    var t = m[1] === "end" ? DURATION : parseFloat(m[1]);
    if (!isFinite(t)) return false;
    pause(); show(t);
    return true;
  }}
  playButton.addEventListener("click", function () {{ state.playing ? pause() : play(); }});
  slider.addEventListener("input", function () {{ pause(); show(parseFloat(slider.value)); }});
  window.addEventListener("hashchange", fromFragment);
  fromFragment() || show(0);
  // For scripts and tests: the state, and a promise that resolves once a frame has been drawn.
  window.planView = {{
    duration: DURATION, steps: STEPS, play: play, pause: pause, seek: show, viewer: viewer,
    // Show or hide a scene node, e.g. setVisible("plan/objects", false).
    setVisible: function (name, visible) {{
      viewer.scene_tree.find(name.split("/")).object.visible = visible; viewer.set_dirty();
    }},
    time: function () {{ return state.time; }},
    rendered: function () {{
      return new Promise(function (done) {{ requestAnimationFrame(function () {{ requestAnimationFrame(done); }}); }});
    }},
    // Pixel box [x0, y0, x1, y1] of a scene node (e.g. "plan/robot") on the canvas as drawn now.
    screenBox: function (name) {{
      var THREE = MeshCat.THREE, node = viewer.scene_tree.find(name.split("/")).object;
      node.updateWorldMatrix(true, true);
      var box = new THREE.Box3().setFromObject(node), canvas = viewer.renderer.domElement;
      var w = canvas.clientWidth, h = canvas.clientHeight, out = [Infinity, Infinity, -Infinity, -Infinity];
      [box.min.x, box.max.x].forEach(function (x) {{ [box.min.y, box.max.y].forEach(function (y) {{
        [box.min.z, box.max.z].forEach(function (z) {{
          var p = new THREE.Vector3(x, y, z).project(viewer.camera);
          var px = (p.x + 1) / 2 * w, py = (1 - p.y) / 2 * h;
          out = [Math.min(out[0], px), Math.min(out[1], py), Math.max(out[2], px), Math.max(out[3], py)];
        }}); }}); }});
      return out.map(function (v, i) {{ return Math.max(0, Math.min(i % 2 ? h : w, Math.round(v))); }});
    }}
  }};
  document.body.dataset.ready = "true";
}})();
</script>
</body>
</html>
"""


def _html(title: str, packed: list[bytes], duration: float, steps: list[dict], camera: dict) -> str:
    commands = json.dumps([base64.b64encode(p).decode("ascii") for p in packed], separators=(",", ":"))
    return _PAGE.format(title=html.escape(title), duration=f"{duration:.4f}", viewer_js=_viewer_js(),
                        commands=commands, steps=json.dumps(steps, separators=(",", ":")),
                        camera=json.dumps(camera, separators=(",", ":")))


def write_job_page(path: ManipulationPath | None, directory: str | Path, name: str) -> tuple[Path | None, str]:
    """For the planner node: write `directory/name.html`; never raises (a page must not fail a job).
    Returns (the file, "") or (None, why not)."""
    if path is None:
        return None, "the outcome has no path"
    try:
        info = write_plan_page(path, Path(directory) / f"{name}.html")
    except Exception as exc:  # noqa: BLE001 -- any failure is reported, never raised into the node
        return None, f"{type(exc).__name__}: {exc}"
    return info.out, ""
