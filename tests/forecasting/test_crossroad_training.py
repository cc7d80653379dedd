"""`physpose train crossroad`: a short run of cVAE, MCL and DSF on the synthetic crossroad (§8.5.1) writes the
table, the JSON and the picture, and its numbers depend on the seed only."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("torch")

from physpose.training.crossroad import METHODS, main
from physpose.training.crossroad_config import CrossroadArgs


def test_a_short_run_writes_its_table_json_and_picture_reproducibly(tmp_path: Path) -> None:
    def run(name: str) -> dict:
        files = {"json": str(tmp_path / f"{name}.json"), "png": str(tmp_path / f"{name}.png")}
        # measured on val (the search mode): the 1,000 test examples would only make the check slower
        args = CrossroadArgs(settings="balanced", seeds="3", cvae_steps=60, sampler_steps=40, val_every=20,
                             val_n=80, eval_split="val", **files)  # fmt: skip
        out = main(args=args)
        assert all(f"| {m} |" in out["table"] for m in METHODS) and "VAL (80 examples" in out["table"]
        return json.loads((tmp_path / f"{name}.json").read_text())

    a, b = run("a"), run("b")
    test = a["results"]["balanced"]["3"]["test"]
    assert set(test) == set(METHODS)
    for m in METHODS:
        assert {"ade", "fde", "asd", "fsd", "group_size"} <= set(test[m]) and test[m]["asd"] > 0
    assert test == b["results"]["balanced"]["3"]["test"]  # seeded: the same numbers twice
    assert (tmp_path / "a.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="settings"):
        _ = CrossroadArgs(settings="rainy").setting_list
