# The pose of the simulated proxy humanoid (REP 103: x forward, y left, z up; metres, radians).
#   qpos: MuJoCo generalized coordinates: root position (3), root quaternion (4, w x y z), hinge angles.
#   body_positions: len(body_names) x 3, world frame.
# value is the value function's estimate of the current state; fail_safe is true on the step the
# fail-safe reset the humanoid (the estimate before it may have been about to fall).
# residual: the residual root force (N) and torque (N m) that the step into this pose applied, in the
#   root's heading frame (x forward, z up): the non-physical help the simulation took (within its bound).
# failing: this pose belongs to a rollout that is failing: in ground truth, the frames before a reset;
#   from an estimator, a value below the fail-safe's threshold (the state looks like a fall).
std_msgs/Header header
string[] joint_names
float64[] qpos
float64[] qvel
string[] body_names
float64[] body_positions
geometry_msgs/Pose root_pose
float32 value
bool fail_safe
uint32 resets
geometry_msgs/Wrench residual
bool failing
