"""An ONNX model and its card: an onnxruntime session checked against the card, run on prepared inputs.

The session is built only after the card and the file's hash check out, and its graph is then compared
with the card (input name, rank, fixed sizes, element type; output count and the fixed sizes the
decoder depends on), so a model that does not fit its card fails at load with one KeypointsError
instead of producing nonsense on the first frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import onnxruntime as ort

from physpose.keypoints.card import KeypointsCard, load_card
from physpose.keypoints.errors import KeypointsError

__all__ = ["OnnxModel"]

_ELEMENT_TYPES = {"float32": "tensor(float)", "uint8": "tensor(uint8)"}


def _fixed(dim: Any) -> int | None:
    """A dimension's size, or None for a symbolic or unknown one."""
    return dim if isinstance(dim, int) and dim > 0 else None


class OnnxModel:
    """A model card's ONNX graph in an onnxruntime CPU session (threads: intra-op threads; 0: ORT's default)."""

    def __init__(self, path: str | Path, threads: int = 1) -> None:
        self.card: KeypointsCard = load_card(path)
        options = ort.SessionOptions()
        options.intra_op_num_threads = max(threads, 0)
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.card.model_path), options, providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own Fail/InvalidGraph/... types
            raise KeypointsError(f"onnxruntime cannot load {self.card.model_path}: {err}") from err
        self.input_name, self.batch_fixed = self._check_input()
        self.output_names = self._check_outputs()

    def _fail(self, message: str) -> KeypointsError:
        return KeypointsError(f"model {self.card.model_path} does not match its card {self.card.path}: {message}")

    def _check_input(self) -> tuple[str, bool]:
        spec = self.card.input
        inputs = {i.name: i for i in self.session.get_inputs()}
        name = spec.name or next(iter(inputs))
        if name not in inputs:
            raise self._fail(f"no input {name!r} (inputs: {', '.join(inputs)})")
        arg = inputs[name]
        expected = [None, 3, spec.height, spec.width] if spec.layout == "NCHW" else [None, spec.height, spec.width, 3]
        wanted = f"{spec.layout} [N, {', '.join(str(d) for d in expected[1:])}]"
        shape = list(arg.shape)
        if len(shape) != 4 or any(
            _fixed(actual) is not None and want is not None and actual != want
            for actual, want in zip(shape, expected, strict=False)
        ):
            raise self._fail(f"input {name!r} has shape {shape}; the card says {wanted}")
        if arg.type != _ELEMENT_TYPES[spec.dtype]:
            raise self._fail(f"input {name!r} is {arg.type}; the card says {spec.dtype}")
        batch = _fixed(shape[0])
        if batch is not None and batch != 1:
            raise self._fail(f"input {name!r} has a fixed batch of {batch}; only 1 or a dynamic batch can be fed")
        return name, batch == 1

    def _check_outputs(self) -> list[str]:
        card = self.card
        outputs = {o.name: o for o in self.session.get_outputs()}
        names = list(card.decoder.outputs) or list(outputs)
        lo, hi = card.output_count()
        names = names[:hi] if not card.decoder.outputs else names
        missing = [n for n in names if n not in outputs]
        if missing:
            raise self._fail(f"no output {', '.join(map(repr, missing))} (outputs: {', '.join(outputs)})")
        if not lo <= len(names) <= hi:
            raise self._fail(f"the {card.decoder.type} decoder reads {lo}-{hi} outputs, the model has {len(names)}")
        k = len(card.keypoints)
        shape = [_fixed(d) for d in outputs[names[0]].shape]
        kind = card.decoder.type
        if kind in ("heatmap", "simcc"):
            if len(shape) not in (4 if kind == "heatmap" else 3,) or (shape[1] is not None and shape[1] != k):
                layout = "(N, K, height, width)" if kind == "heatmap" else "(N, K, bins)"
                raise self._fail(
                    f"output {names[0]!r} has shape {list(outputs[names[0]].shape)}; "
                    f"the card's {k} keypoints need {layout}"
                )
        elif kind == "yolo_pose":
            widths = (5 + 3 * k, 6 + 3 * k)
            if len(shape) != 3 or (
                shape[1] is not None and shape[2] is not None and shape[1] not in widths and shape[2] not in widths
            ):
                raise self._fail(
                    f"output {names[0]!r} has shape {list(outputs[names[0]].shape)}; "
                    f"{k} keypoints need rows of {widths[0]} (or {widths[1]} end-to-end)"
                )
        elif kind in ("blazepose", "blazepose_detector"):
            wanted = [1, 2254, 12] if kind == "blazepose_detector" else [1, 195]  # anchors x 12; 39 landmarks x 5
            if len(shape) != len(wanted) or any(s is not None and s != w for s, w in zip(shape, wanted, strict=True)):
                raise self._fail(
                    f"output {names[0]!r} has shape {list(outputs[names[0]].shape)}; the {kind} decoder needs {wanted}"
                )
        return names

    def run(self, tensor: npt.NDArray[Any]) -> list[npt.NDArray[Any]]:
        """The decoder's outputs for an (N, ...) input; a fixed-batch model runs once per item."""
        try:
            if not self.batch_fixed or tensor.shape[0] == 1:
                return [np.asarray(o) for o in self.session.run(self.output_names, {self.input_name: tensor})]
            parts = [
                self.session.run(self.output_names, {self.input_name: tensor[i : i + 1]}) for i in range(len(tensor))
            ]
        except Exception as err:  # onnxruntime's errors for bad shapes or failed kernels
            raise KeypointsError(
                f"{self.card.model_path} failed on an input of shape {list(tensor.shape)}: {err}"
            ) from err
        return [np.concatenate([np.asarray(p[j]) for p in parts]) for j in range(len(self.output_names))]

    @property
    def keypoint_names(self) -> Sequence[str]:
        return self.card.keypoints
