"""2D human keypoints from ONNX pose models: model cards, preprocessing, output decoders.

`OnnxModel(path)` loads a model through its card (models/README.md) and checks one against the other;
`KeypointEstimator(pose, detector)` turns RGB images into people (keypoints, boxes, scores, track ids);
`BodyMap` maps COCO-style keypoints onto the humanoid's 15 bodies.
"""

from physpose.keypoints.card import DECODERS, DecoderSpec, InputSpec, KeypointsCard, card_path_for, load_card
from physpose.keypoints.decoders import (
    Detections,
    decode_boxes,
    decode_heatmap,
    decode_simcc,
    decode_yolo,
    decode_yolo_pose,
    nms,
)
from physpose.keypoints.errors import KeypointsError
from physpose.keypoints.estimator import EstimatorConfig, KeypointEstimator, PoseResult, StageTimes, describe
from physpose.keypoints.model import OnnxModel
from physpose.keypoints.preprocess import CropTransform, crop_for_box, letterbox, make_input
from physpose.keypoints.skeleton import BODY_SOURCES, COCO_17, HUMANOID_BODIES, KEYPOINT_SETS, BodyMap
from physpose.keypoints.tracker import Tracker

__all__ = [
    "BODY_SOURCES",
    "COCO_17",
    "DECODERS",
    "HUMANOID_BODIES",
    "KEYPOINT_SETS",
    "BodyMap",
    "CropTransform",
    "DecoderSpec",
    "Detections",
    "EstimatorConfig",
    "InputSpec",
    "KeypointEstimator",
    "KeypointsCard",
    "KeypointsError",
    "OnnxModel",
    "PoseResult",
    "StageTimes",
    "Tracker",
    "card_path_for",
    "crop_for_box",
    "decode_boxes",
    "decode_heatmap",
    "decode_simcc",
    "decode_yolo",
    "decode_yolo_pose",
    "describe",
    "letterbox",
    "load_card",
    "make_input",
    "nms",
]
