# One step of a manipulation plan, as a range of points of the plan's JointTrajectory.

# What the robot does over the range:
#   transit  - moves with the gripper empty
#   approach - moves the open gripper onto a handle along the approach axis
#   grasp    - closes the fingers on the object
#   transfer - carries the held object
#   release  - opens the fingers, the object rests on a support
#   retreat  - backs the gripper away from the handle along the approach axis
string action

# The object grasped, carried or released (empty for transit).
string object_id

# The handle the gripper holds the object by (empty for transit).
string handle

# Index of the first and of the last trajectory point of the step (inclusive).
uint32 first_point
uint32 last_point
