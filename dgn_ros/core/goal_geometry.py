"""Where the goal image was taken, told by its depth: copies of one asset told apart by place.

Four chairs of one asset round one table look alike: same keypoints, same colours, and the ring
of table and chairs round each in the goal image is much the same too (``goal_min_surround``
passes for all of them). What differs is the room round each: the wall 1.2 m behind one, the
sofa beside another. The goal image's depth holds that layout. It is laid flat into a small
occupancy grid of its own (the same depth-to-grid rule as the robot's map,
:meth:`~dgn_ros.core.occupancy.OccupancyGrid.integrate_depth`), the goal at its centre; for a
goal-category node of the IKG the goal scan is then placed on the robot's map with the goal on
the node, over headings and small shifts (the node's position is the centroid of what the robot
saw of it, not the goal image's), and :func:`scan_fit` scores the best placement: obstacles of
the goal image that land on the map's obstacles, less those that land in space the map knows to
be free, less free space of the goal image that the map holds occupied. Before this test 11 of
the 33 DGN failures on dev-B were a Done at a chair 1.1 to 3.2 m from the goal chair: a copy,
confirmed; with it 9 of them found the goal chair.

The goal image is assumed taken by the robot's own camera (the same height and tilt; the
navigator takes them from its first camera pose), as the simulator's goal images are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dgn_ros.core.config import GridConfig
from dgn_ros.core.occupancy import OccupancyGrid


@dataclass
class GoalImageGeometry:
    """The goal image's aligned depth (metres, 0 or NaN: none), its intrinsics and where the
    goal is in it (its box, x_min, y_min, x_max, y_max in pixels, and optionally its mask)."""

    depth_m: np.ndarray
    K: np.ndarray
    box_xyxy: tuple[float, float, float, float]
    mask: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.depth_m = np.asarray(self.depth_m, dtype=np.float32)
        self.K = np.asarray(self.K, dtype=np.float64)
        if self.depth_m.ndim != 2:
            raise ValueError(f"goal depth must be 2-D (H, W), got shape {self.depth_m.shape}")
        if self.K.shape != (3, 3) or not np.all(np.isfinite(self.K)) or self.K[0, 0] <= 0:
            raise ValueError(f"goal intrinsics must be a finite 3x3 K with fx > 0, got {self.K}")
        if len(self.box_xyxy) != 4:
            raise ValueError(f"goal box must be (x_min, y_min, x_max, y_max), got "
                             f"{self.box_xyxy}")
        self.box_xyxy = tuple(float(v) for v in self.box_xyxy)
        if self.mask is not None:
            self.mask = np.asarray(self.mask, dtype=bool)
            if self.mask.shape != self.depth_m.shape:
                self.mask = None   # a mask of another image: the box alone says where


@dataclass
class GoalScan:
    """The goal image's layout, flat: occupied and free cell centres (metres) and the goal's
    centre, in a level frame at the goal camera (x forward, y left)."""

    occupied_xy: np.ndarray
    free_xy: np.ndarray
    target_xy: np.ndarray
    #: how far the goal's visible part spreads (metres, 5th to 95th percentile, the larger of
    #: its forward and sideways spreads): a bed's centroid seen from 1 m is not its node's
    target_extent_m: float = 0.0

    @property
    def size(self) -> int:
        return int(len(self.occupied_xy))


def _level_camera(R_mount: np.ndarray, height_m: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R_mount
    T[2, 3] = height_m
    return T


def goal_scan(geometry: GoalImageGeometry, R_mount: np.ndarray, height_m: float,
              grid_cfg: GridConfig, max_free_cells: int = 400) -> GoalScan | None:
    """The goal image laid flat (see the module docstring).

    ``R_mount``: the camera's optical-frame rotation in a level frame that faces along +x (the
    robot's camera rotation with the robot's yaw taken out), ``height_m`` its height over the
    floor. The goal's centre is the median of its valid depth pixels (mask, else the box's
    central half) back-projected. None when the goal has no valid depth. The free cells are
    thinned to at most ``max_free_cells`` (evenly), which keeps :func:`scan_fit` fast."""
    depth = np.where(np.isfinite(geometry.depth_m) & (geometry.depth_m > 0),
                     geometry.depth_m, 0.0).astype(np.float32)
    K = geometry.K
    h, w = depth.shape
    x0, y0, x1, y1 = geometry.box_xyxy
    if geometry.mask is not None and geometry.mask.any():
        vs, us = np.nonzero(geometry.mask)
    else:
        cx, cy, hw, hh = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.25 * (x1 - x0), 0.25 * (y1 - y0)
        r0, r1 = max(int(cy - hh), 0), min(int(math.ceil(cy + hh)) + 1, h)
        c0, c1 = max(int(cx - hw), 0), min(int(math.ceil(cx + hw)) + 1, w)
        vs, us = np.mgrid[r0:r1, c0:c1]
        vs, us = vs.reshape(-1), us.reshape(-1)
    z = depth[vs, us]
    valid = z > 0
    if not np.any(valid):
        return None
    z, u, v = z[valid].astype(np.float64), us[valid].astype(np.float64), vs[valid].astype(
        np.float64)
    cam = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z])
    T = _level_camera(np.asarray(R_mount, dtype=np.float64), height_m)
    pts = T[:3, :3] @ cam + T[:3, 3:4]
    target = np.median(pts[:2], axis=1)
    lo, hi = np.percentile(pts[:2], [5, 95], axis=1)
    extent = float(np.max(hi - lo))

    half = grid_cfg.max_range_m + grid_cfg.resolution_m
    n = int(math.ceil(2 * half / grid_cfg.resolution_m))
    local = OccupancyGrid(grid_cfg.resolution_m, (-half, -half), (n, n), grid_cfg)
    local.integrate_depth(depth, K, T, stride=max(1, grid_cfg.pixel_stride // 2))
    occupied = local.cells_to_world(np.argwhere(local.occupied()))
    free = local.cells_to_world(np.argwhere(local.free()))
    if len(free) > max_free_cells:
        free = free[np.linspace(0, len(free) - 1, max_free_cells).astype(np.int64)]
    return GoalScan(occupied.astype(np.float64), free.astype(np.float64),
                    target.astype(np.float64), extent)


#: map cells of padding round MapLayers' code array: scan_fit's shifts (up to this many cells)
#: never leave it, and a point beyond the map is parked in it
_PAD = 8
_NEAR, _CLEAR, _OCCUPIED = 1, 2, 4


class MapLayers:
    """What :func:`scan_fit` reads from the robot's map, computed once per map version: one
    padded code array (bit 0: on or near a mapped obstacle, within ``near_m``; bit 1: space the
    map knows to be free, clear of obstacles; bit 2: occupied), read by flat index."""

    def __init__(self, grid: OccupancyGrid, near_m: float = 0.15):
        import cv2

        self.grid = grid
        self.version = grid.version
        occupied = grid.occupied()
        observed = grid.observed
        self.known_cells = int(observed.sum())
        dist = cv2.distanceTransform((~occupied).astype(np.uint8), cv2.DIST_L2, 3)
        dist = dist * grid.resolution
        code = np.zeros(occupied.shape, np.uint8)
        code[observed & (dist <= near_m)] |= _NEAR
        code[grid.free() & (dist > near_m + grid.resolution)] |= _CLEAR
        code[occupied] |= _OCCUPIED
        p = 2 * _PAD + 1
        self.code = np.pad(code, p).reshape(-1)
        self.shape = occupied.shape
        self.padded_width = occupied.shape[1] + 2 * p
        self.pad = p

    def flat(self, cells: np.ndarray) -> np.ndarray:
        """Flat indices into ``code`` of map cells ``(n, 2)``; cells off the map go to a
        padding cell whose shifts all stay in the padding."""
        h, w = self.shape
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < h) & (cells[:, 1] >= 0) & (cells[:, 1] < w)
        rows = np.where(inside, cells[:, 0] + self.pad, _PAD)
        cols = np.where(inside, cells[:, 1] + self.pad, _PAD)
        return rows * self.padded_width + cols


def scan_fit(layers: MapLayers, scan: GoalScan, position_xy: tuple[float, float],
             yaw_step_deg: float = 5.0, search_m: float = 0.3,
             free_weight: float = 0.5) -> float:
    """How well the goal image's layout fits the robot's map with the goal at
    ``position_xy``: the best, over headings every ``yaw_step_deg`` and shifts of up to
    ``search_m`` (in map cells), of (obstacles on obstacles - obstacles in clear free space -
    ``free_weight`` x free space on obstacles) / obstacles in the goal scan. Unmapped cells
    count neither way, so a node whose surroundings the robot has not seen scores low rather
    than wrong. In [-1.5, 1]; 0 for an empty scan."""
    if scan.size == 0:
        return 0.0
    grid = layers.grid
    k = min(int(round(search_m / grid.resolution)), _PAD)
    di, dj = np.mgrid[-k:k + 1, -k:k + 1]
    shifts = (di * layers.padded_width + dj).reshape(-1, 1)                 # (S, 1)
    occ_rel = scan.occupied_xy - scan.target_xy
    free_rel = scan.free_xy - scan.target_xy
    p = np.asarray(position_xy, dtype=np.float64)
    code = layers.code
    best = -np.inf
    for a in np.deg2rad(np.arange(0.0, 360.0, yaw_step_deg)):
        c, s = math.cos(a), math.sin(a)
        R = np.array([[c, -s], [s, c]])
        o = code[layers.flat(grid.world_to_cells(occ_rel @ R.T + p))[None, :] + shifts]
        f = code[layers.flat(grid.world_to_cells(free_rel @ R.T + p))[None, :] + shifts]
        hit = (o & _NEAR).sum(axis=1, dtype=np.int32)
        miss = (o & _CLEAR).sum(axis=1, dtype=np.int32) // _CLEAR
        clash = (f & _OCCUPIED).sum(axis=1, dtype=np.int32) // _OCCUPIED
        best = max(best, float((hit - miss - free_weight * clash).max()))
    return best / scan.size
