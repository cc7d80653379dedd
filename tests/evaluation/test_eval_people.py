"""`physpose eval tracking` and `physpose eval keypoints`: bad input, and the real photos end to end."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from physpose.cli.main import main
from physpose.evaluation.keypoints import oks
from physpose.evaluation.tracking import half_size_mosaic, iou_distances, mosaic_ground_truth, read_mot
from physpose.resources import share_dir

REAL = Path(os.environ.get("PHYSPOSE_DATA", share_dir().parent / "shared" / "data")) / "real"


def test_iou_distances_and_mot_reading(tmp_path: Path) -> None:
    d = iou_distances(np.array([[0, 0, 10, 10]]), np.array([[0, 0, 10, 10], [5, 0, 10, 10], [50, 50, 5, 5]]), 0.3)
    assert d[0, 0] == pytest.approx(0.0) and d[0, 1] == pytest.approx(1 - 50 / 150) and np.isnan(d[0, 2])
    gt = tmp_path / "gt.txt"
    gt.write_text("1,1,0,0,10,20,1,-1,-1,-1\n1,2,5,5,10,20,0,-1,-1,-1\n2,1,1,0,10,20,1,-1,-1,-1\n")
    rows = read_mot(gt)
    assert sorted(rows) == [1, 2] and rows[1].shape == (1, 5)  # the conf-0 row is an ignored region
    bad = tmp_path / "bad.txt"
    bad.write_text("1,2,3\n")
    with pytest.raises(ValueError, match="at least 6 columns"):
        read_mot(bad)


def test_the_half_size_mosaic_moves_the_ground_truth_with_its_people() -> None:
    """Each of the four copies of a person's box, as mosaic_ground_truth places it, lies on that person in
    half_size_mosaic's image (the mirrored copies included); the boxes are half as tall; ids stay apart."""
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[40:200, 30:70] = (250, 10, 10)  # a red person at x 30-70 (left of the middle: mirroring moves them)
    gt = {1: np.array([[7.0, 30.0, 40.0, 40.0, 160.0]])}  # id, x, y, w, h
    image = half_size_mosaic(rgb)
    moved = mosaic_ground_truth(gt, 320, 240)[1]
    assert image.shape == rgb.shape and len(moved) == 4
    assert sorted(moved[:, 0].astype(int)) == [7, 1_000_007, 2_000_007, 3_000_007]
    for _, x, y, w, h in moved:
        assert (w, h) == (20.0, 80.0)
        inside = image[int(y) + 2 : int(y + h) - 2, int(x) + 2 : int(x + w) - 2]
        assert inside[..., 0].min() > 200 and inside[..., 1].max() < 40  # all red
        assert image[int(y + h / 2), int(x + w) + 4, 0] < 50  # and black just beside it


def test_oks_is_one_on_the_truth_and_falls_with_error() -> None:
    gt = np.zeros((17, 3))
    gt[:, 0], gt[:, 1], gt[:, 2] = np.arange(17) * 10, 50, 2
    assert oks(gt[:, :2], gt, 10000.0) == pytest.approx(1.0)
    assert oks(gt[:, :2] + 5, gt, 10000.0) < oks(gt[:, :2] + 1, gt, 10000.0) < 1.0


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["tracking", "--mot", "nope.txt", "--video", "nope.mp4"], "--mot nope.txt: no such file"),
        (["tracking", "--mot", "a", "b", "--video", "c"], "give one ground truth per video"),
        (["keypoints", "--coco", "nope.json", "--images", "."], "--coco nope.json: no such file"),
    ],
)
def test_bad_input_is_one_error_line(args: list[str], expected: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", *args]) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("flag", "value"),
    [("--score", "1.5"), ("--reid", "-0.1"), ("--reid", "x"), ("--hidden-frames", "-1"), ("--hidden-frames", "2.5")],
)
def test_thresholds_outside_zero_one_are_refused(flag: str, value: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as refused:
        main(["eval", "tracking", "--mot", "a", "--video", "b", flag, value])
    assert refused.value.code == 2 and f"argument {flag}" in capsys.readouterr().err


def test_a_video_that_is_not_one_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gt, video = tmp_path / "gt.txt", tmp_path / "video.mp4"
    gt.write_text("1,1,0,0,10,20,1,-1,-1,-1\n")
    video.write_bytes(b"not a video")
    assert main(["eval", "tracking", "--mot", str(gt), "--video", str(video)]) == 2
    assert "cannot be opened" in capsys.readouterr().err


@pytest.mark.skipif(not (REAL / "coco").is_dir(), reason="no real/ photos in PHYSPOSE_DATA (CI has it)")
def test_eval_keypoints_on_the_coco_photos(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "kp.json"
    coco = REAL / "coco"
    assert (
        main(["eval", "keypoints", "--coco", str(coco / "test_coco.json"), "--images", str(coco), "--json", str(out)])
        == 0
    )
    assert "OKS AP" in capsys.readouterr().out
    from physpose.resources import DETECTOR_CARD

    r = json.loads(out.read_text())[DETECTOR_CARD]
    assert r["images"] == 4 and r["people"] == 14
    assert r["recall_by_height"]["> 120 px"]["recall"] >= 0.9  # 10 of 10 measured (NanoDet: 8)
    assert 0.3 < r["pck_head_0.5"] <= 1 and 0.1 < r["ap"] <= 1
