"""The robots the planner knows: the benchmark's four (panda, ur5, iiwa, kmr_iiwa), each carrying the
Franka hand, and any robot registered from its URDF + SRDF (`register_robot`, `scene.description`).

`robot_spec` gives the static facts of a robot; `load_robot` a Pinocchio model and collision model
at a base pose. Both kinds are built by the same code (`_build`) from a `RobotDescription`: the
built-in ones from `robot_models/` (see `robot_models/generate.py` for where every number comes
from) with their facts written below, a registered one with its facts derived from the model.
q layout = the URDF's joint order, arm joints (kmr: x, y, yaw first) then the finger joints, each an
independent entry; every joint is 1-dof with finite limits, nq == nv. A continuous joint is loaded
as a revolute one with limits [-pi, pi] whose motions wrap around (`RobotSpec.space`,
`scene.joint_space`): one q entry, where Pinocchio's own continuous joint would take two (cos, sin).

Collision meshes are loaded as convex hulls: exact for the Panda arm and the Franka hand (their
collision meshes are convex), conservative for the UR5 (`exact_meshes=True` keeps its triangle
meshes, as the benchmark does, at about twice the cost).

A robot YAML in config/robots/ (e.g. `xarm7.yaml`) makes a description known by its name.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.scene import ik_kernel, self_collision
from demo_planner_ros.scene.description import DescriptionError, GripperFrame, RobotDescription, load_robot_yaml
from demo_planner_ros.scene.franka_hand import FINGER_JOINTS, GRIPPER_ROTATION, HAND_LINKS  # noqa: F401
from demo_planner_ros.scene.joint_space import JointSpace
from demo_planner_ros.scene.package_paths import package_dirs
from demo_planner_ros.scene.robot_models import MODELS_DIR
from demo_planner_ros.scene.types import ContactSurface

ROBOT_NAMES = ("panda", "ur5", "iiwa", "kmr_iiwa")
ROBOT_ALIASES = {"kuka_iiwa": "iiwa"}
ROBOTS_DIR = Path(__file__).resolve().parents[2] / "config" / "robots"

GRIPPER_FRAME = "gripper"
# Timing defaults of a robot whose description gives no acceleration limits (a URDF has none):
# 5 rad/s^2 brings a 3 rad/s joint to speed in 0.6 s, as KUKA's unpublished iiwa limits are taken
# below; 0.5 m/s^2 for prismatic joints, the Franka fingers'. Jerk is `timing`'s jerk_factor (10)
# times the acceleration, for every robot.
DEFAULT_ACCELERATION = 5.0
DEFAULT_PRISMATIC_ACCELERATION = 0.5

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
    finger_joint_names: tuple[str, ...] = FINGER_JOINTS
    finger_open: float = 0.04
    finger_range: tuple[float, float] = (0.0, 0.04)
    gripper_link: str = "panda_hand"
    gripper_clearance: float = 0.08
    reach: float = 0.8                   # benchmark's reach_m (base placement heuristics)
    # q indices whose signs select an IK branch: the iiwa's shoulder, elbow and wrist (joints 2, 4,
    # 6), which its +-120 deg limits let take either sign; the Panda's limits keep joint 4 negative
    # and joint 6 almost always positive, so it has fewer branches to land on.
    branch_joints: tuple[int, ...] = ()
    finger_open_values: tuple[float, ...] | None = None   # per finger (mimic joints); None: finger_open
    description: RobotDescription | None = None           # a registered robot's (built-ins: None)
    wrapping_joints: tuple[int, ...] = ()                  # q indices of continuous joints

    @functools.cached_property
    def space(self) -> JointSpace:
        """Differences, distances and segments between this robot's configurations."""
        return JointSpace(self.wrapping_joints)

    @property
    def digest(self) -> str:
        return "" if self.description is None else self.description.digest

    @property
    def finger_open_q(self) -> np.ndarray:
        if self.finger_open_values is not None:
            return np.array(self.finger_open_values, dtype=float)
        return np.full(len(self.finger_joint_names), self.finger_open)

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
    """Spec of a robot: built-in (or the alias kuka_iiwa), registered, or a bundled robot YAML.
    UnknownRobotError (a ValueError) else."""
    spec = _SPECS.get(ROBOT_ALIASES.get(name, name)) or _REGISTERED.get(name) or _bundled_robot(name)
    if spec is None:
        aliases = ", ".join(f"{a} = {n}" for a, n in ROBOT_ALIASES.items())
        more = sorted(set(_REGISTERED) | {p.stem for p in ROBOTS_DIR.glob("*.yaml")})
        raise UnknownRobotError(f"unknown robot {name!r}; known robots: {', '.join((*ROBOT_NAMES, *more))} "
                                f"(alias {aliases})")
    return spec


def canonical_robot_name(name: str) -> str:
    """The name `robot_spec(name)` answers for, without building a bundled robot's model (a task
    file lists robots it may never plan for: building the xArm7's took 1 s of every shelf task's
    load). UnknownRobotError (a ValueError) for an unknown name."""
    name = ROBOT_ALIASES.get(name, name)
    if name in _SPECS or name in _REGISTERED or _bundled_yaml(name) is not None:
        return name
    return robot_spec(name).name       # raises, listing the known robots


def known_robot_names() -> tuple[str, ...]:
    """Built-in, bundled (config/robots) and registered robot names."""
    return (*ROBOT_NAMES, *sorted(set(_REGISTERED) | {p.stem for p in ROBOTS_DIR.glob("*.yaml")}))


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
    finger_q_indices: tuple[int, ...]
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

    @property
    def space(self) -> JointSpace:
        return self.spec.space

    def start_configuration(self, fingers_open: bool = True) -> np.ndarray:
        q = np.array(self.spec.start_q, dtype=float)
        if fingers_open:
            self.open_fingers(q)
        return q

    def open_fingers(self, q: np.ndarray) -> None:
        """Set q's finger joints (in place) to open, as they are while planning."""
        q[list(self.finger_q_indices)] = self.spec.finger_open_q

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
    finger_q_indices: tuple[int, ...]
    arm_q_indices: tuple[int, ...]
    spec: RobotSpec
    urdf: str                  # what the models were built from (meshes resolved for a description)
    pairs_srdf: str            # the disable_collisions pairs applied (the SRDF's, or computed)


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


# ------------------------------------------------------------------------------ descriptions
_REGISTERED: dict[str, RobotSpec] = {}


def _builtin_description(spec: RobotSpec) -> RobotDescription:
    return RobotDescription(
        name=spec.name, urdf=(MODELS_DIR / f"{spec.name}.urdf").read_text(),
        srdf=(MODELS_DIR / f"{spec.name}.srdf").read_text(),
        gripper=GripperFrame(spec.gripper_link, spec.gripper_placement, spec.gripper_clearance, "builtin"),
        finger_joints=spec.finger_joint_names, base_dir=MODELS_DIR, source=f"{spec.name}.urdf")


def _joint_elements(urdf_root: ET.Element) -> dict[str, ET.Element]:
    return {j.get("name"): j for j in urdf_root.findall("joint")}


def _subtree_links(urdf_root: ET.Element, link: str) -> set[str]:
    """`link` and every link below it."""
    children: dict[str, list[str]] = {}
    for j in urdf_root.findall("joint"):
        if j.find("parent") is not None and j.find("child") is not None:
            children.setdefault(j.find("parent").get("link"), []).append(j.find("child").get("link"))
    out, todo = set(), [link]
    while todo:
        current = todo.pop()
        if current not in out:
            out.add(current)
            todo += children.get(current, [])
    return out


def _check_joint_limits(urdf_root: ET.Element, names: list[str]) -> None:
    """Every moving joint needs <limit lower upper velocity>, a continuous one <limit velocity>."""
    joints = _joint_elements(urdf_root)
    for name in names:
        el = joints.get(name)
        if el is None:
            continue
        kind = el.get("type")
        if kind not in ("revolute", "prismatic", "continuous"):
            raise DescriptionError(f"URDF joint {name!r}: type {kind!r} is not supported "
                                   "(revolute, prismatic, continuous)")
        limit = el.find("limit")
        for attr in ("lower", "upper", "velocity") if kind != "continuous" else ("velocity",):
            try:
                value = float(limit.get(attr)) if limit is not None else None
            except (TypeError, ValueError):
                value = None
            if value is None or not math.isfinite(value):
                raise DescriptionError(f"URDF joint {name!r} ({kind}) has no <limit {attr}=...>: the planner "
                                       "samples within the limits and times motions with the velocity")
        if kind != "continuous" and float(limit.get("lower")) >= float(limit.get("upper")):
            raise DescriptionError(f"URDF joint {name!r}: limit lower {limit.get('lower')} is not below "
                                   f"upper {limit.get('upper')}")
        if float(limit.get("velocity")) <= 0:
            raise DescriptionError(f"URDF joint {name!r}: limit velocity must be positive")


def _bound_continuous_joints(urdf_root: ET.Element) -> tuple[str, ...]:
    """Make each continuous joint (in place) a revolute one with limits [-pi, pi], the range its
    wrapped q is kept in; their names. URDF ignores a continuous joint's lower and upper."""
    names = []
    for el in urdf_root.findall("joint"):
        if el.get("type") == "continuous":
            el.set("type", "revolute")
            el.find("limit").set("lower", repr(-math.pi))
            el.find("limit").set("upper", repr(math.pi))
            names.append(el.get("name"))
    return tuple(names)


def _mimic_open(urdf_root: ET.Element, model: pin.Model, fingers: tuple[str, ...]) -> tuple[float, ...]:
    """Open value of each finger: a joint's upper limit (the Franka hand's convention); a mimic
    joint follows its master as `multiplier * master + offset`."""
    joints = _joint_elements(urdf_root)
    out = []
    for name in fingers:
        mimic = joints[name].find("mimic") if name in joints else None
        if mimic is not None and mimic.get("joint") in fingers:
            master = model.getJointId(mimic.get("joint"))
            value = (float(mimic.get("multiplier", 1.0)) * model.upperPositionLimit[model.idx_qs[master]]
                     + float(mimic.get("offset", 0.0)))
        else:
            value = model.upperPositionLimit[model.idx_qs[model.getJointId(name)]]
        out.append(float(value))
    return tuple(out)


# An arm joint is an IK branch joint when its sign can be flipped with both neighbours turned by
# pi to reach the same gripper pose: its neighbours' axes lie on one line that crosses its own at
# right angles at the zero configuration (the iiwa's joints 2, 4 and 6), and its limits leave it
# this much room on either side of zero.
_BRANCH_MARGIN = 0.5      # rad
_AXIS_TOLERANCE = 1e-3    # m, and cosine


def derive_branch_joints(model: pin.Model, chain: list[int], lower: np.ndarray, upper: np.ndarray) -> tuple[int, ...]:
    data = model.createData()
    q = np.clip(np.zeros(model.nq), lower, upper)
    pin.forwardKinematics(model, data, q)
    axes, points = [], []
    for j in chain:
        axis_index = "XYZ".index(model.joints[j].shortname()[-1])
        axes.append(data.oMi[j].rotation[:, axis_index])
        points.append(data.oMi[j].translation)

    def line_distance(k: int, m: int) -> float:
        n = np.cross(axes[k], axes[m])
        if np.linalg.norm(n) < _AXIS_TOLERANCE:
            return float(np.linalg.norm(np.cross(points[m] - points[k], axes[k])))
        return float(abs((points[m] - points[k]) @ n) / np.linalg.norm(n))

    out = []
    for k in range(1, len(chain) - 1):
        j = chain[k]
        if not model.joints[j].shortname().startswith("JointModelR"):
            continue
        i = model.idx_qs[j]
        if not (lower[i] < -_BRANCH_MARGIN and upper[i] > _BRANCH_MARGIN):
            continue
        collinear = (abs(abs(axes[k - 1] @ axes[k + 1]) - 1) < _AXIS_TOLERANCE
                     and line_distance(k - 1, k + 1) < _AXIS_TOLERANCE)
        crossing = (abs(axes[k] @ axes[k - 1]) < _AXIS_TOLERANCE and line_distance(k, k - 1) < _AXIS_TOLERANCE)
        if collinear and crossing:
            out.append(int(i))
    return tuple(out)


START_STATES = ("ready", "home", "default")   # SRDF group_state names taken as the start, in this order


def _srdf_start(d: RobotDescription, arm: tuple[str, ...]) -> tuple[float, ...] | None:
    """The arm joints of the SRDF's first group_state of START_STATES, joints it omits at 0."""
    if not d.srdf:
        return None
    states = {s.get("name"): s for s in ET.fromstring(d.srdf).findall("group_state")}
    state = next((states[n] for n in START_STATES if n in states), None)
    if state is None:
        return None
    values = {}
    for j in state.findall("joint"):
        try:
            values[j.get("name")] = float(j.get("value", "0").split()[0])
        except (ValueError, IndexError):
            raise DescriptionError(f"SRDF group_state {state.get('name')!r}: joint {j.get('name')!r} "
                                   f"value {j.get('value')!r} is not a number") from None
    return tuple(values.get(n, 0.0) for n in arm)


def _derived_spec(d: RobotDescription, model: pin.Model, urdf_root: ET.Element, chain: list[int],
                  fingers: tuple[str, ...], gripper_placement: pin.SE3, continuous: tuple[str, ...]) -> RobotSpec:
    arm = tuple(model.names[j] for j in range(1, model.njoints) if model.names[j] not in fingers)
    wrapping = tuple(int(model.idx_qs[model.getJointId(n)]) for n in continuous)
    if set(continuous) & set(fingers):
        raise DescriptionError(f"{d.source}: finger joint {min(set(continuous) & set(fingers))!r} is "
                               "continuous: fingers open to their upper limit, give it lower/upper limits")
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    arm_idx = [model.idx_qs[model.getJointId(n)] for n in arm]
    finger_idx = [model.idx_qs[model.getJointId(n)] for n in fingers]
    if arm_idx + finger_idx != list(range(model.nq)):
        raise DescriptionError(f"{d.source}: the finger joints {', '.join(fingers)} must come after the arm "
                               f"joints in the URDF's joint order (order: {', '.join(model.names[1:])})")
    start = np.zeros(model.nq)
    start_q = d.start_q if d.start_q is not None else _srdf_start(d, arm)
    if start_q is not None:
        if len(start_q) != len(arm):
            raise DescriptionError(f"start_q: expected {len(arm)} values (arm joints {', '.join(arm)}), "
                                   f"got {len(start_q)}")
        start[arm_idx] = start_q
        start = JointSpace(wrapping).normalize(start)
        outside = [arm[k] for k, i in enumerate(arm_idx) if not lower[i] <= start[i] <= upper[i]]
        if outside:
            raise DescriptionError(f"start_q: joint {outside[0]} is outside its limits")
    start = np.clip(start, lower, upper)
    acc = np.empty(model.nq)
    for k, i in enumerate(arm_idx):
        kind = model.joints[model.getJointId(arm[k])].shortname()
        acc[i] = DEFAULT_PRISMATIC_ACCELERATION if kind.startswith("JointModelP") else DEFAULT_ACCELERATION
    if d.acceleration_limits is not None:
        given = np.broadcast_to(np.asarray(d.acceleration_limits, dtype=float), (len(arm),)) \
            if np.ndim(d.acceleration_limits) == 0 or len(d.acceleration_limits) == len(arm) else None
        if given is None or not np.all(given > 0):
            raise DescriptionError(f"acceleration_limits: expected one positive value or {len(arm)} of them")
        acc[arm_idx] = given
    acc[finger_idx] = _FINGER_ACC[0]
    if d.branch_joints is not None:
        missing = [n for n in d.branch_joints if n not in arm]
        if missing:
            raise DescriptionError(f"branch_joints: {missing[0]!r} is not an arm joint ({', '.join(arm)})")
        branch = tuple(int(model.idx_qs[model.getJointId(n)]) for n in d.branch_joints)
    else:
        branch = derive_branch_joints(model, chain, lower, upper)
    finger_open = _mimic_open(urdf_root, model, fingers) if fingers else ()
    finger_range = ((float(lower[finger_idx[0]]), float(upper[finger_idx[0]])) if fingers else (0.0, 0.0))
    data = model.createData()
    pin.forwardKinematics(model, data, np.clip(np.zeros(model.nq), lower, upper))
    points = [data.oMi[j].translation for j in chain]
    reach = float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:]))
                  + np.linalg.norm(gripper_placement.translation))
    return RobotSpec(
        name=d.name, mobile=False, arm_joint_names=arm, start_q=_frozen(start),
        gripper_placement=gripper_placement, acceleration_limits=_frozen(acc),
        finger_joint_names=fingers, finger_open=finger_open[0] if finger_open else 0.0,
        finger_open_values=finger_open, finger_range=finger_range, gripper_link=d.gripper.link,
        gripper_clearance=d.gripper.clearance, reach=reach, branch_joints=branch, description=d,
        wrapping_joints=wrapping)


def _build(d: RobotDescription, spec: RobotSpec | None, exact_meshes: bool) -> _Template:
    """Kinematic and collision models of a description (spec: the built-in facts, None: derived)."""
    urdf_root = ET.fromstring(d.urdf)
    # Before Pinocchio: urdfdom's refusal of a joint without limits is a bare "not a valid URDF".
    _check_joint_limits(urdf_root, [j.get("name") for j in urdf_root.findall("joint") if j.get("type") != "fixed"])
    continuous = _bound_continuous_joints(urdf_root)
    urdf = ET.tostring(urdf_root, encoding="unicode") if continuous else d.urdf
    try:
        model = pin.buildModelFromXML(urdf)
    except (RuntimeError, ValueError) as exc:
        raise DescriptionError(f"{d.source}: Pinocchio cannot build a model: {exc}") from None
    if not model.existFrame(d.gripper.link) or model.frames[model.getFrameId(d.gripper.link)].type != pin.BODY:
        raise DescriptionError(f"{d.source}: gripper link {d.gripper.link!r} does not exist in the URDF")
    hand = model.getFrameId(d.gripper.link)
    chain = ik_kernel.chain_joints(model, hand)
    if not chain:
        raise DescriptionError(f"{d.source}: no chain of joints from the base to the gripper link "
                               f"{d.gripper.link!r} (it is fixed to the root)")
    hand_links = _subtree_links(urdf_root, d.gripper.link)
    if d.finger_joints is not None:
        fingers = d.finger_joints
    else:
        fingers = tuple(model.names[j] for j in range(1, model.njoints)
                        if j not in chain and _joint_elements(urdf_root)[model.names[j]].find("child").get("link")
                        in hand_links)
    for name in fingers:
        if not model.existJointName(name):
            raise DescriptionError(f"{d.source}: finger joint {name!r} does not exist in the URDF")
    chain_names = {model.names[j] for j in chain}
    for j in range(1, model.njoints):
        name = model.names[j]
        if name not in chain_names and name not in fingers:
            raise DescriptionError(f"{d.source}: joint {name!r} is neither on the chain from the base to the "
                                   f"gripper link {d.gripper.link!r} nor a finger joint")
    if model.nq != model.nv:
        raise DescriptionError(f"{d.source}: nq {model.nq} != nv {model.nv}: only 1-dof joints are supported")
    try:
        ik_kernel.ChainModel.from_pinocchio(model, hand)
    except ik_kernel.UnsupportedChainError as exc:
        raise DescriptionError(f"{d.source}: {exc}") from None

    if spec is None:
        spec = _derived_spec(d, model, urdf_root, chain, fingers, d.gripper.placement, continuous)
    names = tuple(model.names[1:])
    if names != spec.joint_names:
        raise RuntimeError(f"{d.source}: joints {names} differ from the expected q layout {spec.joint_names}")
    if not np.all(np.isfinite(np.r_[model.lowerPositionLimit, model.upperPositionLimit])):
        raise DescriptionError(f"{d.source}: every joint needs finite limits")

    try:
        geom = pin.buildGeomFromUrdfString(model, urdf, pin.COLLISION,
                                           package_dirs=[str(p) for p in package_dirs(d.mesh_paths)])
    except (RuntimeError, ValueError) as exc:
        raise DescriptionError(f"{d.source}: collision geometry: {exc}") from None
    for g in geom.geometryObjects:
        if not isinstance(g.geometry, coal.BVHModelBase):
            continue
        if exact_meshes and _link_of(model, g) not in hand_links:
            continue   # hand meshes are convex: their hull is exact either way
        # A real hull (qhull). buildConvexRepresentation would wrap the mesh as if it were convex,
        # which breaks GJK on the non-convex UR5 meshes (missed collisions, distances too large).
        g.geometry.buildConvexHull(False, "")
        g.geometry = g.geometry.convex

    _fuse_capsules(geom)

    # Every pair of bodies on different joints (bodies on one joint are rigidly attached to each
    # other), less the SRDF's disable_collisions pairs, or, for an SRDF listing none, the pairs
    # computed as MoveIt's setup assistant does.
    geom.addAllCollisionPairs()
    srdf = d.srdf if d.srdf is not None and "disable_collisions" in d.srdf else None
    if srdf is None:
        srdf = self_collision.disabled_pairs_srdf(d.name, d.digest, model, geom, urdf_root, spec.start_q)
    try:
        pin.removeCollisionPairsFromXML(model, geom, srdf, False)
    except (RuntimeError, ValueError) as exc:
        raise DescriptionError(f"{d.source}: SRDF disable_collisions: {exc}") from None
    objs = geom.geometryObjects

    hand_frame = model.frames[hand]
    gripper_id = model.addFrame(pin.Frame(GRIPPER_FRAME, hand_frame.parentJoint, hand,
                                          hand_frame.placement * spec.gripper_placement,
                                          pin.FrameType.OP_FRAME))

    def q_index(joint: str) -> int:
        return int(model.joints[model.getJointId(joint)].idx_q)

    return _Template(
        model=model, collision_model=geom, gripper_frame_id=gripper_id,
        hand_geometry_ids=tuple(i for i, g in enumerate(objs) if _link_of(model, g) in hand_links),
        base_geometry_ids=tuple(i for i, g in enumerate(objs) if g.parentJoint == 0),
        finger_q_indices=tuple(q_index(j) for j in spec.finger_joint_names),
        arm_q_indices=tuple(q_index(j) for j in spec.arm_joint_names), spec=spec,
        urdf=urdf, pairs_srdf=srdf,
    )


@functools.cache
def _template(name: str, exact_meshes: bool, digest: str = "") -> _Template:
    """The parsed robot `name` (built-in, or registered with this description digest)."""
    if name in _SPECS:
        return _build(_builtin_description(_SPECS[name]), _SPECS[name], exact_meshes)
    spec = _REGISTERED[name]
    return _build(spec.description, spec, exact_meshes)


def robot_urdf(name: str) -> str:
    """The URDF text robot `name` is built from (its meshes as URIs or absolute paths)."""
    spec = robot_spec(name)
    return _template(spec.name, False, spec.digest).urdf


def robot_disabled_pairs_srdf(name: str) -> str:
    """An SRDF of the self-collision pairs robot `name` leaves unchecked (from its SRDF or computed)."""
    spec = robot_spec(name)
    return _template(spec.name, False, spec.digest).pairs_srdf


def register_robot(description: RobotDescription) -> RobotSpec:
    """Make a robot description known by its name (robot_spec, load_robot, tasks); DescriptionError
    when it cannot be built, and then nothing is registered. Registering a name again with another
    description replaces it (the node's robot_description may change)."""
    if ROBOT_ALIASES.get(description.name, description.name) in _SPECS:
        raise DescriptionError(f"robot name {description.name!r} is a built-in robot's; give the description "
                               "another name")
    known = _REGISTERED.get(description.name)
    if known is not None and known.description.digest == description.digest:
        return known
    spec = _build(description, None, False).spec
    _REGISTERED[description.name] = spec
    return spec


def _bundled_yaml(name: str) -> Path | None:
    """config/robots/<name>.yaml when it exists."""
    if not name.replace("_", "").replace("-", "").isalnum():
        return None
    path = ROBOTS_DIR / f"{name}.yaml"
    return path if path.is_file() else None


def _bundled_robot(name: str) -> RobotSpec | None:
    """A robot YAML shipped in config/robots/<name>.yaml, registered on first use; its robot is
    named by the file."""
    path = _bundled_yaml(name)
    if path is None:
        return None
    description = load_robot_yaml(path)
    if description.name != name:
        raise DescriptionError(f"{path}: name {description.name!r} is not the file's name {name!r}")
    return register_robot(description)


def load_robot(name: str, base_pose: pin.SE3 | None = None, *, exact_meshes: bool = False) -> Robot:
    """Robot `name` (or alias) with its root at `base_pose` (identity if None).

    The URDF is parsed once per name; each call copies the cached model and moves what hangs on
    the universe (root joints, base-link frames and geometries), which takes well under 1 ms.
    exact_meshes: keep non-convex meshes (UR5) as triangle meshes instead of their convex hulls.
    """
    spec = robot_spec(name)
    t = _template(spec.name, exact_meshes, spec.digest)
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
