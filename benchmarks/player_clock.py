"""The bag player's /clock rate: published messages per second of wall time, against the nominal rate.

Plays a bag of one message per second (String) for `--seconds`, with `clock:=HZ`, in this process,
and counts /clock messages received over that time and the player's skipped ticks (late by more
than a period). A quiet machine should give the nominal rate within 1 %; the player's tests check
the schedule itself deterministically (tests/bag/test_player_clock.py).

    python benchmarks/player_clock.py [--hz 30] [--seconds 10]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

from physpose.nodes.bag_nodes import Player

from physpose.bag import BagWriter
from physpose.interfaces import msg_class, ns_from_time, serialize
from physpose.node import Context, Node, NodeOptions, Spinner
from physpose.qos import QoS


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--hz", type=float, default=30.0, help="clock rate")
    p.add_argument("--seconds", type=float, default=10.0, help="bag length (s)")
    a = p.parse_args()
    string = msg_class("std_msgs/msg/String")
    with tempfile.TemporaryDirectory() as tmp, Context() as ctx:
        bag = Path(tmp) / "ticks.mcap"
        with BagWriter(bag) as w:
            w.add_channel("/tick", "std_msgs/msg/String")
            for i in range(int(a.seconds) + 1):
                w.write("/tick", 1_000_000_000 * (i + 1), serialize(string(data=str(i))))
        listener = Node("listener", NodeOptions(context=ctx))
        got: list[tuple[float, int]] = []

        def on_clock(m: Any) -> None:
            got.append((time.monotonic(), ns_from_time(m.clock)))

        listener.create_subscription("rosgraph_msgs/msg/Clock", "/clock", on_clock, QoS(depth=100000))
        spinner = Spinner(listener)
        player = Player(NodeOptions(context=ctx, parameter_overrides={"bag": [str(bag)], "clock": a.hz}))
        player.wait(a.seconds + 30)
        time.sleep(0.2)
        spinner.stop()
        skipped = getattr(player, "clock_skipped", "n/a")
        player.destroy_node()
        listener.destroy_node()
    wall = got[-1][0] - got[0][0]
    rate = (len(got) - 1) / wall
    print("| nominal | /clock messages | wall (s) | rate (Hz) | error | skipped ticks |")
    print("|---|---|---|---|---|---|")
    print(f"| {a.hz:g} Hz | {len(got)} | {wall:.3f} | {rate:.3f} | {(rate / a.hz - 1) * 100:+.2f} % | {skipped} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
