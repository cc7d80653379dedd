"""A recording process killed with SIGKILL: its bag is read up to the last complete chunk and repaired."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

from bagsamples import image_msg, string_msg

from physpose.bag import BagReader, reindex
from physpose.testing import wait_for

# The child records through the same path as `physpose bag record`: a ThreadedWriter fed from a loop,
# as subscription callbacks would, with zstd chunks. It never finishes on its own.
CHILD = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, sys.argv[2])
    from bagsamples import image_msg, string_msg
    from physpose.bag import BagWriter, Compression, ThreadedWriter, WriterOptions
    from physpose.qos import SENSOR_DATA
    options = WriterOptions(compression=Compression.ZSTD, chunk_size=16384)
    writer = ThreadedWriter(BagWriter(sys.argv[1], options))
    writer.add_channel("/chatter", "std_msgs/msg/String")
    writer.add_channel("/camera/image", "sensor_msgs/msg/Image", SENSOR_DATA)
    i = 0
    while True:
        t = 1_000_000_000 + i * 1_000_000
        assert writer.write("/chatter", t, string_msg(f"message {i}"))
        assert writer.write("/camera/image", t + 1, image_msg(i, t, (40, 60)))
        i += 1
        if i % 50 == 0:
            print(i, flush=True)
            time.sleep(0.005)
    """
)


def test_sigkilled_recording_is_readable_and_repairable(tmp_path: Path) -> None:
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(out), str(Path(__file__).parent)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # dozens of chunks on disk (or the child died: said below)
        wait_for(lambda: proc.poll() is not None or (out.exists() and out.stat().st_size > 400_000), 30.0)
        assert proc.poll() is None, proc.communicate()[1]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL

    with BagReader(out) as reader:
        assert reader.truncated
        assert any("incomplete" in w and "reindex" in w for w in reader.warnings)
        got = [(m.topic, m.log_time_ns, bytes(m.data)) for m in reader.messages()]
    n = len([g for g in got if g[0] == "/chatter"])
    assert n > 50
    expected = []
    for i in range(n):
        t = 1_000_000_000 + i * 1_000_000
        expected.append(("/chatter", t, string_msg(f"message {i}")))
        expected.append(("/camera/image", t + 1, image_msg(i, t, (40, 60))))
    # Every message up to the cut, intact and in order; at most the last image is in the lost chunk.
    assert got in (expected, expected[:-1])

    fixed = tmp_path / "fixed.mcap"
    result = reindex(out, fixed)
    assert result.message_count == len(got) and result.source_truncated
    with BagReader(fixed) as reader:
        assert not reader.truncated and reader.warnings == []
        assert [(m.topic, m.log_time_ns, bytes(m.data)) for m in reader.messages()] == got
