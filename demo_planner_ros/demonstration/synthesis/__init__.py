"""A simulated demonstrator: noise-free object motions of a task, and an estimator-like noisy copy.

The demonstrator picks the task's objects in `Task.sequence` order. Each pick: every object rests
(the hand reaches), the hand closes (grasp flag up, object still), the object is carried along a
collision-free path, held still while the hand opens, released, and everything rests again. A carry
is a chain of via points joined by overlapping minimum-jerk sub-movements (Flash & Hogan's model of
human via-point reaching): straight vertical lift off an open support, a transit high enough to clear
what lies between start and goal, a horizontal slide through the opening of a covering piece (shelf
compartment, tunnel), and a vertical set-down. The orientation is slerped with a minimum-jerk law
during the transit only. Every carry is checked against the furniture and the resting objects with
coal on a fine time grid; where it collides, corners are no longer cut (sub-movement overlap 0) and
then the transit is raised, until it passes.

The noisy copy adds what a pose estimator and a hand-contact detector do: Gaussian pose jitter per
frame, outlier frames, NaN poses and lost frames around grasps (hand occlusion), and contact flicker.
Every random draw comes from one `numpy.random.Generator` seeded by the caller.

Placements on the robot platform (`scene.task.ROBOT_PLATFORM`, poses in the platform link frame):
the demonstration then carries one more row, the pseudo-object "robot_platform" (a tray, as the TRAY
row of the benchmark's waiter recording), whose pose is the platform link's. The demonstrator carries
it like a waiter: it rests next to the furniture the objects of a run of platform picks come from or
go to (the robot's start pose slid towards those placements until the tray's footprint clears all
furniture by `platform_clearance`, yaw jittered), and between two such runs it drives there on a
straight minimum-jerk path. Objects on it ride along rigidly (world pose = tray pose * placement). The
tray is never flagged as grasped; its collision body is a thin box under the platform surface polygon,
checked against the furniture (and the riding objects too) along every drive. Its estimator noise acts
about the tray's surface centre (what a camera sees), not the link origin on the floor.

One concept per module: `params` (settings, SynthesisError), `demonstrator` (the picks in order),
`route` (carry routes), `motion` (minimum-jerk laws), `extents` (where shapes reach), `check`
(collision checking with coal), `platform` (the tray) and `noise` (the estimator model).
"""

from demo_planner_ros.demonstration.synthesis.check import (
    PathCheck,
    PathChecker,
    check_demonstration,
    check_platform_drives,
)
from demo_planner_ros.demonstration.synthesis.demonstrator import Synthesis, synthesize, synthesize_with_report
from demo_planner_ros.demonstration.synthesis.motion import minimum_jerk
from demo_planner_ros.demonstration.synthesis.noise import add_noise
from demo_planner_ros.demonstration.synthesis.params import SynthesisError, SynthParams
from demo_planner_ros.demonstration.synthesis.platform import (
    PLATFORM_ID,
    DriveReport,
    platform_robot,
    platform_start_pose,
    platform_surface,
    surface_centre,
    tray_object_type,
)
from demo_planner_ros.demonstration.synthesis.route import MAX_LIFT, CarryReport
from demo_planner_ros.geometry import quaternion_angles as quat_angle  # the name importers use
