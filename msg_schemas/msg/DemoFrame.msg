# One video frame of a human demonstration, as a pose estimator and a hand-contact detector see it.

# stamp: time of the video frame; frame_id: the frame the poses are expressed in (the world frame).
std_msgs/Header header

# Ids of the objects seen in this frame (scene object ids, e.g. "cracker_box").
string[] object_ids

# Pose of each object, one per entry of object_ids, in header.frame_id.
geometry_msgs/Pose[] poses

# Per object: true when the demonstrator's hand holds it in this frame.
bool[] grasped

# Per object: pose-estimate confidence in [0, 1]. Empty when the estimator gives none.
float32[] confidence
