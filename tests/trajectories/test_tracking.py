"""The person tracker's identities: MOT metrics, floor covariances, and the zara01 walkers it used to swap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from physpose.nodes.tracker import Tracker, feet_pixels

from physpose.bag import BagReader
from physpose.calibration import write_camera_info
from physpose.calibration.ground import ground_to_pixel, pixel_to_ground, write_ground
from physpose.interfaces import deserialize, ns_from_time
from physpose.replay import Lockstep
from physpose.trajectories.eth_ucy import fold_dir
from physpose.trajectories.mot import HypFrame, clear_mot, visible_truth
from physpose.trajectories.tracking import GroundTracker, TrackerConfig, ground_covariances
from physpose.trajectories.virtual_camera import VirtualCamera, detections_bag, walkers


def test_clear_mot_on_a_hand_computed_example() -> None:
    z = np.zeros((0, 2))
    truth = [
        (1, [1, 2], np.array([[0.0, 0.0], [2.0, 0.0]])),
        (2, [1, 2], np.array([[0.0, 1.0], [2.0, 1.0]])),
        (3, [1, 2], np.array([[0.0, 2.0], [2.0, 2.0]])),
    ]
    hyps: list[HypFrame] = [
        (1, [10, 11], np.array([[0.1, 0.0], [2.0, 0.1]])),  # 1↔10, 2↔11
        (2, [10, 11, 12], np.array([[2.0, 1.1], [0.0, 1.2], [5.0, 5.0]])),  # swapped: two switches; 12 false
        (3, [11], np.array([[0.0, 2.0]])),  # 2 missed
    ]
    m = clear_mot(truth, hyps, max_dist_m=0.5)
    # 6 objects, 5 matches, 1 miss, 1 false positive, 2 switches: MOTA = 1 - 4/6
    assert (m.objects, m.misses, m.false_positives, m.id_switches) == (6, 1, 1, 2)
    assert m.switches_by_walker == {1: 1, 2: 1}
    assert m.mota == pytest.approx(1 / 3)
    assert m.motp_m == pytest.approx((0.1 + 0.1 + 0.2 + 0.1 + 0.0) / 5)
    # best global id assignment 1↔11 (frames 2, 3) and 2↔10 (frame 2): IDTP 3, IDF1 = 2·3 / (6 + 6)
    assert m.idf1 == pytest.approx(0.5)
    assert clear_mot(truth, [(s, [], z) for s, _, _ in truth]).mota == pytest.approx(0.0)


def test_floor_covariance_matches_sampled_pixel_noise_and_grows_with_distance() -> None:
    cam = VirtualCamera()
    near, far = np.array([8.0, 1.0]), np.array([22.0, -2.0])
    px = ground_to_pixel(cam.ground, cam.calibration, np.array([near, far]))
    cov = ground_covariances(cam.ground, cam.calibration, px, 2.0)
    rng = np.random.default_rng(0)
    for i in range(2):
        noisy = px[i] + rng.normal(0.0, 2.0, (20000, 2))
        sampled = np.cov(pixel_to_ground(cam.ground, cam.calibration, noisy)[:, :2].T)
        assert np.allclose(cov[i], sampled, rtol=0.1, atol=1e-5), (cov[i], sampled)
    # along the viewing direction (x: forward) the uncertainty grows fastest with distance
    assert cov[1, 0, 0] > 4 * cov[0, 0, 0] and cov[1, 0, 0] > 2 * cov[1, 1, 1]
    above_horizon = np.array([[640.0, -300.0]])
    assert np.isnan(ground_covariances(cam.ground, cam.calibration, above_horizon, 2.0)).all()


def test_tracker_keeps_a_walker_through_misses_and_drops_unconfirmed_clutter() -> None:
    tracker = GroundTracker(TrackerConfig())
    rng = np.random.default_rng(1)
    cov = np.eye(2)[None] * 0.05**2
    ids = set()
    for k in range(40):
        stamp = 1_000_000_000 + k * 100_000_000
        walker = np.array([10.0 + 0.13 * k, 0.0]) + rng.normal(0, 0.03, 2)
        dets = [walker] if k % 7 != 3 else []  # missed now and then
        if k == 20:
            dets.append(np.array([14.0, 5.0]))  # a one-frame false detection: never confirmed
        scores = np.full(len(dets), 0.9)
        out = tracker.update(stamp, np.array(dets).reshape(-1, 2), scores, np.repeat(cov, len(dets), axis=0))
        ids.update(t.id for t in out)
    assert ids == {1}
    with pytest.raises(ValueError, match="gating"):
        TrackerConfig(gating="nearest")


@pytest.fixture(scope="module")
def zara01(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, VirtualCamera, list]:
    """28 s of zara01 through the virtual camera: where the first tracker made 5–6 id switches."""
    tmp = tmp_path_factory.mktemp("zara01")
    camera = VirtualCamera()
    truth = walkers(fold_dir("zara1") / "test" / "crowds_zara01.txt", 28.0, camera)
    return detections_bag(tmp / "detections.mcap", truth, camera, seed=0), camera, visible_truth(truth, camera)


def _track(bag: Path, camera: VirtualCamera, config: TrackerConfig) -> list[HypFrame]:
    tracker, out = GroundTracker(config), []
    with BagReader(bag) as reader:
        for m in reader.messages():
            msg = deserialize(m.data, m.type_name)
            px = feet_pixels(msg, 0.3)
            pos = pixel_to_ground(camera.ground, camera.calibration, px)[:, :2]
            cov = ground_covariances(camera.ground, camera.calibration, px, config.pixel_noise_px)
            tracks = tracker.update(ns_from_time(msg.header.stamp), pos, np.asarray(msg.scores), cov)
            out.append((ns_from_time(msg.header.stamp), [t.id for t in tracks], np.array([t.position for t in tracks])))
    return out


def test_the_tracker_node_no_longer_swaps_the_zara01_walkers(tmp_path: Path, zara01: tuple) -> None:
    bag, camera, truth = zara01
    info = write_camera_info(camera.calibration, tmp_path / "camera.yaml")
    ground = write_ground(camera.ground, tmp_path / "ground.yaml")
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/agents"]) as replay:
        replay.add_node(
            Tracker(
                replay.options(
                    name="tracker",
                    remappings=["keypoints:=/keypoints", "agents:=/agents"],
                    camera_info_url=str(info),
                    ground=str(ground),
                )
            )
        )
        assert replay.run().callback_errors == 0
    with BagReader(tmp_path / "out.mcap") as reader:
        msgs = [deserialize(m.data, m.type_name) for m in reader.messages(["/agents"])]
    hyps = [
        (ns_from_time(m.header.stamp), [int(i) for i in m.agent_ids], np.asarray(m.history).reshape(-1, 2))
        for m in msgs
    ]
    after = clear_mot(truth, hyps)
    assert after.walkers == 20 and after.id_switches <= 1, after
    assert after.idf1 > 0.93 and after.mota > 0.85, after
    # the same detections through the first version's settings: the swaps this test is about
    before = clear_mot(truth, _track(bag, camera, TrackerConfig.legacy()))
    assert before.id_switches >= 3 and before.idf1 < after.idf1, before
