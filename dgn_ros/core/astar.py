"""A* on an 8-connected occupancy grid (Sec. III-C, the paper's default planner [50]).

Moves cost 1 (orthogonal) or sqrt(2) (diagonal) cells; a diagonal move is allowed only when both
orthogonal cells beside it are free (no cutting obstacle corners). The heuristic is the octile
distance, which is consistent for these costs, so the returned cost is optimal (the tests
compare it with networkx's Dijkstra). ``goal_radius`` turns the goal into "any free cell within
this many cells of the goal": the heuristic becomes ``max(0, euclid - goal_radius)``, still
consistent, which is how the planner reaches "an accessible point around the target" when the
target itself is an obstacle. ``goal_distance`` makes the goal a set of cells instead (an
object's footprint): a ``(rows, cols)`` array of each cell's distance to the set, in cells, and
the goal "any free cell within ``goal_radius`` of the set"; the heuristic ``max(0, distance -
goal_radius)`` stays consistent, a distance to a set being 1-Lipschitz.

Implementation notes: the grid is padded with a blocked border and flattened to ``bytes`` so the
inner loop is plain integer arithmetic without bounds checks.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

SQRT2 = math.sqrt(2.0)


def astar(grid_bool_blocked: np.ndarray, start_cell: tuple[int, int],
          goal_cell: tuple[int, int], goal_radius: float = 0.0,
          allow_blocked_start: bool = True, goal_distance: np.ndarray | None = None
          ) -> tuple[list[tuple[int, int]] | None, float]:
    """Shortest 8-connected path from ``start_cell`` to ``goal_cell`` on a boolean grid.

    Args:
        grid_bool_blocked: ``(rows, cols)`` array, True where the robot may not be.
        start_cell, goal_cell: ``(row, col)``.
        goal_radius: accept any free cell within this Euclidean distance (cells) of the goal.
        allow_blocked_start: a start inside an inflated obstacle may step out of it (a robot
            that drifted close to a wall must still be able to leave).
        goal_distance: ``(rows, cols)`` distance (cells) of each cell to a goal set; when
            given, ``goal_cell`` is ignored and the goal is any free cell within
            ``goal_radius`` of the set.

    Returns:
        ``(path, cost)``: the cells from start to the reached goal inclusive and the cost in
        cells; ``(None, inf)`` when no free goal cell is reachable.
    """
    grid = np.asarray(grid_bool_blocked)
    if grid.ndim != 2:
        raise ValueError(f"grid must be 2-D, got shape {grid.shape}")
    h, w = grid.shape
    sr, sc = int(start_cell[0]), int(start_cell[1])
    gr, gc = int(goal_cell[0]), int(goal_cell[1])
    if not (0 <= sr < h and 0 <= sc < w):
        raise ValueError(f"start cell {start_cell} is outside the {h}x{w} grid")
    if goal_radius < 0 or math.isnan(goal_radius):
        raise ValueError(f"goal_radius must be >= 0, got {goal_radius}")
    if goal_distance is not None:
        goal_distance = np.asarray(goal_distance, dtype=np.float64)
        if goal_distance.shape != (h, w):
            raise ValueError(f"goal_distance has shape {goal_distance.shape}, the grid "
                             f"{(h, w)}")
    elif goal_radius == 0 and not (0 <= gr < h and 0 <= gc < w):
        raise ValueError(f"goal cell {goal_cell} is outside the {h}x{w} grid")

    W = w + 2
    padded = np.ones((h + 2, W), dtype=np.uint8)
    padded[1:-1, 1:-1] = grid.astype(bool)
    start = (sr + 1) * W + (sc + 1)
    blocked = bytearray(padded.tobytes())
    if allow_blocked_start:
        blocked[start] = 0
    elif blocked[start]:
        return None, math.inf

    goal_r, goal_c = gr + 1, gc + 1
    rows = np.arange(h + 2, dtype=np.float64)[:, None] - goal_r
    cols = np.arange(W, dtype=np.float64)[None, :] - goal_c
    if goal_distance is not None:
        dist = np.full((h + 2, W), np.inf)
        dist[1:-1, 1:-1] = goal_distance
        h_arr = np.maximum(dist - goal_radius, 0.0)
        h_arr[~np.isfinite(h_arr)] = 0.0  # the blocked border
        is_goal = ((dist <= goal_radius) & (padded == 0)).astype(np.uint8)
    elif goal_radius == 0:
        if padded[goal_r, goal_c]:
            return None, math.inf
        a, b = np.abs(rows), np.abs(cols)
        h_arr = (SQRT2 - 1.0) * np.minimum(a, b) + np.maximum(a, b)
        is_goal = np.zeros_like(padded)
        is_goal[goal_r, goal_c] = 1
    else:
        dist = np.hypot(rows, cols)
        h_arr = np.maximum(dist - goal_radius, 0.0)
        is_goal = ((dist <= goal_radius) & (padded == 0)).astype(np.uint8)
    hlist = h_arr.ravel().tolist()
    goal_flags = is_goal.tobytes()

    # neighbour offsets: (flat delta, cost, orthogonal side a, side b); sides only for diagonals
    steps = ((-W, 1.0, 0, 0), (W, 1.0, 0, 0), (-1, 1.0, 0, 0), (1, 1.0, 0, 0),
             (-W - 1, SQRT2, -W, -1), (-W + 1, SQRT2, -W, 1),
             (W - 1, SQRT2, W, -1), (W + 1, SQRT2, W, 1))
    inf = math.inf
    g = [inf] * len(hlist)
    g[start] = 0.0
    parent: dict[int, int] = {start: -1}
    closed = bytearray(len(hlist))
    heap = [(hlist[start], -0.0, start)]  # ties: the deeper node first
    push, pop = heapq.heappush, heapq.heappop
    reached = -1
    while heap:
        _, neg_g, cur = pop(heap)
        if closed[cur]:
            continue
        if goal_flags[cur]:
            reached = cur
            break
        closed[cur] = 1
        g_cur = -neg_g
        for delta, cost, side_a, side_b in steps:
            nb = cur + delta
            if blocked[nb] or closed[nb]:
                continue
            if side_a and (blocked[cur + side_a] or blocked[cur + side_b]):
                continue
            ng = g_cur + cost
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                push(heap, (ng + hlist[nb], -ng, nb))
    if reached < 0:
        return None, math.inf
    path = []
    node = reached
    while node != -1:
        r, c = divmod(node, W)
        path.append((r - 1, c - 1))
        node = parent[node]
    path.reverse()
    return path, g[reached]


def path_length_cells(path: list[tuple[int, int]]) -> float:
    """Cost of a cell path with the planner's move costs (1 or sqrt 2 per step)."""
    total = 0.0
    for (r0, c0), (r1, c1) in zip(path, path[1:]):
        total += SQRT2 if (r0 != r1 and c0 != c1) else 1.0
    return total
