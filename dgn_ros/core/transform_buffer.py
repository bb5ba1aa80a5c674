"""A tf2-style transform tree with time history, in plain Python (no rclpy, no tf2).

tf2 is not on PyPI (DESIGN.md §3), but a robot's poses travel on ``/tf`` and ``/tf_static``
(REP 105: ``map → odom → base_link → camera_link → camera_color_optical_frame``). The nodes
fill a :class:`TransformBuffer` from those topics (``dgn_ros.nodes.tf_io``) and look up the
camera and base poses of a frame at its stamp, as ``tf2_ros.Buffer.lookup_transform`` would.

Semantics follow tf2: every frame has one parent; ``lookup(target, source, t)`` is the
transform that maps points in ``source`` to ``target`` (``T_target_source``); dynamic edges
are interpolated linearly (translation) and by slerp (rotation) between the two samples around
``t``; static edges hold at every time; ``t`` None asks for the latest time at which the whole
chain is known; a leading "/" of a frame id is dropped, as tf2 does ("/map" is "map"). One
addition for sensor pipelines: a ``tolerance_ns`` lets a stamp fall just
outside an edge's history (an image stamped a few ms after the last odometry sample), in which
case the nearest sample is held; beyond it the lookup fails with an :class:`ExtrapolationError`
that says how old the newest transform is.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np


class TransformError(LookupError):
    """Base class of lookup failures; the message names the frames and times involved."""


class FrameNotFoundError(TransformError):
    """A frame was never received."""


class ConnectivityError(TransformError):
    """Both frames are known but no chain of transforms joins them."""


class ExtrapolationError(TransformError):
    """The chain is known, but not at the asked time (too old or not yet received)."""


def quaternion_to_matrix(q) -> np.ndarray:
    """3x3 rotation of a quaternion (x, y, z, w); it is normalised first."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion ({x}, {y}, {z}, {w}) has no direction (norm {n:g})")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w), w ≥ 0, of a 3x3 rotation (Shepperd's method)."""
    R = np.asarray(R, float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical interpolation between unit quaternions, the short way round."""
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly equal: linear is exact enough and avoids 0/0
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = math.acos(min(1.0, dot))
    s = math.sin(theta)
    return (math.sin((1 - u) * theta) * q0 + math.sin(u * theta) * q1) / s


def _frame_id(name: str) -> str:
    return name[1:] if name.startswith("/") else name


def transform_matrix(translation, rotation_xyzw) -> np.ndarray:
    """4x4 homogeneous transform from a translation and a quaternion (x, y, z, w)."""
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(rotation_xyzw)
    T[:3, 3] = [float(v) for v in translation]
    if not np.isfinite(T).all():
        raise ValueError(f"translation {tuple(translation)} is not finite")
    return T


@dataclass
class _Edge:
    """The history of one child frame's transform in its parent."""

    parent: str
    static: bool
    stamps: list[int] = field(default_factory=list)  # sorted, ns
    translations: list[np.ndarray] = field(default_factory=list)
    rotations: list[np.ndarray] = field(default_factory=list)  # unit quaternions xyzw

    def insert(self, stamp_ns: int, t: np.ndarray, q: np.ndarray, cache_ns: int) -> None:
        if self.static:
            self.stamps, self.translations, self.rotations = [stamp_ns], [t], [q]
            return
        i = bisect.bisect_left(self.stamps, stamp_ns)
        if i < len(self.stamps) and self.stamps[i] == stamp_ns:  # a repeat replaces
            self.translations[i], self.rotations[i] = t, q
        else:
            self.stamps.insert(i, stamp_ns)
            self.translations.insert(i, t)
            self.rotations.insert(i, q)
        cut = bisect.bisect_left(self.stamps, self.stamps[-1] - cache_ns)
        if cut:
            del self.stamps[:cut], self.translations[:cut], self.rotations[:cut]

    def at(self, stamp_ns: int | None, tolerance_ns: int, child: str) -> np.ndarray:
        if self.static or stamp_ns is None:
            return transform_matrix(self.translations[-1], self.rotations[-1])
        first, last = self.stamps[0], self.stamps[-1]
        if stamp_ns > last or stamp_ns < first:
            gap = stamp_ns - last if stamp_ns > last else first - stamp_ns
            if gap > tolerance_ns:
                when = "newest" if stamp_ns > last else "oldest"
                raise ExtrapolationError(
                    f"{self.parent} → {child} at {stamp_ns / 1e9:.3f} s: the {when} transform "
                    f"is from {(last if stamp_ns > last else first) / 1e9:.3f} s, "
                    f"{gap / 1e9:.3f} s away (tolerance {tolerance_ns / 1e9:g} s)")
            k = -1 if stamp_ns > last else 0
            return transform_matrix(self.translations[k], self.rotations[k])
        i = bisect.bisect_left(self.stamps, stamp_ns)
        if self.stamps[i] == stamp_ns:
            return transform_matrix(self.translations[i], self.rotations[i])
        s0, s1 = self.stamps[i - 1], self.stamps[i]
        u = (stamp_ns - s0) / (s1 - s0)
        t = self.translations[i - 1] + u * (self.translations[i] - self.translations[i - 1])
        return transform_matrix(t, slerp(self.rotations[i - 1], self.rotations[i], u))


class TransformBuffer:
    """Transforms by child frame, each with ``cache_s`` of history (tf2's default is 10 s)."""

    def __init__(self, cache_s: float = 10.0):
        if not cache_s > 0:
            raise ValueError(f"cache_s must be > 0, got {cache_s}")
        self.cache_ns = int(cache_s * 1e9)
        self._edges: dict[str, _Edge] = {}

    @property
    def frames(self) -> set[str]:
        """Every frame named so far, as a child or as a parent."""
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def set_transform(self, parent: str, child: str, stamp_ns: int, translation, rotation_xyzw,
                      static: bool = False) -> None:
        """Record ``T_parent_child`` at ``stamp_ns``; a new parent or kind restarts the edge.

        Raises ValueError for an empty or self-referencing frame id or a non-finite value, so
        that one bad message cannot poison later lookups.
        """
        parent, child = _frame_id(parent), _frame_id(child)
        if not parent or not child:
            raise ValueError(f"transform with an empty frame id (parent {parent!r}, "
                             f"child {child!r})")
        if parent == child:
            raise ValueError(f"transform from frame {child!r} to itself")
        T = transform_matrix(translation, rotation_xyzw)  # validates both
        t, q = T[:3, 3].copy(), matrix_to_quaternion(T[:3, :3])
        edge = self._edges.get(child)
        if edge is None or edge.parent != parent or edge.static != static:
            if self._is_ancestor(child, parent):
                raise ValueError(f"transform {parent} → {child} would close a loop: "
                                 f"{child} is already above {parent}")
            edge = self._edges[child] = _Edge(parent, static)
        edge.insert(int(stamp_ns), t, q, self.cache_ns)

    def _is_ancestor(self, frame: str, of: str) -> bool:
        seen, node = set(), of
        while node in self._edges and node not in seen:
            seen.add(node)
            node = self._edges[node].parent
            if node == frame:
                return True
        return False

    def _chain(self, frame: str) -> list[str]:
        """``frame`` and its ancestors up to the root."""
        chain = [frame]
        while chain[-1] in self._edges:
            chain.append(self._edges[chain[-1]].parent)
        return chain

    def _path(self, target: str, source: str) -> tuple[list[str], list[str]]:
        known = self.frames
        for name, frame in (("target", target), ("source", source)):
            if frame not in known:
                listed = ", ".join(sorted(known)) or "none"
                raise FrameNotFoundError(f"{name} frame {frame!r} is unknown (frames received:"
                                         f" {listed})")
        up_source, up_target = self._chain(source), self._chain(target)
        common = next((f for f in up_source if f in set(up_target)), None)
        if common is None:
            raise ConnectivityError(
                f"no chain of transforms joins {target!r} (tree of {up_target[-1]!r}) and "
                f"{source!r} (tree of {up_source[-1]!r})")
        return (up_source[:up_source.index(common)], up_target[:up_target.index(common)])

    def latest_common_stamp(self, target: str, source: str) -> int | None:
        """The newest stamp at which every dynamic edge between the frames is known (the
        oldest of their newest samples); None when the chain is all static."""
        target, source = _frame_id(target), _frame_id(source)
        if target == source:
            return None
        a, b = self._path(target, source)
        stamps = [self._edges[f].stamps[-1] for f in a + b if not self._edges[f].static]
        return min(stamps) if stamps else None

    def lookup(self, target: str, source: str, stamp_ns: int | None = None,
               tolerance_ns: int = 0) -> np.ndarray:
        """``T_target_source`` (4x4) at ``stamp_ns`` (None: the latest common time)."""
        target, source = _frame_id(target), _frame_id(source)
        if target == source:
            if target not in self.frames:
                raise FrameNotFoundError(f"frame {target!r} is unknown")
            return np.eye(4)
        from_source, from_target = self._path(target, source)
        if stamp_ns is None:
            stamp_ns = self.latest_common_stamp(target, source)
        T_common_source = np.eye(4)
        for frame in from_source:  # frames below the common ancestor, source first
            T_common_source = (self._edges[frame].at(stamp_ns, tolerance_ns, frame)
                               @ T_common_source)
        T_common_target = np.eye(4)
        for frame in from_target:
            T_common_target = (self._edges[frame].at(stamp_ns, tolerance_ns, frame)
                               @ T_common_target)
        return np.linalg.inv(T_common_target) @ T_common_source
