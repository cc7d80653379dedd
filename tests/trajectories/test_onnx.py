"""The exported graph equals PyTorch, and the committed models load with their cards."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from physpose.trajectories.card import read_card
from physpose.trajectories.eth_ucy import FOLDS
from physpose.trajectories.forecaster import AgentFormerForecaster, model_path

MODELS = Path(__file__).resolve().parents[2] / "models" / "agentformer"


def committed_models() -> list[Path]:
    """The five folds' models, committed with the code: a missing one is a failure, not a skip."""
    models = sorted(MODELS.glob("*.onnx"))
    assert [p.stem for p in models] == sorted(FOLDS), f"models/agentformer holds {[p.name for p in models]}"
    return models


def test_tiny_random_model_exports_within_1e_4(tmp_path: Path) -> None:
    torch = pytest.importorskip("torch", reason="torch is only in the [train] extra; CI checks the committed ONNX")
    from physpose.training.agentformer import AgentFormer
    from physpose.training.agentformer_config import Args

    torch.manual_seed(0)
    args = Args(d_model=16, heads=2, ff=32, dz=4, mlp=16, k=5)
    model = AgentFormer(args)
    check_export(torch, model, args, tmp_path / "tiny.onnx")
    model.latent = "prior"  # the other latent modes the training may choose on val
    check_export(torch, model, args, tmp_path / "tiny_prior.onnx")
    model.latent = "mean"
    check_export(torch, model, args, tmp_path / "tiny_mean.onnx")


def check_export(torch: Any, model: Any, args: Any, path: Path) -> None:
    from physpose.training.agentformer import export_onnx
    from physpose.trajectories.card import write_card

    export_onnx(model, path, agents=3)
    write_card(path, {"fold": "tiny", "arguments": {"k": args.k, "dz": args.dz}})
    forecaster = AgentFormerForecaster(path)
    rng = np.random.default_rng(1)
    for n in (1, 2, 7):  # other agent counts than the one traced
        past = rng.normal(size=(n, 8, 2)).cumsum(axis=1)
        ours, weights = forecaster.forecast(past, seed=5)
        centre = past.reshape(-1, 2).mean(axis=0)
        eps = np.random.default_rng(5).standard_normal((args.k, n, args.dz)).astype(np.float32)
        with torch.no_grad():
            ref = model(torch.tensor(past - centre, dtype=torch.float32), torch.tensor(eps)).numpy() + centre
        assert ours.shape == (5, n, 12, 2) and np.allclose(weights.sum(), 1.0)
        assert np.abs(ours - ref).max() < 1e-4


def test_untrained_decoder_is_constant_velocity_and_batched_scenes_are_apart() -> None:
    """Each decoded step is the last observed step plus the decoder's offset, zero before training."""
    torch = pytest.importorskip("torch", reason="torch is only in the [train] extra")
    from physpose.training.agentformer import AgentFormer
    from physpose.training.agentformer_config import Args
    from physpose.trajectories.baselines import constant_velocity

    torch.manual_seed(2)
    model = AgentFormer(Args(d_model=16, heads=2, ff=32, dz=4, mlp=16, k=3)).eval()
    past = torch.randn(5, 8, 2).cumsum(dim=1)
    scene = torch.tensor([0, 0, 1, 1, 1])  # two scenes batched as one sequence
    with torch.no_grad():
        ctx, _, _ = model.encode(past, scene)
        z = torch.randn(2, 5, 4)
        rollout = model.decode(ctx, past, z, scene)
        cv = torch.tensor(constant_velocity(past.numpy().astype(np.float64))[0], dtype=torch.float32)
        assert torch.allclose(rollout[0], cv, atol=1e-5) and torch.allclose(rollout[1], cv, atol=1e-5)
        for p in model.out.parameters():  # a trained decoder's offsets
            p.normal_(0.0, 0.5)
        rollout = model.decode(ctx, past, z, scene)
        assert not torch.allclose(rollout[0], cv, atol=1e-2)
        # scenes batched together do not see each other: scene 0 alone gives the same result
        ctx0, _, _ = model.encode(past[:2], scene[:2])
        alone = model.decode(ctx0, past[:2], z[:, :2], scene[:2])
        assert torch.allclose(alone, rollout[:, :2], atol=1e-5)


def test_key_cached_decoder_equals_decoding_the_whole_sequence_at_every_step() -> None:
    """The decoder computes each step's rows only, against kept keys; the reference here decodes the
    whole sequence so far again at every step (causal mask), as the decoder did before the cache."""
    torch = pytest.importorskip("torch", reason="torch is only in the [train] extra")
    from physpose.training.agentformer import AgentFormer, flat, seq_index
    from physpose.training.agentformer_config import Args

    def whole_sequence_decode(model: Any, ctx: Any, past: Any, z: Any, scene: Any) -> Any:
        b, n = z.shape[0], past.shape[0]
        v_obs = (past[:, -1] - past[:, -2])[None].expand(b, -1, -1)
        pos, vel = [past[None, :, -1].expand(b, -1, -1)], [v_obs]
        ka, _, ks = seq_index(scene, 8)
        for _ in range(12):
            inp = torch.cat([torch.stack(pos, dim=2), torch.stack(vel, dim=2)], dim=-1)  # (B, N, T', 4)
            steps = inp.shape[2]
            qa, qt, qs = seq_index(scene, steps)
            zz = z[:, :, None, :].expand(-1, -1, steps, -1)
            x = model.dec_in(flat(torch.cat([inp, zz], dim=-1)), qt + 7)
            masks = (
                qa[:, None] == qa[None, :],
                (qs[:, None] == qs[None, :]) & (qt[:, None] >= qt[None, :]),
                qa[:, None] == ka[None, :],
                qs[:, None] == ks[None, :],
            )
            for layer in model.dec:
                x = layer(x, ctx.expand(b, -1, -1), masks)
            step = v_obs + model.out(x[:, -n:])
            pos.append(pos[-1] + step)
            vel.append(step)
        return torch.stack(pos[1:], dim=2)

    for layers in (1, 2):
        torch.manual_seed(layers)
        model = AgentFormer(Args(d_model=16, heads=2, ff=32, dz=4, mlp=16, k=3, dec_layers=layers)).eval()
        for p in model.out.parameters():  # a trained decoder's offsets, so that every step matters
            torch.nn.init.normal_(p, 0.0, 0.3)
        past = torch.randn(7, 8, 2).cumsum(dim=1)
        scene = torch.tensor([0, 0, 0, 1, 1, 2, 2])
        z = torch.randn(4, 7, 4)
        with torch.no_grad():
            ctx, _, _ = model.encode(past, scene)
            ours, ref = model.decode(ctx, past, z, scene), whole_sequence_decode(model, ctx, past, z, scene)
        assert ours.shape == (4, 7, 12, 2) and ref.abs().max() > 1.0
        assert torch.allclose(ours, ref, atol=1e-5 * float(ref.abs().max()))


def test_committed_models_match_their_cards(tmp_path: Path) -> None:
    models = committed_models()
    for path in models:
        card = read_card(path)
        assert card.fold == path.stem and card.future_steps == 12
        forecaster = AgentFormerForecaster(path)
        samples, _ = forecaster.forecast(np.cumsum(np.full((3, 8, 2), 0.4), axis=1), seed=0)
        assert samples.shape == (card.samples, 3, 12, 2) and np.isfinite(samples).all()
    assert model_path(models[0].stem) == models[0]
    copy = tmp_path / "m.onnx"
    shutil.copy(models[0], copy)
    card = json.loads(models[0].with_suffix(".json").read_text())
    card["sha256"] = "0" * 64
    copy.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match=r"has sha256 [0-9a-f]{64}, but its card .* says 0{64}"):
        read_card(copy)


def test_large_scenes_are_forecast_in_groups_of_nearby_agents() -> None:
    from physpose.trajectories.forecaster import spatial_groups

    rng = np.random.default_rng(3)
    a = rng.normal(0, 1, (12, 2))  # two crowds of 12, 30 m apart
    b = rng.normal(0, 1, (12, 2)) + np.array([30.0, 0.0])
    groups = spatial_groups(np.concatenate([a, b]), 16)
    assert [g.tolist() for g in groups] == [list(range(12)), list(range(12, 24))]
    many = spatial_groups(rng.uniform(-10, 10, (50, 2)), 16)
    assert all(len(g) <= 16 for g in many) and sorted(np.concatenate(many).tolist()) == list(range(50))
    assert [g.tolist() for g in spatial_groups(a, 16)] == [list(range(12))]

    models = committed_models()
    walk = np.arange(8)[None, :, None] * np.array([0.4, 0.1])
    past = np.concatenate([a, b])[:, None] + walk
    grouped = AgentFormerForecaster(models[0], max_group=16)
    out, _ = grouped.forecast(past, seed=1)
    moved = past.copy()
    moved[12:] += np.array([5.0, 3.0])  # the far crowd elsewhere: the near crowd's forecast does not change
    out_moved, _ = grouped.forecast(moved, seed=1)
    assert np.allclose(out[:, :12], out_moved[:, :12], atol=1e-5)
    assert np.allclose(out[:, 12:] + np.array([5.0, 3.0]), out_moved[:, 12:], atol=1e-4)  # translation invariant
    small, _ = grouped.forecast(past[:12], seed=1)
    whole, _ = AgentFormerForecaster(models[0], max_group=0).forecast(past[:12], seed=1)
    assert np.array_equal(small, whole)  # at most max_group agents: one group, as before
