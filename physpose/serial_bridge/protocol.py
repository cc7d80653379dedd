"""Frame types and their payloads (PROTOCOL.md): IMU samples and log lines from the device, heartbeats
both ways, and compact forms of the forecasts for the device (the most likely sample, in millimetres)."""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
import numpy.typing as npt

from physpose.interfaces import ns_from_time
from physpose.interfaces.bodies import HUMANOID_BODIES
from physpose.interfaces.messages import AgentTrajectories, PoseForecast
from physpose.serial_bridge.errors import SerialBridgeError

__all__ = [
    "HUMANOID_BODIES",
    "CompactForecast",
    "CompactTrajectories",
    "FrameType",
    "ImuSample",
    "LogLine",
    "compact_pose_forecast",
    "compact_trajectories",
    "pack_cdr",
    "pack_heartbeat",
    "pack_imu",
    "pack_log",
    "pack_pose_forecast",
    "pack_trajectories",
    "unpack_cdr",
    "unpack_heartbeat",
    "unpack_imu",
    "unpack_log",
    "unpack_pose_forecast",
    "unpack_trajectories",
]


class FrameType(IntEnum):
    HEARTBEAT = 0x01
    POSE_FORECAST = 0x10
    TRAJECTORIES = 0x11
    CDR = 0x12
    IMU = 0x20
    LOG = 0x21


_U64 = struct.Struct("<Q")
_IMU = struct.Struct("<Q10f")
_COMPACT_HEAD = struct.Struct("<qfBBBBf")  # stamp_ns, dt, channel, count, steps, reserved, weight
MM_LIMIT = 32767


def _payload_error(what: str, payload: bytes, expected: str) -> SerialBridgeError:
    return SerialBridgeError(f"{what} payload of {len(payload)} bytes; expected {expected}", "payload")


@dataclass(frozen=True)
class ImuSample:
    time_us: int  # device clock
    accel: tuple[float, float, float]  # m/s^2
    gyro: tuple[float, float, float]  # rad/s
    orientation: tuple[float, float, float, float] | None = None  # w, x, y, z


def pack_imu(sample: ImuSample) -> bytes:
    quat = sample.orientation or (0.0, 0.0, 0.0, 0.0)
    return _IMU.pack(sample.time_us, *sample.accel, *sample.gyro, *quat)


def unpack_imu(payload: bytes) -> ImuSample:
    if len(payload) != _IMU.size:
        raise _payload_error("IMU", payload, f"{_IMU.size}")
    time_us, ax, ay, az, gx, gy, gz, qw, qx, qy, qz = _IMU.unpack(payload)
    values = (ax, ay, az, gx, gy, gz, qw, qx, qy, qz)
    if not all(math.isfinite(v) for v in values):
        raise SerialBridgeError(f"IMU sample at {time_us} us has non-finite values {values}", "nonfinite")
    quat = (qw, qx, qy, qz)
    return ImuSample(time_us, (ax, ay, az), (gx, gy, gz), None if quat == (0.0, 0.0, 0.0, 0.0) else quat)


@dataclass(frozen=True)
class LogLine:
    level: int  # 0 debug, 1 info, 2 warning, 3 error
    text: str


def pack_log(line: LogLine) -> bytes:
    return bytes([line.level & 0xFF]) + line.text.encode()


def unpack_log(payload: bytes) -> LogLine:
    if not payload:
        raise _payload_error("LOG", payload, "at least 1")
    return LogLine(payload[0], payload[1:].decode(errors="replace"))


def pack_heartbeat(time_us: int) -> bytes:
    return _U64.pack(time_us & 0xFFFF_FFFF_FFFF_FFFF)


def unpack_heartbeat(payload: bytes) -> int:
    if len(payload) != _U64.size:
        raise _payload_error("HEARTBEAT", payload, "8")
    return int(_U64.unpack(payload)[0])


def pack_cdr(channel: int, data: bytes | memoryview) -> bytes:
    return bytes([channel & 0xFF]) + bytes(data)


def unpack_cdr(payload: bytes) -> tuple[int, bytes]:
    if not payload:
        raise _payload_error("CDR", payload, "at least 1")
    return payload[0], payload[1:]


def _millimetres(metres: npt.NDArray[np.floating], what: str) -> npt.NDArray[np.int16]:
    if not np.isfinite(metres).all():
        bad = int(np.count_nonzero(~np.isfinite(metres)))
        raise SerialBridgeError(f"{what} has {bad} non-finite positions", "nonfinite")
    mm = np.rint(np.asarray(metres, np.float64) * 1000.0)
    if mm.size and np.abs(mm).max() > MM_LIMIT:
        raise SerialBridgeError(
            f"{what} reaches {np.abs(mm).max() / 1000:.1f} m, past the ±32.767 m of int16 mm", "range"
        )
    return mm.astype("<i2")


def _best_sample(weights: Any, count: int, what: str) -> tuple[int, float]:
    w = np.asarray(weights, np.float64)
    if count == 0 or w.size != count:
        raise SerialBridgeError(f"{what} has {count} samples and {w.size} weights", "payload")
    if not np.isfinite(w).all():
        raise SerialBridgeError(f"{what} has non-finite weights", "nonfinite")
    best = int(np.argmax(w))
    return best, float(w[best])


@dataclass(frozen=True)
class CompactForecast:
    """The most likely sample of a PoseForecast, for a device: positions (T, B, 3) in mm."""

    stamp_ns: int
    dt: float
    channel: int
    weight: float
    bodies: tuple[int, ...]  # indices into HUMANOID_BODIES
    positions_mm: npt.NDArray[np.int16]


def compact_pose_forecast(msg: PoseForecast, channel: int, bodies: Sequence[str], max_steps: int) -> CompactForecast:
    """The highest-weight sample of a physpose_msgs/PoseForecast, for the named bodies, first max_steps steps."""
    s, t, names = int(msg.num_samples), int(msg.num_steps), list(msg.body_names)
    positions = np.asarray(msg.positions, np.float32)
    if positions.size != s * t * len(names) * 3:
        raise SerialBridgeError(
            f"PoseForecast has {positions.size} position values, not {s}x{t}x{len(names)}x3", "payload"
        )
    missing = [b for b in bodies if b not in names or b not in HUMANOID_BODIES]
    if missing:
        raise SerialBridgeError(f"PoseForecast has no body {', '.join(missing)} (it has {', '.join(names)})", "bodies")
    best, weight = _best_sample(msg.weights, s, "PoseForecast")
    steps = min(t, max_steps, 255)
    sample = positions.reshape(s, t, len(names), 3)[best, :steps][:, [names.index(b) for b in bodies]]
    return CompactForecast(
        ns_from_time(msg.header.stamp),
        float(msg.dt),
        channel,
        weight,
        tuple(HUMANOID_BODIES.index(b) for b in bodies),
        _millimetres(sample, "PoseForecast"),
    )


def pack_pose_forecast(c: CompactForecast) -> bytes:
    steps, count = c.positions_mm.shape[:2]
    head = _COMPACT_HEAD.pack(c.stamp_ns, c.dt, c.channel, count, steps, 0, c.weight)
    return head + bytes(c.bodies) + np.ascontiguousarray(c.positions_mm, "<i2").tobytes()


def unpack_pose_forecast(payload: bytes) -> CompactForecast:
    if len(payload) < _COMPACT_HEAD.size:
        raise _payload_error("POSE_FORECAST", payload, f"at least {_COMPACT_HEAD.size}")
    stamp, dt, channel, count, steps, _, weight = _COMPACT_HEAD.unpack_from(payload)
    expected = _COMPACT_HEAD.size + count + 6 * steps * count
    if len(payload) != expected:
        raise _payload_error("POSE_FORECAST", payload, f"{expected} for {count} bodies x {steps} steps")
    bodies = tuple(payload[_COMPACT_HEAD.size : _COMPACT_HEAD.size + count])
    positions = np.frombuffer(payload, "<i2", offset=_COMPACT_HEAD.size + count).reshape(steps, count, 3)
    return CompactForecast(stamp, dt, channel, weight, bodies, positions.copy())


@dataclass(frozen=True)
class CompactTrajectories:
    """The most likely joint sample of AgentTrajectories: positions (A, T, 2) in mm."""

    stamp_ns: int
    dt: float
    channel: int
    weight: float
    agent_ids: tuple[int, ...]
    positions_mm: npt.NDArray[np.int16]


def compact_trajectories(msg: AgentTrajectories, channel: int, max_agents: int, max_steps: int) -> CompactTrajectories:
    """The highest-weight joint sample of a physpose_msgs/AgentTrajectories (first max_agents, max_steps)."""
    s, a, t = int(msg.num_samples), int(msg.num_agents), int(msg.num_steps)
    samples = np.asarray(msg.samples, np.float32)
    if samples.size != s * a * t * 2 or len(msg.agent_ids) != a:
        raise SerialBridgeError(
            f"AgentTrajectories has {samples.size} sample values and {len(msg.agent_ids)} ids for {s}x{a}x{t}x2",
            "payload",
        )
    best, weight = _best_sample(msg.weights, s, "AgentTrajectories")
    agents, steps = min(a, max_agents, 255), min(t, max_steps, 255)
    chosen = samples.reshape(s, a, t, 2)[best, :agents, :steps]
    return CompactTrajectories(
        ns_from_time(msg.forecast_stamp),
        float(msg.dt),
        channel,
        weight,
        tuple(int(i) for i in np.asarray(msg.agent_ids)[:agents]),
        _millimetres(chosen, "AgentTrajectories"),
    )


def pack_trajectories(c: CompactTrajectories) -> bytes:
    agents, steps = c.positions_mm.shape[:2]
    head = _COMPACT_HEAD.pack(c.stamp_ns, c.dt, c.channel, agents, steps, 0, c.weight)
    ids = np.asarray(c.agent_ids, "<u4").tobytes()
    return head + ids + np.ascontiguousarray(c.positions_mm, "<i2").tobytes()


def unpack_trajectories(payload: bytes) -> CompactTrajectories:
    if len(payload) < _COMPACT_HEAD.size:
        raise _payload_error("TRAJECTORIES", payload, f"at least {_COMPACT_HEAD.size}")
    stamp, dt, channel, agents, steps, _, weight = _COMPACT_HEAD.unpack_from(payload)
    expected = _COMPACT_HEAD.size + 4 * agents + 4 * agents * steps
    if len(payload) != expected:
        raise _payload_error("TRAJECTORIES", payload, f"{expected} for {agents} agents x {steps} steps")
    ids = np.frombuffer(payload, "<u4", count=agents, offset=_COMPACT_HEAD.size)
    positions = np.frombuffer(payload, "<i2", offset=_COMPACT_HEAD.size + 4 * agents).reshape(agents, steps, 2)
    return CompactTrajectories(stamp, dt, channel, weight, tuple(int(i) for i in ids), positions.copy())
