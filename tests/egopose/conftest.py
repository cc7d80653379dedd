"""EgoPose tests: the committed models, a short rendered head-camera sequence with flow."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import pytest

from physpose.egopose.models import EgoModels
from physpose.egopose.sequences import EgoSequence, load_sequence


@pytest.fixture(scope="session")
def models() -> EgoModels:
    return EgoModels()


@pytest.fixture(scope="session")
def walk_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """4 s of a training walk seen by the head camera, with the flow node's flow in the arrays."""
    from physpose.sim.generate import GenerateOptions, generate

    out = tmp_path_factory.mktemp("ego") / "walk.mcap"
    opts = GenerateOptions("deepmimic/long/humanoid3d_long_walk1", cameras=("ego",), seconds=4.0, seed=5, flow=True)
    generate(opts, out, progress=None)
    return out


@pytest.fixture(scope="session")
def walk(walk_bag: Path) -> EgoSequence:
    return load_sequence(walk_bag.with_suffix(".npz"))
