# The outcome of one planning job.

# The id the planning service gave the job.
uint64 job_id

# True when a collision-free path was found; message says why not otherwise.
bool success
string message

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

# The time-parameterized robot trajectory (arm and finger joints).
trajectory_msgs/JointTrajectory trajectory

# The trajectory cut into manipulation steps, in order.
ManipulationStep[] steps
