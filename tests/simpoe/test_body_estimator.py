"""physpose.simpoe.BodyEstimator on a generated third-person turn: the simulated humanoid follows the
kinematic fit within the residual bound, people are kept apart by track id and dropped after a timeout."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import Sequence

from physpose.calibration import CameraCalibration
from physpose.errors import ModelCardError
from physpose.humanoid.control import DEFAULT_BOUND
from physpose.humanoid.metrics import acceleration_error, foot_sliding, ground_penetration, mpjpe
from physpose.humanoid.model import Humanoid
from physpose.interfaces import HUMANOID_BODIES
from physpose.simpoe import BodyEstimate, BodyEstimator, BodySettings, KinematicFitError
from physpose.simpoe.estimator import keypoint_height, nearest_people

NOISE_PX = 2.0


@dataclass
class Run:
    estimates: list[BodyEstimate]
    bodies: np.ndarray
    qpos: np.ndarray

    def report(self, seq: Sequence, h: Humanoid, label: str) -> dict[str, float]:
        d = mujoco.MjData(h.model)
        corners = []
        for q in self.qpos:
            d.qpos[:] = q
            mujoco.mj_kinematics(h.model, d)
            corners.append(h.foot_corners(d))
        c = np.array(corners)
        force = np.array([np.linalg.norm(e.residual[:3]) for e in self.estimates]) / h.weight
        row = {
            "mpjpe_mm": mpjpe(self.bodies, seq.joints),
            "world_mm": float(1000 * np.linalg.norm(self.bodies - seq.joints, axis=-1).mean()),
            "accel": acceleration_error(self.bodies, seq.joints),
            "foot_sliding_mm": foot_sliding(c),
            "penetration_mm": ground_penetration(c),
            "resets": float(self.estimates[-1].resets),
            "force_bw": float(force.mean()),
            "reprojection_px": float(np.nanmean([e.reprojection_px for e in self.estimates])),
        }
        print(f"\n[simpoe] {label}: " + ", ".join(f"{k} {v:.2f}" for k, v in row.items()))
        return row


def run(seq: Sequence, keypoints: np.ndarray, settings: BodySettings | None = None) -> Run:
    est = BodyEstimator(seq.calibration, seq.ground, settings or BodySettings())
    stamps = seq.stamps[: len(keypoints)]
    out = [est.step(t, {7: (kp, seq.names)})[7] for t, kp in zip(stamps, keypoints, strict=True)]
    return Run(out, np.array([e.bodies for e in out]), np.array([e.qpos for e in out]))


def noisy(seq: Sequence) -> np.ndarray:
    kp = seq.keypoints.copy()
    kp[..., :2] += np.random.default_rng(11).normal(0.0, NOISE_PX, kp[..., :2].shape)
    return kp


@pytest.fixture(scope="module")
def humanoid() -> Humanoid:
    return Humanoid()


@pytest.fixture(scope="module")
def exact_sim(seq: Sequence) -> Run:
    return run(seq, seq.keypoints)


@pytest.fixture(scope="module")
def noisy_sim(seq: Sequence) -> Run:
    return run(seq, noisy(seq))


def test_the_simulated_humanoid_follows_the_ground_truth(
    seq: Sequence, humanoid: Humanoid, exact_sim: Run, noisy_sim: Run
) -> None:
    kin = run(seq, seq.keypoints, BodySettings(physics=False)).report(seq, humanoid, "KinPose, exact 2D")
    sim = exact_sim.report(seq, humanoid, "simulated, exact 2D")
    kin_n = run(seq, noisy(seq), BodySettings(physics=False)).report(seq, humanoid, f"KinPose, {NOISE_PX:.0f} px")
    sim_n = noisy_sim.report(seq, humanoid, f"simulated, {NOISE_PX:.0f} px")
    off = run(seq, seq.keypoints, BodySettings(residual=False)).report(seq, humanoid, "simulated, no residual")
    for row in (sim, sim_n):
        assert row["mpjpe_mm"] < 90 and row["world_mm"] < 150 and row["resets"] <= 2
        assert row["penetration_mm"] < 6  # a simulated foot stands on the floor, as the ground truth's (2 mm)
    # the physics smooths what the noisy fit jitters, and its feet slide less (ground truth: 6.5 mm)
    assert sim_n["accel"] < 0.8 * kin_n["accel"] and sim_n["foot_sliding_mm"] < 0.6 * kin_n["foot_sliding_mm"]
    assert kin["mpjpe_mm"] < 35  # the fit it follows is the KinPose of tests/policies/test_kinfit.py
    assert np.isfinite(off["mpjpe_mm"])
    # the estimate's first frame is the fit; every frame carries the fit it followed
    e0 = exact_sim.estimates[0]
    assert np.array_equal(e0.qpos, e0.kin_qpos) and e0.bodies.shape == (len(HUMANOID_BODIES), 3)
    assert all(not e.failing or e.resets > 0 for e in exact_sim.estimates)


def test_the_residual_stays_within_its_bound(seq: Sequence, humanoid: Humanoid, exact_sim: Run, noisy_sim: Run) -> None:
    for r in (exact_sim, noisy_sim):
        w = np.array([e.residual for e in r.estimates])
        assert np.linalg.norm(w[:, :3], axis=1).max() <= DEFAULT_BOUND.force_bw * humanoid.weight * (1 + 1e-9)
        assert np.linalg.norm(w[:, 3:], axis=1).max() <= DEFAULT_BOUND.torque_nm * (1 + 1e-9)
        assert np.linalg.norm(w[:, :3], axis=1).max() > 0  # it did help: the bound is what held it
    off = run(seq, seq.keypoints[:20], BodySettings(residual=False))
    assert all(np.array_equal(e.residual, np.zeros(6)) for e in off.estimates)
    kin = run(seq, seq.keypoints[:5], BodySettings(physics=False))
    assert all(np.array_equal(e.qpos, e.kin_qpos) for e in kin.estimates)


def test_two_people_stay_two_humanoids_and_a_dropped_one_goes_after_the_timeout(seq: Sequence) -> None:
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(timeout_s=0.5))
    shifted = seq.keypoints.copy()
    shifted[..., 0] -= 60.0  # the same walk, further left in the image: another place on the floor
    alone: list[BodyEstimate] = []
    solo = BodyEstimator(seq.calibration, seq.ground)
    for t in range(30):
        out = est.step(seq.stamps[t], {1: (seq.keypoints[t], seq.names), 2: (shifted[t], seq.names)})
        alone.append(solo.step(seq.stamps[t], {1: (seq.keypoints[t], seq.names)})[1])
        assert sorted(out) == [1, 2] and out[1].person == 1 and out[2].person == 2
    assert est.people[1].physics is not est.people[2].physics
    assert est.people[1].physics.model is not est.people[2].physics.model  # type: ignore[union-attr]
    apart = np.linalg.norm(out[1].bodies[0, :2] - out[2].bodies[0, :2])
    assert apart > 0.3
    # person 1 is exactly what it is alone: the other person's humanoid does not touch it
    assert np.array_equal(out[1].qpos, alone[-1].qpos)
    # person 2 leaves: kept while within the timeout, dropped after it
    t_left = seq.stamps[29]
    for t in range(30, 61):
        out = est.step(seq.stamps[t], {1: (seq.keypoints[t], seq.names)})
        gone = (seq.stamps[t] - t_left) / 1e9 > 0.5
        assert (2 in est.people) is not gone and sorted(out) == [1], t
    assert est.dropped == 1 and list(est.people) == [1]
    # back after the drop: a new humanoid, starting at its fit
    back = est.step(seq.stamps[60] + 33_333_333, {2: (shifted[0], seq.names)})[2]
    assert np.array_equal(back.qpos, back.kin_qpos)


def test_at_most_max_people_are_followed(seq: Sequence) -> None:
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(max_people=2, physics=False))
    frame = {i: (seq.keypoints[0] + [10.0 * i, 0.0, 0.0], seq.names) for i in (5, 3, 9)}
    assert sorted(est.step(seq.stamps[0], frame)) == [3, 5]
    frame[1] = (seq.keypoints[1], seq.names)
    assert sorted(est.step(seq.stamps[1], frame)) == [3, 5]  # those already followed keep their places


def test_the_nearest_get_the_bodies(seq: Sequence) -> None:
    """More people than max_people: the tallest in the picture are followed; a followed person keeps their
    place against a newcomer of about their size and loses it to one clearly taller (nearer)."""
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(max_people=2, physics=False))

    def scaled(t: int, factor: float, du: float) -> np.ndarray:
        kp = seq.keypoints[t].copy()
        foot = np.nanmax(kp[:, 1])
        kp[:, 1] = foot + factor * (kp[:, 1] - foot)  # taller about the feet: nearer the camera
        kp[:, 0] += du
        return kp

    frame = {i: (scaled(0, f, 40.0 * i), seq.names) for i, f in ((1, 0.8), (2, 1.0), (3, 0.9))}
    assert sorted(est.step(seq.stamps[0], frame)) == [2, 3]  # not the lowest ids: the two tallest
    frame = {i: (scaled(1, f, 40.0 * i), seq.names) for i, f in ((1, 1.0), (2, 1.0), (3, 0.9))}
    assert sorted(est.step(seq.stamps[1], frame)) == [2, 3]  # 1 is a little taller than 3 now: 3 keeps its place
    frame = {i: (scaled(2, f, 40.0 * i), seq.names) for i, f in ((1, 1.3), (2, 1.0), (3, 0.9))}
    assert sorted(est.step(seq.stamps[2], frame)) == [1, 2] and 3 not in est.people and est.dropped == 1
    frame = {i: (scaled(3, f, 40.0 * i), seq.names) for i, f in ((1, 1.3), (3, 0.9), (4, 0.8))}
    assert sorted(est.step(seq.stamps[3], frame)) == [1, 3]  # 2 unseen: its place to 3, who is in the frame
    assert est.dropped == 2 and sorted(est.people) == [1, 3]
    frame = {i: (scaled(4, 1.0, 40.0 * i), seq.names) for i in (1,)}
    assert sorted(est.step(seq.stamps[4], frame)) == [1] and sorted(est.people) == [1, 3]  # no one needs it
    frame = {i: (scaled(5, 1.0, 40.0 * i), seq.names) for i in (1, 5)}
    assert sorted(est.step(seq.stamps[5], frame)) == [1, 5] and est.dropped == 3  # 3's place, though few are here
    heights = {1: 100.0, 2: 120.0, 3: 80.0}
    assert nearest_people(heights, 2, set()) == [2, 1]
    assert nearest_people(heights, 2, {3}, keep=1.3) == [2, 3]  # 80 x 1.3 = 104 > 100
    assert keypoint_height(np.array([[0.0, 10.0, 0.9], [0.0, 50.0, 0.0], [0.0, np.nan, 1.0]])) == 0.0


def test_nan_keypoints_are_left_out_and_a_nan_frame_keeps_the_pose(seq: Sequence) -> None:
    est = BodyEstimator(seq.calibration, seq.ground)
    for t in range(5):
        est.step(seq.stamps[t], {0: (seq.keypoints[t], seq.names)})
    kp = seq.keypoints[5].copy()
    kp[[0, 3, 4]] = np.nan
    e = est.step(seq.stamps[5], {0: (kp, seq.names)})[0]
    assert np.all(np.isfinite(e.qpos)) and np.isfinite(e.reprojection_px) and e.reprojection_px < 10
    blank = est.step(seq.stamps[6], {0: (np.full_like(kp, np.nan), seq.names)})[0]
    assert np.all(np.isfinite(blank.qpos)) and np.isnan(blank.reprojection_px) and not blank.failing
    again = est.step(seq.stamps[7], {0: (seq.keypoints[7], seq.names)})[0]
    assert np.all(np.isfinite(again.qpos)) and again.resets == 0


def test_a_stamp_going_back_starts_everyone_over(seq: Sequence) -> None:
    est = BodyEstimator(seq.calibration, seq.ground)
    for t in range(10):
        est.step(seq.stamps[t], {0: (seq.keypoints[t], seq.names)})
    first = est.people[0]
    e = est.step(seq.stamps[2], {0: (seq.keypoints[2], seq.names)})[0]
    assert est.people[0] is not first and np.array_equal(e.qpos, e.kin_qpos)


def test_a_camera_without_calibration_is_one_clear_error(seq: Sequence) -> None:
    zero = CameraCalibration(
        seq.calibration.width, seq.calibration.height, np.zeros((3, 3)), np.zeros(5), camera_name="cam0_optical_frame"
    )
    with pytest.raises(KinematicFitError, match=r"cam0_optical_frame.*not calibrated"):
        BodyEstimator(zero, seq.ground)
    with pytest.raises(KinematicFitError, match="no ground plane"):
        BodyEstimator(seq.calibration, None)


@pytest.mark.parametrize(("every", "steps"), [(1, [1] * 10), (3, [3] * 10)])
def test_the_simulation_keeps_the_cameras_time(seq: Sequence, every: int, steps: list[int]) -> None:
    """At 10 fps (every 3rd frame of the 30 Hz sequence) each frame takes three 30 Hz control steps, so the
    simulated body moves as fast as the person; at 30 fps one."""
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None))
    frames = list(range(0, 11 * every, every))
    taken = []
    for i in frames:
        est.step(int(seq.stamps[i]), {3: (seq.keypoints[i], seq.names)})
        taken.append(est.people[3].steps)
    assert taken[:2] == [0, 0]  # the first fit has no velocity: the humanoid starts on the second
    assert np.diff(taken)[1:].tolist() == steps[1:]
    person = est.people[3]
    assert abs(person.sim_ns - int(seq.stamps[frames[-1]])) <= person.physics.humanoid.control_dt * 1e9 / 2


def test_25_fps_takes_six_control_steps_per_five_frames(seq: Sequence) -> None:
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None))
    t0 = int(seq.stamps[0])
    for k in range(11):  # 25 fps stamps over the 30 Hz keypoints (the pose barely moves in 40 ms)
        est.step(t0 + k * 40_000_000, {3: (seq.keypoints[k], seq.names)})
    assert est.people[3].steps == 11  # started on the second frame, 360 ms later: eleven 33 ms steps (10.8)


def test_a_gap_the_simulation_cannot_catch_up_with_starts_over(seq: Sequence) -> None:
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None, max_steps=2))
    for i in (0, 1, 2):  # started on the second frame, one step to the third
        est.step(int(seq.stamps[i]), {3: (seq.keypoints[i], seq.names)})
    est.step(int(seq.stamps[6]), {3: (seq.keypoints[6], seq.names)})  # 4 steps behind: more than 2
    person = est.people[3]
    assert person.steps == 1 and person.resets == 0 and person.sim_ns == int(seq.stamps[6])
    with pytest.raises(ValueError, match="max_steps"):
        BodyEstimator(seq.calibration, seq.ground, BodySettings(max_steps=0))


def test_the_root_filter_holds_out_a_jumping_fit_and_believes_a_lasting_one() -> None:
    from physpose.simpoe.estimator import RootFilter

    s = BodySettings()
    f = RootFilter(np.array([0.0, 0.0, 0.9]), np.zeros(3), 0)
    step = 33_333_333
    for k in range(1, 6):  # walking at 1.5 m/s along x: inside the gate, smoothed
        pos, vel, outlier = f.update(k * step, np.array([1.5 * k / 30, 0.0, 0.9]), s)
        assert not outlier
    assert vel[0] > 0.5 and abs(pos[0] - 1.5 * 5 / 30) < 0.1
    pos, _, outlier = f.update(6 * step, np.array([0.3, 2.0, 0.9]), s)  # a fit 2 m off: an outlier
    assert outlier and abs(pos[1]) < 0.05
    for k in range(7, 6 + s.root_outliers):  # the fit stays there: outliers, until it is believed again
        _, _, outlier = f.update(k * step, np.array([0.3, 2.0, 0.9]), s)
        assert outlier
    pos, vel, outlier = f.update((6 + s.root_outliers) * step, np.array([0.3, 2.0, 0.9]), s)
    assert not outlier and np.allclose(pos, [0.3, 2.0, 0.9]) and not vel.any()


def test_a_far_fit_pulls_the_body_on_a_leash_instead_of_teleporting_it(seq: Sequence) -> None:
    from physpose.humanoid.env import Physics

    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None))
    ph = Physics()
    q = ph.qpos.copy()
    q[:2] += np.array([1.0, 0.0])  # the fit's root a metre off the body's
    near = est._leashed(ph, q)
    assert np.linalg.norm(near[:2] - ph.qpos[:2]) == pytest.approx(est.settings.leash_m)
    assert np.array_equal(near[2:], q[2:])  # height, orientation and joints are the fit's
    q[:2] = ph.qpos[:2] + np.array([0.1, 0.0])
    assert np.array_equal(est._leashed(ph, q), q)  # within the leash: the fit itself


def test_each_reset_names_its_cause(seq: Sequence) -> None:
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None))
    for i in range(4):
        e = est.step(int(seq.stamps[i]), {3: (seq.keypoints[i], seq.names)})[3]
        assert e.cause is None and not e.failing
    person = est.people[3]
    ph = person.physics
    q_fit = ph.qpos.copy()
    assert est._off(person, q_fit) is None
    q_fit[:2] += [3.0, 0.0]  # the fit 3 m off (more than max_root_drift_m), the pose the body's
    assert est._off(person, q_fit) == "root"
    q_fit = ph.qpos.copy()
    q_fit[2] += 1.0  # the fit a metre higher: the simulated head is that far below the fit's
    assert est._off(person, q_fit) == "head"
    # a step that fails is reset, and says why: here any root drift at all is too much
    strict = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None, max_root_drift_m=1e-6))
    out = [strict.step(int(seq.stamps[i]), {3: (seq.keypoints[i], seq.names)})[3] for i in range(4)]
    assert [e.cause for e in out[2:]] == ["root", "root"] and all(e.failing for e in out[2:])
    assert out[-1].resets == 2 and out[-1].teleport_m > 0


def _zero_tracker(folder: Path, base: str = "expert") -> Path:
    """A learned tracker whose network offsets nothing (an all-zero MatMul): it acts as its base."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from physpose.policies.tracker import TrackerCard
    from physpose.simpoe.features import control_features

    h = Humanoid()
    dim = control_features(h, h.model.qpos0.copy(), np.zeros(h.nv), h.model.qpos0.copy(), np.zeros(h.nv)).size
    w = numpy_helper.from_array(np.zeros((dim, h.model.nu), np.float32), "w")
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["feature", "w"], ["action"])],
        "zero_tracker",
        [helper.make_tensor_value_info("feature", TensorProto.FLOAT, ["batch", dim])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", h.model.nu])],
        [w],
    )
    folder.mkdir(parents=True, exist_ok=True)
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(folder / "tracker.onnx"))
    TrackerCard(
        base=base,
        expert_cost=10.0,
        bound_bw=0.05,
        bound_nm=10.0,
        action_scale=0.2,
        feature_size=dim,
        files={"tracker": "tracker.onnx"},
        licence="test",
    ).save(folder)
    return folder


def test_a_learned_tracker_acts_instead_of_the_expert_within_its_cards_bound(seq: Sequence, tmp_path: Path) -> None:
    folder = _zero_tracker(tmp_path / "tracker")
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(tracker=str(folder)))
    assert est.tracker is not None and est._bound == est.tracker.card.bound  # the card's bound, not 0.4 BW
    out = [est.step(t, {3: (kp, seq.names)})[3] for t, kp in zip(seq.stamps[:30], seq.keypoints[:30], strict=True)]
    person = est.people[3]
    assert person.expert is not None and person.expert.settings.residual_cost == 10.0  # the base it learned on
    force = np.array([np.linalg.norm(e.residual[:3]) for e in out]) / Humanoid().weight
    assert force.max() <= 0.05 + 1e-9 and est.times.policy > 0
    assert all(np.isfinite(e.qpos).all() for e in out) and person.steps >= 25
    # nothing learned: the tracker is its base, the expert at the card's price and bound
    from physpose.humanoid.control import ResidualBound
    from physpose.humanoid.expert import ExpertSettings

    # (while the tracker's anchor has not moved: then both follow the fit itself)
    base = BodySettings(expert=ExpertSettings(residual_cost=10.0), bound=ResidualBound(0.05, 10.0))
    plain = BodyEstimator(seq.calibration, seq.ground, base)
    again = BodyEstimator(seq.calibration, seq.ground, BodySettings(tracker=str(folder)))
    same = 0
    for t, kp in zip(seq.stamps[:30], seq.keypoints[:30], strict=True):
        a, b = again.step(t, {3: (kp, seq.names)})[3], plain.step(t, {3: (kp, seq.names)})[3]
        anchor = again.people[3].anchor
        if anchor.yaw != 0 or anchor.offset.any():
            break
        np.testing.assert_allclose(a.qpos, b.qpos, atol=1e-9)
        same += 1
    assert same >= 5
    # a reference base applies no residual at all; a folder without a tracker is one clear error
    ref = BodyEstimator(
        seq.calibration, seq.ground, BodySettings(tracker=str(_zero_tracker(tmp_path / "r", "reference")))
    )
    e = [ref.step(t, {1: (kp, seq.names)})[1] for t, kp in zip(seq.stamps[:5], seq.keypoints[:5], strict=True)]
    assert all(np.abs(x.residual).max() == 0 for x in e)
    with pytest.raises(ModelCardError, match="tracker"):
        BodyEstimator(seq.calibration, seq.ground, BodySettings(tracker=str(tmp_path / "nothing")))


def test_the_tracker_follows_the_fit_anchored_within_its_training_leash(seq: Sequence, tmp_path: Path) -> None:
    """As in its training (physpose.humanoid.reference), the tracker follows the fit turned and shifted to
    within LEASH_M and LEASH_DEG of the body: a fit whose heading and place jump does not become a goal the
    tracker never saw; the pose check compares the body with what it follows."""
    from physpose.humanoid import quat
    from physpose.humanoid.reference import LEASH_DEG, LEASH_M

    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(tracker=str(_zero_tracker(tmp_path / "t"))))
    for i in range(6):
        est.step(int(seq.stamps[i]), {3: (seq.keypoints[i], seq.names)})
    person = est.people[3]
    assert person.physics is not None
    body = person.physics.qpos.copy()
    fit = body.copy()
    fit[:2] += [0.6, 0.0]  # a fit 0.6 m away and turned 40 degrees
    fit[3:7] = quat.mul(quat.yaw_quat(np.radians(40.0)), fit[3:7])
    person.anchor.follow(fit, body, LEASH_M, np.radians(LEASH_DEG))
    goal = person.anchor.qpos(fit)
    assert np.linalg.norm(goal[:2] - body[:2]) <= LEASH_M + 1e-9
    assert abs(float(quat.wrap_angle(quat.yaw(goal[3:7]) - quat.yaw(body[3:7])))) <= np.radians(LEASH_DEG) + 1e-9
    np.testing.assert_allclose(goal[7:], fit[7:])  # the joints are the fit's
    assert est._off(person, fit, goal) is None  # the body is where it follows from: not apart
    far = fit.copy()
    far[7:] += 0.8  # every joint 0.8 rad off what the body does: apart by more than max_drift_m 0.2
    est.settings = replace(est.settings, max_drift_m=0.2)
    assert est._off(person, fit, goal) is None
    assert est._off(person, fit, person.anchor.qpos(far)) == "pose"


def test_joint_smoothing_filters_the_fits_the_body_follows(seq: Sequence) -> None:
    kp = noisy(seq)

    def jitter(w: float) -> float:
        est = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None, joint_smoothing=w))
        hq = Humanoid().actuator_qpos
        fits = []
        for i in range(12):
            est.step(int(seq.stamps[i]), {3: (kp[i], seq.names)})
            fits.append(est.people[3].fits[-1][1][hq])
        return float(np.abs(np.diff(fits, axis=0)).mean())

    assert jitter(0.8) < 0.5 * jitter(0.0)


def test_follow_simulates_a_kinematic_estimate_made_elsewhere(seq: Sequence) -> None:
    """BodyEstimator.follow: the same filters, controller and checks as step, given qpos instead of keypoints
    (an egocentric estimate, or the true body to measure the controller alone)."""
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None))
    out = [est.follow(t, {5: q})[5] for t, q in zip(seq.stamps[:40], seq.qpos[:40], strict=True)]
    person = est.people[5]
    assert person.started and person.steps >= 35 and person.names == ()
    assert all(np.isnan(e.reprojection_px) for e in out)  # no keypoints, no reprojection
    np.testing.assert_array_equal(out[0].qpos, seq.qpos[0])  # the first frame is the estimate itself
    err = [np.linalg.norm(e.bodies - j, axis=1).mean() for e, j in zip(out, seq.joints[:40], strict=True)]
    assert np.mean(err) < 0.1 and out[-1].resets == 0  # the expert follows the true body closely
    force = np.array([np.linalg.norm(e.residual[:3]) for e in out]) / Humanoid().weight
    assert force.max() <= DEFAULT_BOUND.force_bw + 1e-9
    # a frame without an estimate (NaN) keeps the body going toward the last one; a wrong shape is an error
    held = est.follow(seq.stamps[40], {5: np.full_like(seq.qpos[40], np.nan)})[5]
    assert np.isfinite(held.qpos).all()
    with pytest.raises(ValueError, match="person 5: qpos of shape"):
        est.follow(seq.stamps[41], {5: seq.qpos[41][:10]})


def test_follow_takes_the_estimates_own_velocities_instead_of_differencing_its_noise(seq: Sequence) -> None:
    """An estimate that has its own velocities (a regressor's) is followed with them: the body's reference
    velocity is the given one, not the finite difference of two noisy qpos, and the body jitters less; a
    non-finite velocity falls back to the differences, a wrong shape is an error."""
    rng = np.random.default_rng(0)
    hq = Humanoid().actuator_qpos
    noisy_q = seq.qpos.copy()
    noisy_q[:, :3] += rng.normal(0.0, 0.01, (len(noisy_q), 3))
    noisy_q[:, hq] += rng.normal(0.0, 0.03, (len(noisy_q), len(hq)))
    settings = BodySettings(policy=None, smoothing=0.0)

    def followed(velocities: bool) -> tuple[BodyEstimator, np.ndarray]:
        est = BodyEstimator.follower(settings)
        out = []
        for t, q, v in zip(seq.stamps, noisy_q, seq.qvel, strict=True):
            out.append(est.follow(t, {2: q}, {2: v} if velocities else None)[2].qpos[hq])
        return est, np.array(out)

    given, with_v = followed(True)
    differenced, without = followed(False)
    # what it followed on the last frame (the root's linear velocity is the root filter's, either way)
    np.testing.assert_allclose(given.people[2].velocity[3:], seq.qvel[-1][3:])
    assert not np.allclose(differenced.people[2].velocity[3:], seq.qvel[-1][3:], atol=0.5)
    assert np.abs(np.diff(with_v, 2, axis=0)).mean() < 0.8 * np.abs(np.diff(without, 2, axis=0)).mean()
    est = BodyEstimator.follower(settings)
    for t, q in zip(seq.stamps[:3], seq.qpos[:3], strict=True):
        est.follow(t, {2: q}, {2: np.full(len(seq.qvel[0]), np.nan)})
    expected = np.empty(len(seq.qvel[0]))
    dt = (seq.stamps[2] - seq.stamps[1]) / 1e9
    mujoco.mj_differentiatePos(Humanoid().model, expected, dt, seq.qpos[1], seq.qpos[2])
    np.testing.assert_allclose(est.people[2].velocity[3:], expected[3:], atol=1e-9)
    with pytest.raises(ValueError, match="person 2: qvel of shape"):
        est.follow(seq.stamps[3], {2: seq.qpos[3]}, {2: seq.qvel[3][:5]})


def test_joint_prediction_smooths_the_joints_without_the_filters_lag(seq: Sequence) -> None:
    """With the estimate's own velocities, joint_prediction carries the last filtered joint angles forward by
    them before the blend: the filtered angles the body follows are as smooth as the plain exponential filter's
    but nearer the truth (no lag); without finite velocities it is the plain filter."""
    rng = np.random.default_rng(1)
    hq = Humanoid().actuator_qpos
    noisy_q = seq.qpos.copy()
    noisy_q[:, hq] += rng.normal(0.0, 0.03, (len(noisy_q), len(hq)))

    def filtered(prediction: bool, velocities: np.ndarray) -> np.ndarray:
        settings = BodySettings(policy=None, joint_smoothing=0.5, joint_prediction=prediction)
        est = BodyEstimator.follower(settings)
        out = []
        for t, q, v in zip(seq.stamps[:60], noisy_q[:60], velocities[:60], strict=True):
            est.follow(t, {4: q}, {4: v})
            out.append(est.people[4].fits[-1][1][hq])
        return np.array(out)

    truth = seq.qpos[:60, hq]
    plain, predicted = filtered(False, seq.qvel), filtered(True, seq.qvel)
    lag = float(np.abs(plain - truth)[5:].mean())
    assert float(np.abs(predicted - truth)[5:].mean()) < 0.8 * lag, lag
    raw = float(np.abs(np.diff(noisy_q[:60, hq], axis=0)).mean())
    assert float(np.abs(np.diff(predicted, axis=0)).mean()) < 0.8 * raw
    no_velocity = filtered(True, np.full_like(seq.qvel, np.nan))
    np.testing.assert_allclose(no_velocity, plain, atol=1e-12)


def test_a_follower_needs_no_camera_and_follows_like_the_camera_estimator(seq: Sequence) -> None:
    """BodyEstimator.follower(): no calibration, `follow` alone (the egocentric estimator's physical estimate),
    the same bodies as an estimator with a camera given the same qpos; keypoints and a SimPoE policy refused."""
    with_camera = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=None))
    follower = BodyEstimator.follower(BodySettings(policy=None))
    for t, q in zip(seq.stamps[:30], seq.qpos[:30], strict=True):
        a, b = with_camera.follow(t, {1: q})[1], follower.follow(t, {1: q})[1]
        np.testing.assert_allclose(b.bodies, a.bodies, atol=1e-9)
    assert follower.people[1].fit is None and follower.people[1].steps >= 25
    with pytest.raises(ValueError, match="follower"):
        follower.step(int(seq.stamps[30]), {1: (noisy(seq)[30], seq.names)})
    with pytest.raises(ValueError, match="no SimPoE policy"):
        BodyEstimator.follower(BodySettings(policy="default"))
    with pytest.raises(KinematicFitError, match="no camera calibration"):
        BodyEstimator(None, None, BodySettings(policy=None))  # the camera estimator still checks its camera


def test_the_trackers_root_gains_set_its_expert_base_and_keep_a_turning_body_on_its_heading(
    seq: Sequence, tmp_path: Path
) -> None:
    """`tracker_root_gains` replaces the root gains the tracker's expert base was trained with (8, 2, 1 rad/s):
    with the trained heading gain a turning body falls behind the turn, its anchor forgives it and the lag
    stays; a stiffer heading keeps it on the fit's heading."""
    from physpose.humanoid import quat

    folder = str(_zero_tracker(tmp_path / "t"))

    def heading_error(gains: tuple[float, float, float] | None) -> float:
        est = BodyEstimator(seq.calibration, seq.ground, BodySettings(tracker=folder, tracker_root_gains=gains))
        errors = []
        for t, q in zip(seq.stamps, seq.qpos, strict=True):
            e = est.follow(int(t), {0: q})[0]
            errors.append(abs(float(quat.wrap_angle(quat.yaw(e.qpos[3:7]) - quat.yaw(q[3:7])))))
        settings = est.people[0].expert.settings  # type: ignore[union-attr]
        assert settings.residual_cost == 10.0  # the card's price in either case
        if gains is not None:
            assert (settings.root_omega, settings.yaw_omega, settings.xy_omega) == gains
        return float(np.degrees(np.mean(errors)))

    trained, stiff = heading_error(None), heading_error((8.0, 20.0, 4.0))
    assert stiff < 0.7 * trained, (trained, stiff)
    with pytest.raises(ValueError, match="tracker_root_gains"):
        BodyEstimator(seq.calibration, seq.ground, BodySettings(tracker=folder, tracker_root_gains=(8.0, -1.0, 1.0)))
