"""A short, deterministic fuzzing run of the readers of outside input (the long one: benchmarks/fuzz.py).

Hypothesis mutates small valid inputs the project makes itself (bags, CDR messages, the launch files; see
physpose/fuzz.py), with a derandomized, fixed set of examples: only the project's own error may come out,
under a memory cap (an allocation sized by a field of the input fails instead of being survived by luck)
and within a bounded time.
"""

from __future__ import annotations

import random
import time
from collections.abc import Iterator
from functools import cache

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from physpose import fuzz

SETTINGS = settings(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
SLOW = 5.0  # seconds one input may take on a loaded machine; a hang would take much longer


@cache
def _bags() -> list[bytes]:
    return fuzz.bag_seeds()


@cache
def _cdr() -> list[tuple[str, bytes]]:
    return fuzz.cdr_seeds()


@cache
def _launch() -> list[tuple[str, str]]:
    return fuzz.launch_seeds()


@pytest.fixture(scope="module")
def space() -> Iterator[fuzz.Workspace]:
    with fuzz.Workspace() as workspace:
        # every module the targets import is imported before a memory cap is set (imports map a lot)
        fuzz.run_bag(_bags()[0], workspace)
        fuzz.run_cdr(*_cdr()[0])
        fuzz.run_launch(*_launch()[0], workspace)
        yield workspace


def _check(run: fuzz.Outcome | None, started: float) -> None:
    assert run is not None
    assert run.kind in (fuzz.ACCEPTED, fuzz.PROJECT_ERROR), f"{run.signature}: {run.detail}"
    assert time.monotonic() - started < SLOW


@settings(SETTINGS, max_examples=250)
@given(seed=st.integers(0, 2), rng=st.randoms(use_true_random=False))
def test_bag_reader_and_recovery_take_mutated_bags(space: fuzz.Workspace, seed: int, rng: random.Random) -> None:
    data = fuzz.mutate_bytes(_bags()[seed], rng, steps=4)
    started = time.monotonic()
    with fuzz.memory_cap():
        run = fuzz.run_bag(data, space)
    _check(run, started)


@settings(SETTINGS, max_examples=1500)
@given(index=st.integers(0, 32), rng=st.randoms(use_true_random=False))
def test_cdr_decoder_takes_mutated_messages(space: fuzz.Workspace, index: int, rng: random.Random) -> None:
    type_name, data = _cdr()[index % len(_cdr())]
    mutant = fuzz.mutate_bytes(data, rng, steps=4)
    started = time.monotonic()
    with fuzz.memory_cap():
        run = fuzz.run_cdr(type_name, mutant)
    _check(run, started)


@settings(SETTINGS, max_examples=250)
@given(index=st.integers(0, 14), rng=st.randoms(use_true_random=False))
def test_launch_parser_takes_mutated_launch_files(space: fuzz.Workspace, index: int, rng: random.Random) -> None:
    name, text = _launch()[index % len(_launch())]
    mutant = fuzz.mutate_text(text, rng, steps=4)
    started = time.monotonic()
    with fuzz.memory_cap():
        run = fuzz.run_launch(name, mutant, space)
    _check(run, started)


def test_seeds_are_valid_inputs(space: fuzz.Workspace) -> None:
    assert [fuzz.run_bag(b, space).kind for b in _bags()] == [fuzz.ACCEPTED] * 3
    assert {fuzz.run_cdr(t, d).kind for t, d in _cdr()} == {fuzz.ACCEPTED}
    assert len(_launch()) >= 10


def test_outcome_tells_a_crash_from_the_projects_error() -> None:
    from physpose.bag import BagError

    def crash() -> None:
        raise OverflowError("cannot fit 'int' into an index-sized integer")

    def refuse() -> None:
        raise BagError("x.mcap: bad")

    assert fuzz.outcome(crash).kind == fuzz.CRASH and "OverflowError in" in fuzz.outcome(crash).signature
    assert fuzz.outcome(refuse) == fuzz.Outcome(fuzz.PROJECT_ERROR, detail="x.mcap: bad")
    with fuzz.memory_cap(64 << 20), pytest.raises(MemoryError):
        bytearray(1 << 30)  # the cap holds: what a length field would ask for fails
