"""Inverse kinematics: the random restarts of a redundant arm, on a chosen IK branch or not."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from demo_planner_ros.scene.ik import IkParams, InverseKinematics
from demo_planner_ros.scene.robots import load_robot


def _branch_share(ik: InverseKinematics, reference: np.ndarray, targets: list[pin.SE3], rng, **kwargs) -> float:
    """Share of the solutions (random seeds only) whose signs on the branch joints are the reference's."""
    joints = list(ik.robot.spec.branch_joints)
    solutions = [q for target in targets if (q := ik.solve(target, rng, restarts=3, **kwargs)) is not None]
    assert len(solutions) >= 0.8 * len(targets)
    return float(np.mean([np.all(np.sign(q[joints]) == np.sign(reference[joints])) for q in solutions]))


def test_iiwa_restarts_keep_the_branch_they_are_given():
    robot = load_robot("iiwa")
    ik = InverseKinematics(robot)
    start = robot.start_configuration()
    rng = np.random.default_rng(7)
    # Gripper poses of random configurations near the start: every one is reachable.
    targets = [ik.gripper_pose(np.clip(start + rng.normal(0, 0.4, start.shape), robot.lower, robot.upper))
               for _ in range(30)]
    kept = _branch_share(ik, start, targets, np.random.default_rng(1), branch_of=start)
    free = _branch_share(ik, start, targets, np.random.default_rng(1))
    # Three sign joints: a free restart lands on the start's branch about one time in eight.
    assert kept >= 0.75 and free <= 0.25, (kept, free)   # measured: 0.81 and 0.08


def test_a_stalled_descent_gives_up_early_and_reachable_targets_are_still_found():
    robot = load_robot("iiwa")
    rng = np.random.default_rng(3)
    plain = InverseKinematics(robot, IkParams(stall_window=0))
    stalling = InverseKinematics(robot, IkParams(stall_window=20))
    # Out of reach (3 m from the base): every descent fails; the plain one runs all its iterations.
    far = [pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-3, 3, 3)), np.array([3.0, 0.0, 1.0])) for _ in range(10)]
    for ik in (plain, stalling):
        assert all(ik.solve(target, np.random.default_rng(1), restarts=2) is None for target in far)
    assert plain.stats.iterations == 10 * 3 * plain.params.max_iterations
    assert stalling.stats.iterations <= 0.5 * plain.stats.iterations, stalling.stats.iterations
    # Reachable (gripper poses of random configurations): giving up on stuck seeds loses none.
    reachable = [plain.gripper_pose(rng.uniform(robot.lower, robot.upper)) for _ in range(40)]
    found = {name: sum(ik.solve(target, np.random.default_rng(k), restarts=3) is not None
                       for k, target in enumerate(reachable))
             for name, ik in (("plain", plain), ("stalling", stalling))}
    assert found["plain"] >= 30 and found["stalling"] >= found["plain"] - 1, found


def test_a_repeated_seeded_descent_is_answered_from_the_memo_with_the_same_solution():
    robot = load_robot("panda")
    start = robot.start_configuration()
    rng = np.random.default_rng(5)
    reference = InverseKinematics(robot, IkParams(memo_size=0))
    ik = InverseKinematics(robot, IkParams(memo_size=2))
    targets = [reference.gripper_pose(np.clip(start + rng.normal(0, 0.3, start.shape), robot.lower, robot.upper))
               for _ in range(3)]
    first = [ik.solve(t, np.random.default_rng(0), seed_q=start, restarts=0) for t in targets[:2]]
    steps = ik.stats.iterations
    assert all(q is not None for q in first)
    # The same seed and target again: the same configuration, with no descent step.
    again = ik.solve(targets[0], np.random.default_rng(0), seed_q=start, restarts=0)
    assert np.array_equal(again, first[0]) and ik.stats.iterations == steps and ik.stats.memo_hits == 1
    again[:] = 0.0                                      # a caller's edit does not reach the memo
    assert np.array_equal(ik.solve(targets[0], np.random.default_rng(0), seed_q=start, restarts=0), first[0])
    # A third target evicts the least recently used (targets[1]); its descent is taken again.
    ik.solve(targets[2], np.random.default_rng(0), seed_q=start, restarts=0)
    hits, steps = ik.stats.memo_hits, ik.stats.iterations
    again = ik.solve(targets[1], np.random.default_rng(0), seed_q=start, restarts=0)
    assert ik.stats.memo_hits == hits and ik.stats.iterations > steps
    assert np.array_equal(again, first[1])
    # The answers are those of IK without a memo, and random restarts are never remembered.
    for target, q in zip(targets, first):
        assert np.array_equal(reference.solve(target, np.random.default_rng(0), seed_q=start, restarts=0), q)
    hits = ik.stats.memo_hits
    for _ in range(2):
        ik.solve(targets[0], np.random.default_rng(9), restarts=1)
    assert ik.stats.memo_hits == hits
