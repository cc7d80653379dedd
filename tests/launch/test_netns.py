"""Across machines: launch/distributed.launch.yaml's three parts in three network namespaces of their own
(ip netns + veth, root only), sensing / forecasting / planning, joined by a Zenoh router in a fourth.
The forecasting namespace's link is cut for 3 s mid-run: nothing crashes, the planner stops on the
stale forecast, the forecasts come back once the link does, and each side's bag loses only what was sent
while the link was down. The figures go to the test's output (pytest -s) and to netns.json."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from physpose.bag import BagReader
from physpose.interfaces import deserialize, ns_from_time
from physpose.testing import OutputLines
from physpose.trajectories.bags import main as bags_main
from physpose.trajectories.eth_ucy import fold_dir

ROOT = Path(__file__).resolve().parents[2]
CUT_S = 3.0


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def _netns_available() -> bool:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return False
    name = f"ppchk{os.getpid() % 100000}"
    try:
        _ip("netns", "add", name)
    except subprocess.CalledProcessError:
        return False
    _ip("netns", "del", name)
    return True


pytestmark = pytest.mark.skipif(not _netns_available(), reason="needs root and ip netns")


class _Child:
    """A process in a namespace, its output collected on a thread."""

    def __init__(self, ns: str, args: list[str], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(
            ["ip", "netns", "exec", ns, sys.executable, "-m", "physpose", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            start_new_session=True,
        )
        assert self.proc.stdout is not None
        self.output = OutputLines(self.proc.stdout)

    def wait_for(self, pattern: str, timeout: float = 60.0) -> re.Match[str]:
        """The next line matching `pattern` (each call moves past the line it returns)."""
        return self.output.next(pattern, timeout)

    def text(self) -> str:
        return self.output.join(5.0)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 30.0) -> int:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            return self.proc.wait()


def _log_times(path: Path, topic: str) -> tuple[np.ndarray, list[int]]:
    """Arrival (wall, s) and header stamps (ns) of a topic's messages in a bag."""
    arrivals, stamps = [], []
    with BagReader(path) as reader:
        for m in reader.messages(topics=[topic]):
            arrivals.append(m.log_time_ns / 1e9)
            stamps.append(ns_from_time(deserialize(bytes(m.data), m.type_name).header.stamp))
    return np.array(arrivals), stamps


def test_three_namespaces_survive_a_cut_link(tmp_path: Path) -> None:
    bag = tmp_path / "zara01.mcap"
    assert (
        bags_main([str(fold_dir("zara1") / "test" / "crowds_zara01.txt"), str(bag), "--detections", "--seconds", "60"])
        == 0
    )
    p = f"pp{os.getpid() % 10000}"
    names = {x: f"{p}{x}" for x in "rabc"}
    children: list[_Child] = []
    try:
        for ns in names.values():
            _ip("netns", "add", ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        for i, x in enumerate("abc", start=1):  # router side {p}r{x} 10.77.i.1, part side {p}{x} 10.77.i.2
            _ip("link", "add", f"{p}r{x}", "type", "veth", "peer", "name", f"{p}{x}")
            _ip("link", "set", f"{p}r{x}", "netns", names["r"])
            _ip("link", "set", f"{p}{x}", "netns", names[x])
            _ip("-n", names["r"], "addr", "add", f"10.77.{i}.1/24", "dev", f"{p}r{x}")
            _ip("-n", names[x], "addr", "add", f"10.77.{i}.2/24", "dev", f"{p}{x}")
            _ip("-n", names["r"], "link", "set", f"{p}r{x}", "up")
            _ip("-n", names[x], "link", "set", f"{p}{x}", "up")
        config = tmp_path / "router.json5"
        config.write_text(
            json.dumps(
                {
                    "mode": "router",
                    "listen": {"endpoints": ["tcp/0.0.0.0:7447"]},
                    "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
                    "timestamping": {"enabled": True},
                }
            )
        )
        env = {k: v for k, v in os.environ.items() if not k.startswith("PHYSPOSE_ZENOH")}
        router = _Child(names["r"], ["router", "--zenoh-config", str(config)], env)
        children.append(router)
        router.wait_for("physpose router running", timeout=30)
        envs = {x: env | {"PHYSPOSE_ZENOH_ENDPOINT": f"tcp/10.77.{i}.1:7447"} for i, x in enumerate("abc", start=1)}
        bags = {x: tmp_path / f"side_{x}.mcap" for x in "abc"}
        record = {"a": ["/agents"], "b": ["/agents", "/trajectories"], "c": ["/trajectories", "/decision"]}
        recorders = {}
        for x in "abc":
            recorders[x] = _Child(
                names[x], ["bag", "record", *record[x], "-o", str(bags[x]), "--progress", "0.5"], envs[x]
            )
            children.append(recorders[x])
            recorders[x].wait_for("recording", timeout=30)
        launch = str(ROOT / "launch" / "distributed.launch.yaml")
        parts = {
            "c": ["sensing:=false", "forecasting:=false"],
            "b": ["sensing:=false", "planning:=false"],
            "a": ["forecasting:=false", "planning:=false"],
        }
        launches = {}
        for x in "cba":  # the sensing part last: its player starts the clock
            launches[x] = _Child(names[x], ["launch", launch, f"bag:={bag}", *parts[x], "--duration", "40"], envs[x])
            children.append(launches[x])
        # forecasts reach the planning side: cut the forecasting side's link for 3 s
        count = int(recorders["c"].wait_for(r"recorded ([3-9]\d|\d{3,}) messages", timeout=120).group(1))
        while int(recorders["c"].wait_for(r"recorded (\d+) messages", timeout=60).group(1)) < count + 20:
            pass  # until the forecasts flow steadily (20 more recorded), then the cut
        t_down = time.time()
        _ip("-n", names["r"], "link", "set", f"{p}rb", "down")
        time.sleep(CUT_S)  # the outage itself, not a wait for a condition
        _ip("-n", names["r"], "link", "set", f"{p}rb", "up")
        t_up = time.time()
        # forecasts reach the planning side again: 90 more messages recorded there, 4 s after the link is up
        at_up = None
        while True:
            count = int(recorders["c"].wait_for(r"recorded (\d+) messages", timeout=60).group(1))
            at_up = count if at_up is None else at_up
            if count >= at_up + 90 and time.time() > t_up + 4:
                break
        for x in "abc":
            launches[x].stop()
            assert recorders[x].stop() == 0, recorders[x].text()[-3000:]
        outputs = {x: launches[x].text() for x in "abc"}
        for x, text in outputs.items():
            assert "Traceback" not in text, (x, text[-3000:])

        # the planning side: the gap in the forecasts, how soon they came back, the stop on the stale one
        arrivals, _ = _log_times(bags["c"], "/trajectories")
        during = arrivals[(arrivals > t_down + 0.5) & (arrivals < t_up)]
        after = arrivals[arrivals >= t_up]
        assert len(after) > 0
        resume_s = float(after[0] - t_up)
        gap = float(np.diff(arrivals).max())
        decisions = []
        with BagReader(bags["c"]) as reader:
            for m in reader.messages(topics=["/decision"]):
                msg = deserialize(bytes(m.data), m.type_name)
                decisions.append((m.log_time_ns / 1e9, int(msg.decision), msg.reason))

        def stale(reason: str) -> bool:
            return "no fresh forecast" in reason or " old" in reason

        stale_stops = [d for d in decisions if t_down < d[0] < t_up + 1.5 and d[1] == 2 and stale(d[2])]
        assert stale_stops, decisions[-40:]
        first_stale = min(d[0] for d in stale_stops) - t_down
        fresh_after = [d for d in decisions if d[0] > t_up and not stale(d[2])]
        assert fresh_after, "the planner never decided on a fresh forecast after the cut"

        # the sensing side kept everything; the forecasting side lost only messages sent during the cut
        sent, sent_stamps = _log_times(bags["a"], "/agents")
        got, got_stamps = _log_times(bags["b"], "/agents")
        received = set(got_stamps)
        lost = [t for t, s in zip(sent, sent_stamps, strict=True) if s not in received and t > sent[0] + 1.0]
        outside = [t for t in lost if not (t_down - 0.5 <= t <= t_up + 1.0)]
        # forecasts: made on the forecasting side (its bag), received on the planning side
        made, made_stamps = _log_times(bags["b"], "/trajectories")
        came, came_stamps = _log_times(bags["c"], "/trajectories")
        arrival_of = dict(zip(came_stamps, came, strict=True))
        window = (made > max(came[0], made[0]) + 1.0) & (made < min(came[-1], made[-1]) - 1.0)
        f_lost = [t for t, s in zip(made[window], np.array(made_stamps)[window], strict=True) if s not in arrival_of]
        late = [
            arrival_of[s] - t for t, s in zip(made, made_stamps, strict=True) if s in arrival_of and t_down <= t < t_up
        ]
        outside += [t for t in f_lost if not (t_down - 0.5 <= t <= t_up + 1.0)]
        figures = {
            "forecasts_made_during_cut": int(((made >= t_down) & (made < t_up)).sum()),
            "forecasts_lost": len(f_lost),
            "forecasts_made_during_cut_delivered_late": len(late),
            "their_delay_max_s": round(max(late), 2) if late else None,
            "cut_s": round(t_up - t_down, 2),
            "forecasts_on_planning_side_during_cut": len(during),
            "largest_gap_between_forecasts_s": round(gap, 2),
            "resume_after_link_up_s": round(resume_s, 2),
            "stale_stops": len(stale_stops),
            "first_stale_stop_after_cut_s": round(first_stale, 2),
            "first_fresh_decision_after_link_up_s": round(fresh_after[0][0] - t_up, 2),
            "agents_sent": len(sent),
            "agents_received_across": len(got),
            "agents_lost": len(lost),
            "lost_outside_the_cut": len(outside),
        }
        (tmp_path / "netns.json").write_text(json.dumps(figures, indent=1))
        print("netns figures:", json.dumps(figures))
        assert not outside, figures
        assert resume_s < 5.0, figures  # the target is 1 s; the figure is reported, the bound is loose
    finally:
        for child in reversed(children):
            child.stop(signal.SIGKILL, timeout=10)
        for ns in names.values():
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
