"""Robot models: q layout, forward kinematics against the benchmark, self-collision, base pose."""

from __future__ import annotations

import itertools
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.scene.robot_models import MODELS_DIR
from demo_planner_ros.scene.robot_models.generate import generated_files
from demo_planner_ros.scene.robots import (
    HAND_LINKS,
    ROBOT_NAMES,
    UnknownRobotError,
    _template,
    load_robot,
    robot_spec,
)

# Facts sheet section 6: nq, base -> gripper at the initial q (kmr: in the world), and the number
# of collision geometries / checked self pairs of the benchmark's own models.
NQ = {"panda": 9, "ur5": 8, "iiwa": 9, "kmr_iiwa": 12}
FK = {"panda": (0.3069, 0.0, 0.4703), "ur5": (0.0715, 0.1091, 0.4597),
      "iiwa": (0.1736, -0.0012, 0.7329), "kmr_iiwa": (0.0076, 2.0485, 1.4339)}
GEOMS_PAIRS = {"panda": (11, 44), "ur5": (10, 31), "iiwa": (11, 44), "kmr_iiwa": (12, 54)}


def colliding_links(robot, q) -> set[tuple[str, str]]:
    model, geom = robot.model, robot.collision_model
    gdata = pin.GeometryData(geom)
    pin.computeCollisions(model, model.createData(), geom, gdata, q, False)
    link = lambda i: model.frames[geom.geometryObjects[i].parentFrame].name
    return {(link(p.first), link(p.second)) for k, p in enumerate(geom.collisionPairs)
            if gdata.collisionResults[k].isCollision()}


def random_pose(rng) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-2, 2, 3))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_q_layout_and_sizes_match_the_facts(name):
    robot = load_robot(name)
    spec = robot.spec
    assert robot.model.nq == robot.model.nv == NQ[name] == len(spec.start_q)
    assert tuple(robot.model.names[1:]) == spec.joint_names
    assert np.all(np.isfinite(robot.lower)) and np.all(np.isfinite(robot.upper))
    assert np.all(robot.lower <= spec.start_q) and np.all(spec.start_q <= robot.upper)
    assert (robot.collision_model.ngeoms, len(robot.collision_model.collisionPairs)) == GEOMS_PAIRS[name]
    assert spec.acceleration_limits.shape == (NQ[name],) and np.all(spec.acceleration_limits > 0)
    assert np.all(robot.velocity_limits > 0)
    fingers = [spec.joint_names.index(j) for j in spec.finger_joint_names]
    assert list(robot.finger_q_indices) == fingers == [NQ[name] - 2, NQ[name] - 1]
    assert sorted([*robot.arm_q_indices, *robot.finger_q_indices]) == list(range(NQ[name]))
    np.testing.assert_allclose(robot.lower[fingers], 0.0)
    np.testing.assert_allclose(robot.upper[fingers], 0.04)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_gripper_at_start_matches_benchmark_fk(name):
    robot = load_robot(name)
    pose = robot.gripper_pose(robot.spec.start_q)
    assert np.linalg.norm(pose.translation - np.array(FK[name])) < 0.002
    # Gripper x = hand z (approach), gripper z = hand y (finger axis).
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.spec.start_q)
    hand = data.oMf[model.getFrameId("panda_hand")].rotation
    np.testing.assert_allclose(pose.rotation[:, 0], hand[:, 2], atol=1e-12)
    np.testing.assert_allclose(pose.rotation[:, 2], hand[:, 1], atol=1e-12)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_start_configuration_is_free_of_self_collision(name):
    robot = load_robot(name)
    q_open = robot.start_configuration(fingers_open=True)
    assert np.allclose(q_open[list(robot.finger_q_indices)], 0.04)
    assert np.allclose(robot.start_configuration(fingers_open=False)[list(robot.finger_q_indices)], 0.0)
    assert colliding_links(robot, q_open) == set()
    assert colliding_links(robot, robot.start_configuration(fingers_open=False)) == set()


@pytest.mark.parametrize("name, arm_q, expected_pair", [
    ("panda", [0, 0, 0, -3.0, 0, 0.0, 0], ("panda_link1", "panda_hand")),          # elbow folded
    ("iiwa", [0, 1.57, 0, -2.0, 0, 1.57, 0], ("iiwa_link_0", "panda_hand")),       # hand on the base
    ("ur5", [0, -1.57, 2.8, 0, 0, 0], ("upper_arm_link", "panda_hand")),
    ("kmr_iiwa", [0.2, 2.2, -np.pi, 0, 2.09, 0, 0, 0, 0, 0], ("kmr_link", "panda_hand")),
])
def test_folded_configuration_is_in_self_collision(name, arm_q, expected_pair):
    robot = load_robot(name)
    q = robot.start_configuration()
    q[robot.arm_q_indices] = arm_q
    assert expected_pair in colliding_links(robot, q)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_base_pose_moves_gripper_and_geometries_by_exactly_that_transform(name):
    rng = np.random.default_rng(7)
    base = random_pose(rng)
    at_origin, moved = load_robot(name), load_robot(name, base)
    assert moved.base_pose.isApprox(base)
    for _ in range(5):
        q = at_origin.random_configuration(rng)
        assert (base * at_origin.gripper_pose(q)).isApprox(moved.gripper_pose(q), 1e-12)
        placements = []
        for robot in (at_origin, moved):
            data, gdata = robot.model.createData(), pin.GeometryData(robot.collision_model)
            pin.updateGeometryPlacements(robot.model, data, robot.collision_model, gdata, q)
            placements.append([m.copy() for m in gdata.oMg])
        for a, b in zip(*placements):     # every geometry, base link included
            assert (base * a).isApprox(b, 1e-12)
    # The cached template is untouched by a load elsewhere.
    assert load_robot(name).gripper_pose(at_origin.spec.start_q).isApprox(
        at_origin.gripper_pose(at_origin.spec.start_q), 1e-14)


@pytest.mark.parametrize("name", ROBOT_NAMES)
@pytest.mark.parametrize("exact_meshes", [False, True])
def test_self_collision_pairs_are_the_srdfs_complement_in_order(name, exact_meshes):
    """pin.removeCollisionPairs keeps what the hand-written loop kept: every pair of geometries on
    different joints, in index order, but the SRDF's disable_collisions link pairs."""
    template = _template(name, exact_meshes)
    model, geom = template.model, template.collision_model
    root = ET.parse(MODELS_DIR / f"{name}.srdf").getroot()
    disabled = {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}
    assert disabled
    objs = geom.geometryObjects
    link = lambda i: model.frames[objs[i].parentFrame].name
    expected = [(i, j) for i, j in itertools.combinations(range(len(objs)), 2)
                if objs[i].parentJoint != objs[j].parentJoint and frozenset((link(i), link(j))) not in disabled]
    assert [(p.first, p.second) for p in geom.collisionPairs] == expected
    assert len(expected) == GEOMS_PAIRS[name][1]


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_hand_and_base_geometry_ids(name):
    robot = load_robot(name)
    geoms = robot.collision_model.geometryObjects
    links = {robot.model.frames[geoms[i].parentFrame].name for i in robot.hand_geometry_ids}
    assert links == set(HAND_LINKS) and len(robot.hand_geometry_ids) == 3
    if robot.spec.mobile:
        assert robot.base_geometry_ids == ()
    else:
        assert len(robot.base_geometry_ids) == 1
        assert geoms[robot.base_geometry_ids[0]].parentJoint == 0


def test_fingers_are_independent_entries_along_hand_y():
    robot = load_robot("panda")
    q = robot.start_configuration(fingers_open=False)
    q[robot.finger_q_indices[0]] = 0.03            # left finger only
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, q)
    hand = data.oMf[model.getFrameId("panda_hand")]
    left = hand.actInv(data.oMf[model.getFrameId("panda_leftfinger")]).translation
    right = hand.actInv(data.oMf[model.getFrameId("panda_rightfinger")]).translation
    np.testing.assert_allclose(left, [0, 0.03, 0.0584], atol=1e-12)
    np.testing.assert_allclose(right, [0, 0.0, 0.0584], atol=1e-12)


def test_random_configuration_is_within_limits_with_fingers_open():
    robot = load_robot("kmr_iiwa")
    rng = np.random.default_rng(3)
    qs = np.array([robot.random_configuration(rng) for _ in range(200)])
    assert np.all(qs >= robot.lower) and np.all(qs <= robot.upper)
    np.testing.assert_allclose(qs[:, list(robot.finger_q_indices)], 0.04)
    assert np.ptp(qs[:, 0]) > 4.0        # the base x really spans its +-3 m


def test_kmr_platform_surface_sits_just_under_the_platform_top():
    robot = load_robot("kmr_iiwa")
    spec = robot.spec
    assert spec.mobile and spec.footprint_size is None and spec.platform_link == "kmr_link"
    box = next(g for g in robot.collision_model.geometryObjects
               if robot.model.frames[g.parentFrame].name == "kmr_link")
    top = box.placement.translation[2] + box.geometry.halfSide[2]
    assert top == pytest.approx(0.701)
    (polygon,) = spec.platform_surface.polygons
    np.testing.assert_allclose(polygon[:, 2], 0.7)


def test_unknown_robot_lists_known_names_and_alias_works():
    with pytest.raises(ValueError) as err:
        robot_spec("pr2")
    assert isinstance(err.value, UnknownRobotError)
    for name in ROBOT_NAMES:
        assert name in str(err.value)
    with pytest.raises(ValueError):
        load_robot("kuka")
    assert robot_spec("kuka_iiwa") is robot_spec("iiwa")
    assert load_robot("kuka_iiwa").spec.name == "iiwa"


def test_convex_hulls_are_conservative_against_exact_ur5_meshes():
    hull, exact = load_robot("ur5"), load_robot("ur5", exact_meshes=True)
    rng = np.random.default_rng(11)
    n_exact = 0
    for _ in range(150):
        q = hull.random_configuration(rng)
        exact_hits = colliding_links(exact, q)
        n_exact += bool(exact_hits)
        assert exact_hits <= colliding_links(hull, q)
    assert n_exact > 10     # the sample did exercise collisions


def test_a_new_base_pose_reuses_the_parsed_model():
    # How long a load at a new base pose takes: `demo-planner bench-overhead` (its first table).
    at_origin = load_robot("panda")
    parsed = _template.cache_info().misses
    rng = np.random.default_rng(5)
    moved = [load_robot("panda", random_pose(rng)) for _ in range(10)]
    assert _template.cache_info().misses == parsed          # no URDF parsed again
    # Each robot moved a copy: the cached model, and so the next load at the origin, stayed where it was.
    q = at_origin.spec.start_q
    assert not moved[0].gripper_pose(q).isApprox(at_origin.gripper_pose(q))
    assert load_robot("panda").gripper_pose(q).isApprox(at_origin.gripper_pose(q))


def test_committed_model_files_match_the_generator():
    for file_name, text in generated_files().items():
        assert (MODELS_DIR / file_name).read_text() == text, f"{file_name} is stale: run generate.py"
