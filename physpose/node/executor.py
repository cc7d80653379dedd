"""Executors: run nodes' callbacks as messages arrive and timers fall due.

SingleThreadedExecutor runs every callback of its nodes on one thread, in arrival order, taking one
message per subscription per round so that no topic starves another. It takes its subscriptions' same-host
shared-memory samples itself (physpose.bus.shm): it waits on their iceoryx2 listeners, so a message from another
process wakes the thread that runs its callback, with no receiving thread in between. MultiThreadedExecutor gives
each node its own thread: cv2, onnxruntime and mujoco release the GIL, so heavy nodes overlap
(benchmarks/executor.py measures the difference).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from typing import Any

from physpose.bus import Subscription
from physpose.node.node import Node, Timer

__all__ = ["Executor", "MultiThreadedExecutor", "SingleThreadedExecutor", "Spinner"]


class Executor:
    """Common interface of the executors."""

    def add_node(self, node: Node) -> None:
        raise NotImplementedError

    def spin(self) -> None:
        raise NotImplementedError

    def shutdown(self) -> None:
        raise NotImplementedError

    @property
    def nodes(self) -> list[Node]:
        raise NotImplementedError


class SingleThreadedExecutor(Executor):
    def __init__(self) -> None:
        self._nodes: list[Node] = []
        self._cond = threading.Condition()
        self._pending = False
        self._stopped = False
        self._receivers: dict[int, Any] = {}  # adopted shared-memory receivers (physpose.bus.same_host), by id
        self._waitset: Any = None  # a ShmWaitSet once there is one
        self._in_waitset = False  # waiting there now: a wake must go through its eventfd

    @property
    def nodes(self) -> list[Node]:
        return list(self._nodes)

    def add_node(self, node: Node) -> None:
        node._wake = self._wake
        self._nodes.append(node)
        self._wake()

    def remove_node(self, node: Node) -> None:
        if node in self._nodes:
            self._nodes.remove(node)
            node._wake = lambda: None
            for receiver in [r for r in self._receivers.values() if r.sub.node is node]:
                self._let_go(receiver)
                receiver.release()

    def _wake(self) -> None:
        with self._cond:
            self._pending = True
            self._cond.notify()
            if self._in_waitset:
                self._waitset.wake()

    # -- same-host shared memory: the executor drains its subscriptions' samples itself ------------------

    def _adopt(self, receiver: Any) -> None:
        from physpose.bus.shm import ShmWaitSet

        if self._waitset is None:
            self._waitset = ShmWaitSet(receiver.shm_context)
        previous = receiver.owner
        if previous is not None:  # its node was added to another executor too: that one lets go first
            previous._let_go(receiver)
        receiver.adopt(self)
        self._receivers[id(receiver)] = receiver
        self._waitset.attach(id(receiver), receiver.shm.listener)

    def _let_go(self, receiver: Any) -> None:
        """Takes `receiver`'s listener out of the wait set (its subscription closes, or its node goes)."""
        waitset = self._waitset
        if self._receivers.pop(id(receiver), None) is not None and waitset is not None:
            with contextlib.suppress(Exception):  # a wait set closing as the spin ends
                waitset.detach(id(receiver))

    def _drain(self) -> None:
        for receiver in list(self._receivers.values()):
            try:
                receiver.drain()
            except Exception as err:
                receiver.sub._error(f"shared memory on {receiver.sub.topic}: {err}")

    def _release_all(self) -> None:
        for receiver in list(self._receivers.values()):
            self._let_go(receiver)
            receiver.release()
        if self._waitset is not None:
            self._waitset.close()
            self._waitset = None

    def _ready(self) -> tuple[list[tuple[Node, Subscription | Timer]], float | None]:
        """Work that can run now, and the seconds until the next wall-clock timer is due."""
        work: list[tuple[Node, Subscription | Timer]] = []
        wait: float | None = None
        if self._receivers:
            self._drain()
        for node in self._nodes:
            node.check_subscriptions()
            for sub in node.subscriptions:
                receiver = sub._shm
                if receiver is not None and receiver.owner is not self and not self._stopped:
                    self._adopt(receiver)
                    receiver.drain()
                if len(sub.queue):
                    work.append((node, sub))
            for timer in node.timers:
                if timer.cancelled:
                    continue
                due = timer.due_in_ns()
                if due <= 0:
                    work.append((node, timer))
                elif not timer.clock.sim:
                    wait = due / 1e9 if wait is None else min(wait, due / 1e9)
        return work, wait

    @staticmethod
    def _execute(node: Node, entity: Subscription | Timer) -> None:
        cpu, wall = time.thread_time_ns(), time.perf_counter_ns()  # the node's own work: decoding and callback
        if isinstance(entity, Timer):
            where, call = "timer", entity.fire
        else:
            msg = entity.take()
            if msg is None:
                return
            callback: Callable[[Any], None] = entity.callback
            where = f"callback of {entity.topic}"

            def call() -> None:
                callback(msg)

        try:
            call()
        except Exception as err:
            node.handle_callback_error(where, err)
        finally:
            node.callback_cpu_ns += time.thread_time_ns() - cpu
            node.callback_wall_ns += time.perf_counter_ns() - wall
            node.callbacks += 1

    def spin_once(self, timeout_s: float | None = None) -> bool:
        """Runs one round of ready work, waiting up to `timeout_s` for some; returns whether any ran."""
        with self._cond:
            self._pending = False
        work, wait = self._ready()
        if not work:
            if timeout_s is not None:
                wait = timeout_s if wait is None else min(wait, timeout_s)
            with self._cond:
                if not self._pending and not self._stopped:
                    if self._receivers:
                        self._in_waitset = True
                    else:
                        self._cond.wait(wait)
                self._pending = False
            if self._in_waitset:
                try:  # the GIL is released; a publisher's notify, a wake or a signal ends it (a signal's
                    self._waitset.wait(0.5 if wait is None else min(wait, 0.5))  # handler runs after)
                finally:
                    with self._cond:
                        self._in_waitset = self._pending = False
            work, _ = self._ready()
        for node, entity in work:
            self._execute(node, entity)
        return bool(work)

    def spin_until_idle(self, timeout_s: float = 30.0) -> None:
        """Runs until no message is queued and no timer is due: every node has finished its input."""
        deadline = time.monotonic() + timeout_s
        while not self._stopped:
            work, _ = self._ready()
            if not work:
                return
            for node, entity in work:
                self._execute(node, entity)
            if time.monotonic() > deadline:
                raise TimeoutError(f"nodes still busy after {timeout_s} s")

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while not self._stopped and (left := end - time.monotonic()) > 0:
            self.spin_once(left)

    def shutdown(self) -> None:
        """Stops spin(); the shared-memory subscriptions go back to their own threads once the spin has ended."""
        with self._cond:
            self._stopped = True
            self._cond.notify_all()
            if self._in_waitset:
                self._waitset.wake()

    def spin(self) -> None:
        """Runs until shutdown()."""
        try:
            while not self._stopped:
                self.spin_once(None)
        finally:
            self._release_all()


class MultiThreadedExecutor(Executor):
    """One thread per node, each running that node's callbacks in order."""

    def __init__(self) -> None:
        self._executors: list[SingleThreadedExecutor] = []
        self._threads: list[threading.Thread] = []
        self._stopped = threading.Event()

    @property
    def nodes(self) -> list[Node]:
        return [n for e in self._executors for n in e.nodes]

    def add_node(self, node: Node) -> None:
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        self._executors.append(executor)
        if self._threads:  # already spinning: start this node's thread now
            self._start(executor)

    def _start(self, executor: SingleThreadedExecutor) -> None:
        thread = threading.Thread(target=executor.spin, name=f"physpose:{executor.nodes[0].name}", daemon=True)
        thread.start()
        self._threads.append(thread)

    def spin(self) -> None:
        for executor in self._executors:
            self._start(executor)
        self._stopped.wait()
        for thread in self._threads:
            thread.join(timeout=5.0)

    def shutdown(self) -> None:
        for executor in self._executors:
            executor.shutdown()
        self._stopped.set()


class Spinner:
    """Spins nodes on a single-threaded executor in a daemon thread until stop() (tests, tools)."""

    def __init__(self, *nodes: Node) -> None:
        self.executor = SingleThreadedExecutor()
        for node in nodes:
            self.executor.add_node(node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.executor.shutdown()
        self.thread.join(timeout=5)
