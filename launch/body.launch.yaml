# Third-person body estimation: a camera's images (a bag by default: recordings/demo_walk.mcap's cam0) →
# image decoder → 2D keypoints (BlazePose) in one process (`camera`), → body_pose in a second (`body`),
# joined by Zenoh: each has a core of its own, so the two halves of a frame's work overlap (measured: 29-31
# poses/s where one process held 22-30). body_pose fits the
# humanoid to each tracked person's keypoints, refines the fit with the SimPoE policy's refinement unit
# and follows it with that person's own simulated humanoid (MuJoCo, in the same process; the expert's
# control corrected by the policy), publishing /body_poses (HumanPoses, every person, at the
# camera's rate) and /body_pose (HumanPose, the lowest track id). A monitor prints the rate, latency,
# resets and, when the bag carries ground truth (/human_pose), the pose error, once a second.
#
#   physpose launch body.launch.yaml --duration 20                       # the demo bag
#   physpose launch body.launch.yaml blazepose:=false keypoints_topic:=/cam0/keypoints   # the bag's exact keypoints
#   physpose launch body.launch.yaml physics:=false                       # KinPose: the fit only
#   physpose launch body.launch.yaml policy:=none                         # physics without the learned policy
launch:
  - arg: {name: bag, default: $(find-pkg-share physpose)/recordings/demo_walk.mcap, description: "bag with /<camera>/image_raw/compressed and /<camera>/camera_info (and /human_pose ground truth)"}
  - arg: {name: camera, default: cam0, description: "the bag's camera namespace"}
  - arg: {name: ground, default: $(find-pkg-share physpose)/calibration/demo_cam0_ground.yaml, description: "the camera's ground-plane YAML (physpose calibrate ground)"}
  - arg: {name: rate, default: "1.0", description: playback speed factor}
  - arg: {name: model, default: $(find-pkg-share physpose)/models/blazepose/pose_landmark_full.yaml, description: "pose model card"}
  - arg: {name: blazepose, default: "true", description: "run the pose model on the images (false: use the bag's keypoints, keypoints_topic:=/cam0/keypoints)"}
  - arg: {name: keypoints_topic, default: /body/keypoints, description: "keypoints body_pose reads (the model's; /cam0/keypoints: the bag's exact ones)"}
  - arg: {name: physics, default: "true", description: "false: the kinematic fit only (KinPose)"}
  - arg: {name: residual, default: "true", description: "false: no residual root wrench (an ablation)"}
  - arg: {name: policy, default: default, description: "SimPoE model folder (default: models/simpoe; none: the expert alone)"}
  - arg: {name: report_s, default: "1.0", description: seconds between the monitor's lines}

  - container:
      name: body
      required: true
      composable_node:
        - pkg: physpose
          exec: body_pose
          name: body_pose
          param:
            - {name: ground, value: $(var ground)}
            - {name: physics, value: $(var physics)}
            - {name: residual, value: $(var residual)}
            - {name: policy, value: $(var policy)}
            - {name: report_s, value: 0.0}
          remap:
            - {from: keypoints, to: $(var keypoints_topic)}
            - {from: camera_info, to: /$(var camera)/camera_info}
            - {from: body_poses, to: /body_poses}
            - {from: body_pose, to: /body_pose}

  - container:
      name: camera
      required: true
      composable_node:
        - pkg: physpose
          exec: image_decoder
          name: image_decoder
          if: $(var blazepose)
          remap:
            - {from: image_raw/compressed, to: /$(var camera)/image_raw/compressed}
            - {from: image, to: /$(var camera)/image}
        - pkg: physpose
          exec: keypoints
          name: keypoints
          if: $(var blazepose)
          param:
            - {name: model, value: $(var model)}
            - {name: detect_every, value: 10}
            - {name: publish_bodies, value: false}
            - {name: report_s, value: 0.0}
          remap:
            - {from: image, to: /$(var camera)/image}
            - {from: keypoints, to: /body/keypoints}
        - pkg: physpose
          exec: pose_monitor
          name: pose_monitor
          param:
            - {name: frame_type, value: sensor_msgs/msg/CompressedImage}
            - {name: report_s, value: $(var report_s)}
            - {name: label, value: body_pose}
          remap:
            - {from: frame, to: /$(var camera)/image_raw/compressed}
            - {from: pose, to: /body_pose}
            - {from: ground_truth, to: /human_pose}
        # last: the player starts playing when it is built, so everything downstream exists by then
        - pkg: physpose
          exec: player
          name: player
          param:
            - {name: bag, value: ["$(var bag)"]}
            - {name: rate, value: $(var rate)}
            - {name: clock, value: 30.0}
            - {name: topics, value: [/$(var camera)/image_raw/compressed, /$(var camera)/camera_info, /$(var camera)/keypoints, /human_pose]}
            - {name: wait_matching, value: 10.0}
