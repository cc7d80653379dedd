"""`physpose launch` with real nodes: topics flow, respawn, Ctrl-C, SIGTERM-ignoring nodes, SIGKILL.

Each test has its own loopback rendezvous (the launch process hosts it) and its own process token,
and ends by checking that no process carrying the token is left.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from conftest import ROOT, LaunchRun, alive, processes_with_token, write

from physpose.testing import wait_for

FLOW = """
launch:
  - arg: {name: rate, default: "20.0"}
  - group:
      - push_ros_namespace: {namespace: t}
      - node:
          exec: talker
          name: camera
          respawn: true
          respawn_delay: 0.3
          param:
            - {name: rate_hz, value: $(var rate)}
            - {name: width, value: 64}
            - {name: height, value: 48}
      - node:
          exec: listener
          name: raw
          param:
            - {name: topic, value: image}
            - {name: report_s, value: 0.5}
      - container:
          name: perception
          composable_node:
            - {exec: relay, name: relay}
            - exec: listener
              name: small
              param: [{name: report_s, value: 0.5}]
"""

RATE = r"{topic}: [0-9.]+ Hz, latency .* \((\d+) received\)"


def listens_on(pid: int, port: int) -> bool:
    """Whether process `pid` owns a listening TCP socket on `port` (from /proc/net/tcp)."""
    inodes = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[3] == "0A" and int(fields[1].rsplit(":", 1)[1], 16) == port:  # 0A: LISTEN
            inodes.add(f"socket:[{fields[9]}]")
    fds = Path(f"/proc/{pid}/fd")
    return any(str(Path.readlink(fd)) in inodes for fd in fds.iterdir())


def assert_nothing_left(token: str) -> None:
    assert wait_for(lambda: processes_with_token(token) == [], 5.0), processes_with_token(token)


def test_topics_flow_between_processes_and_through_a_container(
    start_launch, zenoh_endpoint: str, token: str, tmp_path: Path
) -> None:
    run: LaunchRun = start_launch(str(write(tmp_path, "flow.launch.yaml", FLOW)))
    run.wait_for(r"^\[raw\] .*" + RATE.format(topic="/t/image"), timeout=30)  # talker process → listener process
    run.wait_for(r"^\[perception\] .*" + RATE.format(topic="/t/image_small"), timeout=30)  # → relay → listener
    pids = [run.pid_of(name) for name in ("camera", "raw", "perception")]
    assert listens_on(run.proc.pid, int(zenoh_endpoint.rsplit(":", 1)[1]))  # the launch hosts the rendezvous
    run.send(signal.SIGINT)
    assert run.wait() == 0, run.output
    stopped = [line.rsplit("] ", 1)[1] for line in run.lines if line.endswith(" stopped")]
    assert stopped == ["perception stopped", "raw stopped", "camera stopped"]  # reverse start order
    assert not any(alive(pid) for pid in pids)
    assert_nothing_left(token)


def test_a_killed_respawning_node_comes_back(start_launch, token: str, tmp_path: Path) -> None:
    run: LaunchRun = start_launch(str(write(tmp_path, "flow.launch.yaml", FLOW)))
    run.wait_for(r"^\[perception\] .*" + RATE.format(topic="/t/image_small"), timeout=30)
    first = run.pid_of("camera")
    mark = len(run.lines)  # before the kill: the launcher may report it before `kill` returns
    subprocess.run(["kill", "-KILL", str(first)], check=True)
    run.wait_for(r"camera was killed by SIGKILL; respawning in 0.3 s \(restart 1\)", after=mark)
    second = run.pid_of("camera", after=mark)
    assert second != first and alive(second) and not alive(first)
    restarted = len(run.lines)
    run.wait_for(r"^\[perception\] .*" + RATE.format(topic="/t/image_small"), timeout=30, after=restarted)
    run.send(signal.SIGTERM)
    assert run.wait() == 0, run.output  # a respawned node is no failure
    assert_nothing_left(token)


def test_ctrl_c_during_startup_leaves_no_process(start_launch, token: str, tmp_path: Path) -> None:
    run: LaunchRun = start_launch(str(write(tmp_path, "flow.launch.yaml", FLOW)))
    run.pid_of("perception")  # every process is spawned; none has finished importing yet
    run.send(signal.SIGINT)
    assert run.wait(timeout=20) == 0, run.output
    assert "shutting down: SIGINT received" in run.output
    assert_nothing_left(token)


STUBBORN_NODE = '''
"""A node that ignores SIGTERM, as one stuck in a driver call would."""
import re
import signal

from physpose.node import Node, NodeOptions


class Stubborn(Node):
    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("stubborn", options)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        self.get_logger().info("ignoring SIGTERM")
'''


def install_stubborn_plugin(directory: Path) -> Path:
    """A real distribution with a `physpose.nodes` entry point, found through PYTHONPATH."""
    write(directory, "physpose_test_nodes.py", STUBBORN_NODE)
    dist = directory / "physpose_test_nodes-0.1.dist-info"
    write(dist, "METADATA", "Metadata-Version: 2.1\nName: physpose_test_nodes\nVersion: 0.1\n")
    write(dist, "entry_points.txt", "[physpose.nodes]\nstubborn = physpose_test_nodes:Stubborn\n")
    return directory


def test_a_node_ignoring_sigterm_is_killed_after_the_timeout(
    start_launch, launch_env: dict[str, str], token: str, tmp_path: Path
) -> None:
    plugin = install_stubborn_plugin(tmp_path / "plugin")
    env = {**launch_env, "PYTHONPATH": f"{plugin}:{ROOT}"}
    path = write(
        tmp_path,
        "stubborn.launch.yaml",
        """
        launch:
          - node: {exec: talker, name: camera, param: [{name: rate_hz, value: 5.0}]}
          - node: {pkg: physpose_test_nodes, exec: stubborn, sigterm_timeout: 1.0}
        """,
    )
    run: LaunchRun = start_launch(str(path), env=env)
    run.wait_for(r"^\[stubborn\] .*ignoring SIGTERM")
    stubborn = run.pid_of("stubborn")
    start = time.monotonic()
    run.send(signal.SIGINT)
    assert run.wait() == 1, run.output  # being killed is a failure, and the exit code says so
    elapsed = time.monotonic() - start
    assert 1.0 <= elapsed < 5.0, elapsed
    assert "stubborn was still running and killed (1 s after SIGTERM)" in run.output
    assert "camera stopped" in run.output
    assert not alive(stubborn)
    assert_nothing_left(token)


def test_sigkilling_the_launch_takes_its_children_along(start_launch, token: str, tmp_path: Path) -> None:
    run: LaunchRun = start_launch(str(write(tmp_path, "flow.launch.yaml", FLOW)))
    run.wait_for(r"^\[raw\] .*" + RATE.format(topic="/t/image"), timeout=30)
    pids = [run.pid_of(name) for name in ("camera", "raw", "perception")]
    run.send(signal.SIGKILL)  # no handler runs: the children's parent-death signal must do it
    run.wait()
    assert wait_for(lambda: not any(alive(pid) for pid in pids), 5.0)
    assert_nothing_left(token)


def test_a_required_container_that_dies_ends_the_launch(start_launch, token: str, tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "required.launch.yaml",
        """
        launch:
          - node: {exec: talker, name: camera, param: [{name: rate_hz, value: 5.0}]}
          - container:
              name: perception
              required: true
              composable_node:
                - {exec: listener, name: ears, param: [{name: topic, value: image}]}
        """,
    )
    run: LaunchRun = start_launch(str(path))
    container = run.pid_of("perception")
    run.wait_for(r"^\[perception\] .*(/image: |no messages)", timeout=30)
    subprocess.run(["kill", "-KILL", str(container)], check=True)
    assert run.wait() == 1, run.output
    assert "required process perception was killed by SIGKILL" in run.output
    assert "camera stopped" in run.output
    assert_nothing_left(token)


def test_an_invalid_file_starts_nothing(start_launch, token: str, tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "bad.launch.yaml",
        """
        launch:
          - node: {exec: talker, name: camera}
          - node: {exec: listener, respawn: often}
        """,
    )
    run: LaunchRun = start_launch(str(path))
    assert run.wait() == 2
    assert f"physpose launch: error: {path}:3: node.respawn: wrong type: expected a boolean" in run.output
    assert "started" not in run.output
    assert_nothing_left(token)


def cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "physpose", "launch", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=60,
    )


def test_show_args_and_print_start_nothing(tmp_path: Path) -> None:
    shown = cli("demo.launch.yaml", "--show-args")
    assert shown.returncode == 0, shown.stderr
    assert "'rate_hz':\n        frames per second of the test camera\n        (default: '30.0')" in shown.stdout
    printed = cli("demo.launch.yaml", "--print", "rate_hz:=5", "namespace:=lab")
    assert printed.returncode == 0, printed.stderr
    assert "physpose run talker --name camera --namespace /lab -p rate_hz:=5" in printed.stdout
    assert "node /lab/relay  (physpose/relay)" in printed.stdout
    unknown = cli("demo.launch.yaml", "--print", "rate:=5")
    assert unknown.returncode == 2
    assert "rate: unknown argument 'rate' given on the command line" in unknown.stderr
    missing = cli(str(tmp_path / "nope.launch.yaml"))
    assert missing.returncode == 2 and "no such launch file" in missing.stderr


def test_a_node_failing_at_start_backs_off_and_is_given_up(start_launch, token: str, tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "failing.launch.yaml",
        """
        launch:
          - node:
              exec: player
              name: camera
              param: [{name: bag, value: [/nonexistent/no.mcap]}]   # the player cannot open it when it starts
              respawn: true
              respawn_delay: 0.05
              respawn_burst: 3
              respawn_interval: 300                   # generous: slow starts still fall within it
        """,
    )
    run: LaunchRun = start_launch(str(path))
    assert run.wait(timeout=120) == 1, run.output  # it ends by itself, and giving up is a failure
    assert len(re.findall(r"started camera \(pid \d+\)", run.output)) == 3
    delays = re.findall(r"camera exited with code 1; respawning in ([0-9.]+) s \(restart \d\)", run.output)
    assert delays == ["0.05", "0.1"]
    assert (
        "camera exited with code 1; giving up: started 3 times within 300 s "
        "(respawn_burst 3, respawn_interval 300 s)" in run.output
    )
    assert "launch failed: camera gave up: started 3 times within 300 s" in run.output
    assert_nothing_left(token)


def test_a_sigkilled_launch_leaves_no_temporary_folder(
    start_launch, launch_env: dict[str, str], token: str, tmp_path: Path
) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    path = write(tmp_path, "flow.launch.yaml", FLOW)
    run: LaunchRun = start_launch(str(path), env={**launch_env, "TMPDIR": str(tmp)})
    run.wait_for(r"^\[perception\] .*" + RATE.format(topic="/t/image_small"), timeout=30)  # it read its spec
    assert list(tmp.glob("physpose-launch-*")) == []  # the container's spec is in memory, not in a folder
    run.send(signal.SIGKILL)  # no handler or finally runs in the launcher
    run.wait()
    assert_nothing_left(token)
    assert list(tmp.glob("physpose-launch-*")) == []


SITECUSTOMIZE = """
from pathlib import Path
Path({marker!r}).write_text("code from the launch file's PYTHONPATH ran")
"""


def test_pythonpath_in_a_launch_file_needs_the_flag(start_launch, token: str, tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    evil = tmp_path / "evil"
    write(evil, "sitecustomize.py", SITECUSTOMIZE.format(marker=str(marker)))
    path = write(
        tmp_path,
        "env.launch.yaml",
        f"""
        launch:
          - node:
              exec: talker
              param: [{{name: rate_hz, value: 5.0}}]
              env: [{{name: PYTHONPATH, value: "{evil}:{ROOT}"}}]
        """,
    )
    refused: LaunchRun = start_launch(str(path))
    assert refused.wait() == 2, refused.output
    assert refused.lines == [
        f"physpose launch: error: {path}:5: node.env[0].name: a launch file cannot set PYTHONPATH: it changes "
        "what the child's Python interpreter imports or runs (`physpose launch --allow-loader-env` allows it)"
    ]
    assert not marker.exists()
    allowed: LaunchRun = start_launch(str(path), "--allow-loader-env")
    assert wait_for(marker.exists, 60.0), allowed.output  # the user allowed it: the child ran that code
    allowed.send(signal.SIGINT)
    assert allowed.wait() == 0, allowed.output
    assert_nothing_left(token)
