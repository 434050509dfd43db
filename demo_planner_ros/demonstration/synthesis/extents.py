"""Where a shape reaches: point sets whose convex hull is the shape, and boxes around them (what the
route planner measures heights, overhangs and corridors with)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo_planner_ros.demonstration.synthesis.params import SynthesisError
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.types import ObjectType, Shape


def shape_points(shape: Shape) -> np.ndarray:
    """Points whose convex hull is the shape (exact for boxes, convex models and the 24-gon prism
    coal builds)."""
    s = shape.size
    if shape.kind == "convex":
        local = convex_model(shape.model).vertices
    elif shape.kind == "box":
        signs = np.array([(i, j, k) for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        local = signs * np.asarray(s) / 2
    elif shape.kind in ("elliptic_prism", "cylinder", "capsule"):
        a, b, length = (s[0], s[1], s[2]) if shape.kind == "elliptic_prism" else (s[0], s[0], s[1])
        t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
        half = length / 2 + (s[0] if shape.kind == "capsule" else 0.0)
        local = np.concatenate([np.c_[ring, np.full(24, -half)], np.c_[ring, np.full(24, half)]])
        if shape.kind != "elliptic_prism":
            local[:, :2] /= np.cos(np.pi / 24)  # circumscribe: the points must enclose the circle
    elif shape.kind == "sphere":
        local = np.concatenate([np.eye(3), -np.eye(3)]) * s[0]
    else:
        raise SynthesisError(f"shape {shape.name}: unsupported kind {shape.kind}")
    return local @ shape.placement.rotation.T + shape.placement.translation


def object_points(obj: ObjectType) -> np.ndarray:
    return np.concatenate([shape_points(s) for s in obj.shapes])


def extent(points: np.ndarray, rotation: np.ndarray, direction: np.ndarray) -> float:
    """How far the object (points in its frame, turned by `rotation`) reaches along `direction`."""
    return float((points @ rotation.T @ direction).max())


@dataclass(frozen=True)
class Box:
    """World AABB of a shape, with its owner."""

    owner: str
    lo: np.ndarray
    hi: np.ndarray


def aabb(owner: str, points_world: np.ndarray) -> Box:
    return Box(owner, points_world.min(axis=0), points_world.max(axis=0))


def segment_box_distance_2d(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Distance in the xy plane between segment ab and the rectangle [lo, hi] (sampled, exact enough)."""
    t = np.linspace(0.0, 1.0, 65)[:, None]
    p = a[None, :2] + t * (b[:2] - a[:2])[None, :]
    d = np.maximum(np.maximum(lo[None, :2] - p, p - hi[None, :2]), 0.0)
    return float(np.linalg.norm(d, axis=1).min())
