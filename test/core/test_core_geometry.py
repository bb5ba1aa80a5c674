import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from dgn_ros.core.actions import (apply_action, compile_actions, lattice_moves_within,
                                  path_to_poses)
from dgn_ros.core.astar import astar, path_length_cells
from dgn_ros.core.config import GridConfig
from dgn_ros.core.occupancy import OccupancyGrid, dilate


def _dijkstra_cost(blocked, start, goal):
    g = nx.Graph()
    h, w = blocked.shape
    for r in range(h):
        for c in range(w):
            if blocked[r, c]:
                continue
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                rr, cc = r + dr, c + dc
                if not (0 <= rr < h and 0 <= cc < w) or blocked[rr, cc]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                g.add_edge((r, c), (rr, cc), weight=math.sqrt(2) if dr and dc else 1.0)
    try:
        return nx.dijkstra_path_length(g, start, goal)
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return math.inf


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 18), st.integers(3, 18), st.floats(0.0, 0.45), st.integers(0, 10_000))
def test_astar_cost_equals_dijkstra(h, w, density, seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < density
    start, goal = (0, 0), (h - 1, w - 1)
    blocked[start] = blocked[goal] = False
    path, cost = astar(blocked, start, goal)
    ref = _dijkstra_cost(blocked, start, goal)
    if math.isinf(ref):
        assert path is None and math.isinf(cost)
    else:
        assert cost == pytest.approx(ref)
        assert path[0] == start and path[-1] == goal
        assert path_length_cells(path) == pytest.approx(cost)
        assert not any(blocked[r, c] for r, c in path)


def test_astar_hand_case_and_goal_radius():
    blocked = np.zeros((5, 5), bool)
    blocked[1:4, 2] = True  # a wall: go around
    path, cost = astar(blocked, (2, 0), (2, 4))
    # no corner cutting: (2,0)-(1,1)-(0,1)-(0,2)-(0,3)-(1,4)-(2,4)
    assert cost == pytest.approx(4 + 2 * math.sqrt(2))
    blocked[2, 4] = True  # the goal itself is an obstacle: reach a cell within 1.5 cells
    path, cost = astar(blocked, (2, 0), (2, 4), goal_radius=1.5)
    assert path is not None and math.hypot(path[-1][0] - 2, path[-1][1] - 4) <= 1.5
    assert astar(blocked, (2, 0), (2, 4))[0] is None


def test_astar_bad_input():
    with pytest.raises(ValueError, match="start"):
        astar(np.zeros((3, 3), bool), (5, 5), (0, 0))


def test_dilate_disk():
    m = np.zeros((7, 7), bool)
    m[3, 3] = True
    d = dilate(m, 2.0)
    assert d.sum() == 13 and d[1, 3] and not d[1, 2]


def test_grow_within_does_not_cross_a_thin_wall():
    from dgn_ros.core.occupancy import grow_within
    wall = np.zeros((9, 9), bool)
    wall[:, 4] = True
    wall[4, 4] = False
    wall[4, 3] = wall[4, 5] = False
    wall[3, 4] = wall[5, 4] = True
    seed = np.zeros_like(wall)
    seed[1, 3] = True
    grown = grow_within(seed, ~wall, 2)
    assert grown[1, 3] and grown[1, 1] and grown[3, 3] and not grown[:, 4:].any()
    assert dilate(seed, 2)[1, 5]                         # a plain dilation crosses the wall
    seed2 = np.zeros_like(wall)
    seed2[4, 3] = True                                   # ... the gap in it is passed
    assert grow_within(seed2, ~wall, 2)[4, 5]
    assert np.array_equal(grow_within(seed, ~wall, 0), seed)


def test_grid_grows_and_keeps_alignment():
    g = OccupancyGrid(0.1, (0.0, 0.0), (10, 10), GridConfig(grow_margin_m=0.5))
    g.mark_obstacles(np.array([[0.55, 0.55]]))
    assert g.occupied()[g.world_to_cell(0.55, 0.55)]
    g.mark_obstacles(np.array([[-2.0, 3.0]]))
    assert g.origin[0] <= -2.0 and g.occupied()[g.world_to_cell(0.55, 0.55)]
    assert g.occupied()[g.world_to_cell(-2.0, 3.0)]
    r, c = g.world_to_cell(0.55, 0.55)
    assert g.cell_to_world(r, c) == pytest.approx((0.55, 0.55))


def test_grid_grows_for_a_point_a_hair_inside_its_edge():
    """A point just short of the top edge that world_to_cells' rounding puts in the cell
    beyond it (4.999999999999999 on a grid from -5 to 5: a reading of exactly the 5 m range
    straight ahead from the first pose) must grow the grid, not index past it."""
    g = OccupancyGrid.around(0.0, 0.0, GridConfig())
    x1 = g.origin[0] + g.shape[1] * g.resolution
    edge = float(np.nextafter(x1, -np.inf))
    assert g.world_to_cells(np.array([[edge, edge]]))[0, 1] == g.shape[1]  # the rounding
    g.mark_free(np.array([[edge, edge]]))
    assert g.free()[g.world_to_cell(edge, edge)]


def _camera_pose(x, y, z, yaw):
    """T_map_camera of an optical frame at (x, y, z) looking along map yaw (level)."""
    c, s = math.cos(yaw), math.sin(yaw)
    # optical axes in map: z_opt = forward, x_opt = -left (right), y_opt = -up
    R = np.array([[s, 0.0, c], [-c, 0.0, s], [0.0, -1.0, 0.0]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (x, y, z)
    return T


def test_integrate_depth_wall_and_floor():
    # a synthetic camera 1 m high looking along +x at a wall 3 m away
    h, w, f = 60, 80, 40.0
    K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]])
    v, u = np.mgrid[0:h, 0:w].astype(float)
    ray_down = (v + 0.5 - h / 2) / f        # y_opt component per unit z
    depth = np.full((h, w), 3.0)
    t_floor = 1.0 / np.maximum(ray_down, 1e-9)  # depth at which the ray hits the floor
    floor = (ray_down > 0) & (t_floor < 3.0)
    depth[floor] = t_floor[floor]
    g = OccupancyGrid.around(0.0, 0.0, GridConfig(pixel_stride=2))
    g.integrate_depth(depth, K, _camera_pose(0, 0, 1.0, 0.0))
    wall = g.world_to_cell(3.02, 0.0)
    assert g.occupied()[wall]
    assert g.free()[g.world_to_cell(1.5, 0.0)]
    assert g.unknown()[g.world_to_cell(-2.0, 0.0)]
    assert len(g.frontiers(1)) >= 1
    with pytest.raises(ValueError, match="K must be 3x3"):
        g.integrate_depth(depth, np.eye(2), np.eye(4))


def test_flat_cells_are_numpys_sorted_unique():
    """The map's flat cell indices come from a mask of the map; they must be what
    np.unique gave (sorted, each once), and rows decoded from them np.unique(axis=0)'s."""
    g = OccupancyGrid.around(0.0, 0.0, GridConfig())
    rng = np.random.default_rng(3)
    cells = np.stack([rng.integers(0, g.shape[0], 5000), rng.integers(0, g.shape[1], 5000)], 1)
    flat = g._flat(cells)
    np.testing.assert_array_equal(flat, np.unique(cells[:, 0] * g.shape[1] + cells[:, 1]))
    np.testing.assert_array_equal(np.stack(np.divmod(flat, g.shape[1]), 1),
                                  np.unique(cells, axis=0))


def test_actions_hand_cases():
    assert apply_action((0, 0, 0), "MoveLeft") == pytest.approx((0, 0.25, 0))
    assert apply_action((0, 0, 0), "RotateRight")[2] == pytest.approx(-math.pi / 2)
    # straight ahead 1 m: four MoveAhead
    assert compile_actions([(0, 0), (1.0, 0)], (0, 0, 0)) == ["MoveAhead"] * 4
    # target behind: turn twice, then move
    acts = compile_actions([(0, 0), (-1.0, 0)], (0, 0, 0))
    assert acts[:2] in (["RotateLeft"] * 2, ["RotateRight"] * 2) and acts[2:] == ["MoveAhead"] * 4
    with pytest.raises(ValueError, match="unknown action"):
        apply_action((0, 0, 0), "Jump")


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=1, max_size=5),
       st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2]), st.booleans())
def test_compiled_actions_reach_the_path_end(points, yaw, strafe):
    path = np.array([(0.0, 0.0)] + points)
    acts = compile_actions(path, (0.0, 0.0, yaw), allow_strafe=strafe, max_actions=2000)
    pose = (0.0, 0.0, yaw)
    for a in acts:
        pose = apply_action(pose, a)
    assert math.hypot(pose[0] - path[-1, 0], pose[1] - path[-1, 1]) <= 0.25 * 0.75 + 0.18


def _end(pose, acts):
    for a in acts:
        pose = apply_action(pose, a)
    return pose


def test_lattice_moves_within_hand_cases():
    """The fewest moves, then the fewest turns, to within a radius, on the places the
    actions reach; None beyond max_moves; [] when the robot is there already."""
    free = lambda a, b: True
    assert lattice_moves_within((0, 0, 0), (2.0, 0), 0.8, free, max_moves=5) == \
        ["MoveAhead"] * 5                                      # 1.25 m on: 0.75 m short
    assert lattice_moves_within((0, 0, 0), (2.0, 0), 0.8, free, max_moves=4) is None
    assert lattice_moves_within((0, 0, 0), (0.5, 0), 0.8, free) == []
    # beside the robot: a strafe, or without strafing a turn first (turns cost no metres)
    assert lattice_moves_within((0, 0, 0), (0, 1.1), 0.9, free, allow_strafe=True) == \
        ["MoveLeft"]
    assert lattice_moves_within((0, 0, 0), (0, 1.1), 0.9, free) == ["RotateLeft", "MoveAhead"]
    # the move ahead is blocked: round it, one step aside first
    no_ahead = lambda a, b: not (abs(a[1]) < 1e-9 and b[0] > a[0] + 1e-9)
    acts = lattice_moves_within((0, 0, 0), (1.0, 0), 0.8, no_ahead, allow_strafe=True)
    end = _end((0, 0, 0), acts)
    assert len(acts) == 2 and "MoveAhead" in acts and math.hypot(end[0] - 1, end[1]) <= 0.8
    assert lattice_moves_within((0, 0, 0), (1.0, 0), 0.8, lambda a, b: False) is None
    # by a distance of its own (a goal's footprint: here a wall of points at x = 2 m)
    to_wall = lambda x, y: abs(2.0 - x)
    assert lattice_moves_within((0, 0, 0), (2.0, 5.0), 0.9, free, max_moves=5,
                                distance=to_wall) == ["MoveAhead"] * 5


@settings(max_examples=40, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(0.3, 1.0),
       st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2]), st.booleans())
@example(1.0, 1.192092896e-07, 1.0, 0.0, False)   # the start 1 m + 7e-15 off: within
def test_lattice_moves_end_within_the_radius(tx, ty, radius, yaw, strafe):
    acts = lattice_moves_within((0, 0, yaw), (tx, ty), radius, lambda a, b: True,
                                allow_strafe=strafe, max_moves=12)
    assert acts is not None
    end = _end((0, 0, yaw), acts)
    assert math.hypot(end[0] - tx, end[1] - ty) <= radius + 1e-9
    moves = sum(a.startswith("Move") for a in acts)
    # turns are free, so each move is one lattice step any way: the fewest moves is the
    # smallest L1 norm of a lattice place within the radius
    c, s_ = math.cos(yaw), math.sin(yaw)
    fewest = min(abs(i) + abs(j) for i in range(-12, 13) for j in range(-12, 13)
                 if math.hypot(0.25 * (i * c - j * s_) - tx, 0.25 * (i * s_ + j * c) - ty)
                 <= radius + 1e-9)
    assert moves == fewest


def test_path_to_poses():
    poses = path_to_poses(np.array([(0, 0), (1, 0), (2, 0), (2, 1)]))
    assert [p[:2] for p in poses] == [(0, 0), (2, 0), (2, 1)]
    assert poses[0][2] == pytest.approx(0.0) and poses[1][2] == pytest.approx(math.pi / 2)


def test_reachable_from_is_what_astar_can_reach():
    from dgn_ros.core.occupancy import reachable_from

    rng = np.random.default_rng(3)
    for _ in range(25):
        blocked = rng.random((14, 17)) < 0.35
        start = (int(rng.integers(14)), int(rng.integers(17)))
        blocked[start] = False
        reach = reachable_from(blocked, start)
        for r in range(14):
            for c in range(17):
                if blocked[r, c]:
                    assert not reach[r, c]
                    continue
                path, _ = astar(blocked, start, (r, c), allow_blocked_start=False)
                assert (path is not None) == bool(reach[r, c]), (start, (r, c))
    assert reachable_from(np.ones((3, 3), bool), (1, 1)) is None
    assert reachable_from(np.zeros((3, 3), bool), (5, 1)) is None


def test_path_distances_go_round_walls_and_stop_at_the_nearest_end():
    from dgn_ros.core.occupancy import path_distances

    blocked = np.zeros((5, 7), bool)
    blocked[0:4, 3] = True                      # a wall with a gap at the bottom row
    d = path_distances(blocked, (0, 0))
    assert d[0, 2] == pytest.approx(2.0) and np.isinf(d[0, 3])
    # round the wall's foot: never shorter than the straight line, never longer than A*
    astar_cost = astar(blocked, (0, 0), (0, 6))[1]
    assert math.hypot(0, 6) < d[0, 6] <= astar_cost + 1e-9
    assert d[0, 6] >= astar_cost - 2.0          # corner cutting costs at most a fraction
    ends = np.zeros_like(blocked)
    ends[0, 6] = ends[4, 0] = True
    near = path_distances(blocked, (0, 0), ends)
    assert near[4, 0] == pytest.approx(4.0) and np.isinf(near[0, 6])  # stopped at the first
    # a start inside an inflated obstacle still leaves it; an end that is blocked is no end
    blocked[0, 0] = True
    assert path_distances(blocked, (0, 0))[0, 2] == pytest.approx(2.0)
    only_blocked = np.zeros_like(blocked)
    only_blocked[1, 3] = True
    assert np.isinf(path_distances(blocked, (0, 0), only_blocked)).sum() == blocked.size - 1
    with pytest.raises(ValueError, match="outside"):
        path_distances(blocked, (9, 0))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_path_distances_match_dijkstra_within_corner_cuts(seed):
    from dgn_ros.core.occupancy import path_distances

    rng = np.random.default_rng(seed)
    blocked = rng.random((9, 11)) < 0.25
    start, goal = (0, 0), (8, 10)
    blocked[start] = blocked[goal] = False
    exact = _dijkstra_cost(blocked, start, goal)
    d = path_distances(blocked, start)[goal]
    if math.isinf(exact):
        return  # corner cuts may join what A* keeps apart; nothing to compare
    octile = 10 - 8 + 8 * math.sqrt(2)           # no way is shorter than the open grid's
    assert octile - 1e-9 <= d <= exact + 1e-9
