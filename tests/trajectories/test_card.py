"""Model cards: where the model was written, the data it was trained on (hashes), the epochs it got."""

from __future__ import annotations

from pathlib import Path

import pytest

from physpose.resources import sha256_file as sha256
from physpose.trajectories.card import data_hashes, read_card, write_card
from physpose.trajectories.eth_ucy import FOLDS, fold_dir
from physpose.trajectories.forecaster import model_path


def test_write_card_records_the_output_path_and_the_folds_data_hashes(tmp_path: Path) -> None:
    model = tmp_path / "hotel.onnx"
    model.write_bytes(b"not really a model")
    write_card(model, {"fold": "hotel", "arguments": {"k": 20, "dz": 16, "data": None}})
    card = read_card(model)
    assert card.facts["output"] == {"trained_into": str(model.resolve())} and card.sha256["model"] == sha256(model)
    hotel = fold_dir("hotel")
    assert card.facts["data_sha256"]["test/biwi_hotel.txt"] == sha256(hotel / "test" / "biwi_hotel.txt")
    assert set(card.facts["data_sha256"]) == {f"{p.parent.name}/{p.name}" for p in hotel.glob("*/*.txt")}


@pytest.mark.parametrize("fold", FOLDS)
def test_committed_cards_name_their_data_epochs_and_output(fold: str) -> None:
    card = read_card(model_path(fold))
    assert card.facts["data_sha256"] == data_hashes(fold)  # the data here is what the model was trained on
    assert card.facts["output"]["trained_into"].endswith(f"/{fold}.onnx")  # where the training wrote it
    epochs = card.facts["epochs"]
    assert 10 < epochs["cvae"] < 60 and epochs["cvae_steps"] > 8000  # 90 CVAE minutes: 22-26 epochs, univ 50
    assert 1 <= epochs["sampler_kept"] <= epochs["sampler"] == len(card.facts["curves"]["sampler"]["val_ade"])
