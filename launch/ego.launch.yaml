# Ego-pose estimation and forecasting: head camera (a bag, or a live camera) → optical flow → ego_pose,
# composed in one process (zero-copy between the nodes). ego_pose reads the pose off the video (PoseReg) and
# has the simulated humanoid follow it in MuJoCo inside the same process (mode:=policy: EgoPose's
# video-conditioned policy drives it instead) and publishes /ego_pose (HumanPose, 30 Hz)
# and /ego_pose_forecast (PoseForecast, 3 s, every 0.3 s). A monitor prints rate, latency, fail-safe
# resets and, when the bag carries ground truth (/human_pose), the pose error, once a second.
#
#   physpose launch ego.launch.yaml                                   # the demo bag (recordings/demo_walk.mcap)
#   physpose launch ego.launch.yaml bag:=walk.mcap fail_safe:=naive
#   physpose launch ego.launch.yaml mode:=policy                      # EgoPose's policy and value fail-safe
#   physpose launch ego.launch.yaml camera:=true video:=0             # a V4L2 head camera instead of a bag
launch:
  - arg: {name: bag, default: $(find-pkg-share physpose)/recordings/demo_walk.mcap, description: "bag with /ego/image_raw/compressed (and /human_pose ground truth)"}
  - arg: {name: rate, default: "1.0", description: playback speed factor}
  - arg: {name: camera, default: "false", description: "true: a live camera (video:=) instead of the bag"}
  - arg: {name: video, default: "0", description: "the camera: a V4L2 index, a video file or a stream URL (camera:=true)"}
  - arg: {name: models, default: "", description: "EgoPose model folder (empty: models/egopose)"}
  - arg: {name: fail_safe, default: value, description: "value, naive or off"}
  - arg: {name: mode, default: tracked, description: "tracked (PoseReg followed by the body tracker; forecasts from the learned forecaster, followed physically), policy (EgoPose's video-conditioned policy) or posereg (kinematic)"}
  - arg: {name: forecast, default: "true", description: publish forecasts on /ego_pose_forecast}
  - arg: {name: report_s, default: "1.0", description: seconds between the monitor's lines}
  - arg: {name: frame_topic, default: /ego/image_raw/compressed, description: "where latency is measured from (camera:=true: /ego/image)"}
  - arg: {name: frame_type, default: sensor_msgs/msg/CompressedImage, description: "its type (camera:=true: sensor_msgs/msg/Image)"}

  - container:
      name: ego
      required: true
      composable_node:
        - pkg: physpose
          exec: image_decoder
          name: image_decoder
          unless: $(var camera)
          remap:
            - {from: image_raw/compressed, to: /ego/image_raw/compressed}
            - {from: image, to: /ego/image}
        - pkg: physpose
          exec: opencv_camera
          name: camera
          if: $(var camera)
          param:
            - {name: source, value: $(var video)}
            - {name: width, value: 320}
            - {name: height, value: 240}
          remap:
            - {from: image_raw, to: /ego/image}
            - {from: image_raw/compressed, to: /ego/image_raw/compressed}
        - pkg: physpose
          exec: optical_flow
          name: optical_flow
          param:
            - {name: report_s, value: 0.0}
          remap:
            - {from: image, to: /ego/image}
            - {from: optical_flow, to: /ego/optical_flow}
        - pkg: physpose
          exec: ego_pose
          name: ego_pose
          param:
            - {name: models, value: $(var models)}
            - {name: fail_safe, value: $(var fail_safe)}
            - {name: mode, value: $(var mode)}
            - {name: forecast, value: $(var forecast)}
            - {name: report_s, value: 0.0}
          remap:
            - {from: optical_flow, to: /ego/optical_flow}
            - {from: ego_pose, to: /ego_pose}
            - {from: ego_pose_forecast, to: /ego_pose_forecast}
        - pkg: physpose
          exec: pose_monitor
          name: pose_monitor
          param:
            - {name: frame_type, value: $(var frame_type)}
            - {name: report_s, value: $(var report_s)}
          remap:
            - {from: frame, to: $(var frame_topic)}
            - {from: pose, to: /ego_pose}
            - {from: ground_truth, to: /human_pose}
            - {from: forecast, to: /ego_pose_forecast}
        # last: the player starts playing when it is built, so everything downstream exists by then
        - pkg: physpose
          exec: player
          name: player
          unless: $(var camera)
          param:
            - {name: bag, value: ["$(var bag)"]}
            - {name: rate, value: $(var rate)}
            - {name: clock, value: 30.0}
            - {name: topics, value: [/ego/image_raw/compressed, /human_pose]}
            - {name: wait_matching, value: 5.0}
