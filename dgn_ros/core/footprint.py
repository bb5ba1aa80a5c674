"""Where an instance stands on the floor: points the robot saw of it, one per floor cell.

Success is "within 1 m of the object" (Sec. IV-A), and an object is not its centre. A node's
position is the mean of its observations' centres (the median of each mask's points), which
for a bed or a dining table lies half a metre or more inside it: a robot that approached the
centre to within ``decision.success_radius_m`` had already stood within it of the object a
metre earlier. The points of an instance's mask lie on its surface, so a place within ``r`` of
one of them (on the floor plane) is within ``r`` of the object. The navigator plans the goal's
approach to them and says Done by them
(:meth:`dgn_ros.core.ikg.InternalKnowledgeGraph.distance_to_instance`).

A footprint is a ``(k, 2)`` float32 array of floor points (map frame, metres): for each
``FOOTPRINT_CELL_M`` lattice cell that the instance's points fell in, their mean (inside the
object where its footprint is convex, as a box's is; within a cell of its points always), so
that a bed's thousands of mask pixels are a few hundred points. Only mask pixels count: a
detector's box holds its background too (the perception node and the simulator leave a
box-only detection's footprint empty, and its node falls back to the centre).
"""

from __future__ import annotations

import math

import numpy as np

#: the lattice of footprint cells, metres (the occupancy grid's resolution)
FOOTPRINT_CELL_M = 0.1

#: points kept per observation and per node: a 2 m x 2 m bed has 400 cells
FOOTPRINT_MAX_CELLS = 400

#: the most cells of the points' bounding box counted in a dense array (200 m x 200 m)
_DENSE_MAX_CELLS = 4_000_000


def footprint_from_points(points_xy: np.ndarray, cell_m: float = FOOTPRINT_CELL_M,
                          max_cells: int = FOOTPRINT_MAX_CELLS) -> np.ndarray:
    """The footprint of ``points_xy`` (``(n, 2)`` or ``(n, 3)``, map frame): for each lattice
    cell they fall in, the mean of their floor coordinates, ``(k, 2)`` float32, sorted by
    cell; non-finite points are dropped. At most ``max_cells``: beyond, every few-th of the
    sorted cells is kept (deterministic)."""
    pts = np.asarray(points_xy, dtype=np.float64)
    if pts.size == 0:
        return np.zeros((0, 2), np.float32)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise ValueError(f"footprint points must be (n, 2) or (n, 3), got shape {pts.shape}")
    if not cell_m > 0:
        raise ValueError(f"footprint cell size must be > 0, got {cell_m}")
    x, y = pts[:, 0], pts[:, 1]        # column by column: numpy's (n, 2) reductions are slow
    finite = np.isfinite(x) & np.isfinite(y)
    if not finite.all():
        x, y = x[finite], y[finite]
    if len(x) == 0:
        return np.zeros((0, 2), np.float32)
    i = np.floor(x / cell_m).astype(np.int64)
    j = np.floor(y / cell_m).astype(np.int64)
    i0, j0 = int(i.min()), int(j.min())
    ni, nj = int(i.max()) - i0 + 1, int(j.max()) - j0 + 1
    if ni * nj <= _DENSE_MAX_CELLS:
        # a dense index over the points' box: bincount in O(n), cells in (i, j) order
        index = (i - i0) * nj + (j - j0)
        count = np.bincount(index, minlength=ni * nj)
        cells = np.flatnonzero(count)
        sx = np.bincount(index, x, ni * nj)[cells]
        sy = np.bincount(index, y, ni * nj)[cells]
        count = count[cells].astype(np.float64)
    else:   # points spread over kilometres: sort them
        _, index = np.unique(np.stack([i, j], 1), axis=0, return_inverse=True)
        index = index.reshape(-1)
        count = np.bincount(index).astype(np.float64)
        sx, sy = np.bincount(index, x), np.bincount(index, y)
    return _thin(np.stack([sx / count, sy / count], 1), max_cells)


def merge_footprints(a: np.ndarray, b: np.ndarray, cell_m: float = FOOTPRINT_CELL_M,
                     max_cells: int = FOOTPRINT_MAX_CELLS) -> np.ndarray:
    """The union of two footprints (each as :func:`footprint_from_points` returns it); a
    cell in both gets the mean of their two points."""
    a = np.asarray(a, np.float32).reshape(-1, 2)
    b = np.asarray(b, np.float32).reshape(-1, 2)
    if len(b) == 0:
        return a.copy()
    if len(a) == 0:
        return b.copy()
    return footprint_from_points(np.concatenate([a, b]), cell_m, max_cells)


def distance_to_footprint(footprint: np.ndarray, xy: tuple[float, float]) -> float:
    """Floor distance (metres) from ``xy`` to the nearest point of ``footprint``; ``inf`` for
    an empty one."""
    fp = np.asarray(footprint, np.float64).reshape(-1, 2)
    if len(fp) == 0:
        return math.inf
    return float(np.sqrt(np.min((fp[:, 0] - xy[0]) ** 2 + (fp[:, 1] - xy[1]) ** 2)))


def distance_field(footprint: np.ndarray, origin: tuple[float, float], resolution: float,
                   shape: tuple[int, int], exact_within_m: float) -> np.ndarray:
    """Each grid cell's floor distance (metres) from its centre to the nearest footprint
    point: ``(rows, cols)`` float64 for a grid whose cell ``(0, 0)`` has its corner at
    ``origin`` (row = y). Exact within ``exact_within_m`` of the footprint's bounding box,
    OpenCV's distance transform of the footprint drawn on the grid beyond (within a cell of
    the exact value: only the planner's heuristic reads it there). All ``inf`` for an empty
    footprint."""
    import cv2

    rows, cols = int(shape[0]), int(shape[1])
    fp = np.asarray(footprint, np.float64).reshape(-1, 2)
    if len(fp) == 0 or rows == 0 or cols == 0:
        return np.full((rows, cols), np.inf)
    ox, oy = float(origin[0]), float(origin[1])
    c = np.clip(np.floor((fp[:, 0] - ox) / resolution).astype(np.int64), 0, cols - 1)
    r = np.clip(np.floor((fp[:, 1] - oy) / resolution).astype(np.int64), 0, rows - 1)
    img = np.ones((rows, cols), np.uint8)
    img[r, c] = 0
    field = cv2.distanceTransform(img, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
    field *= resolution
    lo = fp.min(axis=0) - exact_within_m
    hi = fp.max(axis=0) + exact_within_m
    c0 = int(np.clip(np.floor((lo[0] - ox) / resolution), 0, cols))
    c1 = int(np.clip(np.ceil((hi[0] - ox) / resolution) + 1, 0, cols))
    r0 = int(np.clip(np.floor((lo[1] - oy) / resolution), 0, rows))
    r1 = int(np.clip(np.ceil((hi[1] - oy) / resolution) + 1, 0, rows))
    xs = ox + (np.arange(c0, c1) + 0.5) * resolution
    dx2 = (xs[:, None] - fp[None, :, 0]) ** 2                       # (window cols, k)
    for row in range(r0, r1):
        y = oy + (row + 0.5) * resolution
        field[row, c0:c1] = np.sqrt(np.min(dx2 + (y - fp[None, :, 1]) ** 2, axis=1))
    return field


def _thin(cells: np.ndarray, max_cells: int) -> np.ndarray:
    if max_cells <= 0:
        raise ValueError(f"max_cells must be > 0, got {max_cells}")
    if len(cells) > max_cells:
        cells = cells[np.linspace(0, len(cells) - 1, max_cells).round().astype(int)]
    return np.ascontiguousarray(cells, dtype=np.float32)
