"""Which detection in a goal image is the goal.

A goal image is taken facing the goal, so the goal straddles the image's central column and its
centroid lies near it. The most confident or the largest detection is often the surface the goal
stands on instead (a DiningTable under a laptop, a Bed under a teddy bear), which sent the robot
to the wrong kind of object. The rule, shared by the ROS perception node and the in-process
simulator agents so that both pick the same goal:

1. keep detections whose horizontal extent (mask columns, else the box) contains the central
   column, and with a mask, at least ``min_pixels`` pixels;
2. prefer categories the robot's detector can name (``preferred``: the COCO-covered AI2-THOR
   types, which are also the episodes' goal vocabulary);
3. then the detection whose centroid is horizontally nearest the image centre; then the score.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np


@dataclass(frozen=True)
class GoalCandidate:
    """One detection of a goal image, in the terms the rule needs."""

    category: str
    box_xyxy: Sequence[float]
    mask: np.ndarray | None = None
    score: float = 1.0


def choose_goal(candidates: Sequence[GoalCandidate], width: int,
                preferred: Iterable[str] = (), min_pixels: int = 20) -> int | None:
    """Index of the goal among ``candidates`` (see the module docstring), or None."""
    preferred = frozenset(preferred)
    centre = 0.5 * width
    best, best_key = None, None
    for i, cand in enumerate(candidates):
        if cand.mask is not None:
            cols = np.nonzero(cand.mask)[1]
            if cols.size < min_pixels:
                continue
            lo, hi, mid = float(cols.min()), float(cols.max()), float(cols.mean())
        else:
            x0, _, x1, _ = (float(v) for v in cand.box_xyxy)
            lo, hi, mid = x0, x1, 0.5 * (x0 + x1)
        if not lo <= width // 2 <= hi:
            continue
        key = (cand.category in preferred, -abs(mid - centre), float(cand.score))
        if best_key is None or key > best_key:
            best, best_key = i, key
    return best
