"""Forecast-set metrics of thesis §8.5 and §9.5 on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from physpose.errors import PhysposeError
from physpose.forecasting.metrics import (
    ForecastError,
    ade,
    apd,
    asd,
    fde,
    fsd,
    mm_ade,
    mm_fde,
    mmade,
    mmfde,
    multimodal_groups,
)


def test_apd_of_two_known_samples() -> None:
    # The flattened difference is (3, 0, 0, 4): ||.|| = 5 for both ordered pairs, / (K(K-1) = 2).
    samples = np.array([[[0.0, 0.0], [0.0, 0.0]], [[3.0, 0.0], [0.0, 4.0]]])
    assert apd(samples) == pytest.approx(5.0)


def test_apd_of_three_samples_averages_ordered_pairs() -> None:
    # 1-D, 1 frame: points 0, 1, 3 -> pair distances 1, 3, 2; sum over ordered pairs 12, / 6.
    samples = np.array([0.0, 1.0, 3.0]).reshape(3, 1, 1)
    assert apd(samples) == pytest.approx(2.0)


def test_apd_of_one_sample_is_zero() -> None:
    assert apd(np.ones((1, 4, 3))) == 0.0


def test_ade_and_fde_choose_their_own_closest_sample() -> None:
    gt = np.zeros((2, 2))
    samples = np.array(
        [
            [[1.0, 0.0], [1.0, 0.0]],  # per-frame distances (1, 1): ADE 1, FDE 1
            [[0.0, 0.0], [0.0, 3.0]],  # (0, 3): ADE 1.5, FDE 3
            [[3.0, 0.0], [0.0, 0.0]],  # (3, 0): ADE 1.5, FDE 0
        ]
    )
    assert ade(samples, gt) == pytest.approx(1.0)  # sample 0
    assert fde(samples, gt) == pytest.approx(0.0)  # sample 2


def test_ade_uses_per_frame_l2_over_the_whole_pose_vector() -> None:
    # Two joints in 2-D flattened to D = 4: frame difference (3, 0, 4, 0). Per-frame L2 over the full vector
    # is 5 (a per-joint mean would be 3.5). Two identical frames: ADE 5, and not the literal
    # (1/T) * ||flattened difference|| = 5 * sqrt(2) / 2.
    gt = np.zeros((2, 4))
    samples = np.array([[[3.0, 0.0, 4.0, 0.0], [3.0, 0.0, 4.0, 0.0]]])
    assert ade(samples, gt) == pytest.approx(5.0)
    assert fde(samples, gt) == pytest.approx(5.0)


def test_multimodal_groups_join_pasts_within_the_threshold() -> None:
    pasts = np.zeros((3, 2, 2))
    pasts[1, 1, 0] = 0.3  # 0.3 from past 0
    pasts[2] += 10.0  # far from both
    groups = multimodal_groups(pasts, 0.5)
    assert [g.tolist() for g in groups] == [[0, 1], [0, 1], [2]]


def test_multimodal_groups_threshold_is_inclusive_and_always_contains_self() -> None:
    pasts = np.array([[0.0, 0.0], [0.5, 0.0], [2.0, 0.0]])
    assert [g.tolist() for g in multimodal_groups(pasts, 0.5)] == [[0, 1], [0, 1], [2]]
    assert [g.tolist() for g in multimodal_groups(pasts, 0.0)] == [[0], [1], [2]]


def test_multimodal_groups_last_frame_window() -> None:
    # Same last frame, far-apart first frames: grouped only when comparing the last frame.
    pasts = np.array([[[0.0, 0.0], [0.0, 0.0]], [[5.0, 0.0], [0.0, 0.1]]])
    assert [g.tolist() for g in multimodal_groups(pasts, 0.5)] == [[0], [1]]
    assert [g.tolist() for g in multimodal_groups(pasts, 0.5, window="last")] == [[0, 1], [0, 1]]


def test_mmade_and_mmfde_average_best_of_k_over_the_group() -> None:
    pasts = np.array([[0.0], [0.1], [10.0]])
    groups = multimodal_groups(pasts, 0.5)  # [0, 1], [0, 1], [2]
    futures = np.array([0.0, 2.0, 5.0]).reshape(3, 1, 1)
    predictions = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 9.0]]).reshape(3, 2, 1, 1)
    # example 0 vs GT {0, 2}: best errors 0 and 1 -> 0.5; example 1 vs {0, 2}: 2 and 0 -> 1; example 2 vs {5}: 1.
    expected = (0.5 + 1.0 + 1.0) / 3
    assert mmade(predictions, futures, groups) == pytest.approx(expected)
    assert mmfde(predictions, futures, groups) == pytest.approx(expected)


def test_mm_ade_and_mm_fde_of_one_example_differ_over_time() -> None:
    samples = np.array([[[0.0], [0.0]], [[0.0], [4.0]]])  # K = 2, T = 2, D = 1
    gts = np.array([[[0.0], [0.0]], [[2.0], [4.0]]])
    # GT 0: sample 0 exact (ADE 0, FDE 0). GT 1: sample 0 (2, 4) mean 3; sample 1 (2, 0) mean 1, FDE 0.
    assert mm_ade(samples, gts) == pytest.approx(0.5)
    assert mm_fde(samples, gts) == pytest.approx(0.0)


def test_asd_and_fsd_on_three_points() -> None:
    # T = 1: points 0, 1, 3. Nearest other: 0->1 (1), 1->0 (1), 3->1 (2).
    points = np.array([0.0, 1.0, 3.0]).reshape(3, 1, 1)
    assert asd(points) == pytest.approx(4.0 / 3.0)
    assert fsd(points) == pytest.approx(4.0 / 3.0)


def test_asd_and_fsd_over_time() -> None:
    samples = np.array([[[0.0], [0.0]], [[1.0], [0.0]], [[3.0], [5.0]]])
    # mean-over-frames distances: a-b 0.5, a-c 4, b-c 3.5; final: a-b 0, a-c 5, b-c 5.
    assert asd(samples) == pytest.approx((0.5 + 0.5 + 3.5) / 3)
    assert fsd(samples) == pytest.approx(5.0 / 3)


def test_identical_samples_have_zero_diversity() -> None:
    samples = np.tile(np.arange(6.0).reshape(1, 3, 2), (4, 1, 1))
    assert apd(samples) == 0.0
    assert asd(samples) == 0.0
    assert fsd(samples) == 0.0


@pytest.mark.parametrize(
    ("call", "shape_text"),
    [
        (lambda: apd(np.zeros((2, 3))), "(2, 3)"),
        (lambda: ade(np.zeros((2, 3, 4)), np.zeros((3, 5))), "(3, 5)"),
        (lambda: fde(np.zeros((2, 3, 4, 1)), np.zeros((3, 4))), "(2, 3, 4, 1)"),
        (lambda: asd(np.zeros((1, 3, 2))), "(1, 3, 2)"),
        (lambda: fsd(np.zeros((3, 2))), "(3, 2)"),
        (lambda: mm_ade(np.zeros((2, 3, 2)), np.zeros((3, 2))), "(3, 2)"),
        (lambda: multimodal_groups(np.zeros(4), 1.0), "(4,)"),
        (lambda: mmade(np.zeros((3, 2, 4, 2)), np.zeros((2, 4, 2)), [[0], [1], [2]]), "(2, 4, 2)"),
        (lambda: mmfde(np.zeros((2, 3, 4)), np.zeros((2, 4)), [[0], [1]]), "(2, 3, 4)"),
    ],
)
def test_bad_shapes_raise_value_error_naming_the_shape(call: object, shape_text: str) -> None:
    with pytest.raises(ValueError, match="must have shape") as info:
        call()  # type: ignore[operator]
    assert shape_text in str(info.value)
    assert isinstance(info.value, ForecastError) and isinstance(info.value, PhysposeError)


def test_bad_groups_and_threshold_are_rejected() -> None:
    pred, fut = np.zeros((2, 1, 1, 1)), np.zeros((2, 1, 1))
    with pytest.raises(ValueError, match="one index array per example"):
        mmade(pred, fut, [[0]])
    with pytest.raises(ValueError, match=r"groups\[1\]"):
        mmade(pred, fut, [[0], [2]])
    with pytest.raises(ValueError, match="threshold"):
        multimodal_groups(np.zeros((2, 2)), -1.0)
    with pytest.raises(ValueError, match="NaN"):
        apd(np.full((2, 1, 1), math.nan))
