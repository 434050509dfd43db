"""The compiled IK descent against Pinocchio: the same kinematics, the same log6/Jlog6, the same steps."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.scene import ik_kernel
from demo_planner_ros.scene.ik import IkParams, InverseKinematics
from demo_planner_ros.scene.robots import ROBOT_NAMES, load_robot

BASE = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.7])), np.array([0.3, -0.2, 0.8]))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_the_chain_has_pinocchios_frame_pose_and_local_jacobian(name):
    robot = load_robot(name, BASE)
    model, data = robot.model, robot.model.createData()
    ik = InverseKinematics(robot)
    chain = ik_kernel.ChainModel.from_pinocchio(model, robot.gripper_frame_id)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(robot.lower, robot.upper)
        rotation, translation, jacobian = ik_kernel.frame_pose_and_jacobian(chain, q, ik._active)
        pin.computeJointJacobians(model, data, q)
        frame = pin.updateFramePlacement(model, data, robot.gripper_frame_id)
        expected = pin.getFrameJacobian(model, data, robot.gripper_frame_id, pin.LOCAL)[:, ik._active]
        assert np.allclose(rotation, frame.rotation, atol=1e-12)
        assert np.allclose(translation, frame.translation, atol=1e-12)
        assert np.allclose(jacobian, expected, atol=1e-12)


def test_log6_and_jlog6_are_pinocchios_also_near_zero_and_pi():
    rng = np.random.default_rng(1)
    for k in range(600):
        element = pin.SE3.Random()
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        if k % 3 == 1:
            element.rotation = pin.exp3(axis * 10 ** rng.uniform(-9, -1))
        elif k % 3 == 2:
            element.rotation = pin.exp3(axis * (np.pi - 10 ** rng.uniform(-9, -1)))
        error, jlog = ik_kernel.log6_and_jlog6(element.rotation, element.translation)
        assert np.allclose(error, pin.log6(element).vector, atol=1e-7)
        assert np.allclose(pin.exp6(pin.Motion(error)).homogeneous, element.homogeneous, atol=1e-7)
        # 1e-4: between 1e-3 and 1e-2 rad, Jlog6's closed form loses digits to cancellation.
        assert np.allclose(jlog, pin.Jlog6(element), atol=1e-4)


def test_log3_at_exactly_pi_finds_the_axis_up_to_its_sign():
    for axis in ([1.0, -1.0, 0.0], [0.2, 0.3, -0.9], [0.0, 0.0, 1.0], [-0.6, 0.8, 0.0]):
        axis = np.array(axis) / np.linalg.norm(axis)
        rotation = 2.0 * np.outer(axis, axis) - np.eye(3)          # a half turn
        error, _ = ik_kernel.log6_and_jlog6(rotation, np.zeros(3))
        assert np.isclose(np.linalg.norm(error[3:]), np.pi)
        assert np.allclose(pin.exp3(error[3:]), rotation, atol=1e-7)   # acos near -1: theta to 1e-8


def _reference_descent(robot, q, target, active, p: IkParams):
    """The descent of `ik_kernel.descend`, written with Pinocchio's functions."""
    model, data, frame = robot.model, robot.model.createData(), robot.gripper_frame_id
    q = q.copy()
    errors = []
    for i in range(p.max_iterations + 1):
        pin.computeJointJacobians(model, data, q)
        offset = pin.updateFramePlacement(model, data, frame).actInv(target)
        error = pin.log6(offset).vector
        if error[:3] @ error[:3] < p.translation_tolerance ** 2 and error[3:] @ error[3:] < p.rotation_tolerance ** 2:
            return q, True, min(i + 1, p.max_iterations)
        if i == p.max_iterations:
            return q, False, p.max_iterations
        errors.append(error @ error)
        if i >= p.stall_window > 0 and errors[i] > p.stall_ratio ** 2 * errors[i - p.stall_window]:
            return q, False, i + 1
        jac = pin.Jlog6(offset) @ pin.getFrameJacobian(model, data, frame, pin.LOCAL)[:, active]
        step = jac.T @ np.linalg.solve(jac @ jac.T + p.damping * np.eye(6), error)
        step *= min(1.0, p.max_step / np.abs(step).max())
        q[active] = np.clip(q[active] + step, robot.lower[active], robot.upper[active])


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_the_compiled_descent_takes_the_reference_descents_steps(name):
    robot = load_robot(name, BASE)
    ik = InverseKinematics(robot)
    chain = ik_kernel.ChainModel.from_pinocchio(robot.model, robot.gripper_frame_id)
    rng = np.random.default_rng(2)
    converged = 0
    for _ in range(40):
        target = ik.gripper_pose(rng.uniform(robot.lower, robot.upper))
        seed = rng.uniform(robot.lower, robot.upper)
        q, ok, steps = ik_kernel.descend(chain, seed, target, robot.lower, robot.upper, ik._active, ik.params)
        q_ref, ok_ref, steps_ref = _reference_descent(robot, seed, target, ik._active, ik.params)
        assert (ok, steps) == (ok_ref, steps_ref)
        assert np.allclose(q, q_ref, atol=1e-8)
        converged += ok
    assert converged >= 8, converged     # random seeds onto random reachable poses: 30-85 % measured


def test_a_joint_the_kernel_cannot_move_is_refused_by_name():
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    frame = model.addFrame(pin.Frame("tip", joint, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(ik_kernel.UnsupportedChainError, match="'ball'"):
        ik_kernel.ChainModel.from_pinocchio(model, frame)
