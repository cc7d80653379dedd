"""Building nodes from specs and running them in this process until SIGINT or SIGTERM."""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable, Sequence
from types import FrameType
from typing import cast

from physpose.bus import ZenohSettings
from physpose.node.context import Context
from physpose.node.executor import Executor, MultiThreadedExecutor, SingleThreadedExecutor
from physpose.node.node import Node, NodeOptions
from physpose.node.parameters import load_params_file, params_file_names
from physpose.node.registry import load_node_class
from physpose.node.spec import NodeSpec

__all__ = ["build_node", "run_nodes"]

_log = logging.getLogger("physpose.run")


def build_node(spec: NodeSpec, context: Context) -> Node:
    """Instantiates the node a spec names, with params files applied first and explicit parameters last."""
    cls = load_node_class(spec.pkg, spec.exec)
    names = params_file_names(spec.name or spec.exec, spec.namespace)
    overrides: dict[str, object] = {}
    for path in spec.params_files:
        overrides.update(load_params_file(path, names))
    overrides.update(spec.parameters)
    factory = cast(Callable[[NodeOptions], Node], cls)  # subclasses take only their options
    node = factory(
        NodeOptions(
            context=context,
            name=spec.name,
            namespace=spec.namespace,
            remappings=spec.remappings,
            parameter_overrides=overrides,
        )
    )
    try:
        node.check_overrides()
    except Exception:
        node.destroy_node()
        raise
    return node


def run_nodes(
    specs: Sequence[NodeSpec],
    zenoh: ZenohSettings | None,
    *,
    multithreaded: bool | None = None,
    duration_s: float | None = None,
) -> int:
    """Runs the nodes in one process until a signal (or `duration_s` of wall time); returns the exit code (1
    if any node could not be built)."""
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    context = Context(zenoh)
    nodes: list[Node] = []
    failed = 0
    try:
        for spec in specs:
            try:
                nodes.append(build_node(spec, context))
            except Exception as err:
                failed += 1
                _log.error("node %s (%s/%s) could not start: %s", spec.name or spec.exec, spec.pkg, spec.exec, err)
        if not nodes:
            return 1
        use_threads = len(nodes) > 1 if multithreaded is None else multithreaded
        executor: Executor = MultiThreadedExecutor() if use_threads else SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        worker = threading.Thread(target=executor.spin, name="physpose-executor", daemon=True)
        worker.start()
        deadline = None if duration_s is None else time.monotonic() + duration_s
        while not stop.wait(0.5 if deadline is None else max(0.0, min(0.5, deadline - time.monotonic()))):
            if not worker.is_alive() or (deadline is not None and time.monotonic() >= deadline):
                break
        executor.shutdown()
        worker.join(timeout=5.0)
        return 1 if failed else 0
    finally:
        for node in reversed(nodes):
            try:
                node.destroy_node()
            except Exception as err:
                _log.warning("node %s did not shut down cleanly: %s", node.fully_qualified_name, err)
        context.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
