"""The benchmark's robot kinds (panda, ur5, iiwa, kmr_iiwa), each carrying the Franka hand.

`robot_spec` gives the static facts of a kind; `load_robot` a Pinocchio model and collision model
at a base pose. URDF/SRDF files live in `robot_models/` (see `robot_models/generate.py` for where
every number comes from). q layout = the facts sheet order: arm joints (kmr: x, y, yaw first), then
the two finger joints, each an independent entry; every joint is 1-dof with finite limits, nq == nv.

Collision meshes are loaded as convex hulls: exact for the Panda arm and the Franka hand (their
collision meshes are convex), conservative for the UR5 (`exact_meshes=True` keeps its triangle
meshes, as the benchmark does, at about twice the cost).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.scene.robot_models import MODELS_DIR, example_robot_data_share
from demo_planner_ros.scene.types import ContactSurface

ROBOT_NAMES = ("panda", "ur5", "iiwa", "kmr_iiwa")
ROBOT_ALIASES = {"kuka_iiwa": "iiwa"}

FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
GRIPPER_FRAME = "gripper"
# Gripper frame in panda_hand (SRDF quaternion qw qx qy qz = 0.5 -0.5 -0.5 -0.5): x = hand z
# (approach), z = hand y (finger closing axis).
GRIPPER_ROTATION = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])

PI = np.pi


class UnknownRobotError(ValueError):
    """A robot name that is none of ROBOT_NAMES (nor an alias)."""


def _frozen(values) -> np.ndarray:
    a = np.array(values, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """Static facts of a robot kind (no model loaded)."""

    name: str
    mobile: bool
    arm_joint_names: tuple[str, ...]     # kmr_iiwa: the three base joints first
    start_q: np.ndarray                  # benchmark's initial q, fingers closed (0)
    gripper_placement: pin.SE3           # gripper frame in gripper_link
    acceleration_limits: np.ndarray      # per q entry (rad/s^2, m/s^2)
    footprint_size: tuple[float, float] | None = None     # box generated under a fixed base
    footprint_offset: tuple[float, float] | None = None
    platform_link: str | None = None                       # kmr: link carrying objects
    platform_surface: ContactSurface | None = None         # in platform_link frame
    finger_joint_names: tuple[str, str] = FINGER_JOINTS
    finger_open: float = 0.04
    finger_range: tuple[float, float] = (0.0, 0.04)
    gripper_link: str = "panda_hand"
    gripper_clearance: float = 0.08
    reach: float = 0.8                   # benchmark's reach_m (base placement heuristics)
    # q indices whose signs select an IK branch: the iiwa's shoulder, elbow and wrist (joints 2, 4,
    # 6), which its +-120 deg limits let take either sign; the Panda's limits keep joint 4 negative
    # and joint 6 almost always positive, so it has fewer branches to land on.
    branch_joints: tuple[int, ...] = ()

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the q entries, in q order."""
        return self.arm_joint_names + self.finger_joint_names

    @property
    def nq(self) -> int:
        return len(self.arm_joint_names) + len(self.finger_joint_names)


def _gripper(z: float) -> pin.SE3:
    return pin.SE3(GRIPPER_ROTATION.copy(), np.array([0.0, 0.0, z]))


# Finger acceleration: the Franka hand moves at <= 0.05 m/s per finger; 0.5 m/s^2 reaches it in 0.1 s.
_FINGER_ACC = (0.5, 0.5)
_IIWA_JOINTS = tuple(f"iiwa_joint_{i}" for i in range(1, 8))
_IIWA_START = (0.0, -PI / 4, 0.0, -PI / 2, 0.0, PI / 2, PI / 4)
# KUKA publishes no joint accelerations; 5 rad/s^2 brings the slowest axis (75 deg/s) to speed in 0.26 s.
_IIWA_ACC = (5.0,) * 7

_SPECS = {
    s.name: s
    for s in (
        RobotSpec(
            name="panda", mobile=False,
            arm_joint_names=tuple(f"panda_joint{i}" for i in range(1, 8)),
            start_q=_frozen([0, -PI / 4, 0, -3 * PI / 4, 0, PI / 2, PI / 4, 0, 0]),
            gripper_placement=_gripper(0.12),
            # Franka datasheet joint acceleration limits.
            acceleration_limits=_frozen([15, 7.5, 10, 12.5, 15, 20, 20, *_FINGER_ACC]),
            footprint_size=(0.3, 0.2), footprint_offset=(-0.05, 0.0),
        ),
        RobotSpec(
            name="ur5", mobile=False,
            arm_joint_names=("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                             "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"),
            start_q=_frozen([0, -3 * PI / 4, PI / 2, -PI / 4, -PI / 2, PI / 4, 0, 0]),
            gripper_placement=_gripper(0.125),
            # UR gives no per-joint maximum; pi rad/s^2 (URScript's default is 1.4).
            acceleration_limits=_frozen([PI] * 6 + list(_FINGER_ACC)),
            footprint_size=(0.2, 0.2), footprint_offset=(0.0, 0.0),
        ),
        RobotSpec(
            name="iiwa", mobile=False,
            arm_joint_names=_IIWA_JOINTS,
            start_q=_frozen([*_IIWA_START, 0, 0]),
            gripper_placement=_gripper(0.12),
            acceleration_limits=_frozen([*_IIWA_ACC, *_FINGER_ACC]),
            footprint_size=(0.2, 0.2), footprint_offset=(0.0, 0.05),
            branch_joints=(1, 3, 5),
        ),
        RobotSpec(
            name="kmr_iiwa", mobile=True,
            arm_joint_names=("world_to_help_0_joint", "help_0_to_help_1_joint",
                             "help_1_to_kmr_joint", *_IIWA_JOINTS),
            start_q=_frozen([0.2, 2.2, -PI, *_IIWA_START, 0, 0]),
            gripper_placement=_gripper(0.12),
            # The omniMove platform weighs ~0.4 t: gentle base accelerations.
            acceleration_limits=_frozen([0.5, 0.5, 0.5, *_IIWA_ACC, *_FINGER_ACC]),
            branch_joints=(4, 6, 8),
            platform_link="kmr_link",
            platform_surface=ContactSurface("kmr_surface", (_frozen(
                [[-0.48, -0.28, 0.7], [0.16, -0.28, 0.7], [0.16, 0.28, 0.7], [-0.48, 0.28, 0.7]]),)),
        ),
    )
}


def robot_spec(name: str) -> RobotSpec:
    """Spec of a robot kind; accepts the alias kuka_iiwa. UnknownRobotError (a ValueError) else."""
    spec = _SPECS.get(ROBOT_ALIASES.get(name, name))
    if spec is None:
        aliases = ", ".join(f"{a} = {n}" for a, n in ROBOT_ALIASES.items())
        raise UnknownRobotError(f"unknown robot {name!r}; known robots: {', '.join(ROBOT_NAMES)} "
                                f"(alias {aliases})")
    return spec


@dataclass
class Robot:
    """A loaded robot at a base pose.

    `model` holds the robot only. For a fixed robot the base pose is baked in (placements of the
    joints, frames and geometries attached to the universe); kmr_iiwa is loaded at identity by the
    benchmark and moves through its base joints. `gripper_pose` uses a private Data: one Robot per
    thread, or pass your own `data`.
    """

    spec: RobotSpec
    model: pin.Model
    collision_model: pin.GeometryModel
    base_pose: pin.SE3
    gripper_frame_id: int
    hand_geometry_ids: tuple[int, ...]   # panda_hand and both fingers: a held object may touch these
    base_geometry_ids: tuple[int, ...]   # fixed to the world (base link of a fixed robot)
    finger_q_indices: tuple[int, int]
    arm_q_indices: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limits: np.ndarray
    _data: pin.Data | None = field(default=None, init=False, repr=False)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.spec.joint_names

    @property
    def acceleration_limits(self) -> np.ndarray:
        return self.spec.acceleration_limits

    def start_configuration(self, fingers_open: bool = True) -> np.ndarray:
        q = np.array(self.spec.start_q, dtype=float)
        if fingers_open:
            self.open_fingers(q)
        return q

    def open_fingers(self, q: np.ndarray) -> None:
        """Set q's finger joints (in place) to open, as they are while planning."""
        q[list(self.finger_q_indices)] = self.spec.finger_open

    def keep_branch(self, q: np.ndarray, reference: np.ndarray) -> None:
        """Give q (in place) the reference's signs on the branch joints (`RobotSpec.branch_joints`),
        within the joint limits: a random configuration on the reference's IK branch."""
        joints = list(self.spec.branch_joints)
        q[joints] = np.clip(np.copysign(q[joints], reference[joints]), self.lower[joints], self.upper[joints])

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform within the joint limits, fingers open."""
        q = rng.uniform(self.lower, self.upper)
        self.open_fingers(q)
        return q

    def gripper_pose(self, q: np.ndarray, data: pin.Data | None = None) -> pin.SE3:
        """World pose of the gripper frame at q (a copy)."""
        if data is None:
            if self._data is None:
                self._data = self.model.createData()
            data = self._data
        pin.forwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, data, self.gripper_frame_id).copy()


@dataclass(frozen=True)
class _Template:
    """A robot parsed once, at identity base pose, collision pairs set."""

    model: pin.Model
    collision_model: pin.GeometryModel
    gripper_frame_id: int
    hand_geometry_ids: tuple[int, ...]
    base_geometry_ids: tuple[int, ...]
    finger_q_indices: tuple[int, int]
    arm_q_indices: tuple[int, ...]


def _fuse_capsules(geom: pin.GeometryModel) -> None:
    """Replace each cylinder + two end spheres of its radius (how a URDF spells a capsule) by one
    coal.Capsule: the same solid, a third of the collision pairs."""
    tol = 1e-9
    for cyl in list(geom.geometryObjects):
        if not isinstance(cyl.geometry, coal.Cylinder):
            continue
        r, h = cyl.geometry.radius, cyl.geometry.halfLength
        axis = cyl.placement.rotation[:, 2]
        ends = [cyl.placement.translation + s * h * axis for s in (1.0, -1.0)]
        caps = []
        for end in ends:
            caps += [g.name for g in geom.geometryObjects
                     if isinstance(g.geometry, coal.Sphere) and g.parentFrame == cyl.parentFrame
                     and abs(g.geometry.radius - r) < tol
                     and np.linalg.norm(g.placement.translation - end) < tol][:1]
        if len(caps) == 2:
            geom.geometryObjects[geom.getGeometryId(cyl.name)].geometry = coal.Capsule(r, 2 * h)
            for name in caps:
                geom.removeGeometryObject(name)


def _link_of(model: pin.Model, geom: pin.GeometryObject) -> str:
    return model.frames[geom.parentFrame].name


@functools.cache
def _template(name: str, exact_meshes: bool) -> _Template:
    spec = _SPECS[name]
    urdf = MODELS_DIR / f"{name}.urdf"
    model = pin.buildModelFromUrdf(str(urdf))
    names = tuple(model.names[1:])
    if names != spec.joint_names:
        raise RuntimeError(f"{urdf.name}: joints {names} differ from the expected q layout "
                           f"{spec.joint_names}")
    if model.nq != model.nv or model.nq != spec.nq:
        raise RuntimeError(f"{urdf.name}: nq {model.nq}, nv {model.nv}, expected {spec.nq}")
    if not np.all(np.isfinite(np.r_[model.lowerPositionLimit, model.upperPositionLimit])):
        raise RuntimeError(f"{urdf.name}: every joint needs finite limits")

    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION,
                                 package_dirs=[str(example_robot_data_share())])
    for g in geom.geometryObjects:
        if not isinstance(g.geometry, coal.BVHModelBase):
            continue
        if exact_meshes and _link_of(model, g) not in HAND_LINKS:
            continue   # hand meshes are convex: their hull is exact either way
        # A real hull (qhull). buildConvexRepresentation would wrap the mesh as if it were convex,
        # which breaks GJK on the non-convex UR5 meshes (missed collisions, distances too large).
        g.geometry.buildConvexHull(False, "")
        g.geometry = g.geometry.convex

    _fuse_capsules(geom)

    # Every pair of bodies on different joints (bodies on one joint are rigidly attached to each
    # other), less the SRDF's disable_collisions pairs.
    geom.addAllCollisionPairs()
    pin.removeCollisionPairs(model, geom, str(MODELS_DIR / f"{name}.srdf"), False)
    objs = geom.geometryObjects

    hand = model.getFrameId(spec.gripper_link)
    hand_frame = model.frames[hand]
    gripper_id = model.addFrame(pin.Frame(GRIPPER_FRAME, hand_frame.parentJoint, hand,
                                          hand_frame.placement * spec.gripper_placement,
                                          pin.FrameType.OP_FRAME))

    def q_index(joint: str) -> int:
        return int(model.joints[model.getJointId(joint)].idx_q)

    return _Template(
        model=model, collision_model=geom, gripper_frame_id=gripper_id,
        hand_geometry_ids=tuple(i for i, g in enumerate(objs) if _link_of(model, g) in HAND_LINKS),
        base_geometry_ids=tuple(i for i, g in enumerate(objs) if g.parentJoint == 0),
        finger_q_indices=tuple(q_index(j) for j in spec.finger_joint_names),
        arm_q_indices=tuple(q_index(j) for j in spec.arm_joint_names),
    )


def load_robot(name: str, base_pose: pin.SE3 | None = None, *, exact_meshes: bool = False) -> Robot:
    """Robot `name` (or alias) with its root at `base_pose` (identity if None).

    The URDF is parsed once per name; each call copies the cached model and moves what hangs on
    the universe (root joints, base-link frames and geometries), which takes well under 1 ms.
    exact_meshes: keep non-convex meshes (UR5) as triangle meshes instead of their convex hulls.
    """
    spec = robot_spec(name)
    t = _template(spec.name, exact_meshes)
    pose = pin.SE3.Identity() if base_pose is None else pin.SE3(base_pose)
    model = t.model.copy()
    geom = t.collision_model.copy()
    if not pose.isIdentity():
        for j in range(1, model.njoints):
            if model.parents[j] == 0:
                model.jointPlacements[j] = pose * model.jointPlacements[j]
        for k in range(1, len(model.frames)):   # frame 0 is the universe itself
            frame = model.frames[k]
            if frame.parentJoint == 0:
                frame.placement = pose * frame.placement
                model.frames[k] = frame
        for g in geom.geometryObjects:
            if g.parentJoint == 0:
                g.placement = pose * g.placement
    return Robot(
        spec=spec, model=model, collision_model=geom, base_pose=pose,
        gripper_frame_id=t.gripper_frame_id, hand_geometry_ids=t.hand_geometry_ids,
        base_geometry_ids=t.base_geometry_ids, finger_q_indices=t.finger_q_indices,
        arm_q_indices=np.array(t.arm_q_indices, dtype=int),
        lower=model.lowerPositionLimit.copy(), upper=model.upperPositionLimit.copy(),
        velocity_limits=model.velocityLimit.copy(),
    )
