"""AgentFormer training in sittings: a run stopped and resumed from its checkpoint ends where an unbroken one
does (the same weights), on a tiny model over hotel's real training scenes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the [train] extra")

from physpose.errors import CheckpointError, ForecastError  # noqa: E402
from physpose.training.agentformer import main  # noqa: E402
from physpose.training.agentformer_config import Args  # noqa: E402

TINY = dict(
    fold="hotel",
    d_model=16,
    heads=2,
    ff=32,
    dz=4,
    mlp=16,
    k=5,
    train_stride=80,
    val_samples=4,
    final_val_samples=8,
    cvae_epochs=1,
    sampler_epochs=1,
    cvae_minutes=1e6,
    sampler_minutes=1e6,
    threads=1,
    dropout=0.0,
)


def weights(folder: Path) -> dict[str, np.ndarray]:
    return {k: v.numpy() for k, v in torch.load(folder / "hotel.pt", weights_only=True).items()}


@pytest.fixture(scope="module")
def unbroken(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """One run, start to end in one sitting: its folder and what main returned."""
    folder = tmp_path_factory.mktemp("whole")
    whole = main(args=Args(out=str(folder), **TINY))
    assert "onnx" in whole and not whole.get("stopped")
    return folder, whole


def test_a_resumed_run_ends_with_the_unbroken_runs_weights(tmp_path: Path, unbroken: tuple[Path, Any]) -> None:
    folder, whole = unbroken
    out = str(tmp_path / "sittings")
    first = main(args=Args(out=out, stop_after_steps=5, **TINY))  # stops mid-CVAE
    assert first["stopped"] and Path(first["checkpoint"]).is_file()
    assert torch.load(first["checkpoint"], weights_only=True)["stage"] == "cvae"
    second = main(args=Args(out=out, resume=True, stop_after_steps=10, **TINY))  # 10 CVAE steps: into the sampler
    assert second["stopped"] and torch.load(second["checkpoint"], weights_only=True)["stage"] == "sampler"
    with pytest.raises(CheckpointError, match="not written at a CVAE's end"):  # a sampler's checkpoint, not a CVAE's
        main(args=Args(out=str(tmp_path / "x"), sampler_from=second["checkpoint"], **TINY))
    third = main(args=Args(out=out, resume=True, **TINY))
    assert "onnx" in third and Path(third["onnx"]).is_file()
    a, b = weights(folder), weights(Path(out))
    assert a.keys() == b.keys()
    worst = max(float(np.abs(a[k] - b[k]).max()) for k in a)
    assert worst < 1e-5, f"resumed weights differ by {worst}"
    assert third["val_ade"] == pytest.approx(whole["val_ade"], abs=1e-4)


def test_resume_refuses_a_missing_or_foreign_checkpoint(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no checkpoint"):
        main(args=Args(out=str(tmp_path), resume=True, **TINY))
    main(args=Args(out=str(tmp_path), stop_after_steps=2, **TINY))
    other = TINY | {"d_model": 32}
    with pytest.raises(CheckpointError, match="d_model"):
        main(args=Args(out=str(tmp_path), resume=True, **other))
    (tmp_path / "hotel.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        main(args=Args(out=str(tmp_path), resume=True, **TINY))


def test_a_new_sampler_on_a_runs_cvae(tmp_path: Path, unbroken: tuple[Path, Any]) -> None:
    """--sampler-from: the CVAE kept at its end (<fold>.cvae.ckpt), a sampler trained on it again; with the
    same sampler arguments the run's own weights, with others the same CVAE and another sampler."""
    folder, whole = unbroken
    cvae = folder / "hotel.cvae.ckpt"
    assert torch.load(cvae, weights_only=True)["stage"] == "sampler"
    again = main(args=Args(out=str(tmp_path / "again"), sampler_from=str(cvae), **TINY))
    a, b = weights(folder), weights(tmp_path / "again")
    assert max(float(np.abs(a[k] - b[k]).max()) for k in a) < 1e-5
    assert again["val_ade"] == pytest.approx(whole["val_ade"], abs=1e-4)
    assert again["train_seconds"] > whole["train_seconds"] * 0.5  # the CVAE's time is counted in
    other = dict(sampler_div=20.0, sampler_kl=0.1, sampler_diversity="agent")  # AgentFormer's code's kind
    main(args=Args(out=str(tmp_path / "other"), sampler_from=str(cvae), **other, **TINY))
    c = weights(tmp_path / "other")
    moved = [k for k in a if not np.allclose(a[k], c[k], atol=1e-6)]
    assert moved and all(k.startswith("sampler") for k in moved)
    with pytest.raises(CheckpointError, match=r"other arguments \(variety_samples\)"):
        main(args=Args(out=str(tmp_path / "no"), sampler_from=str(cvae), **(TINY | {"variety_samples": 3})))
    with pytest.raises(ForecastError, match="scene or agent, not 'both'"):
        main(args=Args(out=str(tmp_path / "no"), sampler_diversity="both", **TINY))


def test_a_sampler_trained_on_its_means(tmp_path: Path, unbroken: tuple[Path, Any]) -> None:
    """--sampler-mean (AgentFormer's train_w_mean): a new sampler on the run's CVAE, trained on z_k = b_k; its
    K means decode K distinct futures, the same whatever ε; the card keeps each latent's val numbers."""
    import json

    from physpose.training.agentformer import AgentFormer

    folder, _ = unbroken
    out = tmp_path / "mean"
    main(args=Args(out=str(out), sampler_from=str(folder / "hotel.cvae.ckpt"), sampler_mean=True, **TINY))
    a, b = weights(folder), weights(out)
    moved = [k for k in a if not np.allclose(a[k], b[k], atol=1e-6)]
    assert moved and all(k.startswith("sampler") for k in moved)
    card = json.loads((out / "hotel.json").read_text())
    assert card["output"]["trained_into"] == str((out / "hotel.onnx").resolve())
    epochs = card["epochs"]  # written by the training: nothing to fill in by hand when the model is copied
    assert epochs["cvae_steps"] > 0 and epochs["cvae_batches_per_epoch"] >= 1 and epochs["cvae"] > 0
    assert 1 <= epochs["sampler_kept"] <= epochs["sampler"] == len(card["curves"]["sampler"]["val_ade"])
    assert card["latent"] in ("sampler", "mean", "prior")
    assert all(len(card[k]) == 2 for k in ("val_sampler", "val_sampler_mean", "val_prior_draws"))
    model = AgentFormer(Args(**TINY))
    model.load_state_dict(torch.load(out / "hotel.pt", weights_only=True))
    model.eval()
    model.latent = "mean"
    past = torch.tensor(np.random.default_rng(0).normal(size=(3, 8, 2)).cumsum(axis=1), dtype=torch.float32)
    with torch.no_grad():
        one, two = model(past, torch.randn(5, 3, 4)), model(past, torch.randn(5, 3, 4))
    assert torch.equal(one, two)
    assert float((one[0] - one[1:]).abs().amax(dim=(1, 2, 3)).min()) > 1e-4


def test_a_new_sampler_of_another_seed_or_size(tmp_path: Path, unbroken: tuple[Path, Any]) -> None:
    """--sampler-seed / --sampler-hidden on a run's CVAE: the CVAE's weights kept, a sampler of its own."""
    folder, _ = unbroken
    cvae = str(folder / "hotel.cvae.ckpt")
    a = weights(folder)
    seeded = main(args=Args(out=str(tmp_path / "s2"), sampler_from=cvae, sampler_seed=2, **TINY))
    b = weights(tmp_path / "s2")
    assert all(np.array_equal(a[k], b[k]) for k in a if not k.startswith("sampler"))
    assert any(not np.allclose(a[k], b[k], atol=1e-6) for k in a if k.startswith("sampler"))
    assert np.isfinite(seeded["val_ade"])
    main(args=Args(out=str(tmp_path / "wide"), sampler_from=cvae, sampler_hidden="24,12", **TINY))
    c = weights(tmp_path / "wide")
    assert c["sampler.0.weight"].shape == (24, TINY["d_model"]) and c["sampler.2.weight"].shape == (12, 24)
    with pytest.raises(ForecastError, match="comma-separated"):
        main(args=Args(out=str(tmp_path / "no"), sampler_from=cvae, sampler_hidden="wide", **TINY))
