"""Pictures of a demonstration: the scene in 3D and from above with each object's trajectory, and a
timeline of the contact flags.

Noisy poses are drawn as points, the ground truth (when the bag has it) as a line; grasp and
release keyframes are marked (from the truth, else from the debounced noisy flags). Furniture is
drawn as translucent boxes; the tunnel's invisible blocking walls are clipped to the view and drawn
fainter (red). A robot platform row (the tray of a waiter demonstration) is drawn by the path of its
surface centre (its link origin lies on the floor), with the tray outline and the task's on-tray
placements where it rests at the start and at the end. Uses the Agg backend: no display needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.segmentation import SegmentationParams, debounce
from demo_planner_ros.demonstration.synthesis import platform_surface, surface_centre
from demo_planner_ros.geometry import rotation_matrices, se3_of_xyzquat
from demo_planner_ros.scene.furniture import make_furniture
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.robots import ROBOT_NAMES, robot_spec
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Task, load_task
from demo_planner_ros.scene.types import FurniturePiece, Shape

_BOX_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))
_BOX_EDGES = ((0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7))
# Creases sharper than this are drawn (10 deg: a box's edges and a bottle's shoulders; 20 deg
# leaves 30 lines of the mustard bottle's 3900 edges).
OUTLINE_CREASE = np.radians(10.0)
_SIGNS = np.array([(i, j, k) for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def _box_corners(shape: Shape, view: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
    """World corners of a box shape, clipped (in its own frame) to the view box; None if outside."""
    half = np.asarray(shape.size) / 2
    lo, hi = -half, half.copy()
    r, t = shape.placement.rotation, shape.placement.translation
    if view is not None:
        corners = np.array([[view[k][0], view[m][1], view[n][2]] for k in (0, 1) for m in (0, 1) for n in (0, 1)])
        local = (corners - t) @ r
        lo, hi = np.maximum(lo, local.min(axis=0)), np.minimum(hi, local.max(axis=0))
        if np.any(hi <= lo):
            return None
    centre, size = (lo + hi) / 2, (hi - lo) / 2
    return (centre + _SIGNS * size) @ r.T + t


def _shape_outline(shape: Shape, pose_rotation: np.ndarray, pose_translation: np.ndarray) -> list[np.ndarray]:
    """Edges (each (2, 3)) of an object shape at a pose: a box, the creases of a convex model, or the
    prism of a bottle."""
    placement_r = pose_rotation @ shape.placement.rotation
    placement_t = pose_rotation @ shape.placement.translation + pose_translation
    if shape.kind == "convex":
        model = convex_model(shape.model)
        world = model.vertices @ placement_r.T + placement_t
        out = list(world[model.feature_edges(OUTLINE_CREASE)])
        lo, hi = model.vertices[:, 2].min(), model.vertices[:, 2].max()
        for fraction in (0.25, 0.5, 0.75):   # rings show a rounded body the creases miss
            ring = model.section(lo + fraction * (hi - lo)) @ placement_r.T + placement_t
            out += [np.stack([p, q]) for p, q in zip(ring, np.roll(ring, -1, axis=0))]
        return out
    if shape.kind == "box":
        c = (_SIGNS * np.asarray(shape.size) / 2) @ placement_r.T + placement_t
        return [c[[a, b]] for a, b in _BOX_EDGES]
    a, b, length = (shape.size[0], shape.size[1], shape.size[2]) if shape.kind == "elliptic_prism" else \
        (shape.size[0], shape.size[0], shape.size[-1])
    t = np.linspace(0, 2 * np.pi, 25)
    ring = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    out = []
    for z in (-length / 2, length / 2):
        pts = np.c_[ring, np.full(len(t), z)] @ placement_r.T + placement_t
        out += [pts[k:k + 2] for k in range(len(t) - 1)]
    for k in range(0, 24, 6):
        ends = np.array([[ring[k, 0], ring[k, 1], -length / 2], [ring[k, 0], ring[k, 1], length / 2]])
        out.append(ends @ placement_r.T + placement_t)
    return out


def _keyframes(demo: Demonstration, truth: Demonstration | None) -> list[tuple[int, float, np.ndarray, np.ndarray]]:
    """(object index, time, grasp pose, release pose) per grasp run (truth, else debounced noisy)."""
    source = truth if truth is not None else demo
    params = SegmentationParams()
    out = []
    for i in range(source.num_objects):
        flags = source.grasped[i] if truth is not None else debounce(
            source.grasped[i], params.min_contact_frames, params.min_release_frames)[0]
        for a, b in _runs(flags):
            valid = np.flatnonzero(np.all(np.isfinite(source.poses[i, a:b + 1]), axis=1))
            if valid.size == 0:
                continue
            out.append((i, float(source.times[a]), source.poses[i, a + valid[0]], source.poses[i, a + valid[-1]]))
    return out


def _platform_surface(task: Task | None):
    """The platform surface (link frame) a robot platform row stands for."""
    surface = platform_surface(task) if task is not None else None
    if surface is None:
        surface = next(robot_spec(n).platform_surface for n in ROBOT_NAMES
                       if robot_spec(n).platform_surface is not None)
    return surface


def _display_positions(demo: Demonstration, centre: np.ndarray | None) -> np.ndarray:
    """(n, T, 3) positions to draw: object origins; the platform row's surface centre."""
    out = demo.poses[..., :3].copy()
    if centre is not None and ROBOT_PLATFORM in demo.object_ids:
        j = demo.object_ids.index(ROBOT_PLATFORM)
        valid = np.all(np.isfinite(demo.poses[j]), axis=1)
        out[j, valid] += rotation_matrices(demo.poses[j, valid, 3:]) @ centre
    return out


def plot_demonstration(demo: Demonstration, out: str | Path, task: Task | str | None = None,
                       truth: Demonstration | None = None, title: str | None = None) -> Path:
    """Draw `demo` (and `truth`) over the task's furniture to a PNG file; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    task = load_task(task) if isinstance(task, (str, Path)) else task
    furniture: list[FurniturePiece] = [] if task is None else [
        make_furniture(f.type, f.id, f.pose, f.params) for f in task.furniture]
    colors = [plt.get_cmap("tab10")(k % 10) for k in range(demo.num_objects)]
    has_platform = ROBOT_PLATFORM in demo.object_ids
    surface = _platform_surface(task) if has_platform else None
    centre = None
    if surface is not None:
        centre = surface_centre(surface)
    shown = _display_positions(demo, centre)
    shown_truth = None if truth is None else _display_positions(truth, centre)

    # View box: trajectories, placements and the furniture that is not huge (the tunnel's 10 m walls).
    noisy = shown.reshape(-1, 3)
    noisy = noisy[np.all(np.isfinite(noisy), axis=1)]
    points = []
    if truth is not None:  # outliers of the noisy stream should not stretch the view
        ref = shown_truth.reshape(-1, 3)
        points.append(ref)
        noisy = noisy[np.all((noisy > ref.min(axis=0) - 0.3) & (noisy < ref.max(axis=0) + 0.3), axis=1)]
    points.append(noisy)
    for piece in furniture:
        for s in piece.shapes:
            if max(s.size) < 3.0:
                points.append(_box_corners(s, None))
    cloud = np.concatenate(points)
    lo, hi = cloud.min(axis=0) - 0.08, cloud.max(axis=0) + 0.08
    lo[2] = max(lo[2], min(0.5, float(np.nanmin(shown[..., 2])) - 0.3))  # legs down to the floor: cut
    view = (lo, hi)

    fig = plt.figure(figsize=(13, 9.5))
    grid = fig.add_gridspec(2, 2, height_ratios=[3.0, 1.0], width_ratios=[1.45, 1.0], hspace=0.15, wspace=0.22)
    ax3 = fig.add_subplot(grid[0, 0], projection="3d")
    ax2 = fig.add_subplot(grid[0, 1])
    axt = fig.add_subplot(grid[1, :])

    for piece in furniture:
        for s in piece.shapes:
            corners = _box_corners(s, view)
            if corners is None:
                continue
            invisible = s.name in piece.robot_ignored
            face = (0.85, 0.3, 0.3, 0.07) if invisible else (0.55, 0.45, 0.35, 0.13)
            edge = (0.8, 0.2, 0.2, 0.35) if invisible else (0.35, 0.3, 0.25, 0.6)
            ax3.add_collection3d(Poly3DCollection([corners[list(f)] for f in _BOX_FACES], facecolor=face,
                                                  edgecolor=edge, linewidths=0.5))
            xy = corners[:, :2]
            ax2.add_patch(Polygon(xy[_convex_hull_2d(xy)], closed=True, facecolor=face[:3] + (face[3] * 1.5,),
                                  edgecolor=edge, linewidth=0.6, linestyle="--" if invisible else "-"))

    # Objects at every placement of the task (thin outlines), trajectories, keyframes.
    if task is not None:
        for i, oid in enumerate(demo.object_ids):
            try:
                spec, otype = task.object(oid), object_type(task.object(oid).type)
            except (KeyError, ValueError):
                continue
            for placement in spec.placements:
                if placement.on_robot:
                    continue
                segments = [e for s in otype.shapes
                            for e in _shape_outline(s, placement.pose.rotation, placement.pose.translation)]
                ax3.add_collection3d(Line3DCollection(segments, colors=[colors[i]], linewidths=0.7, alpha=0.8))
                xy = np.concatenate(segments)[:, :2]
                ax2.add_patch(Polygon(xy[_convex_hull_2d(xy)], closed=True, fill=False, edgecolor=colors[i],
                                      linewidth=0.8))
    if surface is not None:
        _draw_platform(ax3, ax2, demo if truth is None else truth, surface, task, colors, Line3DCollection)
    for i, oid in enumerate(demo.object_ids):
        p = shown[i]
        name = f"{oid} (tray centre)" if oid == ROBOT_PLATFORM else oid
        if truth is not None and oid in truth.object_ids:
            tp = shown_truth[truth.object_ids.index(oid)]
            ax3.plot(*tp.T, color=colors[i], linewidth=2.0, label=f"{name} (truth)")
            ax2.plot(tp[:, 0], tp[:, 1], color=colors[i], linewidth=1.4)
            label = f"{name} (noisy)"
        else:
            label = name
        ax3.scatter(*p.T, s=2.5, color=colors[i], alpha=0.45, depthshade=False, label=label)
        ax2.scatter(p[:, 0], p[:, 1], s=2.0, color=colors[i], alpha=0.4)
    for _, _, grasp, release in _keyframes(demo, truth):
        ax3.scatter(*grasp[:3], marker="^", s=55, color="tab:green", edgecolor="k", linewidths=0.5, zorder=5)
        ax3.scatter(*release[:3], marker="v", s=55, color="tab:red", edgecolor="k", linewidths=0.5, zorder=5)
        ax2.scatter(*grasp[:2], marker="^", s=45, color="tab:green", edgecolor="k", linewidths=0.5, zorder=5)
        ax2.scatter(*release[:2], marker="v", s=45, color="tab:red", edgecolor="k", linewidths=0.5, zorder=5)
    ax3.scatter([], [], marker="^", color="tab:green", edgecolor="k", label="grasp")
    ax3.scatter([], [], marker="v", color="tab:red", edgecolor="k", label="release")

    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(lo[2], hi[2])
    ax3.set_box_aspect(tuple(hi - lo), zoom=1.2)
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.view_init(elev=24, azim=-62)
    ax3.legend(loc="upper left", fontsize=7, markerscale=2.5, framealpha=0.8)
    ax2.set_xlim(lo[0], hi[0])
    ax2.set_ylim(lo[1], hi[1])
    ax2.set_aspect("equal")
    ax2.set_xlabel("x (m)")
    ax2.set_ylabel("y (m)")
    ax2.yaxis.tick_right()  # keeps its labels clear of the 3D view's z axis
    ax2.yaxis.set_label_position("right")
    ax2.set_title("top view", fontsize=9)
    ax2.grid(alpha=0.3)

    _timeline(axt, demo, truth, colors)
    name = task.name if task is not None else demo.metadata.get("task", "?")
    duration = demo.times[-1] - demo.times[0]
    count = demo.num_objects - int(has_platform)
    fig.suptitle(title or f"demonstration of {name}: {demo.num_frames} frames, {duration:.1f} s, "
                 f"{count} object(s)" + (" on a moving robot platform (tray)" if has_platform else ""),
                 fontsize=11)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def _draw_platform(ax3, ax2, source: Demonstration, surface, task: Task | None, colors: Sequence,
                   line_collection) -> None:
    """Tray outline at the first and the last frame, with the task's on-tray placements there."""
    j = source.object_ids.index(ROBOT_PLATFORM)
    valid = np.flatnonzero(np.all(np.isfinite(source.poses[j]), axis=1))
    if valid.size == 0:
        return
    for f, style in ((int(valid[0]), "-"), (int(valid[-1]), "--")):
        link = se3_of_xyzquat(source.poses[j, f])
        for polygon in surface.polygons:
            world = np.asarray(polygon) @ link.rotation.T + link.translation
            ring = np.vstack([world, world[:1]])
            ax3.plot(*ring.T, color=colors[j], linewidth=1.2, linestyle=style)
            ax2.plot(ring[:, 0], ring[:, 1], color=colors[j], linewidth=1.0, linestyle=style)
        if task is None:
            continue
        for i, oid in enumerate(source.object_ids):
            try:
                spec, otype = task.object(oid), object_type(task.object(oid).type)
            except (KeyError, ValueError):
                continue
            for placement in spec.placements:
                if not placement.on_robot:
                    continue
                pose = link * placement.pose
                segments = [e for s in otype.shapes for e in _shape_outline(s, pose.rotation, pose.translation)]
                ax3.add_collection3d(line_collection(segments, colors=[colors[i]], linewidths=0.6, alpha=0.6,
                                                     linestyles=style))


def _convex_hull_2d(points: np.ndarray) -> list[int]:
    """Indices of the convex hull (monotone chain, counter-clockwise)."""
    order = sorted(range(len(points)), key=lambda k: (points[k, 0], points[k, 1]))

    def cross(o: int, a: int, b: int) -> float:
        return float((points[a, 0] - points[o, 0]) * (points[b, 1] - points[o, 1])
                     - (points[a, 1] - points[o, 1]) * (points[b, 0] - points[o, 0]))

    hull: list[int] = []
    for sweep in (order, order[::-1]):
        start = len(hull)
        for k in sweep:
            while len(hull) >= start + 2 and cross(hull[-2], hull[-1], k) <= 0:
                hull.pop()
            hull.append(k)
        hull.pop()
    return hull


def _timeline(ax, demo: Demonstration, truth: Demonstration | None, colors: Sequence) -> None:
    """One row per object: noisy contact flags as bars, truth as a black line, NaN poses as x."""
    dt = float(np.median(np.diff(demo.times))) if demo.num_frames > 1 else 1 / 30
    for i, oid in enumerate(demo.object_ids):
        y = demo.num_objects - 1 - i
        bars = [(demo.times[a] - dt / 2, demo.times[b] - demo.times[a] + dt) for a, b in _runs(demo.grasped[i])]
        ax.broken_barh(bars, (y - 0.3, 0.45), facecolors=colors[i], alpha=0.85)
        if truth is not None and oid in truth.object_ids:
            j = truth.object_ids.index(oid)
            ax.step(truth.times, y - 0.42 + 0.12 * truth.grasped[j], where="mid", color="k", linewidth=0.9)
        nan = ~np.all(np.isfinite(demo.poses[i]), axis=1)
        if nan.any():
            ax.scatter(demo.times[nan], np.full(int(nan.sum()), y + 0.3), marker="x", s=14, color="k",
                       linewidths=0.8)
    if truth is not None:  # frames missing from the noisy stream
        missing = np.setdiff1d(np.round(truth.times, 6), np.round(demo.times, 6))
        for t in missing:
            ax.axvline(t, color="0.5", linewidth=0.6, linestyle=":")
    ax.set_yticks(range(demo.num_objects))
    ax.set_yticklabels(list(reversed(demo.object_ids)), fontsize=8)
    ax.set_ylim(-0.6, demo.num_objects - 0.4)
    ax.set_xlim(demo.times[0], demo.times[-1])
    ax.set_xlabel("time (s)")
    note = "bars: detected contact; black: true contact; x: no pose; dotted: lost frame" if truth is not None \
        else "bars: detected contact; x: no pose"
    ax.set_title(f"contact flags ({note})", fontsize=9)
    ax.grid(axis="x", alpha=0.3)
