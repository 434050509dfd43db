"""Task files: a YAML description of furniture, movable objects, their placements and robot base poses.

A task is data only; `scene.Scene` turns it into kinematics and collision geometry. Every field error
raises `TaskError` naming the field by its path in the file (e.g. `objects[1].placements[0].pose.xyz`).

Format (see config/tasks/*.yaml):

    name: shelf_2
    description: ...
    demonstration: ../../bags/shelf_2.mcap      # relative to this file
    default_robot: panda
    furniture:
      - {id: table, type: table, pose: {xyz: [...], quat_xyzw: [...]}, params: {desk_size: [...]}}
      - id: bench                        # furniture of one's own: a mesh + an SRDF with HPP <contact>
        type: my_bench                   #   supports (scene.mesh_furniture); type names its kind
        mesh: meshes/bench.obj           # OBJ, STL or DAE, relative to this file
        srdf: srdf/bench.srdf
        scale: 1.0                       # optional: the mesh's unit
        pose: {xyz: [...], quat_xyzw: [...]}
    objects:
      - id: cracker_box
        type: YCBV_02
        placements:                      # start, any intermediate ones, goal
          - {support: table, pose: {xyz: [...], quat_xyzw: [...]}}
    sequence: [cracker_box, ...]         # optional pick order; default: each object in turn
    robots:
      panda: {base_poses: [{xyz: [...], quat_xyzw: [...]}, ...]}
      my_arm:                            # a robot of one's own: its description (see scene.description)
        robot: ../robots/my_arm.yaml     # a robot YAML (relative to this file), or the same keys inline:
                                         # {urdf: ..., srdf: ..., franka_hand: {flange: ..., pose: ...}}
        sampling: {x: [min, max], y: [...], z: [...], yaw: [...]}    # for `demo-planner sample-poses`
        base_poses: []

A placement whose support is `robot_platform` (the KMR's top) gives its pose in the platform link frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import pinocchio as pin
import yaml

from demo_planner_ros.bounded_yaml import YamlBoundError, load_yaml
from demo_planner_ros.geometry import PoseError, pose_from_dict, pose_to_dict
from demo_planner_ros.input_files import MAX_TASK_BYTES, InputFileError, path_exists, read_regular_file
from demo_planner_ros.scene.description import DescriptionError, description_from_dict, load_robot_yaml
from demo_planner_ros.scene.objects import register_object_type
from demo_planner_ros.scene.robots import canonical_robot_name, known_robot_names, register_robot, robot_spec

ROBOT_PLATFORM = "robot_platform"
KEY_POSE_SOURCES = ("demonstration", "task")


def _tasks_dir() -> Path:
    """config/tasks of the source tree, else of the installed package's share folder (colcon)."""
    source = Path(__file__).resolve().parents[2] / "config" / "tasks"
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("demo_planner_ros")) / "config" / "tasks"
    except Exception:  # noqa: BLE001 - no ament index: only explicit paths work
        return source


TASKS_DIR = _tasks_dir()


class TaskError(ValueError):
    """A task file that cannot be used; the message names the offending field."""


@dataclass(frozen=True)
class FurnitureSpec:
    id: str
    type: str
    pose: pin.SE3
    params: dict[str, Any]
    # Furniture of one's own: {mesh, srdf, scale} as written (paths relative to the task file).
    model: dict[str, Any] | None = None


@dataclass(frozen=True)
class Placement:
    """An object resting on `support` (a furniture id or `robot_platform`) at `pose`."""

    support: str
    pose: pin.SE3

    @property
    def on_robot(self) -> bool:
        return self.support == ROBOT_PLATFORM


@dataclass(frozen=True)
class ObjectSpec:
    id: str
    type: str
    placements: tuple[Placement, ...]
    # An object of one's own: {mesh, srdf, scale} as written (paths relative to the task file).
    model: dict[str, Any] | None = None


@dataclass
class Task:
    name: str
    description: str
    furniture: list[FurnitureSpec]
    objects: list[ObjectSpec]
    sequence: list[str]
    robots: dict[str, list[pin.SE3]]
    default_robot: str
    demonstration: Path | None
    source: Path | None = None
    robot_start_q: dict[str, list[float]] = field(default_factory=dict)
    # Region base poses are drawn from by `demo-planner sample-poses`: x, y, z, yaw -> [min, max].
    robot_sampling: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    # Where the planner's placement stages come from: "demonstration" (segmented from the bag,
    # snapped onto supports) or "task" (these placements; the bag only gives the in-hand motion and
    # the pick order). Imported benchmark recordings use "task": their subgoals are exact.
    key_poses: str = "demonstration"
    # The carries go through passages only a straight slide between the two placements gets through
    # (the tunnel): a base pose qualifies only if the gripper can carry the object along that line.
    straight_carries: bool = False
    # Overrides of demonstration.segmentation.SegmentationParams for this task's demonstrations, e.g.
    # an imported benchmark recording whose hand contacts are curated (no debouncing). A planner
    # configuration's own segmentation settings win over them (`PlannerConfig.segmentation_for`).
    segmentation: dict[str, float] = field(default_factory=dict)
    # Robots of one's own: the `robot:` entry as written (a robot YAML path or a mapping), by name.
    robot_descriptions: dict[str, Any] = field(default_factory=dict)

    @property
    def object_ids(self) -> list[str]:
        return [o.id for o in self.objects]

    def object(self, object_id: str) -> ObjectSpec:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise KeyError(f"task {self.name} has no object {object_id!r} (objects: {', '.join(self.object_ids)})")

    def stages(self) -> list[dict[str, Placement]]:
        """Placement of every object before the first pick and after each pick of `sequence`."""
        index = {o.id: 0 for o in self.objects}
        current = {o.id: o.placements[0] for o in self.objects}
        stages = [dict(current)]
        for object_id in self.sequence:
            index[object_id] += 1
            current[object_id] = self.object(object_id).placements[index[object_id]]
            stages.append(dict(current))
        return stages

    def base_poses(self, robot: str) -> list[pin.SE3]:
        if robot not in self.robots:
            known = "" if robot in known_robot_names() else f"; known robots: {', '.join(known_robot_names())}"
            raise TaskError(f"task {self.name}: robot {robot!r} is not set up for this task "
                            f"(robots of this task: {', '.join(self.robots)}{known})")
        if not self.robots[robot]:
            raise TaskError(f"task {self.name}: robot {robot} has no stored base poses yet "
                            f"(run `demo-planner sample-poses --task {self.name} --robot {robot} --write`)")
        return self.robots[robot]

    def to_dict(self) -> dict:
        """The YAML form (inverse of `task_from_dict`)."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        if self.demonstration is not None:
            demo = self.demonstration
            if self.source is not None:
                try:
                    demo = Path(_relative(self.demonstration, self.source.parent))
                except ValueError:
                    pass
            out["demonstration"] = str(demo)
        out["default_robot"] = self.default_robot
        if self.key_poses != "demonstration":
            out["key_poses"] = self.key_poses
        if self.straight_carries:
            out["straight_carries"] = True
        if self.segmentation:
            out["segmentation"] = dict(self.segmentation)
        out["furniture"] = [
            {"id": f.id, "type": f.type, **(f.model or {}), "pose": pose_to_dict(f.pose), "params": dict(f.params)}
            for f in self.furniture
        ]
        out["objects"] = [
            {"id": o.id, "type": o.type, **(o.model or {}),
             "placements": [{"support": p.support, "pose": pose_to_dict(p.pose)} for p in o.placements]}
            for o in self.objects
        ]
        out["sequence"] = list(self.sequence)
        out["robots"] = {}
        for name, poses in self.robots.items():
            entry: dict[str, Any] = {}
            if name in self.robot_descriptions:
                entry["robot"] = self.robot_descriptions[name]
            if name in self.robot_sampling:
                entry["sampling"] = {k: list(v) for k, v in self.robot_sampling[name].items()}
            entry["base_poses"] = [pose_to_dict(p) for p in poses]
            if name in self.robot_start_q:
                entry["start_q"] = list(self.robot_start_q[name])
            out["robots"][name] = entry
        return out


def _relative(path: Path, base: Path) -> str:
    import os

    return os.path.relpath(path.resolve(), base.resolve())


def _require(d: Any, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if not isinstance(d, dict):
        raise TaskError(f"{where}: expected a mapping")
    if key not in d:
        raise TaskError(f"{where}.{key}: missing field" if where else f"{key}: missing field")
    value = d[key]
    if not isinstance(value, kind):
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise TaskError(f"{(where + '.') if where else ''}{key}: expected {names}, got {type(value).__name__}")
    return value


def _sampling_region(d: Any, where: str) -> dict[str, list[float]]:
    if not isinstance(d, dict):
        raise TaskError(f"{where}: expected a mapping of x, y, z, yaw to [min, max]")
    out = {}
    for key in ("x", "y", "z", "yaw"):
        bounds = d.get(key)
        if (not isinstance(bounds, list) or len(bounds) != 2
                or not all(isinstance(b, (int, float)) for b in bounds) or bounds[0] > bounds[1]):
            raise TaskError(f"{where}.{key}: expected [min, max]")
        out[key] = [float(b) for b in bounds]
    return out


def _pose(d: Any, where: str) -> pin.SE3:
    try:
        return pose_from_dict(d, where)
    except (PoseError, TypeError, ValueError) as exc:
        raise TaskError(f"{where}: bad pose: {exc}") from None


TOP_KEYS = ("name", "description", "demonstration", "default_robot", "key_poses", "straight_carries",
            "segmentation", "furniture", "objects", "sequence", "robots")
FURNITURE_KEYS = ("id", "type", "pose", "params", "mesh", "srdf", "scale")
OBJECT_KEYS = ("id", "type", "placements", "mesh", "srdf", "scale")
PLACEMENT_KEYS = ("support", "pose")
ROBOT_KEYS = ("robot", "sampling", "base_poses", "start_q")


def _known_keys(d: Any, keys: tuple[str, ...], where: str) -> None:
    """TaskError naming the first key of mapping `d` that the schema does not have."""
    if isinstance(d, dict):
        for key in d:
            if key not in keys:
                name = f"{where}.{key}" if where else str(key)
                raise TaskError(f"{name}: unknown key (known: {', '.join(keys)})")


def _mesh_entry(d: dict, where: str, source: Path | None) -> tuple[dict[str, Any], dict[str, Path], float]:
    """(the `mesh` + `srdf` [+ `scale`] entry as written, the two paths resolved, the scale)."""
    base = source.parent if source is not None else Path.cwd()
    entry: dict[str, Any] = {}
    for key in ("mesh", "srdf"):
        value = _require(d, key, where, str)
        entry[key] = value
    scale = d.get("scale", 1.0)
    if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not scale > 0:
        raise TaskError(f"{where}.scale: expected a positive number (e.g. 0.001 for a mesh in mm), got {scale!r}")
    if "scale" in d:
        entry["scale"] = scale
    paths = {k: Path(entry[k]) if Path(entry[k]).is_absolute() else base / entry[k] for k in ("mesh", "srdf")}
    return entry, paths, float(scale)


def _mesh_object_type(o: dict, where: str, source: Path | None) -> dict[str, Any]:
    """Register an object of one's own (`mesh` + `srdf` [+ `scale`]); its entry as written."""
    from demo_planner_ros.scene.mesh_objects import ObjectModelError, mesh_object_cached

    entry, paths, scale = _mesh_entry(o, where, source)
    try:
        made = mesh_object_cached(_require(o, "type", where, str), str(paths["mesh"]), str(paths["srdf"]), scale)
    except ObjectModelError as exc:
        raise TaskError(f"{where}: {exc}") from None
    register_object_type(made.object_type)
    return entry


def _mesh_furniture_kind(f: dict, where: str, source: Path | None) -> dict[str, Any]:
    """Register furniture of one's own (`mesh` + `srdf` with its <contact> supports [+ `scale`])
    as the furniture kind its `type` names; its entry as written."""
    from demo_planner_ros.scene.furniture import register_furniture_kind
    from demo_planner_ros.scene.mesh_furniture import mesh_furniture_cached
    from demo_planner_ros.scene.mesh_objects import ObjectModelError

    entry, paths, scale = _mesh_entry(f, where, source)
    if f.get("params"):
        raise TaskError(f"{where}.params: a mesh furniture takes none (its shape is the mesh)")
    kind = _require(f, "type", where, str)
    try:
        made = mesh_furniture_cached(kind, str(paths["mesh"]), str(paths["srdf"]), scale)
        register_furniture_kind(kind, made.piece)
    except (ObjectModelError, ValueError) as exc:
        raise TaskError(f"{where}: {exc}") from None
    return entry


def task_from_dict(data: Any, source: Path | None = None) -> Task:
    """Validate a parsed task file; raises TaskError naming the first bad field."""
    if not isinstance(data, dict):
        raise TaskError("task file: expected a mapping at the top level")
    _known_keys(data, TOP_KEYS, "")
    name = _require(data, "name", "", str)
    description = str(data.get("description", ""))

    furniture = []
    for i, f in enumerate(_require(data, "furniture", "", list)):
        where = f"furniture[{i}]"
        _known_keys(f, FURNITURE_KEYS, where)
        model = _mesh_furniture_kind(f, where, source) if isinstance(f, dict) and ("mesh" in f or "srdf" in f) else None
        furniture.append(FurnitureSpec(
            id=_require(f, "id", where, str), type=_require(f, "type", where, str),
            pose=_pose(_require(f, "pose", where, dict), f"{where}.pose"),
            params=dict(f.get("params") or {}), model=model))
    furniture_ids = [f.id for f in furniture]
    if len(set(furniture_ids)) != len(furniture_ids):
        raise TaskError("furniture: ids must be unique")

    objects = []
    for i, o in enumerate(_require(data, "objects", "", list)):
        where = f"objects[{i}]"
        _known_keys(o, OBJECT_KEYS, where)
        model = _mesh_object_type(o, where, source) if isinstance(o, dict) and ("mesh" in o or "srdf" in o) else None
        placements = []
        raw_placements = _require(o, "placements", where, list)
        if len(raw_placements) < 2:
            raise TaskError(f"{where}.placements: needs at least a start and a goal placement")
        for k, p in enumerate(raw_placements):
            pw = f"{where}.placements[{k}]"
            _known_keys(p, PLACEMENT_KEYS, pw)
            support = _require(p, "support", pw, str)
            if support != ROBOT_PLATFORM and support not in furniture_ids:
                raise TaskError(f"{pw}.support: unknown support {support!r} "
                                f"(furniture ids: {', '.join(furniture_ids)}, or {ROBOT_PLATFORM})")
            placements.append(Placement(support, _pose(_require(p, "pose", pw, dict), f"{pw}.pose")))
        objects.append(ObjectSpec(_require(o, "id", where, str), _require(o, "type", where, str),
                                  tuple(placements), model))
    if not objects:
        raise TaskError("objects: a task needs at least one object")
    object_ids = [o.id for o in objects]
    if len(set(object_ids)) != len(object_ids):
        raise TaskError("objects: ids must be unique")

    if "sequence" in data:
        sequence = _require(data, "sequence", "", list)
        for k, s in enumerate(sequence):
            if s not in object_ids:
                raise TaskError(f"sequence[{k}]: unknown object {s!r} (objects: {', '.join(object_ids)})")
        for o in objects:
            moves = sum(1 for s in sequence if s == o.id)
            if moves != len(o.placements) - 1:
                raise TaskError(f"sequence: object {o.id} is picked {moves} times but has "
                                f"{len(o.placements)} placements (needs {len(o.placements) - 1} picks)")
    else:
        sequence = [o.id for o in objects for _ in range(len(o.placements) - 1)]

    robots: dict[str, list[pin.SE3]] = {}
    start_q: dict[str, list[float]] = {}
    sampling: dict[str, dict[str, list[float]]] = {}
    descriptions: dict[str, Any] = {}
    for robot_name, entry in _require(data, "robots", "", dict).items():
        where = f"robots.{robot_name}"
        _known_keys(entry, ROBOT_KEYS, where)
        if isinstance(entry, dict) and "robot" in entry:
            _register_task_robot(str(robot_name), entry["robot"], source, f"{where}.robot")
            descriptions[str(robot_name)] = entry["robot"]
        try:
            robot = canonical_robot_name(str(robot_name))
        except ValueError as exc:
            raise TaskError(f"{where}: {exc}") from None
        poses = _require(entry, "base_poses", where, list)
        if "sampling" in entry:
            sampling[robot] = _sampling_region(entry["sampling"], f"{where}.sampling")
        if not poses and robot not in sampling:
            raise TaskError(f"{where}.base_poses: needs at least one pose (or a sampling region "
                            "for `demo-planner sample-poses`)")
        robots[robot] = [_pose(p, f"{where}.base_poses[{k}]") for k, p in enumerate(poses)]
        if "start_q" in entry:
            q, dof = entry["start_q"], len(robot_spec(robot).start_q)
            if not isinstance(q, list) or len(q) != dof:
                raise TaskError(f"{where}.start_q: expected {dof} joint values")
            start_q[robot] = [float(v) for v in q]
    if not robots:
        raise TaskError("robots: a task needs at least one robot")
    default_robot = str(data.get("default_robot", next(iter(robots))))
    if default_robot not in robots:
        raise TaskError(f"default_robot: {default_robot!r} is not one of the task's robots "
                        f"({', '.join(robots)}; known robots: {', '.join(known_robot_names())})")

    key_poses = str(data.get("key_poses", "demonstration"))
    if key_poses not in KEY_POSE_SOURCES:
        raise TaskError(f"key_poses: {key_poses!r} is not one of {', '.join(KEY_POSE_SOURCES)}")

    segmentation = data.get("segmentation") or {}
    if not isinstance(segmentation, dict):
        raise TaskError(f"segmentation: expected a mapping of segmentation parameters, got {segmentation!r}")
    segmentation_params(segmentation)  # refuses unknown names and bad values now, not at plan time

    demonstration = None
    if data.get("demonstration"):
        demonstration = Path(str(data["demonstration"]))
        if not demonstration.is_absolute() and source is not None:
            demonstration = (source.parent / demonstration).resolve()
    return Task(name=name, description=description, furniture=furniture, objects=objects,
                sequence=list(sequence), robots=robots, default_robot=default_robot,
                demonstration=demonstration, source=source, robot_start_q=start_q, robot_sampling=sampling,
                key_poses=key_poses, straight_carries=bool(data.get("straight_carries", False)),
                segmentation=dict(segmentation), robot_descriptions=descriptions)


def _register_task_robot(name: str, entry: Any, source: Path | None, where: str) -> None:
    """Register a task's own robot from its `robot:` entry (TaskError naming the key)."""
    base = source.parent if source is not None else Path.cwd()
    try:
        if isinstance(entry, str):
            description = load_robot_yaml(Path(entry) if Path(entry).is_absolute() else base / entry, name=name)
        elif isinstance(entry, dict):
            description = description_from_dict({**entry, "name": name}, base, where)
        else:
            raise TaskError(f"{where}: expected a robot YAML path or a mapping with urdf (and srdf, franka_hand)")
        register_robot(description)
    except DescriptionError as exc:
        raise TaskError(f"{where}: {exc}" if not str(exc).startswith(where) else str(exc)) from None


def segmentation_params(overrides: dict[str, Any]):
    """SegmentationParams with a task's overrides (TaskError naming a bad one)."""
    # Here, not at the top: demonstration.segmentation imports this module (ROBOT_PLATFORM).
    from demo_planner_ros.demonstration.segmentation import SegmentationParams

    known = {f.name for f in fields(SegmentationParams)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise TaskError(f"segmentation: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    try:
        return SegmentationParams(**overrides)
    except TypeError as exc:
        raise TaskError(f"segmentation: {exc}") from None
    except ValueError as exc:   # names the setting already (segmentation.NAME)
        raise TaskError(str(exc)) from None


def bundled_task_names() -> list[str]:
    return sorted(p.stem for p in TASKS_DIR.glob("*.yaml"))


def resolve_task_path(name_or_path: str) -> Path:
    """A bundled task name (`shelf_2`) or a path to a YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or path_exists(candidate):
        if not path_exists(candidate):
            raise TaskError(f"task file {name_or_path} not found")
        return candidate
    bundled = TASKS_DIR / f"{name_or_path}.yaml"
    if "/" in name_or_path or not path_exists(bundled):
        raise TaskError(f"unknown task {name_or_path!r} (bundled tasks: {', '.join(bundled_task_names())})")
    return bundled


def load_task(name_or_path: str | Path) -> Task:
    path = resolve_task_path(str(name_or_path))
    try:
        data = load_yaml(read_regular_file("task", path, MAX_TASK_BYTES).decode("utf-8"), f"task: {path}")
    except (InputFileError, YamlBoundError) as exc:
        raise TaskError(str(exc)) from None
    except UnicodeDecodeError as exc:
        raise TaskError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except yaml.YAMLError as exc:
        raise TaskError(f"{path}: not valid YAML: {exc}") from None
    return task_from_dict(data, source=path.resolve())


class _PlainDumper(yaml.SafeDumper):
    """YAML without anchors/aliases: task files are read by people."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_PlainDumper, sort_keys=False, default_flow_style=None, width=110)


def save_task(task: Task, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    task.source = path.resolve()
    path.write_text(dump_yaml(task.to_dict()))
