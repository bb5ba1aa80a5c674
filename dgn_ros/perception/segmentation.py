"""Each instance's pixels in an instance-id image, from one sort of the image.

Both ground-truth detectors (the simulator harness's and perception_node's ``ground_truth``
backend) need every instance's pixel count, box and pixels. A scan of the whole image per
instance (``ids == k`` then ``np.nonzero``) cost about 2 ms a frame at 320x240 with a few dozen
instances in view; one stable sort gives every instance's pixels at once, in the row-major
order ``np.nonzero`` gives them, so the boxes, medians and back-projections are the same.
"""

from __future__ import annotations

import numpy as np


def instance_pixels(ids: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """``[(instance id, ascending flat pixel indices)]`` for every id in the (H, W) integer
    image, ids ascending (negative ids, background, included: callers skip what they do not
    know)."""
    flat = np.asarray(ids).reshape(-1)
    if flat.size == 0:
        return []
    order = np.argsort(flat, kind="stable")
    sorted_ids = flat[order]
    starts = np.flatnonzero(np.diff(sorted_ids, prepend=sorted_ids[0] - 1))
    ends = np.append(starts[1:], sorted_ids.size)
    return [(int(sorted_ids[s]), order[s:e]) for s, e in zip(starts.tolist(), ends.tolist())]


def pixel_box(index: np.ndarray, width: int) -> tuple[int, int, int, int]:
    """``(x_min, y_min, x_max, y_max)`` (inclusive pixels) of ascending flat indices: rows
    come first, so the rows' bounds are the first and last index's."""
    xs = index % width
    return int(xs.min()), int(index[0] // width), int(xs.max()), int(index[-1] // width)
