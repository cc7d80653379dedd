"""Third-person body estimation: the kinematic fit to 2D keypoints, followed by a simulated humanoid.

SimPoE (thesis ch. 5) without its learned correction: per camera frame and tracked person, KinPose
(physpose.simpoe.kinfit) fits the humanoid's qpos to that person's keypoints, and the inverse-dynamics
expert (physpose.humanoid.expert, `act_to`) drives that person's own simulated humanoid (Physics +
Environment: its own MuJoCo world) one 30 Hz control step toward the fit, within the residual bound. The
physics is what makes the estimate physically plausible (feet that do not slide or sink, no jitter); the
fit is what keeps it on the image.

The simulation keeps the camera's time: between frames k-1 and k it takes as many 30 Hz control steps as
fit into the interval (the simulated time of each person is kept and stepped while it is more than half a
control step behind the frame's stamp: one step per frame at 30 fps, 6 per 5 frames at 25 fps, 3 per frame
at 10 fps; at most `max_steps` per frame, a longer gap starts the person over at the fit). Each step of
the interval from frame k-1 to k drives the humanoid toward fit k with the fits' velocity over that interval
(finite differences, smoothed exponentially: `smoothing`; `lead`), plus `feedforward` times the change of
that velocity as feed-forward acceleration; PD feedback on the whole state takes up the simulation's
drift. (`lead=False` tracks the fits as the expert tracks a clip: fit k-1 and its velocity as the
reference, the change of velocity fed forward; on a generated turn that lags a frame and follows worse.)
A person seen for the first time is given its kinematic fit until a second fit gives the fits' velocity;
the humanoid then starts there, moving with it (one started at rest behind a walking person lags it by
tens of centimetres within a second, having no force but its feet to catch up with); after a reset it
starts at the fit with the fits' velocity. Before the physics follows a fit, its root is filtered (`RootFilter`: an
alpha-beta filter whose gate holds out a root that jumps further than a person moves) and held on a leash
of `leash_m` around the simulated body's root: a fit that is far away (a monocular fit's depth) pulls the
body with what the controller can give rather than teleporting it. A step fails when MuJoCo's instability
check fires, when the simulated head is more than `head_drop_m` below the fit's, when the simulated pose
is more than `max_drift_m` from the fit's root-relative (mean over the 15 bodies), or when the root is
more than `max_root_drift_m` from the fit's (without a leash: the bodies `max_drift_m` from the fit's);
the humanoid is then reset to the current fit and the person's reset count goes up.

People come by track id. Each id keeps its KinematicFit and its humanoid until it has not been seen for
`timeout_s`; at most `max_people` are followed at once: the nearest (`nearest_people`: the tallest in the
picture, a person already followed keeping their place unless a newcomer is `keep_nearer` times as tall;
one outranked is dropped at once, and so is one not in the frame whose place someone in it needs), the
rest of the frame's people left without a body. A stamp that goes backwards forgets everyone.

With a learned SimPoE policy (`policy`: a model folder, physpose.simpoe.policy), the fit is first refined
by the refinement unit (n iterations, `refine`), the expert drives toward the refined pose, and the control
generation unit corrects the expert's action: residual PD target angles (`residual_angles`), meta-PD gains
per substep (`meta_pd`) and residual wrench (bounded again). The three switches are Table 5.2's ablations
at inference (the policy trained once with all parts on, the part left out when running). The policy's
value of each state is published; with the card's fail-safe threshold kappa > 0 the value fail-safe of
physpose.policies.failsafe (EgoPose's: a value below kappa times its running mean for the card's number of
frames in a row) resets the humanoid to the fit before the step's own failure checks would.

With a learned tracker (`tracker`: a folder of `physpose train tracker`, physpose.policies.tracker), the
tracker acts instead of the expert and of a policy's control generation (a policy still refines the fit):
the expert of its card (its residual price) plans toward the fit, the card's bound holds the residual, and
the network's servo-target offsets are added, as in its training. It follows the fit through an anchor, as
it followed its training's clips (physpose.humanoid.reference.Anchor, LEASH_M and LEASH_DEG): the fit turned
and shifted so that it stays within 0.15 m and 8 degrees of the body, instead of `leash_m` alone (without
a heading leash, a fit whose heading is off was a goal it never saw). The "pose" check then compares the
body with the anchored fit, "root" with the fit itself. The same failure checks and resets apply (a reset
puts the anchor back on the fit); it has no value function, so no value fail-safe.

With `contact_lock`, the fit's feet are held where they touch the floor before the body follows it
(physpose.humanoid.contacts.ContactLock: the root shifted so that a stance foot neither slides nor sinks).

`follow` takes kinematic estimates made elsewhere (qpos per track id) instead of keypoints: the same
filters, controller and checks, for a consumer with its own estimate, or the true body to measure the
controller alone (physpose eval body's "... on the true body" rows). `BodyEstimator.follower(settings)` is
one without a camera, for `follow` alone (the egocentric estimator's physical estimate: physpose.egopose).

One world per person, not several humanoids in one MuJoCo model: Physics, the Controller and the expert
address one humanoid's qpos, dofs and actuators; MuJoCo's instability check resets the whole data (one
person's blow-up would teleport all of them); and people seen by one camera never touch, so a shared
world would add only their contact pairs. Not measured: MuJoCo's cost grows with the bodies either way, so
a shared world could save only the per-call Python overhead, at the price of all of the above.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.calibration import CameraCalibration
from physpose.calibration.ground import GroundPlane, ground_to_pixel
from physpose.humanoid.contacts import ContactLock, ContactSettings
from physpose.humanoid.control import DEFAULT_BOUND, Action, ResidualBound
from physpose.humanoid.env import Environment, Physics
from physpose.humanoid.expert import Expert, ExpertSettings, check_root_gains
from physpose.humanoid.kinematics import body_positions
from physpose.humanoid.model import Humanoid
from physpose.humanoid.reference import LEASH_DEG, LEASH_M, Anchor
from physpose.humanoid.tasks import FreeTask
from physpose.policies.action import ActionSpace
from physpose.policies.failsafe import FailSafe
from physpose.simpoe.features import control_features
from physpose.simpoe.kinfit import KinematicFit, KinFitResult, KinFitSettings
from physpose.simpoe.policy import SimpoePolicy

if TYPE_CHECKING:
    from physpose.policies.tracker import TrackerPolicy

__all__ = ["BodyEstimate", "BodyEstimator", "BodySettings", "Person", "RootFilter", "keypoint_height", "nearest_people"]

Array = NDArray[np.float64]

# the expert's gains for following fits: the root's horizontal position and heading as firm as its height
# and tilt (1 and 2 rad/s for a clip, where an anchor follows the body; here the fit is where the body is:
# on a generated 2 s turn, 3 and 4 rad/s lag up to 40 degrees behind the turn and reset)
FOLLOW_EXPERT = ExpertSettings(xy_omega=8.0, yaw_omega=8.0)


_FIT = KinFitSettings()
_CONTACTS = ContactSettings()


@dataclass(frozen=True)
class BodySettings:
    """How the estimator fits, simulates and keeps people."""

    fit: KinFitSettings = _FIT  # KinFitSettings()
    physics: bool = True  # False: KinPose only (the fit is the estimate)
    residual: bool = True  # False: the residual wrench off (bound 0), an ablation
    timeout_s: float = 1.0  # a person unseen this long is dropped
    max_people: int = 5  # most people followed at once: the nearest (the tallest in the picture)
    keep_nearer: float = 1.25  # a newcomer takes a followed person's place when this many times as tall
    bound: ResidualBound = DEFAULT_BOUND  # the residual root wrench's bound (when residual is on)
    expert: ExpertSettings = FOLLOW_EXPERT  # the inverse-dynamics controller's gains
    feedforward: float = 0.5  # scale of the feed-forward acceleration from the fits' second differences
    lead: bool = True  # PD toward the newest fit (True) or toward the one before it, fed forward (False)
    smoothing: float = 0.7  # weight of the previous reference velocity in the new one (exponential; 0: none):
    # finite differences of fits to noisy keypoints jitter, and the humanoid would follow the jitter
    max_velocity: float = 30.0  # rad/s (and m/s) clamp of each finite-difference velocity: a jumping fit
    head_drop_m: float = 0.4  # a step fails when the simulated head is this far below the fit's head
    max_drift_m: float = 0.5  # ... or when the bodies are this far (mean) from the fit's (leash_m 0), or, with
    # a leash, when the pose is this far root-relative (mean over the bodies) or the root `max_root_drift_m`
    leash_m: float = 0.25  # the reference's root is kept within this of the body's (horizontally): a fit
    # further away pulls the body with what the controller can give instead of teleporting it (0: no leash)
    max_root_drift_m: float = 2.0  # with a leash: the root this far from the fit's is a failure
    joint_smoothing: float = 0.0  # with physics: weight of the previous fit's joint angles in the new one
    # (exponential; 0: none): the simulated body follows filtered joint angles, not a noisy fit's jitter
    joint_prediction: bool = False  # with joint_smoothing and an estimate's own velocities (`follow`): the
    # previous joint angles carried forward by those velocities before the blend (a complementary filter,
    # which smooths without the exponential filter's lag)
    contact_lock: bool = False  # with physics: the fit's feet held where they touch the floor before the body
    # follows it (physpose.humanoid.contacts: the root shifted so that a stance foot does not slide or sink)
    contacts: ContactSettings = _CONTACTS  # ContactSettings(): ... and how
    max_dt_s: float = 0.2  # frames further apart than this restart the finite differences (no velocity)
    max_steps: int = 6  # most control steps per frame (the simulated time catches up with the stamps)
    # the reference's root, filtered before the physics follows it (`RootFilter`): a monocular fit's depth
    # jumps by metres when a foot is lost; the humanoid follows a root that moves as a person can
    root_gate_mps: float = 4.0  # a fit whose root is further from the prediction than this speed allows is an
    # outlier (0: no filter)
    root_gate_min_m: float = 0.25  # ... but never a gate tighter than this (m)
    root_alpha: float = 0.6  # alpha-beta filter of the root position: share of the innovation taken
    root_beta: float = 0.2  # ... and into the velocity
    root_outliers: int = 6  # after this many outliers in a row the fit is believed again (the filter restarts)
    policy: str | None = None  # a SimPoE model folder ("default": models/simpoe); None: the expert alone
    refine: bool = True  # with a policy: the refinement unit refines the fit (False: "w/o Refine")
    meta_pd: bool = True  # with a policy: its meta-PD gains (False: unit gains, "w/o Meta-PD")
    residual_angles: bool = True  # with a policy: its PD target corrections (False: "w/o ResAngle")
    fail_safe: bool = True  # with a policy: the value fail-safe (when its card has a threshold)
    policy_control: bool = True  # with a policy: its control generation corrects the expert's action (False:
    # the policy only refines the fit, which the expert alone follows: "refinement + expert")
    tracker: str | None = None  # a learned tracker's folder (physpose train tracker; "default": models/tracker)
    # with a tracker: its expert base's root gains (tilt, heading, horizontal; rad/s), None: those it was trained
    # with (its card's: 8, 2, 1 before stage 8). That heading gain lets a turning body fall 25-45 deg behind its fit
    tracker_root_gains: tuple[float, float, float] | None = None
    # acts instead of `expert` (and of a policy's control generation; a policy still refines the fit): its
    # base expert at the card's residual cost and bound, plus its offsets


class ControlPolicy(Protocol):
    """What the estimator needs of a SimPoE policy (physpose.simpoe.policy.SimpoePolicy; training passes
    its own numpy copy)."""

    @property
    def action(self) -> ActionSpace: ...

    def refine(self, fit: KinematicFit, qpos: Array, keypoints: Array, iterations: int | None = None) -> Array: ...

    def correction(self, feature: Array) -> Array: ...

    def value(self, feature: Array) -> float: ...


# training's hook: (person, control feature, the expert's action, the policy's correction) -> the correction
# to apply (exploration noise, recording)
ControlHook = Callable[["Person", Array, Action, Array], Array]


@dataclass(frozen=True)
class BodyEstimate:
    """One person's estimate for one frame. qpos/qvel: the simulated humanoid (ground frame of the
    calibration: z up, floor at z = 0), or the fit's with physics off; kin_qpos: the kinematic fit;
    bodies (15, 3): world positions in HUMANOID_BODIES order; residual (6,): the root force (N) and torque
    (N m) in the heading frame that the step applied; resets: this person's resets so far; failing: this
    frame's step failed and the humanoid was reset to the fit; reprojection_px: mean pixel distance of
    the estimate's keypoint points, projected through the calibration, to the keypoints used (NaN when
    none were usable)."""

    person: int
    qpos: Array
    qvel: Array
    kin_qpos: Array
    bodies: Array
    residual: Array
    resets: int
    failing: bool
    reprojection_px: float
    value: float = math.nan  # the policy's value of the state (NaN without a policy)
    fail_safe: bool = False  # the value fail-safe reset the humanoid on this frame
    refined_qpos: Array | None = None  # the refinement unit's pose (None without one)
    teleport_m: float = 0.0  # a reset on this frame moved the bodies this far (mean over the 15, m)
    cause: str | None = None  # why this frame's humanoid was reset: the simulation's failure (MuJoCo's check),
    # "head" (fell below the fit's head), "pose" (apart from the fit, root-relative), "root" (the root that far
    # from the fit's) or "value" (the value fail-safe); None: no reset


@dataclass
class RootFilter:
    """An alpha-beta filter of the reference's root position with an innovation gate.

    Each fit's root (x, y, z) is compared with the filter's prediction; within the gate (the distance a
    person moving at `gate_mps` covers since the last fit, at least `gate_min_m`) the filter takes `alpha`
    of the innovation into the position and `beta` / dt into the velocity; beyond it the fit is an outlier
    and the prediction stands in for its root (the joints are the fit's), until `outliers` in a row restart
    the filter on the fit (the person did move there).
    """

    pos: Array
    vel: Array
    stamp_ns: int
    rejected: int = 0

    def update(self, stamp_ns: int, root: Array, s: BodySettings) -> tuple[Array, Array, bool]:
        """(position, velocity, outlier) for a fit whose root is `root` at `stamp_ns`."""
        dt = (stamp_ns - self.stamp_ns) / 1e9
        if not 0 < dt <= s.max_dt_s:
            self.pos, self.vel, self.stamp_ns, self.rejected = root.copy(), np.zeros(3), stamp_ns, 0
            return self.pos.copy(), self.vel.copy(), False
        pred = self.pos + self.vel * dt
        innovation = root - pred
        self.stamp_ns = stamp_ns
        if float(np.linalg.norm(innovation)) > max(s.root_gate_min_m, s.root_gate_mps * dt):
            self.rejected += 1
            if self.rejected > s.root_outliers:
                self.pos, self.vel, self.rejected = root.copy(), np.zeros(3), 0
                return self.pos.copy(), self.vel.copy(), False
            self.pos = pred
            return self.pos.copy(), self.vel.copy(), True
        self.rejected = 0
        self.pos = pred + s.root_alpha * innovation
        self.vel = self.vel + s.root_beta * innovation / dt
        return self.pos.copy(), self.vel.copy(), False


@dataclass
class Person:
    """What the estimator keeps per track id."""

    id: int
    names: tuple[str, ...]
    humanoid: Humanoid  # of its fit and its physics
    fit: KinematicFit | None  # None in a follower (no camera: kinematic estimates come in, no keypoints)
    physics: Physics | None
    env: Environment | None
    expert: Expert | None
    last_seen_ns: int
    scratch: mujoco.MjData  # forward kinematics of the estimate (reprojection)
    fits: list[tuple[int, Array]] = field(default_factory=list)  # (stamp, qpos) of the last two fits
    velocity: Array | None = None  # the smoothed reference velocity of the last fit
    started: bool = False  # the humanoid holds a state
    resets: int = 0
    steps: int = 0
    fail_safe: FailSafe | None = None  # the value fail-safe (with a policy whose card calibrated one)
    fail_safes: int = 0
    sim_ns: int = 0  # the simulated time of the humanoid, on the stamps' clock
    root: RootFilter | None = None  # the reference root's filter (physics on, root_gate_mps > 0)
    contacts: ContactLock | None = None  # the fit's contact-aware processing (contact_lock)
    anchor: Anchor = field(default_factory=Anchor)  # with a tracker: where the fit is followed from (the
    # fit turned and shifted to within the tracker's leash of the body, as its training's references were)


@dataclass
class StageTimes:
    """Seconds spent per stage over all frames (what a benchmark reports)."""

    fit: float = 0.0
    refine: float = 0.0
    policy: float = 0.0
    physics: float = 0.0
    frames: int = 0
    people: int = 0


class BodyEstimator:
    """Keeps one KinematicFit and one simulated humanoid per tracked person (see the module's doc)."""

    def __init__(
        self,
        calibration: CameraCalibration | None,
        ground: GroundPlane | None,
        settings: BodySettings = BodySettings(),
        *,
        policy: ControlPolicy | None = None,
        hook: ControlHook | None = None,
        follower: bool = False,
    ) -> None:
        if settings.timeout_s <= 0 or settings.max_people < 1 or settings.max_steps < 1 or settings.keep_nearer < 1:
            raise ValueError(
                f"timeout_s must be positive, max_people and max_steps at least 1, keep_nearer at least 1 ({settings})"
            )
        gains = settings.tracker_root_gains
        if gains is not None:
            check_root_gains(gains, "tracker_root_gains")
        self.settings = settings
        self.calibration = calibration
        self.ground = ground
        self.people: dict[int, Person] = {}
        self.dropped = 0  # people dropped after timeout_s
        self.times = StageTimes()
        self._last_ns: int | None = None
        self._bound = settings.bound if settings.residual else ResidualBound(0.0, 0.0)
        if policy is None and settings.policy is not None:
            policy = SimpoePolicy(None if settings.policy == "default" else settings.policy)
        self.policy = policy
        self.hook = hook
        self.tracker: TrackerPolicy | None = None
        self._tracker_expert: ExpertSettings | None = None  # its expert base: as trained, or with the root gains
        if settings.tracker is not None and settings.physics:
            # imported here: the tracker's features are this package's (physpose.simpoe.features)
            from physpose.policies.tracker import TrackerPolicy

            self.tracker = TrackerPolicy(None if settings.tracker == "default" else settings.tracker)
            trained = self.tracker.expert_settings
            self._tracker_expert = trained if gains is None else trained.with_root_gains(gains)
            if self.tracker.card.base == "expert":
                self._bound = self.tracker.card.bound if settings.residual else ResidualBound(0.0, 0.0)
        card = getattr(policy, "card", None)
        self._kappa = float(getattr(card, "fail_safe_kappa", 0.0)) if settings.fail_safe else 0.0
        self._consecutive = int(getattr(card, "fail_safe_consecutive", 1))
        self._camera = not follower
        if self._camera:  # checks the camera now, not at the first person: one KinematicFitError naming it
            KinematicFit(Humanoid(), ["nose"], calibration, ground, settings.fit)

    @classmethod
    def follower(cls, settings: BodySettings = BodySettings()) -> BodyEstimator:
        """An estimator without a camera, for `follow` alone: kinematic estimates made elsewhere in, each
        followed by its simulated body (the same controller, filters and checks). No policy (a SimPoE
        policy refines keypoint fits) and no value fail-safe; a tracker, if the settings name one."""
        if settings.policy is not None:
            raise ValueError("a follower takes no SimPoE policy (it has no keypoints to refine)")
        return cls(None, None, settings, follower=True)

    # ---- people ----------------------------------------------------------------------------------

    def _new_person(self, pid: int, names: tuple[str, ...], stamp_ns: int) -> Person:
        s = self.settings
        if s.physics:
            physics = Physics(bound=self._bound)
            humanoid = physics.humanoid
            env = Environment(physics, FreeTask())
            expert = Expert(physics, None, s.expert if self._tracker_expert is None else self._tracker_expert)
        else:
            humanoid, physics, env, expert = Humanoid(), None, None, None
        fit = KinematicFit(humanoid, names, self.calibration, self.ground, s.fit) if self._camera else None
        person = Person(pid, names, humanoid, fit, physics, env, expert, stamp_ns, mujoco.MjData(humanoid.model))
        if self._kappa > 0 and physics is not None:
            person.fail_safe = FailSafe("value", self._kappa, consecutive=self._consecutive)
        return person

    def clear(self) -> None:
        """Forget everyone (a stream that starts over)."""
        self.people.clear()
        self._last_ns = None

    # ---- one frame -------------------------------------------------------------------------------

    def step(
        self, stamp_ns: int, people: Mapping[int, tuple[NDArray[np.floating], Sequence[str]]]
    ) -> dict[int, BodyEstimate]:
        """One camera frame: each tracked person's keypoints ((K, 3): u, v, confidence; NaN or low
        confidence left out) and their names, by track id. Returns the estimate of each person in it."""
        if not self._camera:
            raise ValueError("this body estimator is a follower (no camera): it takes qpos (follow), not keypoints")
        self._begin(stamp_ns)
        out: dict[int, BodyEstimate] = {}
        s = self.settings
        if len(people) > s.max_people:
            heights = {pid: keypoint_height(kp) for pid, (kp, _) in people.items()}
            chosen = nearest_people(heights, s.max_people, set(self.people), s.keep_nearer)
            for pid in set(people) - set(chosen):
                if self.people.pop(pid, None) is not None:  # outranked by someone nearer: their place now
                    self.dropped += 1
            people = {pid: people[pid] for pid in chosen}
        # places held by people not in this frame (unseen for under timeout_s) go to those in it who need them,
        # the longest unseen first
        short = sum(p not in self.people for p in people) - (s.max_people - len(self.people))
        if short > 0:
            absent = sorted((p for p in self.people if p not in people), key=lambda p: self.people[p].last_seen_ns)
            for pid in absent[:short]:
                del self.people[pid]
                self.dropped += 1
        for pid in sorted(people, key=lambda p: (p not in self.people, p)):
            keypoints, names = people[pid]
            person = self._person(pid, tuple(str(n) for n in names), stamp_ns)
            if person is not None:
                out[pid] = self._estimate(person, stamp_ns, np.asarray(keypoints, dtype=np.float64))
        self.times.frames += 1
        self.times.people += len(out)
        return out

    def _begin(self, stamp_ns: int) -> None:
        """A frame's start: a stamp that goes backwards forgets everyone; people unseen too long are dropped."""
        if self._last_ns is not None and stamp_ns < self._last_ns:
            self.clear()
        self._last_ns = stamp_ns
        timeout = self.settings.timeout_s
        for pid in [p for p, person in self.people.items() if (stamp_ns - person.last_seen_ns) / 1e9 > timeout]:
            del self.people[pid]
            self.dropped += 1

    def _person(self, pid: int, names: tuple[str, ...], stamp_ns: int) -> Person | None:
        """This frame's person `pid` (new, or started over for another keypoint layout; None: max_people
        already followed)."""
        person = self.people.get(pid)
        if person is not None and person.names != names:
            person = None  # another keypoint layout: start this person over
        if person is None:
            if len(self.people) - (pid in self.people) >= self.settings.max_people:
                return None
            person = self.people[pid] = self._new_person(pid, names, stamp_ns)
        person.last_seen_ns = stamp_ns
        return person

    def follow(
        self,
        stamp_ns: int,
        people: Mapping[int, NDArray[np.floating]],
        velocities: Mapping[int, NDArray[np.floating]] | None = None,
    ) -> dict[int, BodyEstimate]:
        """One frame of kinematic estimates made elsewhere (qpos in the ground frame, MuJoCo's layout, by
        track id): each person's simulated body follows its qpos as it would follow a fit (the same filters,
        controller and failure checks; no keypoints, so no reprojection error). What a consumer with its own
        kinematic estimate uses (e.g. an egocentric one, or ground truth to measure the controller alone).

        `velocities` (qvel, MuJoCo's layout, by track id) are the estimate's own velocities, where it has them
        (a regressor's): the body follows them instead of the finite differences of successive qpos, which
        jitter with each estimate's noise (ego tracked mode, val: 4.1 -> 2.2 teleports a minute). The root's
        linear velocity stays the root filter's where that runs (`root_gate_mps`), as for a fit."""
        self._begin(stamp_ns)
        out: dict[int, BodyEstimate] = {}
        for pid in sorted(people, key=lambda p: (p not in self.people, p)):
            q = np.asarray(people[pid], dtype=np.float64)
            person = self._person(pid, (), stamp_ns)
            if person is None:
                continue
            if q.shape != (person.humanoid.model.nq,):
                raise ValueError(f"person {pid}: qpos of shape {q.shape}, not ({person.humanoid.model.nq},)")
            fitted = bool(np.isfinite(q).all())
            q_fit = q if fitted else (person.fits[-1][1] if person.fits else q)
            if not np.isfinite(q_fit).all():
                continue  # nothing usable yet
            v = None if velocities is None or not fitted else velocities.get(pid)
            if v is not None:
                v = np.asarray(v, dtype=np.float64)
                if v.shape != (person.humanoid.model.nv,):
                    raise ValueError(f"person {pid}: qvel of shape {v.shape}, not ({person.humanoid.model.nv},)")
                if not np.isfinite(v).all():
                    v = None  # a non-finite velocity: the finite differences instead
            out[pid] = self._follow(person, stamp_ns, q_fit, fitted, time.perf_counter(), q_fit, None, None, v)
        self.times.frames += 1
        self.times.people += len(out)
        return out

    def _velocity(self, person: Person, stamp_ns: int, q: Array, m: mujoco.MjModel) -> Array | None:
        """Finite-difference velocity from the previous fit to q (None: no previous fit close enough)."""
        if not person.fits:
            return None
        t0, q0 = person.fits[-1]
        dt = (stamp_ns - t0) / 1e9
        if not 0 < dt <= self.settings.max_dt_s:
            return None
        v = np.empty(m.nv)
        mujoco.mj_differentiatePos(m, v, dt, q0, q)
        return np.clip(v, -self.settings.max_velocity, self.settings.max_velocity)

    def _estimate(self, person: Person, stamp_ns: int, keypoints: Array) -> BodyEstimate:
        s = self.settings
        t0 = time.perf_counter()
        assert person.fit is not None  # step() checks the camera
        result: KinFitResult = person.fit.fit(keypoints)
        t1 = time.perf_counter()
        self.times.fit += t1 - t0
        q_kin = result.qpos
        refined = None
        if self.policy is not None and s.refine and result.fitted:
            refined = q_fit = self.policy.refine(person.fit, q_kin, keypoints)
            t2 = time.perf_counter()
            self.times.refine += t2 - t1
            t1 = t2
        else:
            q_fit = q_kin
        return self._follow(person, stamp_ns, q_fit, result.fitted, t1, q_kin, refined, keypoints)

    def _follow(
        self,
        person: Person,
        stamp_ns: int,
        q_fit: Array,
        fitted: bool,
        t1: float,
        q_kin: Array,
        refined: Array | None,
        keypoints: Array | None,
        v_given: Array | None = None,
    ) -> BodyEstimate:
        """The simulated body of this frame, following the (refined) fit q_fit; t1: when the fit was done;
        v_given: the estimate's own velocity, used in place of the finite difference from the last fit."""
        s = self.settings
        m = person.humanoid.model
        if not fitted and not person.fits:  # nothing usable and nothing before: no velocity either
            v_fit = np.zeros(m.nv)
            v_prev = None
        else:
            if s.joint_smoothing > 0 and person.fits and fitted and person.physics is not None:
                last_ns, q_last = person.fits[-1]  # the fits' joint angles filtered (exponentially)
                if 0 < (stamp_ns - last_ns) / 1e9 <= s.max_dt_s:
                    hq = person.humanoid.actuator_qpos
                    q_fit = q_fit.copy()
                    if s.joint_prediction and v_given is not None and np.all(np.isfinite(v_given)):
                        q_last = q_last.copy()  # carried forward by the estimate's own joint velocities
                        q_last[hq] += (stamp_ns - last_ns) / 1e9 * v_given[person.humanoid.actuator_dof]
                    q_fit[hq] = s.joint_smoothing * q_last[hq] + (1.0 - s.joint_smoothing) * q_fit[hq]
            v_new = self._velocity(person, stamp_ns, q_fit, m)
            if v_new is not None and v_given is not None:
                v_new = np.clip(v_given, -s.max_velocity, s.max_velocity)
            v_prev = person.velocity if v_new is not None else None
            v_fit = np.zeros(m.nv) if v_new is None else v_new
            if v_prev is not None and s.smoothing > 0:
                v_fit = s.smoothing * v_prev + (1.0 - s.smoothing) * v_fit
        residual = np.zeros(6)
        failing = False
        cause: str | None = None
        value = math.nan
        fail_safe = False
        teleport_m = 0.0
        if person.physics is not None and s.root_gate_mps > 0 and fitted:
            if person.root is None:
                person.root = RootFilter(q_fit[:3].copy(), np.zeros(3), stamp_ns)
            else:
                q_fit = q_fit.copy()
                q_fit[:3], v_root, _ = person.root.update(stamp_ns, q_fit[:3], s)
                v_fit = v_fit.copy()
                v_fit[:3] = v_root
        q_seen = q_fit  # the fit as the next frame's finite differences start from (before contacts)
        if person.physics is not None and s.contact_lock and fitted:
            if person.contacts is None:
                person.contacts = ContactLock(person.physics.humanoid, s.contacts)
            dt = (stamp_ns - person.fits[-1][0]) / 1e9 if person.fits else 0.0
            q_fit, v_out = person.contacts(q_fit, v_fit, dt if 0 < dt <= s.max_dt_s else 0.0)
            assert v_out is not None
            v_fit = v_out
        waiting = not person.started and not person.fits  # no velocity yet: the humanoid starts on the next fit
        if person.physics is None or person.env is None or person.expert is None or waiting:
            qpos, qvel = q_fit.copy(), v_fit.copy()
            bodies = body_positions(person.humanoid, q_fit[None], person.scratch)[0]
        else:
            ph = person.physics
            step_ns = round(ph.humanoid.control_dt * 1e9)
            steps = (stamp_ns - person.sim_ns + step_ns // 2) // step_ns if person.started else 0
            if not person.started or not person.fits or steps > s.max_steps:
                ph.reset(q_fit, v_fit)  # a start, or a gap the simulation would not catch up with: start over
                person.started = True
                person.sim_ns = stamp_ns
            elif steps > 0:
                _, q_prev = person.fits[-1]
                v_ref = v_prev if v_prev is not None else v_fit
                a_ff = s.feedforward * (v_fit - v_ref) / ph.humanoid.control_dt
                applied = []
                for _ in range(steps):
                    if self.tracker is not None:  # the learned tracker toward the anchored fit
                        tp = time.perf_counter()
                        q_goal = person.anchor.qpos(q_fit)
                        anchored = person.anchor.qvel
                        action = self.tracker.act_to(person.expert, q_goal, anchored(v_fit), anchored(a_ff))
                        self.times.policy += time.perf_counter() - tp
                    else:
                        q_goal = self._leashed(ph, q_fit)
                        if s.lead:
                            action = person.expert.act_to(q_goal, v_fit, a_ff).action
                        else:
                            action = person.expert.act_to(q_prev, v_ref, a_ff).action
                    if self.policy is not None and self.tracker is None and s.policy_control:
                        tp = time.perf_counter()
                        action, value = self._control(person, action, q_goal, v_fit)
                        self.times.policy += time.perf_counter() - tp
                    ts = person.env.step(action)
                    person.steps += 1
                    person.sim_ns += step_ns
                    applied.append(ts.report.residual if ts.report is not None else np.zeros(6))
                    if self.tracker is not None:
                        person.anchor.follow(q_fit, ph.qpos, LEASH_M, math.radians(LEASH_DEG))
                    # the pose against the anchored fit (a tracker's); a leashed fit has the fit's own pose
                    goal = q_goal if self.tracker is not None else None
                    cause = ts.failure if ts.failure is not None else self._off(person, q_fit, goal)
                    failing = cause is not None
                    if person.fail_safe is not None and np.isfinite(value):
                        fail_safe = person.fail_safe.check(value, ph.head_height()) and not failing
                    if fail_safe:
                        cause = "value"
                    if failing or fail_safe:
                        break
                residual = np.mean(applied, axis=0)  # the mean wrench over the interval's steps
                if failing or fail_safe:
                    before = ph.body_positions()
                    ph.reset(q_fit, v_fit)
                    person.anchor = Anchor()
                    person.sim_ns = stamp_ns
                    jump = np.linalg.norm(ph.body_positions() - before, axis=1).mean()
                    teleport_m = float(jump) if np.isfinite(jump) else math.inf
                    person.resets += 1
                    person.fail_safes += int(fail_safe)
            qpos, qvel = ph.qpos.copy(), ph.qvel.copy()
            bodies = ph.body_positions()
            self.times.physics += time.perf_counter() - t1
        if fitted:
            person.fits = [*person.fits[-1:], (stamp_ns, q_seen.copy())]
            person.velocity = v_fit.copy()
        return BodyEstimate(
            person.id,
            qpos,
            qvel,
            q_kin.copy(),
            bodies,
            residual,
            person.resets,
            failing,
            math.nan if keypoints is None else self._reprojection(person, qpos, keypoints),
            value,
            fail_safe,
            None if refined is None else refined.copy(),
            teleport_m,
            cause,
        )

    def _control(self, person: Person, base: Action, q_ref: Array, v_ref: Array) -> tuple[Action, float]:
        """The policy's correction of the expert's action toward the (refined) fit, and its value."""
        assert self.policy is not None and person.physics is not None
        s, ph = self.settings, person.physics
        feature = control_features(ph.humanoid, ph.qpos, ph.qvel, q_ref, v_ref)
        x = self.policy.correction(feature)
        if self.hook is not None:
            x = self.hook(person, feature, base, x)
        space = self.policy.action
        x = np.array(x, dtype=np.float64)
        if not s.residual_angles:
            x[: space.nu] = 0.0
        if not s.meta_pd:
            x[space.nu + 6 :] = 0.0
        if not s.residual:
            x[space.nu : space.nu + 6] = 0.0
        value = self.policy.value(feature) if self._kappa > 0 or self.hook is None else math.nan
        return space.correct(base, x), value

    def _leashed(self, ph: Physics, q_fit: Array) -> Array:
        """The fit with its root moved horizontally to within `leash_m` of the simulated body's root."""
        lim = self.settings.leash_m
        gap = q_fit[:2] - ph.qpos[:2]
        dist = float(np.linalg.norm(gap))
        if lim <= 0 or dist <= lim:
            return q_fit
        q = q_fit.copy()
        q[:2] = ph.qpos[:2] + gap * (lim / dist)
        return q

    def _off(self, person: Person, q_fit: Array, q_goal: Array | None = None) -> str | None:
        """Why the simulated body has come apart from the fit ("head": the head too low; "pose": the pose
        too far from the one it follows, `q_goal`, the fit or the tracker's anchored fit; "root": the root
        too far from the fit's), or None."""
        assert person.physics is not None
        ph = person.physics
        fit_bodies = body_positions(ph.humanoid, q_fit[None], person.scratch)[0]
        goal_bodies = fit_bodies if q_goal is None else body_positions(ph.humanoid, q_goal[None], person.scratch)[0]
        sim_bodies = ph.body_positions()
        if not np.all(np.isfinite(sim_bodies)):
            return "diverged"
        head = ph.humanoid.body_ids.tolist().index(ph.model.body("head").id)
        if sim_bodies[head, 2] < fit_bodies[head, 2] - self.settings.head_drop_m:
            return "head"
        if self.settings.leash_m <= 0 and self.tracker is None:
            far = np.linalg.norm(sim_bodies - fit_bodies, axis=1).mean() > self.settings.max_drift_m
            return "pose" if far else None
        root = 0  # the pelvis: the first of the 15 bodies (physpose.humanoid.model.BODY_NAMES)
        rel = (sim_bodies - sim_bodies[root]) - (goal_bodies - goal_bodies[root])
        if float(np.linalg.norm(rel, axis=1).mean()) > self.settings.max_drift_m:
            return "pose"
        if np.linalg.norm(sim_bodies[root] - fit_bodies[root]) > self.settings.max_root_drift_m:
            return "root"
        return None

    def _reprojection(self, person: Person, qpos: Array, keypoints: Array) -> float:
        """Mean pixel distance of qpos's keypoint points, projected, to the keypoints the fit could use."""
        fit = person.fit
        assert self.calibration is not None and self.ground is not None and fit is not None
        conf = np.nan_to_num(keypoints[:, 2], nan=0.0)
        used = np.all(np.isfinite(keypoints), axis=1) & (conf > fit.settings.min_confidence)
        if not used.any():
            return math.nan
        d = person.scratch
        d.qpos[:] = qpos
        mujoco.mj_kinematics(fit.model, d)
        pixels = ground_to_pixel(self.ground, self.calibration, fit.points.world(d)[used])
        err = np.linalg.norm(pixels - keypoints[used, :2], axis=1)
        return float(np.nanmean(err)) if np.isfinite(err).any() else math.nan


def keypoint_height(keypoints: NDArray[np.floating]) -> float:
    """A person's height in the picture (px): the vertical extent of their confident, finite keypoints
    ((K, 3): u, v, confidence); 0 with fewer than two."""
    kp = np.asarray(keypoints, dtype=np.float64)
    ok = np.isfinite(kp[:, :2]).all(axis=1) & (np.nan_to_num(kp[:, 2]) > 0)
    return float(np.ptp(kp[ok, 1])) if ok.sum() >= 2 else 0.0


def nearest_people(heights: Mapping[int, float], k: int, followed: set[int], keep: float = 1.25) -> list[int]:
    """The `k` people nearest the camera by their height in the picture (`heights`: px by id; a person
    twice as tall is about half as far), those already `followed` counted `keep` times as tall so that two
    people of about one size do not take turns; ties to the followed, then the lower id."""
    rank = sorted(heights, key=lambda p: (-heights[p] * (keep if p in followed else 1.0), p not in followed, p))
    return rank[:k]
