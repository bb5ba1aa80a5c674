"""A global appearance descriptor of an instance: the colour histogram of its pixels.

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
"""

from __future__ import annotations

import numpy as np

#: hue x saturation x value bins (OpenCV HSV: hue in [0, 180), s and v in [0, 256))
HISTOGRAM_BINS = (12, 4, 4)
HISTOGRAM_SIZE = int(np.prod(HISTOGRAM_BINS))


def colour_histogram(rgb: np.ndarray, mask: np.ndarray | None = None,
                     box_xyxy: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """``(HISTOGRAM_SIZE,)`` float32 pixel counts of the instance's pixels in HSV.

    The pixels are ``mask`` (an instance mask, preferred) or else the box (a detector without
    masks: the box includes some background, which lowers the similarity of true matches).
    Only the box (the mask's bounding box when no box is given) is converted to HSV, so the
    cost follows the object's size, not the image's. Empty when nothing is selected.
    """
    import cv2

    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"colour_histogram: rgb must be (H, W, 3) uint8, got {img.shape} "
                         f"{img.dtype}")
    h, w = img.shape[:2]
    m = None
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != (h, w):
            raise ValueError(f"colour_histogram: mask {m.shape} differs from the image {(h, w)}")
        if box_xyxy is None:
            rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
            if rows.size == 0:
                return np.zeros(0, np.float32)
            box_xyxy = (cols[0], rows[0], cols[-1], rows[-1])
    elif box_xyxy is None:
        return np.zeros(0, np.float32)
    x0, y0, x1, y1 = box_xyxy
    c0, r0 = max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0)
    c1, r1 = min(int(np.ceil(x1)) + 1, w), min(int(np.ceil(y1)) + 1, h)
    if c0 >= c1 or r0 >= r1:
        return np.zeros(0, np.float32)
    sel = None if m is None else m[r0:r1, c0:c1].astype(np.uint8)
    if sel is not None and not sel.any():
        return np.zeros(0, np.float32)
    hsv = cv2.cvtColor(np.ascontiguousarray(img[r0:r1, c0:c1]), cv2.COLOR_RGB2HSV)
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
