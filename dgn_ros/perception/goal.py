"""Which detection in a goal image is the goal.

A goal image is taken facing the goal, so the goal straddles the image's central column and its
centroid lies near it. The most confident or the largest detection is often the surface the goal
stands on instead (a DiningTable under a laptop, a Bed under a teddy bear), which sent the robot
to the wrong kind of object. The rule, shared by the ROS perception node and the in-process
simulator agents so that both pick the same goal:

1. a detection with a mask counts only when the mask has at least ``min_pixels`` pixels and
   its columns contain the central column; a box-only detection (an ONNX detector) always
   counts, but one that contains the image centre ranks first (a weak detector often boxes
   only part of the goal, or boxes it slightly off-centre);
2. prefer categories the robot's detector can name (``preferred``: the COCO-covered AI2-THOR
   types, which are also the episodes' goal vocabulary);
3. then the detection nearest the centre (mask: horizontal distance of its centroid to the
   central column; box: distance of its centre to the image centre); then the score.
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


def choose_goal(candidates: Sequence[GoalCandidate], width: int, height: int,
                preferred: Iterable[str] = (), min_pixels: int = 20) -> int | None:
    """Index of the goal among ``candidates`` (see the module docstring), or None."""
    preferred = frozenset(preferred)
    best, best_key = None, None
    for i, cand in enumerate(candidates):
        if cand.mask is not None:
            cols = np.nonzero(cand.mask)[1]
            if cols.size < min_pixels or not cols.min() <= width // 2 <= cols.max():
                continue
            centred, offset = True, abs(float(cols.mean()) - 0.5 * width)
        else:
            x0, y0, x1, y1 = (float(v) for v in cand.box_xyxy)
            centred = x0 <= width / 2 <= x1 and y0 <= height / 2 <= y1
            offset = float(np.hypot(0.5 * (x0 + x1 - width), 0.5 * (y0 + y1 - height)))
        key = (centred, cand.category in preferred, -offset, float(cand.score))
        if best_key is None or key > best_key:
            best, best_key = i, key
    return best
