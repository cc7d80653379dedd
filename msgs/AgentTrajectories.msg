# Forecast ground-plane trajectories of N agents (people), K joint samples of T future steps.
# Positions are metres on the ground plane of header.frame_id (x, y; z is up).
#   history: num_agents x history_steps x 2, oldest first, ending at forecast_stamp.
#   samples: num_samples x num_agents x num_steps x 2; step t is at forecast_stamp + (t + 1) * dt.
#   weights: num_samples, summing to 1. Sample k of every agent belongs to one joint future.
# forecast_stamp: the time of the newest positions the forecast was computed from (not when it was
# computed). header.stamp: when this message was published. The trajectories node republishes its
# latest forecast at rate_hz (30 Hz) with a new header.stamp and the same forecast_stamp, so a new
# forecast_stamp means a new forecast (about 3 a second). The tracker's output is this message with
# history_steps 1 and no samples: the tracks' positions at forecast_stamp = header.stamp = the
# detections' stamp.
std_msgs/Header header
builtin_interfaces/Time forecast_stamp
uint32[] agent_ids
uint32 num_agents
uint32 history_steps
uint32 num_samples
uint32 num_steps
float64 dt
float32[] history
float32[] samples
float32[] weights
