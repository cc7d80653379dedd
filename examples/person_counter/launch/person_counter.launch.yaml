# The example user node on the demo bag: the bag's third-person keypoints (/cam0/keypoints) played into
# `person_counter` (this package's node, found by its entry point), which publishes /cam0/people. Two
# processes joined by Zenoh. After `pip install examples/person_counter`:
#
#   physpose launch examples/person_counter/launch/person_counter.launch.yaml --duration 10
#   physpose topic echo /cam0/people                                   # in another terminal
launch:
  - arg: {name: bag, default: $(find-pkg-share physpose)/recordings/demo_walk.mcap, description: "bag with /<camera>/keypoints (physpose_msgs/msg/Keypoints2D)"}
  - arg: {name: camera, default: cam0, description: "the bag's camera namespace"}
  - arg: {name: rate, default: "1.0", description: playback speed factor}
  - arg: {name: min_confidence, default: "0.3", description: "a keypoint counts at or above this confidence"}

  - node:
      pkg: person_counter
      exec: person_counter
      name: person_counter
      output: screen
      param:
        - {name: min_confidence, value: $(var min_confidence)}
      remap:
        - {from: keypoints, to: /$(var camera)/keypoints}
        - {from: people, to: /$(var camera)/people}
  - node:
      pkg: physpose
      exec: player
      name: player
      param:
        - {name: bag, value: ["$(var bag)"]}
        - {name: rate, value: $(var rate)}
        - {name: topics, value: [/$(var camera)/keypoints]}
        - {name: wait_matching, value: 30.0}  # the counter's process starts (and subscribes) first
