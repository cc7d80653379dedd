geometry_msgs/Pose[] path
builtin_interfaces/Duration time_step
# Range: 0.0 to 1.0
float32 confidence
