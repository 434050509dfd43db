"""The joint space: continuous joints wrap in difference, distance, interpolation, path length and the
search's nearest node, and a space without them does the plain arithmetic bit for bit."""

from __future__ import annotations

import math

import numpy as np

from demo_planner_ros.planning.forest import Forest
from demo_planner_ros.scene.joint_space import BOUNDED, JointSpace, interpolate, wrap_angle

SPACE = JointSpace(wrapping=(1,))      # joint 0 bounded, joint 1 continuous


def test_wrap_angle_maps_into_minus_pi_pi():
    np.testing.assert_allclose(wrap_angle([0.0, 3.5, -3.5, 7.0, 2 * math.pi]),
                               [0.0, 3.5 - 2 * math.pi, 2 * math.pi - 3.5, 7.0 - 2 * math.pi, 0.0], atol=1e-12)
    assert wrap_angle(math.pi) == math.pi and wrap_angle(-math.pi) == math.pi     # (-pi, pi]


def test_a_continuous_joint_from_plus_to_minus_3_1_moves_0_08_rad():
    q0, q1 = np.array([3.1, 3.1]), np.array([-3.1, -3.1])
    delta = SPACE.difference(q0, q1)
    assert delta[0] == -6.2                                          # bounded: the long way
    assert abs(delta[1] - (2 * math.pi - 6.2)) < 1e-12               # through pi: +0.083
    assert abs(SPACE.distance(q0, q1) - math.hypot(6.2, 2 * math.pi - 6.2)) < 1e-12
    # Interpolation walks through pi and stays in (-pi, pi]; it ends at q1.
    q0, q1 = np.array([0.0, 3.1]), np.array([0.0, -3.1])
    samples = SPACE.interpolate(q0, q1, 0.01)
    assert len(samples) == 10                                        # ceil(0.083 / 0.01) + 1
    assert np.all(np.abs(samples[:, 1]) >= 3.1 - 1e-12) and np.all(np.abs(samples[:, 1]) <= math.pi)
    np.testing.assert_allclose(samples[-1], q1, atol=1e-12)
    assert np.max(np.abs(SPACE.difference(samples[:-1], samples[1:]))) <= 0.01
    assert abs(SPACE.path_length(samples) - (2 * math.pi - 6.2)) < 1e-12
    assert abs(SPACE.path_length([q0, q1]) - (2 * math.pi - 6.2)) < 1e-12


def test_unwrap_keeps_a_continuous_joint_continuous():
    q = np.array([[0.0, 3.0], [0.0, -3.0], [0.0, -2.0], [0.0, 3.1]])
    out = SPACE.unwrap(q)
    np.testing.assert_allclose(out[:, 1], [3.0, 2 * math.pi - 3.0, 2 * math.pi - 2.0, 3.1], atol=1e-12)
    np.testing.assert_array_equal(out[:, 0], q[:, 0])
    np.testing.assert_allclose(SPACE.normalize(out), q, atol=1e-12)
    assert BOUNDED.unwrap(q) is q


def test_a_bounded_space_is_the_plain_arithmetic_bit_for_bit():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q0, q1 = rng.uniform(-3, 3, 7), rng.uniform(-3, 3, 7)
        resolution = float(rng.uniform(0.01, 0.5))
        for include_start in (True, False):
            plain = interpolate(q0, q1, resolution, include_start)
            assert np.array_equal(BOUNDED.interpolate(q0, q1, resolution, include_start), plain)
            np.testing.assert_array_equal(plain[-1], q0 + 1.0 * (q1 - q0))
        assert np.array_equal(BOUNDED.difference(q0, q1), q1 - q0)
        assert BOUNDED.distance(q0, q1) == float(np.linalg.norm(q1 - q0))
        assert BOUNDED.normalize(q0) is q0
        qs = rng.uniform(-3, 3, (5, 7))
        assert BOUNDED.path_length(qs) == float(np.sum(np.linalg.norm(np.diff(qs, axis=0), axis=1)))


def test_the_nearest_node_is_nearest_through_pi():
    forest = Forest(nq=2, num_states=1, space=SPACE)
    tree = forest.new_tree()
    far_plain = forest.add_node(np.array([0.0, 3.1]), 0, tree)    # 0.083 away through pi
    forest.add_node(np.array([0.0, 0.0]), 0, tree)                 # 3.1 away (and plainly nearer)
    assert forest.nearest(0, np.array([0.0, -3.1])) == far_plain
    other = forest.new_tree()
    forest.add_node(np.array([0.5, -3.0]), 0, other)
    assert forest.nearest_per_tree(0, np.array([0.0, -3.1]))[0] == far_plain
    forest.connect(far_plain, 2)
    assert abs(forest.edges[far_plain][0].length - math.hypot(0.5, 2 * math.pi - 6.1)) < 1e-12
