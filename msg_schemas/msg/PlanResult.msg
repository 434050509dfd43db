# The outcome of one planning job.

# The id the planning service gave the job.
uint64 job_id

# True when a collision-free path was found; message says why not otherwise.
bool success
string message

# The demonstration planned from: "<n> frame(s) from <topic>", "bag <path>", "the task's bag
# <path>" or "the placements of task <name> (no demonstration)"; empty when refused before.
string demonstration

# Which planner ran: demo_guided, keypoint or hpp.
string planner

# Planner iterations (for hpp: roadmap nodes).
uint32 iterations

# Wall-clock planning time in seconds.
float64 planning_time

# Sum of joint-space Euclidean distances between consecutive robot configurations (rad / m).
float64 path_length

# Number of grasps along the path.
uint32 num_grasps

# Number of trees the multi-tree planner grew.
uint32 num_trees

# The time-parameterized robot trajectory: arm and finger joints, or the arm's only (the node's
# trajectory_joints parameter). header.stamp is zero: the trajectory starts when it is received.
trajectory_msgs/JointTrajectory trajectory

# The trajectory cut into manipulation steps, in order.
ManipulationStep[] steps
