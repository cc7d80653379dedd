"""The 2D keypoint node: an ONNX pose model (and optionally a person detector) on every image.

It reads the newest image only (a queue of one): a model slower than the camera skips frames instead of
falling behind. An image it cannot use (empty, an encoding it does not read) or a model output that
cannot be decoded (NaN, wrong shape) is skipped, counted by reason, logged the first time and every
100th, and reported on /node_status; a model that does not match its card stops the node at start.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from physpose.interfaces import ENCODINGS, InterfaceError, header, ns_from_time, to_cv
from physpose.interfaces.messages import Image, Keypoints2D
from physpose.keypoints import (
    BodyMap,
    EstimatorConfig,
    KeypointEstimator,
    KeypointsError,
    OnnxModel,
    PoseResult,
    describe,
)
from physpose.node import Node, NodeOptions, SkipCounter, param
from physpose.node.parameters import OFF
from physpose.qos import SENSOR_DATA
from physpose.resources import share_dir

__all__ = ["KeypointsNode", "KeypointsParams", "resolve_model", "rgb_from_image"]

# the encodings the keypoint models read: integer pictures, colour or grey (to_cv converts them to RGB)
READS = tuple(name for name, enc in ENCODINGS.items() if enc.order and not enc.dtype.endswith("f4"))


@dataclass
class KeypointsParams:
    model: str = param("", "pose model: an .onnx with its card beside it, or the card; also looked up in models/")
    far_model: str = param(
        "",
        "blazepose with a box detector: a lighter landmark model (a card, e.g. models/blazepose/"
        "pose_landmark_lite.yaml) for the people after the near_people tallest ('': the main model for everyone)",
    )
    near_people: int = param(
        EstimatorConfig.near_people, "with far_model: the tallest this many get the main model", low=0
    )
    detector: str = param(
        "", "person detector for a top-down pose model (empty: the crop tracker alone; blazepose: its card's)"
    )
    detect_every: int = param(1, "run the detector every n-th frame, and whenever nobody is being followed", low=1)
    presence_threshold: float = param(
        0.5, "blazepose: least pose presence to keep following a person", low=0.0, high=1.0
    )
    detect_async: bool = param(
        True, "blazepose: detect newcomers on a worker thread while the frame is followed (added a frame later)"
    )
    detector_nice: int = param(
        5,
        "blazepose with detect_async: the detector thread's nice above the node's (Linux; 0: the same); on a"
        " loaded machine the detector then runs later and less often instead of slowing every frame",
        low=0,
        high=19,
    )
    score_threshold: float = param(
        0.3, "least person score (detector score, or mean keypoint confidence)", low=0.0, high=1.0
    )
    keypoint_threshold: float = param(
        0.3, "least confidence of the keypoints a person's box is made from", low=0.0, high=1.0
    )
    iou_threshold: float = param(
        0.45, "overlap above which detections are suppressed and tracks merged", low=0.0, high=1.0
    )
    track_iou: float = param(
        0.3, "least overlap of a person's boxes in consecutive frames to keep its track id", low=0.0, high=1.0
    )
    max_people: int = param(8, "most people per image", low=1)
    reid_similarity: float = param(
        EstimatorConfig.reid_similarity,
        "with a box detector: least colour similarity for a lost person's id to be taken back",
        above=0.0,
        high=1.0,
        special={0.0: OFF},
    )
    measure_overlap: float = param(
        EstimatorConfig.measure_overlap,
        "with a box detector: landmarks move a person's box between detections only while no other box overlaps"
        " it by this IoU",
        above=0.0,
        below=1.0,
        special={1.0: "always"},
    )
    hidden_frames: int = param(
        EstimatorConfig.hidden_frames,
        "with a box detector: frames a person hidden behind a nearer one is still reported where their track coasts",
        low=1,
        special={0: "as long as anyone between detections"},
    )
    threads: int = param(1, "onnxruntime intra-op threads per model", low=1, special={0: "onnxruntime's default"})
    publish_bodies: bool = param(True, "also publish the humanoid's 15 body points on keypoints/bodies")
    report_s: float = param(10.0, "seconds between log lines with rate and per-stage ms", above=0.0, special={0.0: OFF})


def resolve_model(path: str) -> Path:
    """A model path as given, else under the package's models/ folder (or its share folder: models/...)."""
    if not path:
        raise KeypointsError("parameter model is required: the .onnx of a pose model with its card beside it")
    given = Path(path).expanduser()
    if given.exists() or given.with_suffix(".yaml").exists() or given.is_absolute():
        return given
    for packaged in (share_dir() / "models" / path, share_dir() / path):
        if packaged.exists() or packaged.with_suffix(".yaml").exists():
            return packaged
    return given


def rgb_from_image(msg: Image) -> npt.NDArray[np.uint8]:
    """An (H, W, 3) uint8 RGB array of a colour or grey image, or KeypointsError/InterfaceError."""
    if msg.encoding in ENCODINGS and msg.encoding not in READS:
        raise KeypointsError(
            f"encoding {msg.encoding!r} is not an image the keypoint node reads (it reads {', '.join(READS)})"
        )
    return to_cv(msg, "rgb8")


class KeypointsNode(Node):
    """People's 2D keypoints in `image`, from an ONNX pose model described by a model card, published as
    physpose_msgs/Keypoints2D on `keypoints` (and the humanoid's bodies on `keypoints/bodies`)."""

    Params = KeypointsParams
    params: KeypointsParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("keypoints", options)
        p = self.params
        pose = OnnxModel(resolve_model(p.model), p.threads)
        detector = OnnxModel(resolve_model(p.detector), p.threads) if p.detector else None
        if detector is None and pose.card.decoder.detector is not None:
            detector = OnnxModel(pose.card.decoder.detector, p.threads)  # blazepose: the card names its detector
        config = EstimatorConfig(
            score_threshold=p.score_threshold,
            keypoint_threshold=p.keypoint_threshold,
            iou_threshold=p.iou_threshold,
            track_iou=p.track_iou,
            max_people=p.max_people,
            detect_every=p.detect_every,
            presence_threshold=p.presence_threshold,
            detect_async=p.detect_async,
            detector_nice=p.detector_nice,
            near_people=p.near_people,
            reid_similarity=p.reid_similarity,
            measure_overlap=p.measure_overlap,
            hidden_frames=p.hidden_frames,
        )
        far = OnnxModel(resolve_model(p.far_model), p.threads) if p.far_model else None
        self.estimator = KeypointEstimator(pose, detector, config, far)
        self.bodies = BodyMap.for_keypoints(pose.card.keypoints) if p.publish_bodies else None
        self._cls = Keypoints2D
        self._pub = self.create_publisher(self._cls, "keypoints", SENSOR_DATA)
        self._bodies_pub = self.create_publisher(self._cls, "keypoints/bodies", SENSOR_DATA) if self.bodies else None
        self.create_subscription(Image, "image", self._on_image, SENSOR_DATA.with_depth(1))
        self.frames = 0
        self.published = 0
        self.skipped = SkipCounter(self)
        self._window: list[tuple[float, float, float]] = []
        self._counts = (0, 0, 0, 0)  # frames, people, people with keypoints, detector runs since the diagnostics
        if p.report_s > 0:
            self.create_timer(p.report_s, self._report)
        models = describe(pose.card) + (f" with detector {describe(detector.card)}" if detector else "")
        self.get_logger().info("keypoints from %s", models)

    def destroy_node(self) -> None:
        self.estimator.close()
        super().destroy_node()

    def _on_image(self, msg: Image) -> None:
        self.frames += 1
        try:
            image = rgb_from_image(msg)
        except (InterfaceError, KeypointsError) as err:
            self.skipped.count("bad_image", err)
            return
        try:
            result = self.estimator(image)
        except KeypointsError as err:
            self.skipped.count("bad_output", err)
            return
        t = result.times
        self._window.append((t.preprocess_s, t.inference_s, t.decode_s))
        with_keypoints = int((np.nan_to_num(result.keypoints[..., 2]) > 0).any(axis=-1).sum())
        frames, people, landmarked, detected = self._counts
        self._counts = (
            frames + 1,
            people + len(result.scores),
            landmarked + with_keypoints,
            detected + result.detected,
        )
        stamp = ns_from_time(msg.header.stamp)
        self._pub.publish(self._message(result, result.keypoints, self.estimator.keypoint_names, stamp, msg))
        if self.bodies is not None and self._bodies_pub is not None:
            points = self.bodies.apply(result.keypoints)
            self._bodies_pub.publish(self._message(result, points, self.bodies.body_names, stamp, msg))
        self.published += 1

    def _message(
        self, result: PoseResult, points: npt.NDArray[np.float32], names: tuple[str, ...], stamp: int, image: Any
    ) -> Any:
        return self._cls(
            header=header(stamp, image.header.frame_id),
            keypoint_names=list(names),
            num_people=len(result.scores),
            keypoints=np.ascontiguousarray(points, np.float32).reshape(-1),
            boxes=np.ascontiguousarray(result.boxes, np.float32).reshape(-1),
            scores=np.ascontiguousarray(result.scores, np.float32),
            track_ids=np.ascontiguousarray(result.track_ids, np.int32),
            image_width=int(image.width),
            image_height=int(image.height),
        )

    def diagnostic_values(self) -> dict[str, object]:
        """Per frame since the last diagnostics: people reported (with boxes), given keypoints, and the box
        detector's runs merged (0.33 with detect_every 3; less when its thread falls behind on a busy machine)."""
        frames, people, landmarked, detected = self._counts
        self._counts = (0, 0, 0, 0)
        if not frames:
            return {}
        out: dict[str, object] = {
            "people per frame": round(people / frames, 2),
            "with keypoints per frame": round(landmarked / frames, 2),
        }
        if self.estimator.crowd is not None:
            out["detector runs per frame"] = round(detected / frames, 2)
        return out

    def _report(self) -> None:
        window, self._window = self._window, []
        if not window:
            return
        pre, infer, dec = (1000 * float(np.mean(c)) for c in zip(*window, strict=True))
        self.get_logger().info(
            "%.1f frames/s; ms per frame: preprocess %.2f, inference %.2f, decode %.2f (%d frames, %d skipped)",
            len(window) / self.params.report_s,
            pre,
            infer,
            dec,
            self.frames,
            sum(self.skipped.values()),
        )
