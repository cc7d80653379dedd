"""Interoperability: physpose bags open in rosbags and mcap-ros2-support; rosbags' bags open in physpose."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from bagsamples import TOPICS, samples, write_samples
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from physpose.bag import BagReader, Compression, WriterOptions, reindex
from physpose.interfaces import deserialize, typestore
from physpose.qos import SENSOR_DATA, TRANSIENT_LOCAL


@pytest.mark.parametrize("compression", [Compression.ZSTD, Compression.LZ4, Compression.NONE])
def test_rosbags_anyreader_decodes_physpose_bags(tmp_path: Path, compression: Compression) -> None:
    items = samples(10)
    path = tmp_path / "ours.mcap"
    write_samples(path, items, WriterOptions(compression=compression, chunk_size=8192))
    # An empty type store: every type, physpose_msgs included, must come from the bag's schemas.
    with AnyReader([path], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {t: v[0] for t, v in TOPICS.items()}
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}  # type: ignore[union-attr]
        assert qos["/camera/image"].reliability is QosReliability.BEST_EFFORT
        assert qos["/camera/image"].depth == SENSOR_DATA.depth
        assert qos["/pose"].durability is QosDurability.TRANSIENT_LOCAL
        got = []
        for conn, stamp, raw in reader.messages():
            got.append((conn.topic, stamp, reader.deserialize(raw, conn.msgtype)))
    assert [(t, s) for t, s, _ in got] == [(s.topic, s.log_time_ns) for s in items]
    pose = next(m for t, _, m in got if t == "/pose")
    assert list(pose.joint_names) == ["hip", "knee"] and pose.root_pose.position.y == -1.5  # type: ignore[attr-defined]
    assert next(m for t, _, m in got if t == "/chatter").data == "hello 0"  # type: ignore[attr-defined]


def test_mcap_ros2_decodes_physpose_bags_with_custom_types(tmp_path: Path) -> None:
    items = samples(8)
    path = tmp_path / "ours.mcap"
    write_samples(path, items, WriterOptions(compression=Compression.ZSTD))
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        decoded = [
            (channel.topic, message.log_time, schema, channel, ros_msg)
            for schema, channel, message, ros_msg in reader.iter_decoded_messages()
        ]
    assert [(t, lt) for t, lt, *_ in decoded] == [(s.topic, s.log_time_ns) for s in items]
    assert all(ch.message_encoding == "cdr" and sc.encoding == "ros2msg" for _, _, sc, ch, _ in decoded)
    poses = [m for t, *_, m in decoded if t == "/pose"]
    assert [p.resets for p in poses] == list(range(8))
    assert poses[3].value == pytest.approx(1.5) and poses[3].fail_safe is True
    assert list(poses[3].qpos)[-2:] == pytest.approx([0.3, -0.2])
    image = next(m for t, *_, m in decoded if t == "/camera/image")
    ours = deserialize(items[1].data, "sensor_msgs/msg/Image")
    assert image.encoding == "rgb8" and bytes(image.data) == bytes(ours.data)
    assert decoded[0][3].metadata["topic_type_hash"] == typestore().hash_rihs01("std_msgs/msg/String")
    with warnings.catch_warnings():  # mcap_ros2.reader warns that it is deprecated when imported
        warnings.simplefilter("ignore", DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages

        high_level = [(m.channel.topic, m.ros_msg) for m in read_ros2_messages(str(path))]
    assert [t for t, _ in high_level] == [s.topic for s in items]
    assert [m.resets for t, m in high_level if t == "/pose"] == list(range(8))


def _rosbags_qos(reliability: QosReliability, durability: QosDurability, depth: int) -> Qos:
    inf = QosTime(9223372036, 854775807)
    return Qos(QosHistory.KEEP_LAST, depth, reliability, durability, inf, inf, QosLiveliness.AUTOMATIC, inf, False)


def _write_with_rosbags(path: Path, plugin: StoragePlugin, items: list) -> None:  # type: ignore[type-arg]
    store = typestore()
    qos = {
        "/chatter": _rosbags_qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 10),
        "/camera/image": _rosbags_qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 5),
        "/pose": _rosbags_qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1),
    }
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {
            t: writer.add_connection(t, type_name, typestore=store, offered_qos_profiles=[qos[t]])
            for t, (type_name, _) in TOPICS.items()
        }
        for s in items:
            writer.write(conns[s.topic], s.log_time_ns, s.data)


@pytest.mark.parametrize("plugin", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_physpose_reads_rosbags_bags_file_and_directory(tmp_path: Path, plugin: StoragePlugin) -> None:
    items = samples(12)
    bag_dir = tmp_path / "ros2bag"
    _write_with_rosbags(bag_dir, plugin, items)
    storage_file = next(bag_dir.glob("*.mcap" if plugin is StoragePlugin.MCAP else "*.db3"))
    expected = [(s.topic, s.type_name, s.log_time_ns, s.data) for s in items]
    for path in (bag_dir, storage_file):  # the rosbag2 directory, and the storage file alone
        with BagReader(path) as reader:
            assert not reader.truncated, reader.warnings
            assert reader.message_count == len(items)
            assert reader.topics["/pose"].offered_qos == (TRANSIENT_LOCAL,)
            assert reader.topics["/camera/image"].offered_qos == (SENSOR_DATA,)
            assert "MSG: std_msgs/Header" in reader.topics["/camera/image"].msgdef
            got = [(m.topic, m.type_name, m.log_time_ns, bytes(m.data)) for m in reader.messages()]
            assert got == expected
            late = list(reader.messages(topics=["/chatter"], start_offset_ns=55_000_000))
            assert [m.log_time_ns for m in late] == [s.log_time_ns for s in items[18::3]]


def test_reindex_converts_a_db3_bag_to_mcap(tmp_path: Path) -> None:
    items = samples(6)
    _write_with_rosbags(tmp_path / "sq", StoragePlugin.SQLITE3, items)
    out = tmp_path / "converted.mcap"
    result = reindex(next((tmp_path / "sq").glob("*.db3")), out)
    assert result.message_count == len(items)
    with AnyReader([out]) as reader:
        got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert got == [(s.topic, s.log_time_ns, s.data) for s in items]
    with open(out, "rb") as f:
        decoded = make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages("/camera/image")
        image = next(iter(decoded)).decoded_message
    assert np.frombuffer(bytes(image.data), np.uint8).size == 24 * 32 * 3
