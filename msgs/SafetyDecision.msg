# A go / slow / stop decision of a robot's planned path against forecast people.
# One per new forecast (a forecast_stamp not decided on before: republished copies of a forecast get
# none), and, while no fresh forecast comes (older than max_age_s), a stop check_hz times a second.
# probabilities[i]: probability (sum of sample weights) that agent_ids[i] comes within the safety radius
# of the robot's planned path within the horizon; min_time_s[i]: the earliest such time, in any
# sample, in seconds after that agent's forecast stamp (-1: none). A stop for a stale forecast lists
# its agents with probability 1 and -1; a stop for no fresh forecast lists none.
# header.stamp: when decided; forecast_stamp: the stamp of the forecast it was decided on (a body
# forecast deciding alone: its header.stamp; no fresh forecast: the last one's).
uint8 GO = 0
uint8 SLOW = 1
uint8 STOP = 2
std_msgs/Header header
builtin_interfaces/Time forecast_stamp
uint8 decision
string reason
float64 safety_radius
float64 horizon_s
uint32[] agent_ids
float32[] probabilities
float32[] min_time_s
