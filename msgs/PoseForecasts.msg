# The body forecasts of every person a motion forecaster follows, at one instant.
# ids[i] is the person id (HumanPoses.ids, or the ego wearer's id) of forecasts[i]; both arrays have one
# entry per person with a forecast, in increasing id. Each forecast is a full PoseForecast whose
# header.stamp is the time of the last past pose it was computed from (its samples are dt apart after it),
# in this header's frame_id.
std_msgs/Header header
uint32[] ids
PoseForecast[] forecasts
