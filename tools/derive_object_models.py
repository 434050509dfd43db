"""Derives the YCB-V collision models in demo_planner_ros/scene/object_models/ from the benchmark's
meshes (data/gtamp/ycbv/meshes, millimetres) and measures them against the Franka hand.

Model: the convex hull of each mesh (qhull through scipy), in metres. A convex decomposition is
the alternative where the hull would block a grasp the mesh allows; the table this prints shows
that no handle is in that case (same verdict with mesh and hull on every handle), so the hull is
used everywhere: one convex per object, the cheapest model GJK can check. Measured against it
(not shipped): CoACD 1.0.14 (threshold 0.05, seed 0) cut the meshes into 2, 2, 3 and 3 parts in
23-41 s each, blocked the same single handle (05/handleZmy), and its parts reach up to
1.0-1.4 mm outside the mesh's own hull (its manifold preprocessing): the hand keeps less clearance
than with the hull on 19 of the 23 free handles, more only on the bottles' X handles (05: 9.2 and
8.7 mm against 6.5 and 5.8 mm).

The grasp measurement: the gripper frame on the handle, fingers open (the robot spec's
finger_open, 0.04), the hand and both finger geometries of the Panda model collided with the mesh
itself (a BVH, as the benchmark's checker does) and with the model; clearance is the smallest
hand-to-object distance (mm, negative: penetration depth of the convex pair).

Run: .venv/bin/python tools/derive_object_models.py            # (re)write the models, print the table
     .venv/bin/python tools/derive_object_models.py --check    # exit 1 when a shipped file differs
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.scene.mesh_objects import coal_convex, hand_in_gripper_frame, mesh_bvh
from demo_planner_ros.scene.object_models import MODELS_DIR, ConvexMesh, convex_hull, read_obj, write_obj
from demo_planner_ros.scene.objects import object_type

ROOT = Path(__file__).resolve().parents[1]
MESH_DIR = ROOT / "data" / "gtamp" / "ycbv" / "meshes"
OBJECTS = ("02", "03", "05", "12")
MESH_SCALE = 0.001     # the meshes are in millimetres; the benchmark loads them with this scale
HEADER = ("Convex hull of obj_0000{n}.obj (GuidedTAMPBenchmark, BSD 3-Clause, see LICENSE), metres.\n"
          "Written by tools/derive_object_models.py; do not edit.")


def mesh_path(number: str) -> Path:
    return MESH_DIR / f"obj_0000{number}.obj"


def derive(number: str) -> ConvexMesh:
    vertices, _ = read_obj(mesh_path(number), MESH_SCALE)
    return convex_hull(vertices)


def model_text(number: str, mesh: ConvexMesh, directory: Path) -> str:
    path = directory / f"ycbv_{number}.obj"
    write_obj(path, mesh, HEADER.format(n=number))
    return path.read_text(encoding="utf-8")


# ----------------------------------------------------------------------------- grasp measurement
def clearance(hand, geometry: coal.CollisionGeometry, handle: pin.SE3) -> tuple[bool, float]:
    """(collides, smallest distance in m) of the hand on `handle` against `geometry` (object frame)."""
    hits, nearest = False, np.inf
    for part, in_gripper in hand:
        pose = handle * in_gripper
        result = coal.CollisionResult()
        hits |= bool(coal.collide(part, pose, geometry, pin.SE3.Identity(), coal.CollisionRequest(), result))
        distance = coal.DistanceResult()
        coal.distance(part, pose, geometry, pin.SE3.Identity(), coal.DistanceRequest(), distance)
        nearest = min(nearest, distance.min_distance)
    return hits, float(nearest)


def grasp_table(models: dict[str, ConvexMesh]) -> list[str]:
    hand = hand_in_gripper_frame()
    rows = ["| object | handle | free with mesh | free with hull | clearance mesh (mm) | clearance hull (mm) |",
            "|---|---|---|---|---|---|"]
    blocked_by_hull = []
    for number in OBJECTS:
        vertices, faces = read_obj(mesh_path(number), MESH_SCALE)
        mesh, hull = mesh_bvh(vertices, faces), coal_convex(models[number])
        for handle in object_type(f"YCBV_{number}").handles:
            mesh_hit, mesh_d = clearance(hand, mesh, handle.placement)
            hull_hit, hull_d = clearance(hand, hull, handle.placement)
            if hull_hit and not mesh_hit:
                blocked_by_hull.append(f"{number}/{handle.name}")
            rows.append(f"| {number} | {handle.name} | {'no' if mesh_hit else 'yes'} | {'no' if hull_hit else 'yes'} "
                        f"| {mesh_d * 1e3:.2f} | {hull_d * 1e3:.2f} |")
    rows.append("handles the hull blocks but the mesh leaves free: "
                + (", ".join(blocked_by_hull) if blocked_by_hull else "none"))
    return rows


def looseness(model: ConvexMesh, mesh: coal.BVHModelOBBRSS, samples: int = 5000, seed: int = 0) -> np.ndarray:
    """Distances (m) from points drawn uniformly on the model's surface to the mesh: how much
    larger than the mesh the model is (0 where it touches)."""
    rng = np.random.default_rng(seed)
    t = model.triangles
    area = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    k = rng.choice(len(t), samples, p=area / area.sum())
    a, b = rng.random((2, samples, 1))
    flip = (a + b > 1)[:, 0]
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    points = t[k, 0] + a * (t[k, 1] - t[k, 0]) + b * (t[k, 2] - t[k, 0])
    probe = coal.Sphere(1e-9)
    out = np.empty(samples)
    for i, p in enumerate(points):
        result = coal.DistanceResult()
        coal.distance(probe, pin.SE3(np.eye(3), p), mesh, pin.SE3.Identity(), coal.DistanceRequest(), result)
        out[i] = result.min_distance
    return out


def outside_distance(mesh: ConvexMesh, points: np.ndarray) -> float:
    """Largest signed distance (m) of a point outside the model's half-spaces (<= 0: all inside)."""
    normals, offsets = mesh.halfspaces()
    return float((points @ normals.T - offsets).max())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the shipped files, write nothing")
    parser.add_argument("--no-table", action="store_true", help="skip the grasp measurement")
    args = parser.parse_args(argv)

    models = {number: derive(number) for number in OBJECTS}
    stale = []
    for number, model in models.items():
        shipped = MODELS_DIR / f"ycbv_{number}.obj"
        if args.check:
            import tempfile
            with tempfile.TemporaryDirectory() as tmp:
                text = model_text(number, model, Path(tmp))
            if not shipped.is_file() or shipped.read_text(encoding="utf-8") != text:
                stale.append(shipped.name)
        else:
            model_text(number, model, MODELS_DIR)
        vertices, faces = read_obj(mesh_path(number), MESH_SCALE)
        lo, hi = model.vertices.min(axis=0), model.vertices.max(axis=0)
        print(f"ycbv_{number}: {len(model.vertices)} vertices, {len(model.faces)} triangles, "
              f"half-extents {np.round((hi - lo) / 2 * 1e3, 2).tolist()} mm, worst mesh vertex "
              f"{outside_distance(model, vertices) * 1e3:+.6f} mm outside")
        if not args.no_table:
            gap = looseness(model, mesh_bvh(vertices, faces)) * 1e3
            print(f"  model surface to mesh (5000 samples): median {np.median(gap):.2f} mm, "
                  f"95 % {np.percentile(gap, 95):.2f} mm, max {gap.max():.2f} mm")
    if not args.no_table:
        print("\n".join(grasp_table(models)))
    if stale:
        print(f"stale: {', '.join(stale)} differ from what this script derives", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
