"""Where `package://` and `file://` URIs of a robot description point, the way ROS resolves them.

`package://NAME/rest` is `<dir>/NAME/rest` for the first directory that holds NAME among, in order:
the description's mesh paths, the process's (`--mesh-path`, `add_mesh_paths`), `<prefix>/share` of
every AMENT_PREFIX_PATH entry (ROS 2), every ROS_PACKAGE_PATH entry and its parent (ROS 1 lists
package folders themselves), and the example-robot-data wheel's `share` (our built-in robots'
meshes). `file://` URIs and plain paths are file paths; relative ones are taken from `base_dir`
(the description's folder).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from demo_planner_ros.scene.robot_models import example_robot_data_share


class UnresolvedUriError(ValueError):
    """A URI that names no existing file."""


# Folders given once for the whole process (a command's --mesh-path), searched after a
# description's own mesh paths.
_PROCESS_MESH_PATHS: list[Path] = []


def add_mesh_paths(paths: Sequence[str | os.PathLike]) -> None:
    _PROCESS_MESH_PATHS.extend(Path(p).resolve() for p in paths)


def package_dirs(mesh_paths: Sequence[str | os.PathLike] = ()) -> list[Path]:
    """Directories that may hold ROS packages, in search order (existing ones only, no repeats)."""
    dirs: list[Path] = [Path(p) for p in mesh_paths] + list(_PROCESS_MESH_PATHS)
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry:
            dirs += [Path(entry), Path(entry).parent]
    try:
        dirs.append(example_robot_data_share())
    except FileNotFoundError:
        pass
    out: list[Path] = []
    for d in dirs:
        if d not in out and d.is_dir():
            out.append(d)
    return out


def resolve_uri(uri: str, mesh_paths: Sequence[str | os.PathLike] = (), base_dir: Path | None = None) -> Path:
    """The existing file a URI names; UnresolvedUriError saying where it looked otherwise."""
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].partition("/")
        searched = package_dirs(mesh_paths)
        for d in searched:
            candidate = d / package / rest
            if candidate.is_file():
                return candidate
        where = ", ".join(str(d) for d in searched) or "nowhere (no AMENT_PREFIX_PATH, ROS_PACKAGE_PATH or --mesh-path)"
        raise UnresolvedUriError(f"{uri}: package {package!r} has no file {rest!r} in {where}")
    path = Path(uri.removeprefix("file://"))
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise UnresolvedUriError(f"{uri}: no such file ({path})")
    return path
