"""DSF's DPP pieces (thesis §8.3.2, §8.4.2, Alg. 5): kernel, expected cardinality, greedy MAP."""

from __future__ import annotations

import math

import numpy as np
import pytest

from physpose.forecasting.dpp import (
    diversity_loss,
    dpp_kernel,
    expected_cardinality,
    greedy_map,
    latent_radius,
    quality,
    similarity_matrix,
)


def test_expected_cardinality_of_scaled_identity() -> None:
    # eigenvalues all a: N a / (a + 1)
    assert expected_cardinality(np.eye(4)) == pytest.approx(2.0)
    assert expected_cardinality(3.0 * np.eye(5)) == pytest.approx(5 * 3 / 4)
    assert diversity_loss(np.eye(4)) == pytest.approx(-2.0)


def test_expected_cardinality_of_duplicates() -> None:
    # Four identical items: L = ones, eigenvalues (4, 0, 0, 0) -> 4 / 5. Singular, still well defined.
    assert expected_cardinality(np.ones((4, 4))) == pytest.approx(0.8)
    # Two pairs of duplicates, the pairs orthogonal: eigenvalues (2, 2, 0, 0) -> 2 * 2/3.
    pairs = np.kron(np.eye(2), np.ones((2, 2)))
    assert expected_cardinality(pairs) == pytest.approx(4.0 / 3.0)


def test_expected_cardinality_equals_the_eigenvalue_sum() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(6, 3))
    kernel = x @ x.T
    lam = np.linalg.eigvalsh(kernel)
    assert expected_cardinality(kernel) == pytest.approx(float(np.sum(lam / (lam + 1))))


def test_more_diverse_samples_have_larger_expected_cardinality() -> None:
    close = np.array([0.0, 0.1, 0.2]).reshape(3, 1, 1)
    spread = np.array([0.0, 2.0, 4.0]).reshape(3, 1, 1)
    r = np.ones(3)
    assert expected_cardinality(dpp_kernel(similarity_matrix(spread), r)) > expected_cardinality(
        dpp_kernel(similarity_matrix(close), r)
    )


def test_similarity_matrix_is_the_gaussian_of_squared_distance() -> None:
    samples = np.array([[[0.0, 0.0]], [[2.0, 0.0]], [[0.0, 1.0]]])  # (N=3, T=1, D=2)
    s = similarity_matrix(samples, k=0.5)
    np.testing.assert_allclose(np.diag(s), 1.0)
    assert s[0, 1] == pytest.approx(math.exp(-0.5 * 4))
    assert s[0, 2] == pytest.approx(math.exp(-0.5 * 1))
    assert s[1, 2] == pytest.approx(math.exp(-0.5 * 5))
    np.testing.assert_allclose(s, s.T)


def test_latent_radius_is_the_chi_squared_percentage_point() -> None:
    # chi-squared with 2 dof has cdf 1 - exp(-x/2): the 90 % point is -2 ln 0.1.
    assert latent_radius(2, 0.9) == pytest.approx(math.sqrt(-2 * math.log(0.1)))
    # a larger share of the Gaussian needs a larger ball
    assert latent_radius(8, 0.99) > latent_radius(8, 0.9)


def test_quality_inside_and_outside_the_ball() -> None:
    z = np.array([[0.5, 0.0], [1.0, 0.0], [2.0, 0.0]])
    r = quality(z, radius=1.0, omega=2.0)
    np.testing.assert_allclose(r, [2.0, 2.0, 2.0 * math.exp(-4.0 + 1.0)])


def test_kernel_is_diag_r_s_diag_r() -> None:
    s = np.array([[1.0, 0.5], [0.5, 1.0]])
    r = np.array([2.0, 3.0])
    np.testing.assert_allclose(dpp_kernel(s, r), [[4.0, 3.0], [3.0, 9.0]])


def test_bad_kernel_inputs_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"\(3,\)"):
        dpp_kernel(np.eye(2), np.ones(3))
    with pytest.raises(ValueError, match="not symmetric"):
        expected_cardinality(np.array([[1.0, 2.0], [0.0, 1.0]]))
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        expected_cardinality(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="max_items"):
        greedy_map(np.eye(3), 4)


def _dup_kernel(omega: float = 2.0) -> np.ndarray:
    points = np.array([0.0, 0.0, 5.0, 5.0, 10.0]).reshape(5, 1)  # items 1 and 3 duplicate 0 and 2
    return dpp_kernel(similarity_matrix(points), np.full(5, omega))


def test_greedy_map_never_picks_a_duplicate_while_a_distinct_item_is_left() -> None:
    assert sorted(greedy_map(_dup_kernel(), 3)) == [0, 2, 4]
    assert sorted(greedy_map(_dup_kernel(), 3, stop_on_negative_gain=False)) == [0, 2, 4]
    # Alg. 5 stops by itself once only duplicates remain (their gain is -inf).
    assert sorted(greedy_map(_dup_kernel())) == [0, 2, 4]


def test_greedy_map_forced_to_n_items_takes_duplicates_last() -> None:
    picked = greedy_map(_dup_kernel(), 5, stop_on_negative_gain=False)
    assert sorted(picked[:3]) == [0, 2, 4]
    assert picked[3:] == [1, 3]


def test_greedy_map_stops_on_negative_gain() -> None:
    # Gains of the first pick: log 4 > 0 and log 0.5 < 0: only item 0 is added.
    assert greedy_map(np.diag([4.0, 0.5])) == [0]
    # Training quality omega = 1 with S_ii = 1: the first gain is log 1 = 0 (kept); every further gain is
    # log(1 - similarity terms) < 0, so Alg. 5 keeps one item; a larger test-time omega keeps more.
    points = np.array([0.0, 1.0, 2.0]).reshape(3, 1)
    s = similarity_matrix(points)
    assert greedy_map(dpp_kernel(s, np.ones(3))) == [0]
    assert sorted(greedy_map(dpp_kernel(s, np.full(3, 3.0)))) == [0, 1, 2]


def test_greedy_map_matches_brute_force_log_det_argmax() -> None:
    rng = np.random.default_rng(5)
    x = rng.normal(size=(7, 2))
    kernel = dpp_kernel(similarity_matrix(x, k=0.3), np.full(7, 3.0))
    picked = greedy_map(kernel, 6, stop_on_negative_gain=False)
    chosen: list[int] = []
    for _ in range(6):
        scores = {
            i: np.linalg.slogdet(kernel[np.ix_([*chosen, i], [*chosen, i])])[1] for i in range(7) if i not in chosen
        }
        chosen.append(max(scores, key=lambda i: scores[i]))
    assert picked == chosen


def test_greedy_map_is_deterministic() -> None:
    rng = np.random.default_rng(6)
    x = rng.normal(size=(20, 3, 2))
    kernel = dpp_kernel(similarity_matrix(x), np.full(20, 2.0))
    first = greedy_map(kernel, 10, stop_on_negative_gain=False)
    assert first == greedy_map(kernel.copy(), 10, stop_on_negative_gain=False)
    assert len(set(first)) == 10
    # Ties (identical items) go to the lowest index.
    assert greedy_map(np.full((3, 3), 4.0), 1) == [0]
