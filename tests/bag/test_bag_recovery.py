"""Recovery inside a chunk: a truncated, bit-flipped or zeroed single-chunk bag gives up every
complete, trustworthy message, says what was lost, and the CLI exits non-zero when anything was.

The measured counts (120 messages, one 854 KB uncompressed chunk: large enough that a cut at 99 % of
the file still falls inside the chunk) are pinned in RECOVERED. Before this recovery existed every one
of these bags gave 0 messages (truncated: info, play and reindex) or 120 in `bag info`, a CRC error in
play and 0 in reindex (flipped, zeroed).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import pytest
import yaml
from bagsamples import TOPICS, Sample, chunk_records, complete_messages, samples, write_samples
from mcap.reader import make_reader
from physpose.nodes.bag_nodes import Player
from rosbags.highlevel import AnyReader

from physpose.bag import (
    BagError,
    BagReader,
    BagWriter,
    Compression,
    SplitPolicy,
    WriterOptions,
    bag_info,
    reindex,
)
from physpose.bag.writer import ROSBAG2_METADATA
from physpose.interfaces import deserialize
from physpose.node import Context, NodeOptions

MESSAGES = 120
# Messages recovered from the single-chunk bag cut at this percentage of its length: all of its
# complete message records (the 550 KB sample held 10/60/108/118).
RECOVERED = {10: 10, 50: 61, 90: 109, 99: 118}


def _single_chunk_bag(tmp_path: Path, compression: Compression = Compression.NONE) -> tuple[Path, list[Sample]]:
    items = samples(MESSAGES // 3, image_size=(72, 96))
    path = tmp_path / f"one_chunk_{compression.value}.mcap"
    write_samples(path, items, WriterOptions(compression=compression, chunk_interval_ns=None))
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None and len(summary.chunk_indexes) == 1
        assert summary.chunk_indexes[0].uncompressed_size > 500_000
    return path, items


def _damaged(src: Path, dst: Path, edit: Any) -> Path:
    data = bytearray(src.read_bytes())
    edit(data)
    dst.write_bytes(bytes(data))
    return dst


def _read(path: Path) -> list[tuple[str, int, bytes]]:
    with BagReader(path) as reader:
        return [(m.topic, m.log_time_ns, bytes(m.data)) for m in reader.messages()]


def _written(items: list[Sample]) -> list[tuple[str, int, bytes]]:
    return [(s.topic, s.log_time_ns, s.data) for s in items]


@pytest.mark.parametrize("percent", sorted(RECOVERED))
def test_truncated_chunk_gives_up_every_complete_message(tmp_path: Path, percent: int) -> None:
    full, items = _single_chunk_bag(tmp_path)
    size = full.stat().st_size
    cut = size * percent // 100
    bag = tmp_path / f"cut{percent}.mcap"
    bag.write_bytes(full.read_bytes()[:cut])
    complete = complete_messages(full, cut)
    assert complete == RECOVERED[percent]

    got = _read(bag)
    assert got == _written(items)[:complete]  # every complete message, intact, nothing more
    info = bag_info(bag)
    assert info.truncated and info.damaged and info.message_count == complete
    (damage,) = info.damage
    assert "cut off by the end of the file" in damage.problem and damage.recovered == complete
    assert damage.lost >= 1 and not damage.exact  # the one cut in two at least; the index is gone
    result = reindex(bag, tmp_path / "fixed.mcap")
    assert result.message_count == complete and result.damaged
    assert _read(tmp_path / "fixed.mcap") == got


def _chunk_extent(path: Path) -> tuple[int, int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        chunk = summary.chunk_indexes[0]
    return chunk.chunk_start_offset, chunk.chunk_start_offset + chunk.chunk_length


@pytest.mark.parametrize("compression", [Compression.ZSTD, Compression.LZ4])
def test_truncated_compressed_chunk_gives_up_what_decodes(tmp_path: Path, compression: Compression) -> None:
    full, items = _single_chunk_bag(tmp_path, compression)
    data = full.read_bytes()
    start, end = _chunk_extent(full)
    counts = []
    for percent in (50, 90):  # of the compressed chunk
        bag = tmp_path / f"cut{percent}.mcap"
        bag.write_bytes(data[: start + (end - start) * percent // 100])
        got = _read(bag)
        assert got == _written(items)[: len(got)]  # a prefix, intact
        counts.append(len(got))
        with BagReader(bag) as reader:
            assert reader.damaged and reader.message_count == len(got)
    # the codec decodes whole blocks (lz4 64 KiB, zstd 128 KiB of uncompressed data)
    assert 0 < counts[0] < counts[1] < MESSAGES


def _message_spans(path: Path) -> list[Any]:
    return [r for r in chunk_records(path) if r.opcode == 0x05]


def _damage_cases(spans: list[Any]) -> dict[str, tuple[Any, int, int]]:
    """name -> (edit, messages lost, messages kept that differ from what was written)."""
    image = spans[3 * 20 + 1]
    pose = spans[3 * 30 + 2]
    chatter = spans[3 * 10]
    middle = image.start + (image.end - image.start) // 2

    def flip(at: int, bit: int = 0x10) -> Any:
        def edit(d: bytearray) -> None:
            d[at] ^= bit

        return edit

    def zero(at: int, n: int) -> Any:
        def edit(d: bytearray) -> None:
            d[at : at + n] = bytes(n)

        return edit

    return {
        # a pixel: the payload still deserializes, nothing can tell the message is wrong
        "flip_in_pixels": (flip(middle), 0, 1),
        # a message's length: its framing no longer fits; reading resumes at the next record
        "flip_in_length": (flip(pose.start + 1 + 5, 0x01), 1, 0),
        # a string's CDR length: the payload no longer deserializes as std_msgs/String
        "flip_in_string_length": (flip(chatter.start + 9 + 22 + 4, 0x40), 1, 0),
        # 512 zero bytes over an image record's header and the start of its payload
        "zeroed_header": (zero(image.start, 512), 1, 0),
        # 512 zero bytes inside an image's pixels: deserializes, undetectable
        "zeroed_pixels": (zero(middle, 512), 0, 1),
    }


@pytest.mark.parametrize(
    "case", ["flip_in_pixels", "flip_in_length", "flip_in_string_length", "zeroed_header", "zeroed_pixels"]
)
def test_damaged_chunk_keeps_every_intact_message(tmp_path: Path, case: str) -> None:
    full, items = _single_chunk_bag(tmp_path)
    edit, lost, wrong = _damage_cases(_message_spans(full))[case]
    bag = _damaged(full, tmp_path / f"{case}.mcap", edit)
    written = _written(items)

    info = bag_info(bag)  # one pass over the CRCs: the damage is found before anything is read
    assert info.damaged and not info.truncated
    (damage,) = info.damage
    assert "CRC mismatch" in damage.problem and damage.exact
    assert (damage.recovered, damage.lost) == (MESSAGES - lost, lost)
    assert info.message_count == MESSAGES - lost
    assert sum(t.message_count for t in info.topics) == MESSAGES - lost
    assert any("CRC mismatch" in w and str(bag) in w for w in info.warnings)

    got = _read(bag)
    intact = [g for g in got if g in written]
    assert len(got) == MESSAGES - lost and len(intact) == MESSAGES - lost - wrong
    assert len(intact) == MESSAGES - 1  # 119 of 120 intact, as the bag holds them
    for topic, _, data in got:  # whatever was kept deserializes
        deserialize(data, TOPICS[topic][0])

    result = reindex(bag, tmp_path / "fixed.mcap")
    assert result.damaged and result.message_count == MESSAGES - lost and result.lost_messages == lost
    assert _read(tmp_path / "fixed.mcap") == got


def test_flip_in_a_compressed_chunk_keeps_what_decodes_and_deserializes(tmp_path: Path) -> None:
    full, items = _single_chunk_bag(tmp_path, Compression.LZ4)
    start, end = _chunk_extent(full)
    at = start + (end - start) * 3 // 5

    def flip(d: bytearray) -> None:
        d[at] ^= 0x10

    bag = _damaged(full, tmp_path / "lz4_flip.mcap", flip)
    info = bag_info(bag)
    assert info.damaged and info.damage[0].exact
    got = _read(bag)
    written = set(_written(items))
    assert len(got) == info.message_count == MESSAGES - info.damage[0].lost
    assert sum(1 for g in got if g in written) >= MESSAGES // 2  # every block before the flip, at least
    for topic, _, data in got:
        deserialize(data, TOPICS[topic][0])


def _counts(bag: Path, repaired: Path) -> tuple[int, int, int]:
    return bag_info(bag).message_count, len(_read(bag)), reindex(bag, repaired).message_count


def test_recovery_counts_before_and_after(tmp_path: Path) -> None:
    """The table of the report: recovered messages of each damaged single-chunk bag (of 120)."""
    full, _ = _single_chunk_bag(tmp_path)
    data = full.read_bytes()
    spans = _message_spans(full)
    table: dict[str, tuple[int, int, int]] = {}
    for percent in RECOVERED:
        bag = tmp_path / f"cut{percent}.mcap"
        bag.write_bytes(data[: len(data) * percent // 100])
        table[f"cut {percent}%"] = _counts(bag, tmp_path / f"r{percent}.mcap")
    for case, (edit, _, _) in _damage_cases(spans).items():
        table[case] = _counts(_damaged(full, tmp_path / f"{case}.mcap", edit), tmp_path / f"r_{case}.mcap")
    print("\nrecovered of 120 (info, play/read, reindex):")
    for name, counts in table.items():
        print(f"  {name:24s} {counts}")
    assert {k: v for k, v in table.items() if k.startswith("cut")} == {
        f"cut {p}%": (n, n, n) for p, n in RECOVERED.items()
    }
    assert table["flip_in_pixels"] == table["zeroed_pixels"] == (120, 120, 120)
    assert table["flip_in_length"] == table["flip_in_string_length"] == table["zeroed_header"] == (119, 119, 119)


# -- the command line -------------------------------------------------------------------------------


def test_cli_reports_damage_and_exits_non_zero(tmp_path: Path, processes: Any, zenoh_endpoint: str) -> None:
    full, _ = _single_chunk_bag(tmp_path)
    edit, _, _ = _damage_cases(_message_spans(full))["zeroed_header"]
    bag = _damaged(full, tmp_path / "zeroed.mcap", edit)
    cut = tmp_path / "cut90.mcap"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size * 90 // 100])

    info = processes.run("bag", "info", str(bag))
    assert info.returncode == 1, info
    assert "DAMAGED" in info.stdout and "Messages:    119" in info.stdout
    assert "CRC mismatch" in info.stderr and "119 messages recovered, 1 lost" in info.stderr
    fast = processes.run("bag", "info", str(bag), "--no-check")  # indexes only: looks whole
    assert fast.returncode == 0 and "Messages:    120" in fast.stdout
    info = processes.run("bag", "info", str(cut))
    assert info.returncode == 1 and "INCOMPLETE" in info.stdout and f"Messages:    {RECOVERED[90]}" in info.stdout

    rei = processes.run("bag", "reindex", str(bag), "-o", str(tmp_path / "fixed.mcap"))
    assert rei.returncode == 1, rei
    assert "119 messages" in rei.stdout and "1 lost" in rei.stdout
    again = processes.run("bag", "info", str(tmp_path / "fixed.mcap"))
    assert again.returncode == 0 and "Messages:    119" in again.stdout and again.stderr == ""
    rei = processes.run("bag", "reindex", str(cut), "-o", str(tmp_path / "fixed_cut.mcap"))
    assert rei.returncode == 1 and f"{RECOVERED[90]} messages" in rei.stdout and "at least 1 lost" in rei.stdout

    play = processes.run("bag", "play", str(bag), "--rate", "50", timeout=60)
    assert play.returncode == 1, play
    assert "played 119 messages on 3 topics" in play.stdout
    assert play.stderr.count("CRC mismatch") == 1  # warned once, when the chunk was read
    assert "the bag is damaged" in play.stderr and "1 lost" in play.stderr and "--allow-damaged" in play.stderr
    play = processes.run("bag", "play", str(bag), "--rate", "50", "--allow-damaged", timeout=60)
    assert play.returncode == 0 and "played 119 messages" in play.stdout, play
    play = processes.run("bag", "play", str(cut), "--rate", "50", timeout=60)
    assert play.returncode == 1 and f"played {RECOVERED[90]} messages" in play.stdout, play


def test_cli_refuses_a_fifo_instead_of_hanging(tmp_path: Path, processes: Any) -> None:
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    for verb in ("info", "reindex"):
        result = processes.run("bag", verb, str(fifo), timeout=30)
        assert result.returncode == 2, result
        lines = result.stderr.strip().splitlines()
        assert lines == [
            f"physpose bag: error: {fifo}: not a regular file (a FIFO); bags are read from files or directories"
        ]
    with pytest.raises(BagError, match="not a regular file"):
        BagReader(fifo)
    folder = tmp_path / "set"
    folder.mkdir()
    os.mkfifo(folder / "a.mcap")
    with pytest.raises(BagError, match="FIFO"):
        BagReader(folder)


@pytest.mark.parametrize("rate", ["nan", "inf", "-inf", "0", "-2"])
def test_cli_play_refuses_a_bad_rate(tmp_path: Path, processes: Any, rate: str) -> None:
    bag = tmp_path / "ok.mcap"
    write_samples(bag, samples(2))
    result = processes.run("bag", "play", str(bag), f"--rate={rate}")
    assert result.returncode == 2, result
    assert result.stderr.strip().splitlines() == [
        f"physpose bag: error: --rate must be a finite number > 0, not {float(rate)}"
    ]


def test_player_node_refuses_a_non_finite_rate(tmp_path: Path) -> None:
    bag = tmp_path / "ok.mcap"
    write_samples(bag, samples(2))
    with Context() as context:
        for rate in (math.nan, math.inf):
            with pytest.raises(ValueError, match="finite"):
                Player(NodeOptions(context=context, parameter_overrides={"bag": [str(bag)], "rate": rate}))


def test_outputs_into_a_missing_folder_are_refused(tmp_path: Path, processes: Any, zenoh_endpoint: str) -> None:
    missing = tmp_path / "missing"
    with pytest.raises(BagError, match=f"the folder {missing} does not exist"):
        BagWriter(missing / "x.mcap")
    bag = tmp_path / "ok.mcap"
    write_samples(bag, samples(2))
    rei = processes.run("bag", "reindex", str(bag), "-o", str(missing / "out.mcap"))
    assert rei.returncode == 2 and rei.stderr.strip().splitlines() == [
        f"physpose bag: error: {missing / 'out.mcap'}: cannot create the bag: the folder {missing} does not exist"
    ]
    rec = processes.run("bag", "record", "-a", "-o", str(missing / "deeper" / "rec.mcap"))
    assert rec.returncode == 2 and f"the folder {missing / 'deeper'} does not exist" in rec.stderr, rec
    assert len(rec.stderr.strip().splitlines()) == 1
    graph = tmp_path / "g.launch.yaml"
    graph.write_text("launch: []\n")
    step = processes.run("bag", "play", str(bag), "--lockstep", "--graph", str(graph), "-o", str(missing / "o.mcap"))
    assert step.returncode == 2 and f"the folder {missing} does not exist" in step.stderr, step
    assert not missing.exists()  # nothing created on the way


# -- the rosbag2 metadata record ---------------------------------------------------------------------


def _rosbag2_records(path: Path) -> list[dict[str, Any]]:
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        found = [m for m in reader.iter_metadata() if m.name == ROSBAG2_METADATA]
    return [yaml.safe_load(m.metadata["serialized_metadata"]) for m in found]


def test_bags_carry_rosbag2_metadata_as_rosbag2_writes_it(tmp_path: Path) -> None:
    items = samples(7)
    path = tmp_path / "meta.mcap"
    write_samples(path, items, WriterOptions(compression=Compression.ZSTD))
    first, last = _rosbag2_records(path)  # at open, and the final one at close (readers take the last)
    assert first["message_count"] == 0 and first["topics_with_message_count"] == []
    assert last["version"] == 9 and last["storage_identifier"] == "mcap" and last["ros_distro"] == "jazzy"
    assert last["message_count"] == len(items) == 21
    assert last["relative_file_paths"] == ["meta.mcap"]
    start, end = items[0].log_time_ns, items[-1].log_time_ns
    assert last["starting_time"] == {"nanoseconds_since_epoch": start}
    assert last["duration"] == {"nanoseconds": end - start}
    assert last["files"] == [
        {
            "path": "meta.mcap",
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": end - start},
            "message_count": 21,
        }
    ]
    topics = {t["topic_metadata"]["name"]: t for t in last["topics_with_message_count"]}
    assert set(topics) == set(TOPICS)
    for name, (type_name, qos) in TOPICS.items():
        meta = topics[name]["topic_metadata"]
        assert topics[name]["message_count"] == 7
        assert meta["type"] == type_name and meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        (profile,) = meta["offered_qos_profiles"]  # version 9: a YAML sequence, not a string
        assert profile["reliability"] == qos.reliability.value and profile["depth"] == qos.depth
    # the mcap library (CRCs checked) and rosbags still read the file
    with open(path, "rb") as f:
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == 21
    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == 21
    with BagReader(path) as reader:
        assert reader.warnings == [] and reader.message_count == 21


def test_split_files_and_reindexed_copies_carry_their_own_rosbag2_metadata(tmp_path: Path) -> None:
    out = tmp_path / "split.mcap"
    items = samples(30)
    options = WriterOptions(chunk_size=4096, split=SplitPolicy(max_bytes=20_000))
    writer = write_samples(out, items, options)
    assert len(writer.paths) >= 2
    total = 0
    for i, path in enumerate(writer.paths):
        last = _rosbag2_records(path)[-1]
        assert last["relative_file_paths"] == [p.name for p in writer.paths[: i + 1]]
        assert last["files"][-1]["path"] == path.name
        total = last["message_count"]
        with BagReader(path) as reader:
            assert last["files"][-1]["message_count"] == reader.message_count
    assert total == len(items)

    fixed = tmp_path / "fixed.mcap"
    reindex(tmp_path, fixed)
    records = _rosbag2_records(fixed)
    assert len(records) == 2 and records[-1]["message_count"] == len(items)  # fresh, none copied
    assert records[-1]["relative_file_paths"] == ["fixed.mcap"]
