"""The serial bridge against real ports: a pty pair standing in for a USB device (unplugged and plugged back in
under a udev-style symlink), and pyserial's loop:// URL."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from physpose.nodes.serial_bridge import SerialBridge

from physpose.interfaces import header, msg_class, ns_from_time
from physpose.node import Context, NodeOptions
from physpose.serial_bridge import (
    FrameDecoder,
    FrameType,
    ImuSample,
    LogLine,
    SerialLink,
    encode_frame,
    pack_imu,
    pack_log,
    reference,
    unpack_pose_forecast,
)
from physpose.serial_bridge.protocol import HUMANOID_BODIES
from physpose.testing import NodeRig


class FakeDevice:
    """The far end of a pty pair, reachable by the bridge through a symlink (like /dev/serial/by-id/...)."""

    def __init__(self, link: Path) -> None:
        self.master, slave = os.openpty()
        os.set_blocking(self.master, False)
        self.path = os.ttyname(slave)
        os.close(slave)  # the bridge opens its own
        if link.is_symlink():
            link.unlink()
        link.symlink_to(self.path)
        self.received = bytearray()
        self.sequence = 0

    def send(self, frame_type: int, payload: bytes) -> None:
        os.write(self.master, encode_frame(frame_type, self.sequence, payload))
        self.sequence += 1

    def read(self) -> bytes:
        try:
            while chunk := os.read(self.master, 65536):
                self.received += chunk
        except (BlockingIOError, OSError):
            pass
        return bytes(self.received)

    def frames(self) -> list[tuple[int, int, bytes]]:
        """What the bridge sent, decoded with the reference decoder."""
        decoded = [reference.decode(chunk) for chunk in self.read().split(b"\x00") if chunk]
        assert all(f is not None for f in decoded), "the bridge sent a frame the reference decoder rejects"
        return [f for f in decoded if f is not None]

    def unplug(self) -> None:
        os.close(self.master)


FORECAST, IMU, LOG = "/forecast", "/imu", "/serial/log"
OUTPUTS = {IMU: "sensor_msgs/msg/Imu", LOG: "std_msgs/msg/String"}


def bridge_rig(context: Context, port: str, **params: Any) -> NodeRig:
    overrides = {"port": port, "reopen_s": 0.05, "poll_hz": 500.0, **params}
    return NodeRig.of(SerialBridge, context, {FORECAST: "physpose_msgs/msg/PoseForecast"}, OUTPUTS, **overrides)


def forecast(stamp_ns: int, value: float = 0.5) -> Any:
    positions = np.full((2, 4, 15, 3), value, np.float32)
    positions[1] = np.arange(4 * 15 * 3, dtype=np.float32).reshape(4, 15, 3) / 100  # the likelier sample
    return msg_class("physpose_msgs/msg/PoseForecast")(
        header=header(stamp_ns, "world"),
        body_names=list(HUMANOID_BODIES),
        num_samples=2,
        num_steps=4,
        dt=0.1,
        positions=positions.reshape(-1),
        weights=np.array([0.3, 0.7], np.float32),
    )


def imu(time_us: int, az: float = 9.81) -> bytes:
    return pack_imu(ImuSample(time_us, (0.1, 0.2, az), (0.01, -0.02, 0.03), (0.0, 0.0, 0.0, 1.0)))


def test_pty_device_both_directions(context: Context, tmp_path: Path) -> None:
    device = FakeDevice(tmp_path / "ttyBRIDGE")
    rig = bridge_rig(context, str(tmp_path / "ttyBRIDGE"), stamp_source="host")
    try:
        rig.spin_until(lambda: rig.node.link.connected)
        device.send(FrameType.IMU, imu(1_000))
        os.write(device.master, b"\x42\x42 line noise \x00")  # damaged bytes between frames
        device.send(FrameType.IMU, imu(2_000, az=9.5))
        device.send(FrameType.LOG, pack_log(LogLine(1, "hello from the board")))
        rig.spin_until(lambda: len(rig.received[IMU]) == 2 and len(rig.received[LOG]) == 1)
        first = rig.received[IMU][0]
        assert first.header.frame_id == "imu_link" and first.linear_acceleration.z == pytest.approx(9.81)
        assert first.angular_velocity.y == pytest.approx(-0.02)
        assert (first.orientation.x, first.orientation.w) == (0.0, 0.0) and first.orientation.z == 1.0  # w x y z
        assert first.orientation_covariance[0] == 0.0
        assert rig.received[IMU][1].linear_acceleration.z == pytest.approx(9.5)
        assert rig.received[LOG][0].data == "hello from the board"
        assert rig.node.decoder.errors["cobs"] + rig.node.decoder.errors["crc"] == 1
        rig.publishers[FORECAST].publish(forecast(42_000_000_000))
        rig.spin_until(lambda: any(f[0] == FrameType.POSE_FORECAST for f in device.frames()))
        (_, _, payload), *_ = [f for f in device.frames() if f[0] == FrameType.POSE_FORECAST]
        compact = unpack_pose_forecast(payload)
        assert compact.stamp_ns == 42_000_000_000 and compact.weight == pytest.approx(0.7)
        default_bodies = ["pelvis", "head", "right_hand", "left_hand", "right_foot", "left_foot"]
        assert compact.bodies == tuple(HUMANOID_BODIES.index(b) for b in default_bodies)
        sent = np.arange(4 * 15 * 3).reshape(4, 15, 3)[:, list(compact.bodies)] * 10  # metres/100 in mm
        np.testing.assert_array_equal(compact.positions_mm, sent)
        assert any(f[0] == FrameType.HEARTBEAT for f in device.frames())
        assert device.read().startswith(b"\x00")  # a delimiter first: the device drops any partial frame
    finally:
        rig.close()
        device.unplug()


def test_unplugged_at_start_then_plugged_then_pulled_and_back(context: Context, tmp_path: Path) -> None:
    link = tmp_path / "ttyUSB-by-id"
    rig = bridge_rig(context, str(link))
    try:
        rig.spin_until(lambda: rig.node.link.state.open_failures >= 3)  # retrying, quietly
        assert rig.node.callback_errors == 0
        warnings = [s for s in rig.statuses if s.level == 1]
        assert len(warnings) == 1 and "cannot open" in warnings[0].message
        device = FakeDevice(link)
        rig.spin_until(lambda: rig.statuses[-1].level == 0)
        assert "connected to" in rig.statuses[-1].message
        device.send(FrameType.IMU, imu(5_000))
        rig.spin_until(lambda: len(rig.received[IMU]) == 1)
        device.unplug()  # the cable is pulled
        link.unlink()
        rig.spin_until(lambda: "lost" in rig.statuses[-1].message)
        assert rig.node.link.state.losses == 1 and not rig.node.link.connected and rig.statuses[-1].level == 1
        rig.publishers[FORECAST].publish(forecast(1))  # nowhere to send it: counted, not raised
        rig.spin_until(lambda: rig.node.skipped["not_connected"] >= 1)
        device = FakeDevice(link)  # plugged back in: a new pty behind the same name
        rig.spin_until(lambda: rig.node.link.connected)
        assert rig.node.link.state.opens == 2
        device.send(FrameType.IMU, imu(6_000))
        rig.spin_until(lambda: len(rig.received[IMU]) == 2)
        assert rig.node.callback_errors == 0
        device.unplug()
    finally:
        rig.close()


def test_stamps_follow_the_device_clock(context: Context, tmp_path: Path) -> None:
    device = FakeDevice(tmp_path / "tty")
    rig = bridge_rig(context, str(tmp_path / "tty"))
    boot_ns = time.time_ns() - 3_000_000_000  # the device booted 3 s ago; its clock counts from then
    try:
        rig.spin_until(lambda: rig.node.link.connected)
        first_us = (time.time_ns() - boot_ns) // 1000
        device.send(FrameType.IMU, imu(first_us))  # one sample, sent at once
        rig.spin_until(lambda: len(rig.received[IMU]) == 1)
        rig.spin_until(lambda: time.time_ns() - boot_ns > (first_us + 60_000) * 1000)  # the device holds 60 ms
        for i in range(5):  # then 400 Hz samples taken 10..20 ms after it, held back and delivered in one burst
            device.send(FrameType.IMU, imu(first_us + 10_000 + 2_500 * i))
        rig.spin_until(lambda: len(rig.received[IMU]) == 6)
        stamps = [ns_from_time(m.header.stamp) for m in rig.received[IMU]]
        assert np.abs(np.diff(stamps[1:]) - 2_500_000).max() < 10_000  # the device's spacing, not the burst's
        assert stamps[1] - stamps[0] == pytest.approx(10_000_000, abs=10_000)
        taken = boot_ns + (first_us + 20_000) * 1000
        assert 0 <= stamps[-1] - taken < 20_000_000  # off by the first sample's latency at most
    finally:
        rig.close()
        device.unplug()


def test_bad_outgoing_messages_are_counted(context: Context, tmp_path: Path) -> None:
    device = FakeDevice(tmp_path / "tty")
    bodies = list(HUMANOID_BODIES)
    rig = bridge_rig(context, str(tmp_path / "tty"), heartbeat_s=0.0, forward_bodies=bodies, max_steps=200)
    try:
        rig.spin_until(lambda: rig.node.link.connected)
        rig.publishers[FORECAST].publish(forecast(1, value=float("nan")))  # NaN only in the sample that is not sent
        rig.spin_until(lambda: rig.node.sent["POSE_FORECAST"] == 1)
        bad = forecast(2)
        bad.positions[:] = np.nan
        rig.publishers[FORECAST].publish(bad)
        rig.spin_until(lambda: rig.node.skipped["nonfinite"] == 1)
        steps = 12
        many = msg_class("physpose_msgs/msg/PoseForecast")(
            header=header(3, "world"),
            body_names=list(HUMANOID_BODIES),
            num_samples=1,
            num_steps=steps,
            dt=0.1,
            positions=np.zeros(steps * 15 * 3, np.float32),
            weights=np.ones(1, np.float32),
        )
        rig.publishers[FORECAST].publish(many)  # 12 steps x 15 bodies x 6 bytes: over the payload limit
        rig.spin_until(lambda: rig.node.skipped["too_large"] == 1)
        rig.spin_until(lambda: len([s for s in rig.statuses if "dropped" in s.message]) == 2)
        assert [f[0] for f in device.frames()] == [FrameType.POSE_FORECAST]
        assert rig.node.callback_errors == 0 and rig.node.sent["POSE_FORECAST"] == 1
        assert all(s.level == 1 for s in rig.statuses if "dropped" in s.message)
    finally:
        rig.close()
        device.unplug()


def test_device_frames_of_the_wrong_kind_are_counted(context: Context, tmp_path: Path) -> None:
    device = FakeDevice(tmp_path / "tty")
    rig = bridge_rig(context, str(tmp_path / "tty"))
    try:
        rig.spin_until(lambda: rig.node.link.connected)
        device.send(0x7E, b"future")  # a type this host does not know
        device.send(FrameType.POSE_FORECAST, b"")  # a type that only goes to the device
        device.send(FrameType.IMU, b"short")
        device.send(FrameType.IMU, imu(1))
        rig.spin_until(lambda: len(rig.received[IMU]) == 1)
        assert rig.node.skipped == {"unknown_type": 1, "unexpected_type": 1, "payload": 1}
    finally:
        rig.close()
        device.unplug()


def test_loop_url_link_round_trip() -> None:
    """pyserial's loop:// port: what is written is read back, through the link and the stream decoder."""
    link = SerialLink("loop://")
    assert link.poll_open() and link.connected
    frames = [encode_frame(FrameType.IMU, i, imu(i)) for i in range(3)]
    for data in (frames[0], b"\xff\xfe", frames[1], frames[2]):  # noise without a delimiter costs frame 1
        assert link.write(data)
    decoder = FrameDecoder()
    got = decoder.feed(link.read())
    assert [f.sequence for f in got] == [0, 2] and sum(decoder.errors.values()) == 1
    assert link.state.bytes_out == link.state.bytes_in == 1 + sum(map(len, frames)) + 2  # 1: the 0x00 on open
    link.close()
    assert link.read() == b"" and not link.write(b"x")


def test_loop_url_bridge_hears_itself(context: Context) -> None:
    rig = bridge_rig(context, "loop://")
    try:
        rig.spin_until(lambda: rig.node.link.connected)
        rig.publishers[FORECAST].publish(forecast(7))
        rig.spin_until(lambda: rig.node.received["HEARTBEAT"] >= 1 and rig.node.skipped["unexpected_type"] == 1)
        assert rig.node.sent["POSE_FORECAST"] == 1 and rig.node.decoder.errors == {}
    finally:
        rig.close()


def test_bad_parameters_are_one_clear_error(context: Context) -> None:
    with pytest.raises(ValueError, match=r"forward_topics \(2\) and forward_types \(1\) differ"):
        SerialBridge(NodeOptions(context=context, parameter_overrides={"forward_topics": ["a", "b"]}))
    with pytest.raises(ValueError, match="forward_bodies: no body left_elbow"):
        SerialBridge(NodeOptions(context=context, parameter_overrides={"forward_bodies": ["left_elbow"]}))
    with pytest.raises(ValueError, match="parameter stamp_source must be one of device, host"):
        SerialBridge(NodeOptions(context=context, parameter_overrides={"stamp_source": "gps"}))


def test_a_port_held_by_another_bridge_is_retried_not_shared(tmp_path: Path) -> None:
    device = FakeDevice(tmp_path / "tty")
    first, second = SerialLink(str(tmp_path / "tty"), reopen_s=0.0), SerialLink(str(tmp_path / "tty"), reopen_s=0.0)
    try:
        assert first.poll_open()
        assert not second.poll_open() and "exclusively lock" in second.state.last_error
        first.close()
        assert second.poll_open()
    finally:
        first.close()
        second.close()
        device.unplug()
