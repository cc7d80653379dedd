"""What ROS 2 consumers read: the external definitions (REP-155's hri_msgs, Autoware's predicted objects,
people_msgs) as upstream wrote them, physpose's bytes of them decoded by an independent CDR decoder
(mcap_ros2's, parsing the upstream text), the humanoid's URDF against the simulation, and the two nodes
that publish them."""

from __future__ import annotations

import hashlib
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic
from physpose.nodes.hri_bodies import HriBodies
from physpose.nodes.predicted_paths import PredictedPaths

from physpose.humanoid.model import Humanoid
from physpose.humanoid.urdf import urdf
from physpose.interfaces import human_pose, human_poses, msg_class, msgdef, serialize
from physpose.interfaces.convert import header
from physpose.interfaces.hri import OPENPOSE_18, joint_state, root_transform, skeleton2d
from physpose.interfaces.prediction import object_uuid, people, predicted_objects
from physpose.node import Context, NodeOptions
from physpose.testing import NodeRig

ROOT = Path(__file__).resolve().parent.parent
EXTERNAL = ROOT / "msgs" / "external"
SEP = "=" * 80


def test_external_definitions_are_the_recorded_upstream_files() -> None:
    text = (EXTERNAL / "README.md").read_text()
    recorded = {path: digest for digest, path in re.findall(r"^([0-9a-f]{64})  (\S+\.msg)$", text, re.M)}
    files = sorted(str(p.relative_to(EXTERNAL)) for p in EXTERNAL.glob("*/*.msg"))
    assert files and sorted(recorded) == files
    for name in files:
        assert hashlib.sha256((EXTERNAL / name).read_bytes()).hexdigest() == recorded[name], name


def _independent_decoder(type_name: str) -> Any:
    """mcap_ros2's decoder of `type_name`, from a schema whose external sections are the upstream files."""
    sections = msgdef(type_name).split(SEP + "\n")
    out = []
    for i, section in enumerate(sections):
        name = type_name.replace("/msg/", "/") if i == 0 else section.split("\n", 1)[0].removeprefix("MSG: ")
        pkg, leaf = name.split("/")
        upstream = EXTERNAL / pkg / f"{leaf}.msg"
        if upstream.is_file():
            body = upstream.read_text()
            section = body if i == 0 else f"MSG: {name}\n{body}"
        out.append(section if section.endswith("\n") else section + "\n")
    return generate_dynamic(type_name, (SEP + "\n").join(out))[type_name]


def _pose(qpos: np.ndarray, stamp: int = 2_000_000_000) -> Any:
    h = Humanoid()
    return human_pose(
        stamp, "ground", list(h.hinge_names), qpos, np.arange(h.nv, dtype=np.float64) * 0.01, [], np.zeros(0)
    )


def _random_qpos(rng: np.random.Generator) -> np.ndarray:
    h = Humanoid()
    q = np.zeros(h.nq)
    q[:3] = [0.3, -1.2, 0.9]
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    lo, hi = h.model.jnt_range[1:, 0], h.model.jnt_range[1:, 1]
    q[7:] = rng.uniform(lo, hi) * 0.6
    return q


def _trajectories(stamp_ns: int = 5_000_000_000) -> Any:
    n, hist_steps, k, t = 2, 3, 3, 4
    hist = np.array([[[0.0, 0.0], [0.4, 0.0], [0.8, 0.0]], [[2.0, 2.0], [2.0, 1.6], [2.0, 1.2]]], np.float32)
    samples = np.zeros((k, n, t, 2), np.float32)
    for s in range(k):
        for a in range(n):
            for step in range(t):
                samples[s, a, step] = hist[a, -1] + (step + 1) * np.array([0.4, 0.1 * (s - 1)]) * (1 - 2 * a)
    cls = msg_class("physpose_msgs/msg/AgentTrajectories")
    stamp = header(stamp_ns, "ground").stamp
    return cls(
        header=header(stamp_ns + 10_000_000, "ground"),
        forecast_stamp=stamp,
        agent_ids=np.array([4, 9], np.uint32),
        num_agents=n,
        history_steps=hist_steps,
        num_samples=k,
        num_steps=t,
        dt=0.4,
        history=hist.reshape(-1),
        samples=samples.reshape(-1),
        weights=np.array([0.5, 0.3, 0.2], np.float32),
    )


def test_our_bytes_decode_with_an_independent_decoder() -> None:
    rng = np.random.default_rng(0)
    pose = _pose(_random_qpos(rng))
    kp = np.column_stack([rng.uniform(0, 640, 17), rng.uniform(0, 480, 17), rng.uniform(0, 1, 17)])
    from physpose.keypoints.skeleton import COCO_17

    skel = skeleton2d(1_500_000_123, "cam0", COCO_17, kp, 640, 480)
    decoded = _independent_decoder("hri_msgs/msg/Skeleton2D")(serialize(skel))
    assert decoded.header.stamp.sec == 1 and decoded.header.stamp.nanosec == 500_000_123
    assert decoded.header.frame_id == "cam0" and len(decoded.skeleton) == 18
    for i, name in enumerate(OPENPOSE_18):
        p = decoded.skeleton[i]
        if name == "neck":  # the shoulders' midpoint, the lower of their confidences
            a, b = kp[COCO_17.index("left_shoulder")], kp[COCO_17.index("right_shoulder")]
            want = ((a[0] + b[0]) / 2 / 640, (a[1] + b[1]) / 2 / 480, min(a[2], b[2]))
        else:
            row = kp[COCO_17.index(name)]
            want = (row[0] / 640, row[1] / 480, row[2])
        assert (p.x, p.y, p.c) == pytest.approx(want, abs=1e-6), name

    ids = msg_class("hri_msgs/msg/IdsList")(header=header(3, "cam0"), ids=["b3", "b12"])
    assert _independent_decoder("hri_msgs/msg/IdsList")(serialize(ids)).ids == ["b3", "b12"]

    js = _independent_decoder("sensor_msgs/msg/JointState")(serialize(joint_state(pose, 3)))
    assert js.name[0] == "abdomen_x_b3" and len(js.name) == 28
    assert np.allclose(js.position, pose.qpos[7:]) and np.allclose(js.velocity, pose.qvel[6:])

    tf = msg_class("tf2_msgs/msg/TFMessage")(transforms=[root_transform(pose, 3)])
    t = _independent_decoder("tf2_msgs/msg/TFMessage")(serialize(tf)).transforms[0]
    assert t.child_frame_id == "body_b3" and t.header.frame_id == "ground"
    q = pose.qpos
    assert (t.transform.rotation.w, t.transform.rotation.x) == pytest.approx((q[3], q[4]))

    traj = _trajectories()
    decode = _independent_decoder("autoware_perception_msgs/msg/PredictedObjects")
    objects = decode(serialize(predicted_objects(traj)))
    assert objects.header.stamp.sec == 5 and objects.header.frame_id == "ground" and len(objects.objects) == 2
    first = objects.objects[0]
    assert bytes(first.object_id.uuid) == object_uuid(4).tobytes()
    assert first.classification[0].label == 7 and first.shape.type == 1  # PEDESTRIAN, CYLINDER
    assert [p.confidence for p in first.kinematics.predicted_paths] == pytest.approx([0.5, 0.3, 0.2])
    path = first.kinematics.predicted_paths[2]
    assert path.time_step.sec == 0 and path.time_step.nanosec == 400_000_000 and len(path.path) == 4
    want = np.asarray(traj.samples).reshape(3, 2, 4, 2)[2, 0]
    assert np.allclose([(p.position.x, p.position.y) for p in path.path], want, atol=1e-6)
    initial = first.kinematics.initial_pose_with_covariance.pose
    assert (initial.position.x, initial.position.y) == pytest.approx((0.8, 0.0))
    assert first.kinematics.initial_twist_with_covariance.twist.linear.x == pytest.approx(1.0)  # 0.4 m per 0.4 s

    crowd = _independent_decoder("people_msgs/msg/People")(serialize(people(traj)))
    assert [p.name for p in crowd.people] == ["4", "9"]
    assert (crowd.people[1].velocity.x, crowd.people[1].velocity.y) == pytest.approx((0.0, -1.0))


def _fk(text: str, root_pos: np.ndarray, root_quat: np.ndarray, angles: dict[str, float]) -> dict[str, np.ndarray]:
    """World positions of a URDF's links: the tree walked with its origins, axes and joint angles."""
    robot = ET.fromstring(text)
    children: dict[str, list[ET.Element]] = {}
    for j in robot.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j)  # type: ignore[union-attr]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, root_quat)
    root = next(link.get("name") for link in robot.findall("link") if link.get("name", "").startswith("body_"))
    out = {root: root_pos}
    stack = [(root, root_pos, rot.reshape(3, 3))]
    while stack:
        name, pos, r = stack.pop()
        for j in children.get(name, []):
            origin = j.find("origin")
            xyz = np.array([float(v) for v in origin.get("xyz").split()])  # type: ignore[union-attr]
            child_pos = pos + r @ xyz
            child_r = r
            if j.get("type") == "revolute":
                axis = np.array([float(v) for v in j.find("axis").get("xyz").split()])  # type: ignore[union-attr]
                quat = np.zeros(4)
                mujoco.mju_axisAngle2Quat(quat, axis, angles[j.get("name")])  # type: ignore[index]
                m = np.zeros(9)
                mujoco.mju_quat2Mat(m, quat)
                child_r = r @ m.reshape(3, 3)
            child = j.find("child").get("link")  # type: ignore[union-attr]
            out[child] = child_pos  # type: ignore[index]
            stack.append((child, child_pos, child_r))  # type: ignore[arg-type]
    return out


def test_the_urdf_with_the_joint_states_puts_every_link_where_the_simulation_has_its_body() -> None:
    h = Humanoid()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = _random_qpos(rng)
        pose = _pose(q)
        js = joint_state(pose, 7)
        text = urdf(h.model, "b7")
        links = _fk(text, q[:3], q[3:7], dict(zip(js.name, js.position, strict=True)))
        h.data.qpos[:] = q
        mujoco.mj_kinematics(h.model, h.data)
        for b in range(1, h.model.nbody):
            name = h.model.body(b).name
            link = "body_b7" if name == "pelvis" else f"{name}_b7"
            assert np.allclose(links[link], h.data.xpos[b], atol=1e-6), name
    robot = ET.fromstring(urdf(h.model, "b7"))
    assert len([j for j in robot.findall("joint") if j.get("type") == "revolute"]) == 28
    assert len(robot.findall("link/visual")) >= h.model.ngeom - 1  # every body geometry but the floor


def test_hri_bodies_publishes_rep155_topics_for_each_body() -> None:
    ctx = Context()
    rng = np.random.default_rng(2)
    try:
        node = HriBodies(NodeOptions(context=ctx))
        outs = {
            "/humans/bodies/tracked": "hri_msgs/msg/IdsList",
            "/tf": "tf2_msgs/msg/TFMessage",
            "/humans/bodies/b3/joint_states": "sensor_msgs/msg/JointState",
            "/humans/bodies/b5/joint_states": "sensor_msgs/msg/JointState",
            "/humans/bodies/b3/urdf": "std_msgs/msg/String",
            "/humans/bodies/b5/skeleton2d": "hri_msgs/msg/Skeleton2D",
        }
        ins = {"/body_poses": "physpose_msgs/msg/HumanPoses", "/keypoints": "physpose_msgs/msg/Keypoints2D"}
        rig = NodeRig(node, ins, outs)
        for frame in range(2):
            stamp = 1_000_000_000 + frame * 33_333_333
            poses = [_pose(_random_qpos(rng), stamp) for _ in range(2)]
            rig.send(human_poses(stamp, "ground", [3, 5], poses), "/body_poses")
        names = ["nose", "left_shoulder", "right_shoulder"]
        kp = msg_class("physpose_msgs/msg/Keypoints2D")(
            header=header(stamp, "cam0"),
            keypoint_names=names,
            num_people=2,
            keypoints=np.array([[10, 20, 0.9], [30, 40, 0.8], [50, 60, 0.7]] * 2, np.float32).reshape(-1),
            boxes=np.zeros(8, np.float32),
            scores=np.ones(2, np.float32),
            track_ids=np.array([-1, 5], np.int32),
            image_width=100,
            image_height=200,
        )
        rig.send(kp, "/keypoints")
        got = rig.received
        assert [m.ids for m in got["/humans/bodies/tracked"]] == [["b3", "b5"], ["b3", "b5"]]
        assert len(got["/humans/bodies/b3/joint_states"]) == 2 and len(got["/humans/bodies/b5/joint_states"]) == 2
        assert [t.child_frame_id for t in got["/tf"][-1].transforms] == ["body_b3", "body_b5"]
        assert len(got["/humans/bodies/b3/urdf"]) == 1 and "<robot" in got["/humans/bodies/b3/urdf"][0].data
        (skel,) = got["/humans/bodies/b5/skeleton2d"]  # the untracked person (-1) gets none
        neck = skel.skeleton[1]
        assert (neck.x, neck.y, neck.c) == pytest.approx((0.4, 0.25, 0.7))
        assert "/humans/bodies/b-1/skeleton2d" not in {p.topic for p in node.publishers}
    finally:
        ctx.close()


def test_predicted_paths_publishes_each_new_forecast_once() -> None:
    ctx = Context()
    try:
        node = PredictedPaths(NodeOptions(context=ctx))
        outs = {"/objects": "autoware_perception_msgs/msg/PredictedObjects", "/people": "people_msgs/msg/People"}
        rig = NodeRig(node, {"/trajectories": "physpose_msgs/msg/AgentTrajectories"}, outs)
        traj = _trajectories()
        rig.send(traj)
        rig.send(traj)  # republished: same forecast_stamp
        rig.send(_trajectories(6_000_000_000))
        assert len(rig.received["/objects"]) == 2 and len(rig.received["/people"]) == 2
        assert node.forecasts == 2
    finally:
        ctx.close()


def test_every_node_can_publish_diagnostics_that_ros_tools_decode() -> None:
    from physpose.node import Node

    ctx = Context()
    try:
        node = Node("worker", NodeOptions(context=ctx, parameter_overrides={"diagnostics_s": 0.05}))
        pub = node.create_publisher("std_msgs/msg/String", "/out")
        node.create_subscription("std_msgs/msg/String", "/in", lambda m: pub.publish(m))
        rig = NodeRig(node, {"/in": "std_msgs/msg/String"}, {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"})
        string = msg_class("std_msgs/msg/String")
        for i in range(3):
            rig.send(string(data=str(i)))
        rig.spin_until(lambda: len(rig.received["/diagnostics"]) >= 1)  # the node's own timer
        node.report_status(1, "input is late")
        node.publish_diagnostics()
        node.publish_diagnostics()
        rig.executor.spin_until_idle()
        decode = _independent_decoder("diagnostic_msgs/msg/DiagnosticArray")
        arrays = [decode(serialize(m)) for m in rig.received["/diagnostics"]]
        warned, calm = arrays[-2].status[0], arrays[-1].status[0]
        assert warned.name == "/worker" and warned.level == 1 and warned.message == "input is late"
        assert calm.level == 0 and calm.message == "ok"
        first = {kv.key: kv.value for kv in arrays[0].status[0].values}
        assert float(first["/out published/s"]) > 0 and float(first["/in received/s"]) > 0
        assert first["dropped"] == "0" and first["decode errors"] == "0" and first["callback errors"] == "0"
    finally:
        ctx.close()
    with pytest.raises(Exception, match="diagnostics_s"):
        Node("bad", NodeOptions(context=Context(), parameter_overrides={"diagnostics_s": -1.0}))


def test_diagnostics_count_the_cpu_of_each_nodes_callbacks() -> None:
    """A callback that burns 20 ms of its thread's CPU per message: the node's callback CPU counts at least
    that much per message, its busy time no less, and /diagnostics reports both as percentages."""
    import time

    from physpose.node import Node

    def burn(_: object) -> None:
        start = time.thread_time_ns()
        while time.thread_time_ns() - start < 20_000_000:
            pass

    ctx = Context()
    try:
        node = Node("burner", NodeOptions(context=ctx))
        node.create_subscription("std_msgs/msg/String", "/in", burn)
        idle = Node("idle", NodeOptions(context=ctx))
        idle.create_subscription("std_msgs/msg/String", "/in", lambda m: None)
        rig = NodeRig(node, {"/in": "std_msgs/msg/String"}, {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"})
        rig.executor.add_node(idle)
        string = msg_class("std_msgs/msg/String")
        for i in range(5):
            rig.send(string(data=str(i)))
        rig.spin_until(lambda: node.callbacks >= 5 and idle.callbacks >= 5, timeout=60)
        assert node.callback_cpu_ns >= 5 * 20_000_000 and node.callback_wall_ns >= node.callback_cpu_ns * 0.99
        assert idle.callback_cpu_ns < node.callback_cpu_ns / 10
        node.publish_diagnostics()
        rig.spin_until(lambda: len(rig.received["/diagnostics"]) >= 1, timeout=60)
        values = {kv.key: kv.value for kv in rig.received["/diagnostics"][-1].status[0].values}
        cpu, busy = float(values["callback cpu %"]), float(values["callback busy %"])
        assert cpu > 0 and busy >= cpu * 0.99
    finally:
        ctx.close()
