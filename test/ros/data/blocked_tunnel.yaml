# A pick from one side of the tunnel's invisible walls to the other through an opening too small for
# the box: grasp and release are reachable, the carry never is, so a search runs until it is
# cancelled or times out (hundreds of iterations a second). Written out in full so that edits of
# config/tasks/tunnel.yaml cannot make it solvable. Used by test/ros and tools/hostile_node.py.
name: blocked_tunnel
description: infeasible by construction (a long job)
default_robot: panda
furniture:
- id: table
  type: table
  pose:
    xyz:
    - 0.0
    - 0.0
    - 0.75
    quat_xyzw:
    - 0
    - 0
    - 0
    - 1
  params:
    desk_size:
    - 0.8
    - 1.1
    - 0.75
    leg_display: true
- id: tunnel
  type: tunnel
  pose:
    xyz:
    - 0.0
    - 0.0
    - 0.75
    quat_xyzw:
    - 0
    - 0
    - 0
    - 1
  params:
    lengths:
    - 0.055
    - 0.02
    - 0.02
    tunnel_walls_thickness: 0.16
    collision_walls_thickness: 0.1
objects:
- id: sugar_box
  type: YCBV_03
  placements:
  - support: table
    pose:
      xyz:
      - -0.22
      - 0.0
      - 0.841036823
      quat_xyzw: &id001
      - -0.001713807612
      - 0.005794301926
      - 0.707093872456
      - 0.707093872456
  - support: table
    pose:
      xyz:
      - 0.22
      - 0.0
      - 0.841036823
      quat_xyzw: *id001
sequence:
- sugar_box
robots:
  panda:
    base_poses:
    - xyz:
      - 0.068480844
      - -0.446042657
      - 0.76778497
      quat_xyzw:
      - 0.0
      - 0.0
      - 0.517273450361
      - 0.85582017828
