"""Global appearance descriptors of an instance: the colour histograms of its pixels and of
what surrounds it.

Why, beside the paper's keypoints (F_int, Sec. III-A.1): the goal is an *instance*, and a house
often holds several instances of the goal's category (78 of 118 dev episodes). Keypoint
descriptors tell them apart only from similar viewpoints: the goal image is taken within 1 m,
the robot meets the object from any side and distance, and then the matches collapse (on the
simulator's per-asset textures ORB and XFeat reach 8 matches with the goal image in 6-10 % of
the approach views of the goal instance). A hue/saturation/value histogram of the instance's pixels ignores geometry, so
it survives the change of viewpoint and scale: on the dev houses the Bhattacharyya coefficient
between the goal image and an approach view is >= 0.5 for 87 % of the views of the goal
instance and for 1 % of the views of another asset of its category. It cannot tell two copies
of one asset apart (nothing that looks only at the object can).

The descriptor is kept as *pixel counts* (not normalised), so that the IKG can fuse views by
adding them: a close view with many pixels outweighs a distant one, and the sum is the
pixel-weighted mean histogram. :func:`appearance_similarity` normalises.

What the object's own pixels cannot give, its surroundings can: :func:`surround_histogram` is
the same histogram over a ring around the instance's box (the instance's own pixels left out):
the wall behind it, the floor, what stands beside it. Copies of one asset in different rooms
then differ by their rooms' walls and neighbours. Measured by
``benchmarks/measure_goal_cues.py`` on the 118 dev episodes (the 74 with other instances of
the goal's category and >= 100 goal pixels in the goal image, against views from 1-3 m): for
same-asset copies the instance histogram separates nothing (ROC AUC 0.62) and the surround
does (AUC 0.86; median coefficient 0.83 for the goal instance, 0.57 for the copies); at 0.6
the surround test keeps 95 % of the goal instance's views and 48 % of the copies' (copies in
one room look alike from around too).
"""

from __future__ import annotations

import numpy as np

#: hue x saturation x value bins (OpenCV HSV: hue in [0, 180), s and v in [0, 256))
HISTOGRAM_BINS = (12, 4, 4)
HISTOGRAM_SIZE = int(np.prod(HISTOGRAM_BINS))
#: the surround ring reaches this many box widths (heights) beyond each side of the box
SURROUND_RING = 1.0
#: ... sampled every this many rows and columns
SURROUND_STRIDE = 2


def colour_histogram(rgb: np.ndarray, mask: np.ndarray | None = None,
                     box_xyxy: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """``(HISTOGRAM_SIZE,)`` float32 pixel counts of the instance's pixels in HSV.

    The pixels are ``mask`` (an instance mask, preferred) or else the box (a detector without
    masks: the box includes some background, which lowers the similarity of true matches).
    Only the box (the mask's bounding box when no box is given) is converted to HSV, so the
    cost follows the object's size, not the image's. Empty when nothing is selected.
    """
    img, m, box_xyxy = _instance_inputs("colour_histogram", rgb, mask, box_xyxy)
    if box_xyxy is None:
        return np.zeros(0, np.float32)
    h, w = img.shape[:2]
    x0, y0, x1, y1 = box_xyxy
    c0, r0 = max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0)
    c1, r1 = min(int(np.ceil(x1)) + 1, w), min(int(np.ceil(y1)) + 1, h)
    if c0 >= c1 or r0 >= r1:
        return np.zeros(0, np.float32)
    sel = None if m is None else m[r0:r1, c0:c1].astype(np.uint8)
    if sel is not None and not sel.any():
        return np.zeros(0, np.float32)
    return _hsv_histogram(img[r0:r1, c0:c1], sel)


def surround_histogram(rgb: np.ndarray, mask: np.ndarray | None,
                       box_xyxy: tuple[float, float, float, float] | None,
                       ring: float = SURROUND_RING) -> np.ndarray:
    """``(HISTOGRAM_SIZE,)`` float32 pixel counts of what surrounds an instance, in HSV.

    The region is the box grown by ``ring`` times its width and height on every side (clipped
    to the image) without the instance: its mask when given, else the box itself. The box is
    the mask's bounding box when not given. It is sampled every ``SURROUND_STRIDE`` rows and
    columns, so the counts are about 1 / SURROUND_STRIDE**2 of its pixels. Empty when nothing
    is selected.
    """
    img, m, box_xyxy = _instance_inputs("surround_histogram", rgb, mask, box_xyxy)
    if box_xyxy is None:
        return np.zeros(0, np.float32)
    h, w = img.shape[:2]
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    outer = _ring_outer((x0, y0, x1, y1), w, h, ring)
    if outer is None:
        return np.zeros(0, np.float32)
    c0, r0 = int(np.floor(outer[0])), int(np.floor(outer[1]))
    c1, r1 = int(np.ceil(outer[2])) + 1, int(np.ceil(outer[3])) + 1
    if m is not None:
        sel = ~m[r0:r1, c0:c1]
    else:
        sel = np.ones((r1 - r0, c1 - c0), bool)
        bx0, by0 = max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0)
        sel[max(by0 - r0, 0):max(int(np.ceil(y1)) + 1 - r0, 0),
            max(bx0 - c0, 0):max(int(np.ceil(x1)) + 1 - c0, 0)] = False
    # every second row and column: a quarter of the cost (the ring of a near object is most
    # of the image), the same normalised histogram
    sel = sel[::SURROUND_STRIDE, ::SURROUND_STRIDE]
    if not sel.any():
        return np.zeros(0, np.float32)
    return _hsv_histogram(img[r0:r1:SURROUND_STRIDE, c0:c1:SURROUND_STRIDE],
                          sel.astype(np.uint8))


def surround_coverage(box_xyxy: tuple[float, float, float, float] | None, width: int,
                      height: int, ring: float = SURROUND_RING) -> float:
    """The share of an instance's surround ring (:func:`surround_histogram`'s region, the box
    grown by ``ring`` times its width and height on every side, less the box) that lies inside
    a ``width`` x ``height`` image, in [0, 1]; 1 with no box (nothing to judge).

    A goal image taken from within a metre of a fridge, a television or a bed is mostly the
    goal: its ring is clipped to a strip at the image's edges (0.01 for a fridge filling the
    frame), and a histogram of that strip says little about the room the robot's views of the
    same fridge show round it (their rings hold the wall, the floor and the counters beside
    it). Below ``decision.goal_surround_min_coverage`` the goal's surround bar is the lower
    ``goal_min_surround_clipped``.
    """
    if box_xyxy is None or width <= 0 or height <= 0:
        return 1.0
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    outer = _ring_outer((x0, y0, x1, y1), width, height, ring)
    if outer is None:
        return 1.0
    bw, bh = x1 - x0 + 1.0, y1 - y0 + 1.0
    full = (1.0 + 2.0 * ring) ** 2 * bw * bh - bw * bh
    ox0, oy0, ox1, oy1 = outer
    inside = max(ox1 - ox0 + 1.0, 0.0) * max(oy1 - oy0 + 1.0, 0.0) - bw * bh
    return float(min(max(inside / full, 0.0), 1.0)) if full > 0 else 1.0


def _ring_outer(box_xyxy: tuple[float, float, float, float], width: int, height: int,
                ring: float) -> tuple[float, float, float, float] | None:
    """The surround ring's outer box (the box grown by ``ring`` times its width and height on
    every side), clipped to the image; None for an empty box."""
    x0, y0, x1, y1 = box_xyxy
    bw, bh = x1 - x0 + 1.0, y1 - y0 + 1.0
    if not (bw > 0 and bh > 0):
        return None
    return (max(x0 - ring * bw, 0.0), max(y0 - ring * bh, 0.0),
            min(x1 + ring * bw, width - 1.0), min(y1 + ring * bh, height - 1.0))


def instance_histograms(rgb: np.ndarray, mask: np.ndarray | None,
                        box_xyxy: tuple[float, float, float, float] | None,
                        enabled: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(colour_histogram, surround_histogram)`` of one instance, what every producer of
    observations and goal descriptions attaches; two empty arrays when not ``enabled``."""
    if not enabled:
        return np.zeros(0, np.float32), np.zeros(0, np.float32)
    return (colour_histogram(rgb, mask, box_xyxy), surround_histogram(rgb, mask, box_xyxy))


def _instance_inputs(who: str, rgb, mask, box_xyxy):
    """The checked image, the boolean mask (or None) and the box (the mask's bounding box when
    not given; None when the mask is empty or neither is given)."""
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"{who}: rgb must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
    m = None
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != img.shape[:2]:
            raise ValueError(f"{who}: mask {m.shape} differs from the image {img.shape[:2]}")
        if box_xyxy is None:
            rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
            if rows.size:
                box_xyxy = (cols[0], rows[0], cols[-1], rows[-1])
    return img, m, box_xyxy


def _hsv_histogram(crop: np.ndarray, sel: np.ndarray | None) -> np.ndarray:
    import cv2

    hsv = cv2.cvtColor(np.ascontiguousarray(crop), cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1, 2], sel, list(HISTOGRAM_BINS), [0, 180, 0, 256, 0, 256])
    return hist.reshape(-1).astype(np.float32)


def appearance_similarity(a: np.ndarray, b: np.ndarray) -> float | None:
    """Bhattacharyya coefficient of two histograms, in [0, 1] (1: the same colour mix).

    None when either is empty or they have different sizes (different producers): the caller
    then decides without appearance.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1)
    b = np.asarray(b, dtype=np.float64).reshape(-1)
    if a.size == 0 or b.size == 0 or a.size != b.size:
        return None
    sa, sb = a.sum(), b.sum()
    if sa <= 0 or sb <= 0:
        return None
    return float(np.sqrt(np.clip(a / sa, 0, None) * np.clip(b / sb, 0, None)).sum())
