"""Write -> read round trips of the bag library: contents, order, filters, compression, splitting."""

from __future__ import annotations

from pathlib import Path

import pytest
from bagsamples import TOPICS, samples, write_samples

from physpose.bag import (
    BagError,
    BagReader,
    BagWriter,
    Compression,
    SplitPolicy,
    WriterOptions,
    bag_info,
    format_info,
    format_offered_qos,
    parse_offered_qos,
)
from physpose.interfaces import deserialize
from physpose.qos import DEFAULT, SENSOR_DATA, TRANSIENT_LOCAL, Durability, QoS, Reliability


def _triples(messages: object) -> list[tuple[str, str, int, bytes]]:
    return [(m.topic, m.type_name, m.log_time_ns, bytes(m.data)) for m in messages]  # type: ignore[attr-defined]


@pytest.mark.parametrize("compression", list(Compression))
def test_round_trip_keeps_every_byte_in_log_time_order(tmp_path: Path, compression: Compression) -> None:
    items = samples(40)
    path = tmp_path / "run.mcap"
    # Small chunks so that the bag has many of them.
    write_samples(path, items, WriterOptions(compression=compression, chunk_size=4096))
    with BagReader(path) as reader:
        assert not reader.truncated and reader.warnings == []
        assert reader.files[0].compression == (compression.value,)
        got = _triples(reader.messages())
        assert reader.message_count == len(items)
        assert reader.start_ns == items[0].log_time_ns and reader.end_ns == items[-1].log_time_ns
        assert {t: (i.type_name, i.message_count) for t, i in reader.topics.items()} == {
            t: (type_name, 40) for t, (type_name, _) in TOPICS.items()
        }
        assert reader.topics["/camera/image"].offered_qos == (SENSOR_DATA,)
        assert reader.topics["/pose"].offered_qos == (TRANSIENT_LOCAL,)
    assert got == [(s.topic, s.type_name, s.log_time_ns, s.data) for s in items]
    pose = deserialize(got[2][3], "physpose_msgs/msg/HumanPose")
    assert pose.resets == 0 and list(pose.joint_names) == ["hip", "knee"]


def test_publish_time_is_kept_and_defaults_to_log_time(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    with BagWriter(path) as writer:
        writer.add_channel("/a", "std_msgs/msg/String")
        writer.write("/a", 100, b"\x00\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00", 90)
        writer.write("/a", 200, b"\x00\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00")
    with BagReader(path) as reader:
        assert [(m.log_time_ns, m.publish_time_ns) for m in reader.messages()] == [(100, 90), (200, 200)]


def test_out_of_order_writes_are_read_back_sorted(tmp_path: Path) -> None:
    items = samples(20)
    shuffled = items[::2][::-1] + items[1::2]
    path = tmp_path / "shuffled.mcap"
    write_samples(path, shuffled, WriterOptions(chunk_size=2048))
    with BagReader(path) as reader:
        got = [m.log_time_ns for m in reader.messages()]
    assert got == sorted(s.log_time_ns for s in items)


def test_topic_filter_and_start_offset(tmp_path: Path) -> None:
    items = samples(30)
    path = tmp_path / "f.mcap"
    write_samples(path, items, WriterOptions(chunk_size=4096))
    start = items[0].log_time_ns
    with BagReader(path) as reader:
        only = _triples(reader.messages(topics=["/chatter", "/pose"]))
        late = _triples(reader.messages(start_offset_ns=150_000_000))
    assert only == [(s.topic, s.type_name, s.log_time_ns, s.data) for s in items if s.topic != "/camera/image"]
    assert late == [
        (s.topic, s.type_name, s.log_time_ns, s.data) for s in items if s.log_time_ns >= start + 150_000_000
    ]
    assert late and len(late) < len(items)


def test_split_by_size_gives_a_set_that_reads_as_one_bag(tmp_path: Path) -> None:
    items = samples(60)
    out = tmp_path / "big.mcap"
    writer = write_samples(out, items, WriterOptions(chunk_size=2048, split=SplitPolicy(max_bytes=20_000)))
    paths = writer.paths
    assert len(paths) >= 3
    assert [p.name for p in paths] == [f"big_{i}.mcap" for i in range(len(paths))]
    assert not out.exists()
    per_file = []
    for p in paths:
        assert p.stat().st_size < 20_000 + 8 * 4096  # limit plus at most the chunks in flight
        with BagReader(p) as reader:
            assert not reader.truncated
            assert set(reader.topics) == set(TOPICS)  # every file declares every channel
            per_file.append(reader.message_count)
    assert sum(per_file) == len(items) and min(per_file) > 0
    with BagReader(paths[::-1]) as reader:  # any order of files: merged by log time
        assert _triples(reader.messages()) == [(s.topic, s.type_name, s.log_time_ns, s.data) for s in items]
    with BagReader(tmp_path) as reader:  # the directory of the set
        assert reader.message_count == len(items)


def test_split_by_duration(tmp_path: Path) -> None:
    items = samples(50, period_ns=20_000_000)  # 1 s of data
    writer = write_samples(tmp_path / "d.mcap", items, WriterOptions(split=SplitPolicy(max_duration_ns=250_000_000)))
    assert len(writer.paths) == 4
    for p in writer.paths:
        with BagReader(p) as reader:
            assert reader.duration_ns < 250_000_000


def test_info_reports_counts_rates_sizes_and_qos(tmp_path: Path) -> None:
    items = samples(31, period_ns=100_000_000)  # 3 s at 10 Hz
    path = tmp_path / "i.mcap"
    write_samples(path, items, WriterOptions(compression=Compression.ZSTD))
    info = bag_info(path)
    assert info.message_count == 93 and info.size_bytes == path.stat().st_size
    assert info.duration_ns == items[-1].log_time_ns - items[0].log_time_ns
    chatter = next(t for t in info.topics if t.topic == "/chatter")
    rate = info.rate_hz(chatter)
    assert rate is not None and abs(rate - 10.0) < 0.01
    text = format_info(info)
    assert "sensor_msgs/msg/Image" in text and "physpose_msgs/msg/HumanPose" in text
    assert "Duration:    3.000 s" in text and "zstd" in text and "best_effort/volatile/depth 5" in text
    assert "INCOMPLETE" not in text


def test_writer_refuses_unknown_types_existing_files_and_undeclared_topics(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    with BagWriter(path) as writer:
        with pytest.raises(BagError, match="unknown message type"):
            writer.add_channel("/a", "nope_msgs/msg/Nothing")
        with pytest.raises(BagError, match="was not added"):
            writer.write("/b", 1, b"")
    with pytest.raises(BagError, match="already exists") as err:
        BagWriter(path)
    assert isinstance(err.value.__cause__, FileExistsError)
    BagWriter(path, WriterOptions(overwrite=True)).close()


def test_offered_qos_yaml_is_rosbag2s_and_parses_back() -> None:
    text = format_offered_qos([SENSOR_DATA, DEFAULT])
    assert text.startswith("- history: keep_last\n  depth: 5\n  reliability: best_effort\n")
    assert "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n" in text
    assert parse_offered_qos(text) == (SENSOR_DATA, DEFAULT)
    # rosbag2 format version 8 wrote the rmw enum integers.
    v8 = "- history: 1\n  depth: 3\n  reliability: 2\n  durability: 1\n"
    assert parse_offered_qos(v8) == (QoS(3, Reliability.BEST_EFFORT, Durability.TRANSIENT_LOCAL),)
    assert parse_offered_qos("") == ()
    with pytest.raises(ValueError):
        parse_offered_qos("just a string")
