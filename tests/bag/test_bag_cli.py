"""`physpose bag` end to end with real processes: record -> play -> compare, SIGTERM and SIGKILL, errors."""

from __future__ import annotations

import functools
import os
import re
import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest
from bagsamples import TOPICS, samples, write_samples
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer

from physpose.bag import BagReader, Compression, WriterOptions
from physpose.interfaces import deserialize, typestore
from physpose.qos import QoS
from physpose.testing import OutputLines, wait_for


def output_of(proc: subprocess.Popen[str]) -> OutputLines:
    assert proc.stdout is not None
    return OutputLines(proc.stdout)


def _stop(proc: subprocess.Popen[str], sig: int, timeout: float = 20.0) -> int:
    os.kill(proc.pid, sig)
    return proc.wait(timeout=timeout)


def _rosbags_qos(q: QoS) -> Qos:
    inf = QosTime(9223372036, 854775807)
    rel = QosReliability.BEST_EFFORT if q.reliability.value == "best_effort" else QosReliability.RELIABLE
    dur = QosDurability.TRANSIENT_LOCAL if q.durability.value == "transient_local" else QosDurability.VOLATILE
    return Qos(QosHistory.KEEP_LAST, q.depth, rel, dur, inf, inf, QosLiveliness.AUTOMATIC, inf, False)


def _source_bag(tmp_path: Path, kind: str) -> Path:
    items = samples(25)
    if kind == "physpose":
        path = tmp_path / "src.mcap"
        write_samples(path, items, WriterOptions(compression=Compression.LZ4))
        return path
    plugin = StoragePlugin.SQLITE3 if kind == "rosbags-db3" else StoragePlugin.MCAP
    with Writer(tmp_path / "src", version=9, storage_plugin=plugin) as writer:
        conns = {
            t: writer.add_connection(t, type_name, typestore=typestore(), offered_qos_profiles=[_rosbags_qos(q)])
            for t, (type_name, q) in TOPICS.items()
        }
        for s in items:
            writer.write(conns[s.topic], s.log_time_ns, s.data)
    return next((tmp_path / "src").glob("*.db3" if plugin is StoragePlugin.SQLITE3 else "*.mcap"))


def _by_topic(path: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with BagReader(path) as reader:
        for m in reader.messages():
            out.setdefault(m.topic, []).append(bytes(m.data))
    return out


@pytest.mark.parametrize("kind", ["physpose", "rosbags-db3", "rosbags-mcap"])
def test_record_then_play_reproduces_the_bag(tmp_path: Path, zenoh_endpoint: str, processes: Any, kind: str) -> None:
    source = _source_bag(tmp_path, kind)
    out = tmp_path / "recorded.mcap"
    # One run also splits: small chunks so that files fill up within the 0.25 s recording.
    split = ["--chunk-size", "4K", "--max-bag-size", "6K"] if kind == "rosbags-mcap" else []
    progress = ["--progress", "0.1"]  # tells when every message played has arrived
    recorder = processes.start("bag", "record", "-a", "-o", str(out), "--compression", "zstd", *progress, *split)
    rec_out = output_of(recorder)
    rec_out.wait_for(re.escape("recording all topics"))
    played = processes.run("bag", "play", str(source), "--wait-matching", "15", timeout=60)
    assert played.returncode == 0, played.stdout + played.stderr
    assert "played 75 messages on 3 topics" in played.stdout
    rec_out.wait_for(re.escape("recorded 75 messages on 3 topics"), timeout=60)  # in flight after the player ended
    assert _stop(recorder, signal.SIGINT) == 0
    text = rec_out.join()
    assert "wrote" in text and "75 messages on 3 topics" in text, text
    if split:
        files = sorted(tmp_path.glob("recorded_*.mcap"))
        assert len(files) >= 2 and not out.exists()
        assert all(BagReader(f).message_count > 0 for f in files)
        out = tmp_path  # the folder of the set reads as one bag

    with BagReader(out) as reader, BagReader(source) as original:
        assert reader.warnings == [] and not reader.truncated
        assert all(f.compression == ("zstd",) for f in reader.files)
        for topic, info in original.topics.items():
            assert reader.topics[topic].type_name == info.type_name
            assert reader.topics[topic].offered_qos == info.offered_qos  # the player offered the recorded QoS
        # played on the bag's timeline: never faster, not much slower
        assert original.duration_ns * 0.95 <= reader.duration_ns <= original.duration_ns + 1.0e9
    assert _by_topic(out) == _by_topic(source)


def _larger_than(path: Path, size: int) -> bool:
    return path.exists() and path.stat().st_size > size


def test_sigterm_finishes_the_bag_and_sigkill_leaves_a_readable_repairable_one(
    tmp_path: Path, zenoh_endpoint: str, processes: Any
) -> None:
    talker = processes.start("run", "talker", "-p", "rate_hz:=60.0")
    output_of(talker)
    clean, killed = tmp_path / "clean.mcap", tmp_path / "killed.mcap"
    rec_clean = processes.start("bag", "record", "/image", "-o", str(clean), "--compression", "lz4")
    rec_killed = processes.start("bag", "record", "/image", "-o", str(killed), "--chunk-size", "300K")
    out_clean, out_killed = output_of(rec_clean), output_of(rec_killed)
    out_clean.wait_for(re.escape("recording /image"))
    out_killed.wait_for(re.escape("recording /image"))
    for path, size in ((killed, 6_000_000), (clean, 6_000_000)):  # mid-recording, well into it
        # a loaded CI machine records slowly; the condition, not the time, matters
        assert wait_for(functools.partial(_larger_than, path, size), timeout=120.0), f"{path} stays small"
        if path is killed:
            assert _stop(rec_killed, signal.SIGKILL) == -signal.SIGKILL
    assert _stop(rec_clean, signal.SIGTERM) == 0
    assert "wrote" in out_clean.join()

    with BagReader(clean) as reader:
        assert reader.warnings == [] and reader.files[0].problem == ""
        assert reader.message_count > 20
        image = deserialize(next(iter(reader.messages())).data, "sensor_msgs/msg/Image")
        assert (image.width, image.height, image.encoding) == (320, 240, "rgb8")

    info = processes.run("bag", "info", str(killed))
    # the kill lands between two chunk writes (an incomplete bag) or inside one (its last chunk cut off too:
    # damaged, messages lost from it, exit 1); both are what SIGKILL can leave, on a loaded machine either
    cut = "chunk cut off by the end of the file" in info.stderr
    assert info.returncode == int(cut), info.stderr
    assert "WARNING" in info.stderr and "incomplete" in info.stderr and str(killed) in info.stderr
    assert "INCOMPLETE" in info.stdout and "sensor_msgs/msg/Image" in info.stdout
    with BagReader(killed) as reader:
        assert reader.truncated
        readable = [(m.log_time_ns, bytes(m.data)) for m in reader.messages()]
    assert len(readable) > 10

    play = processes.run("bag", "play", str(killed), "--rate", "100")
    assert play.returncode == 0 and "incomplete" in play.stderr and "WARNING" in play.stderr

    fixed = tmp_path / "fixed.mcap"
    rei = processes.run("bag", "reindex", str(killed), "-o", str(fixed))
    assert rei.returncode == int(cut), rei.stderr
    assert f"{len(readable)} messages" in rei.stdout
    again = processes.run("bag", "info", str(fixed))
    assert again.returncode == 0 and "WARNING" not in again.stderr and "INCOMPLETE" not in again.stdout
    with BagReader(fixed) as reader:
        assert [(m.log_time_ns, bytes(m.data)) for m in reader.messages()] == readable


def test_cli_errors_are_one_line_naming_the_file(tmp_path: Path, processes: Any) -> None:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(os.urandom(4096))
    for verb in ("info", "play", "reindex"):
        result = processes.run("bag", verb, str(garbage))
        assert result.returncode == 2, result
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"physpose bag: error: {garbage}: not an MCAP file"), lines
    result = processes.run("bag", "record", "-o", str(tmp_path / "x.mcap"))
    assert result.returncode == 2 and "give the topics to record, or -a" in result.stderr
    existing = tmp_path / "exists.mcap"
    existing.write_bytes(b"")
    result = processes.run("bag", "record", "-a", "-o", str(existing))
    assert result.returncode == 2 and "already exists" in result.stderr
    result = processes.run("bag", "play", str(garbage), "--remap", "no-colon")
    assert result.returncode == 2 and "from:=to" in result.stderr


def test_info_prints_the_table(tmp_path: Path, processes: Any) -> None:
    path = tmp_path / "i.mcap"
    write_samples(path, samples(11, period_ns=100_000_000))
    result = processes.run("bag", "info", str(path))
    assert result.returncode == 0 and result.stderr == ""
    assert "Duration:    1.000 s" in result.stdout and "Messages:    33" in result.stdout
    for topic, (type_name, _) in TOPICS.items():
        line = next(row for row in result.stdout.splitlines() if row.strip().startswith(topic + " "))
        assert type_name in line and " 11 " in line and "10.00 Hz" in line
