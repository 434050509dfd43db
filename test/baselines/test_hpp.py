"""The HPP baseline end to end: export, worker subprocess, path conversion, our validation, limits."""

from __future__ import annotations

import json
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.baselines.hpp import _run_worker, hpp_prefix, plan_with_hpp
from demo_planner_ros.baselines.hpp_export import export_scene, hull_triangles, prism_triangles
from demo_planner_ros.planning.api import PlannerConfig
from demo_planner_ros.planning.path import ManipulationPath
from demo_planner_ros.planning.problem import build_problem
from demo_planner_ros.planning.termination import CancelToken, Termination
from demo_planner_ros.planning.validation import validate_path
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task

TINY_TASK = """\
name: hpp_tiny
description: slide a cracker box 0.3 m along a table
default_robot: panda
furniture:
- id: table
  type: table
  pose: {xyz: [0.0, 0.0, 0.75], quat_xyzw: [0.0, 0.0, 0.0, 1.0]}
  params: {desk_size: [1.5, 1.1, 0.75], leg_display: true}
objects:
- id: box
  type: YCBV_02
  placements:
  - support: table
    pose: {xyz: [0.15, -0.15, 0.858], quat_xyzw: [0.0, 0.0, 0.0, 1.0]}
  - support: table
    pose: {xyz: [-0.15, -0.15, 0.858], quat_xyzw: [0.0, 0.0, 0.0, 1.0]}
robots:
  panda:
    base_poses:
    - xyz: [0.0, 0.35, 0.75]
      quat_xyzw: [0.0, 0.0, -0.707106781187, 0.707106781187]
"""


@pytest.fixture(scope="module")
def tiny_task(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("hpp") / "hpp_tiny.yaml"
    path.write_text(TINY_TASK)
    return path


def _problem(task: str | Path, pose: int = 0):
    return build_problem(Scene(load_task(task), "panda", pose), None)


def test_hpp_is_installed():
    prefix = hpp_prefix()
    assert prefix is not None and (prefix / "lib" / "libhpp-manipulation.so").exists()


def test_export_handles_contacts_and_object_hulls(tmp_path):
    scene = Scene(load_task("shelf_2"), "panda", 0)
    exported = export_scene(scene, tmp_path)
    spec = exported.spec
    assert [o["id"] for o in spec["objects"]] == scene.object_ids
    # Handles in attribute form, scalar-last quaternion equal to our handle placement.
    root = ET.parse(tmp_path / "object_cracker_box.srdf").getroot()
    handles = {h.get("name"): h for h in root.iter("handle")}
    assert set(handles) == {h.name for h in scene.handles("cracker_box")}
    ours = scene.object_types["cracker_box"].handle("handleZpx").placement
    pos = handles["handleZpx"].find("position")
    xyzquat = [float(v) for v in pos.get("xyz").split() + pos.get("xyzw").split()]
    err = pin.log6(ours.inverse() * pin.XYZQUATToSE3(np.array(xyzquat))).vector
    assert np.linalg.norm(err) < 1e-9
    # Contact: 6 quads of the box, "count idx..." per polygon.
    shape = [int(v) for v in root.find("contact/shape").text.split()]
    assert shape[0] == 4 and len(shape) == 6 * 5
    # Gripper at our gripper placement, clearance 0 by default (pre-grasp = handle clearance).
    gripper = ET.parse(tmp_path / "panda.srdf").getroot().find("gripper")
    assert gripper.get("name") == "gripper" and gripper.find("link").get("name") == "panda_hand"
    # The mustard bottle's prism: closed, outward normals (positive signed volume).
    tris = prism_triangles(0.05, 0.03, 0.19)
    volume = np.einsum("ij,ij->i", tris[:, 0], np.cross(tris[:, 1], tris[:, 2])).sum() / 6
    sides = 24
    exact = 0.5 * sides * 0.05 * 0.03 * np.sin(2 * np.pi / sides) * 0.19
    assert volume == pytest.approx(exact, rel=1e-9)
    # The mustard bottle: its shipped hull, triangle for triangle, as the STL the URDF names.
    stl = tmp_path / "object_mustard_bottle_base_link.stl"
    link = ET.parse(tmp_path / "object_mustard_bottle.urdf").getroot().find("link/collision/geometry/mesh")
    assert Path(link.get("filename")) == stl.resolve()
    written = np.array([[float(v) for v in line.split()[1:]] for line in stl.read_text().splitlines()
                        if line.strip().startswith("vertex")]).reshape(-1, 3, 3)
    hull = convex_model(scene.object_types["mustard_bottle"].shapes[0].model)
    np.testing.assert_allclose(written, hull.triangles, atol=1e-12)
    # Start / goal objects from the first / last stage.
    first = scene.object_pose(scene.stages[0]["mustard_bottle"])
    assert np.allclose(spec["start_objects"][1][:3], first.translation)


def test_exported_robot_collides_with_our_hulls_not_its_meshes(tmp_path):
    # The UR5's meshes are not convex; our checker uses their hulls, and so must HPP.
    scene = Scene(load_task("shelf_1"), "ur5", 0)
    exported = export_scene(scene, tmp_path)
    urdf = ET.parse(exported.spec["robot"]["urdf"]).getroot()
    hulls = {g.name: g.geometry for g in scene.robot.collision_model.geometryObjects}
    meshes = 0
    for link in urdf.iter("link"):
        for k, collision in enumerate(link.findall("collision")):
            mesh = collision.find("geometry/mesh")
            if mesh is None:
                continue
            meshes += 1
            name = f"{link.get('name')}_{k}"
            assert Path(mesh.get("filename")) == (tmp_path / f"hull_{name}.stl").resolve()
            points = np.asarray(hulls[name].points())
            tris = hull_triangles(hulls[name])
            # Closed and outward: the signed volume is positive and the centroid is inside every
            # facet plane; every hull point is a vertex.
            volume = np.einsum("ij,ij->i", tris[:, 0], np.cross(tris[:, 1], tris[:, 2])).sum() / 6
            assert volume > 0
            centre = points.mean(axis=0)
            normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
            assert np.all(np.einsum("ij,ij->i", normals, tris[:, 0] - centre) > 0)
            assert len(np.unique(tris.reshape(-1, 3).round(12), axis=0)) == len(points)
    assert meshes >= 7                          # six UR5 links and the Franka hand's


def test_a_description_robot_is_exported_from_its_own_urdf_and_pairs(tmp_path):
    """The xArm7 (config/robots/xarm7.yaml): HPP gets its URDF with our hand and our hulls, and the
    pairs our checker leaves out, the SRDF's and the hand's."""
    scene = Scene(load_task("shelf_1"), "xarm7", 0)
    exported = export_scene(scene, tmp_path)
    urdf = ET.parse(exported.spec["robot"]["urdf"]).getroot()
    links = {link.get("name") for link in urdf.iter("link")}
    assert {"link1", "link7", "link_eef", "panda_hand", "panda_leftfinger"} <= links
    meshes = [m.get("filename") for m in urdf.iter("mesh")]
    assert any(Path(f).name == "hull_link3_0.stl" for f in meshes)
    srdf = ET.parse(tmp_path / exported.spec["robot"]["srdf"]).getroot()
    pairs = {frozenset((p.get("link1"), p.get("link2"))) for p in srdf.iter("disable_collisions")}
    assert frozenset(("link7", "panda_hand")) in pairs and frozenset(("link1", "link3")) in pairs
    assert frozenset(("link2", "link5")) not in pairs
    assert exported.spec["robot"]["joint_names"][:7] == [f"joint{i}" for i in range(1, 8)]


def test_solves_tiny_task_and_passes_validation(tiny_task):
    problem = _problem(tiny_task)
    outcome = plan_with_hpp(problem, 2, Termination(max_time=30), PlannerConfig())
    assert outcome.success, outcome.message
    assert outcome.planner == "hpp" and "[hpp;" in outcome.message
    assert outcome.iterations > 0 and outcome.num_grasps >= 1 and outcome.path_length > 0
    path = outcome.path
    # Our own validator, independently of the adapter's check, from the saved JSON form.
    report = validate_path(ManipulationPath.from_json(path.to_json()), task=str(tiny_task))
    assert report.valid, report.problems[:3]
    q = path.configurations()
    assert np.max(np.abs(np.diff(q, axis=0))) <= 0.05 + 1e-9
    actions = [s.action for s in path.steps]
    assert actions[0] == "transit" and "grasp" in actions and "release" in actions and "transfer" in actions
    labels = {w.state for w in path.waypoints}
    assert any(label.step == 0 and label.object_id == "box" for label in labels)
    # Timed trajectory from the start configuration back to it, fingers closing at the grasp.
    traj = outcome.trajectory
    assert traj is not None and traj.duration > 0
    assert np.allclose(traj.points[0].positions, q[0]) and np.allclose(traj.points[-1].positions, q[-1])
    grasp_step = next(s for s in traj.steps if s.action == "grasp")
    assert traj.points[grasp_step.last].positions[7] < traj.points[grasp_step.first].positions[7]
    # Box ends 0.3 m from where it started.
    start, end = path.waypoints[0].objects[0, :3], path.waypoints[-1].objects[0, :3]
    assert np.linalg.norm(start - end) == pytest.approx(0.3, abs=2e-3)

    # Same seed, same run (HPP's sampler is seeded through rand()).
    again = plan_with_hpp(problem, 2, Termination(max_time=30), PlannerConfig())
    assert again.iterations == outcome.iterations
    assert again.path_length == pytest.approx(outcome.path_length, rel=1e-9)

    short = plan_with_hpp(problem, 2, Termination(max_time=30), PlannerConfig(), variant="hpp_shortcut")
    assert short.success, short.message
    assert short.planner == "hpp" and "[hpp_shortcut;" in short.message
    assert short.path_length <= outcome.path_length + 1e-9


def test_path_starts_and_ends_at_the_task_start_q_with_closed_fingers(tmp_path):
    # The benchmark's recordings start with the fingers closed (0); HPP keeps them open. The path
    # must still start and end at the task's start q, finger joints included, and pass validate.
    closed = [0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4, 0.0, 0.0]
    task = tmp_path / "hpp_tiny_closed.yaml"
    task.write_text(TINY_TASK.replace("name: hpp_tiny", "name: hpp_tiny_closed").replace(
        "  panda:\n", f"  panda:\n    start_q: {closed}\n"))
    problem = _problem(task)
    assert np.array_equal(problem.scene.start_configuration(), closed)
    outcome = plan_with_hpp(problem, 2, Termination(max_time=30), PlannerConfig())
    assert outcome.success, outcome.message
    q = outcome.path.configurations()
    fingers = list(problem.scene.robot.finger_q_indices)
    assert np.array_equal(q[0], closed) and np.array_equal(q[-1], closed)
    assert np.allclose(q[1:-1][:, fingers].max(axis=0), 0.04)      # open while it works
    # The added finger motions are transit steps at both ends; the steps still cover the path.
    steps = outcome.path.steps
    assert steps[0].action == "transit" and steps[0].first == 0
    assert steps[-1].action == "transit" and steps[-1].last == len(q) - 1
    assert all(a.last == b.first for a, b in zip(steps, steps[1:]))
    assert validate_path(ManipulationPath.from_json(outcome.path.to_json()), task=load_task(task)).valid
    assert outcome.trajectory is not None and outcome.trajectory.duration > 0


def test_time_limit_is_honoured():
    problem = _problem("tunnel")
    termination = Termination(max_time=2.5)
    started = time.perf_counter()
    outcome = plan_with_hpp(problem, 0, termination, PlannerConfig())
    elapsed = time.perf_counter() - started
    assert not outcome.success
    assert "time" in outcome.message
    assert elapsed < 2.5 + 10.0       # it stopped at its limit (the margin is for a loaded machine)


def test_cancel_stops_the_worker():
    problem = _problem("tunnel")
    token = CancelToken()
    timer = threading.Timer(0.8, token.cancel)
    timer.start()
    started = time.perf_counter()
    outcome = plan_with_hpp(problem, 0, Termination(max_time=60, cancel=token), PlannerConfig())
    elapsed = time.perf_counter() - started
    timer.cancel()
    assert not outcome.success and outcome.message.startswith("cancelled")
    assert elapsed < 0.8 + 10.0       # stopped by the cancel, long before its 60 s limit


def test_worker_failure_is_reported_not_raised(tmp_path):
    spec = {"task": "broken", "solver": {"seed": 0}, "robot": {"prefix": "panda", "urdf": "missing.urdf",
                                                              "srdf": "missing.srdf"}}
    spec_path = tmp_path / "problem.json"
    spec_path.write_text(json.dumps(spec))
    out = tmp_path / "out"
    out.mkdir()
    stop = _run_worker(spec_path, out, hpp_prefix(), Termination(max_time=20), time.perf_counter() + 20.0)
    assert stop is None
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "error" and result["message"]
