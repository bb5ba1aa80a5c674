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

The goal image's other objects say the same in words: a sink with a toilet 1.5 m to its left
is not the sink of a kitchen. Each object the detector found in the goal image (category and
box, :class:`GoalContextObject`) is placed by the goal image's depth, and
:func:`context_share` says how many of them stand near an IKG node of their category with the
goal at a node (the best heading): the context test (``decision.goal_min_context``).

The goal image is assumed taken by the robot's own camera (the same height and tilt; the
navigator takes them from its first camera pose), as the simulator's goal images are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from dgn_ros.core.config import GridConfig
from dgn_ros.core.occupancy import OccupancyGrid


@dataclass
class GoalContextObject:
    """Another object the detector found in the goal image: its category and where it is
    (box, x_min, y_min, x_max, y_max in pixels, and optionally its mask)."""

    category: str
    box_xyxy: tuple[float, float, float, float]
    mask: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.category, str) or not self.category:
            raise ValueError("a goal context object needs a category name")
        self.box_xyxy = _box(self.box_xyxy, "goal context box")
        if self.mask is not None:
            self.mask = np.asarray(self.mask, dtype=bool)


def _box(box_xyxy, what: str) -> tuple[float, float, float, float]:
    if len(box_xyxy) != 4:
        raise ValueError(f"{what} must be (x_min, y_min, x_max, y_max), got {box_xyxy}")
    return tuple(float(v) for v in box_xyxy)


@dataclass
class GoalImageGeometry:
    """The goal image's aligned depth (metres, 0 or NaN: none), its intrinsics and where the
    goal is in it (its box, x_min, y_min, x_max, y_max in pixels, and optionally its mask),
    and the other objects detected in it (``context``)."""

    depth_m: np.ndarray
    K: np.ndarray
    box_xyxy: tuple[float, float, float, float]
    mask: np.ndarray | None = None
    context: tuple[GoalContextObject, ...] = ()

    def __post_init__(self) -> None:
        self.depth_m = np.asarray(self.depth_m, dtype=np.float32)
        self.K = np.asarray(self.K, dtype=np.float64)
        if self.depth_m.ndim != 2:
            raise ValueError(f"goal depth must be 2-D (H, W), got shape {self.depth_m.shape}")
        if self.K.shape != (3, 3) or not np.all(np.isfinite(self.K)) or self.K[0, 0] <= 0:
            raise ValueError(f"goal intrinsics must be a finite 3x3 K with fx > 0, got {self.K}")
        self.box_xyxy = _box(self.box_xyxy, "goal box")
        if self.mask is not None:
            self.mask = np.asarray(self.mask, dtype=bool)
            if self.mask.shape != self.depth_m.shape:
                self.mask = None   # a mask of another image: the box alone says where
        self.context = tuple(self.context)
        for obj in self.context:
            if not isinstance(obj, GoalContextObject):
                raise ValueError(f"goal context entries must be GoalContextObject, got "
                                 f"{type(obj).__name__}")
            if obj.mask is not None and obj.mask.shape != self.depth_m.shape:
                obj.mask = None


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
    #: the goal image's other objects placed by its depth: categories and centres (metres,
    #: the same frame), within the grid's range
    context_categories: tuple[str, ...] = ()
    context_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    #: ... and how much each counts in :func:`context_share`: its size in the goal image
    #: (the largest 5th-95th percentile spread of its points) over CONTEXT_FULL_SIZE_M, at
    #: most 1; empty: 1 each
    context_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))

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
    thinned to at most ``max_free_cells`` (evenly), which keeps :func:`scan_fit` fast. The
    goal image's other objects (``geometry.context``) are placed the same way, those with at
    least 5 valid depth pixels within ``grid_cfg.max_range_m`` of the camera, each weighted
    by its size (:data:`CONTEXT_FULL_SIZE_M`)."""
    depth = np.where(np.isfinite(geometry.depth_m) & (geometry.depth_m > 0),
                     geometry.depth_m, 0.0).astype(np.float32)
    K = geometry.K
    T = _level_camera(np.asarray(R_mount, dtype=np.float64), height_m)
    pts = _lifted_pixels(depth, K, T, geometry.box_xyxy, geometry.mask)
    if pts is None:
        return None
    target = np.median(pts[:2], axis=1)
    lo, hi = np.percentile(pts[:2], [5, 95], axis=1)
    extent = float(np.max(hi - lo))
    categories, centres, weights = [], [], []
    for obj in geometry.context:
        seen = _lifted_pixels(depth, K, T, obj.box_xyxy, obj.mask, min_pixels=5)
        if seen is None:
            continue
        centre = np.median(seen[:2], axis=1)
        if np.hypot(*(centre - T[:2, 3])) <= grid_cfg.max_range_m:
            lo, hi = np.percentile(seen, [5, 95], axis=1)
            size = float(np.max(hi - lo))
            if obj.mask is None or not obj.mask.any():
                size *= 2.0     # the points are of the box's central half
            categories.append(obj.category)
            centres.append(centre)
            weights.append(min(1.0, max(size, 0.05) / CONTEXT_FULL_SIZE_M))

    half = grid_cfg.max_range_m + grid_cfg.resolution_m
    n = int(math.ceil(2 * half / grid_cfg.resolution_m))
    local = OccupancyGrid(grid_cfg.resolution_m, (-half, -half), (n, n), grid_cfg)
    local.integrate_depth(depth, K, T, stride=max(1, grid_cfg.pixel_stride // 2))
    occupied = local.cells_to_world(np.argwhere(local.occupied()))
    free = local.cells_to_world(np.argwhere(local.free()))
    if len(free) > max_free_cells:
        free = free[np.linspace(0, len(free) - 1, max_free_cells).astype(np.int64)]
    return GoalScan(occupied.astype(np.float64), free.astype(np.float64),
                    target.astype(np.float64), extent, tuple(categories),
                    np.asarray(centres, np.float64).reshape(-1, 2),
                    np.asarray(weights, np.float64))


def _lifted_pixels(depth: np.ndarray, K: np.ndarray, T: np.ndarray,
                   box_xyxy: tuple[float, float, float, float], mask: np.ndarray | None,
                   min_pixels: int = 1) -> np.ndarray | None:
    """The valid depth pixels of an object (its mask, else its box's central half) in the
    level frame ``T``: ``(3, n)``, or None with fewer than ``min_pixels`` of them."""
    h, w = depth.shape
    if mask is not None and mask.any():
        vs, us = np.nonzero(mask)
    else:
        x0, y0, x1, y1 = box_xyxy
        cx, cy, hw, hh = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.25 * (x1 - x0), 0.25 * (y1 - y0)
        r0, r1 = max(int(cy - hh), 0), min(int(math.ceil(cy + hh)) + 1, h)
        c0, c1 = max(int(cx - hw), 0), min(int(math.ceil(cx + hw)) + 1, w)
        vs, us = np.mgrid[r0:r1, c0:c1]
        vs, us = vs.reshape(-1), us.reshape(-1)
    z = depth[vs, us]
    valid = z > 0
    if int(valid.sum()) < max(1, min_pixels):
        return None
    z, u, v = z[valid].astype(np.float64), us[valid].astype(np.float64), vs[valid].astype(
        np.float64)
    cam = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z])
    return T[:3, :3] @ cam + T[:3, 3:4]


@dataclass
class ContextAnchors:
    """IKG nodes that the goal scan's context objects may land on: for each anchor, the index
    of its context object in the scan and its position (metres, map frame)."""

    index: np.ndarray   # (M,) int
    xy: np.ndarray      # (M, 2)

    @property
    def empty(self) -> bool:
        return len(self.index) == 0


def context_anchors(scan: GoalScan, nodes: Iterable[tuple[str, Iterable[float]]]
                    ) -> ContextAnchors:
    """The anchors of ``scan``'s context objects among ``nodes`` (category, position): every
    node of a category the goal image shows is an anchor of each context object of it."""
    by_category: dict[str, list[int]] = {}
    for k, category in enumerate(scan.context_categories):
        by_category.setdefault(category, []).append(k)
    index, xy = [], []
    for category, position in nodes:
        for k in by_category.get(category, ()):
            p = tuple(position)
            index.append(k)
            xy.append((float(p[0]), float(p[1])))
    return ContextAnchors(np.asarray(index, np.int64), np.asarray(xy, np.float64).reshape(-1, 2))


#: A context object this large (metres) or larger counts fully in :func:`context_share`; a
#: smaller one in proportion. The robot misses small things (a pen, a key chain, an alarm
#: clock on a dresser: a few pixels from across a room), so the true goal's company is found
#: short of them, and a copy's lack of them says little; a toilet or a bed is seldom missed.
CONTEXT_FULL_SIZE_M = 0.5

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


def _context_found(where: np.ndarray, anchors: ContextAnchors, n_context: int,
                   sigma_m: float) -> np.ndarray:
    """Per context object, exp(-d^2 / 2 sigma^2), d from where it would stand (``where``, one
    row per anchor) to its nearest anchor; 0 for an object with no anchor."""
    d2 = ((where - anchors.xy) ** 2).sum(axis=1)
    nearest = np.full(n_context, np.inf)
    np.minimum.at(nearest, anchors.index, d2)
    return np.exp(-nearest / (2.0 * sigma_m ** 2))


def context_share(scan: GoalScan, anchors: ContextAnchors, position_xy: tuple[float, float],
                  observed: Callable[[np.ndarray], np.ndarray] | None = None,
                  yaw_step_deg: float = 5.0, sigma_m: float = 0.5) -> float | None:
    """The share of the goal image's context objects found where it shows them with the goal
    at ``position_xy``, over the headings of the goal camera every ``yaw_step_deg``: found
    is exp(-d^2 / 2 ``sigma_m``^2), d the distance from where the object would stand to its
    nearest anchor (an IKG node of its category), and each object weighs by its size
    (``GoalScan.context_weights``, :data:`CONTEXT_FULL_SIZE_M`).

    Only what the robot has looked at counts against a place: with ``observed`` (map xy
    ``(n, 2)`` -> bool, the map has seen that cell) an object missing where the map has not
    seen is left out of that heading's share, and a heading at which less than half the
    company's weight stands on seen cells (or is found) is not judged. The share is the best
    over judged headings, in [0, 1]; None when no heading is judged (the robot has not looked
    round the place yet) or the goal image shows no context object."""
    n_context = len(scan.context_xy)
    if n_context == 0:
        return None
    weights = scan.context_weights if len(scan.context_weights) == n_context else \
        np.ones(n_context)
    total = float(weights.sum())
    rel_all = scan.context_xy - scan.target_xy
    rel = rel_all[anchors.index]
    p = np.asarray(position_xy, dtype=np.float64)
    best: float | None = None
    for a in np.deg2rad(np.arange(0.0, 360.0, yaw_step_deg)):
        c, s = math.cos(a), math.sin(a)
        R_T = np.array([[c, s], [-s, c]])
        found = np.zeros(n_context) if anchors.empty else \
            _context_found(rel @ R_T + p, anchors, n_context, sigma_m)
        counted = np.ones(n_context, bool) if observed is None else \
            np.asarray(observed(rel_all @ R_T + p), bool) | (found > 0.5)
        weight = float(weights[counted].sum())
        if weight < 0.5 * total - 1e-9:
            continue
        share = float((weights * found)[counted].sum()) / max(weight, 1e-9)
        best = share if best is None else max(best, share)
    return best
