# Trajectory forecasting on a replayed scene: player → tracker → trajectories → planner, composed into
# one process. Make a bag of what a virtual camera's person detector sees of an ETH/UCY scene first
# (it writes the camera's camera_info and ground YAML beside the bag, as BAG.camera.yaml, BAG.ground.yaml):
#
#   python -m physpose.trajectories.bags ../shared/data/eth_ucy/zara1/test/crowds_zara01.txt /tmp/zara01.mcap --detections
#   physpose launch trajectories.launch.yaml bag:=/tmp/zara01.mcap fold:=zara1
#
# The tracker projects the detections' feet onto the ground plane (metres, frame `ground`) and the
# planner's path is in that frame. A bag of positions (the same command without --detections) skips
# the tracker: tracker:=false, and give a path in the scene's own frame. Everything runs on the
# bag's time (the player publishes /clock). With a live camera, run the camera and keypoints nodes
# instead of the player.
launch:
  - arg:
      name: bag
      description: "MCAP bag of physpose_msgs/Keypoints2D on /keypoints (or AgentTrajectories positions on /agents with tracker:=false)"
  - arg:
      name: tracker
      default: "true"
      description: "track the detections on /keypoints (false: the bag holds positions on /agents)"
  - arg:
      name: camera_info
      default: $(var bag).camera.yaml
      description: "camera_info YAML of the detections' camera"
  - arg:
      name: ground
      default: $(var bag).ground.yaml
      description: "ground-plane YAML of the detections' camera (physpose calibrate ground)"
  - arg:
      name: fold
      default: zara1
      description: "which fold's AgentFormer model forecasts (the one that held the scene out)"
  - arg:
      name: forecaster
      default: agentformer
      description: "agentformer, cv or cv_noise"
  - arg:
      name: path
      default: "[12.0, -6.0, 12.0, 6.0]"
      description: "the robot's planned path, x0, y0, x1, y1, ... in metres (the tracker's ground frame)"
  - arg:
      name: rate
      default: "1.0"
      description: "playback speed factor"

  - container:
      name: forecasting
      required: true
      composable_node:
        - pkg: physpose
          exec: player
          name: player
          param:
            - {name: bag, value: ["$(var bag)"]}
            - {name: rate, value: $(var rate)}
            - {name: clock, value: 30.0}
        - pkg: physpose
          exec: tracker
          name: tracker
          if: $(var tracker)
          param:
            - {name: use_sim_time, value: true}
            - {name: camera_info_url, value: $(var camera_info)}
            - {name: ground, value: $(var ground)}
          remap:
            - {from: keypoints, to: /keypoints}
            - {from: agents, to: /agents}
        - pkg: physpose
          exec: trajectories
          name: trajectories
          param:
            - {name: use_sim_time, value: true}
            - {name: forecaster, value: $(var forecaster)}
            - {name: fold, value: $(var fold)}
          remap:
            - {from: agents, to: /agents}
        - pkg: physpose
          exec: planner
          name: planner
          param:
            - {name: use_sim_time, value: true}
            - {name: path, value: $(var path)}
