"""ONNX networks of a policy package: loaded from a folder, checked against their card's sha256."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnxruntime as ort
from numpy.typing import NDArray

from physpose.errors import PolicyError
from physpose.resources import sha256_file

__all__ = ["OnnxNet", "PolicyError"]


class OnnxNet:
    """One ONNX graph on the CPU: `run(**inputs)` returns its outputs by name, as float32 arrays."""

    def __init__(self, path: str | Path, expected_sha256: str | None = None, threads: int = 1) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise PolicyError(f"model file {self.path} not found")
        if expected_sha256 is not None and sha256_file(self.path) != expected_sha256:
            raise PolicyError(f"{self.path}: sha256 does not match its model card")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = max(1, threads)
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types
            raise PolicyError(f"onnxruntime cannot load {self.path}: {err}") from err
        self.inputs = [i.name for i in self.session.get_inputs()]
        self.outputs = [o.name for o in self.session.get_outputs()]

    def run(self, **inputs: NDArray[np.floating]) -> dict[str, NDArray[np.float32]]:
        feed = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in inputs.items()}
        values = self.session.run(self.outputs, feed)
        return {name: np.asarray(v) for name, v in zip(self.outputs, values, strict=True)}
