"""A fuzzing campaign over physpose's readers of outside input: MCAP bags, CDR messages, launch files.

    python benchmarks/fuzz.py [--bags 20000] [--cdr 50000] [--launch 3000] [--seed 0] [--jobs 1]
                              [--memory-gib 2] [--timeout 10] [--out fuzz-findings]

Mutants of small valid inputs (see physpose/fuzz.py) run one at a time in worker processes whose address
space is capped with resource.setrlimit(RLIMIT_AS) (2 GiB by default), so that an allocation sized by a
field of the file fails (and is counted as an over-allocation) instead of being survived by luck. A mutant
that runs past --timeout seconds is a hang (the worker is killed and replaced); a worker that dies is a
crash. Prints the counts per outcome and target (accepted, project error, crash, hang, over-allocation);
each new crash, hang or over-allocation signature is minimised (its input made as small as keeps the
signature) and kept in --out as <target>__<outcome>__<signature>.<ext>. Exit status 1 when any was found.
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import multiprocessing.connection
import os
import random
import re
import resource
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from physpose import fuzz

TARGETS = ("bag", "cdr", "launch")
OUTCOMES = (fuzz.ACCEPTED, fuzz.PROJECT_ERROR, fuzz.CRASH, fuzz.HANG, fuzz.OVER_ALLOCATION)
Job = tuple[str, str, bytes]  # target, name (CDR type or launch file name), input


class _Alarm(BaseException):
    pass


def _on_alarm(signum: int, frame: Any) -> None:
    raise _Alarm


def _worker(conn: multiprocessing.connection.Connection, memory: int, timeout: float) -> None:
    """Runs jobs from `conn` under the memory cap, answering (outcome, signature, detail) for each."""
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    signal.signal(signal.SIGALRM, _on_alarm)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with fuzz.Workspace() as space:
        while True:
            try:
                job: Job | None = conn.recv()
            except EOFError:
                return
            if job is None:
                return
            target, name, data = job
            signal.setitimer(signal.ITIMER_REAL, timeout)
            try:
                if target == "bag":
                    result = fuzz.run_bag(data, space)
                elif target == "cdr":
                    result = fuzz.run_cdr(name, data)
                else:
                    result = fuzz.run_launch(name, data.decode("utf-8", "surrogatepass"), space)
                answer = (result.kind, result.signature, result.detail)
            except _Alarm:
                answer = (fuzz.HANG, f"hang in {target}", f"ran past {timeout:g} s")
            except MemoryError as err:
                answer = (fuzz.OVER_ALLOCATION, fuzz.signature_of(err), str(err)[:200])
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            conn.send(answer)


class Pool:
    """Worker processes (forked, memory-capped); one job at a time each, replaced when one hangs or dies."""

    def __init__(self, jobs: int, memory: int, timeout: float) -> None:
        self.memory, self.timeout = memory, timeout
        self.context = multiprocessing.get_context("fork")
        self.workers: list[tuple[Any, multiprocessing.connection.Connection]] = [self._start() for _ in range(jobs)]

    def _start(self) -> tuple[Any, multiprocessing.connection.Connection]:
        parent, child = self.context.Pipe()
        proc = self.context.Process(target=_worker, args=(child, self.memory, self.timeout), daemon=True)
        proc.start()
        child.close()
        return proc, parent

    def run(self, jobs: list[Job], done: Callable[[Job, tuple[str, str, str]], None]) -> None:
        """Runs `jobs`, calling `done(job, (outcome, signature, detail))` for each as it finishes."""
        pending = list(reversed(jobs))
        busy: dict[int, tuple[Job, float]] = {}
        while pending or busy:
            for i, (_, conn) in enumerate(self.workers):
                if i not in busy and pending:
                    job = pending.pop()
                    conn.send(job)
                    busy[i] = (job, time.monotonic())
            ready = multiprocessing.connection.wait([self.workers[i][1] for i in busy], timeout=0.5)
            now = time.monotonic()
            for i in list(busy):
                proc, conn = self.workers[i]
                job, started = busy[i]
                answer: tuple[str, str, str] | None = None
                if conn in ready:
                    try:
                        answer = conn.recv()
                    except (EOFError, OSError):
                        code = proc.exitcode if proc.exitcode is not None else "?"
                        answer = (fuzz.CRASH, f"worker died ({code}) in {job[0]}", "")
                elif now - started > self.timeout + 5:  # stuck where the alarm cannot reach (C code)
                    answer = (fuzz.HANG, f"hang in {job[0]}", f"killed after {self.timeout + 5:g} s")
                if answer is None:
                    continue
                del busy[i]
                if answer[0] in (fuzz.CRASH, fuzz.HANG) and answer[1].startswith(("worker died", "hang")):
                    proc.kill()
                    proc.join()
                    self.workers[i] = self._start()
                done(job, answer)

    def close(self) -> None:
        for proc, conn in self.workers:
            with contextlib.suppress(OSError):
                conn.send(None)
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()


def _mutants(args: argparse.Namespace) -> list[Job]:
    rng = random.Random(args.seed)
    bags = fuzz.bag_seeds(args.seed)
    cdr = fuzz.cdr_seeds(seed=args.seed)
    launch = fuzz.launch_seeds()
    jobs: list[Job] = []
    for _ in range(args.bags):
        jobs.append(("bag", "", fuzz.mutate_bytes(rng.choice(bags), rng)))
    for _ in range(args.cdr):
        type_name, data = rng.choice(cdr)
        jobs.append(("cdr", type_name, fuzz.mutate_bytes(data, rng)))
    for _ in range(args.launch):
        name, text = rng.choice(launch)
        jobs.append(("launch", name, fuzz.mutate_text(text, rng).encode("utf-8", "surrogatepass")))
    return jobs


def _minimise(pool: Pool, job: Job, signature: str, budget: int) -> Job:
    """The smallest input found (removing ranges, halving down to single bytes or lines) that keeps `signature`."""
    target, name, data = job
    lines = target == "launch"
    parts: list[bytes] = data.split(b"\n") if lines else [data[i : i + 1] for i in range(len(data))]
    joiner = b"\n" if lines else b""
    tries = 0

    def same(candidate: list[bytes]) -> bool:
        nonlocal tries
        tries += 1
        got: list[tuple[str, str, str]] = []
        pool.run([(target, name, joiner.join(candidate))], lambda _, answer: got.append(answer))
        return got[0][1] == signature

    size = max(len(parts) // 2, 1)
    while size >= 1 and tries < budget:
        at = 0
        while at < len(parts) and tries < budget:
            candidate = parts[:at] + parts[at + size :]
            if candidate and same(candidate):
                parts = candidate
            else:
                at += size
        size //= 2
    return target, name, joiner.join(parts)


def _file_name(target: str, kind: str, signature: str, name: str) -> str:
    ext = {"bag": ".mcap", "cdr": ".cdr", "launch": ".launch.yaml"}[target]
    slug = re.sub(r"[^A-Za-z0-9_.]+", "_", signature).strip("_")[:100]
    prefix = f"{target}__{kind.replace(' ', '-')}__{slug}"
    return prefix + (f"__{name.replace('/', '_')}" if target == "cdr" else "") + ext


def _progress(done: int, total: int, started: float, found: int) -> None:
    width = 30
    filled = width * done // max(total, 1)
    rate = done / max(time.monotonic() - started, 1e-9)
    left = (total - done) / rate if rate else 0.0
    sys.stderr.write(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {rate:.0f}/s, {left:.0f} s left, "
        f"{found} new signatures "
    )
    sys.stderr.flush()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog="See the module's doc.")
    parser.add_argument("--bags", type=int, default=20_000, help="bag mutants (default 20000)")
    parser.add_argument("--cdr", type=int, default=50_000, help="CDR mutants (default 50000)")
    parser.add_argument("--launch", type=int, default=3_000, help="launch file mutants (default 3000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the mutations (default 0)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--memory-gib", type=float, default=2.0, help="address space cap of a worker (default 2)")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds before a mutant is a hang (default 10)")
    parser.add_argument("--minimise", type=int, default=300, help="runs spent minimising each finding (default 300)")
    parser.add_argument("--out", type=Path, default=Path("fuzz-findings"), help="where reproducers are kept")
    args = parser.parse_args(argv)

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    started = time.monotonic()
    jobs = _mutants(args)
    pool = Pool(max(args.jobs, 1), int(args.memory_gib * (1 << 30)), args.timeout)
    counts: dict[str, Counter[str]] = {t: Counter() for t in TARGETS}
    findings: dict[str, Job] = {}
    finished = 0
    try:

        def done(job: Job, answer: tuple[str, str, str]) -> None:
            nonlocal finished
            finished += 1
            counts[job[0]][answer[0]] += 1
            if answer[0] in (fuzz.CRASH, fuzz.HANG, fuzz.OVER_ALLOCATION):
                key = f"{job[0]}|{answer[0]}|{answer[1]}"
                findings.setdefault(key, job)
            if finished % 50 == 0 or finished == len(jobs):
                _progress(finished, len(jobs), started, len(findings))

        for target in TARGETS:  # bags first, one target at a time (the table's times are per target)
            pool.run([j for j in jobs if j[0] == target], done)
        sys.stderr.write("\n")
        kept = []
        for key, job in sorted(findings.items()):
            target, kind, signature = key.split("|", 2)
            small = _minimise(pool, job, signature, args.minimise if kind != fuzz.HANG else 10)
            args.out.mkdir(parents=True, exist_ok=True)
            path = args.out / _file_name(target, kind, signature, job[1])
            path.write_bytes(small[2])
            kept.append(f"  {path} ({len(small[2])} bytes): {signature}")
    finally:
        pool.close()

    elapsed = time.monotonic() - started
    print(
        f"physpose fuzzing: seed {args.seed}, {args.memory_gib:g} GiB cap, {args.timeout:g} s timeout, "
        f"{args.jobs} worker(s), {elapsed:.0f} s"
    )
    header = ["target", "mutants", *OUTCOMES]
    rows = [[t, str(sum(counts[t].values())), *(str(counts[t][o]) for o in OUTCOMES)] for t in TARGETS]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    print("| " + " | ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in rows:
        cells = [c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        print("| " + " | ".join(cells) + " |")
    if findings:
        print(f"{len(findings)} new signature(s), reproducers kept:")
        print("\n".join(kept))
        return 1
    print("no crash, hang or over-allocation")
    return 0


if __name__ == "__main__":
    sys.exit(main())
