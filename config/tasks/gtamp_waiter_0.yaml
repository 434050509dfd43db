name: gtamp_waiter_0
description: 'GuidedTAMPBenchmark recording waiter_0.pkl: 3 object(s), 6 grasp(s)'
demonstration: ../../bags/gtamp_waiter_0.mcap
default_robot: kmr_iiwa
key_poses: task
segmentation: {min_contact_frames: 1, min_release_frames: 1, refuse_resting_motion: false}
furniture:
- id: table
  type: table
  pose:
    xyz: [0.2, 0.15, 0.75]
    quat_xyzw: [0.0, 0.0, 0.0, 1.0]
  params:
    desk_size: [1.5, 1.1, 0.75]
    leg_display: true
- id: shelf
  type: shelf
  pose:
    xyz: [0.3, 2.75, 1.0]
    quat_xyzw: [0.0, 0.0, 0.707106781187, 0.707106781187]
  params: {display_inside_shelf: true}
objects:
- id: cracker_box
  type: YCBV_02
  placements:
  - support: table
    pose:
      xyz: [0.798094043, 0.441337706, 0.858120581]
      quat_xyzw: [6.7488018e-05, 8.8077768e-05, 0.09701015281, 0.995283385745]
  - support: robot_platform
    pose:
      xyz: [-0.247892543, 0.166224949, 0.808]
      quat_xyzw: [-0.0, 0.0, -0.973496735623, 0.228700908901]
  - support: shelf
    pose:
      xyz: [0.694956721, 2.763969406, 1.108228777]
      quat_xyzw: [-1.609407e-06, 5.1529611e-05, -0.296012717133, 0.955183997268]
- id: sugar_box
  type: YCBV_03
  placements:
  - support: table
    pose:
      xyz: [0.575908297, 0.509643088, 0.840942834]
      quat_xyzw: [0.00396918878, 0.011582382053, 0.162376814438, 0.986652858963]
  - support: robot_platform
    pose:
      xyz: [-0.244284836, -0.016205393, 0.791036823]
      quat_xyzw: [0.005654235463, -0.002130890113, -0.990555108355, 0.136981992394]
  - support: shelf
    pose:
      xyz: [0.557439861, 2.687390339, 1.091047646]
      quat_xyzw: [0.007767651508, 0.009317629012, -0.197971461164, 0.980132718536]
- id: mustard_bottle
  type: YCBV_05
  placements:
  - support: table
    pose:
      xyz: [0.374896651, 0.60735955, 0.847173147]
      quat_xyzw: [6.2945646e-05, -1.3471538e-05, -0.50387120073, 0.863778796296]
  - support: robot_platform
    pose:
      xyz: [-0.08532369, -0.147077096, 0.797]
      quat_xyzw: [-0.0, 0.0, 0.89987632005, 0.436145169195]
  - support: shelf
    pose:
      xyz: [0.383548114, 2.614461783, 1.097240894]
      quat_xyzw: [-1.6767061e-05, 2.131511e-05, -0.723775152341, 0.690035889007]
sequence: [mustard_bottle, sugar_box, cracker_box, cracker_box, sugar_box, mustard_bottle]
robots:
  kmr_iiwa:
    base_poses:
    - xyz: [0.0, 0.0, 0.0]
      quat_xyzw: [0.0, 0.0, 0.0, 1.0]
    start_q: [0.2, 2.2, -3.141592653589793, 0.0, -0.7853981633974483, 0.0, -1.5707963267948966, 0.0, 1.5707963267948966,
      0.7853981633974483, 0.0, 0.0]
