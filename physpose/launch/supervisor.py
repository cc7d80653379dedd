"""Supervises the child processes of a launch: output prefixed with their names, respawn, required
processes, ordered shutdown, and an exit code that says whether anything failed.

No child outlives the supervisor:
- each child leads its own process group, so a shutdown reaches whatever it started, and a Ctrl-C
  in the terminal reaches only the supervisor, which then stops the children in order;
- each child asks the kernel (prctl PR_SET_PDEATHSIG) for SIGKILL when its parent dies, which covers a
  supervisor that is itself SIGKILLed. The kernel ties that to the thread that forked the child, so
  every child is spawned from the thread that calls `run()` and lives as long as the launch;
- on shutdown each child gets SIGTERM, in reverse start order, and SIGKILL when it outlasts its
  timeout; a second SIGINT/SIGTERM kills what is left at once.

A respawning process that keeps failing backs off exponentially and is given up after a burst of
starts (`Respawn`, like systemd's RestartSec/StartLimitBurst): one log line per restart with its
delay, one when it is given up, and giving up fails the launch.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import IO, Any, Literal, TextIO

from physpose.launch.model import Output, Respawn

__all__ = ["ProcessConfig", "Respawn", "Supervisor"]

_log = logging.getLogger("physpose.launch")

_PR_SET_PDEATHSIG = 1
_libc: Any = ctypes.CDLL(None, use_errno=True)
_CLEAN_STOP = (0, -signal.SIGTERM, -signal.SIGINT)


@dataclass(frozen=True)
class ProcessConfig:
    """One supervised process: its command line and what to do when it exits."""

    name: str
    argv: tuple[str, ...]
    env: Mapping[str, str] = field(default_factory=dict)
    output: Output = "screen"
    respawn: Respawn | None = None  # None: not started again when it exits
    required: bool = False
    sigterm_timeout: float | None = None  # None: the supervisor's default
    pass_fds: tuple[int, ...] = ()  # descriptors the child inherits (a container's spec)


def _die_with_parent(parent_pid: int) -> Callable[[], None]:
    """The preexec_fn of every child: SIGKILL when the supervisor dies (also if it already has)."""

    def preexec() -> None:
        _libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent_pid:
            os._exit(1)

    return preexec


def _describe(returncode: int) -> str:
    if returncode < 0:
        try:
            return f"was killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"was killed by signal {-returncode}"
    return f"exited with code {returncode}"


State = Literal["new", "running", "waiting", "done"]


@dataclass
class _Child:
    config: ProcessConfig
    state: State = "new"
    popen: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    quick_failures: int = 0  # restarts in a row after runs shorter than the respawn interval
    next_start: float = 0.0
    started_at: float = 0.0
    starts: deque[float] = field(default_factory=deque)  # start times within the respawn interval
    log_file: IO[str] | None = None
    readers: list[threading.Thread] = field(default_factory=list)


class Supervisor:
    """Starts the processes in order and supervises them until they are all done or a stop is asked."""

    def __init__(
        self,
        processes: Sequence[ProcessConfig],
        *,
        env: Mapping[str, str] | None = None,
        log_dir: Path | None = None,
        sigterm_timeout: float = 5.0,
        stdout: TextIO | None = None,
        stderr: TextIO | None = None,
    ) -> None:
        names = [p.name for p in processes]
        if len(set(names)) != len(names):
            raise ValueError(f"process names must be unique: {names}")
        self._children = [_Child(p) for p in processes]
        self._env = dict(os.environ if env is None else env)
        self._log_dir = log_dir
        self._sigterm_timeout = sigterm_timeout
        self._stdout = stdout if stdout is not None else sys.stdout
        self._stderr = stderr if stderr is not None else sys.stderr
        self._write_lock = threading.Lock()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._stop_reason: str | None = None
        self._force = False
        self._stopping = False
        self._failures: list[str] = []
        self._ran = False

    # -- public ------------------------------------------------------------------------------------

    @property
    def failures(self) -> list[str]:
        """What went wrong, one line per process: empty when the launch succeeded."""
        return list(self._failures)

    def pids(self) -> dict[str, int]:
        """The running processes' pids by name."""
        return {c.config.name: c.popen.pid for c in self._children if c.state == "running" and c.popen}

    def stop(self, reason: str = "stop requested") -> None:
        """Asks for an orderly shutdown, or, asked again, kills what is left at once.

        Safe from any thread and from signal handlers.
        """
        if self._stop_reason is not None:
            self._force = True
        self._shut_down_because(reason)

    def _shut_down_because(self, reason: str) -> None:
        """The supervisor's own shutdowns (a required process ended) never escalate to SIGKILL."""
        if self._stop_reason is None:
            self._stop_reason = reason
        self._wake()

    def run(self) -> int:
        """Runs the launch to its end; 0 when nothing failed, 1 otherwise. Call it once."""
        if self._ran:
            raise RuntimeError("a Supervisor runs once")
        self._ran = True
        restore = self._install_signal_handlers()
        try:
            for child in self._children:
                if self._stop_reason is not None:
                    break
                self._spawn(child)
            self._supervise()
        finally:
            self._shutdown()  # also after an exception: nothing is left running
            restore()
            for child in self._children:
                for reader in child.readers:
                    reader.join(timeout=2.0)
                self._close_log(child)
            self._wake_r.close()
            self._wake_w.close()
        if self._failures:
            _log.error("launch failed: %s", "; ".join(self._failures))
            return 1
        return 0

    # -- signals and waiting -----------------------------------------------------------------------

    def _install_signal_handlers(self) -> Callable[[], None]:
        if threading.current_thread() is not threading.main_thread():
            return lambda: None  # signals only reach the main thread; stop() still works

        def on_signal(signum: int, frame: FrameType | None) -> None:
            name = signal.Signals(signum).name
            if self._stop_reason is not None and not self._force:
                _log.warning("%s again: killing what is left", name)
            self.stop(f"{name} received")

        previous: dict[int, Any] = {}
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            previous[sig] = signal.signal(sig, on_signal)
        previous[signal.SIGCHLD] = signal.signal(signal.SIGCHLD, lambda signum, frame: None)
        old_fd = signal.set_wakeup_fd(self._wake_w.fileno(), warn_on_full_buffer=False)

        def restore() -> None:
            signal.set_wakeup_fd(old_fd)
            for sig, handler in previous.items():
                signal.signal(sig, handler)

        return restore

    def _wake(self) -> None:
        # OSError: the buffer is full (a wake-up is pending anyway) or the socket is closed
        with contextlib.suppress(OSError):
            self._wake_w.send(b"\0")

    def _wait(self, timeout: float) -> None:
        """Sleeps until a signal (SIGCHLD included), stop() or the timeout."""
        try:
            select.select([self._wake_r], [], [], max(0.0, timeout))
            while self._wake_r.recv(4096):
                pass
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            time.sleep(min(max(0.0, timeout), 0.05))

    # -- starting and supervising ------------------------------------------------------------------

    def _spawn(self, child: _Child) -> None:
        config = child.config
        env = {**self._env, **config.env, "PYTHONUNBUFFERED": "1"}
        try:
            popen = subprocess.Popen(
                list(config.argv),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=env,
                process_group=0,
                preexec_fn=_die_with_parent(os.getpid()),
                close_fds=True,
                pass_fds=config.pass_fds,
            )
        except OSError as err:
            child.state = "done"
            self._failures.append(f"{config.name} could not start: {err}")
            _log.error("%s could not start: %s", config.name, err)
            if config.required:
                self._shut_down_because(f"required process {config.name} could not start")
            return
        child.popen = popen
        child.state = "running"
        child.started_at = time.monotonic()
        child.starts.append(child.started_at)
        if config.output != "screen" and child.log_file is None:
            child.log_file = self._open_log(config.name)
        assert popen.stdout is not None and popen.stderr is not None
        child.readers = [r for r in child.readers if r.is_alive()]  # earlier runs' readers end on their own
        for stream, sink in ((popen.stdout, self._stdout), (popen.stderr, self._stderr)):
            reader = threading.Thread(
                target=self._pump,
                args=(config.name, stream, sink, config.output, child.log_file),
                name=f"launch-output-{config.name}",
                daemon=True,
            )
            reader.start()
            child.readers.append(reader)
        run = f" (restart {child.restarts})" if child.restarts else ""
        _log.info("started %s (pid %d)%s", config.name, popen.pid, run)

    def _supervise(self) -> None:
        while self._stop_reason is None:
            now = time.monotonic()
            for child in self._children:
                if child.state == "running" and child.popen is not None:
                    returncode = child.popen.poll()
                    if returncode is not None:
                        self._exited(child, returncode)
            for child in self._children:
                if self._stop_reason is None and child.state == "waiting" and child.next_start <= now:
                    child.restarts += 1
                    self._spawn(child)
            if self._stop_reason is not None:
                break
            pending = [c for c in self._children if c.state in ("running", "waiting")]
            if not pending:
                _log.info("all processes have exited")
                return
            due = [c.next_start - now for c in pending if c.state == "waiting"]
            self._wait(min([1.0, *due]))
        _log.info("shutting down: %s", self._stop_reason)

    def _exited(self, child: _Child, returncode: int, killed: str | None = None) -> None:
        """Books a child's exit: cleans its process group, then respawns, shuts down, or records."""
        config = child.config
        assert child.popen is not None
        self._kill_group(child.popen.pid)
        child.state = "done"
        how = _describe(returncode)
        if killed is not None:
            self._failures.append(f"{config.name} {killed}")
            _log.error("%s %s", config.name, killed)
            return
        if self._stopping:
            if returncode not in _CLEAN_STOP:
                self._failures.append(f"{config.name} {how} while stopping")
                _log.error("%s %s while stopping", config.name, how)
            else:
                _log.info("%s stopped", config.name)
            return
        if config.required:
            if returncode != 0:
                self._failures.append(f"required process {config.name} {how}")
            (_log.info if returncode == 0 else _log.error)("required process %s %s", config.name, how)
            self._shut_down_because(f"required process {config.name} {how}")
            return
        if config.respawn is not None:
            self._respawn_or_give_up(child, config.respawn, how)
        elif returncode != 0:
            self._failures.append(f"{config.name} {how}")
            _log.error("%s %s", config.name, how)
        else:
            _log.info("%s %s", config.name, how)

    def _respawn_or_give_up(self, child: _Child, policy: Respawn, how: str) -> None:
        """Schedules the next start after the backoff delay, or gives the process up (a failure)."""
        name = child.config.name
        now = time.monotonic()
        if now - child.started_at >= policy.interval:
            child.quick_failures = 0  # it ran long enough: the backoff starts over
        if 0 <= policy.max_retries <= child.restarts:
            self._failures.append(f"{name} {how} after {child.restarts} restarts (the limit)")
            _log.error("%s %s; not respawning again after %d restarts", name, how, child.restarts)
            return
        delay = policy.delay_for(child.quick_failures + 1)
        planned = now + delay
        while child.starts and child.starts[0] <= planned - policy.interval:
            child.starts.popleft()
        if policy.interval > 0 and len(child.starts) >= policy.burst:
            self._failures.append(f"{name} gave up: started {len(child.starts)} times within {policy.interval:g} s")
            _log.error(
                "%s %s; giving up: started %d times within %g s (respawn_burst %d, respawn_interval %g s)",
                name,
                how,
                len(child.starts),
                policy.interval,
                policy.burst,
                policy.interval,
            )
            return
        child.quick_failures += 1
        child.state = "waiting"
        child.next_start = planned
        of = f" of {policy.max_retries}" if policy.max_retries >= 0 else ""
        _log.warning("%s %s; respawning in %g s (restart %d%s)", name, how, delay, child.restarts + 1, of)

    # -- stopping ----------------------------------------------------------------------------------

    def _shutdown(self) -> None:
        """Stops the running children in reverse start order: SIGTERM, then SIGKILL after the timeout."""
        self._stopping = True
        for child in self._children:
            if child.state == "waiting":
                child.state = "done"  # a pending respawn is dropped
        for child in reversed(self._children):
            if child.state != "running" or child.popen is None:
                continue
            returncode = child.popen.poll()
            if returncode is not None:
                self._exited(child, returncode)
                continue
            timeout = child.config.sigterm_timeout
            timeout = self._sigterm_timeout if timeout is None else timeout
            self._signal_group(child.popen.pid, signal.SIGTERM)
            deadline = time.monotonic() + timeout
            while returncode is None:
                if self._force or time.monotonic() >= deadline:
                    self._signal_group(child.popen.pid, signal.SIGKILL)
                    child.popen.wait()
                    why = "a second stop request" if self._force else f"{timeout:g} s after SIGTERM"
                    self._exited(child, child.popen.returncode, killed=f"was still running and killed ({why})")
                    break
                self._wait(min(0.05, deadline - time.monotonic()))
                returncode = child.popen.poll()
            else:
                self._exited(child, returncode)

    @staticmethod
    def _signal_group(pgid: int, sig: signal.Signals) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pgid, sig)

    def _kill_group(self, pgid: int) -> None:
        """Whatever the exited child left in its process group dies with it: no orphans."""
        self._signal_group(pgid, signal.SIGKILL)

    # -- output ------------------------------------------------------------------------------------

    def _open_log(self, name: str) -> IO[str] | None:
        if self._log_dir is None:
            return None
        try:
            self._log_dir.mkdir(parents=True, exist_ok=True)
            return (self._log_dir / f"{name}.log").open("a", encoding="utf-8")
        except OSError as err:
            _log.warning("cannot write the log of %s in %s: %s", name, self._log_dir, err)
            return None

    def _close_log(self, child: _Child) -> None:
        if child.log_file is not None:
            child.log_file.close()
            child.log_file = None

    def _pump(self, name: str, stream: IO[bytes], sink: TextIO, output: Output, log_file: IO[str] | None) -> None:
        """Copies a child's stream line by line, prefixed with its name (a reader thread)."""
        try:
            for raw in iter(stream.readline, b""):
                line = raw.decode("utf-8", errors="replace").rstrip("\r\n")
                with self._write_lock:
                    if output in ("screen", "both") or log_file is None:
                        sink.write(f"[{name}] {line}\n")
                        sink.flush()
                    if log_file is not None and output != "screen":
                        log_file.write(line + "\n")
                        log_file.flush()
        except (OSError, ValueError):
            pass  # the sink or log was closed during shutdown
        finally:
            stream.close()
