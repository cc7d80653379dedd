# The trajectories mission in three parts that can run on three machines (or network namespaces), joined
# by a Zenoh router: sensing (the bag's detections → tracker), forecasting (AgentFormer → Autoware /
# Nav2 outputs) and planning (the planner). Each machine runs the same file with its part on:
#
#   physpose router --zenoh-config router.json5                      # e.g. listen on tcp/0.0.0.0:7447
#   PHYSPOSE_ZENOH_ENDPOINT=tcp/ROUTER:7447 physpose launch distributed.launch.yaml bag:=B forecasting:=false planning:=false
#   PHYSPOSE_ZENOH_ENDPOINT=tcp/ROUTER:7447 physpose launch distributed.launch.yaml bag:=B sensing:=false planning:=false
#   PHYSPOSE_ZENOH_ENDPOINT=tcp/ROUTER:7447 physpose launch distributed.launch.yaml bag:=B sensing:=false forecasting:=false
#
# With every part on (the defaults) it is one machine's graph. TLS between machines: the README's "Across
# machines" (a --zenoh-config with tls/ endpoints and certificates, used as it is).
launch:
  - arg: {name: bag, description: "MCAP bag of physpose_msgs/Keypoints2D on /keypoints (physpose.trajectories.bags --detections)"}
  - arg: {name: sensing, default: "true", description: "run the player and the tracker here"}
  - arg: {name: forecasting, default: "true", description: "run AgentFormer and the predicted-paths outputs here"}
  - arg: {name: planning, default: "true", description: "run the planner here"}
  - arg: {name: camera_info, default: $(var bag).camera.yaml, description: "camera_info YAML of the detections' camera"}
  - arg: {name: ground, default: $(var bag).ground.yaml, description: "ground-plane YAML of the detections' camera"}
  - arg: {name: fold, default: zara1, description: "AgentFormer model (an ETH/UCY fold's)"}
  - arg: {name: path, default: "[12.0, -6.0, 12.0, 6.0]", description: "the robot's planned path x0, y0, x1, y1, ... (m)"}
  - arg: {name: rate, default: "1.0", description: playback speed factor}
  - arg: {name: diagnostics_s, default: "1.0", description: "seconds between each node's /diagnostics (0: none)"}

  - container:
      name: sensing
      if: $(var sensing)
      composable_node:
        - pkg: physpose
          exec: player
          name: player
          param:
            - {name: bag, value: ["$(var bag)"]}
            - {name: rate, value: $(var rate)}
            - {name: clock, value: 30.0}
            - {name: diagnostics_s, value: $(var diagnostics_s)}
        - pkg: physpose
          exec: tracker
          name: tracker
          param:
            - {name: use_sim_time, value: true}
            - {name: camera_info_url, value: $(var camera_info)}
            - {name: ground, value: $(var ground)}
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: keypoints, to: /keypoints}
            - {from: agents, to: /agents}

  - container:
      name: forecasting
      if: $(var forecasting)
      composable_node:
        - pkg: physpose
          exec: trajectories
          name: trajectories
          param:
            - {name: use_sim_time, value: true}
            - {name: fold, value: $(var fold)}
            - {name: diagnostics_s, value: $(var diagnostics_s)}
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

  - container:
      name: planning
      if: $(var planning)
      composable_node:
        - pkg: physpose
          exec: planner
          name: planner
          param:
            - {name: use_sim_time, value: true}
            - {name: path, value: $(var path)}
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: trajectories, to: /trajectories}
            - {from: decision, to: /decision}
