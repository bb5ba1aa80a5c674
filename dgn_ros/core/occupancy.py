"""A coarse 2-D occupancy grid (about 0.1 m) built from depth images and camera poses.

The grid serves three consumers: the reachability weights of the IKG (Eq. 3, obstacle cells on
the line between two instances), A* (Sec. III-C) and frontier exploration. Conventions:

* map frame REP 103 (x forward, y left, z up, metres); the camera pose ``T_map_camera`` maps the
  optical frame (z forward, x right, y down) into the map;
* arrays are ``(rows, cols) = (ny, nx)``; cell ``(r, c)`` covers
  ``x in [ox + c*res, ox + (c+1)*res)``, ``y in [oy + r*res, oy + (r+1)*res)``;
* each cell holds a log-odds of being occupied plus an "observed" flag. A depth point whose
  height lies in ``[obstacle_min_height_m, obstacle_max_height_m]`` is an obstacle hit; a point
  below it is floor (free); points above (ceiling) are ignored. The cells between the camera
  and every floor/obstacle point are carved free;
* the bounds grow (with a margin) whenever data falls outside, so no map size is needed.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from dgn_ros.core.config import GridConfig


@dataclass
class Frontier:
    """A connected set of free cells that border unknown space."""

    cells: np.ndarray          # (n, 2) int rows/cols
    centroid_xy: tuple[float, float]

    @property
    def size(self) -> int:
        return int(self.cells.shape[0])


def disk_offsets(radius_cells: float) -> np.ndarray:
    """Integer offsets ``(n, 2)`` of a disk of the given radius (in cells), centre included."""
    r = int(np.floor(radius_cells))
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    keep = dy * dy + dx * dx <= radius_cells * radius_cells + 1e-9
    return np.stack([dy[keep], dx[keep]], axis=1)


def reachable_from(blocked: np.ndarray, cell: tuple[int, int]) -> np.ndarray | None:
    """Cells connected to ``cell`` through unblocked cells; None when ``cell`` is off the grid
    or blocked itself. 4-connectivity: A* moves diagonally only where both orthogonal cells
    are free, so its reachable set is exactly the 4-connected component."""
    import cv2

    blocked = np.asarray(blocked, dtype=bool)
    r, c = cell
    if not (0 <= r < blocked.shape[0] and 0 <= c < blocked.shape[1]) or blocked[r, c]:
        return None
    _, labels = cv2.connectedComponents((~blocked).astype(np.uint8), connectivity=4)
    return labels == labels[r, c]


def path_distances(blocked: np.ndarray, cell: tuple[int, int],
                   ends: np.ndarray | None = None) -> np.ndarray:
    """Driving distance (in cells) from ``cell`` to every cell through unblocked cells, inf
    where none leads; the start may lie in a blocked cell (as in :func:`~dgn_ros.core.astar.
    astar`, a robot that drifted into an inflated obstacle can leave it).

    8-connected with diagonal steps of sqrt(2) (scikit-image's minimum-cost-path search).
    Unlike A* it may step diagonally between two blocked cells, so a distance is never longer
    than A*'s and can be shorter where a wall of cells has diagonal gaps. With ``ends`` (a
    boolean mask) the search stops at the first end cell it settles, so only the cells nearer
    than the nearest end are final: what "the nearest frontier" needs, at a fraction of the
    full search's cost. Raises ValueError for a start off the grid.
    """
    from skimage.graph import MCP_Geometric

    blocked = np.asarray(blocked, dtype=bool)
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < blocked.shape[0] and 0 <= c < blocked.shape[1]):
        raise ValueError(f"start cell {cell} is outside the {blocked.shape} grid")
    costs = np.where(blocked, np.inf, 1.0)
    costs[r, c] = 1.0
    mcp = MCP_Geometric(costs, fully_connected=True)
    end_cells = None
    if ends is not None:
        end_cells = np.argwhere(np.asarray(ends, dtype=bool) & ~blocked)
        if len(end_cells) == 0:
            out = np.full(blocked.shape, np.inf)
            out[r, c] = 0.0
            return out
    dist, _ = mcp.find_costs([(r, c)], None if end_cells is None else end_cells.tolist(),
                             find_all_ends=end_cells is None)
    return np.asarray(dist, dtype=np.float64)


def dilate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Binary dilation of ``mask`` by a disk (shifted ORs; no scipy needed)."""
    mask = np.asarray(mask, dtype=bool)
    if radius_cells <= 0:
        return mask.copy()
    r = int(np.floor(radius_cells))
    h, w = mask.shape
    padded = np.pad(mask, r, constant_values=False)
    out = np.zeros_like(mask)
    for dy, dx in disk_offsets(radius_cells):
        out |= padded[r + dy:r + dy + h, r + dx:r + dx + w]
    return out


def grow_within(mask: np.ndarray, allowed: np.ndarray, steps: int) -> np.ndarray:
    """``mask`` grown by ``steps`` 4-neighbour steps, each only into ``allowed`` cells: a
    geodesic dilation, which, unlike :func:`dilate`, does not reach across a wall one cell
    thick (or between two diagonal wall cells)."""
    out = np.asarray(mask, dtype=bool).copy()
    allowed = np.asarray(allowed, dtype=bool)
    for _ in range(max(int(steps), 0)):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = (grown & allowed) | out
    return out


class OccupancyGrid:
    """Log-odds occupancy on a growing 2-D grid."""

    def __init__(self, resolution: float = 0.1, origin: tuple[float, float] = (-5.0, -5.0),
                 shape: tuple[int, int] = (100, 100), cfg: GridConfig | None = None):
        if resolution <= 0:
            raise ValueError(f"grid resolution must be > 0, got {resolution}")
        if shape[0] <= 0 or shape[1] <= 0:
            raise ValueError(f"grid shape must be positive, got {shape}")
        self.cfg = cfg or GridConfig(resolution_m=resolution)
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.log_odds = np.zeros(shape, dtype=np.float32)
        self.observed = np.zeros(shape, dtype=bool)
        self.version = 0  # bumps on every change (planners use it to notice map updates)

    @classmethod
    def around(cls, x: float, y: float, cfg: GridConfig) -> "OccupancyGrid":
        """An empty grid centred on ``(x, y)`` with the configured initial extent."""
        h = cfg.initial_half_extent_m
        n = int(np.ceil(2 * h / cfg.resolution_m))
        return cls(cfg.resolution_m, (x - h, y - h), (n, n), cfg)

    # ---- geometry -----------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        return self.log_odds.shape  # type: ignore[return-value]

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """The (row, col) containing map point (x, y); may lie outside the bounds."""
        return (int(np.floor((y - self.origin[1]) / self.resolution)),
                int(np.floor((x - self.origin[0]) / self.resolution)))

    def world_to_cells(self, xy: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`world_to_cell`: ``(n, 2)`` xy -> ``(n, 2)`` int rows/cols."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        cols = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        rows = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([rows, cols], axis=1)

    def cell_to_world(self, row: int, col: int) -> tuple[float, float]:
        """The map (x, y) of a cell's centre."""
        return (self.origin[0] + (col + 0.5) * self.resolution,
                self.origin[1] + (row + 0.5) * self.resolution)

    def cells_to_world(self, cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        return np.stack([self.origin[0] + (cells[:, 1] + 0.5) * self.resolution,
                         self.origin[1] + (cells[:, 0] + 0.5) * self.resolution], axis=1)

    def in_bounds(self, row: int, col: int) -> bool:
        return 0 <= row < self.shape[0] and 0 <= col < self.shape[1]

    def seen(self, xy: np.ndarray) -> np.ndarray:
        """Per map point ``(n, 2)``: whether its cell has been observed (free or occupied);
        False off the grid."""
        rc = self.world_to_cells(xy)
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < self.shape[0]) & (rc[:, 1] >= 0) & \
            (rc[:, 1] < self.shape[1])
        out = np.zeros(len(rc), bool)
        out[inside] = self.observed[rc[inside, 0], rc[inside, 1]]
        return out

    def ensure_contains(self, x_min: float, y_min: float, x_max: float, y_max: float) -> bool:
        """Grow the grid (keeping cell alignment) so the box fits; True when it grew."""
        res, m = self.resolution, self.cfg.grow_margin_m
        ny, nx = self.shape
        x0, y0 = self.origin
        add_left = int(np.ceil((x0 - x_min + m) / res)) if x_min < x0 else 0
        add_bottom = int(np.ceil((y0 - y_min + m) / res)) if y_min < y0 else 0
        x1, y1 = x0 + nx * res, y0 + ny * res
        # world_to_cells' own rounding decides: a point a hair inside the top edge
        # (4.999999999999999 on a grid from -5 to 5) falls in the cell beyond it
        col_max = int(np.floor((x_max - x0) / res))
        row_max = int(np.floor((y_max - y0) / res))
        add_right = int(np.ceil((x_max - x1 + m) / res)) if x_max >= x1 or col_max >= nx else 0
        add_top = int(np.ceil((y_max - y1 + m) / res)) if y_max >= y1 or row_max >= ny else 0
        if not (add_left or add_bottom or add_right or add_top):
            return False
        pad = ((add_bottom, add_top), (add_left, add_right))
        self.log_odds = np.pad(self.log_odds, pad, constant_values=0.0)
        self.observed = np.pad(self.observed, pad, constant_values=False)
        self.origin = (x0 - add_left * res, y0 - add_bottom * res)
        self.version += 1
        return True

    # ---- state --------------------------------------------------------------------------------

    def occupied(self) -> np.ndarray:
        """Cells believed occupied."""
        return self.observed & (self.log_odds > 0)

    def free(self) -> np.ndarray:
        """Observed cells believed free."""
        return self.observed & (self.log_odds <= 0)

    def unknown(self) -> np.ndarray:
        return ~self.observed

    def inflated(self, radius: float, unknown_is_blocked: bool = False) -> np.ndarray:
        """Blocked cells for a robot of ``radius`` metres: obstacles dilated by the radius."""
        blocked = self.occupied()
        if unknown_is_blocked:
            blocked = blocked | ~self.observed
        return dilate(blocked, radius / self.resolution)

    # ---- updates ------------------------------------------------------------------------------

    def _apply(self, hit_flat: np.ndarray, miss_flat: np.ndarray) -> None:
        cfg = self.cfg
        lo = self.log_odds.reshape(-1)
        ob = self.observed.reshape(-1)
        miss_flat = np.setdiff1d(miss_flat, hit_flat, assume_unique=False)
        lo[miss_flat] -= cfg.miss_log_odds
        lo[hit_flat] += cfg.hit_log_odds
        np.clip(lo, -cfg.max_log_odds, cfg.max_log_odds, out=lo)
        ob[hit_flat] = True
        ob[miss_flat] = True
        self.version += 1

    def _flat(self, cells: np.ndarray) -> np.ndarray:
        """Sorted unique flat indices of cells inside the map (``np.unique``'s result, from
        a mask of the map: a frame's thousands of depth points sorted cost 2 ms a step)."""
        seen = np.zeros(self.shape[0] * self.shape[1], dtype=bool)
        seen[cells[:, 0] * self.shape[1] + cells[:, 1]] = True
        return np.flatnonzero(seen)

    def mark_obstacles(self, xy: np.ndarray) -> None:
        """Record obstacle hits at map points ``(n, 2)`` (e.g. known furniture in a test)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if xy.size == 0:
            return
        self.ensure_contains(*xy.min(0), *xy.max(0))
        self._apply(self._flat(self.world_to_cells(xy)), np.zeros(0, np.int64))

    def mark_free(self, xy: np.ndarray) -> None:
        """Record free-space observations at map points ``(n, 2)``."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if xy.size == 0:
            return
        self.ensure_contains(*xy.min(0), *xy.max(0))
        self._apply(np.zeros(0, np.int64), self._flat(self.world_to_cells(xy)))

    def carve_cells(self, origin_cell: tuple[int, int], end_cells: np.ndarray) -> np.ndarray:
        """Flat indices of the cells the rays from ``origin_cell`` to the end cells cross,
        the end cells themselves excluded (every ray's: a ray grazing another ray's obstacle
        hit does not erase it). Bresenham lines drawn by OpenCV: about 1 us per ray."""
        import cv2

        end = np.asarray(end_cells, dtype=np.int64).reshape(-1, 2)
        if end.size == 0:
            return np.zeros(0, np.int64)
        h, w = self.shape
        canvas = np.zeros((h, w), np.uint8)
        origin = (int(origin_cell[1]), int(origin_cell[0]))  # OpenCV points are (x=col, y=row)
        line = cv2.line
        for r, c in end.tolist():
            line(canvas, origin, (c, r), 1, 1, cv2.LINE_8)
        inside = (end[:, 0] >= 0) & (end[:, 0] < h) & (end[:, 1] >= 0) & (end[:, 1] < w)
        canvas[end[inside, 0], end[inside, 1]] = 0
        return np.flatnonzero(canvas).astype(np.int64)

    def integrate_depth(self, depth_m: np.ndarray, K: np.ndarray, T_map_camera: np.ndarray,
                        max_range: float | None = None, stride: int | None = None,
                        min_height: float | None = None, max_height: float | None = None,
                        ) -> int:
        """Fuse one metric depth image; returns the number of depth points used.

        ``depth_m`` (H, W) metres (0, NaN or inf = no data), ``K`` the 3x3 intrinsics,
        ``T_map_camera`` the 4x4 pose of the optical frame in the map.
        """
        cfg = self.cfg
        depth = np.asarray(depth_m, dtype=np.float32)
        if depth.ndim != 2:
            raise ValueError(f"depth image must be 2-D (H, W), got shape {depth.shape}")
        K = np.asarray(K, dtype=np.float64)
        T = np.asarray(T_map_camera, dtype=np.float64)
        if K.shape != (3, 3) or T.shape != (4, 4):
            raise ValueError(f"K must be 3x3 and T_map_camera 4x4, got {K.shape}, {T.shape}")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(T))):
            raise ValueError("K and T_map_camera must be finite")
        max_range = cfg.max_range_m if max_range is None else max_range
        stride = cfg.pixel_stride if stride is None else stride
        lo_h = cfg.obstacle_min_height_m if min_height is None else min_height
        hi_h = cfg.obstacle_max_height_m if max_height is None else max_height
        sub = depth[::stride, ::stride]
        vs, us = np.mgrid[0:depth.shape[0]:stride, 0:depth.shape[1]:stride]
        z = sub.reshape(-1).astype(np.float64)
        valid = np.isfinite(z) & (z > 0) & (z <= max_range)
        if not np.any(valid):
            return 0
        z = z[valid]
        u = us.reshape(-1)[valid].astype(np.float64)
        v = vs.reshape(-1)[valid].astype(np.float64)
        x = (u - K[0, 2]) * z / K[0, 0]
        y = (v - K[1, 2]) * z / K[1, 1]
        pts = T[:3, :3] @ np.stack([x, y, z]) + T[:3, 3:4]
        height = pts[2]
        obstacle = (height >= lo_h) & (height <= hi_h)
        floor = height < lo_h
        use = obstacle | floor
        if not np.any(use):
            return 0
        cam = T[:3, 3]
        xy = pts[:2, use].T
        self.ensure_contains(min(xy[:, 0].min(), cam[0]), min(xy[:, 1].min(), cam[1]),
                             max(xy[:, 0].max(), cam[0]), max(xy[:, 1].max(), cam[1]))
        cells = self.world_to_cells(xy)
        is_obs = obstacle[use]
        hit = self._flat(cells[is_obs]) if np.any(is_obs) else np.zeros(0, np.int64)
        floor_flat = self._flat(cells[~is_obs]) if np.any(~is_obs) else np.zeros(0, np.int64)
        ends = np.stack(np.divmod(self._flat(cells), self.shape[1]), axis=1)
        cam_cell = self.world_to_cell(cam[0], cam[1])
        carved = self.carve_cells(cam_cell, ends)
        self._apply(hit, np.union1d(carved, floor_flat))
        return int(use.sum())

    # ---- exploration ----------------------------------------------------------------------------

    def unknown_in_view(self, xy: tuple[float, float], heading: float, hfov: float,
                        max_range: float, rays: int = 32,
                        occupied: np.ndarray | None = None) -> int:
        """Unknown cells a camera at ``xy`` facing ``heading`` (rad) would see within
        ``hfov`` and ``max_range`` metres, counted along ``rays`` rays spread over the field of
        view (a sample: far from the camera the rays are more than a cell apart); each ray
        stops at the first occupied cell. Cells off the grid count as unknown. ``occupied``:
        :meth:`occupied` when the caller already has it (many views of one map)."""
        res = self.resolution
        ang = heading + np.linspace(-0.5 * hfov, 0.5 * hfov, max(2, int(rays)))
        steps = np.arange(0.5 * res, max_range, 0.5 * res)
        xs = xy[0] + np.cos(ang)[:, None] * steps[None, :]
        ys = xy[1] + np.sin(ang)[:, None] * steps[None, :]
        cells = self.world_to_cells(np.stack([xs.ravel(), ys.ravel()], axis=1)
                                    ).reshape(len(ang), len(steps), 2)
        h, w = self.shape
        inside = ((cells[..., 0] >= 0) & (cells[..., 0] < h) &
                  (cells[..., 1] >= 0) & (cells[..., 1] < w))
        rc = np.where(inside[..., None], cells, 0)
        occ = (self.occupied() if occupied is None else occupied)[rc[..., 0], rc[..., 1]] & inside
        unk = ~self.observed[rc[..., 0], rc[..., 1]] | ~inside
        before = np.cumsum(occ, axis=1) == 0   # samples before the ray's first obstacle
        seen = cells[before & unk]
        return int(len(np.unique(seen, axis=0))) if len(seen) else 0

    def frontier_mask(self) -> np.ndarray:
        """Free cells with at least one 4-neighbour that is unknown (or off the grid)."""
        free = self.free()
        unk = np.pad(~self.observed, 1, constant_values=True)
        near_unknown = (unk[:-2, 1:-1] | unk[2:, 1:-1] | unk[1:-1, :-2] | unk[1:-1, 2:])
        return free & near_unknown

    def frontiers(self, min_cells: int = 1) -> list[Frontier]:
        """Frontier clusters (8-connected), largest first."""
        mask = self.frontier_mask()
        rows, cols = np.nonzero(mask)
        remaining = set(zip(rows.tolist(), cols.tolist()))
        clusters: list[Frontier] = []
        while remaining:
            seed = remaining.pop()
            queue = deque([seed])
            members = [seed]
            while queue:
                r, c = queue.popleft()
                for dr in (-1, 0, 1):
                    for dc in (-1, 0, 1):
                        nb = (r + dr, c + dc)
                        if nb in remaining:
                            remaining.remove(nb)
                            queue.append(nb)
                            members.append(nb)
            if len(members) >= min_cells:
                cells = np.array(members, dtype=np.int64)
                cx, cy = self.cells_to_world(cells).mean(axis=0)
                clusters.append(Frontier(cells, (float(cx), float(cy))))
        clusters.sort(key=lambda f: -f.size)
        return clusters
