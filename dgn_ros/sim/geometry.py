"""Small 2-D helpers on floor-plane polygons (map frame x, y, metres)."""

from __future__ import annotations

import cv2
import numpy as np


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of many (N, 2) points against one (M, 2) polygon → (N,) bool."""
    points = np.asarray(points, float).reshape(-1, 2)
    px, py = points[:, 0:1], points[:, 1:2]
    x0, y0 = polygon[:, 0], polygon[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    straddles = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    inside = straddles & (px < x_cross)
    return (np.count_nonzero(inside, axis=1) % 2) == 1


def polygon_edges(polygon: np.ndarray) -> tuple[tuple[float, float, float, float], ...]:
    """The (x0, y0, x1, y1) edges of an (M, 2) polygon as floats, for
    :func:`point_in_edges`."""
    pts = np.asarray(polygon, np.float64).reshape(-1, 2).tolist()
    return tuple((x0, y0, x1, y1) for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1]))


def point_in_edges(x: float, y: float, edges: tuple[tuple[float, float, float, float], ...]
                   ) -> bool:
    """:func:`points_in_polygon` for one point, in plain floats: the simulator tests a few
    points per move, where numpy's overhead per call was most of a step's collision check.
    The same arithmetic, so the same answer."""
    inside = False
    for x0, y0, x1, y1 in edges:
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of (N, 2) points, counter-clockwise, as (K, 2) float64."""
    hull = cv2.convexHull(np.asarray(points, np.float32).reshape(-1, 1, 2), clockwise=False)
    return hull.reshape(-1, 2).astype(np.float64)


def distance_to_polygon(point: np.ndarray, polygon: np.ndarray) -> float:
    """Distance from a point to a filled polygon (0 inside)."""
    point = np.asarray(point, float)
    if points_in_polygon(point[None], polygon)[0]:
        return 0.0
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(
        np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    closest = a + ab * t[:, None]
    return float(np.min(np.linalg.norm(closest - point, axis=1)))


def distances_to_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance from each of (N, 2) points to a filled polygon (0 inside) → (N,)."""
    points = np.asarray(points, float).reshape(-1, 2)
    a = np.asarray(polygon, float)
    ab = np.roll(a, -1, axis=0) - a  # (M, 2)
    rel = points[:, None, :] - a[None, :, :]  # (N, M, 2)
    t = np.clip(np.einsum("nmk,mk->nm", rel, ab) / np.maximum(
        np.einsum("mk,mk->m", ab, ab), 1e-12), 0.0, 1.0)
    closest = a[None] + ab[None] * t[..., None]
    d = np.min(np.linalg.norm(closest - points[:, None, :], axis=2), axis=1)
    d[points_in_polygon(points, a)] = 0.0
    return d
