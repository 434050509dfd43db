"""Import of GuidedTAMPBenchmark recordings (`tasks/data/{task}_{id}.pkl`) as a task of ours + a bag.

A recording (facts sheet section 2) holds the raw demonstration frames (`objects_poses`, `contacts`),
the furniture and the cleaned keyframes (`subgoal_objects_poses`). The importer turns it into:
- a `Task`: furniture entries with the benchmark's constructor params, one object per non-tray row
  (ids of ours: `cracker_box` for YCBV_02, duplicates suffixed `_1`, `_2`...), placements taken from
  the SUBGOALS (per object s0, then s_{2j+1} after each of its grasps; grasp j = the j-th run of
  `contacts` in time order), each placement's support found by the placement test, robots with the
  base poses of the robot-pose pickles and the benchmark's initial q as `start_q`;
- a `Demonstration` of the raw frames (times = frame index / 30 s unless the pickle has `times`).

Pickles are read with a restricted unpickler: only numpy's array/dtype/scalar reconstructors are
resolved (old `numpy.core.*` names mapped to numpy 2's `numpy._core.*`); any other global is refused,
so no code from a recording ever runs and the benchmark's package is not needed.

Subgoals are kept exactly as recorded. Two subgoals count as the same pose by the benchmark's own
SE3 precision (1e-3: resting objects jitter by ~0.03 mm between them), and a placement passes the
benchmark's test on the contact polygons (-0.1 mm < d < 2 mm), nothing is snapped or moved.

Refused, with an error naming the recording, the object and the subgoal: unknown object/furniture
ids, an object held at the first or last frame, two objects held at once, a subgoal count that is not
2 x the grasp runs, a subgoal that rests on no support, and subgoals that break the quasi-static story
(a resting object that changes pose with no grasp of it, facts section 3).

Recordings whose objects ride on the robot platform (waiter, where the TRAY row stands for the KMR
platform): start and goal are s0 and s_last exactly (an object on the platform there is placed in the
platform frame of the robot's start configuration). Their intermediate subgoals break the
quasi-static story (objects turn over or change board while the robot drives) and the platform pose
at them is not recorded, so they are not used, with a warning that lists the breaks: the placement
after a grasp that does not end at the goal is the demonstration's own, segmented relative to the
TRAY row (carried in the bag as the `robot_platform` pseudo-object) and snapped onto the platform
surface (`waiter.platform_placements`).

One concept per module: `recording` (safe reading and validation), `robots` (the benchmark's robots
and the platform), `scene_items` (objects, furniture, the placement test), `subgoals` (grasps and
the quasi-static story), `waiter` (the tray rule) and `importer` (the task and bag).
"""

from demo_planner_ros.demonstration.gtamp.errors import GtampImportError
from demo_planner_ros.demonstration.gtamp.importer import (
    ImportResult,
    PoseCheck,
    check_start_goal,
    import_gtamp,
    import_recording,
)
from demo_planner_ros.demonstration.gtamp.recording import (
    DEFAULT_FPS,
    RECORDING_SEGMENTATION,
    GtampRecording,
    load_pickle,
    read_recording,
    recording_from_dict,
)
from demo_planner_ros.demonstration.gtamp.robots import (
    BENCHMARK_INITIAL_Q,
    BENCHMARK_ROBOTS,
    benchmark_start_q,
    read_robot_poses,
    robot_name,
)
from demo_planner_ros.demonstration.gtamp.scene_items import (
    OBJECT_NAMES,
    SUPPORTED_FURNITURE,
    SUPPORTED_OBJECTS,
    PlacementInfo,
)
from demo_planner_ros.demonstration.gtamp.subgoals import (
    SUBGOAL_PRECISION,
    GraspRun,
    grasp_runs,
    same_pose,
    subgoal_breaks,
)
from demo_planner_ros.demonstration.gtamp.waiter import tray_calibration
