# Ground plane of recordings/demo_walk.mcap's cam0: the generator's world floor (z = 0, origin at the world
# origin, x and y the simulation's), from cam0_extrinsics of the demo_walk.npz that `physpose sim generate`
# writes beside the bag (the command in recordings/README.md), through physpose.simpoe.kinfit.ground_from_extrinsics.
# With it, body_pose's poses are in the bag's ground-truth (/human_pose) world frame.
camera_name: cam0_optical_frame
frame: REP 103 ground frame (x forward, y left, z up); transform maps optical-frame points into it
origin: board
height_m: 1.850324
pitch_deg: 10.651336
roll_deg: 0.0
yaw_deg: -110.465064
ground_from_optical:
  rows: 4
  cols: 4
  data: [-0.9368855520481698, 0.06462394375975775, -0.34361200249166446, 1.5286317597218855, 0.34963618571794874, 0.17316639895428992, -0.9207431432868821, 3.5019252803213936, 0.0, -0.9827701380109896, -0.18483196648269645, 1.8503243836643488, 0.0, 0.0, 0.0, 1.0]
