# Body-motion forecasts on the bus, and a planner that reacts to them: poses → motion_forecast → planner,
# composed in one process. By default the poses are the demo bag's own (/human_pose, the simulated walker
# at 30 Hz); body:=true runs the third-person pipeline on the bag's cam0 instead (image decoder → BlazePose →
# body_pose, as body.launch.yaml) and forecasts every person it follows. motion_forecast publishes
# /pose_forecasts (every person) and /pose_forecast (the lowest id: K = 10 DLow samples of the next 2 s,
# recomputed every period_s on a worker thread, republished at the input's rate); the planner drives a robot
# along `path` (metres, the poses' ground frame; by default it leaves at 2 s of bag time at 0.5 m/s and crosses
# where the walker is at about 8 s) and logs go / slow / stop as the forecast person comes near it. motion_forecast logs its rate once a second.
#
#   physpose launch motion_forecast.launch.yaml --duration 20
#   physpose launch motion_forecast.launch.yaml body:=true --duration 20     # forecasts of SimPoE's estimate
#   physpose launch motion_forecast.launch.yaml sampler:=dsf
launch:
  - arg: {name: bag, default: $(find-pkg-share physpose)/recordings/demo_walk.mcap, description: "bag with /human_pose (body:=false) or /cam0/image_raw/compressed and /cam0/camera_info (body:=true)"}
  - arg: {name: body, default: "false", description: "estimate the poses from cam0 (true) instead of reading the bag's /human_pose"}
  - arg: {name: ground, default: $(find-pkg-share physpose)/calibration/demo_cam0_ground.yaml, description: "cam0's ground-plane YAML (body:=true)"}
  - arg: {name: model, default: "", description: "motion model folder (empty: models/motion)"}
  - arg: {name: sampler, default: dlow, description: "dlow, dsf or cvae"}
  - arg: {name: period_s, default: "0.1", description: "stream seconds between a person's forecasts"}
  - arg: {name: path, default: "[-3.0, -2.6, 3.0, -2.6]", description: "the robot's planned path x0, y0, x1, y1, ... (m, ground frame)"}
  - arg: {name: path_start_s, default: "2.0", description: "bag time (s) at which the robot leaves the path's start"}
  - arg: {name: speed, default: "0.5", description: "robot speed along the path (m/s)"}
  - arg: {name: rate, default: "1.0", description: playback speed factor}
  - arg: {name: report_s, default: "1.0", description: "seconds between motion_forecast's log lines"}

  - container:
      name: forecast
      required: true
      composable_node:
        - pkg: physpose
          exec: image_decoder
          name: image_decoder
          if: $(var body)
          remap:
            - {from: image_raw/compressed, to: /cam0/image_raw/compressed}
            - {from: image, to: /cam0/image}
        - pkg: physpose
          exec: keypoints
          name: keypoints
          if: $(var body)
          param:
            - {name: model, value: $(find-pkg-share physpose)/models/blazepose/pose_landmark_full.yaml}
            - {name: detect_every, value: 10}
            - {name: publish_bodies, value: false}
            - {name: report_s, value: 0.0}
          remap:
            - {from: image, to: /cam0/image}
            - {from: keypoints, to: /body/keypoints}
        - pkg: physpose
          exec: body_pose
          name: body_pose
          if: $(var body)
          param:
            - {name: ground, value: $(var ground)}
            - {name: report_s, value: 0.0}
          remap:
            - {from: keypoints, to: /body/keypoints}
            - {from: camera_info, to: /cam0/camera_info}
            - {from: body_poses, to: /body_poses}
            - {from: body_pose, to: /body_pose}
        # the bag's poses (one person, id 0), or every person body_pose follows
        - pkg: physpose
          exec: motion_forecast
          name: motion_forecast
          unless: $(var body)
          param:
            - {name: use_sim_time, value: true}
            - {name: model, value: $(var model)}
            - {name: sampler, value: $(var sampler)}
            - {name: period_s, value: $(var period_s)}
            - {name: report_s, value: $(var report_s)}
          remap:
            - {from: body_poses, to: /no_body_poses}
            - {from: ego_pose, to: /human_pose}
            - {from: pose_forecast, to: /pose_forecast}
            - {from: pose_forecasts, to: /pose_forecasts}
        - pkg: physpose
          exec: motion_forecast
          name: motion_forecast
          if: $(var body)
          param:
            - {name: use_sim_time, value: true}
            - {name: model, value: $(var model)}
            - {name: sampler, value: $(var sampler)}
            - {name: period_s, value: $(var period_s)}
            - {name: report_s, value: $(var report_s)}
          remap:
            - {from: body_poses, to: /body_poses}
            - {from: ego_pose, to: /no_ego_pose}
            - {from: pose_forecast, to: /pose_forecast}
            - {from: pose_forecasts, to: /pose_forecasts}
        - pkg: physpose
          exec: planner
          name: planner
          param:
            - {name: use_sim_time, value: true}
            - {name: path, value: $(var path)}
            - {name: speed, value: $(var speed)}
            - {name: path_start_s, value: $(var path_start_s)}
            - {name: horizon_s, value: 2.0}
          remap:
            - {from: pose_forecast, to: /pose_forecast}
            - {from: trajectories, to: /trajectories}
            - {from: decision, to: /decision}
        # last: the player starts playing when it is built, so everything downstream exists by then
        - pkg: physpose
          exec: player
          name: player
          param:
            - {name: bag, value: ["$(var bag)"]}
            - {name: rate, value: $(var rate)}
            - {name: clock, value: 30.0}
            - {name: topics, value: [/human_pose, /cam0/image_raw/compressed, /cam0/camera_info]}
            - {name: wait_matching, value: 5.0}
