"""Import of GuidedTAMPBenchmark recordings (`tasks/data/{task}_{id}.pkl`) as a task of ours + a bag.

A recording (facts sheet section 2) holds the raw demonstration frames (`objects_poses`, `contacts`),
the furniture and the cleaned keyframes (`subgoal_objects_poses`). The importer turns it into:
- a `Task`: furniture entries with the benchmark's constructor params, one object per non-tray row
  (ids of ours: `cracker_box` for YCBV_02, duplicates suffixed `_1`, `_2`...), placements taken from
  the SUBGOALS (per object s0, then s_{2j+1} after each of its grasps; grasp j = the j-th run of
  `contacts` in time order), each placement's support found by the placement test, robots with the
  base poses of the robot-pose pickles and the benchmark's initial q as `start_q`;
- a `Demonstration` of the raw frames (times = frame index / 30 s unless the pickle has `times`).

Pickles are read with a restricted unpickler: only numpy's array/dtype/scalar reconstructors are
resolved (old `numpy.core.*` names mapped to numpy 2's `numpy._core.*`); any other global is refused,
so no code from a recording ever runs and the benchmark's package is not needed.

Subgoals are kept exactly as recorded. Two subgoals count as the same pose by the benchmark's own
SE3 precision (1e-3: resting objects jitter by ~0.03 mm between them), and a placement passes the
benchmark's test on the contact polygons (-0.1 mm < d < 2 mm), nothing is snapped or moved.

Refused, with an error naming the recording, the object and the subgoal: unknown object/furniture
ids, an object held at the first or last frame, two objects held at once, a subgoal count that is not
2 x the grasp runs, a subgoal that rests on no support, and subgoals that break the quasi-static story
(a resting object that changes pose with no grasp of it, facts section 3).

Recordings whose objects ride on the robot platform (waiter, where the TRAY row stands for the KMR
platform): start and goal are s0 and s_last exactly (an object on the platform there is placed in the
platform frame of the robot's start configuration). Their intermediate subgoals break the
quasi-static story (objects turn over or change board while the robot drives) and the platform pose
at them is not recorded, so they are not used, with a warning that lists the breaks: the placement
after a grasp that does not end at the goal is the demonstration's own, segmented relative to the
TRAY row (carried in the bag as the `robot_platform` pseudo-object) and snapped onto the platform
surface (`_platform_placements`).
"""

from __future__ import annotations

import io
import math
import pickle
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.geometry import PoseError, pose_distance, se3_from_matrix, se3_identity_error, xyzquat_from_se3
from demo_planner_ros.scene.types import ContactSurface, ObjectType

if TYPE_CHECKING:
    from demo_planner_ros.scene.task import Placement

DEFAULT_FPS = 30.0
# "Unchanged" between two subgoals: the benchmark's own SE3 precision (its checker's error_identity,
# facts section 7.4). Resting objects jitter by 0.017-0.030 mm and ~1e-4 rad between subgoals of
# shelf_1 and shelf_2, so bit-identity refuses both recordings.
SUBGOAL_PRECISION = 1e-3
SUPPORTED_FURNITURE = ("table", "shelf", "tunnel")
SUPPORTED_OBJECTS = ("YCBV_02", "YCBV_03", "YCBV_05", "YCBV_12", "CUBOID_<lx>_<ly>_<lz>",
                     "TRAY_<sx>_<sy>_<sz> (robot platform proxy, dropped)")
OBJECT_NAMES = {"YCBV_02": "cracker_box", "YCBV_03": "sugar_box", "YCBV_05": "mustard_bottle",
                "YCBV_12": "bleach_cleanser"}
# Robot names of the benchmark's pose files -> ours.
BENCHMARK_ROBOTS = {"panda": "panda", "ur5": "ur5", "kuka_iiwa": "iiwa", "iiwa": "iiwa",
                    "kmr_iiwa": "kmr_iiwa"}
_PI = math.pi
# Initial configurations of the benchmark's robot classes (facts section 6), fingers closed. The
# benchmark's path checker wants the path to start and end within 1e-4 of these.
BENCHMARK_INITIAL_Q: dict[str, tuple[float, ...]] = {
    "panda": (0, -_PI / 4, 0, -3 * _PI / 4, 0, _PI / 2, _PI / 4, 0, 0),
    "ur5": (0, -3 * _PI / 4, _PI / 2, -_PI / 4, -_PI / 2, _PI / 4, 0, 0),
    "iiwa": (0, -_PI / 4, 0, -_PI / 2, 0, _PI / 2, _PI / 4, 0, 0),
    "kmr_iiwa": (0.2, 2.2, -_PI, 0, -_PI / 4, 0, -_PI / 2, 0, _PI / 2, _PI / 4, 0, 0),
}
# The recordings' hand contacts are the benchmark's curated ones (its grasp count is K / 2), not raw
# detector output: segmentation takes them as they are. waiter_0 releases for 3 frames between two
# grasps and for the last 2 frames, which the default debouncing (5 frames) would merge away.
# The placements are the subgoals (key_poses: task): resting objects that drift in the raw frames
# (4-6 cm in shelf_1, shelf_2 and waiter_0) are reported, not refused.
RECORDING_SEGMENTATION = {"min_contact_frames": 1, "min_release_frames": 1, "refuse_resting_motion": False}
_REQUIRED_KEYS = ("object_ids", "objects_poses", "contacts", "furniture_ids", "furniture_poses",
                  "furniture_params")


class GtampImportError(ValueError):
    """A recording (or robot-pose file) that cannot be imported; the message says what and where."""


# ------------------------------------------------------------------------------ safe unpickling
def _numpy_globals() -> dict[tuple[str, str], Any]:
    from numpy._core import multiarray, numeric

    table: dict[tuple[str, str], Any] = {("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype}
    for prefix in ("numpy.core", "numpy._core"):
        table[(f"{prefix}.numeric", "_frombuffer")] = numeric._frombuffer
        table[(f"{prefix}.multiarray", "_reconstruct")] = multiarray._reconstruct
        table[(f"{prefix}.multiarray", "scalar")] = multiarray.scalar
    return table


class _RestrictedUnpickler(pickle.Unpickler):
    """Resolves numpy's reconstructors only; any other global (code) is refused."""

    _allowed = _numpy_globals()

    def find_class(self, module: str, name: str) -> Any:
        found = self._allowed.get((module, name))
        if found is None:
            raise GtampImportError(
                f"refusing global {module}.{name}: a recording may only hold plain data and numpy "
                f"arrays (allowed: {', '.join(sorted({f'{m}.{n}' for m, n in self._allowed}))})")
        return found


def load_pickle(path: str | Path) -> Any:
    """Unpickle a benchmark data file without its code (GtampImportError for anything else)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise GtampImportError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return _RestrictedUnpickler(io.BytesIO(raw)).load()
    except GtampImportError as exc:
        raise GtampImportError(f"{path}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        raise GtampImportError(f"{path}: not a readable pickle ({type(exc).__name__}: {exc})") from None


# ----------------------------------------------------------------------------------- the data
@dataclass
class GtampRecording:
    """The fields of a demonstration pickle that matter (facts section 2.2), validated."""

    source: str
    object_ids: list[str]            # n, trays included
    objects_poses: np.ndarray        # (n, T, 4, 4)
    subgoal_poses: np.ndarray        # (n', K, 4, 4), trays excluded
    contacts: np.ndarray             # (n, T) bool
    furniture_ids: list[str]
    furniture_poses: np.ndarray      # (m, 4, 4)
    furniture_params: list[dict[str, Any]]
    times: np.ndarray | None = None  # (T,) s, if the pickle has them

    @property
    def num_frames(self) -> int:
        return self.objects_poses.shape[1]

    @property
    def tray_rows(self) -> list[int]:
        return [i for i, oid in enumerate(self.object_ids) if _is_tray(oid)]

    @property
    def object_rows(self) -> list[int]:
        return [i for i, oid in enumerate(self.object_ids) if not _is_tray(oid)]


def _is_tray(object_id: str) -> bool:
    return object_id.strip().upper().startswith("TRAY_")


def _array(data: Mapping, key: str, where: str, dtype: Any, ndim: int) -> np.ndarray:
    try:
        a = np.asarray(data[key], dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise GtampImportError(f"{where}: {key}: not a numeric array ({exc})") from None
    if a.ndim != ndim:
        raise GtampImportError(f"{where}: {key}: expected {ndim} dimensions, got shape {a.shape}")
    return a


def recording_from_dict(data: Any, source: str = "recording") -> GtampRecording:
    """Validate the shapes and types of an unpickled demonstration dict."""
    if not isinstance(data, Mapping):
        raise GtampImportError(f"{source}: expected a dict at the top level, got {type(data).__name__}")
    missing = [k for k in _REQUIRED_KEYS if k not in data]
    if missing:
        raise GtampImportError(f"{source}: missing key(s) {', '.join(missing)} "
                               f"(a GuidedTAMPBenchmark demonstration has {', '.join(_REQUIRED_KEYS)}, "
                               "subgoal_objects_poses)")
    object_ids = [str(o) for o in data["object_ids"]]
    n = len(object_ids)
    poses = _array(data, "objects_poses", source, float, 4)
    if poses.shape[0] != n or poses.shape[2:] != (4, 4) or poses.shape[1] < 1:
        raise GtampImportError(f"{source}: objects_poses has shape {poses.shape}, expected ({n}, T, 4, 4)")
    t = poses.shape[1]
    contacts = np.asarray(data["contacts"])
    if contacts.shape != (n, t):
        raise GtampImportError(f"{source}: contacts has shape {contacts.shape}, expected ({n}, {t})")
    contacts = contacts.astype(bool)
    if "subgoal_objects_poses" not in data:
        raise GtampImportError(f"{source}: no subgoal_objects_poses; recordings without subgoals "
                               "(like test_0) cannot be imported (the placements come from the subgoals)")
    subgoals = _array(data, "subgoal_objects_poses", source, float, 4)
    n_objects = sum(1 for oid in object_ids if not _is_tray(oid))
    if subgoals.shape[0] != n_objects or subgoals.shape[2:] != (4, 4) or subgoals.shape[1] < 2:
        raise GtampImportError(f"{source}: subgoal_objects_poses has shape {subgoals.shape}, expected "
                               f"({n_objects}, K >= 2, 4, 4) (one row per non-tray object)")
    furniture_ids = [str(f) for f in data["furniture_ids"]]
    m = len(furniture_ids)
    furniture_poses = _array(data, "furniture_poses", source, float, 3) if m else np.zeros((0, 4, 4))
    if furniture_poses.shape != (m, 4, 4):
        raise GtampImportError(f"{source}: furniture_poses has shape {furniture_poses.shape}, "
                               f"expected ({m}, 4, 4)")
    params = list(data["furniture_params"])
    if len(params) != m or not all(isinstance(p, Mapping) for p in params):
        raise GtampImportError(f"{source}: furniture_params must be {m} dicts (one per furniture id)")
    times = None
    for key in ("times", "timestamps"):
        if key in data and data[key] is not None:
            times = np.asarray(data[key], dtype=float).reshape(-1)
            if times.shape != (t,) or not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
                raise GtampImportError(f"{source}: {key} must be {t} finite, increasing seconds")
            break
    return GtampRecording(source, object_ids, poses, subgoals, contacts, furniture_ids, furniture_poses,
                          [dict(p) for p in params], times)


def read_recording(path: str | Path) -> GtampRecording:
    return recording_from_dict(load_pickle(path), str(path))


def read_robot_poses(path: str | Path) -> list[pin.SE3]:
    """Base poses of a robot-pose pickle (dict pose id -> 4x4), in id order; ids must be 0..N-1."""
    data = load_pickle(path)
    if not isinstance(data, Mapping) or not data:
        raise GtampImportError(f"{path}: expected a non-empty dict pose id -> 4x4 matrix")
    try:
        ids = sorted(int(k) for k in data)
    except (TypeError, ValueError):
        raise GtampImportError(f"{path}: pose ids must be integers, got {list(data)[:5]}") from None
    if ids != list(range(len(ids))):
        raise GtampImportError(f"{path}: pose ids must be 0..{len(ids) - 1}, got {ids}")
    by_id = {int(k): v for k, v in data.items()}
    poses = []
    for i in ids:
        try:
            poses.append(se3_from_matrix(np.asarray(by_id[i], dtype=float), f"{path}: pose {i}"))
        except (PoseError, TypeError, ValueError) as exc:
            raise GtampImportError(str(exc)) from None
    return poses


def robot_name(benchmark_name: str) -> str:
    """Our robot name for a benchmark robot name (kuka_iiwa -> iiwa)."""
    name = BENCHMARK_ROBOTS.get(str(benchmark_name).strip().lower())
    if name is None:
        raise GtampImportError(f"unknown robot {benchmark_name!r}; supported: {', '.join(BENCHMARK_ROBOTS)}")
    return name


def benchmark_start_q(robot: str) -> list[float]:
    """The benchmark's initial q of `robot`, checked against our robot spec."""
    from demo_planner_ros.scene.robots import robot_spec

    name = robot_name(robot)
    q = np.array(BENCHMARK_INITIAL_Q[name], dtype=float)
    ours = np.asarray(robot_spec(name).start_q, dtype=float)
    if ours.shape != q.shape or not np.allclose(ours, q, atol=1e-12):
        raise GtampImportError(f"robot {name}: our start_q {ours.tolist()} differs from the benchmark's "
                               f"initial q {q.tolist()}")
    return [float(v) for v in q]


# ----------------------------------------------------------------------------------- naming
def _unique_names(bases: Sequence[str]) -> list[str]:
    """Bases as names; a base used more than once gets _1, _2, ... on every use."""
    counts = Counter(bases)
    seen: Counter[str] = Counter()
    out = []
    for b in bases:
        if counts[b] > 1:
            seen[b] += 1
            out.append(f"{b}_{seen[b]}")
        else:
            out.append(b)
    return out


def _object_types(recording: GtampRecording) -> list[tuple[str, str]]:
    """(our id, our type id) per non-tray row, in row order."""
    from demo_planner_ros.scene.objects import object_type

    types, bases, bad = [], [], []
    for i in recording.object_rows:
        raw = recording.object_ids[i]
        upper = raw.strip().upper()
        try:
            if not upper.startswith(("YCBV_", "CUBOID_")):
                raise ValueError(raw)
            type_id = object_type(raw).type_id
        except ValueError:
            bad.append(f"{raw!r} (row {i})")
            continue
        types.append(type_id)
        base = "cuboid" if type_id.startswith("CUBOID_") else type_id.lower()
        bases.append(OBJECT_NAMES.get(type_id, base))
    if bad:
        raise GtampImportError(f"{recording.source}: unsupported object id(s) {', '.join(bad)}; "
                               f"supported object ids: {', '.join(SUPPORTED_OBJECTS)}")
    return list(zip(_unique_names(bases), types))


def _plain(value: Any) -> Any:
    """numpy scalars/arrays inside furniture params -> plain Python (YAML-safe)."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value)
    return value


def _furniture(recording: GtampRecording):
    """FurnitureSpec list (ids of ours) and the built pieces."""
    from demo_planner_ros.scene.furniture import make_furniture
    from demo_planner_ros.scene.task import FurnitureSpec

    kinds = [f.strip().lower() for f in recording.furniture_ids]
    bad = [f"{f!r} (item {i})" for i, (f, k) in enumerate(zip(recording.furniture_ids, kinds))
           if k not in SUPPORTED_FURNITURE]
    if bad:
        raise GtampImportError(f"{recording.source}: unsupported furniture id(s) {', '.join(bad)}; "
                               f"supported furniture ids: {', '.join(SUPPORTED_FURNITURE)}")
    specs, pieces = [], []
    for i, (fid, kind) in enumerate(zip(_unique_names(kinds), kinds)):
        where = f"{recording.source}: furniture {i} ({recording.furniture_ids[i]})"
        try:
            pose = se3_from_matrix(recording.furniture_poses[i], f"{where} pose")
            params = _plain(recording.furniture_params[i])
            pieces.append(make_furniture(kind, fid, pose, params))
        except ValueError as exc:
            raise GtampImportError(f"{where}: {exc}") from None
        specs.append(FurnitureSpec(fid, kind, pose, params))
    return specs, pieces


# ------------------------------------------------------------------------------ grasps, subgoals
@dataclass(frozen=True)
class GraspRun:
    row: int        # recording row (trays included)
    first: int      # first and last frame with contact
    last: int


def grasp_runs(recording: GtampRecording) -> list[GraspRun]:
    """Runs of `contacts == True` in time order; refuses held-at-start/end and overlapping holds."""
    problems = []
    runs = []
    t = recording.num_frames
    for i, oid in enumerate(recording.object_ids):
        c = recording.contacts[i]
        if not c.any():
            continue
        if _is_tray(oid):
            held = np.flatnonzero(c)
            problems.append(f"the tray {oid} (row {i}) is held in frames {held[0]}..{held[-1]}; "
                            "a tray is the robot platform proxy and cannot be grasped")
            continue
        if c[0]:
            problems.append(f"object {oid} (row {i}) is held at the first frame; the recording must "
                            "start with every object resting")
        if c[-1]:
            problems.append(f"object {oid} (row {i}) is still held at the last frame ({t - 1}); the "
                            "recording must end with every object released")
        edges = np.flatnonzero(np.diff(np.concatenate([[0], c.astype(np.int8), [0]])))
        runs += [GraspRun(i, int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]
    runs.sort(key=lambda r: r.first)
    for a, b in zip(runs, runs[1:]):
        if b.first <= a.last:
            problems.append(f"objects {recording.object_ids[a.row]} and {recording.object_ids[b.row]} are "
                            f"held at the same time (frames {b.first}..{min(a.last, b.last)}); the "
                            "benchmark holds one object at a time")
    if problems:
        raise GtampImportError(f"{recording.source}: " + "; ".join(problems))
    return runs


def _planar_motion(a: pin.SE3, b: pin.SE3) -> pin.SE3 | None:
    """World motion b * a^-1 if it is a yaw + horizontal translation (a platform drive), else None."""
    d = b * a.inverse()
    tilt = float(np.linalg.norm(d.rotation[:, 2] - (0.0, 0.0, 1.0)))
    if abs(d.translation[2]) > SUBGOAL_PRECISION or tilt > SUBGOAL_PRECISION:
        return None
    return d


def same_pose(a: pin.SE3, b: pin.SE3, precision: float = SUBGOAL_PRECISION) -> bool:
    """The benchmark's test: a^-1 b is the identity up to `precision` (each translation component
    and each rotation-matrix entry)."""
    return se3_identity_error(a, b) <= precision


def subgoal_breaks(subgoals: list[list[pin.SE3]], names: list[str], picks: list[int],
                   platform: bool) -> list[str]:
    """Where the subgoals are not quasi-static: between s_2j and s_2j+1 only the object of grasp j
    may move; between s_2j+1 and s_2j+2 (no grasp) nothing may, except objects riding on the robot
    platform (`platform`), which must move together by one planar motion. subgoals[o][k] is object
    o at subgoal k, picks[j] the object of grasp j."""
    out = []
    k_count = len(subgoals[0])
    for k in range(k_count - 1):
        j, during_grasp = divmod(k, 2)
        moved = [o for o in range(len(names)) if not same_pose(subgoals[o][k], subgoals[o][k + 1])]
        if during_grasp == 0:
            wrong = [o for o in moved if o != picks[j]]
            for o in wrong:
                dt, dr = pose_distance(subgoals[o][k], subgoals[o][k + 1])
                out.append(f"{names[o]} moves between subgoals {k} and {k + 1} ({dt * 1000:.1f} mm, "
                           f"{dr:.3f} rad) while grasp {j} holds {names[picks[j]]}")
            continue
        if not moved:
            continue
        motions = {o: _planar_motion(subgoals[o][k], subgoals[o][k + 1]) if platform else None for o in moved}
        reference = next((d for d in motions.values() if d is not None), None)
        for o in moved:
            d = motions[o]
            if d is not None and reference is not None and same_pose(d, reference):
                continue  # rides on the platform with the others
            dt, dr = pose_distance(subgoals[o][k], subgoals[o][k + 1])
            why = ("not by the platform's planar motion" if platform else "no grasp in between")
            out.append(f"{names[o]} changes pose between subgoals {k} and {k + 1} ({dt * 1000:.1f} mm, "
                       f"{dr:.3f} rad) with no grasp of it ({why})")
    return out


# ----------------------------------------------------------------------------------- the import
@dataclass
class PlacementInfo:
    object_id: str
    subgoal: int | None         # subgoal index, or None for a placement taken from the demonstration
    support: str
    surface: str
    face: int
    min_height: float           # m, contact-face vertex heights above the support plane
    max_height: float


@dataclass
class PoseCheck:
    robot: str
    pose_id: int
    start_collisions: list[tuple[str, str]]
    goal_collisions: list[tuple[str, str]]

    @property
    def valid(self) -> bool:
        return not self.start_collisions and not self.goal_collisions


@dataclass
class ImportResult:
    task: Any                                   # scene.task.Task
    demonstration: Demonstration
    placements: list[PlacementInfo]
    demo_offsets: dict[str, tuple[float, float]]  # object -> (first frame to s0, last frame to s_last) m
    warnings: list[str] = field(default_factory=list)
    pose_checks: list[PoseCheck] = field(default_factory=list)
    yaml_path: Path | None = None
    bag_path: Path | None = None


def _platform_pose(robots: Mapping[str, Sequence[pin.SE3]]) -> pin.SE3 | None:
    """World pose of the robot platform link at the robot's start q (first robot that has one)."""
    from demo_planner_ros.scene.robots import load_robot, robot_spec

    for name, poses in robots.items():
        spec = robot_spec(name)
        if spec.platform_link is None or not poses:
            continue
        robot = load_robot(name, poses[0])
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, np.array(benchmark_start_q(name)))
        return pin.updateFramePlacement(robot.model, data, robot.model.getFrameId(spec.platform_link)).copy()
    return None


def tray_calibration(recording: GtampRecording, runs: Sequence[GraspRun], types: Sequence[ObjectType],
                     settle_frames: int = 3) -> pin.SE3 | None:
    """Pose of the robot platform link in the TRAY row's frame, estimated from the recording.

    The TRAY row stands for the platform, but its frame is not the platform link's: in waiter_0 the
    objects it carries sit ~7 cm higher relative to it than the platform surface allows, and ~0.2 m
    off the surface's centre. Rule: keep the row's orientation, and translate it so that the
    objects it carries (median position of each over its rest on it, between its first and second
    grasp, settle frames left out) are centred on the platform surface (the centre of their bounding
    box on the surface's centre), with their lowest contact point DEFAULT_GAP above it (median over
    those frames). None when no object rests between two of its grasps (nothing rides on it)."""
    from demo_planner_ros.scene.placement import DEFAULT_GAP

    surface = _platform_surface()
    polygon = np.concatenate(surface.polygons)
    centre, top = polygon.mean(axis=0), float(polygon[:, 2].max())
    tray = recording.objects_poses[recording.tray_rows[0]]
    rows = recording.object_rows
    positions, lifts = [], []
    for o, row in enumerate(rows):
        own = [r for r in runs if r.row == row]
        if len(own) < 2:
            continue
        corners = np.concatenate(types[o].contact.polygons)  # object frame
        xy = []
        for f in range(own[0].last + 1 + settle_frames, own[1].first - settle_frames):
            rel = np.linalg.inv(tray[f]) @ recording.objects_poses[row, f]
            if not np.all(np.isfinite(rel)):
                continue
            xy.append(rel[:2, 3])
            lifts.append(top + DEFAULT_GAP - float((corners @ rel[:3, :3].T + rel[:3, 3])[:, 2].min()))
        if xy:
            positions.append(np.median(xy, axis=0))
    if not positions:
        return None
    positions = np.array(positions)
    middle = (positions.min(axis=0) + positions.max(axis=0)) / 2
    shift = np.array([*(centre[:2] - middle), np.median(lifts)])
    return pin.SE3(np.eye(3), -shift)


def _demonstration(recording: GtampRecording, names: list[str], task_name: str,
                   platform_in_tray: pin.SE3 | None = None) -> Demonstration:
    """The raw frames as a Demonstration. With `platform_in_tray`, the first TRAY row becomes the
    `robot_platform` pseudo-object (tray pose * platform_in_tray, the platform link's pose), so
    segmentation sees the objects ride on it."""
    from demo_planner_ros.scene.task import ROBOT_PLATFORM

    tray = recording.tray_rows[:1] if platform_in_tray is not None else []
    rows = recording.object_rows + tray
    ids = names + [ROBOT_PLATFORM] * len(tray)
    t = recording.num_frames
    poses = np.full((len(rows), t, 7), np.nan)
    for o, i in enumerate(rows):
        for f in range(t):
            m = recording.objects_poses[i, f]
            if not np.all(np.isfinite(m)):
                continue  # a lost frame stays NaN (segmentation drops it)
            try:
                pose = se3_from_matrix(m)
            except PoseError as exc:
                raise GtampImportError(
                    f"{recording.source}: {recording.object_ids[i]} frame {f}: {exc}") from None
            poses[o, f] = xyzquat_from_se3(pose * platform_in_tray if i in tray else pose)
    times = recording.times if recording.times is not None else np.arange(t) / DEFAULT_FPS
    return Demonstration(ids, times, poses, recording.contacts[rows],
                         metadata={"task": task_name, "source": "guided_tamp_benchmark",
                                   "gtamp_recording": Path(recording.source).name,
                                   "gtamp_object_ids": ",".join(recording.object_ids[i] for i in rows)})


def _placed_match(obj: ObjectType, pose: pin.SE3, supports: Mapping[str, Sequence[ContactSurface]]):
    """(the first support match that passes the benchmark's placement test or None, the best match)."""
    from demo_planner_ros.scene.placement import find_supports

    matches = find_supports(obj, pose, supports) if supports else []
    placed = next((m for m in matches if m.placed), None)
    return placed, (matches[0] if matches else None)


def _platform_placements(recording: GtampRecording, demo: Demonstration, names: list[str],
                         types: list[ObjectType], runs: Sequence[GraspRun], picks: list[int],
                         furniture_supports: Mapping[str, Sequence[ContactSurface]], warnings: list[str]
                         ) -> dict[tuple[int, int], tuple[Placement, PlacementInfo]]:
    """Placements after the grasps that do not end at the goal, in a recording whose objects ride
    on the robot platform (waiter).

    Rule: such a recording's intermediate subgoals are not used (they break the quasi-static story,
    facts section 3, and the platform pose at them is not recorded). The placement after grasp j
    is the demonstration's own: the object's poses over its rest span after the release, relative
    to the TRAY row (the platform) when it rides on it, robust-averaged and snapped onto the
    platform surface (or onto a furniture surface, when it rests there) by the segmentation.
    Returns (object, grasp index) -> (placement, info)."""
    from demo_planner_ros.demonstration.segmentation import DemonstrationError, segment
    from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, segmentation_params

    supports = [ContactSurface(f"{sid}/{s.name}", s.polygons)
                for sid, surfaces in furniture_supports.items() for s in surfaces]
    try:
        # Only the rests on the platform are used; the world-frame rests (on the table, the shelf)
        # are the subgoals' business, so they are left unsnapped (the raw frames lie up to 5 cm off
        # the table at the start and ~0.35 m off the shelf at the end, facts section 3).
        seg = segment(demo, dict(zip(names, types)), supports, segmentation_params(RECORDING_SEGMENTATION),
                      snap=lambda oid, pose: (pose, "world/unsnapped"))
    except DemonstrationError as exc:
        raise GtampImportError(f"{recording.source}: the placements between the grasps come from the "
                               f"demonstration, which cannot be segmented: {exc}") from None
    seg_picks = [g.object_id for g in seg.grasps]
    if seg_picks != [names[o] for o in picks]:
        raise GtampImportError(f"{recording.source}: segmentation finds the grasps {seg_picks}, the "
                               f"contacts give {[names[o] for o in picks]}")
    last_grasp = {o: j for j, o in enumerate(picks)}
    warnings.extend(f"demonstration: {w}" for w in seg.warnings)
    out = {}
    for j, o in enumerate(picks):
        if last_grasp[o] == j:
            continue  # ends at the goal subgoal
        stage = seg.placements[j + 1]
        oid = names[o]
        support = stage.supports[oid].split("/", 1)[0]
        pose = stage.poses[oid]
        on_platform = stage.relative_to.get(oid) == ROBOT_PLATFORM
        surfaces = {ROBOT_PLATFORM: [_platform_surface()]} if on_platform else furniture_supports
        placed, _ = _placed_match(types[o], pose, surfaces)
        if placed is None:
            p = pose.translation
            raise GtampImportError(
                f"{recording.source}: {oid} after grasp {j} (frames {runs[j].last + 1}..): its subgoal is "
                f"not used (see the warnings) and the demonstration shows it resting at ({p[0]:.3f}, "
                f"{p[1]:.3f}, {p[2]:.3f}) in the world, neither on the platform (TRAY row) nor on a support")
        out[(o, j)] = (Placement(support, pose),
                       PlacementInfo(oid, None, support, placed.surface_name, placed.face_index,
                                     placed.min_height, placed.max_height))
    return out


def _platform_surface() -> ContactSurface:
    """The platform surface (in its link frame) of the robot kind that has one."""
    from demo_planner_ros.scene.robots import ROBOT_NAMES, robot_spec

    return next(robot_spec(r).platform_surface for r in ROBOT_NAMES
                if robot_spec(r).platform_surface is not None)


def import_recording(recording: GtampRecording, robots: Mapping[str, Sequence[pin.SE3]], name: str,
                     description: str | None = None) -> ImportResult:
    """Task + Demonstration of a recording; `robots` maps robot names (benchmark or ours) to base poses."""
    from demo_planner_ros.scene.objects import object_type
    from demo_planner_ros.scene.robots import robot_spec
    from demo_planner_ros.scene.task import ROBOT_PLATFORM, ObjectSpec, Placement, Task

    src = recording.source
    if not robots:
        raise GtampImportError("at least one robot with base poses is needed (--robot-poses ROBOT=POSES.pkl)")
    our_robots: dict[str, list[pin.SE3]] = {}
    for r, poses in robots.items():
        ours = robot_name(r)
        if ours in our_robots:
            raise GtampImportError(f"robot {ours} given twice")
        if not poses:
            raise GtampImportError(f"robot {ours}: no base poses")
        our_robots[ours] = list(poses)

    objects = _object_types(recording)
    names = [o for o, _ in objects]
    types = [object_type(t) for _, t in objects]
    furniture_specs, pieces = _furniture(recording)
    runs = grasp_runs(recording)
    k_count = recording.subgoal_poses.shape[1]
    if k_count != 2 * len(runs):
        raise GtampImportError(f"{src}: {k_count} subgoals but {len(runs)} grasp runs in contacts "
                               f"(the benchmark has 2 subgoals per grasp)")
    if not runs:
        raise GtampImportError(f"{src}: no object is ever grasped (contacts are all False)")
    row_to_object = {row: o for o, row in enumerate(recording.object_rows)}
    picks = [row_to_object[r.row] for r in runs]

    subgoals: list[list[pin.SE3]] = []
    for o in range(len(names)):
        row = []
        for k in range(k_count):
            try:
                row.append(se3_from_matrix(recording.subgoal_poses[o, k], f"{src}: {names[o]} subgoal {k}"))
            except PoseError as exc:
                raise GtampImportError(str(exc)) from None
        subgoals.append(row)
    has_platform = bool(recording.tray_rows)
    # Objects ride on the platform between grasps: the intermediate placements come from the frames.
    platform_in_tray = tray_calibration(recording, runs, types) if has_platform else None
    warnings = []
    breaks = subgoal_breaks(subgoals, names, picks, has_platform)
    if breaks and platform_in_tray is None:
        raise GtampImportError(f"{src}: inconsistent subgoals (facts: a resting object may only move when "
                               f"grasped, up to the benchmark's precision {SUBGOAL_PRECISION:g}): "
                               + "; ".join(breaks))
    if breaks:
        warnings.append(f"intermediate subgoals not used (start and goal are s0 and s{k_count - 1}; the "
                        "placements between come from the demonstration relative to the platform): "
                        + "; ".join(breaks))

    # Supports: furniture everywhere; the robot platform at the start and the goal, where its pose
    # is the one of the robot's start configuration.
    furniture_supports: dict[str, list[ContactSurface]] = {
        p.name: list(p.surfaces) for p in pieces if p.surfaces}
    platform_pose = _platform_pose(our_robots) if has_platform else None
    end_supports = dict(furniture_supports)
    if platform_pose is not None:
        end_supports[ROBOT_PLATFORM] = [_platform_surface().in_frame(platform_pose)]

    demo = _demonstration(recording, names, name, platform_in_tray)
    from_demo = (_platform_placements(recording, demo, names, types, runs, picks, furniture_supports, warnings)
                 if platform_in_tray is not None else {})

    # Per object: s0, then the subgoal right after each of its grasps (s_{2j+1}); the last one is
    # s_{K-1}. Subgoals are kept exactly; each must pass the benchmark's placement test.
    placements: dict[int, list[Placement]] = {o: [] for o in range(len(names))}
    infos: list[PlacementInfo] = []
    problems: list[str] = []
    wanted = [(o, 0, None) for o in range(len(names))] + [(picks[j], 2 * j + 1, j) for j in range(len(runs))]
    for o, k, grasp in sorted(wanted, key=lambda w: (w[0], w[1])):
        if (o, grasp) in from_demo:
            placement, info = from_demo[(o, grasp)]
            placements[o].append(placement)
            infos.append(info)
            continue
        if platform_in_tray is not None and k not in (0, k_count - 1):
            k = k_count - 1  # the object's last grasp ends at the goal (see _platform_placements)
        pose = subgoals[o][k]
        at_end = k in (0, k_count - 1)
        supports = end_supports if at_end else furniture_supports
        placed, best = _placed_match(types[o], pose, supports)
        if placed is None:
            detail = (f"nearest: face {best.face_index} on {best.support} at "
                      f"{best.min_height * 1000:.2f}..{best.max_height * 1000:.2f} mm, the benchmark's band is "
                      "-0.1..2 mm" if best else "no contact face lies over any support surface")
            if has_platform and platform_pose is None:
                detail += "; objects on the robot platform need a robot with a platform (kmr_iiwa)"
            problems.append(f"{names[o]} at subgoal {k} rests on no support ({detail})")
            continue
        local = pose
        if placed.support == ROBOT_PLATFORM:
            local = platform_pose.inverse() * pose
        placements[o].append(Placement(placed.support, local))
        infos.append(PlacementInfo(names[o], k, placed.support, placed.surface_name, placed.face_index,
                                   placed.min_height, placed.max_height))
    if problems:
        raise GtampImportError(f"{src}: " + "; ".join(problems))
    on_platform = any(p.support == ROBOT_PLATFORM for ps in placements.values() for p in ps)
    if on_platform:
        without = [r for r in our_robots if robot_spec(r).platform_link is None]
        if without:
            raise GtampImportError(f"{src}: objects rest on the robot platform; robot(s) "
                                   f"{', '.join(without)} have none (use kmr_iiwa poses only)")

    if platform_in_tray is not None:
        t = platform_in_tray.translation
        warnings.append(f"tray row(s) {[recording.object_ids[i] for i in recording.tray_rows]} are the robot "
                        f"platform proxy: the bag carries the first as '{ROBOT_PLATFORM}', moved by "
                        f"({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}) m in its frame onto the platform surface")
    offsets = {}
    for o, oid in enumerate(names):
        first, last = demo.poses[o, 0, :3], demo.poses[o, -1, :3]
        offsets[oid] = (float(np.linalg.norm(first - subgoals[o][0].translation)),
                        float(np.linalg.norm(last - subgoals[o][-1].translation)))

    task = Task(
        name=name,
        description=description or (f"GuidedTAMPBenchmark recording {Path(src).name}: "
                                    f"{len(names)} object(s), {len(runs)} grasp(s)"),
        furniture=furniture_specs,
        objects=[ObjectSpec(names[o], objects[o][1], tuple(placements[o])) for o in range(len(names))],
        sequence=[names[p] for p in picks],
        robots=our_robots,
        default_robot=next(iter(our_robots)),
        demonstration=None,
        robot_start_q={r: benchmark_start_q(r) for r in our_robots},
        # The subgoals are exact and the benchmark's checker compares against them: plan between
        # them, the recording gives the in-hand motion only.
        key_poses="task",
        segmentation=dict(RECORDING_SEGMENTATION),
    )
    return ImportResult(task, demo, infos, offsets, warnings)


def check_start_goal(task: Any) -> list[PoseCheck]:
    """Collisions of the start and the goal state (robot at its start q) for every robot base pose."""
    from demo_planner_ros.scene.scene import Scene

    out = []
    for robot, poses in task.robots.items():
        for pose_id in range(len(poses)):
            scene = Scene(task, robot, pose_id)
            q = scene.start_configuration()
            out.append(PoseCheck(robot, pose_id, scene.checker(0).collisions(q),
                                 scene.checker(scene.num_stages - 1).collisions(q)))
    return out


def import_gtamp(demo_path: str | Path, robot_pose_files: Mapping[str, str | Path], name: str,
                 out_dir: str | Path, description: str | None = None, check: bool = True,
                 bag_dir: str | Path | None = None) -> ImportResult:
    """Import a recording and write out_dir/name.yaml + (bag_dir or out_dir)/name.mcap (the bag
    referenced relatively).

    The YAML is read back with `load_task` (the returned task is the loaded one) and, with `check`,
    every robot base pose's start and goal state is collision-checked (`pose_checks`; colliding
    ones also become warnings: pose ids stay aligned with the benchmark's, so none is dropped)."""
    from demo_planner_ros.demonstration.mcap_io import write_demonstration_bag
    from demo_planner_ros.scene.task import load_task, save_task

    if not name or "/" in name or name in (".", ".."):
        raise GtampImportError(f"bad task name {name!r} (used as the file name)")
    recording = read_recording(demo_path)
    robots = {robot_name(r): read_robot_poses(p) for r, p in robot_pose_files.items()}
    if len(robots) != len(robot_pose_files):
        raise GtampImportError("a robot is given twice (kuka_iiwa and iiwa are the same robot)")
    result = import_recording(recording, robots, name, description)
    out = Path(out_dir)
    yaml_path, bag_path = out / f"{name}.yaml", Path(bag_dir or out) / f"{name}.mcap"
    write_demonstration_bag(bag_path, result.demonstration, task=name)
    result.task.demonstration = bag_path.resolve()
    save_task(result.task, yaml_path)
    result.task = load_task(yaml_path)
    result.yaml_path, result.bag_path = yaml_path, bag_path
    if check:
        result.pose_checks = check_start_goal(result.task)
        for c in result.pose_checks:
            for what, pairs in (("start", c.start_collisions), ("goal", c.goal_collisions)):
                if pairs:
                    shown = ", ".join(f"{a}-{b}" for a, b in pairs[:4])
                    result.warnings.append(f"{c.robot} pose {c.pose_id}: {what} state collides ({shown})")
    return result
