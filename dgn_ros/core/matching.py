"""Keypoint matching between two instances' internal features F_int (Sec. III-A.2).

The paper matches with LightGlue; any matcher fits behind :class:`KeypointMatcher` (a learned
one from the perception package, for example). The default, :class:`MutualNearestNeighbourMatcher`,
needs nothing but numpy: a pair (a, b) is a match when b is a's nearest descriptor, a is b's
nearest descriptor, and a's nearest is clearly nearer than its second nearest (Lowe's ratio).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class KeypointMatcher(Protocol):
    """Anything that pairs up the keypoints of two views of (maybe) one instance."""

    def match(self, desc_a: np.ndarray, desc_b: np.ndarray,
              kps_a: np.ndarray | None = None, kps_b: np.ndarray | None = None) -> np.ndarray:
        """Index pairs ``(M, 2)`` int64: row ``(i, j)`` matches ``desc_a[i]`` with ``desc_b[j]``."""
        ...


def _check_desc(desc: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(desc, dtype=np.float32)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a (K, D) array, got shape {arr.shape}")
    return arr


class MutualNearestNeighbourMatcher:
    """Mutual nearest neighbours in L2 with Lowe's ratio test (ratio in (0, 1])."""

    def __init__(self, ratio: float = 0.8):
        if not 0.0 < ratio <= 1.0:
            raise ValueError(f"matching ratio must be in (0, 1], got {ratio}")
        self.ratio = float(ratio)

    def match(self, desc_a: np.ndarray, desc_b: np.ndarray,
              kps_a: np.ndarray | None = None, kps_b: np.ndarray | None = None) -> np.ndarray:
        a = _check_desc(desc_a, "desc_a")
        b = _check_desc(desc_b, "desc_b")
        if a.shape[0] == 0 or b.shape[0] == 0:
            return np.zeros((0, 2), dtype=np.int64)
        if a.shape[1] != b.shape[1]:
            raise ValueError(f"descriptor sizes differ: {a.shape[1]} vs {b.shape[1]}")
        d2 = ((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.T))
        np.maximum(d2, 0.0, out=d2)
        nn_ab = d2.argmin(axis=1)
        nn_ba = d2.argmin(axis=0)
        idx_a = np.arange(a.shape[0])
        mutual = nn_ba[nn_ab] == idx_a
        if b.shape[0] >= 2 and self.ratio < 1.0:
            part = np.partition(d2, 1, axis=1)
            best, second = part[:, 0], part[:, 1]
            # ratio test on distances: sqrt(best) < ratio * sqrt(second)
            mutual &= best < (self.ratio ** 2) * second
        ia = idx_a[mutual]
        return np.stack([ia, nn_ab[ia]], axis=1).astype(np.int64)


def match_degree(matches: np.ndarray, n_a: int, n_b: int) -> float:
    """Share of the smaller keypoint set that found a match, in [0, 1] (0 when either is empty)."""
    smaller = min(int(n_a), int(n_b))
    return 0.0 if smaller <= 0 else min(1.0, len(matches) / smaller)
