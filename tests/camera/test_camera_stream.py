"""A live MJPEG-over-HTTP stream (the format of most IP cameras) that drops and comes back.

The server is a real HTTP server on loopback; OpenCV reads it through FFmpeg. The camera node must
keep running through the outage, report it on /node_status, and resume publishing when it returns.
"""

from __future__ import annotations

import http.server
import socket
import socketserver
import threading
import time
from collections.abc import Iterator

import cv2
import numpy as np
import pytest
from camhelpers import Collector, Spinner, frame_index, frame_pattern
from physpose.nodes.camera import OpenCVCamera

from physpose.interfaces import array_from_image, ns_from_time
from physpose.node import Context, NodeOptions
from physpose.testing import wait_for


class MjpegServer:
    """Serves `per_connection` frames of multipart JPEG per request, then closes; stop()/start() on one port."""

    def __init__(self, per_connection: int) -> None:
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            self.port = int(probe.getsockname()[1])
        self.per_connection = per_connection
        self.served = 0
        self.alive = False
        self._server: socketserver.ThreadingTCPServer | None = None

    def start(self) -> None:
        outer = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                for _ in range(outer.per_connection):
                    if not outer.alive:
                        return  # the camera is switched off: its open connections end too
                    _, jpeg = cv2.imencode(".jpg", frame_pattern(outer.served % 40, 320, 240))
                    part = b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % jpeg.size
                    try:
                        self.wfile.write(part + jpeg.tobytes() + b"\r\n")
                    except OSError:
                        return
                    outer.served += 1
                    time.sleep(1 / 30)

            def log_message(self, *args: object) -> None:
                pass

        self.alive = True
        socketserver.ThreadingTCPServer.allow_reuse_address = True
        self._server = socketserver.ThreadingTCPServer(("127.0.0.1", self.port), Handler)
        self._server.daemon_threads = True
        threading.Thread(target=self._server.serve_forever, daemon=True).start()

    def stop(self) -> None:
        self.alive = False
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/stream.mjpg"


@pytest.fixture
def server() -> Iterator[MjpegServer]:
    srv = MjpegServer(per_connection=10_000)
    srv.start()
    yield srv
    srv.stop()


def test_a_dropped_stream_is_reported_and_reopened_with_backoff(context: Context, server: MjpegServer) -> None:
    got = Collector(context, {"/ip/image_raw": "sensor_msgs/msg/Image", "/node_status": "physpose_msgs/msg/NodeStatus"})
    camera = OpenCVCamera(
        NodeOptions(
            context=context,
            namespace="/ip",
            parameter_overrides={
                "source": server.url,
                "reconnect_min_s": 0.1,
                "reconnect_max_s": 0.4,
                "timeout_s": 2.0,
            },
        )
    )
    spinner = Spinner(camera, got)
    try:
        assert wait_for(lambda: got.count("/ip/image_raw") >= 20, timeout=5), "the first connection's frames"
        server.stop()  # the camera goes away: the open connection has ended, new ones are refused
        statuses = got.messages["/node_status"]
        assert wait_for(
            lambda: any(m.level == 2 and "still lost" in m.message for m in statuses),
            timeout=5,
        ), "an ERROR status after repeated failures"
        before = got.count("/ip/image_raw")
        assert camera.capture.finished.is_set() is False, "the node keeps trying instead of dying"
        assert not any(m.message == "reconnected" for m in statuses)
        server.start()
        assert wait_for(lambda: any(m.message == "reconnected" for m in statuses), timeout=5), "reconnected"
        assert wait_for(lambda: got.count("/ip/image_raw") >= before + 10, timeout=5), "frames after the outage"
    finally:
        spinner.stop()
        camera.destroy_node()
    levels = [(m.level, m.message.split(":")[0]) for m in got.messages["/node_status"]]
    assert levels[0][0] == 1 and "no frame" in got.messages["/node_status"][0].message  # WARN: lost, reopening
    attempts = [
        int(dict(zip(m.keys, m.values, strict=True))["attempts"])
        for m in got.messages["/node_status"]
        if "still lost" in m.message
    ]
    assert attempts[:3] == [1, 2, 3]
    images = got.messages["/ip/image_raw"]
    assert array_from_image(images[0]).shape == (240, 320, 3)
    stamps = [ns_from_time(m.header.stamp) for m in images]
    assert stamps == sorted(stamps), "live stamps are arrival times: increasing across the reconnection"
    assert np.median(np.diff(stamps[:20])) == pytest.approx(1e9 / 30, rel=0.3)
    assert {frame_index(array_from_image(m)) for m in images[:20]} == set(range(20))
    assert camera.reconnects == 1
