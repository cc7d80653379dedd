"""Each input the fuzzing campaign of issue 23 found crashing or hanging a reader (tests/fixtures/fuzz/, copied
from ../shared/fuzz/; the two large launch files gzipped) gives the project's own outcome: read (with the
damage reported) or refused with one clear error, in and out of the CLI, within 1 s and 200 MB.
"""

from __future__ import annotations

import contextlib
import gzip
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from physpose.bag import BagReader, bag_info, reindex
from physpose.cli.main import main
from physpose.errors import PhysposeError
from physpose.fuzz import memory_cap
from physpose.interfaces import typestore
from physpose.launch import declared_arguments, parse_launch_file

FIXTURES = Path(__file__).parent / "fixtures" / "fuzz"
BAGS = sorted(FIXTURES.glob("bag__*.mcap"))
LAUNCH = sorted(FIXTURES.glob("launch__*.launch.yaml*"))
SECOND, MEMORY = 1.0, 200 << 20


def _launch_file(fixture: Path, tmp_path: Path) -> Path:
    if fixture.suffix != ".gz":
        return fixture
    path = tmp_path / fixture.name.removesuffix(".gz")
    path.write_bytes(gzip.decompress(fixture.read_bytes()))
    return path


@pytest.fixture(scope="module", autouse=True)
def _warm() -> None:
    """What the readers import and build once (the type store, the node registry) before memory is capped."""
    typestore().get_msgdef("sensor_msgs/msg/Image")
    parse_launch_file(Path(__file__).parents[1] / "launch" / "demo.launch.yaml")


def _bounded(run: Callable[[], Any]) -> str:
    """'ok' or the project's error; fails on anything else, or past 1 s, or when it needs more than 200 MB
    (the address space is capped at what is in use plus 200 MB: more fails with MemoryError)."""
    started = time.process_time()  # CPU time: what the reading costs, not what the machine's load adds
    try:
        with memory_cap(MEMORY):
            run()
        result = "ok"
    except PhysposeError as err:
        result = str(err)
    elapsed = time.process_time() - started
    assert elapsed < SECOND, f"{elapsed:.2f} s"
    return result


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    started = time.process_time()
    code = main(argv)
    assert time.process_time() - started < SECOND
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def test_every_reproducer_is_here() -> None:
    assert len(BAGS) == 16 and len(LAUNCH) == 6  # 15 of ../shared/fuzz, 1 found by benchmarks/fuzz.py


@pytest.mark.parametrize("bag", BAGS, ids=lambda p: p.name.removeprefix("bag__").removesuffix(".mcap"))
def test_bag_reproducer_is_read_as_far_as_it_can_be_with_its_damage_named(bag: Path, tmp_path: Path) -> None:
    def read() -> None:
        with BagReader(bag) as reader:
            for _ in reader.messages():
                pass
            assert reader.damaged or reader.truncated, "damage that goes unreported"
            assert any(str(bag) in w for w in reader.warnings)

    assert _bounded(read) == "ok"
    info: list[Any] = []
    assert _bounded(lambda: info.append(bag_info(bag))) == "ok"
    assert info[0].damaged or info[0].truncated
    copy = tmp_path / "copy.mcap"
    assert _bounded(lambda: reindex(bag, copy)) == "ok"
    with BagReader(copy) as reader:  # the repaired copy is a sound bag
        assert not reader.damaged and not reader.truncated
        assert sum(1 for _ in reader.messages()) == reader.message_count


@pytest.mark.parametrize("bag", BAGS, ids=lambda p: p.name.removeprefix("bag__").removesuffix(".mcap"))
def test_bag_reproducer_through_the_cli(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _cli(["bag", "info", str(bag)], capsys)
    assert code == 1 and err.startswith("WARNING: ") and str(bag) in err  # damaged: named, exit 1
    assert all(line.startswith("WARNING: ") for line in err.splitlines())
    code, err = _cli(["bag", "reindex", str(bag), "-o", str(tmp_path / "copy.mcap")], capsys)
    assert code in (0, 1)


@pytest.mark.parametrize("fixture", LAUNCH, ids=lambda p: p.name.removeprefix("launch__").split(".")[0])
def test_launch_reproducer_gives_one_error_with_its_line(
    fixture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    path = _launch_file(fixture, tmp_path)
    with contextlib.suppress(PhysposeError):  # imports the node plug-ins the file names (not the reading's cost)
        parse_launch_file(path)
    declared = _bounded(lambda: declared_arguments(path))
    parsed = _bounded(lambda: parse_launch_file(path))
    if "slow__declared" in fixture.name:  # 3 MB of valid arguments: listed at once; the graph has one bad entry
        assert declared == "ok" and parsed.startswith(f"{path}:") and len(parsed) < 2000  # the value cut short
    else:
        assert parsed.startswith(f"{path}:") and parsed.split(":")[1].isdigit(), parsed  # file:line
        if "declared" in fixture.name or "Hang" in fixture.name or "ReaderError" in fixture.name:
            assert declared.startswith(f"{path}:"), declared
    with caplog.at_level(logging.CRITICAL):
        code, err = _cli(["launch", str(path), "--print"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and err.startswith(f"physpose launch: error: {path}:")
    code, err = _cli(["launch", str(path), "--show-args"], capsys)
    assert code in (0, 1, 2) and (code == 0) == (declared == "ok")


def test_cdr_found_nothing_but_interface_errors() -> None:
    # the campaign's 50,000 CDR mutants gave only InterfaceError; tests/test_fuzz.py keeps checking that
    assert not list(FIXTURES.glob("cdr__*"))
