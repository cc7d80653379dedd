# The whole mission as one graph, on the demo bag by default (recordings/demo_walk.mcap: a walker seen by a
# head camera and by a third-person camera, with its ground truth):
#
#   ego camera → image decoder → optical flow → ego_pose (EgoPose: the wearer's simulated pose, 3 s forecasts)
#   cam0       → image decoder → BlazePose keypoints → body_pose (SimPoE: everyone's simulated pose)
#                                                   → motion_forecast (DLow: 10 body futures per person)
#                                                   ↘ tracker (feet on the floor) → trajectories (AgentFormer)
#   trajectories + motion forecasts → planner (go / slow / stop for a robot's path)
#
#   body_pose → hri_bodies (REP-155: /humans/bodies/..., /tf, the humanoid's URDF)
#   body_pose + forecasts → scene (/scene for Foxglove, /markers for RViz); foxglove:=true serves it all live
#   rerun:=true: the rerun_view node (its own process) shows cameras, keypoints, bodies, forecasts and paths in
#   Rerun on one timeline (rerun_sink: serve, a viewer's rerun+http:// URL, or FILE.rrd)
#   trajectories → predicted_paths (Autoware PredictedObjects, people_msgs/People for Nav2)
#
# Four processes (containers) joined by Zenoh: `vision` (cam0's keypoints), `body` (the simulation), `people`
# and `ego`. Every node publishes diagnostic_msgs/DiagnosticArray on /diagnostics each diagnostics_s; the
# summary node (in `ego`) prints
# them as one screen each report_s: rate, frame-to-pose latency, fail-safe resets, residual and error
# against the bag's ground truth per output, CPU % per process, any node not OK. The planner logs each
# change of decision.
#
#   physpose launch physpose.launch.yaml --duration 20
#   physpose launch physpose.launch.yaml ego:=false          # the third-person half only
#   physpose launch physpose.launch.yaml cam0_live:=true video:=/dev/video0 \
#       camera_info:=cam0.yaml ground:=cam0_ground.yaml      # a live V4L2 camera (oak:=true: an OAK)
#
# cam0_live:=true is live input only: the demo bag is not played (no head camera, no /clock, no ground truth),
# so the egocentric half, whose only source is a bag's head camera, does not run, and every node is on wall time.
launch:
  - arg: {name: bag, default: $(find-pkg-share physpose)/recordings/demo_walk.mcap, description: "bag with /ego/image_raw/compressed, /cam0/image_raw/compressed, /cam0/camera_info (and /human_pose ground truth)"}
  - arg: {name: ego, default: "true", description: "run the egocentric half (ego camera → EgoPose; not with cam0_live)"}
  - arg: {name: body, default: "true", description: "run the third-person half (cam0 → SimPoE → motion forecasts)"}
  - arg: {name: people, default: "true", description: "run the trajectories half (tracker → AgentFormer) and the planner"}
  - arg: {name: cam0_live, default: "false", description: "cam0 from a live camera instead of the bag (then pass its camera_info and ground): nothing is played from the bag, the ego half is off, wall time"}
  - arg: {name: use_sim_time, default: "true", description: "the forecasters and the planner follow the bag's /clock (false: wall time; always with cam0_live)"}
  - arg: {name: video, default: "0", description: "with cam0_live: the OpenCV source (a V4L2 index or /dev/video path, a video file, a URL)"}
  - arg: {name: video_loop, default: "false", description: "with cam0_live and a video file: start over at its end"}
  - arg: {name: video_fps, default: "0", description: "with cam0_live and a video file: play at this rate (0: the file's own)"}
  - arg: {name: width, default: "0", description: "with cam0_live: frames resized to this width (with height; 0: as delivered)"}
  - arg: {name: height, default: "0", description: "with cam0_live: frames resized to this height (0: as delivered)"}
  - arg: {name: max_people, default: "8", description: "people given keypoints (BlazePose's landmarks): the tallest in the picture; the rest are boxes for the tracker"}
  - arg: {name: bodies, default: "3", description: "people given a simulated body (body_pose): the nearest of those with keypoints"}
  - arg: {name: oak, default: "false", description: "with cam0_live: an OAK (depthai) instead of the OpenCV source"}
  - arg: {name: camera_info, default: $(find-pkg-share physpose)/calibration/demo_cam0.yaml, description: "cam0's camera_info YAML (the tracker)"}
  - arg: {name: ground, default: $(find-pkg-share physpose)/calibration/demo_cam0_ground.yaml, description: "cam0's ground-plane YAML"}
  - arg: {name: fold, default: zara1, description: "AgentFormer model (an ETH/UCY fold's)"}
  - arg: {name: path, default: "[-3.0, -2.6, 3.0, -2.6]", description: "the robot's planned path x0, y0, x1, y1, ... (m, ground frame)"}
  - arg: {name: rate, default: "1.0", description: playback speed factor}
  - arg: {name: report_s, default: "1.0", description: "seconds between summaries"}
  - arg: {name: diagnostics_s, default: "1.0", description: "seconds between each node's /diagnostics (diagnostic_msgs/DiagnosticArray; 0: none)"}
  - arg: {name: lines, default: "false", description: "also print each pose monitor's own line"}
  - arg: {name: foxglove, default: "false", description: "serve the bus to Foxglove on ws://127.0.0.1:8765 (needs physpose[view]; open launch/foxglove_layout.json)"}
  - arg: {name: ego_forecast_period_s, default: "1.0", description: "seconds of stream between EgoPose's 3 s forecasts, each a simulated rollout (on 2 cores: 12 % of a core at 1.0, 40 % at 0.3, ego.launch's)"}
  - arg: {name: opencv_threads, default: "0", description: "OpenCV's threads in the ego process (cv2.setNumThreads; 0: OpenCV's default, one per core)"}
  - arg: {name: scene_hz, default: "10.0", description: "updates a second of the 3D scene (/scene, /markers), a viewer's refresh (0: one per pose, 30 Hz)"}
  - arg: {name: rerun, default: "false", description: "show the graph in Rerun (the rerun_view node in a process of its own; needs physpose[view])"}
  - arg: {name: rerun_sink, default: serve, description: "with rerun: 'serve' (a gRPC server: rerun --connect with the logged URL), a viewer's rerun+http://HOST:PORT/relay, or FILE.rrd"}
  - arg: {name: summary_json, default: "", description: "write the run's medians (the summary's) to this JSON file"}
  # what a live cam0 replaces: the bag, so also its head camera (the ego half's input) and its /clock
  - let: {name: ego_half, value: $(var ego)}
  # what the player waits for besides its own topics' subscribers: the last input made by each process it does
  # not reach directly (the body container's body_monitor, the vision container's keypoints, the people
  # container's planner), so that a process slow to start on a loaded machine does not miss the 20 s bag
  - let: {name: wait_body, value: ""}
  - let: {name: wait_vision, value: ""}
  - let: {name: wait_people, value: ""}
  - group:
      if: $(var body)
      scoped: false
      children:
        - let: {name: wait_body, value: /body_pose}
        - let: {name: wait_vision, value: /cam0/image}
  - group:
      if: $(var people)
      scoped: false
      children:
        - let: {name: wait_people, value: /pose_forecast}
  - group:
      if: $(var cam0_live)
      scoped: false
      children:
        - let: {name: ego_half, value: "false"}
        - let: {name: use_sim_time, value: "false"}

  - container:
      name: camera
      if: $(var cam0_live)
      composable_node:
        - pkg: physpose
          exec: opencv_camera
          name: cam0
          unless: $(var oak)
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: source, value: $(var video)}
            - {name: loop, value: $(var video_loop)}
            - {name: fps, value: $(var video_fps)}
            - {name: width, value: $(var width)}
            - {name: height, value: $(var height)}
            - {name: camera_info_url, value: $(var camera_info)}
            - {name: frame_id, value: cam0_optical_frame}
            - {name: compressed, value: true}
            - {name: publish_raw, value: false}
          remap:
            - {from: image_raw/compressed, to: /cam0/image_raw/compressed}
            - {from: camera_info, to: /cam0/camera_info}
        - pkg: physpose
          exec: oak_camera
          name: oak
          if: $(var oak)
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: compressed, value: true}
            - {name: frame_id, value: cam0_optical_frame}
          remap:
            - {from: image_raw/compressed, to: /cam0/image_raw/compressed}
            - {from: image_raw, to: /cam0/image_raw}
            - {from: camera_info, to: /cam0/camera_info}

  - container:
      name: vision
      if: $(var body)
      composable_node:
        - pkg: physpose
          exec: image_decoder
          name: cam0_decoder
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: image_raw/compressed, to: /cam0/image_raw/compressed}
            - {from: image, to: /cam0/image}
        - pkg: physpose
          exec: keypoints
          name: keypoints
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: model, value: $(find-pkg-share physpose)/models/blazepose/pose_landmark_full.yaml}
            # everyone in the picture: MoveNet MultiPose's person boxes every 3rd frame (on a worker thread),
            # tracked as boxes; BlazePose's landmarks on the max_people tallest (physpose.keypoints.crowd;
            # detector and threshold are its DETECTOR_CARD and DETECTOR_SCORE)
            - {name: detector, value: $(find-pkg-share physpose)/models/movenet/movenet.yaml}
            - {name: detect_every, value: 3}
            - {name: score_threshold, value: 0.3}
            - {name: max_people, value: $(var max_people)}
            # BlazePose lite's landmarks for the people after the 3 tallest (3.1 against 4.8 ms a person)
            - {name: far_model, value: $(find-pkg-share physpose)/models/blazepose/pose_landmark_lite.yaml}
            - {name: near_people, value: 3}
            - {name: publish_bodies, value: false}
            - {name: report_s, value: 0.0}
          remap:
            - {from: image, to: /cam0/image}
            - {from: keypoints, to: /cam0/detections}
  # the simulation in a process of its own: beside the keypoints in one interpreter, the two took turns at
  # Python's lock (TUD-Stadtmitte at 640x480, 5 people: keypoints 15 Hz in one process, 23 Hz in two)
  - container:
      name: body
      if: $(var body)
      composable_node:
        - pkg: physpose
          exec: body_pose
          name: body_pose
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: ground, value: $(var ground)}
            - {name: max_people, value: $(var bodies)}
            - {name: report_s, value: 0.0}
          remap:
            - {from: keypoints, to: /cam0/detections}
            - {from: camera_info, to: /cam0/camera_info}
            - {from: body_poses, to: /body_poses}
            - {from: body_pose, to: /body_pose}
        - pkg: physpose
          exec: hri_bodies
          name: hri_bodies
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: body_poses, to: /body_poses}
            - {from: keypoints, to: /cam0/detections}
        - pkg: physpose
          exec: scene
          name: scene
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: max_hz, value: $(var scene_hz)}
          remap:
            - {from: body_poses, to: /body_poses}
            - {from: pose_forecasts, to: /pose_forecasts}
            - {from: trajectories, to: /trajectories}
            - {from: scene, to: /scene}
            - {from: markers, to: /markers}
        - pkg: physpose
          exec: foxglove_bridge
          name: foxglove_bridge
          if: $(var foxglove)
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
        - pkg: physpose
          exec: motion_forecast
          name: motion_forecast
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: use_sim_time, value: $(var use_sim_time)}
            - {name: report_s, value: 0.0}
          remap:
            - {from: body_poses, to: /body_poses}
            - {from: ego_pose, to: /no_ego_pose}
            - {from: pose_forecast, to: /pose_forecast}
            - {from: pose_forecasts, to: /pose_forecasts}
        - pkg: physpose
          exec: pose_monitor
          name: body_monitor
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: frame_type, value: sensor_msgs/msg/CompressedImage}
            - {name: report_s, value: $(var report_s)}
            - {name: label, value: body_pose}
            - {name: print_lines, value: $(var lines)}
          remap:
            - {from: frame, to: /cam0/image_raw/compressed}
            - {from: pose, to: /body_pose}
            - {from: ground_truth, to: /human_pose}

  - container:
      name: people
      if: $(var people)
      composable_node:
        - pkg: physpose
          exec: tracker
          name: tracker
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: use_sim_time, value: $(var use_sim_time)}
            - {name: camera_info_url, value: $(var camera_info)}
            - {name: ground, value: $(var ground)}
          remap:
            - {from: keypoints, to: /cam0/detections}
            - {from: agents, to: /agents}
        - pkg: physpose
          exec: trajectories
          name: trajectories
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: use_sim_time, value: $(var use_sim_time)}
            - {name: fold, value: $(var fold)}
          remap:
            - {from: agents, to: /agents}
            - {from: trajectories, to: /trajectories}
        - pkg: physpose
          exec: predicted_paths
          name: predicted_paths
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: trajectories, to: /trajectories}
            - {from: objects, to: /perception/object_recognition/objects}
            - {from: people, to: /people}
        - pkg: physpose
          exec: planner
          name: planner
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: use_sim_time, value: $(var use_sim_time)}
            - {name: path, value: $(var path)}
            - {name: speed, value: 0.5}
            - {name: path_start_s, value: 2.0}
          remap:
            - {from: trajectories, to: /trajectories}
            - {from: pose_forecast, to: /pose_forecast}
            - {from: decision, to: /decision}

  - container:
      name: ego
      required: true
      composable_node:
        - pkg: physpose
          exec: image_decoder
          name: ego_decoder
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          if: $(var ego_half)
          remap:
            - {from: image_raw/compressed, to: /ego/image_raw/compressed}
            - {from: image, to: /ego/image}
        - pkg: physpose
          exec: optical_flow
          name: optical_flow
          if: $(var ego_half)
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: report_s, value: 0.0}
            - {name: opencv_threads, value: $(var opencv_threads)}
          remap:
            - {from: image, to: /ego/image}
            - {from: optical_flow, to: /ego/optical_flow}
        - pkg: physpose
          exec: ego_pose
          name: ego_pose
          if: $(var ego_half)
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: report_s, value: 0.0}
            - {name: forecast_period_s, value: $(var ego_forecast_period_s)}
          remap:
            - {from: optical_flow, to: /ego/optical_flow}
            - {from: ego_pose, to: /ego_pose}
            - {from: ego_pose_forecast, to: /ego_pose_forecast}
        - pkg: physpose
          exec: pose_monitor
          name: ego_monitor
          if: $(var ego_half)
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: frame_type, value: sensor_msgs/msg/CompressedImage}
            - {name: report_s, value: $(var report_s)}
            - {name: label, value: ego_pose}
            - {name: print_lines, value: $(var lines)}
          remap:
            - {from: frame, to: /ego/image_raw/compressed}
            - {from: pose, to: /ego_pose}
            - {from: ground_truth, to: /human_pose}
            - {from: forecast, to: /ego_pose_forecast}
        - pkg: physpose
          exec: summary
          name: summary
          param:
            - {name: report_s, value: $(var report_s)}
            - {name: json_out, value: $(var summary_json)}
        # last: the player waits (wait_matching) until the other processes' subscriptions have matched
        - pkg: physpose
          exec: player
          name: player
          unless: $(var cam0_live)
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: bag, value: ["$(var bag)"]}
            - {name: rate, value: $(var rate)}
            - {name: clock, value: 30.0}
            - {name: topics, value: [/ego/image_raw/compressed, /cam0/image_raw/compressed, /cam0/camera_info, /human_pose]}
            - {name: wait_matching, value: 120.0}  # a bound: it plays as soon as everything has subscribed
            - {name: wait_subscribed, value: ["$(var wait_body)", "$(var wait_vision)", "$(var wait_people)"]}

  - container:
      name: view
      if: $(var rerun)
      composable_node:
        - pkg: physpose
          exec: rerun_view
          name: rerun_view
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
            - {name: sink, value: $(var rerun_sink)}
