"""The whole mission's graph (launch/physpose.launch.yaml, every node in one process) in lockstep on the
first seconds of the demo bag gives byte-identical outputs twice, and every output is there."""

from __future__ import annotations

from pathlib import Path

from physpose.bag import BagReader, BagWriter
from physpose.cli.main import main
from physpose.resources import share_dir

OUTPUTS = (
    "/ego_pose",
    "/body_poses",
    "/pose_forecasts",
    "/trajectories",
    "/decision",
    "/perception/object_recognition/objects",
    "/humans/bodies/tracked",
    "/scene",
)
SECONDS = 3.0


def _first_seconds(source: Path, out: Path, seconds: float) -> None:
    with BagReader(source) as reader, BagWriter(out) as writer:
        for info in reader.topics.values():
            writer.add_channel(info.topic, info.type_name, info.offered_qos)
        start = None
        for m in reader.messages():
            start = m.log_time_ns if start is None else start
            if m.log_time_ns - start > seconds * 1e9:
                break
            writer.write(m.topic, m.log_time_ns, bytes(m.data))


def _outputs(path: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with BagReader(path) as reader:
        for m in reader.messages():
            out.setdefault(m.topic, []).append(bytes(m.data))
    return out


def test_the_whole_graph_in_lockstep_is_identical_twice(tmp_path: Path, zenoh_endpoint: str) -> None:
    bag = tmp_path / "first.mcap"
    _first_seconds(share_dir() / "recordings" / "demo_walk.mcap", bag, SECONDS)
    runs = []
    graph = str(share_dir() / "launch" / "physpose.launch.yaml")
    for i in range(2):
        out = tmp_path / f"out{i}.mcap"
        rc = main(
            [
                "bag",
                "play",
                str(bag),
                "--lockstep",
                "--graph",
                graph,
                "--graph-arg",
                "diagnostics_s:=0",
                "-o",
                str(out),
                "--record",
                *OUTPUTS,
            ]
        )
        assert rc == 0
        runs.append(_outputs(out))
    assert runs[0] == runs[1]
    for topic in OUTPUTS:
        assert len(runs[0].get(topic, [])) > 0, topic
    assert len(runs[0]["/ego_pose"]) >= 80 and len(runs[0]["/body_poses"]) >= 80  # ~90 frames of each camera
