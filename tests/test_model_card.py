"""The model-card base (physpose.cards): a read/write round trip, and a wrong hash, a missing file, a bad
field or a missing card each one ModelCardError naming the file; every family's committed cards read and
write back unchanged through it; a new model folder ships without editing a list."""

from __future__ import annotations

import importlib.util
import json
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import pytest

from physpose.cards import ModelCard, card_class, default_model_dir, kinds
from physpose.egopose.card import EgoCard
from physpose.errors import ModelCardError, PhysposeError
from physpose.forecasting.card import MotionCard
from physpose.keypoints.card import KeypointsCard
from physpose.resources import share_dir
from physpose.simpoe.card import SimpoeCard
from physpose.trajectories.card import TrajectoryCard

ROOT = Path(__file__).resolve().parent.parent


@dataclass
class ToyCard(ModelCard, kind="toy"):
    title: ClassVar[str] = "toy"
    card_name: ClassVar[str] = "toy.json"
    hint: ClassVar[str] = "make one"
    required: ClassVar[tuple[str, ...]] = ("net",)

    size: int = 1

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: Path) -> ToyCard:
        return cls(size=int(d["size"]), files=dict(d["files"]), sha256=dict(d["sha256"]), licence=str(d["licence"]))

    def to_dict(self) -> dict[str, Any]:
        return {"size": self.size, "files": self.files, "sha256": self.sha256, "licence": self.licence}

    def check(self) -> None:
        if self.size < 1:
            self.fail(f"size must be at least 1, not {self.size}")


@pytest.fixture
def toy(tmp_path: Path) -> Path:
    (tmp_path / "net.onnx").write_bytes(b"a network")
    ToyCard(size=3, files={"net": "net.onnx"}, licence="MIT").save(tmp_path)
    return tmp_path


def edit(folder: Path, **changes: Any) -> None:
    path = folder / "toy.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))


def test_a_card_reads_back_what_it_wrote_with_its_files_hashes(toy: Path) -> None:
    card = ToyCard.from_file(toy)
    assert card == ToyCard(size=3, files={"net": "net.onnx"}, licence="MIT", sha256=card.sha256)
    assert card.path == toy / "toy.json" and ToyCard.from_file(toy / "toy.json") == card
    assert len(card.sha256["net"]) == 64 and card.file_path("net") == toy / "net.onnx"
    assert isinstance(card, ModelCard) and card_class("toy") is ToyCard


def test_a_changed_file_is_refused_naming_it_and_its_card(toy: Path) -> None:
    (toy / "net.onnx").write_bytes(b"another network")
    with pytest.raises(ModelCardError, match=r"model file .*net.onnx has sha256 [0-9a-f]{64}, but its card .*toy.json"):
        ToyCard.from_file(toy)


def test_a_missing_file_or_card_is_refused_naming_it(toy: Path) -> None:
    (toy / "net.onnx").unlink()
    with pytest.raises(ModelCardError, match=r"model file .*net.onnx \(named by model card .*toy.json\) not found"):
        ToyCard.from_file(toy)
    with pytest.raises(ModelCardError, match=r"no toy model card .*nothing.toy.json \(make one\)"):
        ToyCard.from_file(toy / "nothing")
    edit(toy, files={})
    with pytest.raises(ModelCardError, match=r"model card .*toy.json: no file for net"):
        ToyCard.from_file(toy)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (json.dumps({"size": "big", "files": {}, "sha256": {}, "licence": ""}), "not a valid toy card"),
        (json.dumps({"files": {}, "sha256": {}, "licence": ""}), "not a valid toy card (KeyError('size'))"),
        (json.dumps({"size": 0, "files": {"net": "net.onnx"}, "sha256": {}, "licence": ""}), "size must be at least 1"),
        ("{", "cannot be read"),
        ("[1, 2]", "must be a mapping"),
    ],
)
def test_a_bad_field_is_one_error_naming_the_card(toy: Path, text: str, message: str) -> None:
    (toy / "toy.json").write_text(text)
    with pytest.raises(ModelCardError) as info:
        ToyCard.from_file(toy)
    assert message in str(info.value) and str(toy / "toy.json") in str(info.value)
    assert isinstance(info.value, PhysposeError)


# each family: (card class, where its committed card is, the folder to copy)
FAMILIES = [
    (EgoCard, "models/egopose", "models/egopose"),
    (MotionCard, "models/motion", "models/motion"),
    (MotionCard, "models/motion_k50", "models/motion_k50"),
    (SimpoeCard, "models/simpoe", "models/simpoe"),
    (TrajectoryCard, "models/agentformer/eth.onnx", "models/agentformer"),
    (KeypointsCard, "models/nanodet/nanodet.yaml", "models/nanodet"),
]


@pytest.mark.parametrize(("family", "where", "folder"), FAMILIES, ids=[w for _, w, _ in FAMILIES])
def test_every_family_reads_and_writes_its_committed_cards_through_the_base(
    family: type[ModelCard], where: str, folder: str, tmp_path: Path
) -> None:
    card = family.from_file(ROOT / where)
    assert card.licence and card.named_files() and issubclass(family.error, ModelCardError)
    copy = Path(shutil.copytree(ROOT / folder, tmp_path / "m", ignore=shutil.ignore_patterns("*.png", "*.md")))
    at = copy / Path(where).relative_to(folder)
    written = card.save(at)
    again = family.from_file(at)
    assert again.to_dict() == card.to_dict() and again.sha256 == card.sha256
    if written.suffix == ".json":  # the file is unchanged, byte for byte
        assert written.read_text() == (ROOT / folder / written.name).read_text()
    role = next(iter(card.named_files()))
    damaged = again.file_path(role)
    damaged.write_bytes(damaged.read_bytes() + b"\0")
    with pytest.raises(family.error, match=rf"model file .*{damaged.name} has sha256"):
        family.from_file(at)


def test_the_families_are_registered_by_kind_with_one_models_folder() -> None:
    assert {"egopose", "motion", "simpoe", "agentformer", "keypoints"} <= set(kinds())
    assert card_class("motion") is MotionCard
    with pytest.raises(ModelCardError, match="no model card family 'nothing'"):
        card_class("nothing")
    assert default_model_dir("motion") == share_dir() / "models" / "motion" == MotionCard.default_dir()
    for family in (EgoCard, MotionCard, SimpoeCard):
        assert (family.default_dir() / family.card_name).is_file()


def test_a_new_model_folder_ships_without_editing_a_list(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("physpose_setup_cards", ROOT / "setup.py")
    assert spec is not None and spec.loader is not None
    setup = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(setup)  # setup() itself runs only as __main__
    (tmp_path / "package.xml").write_text("<package/>")
    new = tmp_path / "models" / "brand_new"
    new.mkdir(parents=True)
    (new / "brand_new.json").write_text("{}")
    (new / "net.onnx").write_bytes(b"x")
    (new / "net.pt").write_bytes(b"a checkpoint stays local")
    shipped = dict(setup.data_files(tmp_path))["share/physpose/models/brand_new"]
    assert shipped == ["models/brand_new/brand_new.json", "models/brand_new/net.onnx"]
