"""`make demo`'s graph: launch/physpose.launch.yaml on the demo bag prints the summary screen with a rate
for every output (each has published), and its summary JSON has them (the benchmark reads it); with
rerun:=true its Rerun view holds the cameras, keypoints, simulated bodies, forecasts and paths on one timeline."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

from physpose.nodes.summary import read_medians

from physpose.testing import wait_for

ROOT = Path(__file__).resolve().parents[2]
OUTPUTS = (
    "ego_pose",
    "body_pose",
    "/pose_forecast",
    "/trajectories",
    "/decision",
    "/perception/object_recognition/objects",
    "/people",
    "/humans/bodies/tracked",
)


def _every_output_published(summary: Path) -> bool:
    """Every output has published, ego_pose has met the ground truth, and every simulated output has run a
    second of stream (its teleports per minute are counted from then on)."""
    medians = read_medians(summary)
    published = all("rate Hz" in medians.get(name, {}) for name in OUTPUTS) and "MPJPE mm" in medians["ego_pose"]
    simulated = [cols for cols in medians.values() if "residual BW" in cols]
    return published and all("teleports/min" in cols for cols in simulated)


class _RerunReceipts:
    """The rerun_view node's /diagnostics, watched from a session of the test's own on the launch's bus: which
    topics it has received a message on (its per-subscription rates), so that the test stops the run only once
    the view has had everything it is asked to show (the ego forecasts come last: a rollout per 0.3 s of
    stream, the first after several seconds)."""

    def __init__(self, endpoint: str) -> None:  # after the launch is up: a client of its rendezvous
        from physpose.bus import ZenohSettings
        from physpose.node import Context, Node, NodeOptions, Spinner
        from physpose.qos import QoS

        self.received: set[str] = set()
        self.context = Context(ZenohSettings(endpoint=endpoint))
        node = Node("mission_test_observer", NodeOptions(context=self.context))
        node.create_subscription("diagnostic_msgs/msg/DiagnosticArray", "/diagnostics", self._on, QoS(depth=100))
        self.spinner = Spinner(node)

    def _on(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.endswith("rerun_view"):
                for kv in status.values:
                    topic, _, kind = kv.key.rpartition(" ")
                    if kind == "received/s" and kv.value not in ("n/a", "0.0"):
                        self.received.add(topic)

    def close(self) -> None:
        self.spinner.stop()
        self.context.close()


def test_the_whole_mission_prints_every_output_rate(start_launch: Any, tmp_path: Path, zenoh_endpoint: str) -> None:
    """Runs until every output has published and the Rerun view has received the ego forecasts (on a loaded
    machine that takes longer than on an idle one: the wait is on those conditions, not on a fixed duration),
    then one more screen, then Ctrl-C."""
    summary, rrd = tmp_path / "summary.json", tmp_path / "mission.rrd"
    run = start_launch(
        str(ROOT / "launch" / "physpose.launch.yaml"),
        "--duration",
        "600",  # a bound on a run that never gets there, far beyond the wait below
        f"summary_json:={summary}",
        "rerun:=true",
        f"rerun_sink:={rrd}",
        "ego_forecast_period_s:=0.3",  # ego forecasts within 6 s
        "rate:=0.5",  # the 20 s bag over 40 s: a loaded machine's slow start leaves every output time to publish
    )
    run.wait_for("nodes up after", timeout=240)  # the launch hosts the rendezvous; the observer joins it
    receipts = _RerunReceipts(zenoh_endpoint)
    try:
        published = wait_for(
            lambda: (
                (_every_output_published(summary) and "/ego_pose_forecast" in receipts.received)
                or run.proc.poll() is not None
            ),
            240.0,
            interval=0.5,
        )
    finally:
        receipts.close()
    missing = [name for name in OUTPUTS if "rate Hz" not in read_medians(summary).get(name, {})]
    assert published and run.proc.poll() is None, (
        missing,
        receipts.received,
        read_medians(summary),
        run.output[-4000:],
    )
    run.wait_for("== physpose: ", timeout=60, after=len(run.lines))  # one more screen, as a user sees it
    run.send(signal.SIGINT)
    assert run.wait(timeout=120) == 0, run.output[-4000:]
    output = run.output
    assert "Traceback" not in output, output[-4000:]
    screens = output.split("== physpose: ")[1:]
    assert screens, output[-4000:]
    last = screens[-1]
    assert "nodes" in last.split("\n", 1)[0] and "cpu:" in last
    medians = read_medians(summary)
    for name in OUTPUTS:
        # the summary keeps an output's figures from its first message on: present means it published; its
        # median rate may be 0 on a loaded machine (a 1 Hz output in half-second windows), which is a rate too
        assert "rate Hz" in medians.get(name, {}), (name, medians)
        assert name in output
    assert medians["ego_pose"]["latency p50 ms"] > 0 and "MPJPE mm" in medians["ego_pose"]
    simulated = [name for name, cols in medians.items() if "residual BW" in cols]
    assert simulated, medians
    for name in simulated:  # every simulated output shows its teleports per minute and the residual's p95
        assert medians[name]["teleports/min"] >= 0 and medians[name]["residual p95 BW"] >= 0
    assert "teleports/min" in last
    assert any(k.startswith("process ") for k in medians)
    assert medians["node /body_pose"]["callback cpu %"] > 0 and "busiest nodes" in last
    from physpose.viewer.rerun_log import recording_summary

    held = recording_summary(rrd)
    kinds = {
        "/cam0/image",
        "/ego/image",
        "/cam0/image/keypoints",
        "/world/body_poses/",
        "/world/pose_forecasts/",
        "/world/trajectories/lines",
        "/odom/ego_pose/joints",
        "/odom/ego_pose_forecast/lines",
        "/world/human_pose/joints",
    }
    for kind in kinds:
        rows = [v["rows"] for e, v in held.items() if e == kind or (kind.endswith("/") and e.startswith(kind))]
        assert rows and min(rows) > 0, (kind, sorted(held))
    assert all(v["timelines"] >= {"stamp"} for v in held.values())
    assert held["/cam0/image"]["archetypes"] == {"EncodedImage"}  # the JPEG, not also the decoded /cam0/image
