"""SE(3) helpers shared by the whole core.

Conventions (see README): poses at every boundary are xyz + quaternion in ROS order (x, y, z, w);
inside the core they are `pinocchio.SE3`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

# A quaternion whose norm is off by more than this is refused rather than normalized.
QUAT_NORM_TOLERANCE = 1e-2
# A rotation matrix is accepted as orthonormal within this tolerance (float32 sources are ~1e-6 off).
ROTATION_TOLERANCE = 1e-4


class PoseError(ValueError):
    """A pose that cannot be used: NaN, non-unit quaternion, non-orthonormal rotation..."""


def quat_xyzw_to_matrix(quat_xyzw: Sequence[float]) -> np.ndarray:
    """Rotation matrix of a unit quaternion given as (x, y, z, w)."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def checked_quaternion(quat_xyzw: Sequence[float], what: str = "pose") -> np.ndarray:
    """Return the normalized quaternion, or raise PoseError if it is NaN or far from unit norm."""
    q = np.asarray(quat_xyzw, dtype=float)
    if q.shape != (4,):
        raise PoseError(f"{what}: quaternion needs 4 values (x, y, z, w), got {q.size}")
    if not np.all(np.isfinite(q)):
        raise PoseError(f"{what}: quaternion has NaN or infinite values")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise PoseError(f"{what}: quaternion norm {norm:.4f} is not 1 (tolerance {QUAT_NORM_TOLERANCE})")
    return q / norm


def se3_from_xyz_quat(xyz: Sequence[float], quat_xyzw: Sequence[float], what: str = "pose") -> pin.SE3:
    """SE3 from a position and a ROS-order quaternion; validates both (PoseError on bad input)."""
    p = np.asarray(xyz, dtype=float)
    if p.shape != (3,):
        raise PoseError(f"{what}: position needs 3 values, got {p.size}")
    if not np.all(np.isfinite(p)):
        raise PoseError(f"{what}: position has NaN or infinite values")
    q = checked_quaternion(quat_xyzw, what)
    return pin.SE3(quat_xyzw_to_matrix(q), p)


def se3_from_xyzquat(v: Sequence[float], what: str = "pose") -> pin.SE3:
    """SE3 from a 7-vector x y z qx qy qz qw (Pinocchio XYZQUAT, scalar last)."""
    v = np.asarray(v, dtype=float)
    if v.shape != (7,):
        raise PoseError(f"{what}: expected 7 values x y z qx qy qz qw, got {v.size}")
    return se3_from_xyz_quat(v[:3], v[3:], what)


def xyzquat_from_se3(pose: pin.SE3) -> np.ndarray:
    """7-vector x y z qx qy qz qw of a pose, quaternion with w >= 0 (a unique representative)."""
    v = np.array(pin.SE3ToXYZQUAT(pose), dtype=float)
    if v[6] < 0.0:
        v[3:] = -v[3:]
    return v


def se3_of_xyzquat(v: Sequence[float]) -> pin.SE3:
    """SE3 from a 7-vector x y z qx qy qz qw, the quaternion normalized, nothing checked: for poses
    the core made itself, in loops where `se3_from_xyzquat`'s checks would cost."""
    q = np.asarray(v[3:], float)
    return pin.SE3(pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix(), np.asarray(v[:3], float))


def slerp_xyzw(q0: Sequence[float], q1: Sequence[float], u: np.ndarray) -> np.ndarray:
    """(k, 4) quaternions x y z w on the shortest arc from q0 (u = 0) to q1 (u = 1), at the k
    parameters u (Eigen's slerp through pinocchio; for a half turn, where both arcs are as short, it
    turns the way q1's sign gives, as scipy's Slerp does not always)."""
    a, b = pin.Quaternion(np.asarray(q0, float)), pin.Quaternion(np.asarray(q1, float))
    return np.array([a.slerp(float(s), b).coeffs() for s in np.asarray(u, float)]).reshape(-1, 4)


def quaternion_angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angles (rad) between (..., 4) unit quaternions x y z w, pairwise."""
    from scipy.spatial.transform import Rotation

    a, b = np.asarray(a, float), np.asarray(b, float)
    shape = np.broadcast_shapes(a.shape, b.shape)[:-1]
    ra = Rotation.from_quat(np.broadcast_to(a, (*shape, 4)).reshape(-1, 4))
    rb = Rotation.from_quat(np.broadcast_to(b, (*shape, 4)).reshape(-1, 4))
    return (ra.inv() * rb).magnitude().reshape(shape)


def se3_from_matrix(matrix: np.ndarray, what: str = "pose") -> pin.SE3:
    """SE3 from a 4x4 homogeneous matrix; re-orthonormalizes small float errors, refuses big ones."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (4, 4):
        raise PoseError(f"{what}: expected a 4x4 matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise PoseError(f"{what}: matrix has NaN or infinite values")
    rotation = m[:3, :3]
    error = float(np.abs(rotation.T @ rotation - np.eye(3)).max())
    if error > ROTATION_TOLERANCE or np.linalg.det(rotation) < 0:
        raise PoseError(f"{what}: rotation is not orthonormal (error {error:.2e})")
    u, _, vt = np.linalg.svd(rotation)
    return pin.SE3(u @ vt, m[:3, 3].copy())


def pose_to_dict(pose: pin.SE3) -> dict:
    """YAML/JSON form of a pose: {"xyz": [3], "quat_xyzw": [4]}."""
    v = xyzquat_from_se3(pose)
    return {"xyz": [round(float(x), 9) for x in v[:3]], "quat_xyzw": [round(float(x), 12) for x in v[3:]]}


def pose_from_dict(d: dict, what: str = "pose") -> pin.SE3:
    """Inverse of `pose_to_dict`; `quat_xyzw` may be omitted (identity) or replaced by `rpy`."""
    if not isinstance(d, dict) or "xyz" not in d:
        raise PoseError(f"{what}: expected a mapping with 'xyz' and 'quat_xyzw' (or 'rpy')")
    if "rpy" in d:
        rpy = np.asarray(d["rpy"], dtype=float)
        if rpy.shape != (3,) or not np.all(np.isfinite(rpy)):
            raise PoseError(f"{what}: 'rpy' needs 3 finite values")
        quat = pin.Quaternion(pin.rpy.rpyToMatrix(rpy)).coeffs()
        return se3_from_xyz_quat(d["xyz"], quat, what)
    return se3_from_xyz_quat(d["xyz"], d.get("quat_xyzw", [0.0, 0.0, 0.0, 1.0]), what)


def rotation_matrices(quats_xyzw: np.ndarray) -> np.ndarray:
    """(k, 4) unit quaternions x y z w -> (k, 3, 3) rotation matrices (pinocchio: scipy's Rotation
    would pull in scipy.spatial, 0.3-1 s of import that a benchmark job's 2 s budget cannot spare,
    and segmentation, which runs in every job, calls this)."""
    return np.array([pin.Quaternion(q).toRotationMatrix() for q in quats_xyzw]).reshape(-1, 3, 3)


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius norm) to a 3x3 matrix."""
    return nearest_rotations(m[None])[0]


def nearest_rotations(m: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius norm) to each of (k, 3, 3) matrices."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u = u.copy()
    u[:, :, 2] *= np.where(d == 0.0, 1.0, d)[:, None]
    return u @ vt


def rotation_angles(reference: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Angles (rad) between one rotation, or each of (k, 3, 3) references, and each of (k, 3, 3)
    rotations."""
    cos = (np.einsum("ij,kij->k" if reference.ndim == 2 else "kij,kij->k", reference, rotations) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def rotation_angle(r1: np.ndarray, r2: np.ndarray) -> float:
    """Angle (rad) of the relative rotation r1^T r2."""
    return float(np.linalg.norm(pin.log3(r1.T @ r2)))


def pose_distance(a: pin.SE3, b: pin.SE3) -> tuple[float, float]:
    """(translation distance in m, rotation angle in rad) between two poses."""
    return float(np.linalg.norm(a.translation - b.translation)), rotation_angle(a.rotation, b.rotation)


def se3_identity_error(expected: pin.SE3, actual: pin.SE3) -> float:
    """The benchmark's SE3 `isIdentity` test as a number: the largest |entry| of the relative
    translation and of (relative rotation - I); identity within precision p iff <= p."""
    relative = expected.inverse() * actual
    return float(max(np.max(np.abs(relative.translation)), np.max(np.abs(relative.rotation - np.eye(3)))))


def perturb_pose(pose: pin.SE3, rng: np.random.Generator, translation_sigma: float,
                 rotation_sigma: float) -> pin.SE3:
    """Gaussian noise on SE(3): t += N(0, sigma_t^2 I), R = R exp(N(0, sigma_r^2 I))."""
    translation = pose.translation + rng.normal(0.0, translation_sigma, 3)
    rotation = pose.rotation @ pin.exp3(rng.normal(0.0, rotation_sigma, 3))
    return pin.SE3(rotation, translation)


def interpolate_pose(a: pin.SE3, b: pin.SE3, t: float) -> pin.SE3:
    """The pose a share t of the way from a to b: translation on the straight line, rotation on the
    shortest arc (not SE(3)'s screw motion, whose translation curves)."""
    rotation = a.rotation @ pin.exp3(t * pin.log3(a.rotation.T @ b.rotation))
    return pin.SE3(rotation, (1.0 - t) * a.translation + t * b.translation)


def yaw_of(rotation: np.ndarray) -> float:
    """Yaw (rotation about world z) of a rotation matrix."""
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


# ------------------------------------------------------------------ planar polygons (contact surfaces)
def polygon_normal(polygon: np.ndarray) -> np.ndarray:
    """Unit normal of a planar polygon by Newell's method (right-hand rule over the vertex order)."""
    p = np.asarray(polygon, dtype=float)
    c = p.mean(axis=0)
    n = np.cross(p - c, np.roll(p, -1, axis=0) - c).sum(axis=0)
    norm = np.linalg.norm(n)
    if norm < 1e-12:
        raise ValueError("degenerate polygon: no normal (collinear or self-cancelling vertices)")
    return n / norm


def plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) with u x v = normal."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, normal)
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


def points_in_polygon_2d(points: np.ndarray, polygon: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Closed point-in-polygon test (boundary within eps counts as inside) of (m, 2) points in a
    (k, 2) polygon, by the crossing number of a ray towards +x."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    a = np.asarray(polygon, dtype=float)
    b = np.roll(a, -1, axis=0)
    ab = b - a
    ap = pts[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0.0, 1.0)
    on_edge = (np.linalg.norm(ap - t[..., None] * ab, axis=-1) <= eps).any(axis=1)
    py = pts[:, 1:2]
    straddles = (a[None, :, 1] > py) != (b[None, :, 1] > py)
    dy = np.where(ab[:, 1] == 0.0, 1.0, ab[:, 1])
    x_cross = a[None, :, 0] + (py - a[None, :, 1]) * ab[None, :, 0] / dy[None, :]
    crossings = (straddles & (pts[:, 0:1] < x_cross)).sum(axis=1)
    return (crossings % 2 == 1) | on_edge


def minimal_rotation(a: np.ndarray, b: np.ndarray, fallback_axis: np.ndarray | None = None) -> np.ndarray:
    """Smallest rotation taking unit vector a onto unit vector b (a half turn about an axis
    orthogonal to a, preferring `fallback_axis`, when they are opposite)."""
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.clip(np.dot(a, b), -1.0, 1.0))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        fallback = np.array([1.0, 0.0, 0.0]) if fallback_axis is None else np.asarray(fallback_axis, dtype=float)
        axis = fallback - np.dot(fallback, a) * a
        if np.linalg.norm(axis) < 1e-6:
            axis = plane_basis(a)[0]
        return pin.exp3(np.pi * axis / np.linalg.norm(axis))
    return pin.exp3(axis / s * np.arctan2(s, c))
