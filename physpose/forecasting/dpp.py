"""The non-neural parts of the diversity sampling function (DSF, thesis chapter 8): the DPP kernel built
from sample similarity and quality, its expected cardinality (the DSF diversity loss) and greedy MAP
inference (Alg. 5).

* DPP kernel, Eq. (8.4): ``L = Diag(r) . S . Diag(r)``.
* Similarity, Eq. (8.8): ``S_ij = exp(-k * d^2(x_i, x_j))`` with d the Euclidean distance between the
  (flattened) trajectories and k a scaling factor; so ``0 <= S_ij <= 1`` and ``S_ii = 1``.
* Quality, Eq. (8.9): ``r_i = omega`` if ``||z_i|| <= R``, else ``omega * exp(-z_i^T z_i + R^2)``, computed
  on the latent code z_i of each sample. "The radius R is determined by where rho percent of the Gaussian
  samples lie within, and we set rho = 90 ... we use the percentage point function of the chi-squared
  distribution": ``R^2 = chi2.ppf(rho, n_z)``, since ``||z||^2`` of a standard normal z in R^n_z is
  chi-squared with n_z degrees of freedom.
* Expected cardinality, Eq. (8.10): ``E[|Y|] = sum_n lambda_n / (lambda_n + 1) = tr(I - (L + I)^-1)``;
  the diversity loss, Eq. (8.11), is its negative.
* Greedy MAP, Eq. (8.12) / Alg. 5: starting from the empty set, repeatedly add the item maximising
  ``log det(L_{Y_f + {x}})``, stopping when the marginal gain ``log det(L_{Y_f + {x*}}) - log det(L_{Y_f})``
  is negative or every item is taken.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.stats import chi2

from physpose.forecasting.metrics import ForecastError

__all__ = [
    "diversity_loss",
    "dpp_kernel",
    "expected_cardinality",
    "greedy_map",
    "latent_radius",
    "quality",
    "select",
    "similarity_matrix",
]

Array = npt.NDArray[np.float64]


def similarity_matrix(samples: npt.ArrayLike, k: float = 1.0) -> Array:
    """``S`` of Eq. (8.8) for N samples of any shape (N, ...): ``S_ij = exp(-k ||x_i - x_j||^2)``."""
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim < 2 or x.shape[0] < 1 or x[0].size == 0:
        raise ForecastError(f"samples must have shape (N, ...) with N >= 1 and non-empty items, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ForecastError(f"samples of shape {x.shape} contains NaN or infinite values")
    if not (np.isfinite(k) and k > 0):
        raise ForecastError(f"k must be a finite number > 0, got {k!r}")
    flat = x.reshape(x.shape[0], -1)
    d2 = np.sum((flat[:, None, :] - flat[None, :, :]) ** 2, axis=-1)
    s: Array = np.exp(-k * d2)
    return s


def latent_radius(n_z: int, rho: float = 0.9) -> float:
    """R of Eq. (8.9): the radius of the ball holding a fraction ``rho`` of standard normal draws in R^n_z,
    ``sqrt(chi2.ppf(rho, n_z))`` (the thesis sets rho = 90 %)."""
    if n_z < 1:
        raise ForecastError(f"n_z must be >= 1, got {n_z!r}")
    if not 0.0 < rho < 1.0:
        raise ForecastError(f"rho must lie in (0, 1), got {rho!r}")
    return float(np.sqrt(chi2.ppf(rho, n_z)))


def quality(latents: npt.ArrayLike, radius: float, omega: float = 1.0) -> Array:
    """``r`` of Eq. (8.9) for latent codes (N, n_z): ``omega`` inside the ball of ``radius``, else
    ``omega * exp(-z^T z + R^2)``."""
    z = np.asarray(latents, dtype=np.float64)
    if z.ndim != 2 or z.shape[0] < 1 or z.shape[1] < 1:
        raise ForecastError(f"latents must have shape (N, n_z) with N, n_z >= 1, got {z.shape}")
    if not (np.isfinite(radius) and radius >= 0):
        raise ForecastError(f"radius must be a finite number >= 0, got {radius!r}")
    if not (np.isfinite(omega) and omega > 0):
        raise ForecastError(f"omega must be a finite number > 0, got {omega!r}")
    sq = np.einsum("ij,ij->i", z, z)
    r: Array = np.where(sq <= radius * radius, omega, omega * np.exp(-sq + radius * radius))
    return r


def dpp_kernel(similarity: npt.ArrayLike, quality_vector: npt.ArrayLike) -> Array:
    """``L = Diag(r) . S . Diag(r)`` (Eq. 8.4) from S (N, N) and r (N,)."""
    s = np.asarray(similarity, dtype=np.float64)
    r = np.asarray(quality_vector, dtype=np.float64)
    if s.ndim != 2 or s.shape[0] != s.shape[1] or s.shape[0] < 1:
        raise ForecastError(f"similarity must be a square (N, N) matrix, got {s.shape}")
    if r.shape != (s.shape[0],):
        raise ForecastError(
            f"quality must have shape (N,) = ({s.shape[0]},) to match similarity {s.shape}, got {r.shape}"
        )
    if not np.allclose(s, s.T):
        raise ForecastError(f"similarity of shape {s.shape} is not symmetric")
    kernel: Array = r[:, None] * s * r[None, :]
    return kernel


def _kernel(kernel: npt.ArrayLike) -> Array:
    m = np.asarray(kernel, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] < 1:
        raise ForecastError(f"kernel must be a square (N, N) matrix, got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ForecastError(f"kernel of shape {m.shape} contains NaN or infinite values")
    if not np.allclose(m, m.T):
        raise ForecastError(f"kernel of shape {m.shape} is not symmetric")
    return m


def expected_cardinality(kernel: npt.ArrayLike) -> float:
    """``E[|Y|] = tr(I - (L + I)^-1)`` (Eq. 8.10) of a DPP with PSD kernel L (N, N).

    Equal to ``sum_n lambda_n / (lambda_n + 1)`` over the eigenvalues of L; well defined when L is singular
    (duplicate items), unlike the DPP log-likelihood.
    """
    m = _kernel(kernel)
    n = m.shape[0]
    eye = np.eye(n)
    return float(np.trace(eye - np.linalg.solve(m + eye, eye)))


def diversity_loss(kernel: npt.ArrayLike) -> float:
    """The DSF diversity loss of Eq. (8.11): ``-tr(I - (L + I)^-1)``."""
    return -expected_cardinality(kernel)


def greedy_map(
    kernel: npt.ArrayLike,
    max_items: int | None = None,
    *,
    stop_on_negative_gain: bool = True,
    tolerance: float = 1e-10,
) -> list[int]:
    """Greedy DPP MAP inference (Eq. 8.12, Alg. 5): indices of the selected items, in selection order.

    Each step adds ``argmax_x log det(L_{Y_f + {x}})`` over the items not yet taken (ties go to the lowest
    index, so the result is deterministic). The gain of adding x is ``log d_x^2`` where ``d_x^2`` is the
    Schur complement ``L_xx - L_{x,Y} L_Y^-1 L_{Y,x}`` (kept up to date with an incremental Cholesky
    factor), so the argmax of the log-determinant is the argmax of ``d_x^2``. An item whose ``d_x^2`` is at or
    below ``tolerance`` (a duplicate of, or a combination of, the items taken) has gain -inf.

    Stops, as Alg. 5 does, when the best gain is negative (``stop_on_negative_gain``), after ``max_items``
    items, or when every item is taken. With ``stop_on_negative_gain=False`` exactly ``max_items`` items are
    returned; items with gain -inf are then taken only once no other item is left. Note that with the
    training quality ``omega = 1`` every ``L_xx <= 1``, so after the first item every gain is
    ``log(d_x^2) < 0`` for an item with any similarity to the selected ones and Alg. 5's rule stops (items
    whose similarity underflows to ~0 keep gain 0 and are kept); the thesis raises omega at test time "to
    encourage the DPP to select more items".
    """
    m = _kernel(kernel)
    n = m.shape[0]
    if max_items is None:
        max_items = n
    if not 0 <= max_items <= n:
        raise ForecastError(f"max_items must lie in [0, {n}] for a kernel of shape {m.shape}, got {max_items!r}")
    residual = np.diag(m).copy()  # d_x^2 given the selected set (empty: L_xx)
    factors = np.zeros((max_items, n))  # rows: Cholesky columns e_j of the selected items
    selected: list[int] = []
    available = np.ones(n, dtype=bool)
    while len(selected) < max_items:
        gains = np.where(available & (residual > tolerance), residual, -np.inf)
        best = int(np.argmax(gains))
        if not np.isfinite(gains[best]):  # nothing but duplicates left
            if stop_on_negative_gain:
                break
            best = int(np.flatnonzero(available)[0])
            selected.append(best)
            available[best] = False
            continue
        if stop_on_negative_gain and np.log(gains[best]) < 0.0:
            break
        j = len(selected)
        e = (m[best] - factors[:j, best] @ factors[:j]) / np.sqrt(residual[best])
        factors[j] = e
        residual = residual - e * e
        selected.append(best)
        available[best] = False
    return selected


def select(
    samples: npt.ArrayLike, latents: npt.ArrayLike, count: int, scale: float, radius: float, omega: float
) -> list[int]:
    """DSF at inference: greedy DPP MAP (Alg. 5) over N samples (N, ...) with latent codes (N, n_z), exactly
    `count` of them, in selection order (kernel of Eq. 8.4 with similarity scale k and quality omega, R)."""
    x = np.asarray(samples, dtype=np.float64)
    kernel = dpp_kernel(similarity_matrix(x.reshape(x.shape[0], -1), k=scale), quality(latents, radius, omega))
    return greedy_map(kernel, count, stop_on_negative_gain=False)
