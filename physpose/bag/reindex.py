"""`physpose bag reindex`: a complete, indexed copy of a damaged or unfinished bag.

The source is scanned (its summary is not trusted): every chunk is decompressed and CRC-checked, a
damaged or cut-off one is salvaged record by record (see `physpose.bag.recovery`), and reading ends at
the last complete record. Every message read is written again, unchanged, with its channel's schema
and metadata, into a new file that has a summary, chunk indexes and statistics (and a fresh `rosbag2`
metadata record). The source is never modified. The result lists what was damaged and lost.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from physpose.bag.errors import BagError
from physpose.bag.model import Compression, Damage, DamageSummary
from physpose.bag.reader import BagReader, PathArg
from physpose.bag.writer import ROSBAG2_METADATA, BagWriter, WriterOptions

__all__ = ["ReindexResult", "default_output", "reindex"]


@dataclass(frozen=True)
class ReindexResult(DamageSummary):
    output: str
    message_count: int
    source_truncated: bool  # the source ended early (its last, partial chunk is gone)
    skipped_records: int  # damaged records of the source outside chunks that could not be copied
    warnings: tuple[str, ...]
    damage: tuple[Damage, ...] = ()  # damaged chunks and regions of the source, with what was saved


def default_output(source: PathArg) -> Path:
    """`run.mcap` -> `run.reindexed.mcap`, beside the source."""
    path = Path(source)
    return path.with_name(f"{path.stem}.reindexed.mcap")


def reindex(
    source: PathArg | Sequence[PathArg],
    output: PathArg,
    *,
    compression: Compression | None = None,
    overwrite: bool = False,
) -> ReindexResult:
    """Copies every readable message of `source` into `output`; `compression` defaults to the source's."""
    out = Path(output)
    sources = [source] if isinstance(source, str | os.PathLike) else list(source)
    for item in sources:
        if Path(item).exists() and out.exists() and Path(item).resolve() == out.resolve():
            raise BagError(f"{out}: the repaired copy cannot replace its source")
    with BagReader(sources, scan=True) as reader:
        if compression is None:
            found = [c for f in reader.files for c in f.compression if c in ("zstd", "lz4")]
            compression = Compression.parse(found[0]) if found else Compression.NONE
        options = WriterOptions(compression=compression, chunk_interval_ns=None, overwrite=overwrite)
        count = 0
        with BagWriter(out, options) as writer:
            for name, data in reader.metadata:
                if name != ROSBAG2_METADATA:  # the writer writes its own, with this file's numbers
                    writer.add_metadata(name, data)
            for info in reader.topics.values():
                writer.add_channel(
                    info.topic,
                    info.type_name,
                    () if "offered_qos_profiles" in info.metadata else info.offered_qos,  # keep the text
                    definition=info.msgdef,
                    definition_encoding=info.msgdef_encoding,
                    metadata=info.metadata,
                    message_encoding=info.message_encoding,
                )
            for message in reader.messages():
                writer.write(message.topic, message.log_time_ns, message.data, message.publish_time_ns)
                count += 1
        return ReindexResult(
            output=str(out),
            message_count=count,
            source_truncated=reader.truncated,
            skipped_records=reader.skipped_records,
            warnings=tuple(reader.warnings),
            damage=tuple(reader.damage),
        )
