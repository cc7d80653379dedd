# Ego-pose estimation as four processes on one host, the images between them in shared memory: the bag player
# (or a camera) and the image decoder in `camera`, optical flow in `flow`, EgoPose in `ego`, the monitor in
# `monitor`. With shm:=true (the default) every process sets PHYSPOSE_SHM=1: the decoder loans each decoded
# frame in iceoryx2 shared memory and fills it in place, the flow node reads it as a view (no copy either
# side), and the flow grids go the same way; Zenoh carries them only to subscribers that are not same-host
# physpose processes (a ROS 2 node, another machine), and stays the graph. shm:=false: all through Zenoh.
#
#   physpose launch ego_processes.launch.yaml --duration 20
#   physpose launch ego_processes.launch.yaml shm:=false       # the same graph through Zenoh alone
#
# Compare with ego.launch.yaml, which composes the same nodes in one process (in-process zero-copy).
launch:
  - arg: {name: bag, default: $(find-pkg-share physpose)/recordings/demo_walk.mcap, description: "bag with /ego/image_raw/compressed (and /human_pose ground truth)"}
  - arg: {name: rate, default: "1.0", description: playback speed factor}
  - arg: {name: shm, default: "true", description: "same-host shared memory between the processes (PHYSPOSE_SHM; needs iceoryx2)"}
  - arg: {name: report_s, default: "1.0", description: seconds between the monitor's lines}
  - arg: {name: diagnostics_s, default: "1.0", description: "seconds between each node's /diagnostics (0: none)"}

  - container:
      name: flow
      required: true
      env:
        - {name: PHYSPOSE_SHM, value: $(var shm)}
      composable_node:
        - pkg: physpose
          exec: optical_flow
          name: optical_flow
          param:
            - {name: report_s, value: 0.0}
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: image, to: /ego/image}
            - {from: optical_flow, to: /ego/optical_flow}

  - container:
      name: ego
      required: true
      env:
        - {name: PHYSPOSE_SHM, value: $(var shm)}
      composable_node:
        - pkg: physpose
          exec: ego_pose
          name: ego_pose
          param:
            - {name: report_s, value: 0.0}
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: optical_flow, to: /ego/optical_flow}
            - {from: ego_pose, to: /ego_pose}
            - {from: ego_pose_forecast, to: /ego_pose_forecast}

  - container:
      name: monitor
      env:
        - {name: PHYSPOSE_SHM, value: $(var shm)}
      composable_node:
        - pkg: physpose
          exec: pose_monitor
          name: pose_monitor
          param:
            - {name: report_s, value: $(var report_s)}
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: frame, to: /ego/image_raw/compressed}
            - {from: pose, to: /ego_pose}
            - {from: ground_truth, to: /human_pose}
            - {from: forecast, to: /ego_pose_forecast}

  # last: the player starts once every topic it plays has a subscriber (wait_matching)
  - container:
      name: camera
      required: true
      env:
        - {name: PHYSPOSE_SHM, value: $(var shm)}
      composable_node:
        - pkg: physpose
          exec: image_decoder
          name: image_decoder
          param:
            - {name: diagnostics_s, value: $(var diagnostics_s)}
          remap:
            - {from: image_raw/compressed, to: /ego/image_raw/compressed}
            - {from: image, to: /ego/image}
        - pkg: physpose
          exec: player
          name: player
          param:
            - {name: bag, value: ["$(var bag)"]}
            - {name: rate, value: $(var rate)}
            - {name: clock, value: 30.0}
            - {name: topics, value: [/ego/image_raw/compressed, /human_pose]}
            - {name: wait_matching, value: 10.0}
