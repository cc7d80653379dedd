"""Same-host shared memory (iceoryx2) beside Zenoh: loaned messages arrive as read-only views without a copy,
Zenoh carries them only for subscribers that need it, and the lifetime rules hold (a view kept past its
callback, a slow subscriber, a crashed process holding samples)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from physpose.bus import BusError, ZenohSettings
from physpose.bus.shm import ShmContext, ShmError, ShmPublisher, ShmSubscriber
from physpose.interfaces import msg_class, time_from_ns
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor, Spinner
from physpose.qos import QoS
from physpose.testing import wait_for

IMAGE = "sensor_msgs/msg/Image"


@pytest.fixture
def shm_pair(zenoh_endpoint: str) -> Iterator[tuple[Context, Context]]:
    """Two buses with shared memory, as two processes of one host would have them (router in the first)."""
    a = Context(ZenohSettings(endpoint=zenoh_endpoint, shm=True))
    b = Context(ZenohSettings(endpoint=zenoh_endpoint, shm=True, host_router=False))
    try:
        yield a, b
    finally:
        b.close()
        a.close()


def image(value: int, width: int = 8) -> Any:
    header = msg_class("std_msgs/msg/Header")(stamp=time_from_ns(value), frame_id="cam")
    return msg_class(IMAGE)(
        header=header,
        height=1,
        width=width,
        encoding="mono8",
        is_bigendian=0,
        step=width,
        data=np.full(width, value % 256, np.uint8),
    )


def linked(pub: Any, spin: SingleThreadedExecutor | None = None) -> None:
    """Until the other bus's subscription has opened the publisher's shared memory and the routes are known."""
    assert wait_for(lambda: pub._shm_wanted(), spin=spin), "the subscriber never opened the shared memory"
    pub.node.bus.same_host.update_routes()


def test_a_loaned_image_arrives_as_a_read_only_view_without_zenoh(shm_pair: tuple[Context, Context]) -> None:
    a, b = shm_pair
    pub = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
    got: list[Any] = []
    sub_node = Node("flow", NodeOptions(context=b))
    sub = sub_node.create_subscription(IMAGE, "/image", got.append)
    spin = SingleThreadedExecutor()
    spin.add_node(sub_node)
    linked(pub)
    assert pub._zenoh_needed is False  # its only subscriber reads shared memory
    frames = []
    for i in range(5):
        with pub.borrow_loaned_message(480 * 640 * 3) as loan:
            assert loan.shm is not None  # the array lies in shared memory
            loan.msg.data[:] = i + 1  # written in place: the CDR is placed around it at publish
            loan.msg.header.frame_id, loan.msg.encoding = "cam0", "bgr8"
            loan.msg.height, loan.msg.width, loan.msg.step = 480, 640, 1920
            pub.publish_loaned(loan)
        frames.append(i + 1)
    assert wait_for(lambda: len(got) == 5, spin=spin)
    assert [int(m.data[0]) for m in got] == frames and all(int(m.data[-1]) == m.data[0] for m in got)
    assert all(m.encoding == "bgr8" and m.width == 640 and m.header.frame_id == "cam0" for m in got)
    assert all(not m.data.flags.writeable for m in got)
    with pytest.raises(ValueError):
        got[0].data[0] = 0  # a receiver cannot write the publisher's memory
    assert sub._shm.received == 5 and sub.dropped == 0


def test_zenoh_still_carries_every_message_to_a_bus_without_shared_memory(
    shm_pair: tuple[Context, Context], zenoh_endpoint: str
) -> None:
    """A subscriber that is not a same-host physpose one (a ROS 2 node, another machine): Zenoh goes on, and the
    shared-memory subscriber does not get the messages twice."""
    a, b = shm_pair
    c = Context(ZenohSettings(endpoint=zenoh_endpoint, host_router=False))  # no shared memory
    try:
        pub = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
        nodes = [Node("shm", NodeOptions(context=b)), Node("plain", NodeOptions(context=c))]
        got: dict[str, list[Any]] = {"shm": [], "plain": []}
        spin = SingleThreadedExecutor()
        for node, key in zip(nodes, got, strict=True):
            node.create_subscription(IMAGE, "/image", got[key].append)
            spin.add_node(node)
        linked(pub)
        assert wait_for(lambda: (pub.node.bus.same_host.update_routes() or pub._zenoh_needed) is True)

        def warm() -> bool:  # until Zenoh's route to the plain bus is up too
            pub.publish(image(200))
            return bool(got["shm"]) and bool(got["plain"])

        assert wait_for(warm, spin=spin)
        spin.spin_for(0.3)
        got["shm"].clear(), got["plain"].clear()
        for i in range(10):
            pub.publish(image(i))
        assert wait_for(lambda: len(got["shm"]) == 10 and len(got["plain"]) == 10, spin=spin)
        spin.spin_for(0.3)
        assert [int(m.data[0]) for m in got["shm"]] == list(range(10))  # each once, in order
        assert [int(m.data[0]) for m in got["plain"]] == list(range(10))
    finally:
        c.close()


def test_a_subscriber_keeping_messages_gets_copies_past_its_borrow_limit(shm_pair: tuple[Context, Context]) -> None:
    """Views kept past the callback stay valid and unchanged while the publisher goes on; past max_borrowed - 1
    held samples, new ones are copied out, so the pool never runs dry."""
    a, b = shm_pair
    pub = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
    kept: list[Any] = []
    node = Node("keeper", NodeOptions(context=b))
    sub = node.create_subscription(IMAGE, "/image", kept.append)
    spin = SingleThreadedExecutor()
    spin.add_node(node)
    linked(pub)
    for i in range(30):
        pub.publish(image(i, width=1000))
        assert wait_for(lambda i=i: len(kept) == i + 1, spin=spin)
    limit = sub._shm.shm.limits.max_borrowed
    assert sub._shm.shm.borrowed == limit - 1 and sub._shm.shm.copied == 30 - (limit - 1)
    assert [int(m.data[0]) for m in kept] == list(range(30)) and all((m.data == m.data[0]).all() for m in kept)
    kept.clear()  # the views go, the samples go back
    assert wait_for(lambda: sub._shm.shm.borrowed == 0)
    pub.publish(image(99))
    assert wait_for(lambda: len(kept) == 1, spin=spin) and sub._shm.shm.copied == 30 - (limit - 1)


def test_a_slow_subscriber_never_blocks_the_publisher(shm_pair: tuple[Context, Context]) -> None:
    a, b = shm_pair
    pub = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
    slow = Node("slow", NodeOptions(context=b))
    slow.create_subscription(IMAGE, "/image", lambda m: None)  # never spun: holds whatever it was given
    fast_got: list[Any] = []
    fast = Node("fast", NodeOptions(context=b))
    fast.create_subscription(IMAGE, "/image", fast_got.append)
    spin = SingleThreadedExecutor()
    spin.add_node(fast)
    linked(pub)
    for i in range(100):  # far more than the slow one's buffer, queue and borrow limit together
        with pub.borrow_loaned_message(100_000) as loan:
            loan.msg.data[:] = i % 256
            pub.publish_loaned(loan)
        assert wait_for(lambda i=i: len(fast_got) == i + 1, spin=spin)
    assert [int(m.data[0]) for m in fast_got] == list(range(100))
    assert all((m.data == m.data[0]).all() for m in fast_got)
    assert slow.subscriptions[-1].dropped > 0  # the slow one lost its oldest, as keep-last does


def test_loan_rules(shm_pair: tuple[Context, Context]) -> None:
    a, b = shm_pair
    pub = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
    local: list[Any] = []
    local_node = Node("local", NodeOptions(context=a))
    local_node.create_subscription(IMAGE, "/image", local.append)
    node = Node("remote", NodeOptions(context=b))
    node.create_subscription(IMAGE, "/image", lambda m: None)
    linked(pub)
    loan = pub.borrow_loaned_message(16)
    loan.msg.data[:] = 3
    kept_view = loan.msg.data[:4]  # a view outside the loan: it could write what receivers read
    with pytest.raises(BusError, match="still referenced"):
        pub.publish_loaned(loan)
    del kept_view
    assert int(loan.msg.data[0]) == 3
    pub.publish_loaned(loan)  # the loan stayed open: now it goes
    with pub.borrow_loaned_message(16) as unused:  # left without publishing: back to the pool
        unused.msg.data[:] = 1
    with pub.borrow_loaned_message(16) as loan2:
        loan2.msg.data[:] = 5
        pub.publish_loaned(loan2)
    spin = SingleThreadedExecutor()
    spin.add_node(local_node)
    assert wait_for(lambda: len(local) == 2, spin=spin)
    assert [int(m.data[0]) for m in local] == [3, 5]  # this process's subscriber: its own copies
    with pytest.raises(BusError, match="this loan is not one of its open ones"):
        pub.publish_loaned(loan2)
    with pytest.raises(BusError, match="not loanable"):
        Node("x", NodeOptions(context=a)).create_publisher("std_msgs/msg/String", "/s").borrow_loaned_message(3)


CRASHER = textwrap.dedent(
    """
    import os, signal, sys, time
    from physpose.bus import ZenohSettings
    from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
    ctx = Context(ZenohSettings(endpoint=sys.argv[1], shm=True, host_router=False))
    node = Node("crasher", NodeOptions(context=ctx))
    held = []
    node.create_subscription("sensor_msgs/msg/Image", "/image", held.append)
    spin = SingleThreadedExecutor(); spin.add_node(node)
    print("ready", flush=True)
    while len(held) < 5:
        spin.spin_once(0.05)
    print("holding", flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_a_crashed_process_holding_samples_leaves_the_publisher_working(
    shm_pair: tuple[Context, Context], zenoh_endpoint: str
) -> None:
    a, b = shm_pair
    pub = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-c", CRASHER, zenoh_endpoint], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        linked(pub)
        i = 0
        while proc.poll() is None and i < 2000:
            with pub.borrow_loaned_message(200_000) as loan:
                loan.msg.data[:] = i % 256
                pub.publish_loaned(loan)
            i += 1
            wait_for(lambda: proc.poll() is not None, timeout=0.02)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
    assert a.bus.same_host.context.dead_nodes() >= 1  # the dead process's node, with the samples it held
    assert ShmContext("cleaner").dead_nodes() == 0  # a new process cleans up after it: what it held goes back
    got: list[Any] = []
    node = Node("after", NodeOptions(context=b))
    node.create_subscription(IMAGE, "/image", got.append)
    spin = SingleThreadedExecutor()
    spin.add_node(node)

    def send(value: int) -> None:
        with pub.borrow_loaned_message(200_000) as loan:
            loan.msg.data[:] = value
            pub.publish_loaned(loan)

    assert wait_for(lambda: send(255) or bool(got), spin=spin)  # until the new subscriber is connected
    spin.spin_for(0.5)
    got.clear()
    for j in range(50):  # more than the pool would hold if the dead process's samples were lost
        send(j)
        assert wait_for(lambda j=j: len(got) == j + 1, spin=spin)
    assert [int(m.data[0]) for m in got] == list(range(50))


def test_raw_shared_memory_services() -> None:
    """The transport alone: a sample's bytes, sequence, stamp and GID arrive; bounds are checked."""
    ctx = ShmContext("raw-test")
    name = f"physpose/test/raw{os.getpid()}"
    pub, sub = ShmPublisher(ctx, name, 64), ShmSubscriber(ctx, name)
    try:
        pub.send_bytes(b"hello", 7, 123, b"g" * 16)
        sub.wait(1.0)
        sample = sub.receive()
        assert sample is not None and bytes(sample.data) == b"hello"
        assert (sample.sequence, sample.stamp_ns, sample.gid) == (7, 123, b"g" * 16)
        loan = pub.loan(8)
        with pytest.raises(ShmError, match="outside"):
            loan.send(4, 8, 1, 1, b"")
        loan.release()
    finally:
        sub.close()
        pub.close()


def test_a_subscriber_keeps_as_many_unread_samples_as_its_qos_depth() -> None:
    """A receiver that falls behind (a loaded machine) loses only what its subscription's queue would lose: with
    depth 50 it finds all 40 samples sent meanwhile, in order; with depth 5 the last 5 (keep-last)."""
    ctx = ShmContext("depth-test")
    name = f"physpose/test/depth{os.getpid()}"
    pub = ShmPublisher(ctx, name, 64)
    deep, shallow = ShmSubscriber(ctx, name, depth=50), ShmSubscriber(ctx, name, depth=5)
    try:
        for i in range(40):
            pub.send_bytes(str(i).encode(), i + 1, i, b"g" * 16)
        for sub, expected in ((deep, list(range(40))), (shallow, list(range(35, 40)))):
            got = []
            while (sample := sub.receive()) is not None:
                got.append(int(bytes(sample.data)))
                del sample
            assert got == expected, sub.depth
        widest = ShmSubscriber(ctx, name, depth=10_000)
        assert widest.depth == 64  # bounded by the service's buffer
        widest.close()
    finally:
        for sub in (deep, shallow):
            sub.close()
        pub.close()


def test_two_graphs_on_one_host_do_not_see_each_others_shared_memory(
    shm_pair: tuple[Context, Context], tcp_port: int
) -> None:
    """Same topic, same type, same host, another Zenoh network: its samples are in the same iceoryx2 service but
    come from a session outside this graph, and are ignored."""
    a, b = shm_pair
    other = Context(ZenohSettings(endpoint=f"tcp/127.0.0.1:{tcp_port}", shm=True))
    try:
        mine = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
        theirs = Node("camera", NodeOptions(context=other)).create_publisher(IMAGE, "/image")
        got: list[Any] = []
        node = Node("flow", NodeOptions(context=b))
        node.create_subscription(IMAGE, "/image", got.append)
        spin = SingleThreadedExecutor()
        spin.add_node(node)
        linked(mine)
        assert wait_for(lambda: theirs._shm_wanted())  # it sees a subscriber in the service, and sends there
        assert wait_for(lambda: mine.publish(image(1)) or bool(got), spin=spin)
        for _ in range(20):
            theirs.publish(image(2))
            spin.spin_once(0.01)
        spin.spin_for(0.5)
        assert {int(m.data[0]) for m in got} == {1}
    finally:
        other.close()


def test_a_ros2_node_on_rmw_zenoh_still_receives_every_message(
    sdk: Any, shm_pair: tuple[Context, Context], zenoh_endpoint: str
) -> None:
    """The independent rmw_zenoh client beside a shared-memory subscriber: both get every message, once."""
    from rosbags.typesys import Stores, get_typestore

    a, b = shm_pair
    string = msg_class("std_msgs/msg/String")
    pub = Node("talker", NodeOptions(context=a)).create_publisher("std_msgs/msg/String", "/chatter")
    shm_got: list[str] = []
    node = Node("listener", NodeOptions(context=b))
    node.create_subscription("std_msgs/msg/String", "/chatter", lambda m: shm_got.append(m.data), QoS(depth=50))
    spin = SingleThreadedExecutor()
    spin.add_node(node)
    ros_got: list[str] = []
    sub = sdk.ROS2Subscriber(
        "/chatter",
        "std_msgs/msg/String",
        lambda m: ros_got.append(m.data),
        router_port=int(zenoh_endpoint.rsplit(":", 1)[1]),
        type_hash=get_typestore(Stores.ROS2_JAZZY).hash_rihs01("std_msgs/msg/String"),
    )
    try:
        linked(pub)
        assert wait_for(
            lambda: pub.publish(string(data="hello")) or (bool(ros_got) and bool(shm_got)), timeout=60, spin=spin
        ), (len(ros_got), len(shm_got))
        assert pub._zenoh_needed  # the ROS 2 node is no same-host physpose subscription
        spin.spin_for(0.5)
        ros_got.clear(), shm_got.clear()
        for i in range(20):
            pub.publish(string(data=str(i)))
        assert wait_for(lambda: len(ros_got) == 20 and len(shm_got) == 20, timeout=60, spin=spin), (ros_got, shm_got)
        spin.spin_for(0.3)
        assert ros_got == shm_got == [str(i) for i in range(20)]
    finally:
        sub.close()


def test_the_executor_takes_shared_memory_samples_in_its_own_thread(shm_pair: tuple[Context, Context]) -> None:
    """No receiving thread between a publisher's wake-up and the callback: the spinning executor adopts the
    subscription, waits on its listener, and runs the callback in the thread that woke. Closing the subscription
    while the executor waits, and stopping the executor, leave everything working (the receiver's own thread
    takes over again)."""
    import threading

    a, b = shm_pair
    pub = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
    other_pub = Node("camera2", NodeOptions(context=a)).create_publisher(IMAGE, "/image2")
    node = Node("flow", NodeOptions(context=b))
    threads: list[int] = []
    got: list[Any] = []
    sub = node.create_subscription(IMAGE, "/image", lambda m: (threads.append(threading.get_ident()), got.append(m)))
    other: list[Any] = []
    node.create_subscription(IMAGE, "/image2", other.append)
    spinner = Spinner(node)
    try:
        linked(pub)
        linked(other_pub)
        assert wait_for(lambda: sub._shm.owner is spinner.executor)
        assert sub._shm._thread is None  # its own thread stopped: the executor drains it
        for i in range(5):
            pub.publish(image(i))
        assert wait_for(lambda: len(got) == 5)
        assert set(threads) == {spinner.thread.ident} and [int(m.data[0]) for m in got] == list(range(5))
        node.destroy_subscription(sub)  # from this thread, while the executor waits on its listener
        for i in range(3):
            other_pub.publish(image(i))
        assert wait_for(lambda: len(other) == 3)  # the executor goes on with the other one
    finally:
        spinner.stop()
    kept = node.subscriptions[-1]
    assert kept._shm.owner is None and kept._shm._thread is not None  # back on its own thread
    other_pub.publish(image(7))
    assert wait_for(lambda: len(kept.queue) == 1)  # moved into the queue with nobody spinning


def test_a_signal_stops_an_executor_waiting_on_shared_memory(shm_pair: tuple[Context, Context]) -> None:
    """The wait releases the GIL and returns on a signal: a node process's SIGINT/SIGTERM handler still runs."""
    a, b = shm_pair
    pub = Node("camera", NodeOptions(context=a)).create_publisher(IMAGE, "/image")
    node = Node("flow", NodeOptions(context=b))
    node.create_subscription(IMAGE, "/image", lambda m: None)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    linked(pub, spin=executor)
    previous = signal.signal(signal.SIGALRM, lambda *_: executor.shutdown())
    try:
        signal.setitimer(signal.ITIMER_REAL, 1.0)
        executor.spin()  # in the main thread, in the wait set (no messages come): the alarm ends it
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert node.subscriptions[0]._shm.owner is None
