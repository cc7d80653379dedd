"""Camera nodes: OpenCV (V4L2, video files, streams), Luxonis OAK, an image folder, and a JPEG decoder.

Every camera publishes `image_raw` (sensor_msgs/Image), `camera_info` (from a ROS camera_info YAML,
or all zeros when uncalibrated, as camera_info_manager does) with the same stamp and frame_id, and
optionally `image_raw/compressed` (JPEG). Names are relative, so a launch namespace gives each camera
its own topics.

Stamps: live frames carry the time they arrived (the node clock just after the grab); an OAK frame
carries the device's capture time. A video file plays at its own pace: a frame is stamped with the
time the file was opened plus its position in the file (its container timestamp, or frame number /
fps when `fps` is set), and is published at that moment, so stamps are evenly spaced and match
arrival. On `loop` the timeline continues, one frame period after the last frame. Under use_sim_time
the anchor is the simulated clock at that moment (replaying a bag is the player's job, not this node's).

Sources run on their own thread (a capture blocks); a live source that drops is reopened with
exponential backoff and reported on /node_status, instead of ending the node.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from physpose.calibration import CalibrationError, CameraCalibration, camera_info_message, read_camera_info
from physpose.calibration import resolve_camera_info_url as _resolve_url
from physpose.camera import (
    IMAGE_PATTERNS,
    Backoff,
    CameraError,
    CaptureSettings,
    OakSettings,
    OakSource,
    OpenCVSource,
    list_images,
    parse_source,
    read_image,
)
from physpose.interfaces import (
    InterfaceError,
    compress,
    decompress,
    fill_image,
    from_cv,
    image_from_array,
    ns_from_time,
)
from physpose.interfaces.images import CV_ENCODINGS
from physpose.interfaces.messages import CameraInfo, CompressedImage, Image
from physpose.interfaces.status import ERROR, OK, WARN
from physpose.node import Node, NodeOptions, ParameterError, param, throttle
from physpose.qos import DEFAULT, SENSOR_DATA

__all__ = ["ImageDecoder", "ImageFolder", "OakCamera", "OpenCVCamera"]


@dataclass
class OutputParams:
    """What every camera node publishes, and how."""

    frame_id: str = param("camera", "frame_id of the images and camera_info (the camera's optical frame)")
    encoding: str = param("bgr8", "encoding of image_raw", choices=CV_ENCODINGS)
    camera_info_url: str = param(
        "", "camera_info YAML: a path, file:///path or package://physpose/calibration/x.yaml ('' = uncalibrated)"
    )
    compressed: bool = param(False, "also publish image_raw/compressed (sensor_msgs/CompressedImage, JPEG)")
    jpeg_quality: int = param(90, "JPEG quality of image_raw/compressed", low=1, high=100)
    publish_raw: bool = param(True, "publish image_raw (false: only the compressed stream, to save bandwidth)")
    best_effort: bool = param(True, "publish best effort (sensor data QoS: drop rather than block) or reliable")


class ImageOutputs:
    """The publishers of one camera: image_raw, image_raw/compressed and camera_info, all stamped alike."""

    def __init__(self, node: Node, p: OutputParams, calibration: CameraCalibration | None = None) -> None:
        if not (p.publish_raw or p.compressed):
            raise ParameterError("parameter publish_raw:=false needs compressed:=true, or nothing would be published")
        self.node, self.p = node, p
        qos = SENSOR_DATA if p.best_effort else DEFAULT
        if calibration is None and p.camera_info_url:
            path = _resolve_url(p.camera_info_url)
            calibration = read_camera_info(path)
        self.calibration = calibration
        self._raw = node.create_publisher(Image, "image_raw", qos) if p.publish_raw else None
        self._jpeg = node.create_publisher(CompressedImage, "image_raw/compressed", qos) if p.compressed else None
        self._info = node.create_publisher(CameraInfo, "camera_info", qos)
        self._info_size: tuple[int, int] | None = None
        self._info_ok = True
        self.published = 0

    def _camera_info(self, width: int, height: int, stamp_ns: int) -> Any | None:
        if self._info_size != (width, height):
            self._info_size = (width, height)
            self._info_ok = True
            if self.calibration is not None:
                try:
                    self.calibration.scaled(width, height)
                except CalibrationError as err:
                    self._info_ok = False
                    self.node.get_logger().error("camera_info not published: %s", err)
                    self.node.report_status(ERROR, f"camera_info not published: {err}")
        if not self._info_ok:
            return None
        return camera_info_message(self.calibration, width, height, stamp_ns, self.p.frame_id)

    def publish(self, frame: np.ndarray, stamp_ns: int) -> None:
        """Publishes one OpenCV frame (BGR or mono) on every enabled topic with `stamp_ns`."""
        image = from_cv(frame, self.p.encoding)
        frame_id = self.p.frame_id
        if self._raw is not None:
            self._raw.publish(image_from_array(image, self.p.encoding, stamp_ns, frame_id))
        if self._jpeg is not None:
            self._jpeg.publish(compress(image, self.p.encoding, stamp_ns, frame_id, quality=self.p.jpeg_quality))
        info = self._camera_info(image.shape[1], image.shape[0], stamp_ns)
        if info is not None:
            self._info.publish(info)
        self.published += 1


class CaptureThread:
    """Runs `loop` on a daemon thread; `stop()` asks it to end and waits a little."""

    def __init__(self, name: str, loop: Any) -> None:
        self.stopping = threading.Event()
        self.finished = threading.Event()
        self._loop = loop
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        try:
            self._loop()
        finally:
            self.finished.set()

    def stop(self, timeout_s: float) -> bool:
        """True when the thread ended within `timeout_s` (a blocked capture may not)."""
        self.stopping.set()
        self._thread.join(timeout=timeout_s)
        return not self._thread.is_alive()


@dataclass
class _OpenCVCameraSource:
    source: str = param("0", "V4L2 device index or /dev/video path, a video file, or an rtsp:// or http:// URL")
    width: int = param(
        0,
        "image width: asked of a device, frames of another size are resized (give both or neither)",
        low=1,
        special={0: "as delivered"},
    )
    height: int = param(0, "image height (give both or neither)", low=1, special={0: "as delivered"})
    fps: float = param(
        0.0,
        "frame rate asked of a device; for a video file, plays at this rate",
        above=0.0,
        special={0.0: "the device's or the file's own"},
    )
    fourcc: str = param("", "pixel format asked of a V4L2 device, e.g. MJPG or YUYV ('' = the device's default)")
    loop: bool = param(False, "video files: start over at the end (the stamps keep increasing)")
    timeout_s: float = param(
        5.0, "live sources: seconds without a frame (or to connect) before it counts as lost", above=0.0
    )
    reconnect_min_s: float = param(
        0.5, "first wait before reopening a lost live source; doubles each failure", above=0.0
    )
    reconnect_max_s: float = param(10.0, "longest wait between reopening attempts", above=0.0)


@dataclass
class OpenCVCameraParams(OutputParams, _OpenCVCameraSource):
    """The source's parameters first, then the outputs' (dataclass fields follow the reverse MRO)."""


class OpenCVCamera(Node):
    """Publishes frames from a V4L2 camera, a video file or a network stream (OpenCV VideoCapture)."""

    Params = OpenCVCameraParams
    params: OpenCVCameraParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("camera", options)
        p = self.params
        self.spec = parse_source(p.source)
        settings = CaptureSettings(p.width, p.height, p.fps, p.fourcc, p.loop, p.timeout_s)
        self.backoff = Backoff(p.reconnect_min_s, p.reconnect_max_s)
        self.outputs = ImageOutputs(self, p)
        self.source = OpenCVSource(self.spec, settings, clock=self.now_ns)
        self.source.open()  # a missing device or file ends the node here, with CameraError's one sentence
        self.reconnects = 0
        self.dropped = 0  # frames that could not be published (conversion or publish failure)
        self.get_logger().info(
            "%s open: %dx%d%s",
            self.spec.describe(),
            *self.source.native_size,
            f", resized to {p.width}x{p.height}" if p.width and (p.width, p.height) != self.source.native_size else "",
        )
        self.capture = CaptureThread(f"camera{self.fully_qualified_name}", self._capture_loop)
        self.capture.start()

    @property
    def finished(self) -> threading.Event:
        """Set when a video file has ended (without loop), or the node is shutting down."""
        return self.capture.finished

    def _publish(self, image: np.ndarray, stamp_ns: int) -> None:
        try:
            self.outputs.publish(image, stamp_ns)
        except (CameraError, InterfaceError) as err:
            self.dropped += 1
            if throttle(self.dropped - 1, self.dropped):
                self.get_logger().warning("frame %d not published: %s", self.dropped, err)
                self.report_status(WARN, f"frame not published: {err}", dropped=self.dropped)

    def _capture_loop(self) -> None:
        stop = self.capture.stopping
        start_wall = self.now_ns()
        start_mono = time.monotonic_ns()
        while not stop.is_set():
            try:
                frame = self.source.read()
            except CameraError as err:
                if not self.spec.live:
                    self.get_logger().error("%s", err)
                    self.report_status(ERROR, str(err))
                    return
                if not self._reconnect(err):
                    return
                continue
            if frame is None:
                self.get_logger().info("end of %s after %d frames", self.spec.describe(), self.outputs.published)
                self.report_status(OK, "end of video file", frames=self.outputs.published)
                return
            if frame.stamp_ns is not None:
                stamp = frame.stamp_ns
            else:  # a video file: paced on its own timeline, anchored to the time it was opened
                media = frame.media_ns or 0
                delay_ns = start_mono + media - time.monotonic_ns()
                if delay_ns > 0 and stop.wait(delay_ns / 1e9):
                    return
                stamp = start_wall + media
            self._publish(frame.image, stamp)

    def _reconnect(self, err: CameraError) -> bool:
        """Reopens a lost live source with backoff until it works (True) or the node stops (False)."""
        stop = self.capture.stopping
        self.source.close()
        self.get_logger().warning("%s; reopening", err)
        self.report_status(WARN, f"{err}; reopening", source=self.spec.target)
        self.backoff.reset()
        while True:
            delay = self.backoff.next_delay()
            if stop.wait(delay):
                return False
            try:
                self.source.open()
            except CameraError as again:
                level = ERROR if self.backoff.attempts >= 3 else WARN
                self.report_status(
                    level,
                    f"still lost: {again}",
                    attempts=self.backoff.attempts,
                    next_try_s=f"{min(delay * 2, self.params.reconnect_max_s):g}",
                )
                continue
            self.reconnects += 1
            self.get_logger().info("%s reopened after %d attempts", self.spec.describe(), self.backoff.attempts)
            self.report_status(OK, "reconnected", attempts=self.backoff.attempts, reconnects=self.reconnects)
            return True

    def destroy_node(self) -> None:
        if self.capture.stop(self.params.timeout_s + 1.0):
            self.source.close()  # never release a capture another thread may still be reading
        super().destroy_node()


@dataclass
class _OakCameraSource:
    device_id: str = param("", "OAK device id (MX id) or IP address ('' = the first device found)")
    width: int = param(640, "RGB image width", low=1)
    height: int = param(480, "RGB image height", low=1)
    fps: float = param(30.0, "frame rate", above=0.0)
    depth: bool = param(False, "also publish depth/image_raw (16UC1, millimetres) aligned to the RGB image")
    search_timeout_s: float = param(
        1.0, "seconds depthai may search for devices (DEPTHAI_SEARCH_TIMEOUT overrides)", above=0.0
    )


@dataclass
class OakCameraParams(OutputParams, _OakCameraSource):
    """The source's parameters first, then the outputs' (dataclass fields follow the reverse MRO)."""


class OakCamera(Node):
    """Publishes RGB (and aligned stereo depth) from a Luxonis OAK camera; camera_info from the device's
    factory calibration unless camera_info_url names a file."""

    Params = OakCameraParams
    params: OakCameraParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("oak", options)
        p = self.params
        self.source = OakSource(OakSettings(p.device_id, p.width, p.height, p.fps, p.depth, p.search_timeout_s))
        self.source.open()  # no device: CameraError within a few seconds
        try:
            calibration = None if p.camera_info_url else self.source.calibration()
            self.outputs = ImageOutputs(self, p, calibration)
            qos = SENSOR_DATA if p.best_effort else DEFAULT
            self._depth = self.create_publisher(Image, "depth/image_raw", qos) if p.depth else None
            self._depth_info = self.create_publisher(CameraInfo, "depth/camera_info", qos) if p.depth else None
        except Exception:
            self.source.close()
            raise
        self.capture = CaptureThread(f"oak{self.fully_qualified_name}", self._capture_loop)
        self.capture.start()

    def _capture_loop(self) -> None:
        stop = self.capture.stopping
        while not stop.is_set():
            try:
                frame = self.source.read()
            except CameraError as err:
                self.get_logger().error("%s", err)
                self.report_status(ERROR, str(err))
                return  # a respawning launch entry reconnects: depthai cannot reopen a lost device in place
            stamp = frame.stamp_ns if frame.stamp_ns is not None else self.now_ns()
            self.outputs.publish(frame.image, stamp)
            if frame.depth is not None and self._depth is not None and self._depth_info is not None:
                self._depth.publish(image_from_array(frame.depth, "16UC1", stamp, self.params.frame_id))
                h, w = frame.depth.shape[:2]
                self._depth_info.publish(
                    camera_info_message(self.outputs.calibration, w, h, stamp, self.params.frame_id)
                )

    def destroy_node(self) -> None:
        if self.capture.stop(3.0):
            self.source.close()
        super().destroy_node()


@dataclass
class _ImageFolderSource:
    path: str = param("", "folder of images, played in natural name order (frame_2 before frame_10)")
    patterns: list[str] = param(list(IMAGE_PATTERNS), "file name patterns to play (case-insensitive)")
    rate_hz: float = param(
        10.0, "images published per second (on the node clock: follows /clock in sim time)", above=0.0
    )
    loop: bool = param(False, "start over after the last image")
    width: int = param(0, "resize every image to this width (give both or neither)", low=1, special={0: "as stored"})
    height: int = param(0, "resize every image to this height", low=1, special={0: "as stored"})


@dataclass
class ImageFolderParams(OutputParams, _ImageFolderSource):
    """The source's parameters first, then the outputs' (dataclass fields follow the reverse MRO)."""


class ImageFolder(Node):
    """Replays a folder of images as a camera; unreadable files are skipped and reported."""

    Params = ImageFolderParams
    params: ImageFolderParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("image_folder", options)
        p = self.params
        if not p.path:
            raise ParameterError("parameter path: give the folder to play")
        if (p.width == 0) != (p.height == 0):
            raise ParameterError(
                f"parameters width and height must both be 0 or both positive (got {p.width}x{p.height})"
            )
        self.files = list_images(p.path, p.patterns)
        self.outputs = ImageOutputs(self, p)
        self.position = 0
        self.skipped: list[str] = []
        self.finished = threading.Event()
        self.get_logger().info("%d images in %s", len(self.files), p.path)
        self._timer = self.create_timer(1.0 / p.rate_hz, self._tick)

    def _tick(self) -> None:
        p = self.params
        if self.position >= len(self.files):
            if not p.loop or len(self.skipped) >= len(self.files):
                self._timer.cancel()
                self.finished.set()
                self.report_status(OK, "end of image folder", images=self.outputs.published, skipped=len(self.skipped))
                return
            self.position = 0
            self.skipped.clear()
        path = self.files[self.position]
        self.position += 1
        try:
            image = read_image(path)
            if p.width and (image.shape[1], image.shape[0]) != (p.width, p.height):
                image = np.asarray(cv2.resize(image, (p.width, p.height), interpolation=cv2.INTER_AREA), np.uint8)
            self.outputs.publish(image, self.now_ns())
        except (CameraError, InterfaceError) as err:
            self.skipped.append(path.name)
            self.get_logger().warning("skipping %s", err)
            self.report_status(WARN, f"skipped {path.name}: {err}", skipped=len(self.skipped))


@dataclass
class ImageDecoderParams:
    encoding: str = param(
        "", "output encoding", choices=CV_ENCODINGS, special={"": "the sender's, from the format string"}
    )
    best_effort: bool = param(True, "publish best effort (sensor data QoS) or reliable")


class ImageDecoder(Node):
    """Decodes `image_raw/compressed` (sensor_msgs/CompressedImage, JPEG or PNG) into `image` (sensor_msgs/Image).

    Undecodable messages are counted, logged and reported on /node_status, never fatal."""

    Params = ImageDecoderParams
    params: ImageDecoderParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("image_decoder", options)
        p = self.params
        self.decoded = 0
        self.loaned = 0  # of them, published as loans in shared memory
        self.failed = 0
        # its input first: a graph that shows `image` also shows that it comes from a compressed topic
        self.create_subscription(CompressedImage, "image_raw/compressed", self._on_image, SENSOR_DATA)
        qos = SENSOR_DATA if p.best_effort else DEFAULT
        self._pub = self.create_publisher(Image, "image", qos)

    def _on_image(self, msg: CompressedImage) -> None:
        try:
            image, encoding = decompress(msg, self.params.encoding)
            stamp = ns_from_time(msg.header.stamp)
            if self._pub.can_loan:  # another process reads it from shared memory: the pixels go straight there
                with self._pub.borrow_loaned_message(image.nbytes) as loan:
                    fill_image(loan.msg, image, encoding, stamp, msg.header.frame_id)
                    self._pub.publish_loaned(loan)
                    self.loaned += 1
            else:
                self._pub.publish(image_from_array(image, encoding, stamp, msg.header.frame_id))
        except (CameraError, InterfaceError) as err:
            self.failed += 1
            self.get_logger().warning("cannot decode a compressed image: %s", err)
            self.report_status(WARN, f"undecodable compressed image: {err}", failed=self.failed)
            return
        self.decoded += 1

    def diagnostic_values(self) -> dict[str, object]:
        return {"decoded": self.decoded, "loaned": self.loaned, "undecodable": self.failed}
