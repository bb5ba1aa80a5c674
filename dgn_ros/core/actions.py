"""Compile a planned path into the paper's discrete action space or a pose list (Sec. III-C).

DGN plans a complete path to the next sub-target and then emits the whole action sequence
(rather than one action per network forward pass). Action semantics, in the robot frame
(REP 103: x forward, y left, yaw counter-clockwise):

* ``MoveAhead``  translate ``move_step`` along +x;   ``MoveLeft`` / ``MoveRight`` along +y / -y;
* ``RotateLeft`` / ``RotateRight`` turn by +/- ``rotate_step``;
* ``Done`` ends the episode (the navigator appends it; it is not part of a path).

The compiler follows the path with two carrots: it turns (by whole rotate steps) to face the
path point 1 m ahead when that is more than 60 degrees off the heading, so the camera looks
where the robot goes; otherwise, toward the near carrot 1.5 steps ahead, it moves ahead when
the carrot is within 45 degrees, strafes (MoveLeft / MoveRight) when allowed and it is
sideways - a diagonal path becomes MoveAhead / MoveLeft pairs instead of a turn per step - and
turns toward it otherwise. It stops once the path end is within ``0.75 * move_step`` (the finest
a 0.25 m lattice can get), or when the lattice would loop.
"""

from __future__ import annotations

import heapq
import math
from typing import Callable, Sequence

import numpy as np

ACTIONS = ("MoveAhead", "MoveLeft", "MoveRight", "RotateLeft", "RotateRight", "Done")


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0:
        a += 2.0 * math.pi
    return a - math.pi


def apply_action(pose: Sequence[float], action: str, move_step: float = 0.25,
                 rotate_step_deg: float = 90.0) -> tuple[float, float, float]:
    """The pose after an action executes without collision."""
    x, y, yaw = (float(v) for v in pose)
    c, s = math.cos(yaw), math.sin(yaw)
    if action == "MoveAhead":
        return x + move_step * c, y + move_step * s, yaw
    if action == "MoveLeft":
        return x - move_step * s, y + move_step * c, yaw
    if action == "MoveRight":
        return x + move_step * s, y - move_step * c, yaw
    if action == "RotateLeft":
        return x, y, wrap_angle(yaw + math.radians(rotate_step_deg))
    if action == "RotateRight":
        return x, y, wrap_angle(yaw - math.radians(rotate_step_deg))
    if action == "Done":
        return x, y, yaw
    raise ValueError(f"unknown action {action!r}; expected one of {', '.join(ACTIONS)}")


def _arc(pts: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1) if len(pts) > 1 else np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _project(pts: np.ndarray, arc: np.ndarray, p: np.ndarray, min_s: float,
             window: float = math.inf) -> float:
    """Arc length of the point of the path nearest to p, within [min_s, min_s + window]."""
    if len(pts) == 1:
        return 0.0
    a, b = pts[:-1], pts[1:]
    ab = b - a
    denom = np.maximum((ab * ab).sum(1), 1e-12)
    t = np.clip(((p - a) * ab).sum(1) / denom, 0.0, 1.0)
    proj = a + ab * t[:, None]
    s = arc[:-1] + t * (arc[1:] - arc[:-1])
    d = np.linalg.norm(proj - p, axis=1)
    d[(s < min_s - 1e-9) | (s > min_s + window + 1e-9)] = np.inf
    if not np.isfinite(d).any():
        return min_s
    return float(s[int(np.argmin(d - 1e-6 * s))])  # ties: the later point (past a cusp)


def _point_at(pts: np.ndarray, arc: np.ndarray, s: float) -> np.ndarray:
    if len(pts) == 1:
        return pts[0]
    s = min(max(s, 0.0), float(arc[-1]))
    i = int(np.searchsorted(arc, s, side="right")) - 1
    i = min(max(i, 0), len(pts) - 2)
    span = arc[i + 1] - arc[i]
    t = 0.0 if span <= 0 else (s - arc[i]) / span
    return pts[i] + (pts[i + 1] - pts[i]) * t


def _greedy_action(end: np.ndarray, pose: tuple[float, float, float], move_step: float,
                   rotate_step_deg: float, allow_strafe: bool) -> str:
    """The move that brings the robot closest to ``end``, or a turn toward it."""
    moves = ("MoveAhead", "MoveLeft", "MoveRight") if allow_strafe else ("MoveAhead",)
    here = math.hypot(end[0] - pose[0], end[1] - pose[1])
    best, best_d = None, here - 1e-9
    for m in moves:
        nx_, ny_, _ = apply_action(pose, m, move_step, rotate_step_deg)
        d = math.hypot(end[0] - nx_, end[1] - ny_)
        if d < best_d:
            best, best_d = m, d
    if best is not None:
        return best
    bearing = wrap_angle(math.atan2(end[1] - pose[1], end[0] - pose[0]) - pose[2])
    return "RotateLeft" if bearing > 0 else "RotateRight"


def compile_actions(path_xy: np.ndarray | Sequence[Sequence[float]], pose: Sequence[float],
                    move_step: float = 0.25, rotate_step_deg: float = 90.0,
                    allow_strafe: bool = False, tolerance: float | None = None,
                    max_actions: int = 400) -> list[str]:
    """Discrete actions that carry a robot at ``pose = (x, y, yaw)`` along ``path_xy``.

    ``path_xy`` is ``(n, 2)`` map points (n >= 1). ``Done`` is not appended.
    """
    pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("path_xy is empty")
    if move_step <= 0 or not 0 < rotate_step_deg <= 180:
        raise ValueError("move_step must be > 0 and rotate_step_deg in (0, 180]")
    tol = 0.75 * move_step if tolerance is None else float(tolerance)
    arc = _arc(pts)
    total = float(arc[-1])
    x, y, yaw = (float(v) for v in pose)
    actions: list[str] = []
    progress = 0.0
    seen: set[tuple[int, int, int]] = set()
    greedy = False
    half_sector = math.pi / 4 + 1e-6
    # turn to face the path 1 m ahead when it is more than 60 degrees off (sees where it goes)
    face_lookahead = max(1.0, 2 * move_step)
    face_sector = math.radians(max(60.0, 0.5 * rotate_step_deg + 15.0))
    while len(actions) < max_actions:
        here = np.array([x, y])
        if np.linalg.norm(pts[-1] - here) <= tol:
            break
        key = (round(x / (move_step / 4)), round(y / (move_step / 4)), round(yaw * 1000))
        if key in seen and not greedy:
            # the carrots disagree (a path that doubles back on itself): head for the end
            # greedily; every move then shortens the distance, so this terminates
            greedy = True
        seen.add(key)
        if greedy:
            act = _greedy_action(pts[-1], (x, y, yaw), move_step, rotate_step_deg, allow_strafe)
            actions.append(act)
            x, y, yaw = apply_action((x, y, yaw), act, move_step, rotate_step_deg)
            continue
        progress = _project(pts, arc, here, progress, window=4.0 * move_step)
        s_near = min(progress + 1.5 * move_step, total)
        carrot = _point_at(pts, arc, s_near)
        while np.linalg.norm(carrot - here) <= tol and s_near < total:  # e.g. at a cusp
            s_near = min(s_near + move_step, total)
            carrot = _point_at(pts, arc, s_near)
        far = _point_at(pts, arc, min(progress + face_lookahead, total))
        bearing = wrap_angle(math.atan2(carrot[1] - y, carrot[0] - x) - yaw)
        far_bearing = wrap_angle(math.atan2(far[1] - y, far[0] - x) - yaw)
        if np.linalg.norm(far - here) > tol and abs(far_bearing) > face_sector:
            act = "RotateLeft" if far_bearing > 0 else "RotateRight"
        elif abs(bearing) <= half_sector:
            act = "MoveAhead"
        elif allow_strafe and abs(bearing) <= math.pi - half_sector:
            act = "MoveLeft" if bearing > 0 else "MoveRight"
        else:
            act = "RotateLeft" if bearing > 0 else "RotateRight"
        actions.append(act)
        x, y, yaw = apply_action((x, y, yaw), act, move_step, rotate_step_deg)
    return actions


#: a place this much beyond the radius still counts as within it (lattice_moves_within): the
#: moves' rounding put a place at exactly 1 m from a target 1 m ahead at 1 m + 7e-15
_WITHIN_TOLERANCE_M = 1e-9


def lattice_moves_within(pose: Sequence[float], target_xy: Sequence[float], radius: float,
                         move_free: Callable[[tuple[float, float], tuple[float, float]], bool],
                         move_step: float = 0.25, rotate_step_deg: float = 90.0,
                         allow_strafe: bool = False, max_moves: int = 4,
                         distance: Callable[[float, float], float] | None = None
                         ) -> list[str] | None:
    """The fewest discrete moves (then the fewest turns) that bring a robot at ``pose`` to a
    place within ``radius`` of ``target_xy`` (by ``distance(x, y)`` when given: of a goal's
    footprint), each move along a segment ``move_free`` accepts; None when no place within
    ``max_moves`` moves is (``[]``: the robot is there already).

    A path planned on a finer grid than the moves reach ends where the moves do, up to half a
    step or more off its last cell; this searches the places the actions themselves reach,
    so the result is exact in the action space (the robot stops where it was computed to).
    A best-first search over (place, heading), the cost (moves, turns) compared in order."""
    x0, y0, yaw0 = (float(v) for v in pose)
    tx, ty = float(target_xy[0]), float(target_xy[1])
    if distance is None:
        def distance(x: float, y: float) -> float:
            return math.hypot(tx - x, ty - y)
    within = radius + _WITHIN_TOLERANCE_M
    if distance(x0, y0) <= within:
        return []
    moves = ("MoveAhead", "MoveLeft", "MoveRight") if allow_strafe else ("MoveAhead",)
    headings = max(1, round(360.0 / rotate_step_deg))

    def key(x: float, y: float, k: int) -> tuple[int, int, int]:
        return round(x / (move_step / 8)), round(y / (move_step / 8)), k % headings

    # (moves, turns, tie-break, x, y, rotate steps from yaw0, actions)
    heap = [(0, 0, 0, x0, y0, 0, ())]
    best: dict[tuple[int, int, int], tuple[int, int]] = {key(x0, y0, 0): (0, 0)}
    tie = 0
    while heap:
        n_moves, n_turns, _, x, y, k, acts = heapq.heappop(heap)
        if distance(x, y) <= within:
            return list(acts)
        yaw = yaw0 + math.radians(rotate_step_deg) * k
        options = [(m, *apply_action((x, y, yaw), m, move_step, rotate_step_deg)[:2], k)
                   for m in moves if n_moves < max_moves]
        if n_turns < headings:
            options += [("RotateLeft", x, y, k + 1), ("RotateRight", x, y, k - 1)]
        for act, nx_, ny_, nk in options:
            is_move = act not in ("RotateLeft", "RotateRight")
            if is_move and not move_free((x, y), (nx_, ny_)):
                continue
            cost = (n_moves + is_move, n_turns + (not is_move))
            kk = key(nx_, ny_, nk)
            if kk in best and best[kk] <= cost:
                continue
            best[kk] = cost
            tie += 1
            heapq.heappush(heap, (*cost, tie, nx_, ny_, nk, acts + (act,)))
    return None


def simplify_path(path_xy: np.ndarray) -> np.ndarray:
    """Drop the interior points where the direction does not change."""
    pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) <= 2:
        return pts.copy()
    d = np.diff(pts, axis=0)
    keep = [0]
    for i in range(1, len(pts) - 1):
        a, b = d[i - 1], d[i]
        if abs(a[0] * b[1] - a[1] * b[0]) > 1e-9 or np.dot(a, b) < 0:
            keep.append(i)
    keep.append(len(pts) - 1)
    return pts[keep]


def path_to_poses(path_xy: np.ndarray | Sequence[Sequence[float]],
                  final_yaw: float | None = None) -> list[tuple[float, float, float]]:
    """Waypoints ``(x, y, yaw)`` for a velocity follower: corners of the path, yaw = heading of
    the segment that leaves each corner (the last one keeps the last heading or ``final_yaw``)."""
    pts = simplify_path(np.asarray(path_xy, dtype=np.float64))
    if len(pts) == 0:
        return []
    poses = []
    yaw = 0.0 if final_yaw is None else float(final_yaw)
    for i in range(len(pts)):
        if i + 1 < len(pts):
            dx, dy = pts[i + 1] - pts[i]
            yaw = math.atan2(dy, dx)
        elif final_yaw is not None:
            yaw = float(final_yaw)
        poses.append((float(pts[i, 0]), float(pts[i, 1]), yaw))
    return poses
