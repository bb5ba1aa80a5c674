"""The goal image's depth laid flat and fitted to the robot's map (dgn_ros.core.goal_geometry),
and the place test that keeps a copy of the goal from being confirmed."""

import math

import numpy as np
import pytest

from dgn_ros.core.config import DecisionConfig, GridConfig, load_config
from dgn_ros.core.decision import (DecisionContext, GoalDescription, PriorityRule,
                                   goal_match_degrees)
from dgn_ros.core.goal_geometry import (GoalContextObject, GoalImageGeometry, GoalScan, MapLayers,
                                        context_anchors, context_share, goal_scan, scan_fit)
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


def _scan_with_a_sofa():
    """The goal on the east wall, 2 m ahead, a sofa's box left of it in the goal image (about
    1.24 m to the goal's left on the same wall) and a television's right of it."""
    sofa = GoalContextObject("Sofa", (20, 30, 40, 50))
    tv = GoalContextObject("Television", (120, 10, 140, 20))
    speck = GoalContextObject("Cup", (0, 0, 1, 1), np.zeros((120, 160), bool))
    geo = GoalImageGeometry(_wall_depth(2.0), K, (70, 30, 90, 50), context=(sofa, speck, tv))
    return goal_scan(geo, LEVEL, 0.9, GridConfig())


def test_goal_scan_places_the_goal_images_other_objects():
    scan = _scan_with_a_sofa()
    # the sofa lands 1.24 m left of the goal; the cup's empty mask leaves its box's central
    # half, 4 pixels: too few to place it
    assert scan.context_categories == ("Sofa", "Television")
    assert scan.context_xy[0] - scan.target_xy == pytest.approx([0.0, 1.24], abs=0.05)
    assert scan.context_xy[1] - scan.target_xy == pytest.approx([0.0, -1.24], abs=0.05)
    # an object beyond the grid's range, or with no valid depth, is left out
    depth = _wall_depth(2.0)
    depth[30:51, 20:41] = 0.0
    none = goal_scan(GoalImageGeometry(depth, K, (70, 30, 90, 50),
                                       context=(GoalContextObject("Sofa", (20, 30, 40, 50)),)),
                     LEVEL, 0.9, GridConfig())
    assert none.context_categories == () and none.context_xy.shape == (0, 2)
    far = goal_scan(GoalImageGeometry(_wall_depth(2.0), K, (70, 30, 90, 50),
                                      context=(GoalContextObject("Sofa", (20, 30, 40, 50)),)),
                    LEVEL, 0.9, GridConfig(max_range_m=1.5))
    assert far is not None and far.context_categories == ()
    with pytest.raises(ValueError, match="category"):
        GoalContextObject("", (0, 0, 1, 1))
    with pytest.raises(ValueError, match="box"):
        GoalContextObject("Sofa", (0, 0, 1))
    with pytest.raises(ValueError, match="GoalContextObject"):
        GoalImageGeometry(_wall_depth(2.0), K, (70, 30, 90, 50), context=(("Sofa", (0, 0, 1, 1)),))


def test_the_goal_images_other_objects_tell_two_places_apart():
    """Two places on one wall fit the goal image's layout alike; the sofa beside one of them,
    where the goal image shows it, tells which."""
    grid = _room_map()
    layers = MapLayers(grid)
    scan = _scan_with_a_sofa()
    nodes = [("Sofa", (6.0, 3.2, 0.4)), ("Chair", (1.0, 1.0, 0.5))]
    anchors = context_anchors(scan, nodes)
    assert list(anchors.index) == [0] and anchors.xy.tolist() == [[6.0, 3.2]]
    here, there = (6.0, 2.0), (6.0, 1.0)
    assert scan_fit(layers, scan, here) == pytest.approx(scan_fit(layers, scan, there), abs=0.2)
    # the sofa is 1 of the 2 objects; the television is not in the IKG
    assert context_share(scan, anchors, here) == pytest.approx(0.5, abs=0.05)
    assert context_share(scan, anchors, there) < 0.1          # 2.2 m from where it should be
    # the best heading: the goal image taken facing north, the sofa then west of the goal
    turned = context_anchors(scan, [("Sofa", (4.8, 2.0, 0.4)), ("Television", (7.2, 2.0, 0.4))])
    assert context_share(scan, turned, here) == pytest.approx(1.0, abs=0.05)
    assert context_share(scan, context_anchors(scan, []), here) == 0.0
    # with the map's observed cells: company missing where the map has not looked says
    # nothing (None: no heading judged); where it has looked, it counts
    assert grid.seen(np.array([[3.0, 2.0], [100.0, 2.0], [-1.0, -1.5]])).tolist() == \
        [True, False, False]                                # free inside; off the grid
    unseen = lambda xy: np.zeros(len(xy), bool)
    assert context_share(scan, context_anchors(scan, []), here, unseen) is None
    assert context_share(scan, context_anchors(scan, []), here, grid.seen) == 0.0
    assert context_share(scan, anchors, there, grid.seen) < 0.35
    # the sofa found, the television's place not looked at: the share of what was looked at
    half_seen = lambda xy: xy[:, 1] > 2.0
    assert context_share(scan, anchors, here, half_seen) == pytest.approx(1.0, abs=0.05)
    # a small object counts in proportion to its size: a cup found beside the goal changes
    # the share little, as missing it would (the robot often misses small things)
    assert scan.context_weights.tolist() == pytest.approx([1.0, 1.0], abs=0.05)
    cup_mask = np.zeros((120, 160), bool)
    cup_mask[40:43, 100:103] = True                             # 3 x 3 pixels, 8 cm at 2 m
    with_cup = goal_scan(GoalImageGeometry(
        _wall_depth(2.0), K, (70, 30, 90, 50),
        context=(GoalContextObject("Sofa", (20, 30, 40, 50)),
                 GoalContextObject("Cup", (100, 40, 103, 43), cup_mask))), LEVEL, 0.9,
        GridConfig())
    assert with_cup.context_weights[1] < 0.25
    cup_xy = tuple(with_cup.context_xy[1] - with_cup.target_xy + np.array(here))
    assert context_share(with_cup, context_anchors(with_cup, [("Cup", cup_xy)]), here) < 0.2
    assert context_share(with_cup, context_anchors(with_cup, nodes), here) > 0.8
    alone = goal_scan(GoalImageGeometry(_wall_depth(2.0), K, (70, 30, 90, 50)), LEVEL, 0.9,
                      GridConfig())
    assert context_share(alone, context_anchors(alone, nodes), here) is None


def _ctx_with_company(ikg, shares, min_context=0.35, **kw):
    return DecisionContext(ikg, GoalDescription("Chair"), lambda c: 0.5, (0.0, 0.0), None,
                           DecisionConfig(goal_min_context=min_context),
                           MutualNearestNeighbourMatcher(),
                           goal_context=None if shares is None else shares.__getitem__, **kw)


def test_context_test_confirms_only_the_node_with_the_goal_images_company():
    ikg = _two_copies()
    ok = {n: ok for n, (_, ok) in goal_match_degrees(_ctx_with_company(ikg, {0: 0.2, 1: 0.7})
                                                     ).items()}
    assert ok == {0: False, 1: True}
    d = PriorityRule().decide(_ctx_with_company(ikg, {0: 0.2, 1: 0.7}))
    assert d.is_goal and d.confirmed and d.node_id == 1
    # alone in the IKG a copy is refused too: the robot goes to look at it, unconfirmed
    one = InternalKnowledgeGraph(["Chair", "DiningTable"])
    one.add_observations([InstanceObservation("Chair", 1.0, (0, 0, 1, 1),
                                              np.array((1.0, 0.0, 0.5)))])
    d = PriorityRule().decide(_ctx_with_company(one, {0: 0.2}))
    assert d.node_id == 0 and not d.confirmed
    # no company in the goal image (None), the test off, or no share function: confirmed
    for ctx in (_ctx_with_company(ikg, {0: None, 1: None}),
                _ctx_with_company(ikg, {0: 0.2, 1: 0.2}, min_context=0.0),
                _ctx_with_company(ikg, None)):
        assert all(ok for _, ok in goal_match_degrees(ctx).values())
    # the share leaves m as it is: the best guess at the end of the budget is still the best
    assert {n: m for n, (m, _) in goal_match_degrees(_ctx_with_company(ikg, {0: 0.2, 1: 0.2})
                                                     ).items()} == \
        {n: m for n, (m, _) in goal_match_degrees(_ctx_with_company(ikg, None)).items()}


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


def test_the_copy_being_driven_to_keeps_its_place_within_the_pursuit_margin():
    """decision.goal_pursuit_margin (0.05): on its way to copy 1 the robot is not turned
    back to copy 0 by a fit 0.01 higher (dev-D's dev-8-2: a Done at a copy 2.2 m from the
    goal chair it had been driving to), but by one more than the margin higher it is; with
    no copy pursued, or the margin 0, the best fit wins as before."""
    ikg = _two_copies()

    def best(fits, pursued, keep=0.05):
        ctx = DecisionContext(ikg, GoalDescription("Chair"), lambda c: 0.5, (0.0, 0.0), None,
                              DecisionConfig(goal_geometry_margin=0.1, goal_pursuit_margin=keep),
                              MutualNearestNeighbourMatcher(), goal_fit=fits.__getitem__,
                              goal_pursued=pursued)
        return PriorityRule().decide(ctx).node_id

    assert best({0: 0.40, 1: 0.39}, pursued=1) == 1
    assert best({0: 0.40, 1: 0.39}, pursued=None) == 0
    assert best({0: 0.40, 1: 0.39}, pursued=1, keep=0.0) == 0
    assert best({0: 0.50, 1: 0.39}, pursued=1) == 0
    assert load_config().decision.goal_pursuit_margin == 0.05
    with pytest.raises(ValueError, match="goal_pursuit_margin"):
        load_config(overrides={"decision.goal_pursuit_margin": -0.1})


def test_the_navigator_tells_the_decision_which_goal_it_drives_to(ekg):
    """Navigator._context passes the goal node of the plan being followed, and no node for
    an exploration plan or none."""
    from dgn_ros.core.navigator import Navigator

    nav = Navigator(load_config(overrides={"navigator.scan_at_start": False}), ekg)
    nav.set_goal(GoalDescription("Chair"))
    nid, = nav.observe([InstanceObservation("Chair", 1.0, (0, 0, 1, 1),
                                            np.array((2.0, 0.0, 0.5)))],
                       robot_pose_xyyaw=(0.0, 0.0, 0.0))
    assert nav._context((0.0, 0.0, 0.0)).goal_pursued is None
    assert nav.step([], None, None, None, (0.0, 0.0, 0.0)) != "Done"
    assert nav._state.plan is not None and nav._state.plan.decision.node_id == nid
    assert nav._context((0.0, 0.0, 0.0)).goal_pursued == nid


def test_of_several_confirmed_copies_the_company_weighs_with_the_fit():
    """The context test's share is added to the fit when every confirmed copy has one: the
    nearer copy, its fit 0.05 lower, has the goal image's company round it (dev-D's dev-67-2:
    fits 0.32 and 0.29, shares 0.56 and 0.67 for the copy and the goal chair). A copy whose
    company's places are not seen yet (None) leaves the ranking to the fits, as does the
    context test turned off."""
    ikg = _two_copies()
    fits = {0: 0.65, 1: 0.7}

    def best(shares, **kw):
        return PriorityRule().decide(_ctx(ikg, fits, goal_context=shares.__getitem__,
                                          **kw)).node_id

    assert best({0: 0.9, 1: 0.6}) == 0
    assert best({0: 0.6, 1: 0.9}) == 1
    assert best({0: 0.9, 1: None}) == 1
    assert PriorityRule().decide(_ctx(ikg, fits)).node_id == 1            # no context test
    off = DecisionConfig(goal_geometry_margin=0.1, goal_min_context=0.0)
    ctx = DecisionContext(ikg, GoalDescription("Chair"), lambda c: 0.5, (0.0, 0.0), None,
                          off, MutualNearestNeighbourMatcher(), goal_fit=fits.__getitem__,
                          goal_context={0: 0.9, 1: 0.6}.__getitem__)
    assert PriorityRule().decide(ctx).node_id == 1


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

    bad = {"goal_geometry_margin": -0.1, "goal_geometry_min_cells": 0,
           "goal_geometry_min_fit": 2.0, "goal_geometry_max_goal_m": 0.0,
           "goal_min_context": 1.5, "goal_context_min_objects": 0, "goal_context_sigma_m": 0.0}
    for key, value in bad.items():
        with pytest.raises(ConfigError, match=key):
            load_config(overrides={"decision": {key: value}})
    assert math.isclose(load_config().decision.goal_geometry_margin, 0.1)


def test_a_place_and_company_like_the_goal_images_lower_the_surround_bar():
    """goal_min_surround_placed: a look-alike whose ring fell short of the goal image's is
    confirmed when its place fits the goal image and its company stands round it (dev-0-2:
    a bowl whose ring had 0.53 from 0.8 m was left for a search of the house), unless its
    ring is too unlike (dev-19-2: another bowl on a counter alike, 0.22)."""
    from dgn_ros.core.appearance import HISTOGRAM_SIZE

    red, green, blue, other = (np.zeros(HISTOGRAM_SIZE, np.float32) for _ in range(4))
    red[0], green[50], blue[100], other[150] = 50, 50, 50, 50
    half = green * 0.25 + blue * 0.75                    # surround 0.5 with the goal's
    tenth = green * 0.01 + blue * 0.99                   # 0.1
    ikg = InternalKnowledgeGraph(["Bowl", "CounterTop"])
    ikg.add_observations([
        InstanceObservation("Bowl", 1.0, (0, 0, 1, 1), np.array(p), appearance=a, surround=r)
        for p, a, r in (((1.0, 0.0, 0.9), red, half), ((3.0, 0.0, 0.9), red, half),
                        ((5.0, 0.0, 0.9), other, half), ((7.0, 0.0, 0.9), red, tenth))])
    goal = GoalDescription("Bowl", appearance=red, surround=green)

    def confirmed(fits, shares=None, bar=0.4, fit=0.5, context=0.8):
        cfg = DecisionConfig(goal_min_surround_placed=bar, goal_placed_min_fit=fit,
                             goal_placed_min_context=context)
        ctx = DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), None, cfg,
                              MutualNearestNeighbourMatcher(),
                              goal_fit=None if fits is None else fits.__getitem__,
                              goal_context=None if shares is None else shares.__getitem__)
        return {n: ok for n, (_, ok) in goal_match_degrees(ctx).items()}

    every = {0: 0.9, 1: 0.9, 2: 0.9, 3: 0.9}
    # the place fits and the company is there (or not known): confirmed; node 2 looks
    # otherwise and node 3's ring is far from the goal's, whatever their places
    assert confirmed({0: 0.8, 1: 0.3, 2: 0.9, 3: 0.8}, every) == \
        {0: True, 1: False, 2: False, 3: False}
    assert confirmed({0: 0.8, 1: 0.3, 2: 0.9, 3: 0.8}, dict.fromkeys(every))[0] is True
    assert confirmed({0: 0.8, 1: 0.3, 2: 0.9, 3: 0.8}, bar=0.05)[3] is True
    # a place that fits less, or too little of the company: the surround test stands
    assert not any(confirmed({0: 0.45, 1: 0.3, 2: 0.9, 3: 0.3}).values())
    assert confirmed({0: 0.8, 1: 0.3, 2: 0.9, 3: 0.3}, {**every, 0: 0.7})[0] is False
    assert confirmed({0: 0.8, 1: 0.3, 2: 0.9, 3: 0.3}, {**every, 0: 0.7}, context=0.6)[0]
    assert confirmed({0: 0.45, 1: 0.3, 2: 0.9, 3: 0.3}, fit=0.4)[0] is True
    # both look-alikes pass the lower bar: the place test keeps only the better fit
    assert confirmed({0: 0.6, 1: 0.9, 2: 0.9, 3: 0.3}) == \
        {0: False, 1: True, 2: False, 3: False}
    # off (0), or no goal depth (no fit function): the surround bar alone
    assert not any(confirmed({0: 0.8, 1: 0.9, 2: 0.9, 3: 0.9}, bar=0.0).values())
    assert not any(confirmed(None).values())
    for key, bad in (("goal_min_surround_placed", 2.0), ("goal_placed_min_fit", 1.5),
                     ("goal_placed_min_context", -1.0)):
        with pytest.raises(Exception, match=key):
            load_config(overrides={f"decision.{key}": bad})
