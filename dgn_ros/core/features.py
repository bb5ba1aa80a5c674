"""The external feature F_ext of an instance (Sec. III-A.1, Eq. 1-2).

F_ext(v_i) is a category-aligned vector: entry j adds up the distances from v_i to the other
instances of category j seen in the same image, counting only those within 2 S (S = robot size)
to reduce noise. It describes an instance by its neighbourhood, so two chairs that look alike
can still be told apart by what stands around them.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def external_features(positions: np.ndarray, category_index: Sequence[int], n_categories: int,
                      robot_size_m: float) -> np.ndarray:
    """Eq. 1-2 for the K instances of one image: ``(K, N)`` float32.

    ``f_ij = sum_{k in H} d(v_i, v_k)`` with ``H = {k | c_k = j, k != i, d(v_i, v_k) <= 2 S}``.
    ``category_index[k]`` is the category of instance k in ``[0, N)``, or -1 for a category
    outside the vocabulary (it neither receives nor contributes an entry).
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] not in (2, 3):
        raise ValueError(f"positions must be (K, 2) or (K, 3), got shape {pos.shape}")
    cats = np.asarray(category_index, dtype=np.int64)
    if cats.shape != (pos.shape[0],):
        raise ValueError(f"category_index must have {pos.shape[0]} entries, got {cats.shape}")
    if np.any(cats >= n_categories) or np.any(cats < -1):
        raise ValueError("category_index out of range")
    out = np.zeros((pos.shape[0], n_categories), dtype=np.float32)
    if pos.shape[0] < 2:
        return out
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    near = (d <= 2.0 * robot_size_m) & (cats[None, :] >= 0)
    np.fill_diagonal(near, False)
    rows, cols = np.nonzero(near)
    np.add.at(out, (rows, cats[cols]), d[rows, cols].astype(np.float32))
    return out


def fext_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The Euclidean distance between two external features (the association test)."""
    return float(np.linalg.norm(np.asarray(a, np.float64) - np.asarray(b, np.float64)))
