"""ModelCard: the one base of every model family's card (the file beside a model that says how to feed it),
in the shape of lerobot's PreTrainedConfig; each family (egopose, motion, simpoe, keypoints, agentformer)
subclasses it with its own fields, registered by its `kind`.

The base owns what every card shares: reading (JSON, or YAML for a `.yaml`/`.yml` card) and writing the
file, the files it names (`files`: role -> file name, relative to the card's folder), their sha256 (written
by `save`, checked by `from_file`), the licence, where a family's models live (`default_dir`), and one
error type, ModelCardError (each family's error specialises it), whose message names the file. A family
writes `from_dict` and `to_dict` (its on-disk format, unchanged) and may add `check` (its own consistency
rules) and `named_files` (files other than its networks).

    card = EgoCard.from_file(folder)          # a folder's `egopose.json`, or the card file itself
    card.save(folder)                         # hashes the named files, writes the card
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, NoReturn, Self

import yaml

from physpose.errors import ModelCardError
from physpose.resources import sha256_file, share_dir

__all__ = ["ModelCard", "ModelCardError", "card_class", "default_model_dir", "kinds"]

_FAMILIES: dict[str, type[ModelCard]] = {}


def default_model_dir(kind: str) -> Path:
    """The committed models of a family: `models/<kind>` in the share directory."""
    return share_dir() / "models" / kind


def kinds() -> list[str]:
    """The registered families (those whose card module has been imported)."""
    return sorted(_FAMILIES)


def card_class(kind: str) -> type[ModelCard]:
    if kind not in _FAMILIES:
        raise ModelCardError(f"no model card family {kind!r} (known: {', '.join(kinds())})")
    return _FAMILIES[kind]


@dataclass(kw_only=True)
class ModelCard:
    """A model family's card. Subclasses are dataclasses with their settings as fields and set the class
    variables below; `class EgoCard(ModelCard, kind="egopose")` registers the family."""

    kind: ClassVar[str] = ""
    title: ClassVar[str] = "model"  # the family's name in messages: "no EgoPose model card ..."
    card_name: ClassVar[str] = ""  # the card's file name in a model folder; "" : the card sits beside one model
    hint: ClassVar[str] = "see models/README.md"  # how to get a card, when there is none
    missing: ClassVar[str] = "no {title} model card {path} ({hint})"  # the message when there is none
    networks: ClassVar[Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]]] = {}  # name -> (inputs, outputs)
    required: ClassVar[tuple[str, ...]] = ()  # roles that must be in `files` (besides the networks)
    error: ClassVar[type[ModelCardError]] = ModelCardError

    files: dict[str, str] = field(default_factory=dict)  # role -> file name, relative to the card's folder
    sha256: dict[str, str] = field(default_factory=dict)  # role -> hex sha256 of that file
    licence: str = ""
    training: dict[str, Any] = field(default_factory=dict)  # what it was trained on, how, for how long
    metrics: dict[str, Any] = field(default_factory=dict)  # how it scored (val)
    path: Path | None = field(default=None, compare=False, repr=False)  # the card file, once read or saved

    def __init_subclass__(cls, kind: str = "", **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if kind:
            cls.kind = kind
            _FAMILIES[kind] = cls

    # ---- what a family writes ------------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: Path) -> Self:
        """The card from its file's mapping; KeyError, TypeError, ValueError and AttributeError become one
        `not a valid ... card` error naming the file."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """The card as its file holds it."""
        raise NotImplementedError

    def check(self) -> None:
        """The family's own consistency rules, after reading (call `self.fail`)."""

    def named_files(self) -> dict[str, str]:
        """Every file the card vouches for by hash: role -> file name (by default its `files`)."""
        return dict(self.files)

    # ---- the base ------------------------------------------------------------------------------------------

    @classmethod
    def shared_fields(cls, d: Mapping[str, Any]) -> dict[str, Any]:
        """The base's fields as a card file holds them (`files`, `sha256`, `licence`, `training`, `metrics`),
        for a family's `from_dict`; an absent licence keeps the family's default."""
        out: dict[str, Any] = {
            "files": {str(k): str(v) for k, v in d["files"].items()},
            "sha256": {str(k): str(v) for k, v in d["sha256"].items()},
            "training": dict(d.get("training", {})),
            "metrics": dict(d.get("metrics", {})),
        }
        if "licence" in d:
            out["licence"] = str(d["licence"])
        return out

    def shared_entries(self) -> dict[str, Any]:
        """The base's fields as a card file holds them, in this order (what `shared_fields` reads back)."""
        return {
            "files": self.files,
            "sha256": self.sha256,
            "licence": self.licence,
            "training": self.training,
            "metrics": self.metrics,
        }

    def networks_entry(self) -> dict[str, dict[str, list[str]]]:
        """The card's `networks` entry: each network's input and output names."""
        return {k: {"inputs": list(v[0]), "outputs": list(v[1])} for k, v in self.networks.items()}

    @classmethod
    def locate(cls, where: str | os.PathLike[str]) -> Path:
        """The card file for `where`: a model folder (its `card_name`) or the card file itself."""
        p = Path(where)
        return p / cls.card_name if cls.card_name and p.suffix not in (".json", ".yaml", ".yml") else p

    @classmethod
    def default_dir(cls) -> Path:
        return default_model_dir(cls.kind)

    @classmethod
    def from_file(cls, where: str | os.PathLike[str]) -> Self:
        """The card at `where` (see `locate`), refusing a missing or unreadable card, a missing or badly
        typed field, a missing named file or one whose sha256 is not the card's: one `error` naming the file."""
        path = cls.locate(where)
        if not path.is_file():
            raise cls.error(cls.missing.format(title=cls.title, path=path, hint=cls.hint))
        try:
            text = path.read_text()
            data = yaml.safe_load(text) if path.suffix in (".yaml", ".yml") else json.loads(text)
        except (OSError, UnicodeDecodeError, ValueError, yaml.YAMLError) as err:
            raise cls.error(f"model card {path} cannot be read: {err}") from err
        if not isinstance(data, Mapping):
            raise cls.error(f"model card {path}: must be a mapping, not {data!r}")
        try:
            card = cls.from_dict(data, path)
        except ModelCardError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise cls.error(f"model card {path}: not a valid {cls.title} card ({err!r})") from err
        card.path = path
        missing = [n for n in (*cls.networks, *cls.required) if n not in card.files]
        if missing:
            card.fail(f"no file for {', '.join(missing)}")
        card.check()
        card.verify_files()
        return card

    def save(self, where: str | os.PathLike[str]) -> Path:
        """Hashes the named files and writes the card at `where` (a model folder or the card file)."""
        path = self.locate(where)
        self.path = path
        self.sha256 = {role: sha256_file(self.file_path(role)) for role in self.named_files()}
        text = json.dumps(self.to_dict(), indent=1) + "\n"
        path.write_text(text)
        return path

    def file_path(self, role: str) -> Path:
        """Where the file of `role` is: beside the card."""
        if self.path is None:
            raise self.error(f"{self.title} model card: {role} has no folder (the card was neither read nor saved)")
        return self.path.parent / self.named_files()[role]

    def verify_files(self) -> None:
        """Every named file present and matching the card's sha256."""
        for role in self.named_files():
            f = self.file_path(role)
            if not f.is_file():
                raise self.error(f"model file {f} (named by model card {self.path}) not found")
            actual, expected = sha256_file(f), self.sha256.get(role)
            if actual != expected:
                raise self.error(
                    f"model file {f} has sha256 {actual}, but its card {self.path} says {expected}: "
                    "a different or damaged file (update the card only if you trust the new file)"
                )

    def fail(self, message: str) -> NoReturn:
        raise self.error(f"model card {self.path}: {message}")
