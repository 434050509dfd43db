"""Import of GuidedTAMPBenchmark recordings: pickles built here in the benchmark's format (facts
sections 2, 3), imported, written, read back and checked against the scene geometry."""

from __future__ import annotations

import math
import os
import pickle
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.demonstration.gtamp import (
    BENCHMARK_INITIAL_Q,
    GtampImportError,
    benchmark_start_q,
    import_gtamp,
    import_recording,
    load_pickle,
    read_recording,
    recording_from_dict,
)
from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.geometry import se3_from_xyz_quat
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.placement import snap_details
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, load_task

GAP = 0.0011            # subgoals rest 1.1 mm above their surface
CRACKER_HALF_Z = 0.107  # contact corners of YCBV_02
PANDA_POSES = [((0.134364284, 0.230576231, 0.872484451), 2.1324),
               ((0.119499559, 0.096325791, 0.894564159), 1.5410)]


# --------------------------------------------------------------------- pickles in their format
class _Legacy:
    """Stand-in for a numpy reconstructor under its numpy 1.x module name."""

    def __init__(self, module: str, name: str):
        self.module, self.name = module, name

    def __call__(self, *args):  # pickle wants a callable; never called
        raise NotImplementedError


_LEGACY = {"_frombuffer": _Legacy("numpy.core.numeric", "_frombuffer"),
           "_reconstruct": _Legacy("numpy.core.multiarray", "_reconstruct"),
           "scalar": _Legacy("numpy.core.multiarray", "scalar")}


class _LegacyPickler(pickle._Pickler):
    """Writes arrays the way numpy 1.x did (`numpy.core.*` globals), as in the benchmark's files."""

    dispatch = pickle._Pickler.dispatch.copy()

    def reducer_override(self, obj):
        if isinstance(obj, (np.ndarray, np.generic)) and not isinstance(obj, np.dtype):
            rv = obj.__reduce_ex__(self.proto)
            return (_LEGACY[rv[0].__name__], *rv[1:])
        return NotImplemented

    def _save_legacy(self, obj: _Legacy) -> None:
        self.save(obj.module)
        self.save(obj.name)
        self.write(pickle.STACK_GLOBAL)
        self.memoize(obj)

    dispatch[_Legacy] = _save_legacy


def dump(obj, path: Path, protocol: int, legacy: bool = True) -> Path:
    with open(path, "wb") as f:
        if legacy:
            _LegacyPickler(f, protocol=protocol).dump(obj)
        else:
            pickle.dump(obj, f, protocol=protocol)
    return path


def matrix(xyz, yaw: float = 0.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = pin.exp3(np.array([0.0, 0.0, yaw]))
    m[:3, 3] = xyz
    return m


def table_entry(z: float = 0.75, size=(1.5, 1.1, 0.75)) -> tuple[str, np.ndarray, dict]:
    return "table", matrix((0, 0, z)), {"desk_size": list(size), "leg_display": True}


def shelf_entry() -> tuple[str, np.ndarray, dict]:
    return "shelf", matrix((0, 0.85, 1.0), math.pi / 2), {"display_inside_shelf": False}


def frames_between(start: np.ndarray, goal: np.ndarray, contact: tuple[int, int], n_frames: int,
                   rng: np.random.Generator) -> np.ndarray:
    """Raw-demo-like frames: a few mm off the subgoals, float32 rotations, carried in between."""
    out = np.empty((n_frames, 4, 4))
    a, b = contact
    for f in range(n_frames):
        s = 0.0 if f < a else 1.0 if f > b else (f - a) / (b - a)
        m = matrix(start[:3, 3] * (1 - s) + goal[:3, 3] * s + rng.normal(0, 0.003, 3))
        m[:3, :3] = pin.exp3(pin.log3(start[:3, :3]) * (1 - s) + pin.log3(goal[:3, :3]) * s)
        out[f] = m.astype(np.float32).astype(float)
    return out


def recording(objects: list[tuple[str, list[np.ndarray]]], runs: list[tuple[int, int, int]], n_frames: int,
              furniture=None, seed: int = 0) -> dict:
    """A demo pickle dict: objects as (benchmark id, its subgoal matrices), runs as (object, first, last)."""
    rng = np.random.default_rng(seed)
    furniture = furniture or [table_entry(), shelf_entry()]
    n = len(objects)
    contacts = np.zeros((n, n_frames), dtype=bool)
    poses = np.empty((n, n_frames, 4, 4))
    for o, (_, subgoals) in enumerate(objects):
        poses[o] = frames_between(subgoals[0], subgoals[0], (0, 1), n_frames, rng)
    for j, (o, a, b) in enumerate(runs):
        contacts[o, a:b + 1] = True
        start, goal = objects[o][1][2 * j], objects[o][1][2 * j + 1]
        seg = frames_between(start, goal, (a, b), n_frames, rng)
        poses[o, a:] = seg[a:]
    return {
        "object_ids": [oid for oid, _ in objects],
        "objects_poses": poses,
        "subgoal_objects_poses": np.array([s for oid, s in objects if not oid.upper().startswith("TRAY")]),
        "contacts": contacts,
        "furniture_ids": [f[0] for f in furniture],
        "furniture_poses": np.array([f[1] for f in furniture]),
        "furniture_params": [f[2] for f in furniture],
        "object_poses": [],
    }


def shelf_recording() -> dict:
    s0 = matrix((0.2, -0.25, 0.75 + CRACKER_HALF_Z + GAP))
    s1 = matrix((0.15, 0.84, 1.0 + CRACKER_HALF_Z + GAP), math.pi / 2)
    return recording([("YCBV_02", [s0, s1])], [(0, 10, 29)], 40)


def panda_poses() -> dict[int, np.ndarray]:
    return {i: matrix(xyz, yaw) for i, (xyz, yaw) in enumerate(PANDA_POSES)}


@pytest.fixture
def shelf_files(tmp_path: Path) -> tuple[Path, Path]:
    return (dump(shelf_recording(), tmp_path / "shelf_0.pkl", 5),
            dump(panda_poses(), tmp_path / "shelf_0_panda_poses.pkl", 4))


# ---------------------------------------------------------------------------------- the tests
def test_shelf_recording_imports_as_a_task_and_bag(tmp_path: Path, shelf_files) -> None:
    demo_pkl, poses_pkl = shelf_files
    data = shelf_recording()
    result = import_gtamp(demo_pkl, {"panda": poses_pkl}, "shelf_test", tmp_path / "out")

    assert result.yaml_path == tmp_path / "out" / "shelf_test.yaml"
    raw = yaml.safe_load(result.yaml_path.read_text())
    assert raw["demonstration"] == "shelf_test.mcap"
    assert raw["furniture"][0]["params"] == {"desk_size": [1.5, 1.1, 0.75], "leg_display": True}
    assert raw["furniture"][1]["params"] == {"display_inside_shelf": False}

    task = load_task(result.yaml_path)
    assert task.demonstration == (tmp_path / "out" / "shelf_test.mcap").resolve()
    (obj,) = task.objects
    assert (obj.id, obj.type) == ("cracker_box", "YCBV_02")
    assert [p.support for p in obj.placements] == ["table", "shelf"]
    assert task.sequence == ["cracker_box"]
    for p, m in zip(obj.placements, data["subgoal_objects_poses"][0]):
        assert np.allclose(p.pose.homogeneous, m, atol=2e-9)
    assert [(p.subgoal, p.support) for p in result.placements] == [(0, "table"), (1, "shelf")]
    assert all(-1e-4 < p.min_height <= p.max_height < 2e-3 for p in result.placements)
    assert [p.min_height for p in result.placements] == pytest.approx([GAP, GAP], abs=1e-8)

    # Robots: base poses in id order, the benchmark's start q (fingers closed).
    assert len(task.robots["panda"]) == 2
    assert np.allclose(task.robots["panda"][1].homogeneous, panda_poses()[1], atol=1e-8)
    assert task.robot_start_q["panda"] == pytest.approx(list(BENCHMARK_INITIAL_Q["panda"]))

    # Start and goal (robot at its start q) collision-free at both poses.
    assert [c.valid for c in result.pose_checks] == [True, True]
    for pose_id in (0, 1):
        scene = Scene(task, "panda", pose_id)
        q0 = scene.start_configuration()
        assert np.allclose(q0, BENCHMARK_INITIAL_Q["panda"], atol=1e-12)
        assert scene.checker(0).is_valid(q0) and scene.checker(scene.num_stages - 1).is_valid(q0)

    # The bag holds the raw frames.
    bag = read_demonstration_bag(result.bag_path).demonstration
    assert bag.object_ids == ["cracker_box"]
    assert np.allclose(bag.times, np.arange(40) / 30.0, atol=1e-9)
    assert np.array_equal(bag.grasped, data["contacts"])
    for f in (0, 15, 39):
        back = se3_from_xyz_quat(bag.poses[0, f, :3], bag.poses[0, f, 3:]).homogeneous
        assert np.allclose(back, data["objects_poses"][0, f], atol=2e-6)


def test_robot_base_box_matches_the_benchmark_rule(tmp_path: Path, shelf_files) -> None:
    """Facts 4.4: box [f_x, f_y, z_r - s] centred at (x_r, y_r, z_r - H/2) + R (o_x, o_y, 0)."""
    result = import_gtamp(*shelf_files[:1], {"panda": shelf_files[1]}, "box", tmp_path, check=False)
    scene = Scene(result.task, "panda", 0)
    (box,) = [p for p in scene.furniture if p.kind == "box"]
    (xyz, yaw) = PANDA_POSES[0]
    height = xyz[2] - 0.75  # the base stands over the table top
    rot = pin.exp3(np.array([0, 0, yaw]))
    center = np.array([xyz[0], xyz[1], xyz[2] - height / 2]) + rot @ np.array([-0.05, 0.0, 0.0])
    assert box.shapes[0].size == pytest.approx((0.3, 0.2, height), abs=1e-9)
    assert np.allclose(box.shapes[0].placement.translation, center, atol=1e-9)
    assert np.allclose(box.shapes[0].placement.rotation, rot, atol=1e-6)


@pytest.mark.parametrize("protocol, legacy", [(4, True), (5, False), (4, False)])
def test_pickle_encodings(tmp_path: Path, protocol: int, legacy: bool) -> None:
    path = dump(shelf_recording(), tmp_path / "demo.pkl", protocol, legacy)
    if legacy:
        assert b"numpy.core.multiarray" in path.read_bytes()
    rec = read_recording(path)
    assert rec.objects_poses.shape == (1, 40, 4, 4) and rec.contacts.dtype == bool
    assert np.array_equal(rec.subgoal_poses, shelf_recording()["subgoal_objects_poses"])
    scalar = load_pickle(dump({"x": np.float64(0.16)}, tmp_path / "s.pkl", protocol, legacy))
    assert scalar["x"] == 0.16


def test_forbidden_global_is_refused_without_running_it(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.makedirs, (str(marker),))

    data = shelf_recording()
    data["object_poses"] = [Evil()]
    path = dump(data, tmp_path / "evil.pkl", 5, legacy=False)
    with pytest.raises(GtampImportError, match=r"refusing global (posix|os)\.makedirs"):
        read_recording(path)
    assert not marker.exists()


def test_unknown_object_and_furniture_ids_list_the_supported_ones() -> None:
    data = shelf_recording()
    data["object_ids"] = ["YCBV_07"]
    with pytest.raises(GtampImportError, match=r"'YCBV_07'.*supported object ids: YCBV_02, YCBV_03, YCBV_05, "
                                               r"YCBV_12, CUBOID_"):
        import_recording(recording_from_dict(data, "r.pkl"), {"panda": [pin.SE3.Identity()]}, "t")
    data = shelf_recording()
    data["furniture_ids"] = ["table", "chair"]
    with pytest.raises(GtampImportError, match=r"'chair'.*supported furniture ids: table, shelf, tunnel"):
        import_recording(recording_from_dict(data, "r.pkl"), {"panda": [pin.SE3.Identity()]}, "t")


def test_object_held_at_the_end_is_refused() -> None:
    data = shelf_recording()
    data["contacts"][0, 30:] = True
    with pytest.raises(GtampImportError, match=r"YCBV_02 \(row 0\) is still held at the last frame \(39\)"):
        import_recording(recording_from_dict(data, "r.pkl"), {"panda": [pin.SE3.Identity()]}, "t")


def test_subgoal_off_its_support_is_refused() -> None:
    data = shelf_recording()
    data["subgoal_objects_poses"][0, 1, 2, 3] += 0.004  # 5.1 mm above the shelf top
    # Out of the benchmark's band (-0.1 mm < d < 2 mm): refused, not moved back onto the shelf.
    with pytest.raises(GtampImportError, match=r"cracker_box at subgoal 1 rests on no support \(nearest: "
                                               r"face \d on shelf at 5\.10\.\.5\.10 mm"):
        import_recording(recording_from_dict(data, "r.pkl"), {"panda": [pin.SE3.Identity()]}, "t")


def _two_cuboids(moved_between_grasps: bool = False) -> dict:
    z = 0.75 + 0.05 + GAP
    a0, a1 = matrix((0.3, -0.3, z)), matrix((0.3, 0.2, z), 0.5)
    b0, b1 = matrix((-0.3, -0.3, z)), matrix((-0.3, 0.2, z))
    a_mid = matrix((0.3, -0.25, z)) if moved_between_grasps else a0
    # Grasp 0 moves the second row (b), grasp 1 the first (a): the order comes from the contacts.
    objects = [("CUBOID_0.05_0.05_0.1", [a0, a0, a_mid, a1]), ("cuboid_0.05_0.05_0.1", [b0, b1, b1, b1])]
    return recording(objects, [(1, 5, 15), (0, 20, 30)], 36, furniture=[table_entry()])


def test_duplicate_types_and_pick_order_from_contacts(tmp_path: Path) -> None:
    data = _two_cuboids()
    data["times"] = 2.0 + 0.05 * np.arange(36)
    rec = recording_from_dict(data, "two.pkl")
    poses = [pin.SE3(matrix((0.0, -0.75, 0.75 + 0.1), math.pi / 2))]
    result = import_recording(rec, {"kuka_iiwa": poses}, "two")
    task = result.task
    assert task.object_ids == ["cuboid_1", "cuboid_2"]
    assert [o.type for o in task.objects] == ["CUBOID_0.05_0.05_0.1"] * 2
    assert task.sequence == ["cuboid_2", "cuboid_1"]
    assert list(task.robots) == ["iiwa"]
    assert task.robot_start_q["iiwa"] == pytest.approx(list(BENCHMARK_INITIAL_Q["iiwa"]))
    stages = task.stages()
    assert np.allclose(stages[-1]["cuboid_1"].pose.homogeneous, _two_cuboids()["subgoal_objects_poses"][0, 3])
    assert result.demonstration.object_ids == ["cuboid_1", "cuboid_2"]
    assert np.array_equal(result.demonstration.times, data["times"])
    assert np.array_equal(result.demonstration.grasped, data["contacts"])


def test_resting_object_moved_without_grasp_is_reported() -> None:
    rec = recording_from_dict(_two_cuboids(moved_between_grasps=True), "two.pkl")
    with pytest.raises(GtampImportError, match=r"inconsistent subgoals.*cuboid_1 changes pose between "
                                               r"subgoals 1 and 2 \(50\.0 mm"):
        import_recording(rec, {"panda": [pin.SE3.Identity()]}, "two")


def _kmr_platform_pose() -> pin.SE3:
    from demo_planner_ros.scene.robots import load_robot

    robot = load_robot("kmr_iiwa")
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, np.array(BENCHMARK_INITIAL_Q["kmr_iiwa"]))
    return pin.updateFramePlacement(robot.model, data, robot.model.getFrameId("kmr_link")).copy()


def test_waiter_style_tray_row_and_platform_placements() -> None:
    """With nothing riding on it between grasps, the TRAY row is dropped; an object resting on the
    platform at the start becomes a robot_platform placement in the platform link frame. Between two
    grasps the placement comes from the demonstration's frames relative to the TRAY row: an object
    the frames do not show on it (nor on a support) is refused, naming the grasp."""
    local = pin.SE3(np.eye(3), np.array([-0.2, 0.0, 0.7 + CRACKER_HALF_Z + GAP]))
    s0 = (_kmr_platform_pose() * local).homogeneous
    s1 = matrix((0.3, -0.2, 0.75 + CRACKER_HALF_Z + GAP))
    tray = ("TRAY_0.3_0.3_0.3", [np.eye(4), np.eye(4)])
    data = recording([("YCBV_02", [s0, s1]), tray], [(0, 10, 29)], 40, furniture=[table_entry()])
    kmr = {"kmr_iiwa": [pin.SE3.Identity()]}
    result = import_recording(recording_from_dict(data, "waiter.pkl"), kmr, "w")
    (obj,) = result.task.objects
    assert [p.support for p in obj.placements] == [ROBOT_PLATFORM, "table"]
    assert np.allclose(obj.placements[0].pose.homogeneous, local.homogeneous, atol=1e-9)
    assert result.demonstration.object_ids == ["cracker_box"]
    scene = Scene(result.task, "kmr_iiwa", 0)
    assert scene.checker(0).is_valid(scene.start_configuration())

    # Table -> platform -> table, but the frames show the object far from the TRAY row.
    on_tray = (_kmr_platform_pose() * pin.SE3(pin.exp3(np.array([0, 0, 1.0])), np.array([1.5, 0.3, 0]))
               * local).homogeneous
    data = recording([("YCBV_02", [s1, on_tray, on_tray, s1]), tray], [(0, 5, 10), (0, 20, 30)], 40,
                     furniture=[table_entry()])
    with pytest.raises(GtampImportError, match=r"cracker_box after grasp 0 \(frames 11\.\.\): its subgoal is "
                                               r"not used.*neither on the platform \(TRAY row\) nor on a support"):
        import_recording(recording_from_dict(data, "waiter.pkl"), kmr, "w")


def test_start_q_matches_the_benchmark() -> None:
    for name in ("panda", "ur5", "kuka_iiwa", "kmr_iiwa"):
        q = benchmark_start_q(name)
        assert np.array_equal(np.asarray(robot_spec(name).start_q), q)


def test_cli_import_then_plan_inputs(tmp_path: Path, shelf_files, capsys) -> None:
    demo_pkl, poses_pkl = shelf_files
    out = tmp_path / "cli"
    assert cli_main(["import-gtamp", str(demo_pkl), "--robot-poses", f"panda={poses_pkl}",
                     "--name", "s0", "--out", str(out)]) == 0
    assert "cracker_box (YCBV_02): table -> shelf" in capsys.readouterr().out
    task = load_task(out / "s0.yaml")
    snapped = snap_details(object_type("YCBV_02"), task.objects[0].placements[1].pose,
                           Scene(task, "panda", 0).support_surfaces(), keep_placed=True)
    assert snapped.displacement == 0.0 and snapped.match.support == "shelf"
    # A bad file: one clear line, exit status 2.
    assert cli_main(["import-gtamp", str(tmp_path / "missing.pkl"), "--robot-poses", f"panda={poses_pkl}",
                     "--name", "x", "--out", str(out)]) == 2
    assert "missing.pkl: cannot read" in capsys.readouterr().err


def test_imported_recording_plans_between_its_exact_subgoals(tmp_path: Path, shelf_files) -> None:
    """The benchmark's checker wants the path to start and end at the subgoals (1 mm) with the robot
    at its initial q (1e-4): imported tasks plan between their own placements, not re-estimated ones."""
    from demo_planner_ros.planning.api import PlanRequest, plan
    from demo_planner_ros.planning.validation import validate_path

    demo_pkl, poses_pkl = shelf_files
    data = shelf_recording()
    result = import_gtamp(demo_pkl, {"panda": poses_pkl}, "shelf_test", tmp_path / "out")
    task = load_task(result.yaml_path)
    assert task.key_poses == "task"
    outcome = plan(PlanRequest(task, "panda", 0, planner="demo_guided", seed=1, max_planning_time=30))
    assert outcome.success, outcome.message
    first, last = outcome.path.waypoints[0], outcome.path.waypoints[-1]
    subgoals = data["subgoal_objects_poses"][0]
    for waypoint, subgoal in ((first, subgoals[0]), (last, subgoals[-1])):
        pose = se3_from_xyz_quat(waypoint.objects[0, :3], waypoint.objects[0, 3:]).homogeneous
        assert np.abs(pose[:3, 3] - subgoal[:3, 3]).max() <= 1e-3
        assert np.abs(pose[:3, :3] - subgoal[:3, :3]).max() <= 1e-3
    for waypoint in (first, last):
        assert np.linalg.norm(waypoint.q - BENCHMARK_INITIAL_Q["panda"]) <= 1e-4
    assert validate_path(outcome.path).valid
