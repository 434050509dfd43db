"""Furniture of the guided_tamp_benchmark as world-frame boxes and support polygons (facts section 4).

Every builder takes the pose of the link that carries the pose in the benchmark URDF and returns a
`FurniturePiece` whose shapes and surfaces are already in the world frame. Shape names are the
benchmark's link names (the collision model prefixes the piece name); surface names are the
benchmark's contact names.

Benchmark geometry kept as is, on purpose:
- shelf with display_inside_shelf=False: the top board has no collision geometry (the URDF puts it
  outside a <collision> element), so the solid top is 2.25 cm below the `top_shelf_surface` plane;
- tunnel: no contact surfaces (objects inside rest on the table) and invisible blocking walls
  (`*_sideB`) that only carried objects collide with (`robot_ignored`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import points_in_polygon_2d, polygon_normal, se3_from_matrix, yaw_of
from demo_planner_ros.scene.types import ContactSurface, FurniturePiece, Passage, Shape

LEG_SIDE = 0.05
DESK_THICKNESS = 0.03
TUNNEL_WALL_SPAN = 10.0       # the blocking walls are 10 m planes (5 m each side)
BOX_MIN_HEIGHT = 1e-3         # a robot-base box thinner than this is not made
BOX_SUPPORT_TOLERANCE = 0.06  # a surface up to this far above the base still counts as its support


def _as_pose(pose: pin.SE3 | np.ndarray, what: str) -> pin.SE3:
    if isinstance(pose, pin.SE3):
        return pose.copy()
    return se3_from_matrix(np.asarray(pose, dtype=float), what)


def _box(name: str, size: Sequence[float], center: Sequence[float], pose: pin.SE3) -> Shape:
    return Shape(name, "box", tuple(float(s) for s in size),
                 pose * pin.SE3(np.eye(3), np.asarray(center, dtype=float)))


def _rectangle(x: tuple[float, float], y: tuple[float, float], z: float) -> np.ndarray:
    """Axis-aligned rectangle at height z, counter-clockwise seen from +z."""
    return np.array([(x[0], y[0], z), (x[1], y[0], z), (x[1], y[1], z), (x[0], y[1], z)])


def _surface(name: str, polygons: Iterable[np.ndarray], pose: pin.SE3) -> ContactSurface:
    return ContactSurface(name, tuple(polygons)).in_frame(pose)


def table(name: str, pose: pin.SE3 | np.ndarray, desk_size: Sequence[float] = (1.5, 1.1, 0.75),
          leg_display: bool = True) -> FurniturePiece:
    """Table whose frame origin is the centre of the top face (pose z = h puts the legs on the floor)."""
    pose = _as_pose(pose, f"table {name} pose")
    sx, sy, h = (float(v) for v in desk_size)
    if leg_display:
        lx, ly = sx / 2 - LEG_SIDE / 2, sy / 2 - LEG_SIDE / 2
        shapes = [_box("desk", (sx, sy, DESK_THICKNESS), (0, 0, -DESK_THICKNESS / 2), pose)]
        for i, (px, py) in enumerate(((lx, ly), (-lx, ly), (-lx, -ly), (lx, -ly)), start=1):
            shapes.append(_box(f"leg{i}", (LEG_SIDE, LEG_SIDE, h), (px, py, -h / 2), pose))
    else:
        shapes = [_box("desk", (sx, sy, h), (0, 0, -h / 2), pose)]
    surface = _surface("table_surface", [_rectangle((-sx / 2, sx / 2), (-sy / 2, sy / 2), 0.0)], pose)
    return FurniturePiece(name, "table", pose, tuple(shapes), (surface,))


def shelf(name: str, pose: pin.SE3 | np.ndarray, display_inside_shelf: bool = True) -> FurniturePiece:
    """Two-compartment shelf (opening towards local -x) or, with display_inside_shelf=False, a solid
    block; frame origin = the top surface plane at the board centre line."""
    pose = _as_pose(pose, f"shelf {name} pose")
    top = _rectangle((-0.21, 0.19), (-0.6, 0.6), 0.0)
    if display_inside_shelf:
        shapes = [
            _box("top_desk", (0.40, 1.20, 0.025), (-0.01, 0, -0.0125), pose),
            _box("box", (0.38, 1.20, 0.945), (0, 0, -0.8275), pose),
            _box("wall_left", (0.365, 0.02, 0.33), (-0.0075, -0.59, -0.19), pose),
            _box("wall_center", (0.365, 0.02, 0.33), (-0.0075, 0.0, -0.19), pose),
            _box("wall_right", (0.365, 0.02, 0.33), (-0.0075, 0.59, -0.19), pose),
            _box("wall_back", (0.015, 1.20, 0.33), (0.1825, 0, -0.19), pose),
        ]
        surfaces = (
            _surface("top_shelf_surface", [top], pose),
            _surface("inside_shelf_surface", [_rectangle((-0.19, 0.175), (0.01, 0.6), -0.355),
                                              _rectangle((-0.19, 0.175), (-0.6, -0.01), -0.355)], pose),
        )
    else:
        # Benchmark quirk kept: no collision for the top board in this variant.
        shapes = [_box("box", (0.38, 1.20, 1.28), (0, 0, -0.6625), pose)]
        surfaces = (_surface("top_shelf_surface", [top], pose),)
    return FurniturePiece(name, "shelf", pose, tuple(shapes), surfaces)


TUNNEL_BLOCKING_WALLS = frozenset({"left_sideB", "right_sideB", "top_sideB"})


def tunnel(name: str, pose: pin.SE3 | np.ndarray, lengths: Sequence[float],
           tunnel_walls_thickness: float, collision_walls_thickness: float) -> FurniturePiece:
    """Tunnel with free passage x in [-a/2, a/2], y in [-b/2, b/2], z in [0, c] (frame of `pose`),
    plus invisible walls of thickness w at |x| <= w/2 closing the rest of that plane (5 m each way)
    so that carried objects can only cross through the opening. The robot ignores those walls."""
    pose = _as_pose(pose, f"tunnel {name} pose")
    a, b, c = (float(v) for v in lengths)
    t, w = float(tunnel_walls_thickness), float(collision_walls_thickness)
    half_span = TUNNEL_WALL_SPAN / 2
    if c >= half_span:
        raise ValueError(f"tunnel {name}: clear height {c} m must be below {half_span} m")
    shapes = (
        _box("left_side", (a, t, c), (0, b / 2 + t / 2, c / 2), pose),
        _box("right_side", (a, t, c), (0, -(b / 2 + t / 2), c / 2), pose),
        _box("top_side", (a, b + 2 * t, t), (0, 0, c + t / 2), pose),
        _box("left_sideB", (w, TUNNEL_WALL_SPAN, TUNNEL_WALL_SPAN), (0, b / 2 + half_span, c / 2), pose),
        _box("right_sideB", (w, TUNNEL_WALL_SPAN, TUNNEL_WALL_SPAN), (0, -(b / 2 + half_span), c / 2), pose),
        _box("top_sideB", (w, b, half_span - c), (0, 0, (half_span + c) / 2), pose),
    )
    opening = Passage(pose * pin.SE3(np.eye(3), np.array([0.0, 0.0, c / 2])), (max(a, w) / 2, b / 2, c / 2))
    return FurniturePiece(name, "tunnel", pose, shapes, (), TUNNEL_BLOCKING_WALLS, opening)


def _height_at(polygon: np.ndarray, x: float, y: float) -> float | None:
    """Height of the polygon's plane at (x, y) if (x, y) lies inside its xy projection."""
    p = np.asarray(polygon, dtype=float)
    n = polygon_normal(p)
    if abs(n[2]) < 1e-9 or not points_in_polygon_2d(np.array([[x, y]]), p[:, :2])[0]:
        return None
    return float(p[0, 2] - (n[0] * (x - p[0, 0]) + n[1] * (y - p[0, 1])) / n[2])


def robot_base_box(robot_base_pose: pin.SE3 | np.ndarray, footprint_size: Sequence[float],
                   footprint_offset: Sequence[float],
                   surfaces: Iterable[ContactSurface | FurniturePiece] | Mapping[str, Iterable[ContactSurface]],
                   name: str = "robot_base_box",
                   support_tolerance: float = BOX_SUPPORT_TOLERANCE) -> FurniturePiece | None:
    """Box filling the gap between a lifted fixed-base robot and what lies under it (facts 4.4).

    The box top is the robot base plane; its bottom is the highest support surface whose xy
    projection contains the base origin and that is at most `support_tolerance` above the base
    (the benchmark data has bases up to 5.2 cm inside a covering surface), else the floor (z = 0).
    Unlike the benchmark, the result does not depend on the surfaces' order, and a box thinner than
    BOX_MIN_HEIGHT (the base sits on or inside a surface) is not made: returns None.
    """
    pose = _as_pose(robot_base_pose, "robot base pose")
    x, y, z = (float(v) for v in pose.translation)
    if isinstance(surfaces, Mapping):
        flat = [s for group in surfaces.values() for s in group]
    else:
        flat = []
        for s in surfaces:
            flat += list(s.surfaces) if isinstance(s, FurniturePiece) else [s]
    support = 0.0
    for s in flat:
        for polygon in s.polygons:
            h = _height_at(polygon, x, y)
            if h is not None and h <= z + support_tolerance:
                support = max(support, h)
    height = z - support
    if height < BOX_MIN_HEIGHT:
        return None
    fx, fy = (float(v) for v in footprint_size)
    ox, oy = (float(v) for v in footprint_offset)
    yaw = yaw_of(pose.rotation)
    rotation = pin.exp3(np.array([0.0, 0.0, yaw]))
    center = np.array([x, y, z - height / 2]) + rotation @ np.array([ox, oy, 0.0])
    box_pose = pin.SE3(rotation, center)
    return FurniturePiece(name, "box", box_pose, (Shape("box", "box", (fx, fy, height), box_pose),), ())


# ---------------------------------------------------------------------------------- dispatcher
def _bool(params: Mapping[str, Any], key: str, kind: str) -> bool:
    value = params[key]
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{kind} param {key!r} must be a bool, got {value!r}")
    return bool(value)


def _positive(value: Any, key: str, kind: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(value) or value <= 0:
        raise ValueError(f"{kind} param {key!r} must be a positive number (m), got {value!r}")
    return float(value)


def _triple(params: Mapping[str, Any], key: str, kind: str) -> tuple[float, float, float]:
    value = params[key]
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) != 3:
        raise ValueError(f"{kind} param {key!r} must be a list of 3 positive numbers (m), got {value!r}")
    return tuple(_positive(v, key, kind) for v in value)  # type: ignore[return-value]


# kind -> (required params, optional params with defaults)
FURNITURE_PARAMS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "table": (("desk_size",), {"leg_display": True}),
    "shelf": (("display_inside_shelf",), {}),
    "tunnel": (("lengths", "tunnel_walls_thickness", "collision_walls_thickness"), {"walls_display": True}),
}


# Kinds made at run time (furniture of one's own, `scene.mesh_furniture`): kind -> piece builder.
_REGISTERED: dict[str, Callable[[str, pin.SE3], FurniturePiece]] = {}


def register_furniture_kind(kind: str, build: Callable[[str, pin.SE3], FurniturePiece]) -> None:
    """Make `kind` a furniture kind built by `build(name, pose)` (no params); ValueError for the name
    of a built-in kind."""
    if kind.strip().lower() in FURNITURE_PARAMS:
        raise ValueError(f"furniture kind {kind!r} is a built-in one's ({', '.join(FURNITURE_PARAMS)}): "
                         "give the mesh another type name")
    _REGISTERED[kind] = build


def make_furniture(kind: str, name: str, pose: pin.SE3 | np.ndarray,
                   params: Mapping[str, Any] | None) -> FurniturePiece:
    """Build a piece from the benchmark's constructor arguments (`furniture_params` of a recording).

    kind: table | shelf | tunnel (case-insensitive), or a kind registered by a task's furniture of
    one's own (`register_furniture_kind`). Unknown kinds, unknown, missing or malformed params raise
    ValueError naming them. `walls_display` (tunnel) only changes the benchmark's rendering and is
    ignored.
    """
    if kind in _REGISTERED:
        if params:
            raise ValueError(f"{kind} {name}: a mesh furniture takes no params (got {', '.join(map(repr, params))})")
        return _REGISTERED[kind](name, _as_pose(pose, f"{kind} {name} pose"))
    key = str(kind).strip().lower()
    if key not in FURNITURE_PARAMS:
        raise ValueError(f"unknown furniture kind {kind!r} (one of {', '.join((*FURNITURE_PARAMS, *_REGISTERED))}, "
                         "or a mesh of one's own: mesh, srdf)")
    params = dict(params or {})
    required, optional = FURNITURE_PARAMS[key]
    unknown = sorted(set(params) - set(required) - set(optional))
    if unknown:
        raise ValueError(f"{key} {name}: unknown param(s) {', '.join(map(repr, unknown))} "
                         f"(allowed: {', '.join((*required, *optional))})")
    missing = [k for k in required if k not in params]
    if missing:
        raise ValueError(f"{key} {name}: missing param(s) {', '.join(map(repr, missing))}")
    params = {**optional, **params}
    if key == "table":
        return table(name, pose, _triple(params, "desk_size", key), _bool(params, "leg_display", key))
    if key == "shelf":
        return shelf(name, pose, _bool(params, "display_inside_shelf", key))
    _bool(params, "walls_display", key)
    return tunnel(name, pose, _triple(params, "lengths", key),
                  _positive(params["tunnel_walls_thickness"], "tunnel_walls_thickness", key),
                  _positive(params["collision_walls_thickness"], "collision_walls_thickness", key))
