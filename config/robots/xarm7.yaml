# UFACTORY xArm7 of example-robot-data (xarm_description, BSD-3-Clause, from xArm-Developer/xarm_ros2),
# a bare 7-dof arm, with our Franka hand at its flange (link_eef: z out of the flange face).
name: xarm7
urdf: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf
srdf: package://example-robot-data/robots/xarm_description/srdf/xarm7.srdf
franka_hand: {flange: link_eef, pose: {xyz: [0, 0, 0], rpy: [0, 0, 0]}}
# The Panda's start gripper pose (0.307, 0, 0.470), pointing down, reached with joints 1, 3, 5, 7 at 0.
start_q: [0.0, -0.4928, 0.0, 1.257, 0.0, 1.7498, 0.0]
