"""Lockstep replay speed: bag messages per second through a simple graph, as fast as it can go.

Two graphs: an image relay (320x240 rgb8 in, downsampled grey out, recorded) and a bare string echo
(the per-message cost of lockstep itself: /clock, two settles, recording).

    python benchmarks/lockstep.py [--messages 600]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from physpose.nodes.demo import Relay

from physpose.bag import BagWriter
from physpose.interfaces import image_from_array, msg_class, serialize
from physpose.node import Node, NodeOptions
from physpose.replay import Lockstep


class Echo(Node):
    def __init__(self, options: NodeOptions) -> None:
        super().__init__("echo", options)
        self._pub = self.create_publisher("std_msgs/msg/String", "/echo")
        self.create_subscription("std_msgs/msg/String", "/text", self._pub.publish)


def write_bag(path: Path, count: int, kind: str) -> None:
    rng = np.random.default_rng(0)
    with BagWriter(path) as writer:
        topic = "/image" if kind == "image" else "/text"
        writer.add_channel(topic, "sensor_msgs/msg/Image" if kind == "image" else "std_msgs/msg/String")
        frame = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
        text: Any = msg_class("std_msgs/msg/String")(data="hello")
        for i in range(count):
            stamp = 1_000_000_000 + i * 33_333_333
            msg = image_from_array(frame, "rgb8", stamp) if kind == "image" else text
            writer.write(topic, stamp, serialize(msg))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--messages", type=int, default=600, help="bag messages per graph")
    args = parser.parse_args()
    print("| graph | messages | wall s | messages/s | x real time (30 Hz) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("image", "text"):
            bag = Path(tmp) / f"{kind}.mcap"
            write_bag(bag, args.messages, kind)
            with Lockstep(bag, output=Path(tmp) / f"{kind}_out.mcap") as lockstep:
                node = Relay(lockstep.options()) if kind == "image" else Echo(lockstep.options())
                lockstep.add_node(node)
                result = lockstep.run()
            label = "image relay 320x240" if kind == "image" else "string echo"
            rate = result.messages_per_s
            print(f"| {label} | {result.messages_in} | {result.wall_s:.2f} | {rate:,.0f} | {rate / 30:,.0f} |")


if __name__ == "__main__":
    main()
