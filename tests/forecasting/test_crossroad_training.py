"""`physpose train crossroad`: a short run of cVAE, MCL and DSF on the synthetic crossroad (§8.5.1) writes the
table, the JSON and the picture, and its numbers depend on the seed only."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("torch")

from physpose.training.crossroad import METHODS, REFERENCES, best_fixed_set, main
from physpose.training.crossroad_config import CrossroadArgs


def test_a_short_run_writes_its_table_json_and_picture_reproducibly(tmp_path: Path) -> None:
    def run(name: str) -> dict:
        files = {"json": str(tmp_path / f"{name}.json"), "png": str(tmp_path / f"{name}.png")}
        # measured on val (the search mode): the 1,000 test examples would only make the check slower
        args = CrossroadArgs(
            settings="balanced",
            seeds="3",
            cvae_steps=60,
            sampler_steps=40,
            val_every=20,
            val_n=80,
            eval_split="val",
            **files,
        )
        out = main(args=args)
        assert all(f"| {m} |" in out["table"] for m in METHODS) and "VAL (80 examples" in out["table"]
        return json.loads((tmp_path / f"{name}.json").read_text())

    a, b = run("a"), run("b")
    test = a["results"]["balanced"]["3"]["test"]
    assert set(test) == set(METHODS) | set(REFERENCES)
    for m in METHODS:
        assert {"ade", "fde", "asd", "fsd", "group_size"} <= set(test[m]) and test[m]["asd"] > 0
    assert test == b["results"]["balanced"]["3"]["test"]  # seeded: the same numbers twice
    assert (tmp_path / "a.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="settings"):
        _ = CrossroadArgs(settings="rainy").setting_list


def test_the_best_fixed_set_is_the_k_medians_of_the_futures() -> None:
    import numpy as np

    rng = np.random.default_rng(0)
    # three tight clusters of 2-step futures, 60/30/10 %: three centres go to their medians
    centres = np.array([[[0.0, 1.0], [0.0, 2.0]], [[-1.0, 1.0], [-2.0, 1.0]], [[1.0, 1.0], [2.0, 1.0]]])
    owner = rng.choice(3, size=400, p=[0.6, 0.3, 0.1])
    futures = centres[owner] + rng.normal(0.0, 0.01, size=(400, 2, 2))
    fitted = best_fixed_set(futures, 3, np.random.default_rng(1))
    order = [int(np.argmin(np.linalg.norm(fitted - c, axis=-1).mean(-1))) for c in centres]
    assert sorted(order) == [0, 1, 2]
    for k in range(3):
        assert np.abs(fitted[order[k]] - np.median(futures[owner == k], axis=0)).max() < 0.01

    # more centres than clusters: each added one lowers the best-of-N ADE, never raises it
    def cost(c: np.ndarray) -> float:
        return float(np.linalg.norm(futures[:, None] - c[None], axis=-1).mean(-1).min(1).mean())

    assert cost(best_fixed_set(futures, 6, np.random.default_rng(1))) < cost(fitted)
    with pytest.raises(ValueError, match="futures must be"):
        best_fixed_set(futures[:2], 3, rng)
