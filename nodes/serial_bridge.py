"""The serial bridge: chosen topics to a microcontroller, and what it sends (IMU, log lines) back as messages.

Framing and payloads are physpose/serial_bridge/PROTOCOL.md. The port is polled from a timer (reads
never block), opened when it appears and reopened after it disappears, so the node outlives unplugged
cables and rebooting boards. Frames that fail their checks, messages that cannot be sent in compact
form (NaN, out of range) and writes that time out are counted by reason and logged (the first and every
100th), and the link's state changes go to /node_status.
"""

from __future__ import annotations

import functools
import logging
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from physpose.interfaces import header, msg_class, serialize
from physpose.interfaces.messages import AgentTrajectories, Imu, PoseForecast, Quaternion, String, Vector3
from physpose.interfaces.status import OK, STALE, WARN
from physpose.node import Node, NodeOptions, ParameterError, SkipCounter, param, throttle
from physpose.node.parameters import OFF
from physpose.qos import DEFAULT, LATEST, SENSOR_DATA
from physpose.serial_bridge import (
    MAX_PAYLOAD,
    DeviceClock,
    Frame,
    FrameDecoder,
    FrameType,
    SerialBridgeError,
    SerialLink,
    compact_pose_forecast,
    compact_trajectories,
    encode_frame,
    pack_cdr,
    pack_heartbeat,
    pack_pose_forecast,
    pack_trajectories,
    unpack_imu,
    unpack_log,
)
from physpose.serial_bridge.protocol import HUMANOID_BODIES

__all__ = ["SerialBridge", "SerialBridgeParams"]

POSE_FORECAST = PoseForecast.__msgtype__
TRAJECTORIES = AgentTrajectories.__msgtype__
_LOG_LEVELS = {0: logging.DEBUG, 1: logging.INFO, 2: logging.WARNING, 3: logging.ERROR}


@dataclass
class SerialBridgeParams:
    port: str = param("/dev/ttyACM0", "serial device, or a pyserial URL (loop://, socket://host:port, rfc2217://)")
    baudrate: int = param(921600, "baud rate (ignored by USB CDC-ACM devices)", low=1)
    forward_topics: list[str] = param(["forecast"], "topics sent to the device; a frame's channel is the index here")
    forward_types: list[str] = param(
        [POSE_FORECAST], "their types: PoseForecast and AgentTrajectories go compact (PROTOCOL.md), others as CDR"
    )
    forward_bodies: list[str] = param(
        ["pelvis", "head", "right_hand", "left_hand", "right_foot", "left_foot"],
        "humanoid bodies of a PoseForecast that are sent",
    )
    max_steps: int = param(10, "most forecast steps sent per message", low=1)
    max_agents: int = param(8, "most agents of an AgentTrajectories sent per message", low=1)
    forward_rate_hz: float = param(
        0.0,
        "most frames per second per forwarded topic, the newest kept",
        above=0.0,
        special={0.0: f"{OFF}: every frame"},
    )
    imu_topic: str = param("imu", "topic of the device's IMU samples (sensor_msgs/Imu)")
    imu_frame_id: str = param("imu_link", "frame_id of the IMU messages")
    log_topic: str = param("serial/log", "topic of the device's log lines (std_msgs/String)")
    stamp_source: str = param(
        "device", "device: the device clock mapped onto the host's; host: arrival time", choices=("device", "host")
    )
    poll_hz: float = param(
        200.0, "how often the port is read (and frames sent at forward_rate_hz are flushed)", above=0.0
    )
    reopen_s: float = param(1.0, "seconds between attempts to open a missing or failed port", above=0.0)
    write_timeout_s: float = param(0.02, "longest a write may block before the frame is dropped", above=0.0)
    heartbeat_s: float = param(1.0, "seconds between heartbeats sent to the device", above=0.0, special={0.0: OFF})
    stale_s: float = param(
        3.0, "report STALE when a connected device has sent nothing for this long", above=0.0, special={0.0: OFF}
    )


class SerialBridge(Node):
    """Forwards `forward_topics` to a microcontroller over a serial port (COBS frames with CRC) and publishes
    the IMU samples and log lines it sends on `imu` and `serial/log`."""

    Params = SerialBridgeParams
    params: SerialBridgeParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("serial_bridge", options)
        p = self.params
        if len(p.forward_topics) != len(p.forward_types):
            raise ParameterError(
                f"parameters forward_topics ({len(p.forward_topics)}) and forward_types ({len(p.forward_types)}) "
                "differ in length"
            )
        if len(p.forward_topics) > 256:
            raise ParameterError("parameter forward_topics: at most 256 topics (a frame's channel is one byte)")
        unknown = [b for b in p.forward_bodies if b not in HUMANOID_BODIES]
        if unknown:
            raise ParameterError(
                f"parameter forward_bodies: no body {', '.join(unknown)} (bodies: {', '.join(HUMANOID_BODIES)})"
            )
        self.link = SerialLink(p.port, p.baudrate, p.reopen_s, p.write_timeout_s)
        self.decoder = FrameDecoder()
        self.device_clock = DeviceClock()
        self._imu_cls = Imu
        self._quaternion_cls = Quaternion
        self._vector_cls = Vector3
        self._imu_pub = self.create_publisher(self._imu_cls, p.imu_topic, SENSOR_DATA)
        self._log_cls = String
        self._log_pub = self.create_publisher(self._log_cls, p.log_topic, DEFAULT)
        self._types: list[str] = []
        for channel, (topic, type_name) in enumerate(zip(p.forward_topics, p.forward_types, strict=True)):
            msg_class(type_name)  # an unknown type is an InterfaceError now, not at the first message
            self._types.append(type_name)
            self.create_subscription(type_name, topic, functools.partial(self._on_forward, channel), LATEST)
        self._sequence = 0
        self._pending: dict[int, Any] = {}
        self._last_sent_ns: dict[int, int] = {}
        self._last_heard_ns: int | None = None
        self._last_heartbeat_ns = 0
        self._stale = False
        self._open_warned = False
        self._reported_errors: Counter[str] = Counter()
        self.received: Counter[str] = Counter()  # frames by type name
        self.sent: Counter[str] = Counter()
        self.skipped = SkipCounter(self, "dropped")  # outgoing messages not sent, and incoming frames not used
        self.create_timer(1.0 / p.poll_hz, self._poll)

    # -- counting ---------------------------------------------------------------------------------

    def _check_receive_errors(self) -> None:
        for reason, n in self.decoder.errors.items():
            before = self._reported_errors[reason]
            if throttle(before, n):
                self.get_logger().warning(
                    "bad frames from the device (%s, %d so far): %s", reason, n, self.decoder.last_error
                )
                self.report_status(WARN, f"bad frames ({reason}): {self.decoder.last_error}", reason=reason, count=n)
            self._reported_errors[reason] = n

    # -- the port ---------------------------------------------------------------------------------

    def _poll(self) -> None:
        link = self.link
        was_connected = link.connected
        if link.poll_open():
            self.decoder.reset()
            self._open_warned = False
            self._last_heard_ns = self.now_ns()
            self.get_logger().info("connected to %s", self.params.port)
            self.report_status(OK, f"connected to {self.params.port}", opens=link.state.opens)
            if self.params.heartbeat_s > 0:
                self._send_heartbeat()
        elif not link.connected:
            if not self._open_warned:
                self._open_warned = True
                self.get_logger().warning("%s (retrying every %g s)", link.state.last_error, self.params.reopen_s)
                self.report_status(WARN, link.state.last_error, retry_s=self.params.reopen_s)
            return
        data = link.read()
        if was_connected and not link.connected:
            self._on_lost()
            return
        if data:
            for frame in self.decoder.feed(data):
                self._on_frame(frame)
            self._check_receive_errors()
        self._flush_pending()
        self._keep_alive()

    def _on_lost(self) -> None:
        self._open_warned = True  # this message says it; the retries stay quiet until one succeeds
        self.get_logger().warning("%s (reopening every %g s)", self.link.state.last_error, self.params.reopen_s)
        self.report_status(WARN, self.link.state.last_error, losses=self.link.state.losses)

    def _keep_alive(self) -> None:
        now = self.now_ns()
        p = self.params
        if p.heartbeat_s > 0 and now - self._last_heartbeat_ns >= p.heartbeat_s * 1e9:
            self._send_heartbeat()
        if p.stale_s > 0 and self._last_heard_ns is not None:
            silent = (now - self._last_heard_ns) / 1e9
            if silent > p.stale_s and not self._stale:
                self._stale = True
                self.report_status(STALE, f"nothing from {p.port} for {silent:.1f} s")

    def _send_heartbeat(self) -> None:
        now = self.now_ns()
        self._last_heartbeat_ns = now
        self._send(FrameType.HEARTBEAT, pack_heartbeat(now // 1000))

    def _send(self, frame_type: FrameType, payload: bytes) -> bool:
        try:
            data = encode_frame(frame_type, self._sequence, payload)
        except SerialBridgeError as err:
            self.skipped.count(err.reason, err)
            return False
        if not self.link.connected:
            if frame_type != FrameType.HEARTBEAT:
                self.skipped["not_connected"] += 1
            return False
        was_connected = self.link.connected
        if not self.link.write(data):
            if was_connected and not self.link.connected:
                self._on_lost()
            elif frame_type != FrameType.HEARTBEAT:
                waited = self.params.write_timeout_s
                self.skipped.count("write_timeout", f"{frame_type.name} frame not taken within {waited} s")
            return False
        self._sequence = (self._sequence + 1) & 0xFF
        self.sent[frame_type.name] += 1
        return True

    # -- host to device ---------------------------------------------------------------------------

    def _on_forward(self, channel: int, msg: Any) -> None:  # any forward_types type
        rate = self.params.forward_rate_hz
        if rate > 0 and self.now_ns() - self._last_sent_ns.get(channel, -(10**18)) < 1e9 / rate:
            self._pending[channel] = msg  # the newest waits for its turn; older ones are replaced
            return
        self._forward(channel, msg)

    def _flush_pending(self) -> None:
        if not self._pending:
            return
        period_ns = 1e9 / self.params.forward_rate_hz
        for channel in list(self._pending):
            if self.now_ns() - self._last_sent_ns.get(channel, 0) >= period_ns:
                self._forward(channel, self._pending.pop(channel))

    def _forward(self, channel: int, msg: Any) -> None:
        p = self.params
        type_name = self._types[channel]
        try:
            if type_name == POSE_FORECAST:
                frame_type = FrameType.POSE_FORECAST
                payload = pack_pose_forecast(compact_pose_forecast(msg, channel, p.forward_bodies, p.max_steps))
            elif type_name == TRAJECTORIES:
                frame_type = FrameType.TRAJECTORIES
                payload = pack_trajectories(compact_trajectories(msg, channel, p.max_agents, p.max_steps))
            else:
                frame_type = FrameType.CDR
                payload = pack_cdr(channel, serialize(msg, type_name))
            if len(payload) > MAX_PAYLOAD:
                raise SerialBridgeError(
                    f"{type_name} on channel {channel} needs {len(payload)} bytes, over the {MAX_PAYLOAD}-byte "
                    "payload limit (fewer bodies, steps or agents?)",
                    "too_large",
                )
        except SerialBridgeError as err:
            self.skipped.count(err.reason, err)
            return
        self._last_sent_ns[channel] = self.now_ns()
        self._send(frame_type, payload)

    # -- device to host ---------------------------------------------------------------------------

    def _on_frame(self, frame: Frame) -> None:
        now = self.now_ns()
        self._last_heard_ns = now
        if self._stale:
            self._stale = False
            self.report_status(OK, f"{self.params.port} is talking again")
        try:
            kind = FrameType(frame.type)
        except ValueError:
            self.skipped.count("unknown_type", f"frame type {frame.type:#04x} from the device")
            return
        self.received[kind.name] += 1
        try:
            if kind == FrameType.IMU:
                self._publish_imu(frame.payload, now)
            elif kind == FrameType.LOG:
                line = unpack_log(frame.payload)
                self.get_logger().log(_LOG_LEVELS.get(line.level, logging.INFO), "device: %s", line.text)
                self._log_pub.publish(self._log_cls(data=line.text))
            elif kind != FrameType.HEARTBEAT:
                self.skipped.count("unexpected_type", f"{kind.name} frames go to the device, not from it")
        except SerialBridgeError as err:
            self.skipped.count(err.reason, err)

    def _publish_imu(self, payload: bytes, now_ns: int) -> None:
        sample = unpack_imu(payload)
        device = self.params.stamp_source == "device"
        stamp = self.device_clock.to_host_ns(sample.time_us, now_ns) if device else now_ns
        Quaternion, Vector3 = self._quaternion_cls, self._vector_cls
        orientation_cov = np.zeros(9)
        if sample.orientation is None:
            quat = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
            orientation_cov[0] = -1.0  # REP 145: no orientation estimate
        else:
            w, x, y, z = sample.orientation
            quat = Quaternion(x=x, y=y, z=z, w=w)
        self._imu_pub.publish(
            self._imu_cls(
                header=header(stamp, self.params.imu_frame_id),
                orientation=quat,
                orientation_covariance=orientation_cov,
                angular_velocity=Vector3(x=sample.gyro[0], y=sample.gyro[1], z=sample.gyro[2]),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=Vector3(x=sample.accel[0], y=sample.accel[1], z=sample.accel[2]),
                linear_acceleration_covariance=np.zeros(9),
            )
        )

    def destroy_node(self) -> None:
        self.link.close()
        super().destroy_node()
