"""Deterministic per-asset textures, so that keypoints in simulated images mean something.

The same assetId always gets the same picture (seeded from sha256 of the name, not Python's
salted ``hash``), so an instance looks the same on every visit and in the goal image, while two
different assets of one category look different. Patterns are rectangles, discs and lines of
random colours on a random base: corners and blobs that ORB, AKAZE or XFeat latch onto.
"""

from __future__ import annotations

import hashlib

import cv2
import numpy as np


def texture_seed(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "little")


def asset_texture(name: str, size: int = 64) -> np.ndarray:
    """(size, size, 3) uint8 RGB pattern, a pure function of ``name`` and ``size``."""
    rng = np.random.default_rng(texture_seed(name))
    base = rng.integers(40, 216, size=3)
    img = np.empty((size, size, 3), np.uint8)
    img[:] = base
    n_shapes = int(rng.integers(6, 14))
    for _ in range(n_shapes):
        colour = tuple(int(c) for c in rng.integers(0, 256, size=3))
        kind = int(rng.integers(0, 3))
        x0, y0 = (int(v) for v in rng.integers(0, size, size=2))
        extent = int(rng.integers(max(2, size // 10), max(3, size // 3)))
        if kind == 0:
            cv2.rectangle(img, (x0, y0), (x0 + extent, y0 + extent // 2 + 1), colour, -1)
        elif kind == 1:
            cv2.circle(img, (x0, y0), extent // 2 + 1, colour, -1)
        else:
            x1, y1 = (int(v) for v in rng.integers(0, size, size=2))
            cv2.line(img, (x0, y0), (x1, y1), colour, max(1, size // 32))
    return img


def structure_texture(name: str, size: int = 64) -> np.ndarray:
    """A calmer pattern for walls and floors: a tinted tile grid with faint speckle."""
    rng = np.random.default_rng(texture_seed("structure:" + name))
    base = rng.integers(120, 230, size=3).astype(np.int16)
    img = np.empty((size, size, 3), np.int16)
    img[:] = base
    tile = max(4, size // 4)
    line = (base * 0.7).astype(np.int16)
    img[::tile, :] = line
    img[:, ::tile] = line
    img += rng.integers(-12, 13, size=(size, size, 1)).astype(np.int16)
    return np.clip(img, 0, 255).astype(np.uint8)
