"""Model cards checked at load: a missing file, a wrong hash, a wrong input shape are each one clear error."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from tiny_models import constant_model, heatmap_model, pose_card, save, simcc_model

from physpose.keypoints import COCO_17, KeypointsError, OnnxModel, load_card


@pytest.fixture
def heatmap(tmp_path: Path) -> Path:
    return save(heatmap_model(), tmp_path, "pose", pose_card({"type": "heatmap"}))


def edit_card(model: Path, **changes: Any) -> None:
    card = model.with_suffix(".yaml")
    data = yaml.safe_load(card.read_text())
    for key, value in changes.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    card.write_text(yaml.safe_dump(data))


def test_a_good_card_loads_with_its_defaults(heatmap: Path) -> None:
    model = OnnxModel(heatmap)
    card = model.card
    assert card.model_path == heatmap.resolve() and card.path == heatmap.with_suffix(".yaml")
    assert card.keypoints == COCO_17 and card.decoder.type == "heatmap" and card.top_down
    assert (card.input.width, card.input.height, card.input.layout, card.input.channels) == (192, 256, "NCHW", "RGB")
    assert card.crop_padding == 1.25 and card.licence == "Apache-2.0"
    assert model.input_name == "input" and model.output_names == ["heatmaps"] and not model.batch_fixed
    assert OnnxModel(heatmap.with_suffix(".yaml")).card == card  # the card path works as well


def test_missing_card(tmp_path: Path) -> None:
    path = tmp_path / "nocard.onnx"
    path.write_bytes(heatmap_model().SerializeToString())
    with pytest.raises(KeypointsError, match=r"model card .*nocard.yaml not found: every model needs a card"):
        OnnxModel(path)


def test_missing_model_file(heatmap: Path) -> None:
    heatmap.unlink()
    with pytest.raises(KeypointsError, match=r"model file .*pose.onnx \(named by model card .*pose.yaml\) not found"):
        OnnxModel(heatmap)


def test_wrong_hash(heatmap: Path) -> None:
    edit_card(heatmap, sha256="0" * 64)
    with pytest.raises(KeypointsError, match=r"has sha256 [0-9a-f]{64}, but its card .* says 0{64}"):
        OnnxModel(heatmap)


def test_a_replaced_model_file_fails_the_hash(heatmap: Path) -> None:
    heatmap.write_bytes(simcc_model().SerializeToString())
    with pytest.raises(KeypointsError, match="a different or damaged file"):
        OnnxModel(heatmap)


def test_wrong_input_shape(tmp_path: Path) -> None:
    path = save(heatmap_model(96, 128), tmp_path, "small", pose_card({"type": "heatmap"}, width=192, height=256))
    with pytest.raises(
        KeypointsError, match=r"input 'input' has shape \['batch', 3, 128, 96\]; the card says NCHW \[N, 3, 256, 192\]"
    ):
        OnnxModel(path)


def test_wrong_layout(tmp_path: Path) -> None:
    card = pose_card({"type": "heatmap"})
    card["input"]["layout"] = "NHWC"
    path = save(heatmap_model(), tmp_path, "nhwc", card)
    with pytest.raises(KeypointsError, match=r"the card says NHWC \[N, 256, 192, 3\]"):
        OnnxModel(path)


def test_keypoint_count_must_match_the_output(tmp_path: Path) -> None:
    card = pose_card({"type": "heatmap"})
    card["keypoints"] = list(COCO_17[:13])
    path = save(heatmap_model(), tmp_path, "thirteen", card)
    with pytest.raises(KeypointsError, match=r"output 'heatmaps' has shape .*the card's 13 keypoints need"):
        OnnxModel(path)


def test_decoder_output_names_and_count_are_checked(tmp_path: Path) -> None:
    path = save(simcc_model(), tmp_path, "simcc", pose_card({"type": "simcc", "outputs": ["simcc_x", "x_simcc"]}))
    with pytest.raises(KeypointsError, match=r"no output 'x_simcc' \(outputs: simcc_x, simcc_y\)"):
        OnnxModel(path)
    path = save(heatmap_model(), tmp_path, "hm", pose_card({"type": "simcc"}))
    with pytest.raises(KeypointsError, match="the simcc decoder reads 2-2 outputs, the model has 1"):
        OnnxModel(path)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"licence": None}, "licence: is required"),
        ({"license": "MIT"}, "license: unknown key; did you mean 'licence'?"),
        ({"card": 2}, "format version 2 is not supported"),
        ({"sha256": "abc"}, "sha256: must be 64 hex digits"),
        ({"keypoints": "coco18"}, "unknown keypoint set 'coco18'"),
        ({"keypoints": ["nose", "nose"]}, "distinct names"),
        (
            {"decoder": {"type": "heatmaps"}},
            "decoder.type: must be one of heatmap, simcc, yolo_pose, blazepose, yolo, boxes, nanodet, centernet, "
            "blazepose_detector",
        ),
        ({"decoder": {"type": "simcc", "split_ratio": 0}}, "split_ratio: must be positive"),
        ({"input": {"width": 192}}, "input.height: is required"),
        ({"input": {"width": 192, "height": 256, "mean": [1, 2]}}, "input.mean: must be three numbers"),
        ({"input": {"width": 192, "height": 256, "std": [1, 0, 1]}}, "input.std: must be positive"),
        ({"input": {"width": 192, "height": 256, "layout": "CHW"}}, "input.layout: must be one of NCHW, NHWC"),
        ({"input": {"width": "192", "height": 256}}, "input.width: must be int, not '192'"),
        ({"crop_padding": 0.5}, "crop_padding: must be at least 1"),
    ],
)
def test_card_mistakes_name_the_field(heatmap: Path, changes: dict[str, Any], message: str) -> None:
    edit_card(heatmap, **changes)
    with pytest.raises(KeypointsError, match=r"model card .*pose\.yaml: ") as info:
        load_card(heatmap)
    assert message in str(info.value)


def test_unreadable_card(heatmap: Path) -> None:
    heatmap.with_suffix(".yaml").write_text("card: [1\n")
    with pytest.raises(KeypointsError, match="cannot be read"):
        load_card(heatmap)
    heatmap.with_suffix(".yaml").write_text("- 1\n")
    with pytest.raises(KeypointsError, match="must be a mapping"):
        load_card(heatmap)


def test_a_file_that_is_not_onnx(tmp_path: Path) -> None:
    path = tmp_path / "junk.onnx"
    path.write_bytes(b"not a model")
    save_card = pose_card({"type": "heatmap"})
    document = {"card": 1, "sha256": hashlib.sha256(b"not a model").hexdigest(), "origin": "x", "licence": "x"}
    path.with_suffix(".yaml").write_text(yaml.safe_dump({**document, **save_card}))
    with pytest.raises(KeypointsError, match="onnxruntime cannot load"):
        OnnxModel(path)


def test_a_detector_card_has_no_keypoints(tmp_path: Path) -> None:
    card = {"input": {"width": 64, "height": 64}, "decoder": {"type": "yolo"}, "keypoints": "coco17"}
    path = save(constant_model({"output0": np.zeros((1, 6, 8), np.float32)}, 64, 64), tmp_path, "det", card)
    with pytest.raises(KeypointsError, match="a yolo detector has no keypoints"):
        OnnxModel(path)
