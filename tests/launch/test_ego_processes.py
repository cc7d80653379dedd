"""launch/ego_processes.launch.yaml: camera → flow → ego_pose as separate processes on one host, the decoded
images and the flow in shared memory (loaned), ego_pose at the bag's rate; the /diagnostics of each node say
which way the messages went."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from physpose.bus import ZenohSettings
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.qos import QoS

ROOT = Path(__file__).resolve().parents[2]


def test_the_ego_graph_between_processes_uses_loans(processes: Any, zenoh_endpoint: str) -> None:
    ctx = Context(ZenohSettings(endpoint=zenoh_endpoint))  # a plain bus (the router): /diagnostics only
    latest: dict[str, dict[str, str]] = {}
    try:
        node = Node("observer", NodeOptions(context=ctx))

        def on_diagnostics(msg: Any) -> None:
            for status in msg.status:
                latest[status.name] = {kv.key: kv.value for kv in status.values}

        node.create_subscription("diagnostic_msgs/msg/DiagnosticArray", "/diagnostics", on_diagnostics, QoS(depth=100))
        spin = SingleThreadedExecutor()
        spin.add_node(node)
        launch = processes.start(
            "launch",
            str(ROOT / "launch" / "ego_processes.launch.yaml"),
            "--duration",
            "8",
            "--zenoh-endpoint",
            zenoh_endpoint,
        )
        while launch.poll() is None:
            spin.spin_once(0.1)
        out = launch.stdout.read() if launch.stdout else ""
        spin.spin_for(0.5)
    finally:
        ctx.close()
    assert launch.returncode == 0, out[-3000:]
    assert "Traceback" not in out and "[ego_pose]" in out, out[-3000:]
    decoder, flow, ego = latest["/image_decoder"], latest["/optical_flow"], latest["/ego_pose"]
    # every frame once the flow process is up (the player may start before it on a loaded machine)
    assert int(decoder["loaned"]) > 30 and int(decoder["loaned"]) >= 0.8 * int(decoder["decoded"])
    # the images went through shared memory; Zenoh only while the routes were first worked out
    assert int(decoder["/ego/image via shared memory"]) > 30
    assert int(decoder["/ego/image via zenoh"]) <= max(5, int(decoder["decoded"]) // 10)
    assert int(flow["/ego/image from shared memory"]) > 30
    assert int(ego["/ego/optical_flow from shared memory"]) > 30
    assert float(ego["/ego_pose published/s"]) > 5
