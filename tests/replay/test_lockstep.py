"""Lockstep replay: the example of a regression test that records once and replays deterministically.

The pattern for any node: write (or record) an input bag once, replay it in lockstep through the
node, and compare the output bag to a reference or check metrics on it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from physpose.nodes.demo import Relay, Talker

from physpose.bag import BagError, BagReader, BagWriter
from physpose.interfaces import array_from_image, deserialize, image_from_array, ns_from_time, serialize
from physpose.node import Node, NodeOptions
from physpose.replay import Lockstep

FRAMES = 30
START_NS = 1_000_000_000
PERIOD_NS = 33_333_333


@pytest.fixture
def camera_bag(tmp_path: Path) -> tuple[Path, list[np.ndarray]]:
    """One second of 64x48 rgb8 frames at 30 Hz, as a camera would have recorded them."""
    rng = np.random.default_rng(7)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(FRAMES)]
    path = tmp_path / "camera.mcap"
    with BagWriter(path) as writer:
        writer.add_channel("/image", "sensor_msgs/msg/Image")
        for i, frame in enumerate(frames):
            stamp = START_NS + i * PERIOD_NS
            writer.write("/image", stamp, serialize(image_from_array(frame, "rgb8", stamp, "cam")))
    return path, frames


def replay(bag: Path, output: Path) -> dict[str, int]:
    with Lockstep(bag, output=output, record=["/image_small", "/pattern"]) as lockstep:
        lockstep.add_node(Relay(lockstep.options(name="relay", scale=2)))
        lockstep.add_node(
            Talker(lockstep.options(name="pattern", remappings=["image:=/pattern"], rate_hz=10.0, width=8, height=4))
        )
        result = lockstep.run()
    assert result.messages_in == FRAMES and result.callback_errors == 0
    return result.outputs


def test_two_replays_are_byte_identical(camera_bag: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    bag, _ = camera_bag
    (tmp_path / "1").mkdir()
    (tmp_path / "2").mkdir()  # the same file name: the rosbag2 metadata record names the file
    first = replay(bag, tmp_path / "1" / "run.mcap")
    second = replay(bag, tmp_path / "2" / "run.mcap")
    assert first == second == {"/image_small": FRAMES, "/pattern": 10}
    assert (tmp_path / "1" / "run.mcap").read_bytes() == (tmp_path / "2" / "run.mcap").read_bytes()


def test_outputs_match_the_reference(camera_bag: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    bag, frames = camera_bag
    replay(bag, tmp_path / "out.mcap")
    with BagReader(tmp_path / "out.mcap") as reader:
        small = [m for m in reader.messages(["/image_small"])]
        pattern = [m for m in reader.messages(["/pattern"])]
    for i, (message, frame) in enumerate(zip(small, frames, strict=True)):
        stamp = START_NS + i * PERIOD_NS
        image = deserialize(message.data, message.type_name)
        assert message.log_time_ns == stamp == ns_from_time(image.header.stamp)  # sim time, not wall time
        expected = frame[::2, ::2].mean(axis=-1).astype(np.uint8)
        assert np.array_equal(array_from_image(image), expected)
    # the 10 Hz sim-time timer fired on the bag's clock: once on reaching 1.0 s, then every 0.1 s
    stamps = [ns_from_time(deserialize(m.data, m.type_name).header.stamp) for m in pattern]
    assert stamps == [m.log_time_ns for m in pattern]
    assert np.allclose(np.diff(stamps), 100_000_000, atol=PERIOD_NS)


def test_misconfigured_replays_are_refused(camera_bag: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    bag, _ = camera_bag
    with Lockstep(bag, output=tmp_path / "x.mcap", record=["/nothing"]) as lockstep:
        with pytest.raises(BagError, match="must run on sim time"):
            lockstep.add_node(Relay(NodeOptions(context=lockstep.context)))
        with pytest.raises(BagError, match="was not built with this replay"):
            lockstep.add_node(Node("stranger", NodeOptions(parameter_overrides={"use_sim_time": True})))
        lockstep.add_node(Relay(lockstep.options()))
        with pytest.raises(BagError, match=r"no node publishes /nothing \(published: .*/image_small"):
            lockstep.run()


def test_bag_play_lockstep_through_a_launch_file(
    camera_bag: tuple[Path, list[np.ndarray]], tmp_path: Path, processes: Any
) -> None:
    bag, _ = camera_bag
    graph = tmp_path / "graph.launch.yaml"
    graph.write_text(
        "launch:\n"
        "  - arg: {name: scale, default: '2'}\n"
        "  - node: {exec: relay, name: relay, param: [{name: scale, value: $(var scale)}]}\n"
    )
    outputs = []
    for run in ("a", "b"):  # the same file name in two folders: the rosbag2 metadata record names the file
        (tmp_path / run).mkdir()
        out = tmp_path / run / "out.mcap"
        result = processes.run(
            "bag", "play", str(bag), "--lockstep", "--graph", str(graph), "--graph-arg", "scale:=4", "-o", str(out)
        )
        assert result.returncode == 0, result.stderr
        assert f"replayed {FRAMES} messages" in result.stdout and f"/image_small: {FRAMES}" in result.stdout
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]
    with BagReader(tmp_path / "a" / "out.mcap") as reader:
        first = next(iter(reader.messages()))
        assert array_from_image(deserialize(first.data, first.type_name)).shape == (12, 16)  # scale:=4 applied
    bad = processes.run("bag", "play", str(bag), "--lockstep")
    assert bad.returncode == 2 and "--lockstep needs --graph" in bad.stderr
