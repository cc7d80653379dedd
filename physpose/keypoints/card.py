"""Model cards: the YAML beside each `.onnx` that says how to feed the model and read its outputs.

A card is checked before a session is built: every key known (a typo is an error, not a default),
the model file present and matching the card's sha256. `check_session` then compares the graph's
input and outputs with the card. Whatever is wrong, the user gets one KeypointsCardError (a KeypointsError)
naming the file, the field and what was expected. The format is documented in models/README.md.
KeypointsCard is a physpose.cards.ModelCard: reading, the model file's hash and the error come from there.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar, NoReturn

from physpose.cards import ModelCard
from physpose.errors import ModelCardError
from physpose.keypoints.errors import KeypointsError
from physpose.keypoints.skeleton import KEYPOINT_SETS

__all__ = [
    "CARD_VERSION",
    "DECODERS",
    "DETECTOR_DECODERS",
    "POSE_DECODERS",
    "DecoderSpec",
    "InputSpec",
    "KeypointsCard",
    "KeypointsCardError",
    "card_path_for",
    "load_card",
]

CARD_VERSION = 1
POSE_DECODERS = ("heatmap", "simcc", "yolo_pose", "blazepose")
DETECTOR_DECODERS = ("yolo", "boxes", "nanodet", "centernet", "blazepose_detector")
DECODERS = POSE_DECODERS + DETECTOR_DECODERS
# decoder -> how many model outputs it reads (min, max)
_OUTPUT_COUNTS = {
    "heatmap": (1, 1),
    "simcc": (2, 2),
    "yolo_pose": (1, 1),
    "yolo": (1, 1),
    "boxes": (1, 2),
    "blazepose": (3, 4),
    "blazepose_detector": (2, 2),
    "nanodet": (2, 12),
    "centernet": (3, 3),
}

_TOP_KEYS = ("card", "name", "model", "sha256", "origin", "licence", "input", "decoder", "keypoints", "crop_padding")
_REQUIRED = ("card", "sha256", "origin", "licence", "input", "decoder")
_INPUT_KEYS = ("name", "width", "height", "layout", "channels", "dtype", "mean", "std", "pad_value")
_DECODER_KEYS = ("type", "outputs", "split_ratio", "person_class", "detector", "landmarks")
BLAZEPOSE_LANDMARKS = 33


@dataclass(frozen=True)
class InputSpec:
    """The model's image input: size, tensor layout, channel order and normalization."""

    width: int
    height: int
    name: str | None = None  # None: the graph's first input
    layout: str = "NCHW"  # NCHW | NHWC
    channels: str = "RGB"  # RGB | BGR
    dtype: str = "float32"  # float32 | uint8 (uint8 feeds raw pixels; mean and std are not applied)
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)  # per channel, in 0..255 pixel units
    std: tuple[float, float, float] = (255.0, 255.0, 255.0)
    pad_value: int = 114  # grey of letterbox and crop borders (0..255)


@dataclass(frozen=True)
class DecoderSpec:
    """Which family of outputs the model has, and the options of its decoder."""

    type: str
    outputs: tuple[str, ...] = ()  # () : the graph's outputs in order
    split_ratio: float = 2.0  # simcc: bins per input pixel
    person_class: int = 0  # yolo, boxes: class index of people
    detector: Path | None = None  # blazepose: the person detector's card (resolved against the card's folder)
    landmarks: tuple[int, ...] = ()  # blazepose: the landmark index of each of the card's keypoints


class KeypointsCardError(ModelCardError, KeypointsError):
    """A keypoints model card, or the model file it names, that cannot be used."""


@dataclass
class KeypointsCard(ModelCard, kind="keypoints"):
    """A pose model's or person detector's card: the YAML beside its `.onnx` (files: {"model": name})."""

    title: ClassVar[str] = "keypoints"
    missing: ClassVar[str] = "model card {path} not found: every model needs a card beside it (see models/README.md)"
    required: ClassVar[tuple[str, ...]] = ("model",)
    error: ClassVar[type[ModelCardError]] = KeypointsCardError

    origin: str
    input: InputSpec
    decoder: DecoderSpec
    name: str = ""
    keypoints: tuple[str, ...] = field(default=())  # pose models: names in output order
    crop_padding: float = 1.25  # top-down: how much a person box is enlarged before cropping

    @property
    def model_path(self) -> Path:
        """The .onnx it describes."""
        return self.file_path("model").resolve()

    @property
    def is_detector(self) -> bool:
        return self.decoder.type in DETECTOR_DECODERS

    @property
    def top_down(self) -> bool:
        """Heatmap and SimCC models see one person per crop; yolo_pose finds people in the whole image."""
        return self.decoder.type in ("heatmap", "simcc")

    @property
    def tracks_itself(self) -> bool:
        """BlazePose follows people by its own regions of interest and runs its own detector."""
        return self.decoder.type == "blazepose"

    def output_count(self) -> tuple[int, int]:
        return _OUTPUT_COUNTS[self.decoder.type]

    @classmethod
    def locate(cls, where: str | os.PathLike[str]) -> Path:
        return card_path_for(Path(where))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: Path) -> KeypointsCard:
        return _parse(path, data)

    def to_dict(self) -> dict[str, Any]:
        """The card as its YAML holds it (written as JSON, which YAML reads)."""
        folder = self.path.parent if self.path is not None else Path()
        decoder: dict[str, Any] = {"type": self.decoder.type}
        if self.decoder.outputs:
            decoder["outputs"] = list(self.decoder.outputs)
        if self.decoder.type == "simcc":
            decoder["split_ratio"] = self.decoder.split_ratio
        if self.decoder.type in ("yolo", "boxes"):
            decoder["person_class"] = self.decoder.person_class
        if self.decoder.detector is not None:
            decoder["detector"] = os.path.relpath(self.decoder.detector, folder.resolve())
            decoder["landmarks"] = list(self.decoder.landmarks)
        spec = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.input).items() if v is not None}
        out: dict[str, Any] = {
            "card": CARD_VERSION,
            "name": self.name,
            "model": self.files["model"],
            "sha256": self.sha256.get("model", ""),
            "origin": self.origin,
            "licence": self.licence,
            "input": spec,
            "decoder": decoder,
        }
        if self.keypoints:
            out["keypoints"] = list(self.keypoints)
        if self.top_down:
            out["crop_padding"] = self.crop_padding
        return out


def card_path_for(path: str | Path) -> Path:
    """The card of a model: the path itself if it is a .yaml/.yml, else the .yaml beside the .onnx."""
    p = Path(path)
    if p.suffix in (".yaml", ".yml"):
        return p
    for suffix in (".yaml", ".yml"):
        if p.with_suffix(suffix).is_file():
            return p.with_suffix(suffix)
    return p.with_suffix(".yaml")


class _Reader:
    """Typed reads of one mapping of the card, with errors that name the card and the field."""

    def __init__(self, card: Path, where: str, data: Any, keys: Sequence[str]) -> None:
        self.card, self.where = card, where
        if not isinstance(data, Mapping):
            self.fail(where, f"must be a mapping, not {data!r}")
        self.data: Mapping[str, Any] = data
        for key in data:
            if key not in keys:
                hint = difflib.get_close_matches(str(key), keys, n=1)
                self.fail(self.at(str(key)), "unknown key" + (f"; did you mean {hint[0]!r}?" if hint else ""))

    def at(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, where: str, message: str) -> NoReturn:
        raise KeypointsCardError(f"model card {self.card}: {where}: {message}")

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = None, required: bool = False) -> Any:
        if key not in self.data:
            if required:
                self.fail(self.at(key), "is required")
            return default
        value = self.data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
            names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
            self.fail(self.at(key), f"must be {names}, not {value!r}")
        return value

    def choice(self, key: str, choices: Sequence[str], default: str | None = None) -> str:
        value = self.get(key, str, default, required=default is None)
        if value not in choices:
            self.fail(self.at(key), f"must be one of {', '.join(choices)}, not {value!r}")
        return str(value)

    def triple(self, key: str, default: tuple[float, float, float]) -> tuple[float, float, float]:
        value = self.get(key, list, list(default))
        if len(value) != 3 or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            self.fail(self.at(key), f"must be three numbers, not {value!r}")
        return (float(value[0]), float(value[1]), float(value[2]))


def load_card(path: str | Path) -> KeypointsCard:
    """Reads and checks the card of a model (`path`: the .onnx or its card) and the model file it names."""
    return KeypointsCard.from_file(path)


def _parse(card_path: Path, data: Mapping[str, Any]) -> KeypointsCard:
    top = _Reader(card_path, "", data, _TOP_KEYS)
    for key in _REQUIRED:
        top.get(key, object, required=True)
    version = top.get("card", int, required=True)
    if version != CARD_VERSION:
        top.fail("card", f"format version {version} is not supported (this physpose reads version {CARD_VERSION})")

    raw_input = _Reader(card_path, "input", data["input"], _INPUT_KEYS)
    dtype = raw_input.choice("dtype", ("float32", "uint8"), "float32")
    spec = InputSpec(
        width=raw_input.get("width", int, required=True),
        height=raw_input.get("height", int, required=True),
        name=raw_input.get("name", str),
        layout=raw_input.choice("layout", ("NCHW", "NHWC"), "NCHW"),
        channels=raw_input.choice("channels", ("RGB", "BGR"), "RGB"),
        dtype=dtype,
        mean=raw_input.triple("mean", (0.0, 0.0, 0.0)),
        std=raw_input.triple("std", (255.0, 255.0, 255.0)),
        pad_value=raw_input.get("pad_value", int, 114),
    )
    if spec.width < 1 or spec.height < 1:
        raw_input.fail("input", f"width and height must be positive, not {spec.width}x{spec.height}")
    if any(s <= 0 for s in spec.std):
        raw_input.fail("input.std", f"must be positive, not {list(spec.std)}")
    if not 0 <= spec.pad_value <= 255:
        raw_input.fail("input.pad_value", f"must be in 0..255, not {spec.pad_value}")

    raw_decoder = _Reader(card_path, "decoder", data["decoder"], _DECODER_KEYS)
    outputs = raw_decoder.get("outputs", list, [])
    if not all(isinstance(o, str) for o in outputs):
        raw_decoder.fail("decoder.outputs", f"must be a list of output names, not {outputs!r}")
    decoder = DecoderSpec(
        type=raw_decoder.choice("type", DECODERS),
        outputs=tuple(outputs),
        split_ratio=raw_decoder.get("split_ratio", float, 2.0),
        person_class=raw_decoder.get("person_class", int, 0),
    )
    if decoder.split_ratio <= 0:
        raw_decoder.fail("decoder.split_ratio", f"must be positive, not {decoder.split_ratio}")
    detector = raw_decoder.get("detector", str)
    landmarks = raw_decoder.get("landmarks", list)
    if decoder.type == "blazepose":
        if detector is None:
            raw_decoder.fail("decoder.detector", "is required for blazepose: the person detector's card")
        if landmarks is None:
            raw_decoder.fail("decoder.landmarks", "is required for blazepose: the landmark index of each keypoint")
    elif detector is not None or landmarks is not None:
        raw_decoder.fail("decoder", f"detector and landmarks are blazepose keys, not {decoder.type}")
    if landmarks is not None and not all(
        isinstance(i, int) and not isinstance(i, bool) and 0 <= i < BLAZEPOSE_LANDMARKS for i in landmarks
    ):
        raw_decoder.fail("decoder.landmarks", f"must be indices 0..{BLAZEPOSE_LANDMARKS - 1}, not {landmarks!r}")
    if detector is not None:
        decoder = replace(decoder, detector=(card_path.parent / detector).resolve(), landmarks=tuple(landmarks or ()))

    keypoints: tuple[str, ...] = ()
    if decoder.type in POSE_DECODERS:
        names = top.get("keypoints", (str, list), required=True)
        if isinstance(names, str):
            if names not in KEYPOINT_SETS:
                top.fail("keypoints", f"unknown keypoint set {names!r} (sets: {', '.join(KEYPOINT_SETS)})")
            keypoints = KEYPOINT_SETS[names]
        elif not names or not all(isinstance(n, str) for n in names) or len(set(names)) != len(names):
            top.fail("keypoints", "must be a keypoint set's name or a list of distinct names")
        else:
            keypoints = tuple(names)
    elif "keypoints" in data:
        top.fail("keypoints", f"a {decoder.type} detector has no keypoints")
    if decoder.type == "blazepose" and len(decoder.landmarks) != len(keypoints):
        top.fail("decoder.landmarks", f"has {len(decoder.landmarks)} indices for {len(keypoints)} keypoints")

    sha = top.get("sha256", str, required=True).lower()
    if len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha):
        top.fail("sha256", f"must be 64 hex digits, not {sha!r}")
    crop_padding = top.get("crop_padding", float, 1.25)
    if crop_padding < 1.0:
        top.fail("crop_padding", f"must be at least 1, not {crop_padding}")
    return KeypointsCard(
        files={"model": top.get("model", str, card_path.with_suffix(".onnx").name)},
        sha256={"model": sha},
        origin=top.get("origin", str, required=True),
        licence=top.get("licence", str, required=True),
        input=spec,
        decoder=decoder,
        name=top.get("name", str, card_path.stem),
        keypoints=keypoints,
        crop_padding=crop_padding,
    )
