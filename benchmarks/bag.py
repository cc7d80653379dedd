"""Bag recording: three 640x480 rgb8 cameras at 30 Hz (about 83 MB/s), and the write path's ceiling.

Live rows run the deployed topology: a publisher process sends three camera streams (reliable QoS)
through Zenoh to a `physpose bag record` process. Every published message is counted, and the
recorded bag is read back: dropped = published - recorded (transport, subscription queue and writer
queue together). Recorder CPU is its user+system time over the run, in % of one core.

Write-path rows feed a ThreadedWriter (what the recorder's callbacks do) back to back for the given
time, pausing only when its queue holds 64 MB, and stop the clock when the file is closed and
fsync'ed: the maximum rate the recorder can sustain onto this machine's disk.

The frames look like a camera's: smooth gradients moving from frame to frame plus sensor noise
(uniform, +-3 levels). Pure noise would not compress at all, flat frames absurdly well.

    python benchmarks/bag.py                # full table (about 2 minutes)
    python benchmarks/bag.py --quick        # shorter runs
    python benchmarks/bag.py --dir /mnt/ssd # measure another disk
    python benchmarks/bag.py --scale 3      # live rows at 90 Hz per camera (about 250 MB/s)
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from physpose.bag import BagReader, BagWriter, Compression, ThreadedWriter, WriterOptions
from physpose.bus import ZenohSettings
from physpose.interfaces import image_from_array, serialize
from physpose.node import Context, Node, NodeOptions
from physpose.qos import DEFAULT

WIDTH, HEIGHT, STREAMS, RATE_HZ = 640, 480, 3, 30.0
TOPICS = [f"/cam{i}/image" for i in range(STREAMS)]


def frames(count: int, seed: int) -> list[bytes]:
    """CDR of camera-like rgb8 frames: moving gradients with sensor noise."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    out = []
    for i in range(count):
        phase = i * 0.15 + seed
        r = 127 + 100 * np.sin(xx / 90 + phase) * np.cos(yy / 70)
        g = 127 + 100 * np.sin((xx + yy) / 120 - phase)
        b = 127 + 80 * np.cos(yy / 50 + phase / 2)
        img = np.stack([r, g, b], axis=-1) + rng.integers(-3, 4, (HEIGHT, WIDTH, 3))
        out.append(serialize(image_from_array(np.clip(img, 0, 255).astype(np.uint8), "rgb8", i, "camera")))
    return out


@cache
def frame_bytes() -> int:
    return len(frames(1, 0)[0])


def free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


# -- publisher (child process) ----------------------------------------------------------------------


def publish(args: argparse.Namespace) -> None:
    """Child: waits for the recorder to match every topic, then publishes for `duration` seconds."""
    data = [frames(15, seed) for seed in range(STREAMS)]
    with Context(ZenohSettings(endpoint=args.endpoint, host_router=False)) as ctx:
        node = Node("bench_cameras", NodeOptions(context=ctx))
        pubs = [node.create_publisher("sensor_msgs/msg/Image", t, DEFAULT) for t in TOPICS]
        deadline = time.monotonic() + 30
        while not all(p.subscription_count for p in pubs) and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)
        period = 1.0 / (RATE_HZ * args.scale)
        start = time.monotonic()
        n = 0
        while (now := time.monotonic()) - start < args.duration:
            for i, pub in enumerate(pubs):
                pub.publish_serialized(data[i][n % len(data[i])])
            n += 1
            time.sleep(max(0.0, start + n * period - time.monotonic()))
        elapsed = now - start
        time.sleep(0.5)  # let reliable delivery finish
    print(json.dumps({"published": n * STREAMS, "seconds": elapsed}), flush=True)


# -- live recording ---------------------------------------------------------------------------------


def live(compression: Compression, seconds: float, scale: float, folder: Path) -> dict[str, Any]:
    endpoint = free_endpoint()
    env = dict(os.environ, PHYSPOSE_ZENOH_ENDPOINT=endpoint)
    out = folder / f"live_{compression.value}.mcap"
    out.unlink(missing_ok=True)
    recorder = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "physpose",
            "bag",
            "record",
            *TOPICS,
            "-o",
            str(out),
            "--compression",
            compression.value,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    try:
        assert recorder.stdout is not None
        while "recording" not in (line := recorder.stdout.readline()):
            if not line:
                raise RuntimeError("the recorder did not start")
        child = subprocess.run(
            [
                sys.executable,
                __file__,
                "--role",
                "publish",
                "--endpoint",
                endpoint,
                "--duration",
                str(seconds),
                "--scale",
                str(scale),
            ],
            capture_output=True,
            text=True,
            env=env,
            timeout=seconds + 90,
        )
        if child.returncode != 0:
            raise RuntimeError(f"publisher failed: {child.stderr}")
        report = json.loads(child.stdout.strip().splitlines()[-1])
        time.sleep(0.5)
        recorder.send_signal(signal.SIGINT)
        _, status, usage = os.wait4(recorder.pid, 0)
        recorder.returncode = os.waitstatus_to_exitcode(status)
        tail = recorder.stdout.read()
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
    if recorder.returncode != 0:
        raise RuntimeError(f"recorder exited {recorder.returncode}: {tail}")
    with BagReader(out) as reader:
        recorded = reader.message_count
    raw = recorded * frame_bytes()
    size = out.stat().st_size
    out.unlink()
    cpu = usage.ru_utime + usage.ru_stime
    return {
        "published": report["published"],
        "recorded": recorded,
        "dropped": report["published"] - recorded,
        "rate": report["published"] * frame_bytes() / report["seconds"] / 1e6,
        "cpu": 100 * cpu / (report["seconds"] + 1.5),
        "file_mb": size / 1e6,
        "ratio": raw / size if size else float("nan"),
    }


# -- write path ----------------------------------------------------------------------------------------


def write_path(compression: Compression, seconds: float, folder: Path) -> dict[str, Any]:
    data = [frames(15, seed) for seed in range(STREAMS)]
    out = folder / f"write_{compression.value}.mcap"
    out.unlink(missing_ok=True)
    writer = ThreadedWriter(BagWriter(out, WriterOptions(compression=compression)), max_queue_bytes=256 << 20)
    for topic in TOPICS:
        writer.add_channel(topic, "sensor_msgs/msg/Image", DEFAULT)
    start = time.monotonic()
    n = 0
    accepted = 0
    while time.monotonic() - start < seconds:
        if writer.stats().queued_bytes > 64 << 20:  # back-pressure instead of drops: measure capacity
            time.sleep(0.001)
            continue
        for i, topic in enumerate(TOPICS):
            payload = data[i][n % len(data[i])]
            accepted += writer.write(topic, time.time_ns(), payload)
        n += 1
    stats = writer.close()
    fd = os.open(out, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    elapsed = time.monotonic() - start
    raw = stats.written * frame_bytes()
    size = out.stat().st_size
    out.unlink()
    return {
        "mb_s": raw / elapsed / 1e6,
        "msgs_s": stats.written / elapsed,
        "dropped": stats.dropped,
        "ratio": raw / size if size else float("nan"),
        "accepted": accepted,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="shorter runs (a rough table in ~40 s)")
    parser.add_argument("--seconds", type=float, help="length of each live run (default 10, quick 4)")
    parser.add_argument("--dir", type=Path, help="where the bags are written (default: a temporary folder)")
    parser.add_argument("--scale", type=float, default=1.0, help="publish at this multiple of 30 Hz")
    parser.add_argument("--skip-live", action="store_true", help="only the write-path rows")
    parser.add_argument("--role", default="table", choices=["table", "publish"], help=argparse.SUPPRESS)
    parser.add_argument("--endpoint", help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=float, default=10.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "publish":
        publish(args)
        return
    seconds = args.seconds or (4.0 if args.quick else 10.0)
    write_seconds = 3.0 if args.quick else 6.0
    frame_mb = frame_bytes() / 1e6
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        folder = Path(tmp)
        print(
            f"physpose bag benchmark: {STREAMS} x {WIDTH}x{HEIGHT} rgb8 at {RATE_HZ * args.scale:g} Hz "
            f"= {STREAMS * RATE_HZ * args.scale * frame_mb:.1f} MB/s; {os.cpu_count()} CPUs; bags in {folder}"
        )
        if not args.skip_live:
            print(f"\nlive: publisher process -> Zenoh -> `physpose bag record` process, {seconds:g} s per row")
            print(
                f"{'compression':<12}{'published':>10}{'recorded':>10}{'dropped':>9}{'MB/s':>8}"
                f"{'rec. CPU':>10}{'file MB':>9}{'ratio':>7}"
            )
            for compression in Compression:
                r = live(compression, seconds, args.scale, folder)
                print(
                    f"{compression.value:<12}{r['published']:>10}{r['recorded']:>10}{r['dropped']:>9}"
                    f"{r['rate']:>8.1f}{r['cpu']:>9.0f}%{r['file_mb']:>9.0f}{r['ratio']:>7.2f}",
                    flush=True,
                )
        print(f"\nwrite path: ThreadedWriter back to back, {write_seconds:g} s per row, until close + fsync")
        print(f"{'compression':<12}{'MB/s':>8}{'msgs/s':>8}{'dropped':>9}{'ratio':>7}")
        for compression in Compression:
            r = write_path(compression, write_seconds, folder)
            print(
                f"{compression.value:<12}{r['mb_s']:>8.0f}{r['msgs_s']:>8.0f}{r['dropped']:>9}{r['ratio']:>7.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
