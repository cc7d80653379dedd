"""`physpose train motion` (issue 13): the motion windows, the CVAE/DLow/DSF losses against the numpy reference,
and a quick training run whose ONNX networks, card and curves are what the run time reads."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from physpose.forecasting.card import NETWORKS, MotionCardError, read_card
from physpose.forecasting.metrics import apd
from physpose.forecasting.windows import FUTURE_FRAMES, PAST_FRAMES, POSE_DIM, clip_motions, load_windows
from physpose.humanoid.model import BODY_NAMES, Humanoid
from physpose.resources import sha256_file

LEFT_HIP, RIGHT_HIP = (BODY_NAMES.index(n) - 1 for n in ("left_thigh", "right_thigh"))  # pelvis dropped


def _joints(poses: np.ndarray) -> np.ndarray:
    return poses.reshape(*poses.shape[:-1], -1, 3)


def test_windows_are_root_relative_and_face_plus_x_at_the_last_past_frame() -> None:
    w = load_windows("train", keys=["deepmimic/humanoid3d_walk", "walker/turn_left0"], augment=True, stride=7)
    past, future, root = w.take()
    assert past.shape[1:] == (PAST_FRAMES, POSE_DIM) and future.shape[1:] == (FUTURE_FRAMES, POSE_DIM)
    assert root.shape[1:] == (PAST_FRAMES + FUTURE_FRAMES, 3)
    assert np.allclose(root[:, PAST_FRAMES - 1], 0.0, atol=1e-6)  # the path starts at the last past pelvis
    hips = _joints(past[:, -1])[:, LEFT_HIP] - _joints(past[:, -1])[:, RIGHT_HIP]
    assert np.all(hips[:, 1] > 0.1) and np.all(np.abs(hips[:, 0]) < 0.03)  # left is +y: facing +x
    # walking forward: the pelvis moves along +x over the future, in every variant (mirrored, slower, faster)
    assert np.all(root[:, -1, 0] > 0.5)
    # mirrored and speed variants of both clips (the walk loops to cover a window)
    assert sorted(w.names) == sorted(
        f"{k}{m}{s}"
        for k in ("deepmimic/humanoid3d_walk", "walker/turn_left0")
        for m in ("", "_mirror")
        for s in ("@0.8x", "", "@1.2x")
    )
    assert all(c.sha256 == sha256_file(c.path) and c.split == "train" for c in w.clips)


def test_a_short_clip_that_does_not_loop_is_listed_as_skipped() -> None:
    motions, entries = clip_motions("train", Humanoid(), keys=["amp/backflip", "deepmimic/humanoid3d_walk"])
    by_key = {e.key: e for e in entries}
    assert by_key["amp/backflip"].skipped and not by_key["amp/backflip"].variants
    assert not by_key["deepmimic/humanoid3d_walk"].skipped
    assert [m.name for m in motions] == ["deepmimic/humanoid3d_walk"]


def test_torch_losses_match_the_numpy_reference() -> None:
    torch = pytest.importorskip("torch", reason="training needs the [train] extra")
    from physpose.forecasting import dpp
    from physpose.training.motion import dlow_kl, energy_d, expected_cardinality

    rng = np.random.default_rng(3)
    x = rng.normal(size=(2, 6, 5, 4)) * 0.3
    z = rng.normal(size=(2, 6, 3)) * 1.5  # some codes outside the radius
    radius = dpp.latent_radius(3)
    got = expected_cardinality(torch.tensor(x), torch.tensor(z), 0.7, radius, 1.0).numpy()
    for i in range(2):
        kernel = dpp.dpp_kernel(dpp.similarity_matrix(x[i], k=0.7), dpp.quality(z[i], radius, 1.0))
        assert got[i] == pytest.approx(dpp.expected_cardinality(kernel), rel=1e-9)
    # Eq. 9.11 against torch's Gaussian KL; zero for reflections (A = diag(+-1), b = 0)
    a, b = torch.tensor(rng.normal(size=(2, 4, 3))), torch.tensor(rng.normal(size=(2, 4, 3)))
    dist = torch.distributions
    ref = dist.kl_divergence(dist.Normal(b, a.abs()), dist.Normal(torch.zeros_like(b), torch.ones_like(b)))
    assert torch.allclose(dlow_kl(a, b), ref.sum(dim=(1, 2)), atol=1e-6)
    signs = torch.tensor([[[1.0, -1.0, 1.0], [-1.0, -1.0, 1.0]]])
    assert float(dlow_kl(signs, torch.zeros_like(signs)).abs().max()) < 1e-6
    # E_d: the mean of exp(-D^2 / sigma) over ordered pairs
    s = torch.tensor(x[:1])
    flat = x[0].reshape(6, -1)
    d2 = ((flat[:, None] - flat[None]) ** 2).sum(-1)
    assert float(energy_d(s, 2.0)) == pytest.approx((np.exp(-d2 / 2.0).sum() - 6) / 30, rel=1e-9)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("torch", reason="training needs the [train] extra (make test installs it)")
    from physpose.cli.main import main

    tmp = tmp_path_factory.mktemp("motion")
    out = tmp / "models"
    rc = main(["train", "motion", "--quick", "--work", str(tmp / "work"), "--out", str(out), "--threads", "2"])
    assert rc == 0
    return out


def test_a_quick_training_run_exports_networks_that_match_pytorch(quick_run: Path) -> None:
    card = json.loads((quick_run / "motion.json").read_text())
    assert set(card["files"]) == set(NETWORKS)
    assert all((quick_run / f).is_file() for f in card["files"].values())
    errors = card["training"]["onnx_max_abs_error"]
    assert set(errors) == set(NETWORKS) and max(errors.values()) <= 1e-4
    for split in ("train", "val"):
        clips = [c for c in card["clips"][split] if not c["skipped"]]
        assert clips and all(c["sha256"] == sha256_file(c["path"]) for c in clips)
    t = card["training"]
    assert all(t[s]["steps"] > 0 for s in ("cvae", "dlow", "dsf")) and t["seconds"]["total"] > 0
    for sampler in ("cvae", "dlow", "dsf"):
        assert all(math.isfinite(v) for v in card["metrics"]["val"][sampler].values())
    assert (quick_run / "motion_curves.png").stat().st_size > 10_000


def test_dlow_maps_one_eps_to_k_distinct_samples_with_positive_apd(quick_run: Path) -> None:
    from physpose.policies.onnx import OnnxNet
    from physpose.training.motion import QUICK_VAL

    card = read_card(quick_run)  # hashes checked
    nets = {n: OnnxNet(quick_run / f, card.sha256[n]) for n, f in card.files.items()}
    past, _, _ = load_windows("val", keys=QUICK_VAL, stride=10).take([0])
    eps = np.random.default_rng(0).normal(size=(1, card.nz)).astype(np.float32)
    z = nets["dlow"].run(past=past, eps=eps)["z"][0]  # (K, nz)
    assert z.shape == (card.k, card.nz)
    context = nets["past_encoder"].run(past=np.repeat(past, card.k, 0))["context"]
    futures = nets["decoder"].run(context=context, last=np.repeat(past[:, -1], card.k, 0), z=z)["future"]
    assert futures.shape == (card.k, card.future_frames, card.pose_dim)
    flat = futures.reshape(card.k, -1).astype(np.float64)
    d = np.linalg.norm(flat[:, None] - flat[None], axis=-1)
    assert np.all(d[~np.eye(card.k, dtype=bool)] > 0)
    value = apd(futures)
    assert math.isfinite(value) and value > 0


def test_read_card_refuses_a_missing_or_altered_network(quick_run: Path, tmp_path: Path) -> None:
    folder = tmp_path / "copy"
    shutil.copytree(quick_run, folder)
    read_card(folder)
    (folder / "dlow.onnx").write_bytes((folder / "dlow.onnx").read_bytes() + b"\0")
    with pytest.raises(MotionCardError, match="sha256"):
        read_card(folder)
    shutil.copy(quick_run / "dlow.onnx", folder / "dlow.onnx")
    read_card(folder)
    (folder / "dsf.onnx").unlink()
    with pytest.raises(MotionCardError, match="not found"):
        read_card(folder)
    (folder / "motion.json").unlink()
    with pytest.raises(MotionCardError, match="no motion model card"):
        read_card(folder)


def test_a_missing_extra_motion_file_is_one_error_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("torch", reason="training needs the [train] extra")
    from physpose.cli.main import main

    missing = tmp_path / "nope.npz"
    rc = main(["train", "motion", "--quick", "--motions", str(missing), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == [f"physpose train: error: motion file {missing} does not exist"]
    assert not (tmp_path / "o").exists()
