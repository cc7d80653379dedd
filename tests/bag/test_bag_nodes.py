"""Recorder and Player nodes driven in-process (no network): what they record and how they play."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest
from bagsamples import samples, write_samples
from physpose.nodes.bag_nodes import Player, Recorder

from physpose.bag import BagReader, BagWriter, Compression, ThreadedWriter, WriterOptions
from physpose.interfaces import deserialize, msg_class, ns_from_time
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor, Spinner
from physpose.qos import DEFAULT, SENSOR_DATA, TRANSIENT_LOCAL, QoS
from physpose.testing import wait_for

String = msg_class("std_msgs/msg/String")


def test_rmw_zenoh_qos_strings_parse_back(context: Context) -> None:
    for qos in (DEFAULT, SENSOR_DATA, TRANSIENT_LOCAL, QoS(depth=42), QoS(depth=3)):
        assert QoS.from_rmw_zenoh_string(qos.rmw_zenoh_string()) == qos
    assert QoS.from_rmw_zenoh_string("garbage") is None


def test_recorder_records_the_chosen_topics_with_their_qos_and_finishes_the_file(
    tmp_path: Path, context: Context
) -> None:
    source = Node("source", NodeOptions(context=context))
    chatter = source.create_publisher("std_msgs/msg/String", "/chatter", SENSOR_DATA)
    other = source.create_publisher("std_msgs/msg/String", "/other")
    out = tmp_path / "rec.mcap"
    recorder = Recorder(
        NodeOptions(
            context=context,
            parameter_overrides={"output": str(out), "topics": ["chatter", "/late"], "compression": "lz4"},
        )
    )
    spinner = Spinner(recorder)
    assert wait_for(lambda: "/chatter" in recorder.stats().topics)
    late = source.create_publisher("std_msgs/msg/String", "/late", TRANSIENT_LOCAL)  # appears later
    assert wait_for(lambda: "/late" in recorder.stats().topics)
    for i in range(50):
        chatter.publish(String(data=f"c{i}"))
        other.publish(String(data=f"o{i}"))
    late.publish(String(data="late"))
    assert wait_for(lambda: recorder.stats().writer.received == 51)
    spinner.stop()
    recorder.destroy_node()
    stats = recorder.stats()
    assert stats.topics == {"/chatter": "std_msgs/msg/String", "/late": "std_msgs/msg/String"}
    assert stats.dropped == 0 and stats.writer.written == 51
    with BagReader(out) as reader:
        assert reader.warnings == [] and reader.files[0].compression == ("lz4",)
        assert reader.topics["/chatter"].offered_qos == (SENSOR_DATA,)
        assert reader.topics["/late"].offered_qos == (TRANSIENT_LOCAL,)
        got = [(m.topic, deserialize(m.data, m.type_name).data) for m in reader.messages()]
        times = [(m.log_time_ns, m.publish_time_ns) for m in reader.messages()]
    # per topic in publishing order (the executor interleaves topics, and log time is when it took them)
    assert [d for t, d in got if t == "/chatter"] == [f"c{i}" for i in range(50)]
    assert [d for t, d in got if t == "/late"] == ["late"]
    assert all(abs(log - pub) < 1e9 for log, pub in times)  # publish time: the publisher's stamp


def test_recorder_drains_queued_messages_on_shutdown(tmp_path: Path, context: Context) -> None:
    source = Node("source", NodeOptions(context=context))
    pub = source.create_publisher("std_msgs/msg/String", "/x")
    out = tmp_path / "drain.mcap"
    recorder = Recorder(NodeOptions(context=context, parameter_overrides={"output": str(out), "all_topics": True}))
    assert wait_for(lambda: "/x" in recorder.stats().topics)
    for i in range(30):  # nobody spins: the messages wait in the subscription queue
        pub.publish(String(data=str(i)))
    recorder.destroy_node()
    with BagReader(out) as reader:
        assert [deserialize(m.data, m.type_name).data for m in reader.messages()] == [str(i) for i in range(30)]


def test_threaded_writer_drops_and_counts_what_does_not_fit(tmp_path: Path) -> None:
    writer = ThreadedWriter(BagWriter(tmp_path / "q.mcap"), max_queue_bytes=100)
    writer.add_channel("/small", "std_msgs/msg/String")
    writer.add_channel("/big", "std_msgs/msg/String")
    small = b"\x00\x01\x00\x00\x02\x00\x00\x00s\x00"
    big = b"\x00\x01\x00\x00\xc9\x00\x00\x00" + b"b" * 200 + b"\x00"
    results = [writer.write("/big", i, big) for i in range(5)]
    for i in range(5):
        assert wait_for(lambda: writer.stats().queued_bytes == 0)
        assert writer.write("/small", 10 + i, small)
    stats = writer.close()
    assert results == [False] * 5
    assert (stats.received, stats.written, stats.dropped, stats.dropped_by_topic) == (10, 5, 5, {"/big": 5})
    with BagReader(tmp_path / "q.mcap") as reader:
        assert reader.topics["/big"].message_count == 0 and reader.topics["/small"].message_count == 5


def _player(context: Context, **overrides: Any) -> Player:
    remappings = overrides.pop("remappings", [])
    return Player(NodeOptions(context=context, remappings=remappings, parameter_overrides=overrides))


def _collect(node: Node, topic: str, type_name: str, into: list[Any]) -> None:
    node.create_subscription(type_name, topic, lambda m: into.append((time.monotonic(), m)), QoS(depth=10000), raw=True)


def test_player_plays_every_message_in_order_with_remapping_and_topic_filter(tmp_path: Path, context: Context) -> None:
    items = samples(20)
    write_samples(tmp_path / "b.mcap", items, WriterOptions(compression=Compression.ZSTD))
    sink = Node("sink", NodeOptions(context=context))
    got: list[Any] = []
    _collect(sink, "/renamed", "std_msgs/msg/String", got)
    _collect(sink, "/pose", "physpose_msgs/msg/HumanPose", got)
    images: list[Any] = []
    _collect(sink, "/camera/image", "sensor_msgs/msg/Image", images)
    player = _player(
        context,
        bag=[str(tmp_path / "b.mcap")],
        rate=20.0,
        topics=["/chatter", "/pose"],
        remappings=["/chatter:=/renamed"],
    )
    assert player.topics == {"/renamed": "std_msgs/msg/String", "/pose": "physpose_msgs/msg/HumanPose"}
    assert player.wait(10) and player.error is None
    spin = SingleThreadedExecutor()
    spin.add_node(sink)
    spin.spin_until_idle()
    player.destroy_node()
    assert images == []
    assert [bytes(m.data) for _, m in got] == [s.data for s in items if s.topic in ("/chatter", "/pose")]


def test_player_keeps_the_timeline_scaled_by_rate_and_honours_start_offset(tmp_path: Path, context: Context) -> None:
    items = samples(26, period_ns=20_000_000)  # 0.5 s of bag
    write_samples(tmp_path / "t.mcap", items)
    arrivals: list[Any] = []
    sink = Node("sink", NodeOptions(context=context))
    _collect(sink, "/chatter", "std_msgs/msg/String", arrivals)
    sink.subscriptions[-1].queue.on_ready = lambda: arrivals.append((time.monotonic(), None))
    player = _player(context, bag=[str(tmp_path / "t.mcap")], rate=2.0, start_offset=0.1, topics=["/chatter"])
    assert player.wait(10)
    player.destroy_node()
    spin = SingleThreadedExecutor()
    spin.add_node(sink)
    stamps = [t for t, m in arrivals if m is None]
    spin.spin_until_idle()
    played = [deserialize(m.data, "std_msgs/msg/String").data for _, m in arrivals if m is not None]
    assert played == [f"hello {i}" for i in range(5, 26)]  # 0.1 s = the first 5 messages skipped
    span = stamps[-1] - stamps[0]
    assert 0.2 * 0.9 <= span <= 0.2 + 0.15  # 0.4 s of bag at rate 2


def test_player_loops_and_publishes_clock(tmp_path: Path, context: Context) -> None:
    items = samples(10, period_ns=10_000_000)
    write_samples(tmp_path / "l.mcap", items)
    clock: list[int] = []
    sink = Node("sink", NodeOptions(context=context))
    sink.create_subscription(
        "rosgraph_msgs/msg/Clock", "/clock", lambda m: clock.append(ns_from_time(m.clock)), QoS(depth=10000)
    )
    player = _player(context, bag=[str(tmp_path / "l.mcap")], loop=True, clock=200.0, topics=["/chatter"])
    assert wait_for(lambda: player.loops >= 3)
    assert not player.wait(0.01)
    player.destroy_node()
    spin = SingleThreadedExecutor()
    spin.add_node(sink)
    spin.spin_until_idle()
    assert player.published["/chatter"] >= 30
    start, end = items[0].log_time_ns, items[-3].log_time_ns
    assert len(clock) > 10 and all(start <= c <= end + 50_000_000 for c in clock)
    assert any(b < a for a, b in itertools.pairwise(clock))  # it jumps back at each loop


FOREIGN = textwrap.dedent(
    """
    import json, sys, time
    from pathlib import Path
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from physpose.interfaces import typestore
    from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
    from physpose.nodes.bag_nodes import Player
    from physpose.qos import QoS

    # A ROS 2 user's bag with a type physpose has never heard of.
    theirs = get_typestore(Stores.ROS2_JAZZY)
    definition = "std_msgs/Header header\\nstring name\\nfloat64[] values"
    theirs.register(get_types_from_msg(definition, "lab_msgs/msg/Thing"))
    Thing, Header, Time = (theirs.types[n] for n in ("lab_msgs/msg/Thing", "std_msgs/msg/Header",
                                                      "builtin_interfaces/msg/Time"))
    raws = []
    with Writer(Path(sys.argv[1]), version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("/thing", "lab_msgs/msg/Thing", typestore=theirs)
        for i in range(5):
            import numpy as np
            msg = Thing(header=Header(stamp=Time(sec=i, nanosec=0), frame_id="lab"), name=f"t{i}",
                        values=np.arange(i, dtype=np.float64))
            raw = theirs.serialize_cdr(msg, "lab_msgs/msg/Thing")
            raws.append(bytes(raw))
            w.write(conn, 1_000 + i * 1_000_000, raw)
    assert "lab_msgs/msg/Thing" not in typestore().types
    with Context() as ctx:
        player = Player(NodeOptions(context=ctx, parameter_overrides={"bag": [sys.argv[1]], "delay": 0.2}))
        sink = Node("sink", NodeOptions(context=ctx))
        got = []
        sink.create_subscription("lab_msgs/msg/Thing", "/thing", got.append, QoS(depth=100))
        assert player.wait(10)
        ex = SingleThreadedExecutor(); ex.add_node(sink); ex.spin_until_idle()
        player.destroy_node()
    print(json.dumps({"names": [m.name for m in got], "values": [list(map(float, m.values)) for m in got]}))
    """
)


def test_player_plays_foreign_types_from_the_bags_own_definitions(tmp_path: Path) -> None:
    # In a child process: registering a type changes the process's type store.
    result = subprocess.run(
        [sys.executable, "-c", FOREIGN, str(tmp_path / "lab")], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout.strip().splitlines()[-1])
    assert data["names"] == [f"t{i}" for i in range(5)]
    assert data["values"][3] == [0.0, 1.0, 2.0]


def test_nodes_refuse_bad_parameters(tmp_path: Path, context: Context) -> None:
    with pytest.raises(ValueError, match="give the topics"):
        Recorder(NodeOptions(context=context, parameter_overrides={"output": str(tmp_path / "x.mcap")}))
    with pytest.raises(ValueError, match="compression"):
        Recorder(
            NodeOptions(
                context=context,
                parameter_overrides={
                    "output": str(tmp_path / "y.mcap"),
                    "all_topics": True,
                    "compression": "brotli",
                },
            )
        )
    with pytest.raises(ValueError, match=r"parameter rate must be within \(0, inf\)"):
        _player(context, bag=["whatever.mcap"], rate=0.0)
