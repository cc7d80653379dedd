"""Bus latency and throughput: physpose in-process, physpose between processes (Zenoh, and same-host shared
memory with loaned messages), raw zenoh-python and dora-rs, 1 KB to 16 MB.

One-way latency is the publish stamp (CLOCK_MONOTONIC, shared by every process of the machine) to
the subscriber's callback. Messages are paced so that latency is measured without queueing;
throughput is a back-to-back burst under reliable QoS. The raw zenoh rows carry the same CDR bytes
through the same topology (this process hosts the router, the receiver is a client process), so
the physpose/raw ratio is the cost of the physpose layer alone. Each between-process measurement runs
in a fresh sending process, as a deployed node has one session per process (a second physpose
session opened in the same process was measured about twice as slow for 4 MB payloads; see README).

Each framework is used as its documentation recommends for large payloads: physpose loans the image's array in
shared memory and fills it in place (`borrow_loaned_message`, PHYSPOSE_SHM=1 on both sides), dora-rs 1.1 fills
a `send_output_raw` buffer and its receiver reads `event["value"].to_numpy()`, releasing each event before the
next (its shared-memory pool is otherwise held by the previous one); both senders copy the same frame in, both
receivers only read a view. The Zenoh rows publish a prebuilt message and take the bytes (`to_bytes`).
dora needs the optional extra `physpose[bench]` (dora-rs, dora-rs-cli); without it its column is left empty.

    python benchmarks/bus.py            # the full table (a few minutes)
    python benchmarks/bus.py --quick    # fewer messages
    python benchmarks/bus.py --sizes 1KB 4MB --modes shm dora
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from physpose.bus import ZenohSettings
from physpose.interfaces import msg_class, ns_from_time, serialize, time_from_ns
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.qos import QoS

SIZES = {"1 KB": 1024, "64 KB": 64 << 10, "1 MB": 1 << 20, "4 MB": 4 << 20, "16 MB": 16 << 20}
PACE_S = {1024: 0.002, 64 << 10: 0.003, 1 << 20: 0.006, 4 << 20: 0.012, 16 << 20: 0.04}
MODES = ("physpose", "shm", "raw", "dora")
TOPIC = "/bench"
KEY = "0/bench/raw"


def image(size: int, stamp_ns: int) -> Any:
    """A sensor_msgs/Image of `size` data bytes whose header stamp is the publish time."""
    return msg_class("sensor_msgs/msg/Image")(
        header=msg_class("std_msgs/msg/Header")(stamp=time_from_ns(stamp_ns), frame_id="bench"),
        height=1,
        width=size,
        encoding="mono8",
        is_bigendian=0,
        step=size,
        data=np.zeros(size, np.uint8),
    )


def free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def percentiles(samples_ns: list[int]) -> tuple[float, float]:
    arr = np.asarray(samples_ns, dtype=float) / 1e6
    return float(np.percentile(arr, 50)), float(np.percentile(arr, 99))


@dataclass
class Result:
    p50_ms: float
    p99_ms: float
    mb_s: float


# -- receiver (child process) --------------------------------------------------------------------


def receive(args: argparse.Namespace) -> None:
    """Child: counts `latency_n` paced then `burst_n` burst messages; prints latencies and burst time."""
    total = args.latency_n + args.burst_n
    stamps: list[int] = []
    latencies: list[int] = []
    done = threading.Event()

    def record(sent_ns: int) -> None:
        now = time.monotonic_ns()
        latencies.append(now - sent_ns)
        stamps.append(now)
        if len(stamps) == total:
            done.set()

    if args.mode in ("physpose", "shm"):
        settings = ZenohSettings(endpoint=args.endpoint, host_router=False, shm=args.mode == "shm")
        with Context(settings) as ctx:
            node = Node("bench_sink", NodeOptions(context=ctx))
            node.create_subscription(
                "sensor_msgs/msg/Image",
                TOPIC,
                lambda m: record(ns_from_time(m.header.stamp)),
                QoS(depth=total),
            )
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            thread = threading.Thread(target=executor.spin, daemon=True)
            thread.start()
            print("ready", flush=True)
            done.wait(args.timeout)
            executor.shutdown()
    else:
        import zenoh

        cfg = {
            "mode": "client",
            "connect": {"endpoints": [args.endpoint]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        }
        session: Any = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
        try:

            def on_sample(sample: Any) -> None:
                sample.payload.to_bytes()  # take the bytes, as physpose does
                record(struct.unpack("<q", sample.attachment.to_bytes())[0])

            sub = session.declare_subscriber(KEY, on_sample)
            print("ready", flush=True)
            done.wait(args.timeout)
            sub.undeclare()
        finally:
            session.close()
    burst = stamps[args.latency_n :]
    print(
        json.dumps(
            {
                "latencies": latencies[: args.latency_n],
                "received": len(stamps),
                "burst_s": (burst[-1] - burst[0]) / 1e9 if len(burst) > 1 else None,
            }
        ),
        flush=True,
    )


# -- senders ---------------------------------------------------------------------------------------


def between_processes(mode: str, size: int, latency_n: int, burst_n: int) -> Result:
    endpoint = free_endpoint()
    child_args = [
        sys.executable,
        __file__,
        "--role",
        "receive",
        "--mode",
        mode,
        "--endpoint",
        endpoint,
        "--latency-n",
        str(latency_n),
        "--burst-n",
        str(burst_n),
    ]
    payload = bytes(serialize(image(size, 0)))
    close: Callable[[], None]
    matched: Callable[[], bool]
    if mode in ("physpose", "shm"):
        ctx = Context(ZenohSettings(endpoint=endpoint, shm=mode == "shm"))
        node = Node("bench_source", NodeOptions(context=ctx))
        pub = node.create_publisher("sensor_msgs/msg/Image", TOPIC, QoS(depth=10))

        def matched() -> bool:
            return pub.subscription_count > 0 and (mode != "shm" or pub._shm_wanted())

        msg = image(size, 0)
        frame = np.zeros(size, np.uint8)

        def send() -> None:
            if mode == "physpose":
                msg.header.stamp = time_from_ns(time.monotonic_ns())
                pub.publish(msg)
                return
            with pub.borrow_loaned_message(size) as loan:  # the frame is written into shared memory
                m = loan.msg
                m.data[:] = frame
                m.height, m.width, m.step, m.encoding = 1, size, size, "mono8"
                m.header.frame_id = "bench"
                m.header.stamp = time_from_ns(time.monotonic_ns())
                pub.publish_loaned(loan)

        close = ctx.close
    else:
        import zenoh

        cfg = {
            "mode": "router",
            "listen": {"endpoints": [endpoint]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        }
        session: Any = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
        zpub: Any = session.declare_publisher(
            KEY,
            reliability=zenoh.Reliability.RELIABLE,
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=True,
        )

        def matched() -> bool:
            return bool(zpub.matching_status.matching)

        def send() -> None:
            zpub.put(payload, attachment=struct.pack("<q", time.monotonic_ns()))

        close = session.close
    try:
        child = subprocess.Popen(child_args, stdout=subprocess.PIPE, text=True)
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 10
        while not matched() and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.2)
        if mode == "shm":
            ctx.bus.same_host.update_routes()  # type: ignore[union-attr]
        for _ in range(latency_n):
            send()
            time.sleep(PACE_S[size])
        time.sleep(0.2)
        for _ in range(burst_n):
            send()
        out, _ = child.communicate(timeout=120)
    finally:
        close()
    report = json.loads(out.strip().splitlines()[-1])
    if report["received"] != latency_n + burst_n:
        print(f"  ! {mode} {size} B: received {report['received']} of {latency_n + burst_n}", file=sys.stderr)
    p50, p99 = percentiles(report["latencies"][5:])
    mb_s = (burst_n - 1) * size / 1e6 / report["burst_s"] if report["burst_s"] else float("nan")
    return Result(p50, p99, mb_s)


# -- dora-rs ---------------------------------------------------------------------------------------


def dora_source(args: argparse.Namespace) -> None:
    """dora node: paced then burst `send_output_raw` samples whose first 8 bytes are the send time."""
    from dora import Node as DoraNode

    node: Any = DoraNode()
    frame = np.zeros(args.size, np.uint8)

    def send(stamp: int | None = None) -> None:
        with node.send_output_raw("data", args.size) as buf:
            view = np.frombuffer(buf, np.uint8)
            view[:] = frame
            view[:8] = np.frombuffer(struct.pack("<q", time.monotonic_ns() if stamp is None else stamp), np.uint8)
            del view

    while (event := node.next(timeout=60.0)) is not None and event["type"] != "INPUT":  # the sink's "ready"
        pass
    del event
    send(0)  # a node's first send sets up its channel (about 0.4 s here): not measured
    time.sleep(1.0)
    for _ in range(args.latency_n):
        send()
        time.sleep(PACE_S[args.size])
    time.sleep(0.2)
    for _ in range(args.burst_n):
        send()
    time.sleep(2.0)  # dora forwards asynchronously: a node that exits at once loses what is still in flight


def dora_sink(args: argparse.Namespace) -> None:
    """dora node: receives the source's samples as numpy views; writes the latencies to --out."""
    from dora import Node as DoraNode

    node: Any = DoraNode()
    total = args.latency_n + args.burst_n
    latencies: list[int] = []
    stamps: list[int] = []
    node.send_output("ready", b"1")
    while len(stamps) < total:
        event = node.next()  # blocking (a timeout makes dora poll); STOP comes when the source is done
        if event is None:
            break
        if event["type"] == "INPUT":
            now = time.monotonic_ns()
            view = event["value"].to_numpy()
            sent = struct.unpack("<q", view[:8].tobytes())[0]
            if sent:  # 0: the warm-up
                latencies.append(now - sent)
                stamps.append(now)
            del view
        elif event["type"] in ("STOP", "ERROR"):
            break
        del event  # releases the sample: dora's pool is otherwise held by the previous one
    burst = stamps[args.latency_n :]
    with open(args.out, "w") as f:
        json.dump(
            {
                "latencies": latencies[: args.latency_n],
                "received": len(stamps),
                "burst_s": (burst[-1] - burst[0]) / 1e9 if len(burst) > 1 else None,
            },
            f,
        )


def dora_run(size: int, latency_n: int, burst_n: int) -> Result | None:
    """The two nodes as a dora dataflow (`dora run`, no coordinator); None without dora-rs-cli."""
    import shutil
    import tempfile

    cli = shutil.which("dora") or str(Path(sys.executable).with_name("dora"))
    if not Path(cli).exists():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sink.json"
        common = f"--size {size} --latency-n {latency_n} --burst-n {burst_n}"
        flow = Path(tmp) / "bench.yml"
        flow.write_text(
            "nodes:\n"
            f"  - id: source\n    path: {sys.executable}\n    args: {__file__} --role dora-source {common}\n"
            "    inputs:\n      ready: sink/ready\n    outputs: [data]\n"
            f"  - id: sink\n    path: {sys.executable}\n    args: {__file__} --role dora-sink {common} --out {out}\n"
            f"    inputs:\n      data:\n        source: source/data\n        queue_size: {latency_n + burst_n + 10}\n"
            "    outputs: [ready]\n"
        )
        proc = subprocess.run(
            [cli, "run", str(flow), "--stop-after", "300s"], capture_output=True, text=True, timeout=400, cwd=tmp
        )
        if not out.is_file():
            print(f"  ! dora {size} B: no result ({proc.returncode}): {proc.stderr[-1500:]}", file=sys.stderr)
            return None
        report = json.loads(out.read_text())
    if report["received"] != latency_n + burst_n:
        print(f"  ! dora {size} B: received {report['received']} of {latency_n + burst_n}", file=sys.stderr)
    p50, p99 = percentiles(report["latencies"][5:])
    mb_s = (burst_n - 1) * size / 1e6 / report["burst_s"] if report["burst_s"] else float("nan")
    return Result(p50, p99, mb_s)


def in_process(size: int, latency_n: int, burst_n: int) -> Result:
    with Context() as ctx:
        source, sink = Node("source", NodeOptions(context=ctx)), Node("sink", NodeOptions(context=ctx))
        latencies: list[int] = []
        arrivals: list[int] = []
        got = threading.Event()

        def on_image(m: Any) -> None:
            now = time.monotonic_ns()
            latencies.append(now - ns_from_time(m.header.stamp))
            arrivals.append(now)
            got.set()

        sink.create_subscription("sensor_msgs/msg/Image", TOPIC, on_image, QoS(depth=burst_n + 10))
        pub = source.create_publisher("sensor_msgs/msg/Image", TOPIC)
        executor = SingleThreadedExecutor()
        executor.add_node(sink)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        msgs = [image(size, 0) for _ in range(2)]
        for i in range(latency_n):
            got.clear()
            msg = msgs[i % 2]
            msg.header.stamp = time_from_ns(time.monotonic_ns())
            pub.publish(msg)
            got.wait(1.0)
            time.sleep(0.0005)
        lat = latencies[5:]
        arrivals.clear()
        start = time.monotonic_ns()
        for i in range(burst_n):
            msgs[i % 2].header.stamp = time_from_ns(time.monotonic_ns())
            pub.publish(msgs[i % 2])
        while len(arrivals) < burst_n and time.monotonic_ns() - start < 10e9:
            time.sleep(0.001)
        elapsed = (arrivals[-1] - start) / 1e9
        executor.shutdown()
        thread.join()
    p50, p99 = percentiles(lat)
    return Result(p50, p99, burst_n * size / 1e6 / elapsed)


def in_fresh_process(mode: str, size: int, latency_n: int, burst_n: int) -> Result:
    out = subprocess.run(
        [
            sys.executable,
            __file__,
            "--role",
            "send",
            "--mode",
            mode,
            "--size",
            str(size),
            "--latency-n",
            str(latency_n),
            "--burst-n",
            str(burst_n),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    ).stdout
    return Result(**json.loads(out.strip().splitlines()[-1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer messages (a rough table in about a minute)")
    parser.add_argument(
        "--sizes",
        nargs="+",
        default=[k.replace(" ", "") for k in SIZES],
        help="payload sizes to measure: " + " ".join(k.replace(" ", "") for k in SIZES),
    )
    parser.add_argument(
        "--modes",
        nargs="+",
        default=list(MODES),
        choices=MODES,
        help="between processes: physpose (Zenoh), shm (loans), raw (zenoh), dora",
    )
    parser.add_argument("--rounds", type=int, default=1, help="alternating rounds of every mode (medians are kept)")
    parser.add_argument(
        "--role",
        default="table",
        choices=["table", "send", "receive", "dora-source", "dora-sink"],
        help=argparse.SUPPRESS,
    )
    parser.add_argument("--size", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--mode", default="physpose", help=argparse.SUPPRESS)
    parser.add_argument("--endpoint", help=argparse.SUPPRESS)
    parser.add_argument("--latency-n", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--burst-n", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--timeout", type=float, default=90.0, help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "receive":
        receive(args)
        return
    if args.role == "send":
        result = between_processes(args.mode, args.size, args.latency_n, args.burst_n)
        print(json.dumps(result.__dict__), flush=True)
        return
    if args.role == "dora-source":
        dora_source(args)
        return
    if args.role == "dora-sink":
        dora_sink(args)
        return
    sizes = {k: v for k, v in SIZES.items() if k.replace(" ", "") in args.sizes}
    scale = 0.25 if args.quick else 1.0
    rows = []
    for label, size in sizes.items():
        latency_n = max(40, int((400 if size <= 1024 else 200) * scale))
        burst_n = max(20, int((2000 if size <= 1024 else 100 if size <= 1 << 20 else 40) * scale))
        local = in_process(size, latency_n, burst_n)
        runs: dict[str, list[Result]] = {m: [] for m in args.modes}
        for _ in range(args.rounds):
            for mode in args.modes:  # alternating, each in fresh processes
                r = (
                    dora_run(size, latency_n, burst_n)
                    if mode == "dora"
                    else in_fresh_process(mode, size, latency_n, burst_n)
                )
                if r is not None:
                    runs[mode].append(r)
        med = {
            m: Result(*(float(np.median([getattr(r, f) for r in rs])) for f in ("p50_ms", "p99_ms", "mb_s")))
            for m, rs in runs.items()
            if rs
        }
        rows.append((label, local, med))
        print(f"  measured {label}", file=sys.stderr, flush=True)
    names = {"physpose": "physpose (Zenoh)", "shm": "physpose (loans, shm)", "raw": "raw zenoh", "dora": "dora-rs 1.1"}
    print(
        f"\nbus benchmark ({os.cpu_count()} cores; latency = publish → subscriber callback, ms, median of "
        f"{args.rounds} round(s); throughput = burst MB/s)\n"
    )
    head = ["size", "in-process p50 / p99"] + [f"{names[m]} p50 / p99" for m in args.modes]
    ratios = [m for m in ("shm", "physpose") if m in args.modes]
    for base in ("dora", "raw"):
        if base in args.modes:
            head += [f"{names[m]} / {names[base]} p50" for m in ratios]
    head += ["MB/s in-process"] + [f"MB/s {names[m]}" for m in args.modes]
    print("| " + " | ".join(head) + " |")
    print("|---" * len(head) + "|")
    for label, local, med in rows:
        cells = [label, f"{local.p50_ms:.3f} / {local.p99_ms:.3f}"]
        cells += [f"{med[m].p50_ms:.3f} / {med[m].p99_ms:.3f}" if m in med else "-" for m in args.modes]
        for base in ("dora", "raw"):
            if base in args.modes:
                cells += [
                    f"{med[m].p50_ms / med[base].p50_ms:.2f}" if m in med and base in med else "-" for m in ratios
                ]
        cells += [f"{local.mb_s:,.0f}"] + [f"{med[m].mb_s:,.0f}" if m in med else "-" for m in args.modes]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
