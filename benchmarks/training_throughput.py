"""How fast this machine can collect experience for a learned tracking policy (issue 22, deliverable 1).

A PHC- or DeepMimic-style tracker is trained by RL on many millions of 30 Hz control steps (the thesis's
SimPoE and EgoPose policies: 3,000-6,000 PPO iterations of 50k steps, 150-300 M steps). This measures, in
one run, the control steps per second (15 substeps of 450 Hz physics each, contacts on) of:

- `Physics.step`: the project's one environment step, one humanoid (the baseline);
- `mj_step` x 15 on one MjData: MuJoCo alone, no Python per substep;
- `BatchPhysics.step` (physpose.humanoid.batch: `mujoco.rollout`) over a batch, on 1 and on all threads;
- the same batches with a policy in the loop: a numpy MLP of the thesis's size (168 -> 300, 300, 200, 100 ->
  64, float32) evaluated on the whole batch before each control step.

The states are those of the expert tracking a walk (varied contacts); each control step starts from one of
them under its recorded servo targets plus noise (a batch goes on from them for --steps / B control steps),
so the solver's work is that of walking. Prints a table
(medians over --repeats, ratios against `Physics.step`) and the hours of this machine that 150 M steps take.
"""

from __future__ import annotations

import argparse
import itertools
import os
import time

import numpy as np


def _median_rate(fn, steps: int, repeats: int) -> float:  # type: ignore[no-untyped-def]
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        rates.append(steps / (time.perf_counter() - t0))
    return float(np.median(rates))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--motion", default="deepmimic/humanoid3d_walk", help="clip whose tracked states are used")
    parser.add_argument("--batch", type=int, nargs="+", default=[16, 64, 256], help="batch sizes for rollout")
    parser.add_argument("--steps", type=int, default=300, help="control steps per measurement (one humanoid)")
    parser.add_argument("--repeats", type=int, default=3, help="measurements per row (median)")
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="rollout threads (default: all)")
    parser.add_argument("--samples", type=float, default=150e6, help="training budget to convert to hours")
    args = parser.parse_args()

    import mujoco

    from physpose.humanoid.batch import SPEC, BatchPhysics
    from physpose.humanoid.control import Action
    from physpose.humanoid.env import Physics
    from physpose.humanoid.expert import track
    from physpose.sim.generate import load_motion

    ph = Physics()
    h = ph.humanoid
    m = h.model
    mo = load_motion(args.motion, h, 1.0 / h.control_dt)
    tr = track(ph, mo.window(0, min(mo.num_frames, 40)))
    rng = np.random.default_rng(0)
    n_states = len(tr.targets)
    states_a = BatchPhysics(h).states(tr.qpos[:n_states], tr.qvel[:n_states])
    targets_a = np.asarray(tr.targets)
    n = h.substeps

    def physics_step() -> None:
        for i in range(args.steps):
            k = i % len(states_a)
            h.reset(tr.qpos[k], tr.qvel[k])
            ph.step(Action(targets=targets_a[k] + 0.02 * rng.standard_normal(m.nu), residual=np.zeros(6)))

    d = mujoco.MjData(m)

    def raw_step() -> None:
        for i in range(args.steps):
            k = i % len(states_a)
            mujoco.mj_setState(m, d, states_a[k], SPEC)
            d.ctrl[:] = targets_a[k] + 0.02 * rng.standard_normal(m.nu)
            mujoco.mj_step(m, d, n)

    sizes = (168, 300, 300, 200, 100, 64)
    layers = [
        (rng.standard_normal((a, b)).astype(np.float32) / np.sqrt(a), np.zeros(b, np.float32))
        for a, b in itertools.pairwise(sizes)
    ]

    def policy(x: np.ndarray) -> np.ndarray:
        for i, (w, b) in enumerate(layers):
            x = x @ w + b
            if i < len(layers) - 1:
                x = np.maximum(x, 0.0)
        return x

    rows: list[tuple[str, float]] = []
    base = _median_rate(physics_step, args.steps, args.repeats)
    rows.append(("Physics.step, 1 humanoid", base))
    rows.append(("mj_step x 15, 1 humanoid", _median_rate(raw_step, args.steps, args.repeats)))
    for threads in sorted({1, args.threads}):
        batch = BatchPhysics(h, threads=threads)
        for b in args.batch:
            calls = max(1, args.steps // b)
            idx = np.arange(b) % len(states_a)
            start = batch.states(tr.qpos[idx], tr.qvel[idx])

            def batched(
                with_policy: bool,
                b: int = b,
                calls: int = calls,
                start: np.ndarray = start,
                idx: np.ndarray = idx,
                batch: BatchPhysics = batch,
            ) -> None:
                x = start
                obs = np.zeros((b, sizes[0]), np.float32)
                for _ in range(calls):
                    u = targets_a[idx] + 0.02 * rng.standard_normal((b, m.nu))
                    if with_policy:
                        obs[:, : m.nq + m.nv] = x[:, 1 : 1 + m.nq + m.nv]
                        u = u + 1e-3 * policy(obs)[:, : m.nu]
                    x = batch.step(x, u).states
                    x[:, 0] = start[:, 0]  # time restarts: only the state matters

            label = f"BatchPhysics.step, batch {b}, {threads} thread{'s' if threads > 1 else ''}"
            rows.append((label, _median_rate(lambda: batched(False), calls * b, args.repeats)))
            rows.append((label + " + policy", _median_rate(lambda: batched(True), calls * b, args.repeats)))
        batch.close()

    print(f"control steps (15 substeps, contacts) per second on {os.cpu_count()} cores; median of {args.repeats}")
    print(f"{'what':50s} {'steps/s':>9s} {'x Physics.step':>15s} {'hours for %.0f M' % (args.samples / 1e6):>17s}")
    for label, rate in rows:
        print(f"{label:50s} {rate:9.0f} {rate / base:15.2f} {args.samples / rate / 3600:17.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
