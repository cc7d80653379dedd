"""Tiny ONNX pose models built with onnx.helper, whose outputs encode known keypoints, and their cards.

The heatmap and SimCC models really look at the image: keypoint k of a test person is a square dot of
grey level LEVELS[k] on black; the graph finds the centre of the pixels of that grey and encodes it the
way the model family's codec does (a Gaussian on the heatmap grid, or over SimCC bins). A pipeline that
crops, letterboxes, normalizes or maps back wrongly moves or loses the peaks. The YOLO-style models
return constant rows (plus zero times the input, so that the input is consumed) that a test computes
from known source coordinates and a letterbox.

Also imported by benchmarks/vision.py, which times these models.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import yaml
from onnx import TensorProto, helper, numpy_helper

K = 17
LEVELS = np.array([30 + 12 * k for k in range(K)], np.float64)  # 30..222, never the black background
SIGMA = 1.0  # grey levels: a pixel responds on channel k if within about one level of LEVELS[k]
OPSET = 17

# a stick figure in a 120 x 210 box (COCO order; the person's left is the image's right)
PERSON = np.array(
    [
        (60, 0),
        (90, 10),
        (30, 10),
        (120, 25),
        (0, 25),
        (95, 50),
        (25, 50),
        (120, 85),
        (0, 85),
        (120, 125),
        (0, 125),
        (85, 120),
        (35, 120),
        (90, 165),
        (30, 165),
        (90, 210),
        (30, 210),
    ],
    np.float64,
)


def person_at(u: float, v: float) -> np.ndarray:
    """The (17, 2) source coordinates of the test person with its box's corner at (u, v)."""
    return PERSON + np.array([u, v])


def draw_people(height: int, width: int, people: list[np.ndarray], dot: int = 13) -> np.ndarray:
    """An (H, W, 3) uint8 RGB image: black, with one grey dot per keypoint of each person (dot pixels within
    dot // 2 of the point, so a point at integer coordinates is the dot's exact centre)."""
    image = np.zeros((height, width, 3), np.uint8)
    half = dot // 2
    for points in people:
        for k, (u, v) in enumerate(np.rint(points).astype(int)):
            image[max(v - half, 0) : max(v + half + 1, 0), max(u - half, 0) : max(u + half + 1, 0)] = int(LEVELS[k])
    return image


def _const(name: str, array: np.ndarray) -> onnx.NodeProto:
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(array, name + "_value"))


def _model(nodes: list[onnx.NodeProto], inputs: list[Any], outputs: list[Any]) -> onnx.ModelProto:
    graph = helper.make_graph(nodes, "tiny", inputs, outputs)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="physpose-tests")
    model.ir_version = 8  # what onnxruntime releases since 1.10 read
    onnx.checker.check_model(model)
    return model


def _image_input(width: int, height: int, batch: str | int = "batch") -> Any:
    return helper.make_tensor_value_info("input", TensorProto.FLOAT, [batch, 3, height, width])


def _centroids(nodes: list[onnx.NodeProto], width: int, height: int) -> tuple[str, str, str]:
    """Nodes turning `input` (N, 3, H, W in [0, 1]) into each keypoint's dot centre and confidence.

    Pixels whose grey is within a level of LEVELS[k] respond on channel k; a 3x3 minimum filter keeps only
    dot interiors (a dot's blurred rim passes through other levels, one pixel wide); the centre is the
    centroid of what is left (N, K, 1, 1), the confidence mass / (mass + 1).
    """
    nodes += [
        helper.make_node("ReduceMean", ["input"], ["grey"], axes=[1], keepdims=1),
        _const("levels", (LEVELS / 255).astype(np.float32).reshape(1, K, 1, 1)),
        helper.make_node("Sub", ["grey", "levels"], ["diff"]),
        helper.make_node("Mul", ["diff", "diff"], ["sq"]),
        _const("gain", np.array(-((255 / SIGMA) ** 2), np.float32)),
        helper.make_node("Mul", ["sq", "gain"], ["exponent"]),
        helper.make_node("Exp", ["exponent"], ["response"]),
        helper.make_node("Neg", ["response"], ["negative"]),
        helper.make_node("MaxPool", ["negative"], ["dilated"], kernel_shape=[3, 3], pads=[1, 1, 1, 1]),
        helper.make_node("Neg", ["dilated"], ["interior"]),
        _const("image_axes", np.array([2, 3], np.int64)),
        helper.make_node("ReduceSum", ["interior", "image_axes"], ["mass"], keepdims=1),
        _const("tiny", np.array(1e-6, np.float32)),
        _const("one", np.array(1.0, np.float32)),
        helper.make_node("Add", ["mass", "tiny"], ["mass_tiny"]),
        helper.make_node("Add", ["mass", "one"], ["mass_one"]),
        helper.make_node("Div", ["mass", "mass_one"], ["confidence"]),
        _const("xs", np.arange(width, dtype=np.float32).reshape(1, 1, 1, width)),
        _const("ys", np.arange(height, dtype=np.float32).reshape(1, 1, height, 1)),
    ]
    for axis in ("x", "y"):
        nodes += [
            helper.make_node("Mul", ["interior", f"{axis}s"], [f"weighted_{axis}"]),
            helper.make_node("ReduceSum", [f"weighted_{axis}", "image_axes"], [f"sum_{axis}"], keepdims=1),
            helper.make_node("Div", [f"sum_{axis}", "mass_tiny"], [f"centre_{axis}"]),
        ]
    return "centre_x", "centre_y", "confidence"


def _gaussian(nodes: list[onnx.NodeProto], name: str, grid: str, centre: str, sigma: float) -> str:
    """exp(-(grid - centre)^2 / (2 sigma^2)) as node `name`."""
    nodes += [
        helper.make_node("Sub", [grid, centre], [f"{name}_d"]),
        helper.make_node("Mul", [f"{name}_d", f"{name}_d"], [f"{name}_sq"]),
        _const(f"{name}_gain", np.array(-1 / (2 * sigma**2), np.float32)),
        helper.make_node("Mul", [f"{name}_sq", f"{name}_gain"], [f"{name}_e"]),
        helper.make_node("Exp", [f"{name}_e"], [name]),
    ]
    return name


def heatmap_model(
    width: int = 192, height: int = 256, nan: bool = False, batch: str | int = "batch"
) -> onnx.ModelProto:
    """(N, 17, H/4, W/4) heatmaps: each keypoint's dot centre encoded as MMPose's MSRA codec does (a
    Gaussian of sigma 2 cells around centre / 4, cell c standing for input pixel 4c), times its confidence.

    nan: the output is the square root of a negative number everywhere (a broken export).
    """
    nodes: list[onnx.NodeProto] = []
    cx, cy, conf = _centroids(nodes, width, height)
    w, h = width // 4, height // 4
    nodes += [
        _const("cells_x", (4 * np.arange(w, dtype=np.float32)).reshape(1, 1, 1, w)),
        _const("cells_y", (4 * np.arange(h, dtype=np.float32)).reshape(1, 1, h, 1)),
    ]
    gx = _gaussian(nodes, "gx", "cells_x", cx, 8.0)
    gy = _gaussian(nodes, "gy", "cells_y", cy, 8.0)
    out = "heatmaps"
    nodes += [
        helper.make_node("Mul", [gx, gy], ["g"]),
        helper.make_node("Mul", ["g", conf], ["scaled" if nan else out]),
    ]
    if nan:
        nodes += [_const("two", np.array(2.0, np.float32)), helper.make_node("Sub", ["scaled", "two"], ["below"])]
        nodes.append(helper.make_node("Sqrt", ["below"], [out]))
    output = helper.make_tensor_value_info(out, TensorProto.FLOAT, [batch, K, h, w])
    return _model(nodes, [_image_input(width, height, batch)], [output])


def simcc_model(width: int = 192, height: int = 256, split_ratio: float = 2.0) -> onnx.ModelProto:
    """RTMPose-shaped outputs simcc_x (N, 17, W*r) and simcc_y (N, 17, H*r): each dot centre encoded as a
    Gaussian (sigma 2 pixels) over bins of 1/r pixel, times its confidence."""
    nodes: list[onnx.NodeProto] = []
    cx, cy, conf = _centroids(nodes, width, height)
    bins_x, bins_y = round(width * split_ratio), round(height * split_ratio)
    nodes += [
        _const("last", np.array([3], np.int64)),
        _const("bins_x", (np.arange(bins_x, dtype=np.float32) / split_ratio).reshape(1, 1, bins_x)),
        _const("bins_y", (np.arange(bins_y, dtype=np.float32) / split_ratio).reshape(1, 1, bins_y)),
        helper.make_node("Squeeze", [cx, "last"], ["cx3"]),
        helper.make_node("Squeeze", [cy, "last"], ["cy3"]),
        helper.make_node("Squeeze", [conf, "last"], ["conf3"]),
    ]
    gx = _gaussian(nodes, "gx", "bins_x", "cx3", 2.0)
    gy = _gaussian(nodes, "gy", "bins_y", "cy3", 2.0)
    nodes += [helper.make_node("Mul", [gx, "conf3"], ["simcc_x"]), helper.make_node("Mul", [gy, "conf3"], ["simcc_y"])]
    outputs = [
        helper.make_tensor_value_info("simcc_x", TensorProto.FLOAT, ["batch", K, bins_x]),
        helper.make_tensor_value_info("simcc_y", TensorProto.FLOAT, ["batch", K, bins_y]),
    ]
    return _model(nodes, [_image_input(width, height)], outputs)


def constant_model(outputs: dict[str, np.ndarray], width: int, height: int, batch: str | int = 1) -> onnx.ModelProto:
    """A model returning fixed arrays (float ones plus 0 x mean(input), so the input is read)."""
    nodes = [
        helper.make_node("ReduceMean", ["input"], ["mean"], keepdims=0),
        _const("zero", np.array(0.0, np.float32)),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
    ]
    infos = []
    for name, array in outputs.items():
        if array.dtype == np.float32:
            nodes += [_const(f"{name}_rows", array), helper.make_node("Add", [f"{name}_rows", "nothing"], [name])]
            infos.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, list(array.shape)))
        else:
            nodes.append(_const(name, array))
            infos.append(helper.make_tensor_value_info(name, TensorProto.INT64, list(array.shape)))
    return _model(nodes, [_image_input(width, height, batch)], infos)


def save(model: onnx.ModelProto, folder: Path, name: str, card: dict[str, Any], *, sha256: str | None = None) -> Path:
    """Writes NAME.onnx and its card NAME.yaml (sha256 computed unless given); returns the .onnx path."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.onnx"
    onnx.save(model, path)
    document = {
        "card": 1,
        "name": name,
        "sha256": sha256 or hashlib.sha256(path.read_bytes()).hexdigest(),
        "origin": "built by tests/keypoints/tiny_models.py",
        "licence": "Apache-2.0",
        **card,
    }
    (folder / f"{name}.yaml").write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def pose_card(decoder: dict[str, Any], width: int = 192, height: int = 256) -> dict[str, Any]:
    """A card for the dot models: RGB in [0, 1] (mean 0, std 255), black padding, COCO-17."""
    return {
        "input": {
            "width": width,
            "height": height,
            "layout": "NCHW",
            "channels": "RGB",
            "mean": [0, 0, 0],
            "std": [255, 255, 255],
            "pad_value": 0,
        },
        "decoder": decoder,
        "keypoints": "coco17",
    }


def detector_card(decoder: dict[str, Any], width: int, height: int) -> dict[str, Any]:
    return {
        "input": {"width": width, "height": height, "mean": [0, 0, 0], "std": [255, 255, 255]},
        "decoder": decoder,
    }


def letterbox_to_input(points: np.ndarray, image_wh: tuple[int, int], input_wh: tuple[int, int]) -> np.ndarray:
    """Where source pixels land in a centred letterbox (pixel centres at integers), written independently
    of physpose.keypoints.preprocess: the scaled image is centred and the rest is padding."""
    scale = min(input_wh[0] / image_wh[0], input_wh[1] / image_wh[1])
    pad = (np.array(input_wh, np.float64) - np.array(image_wh, np.float64) * scale) / 2
    return (points + 0.5) * scale - 0.5 + pad


def build_all(folder: Path) -> dict[str, Path]:
    """Every kind of test model, for the benchmark: name -> .onnx path."""
    rows = np.zeros((1, 5 + 3 * K, 64), np.float32)
    rows[0, :4, 0] = (320, 320, 100, 200)
    rows[0, 4, 0] = 0.9
    rows[0, 5:, 0] = np.column_stack([PERSON + 200, np.full(K, 0.9)]).reshape(-1)
    det = np.zeros((1, 6, 64), np.float32)
    det[0, :5, 0] = (160, 160, 60, 120, 0.9)
    return {
        "heatmap": save(heatmap_model(), folder, "heatmap", pose_card({"type": "heatmap"})),
        "simcc": save(simcc_model(), folder, "simcc", pose_card({"type": "simcc", "split_ratio": 2.0})),
        "yolo_pose": save(
            constant_model({"output0": rows}, 640, 640),
            folder,
            "yolo_pose",
            pose_card({"type": "yolo_pose"}, 640, 640),
        ),
        "yolo": save(
            constant_model({"output0": det}, 320, 320), folder, "yolo", detector_card({"type": "yolo"}, 320, 320)
        ),
    }
