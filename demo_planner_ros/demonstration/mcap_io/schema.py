"""The `ros2msg` schema text of DemoFrame, concatenated as rosbag2 writes it."""

from __future__ import annotations

import os
import re
import sys
from functools import cache
from pathlib import Path

from demo_planner_ros.demonstration.mcap_io.layout import DEMO_FRAME_TYPE

_SEPARATOR = "=" * 80
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring"})
_REPO_ROOT = Path(__file__).resolve().parents[3]

# Used only when no .msg file can be found (core installed without ROS): field lines of the Jazzy
# definitions, enough for any ros2msg parser.
EMBEDDED_MSGS = {
    "demo_planner_msgs/DemoFrame": (
        "std_msgs/Header header\nstring[] object_ids\ngeometry_msgs/Pose[] poses\n"
        "bool[] grasped\nfloat32[] confidence\n"),
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
}



def _share_dirs() -> list[Path]:
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs += [Path(sys.prefix) / "share", Path(sys.executable).parent.parent / "share",
             _REPO_ROOT / ".venv" / "share", Path("/opt/ros/jazzy/share")]
    return list(dict.fromkeys(dirs))


def _msg_text(type_name: str) -> str:
    """Text of a .msg file for `pkg/Name`: the repo's msg_schemas for our package, else a ROS share
    folder, else the embedded copy."""
    pkg, name = type_name.split("/")
    candidates = [_REPO_ROOT / "msg_schemas" / "msg" / f"{name}.msg"] if pkg == "demo_planner_msgs" else []
    candidates += [d / pkg / "msg" / f"{name}.msg" for d in _share_dirs()]
    for path in candidates:
        if path.is_file():
            return path.read_text()
    if type_name in EMBEDDED_MSGS:
        return EMBEDDED_MSGS[type_name]
    raise FileNotFoundError(f"no .msg definition found for {type_name}")


def _msg_dependencies(text: str, package: str) -> list[str]:
    """Sorted `pkg/Name` of the non-primitive field types (rosbag2 keeps them in a std::set)."""
    deps = set()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = re.split(r"[\s\[<]", line, maxsplit=1)[0]
        if ftype in _PRIMITIVE_TYPES:
            continue
        parts = ftype.split("/")
        deps.add(f"{parts[0]}/{parts[-1]}" if len(parts) > 1 else f"{package}/{ftype}")
    return sorted(deps)


@cache
def full_message_definition(type_name: str = DEMO_FRAME_TYPE) -> str:
    """The `ros2msg` concatenated definition, laid out as rosbag2's LocalMessageDefinitionSource does:
    the message text, then depth-first each dependency once as `\\n` + 80 `=` + `MSG: pkg/Name`."""
    pkg, *_, name = type_name.split("/")
    seen: set[str] = set()

    def expand(short: str) -> str:
        text = _msg_text(short)
        out = text
        for dep in _msg_dependencies(text, short.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{_SEPARATOR}\nMSG: {dep}\n" + expand(dep)
        return out

    return expand(f"{pkg}/{name}")
