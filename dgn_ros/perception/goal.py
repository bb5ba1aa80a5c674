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

With the goal image's depth (an RGB-D camera's goal image; ``GoalCandidate.depth_m``, the
median depth of the detection), more cues, because the goal image is taken close to its
goal and the central column often holds both the goal and what it stands on or stands before:

4. a detection farther than ``max_depth_m`` is not the goal (a teddy bear 2 m away, seen
   above the bed the image was taken of), unless nothing nearer qualifies;
5. a mask whose centroid lies within ``width / 16`` of the central column counts even when
   its columns miss it (a fork beside the centre of a table), and among the qualifying
   detections of the winner's kind whose centroids lie within ``width / 50`` of the winner's
   offset, the one of the fewest pixels wins: the object on the surface (the bowl, not the
   table under it). Driving to the bowl reaches the table; driving to the table's middle
   missed the bowl at its end (dev-27-0). On the dev episodes' goal images this picks the
   target instance in 259 of 274 against 246 by rules 1-3 alone. A surface
   (``SURFACE_CATEGORIES``) whose median depth lies more than ``_BEHIND_M`` beyond the
   nearest of these detections that is not a surface is seen behind it, and is left out of
   this choice: a chair 0.5 m before the camera hid all but the edges of the table behind
   it, so the table had the fewer pixels and the robot drove to the table (dev-D's dev-20-1
   and dev-57-2, Dones 1.45 and 1.16 m from the goal chair). On the goal images of three
   dev episode sets (664) that changes those two picks, both to the target, and no other;
6. likewise an object (not a surface) seen more than ``_BEHIND_M`` beyond the nearest of
   these detections of another kind that is not a surface peeks past it, and is left out:
   a chair 1.29 m away showed 72 pixels above the bowl 0.8 m away that the goal image was
   taken of, and had the fewer pixels (dev-D's dev-61-2; a chair behind a vase in
   dev-128-2, a book behind a vase in dev-121-2);
7. an object (not a surface) that wins at a median depth beyond ``GOAL_OBJECT_DEPTH_SHARE``
   of ``max_depth_m`` (1.2 m of 1.5) while a surface among its equals is nearer stands on
   the surface the image was taken of, and the surface is the goal (the one of the most
   pixels): a goal image taken within 1 m of a dining table's edge sees a basketball at its
   middle 1.48 m away (dev-D's dev-41-1), a cell phone 1.27 m (dev-52-0), a plant 1.43 m
   (dev-43-2).

On the goal images of the three dev episode sets (664) rules 6 and 7 move 12 picks: 10 to the
target (6 by rule 6, 4 by rule 7), one away from it (dev-C's dev-42-0: a cell phone more than
0.2 m beyond a spoon before it), one from one object on a table to another (dev-C's dev-13-0,
the table the goal); 631 right picks before, 640 after.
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
    #: median depth of the detection in metres (the goal image's depth); None without one
    depth_m: float | None = None


#: Default ``max_depth_m``: goal images are taken within about 1 m of the goal (the evaluation
#: takes them within 1 m of its footprint, so its middle is seen up to about 1.5 m away).
GOAL_MAX_DEPTH_M = 1.5
#: Rule 5's tolerances, as fractions of the image width.
_NEAR_CENTRE = 1.0 / 16.0
_SAME_OFFSET = 1.0 / 50.0
#: Rule 5: large furniture that smaller goals stand on; a surface this much (metres of median
#: depth) beyond a detection of another kind among the rule's equals is seen behind it.
SURFACE_CATEGORIES = frozenset({"DiningTable", "Bed", "Sofa", "CounterTop", "Desk", "SideTable",
                                "CoffeeTable", "Dresser", "ShelvingUnit", "TVStand"})
_BEHIND_M = 0.2
#: Rule 7: the farthest an object that is not a surface lies in a goal image taken of it, as a
#: share of ``max_depth_m`` (1.2 m of the default 1.5): taken within about 1 m of its
#: footprint, a small object is seen at 1.1 m at most; one farther, on a nearer surface, is on
#: the surface the image was taken of. A robot whose goal images are taken from farther away
#: raises ``max_depth_m``, and this with it.
GOAL_OBJECT_DEPTH_SHARE = 0.8


def choose_goal(candidates: Sequence[GoalCandidate], width: int, height: int,
                preferred: Iterable[str] = (), min_pixels: int = 20,
                max_depth_m: float = GOAL_MAX_DEPTH_M) -> int | None:
    """Index of the goal among ``candidates`` (see the module docstring), or None.

    Rules 4 to 7 apply when any candidate has a depth and ``max_depth_m`` > 0."""
    preferred = frozenset(preferred)
    with_depth = max_depth_m > 0 and any(c.depth_m is not None for c in candidates)
    rows: list[tuple[int, tuple, int]] = []   # (index, key, pixels) of those that qualify
    for i, cand in enumerate(candidates):
        if cand.mask is not None:
            cols = np.nonzero(cand.mask)[1]
            if cols.size < min_pixels:
                continue
            offset = abs(float(cols.mean()) - 0.5 * width)
            straddles = bool(cols.min() <= width // 2 <= cols.max())
            if not (straddles or (with_depth and offset <= _NEAR_CENTRE * width)):
                continue
            centred, pixels = True, int(cols.size)
        else:
            x0, y0, x1, y1 = (float(v) for v in cand.box_xyxy)
            centred = x0 <= width / 2 <= x1 and y0 <= height / 2 <= y1
            offset = float(np.hypot(0.5 * (x0 + x1 - width), 0.5 * (y0 + y1 - height)))
            pixels = int(max(x1 - x0, 0.0) * max(y1 - y0, 0.0))
        key = (centred, cand.category in preferred, -offset, float(cand.score))
        rows.append((i, key, pixels))
    if with_depth:
        near = [r for r in rows if candidates[r[0]].depth_m is None
                or candidates[r[0]].depth_m <= max_depth_m]
        rows = near or rows
    if not rows:
        return None
    best, best_key, _ = max(rows, key=lambda r: r[1])
    if not with_depth:
        return best
    alike = [r for r in rows if r[1][:2] == best_key[:2]
             and -r[1][2] <= -best_key[2] + _SAME_OFFSET * width]

    def seen_past(r: tuple[int, tuple, int]) -> bool:
        # rule 5's exception (a surface) and rule 6 (an object): more than _BEHIND_M beyond
        # the nearest of its equals of another kind that is not a surface
        cand = candidates[r[0]]
        if cand.depth_m is None:
            return False
        nearer = [candidates[q[0]].depth_m for q in alike
                  if candidates[q[0]].category not in SURFACE_CATEGORIES
                  and candidates[q[0]].category != cand.category
                  and candidates[q[0]].depth_m is not None]
        return bool(nearer) and cand.depth_m > min(nearer) + _BEHIND_M

    alike = [r for r in alike if not seen_past(r)] or alike
    pick = min(alike, key=lambda r: (r[2], r[0]))
    won = candidates[pick[0]]
    if won.category not in SURFACE_CATEGORIES and won.depth_m is not None and \
            won.depth_m > GOAL_OBJECT_DEPTH_SHARE * max_depth_m:
        under = [r for r in alike if candidates[r[0]].category in SURFACE_CATEGORIES
                 and candidates[r[0]].depth_m is not None
                 and candidates[r[0]].depth_m < won.depth_m]
        if under:
            return max(under, key=lambda r: (r[2], -r[0]))[0]
    return pick[0]


def detection_depth_m(depth_m: np.ndarray | None, mask: np.ndarray | None,
                      box_xyxy: Sequence[float]) -> float | None:
    """Median depth (metres) of a detection in an aligned depth image in metres (0 or NaN
    where invalid), by the rule observations use (:func:`~dgn_ros.perception.backprojection.
    robust_depth`: the mask's valid pixels, else the box's central half); None without a depth
    image or with too few valid pixels."""
    from dgn_ros.perception.backprojection import robust_depth

    if depth_m is None:
        return None
    depth = np.asarray(depth_m, dtype=np.float64)
    depth = np.where(depth > 0, depth, np.nan)
    if mask is not None and mask.shape != depth.shape:
        mask = None
    return robust_depth(depth, box_xyxy, mask)
