"""Reading a recording: a restricted unpickler (plain data and numpy arrays only, no code runs) and
the fields of a demonstration pickle that matter (facts sheet section 2.2), validated."""

from __future__ import annotations

import io
import pickle
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from demo_planner_ros.demonstration.gtamp.errors import GtampImportError

DEFAULT_FPS = 30.0
# The recordings' hand contacts are the benchmark's curated ones (its grasp count is K / 2), not raw
# detector output: segmentation takes them as they are. waiter_0 releases for 3 frames between two
# grasps and for the last 2 frames, which the default debouncing (5 frames) would merge away.
# The placements are the subgoals (key_poses: task): resting objects that drift in the raw frames
# (4-6 cm in shelf_1, shelf_2 and waiter_0) are reported, not refused.
RECORDING_SEGMENTATION = {"min_contact_frames": 1, "min_release_frames": 1, "refuse_resting_motion": False}
_REQUIRED_KEYS = ("object_ids", "objects_poses", "contacts", "furniture_ids", "furniture_poses",
                  "furniture_params")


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
        return [i for i, oid in enumerate(self.object_ids) if is_tray(oid)]

    @property
    def object_rows(self) -> list[int]:
        return [i for i, oid in enumerate(self.object_ids) if not is_tray(oid)]


def is_tray(object_id: str) -> bool:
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
    n_objects = sum(1 for oid in object_ids if not is_tray(oid))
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
