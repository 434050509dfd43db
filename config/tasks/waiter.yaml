name: waiter
description: a mobile KMR iiwa loads three objects from the table onto its platform, drives to the shelf and unloads
  them there
demonstration: ../../bags/waiter.mcap
default_robot: kmr_iiwa
furniture:
- id: table
  type: table
  pose:
    xyz: [0.0, 0.0, 0.75]
    quat_xyzw: [0.0, 0.0, 0.0, 1.0]
  params:
    desk_size: [1.5, 1.1, 0.75]
    leg_display: true
- id: shelf
  type: shelf
  pose:
    xyz: [0.0, 3.0, 1.2]
    quat_xyzw: [0.0, 0.0, 0.707106781187, 0.707106781187]
  params: {display_inside_shelf: true}
objects:
- id: cracker_box
  type: YCBV_02
  placements:
  - support: table
    pose:
      xyz: [0.25, 0.3, 0.858]
      quat_xyzw: [0.0, 0.0, 0.0, 1.0]
  - support: robot_platform
    pose:
      xyz: [-0.3, -0.17, 0.808]
      quat_xyzw: [0.0, 0.0, 0.0, 1.0]
  - support: shelf
    pose:
      xyz: [-0.3, 2.97, 1.308]
      quat_xyzw: [0.0, 0.0, 0.707106781187, 0.707106781187]
- id: sugar_box
  type: YCBV_03
  placements:
  - support: table
    pose:
      xyz: [0.0, 0.3, 0.841036823]
      quat_xyzw: [0.0028853452, 0.005309035168, 0.0, 0.999981744298]
  - support: robot_platform
    pose:
      xyz: [-0.3, 0.03, 0.791036823]
      quat_xyzw: [0.0028853452, 0.005309035168, 0.0, 0.999981744298]
  - support: shelf
    pose:
      xyz: [0.0, 2.97, 1.291036823]
      quat_xyzw: [-0.001713807612, 0.005794301926, 0.707093872456, 0.707093872456]
- id: mustard_bottle
  type: YCBV_05
  placements:
  - support: table
    pose:
      xyz: [-0.25, 0.3, 0.847]
      quat_xyzw: [0.0, 0.0, 0.0, 1.0]
  - support: robot_platform
    pose:
      xyz: [-0.3, 0.2, 0.797]
      quat_xyzw: [0.0, 0.0, 0.0, 1.0]
  - support: shelf
    pose:
      xyz: [0.3, 2.97, 1.297]
      quat_xyzw: [0.0, 0.0, 0.707106781187, 0.707106781187]
sequence: [cracker_box, sugar_box, mustard_bottle, cracker_box, sugar_box, mustard_bottle]
robots:
  kmr_iiwa:
    sampling:
      x: [-0.2, 0.2]
      y: [-0.2, 0.2]
      z: [0.0, 0.0]
      yaw: [-0.2, 0.2]
    base_poses:
    - xyz: [0.178470001, -0.137244821, 0.0]
      quat_xyzw: [0.0, 0.0, 0.010285342843, 0.999947104462]
    - xyz: [0.055007414, 0.062352701, 0.0]
      quat_xyzw: [0.0, 0.0, -0.020912738727, 0.999781304766]
    - xyz: [-0.056018869, -0.177729424, 0.0]
      quat_xyzw: [0.0, 0.0, -0.088304040892, 0.996093568076]
    - xyz: [0.19951372, -0.003315325, 0.0]
      quat_xyzw: [0.0, 0.0, 0.080820380606, 0.99672868228]
    - xyz: [-0.076768128, -0.039336831, 0.0]
      quat_xyzw: [0.0, 0.0, -0.0063962714, 0.999979543647]
    - xyz: [0.093616279, 0.044741534, 0.0]
      quat_xyzw: [0.0, 0.0, 0.074433387516, 0.99722598784]
    - xyz: [0.119883868, -0.01641828, 0.0]
      quat_xyzw: [0.0, 0.0, -0.027106103493, 0.999632562071]
    - xyz: [-0.153430371, -0.021642715, 0.0]
      quat_xyzw: [0.0, 0.0, 0.060330084093, 0.998178481512]
    - xyz: [-0.147686247, 0.124057171, 0.0]
      quat_xyzw: [0.0, 0.0, -0.047070327037, 0.998891577856]
    - xyz: [0.154268561, 0.004936978, 0.0]
      quat_xyzw: [0.0, 0.0, 0.018365259704, 0.999831344396]
