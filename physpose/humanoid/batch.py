"""Many humanoids stepped together: the batched twin of `Physics.step`, for collecting experience.

A learned tracking policy (PHC-style, issue 22) needs hundreds of millions of control steps; one
`Physics.step` at a time this machine makes about 1,450 a second, `mujoco.rollout` over a batch on every
core about 3x that (benchmarks/training_throughput.py). `BatchPhysics` keeps the world of each humanoid as
a row of MuJoCo's full physics state (`mjSTATE_FULLPHYSICS`: time, positions, velocities, actuator
state, ...) and steps a whole batch for one 30 Hz control step
(`humanoid.substeps` physics steps) with `mujoco.rollout` on `threads` threads. Per row, an action is what
`Physics.step` takes in position mode: servo targets and a residual root wrench in the heading frame,
bounded by the same `ResidualBound` and held over the substeps; the result equals `Physics.step` row by row
to the solver's tolerance (the constraint solver's warm start is not part of a row, so each control step's
first substep starts it cold; tests/humanoid/test_batch_physics.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout
from numpy.typing import NDArray

from physpose.humanoid.control import DEFAULT_BOUND, ResidualBound, residual_to_qfrc
from physpose.humanoid.model import Humanoid

__all__ = ["SPEC", "BatchPhysics", "BatchStep"]

Array = NDArray[np.float64]
SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
CONTROLS = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)


@dataclass(frozen=True)
class BatchStep:
    """One control step of a batch: the new states (B, nstate), the wrenches applied (B, 6, heading frame,
    after the bound), which rows the bound cut and which went unstable (their state is the one before)."""

    states: Array
    residual: Array
    saturated: NDArray[np.bool_]
    unstable: NDArray[np.bool_]


class BatchPhysics:
    """Steps rows of full MuJoCo state of one humanoid model, `threads` MjData at a time."""

    def __init__(
        self, humanoid: Humanoid | None = None, *, threads: int = 1, bound: ResidualBound = DEFAULT_BOUND
    ) -> None:
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.humanoid = humanoid if humanoid is not None else Humanoid()
        self.bound = bound
        self.threads = threads
        m = self.humanoid.model
        self._datas = [mujoco.MjData(m) for _ in range(threads)]
        self.nstate = mujoco.mj_stateSize(m, SPEC)
        self._scratch = mujoco.MjData(m)
        assert SPEC & int(mujoco.mjtState.mjSTATE_TIME)  # time is the first element of a row
        self._qpos = self._slice(int(mujoco.mjtState.mjSTATE_QPOS), m.nq)
        self._qvel = self._slice(int(mujoco.mjtState.mjSTATE_QVEL), m.nv)

    def _slice(self, element: int, size: int) -> slice:
        """Where one state element sits in a row of SPEC (elements are stored in bit order)."""
        start = 0
        bit = 1
        while bit < element:
            if SPEC & bit:
                start += mujoco.mj_stateSize(self.humanoid.model, bit)
            bit <<= 1
        return slice(start, start + size)

    def states(self, qpos: Array, qvel: Array | None = None) -> Array:
        """Rows of state for humanoids at qpos (B, nq) with qvel (B, nv; default at rest), contacts computed."""
        m, d = self.humanoid.model, self._scratch
        qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
        qvel = np.zeros((len(qpos), m.nv)) if qvel is None else np.atleast_2d(np.asarray(qvel, dtype=np.float64))
        out = np.empty((len(qpos), self.nstate))
        for i, (q, v) in enumerate(zip(qpos, qvel, strict=True)):
            mujoco.mj_resetData(m, d)
            d.qpos[:] = q
            d.qvel[:] = v
            mujoco.mj_forward(m, d)
            mujoco.mj_getState(m, d, out[i], SPEC)
        return out

    def qpos(self, states: Array) -> Array:
        return np.asarray(states[..., self._qpos])

    def qvel(self, states: Array) -> Array:
        return np.asarray(states[..., self._qvel])

    def step(self, states: Array, targets: Array, residual: Array | None = None) -> BatchStep:
        """One control step of every row: servo targets (B, nu) and residual wrenches (B, 6, heading frame)."""
        h = self.humanoid
        m = h.model
        states = np.asarray(states, dtype=np.float64)
        b = len(states)
        targets = np.asarray(targets, dtype=np.float64).reshape(b, m.nu)
        wrench = np.zeros((b, 6)) if residual is None else np.asarray(residual, dtype=np.float64).reshape(b, 6)
        applied = np.empty((b, 6))
        cut = np.zeros(b, dtype=bool)
        control = np.zeros((b, 1, m.nu + m.nv))
        control[:, 0, : m.nu] = targets
        quats = self.qpos(states)[:, 3:7]
        for i in range(b):
            applied[i], cut[i] = self.bound.clip(wrench[i], h.weight)
            control[i, 0, m.nu : m.nu + 6] = residual_to_qfrc(quats[i], applied[i])
        control = np.repeat(control, h.substeps, axis=1)
        out, _ = rollout.rollout(
            m,
            self._datas,
            states,
            control,
            control_spec=CONTROLS,
            nstep=h.substeps,
            persistent_pool=self.threads > 1,
        )
        new = np.array(out[:, -1, :])
        # MuJoCo resets a diverging world (time back to 0): the time row tells, as the finiteness does
        expected = states[:, 0] + h.substeps * m.opt.timestep
        unstable = ~np.isfinite(new).all(axis=1) | ~np.isclose(new[:, 0], expected, rtol=0.0, atol=0.5 * m.opt.timestep)
        new[unstable] = states[unstable]
        return BatchStep(new, applied, cut, unstable)

    def close(self) -> None:
        """Ends the rollout threads (a later step starts them again)."""
        if self.threads > 1:
            rollout.shutdown_persistent_pool()
