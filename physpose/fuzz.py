"""Fuzzing physpose's readers of outside input: MCAP bags, CDR messages and launch files.

The pieces that tests/test_fuzz.py (a short, deterministic hypothesis run) and benchmarks/fuzz.py (a long
campaign, one mutant at a time in a memory-capped worker) share:

- seeds: small valid inputs made by the project itself (bags written by BagWriter, uncompressed, zstd and
  lz4; CDR of 11 message types; the launch files in launch/);
- mutations: bit flips, interesting integers (0, 2**31, 2**32 - 1, 2**63, 2**64 - 1, ...) written over 4 or
  8 bytes (where MCAP and CDR keep their lengths), deletions, duplications and truncations; for launch
  files also YAML-shaped edits (aliases, lists and mappings for scalars, control characters);
- targets: what a user runs on such input (BagReader, bag_info, reindex and a re-read of the copy;
  `deserialize`; `declared_arguments` and `parse_launch_file`);
- `outcome`: what running a target on an input gave: accepted, the project's own error, or a crash (any
  other exception, with a signature naming its type and where in physpose it was raised). Hangs and
  over-allocations are told apart by the caller (a timeout; MemoryError under a memory cap).
"""

from __future__ import annotations

import random
import shutil
import struct
import tempfile
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from physpose.errors import PhysposeError

__all__ = [
    "ACCEPTED",
    "CDR_TYPES",
    "CRASH",
    "HANG",
    "OVER_ALLOCATION",
    "PROJECT_ERROR",
    "Outcome",
    "Workspace",
    "bag_seeds",
    "cdr_seeds",
    "launch_seeds",
    "memory_cap",
    "mutate_bytes",
    "mutate_text",
    "outcome",
    "random_message",
    "run_bag",
    "run_cdr",
    "run_launch",
    "signature_of",
]

ACCEPTED, PROJECT_ERROR, CRASH, HANG, OVER_ALLOCATION = "accepted", "project error", "crash", "hang", "over-allocation"

CDR_TYPES = (
    "std_msgs/msg/String",
    "std_msgs/msg/Float64MultiArray",
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo",
    "sensor_msgs/msg/JointState",
    "diagnostic_msgs/msg/DiagnosticArray",
    "physpose_msgs/msg/HumanPose",
    "physpose_msgs/msg/HumanPoses",
    "physpose_msgs/msg/Keypoints2D",
    "physpose_msgs/msg/PoseForecast",
)
_INTERESTING = (0, 1, 0x7F, 0x80, 0xFF, 0x7FFF, 0xFFFF, 1 << 31, (1 << 31) - 1, (1 << 32) - 1, 1 << 63, (1 << 64) - 1)
_YAML_BITS = ("&a ", "*a", "[", "]", "{", "}", "- ", ": ", "\x00", "\t", "<<: *a", "!!binary ", "'", '"', "\n  ", "$(")


@dataclass(frozen=True)
class Outcome:
    kind: str  # ACCEPTED, PROJECT_ERROR, CRASH (HANG and OVER_ALLOCATION come from the caller)
    signature: str = ""  # for a crash: 'TypeError in physpose/launch/parser.py:_scalar_text'
    detail: str = ""


def signature_of(err: BaseException) -> str:
    """'TypeError in physpose/launch/parser.py:_scalar_text': the type and the innermost physpose frame."""
    frames = traceback.extract_tb(err.__traceback__)
    ours = [f for f in frames if "/physpose/" in f.filename.replace("\\", "/") and "/fuzz.py" not in f.filename]
    frame = ours[-1] if ours else (frames[-1] if frames else None)
    if frame is None:
        return type(err).__name__
    where = frame.filename.replace("\\", "/")
    where = where[where.rfind("/physpose/") + 1 :] if "/physpose/" in where else Path(where).name
    return f"{type(err).__name__} in {where}:{frame.name}"


def outcome(run: Callable[[], Any]) -> Outcome:
    """What `run` gave: accepted, the project's own error, or a crash. MemoryError propagates (the caller
    counts it as an over-allocation under its memory cap), and so do KeyboardInterrupt and SystemExit."""
    try:
        run()
    except PhysposeError as err:
        return Outcome(PROJECT_ERROR, detail=str(err)[:200])
    except MemoryError:
        raise
    except Exception as err:
        return Outcome(CRASH, signature_of(err), f"{type(err).__name__}: {err}"[:300])
    return Outcome(ACCEPTED)


# -- seeds -------------------------------------------------------------------------------------------------


def random_message(type_name: str, rng: random.Random, items: int = 3) -> Any:
    """A message of `type_name` with random values (sequences of up to `items` items)."""
    from rosbags.interfaces import Nodetype

    from physpose.interfaces import msg_class, typestore

    def base(kind: str) -> Any:
        if kind == "string":
            return "".join(rng.choice("ab/_ 0") for _ in range(rng.randint(0, 6)))
        if kind == "bool":
            return rng.random() < 0.5
        if kind.startswith("float"):
            return rng.randint(-100, 100) / 4
        bits = int(kind.removeprefix("u").removeprefix("int")) if kind not in ("byte", "char") else 8
        return (
            rng.randint(0, (1 << bits) - 1)
            if kind.startswith("u") or kind in ("byte", "char")
            else rng.randint(-(1 << (bits - 1)), (1 << (bits - 1)) - 1)
        )

    def value(desc: Any) -> Any:
        node, rest = desc
        if node == Nodetype.BASE:
            return base(rest[0])
        if node == Nodetype.NAME:
            return message(rest)
        inner, length = rest
        n = length if node == Nodetype.ARRAY else rng.randint(0, items)
        values = [value(inner) for _ in range(n)]
        if inner[0] == Nodetype.BASE and inner[1][0] != "string":
            dtype = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8}.get(inner[1][0], inner[1][0])
            return np.array(values, dtype=dtype)
        return values

    def message(name: str) -> Any:
        fields = typestore().fielddefs[name][1]
        return msg_class(name)(**{field: value(desc) for field, desc in fields})

    return message(type_name)


def cdr_seeds(per_type: int = 3, seed: int = 0) -> list[tuple[str, bytes]]:
    """(type, CDR) of small valid messages of each of CDR_TYPES."""
    from physpose.interfaces import serialize

    rng = random.Random(seed)
    return [
        (t, bytes(serialize(random_message(t, rng, items=i % 3 + 1), t))) for t in CDR_TYPES for i in range(per_type)
    ]


def bag_seeds(seed: int = 0) -> list[bytes]:
    """Small valid bags (three topics, several chunks, metadata), uncompressed, zstd and lz4."""
    from physpose.bag import BagWriter, Compression, WriterOptions
    from physpose.interfaces import serialize
    from physpose.qos import DEFAULT, SENSOR_DATA

    rng = random.Random(seed)
    topics = {
        "/chatter": ("std_msgs/msg/String", DEFAULT),
        "/joints": ("sensor_msgs/msg/JointState", SENSOR_DATA),
        "/pose": ("physpose_msgs/msg/HumanPose", DEFAULT),
    }
    out = []
    with tempfile.TemporaryDirectory(prefix="physpose-fuzz-") as tmp:
        for n, compression in enumerate((Compression.NONE, Compression.ZSTD, Compression.LZ4)):
            path = Path(tmp) / f"seed{n}.mcap"
            options = WriterOptions(compression=compression, chunk_size=700, chunk_interval_ns=None)
            with BagWriter(path, options) as writer:
                for topic, (type_name, qos) in topics.items():
                    writer.add_channel(topic, type_name, qos)
                writer.add_metadata("fuzz", {"seed": str(seed)})
                for i in range(9):
                    for topic, (type_name, _) in topics.items():
                        data = bytes(serialize(random_message(type_name, rng, items=2), type_name))
                        writer.write(topic, 1_700_000_000_000_000_000 + i * 10_000_000, data)
            out.append(path.read_bytes())
    return out


def launch_seeds(folder: Path | None = None) -> list[tuple[str, str]]:
    """(file name, text) of the project's launch files."""
    from physpose.resources import share_dir

    folder = folder if folder is not None else share_dir() / "launch"
    return [(p.name, p.read_text()) for p in sorted(folder.glob("*.launch.yaml"))]


# -- mutations ---------------------------------------------------------------------------------------------


def mutate_bytes(data: bytes, rng: random.Random, steps: int = 3) -> bytes:
    """`steps` random edits of `data` (see the module's doc)."""
    buf = bytearray(data)
    for _ in range(rng.randint(1, steps)):
        n = len(buf)
        what = rng.randrange(7)
        at = rng.randrange(n) if n else 0
        if what == 0 and n:  # bit flip
            buf[at] ^= 1 << rng.randrange(8)
        elif what == 1 and n >= 8:  # an interesting 64-bit length
            at = min(at, n - 8)
            struct.pack_into("<Q", buf, at, rng.choice(_INTERESTING))
        elif what == 2 and n >= 4:  # an interesting 32-bit length
            at = min(at, n - 4)
            struct.pack_into("<I", buf, at, rng.choice(_INTERESTING) & 0xFFFFFFFF)
        elif what == 3 and n:  # delete a range
            del buf[at : at + rng.randint(1, 64)]
        elif what == 4 and n:  # duplicate a range
            buf[at:at] = buf[at : at + rng.randint(1, 256)]
        elif what == 5 and n:  # truncate
            del buf[rng.randrange(n) :]
        elif n:  # random bytes
            buf[at : at + 4] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 4)))
    return bytes(buf)


def mutate_text(text: str, rng: random.Random, steps: int = 3) -> str:
    """`steps` random edits of a YAML text: lines repeated, dropped or swapped, YAML tokens inserted,
    a scalar replaced by a list or a mapping, an anchor and its aliases repeated."""
    lines = text.split("\n")
    for _ in range(rng.randint(1, steps)):
        n = len(lines)
        i = rng.randrange(n) if n else 0
        what = rng.randrange(7)
        if what == 0 and n:
            lines[i:i] = [lines[i]] * rng.randint(1, 20)
        elif what == 1 and n:
            del lines[i]
        elif what == 2 and n > 1:
            j = rng.randrange(n)
            lines[i], lines[j] = lines[j], lines[i]
        elif what == 3 and n:
            line = lines[i]
            at = rng.randint(0, len(line))
            lines[i] = line[:at] + rng.choice(_YAML_BITS) + line[at:]
        elif what == 4 and n and ": " in lines[i]:
            key, _, _ = lines[i].partition(": ")
            lines[i] = f"{key}: " + rng.choice(["[1, 2]", "{a: 1}", "[]", "{}", "null", "*a", "&a x", "1e999"])
        elif what == 5 and n:  # an anchor over an item, aliases of it nested a few levels
            levels = rng.randint(1, 5)
            head = ["p0: &p0 [{name: v, value: 1}]"]
            for k in range(1, levels + 1):
                head.append(f"p{k}: &p{k} [" + ", ".join([f"{{name: n{k}, param: *p{k - 1}}}"] * 10) + "]")
            lines[0:0] = head
        elif n:
            lines[i] = lines[i][: rng.randint(0, len(lines[i]))]
    return "\n".join(lines)


# -- targets -----------------------------------------------------------------------------------------------


class Workspace:
    """A temporary folder for the targets' files: a copy of launch/ (so that includes resolve), and room for
    a bag and its repaired copy."""

    def __init__(self) -> None:
        from physpose.resources import share_dir

        self.root = Path(tempfile.mkdtemp(prefix="physpose-fuzz-"))
        self.launch = self.root / "launch"
        shutil.copytree(share_dir() / "launch", self.launch)
        self.bag = self.root / "input.mcap"
        self.copy = self.root / "copy.mcap"

    def close(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> Workspace:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _worst(outcomes: Iterator[Outcome]) -> Outcome:
    rank = {ACCEPTED: 0, PROJECT_ERROR: 1, CRASH: 2}
    return max(outcomes, key=lambda o: rank[o.kind])


def run_bag(data: bytes, space: Workspace) -> Outcome:
    """BagReader (every message), bag_info, reindex and a re-read of the copy, on the bag `data`."""
    from physpose.bag import BagReader, bag_info, reindex

    space.bag.write_bytes(data)
    space.copy.unlink(missing_ok=True)

    def read(path: Path) -> None:
        with BagReader(path) as reader:
            for _ in reader.messages():
                pass

    def repair() -> None:
        reindex(space.bag, space.copy, overwrite=True)
        read(space.copy)

    return _worst(iter([outcome(lambda: read(space.bag)), outcome(lambda: bag_info(space.bag)), outcome(repair)]))


def run_cdr(type_name: str, data: bytes) -> Outcome:
    from physpose.interfaces import deserialize

    return outcome(lambda: deserialize(data, type_name))


def run_launch(name: str, text: str, space: Workspace) -> Outcome:
    """declared_arguments (`--show-args`) and parse_launch_file (`--print`) on the launch file `text`, written
    beside copies of the project's launch files (its includes find them)."""
    from physpose.launch import declared_arguments, parse_launch_file

    path = space.launch / f"fuzz-{name}"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        return _worst(iter([outcome(lambda: declared_arguments(path)), outcome(lambda: parse_launch_file(path))]))
    finally:
        path.unlink(missing_ok=True)


class memory_cap:  # a context manager, used like a function
    """Caps this process's address space at what it uses now plus `extra` bytes (the soft RLIMIT_AS, put back
    on exit): inside, an allocation sized by a field of the input fails with MemoryError."""

    def __init__(self, extra: int = 512 << 20) -> None:
        self.extra = extra
        self._old: tuple[int, int] | None = None

    def __enter__(self) -> memory_cap:
        import resource

        with open("/proc/self/status") as status:
            size = next((int(line.split()[1]) * 1024 for line in status if line.startswith("VmSize:")), 0)
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        self._old = (soft, hard)
        cap = size + self.extra
        if size and (hard == resource.RLIM_INFINITY or cap < hard):
            resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
        return self

    def __exit__(self, *exc: object) -> None:
        import resource

        if self._old is not None:
            resource.setrlimit(resource.RLIMIT_AS, self._old)
