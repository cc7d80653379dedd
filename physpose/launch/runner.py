"""Runs a resolved LaunchDescription: container specs on disk, the Zenoh rendezvous, the supervisor.

The launch process itself hosts the rendezvous (a Zenoh router at the endpoint, when nothing listens
there yet) for as long as its children run, and tells them where it is through the environment.

A container's JSON spec lives in an anonymous in-memory file (memfd) the container inherits and reads
as /dev/fd/N, never in a folder on disk: the kernel frees it with the last process holding it, so a
launcher that is SIGKILLed leaves nothing behind (a temporary folder would stay, as no code runs).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import sys
import threading
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from physpose.bus import ZenohSettings
from physpose.launch.errors import LaunchError
from physpose.launch.model import LaunchDescription
from physpose.launch.supervisor import ProcessConfig, Supervisor

__all__ = ["child_environment", "container_specs", "process_configs", "run_launch", "wait_until_up"]

_log = logging.getLogger("physpose.launch")


@contextlib.contextmanager
def container_specs(description: LaunchDescription) -> Iterator[dict[str, int]]:
    """Each container's JSON spec in a memfd, by process label; closed when the block ends."""
    fds: dict[str, int] = {}
    try:
        for proc in description.processes:
            if proc.kind != "container":
                continue
            fd = os.memfd_create(f"physpose-{proc.label}.json")  # close-on-exec; children get it by pass_fds
            fds[proc.label] = fd
            data = json.dumps(proc.container_spec(), indent=2).encode()
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
        yield fds
    finally:
        for fd in fds.values():
            os.close(fd)


def process_configs(
    description: LaunchDescription, spec_fds: Mapping[str, int], python: str = sys.executable
) -> list[ProcessConfig]:
    """The supervisor's view of each process; a container reads its spec from its fd in `spec_fds`."""
    configs: list[ProcessConfig] = []
    for proc in description.processes:
        spec_file: Path | None = None
        pass_fds: tuple[int, ...] = ()
        if proc.kind == "container":
            fd = spec_fds[proc.label]
            spec_file, pass_fds = Path(f"/dev/fd/{fd}"), (fd,)
        configs.append(
            ProcessConfig(
                name=proc.label,
                argv=tuple(proc.argv(spec_file, python)),
                env=dict(proc.env),
                output=proc.output,
                respawn=proc.respawn,
                required=proc.required,
                sigterm_timeout=proc.sigterm_timeout,
                pass_fds=pass_fds,
            )
        )
    return configs


def child_environment(zenoh: ZenohSettings, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of every child: the launch's own, pointed at the launch's rendezvous."""
    env = dict(os.environ if base is None else base)
    env["PHYSPOSE_ZENOH_ENDPOINT"] = zenoh.endpoint
    env["ROS_DOMAIN_ID"] = str(zenoh.domain_id)
    if zenoh.config_file is not None:
        env["PHYSPOSE_ZENOH_CONFIG"] = str(zenoh.config_file)
    return env


def run_launch(
    description: LaunchDescription,
    zenoh: ZenohSettings,
    *,
    log_dir: Path | None = None,
    sigterm_timeout: float = 5.0,
    python: str = sys.executable,
    duration: float | None = None,
    ready_timeout: float = 120.0,
) -> int:
    """Starts every process and supervises them to the end; the exit code (0: nothing failed).

    duration: shut everything down in order this many seconds after every node is up (its liveliness
    token seen on the bus; at most `ready_timeout` s of waiting), so a slow start on a loaded machine
    does not eat the run (demos, smoke tests).
    """
    from physpose.node import Context  # the runtime is only needed to run, not to parse or --print

    with container_specs(description) as spec_fds:
        configs = process_configs(description, spec_fds, python)
        try:
            context = Context(zenoh)
        except Exception as err:
            raise LaunchError(f"cannot open the Zenoh rendezvous at {zenoh.endpoint}: {err}") from err
        try:
            supervisor = Supervisor(
                configs, env=child_environment(zenoh), log_dir=log_dir, sigterm_timeout=sigterm_timeout
            )
            done = threading.Event()
            if duration is not None:

                def stop_after_duration() -> None:
                    if wait_until_up(context, description, ready_timeout, done) and not done.wait(duration):
                        supervisor.stop(f"--duration {duration:g} s elapsed")

                threading.Thread(target=stop_after_duration, name="launch-duration", daemon=True).start()
            try:
                return supervisor.run()
            finally:
                done.set()
        finally:
            context.close()


def wait_until_up(context: Any, description: LaunchDescription, timeout: float, done: threading.Event) -> bool:
    """Waits until every node of the description is on the bus: each named node's fully qualified name,
    and as many nodes as the description starts (unnamed nodes take their class's name). False when
    `done` was set first; after `timeout` s it goes on, with a warning naming the nodes not seen."""
    nodes = [n for proc in description.processes for n in proc.nodes]
    named = {n.fully_qualified_name for n in nodes if n.name is not None}
    start = time.monotonic()
    while not done.is_set():
        seen = context.bus.node_names(timeout_s=0.5)
        missing = sorted(named - set(seen))
        if not missing and len(seen) >= len(nodes):
            _log.info("all %d nodes up after %.1f s", len(nodes), time.monotonic() - start)
            return True
        if time.monotonic() - start > timeout:
            _log.warning(
                "not every node up after %g s (%d of %d seen%s); the duration counts from now",
                timeout,
                len(seen),
                len(nodes),
                f"; missing {', '.join(missing)}" if missing else "",
            )
            return True
        done.wait(0.2)
    return False
