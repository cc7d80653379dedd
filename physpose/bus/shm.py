"""Same-host zero-copy transport: CDR messages in iceoryx2 shared memory (PyPI `iceoryx2`, optional).

A topic's messages of one type are an iceoryx2 publish-subscribe service of byte slices plus an event service
that wakes the receivers. A publisher loans a sample in shared memory, the message's CDR is written into it
(physpose.interfaces.loaned places it around the big array that the loan's user filled in place), and the
sample is sent: receivers in other processes get a read-only view of the same memory, no copy on either side.

Lifetime rules, which cannot corrupt data:
- a received sample stays borrowed as long as anything refers to its view (the view's buffer owns it) and goes
  back to the publisher's pool when the last reference goes: a subscriber may keep a message past its callback;
- a subscriber holds at most `max_borrowed` - 1 samples; while it holds that many, new samples are copied out
  and given back at once (counted), and the publisher never waits for it (safe overflow: a subscriber's oldest
  unread sample is recycled when its buffer is full; a subscriber's buffer is its QoS depth, up to
  `ShmLimits.buffer`, so shared memory keeps as many unread messages as the subscription's own queue);
- a publisher never writes a slot that a receiver still holds (iceoryx2 hands out only free slots), and a loan
  is sent only when nothing but the loan refers to its memory;
- a process that dies holding samples: `cleanup_dead_nodes` (every new ShmContext runs it) returns them.
Memory is bounded per service: `max_subscribers` x (`buffer` + `max_borrowed`) + `max_loans` slots of the
largest message size. That is address space: the segment is a sparse tmpfs file, and only the slots in use
take memory (iceoryx2 hands the most recently freed slot out again; 300 sends of 4 MB touch 6.7 MB).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import struct
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from physpose.errors import PhysposeError

__all__ = [
    "ShmContext",
    "ShmError",
    "ShmLimits",
    "ShmLoan",
    "ShmPublisher",
    "ShmSample",
    "ShmSubscriber",
    "ShmWaitSet",
    "available",
    "host_key",
    "service_name",
    "session_bytes",
]


_HEADER = struct.Struct("<QQ16s16sII")  # _Header as bytes: sequence, stamp_ns, gid, session, offset, length


class ShmError(PhysposeError):
    """Shared memory that cannot be set up or used: iceoryx2 missing, a service of another shape, a full loan."""


class _Header(ctypes.Structure):
    """The user header of every sample: who sent it, which one, and where its CDR lies in the slice."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("gid", ctypes.c_uint8 * 16),
        ("session", ctypes.c_uint8 * 16),  # the sender's Zenoh session (its graph: other graphs are ignored)
        ("offset", ctypes.c_uint32),
        ("length", ctypes.c_uint32),
    ]


def _iox() -> Any:
    try:
        import iceoryx2
    except ImportError as err:
        raise ShmError("shared memory needs iceoryx2: pip install 'physpose[shm]' (or pip install iceoryx2)") from err
    return iceoryx2


def available() -> bool:
    try:
        _iox()
    except ShmError:
        return False
    return True


def host_key() -> str:
    """Processes with the same key share shared memory: this boot of this machine (its /dev/shm)."""
    try:
        with open("/proc/sys/kernel/random/boot_id") as f:
            return f.read().strip().replace("-", "")[:16]
    except OSError:
        return "host"


_setup_lock = threading.Lock()
_log_set = False


class ShmContext:
    """One iceoryx2 node per bus (per process, usually); services are opened through it."""

    def __init__(self, name: str = "physpose") -> None:
        global _log_set
        iox = _iox()
        self.iox = iox
        with _setup_lock:
            if not _log_set:
                iox.set_log_level_from_env_or(iox.LogLevel.Error)
                _log_set = True
        try:
            self.node = (
                iox.NodeBuilder.new()
                .name(iox.NodeName.new(name[:64] or "physpose"))
                .signal_handling_mode(iox.SignalHandlingMode.Disabled)  # the runner owns SIGINT/SIGTERM
                .create(iox.ServiceType.Ipc)
            )
        except Exception as err:
            raise ShmError(f"cannot create an iceoryx2 node: {err}") from err
        self.cleanup_dead_nodes()

    def cleanup_dead_nodes(self) -> int:
        """Returns what crashed processes left borrowed (samples, ports); the number of dead nodes cleaned.
        (Creating an iceoryx2 node cleans up after the dead ones as well: every new process does.)"""
        try:
            return int(self.node.try_cleanup_dead_nodes().cleanups)
        except Exception:  # nodes that come and go while it looks: the next context tries again
            return 0

    def dead_nodes(self) -> int:
        """iceoryx2 nodes of crashed processes whose resources no one has cleaned up yet."""
        try:
            states = self.iox.Node.list(self.iox.ServiceType.Ipc, self.node.config)
        except Exception:
            return 0
        return sum(1 for state in states if type(state).__name__ == "Dead")

    def service(self, name: str, limits: ShmLimits) -> Any:
        """The topic's publish-subscribe service, opened or created with `limits` (every opener passes the same)."""
        iox = self.iox
        try:
            builder = (
                self.node.service_builder(iox.ServiceName.new(name))
                .publish_subscribe(iox.Slice[ctypes.c_uint8])
                .user_header(_Header)
                .enable_safe_overflow(True)
                .history_size(0)
                .max_publishers(limits.max_publishers)
                .max_subscribers(limits.max_subscribers)
                .subscriber_max_buffer_size(limits.buffer)
                .subscriber_max_borrowed_samples(limits.max_borrowed)
            )
            return builder.open_or_create()
        except Exception as err:
            raise ShmError(f"shared-memory service {name}: {err}") from err

    def event(self, name: str) -> Any:
        iox = self.iox
        try:
            return self.node.service_builder(iox.ServiceName.new(name + "/ready")).event().open_or_create()
        except Exception as err:
            raise ShmError(f"shared-memory event {name}/ready: {err}") from err

    def close(self) -> None:
        self.node = None


@dataclass(frozen=True)
class ShmLimits:
    max_subscribers: int = 8
    max_publishers: int = 4
    buffer: int = 64  # at most this many unread samples per subscriber (its QoS depth) before the oldest goes
    max_borrowed: int = 8  # samples a subscriber may hold (queued or kept by its callbacks)
    max_loans: int = 2  # samples a publisher may have loaned and not yet sent


class ShmPublisher:
    """Sends CDR byte slices of one service; `loan(n)` gives a writable view of n bytes in shared memory."""

    def __init__(
        self,
        context: ShmContext,
        name: str,
        initial_bytes: int = 1 << 16,
        limits: ShmLimits | None = None,
        session: bytes = b"",
    ) -> None:
        limits = limits or ShmLimits()
        self.session = session[:16].ljust(16, b"\0")
        iox = context.iox
        self.name = name
        self.limits = limits
        self._service = context.service(name, limits)
        try:
            self._pub = (
                self._service.publisher_builder()
                .initial_max_slice_len(max(1, initial_bytes))
                .allocation_strategy(iox.AllocationStrategy.PowerOfTwo)
                .max_loaned_samples(limits.max_loans)
                .backpressure_strategy(iox.BackpressureStrategy.DiscardData)
                .create()
            )
            self._notifier = context.event(name).notifier_builder().create()
        except Exception as err:
            raise ShmError(f"shared-memory publisher on {name}: {err}") from err
        self.sent = 0

    @property
    def subscriber_count(self) -> int:
        dyn = self._service.dynamic_config
        dyn = dyn() if callable(dyn) else dyn
        count = dyn.number_of_subscribers
        return int(count() if callable(count) else count)

    def loan(self, nbytes: int) -> ShmLoan:
        """A sample of `nbytes` in shared memory, writable until sent or returned."""
        try:
            sample = self._pub.loan_slice_uninit(max(1, nbytes))
        except Exception as err:
            raise ShmError(f"shared-memory publisher on {self.name}: cannot loan {nbytes} bytes: {err}") from err
        return ShmLoan(self, sample, nbytes)

    def send_bytes(self, data: bytes | bytearray | memoryview, sequence: int, stamp_ns: int, gid: bytes) -> None:
        """The copy path: loans len(data) bytes, copies `data` in, and sends."""
        view = memoryview(data).cast("B")
        loan = self.loan(len(view))
        loan.array[:] = view
        loan.send(0, len(view), sequence, stamp_ns, gid)

    def close(self) -> None:
        for obj in (getattr(self, "_pub", None), getattr(self, "_notifier", None)):
            if obj is not None:
                obj.delete()
        self._pub = self._notifier = None


class ShmLoan:
    """A loaned sample: `array` is a writable uint8 numpy array over its bytes. `send` or `release` ends it.

    A loan is sent (or returned) only when nothing but the loan refers to `array`: any view or array made
    from it would otherwise write into memory that receivers read.
    """

    def __init__(self, publisher: ShmPublisher, sample: Any, nbytes: int) -> None:
        import numpy as np

        self._publisher = publisher
        self._sample = sample
        self.nbytes = nbytes
        memory = (ctypes.c_uint8 * nbytes).from_address(sample.payload_ptr)
        self.array: Any = np.frombuffer(memory, dtype=np.uint8)  # type: ignore[call-overload]  # base: `memory`
        self.array.flags.writeable = True

    def check(self) -> None:
        """Raises ShmError while anything but the loan refers to its memory."""
        if self.array is not None and sys.getrefcount(self.array) > 2:  # the attribute and the argument
            raise ShmError(
                f"a loan on {self._publisher.name} is still referenced (a view or array of its memory "
                "outside the loan): drop those before sending or returning it"
            )

    def _end(self) -> None:
        self.check()
        self.array = None

    def send(self, offset: int, length: int, sequence: int, stamp_ns: int, gid: bytes) -> None:
        """Sends the CDR of `length` bytes at `offset`; the memory is the receivers' from now on."""
        if self._sample is None:
            raise ShmError(f"a loan on {self._publisher.name} was already sent or returned")
        if offset < 0 or length < 0 or offset + length > self.nbytes:
            raise ShmError(
                f"loan on {self._publisher.name}: bytes {offset}..{offset + length} outside its {self.nbytes}"
            )
        self._end()
        ctypes.memmove(
            self._sample.user_header_ptr,
            _HEADER.pack(sequence, stamp_ns, gid[:16].ljust(16, b"\0"), self._publisher.session, offset, length),
            _HEADER.size,
        )
        sample, self._sample = self._sample, None
        sample.assume_init().send()
        self._publisher._notifier.notify()
        self._publisher.sent += 1

    def release(self) -> None:
        """Returns an unsent loan to the pool."""
        if self._sample is None:
            return
        self._end()
        sample, self._sample = self._sample, None
        sample.delete()


class _SampleOwner:
    """Keeps a received iceoryx2 sample borrowed while any view of its memory lives; returns it after."""

    __slots__ = ("_on_release", "sample")

    def __init__(self, sample: Any, on_release: Callable[[], None]) -> None:
        self.sample = sample
        self._on_release = on_release

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # the process is shutting down: iceoryx2 reclaims it
            self.sample.delete()
        self._on_release()


@dataclass(frozen=True)
class ShmSample:
    data: memoryview  # the CDR bytes, read-only, in shared memory (it holds the sample borrowed)
    sequence: int
    stamp_ns: int
    gid: bytes
    session: bytes


class ShmSubscriber:
    """Receives a service's samples: `wait(timeout)` blocks for the publishers' wake-ups, `receive()` takes one."""

    def __init__(self, context: ShmContext, name: str, limits: ShmLimits | None = None, depth: int = 8) -> None:
        limits = limits or ShmLimits()
        self.depth = max(1, min(depth, limits.buffer))  # unread samples kept: the subscription's QoS depth
        self.name = name
        self.limits = limits
        self._service = context.service(name, limits)
        try:
            self._sub = self._service.subscriber_builder().buffer_size(self.depth).create()
            event = context.event(name)
            self._listener = event.listener_builder().create()
            self._waker = event.notifier_builder().create()  # wakes `wait` at close
        except Exception as err:
            raise ShmError(f"shared-memory subscriber on {name}: {err}") from err
        self._iox = context.iox
        self._lock = threading.Lock()
        self.borrowed = 0  # samples received and not yet given back
        self.copied = 0  # samples copied out because `max_borrowed` - 1 were held

    def _released(self) -> None:
        with self._lock:
            self.borrowed -= 1

    def wait(self, timeout_s: float) -> None:
        """Until a publisher says it sent something, or `timeout_s`."""
        self._listener.timed_wait(self._iox.Duration.from_secs_f64(max(timeout_s, 0.0)))

    @property
    def listener(self) -> Any:
        """The iceoryx2 listener that publishers notify (a ShmWaitSet waits on it)."""
        return self._listener

    def consume_events(self) -> None:
        """Takes the publishers' pending wake-ups without waiting (a ShmWaitSet reported them)."""
        self._listener.try_wait()

    def receive(self) -> ShmSample | None:
        """The next sample, or None. While `max_borrowed` - 1 are held, the next ones are copied out and given
        back at once: a subscriber that keeps many messages gets copies instead of blocking the pool."""
        try:
            sample = self._sub.receive()
        except Exception as err:
            raise ShmError(f"shared-memory subscriber on {self.name}: {err}") from err
        if sample is None:
            return None
        sequence, stamp_ns, gid, session, start, length = _HEADER.unpack(
            ctypes.string_at(sample.user_header_ptr, _HEADER.size)
        )
        total = int(sample.header.number_of_elements)
        if start + length > total:
            sample.delete()
            raise ShmError(
                f"shared-memory subscriber on {self.name}: a sample claims bytes {start}..{start + length} of {total}"
            )
        array = (ctypes.c_uint8 * total).from_address(sample.payload_ptr)
        with self._lock:
            keep = self.borrowed < self.limits.max_borrowed - 1
            if keep:
                self.borrowed += 1
            else:
                self.copied += 1
        if keep:
            array._physpose_owner = _SampleOwner(sample, self._released)  # type: ignore[attr-defined]
            view = memoryview(array).cast("B").toreadonly()[start : start + length]
        else:
            view = memoryview(bytes(memoryview(array).cast("B")[start : start + length]))
            sample.delete()
        return ShmSample(view, sequence, stamp_ns, gid, session)

    def wake(self) -> None:
        """Ends a `wait` under way now (the topic's other receivers wake too, and find nothing new)."""
        if getattr(self, "_waker", None) is not None:
            self._waker.notify()

    def close(self) -> None:
        for obj in (getattr(self, "_sub", None), getattr(self, "_listener", None), getattr(self, "_waker", None)):
            if obj is not None:
                obj.delete()
        self._sub = self._listener = self._waker = None


def session_bytes(zid: str) -> bytes:
    """A Zenoh session id (hex) as the 16 bytes of a sample header."""
    text = zid if len(zid) % 2 == 0 else "0" + zid
    try:
        return bytes.fromhex(text)[-16:].rjust(16, b"\0")
    except ValueError:
        return zid.encode()[:16].ljust(16, b"\0")


def service_name(domain_id: int, topic: str, type_hash: str) -> str:
    """One service per topic and type: `physpose/<domain>/<topic>/<type hash>` (within one host)."""
    return f"physpose/{domain_id}{topic}/{type_hash.replace(':', '_')}"[:255]


class ShmWaitSet:
    """Waits on the listeners of several shared-memory subscribers and on a wake-up from any thread, in one call
    that releases the GIL: an executor that waits here takes its samples itself, without a thread in between.

    `attach`/`detach` a listener only while no `wait` is under way (`detach` wakes a waiting thread and takes
    the wait's lock); `wake()` ends a `wait` at once, from any thread.
    """

    def __init__(self, context: ShmContext) -> None:
        iox = context.iox
        self._iox = iox
        try:
            self._ws = (
                iox.WaitSetBuilder.new()
                .signal_handling_mode(iox.SignalHandlingMode.Disabled)
                .create(iox.ServiceType.Ipc)
            )
            self._efd = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)
            self._wake_guard = self._ws.attach_notification_fd(iox.FileDescriptor.non_owning_new(self._efd))
        except Exception as err:
            raise ShmError(f"cannot create an iceoryx2 wait set: {err}") from err
        self.lock = threading.Lock()  # held for the whole of a wait: attach/detach take it
        self._guards: dict[int, Any] = {}

    def attach(self, key: int, listener: Any) -> None:
        with self.lock:
            try:
                self._guards[key] = self._ws.attach_notification(listener)
            except Exception as err:
                raise ShmError(f"cannot wait on a shared-memory listener: {err}") from err

    def detach(self, key: int) -> None:
        self.wake()
        with self.lock:
            guard = self._guards.pop(key, None)
            if guard is not None:
                guard.delete()

    def wait(self, timeout_s: float) -> None:
        """Until a publisher of an attached listener sends, `wake()` is called, a signal comes, or `timeout_s`."""
        with self.lock:
            self._ws.wait_and_process_with_timeout(self._iox.Duration.from_secs_f64(max(timeout_s, 0.0)))
        with contextlib.suppress(BlockingIOError):  # the eventfd is level-triggered: always read it back
            os.eventfd_read(self._efd)

    def wake(self) -> None:
        os.eventfd_write(self._efd, 1)

    def close(self) -> None:
        with self.lock:
            for guard in (*self._guards.values(), self._wake_guard):
                guard.delete()
            self._guards.clear()
            self._ws.delete()
            os.close(self._efd)
