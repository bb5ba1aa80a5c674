"""From a depth image and a detection box to a 3-D point in the map frame.

Depth arrives as ROS ``16UC1`` (millimetres; TUM files use 1/5000 m, so the scale is a
parameter) or ``32FC1`` (metres). Zero, NaN, infinite and out-of-range values are invalid and
never enter a statistic. The instance's depth is the median of the valid pixels of its mask, or
of the central part of its box (the borders of a box are mostly background), which survives
holes and edge bleeding that a mean does not. Back-projection uses the pinhole intrinsics and
the camera optical frame of REP 103 (z forward, x right, y down); the result is moved to the map
frame (x forward, y left, z up) with ``T_map_camera``, the 4×4 pose of the optical frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


class DepthImageError(ValueError):
    """A depth image of an unusable type or shape."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels (``sensor_msgs/CameraInfo`` K), no distortion (aligned)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if self.fx <= 0 or self.fy <= 0 or self.width <= 0 or self.height <= 0:
            raise ValueError(f"camera intrinsics need fx, fy, width, height > 0: {self}")

    @classmethod
    def from_k(cls, k: Sequence[float], width: int, height: int) -> "CameraIntrinsics":
        """From the row-major 3×3 ``K`` of a CameraInfo message."""
        if len(k) != 9:
            raise ValueError(f"camera_info K must have 9 entries, got {len(k)}")
        return cls(float(k[0]), float(k[4]), float(k[2]), float(k[5]), int(width), int(height))

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> "CameraIntrinsics":
        """Square pixels, principal point at the centre, horizontal field of view given."""
        f = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
        return cls(f, f, width / 2.0, height / 2.0, width, height)

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)


#: Rotation taking optical-frame vectors (z fwd, x right, y down) to body (x fwd, y left, z up).
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def depth_to_metres(depth: np.ndarray, encoding: str | None = None, mm_scale: float = 0.001,
                    min_m: float = 0.1, max_m: float = 10.0) -> np.ndarray:
    """Float32 metres with NaN where invalid (zero, NaN, inf, outside [min_m, max_m]).

    ``encoding`` is ``"16UC1"`` (integer units × ``mm_scale`` metres, 0.001 for millimetres)
    or ``"32FC1"`` (metres); None infers it from the dtype.
    """
    arr = np.asarray(depth)
    if arr.ndim != 2:
        raise DepthImageError(f"depth image must be (H, W), got shape {arr.shape}")
    if encoding is None:
        encoding = "16UC1" if arr.dtype == np.uint16 else "32FC1" if arr.dtype in (
            np.float32, np.float64) else None
        if encoding is None:
            raise DepthImageError(f"depth dtype {arr.dtype}: expected uint16 (16UC1, mm) or "
                                  "float32 (32FC1, m)")
    if encoding in ("16UC1", "mono16"):
        if arr.dtype != np.uint16:
            raise DepthImageError(f"depth encoding 16UC1 needs uint16 data, got {arr.dtype}")
        metres = arr.astype(np.float32) * np.float32(mm_scale)
        metres[arr == 0] = np.nan
    elif encoding == "32FC1":
        if arr.dtype not in (np.float32, np.float64):
            raise DepthImageError(f"depth encoding 32FC1 needs float data, got {arr.dtype}")
        metres = arr.astype(np.float32, copy=True)
    else:
        raise DepthImageError(f"depth encoding {encoding!r}: expected 16UC1 or 32FC1")
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(metres) | (metres < min_m) | (metres > max_m)
    metres[bad] = np.nan
    return metres


def robust_depth(depth_m: np.ndarray, box_xyxy: Sequence[float], mask: np.ndarray | None = None,
                 central_fraction: float = 0.5, min_valid: int = 10) -> float | None:
    """Median valid depth of the instance (mask pixels, else the box's central region).

    ``central_fraction`` is the side length of the central region relative to the box. None when
    fewer than ``min_valid`` valid pixels remain (a hole, a window, out of range).
    """
    h, w = depth_m.shape
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    if mask is not None:
        if mask.shape != depth_m.shape:
            raise DepthImageError(f"mask shape {mask.shape} differs from depth {depth_m.shape}")
        values = depth_m[mask.astype(bool)]
    else:
        cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        hw, hh = (x1 - x0) * central_fraction / 2.0, (y1 - y0) * central_fraction / 2.0
        c0, c1 = int(np.clip(np.floor(cx - hw), 0, w)), int(np.clip(np.ceil(cx + hw), 0, w))
        r0, r1 = int(np.clip(np.floor(cy - hh), 0, h)), int(np.clip(np.ceil(cy + hh), 0, h))
        values = depth_m[r0:r1, c0:c1].ravel()
    values = values[np.isfinite(values)]
    if values.size < min_valid:
        return None
    return float(np.median(values))


def mask_points(depth_m: np.ndarray, mask: np.ndarray, intr: CameraIntrinsics,
                t_map_camera: np.ndarray, stride: int = 2, trim: float = 0.02) -> np.ndarray:
    """Map-frame ``(n, 3)`` points of a mask's pixels with valid depth: every ``stride``-th
    row and column, the nearest and farthest ``trim`` of the depths left out (a mask's edge
    takes depth from what lies before and behind the object). Empty without valid pixels."""
    if mask.shape != depth_m.shape:
        raise DepthImageError(f"mask shape {mask.shape} differs from depth {depth_m.shape}")
    sub = np.zeros_like(mask, dtype=bool)
    sub[::stride, ::stride] = mask[::stride, ::stride].astype(bool)
    ys, xs = np.nonzero(sub)
    z = depth_m[ys, xs].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    ys, xs, z = ys[ok], xs[ok], z[ok]
    if z.size == 0:
        return np.zeros((0, 3))
    if trim > 0 and z.size >= 10:
        lo, hi = np.quantile(z, [trim, 1.0 - trim])
        keep = (z >= lo) & (z <= hi)
        ys, xs, z = ys[keep], xs[keep], z[keep]
    pts = np.stack([(xs + 0.5 - intr.cx) * z / intr.fx, (ys + 0.5 - intr.cy) * z / intr.fy, z],
                   axis=1)
    t = np.asarray(t_map_camera, np.float64)
    return pts @ t[:3, :3].T + t[:3, 3]


def backproject(u: float, v: float, z: float, intr: CameraIntrinsics) -> np.ndarray:
    """Pixel (u, v) at depth z (metres along the optical axis) → (3,) point in the optical frame."""
    return np.array([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], np.float64)


def pose_matrix(position: Sequence[float], quaternion_xyzw: Sequence[float]) -> np.ndarray:
    """4×4 homogeneous transform from a translation and a quaternion (x, y, z, w), normalised
    (:func:`dgn_ros.core.transform_buffer.transform_matrix`; ValueError for a zero-length
    quaternion or a non-finite value)."""
    from dgn_ros.core.transform_buffer import transform_matrix

    return transform_matrix(position, quaternion_xyzw)


def camera_pose_in_map(x: float, y: float, yaw: float, height: float = 0.0,
                       pitch: float = 0.0) -> np.ndarray:
    """T_map_camera for a camera at (x, y, height) with heading yaw and pitch (down positive),
    composed with the body→optical rotation: the usual case of a robot on the floor."""
    cy_, sy_ = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    r_yaw = np.array([[cy_, -sy_, 0], [sy_, cy_, 0], [0, 0, 1]])
    r_pitch = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    t = np.eye(4)
    t[:3, :3] = r_yaw @ r_pitch @ R_BODY_OPTICAL
    t[:3, 3] = [x, y, height]
    return t


def to_map(point_optical: np.ndarray, t_map_camera: np.ndarray) -> np.ndarray:
    """Transform a (3,) optical-frame point with the 4×4 pose of the optical frame in the map."""
    t = np.asarray(t_map_camera, np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"T_map_camera must be 4x4, got {t.shape}")
    return t[:3, :3] @ point_optical + t[:3, 3]
