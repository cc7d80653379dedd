"""The summary node (`make demo`'s screen): its JSON holds the medians so far after every summary, whole at
every moment, so a run can be waited on until every output has published; a json_out in a missing folder is
refused at start."""

from __future__ import annotations

from pathlib import Path

import pytest
from physpose.nodes.summary import Summary, read_medians

from physpose.interfaces.convert import header
from physpose.interfaces.messages import DiagnosticArray, DiagnosticStatus, KeyValue
from physpose.node import Context, ParameterError
from physpose.testing import NodeRig, wait_for


def _monitor(output: str, rate: float) -> DiagnosticArray:
    values = {"output": output, "rate Hz": f"{rate:.1f}", "latency p50 ms": "12.0", "pid": "4242"}
    status = DiagnosticStatus(
        level=0,
        name=f"/{output}_monitor",
        message="ok",
        hardware_id="here",
        values=[KeyValue(key=k, value=v) for k, v in values.items()],
    )
    return DiagnosticArray(header=header(0), status=[status])


def _summary(context: Context, out: Path) -> NodeRig:
    """A summary every 50 ms, its medians to `out`, nothing printed."""
    return NodeRig.of(
        Summary,
        context,
        inputs={"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"},
        outputs={},
        report_s=0.05,
        json_out=str(out),
        print_summary=False,
    )


def test_the_json_holds_the_medians_so_far_after_every_summary(context: Context, tmp_path: Path) -> None:
    out = tmp_path / "summary.json"
    rig = _summary(context, out)
    try:
        rig.send(_monitor("body_pose", 20.0))
        assert wait_for(lambda: "body_pose" in read_medians(out), 30.0, spin=rig.executor), read_medians(out)
        assert "ego_pose" not in read_medians(out)  # not published yet: not in the file
        rig.send(_monitor("ego_pose", 30.0))
        assert wait_for(lambda: "ego_pose" in read_medians(out), 30.0, spin=rig.executor), read_medians(out)
        medians = read_medians(out)
        assert medians["body_pose"]["rate Hz"] == 20.0 and medians["ego_pose"]["rate Hz"] == 30.0
        assert not list(tmp_path.glob(".*.part"))  # the file beside it was renamed over it
    finally:
        rig.node.destroy_node()
    assert read_medians(out)["ego_pose"]["latency p50 ms"] == 12.0  # and once more at the end


def test_people_per_frame_reach_the_json(context: Context, tmp_path: Path) -> None:
    """A node's "... per frame" values (the keypoints node's people, body_pose's bodies) are kept as medians
    under the node, what benchmarks/pipeline.py --video reads."""
    out = tmp_path / "summary.json"
    rig = _summary(context, out)
    counts = {"people per frame": "5.5", "with keypoints per frame": "4.0", "callback cpu %": "40", "frames": "9"}
    status = DiagnosticStatus(
        level=0,
        name="/keypoints",
        message="ok",
        hardware_id="here",
        values=[KeyValue(key=k, value=v) for k, v in ({"pid": "4242", "process cpu %": "50"} | counts).items()],
    )
    try:
        rig.send(_monitor("body_pose", 20.0))
        rig.send(DiagnosticArray(header=header(0), status=[status]))
        assert wait_for(lambda: "node /keypoints" in read_medians(out), 30.0, spin=rig.executor), read_medians(out)
        kp = read_medians(out)["node /keypoints"]
        assert kp == {"people per frame": 5.5, "with keypoints per frame": 4.0, "callback cpu %": 40.0}
    finally:
        rig.node.destroy_node()


def test_a_json_out_in_a_missing_folder_is_refused_at_start(context: Context, tmp_path: Path) -> None:
    missing = tmp_path / "no" / "such" / "summary.json"
    with pytest.raises(ParameterError, match=r"json_out: .*summary\.json: its folder .* does not exist"):
        NodeRig.of(Summary, context, inputs={}, outputs={}, json_out=str(missing))
