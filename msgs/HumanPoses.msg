# The poses of every person a third-person estimator follows in one camera frame.
# ids[i] is the track id (physpose_msgs/Keypoints2D.track_ids) of poses[i]; both arrays have one entry per
# person, in increasing id; an empty frame (nobody followed) has none. Each pose is a full HumanPose: its
# header repeats this header; body_positions and root_pose are in header.frame_id (the camera's ground
# frame: z up, z = 0 on the floor); value is 0 (no value function), fail_safe true on a reset.
std_msgs/Header header
uint32[] ids
HumanPose[] poses
