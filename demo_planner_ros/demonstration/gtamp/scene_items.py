"""The recording's objects and furniture as ours (ids, types, constructor params), and the placement
test of a pose on its supports."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.gtamp.errors import GtampImportError
from demo_planner_ros.demonstration.gtamp.recording import GtampRecording
from demo_planner_ros.geometry import se3_from_matrix
from demo_planner_ros.scene.furniture import make_furniture
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.placement import find_supports
from demo_planner_ros.scene.task import FurnitureSpec
from demo_planner_ros.scene.types import ContactSurface, ObjectType

SUPPORTED_FURNITURE = ("table", "shelf", "tunnel")
SUPPORTED_OBJECTS = ("YCBV_02", "YCBV_03", "YCBV_05", "YCBV_12", "CUBOID_<lx>_<ly>_<lz>",
                     "TRAY_<sx>_<sy>_<sz> (robot platform proxy, dropped)")
OBJECT_NAMES = {"YCBV_02": "cracker_box", "YCBV_03": "sugar_box", "YCBV_05": "mustard_bottle",
                "YCBV_12": "bleach_cleanser"}


def unique_names(bases: Sequence[str]) -> list[str]:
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


def object_types(recording: GtampRecording) -> list[tuple[str, str]]:
    """(our id, our type id) per non-tray row, in row order."""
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
    return list(zip(unique_names(bases), types))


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


def furniture(recording: GtampRecording):
    """FurnitureSpec list (ids of ours) and the built pieces."""
    kinds = [f.strip().lower() for f in recording.furniture_ids]
    bad = [f"{f!r} (item {i})" for i, (f, k) in enumerate(zip(recording.furniture_ids, kinds))
           if k not in SUPPORTED_FURNITURE]
    if bad:
        raise GtampImportError(f"{recording.source}: unsupported furniture id(s) {', '.join(bad)}; "
                               f"supported furniture ids: {', '.join(SUPPORTED_FURNITURE)}")
    specs, pieces = [], []
    for i, (fid, kind) in enumerate(zip(unique_names(kinds), kinds)):
        where = f"{recording.source}: furniture {i} ({recording.furniture_ids[i]})"
        try:
            pose = se3_from_matrix(recording.furniture_poses[i], f"{where} pose")
            params = _plain(recording.furniture_params[i])
            pieces.append(make_furniture(kind, fid, pose, params))
        except ValueError as exc:
            raise GtampImportError(f"{where}: {exc}") from None
        specs.append(FurnitureSpec(fid, kind, pose, params))
    return specs, pieces


@dataclass
class PlacementInfo:
    object_id: str
    subgoal: int | None         # subgoal index, or None for a placement taken from the demonstration
    support: str
    surface: str
    face: int
    min_height: float           # m, contact-face vertex heights above the support plane
    max_height: float



def placed_match(obj: ObjectType, pose: pin.SE3, supports: Mapping[str, Sequence[ContactSurface]]):
    """(the first support match that passes the benchmark's placement test or None, the best match)."""
    matches = find_supports(obj, pose, supports) if supports else []
    placed = next((m for m in matches if m.placed), None)
    return placed, (matches[0] if matches else None)
