"""The goal's footprint: floor points seen of it, one per cell (dgn_ros/core/footprint.py), how
the IKG keeps it, and how the navigator approaches the goal and says Done by it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dgn_ros.core.actions import apply_action
from dgn_ros.core.astar import astar
from dgn_ros.core.config import load_config
from dgn_ros.core.decision import Decision, GoalDescription
from dgn_ros.core.footprint import (distance_field, distance_to_footprint,
                                    footprint_from_points, merge_footprints)
from dgn_ros.core.ikg import IKGFormatError, InternalKnowledgeGraph, ObservationError
from dgn_ros.core import navigator as navigator_module
from dgn_ros.core.navigator import Navigator
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.occupancy import OccupancyGrid


def test_a_footprint_is_one_mean_point_per_lattice_cell():
    pts = np.array([[0.01, 0.02, 0.5], [0.09, 0.08, 0.1], [0.31, -0.05, 0.2],
                    [np.nan, 0.0, 0.0], [0.31, -0.01, 0.9]])
    fp = footprint_from_points(pts)
    assert fp.dtype == np.float32
    assert np.allclose(fp, [[0.05, 0.05], [0.31, -0.03]])  # sorted by cell, each once
    assert footprint_from_points(np.array([[np.nan, 1.0]])).shape == (0, 2)
    assert footprint_from_points(np.zeros((0, 3))).shape == (0, 2)
    many = footprint_from_points(np.random.default_rng(0).uniform(-2, 2, (20000, 2)), max_cells=50)
    assert len(many) == 50 and len(np.unique(many, axis=0)) == 50
    assert np.array_equal(many, footprint_from_points(
        np.random.default_rng(0).uniform(-2, 2, (20000, 2)), max_cells=50))  # deterministic
    with pytest.raises(ValueError, match=r"\(n, 2\) or \(n, 3\)"):
        footprint_from_points(np.zeros((4, 1)))


def test_merged_footprints_are_the_union_and_the_distance_is_to_the_nearest_point():
    a = footprint_from_points(np.array([[0.05, 0.05], [0.12, 0.05]]))
    b = footprint_from_points(np.array([[0.18, 0.05], [1.05, 0.05]]))
    u = merge_footprints(a, b)
    assert np.allclose(u, [[0.05, 0.05], [0.15, 0.05], [1.05, 0.05]])  # a shared cell: the mean
    assert np.array_equal(merge_footprints(a, np.zeros((0, 2))), a)
    assert distance_to_footprint(u, (1.05, 1.05)) == pytest.approx(1.0, abs=1e-6)
    assert distance_to_footprint(np.zeros((0, 2)), (0.0, 0.0)) == math.inf


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 1.5))
def test_distance_field_is_exact_near_the_footprint_and_close_beyond(seed, within):
    rng = np.random.default_rng(seed)
    fp = footprint_from_points(rng.uniform(-1.0, 1.0, (rng.integers(1, 30), 2)))
    origin, res, shape = (-3.0, -2.5), 0.1, (50, 60)
    field = distance_field(fp, origin, res, shape, within)
    ys = origin[1] + (np.arange(shape[0]) + 0.5) * res
    xs = origin[0] + (np.arange(shape[1]) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    exact = np.sqrt(np.min((gx[..., None] - fp[:, 0]) ** 2 + (gy[..., None] - fp[:, 1]) ** 2,
                           axis=2))
    inside = (gx >= fp[:, 0].min() - within) & (gx <= fp[:, 0].max() + within) & \
        (gy >= fp[:, 1].min() - within) & (gy <= fp[:, 1].max() + within)
    assert np.allclose(field[inside], exact[inside], atol=1e-5)
    assert np.all(np.abs(field - exact) <= res + 1e-6)
    assert np.all(np.isinf(distance_field(np.zeros((0, 2)), origin, res, shape, within)))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.5, 6.0))
def test_astar_to_a_footprint_costs_the_least_of_astar_to_its_cells(seed, radius):
    """A goal set: the cost to "any free cell within r of the set" is the least cost to
    "within r of one of its cells", over its cells (each the plain goal-radius search)."""
    rng = np.random.default_rng(seed)
    blocked = rng.random((24, 24)) < 0.2
    cells = [tuple(int(v) for v in rng.integers(0, 24, 2)) for _ in range(rng.integers(1, 5))]
    ys, xs = np.mgrid[0:24, 0:24]
    dist = np.min([np.hypot(ys - r, xs - c) for r, c in cells], axis=0)
    start = (0, 0)
    path, cost = astar(blocked, start, (0, 0), goal_radius=radius, goal_distance=dist)
    each = [astar(blocked, start, c, goal_radius=radius)[1] for c in cells]
    assert cost == pytest.approx(min(each))
    if path is not None:
        assert dist[path[-1]] <= radius + 1e-9 and not blocked[path[-1]] or path[-1] == start
    with pytest.raises(ValueError, match="goal_distance has shape"):
        astar(blocked, start, (0, 0), goal_radius=1.0, goal_distance=dist[:3])


def _bed(xyz=(3.0, 0.0, 0.3), cells=None):
    fp = np.zeros((0, 2), np.float32) if cells is None else cells
    return InstanceObservation("Bed", 0.9, (0, 0, 1, 1), np.array(xyz, float), footprint=fp)


def _free_room(origin, shape):
    """A 0.1 m grid at ``origin`` of ``shape`` (rows, cols), every cell seen free."""
    grid = OccupancyGrid(0.1, origin, shape)
    xs, ys = np.meshgrid(np.arange(origin[0] + 0.05, origin[0] + shape[1] * 0.1 - 0.05, 0.05),
                         np.arange(origin[1] + 0.05, origin[1] + shape[0] * 0.1 - 0.05, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    return grid


def _box_points(x0, x1, y0, y1):
    xs, ys = np.meshgrid(np.arange(x0 + 0.02, x1, 0.05), np.arange(y0 + 0.02, y1, 0.05))
    return footprint_from_points(np.stack([xs.ravel(), ys.ravel()], 1))


def test_the_ikg_joins_saves_and_loads_footprints(tmp_path):
    ikg = InternalKnowledgeGraph(["Bed"])
    (nid,) = ikg.add_observations([_bed(cells=_box_points(2.0, 2.5, -0.5, 0.5))])
    ikg.add_observations([_bed(cells=_box_points(2.4, 3.0, -0.5, 0.5))])
    fp = ikg.node(nid)["footprint"]
    assert np.array_equal(fp, merge_footprints(_box_points(2.0, 2.5, -0.5, 0.5),
                                               _box_points(2.4, 3.0, -0.5, 0.5)))
    # to the nearest point seen of it: the bed's near edge is 1 m off, its points 1.02 m
    d = ikg.distance_to_instance(nid, (1.0, 0.0))
    assert 1.0 < d <= 1.05
    back = InternalKnowledgeGraph.load(ikg.save(tmp_path / "ikg.json"))
    assert np.array_equal(back.node(nid)["footprint"], fp)
    # without a footprint (box-only detections, files written before it): the centre
    (other,) = ikg.add_observations([_bed(xyz=(-3.0, 0.0, 0.3))])
    assert ikg.distance_to_instance(other, (-1.0, 0.0)) == pytest.approx(2.0)
    old = ikg.to_dict()
    del old["nodes"][0]["footprint"]
    assert InternalKnowledgeGraph.from_dict(old).node(nid)["footprint"].shape == (0, 2)
    bad = ikg.to_dict()
    bad["nodes"][0]["footprint"] = {"dtype": "float32", "shape": [3],
                                    "data": "AAAAAAAAAAAAAAAA"}
    with pytest.raises(IKGFormatError, match=r"nodes\[0\]: field 'footprint' must be \(k, 2\)"):
        InternalKnowledgeGraph.from_dict(bad, where="saved")
    with pytest.raises(ObservationError, match="field 'footprint' must be"):
        ikg.add_observations([_bed(cells=np.zeros((2, 3), np.float32))])


def _drive_to_the_bed(ekg, by_footprint: bool, seen_cells):
    """A robot at (0, 0) facing a bed 2 m off (x 2-4 m, y +-0.8 m) in a free room; the bed
    seen with its centre 3 m off and, when ``seen_cells``, the floor points of its top.
    Returns the pose of the Done and the metres driven."""
    nav = Navigator(load_config(overrides={"decision.goal_by_footprint": by_footprint,
                                           "navigator.scan_at_start": False,
                                           "navigator.look_before_done": False}), ekg)
    nav.set_goal(GoalDescription("Bed"))
    grid = _free_room((-2.0, -3.0), (60, 80))
    bx, by = np.meshgrid(np.arange(2.0, 4.0, 0.05), np.arange(-0.8, 0.8, 0.05))
    for _ in range(5):
        grid.mark_obstacles(np.stack([bx.ravel(), by.ravel()], 1))
    nav.grid = grid
    seen = [_bed(cells=_box_points(2.0, 4.0, -0.8, 0.8) if seen_cells else None)]
    pose, driven = (0.0, 0.0, 0.0), 0.0
    for t in range(40):
        a = nav.step(seen, None, None, None, pose, stamp=float(t))
        if a == "Done":
            return pose, driven
        new = apply_action(pose, a)
        driven += math.dist(new[:2], pose[:2])
        pose = new
    raise AssertionError("no Done in 40 steps")


def _to_box(xy):
    dx = max(2.0 - xy[0], 0.0, xy[0] - 4.0)
    dy = max(-0.8 - xy[1], 0.0, xy[1] - 0.8)
    return math.hypot(dx, dy)


def test_the_goal_is_approached_and_done_said_by_its_footprint(ekg):
    """decision.goal_by_footprint: the bed's centre is 3 m off and 1 m inside it; by its
    footprint the robot says Done 0.75 m from the bed (5 moves), by its centre it drives on
    to 1 m of the centre round the bed's inflation. Without a footprint the rule is the
    centre's, whatever the option."""
    pose, driven = _drive_to_the_bed(ekg, True, True)
    assert _to_box(pose) <= 1.0 and driven == pytest.approx(1.25)
    centre_pose, centre_driven = _drive_to_the_bed(ekg, False, True)
    assert centre_driven >= driven + 0.5 and _to_box(centre_pose) < _to_box(pose)
    assert _drive_to_the_bed(ekg, True, False) == (centre_pose, centre_driven)


def test_a_plan_to_the_goal_ends_within_the_success_radius_of_its_footprint(ekg):
    nav = Navigator(load_config(), ekg)
    nav.set_goal(GoalDescription("Bed"))
    grid = _free_room((-2.0, -3.0), (60, 80))
    nav.grid = grid
    (nid,) = nav.ikg.add_observations([_bed(cells=_box_points(2.0, 4.0, -0.8, 0.8))])
    plan = nav.plan((0.0, 0.0, 0.0), Decision("instance", nid, (3.0, 0.0), is_goal=True))
    d = nav.ikg.distance_to_instance(nid, plan.goal_xy)
    assert 0.7 <= d <= 0.8 + 1e-6    # the approach ring, round the footprint
    # a sub-target that is not the goal keeps the centre's approach ring
    sub = nav.plan((0.0, 0.0, 0.0), Decision("instance", nid, (3.0, 0.0), is_goal=False))
    assert math.dist(sub.goal_xy, (3.0, 0.0)) <= 0.8 + 1e-6


def _hop_to_the_bench(ekg, by_footprint, grid, bench_xyz, bench_cells):
    """From a robot at its approach point (0, 0) facing +x, the actions until Done with a
    bench seen at ``bench_xyz`` (its footprint ``bench_cells``) on ``grid``, and the robot's
    distance to the bench's footprint there."""
    nav = Navigator(load_config(overrides={"planning.goal_hop_max_moves": 4,
                                           "decision.goal_by_footprint": by_footprint,
                                           "navigator.scan_at_start": False}), ekg)
    nav.set_goal(GoalDescription("Bed"))
    nav.grid = grid
    seen = [_bed(xyz=bench_xyz, cells=bench_cells)]
    nav.observe(seen, robot_pose_xyyaw=(0.0, 0.0, 0.0))
    (nid,) = nav.ikg.nodes_of("Bed")
    nav._goal_approach_xy, nav._goal_approach_node = (0.0, 0.0), nid
    pose, acts = (0.0, 0.0, 0.0), []
    for t in range(12):
        a = nav.step(seen, None, None, None, pose, stamp=float(t))
        if a == "Done":
            return acts, nav.ikg.distance_to_instance(nid, pose)
        acts.append(a)
        pose = apply_action(pose, a)
    raise AssertionError(f"no Done: {acts}")


def test_the_goal_hop_moves_to_within_the_success_radius_of_the_footprint(ekg):
    """planning.goal_hop_max_moves with a footprint: a robot at its approach point 1.05 m
    from the nearest point of a bench (x 1.05-1.6 m) and 1.3 m from the bench's centre takes
    the one move that brings it within 0.9 m of the bench, where by the centre it would take
    two."""
    def moves(by_footprint):
        return _hop_to_the_bench(ekg, by_footprint, _free_room((-2.0, -2.0), (40, 60)),
                                 (1.3, 0.0, 0.4), _box_points(1.05, 1.6, -0.2, 0.2))

    acts, d = moves(True)
    assert acts == ["MoveAhead"] and d <= 0.9
    assert moves(False)[0] == ["MoveAhead", "MoveAhead"]


def test_the_navigator_names_what_each_move_is_for(ekg, monkeypatch):
    """Navigator.activity, which the evaluation sums the metres under: the way to a frontier
    is "explore", the goal hop "goal", and a turn of the scan or the Done (no plan) ""."""
    nav = Navigator(load_config(), ekg)
    nav.set_goal(GoalDescription("Bed"))
    nav.grid = _free_room((-2.0, -2.0), (40, 60))
    nav.grid.log_odds[:, 45:] = 0.0                       # unknown beyond x = 2.5: a frontier
    pose, seen, steps = (0.0, 0.0, 0.0), [], []
    assert nav.activity == ""
    for t in range(8):
        a = nav.step(seen, None, None, None, pose, stamp=float(t))
        steps.append((a, nav.activity))
        pose = apply_action(pose, a)
    assert steps[:3] == [("RotateLeft", "")] * 3                 # the scan at the start
    assert {act for _, act in steps[3:]} == {"explore"}          # then the way east
    assert any(a == "MoveAhead" for a, _ in steps[3:])
    log = []
    real_step = Navigator.step

    def step(self, *args, **kwargs):
        a = real_step(self, *args, **kwargs)
        log.append((a, self.activity))
        return a

    monkeypatch.setattr(Navigator, "step", step)
    _hop_to_the_bench(ekg, True, _free_room((-2.0, -2.0), (40, 60)),
                      (1.3, 0.0, 0.4), _box_points(1.05, 1.6, -0.2, 0.2))
    assert log == [("MoveAhead", "goal"), ("Done", "")]


def test_the_goal_hop_settles_for_just_inside_the_radius_of_the_footprint(ekg):
    """No place within 0.9 m of the footprint in reach (a wall of occupied cells 0.45 m ahead,
    longer than four moves can go round): the hop takes the move to 0.95 m of the bench, just
    inside success_radius_m (GOAL_HOP_FOOTPRINT_MARGIN_M), where it used to say Done 1.19 m
    off (dev-D's dev-60-2, a cell phone: Done 1.06 m from its footprint, 1.04 m from the
    phone). By the centre, whose 0.1 m margin stays, there is no hop: Done where it stands."""
    def moves(by_footprint):
        grid = _free_room((-2.0, -3.0), (60, 60))
        wall = np.stack([np.full(61, 0.47), np.linspace(-3.0, 3.0, 61)], 1)
        for _ in range(5):
            grid.mark_obstacles(wall)
        return _hop_to_the_bench(ekg, by_footprint, grid, (1.4, 0.0, 0.4),
                                 _box_points(1.17, 1.6, -0.2, 0.2))

    acts, d = moves(True)
    assert acts == ["MoveAhead"] and 0.9 < d <= 1.0 - navigator_module.GOAL_HOP_FOOTPRINT_MARGIN_M
    assert moves(False)[0] == []



def _chair(x0, y0, appearance):
    """A chair seen with the floor points of its 0.4 m square seat from (x0, y0)."""
    return InstanceObservation("Chair", 0.9, (0, 0, 1, 1),
                               np.array([x0 + 0.2, y0 + 0.2, 0.45]),
                               footprint=_box_points(x0, x0 + 0.4, y0, y0 + 0.4),
                               appearance=np.asarray(appearance, np.float32))


def _done_beside_two_chairs(ekg, rival_y, rival_appearance, overrides=None):
    """A robot at (0, 0) facing +x, 0.7 m from chair A (x 0.7-1.1, y -0.2-0.2), with a
    second chair at x 0.7-1.1 from ``rival_y``: the actions until Done and the distances
    from there to the two chairs."""
    red = [1.0, 0.0, 0.0, 0.0]
    nav = Navigator(load_config(overrides={"navigator.scan_at_start": False,
                                           **(overrides or {})}), ekg)
    nav.set_goal(GoalDescription("Chair", appearance=np.asarray(red, np.float32)))
    nav.grid = _free_room((-2.0, -2.0), (40, 40))
    seen = [_chair(0.7, -0.2, red), _chair(0.7, rival_y, rival_appearance)]
    a, b = nav.ikg.add_observations(seen)
    pose, acts = (0.0, 0.0, 0.0), []
    for t in range(12):
        act = nav.step(seen, None, None, None, pose, stamp=float(t))
        if act == "Done":
            return (acts, nav.ikg.distance_to_instance(a, pose),
                    nav.ikg.distance_to_instance(b, pose))
        acts.append(act)
        pose = apply_action(pose, act)
    raise AssertionError(f"no Done: {acts}")


def test_a_done_beside_a_look_alike_copy_moves_within_the_radius_of_both(ekg):
    """Two chairs alike 0.6 m apart, the robot 0.7 m from one and 1.06 m from the other: two
    moves bring it within 0.9 m of both before the Done (Navigator._hedge_hop), so it is
    right whichever the goal image showed; the place and context tests seldom tell such
    neighbours apart (dev-D had 11 wrong Dones at a copy at most 0.82 m from the goal
    chair). Not for a chair that looks otherwise, nor one too far for a place near both."""
    acts, near_a, near_b = _done_beside_two_chairs(ekg, 0.8, [1.0, 0.0, 0.0, 0.0])
    assert acts == ["MoveAhead", "MoveAhead"] and near_a <= 0.9 and near_b <= 0.9
    acts, near_a, near_b = _done_beside_two_chairs(ekg, 0.8, [0.0, 0.0, 0.0, 1.0])
    assert acts == [] and near_a <= 0.75 and near_b > 1.0
    acts, near_a, near_b = _done_beside_two_chairs(ekg, 2.2, [1.0, 0.0, 0.0, 0.0])
    assert acts == [] and near_b > 2.0


def test_the_hedge_hop_goes_up_to_its_own_bound_of_moves(ekg):
    """planning.hedge_hop_max_moves (6): a copy 1.3 m beside the chair the robot stands
    0.7 m from has its nearest place within 0.9 m of both five moves off (round a table the
    place near two chairs is often that far: dev-D's dev-25-0, a Done 1.39 m from the goal
    chair at stop 41). The goal hop's bound of 4 used to bound the hedge too: no hedge."""
    red = [1.0, 0.0, 0.0, 0.0]
    acts, near_a, near_b = _done_beside_two_chairs(ekg, 1.5, red)
    assert sum(a.startswith("Move") for a in acts) == 5 and near_a <= 0.9 and near_b <= 0.9
    acts, near_a, near_b = _done_beside_two_chairs(ekg, 1.5, red,
                                                   {"planning.hedge_hop_max_moves": 4})
    assert acts == [] and near_b > 1.0


def _drive_to_a_growing_chair(ekg, stop_within_m):
    """A robot at (0, 0) facing +x sees only the far half of a chair's seat (x 3.0-3.4)
    for its first four steps, then all of it (x 2.4-3.4): the path it planned ends 0.8 m
    from the far half, 0.2 m from the seat's near edge. Returns the robot's distance to the
    seat at its Done and the moves it made."""
    red = [1.0, 0.0, 0.0, 0.0]
    nav = Navigator(load_config(overrides={"navigator.scan_at_start": False,
                                           "planning.goal_stop_within_m": stop_within_m}),
                    ekg)
    nav.set_goal(GoalDescription("Chair", appearance=np.asarray(red, np.float32)))
    nav.grid = _free_room((-2.0, -2.0), (40, 80))

    def chair(x0):
        return InstanceObservation("Chair", 0.9, (0, 0, 1, 1), np.array([3.2, 0.0, 0.45]),
                                   footprint=_box_points(x0, 3.4, -0.2, 0.2),
                                   appearance=np.asarray(red, np.float32))

    pose, moves = (0.0, 0.0, 0.0), 0
    for t in range(30):
        seen = [chair(3.0 if t < 4 else 2.4)]
        act = nav.step(seen, None, None, None, pose, stamp=float(t))
        if act == "Done":
            (nid,) = nav.ikg.node_ids
            return nav.ikg.distance_to_instance(nid, pose), moves
        moves += act.startswith("Move")
        pose = apply_action(pose, act)
    raise AssertionError("no Done")


def test_the_robot_stops_once_within_reach_of_the_goal_on_its_way(ekg):
    """``planning.goal_stop_within_m``: on the way to a confirmed goal the robot decides
    again, and says Done, as soon as it stands that near the goal's footprint; off, it
    drives the path planned from the far half of the seat to its end, well inside the
    success radius of the whole seat."""
    off_d, off_moves = _drive_to_a_growing_chair(ekg, 0.0)
    on_d, on_moves = _drive_to_a_growing_chair(ekg, 0.9)
    assert off_d < 0.5 and off_moves > on_moves
    assert 0.65 < on_d <= 0.9
