"""The supervisor with plain Python children: output, respawn, required, ordered shutdown, no orphans."""

from __future__ import annotations

import io
import logging
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import TOKEN_VAR, alive, processes_with_token

from physpose.launch import ProcessConfig, Respawn, Supervisor
from physpose.testing import wait_for


def py(code: str) -> tuple[str, ...]:
    return (sys.executable, "-c", code)


SLEEPER = py("import time; print('up', flush=True); time.sleep(60)")
# SIGTERM handlers only run once installed: "ready" says so, and the tests wait for it before stopping.
STUBBORN = py(
    "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', flush=True); time.sleep(60)"
)


def polite(name: str) -> tuple[str, ...]:
    return py(
        "import signal, sys, time\n"
        f"def bye(*_): print('stopping {name}', flush=True); sys.exit(0)\n"
        "signal.signal(signal.SIGTERM, bye)\n"
        "print('ready', flush=True)\n"
        "time.sleep(60)\n"
    )


class Sink(io.StringIO):
    """A text sink that can be waited on from the test thread."""

    def wait_for(self, text: str, timeout: float = 30.0, count: int = 1) -> bool:
        return wait_for(lambda: self.getvalue().count(text) >= count, timeout)


def supervisor(processes: list[ProcessConfig], token: str, **kwargs: object) -> tuple[Supervisor, Sink, Sink]:
    out, err = Sink(), Sink()
    env = {**os.environ, TOKEN_VAR: token}
    return Supervisor(processes, env=env, stdout=out, stderr=err, **kwargs), out, err  # type: ignore[arg-type]


def stop_when(sup: Supervisor, sink: Sink, text: str, count: int = 1) -> threading.Thread:
    """Calls sup.stop() from another thread once `text` has been printed `count` times."""

    def watch() -> None:
        sink.wait_for(text, timeout=20.0, count=count)
        sup.stop("test")

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def test_output_is_prefixed_and_a_failure_sets_the_exit_code(token: str) -> None:
    sup, out, err = supervisor(
        [
            ProcessConfig("chatty", py("import sys; print('hello'); print('oops', file=sys.stderr)")),
            ProcessConfig("broken", py("raise SystemExit(3)")),
        ],
        token,
    )
    assert sup.run() == 1
    assert "[chatty] hello\n" in out.getvalue()
    assert "[chatty] oops\n" in err.getvalue()
    assert sup.failures == ["broken exited with code 3"]


def test_clean_exits_give_zero(token: str) -> None:
    sup, _, _ = supervisor([ProcessConfig("a", py("print('a')")), ProcessConfig("b", py("print('b')"))], token)
    assert sup.run() == 0
    assert sup.failures == []


def test_a_process_that_cannot_start_is_a_failure(token: str, tmp_path: Path) -> None:
    sup, _, _ = supervisor([ProcessConfig("ghost", (str(tmp_path / "no-such-program"),))], token)
    assert sup.run() == 1
    assert sup.failures[0].startswith("ghost could not start")


def test_respawn_waits_the_delay_and_stops_after_the_retries(token: str) -> None:
    config = ProcessConfig(
        "flaky",
        py("print('run', flush=True); raise SystemExit(1)"),
        respawn=Respawn(delay=0.3, max_retries=2),
    )
    sup, out, _ = supervisor([config], token)
    start = time.monotonic()
    assert sup.run() == 1
    elapsed = time.monotonic() - start
    assert out.getvalue().count("[flaky] run") == 3  # the first run and two restarts
    assert elapsed >= 0.9  # a delay of 0.3 s, then one of 0.6 s
    assert sup.failures == ["flaky exited with code 1 after 2 restarts (the limit)"]


def test_respawned_process_is_running_again_after_being_killed(token: str) -> None:
    config = ProcessConfig("phoenix", SLEEPER, respawn=Respawn(delay=0.2))
    sup, out, _ = supervisor([config], token)
    first: list[int] = []
    second: list[int] = []

    def kill_then_stop() -> None:
        out.wait_for("[phoenix] up")
        first.append(sup.pids()["phoenix"])
        os.kill(first[0], signal.SIGKILL)
        out.wait_for("[phoenix] up", count=2)
        second.append(sup.pids()["phoenix"])
        sup.stop("test")

    thread = threading.Thread(target=kill_then_stop, daemon=True)
    thread.start()
    assert sup.run() == 0  # being killed and respawned is no failure; the shutdown was clean
    thread.join()
    assert first[0] != second[0]
    assert not alive(first[0]) and not alive(second[0])


def respawn_delays(caplog: pytest.LogCaptureFixture, name: str) -> list[float]:
    """The delays of the "respawning in" log lines of process `name`."""
    pattern = re.compile(rf"{name} .*; respawning in ([0-9.e-]+) s \(restart \d+.*\)")
    return [float(m.group(1)) for r in caplog.records if (m := pattern.fullmatch(r.getMessage()))]


def test_a_process_failing_at_start_backs_off_and_is_given_up(token: str, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="physpose.launch")
    # The interval is generous, so a loaded machine's slow starts still fall within it.
    policy = Respawn(delay=0.05, delay_max=0.2, burst=5, interval=120.0)
    failing = py("print('run', flush=True); raise SystemExit(1)")
    sup, out, _ = supervisor([ProcessConfig("flaky", failing, respawn=policy)], token)
    start = time.monotonic()
    assert sup.run() == 1  # giving up is a failure of the launch
    elapsed = time.monotonic() - start
    assert out.getvalue().count("[flaky] run") == 5  # respawn_burst starts, then no more
    assert respawn_delays(caplog, "flaky") == [0.05, 0.1, 0.2, 0.2]  # doubling from the base to the cap
    assert elapsed >= 0.55
    gave_up = [r.getMessage() for r in caplog.records if "giving up" in r.getMessage()]
    assert gave_up == [
        "flaky exited with code 1; giving up: started 5 times within 120 s (respawn_burst 5, respawn_interval 120 s)"
    ]
    assert sup.failures == ["flaky gave up: started 5 times within 120 s"]


def test_a_run_as_long_as_the_interval_resets_the_backoff(token: str, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="physpose.launch")
    # Each run outlasts the interval: the delay stays at its base and the burst is never reached.
    policy = Respawn(delay=0.05, delay_max=5.0, burst=2, interval=0.3, max_retries=3)
    lasting = py("import time; time.sleep(0.4); raise SystemExit(1)")
    sup, _, _ = supervisor([ProcessConfig("steady", lasting, respawn=policy)], token)
    assert sup.run() == 1
    assert respawn_delays(caplog, "steady") == [0.05, 0.05, 0.05]
    assert sup.failures == ["steady exited with code 1 after 3 restarts (the limit)"]


def test_required_process_exit_shuts_everything_down(token: str) -> None:
    sup, out, _ = supervisor(
        [
            ProcessConfig("worker", polite("worker")),
            ProcessConfig("boss", py("import time; time.sleep(0.5)"), required=True),
        ],
        token,
    )
    start = time.monotonic()
    assert sup.run() == 0  # the required process exited 0: a normal end of the launch
    assert time.monotonic() - start < 5.0
    assert "[worker] stopping worker" in out.getvalue()
    assert processes_with_token(token) == []


def test_required_process_failure_fails_the_launch(token: str) -> None:
    sup, _, _ = supervisor(
        [ProcessConfig("worker", SLEEPER), ProcessConfig("boss", py("raise SystemExit(4)"), required=True)],
        token,
    )
    assert sup.run() == 1
    assert sup.failures == ["required process boss exited with code 4"]
    assert processes_with_token(token) == []


def test_shutdown_goes_in_reverse_start_order(token: str) -> None:
    sup, out, _ = supervisor([ProcessConfig(n, polite(n)) for n in ("first", "second", "third")], token)
    stop_when(sup, out, "ready", count=3)
    assert sup.run() == 0
    stops = re.findall(r"stopping (\w+)", out.getvalue())
    assert stops == ["third", "second", "first"]


def test_process_ignoring_sigterm_is_killed_after_its_timeout(token: str) -> None:
    sup, out, _ = supervisor([ProcessConfig("stubborn", STUBBORN, sigterm_timeout=1.0)], token, sigterm_timeout=30.0)
    stopped_at: list[float] = []

    def stop() -> None:
        out.wait_for("[stubborn] ready")
        stopped_at.append(time.monotonic())
        sup.stop("test")

    threading.Thread(target=stop, daemon=True).start()
    assert sup.run() == 1
    elapsed = time.monotonic() - stopped_at[0]
    assert 1.0 <= elapsed < 3.0, elapsed
    assert sup.failures == ["stubborn was still running and killed (1 s after SIGTERM)"]
    assert processes_with_token(token) == []


def test_a_second_stop_kills_at_once(token: str, caplog: pytest.LogCaptureFixture) -> None:
    sup, out, _ = supervisor([ProcessConfig("stubborn", STUBBORN)], token, sigterm_timeout=30.0)

    def stop_twice() -> None:
        out.wait_for("[stubborn] ready")
        sup.stop("first")
        wait_for(lambda: "shutting down: first" in caplog.text, 10.0)  # the orderly shutdown is under way
        sup.stop("second")

    threading.Thread(target=stop_twice, daemon=True).start()
    start = time.monotonic()
    with caplog.at_level(logging.INFO, logger="physpose.launch"):
        assert sup.run() == 1
    assert time.monotonic() - start < 5.0
    assert sup.failures == ["stubborn was still running and killed (a second stop request)"]
    assert processes_with_token(token) == []


def test_grandchildren_die_with_their_process(token: str) -> None:
    # The child starts a grandchild (same process group), reports its pid and exits at once.
    code = (
        "import subprocess, sys\n"
        "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
        "print('grandchild', p.pid, flush=True)\n"
    )
    sup, out, _ = supervisor([ProcessConfig("parent", py(code))], token)
    assert sup.run() == 0
    grandchild = int(re.search(r"grandchild (\d+)", out.getvalue()).group(1))  # type: ignore[union-attr]
    assert wait_for(lambda: not alive(grandchild), 3.0)
    assert processes_with_token(token) == []


def test_log_output_goes_to_files(token: str, tmp_path: Path) -> None:
    sup, out, _ = supervisor(
        [
            ProcessConfig("quiet", py("print('to the file')"), output="log"),
            ProcessConfig("loud", py("print('to both')"), output="both"),
        ],
        token,
        log_dir=tmp_path / "logs",
    )
    assert sup.run() == 0
    assert "to the file" not in out.getvalue()
    assert "[loud] to both" in out.getvalue()
    assert (tmp_path / "logs" / "quiet.log").read_text() == "to the file\n"
    assert (tmp_path / "logs" / "loud.log").read_text() == "to both\n"


SUPERVISOR_SCRIPT = """
import logging, sys
from physpose.launch import ProcessConfig, Supervisor
logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(message)s")
sleeper = (sys.executable, "-c", "import time; time.sleep(60)")
stubborn = (sys.executable, "-c", {stubborn!r})
raise SystemExit(Supervisor([ProcessConfig("a", sleeper), ProcessConfig("b", stubborn)]).run())
"""


def test_children_die_when_the_supervisor_is_sigkilled(token: str) -> None:
    script = SUPERVISOR_SCRIPT.format(stubborn=STUBBORN[2])
    env = {**os.environ, TOKEN_VAR: token}
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
    )
    assert proc.stderr is not None
    pids = []
    for line in proc.stderr:
        match = re.search(r"started \w+ \(pid (\d+)\)", line)
        if match:
            pids.append(int(match.group(1)))
        if len(pids) == 2:
            break
    assert all(alive(pid) for pid in pids)
    proc.kill()  # SIGKILL: no handler runs, only the kernel's parent-death signal can clean up
    proc.wait(timeout=10)
    assert wait_for(lambda: not any(alive(pid) for pid in pids), 5.0)
    assert wait_for(lambda: processes_with_token(token) == [], 5.0)


def test_supervisor_rejects_duplicate_names() -> None:
    with pytest.raises(ValueError, match="unique"):
        Supervisor([ProcessConfig("a", SLEEPER), ProcessConfig("a", SLEEPER)])
