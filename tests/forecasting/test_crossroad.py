"""The synthetic crossroad data of thesis §8.5.1: determinism, mode frequencies, geometry."""

from __future__ import annotations

import numpy as np
import pytest

from physpose.forecasting.crossroad import (
    MODE_PROBABILITIES,
    CrossroadConfig,
    Mode,
    crossroad_splits,
    make_crossroad,
    obstacle_map,
)


def test_same_seed_gives_identical_data_and_different_seeds_differ() -> None:
    a = make_crossroad(np.random.default_rng(7), 200, "imbalanced")
    b = make_crossroad(np.random.default_rng(7), 200, "imbalanced")
    c = make_crossroad(np.random.default_rng(8), 200, "imbalanced")
    for name in ("pasts", "futures", "maps", "modes"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.pasts, c.pasts)
    assert not np.array_equal(a.futures, c.futures)


def test_splits_have_the_thesis_sizes_and_shapes() -> None:
    splits = crossroad_splits(np.random.default_rng(0))
    assert len(splits.train) == 1100 and len(splits.test) == 1000
    cfg = CrossroadConfig()
    for data, n in ((splits.train, 1100), (splits.test, 1000)):
        assert data.pasts.shape == (n, 2, 2) and data.pasts.dtype == np.float64
        assert data.futures.shape == (n, 3, 2) and data.futures.dtype == np.float64
        assert data.maps.shape == (n, cfg.map_size, cfg.map_size) and data.maps.dtype == np.uint8
        assert data.modes.shape == (n,)
    assert not np.array_equal(splits.train.pasts[:1000], splits.test.pasts)


@pytest.mark.parametrize("setting", ["balanced", "imbalanced"])
def test_mode_frequencies_match_the_setting(setting: str) -> None:
    n = 6000
    data = make_crossroad(np.random.default_rng(1), n, setting)  # type: ignore[arg-type]
    freq = np.bincount(data.modes, minlength=3) / n
    # binomial sd <= sqrt(0.25 / 6000) ~ 0.0065; 0.03 is > 4.5 sd
    np.testing.assert_allclose(freq, MODE_PROBABILITIES[setting], atol=0.03)


def test_imbalanced_probabilities_are_the_thesis_values() -> None:
    assert MODE_PROBABILITIES["imbalanced"] == (0.8, 0.1, 0.1)
    assert MODE_PROBABILITIES["balanced"] == pytest.approx((1 / 3, 1 / 3, 1 / 3))


def test_futures_continue_from_the_past() -> None:
    cfg = CrossroadConfig()
    data = make_crossroad(np.random.default_rng(2), 2000, "balanced", cfg)
    tol = cfg.speed + 6 * cfg.velocity_noise * np.sqrt(2)
    lo = cfg.speed - 6 * cfg.velocity_noise * np.sqrt(2)
    past_step = np.linalg.norm(data.pasts[:, 1] - data.pasts[:, 0], axis=1)
    first_step = np.linalg.norm(data.futures[:, 0] - data.pasts[:, 1], axis=1)
    later_steps = np.linalg.norm(np.diff(data.futures, axis=1), axis=2)
    for steps in (past_step, first_step, later_steps.ravel()):
        assert np.all((steps > lo) & (steps < tol))
    # The first future step keeps going north for every mode (turns are at most 30 degrees at first).
    assert np.all(data.futures[:, 0, 1] - data.pasts[:, 1, 1] > 0.5 * cfg.speed)


def test_routes_match_their_mode_labels() -> None:
    data = make_crossroad(np.random.default_rng(3), 600, "balanced")
    dx = data.futures[:, -1, 0] - data.pasts[:, -1, 0]
    assert np.all(np.abs(dx[data.modes == Mode.FORWARD]) < 0.5)
    assert np.all(dx[data.modes == Mode.LEFT] < -1.5)
    assert np.all(dx[data.modes == Mode.RIGHT] > 1.5)


def test_routes_stay_on_the_road() -> None:
    cfg = CrossroadConfig()
    data = make_crossroad(np.random.default_rng(5), 3000, "balanced", cfg)
    points = np.concatenate([data.pasts, data.futures], axis=1)
    in_block = (np.abs(points[..., 0]) > cfg.road_half_width) & (np.abs(points[..., 1]) > cfg.road_half_width)
    assert not in_block.any()


def test_obstacle_map_blocks_the_corners_and_frees_the_roads() -> None:
    cfg = CrossroadConfig(map_size=8, map_resolution=1.0, road_half_width=1.5)
    grid = obstacle_map(np.zeros(2), cfg)
    # cell centres at -3.5 .. 3.5; |coord| > 1.5 for the outer two cells on each side
    expected = np.zeros((8, 8), dtype=np.uint8)
    outer = np.r_[0:2, 6:8]
    expected[np.ix_(outer, outer)] = 1
    np.testing.assert_array_equal(grid, expected)
    # Moving the centre east by 2 cells shifts the blocked corners west in the grid.
    shifted = obstacle_map(np.array([2.0, 0.0]), cfg)
    np.testing.assert_array_equal(shifted[:, :6], grid[:, 2:])


def test_maps_are_centred_on_each_current_position() -> None:
    data = make_crossroad(np.random.default_rng(4), 5, "balanced")
    for past, grid in zip(data.pasts, data.maps, strict=True):
        np.testing.assert_array_equal(grid, obstacle_map(past[-1]))


def test_bad_arguments_are_rejected() -> None:
    with pytest.raises(ValueError, match="setting"):
        make_crossroad(np.random.default_rng(0), 10, "skewed")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="Generator"):
        make_crossroad(0, 10)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n must be"):
        make_crossroad(np.random.default_rng(0), 0)
    with pytest.raises(ValueError, match="velocity_noise"):
        CrossroadConfig(velocity_noise=-1.0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        obstacle_map(np.zeros(3))
