"""Damaged, unfinished and foreign files: read up to the last complete record, repair, or one clear error."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import pytest
from bagsamples import complete_messages, samples, write_samples
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader

from physpose.bag import BagError, BagReader, Compression, WriterOptions, bag_info, format_info, reindex

ROOT = Path(__file__).resolve().parents[2]


def _complete_bag(tmp_path: Path, compression: Compression = Compression.ZSTD) -> tuple[Path, list]:  # type: ignore[type-arg]
    items = samples(40)
    path = tmp_path / "full.mcap"
    write_samples(path, items, WriterOptions(compression=compression, chunk_size=3000))
    return path, items


def _prefix(src: Path, dst: Path, size: int) -> Path:
    dst.write_bytes(src.read_bytes()[:size])
    return dst


def _mcap_linear_messages(path: Path) -> list[tuple[int, bytes]]:
    """The messages the mcap library's own linear reader gets out of a (damaged) file before failing."""
    out = []
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Message):
                    out.append((record.log_time, bytes(record.data)))
        except Exception:  # any failure marks the end of what mcap can read
            pass
    return out


def _chunk_ends(path: Path) -> list[int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        return [c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes]


@pytest.mark.parametrize("compression", [Compression.ZSTD, Compression.NONE])
@pytest.mark.parametrize("where", ["inside_chunk", "after_chunk", "record_header", "after_header"])
def test_truncated_bag_is_read_up_to_its_last_complete_record_and_repaired(
    tmp_path: Path, compression: Compression, where: str
) -> None:
    full, items = _complete_bag(tmp_path, compression)
    ends = _chunk_ends(full)
    assert len(ends) > 10
    cut = {
        "inside_chunk": ends[len(ends) // 2] - 700,  # half a chunk has reached the disk
        "after_chunk": ends[len(ends) // 2],
        "record_header": ends[len(ends) // 2] + 4,  # 4 bytes of the next record's 9-byte header
        "after_header": 8 + 9 + int.from_bytes(full.read_bytes()[9:17], "little"),  # magic + header record
    }[where]
    cut_file = _prefix(full, tmp_path / "cut.mcap", cut)
    linear = _mcap_linear_messages(cut_file)  # what mcap's reader gets: whole chunks only
    if where != "after_header":
        assert 0 < len(linear) < len(items)
    with open(full, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
    cut_chunk = any(c.chunk_start_offset < cut < c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)
    assert cut_chunk == (where == "inside_chunk" and compression is Compression.NONE)  # zstd chunks are small
    with BagReader(cut_file) as reader:
        assert reader.truncated
        assert len(reader.warnings) == 1 + cut_chunk
        warning = reader.warnings[0]
        assert str(cut_file) in warning and "incomplete" in warning and "physpose bag reindex" in warning
        got = [(m.log_time_ns, bytes(m.data)) for m in reader.messages()]
        assert reader.message_count == len(got)
        assert reader.damaged == cut_chunk
        if cut_chunk:
            (damage,) = reader.damage
            assert "cut off by the end of the file" in damage.problem and damage.path == str(cut_file)
            assert damage.recovered == len(got) - len(linear) and not damage.exact
    assert got == [(s.log_time_ns, s.data) for s in items[: len(got)]]  # a prefix of what was written
    assert got[: len(linear)] == linear
    if compression is Compression.NONE:  # every complete message record, even inside the cut chunk
        assert len(got) == complete_messages(full, cut)
        assert len(got) > len(linear) or not cut_chunk
    else:
        assert len(got) == len(linear)

    info = bag_info(cut_file)
    assert info.truncated and info.message_count == len(got) and info.damaged == cut_chunk
    assert "INCOMPLETE" in format_info(info)

    fixed = tmp_path / "fixed.mcap"
    result = reindex(cut_file, fixed)
    assert result.source_truncated and result.message_count == len(got) and result.damaged == cut_chunk
    with BagReader(fixed) as reader:
        assert not reader.truncated and reader.warnings == []
        assert [(m.log_time_ns, bytes(m.data)) for m in reader.messages()] == got
        assert reader.files[0].compression == ((compression.value,) if got else ())
        if got:  # channels live in the chunks: with the first chunk lost, there are none
            with BagReader(full) as original:
                assert {t: (i.type_name, i.offered_qos, i.msgdef) for t, i in reader.topics.items()} == {
                    t: (i.type_name, i.offered_qos, i.msgdef) for t, i in original.topics.items()
                }
    with AnyReader([fixed]) as reader:  # the repaired copy is indexed: rosbags needs that
        assert sum(1 for _ in reader.messages()) == len(got)


def test_bag_without_summary_but_complete_data_reads_everything_with_a_warning(tmp_path: Path) -> None:
    full, items = _complete_bag(tmp_path)
    size = full.stat().st_size
    cut_file = _prefix(full, tmp_path / "nosummary.mcap", size - 30)  # footer lost, data section intact
    with BagReader(cut_file) as reader:
        assert not reader.truncated
        assert len(reader.warnings) == 1 and "data section is complete" in reader.warnings[0]
        assert [(m.log_time_ns, bytes(m.data)) for m in reader.messages()] == [(s.log_time_ns, s.data) for s in items]


def test_a_damaged_chunk_in_an_indexed_bag_is_salvaged_and_reported(tmp_path: Path) -> None:
    full, items = _complete_bag(tmp_path, Compression.NONE)
    ends = _chunk_ends(full)
    data = bytearray(full.read_bytes())
    data[ends[3] - 100] ^= 0xFF  # flip a byte of message data inside chunk 4
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    with open(full, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        hit = summary.chunk_indexes[3]
    in_chunk = [s for s in items if hit.message_start_time <= s.log_time_ns <= hit.message_end_time]
    written = [(s.log_time_ns, s.data) for s in items]
    with BagReader(bad) as reader:
        assert reader.warnings == [] and not reader.damaged  # the summary is fine: found when read
        got = [(m.log_time_ns, bytes(m.data)) for m in reader.messages()]
        (damage,) = reader.damage
        assert len(reader.warnings) == 1 and "CRC mismatch" in reader.warnings[0] and str(bad) in reader.warnings[0]
    assert damage.offset == hit.chunk_start_offset and damage.exact
    assert damage.recovered + damage.lost == len(in_chunk) and damage.recovered >= len(in_chunk) - 1
    # every message is there and intact, except at most the one holding the flipped byte
    wrong = [g for g in got if g not in written]
    assert len(got) == len(items) - damage.lost and len(wrong) <= 1 and len(wrong) + damage.lost <= 1
    assert [t for t, _ in got] == sorted(t for t, _ in got)

    info = bag_info(bad)  # checks every CRC: the damage is known before reading
    assert info.damaged and [d.offset for d in info.damage] == [hit.chunk_start_offset]
    assert info.message_count == len(got) and "DAMAGED" in format_info(info)
    assert not bag_info(bad, check=False).damaged  # from the indexes alone it looks fine

    result = reindex(bad, tmp_path / "rescued.mcap")
    assert not result.source_truncated and result.damaged and result.message_count == len(got)
    assert any("CRC mismatch" in w for w in result.warnings)
    with BagReader(tmp_path / "rescued.mcap") as reader:
        assert [(m.log_time_ns, bytes(m.data)) for m in reader.messages()] == got
        assert not reader.damaged and reader.warnings == []


GARBAGE = {
    "random.mcap": bytes(range(256)) * 40,
    "empty.mcap": b"",
    "text.mcap": b"this is not a bag\n" * 10,
    "magic_only.mcap": b"\x89MCAP0\r\n" + b"\xff" * 100,
    "garbage.db3": b"\x00\x01\x02 definitely not sqlite" * 50,
    "noextension": b"hello, world",
}


@pytest.mark.parametrize("name", sorted(GARBAGE))
def test_garbage_is_one_clear_bag_error_naming_the_file(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(GARBAGE[name])
    with pytest.raises(BagError) as err:
        BagReader(path)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)
    if name not in ("magic_only.mcap", "noextension"):  # these fail our own checks: nothing to chain
        assert err.value.__cause__ is not None  # raised from the underlying error
    with pytest.raises(BagError):
        bag_info(path)


def test_missing_file_is_a_bag_error(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such file"):
        BagReader(tmp_path / "nothing.mcap")


class _Trap:
    """Unpickling this creates a marker file: proof that something unpickled the bag."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str, str]]:
        return (shutil.copyfile, (__file__, str(self.marker)))


@pytest.mark.parametrize("name", ["trap.mcap", "trap.db3", "trap.bag", "trap"])
def test_pickles_are_never_unpickled(tmp_path: Path, name: str) -> None:
    marker = tmp_path / "UNPICKLED"
    path = tmp_path / name
    path.write_bytes(pickle.dumps(_Trap(marker)))
    with pytest.raises(BagError):
        BagReader(path)
    with pytest.raises(BagError):
        reindex(path, tmp_path / "out.mcap")
    assert not marker.exists()


def test_bag_library_source_has_no_unpickling_or_unsafe_yaml() -> None:
    sources = sorted((ROOT / "physpose" / "bag").glob("*.py"))
    assert len(sources) >= 8
    for source in sources:
        text = source.read_text()
        for banned in (
            "import pickle",
            "from pickle",
            "import marshal",
            "import shelve",
            "yaml.load(",
            "eval(",
        ):
            assert banned not in text, f"{source.name} uses {banned}"
