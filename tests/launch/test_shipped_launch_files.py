"""Every launch file in launch/ resolves with its defaults (nodes, parameters and remappings checked against
the registered nodes), and the whole graph and the forecast launch have the processes their comments say."""

from __future__ import annotations

from pathlib import Path

import pytest

from physpose.launch import parse_launch_file

LAUNCH = Path(__file__).resolve().parents[2] / "launch"
NEEDS = {  # the files with a required argument
    "trajectories.launch.yaml": {"bag": "/tmp/x.mcap"},
    "distributed.launch.yaml": {"bag": "/tmp/x.mcap"},
    "camera_folder.launch.yaml": {"folder": "/tmp"},
    "keypoints.launch.yaml": {"model": "models/blazepose/pose_landmark_full.yaml"},
    "vision.launch.yaml": {"video": "0"},
}


@pytest.mark.parametrize("name", sorted(p.name for p in LAUNCH.glob("*.launch.yaml")))
def test_each_shipped_launch_file_resolves_with_its_defaults(name: str) -> None:
    d = parse_launch_file(LAUNCH / name, NEEDS.get(name, {}))
    assert d.processes


def test_the_whole_graph_is_four_processes_and_its_halves_switch_off() -> None:
    d = parse_launch_file(LAUNCH / "physpose.launch.yaml")
    assert [p.label for p in d.processes] == ["vision", "body", "people", "ego"]
    by_node = {n.name: p.label for p in d.processes for n in p.nodes}
    assert by_node["keypoints"] == "vision" and by_node["body_pose"] == "body"  # apart: not one Python lock
    names = {n.name for p in d.processes for n in p.nodes}
    assert {
        "ego_pose",
        "body_pose",
        "motion_forecast",
        "tracker",
        "trajectories",
        "planner",
        "player",
        "hri_bodies",
        "predicted_paths",
        "summary",
    } <= names
    only_ego = parse_launch_file(LAUNCH / "physpose.launch.yaml", {"body": "false", "people": "false"})
    assert [p.label for p in only_ego.processes] == ["ego"]
    body = parse_launch_file(LAUNCH / "motion_forecast.launch.yaml", {"body": "true"})
    assert {n.name for p in body.processes for n in p.nodes} >= {"body_pose", "motion_forecast", "planner"}


def test_the_whole_graph_takes_cam0_from_a_live_camera_or_an_oak() -> None:
    """A live cam0 replaces the bag: nothing of the demo is played (not its head camera, not its /clock), the
    ego half (the bag's head camera is its only source) is off, and every node is on wall time."""
    live = parse_launch_file(LAUNCH / "physpose.launch.yaml", {"cam0_live": "true"})
    by_label = {p.label: {n.name: n for n in p.nodes} for p in live.processes}
    assert set(by_label["camera"]) == {"cam0"} and by_label["camera"]["cam0"].exec == "opencv_camera"
    names = {n.name for p in live.processes for n in p.nodes}
    assert "player" not in names and not names & {"ego_decoder", "optical_flow", "ego_pose", "ego_monitor"}
    assert {"keypoints", "body_pose", "tracker", "planner", "summary"} <= names
    assert all(not n.parameters.get("use_sim_time", False) for p in live.processes for n in p.nodes)
    (played,) = [
        n for p in parse_launch_file(LAUNCH / "physpose.launch.yaml").processes for n in p.nodes if n.name == "player"
    ]
    assert "/ego/image_raw/compressed" in played.parameters["topics"]
    oak = parse_launch_file(LAUNCH / "physpose.launch.yaml", {"cam0_live": "true", "oak": "true"})
    assert [n.exec for p in oak.processes if p.label == "camera" for n in p.nodes] == ["oak_camera"]
    bag = parse_launch_file(LAUNCH / "physpose.launch.yaml")
    assert "camera" not in {p.label for p in bag.processes}


def test_the_main_launch_runs_the_person_detector_that_the_measurements_name() -> None:
    """`eval tracking`, `eval keypoints`, `calibrate ground --people` and benchmarks/people.py measure "as the
    main launch does" through physpose.resources.DETECTOR_CARD / DETECTOR_SCORE (and FAR_LANDMARKS_CARD /
    NEAR_PEOPLE): the launch must name them."""
    from physpose.resources import DETECTOR_CARD, DETECTOR_SCORE, FAR_LANDMARKS_CARD, NEAR_PEOPLE, share_dir

    d = parse_launch_file(LAUNCH / "physpose.launch.yaml")
    (keypoints,) = [n for p in d.processes for n in p.nodes if n.name == "keypoints"]
    assert Path(keypoints.parameters["detector"]).resolve() == (share_dir() / DETECTOR_CARD).resolve()
    assert keypoints.parameters["score_threshold"] == DETECTOR_SCORE
    assert Path(keypoints.parameters["far_model"]).resolve() == (share_dir() / FAR_LANDMARKS_CARD).resolve()
    assert keypoints.parameters["near_people"] == NEAR_PEOPLE
