"""Bags: MCAP (ros2 profile) writing, reading, repair and inspection.

`BagWriter` writes raw CDR messages into MCAP files that rosbag2, rosbags, mcap-ros2-support and
Foxglove read; `ThreadedWriter` puts it behind a bounded queue for live recording. `BagReader` reads
physpose's files, foreign ROS 2 MCAP files and rosbag2 SQLite bags in log-time order, and reads a
recording killed mid-write up to its last complete record; a damaged or cut-off chunk gives up every
record that can be trusted (`recovery`), listed as a `Damage`; `reindex` writes a repaired copy.
Lockstep replay (through nodes of this process, on sim time) is physpose.replay, above the runtime.
"""

from physpose.bag.definitions import register_definitions
from physpose.bag.errors import BagError
from physpose.bag.info import BagInfo, bag_info, format_info
from physpose.bag.model import BagFile, BagMessage, Compression, Damage, SplitPolicy, TopicInfo
from physpose.bag.qos_profiles import format_offered_qos, parse_offered_qos
from physpose.bag.reader import BagReader
from physpose.bag.reindex import ReindexResult, default_output, reindex
from physpose.bag.threaded import ThreadedWriter, WriterStats
from physpose.bag.writer import BagWriter, WriterOptions, split_path

__all__ = [
    "BagError",
    "BagFile",
    "BagInfo",
    "BagMessage",
    "BagReader",
    "BagWriter",
    "Compression",
    "Damage",
    "ReindexResult",
    "SplitPolicy",
    "ThreadedWriter",
    "TopicInfo",
    "WriterOptions",
    "WriterStats",
    "bag_info",
    "default_output",
    "format_info",
    "format_offered_qos",
    "parse_offered_qos",
    "register_definitions",
    "reindex",
    "split_path",
]
