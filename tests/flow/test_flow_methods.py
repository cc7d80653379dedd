"""Flow methods on synthetic textures under known translation, rotation and zoom: end-point error bounds.

Bounds (mean end-point error in pixels over the pixels visible in both frames, 320x240 texture) were set
at about twice what each method measured here, so a regression in a method, in frame preparation or in
the units of `scale` fails them; the measured values are in the table of benchmarks/vision.py --epe.
"""

from __future__ import annotations

import numpy as np
import pytest

from physpose.flow import METHODS, FlowError, FlowEstimator, cell_edges, flow_to_rgb, pool_flow
from physpose.flow.synthetic import affine_motion, endpoint_error, texture, true_flow, visible_mask, warp

H, W = 240, 320
CENTRE = (W / 2, H / 2)
MOTIONS = {
    "translation": affine_motion((3.3, -2.1)),
    "rotation": affine_motion(rotation_deg=2.0, centre=CENTRE),
    "zoom": affine_motion(zoom=1.03, centre=CENTRE),
}
# method -> bound on the mean end-point error (pixels) for every motion above
BOUNDS = {
    "dis_ultrafast": 0.45,
    "dis_fast": 0.3,
    "dis_medium": 0.12,
    "farneback": 0.12,
    "pcaflow": 0.12,
    "sparse_to_dense": 0.12,
    "dense_rlof": 0.12,
}


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    return texture(H, W, seed=1)


def epe(method: str, first: np.ndarray, matrix: np.ndarray) -> float:
    est = FlowEstimator(method)
    flow = est.compute(est.prepare(first), est.prepare(warp(first, matrix)))
    return endpoint_error(flow, true_flow(matrix, H, W), visible_mask(matrix, H, W))


@pytest.mark.parametrize("motion", MOTIONS)
@pytest.mark.parametrize("method", BOUNDS)
def test_end_point_error_under_known_motion(frame: np.ndarray, method: str, motion: str) -> None:
    error = epe(method, frame, MOTIONS[motion])
    assert error < BOUNDS[method], f"{method} on {motion}: mean EPE {error:.3f} px"


@pytest.mark.parametrize("method", ["deepflow", "dual_tvl1", "simpleflow"])
def test_slow_contrib_methods_track_a_translation(method: str) -> None:
    """The seconds-per-frame methods, on a small frame so the suite stays fast."""
    small = texture(96, 128, seed=2)
    matrix = affine_motion((2.0, 1.0))
    est = FlowEstimator(method)
    flow = est.compute(est.prepare(small), est.prepare(warp(small, matrix)))
    error = endpoint_error(flow, true_flow(matrix, 96, 128), visible_mask(matrix, 96, 128, margin=12))
    assert error < 0.3, f"{method}: mean EPE {error:.3f} px"


def test_every_method_is_covered() -> None:
    assert set(METHODS) == set(BOUNDS) | {"deepflow", "dual_tvl1", "simpleflow"}


def test_half_scale_keeps_full_resolution_units(frame: np.ndarray) -> None:
    matrix = affine_motion((6.0, -4.0))
    est = FlowEstimator("dis_fast", scale=0.5)
    flow = est.compute(est.prepare(frame), est.prepare(warp(frame, matrix)))
    assert flow.shape == (H // 2, W // 2, 2)
    mean = flow[10:-10, 10:-10].reshape(-1, 2).mean(axis=0)
    np.testing.assert_allclose(mean, [6.0, -4.0], atol=0.2)  # halved units would read (3, -2)


def test_no_motion_is_no_flow(frame: np.ndarray) -> None:
    assert epe("dis_fast", frame, affine_motion()) < 0.05


def test_a_wrong_flow_fails_the_measure(frame: np.ndarray) -> None:
    """The bound is not vacuous: estimating the wrong motion gives a large error."""
    matrix = MOTIONS["translation"]
    est = FlowEstimator("dis_fast")
    flow = est.compute(est.prepare(frame), est.prepare(warp(frame, matrix)))
    wrong = true_flow(affine_motion((0.0, 0.0)), H, W)
    assert endpoint_error(flow, wrong, visible_mask(matrix, H, W)) > 3.0


def test_colour_and_grey_frames_are_prepared_for_the_method(frame: np.ndarray) -> None:
    bgr = np.stack([frame, frame, frame], axis=-1)
    assert FlowEstimator("dis_fast").prepare(bgr).shape == (H, W)
    assert FlowEstimator("dense_rlof").prepare(frame).shape == (H, W, 3)
    with pytest.raises(FlowError, match="8-bit grey or BGR"):
        FlowEstimator("dis_fast").prepare(frame.astype(np.float32))  # type: ignore[arg-type]
    with pytest.raises(FlowError, match="differ in shape"):
        est = FlowEstimator("dis_fast")
        est.compute(frame, frame[:, :-1])


def test_unknown_method_and_scale_are_refused() -> None:
    with pytest.raises(FlowError, match=r"unknown flow method 'dis_quick'.*dis_fast"):
        FlowEstimator("dis_quick")
    with pytest.raises(FlowError, match="scale must be in"):
        FlowEstimator("dis_fast", scale=0.0)


def test_pooling_averages_exact_cells() -> None:
    rng = np.random.default_rng(0)
    flow = rng.standard_normal((50, 70, 2)).astype(np.float32)
    grid = pool_flow(flow, 7, 4)  # 70/7 divides, 50/4 does not: rows [0,12) [12,25) [25,37) [37,50)
    assert grid.shape == (4, 7, 2)
    assert list(cell_edges(50, 4)) == [0, 12, 25, 37]
    np.testing.assert_allclose(grid[1, 2], flow[12:25, 20:30].reshape(-1, 2).mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(grid[3, 6], flow[37:50, 60:70].reshape(-1, 2).mean(axis=0), rtol=1e-5)
    even = pool_flow(flow[:48], 7, 4)  # divides: the cv2.resize path gives the same block means
    blocks = flow[:48].reshape(4, 12, 7, 10, 2).mean(axis=(1, 3))
    np.testing.assert_allclose(even, blocks, rtol=1e-5, atol=1e-6)


def test_pooled_flow_matches_pooled_truth(frame: np.ndarray) -> None:
    matrix = MOTIONS["zoom"]
    est = FlowEstimator("dis_medium")
    grid = pool_flow(est.compute(est.prepare(frame), est.prepare(warp(frame, matrix))), 16, 12)
    truth = pool_flow(true_flow(matrix, H, W), 16, 12)
    inner = (slice(2, -2), slice(2, -2))  # border cells hold content that left the frame
    assert np.abs(grid[inner] - truth[inner]).max() < 0.25


def test_pooling_refuses_non_finite_and_misfit_grids() -> None:
    flow = np.zeros((24, 32, 2), np.float32)
    flow[3, 4, 0] = np.nan
    flow[5, 6, 1] = np.inf
    with pytest.raises(FlowError, match="2 non-finite vectors of 768"):
        pool_flow(flow, 8, 6)
    with pytest.raises(FlowError, match="does not fit"):
        pool_flow(np.zeros((24, 32, 2), np.float32), 33, 6)
    with pytest.raises(FlowError, match=r"\(H, W, 2\)"):
        pool_flow(np.zeros((24, 32), np.float32), 8, 6)  # type: ignore[arg-type]


def test_colour_coding_direction_and_speed() -> None:
    flow = np.zeros((2, 3, 2), np.float32)
    flow[0, 0] = (4.0, 0.0)  # right, fastest
    flow[0, 1] = (0.0, 2.0)  # down, half speed
    flow[0, 2] = (np.nan, 0.0)
    rgb = flow_to_rgb(flow)
    assert rgb.dtype == np.uint8 and rgb.shape == (2, 3, 3)
    assert tuple(rgb[0, 0]) == (255, 0, 0)  # hue 0: red
    assert rgb[0, 1].max() == 128 or rgb[0, 1].max() == 127
    assert tuple(rgb[0, 2]) == (0, 0, 0) and tuple(rgb[1, 0]) == (0, 0, 0)
    assert flow_to_rgb(flow, max_magnitude=8.0)[0, 0].max() == 127
