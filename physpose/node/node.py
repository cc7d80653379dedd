"""The Node base class: publishers, subscriptions, timers, typed parameters, clock and logging.

A node is a plain object: a unit test builds one with an in-process Context and drives it through an
executor, with no process or network involved.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import socket
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, TypeVar, overload

import physpose.interfaces.messages as messages
from physpose.bus import Publisher, Subscription
from physpose.interfaces import MessageType, header, msg_class, ns_from_time, type_name
from physpose.interfaces.messages import DiagnosticArray, DiagnosticStatus, KeyValue, NodeStatus
from physpose.names import (
    Remapping,
    expand_topic_name,
    fully_qualified_node_name,
    parse_remapping,
    remap_topic,
    validate_namespace,
    validate_node_name,
)
from physpose.node.clock import Clock
from physpose.node.context import Context
from physpose.node.parameters import (
    OFF,
    ParameterDescriptor,
    ParameterError,
    coerce_parameter,
    describe_parameters,
)
from physpose.qos import DEFAULT, LATEST, QoS

__all__ = ["Node", "NodeOptions", "Timer"]

M = TypeVar("M")  # a message class of physpose.interfaces.messages

_HOSTNAME = socket.gethostname()
_PID = os.getpid()

STATUS_TOPIC = "/node_status"
DIAGNOSTICS_TOPIC = "/diagnostics"  # diagnostic_msgs/DiagnosticArray, as ROS 2's diagnostic_updater publishes
DIAGNOSTICS_PARAM = ParameterDescriptor(
    "diagnostics_s",
    0.0,
    "seconds between DiagnosticArrays on /diagnostics",
    low=0.0,
    low_open=True,
    special=((0.0, OFF),),
)
USE_SIM_TIME_PARAM = ParameterDescriptor("use_sim_time", False, "follow /clock instead of wall time")


@dataclass
class NodeOptions:
    """How an instance is named and configured; every field has a working default."""

    context: Context | None = None
    name: str | None = None
    namespace: str = ""
    remappings: Sequence[str | Remapping] = ()
    parameter_overrides: Mapping[str, Any] = field(default_factory=dict)


class Timer:
    """Calls back every `period_ns` of the node's clock (wall or simulated)."""

    def __init__(self, clock: Clock, period_ns: int, callback: Callable[[], None]) -> None:
        if period_ns <= 0:
            raise ValueError(f"timer period must be positive, not {period_ns} ns")
        self.clock = clock
        self.period_ns = period_ns
        self.callback = callback
        self.next_due_ns = clock.steady_ns() + period_ns
        self.cancelled = False

    def due_in_ns(self) -> int:
        return self.next_due_ns - self.clock.steady_ns()

    def fire(self) -> None:
        now = self.clock.steady_ns()
        # skip missed periods instead of bursting to catch up
        self.next_due_ns += max(1, (now - self.next_due_ns) // self.period_ns + 1) * self.period_ns
        self.callback()

    def cancel(self) -> None:
        self.cancelled = True


class Node:
    """Subclass it; set `Params` to a dataclass of `param(...)` fields to get typed `self.params`."""

    Params: ClassVar[type | None] = None

    def __init__(self, name: str, options: NodeOptions | None = None) -> None:
        opts = options or NodeOptions()
        self.context = opts.context or Context.default()
        rules = [r if isinstance(r, Remapping) else parse_remapping(r) for r in opts.remappings]
        name = opts.name or name
        namespace = opts.namespace
        for rule in rules:
            if rule.node in (None, name) and rule.source in ("__node", "__name"):
                name = rule.target
            elif rule.node in (None, name) and rule.source == "__ns":
                namespace = rule.target
        self.name = validate_node_name(name)
        self.namespace = validate_namespace(namespace)
        self.fully_qualified_name = fully_qualified_node_name(self.name, self.namespace)
        self._remappings = rules
        self._overrides = dict(opts.parameter_overrides)
        self._parameters: dict[str, ParameterDescriptor] = {}
        self._values: dict[str, Any] = {}
        self._logger = logging.getLogger("physpose" + self.fully_qualified_name.replace("/", "."))
        self._handle = self.context.bus.declare_node(self.name, self.namespace)
        self.publishers: list[Publisher] = []
        self.subscriptions: list[Subscription] = []
        self.timers: list[Timer] = []
        self._wake: Callable[[], None] = lambda: None
        self.callback_errors = 0
        # CPU and wall time in this node's callbacks and timers, decoding included (the executor counts them; the
        # CPU is the executing thread's: onnxruntime and MuJoCo run on it count, other threads do not)
        self.callback_cpu_ns = 0
        self.callback_wall_ns = 0
        self.callbacks = 0
        self._lost: dict[Subscription, tuple[int, int]] = {}  # (dropped, undecodable) last checked
        self._startup_drops: dict[Subscription, int] = {}  # dropped before the first check (starting up)
        self._status_pub: Publisher | None = None
        self._clock = Clock(sim=self._declare(USE_SIM_TIME_PARAM))
        if self._clock.sim:
            self.create_subscription(messages.Clock, "/clock", self._on_clock, LATEST)
        self._worst: tuple[int, str] | None = None  # the most severe status reported since the last diagnostics
        self._diag_counts: dict[int, int] = {}
        self._diag_last_ns: int | None = None
        self._diag_pub: Publisher | None = None
        self._diag_cpu = (time.monotonic(), time.process_time())
        self._diag_callbacks = (0, 0)  # callback CPU and wall ns at the last diagnostics
        period = float(self._declare(DIAGNOSTICS_PARAM))
        if self.Params is not None:
            self.params = self.declare_parameters(self.Params)
        self._diag_last_ns = self.now_ns() or None  # None: simulated time that has not started yet
        if period > 0:
            self.create_timer(period, self.publish_diagnostics)

    # -- parameters -------------------------------------------------------------------------------

    def declare_parameter(
        self, name: str, default: Any, description: str = "", *, low: float | None = None, high: float | None = None
    ) -> Any:
        """Declares a parameter and returns its value: the override if one was given, else the default
        (a number checked against [low, high])."""
        return self._declare(ParameterDescriptor(name, default, description, low, high))

    def _declare(self, descriptor: ParameterDescriptor) -> Any:
        name = descriptor.name
        if name in self._parameters:
            raise ParameterError(f"node {self.fully_qualified_name}: parameter {name} declared twice")
        self._parameters[name] = descriptor
        value = self._overrides.get(name, descriptor.default)
        try:
            self._values[name] = coerce_parameter(descriptor, value)
        except ParameterError as err:
            raise ParameterError(f"node {self.fully_qualified_name}: {err}") from err
        return self._values[name]

    def declare_parameters(self, params_class: type) -> Any:
        """Declares every field of a Params dataclass (its range, choices and special values with it) and
        returns an instance holding the values."""
        values = {d.name: self._declare(d) for d in describe_parameters(params_class)}
        return params_class(**values)

    def get_parameter(self, name: str) -> Any:
        if name not in self._values:
            raise ParameterError(f"node {self.fully_qualified_name} has no parameter {name}")
        return self._values[name]

    @property
    def parameters(self) -> dict[str, ParameterDescriptor]:
        return dict(self._parameters)

    def check_overrides(self) -> None:
        """Refuses overrides of parameters the node never declared (a typo in a launch file, say)."""
        unknown = sorted(set(self._overrides) - set(self._parameters))
        if unknown:
            known = ", ".join(sorted(self._parameters))
            raise ParameterError(
                f"node {self.fully_qualified_name} has no parameter {', '.join(unknown)} (it has: {known})"
            )

    # -- names, clock, logging --------------------------------------------------------------------

    def resolve_topic(self, topic: str) -> str:
        """The absolute topic name after expansion and remapping."""
        expanded = expand_topic_name(topic, self.name, self.namespace)
        return remap_topic(expanded, self._remappings, self.name, self.namespace)

    def count_subscribers(self, topic: str, timeout_s: float = 0.25) -> int:
        """Subscriptions to `topic` (expanded and remapped) in the whole graph: this process's and, with Zenoh,
        every other's (rclpy's `count_subscribers`); `timeout_s` bounds the wait for the network's answer."""
        return self.subscriptions_by_topic(timeout_s)[self.resolve_topic(topic)]

    def subscriptions_by_topic(self, timeout_s: float = 0.25) -> Counter[str]:
        """Every topic of the graph's subscriptions (absolute names) -> how many: one query of the network for
        what would be a count_subscribers per topic."""
        return Counter(e.topic for e in self.context.bus.endpoints(timeout_s) if e.kind == "subscription")

    def get_clock(self) -> Clock:
        return self._clock

    def now_ns(self) -> int:
        return self._clock.now_ns()

    def get_logger(self) -> logging.Logger:
        return self._logger

    def _on_clock(self, msg: messages.Clock) -> None:
        self._clock.set_sim_time(ns_from_time(msg.clock))

    @staticmethod
    def msg(msg_type: MessageType) -> type:
        """The message class of a type name, e.g. `self.msg("sensor_msgs/msg/Image")` (or import it from
        physpose.interfaces.messages: `Image`)."""
        return msg_class(msg_type)

    # -- entities ---------------------------------------------------------------------------------

    @overload
    def create_publisher(self, msg_type: type[M], topic: str, qos: QoS = DEFAULT) -> Publisher[M]: ...

    @overload
    def create_publisher(self, msg_type: MessageType, topic: str, qos: QoS = DEFAULT) -> Publisher: ...

    def create_publisher(self, msg_type: MessageType, topic: str, qos: QoS = DEFAULT) -> Publisher:
        """A message class (physpose.interfaces.messages) types what `publish` takes; a name is accepted too."""
        pub = Publisher(self._handle, self.resolve_topic(topic), type_name(msg_type), qos)
        self.publishers.append(pub)
        return pub

    @overload
    def create_subscription(
        self,
        msg_type: type[M],
        topic: str,
        callback: Callable[[M], None],
        qos: QoS = DEFAULT,
        *,
        raw: Literal[False] = False,
    ) -> Subscription: ...

    @overload
    def create_subscription(
        self,
        msg_type: MessageType,
        topic: str,
        callback: Callable[[Any], None],
        qos: QoS = DEFAULT,
        *,
        raw: bool = False,
    ) -> Subscription: ...

    def create_subscription(
        self,
        msg_type: MessageType,
        topic: str,
        callback: Callable[[Any], None],
        qos: QoS = DEFAULT,
        *,
        raw: bool = False,
    ) -> Subscription:
        """A message class (physpose.interfaces.messages: `create_subscription(Image, "image", cb)`) types
        the callback (`cb(msg: Image)`); a type name is accepted too. `raw=True` delivers
        `SerializedMessage`s (CDR bytes) instead of message objects."""
        sub = Subscription(
            self._handle,
            self.resolve_topic(topic),
            type_name(msg_type),
            qos,
            callback,
            raw=raw,
            logger=self._logger,
        )
        sub.queue.on_ready = self._notify
        self.subscriptions.append(sub)
        if len(sub.queue):  # transient-local messages already waiting
            self._notify()
        return sub

    def destroy_subscription(self, sub: Subscription) -> None:
        sub.destroy()
        if sub in self.subscriptions:
            self.subscriptions.remove(sub)
        self._lost.pop(sub, None)
        self._startup_drops.pop(sub, None)

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        timer = Timer(self._clock, round(period_s * 1e9), callback)
        self.timers.append(timer)
        self._notify()
        return timer

    def _notify(self) -> None:
        self._wake()

    # -- status and shutdown ----------------------------------------------------------------------

    def report_status(self, level: int, message: str, **values: object) -> None:
        """Publishes a physpose_msgs/NodeStatus on /node_status (levels: NodeStatus.OK, WARN, ERROR, STALE)."""
        if self._status_pub is None:
            self._status_pub = self.create_publisher(NodeStatus, STATUS_TOPIC)
        if self._worst is None or level >= self._worst[0]:
            self._worst = (level, message)
        cls = NodeStatus
        self._status_pub.publish(
            cls(
                header=header(self.now_ns()),
                node=self.fully_qualified_name,
                level=level,
                message=message,
                keys=list(values),
                values=[str(v) for v in values.values()],
            )
        )

    def diagnostic_values(self) -> dict[str, object]:
        """A node's own figures for /diagnostics (fail-safe resets, staleness...); the base has none."""
        return {}

    def publish_diagnostics(self) -> None:
        """One diagnostic_msgs/DiagnosticArray on /diagnostics (every `diagnostics_s` when that is set): the
        node's status (the most severe NodeStatus level and message reported since the last one, else OK),
        the rate of each publisher and subscription over the period (messages/s of the node's clock), the
        messages its subscriptions lost (dropped from full queues, undecodable), its callback errors and
        the node's own values (`diagnostic_values`)."""
        if self._diag_pub is None:
            self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC)
        now = self.now_ns()
        seconds = (now - self._diag_last_ns) / 1e9 if self._diag_last_ns is not None else 0.0
        values: dict[str, object] = {}
        counted: list[tuple[Publisher | Subscription, int, str]] = [
            (p, p.published, "published") for p in self.publishers if p is not self._diag_pub
        ]
        counted += [(s, s.queue.received, "received") for s in self.subscriptions]
        for endpoint, count, kind in counted:
            before = self._diag_counts.get(id(endpoint), 0)
            self._diag_counts[id(endpoint)] = count
            values[f"{endpoint.topic} {kind}/s"] = f"{(count - before) / seconds:.1f}" if seconds > 0 else "n/a"
        for pub in self.publishers:  # same-host shared memory on: how each message went
            if getattr(pub, "_shm", None) is not None:
                values[f"{pub.topic} via shared memory"] = pub.shm_sent
                values[f"{pub.topic} via zenoh"] = pub.zenoh_sent
        for sub in self.subscriptions:
            if getattr(sub, "_shm", None) is not None:
                values[f"{sub.topic} from shared memory"] = sub._shm.received
        dropped, undecodable = self.messages_lost
        values |= {"dropped": dropped, "decode errors": undecodable, "callback errors": self.callback_errors}
        wall, cpu = time.monotonic(), time.process_time()
        if wall > self._diag_cpu[0]:  # the whole process's (every node in it)
            values["process cpu %"] = f"{100 * (cpu - self._diag_cpu[1]) / (wall - self._diag_cpu[0]):.0f}"
            span_ns = (wall - self._diag_cpu[0]) * 1e9  # this node's own: CPU in its callbacks, time busy in them
            values["callback cpu %"] = f"{100 * (self.callback_cpu_ns - self._diag_callbacks[0]) / span_ns:.1f}"
            values["callback busy %"] = f"{100 * (self.callback_wall_ns - self._diag_callbacks[1]) / span_ns:.1f}"
        self._diag_cpu = (wall, cpu)
        self._diag_callbacks = (self.callback_cpu_ns, self.callback_wall_ns)
        if self.context.thread_reporter in (None, self):  # one node per process: its threads' CPU
            self.context.thread_reporter = self
            busiest = sorted(self.context.thread_clock.sample(wall).items(), key=lambda kv: -kv[1])[:8]
            values |= {f"thread {name} cpu %": f"{cpu_pct:.1f}" for name, cpu_pct in busiest}
        values["pid"] = _PID
        try:
            values |= self.diagnostic_values()
        except Exception as err:  # reporting must never be the second failure
            values["diagnostic values"] = f"failed: {type(err).__name__}: {err}"
        level, message = self._worst or (0, "ok")
        self._worst, self._diag_last_ns = None, now
        kv, status = KeyValue, DiagnosticStatus
        entry = status(
            level=int(level),
            name=self.fully_qualified_name,
            message=message,
            hardware_id=_HOSTNAME,
            values=[kv(key=k, value=str(v)) for k, v in values.items()],
        )
        self._diag_pub.publish(DiagnosticArray(header=header(now), status=[entry]))

    def check_subscriptions(self) -> None:
        """Logs and reports on /node_status what the subscriptions lost: messages dropped from a full queue
        (a callback slower than its input) and payloads that could not be decoded. Executors call it as
        they look for work; like SkipCounter, the first loss and every 100th after it are reported.

        A queue of depth 1 ("latest only": LATEST, SENSOR_DATA.with_depth(1), /clock) that drops its older
        message is doing what it was asked, so its drops are only counted (`dropped` in /diagnostics);
        its undecodable payloads are still reported. What a queue drops before the node's first check (a
        live camera's frames, another process's outputs, while this process was still building its nodes and
        loading their models) is counted too, not warned about: what counts is what it drops once running."""
        for sub in self.subscriptions:
            if sub not in self._startup_drops:
                self._startup_drops[sub] = sub.dropped
            counts = (sub.dropped - self._startup_drops[sub], sub.decode_errors)
            before = self._lost.get(sub, (0, 0))
            if counts == before:
                continue
            self._lost[sub] = counts
            drops_matter = sub.qos.depth > 1 and throttle(before[0], counts[0])
            if not (drops_matter or throttle(before[1], counts[1])):
                continue
            dropped, undecodable = counts
            text = (
                f"subscription {sub.topic} lost messages: {dropped} dropped (queue depth {sub.qos.depth}), "
                f"{undecodable} undecodable"
            )
            if undecodable:
                text += f" (last: {sub.last_decode_error})"
            self._logger.warning("%s", text)
            try:
                self.report_status(
                    1, text, topic=sub.topic, dropped=dropped, decode_errors=undecodable, depth=sub.qos.depth
                )
            except Exception:  # reporting must never be the second failure
                self._logger.debug("could not publish the node status", exc_info=True)

    @property
    def messages_lost(self) -> tuple[int, int]:
        """(dropped from full queues, undecodable) over this node's subscriptions."""
        subs = self.subscriptions
        return sum(s.dropped for s in subs), sum(s.decode_errors for s in subs)

    def handle_callback_error(self, where: str, err: BaseException) -> None:
        """Logs a failed callback, counts it, and reports it; the node and its process go on."""
        self.callback_errors += 1
        self._logger.error("%s failed: %s: %s", where, type(err).__name__, err, exc_info=self.callback_errors <= 3)
        try:
            self.report_status(2, f"{where} failed: {type(err).__name__}: {err}", errors=self.callback_errors)
        except Exception:  # reporting must never be the second failure
            self._logger.debug("could not publish the node status", exc_info=True)

    def destroy_node(self) -> None:
        """Undeclares every publisher, subscription and the node itself. Called once at shutdown."""
        if self.context.thread_reporter is self:
            self.context.thread_reporter = None
        for timer in self.timers:
            timer.cancel()
        self._handle.close()
        self.subscriptions.clear()
        self.publishers.clear()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.fully_qualified_name}>"


def params_of(node_class: type[Node]) -> list[ParameterDescriptor]:
    """What `physpose run <node> --help` lists: use_sim_time and the node's Params fields."""
    found = [USE_SIM_TIME_PARAM, DIAGNOSTICS_PARAM]
    if node_class.Params is not None and dataclasses.is_dataclass(node_class.Params):
        found += describe_parameters(node_class.Params)
    return found


def throttle(before: int, after: int) -> bool:
    """The one throttle of every node's warnings: a count is reported when it first becomes non-zero and
    each time it passes a multiple of 100 (from `before` to `after`)."""
    return after > before and (before == 0 or after // 100 > before // 100)


class SkipCounter(dict[str, int]):
    """Inputs a node could not use, counted by reason; the first of each reason and every 100th after
    it are logged and reported on /node_status (the one throttle of every node). A dict of the counts."""

    def __init__(self, node: Node, what: str = "skipped frame") -> None:
        super().__init__()
        self._node = node
        self._what = what

    def __missing__(self, reason: str) -> int:
        return 0  # like a Counter: a reason never seen counts 0

    def count(self, reason: str, detail: object) -> int:
        n = self[reason] = self[reason] + 1
        if throttle(n - 1, n):
            self._node.get_logger().warning("%s (%s, %d so far): %s", self._what, reason, n, detail)
            self._node.report_status(1, f"{self._what} ({reason}): {detail}", reason=reason, count=n)
        return n
