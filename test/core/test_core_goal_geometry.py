"""The goal image's depth laid flat and fitted to the robot's map (dgn_ros.core.goal_geometry),
and the place test that keeps a copy of the goal from being confirmed."""

import math

import numpy as np
import pytest

from dgn_ros.core.config import DecisionConfig, GridConfig, load_config
from dgn_ros.core.decision import (DecisionContext, GoalDescription, PriorityRule,
                                   goal_match_degrees)
from dgn_ros.core.goal_geometry import GoalImageGeometry, GoalScan, MapLayers, goal_scan, scan_fit
from dgn_ros.core.ikg import InternalKnowledgeGraph
from dgn_ros.core.matching import MutualNearestNeighbourMatcher
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.occupancy import OccupancyGrid

#: a level camera facing +x: optical z forward, x to the right (-y), y down (-z)
LEVEL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
K = np.array([[80.0, 0.0, 79.5], [0.0, 80.0, 59.5], [0.0, 0.0, 1.0]])   # 160x120, 90 deg


def _wall_depth(distance=2.0):
    """A wall facing the camera ``distance`` m ahead (depth along the axis is constant) with
    the floor below it: pixels whose ray meets the floor first see the floor."""
    v = np.arange(120, dtype=np.float64)[:, None] * np.ones((1, 160))
    down = (v - K[1, 2]) / K[1, 1]                     # ray slope below the axis
    with np.errstate(divide="ignore"):
        floor_z = np.where(down > 0, 0.9 / down, np.inf)
    return np.minimum(floor_z, distance).astype(np.float32)


def test_goal_scan_lays_a_wall_flat_with_the_goal_on_it():
    geo = GoalImageGeometry(_wall_depth(2.0), K, (70, 30, 90, 50))
    scan = goal_scan(geo, LEVEL, 0.9, GridConfig())
    assert scan.size >= 30
    assert np.all(np.abs(scan.occupied_xy[:, 0] - 2.0) <= 0.1)      # the wall, 2 m ahead
    assert scan.occupied_xy[:, 1].min() < -1.5 and scan.occupied_xy[:, 1].max() > 1.5
    assert np.all(scan.free_xy[:, 0] < 2.0) and len(scan.free_xy) <= 400
    assert scan.target_xy == pytest.approx([2.0, 0.0], abs=0.05)
    assert 0.2 < scan.target_extent_m < 0.6                 # 20 px at 2 m: about 0.5 m
    wide = goal_scan(GoalImageGeometry(_wall_depth(2.0), K, (10, 30, 150, 50)), LEVEL, 0.9,
                     GridConfig())
    assert wide.target_extent_m > 1.2      # the central half of a 3.5 m box: a bed's size
    # no valid depth on the goal: no scan
    empty = _wall_depth(2.0)
    empty[30:51, 70:91] = 0.0
    assert goal_scan(GoalImageGeometry(empty, K, (70, 30, 90, 50)), LEVEL, 0.9,
                     GridConfig()) is None


def test_goal_image_geometry_refuses_what_it_cannot_use():
    with pytest.raises(ValueError, match="2-D"):
        GoalImageGeometry(np.zeros((2, 3, 4)), K, (0, 0, 1, 1))
    with pytest.raises(ValueError, match="intrinsics"):
        GoalImageGeometry(np.zeros((120, 160)), np.eye(2), (0, 0, 1, 1))
    with pytest.raises(ValueError, match="box"):
        GoalImageGeometry(np.zeros((120, 160)), K, (0, 0, 1))
    # a mask of another image is dropped: the box alone says where the goal is
    assert GoalImageGeometry(np.zeros((120, 160)), K, (0, 0, 1, 1),
                             np.ones((10, 10), bool)).mask is None


def _room_map():
    """A mapped 6 x 4 m room: walls round it, free inside."""
    grid = OccupancyGrid(0.1, (-1.0, -1.0), (60, 80), GridConfig())
    inside = np.array([(x, y) for x in np.arange(0.05, 6.0, 0.1)
                       for y in np.arange(0.05, 4.0, 0.1)])
    grid.mark_free(inside)
    wall = [(x, y) for x in np.arange(-0.05, 6.1, 0.1) for y in (-0.05, 4.05)] + \
        [(x, y) for y in np.arange(-0.05, 4.1, 0.1) for x in (-0.05, 6.05)]
    for _ in range(3):
        grid.mark_obstacles(np.array(wall))
    return grid


def test_scan_fit_finds_the_place_the_goal_image_was_taken():
    grid = _room_map()
    layers = MapLayers(grid)
    # the goal image: the east wall 2 m ahead, the goal a picture on it at (6.0, 2.0)
    scan = goal_scan(GoalImageGeometry(_wall_depth(2.0), K, (70, 30, 90, 50)), LEVEL, 0.9,
                     GridConfig())
    on_wall = scan_fit(layers, scan, (6.0, 2.0))
    mid_room = scan_fit(layers, scan, (3.0, 2.0))
    shifted = scan_fit(layers, scan, (5.8, 2.1))           # the node's centroid, 0.2 m off
    assert on_wall > 0.8 and shifted > 0.8
    assert mid_room < on_wall - 0.5                         # its wall would stand in free space
    # unmapped surroundings count neither way
    blank = MapLayers(OccupancyGrid(0.1, (-1.0, -1.0), (60, 80), GridConfig()))
    assert scan_fit(blank, scan, (6.0, 2.0)) == pytest.approx(0.0)
    assert scan_fit(layers, GoalScan(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(2)),
                    (6.0, 2.0)) == 0.0


def _two_copies():
    ikg = InternalKnowledgeGraph(["Chair", "DiningTable"])
    ikg.add_observations([InstanceObservation("Chair", 1.0, (0, 0, 1, 1), np.array(p))
                          for p in [(1.0, 0.0, 0.5), (3.0, 0.0, 0.5)]])
    return ikg


def _ctx(ikg, fits, margin=0.1, goal=None, min_fit=-1.5, **kw):
    return DecisionContext(ikg, goal or GoalDescription("Chair"), lambda c: 0.5, (0.0, 0.0),
                           None, DecisionConfig(goal_geometry_margin=margin,
                                                goal_geometry_min_fit=min_fit),
                           MutualNearestNeighbourMatcher(),
                           goal_fit=None if fits is None else fits.__getitem__, **kw)


def test_place_test_confirms_only_the_copy_whose_place_fits():
    ikg = _two_copies()
    assert {n: ok for n, (_, ok) in goal_match_degrees(_ctx(ikg, None)).items()} == \
        {0: True, 1: True}                                  # both chairs look alike
    fits = {0: 0.3, 1: 0.7}
    assert {n: ok for n, (_, ok) in goal_match_degrees(_ctx(ikg, fits)).items()} == \
        {0: False, 1: True}
    d = PriorityRule().decide(_ctx(ikg, fits))
    assert d.is_goal and d.node_id == 1                     # the farther one, whose place fits
    # within the margin both stay confirmed; margin 0 turns the test off
    assert all(ok for _, ok in goal_match_degrees(_ctx(ikg, {0: 0.65, 1: 0.7})).values())
    assert all(ok for _, ok in goal_match_degrees(_ctx(ikg, fits, margin=0.0)).values())
    assert load_config().decision.goal_geometry_margin == 0.1


def test_place_test_compares_look_alikes_only_and_has_a_floor():
    from dgn_ros.core.appearance import HISTOGRAM_SIZE

    red, blue = np.zeros(HISTOGRAM_SIZE, np.float32), np.zeros(HISTOGRAM_SIZE, np.float32)
    red[0], blue[100] = 50, 50
    ikg = InternalKnowledgeGraph(["Chair"])
    ikg.add_observations([InstanceObservation("Chair", 1.0, (0, 0, 1, 1), np.array(p),
                                              appearance=a)
                          for p, a in [((1.0, 0.0, 0.5), red), ((3.0, 0.0, 0.5), blue)]])
    goal = GoalDescription("Chair", appearance=red)
    # the blue chair fits the goal's place better, but it is another chair: no copy
    ok = {n: ok for n, (_, ok) in goal_match_degrees(_ctx(ikg, {0: 0.2, 1: 0.9},
                                                          goal=goal)).items()}
    assert ok == {0: True, 1: False}
    # the floor applies to a single look-alike too
    ok = {n: ok for n, (_, ok) in goal_match_degrees(_ctx(ikg, {0: -0.2, 1: 0.9}, goal=goal,
                                                          min_fit=0.0)).items()}
    assert ok == {0: False, 1: False}


def test_of_several_confirmed_copies_the_best_fitting_is_the_goal():
    """Both copies stay confirmed within the margin; the robot goes to the one whose place
    fits better, not to the nearer one or the one seen better (m)."""
    ikg = _two_copies()
    fits = {0: 0.65, 1: 0.7}
    assert all(ok for _, ok in goal_match_degrees(_ctx(ikg, fits)).values())
    d = PriorityRule().decide(_ctx(ikg, fits))
    assert d.is_goal and d.node_id == 1
    assert PriorityRule().decide(_ctx(ikg, fits, margin=0.0)).node_id == 0   # test off: nearer
    assert PriorityRule().decide(_ctx(ikg, None)).node_id == 0               # no goal depth
    assert PriorityRule().decide(_ctx(ikg, {0: 0.7, 1: 0.65})).node_id == 0


def test_done_at_one_copy_is_no_permission_for_another():
    ikg = _two_copies()
    fits = {0: 0.3, 1: 0.7}
    # the robot stands at chair 0's approach point; the place test now confirms chair 1
    d = PriorityRule().decide(_ctx(ikg, fits, at_goal_approach=True, goal_approach_node=0))
    assert d.kind == "instance" and d.node_id == 1
    d = PriorityRule().decide(_ctx(ikg, fits, at_goal_approach=True, goal_approach_node=1))
    assert d.kind == "done" and d.node_id == 1


def test_goal_geometry_keys_are_validated():
    from dgn_ros.core.config import ConfigError

    with pytest.raises(ConfigError, match="goal_geometry_margin"):
        load_config(overrides={"decision": {"goal_geometry_margin": -0.1}})
    with pytest.raises(ConfigError, match="goal_geometry_min_cells"):
        load_config(overrides={"decision": {"goal_geometry_min_cells": 0}})
    with pytest.raises(ConfigError, match="goal_geometry_min_fit"):
        load_config(overrides={"decision": {"goal_geometry_min_fit": 2.0}})
    with pytest.raises(ConfigError, match="goal_geometry_max_goal_m"):
        load_config(overrides={"decision": {"goal_geometry_max_goal_m": 0.0}})
    assert math.isclose(load_config().decision.goal_geometry_margin, 0.1)
