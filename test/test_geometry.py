"""geometry's quaternion helpers against pinocchio's own maps."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import (
    interpolate_pose,
    nearest_rotation,
    nearest_rotations,
    quaternion_angles,
    se3_of_xyzquat,
    slerp_xyzw,
    xyzquat_from_se3,
)


def _random_poses(count: int, seed: int) -> list[pin.SE3]:
    rng = np.random.default_rng(seed)
    return [pin.SE3(pin.exp3(rng.normal(0.0, 1.5, 3)), rng.normal(0.0, 1.0, 3)) for _ in range(count)]


def _yaw(q: np.ndarray) -> float:
    r = pin.Quaternion(np.asarray(q, float)).toRotationMatrix()
    return float(np.arctan2(r[1, 0], r[0, 0]))


def test_slerp_runs_the_shortest_arc_at_constant_speed():
    poses = _random_poses(40, 0)
    for p, r in zip(poses[:20], poses[20:]):
        a, b = xyzquat_from_se3(p)[3:], xyzquat_from_se3(r)[3:]
        u = np.linspace(0.0, 1.0, 11)
        q = slerp_xyzw(a, b, u)
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        total = quaternion_angles(a, b)
        assert total <= np.pi + 1e-12
        np.testing.assert_allclose(quaternion_angles(q[0], a), 0.0, atol=1e-7)
        np.testing.assert_allclose(quaternion_angles(q[-1], b), 0.0, atol=1e-7)
        np.testing.assert_allclose(quaternion_angles(np.broadcast_to(a, q.shape), q), u * total, atol=1e-7)


def test_a_half_turn_goes_the_way_of_the_goal_quaternions_sign():
    half_turn = np.array([0.0, 0.0, 1.0, 0.0])  # yaw pi
    assert np.isclose(_yaw(slerp_xyzw(half_turn, [0.0, 0.0, 0.0, 1.0], [0.5])[0]), np.pi / 2)
    assert np.isclose(_yaw(slerp_xyzw(half_turn, [0.0, 0.0, 0.0, -1.0], [0.5])[0]), -np.pi / 2)


def test_quaternion_angles_are_the_log_map_norms_and_sign_blind():
    poses = _random_poses(30, 1)
    a = np.array([xyzquat_from_se3(p)[3:] for p in poses[:15]])
    b = np.array([xyzquat_from_se3(p)[3:] for p in poses[15:]])
    expected = [np.linalg.norm(pin.log3(p.rotation.T @ q.rotation)) for p, q in zip(poses[:15], poses[15:])]
    np.testing.assert_allclose(quaternion_angles(a, b), expected, atol=1e-9)
    np.testing.assert_allclose(quaternion_angles(a, -b), expected, atol=1e-9)


def test_se3_of_xyzquat_normalizes_the_quaternion():
    pose = _random_poses(1, 2)[0]
    v = xyzquat_from_se3(pose)
    v[3:] *= 1.5
    assert se3_of_xyzquat(v).isApprox(pose, 1e-12)


def test_interpolate_pose_runs_the_straight_line_and_the_shortest_arc():
    a = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.2])), np.array([0.0, 0.0, 0.0]))
    b = pin.SE3(pin.exp3(np.array([0.0, 0.0, 1.4])), np.array([1.0, 2.0, -1.0]))
    assert interpolate_pose(a, b, 0.0).isApprox(a)
    assert interpolate_pose(a, b, 1.0).isApprox(b)
    middle = interpolate_pose(a, b, 0.25)
    np.testing.assert_allclose(middle.translation, [0.25, 0.5, -0.25])     # a screw motion would curve
    np.testing.assert_allclose(pin.log3(middle.rotation), [0.0, 0.0, 0.5])


def test_nearest_rotations_are_rotations_nearest_to_noisy_and_reflected_matrices():
    rng = np.random.default_rng(3)
    rotations = np.array([p.rotation for p in _random_poses(30, 1)])
    noisy = rotations + rng.normal(0.0, 0.05, rotations.shape)
    noisy[::3] *= -1.0          # reflections (det < 0): the nearest rotation keeps det +1
    out = nearest_rotations(noisy)
    np.testing.assert_allclose(out @ np.transpose(out, (0, 2, 1)), np.broadcast_to(np.eye(3), out.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(out), 1.0, atol=1e-12)
    np.testing.assert_allclose(out[1::3], rotations[1::3], atol=0.2)
    for m, r in zip(noisy, out):
        np.testing.assert_array_equal(nearest_rotation(m), r)
        # No rotation is nearer in the Frobenius norm than the projection (random rotations as rivals).
        rivals = np.array([p.rotation for p in _random_poses(20, int(rng.integers(1 << 30)))])
        assert np.linalg.norm(m - r) <= np.linalg.norm(m - rivals, axis=(1, 2)).min() + 1e-12
