import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dgn_ros.core.actions import apply_action
from dgn_ros.core.config import DecisionConfig, IKGConfig, load_config
from dgn_ros.core.decision import (DecisionContext, FallbackChainRule, GoalDescription,
                                   PriorityRule, g_dis, g_fre, g_target, goal_match_degrees,
                                   priority)
from dgn_ros.core.features import external_features
from dgn_ros.core.goal_geometry import GoalScan
from dgn_ros.core.ikg import IKGFormatError, InternalKnowledgeGraph, ObservationError
from dgn_ros.core.matching import MutualNearestNeighbourMatcher, match_degree
from dgn_ros.core import navigator as navigator_module
from dgn_ros.core.navigator import Navigator
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.occupancy import OccupancyGrid
from dgn_ros.core.vocabulary import coco_to_thor
from grid_helpers import corridor_grid

CATS = ["Bed", "Chair", "Pillow", "Sofa", "Toilet"]


def ob(cat, xyz, desc=None, stamp=0.0):
    d = np.zeros((0, 0), np.float32) if desc is None else desc
    kp = np.zeros((d.shape[0], 2), np.float32)
    return InstanceObservation(cat, 0.9, (0, 0, 1, 1), np.array(xyz, float), kp, d, stamp)


def test_fext_eq2_hand_computed():
    pos = np.array([[0, 0, 0], [0.3, 0.4, 0], [0.6, 0, 0], [5, 5, 0]], float)
    f = external_features(pos, [0, 1, 1, 1], 2, robot_size_m=0.4)  # cut-off 2S = 0.8
    assert f[0, 1] == pytest.approx(0.5 + 0.6)   # two chairs within 0.8, the far one not
    assert f[1, 0] == pytest.approx(0.5) and f[1, 1] == pytest.approx(0.5)
    assert f[3].sum() == 0


def test_eq3_and_obstacle_fraction():
    ikg = InternalKnowledgeGraph(CATS, IKGConfig(reachability_lambda=0.6,
                                                 endpoint_clearance_m=0.0))
    assert ikg.reachability_weight(2.0, 0.5) == pytest.approx(0.4 * 2.0 + 0.6 * 0.5)
    g = OccupancyGrid(0.1, (0.0, 0.0), (20, 40))
    g.mark_obstacles(np.array([[x, 1.05] for x in np.arange(1.05, 2.0, 0.1)]))  # 1 m of wall
    o = ikg.obstacle_fraction(np.array([0.05, 1.05]), np.array([[3.95, 1.05]]), g)
    assert o[0] == pytest.approx(1.0 / 3.9, abs=0.03)


def test_matcher_and_degree():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 32)).astype(np.float32)
    perm = rng.permutation(50)
    b = a[perm] + 0.01 * rng.normal(size=(50, 32)).astype(np.float32)
    m = MutualNearestNeighbourMatcher(0.8).match(a, b)
    assert len(m) == 50 and np.all(perm[m[:, 1]] == m[:, 0])
    assert match_degree(m, 50, 80) == 1.0
    assert len(MutualNearestNeighbourMatcher().match(a, rng.normal(size=(50, 32)))) < 10


def test_association_and_new_nodes():
    rng = np.random.default_rng(1)
    d1, d2 = rng.normal(size=(40, 16)).astype(np.float32), rng.normal(size=(40, 16)).astype(
        np.float32)
    ikg = InternalKnowledgeGraph(CATS)
    ids = ikg.add_observations([ob("Chair", (1, 0, 0.4), d1), ob("Bed", (3, 0, 0.3))])
    assert ids == [0, 1] and ikg.graph.has_edge(0, 1)
    # same chair again, slightly moved: updated; a look-alike-less chair next to it: new node
    ids = ikg.add_observations([ob("Chair", (1.1, 0, 0.4), d1 + 0.01),
                                ob("Chair", (1.3, 0, 0.4), d2)])
    assert ids[0] == 0 and ids[1] == 2
    assert ikg.node(0)["sigma"] == 2
    assert ikg.node(0)["position"][0] == pytest.approx(1.05)
    with pytest.raises(ObservationError, match="position"):
        ikg.add_observations([ob("Chair", (np.nan, 0, 0))])


def test_viewpoint_change_within_merge_radius_keeps_one_node():
    """Keypoints of one chair seen from another side share nothing; its position does."""
    rng = np.random.default_rng(2)
    front, side, other = (rng.normal(size=(40, 16)).astype(np.float32) for _ in range(3))
    ikg = InternalKnowledgeGraph(CATS)
    assert ikg.add_observations([ob("Chair", (1.0, 0, 0.4), front)]) == [0]
    assert ikg.add_observations([ob("Chair", (1.25, 0.1, 0.4), side)]) == [0]
    assert ikg.node(0)["sigma"] == 2
    # Beyond the merge radius, unrelated keypoints mean another chair.
    assert ikg.add_observations([ob("Chair", (1.8, 0, 0.4), other)]) == [1]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(CATS), st.floats(-20, 20), st.floats(-20, 20)),
                min_size=1, max_size=8), st.integers(0, 1000))
def test_association_stable_under_reobservation(items, seed):
    rng = np.random.default_rng(seed)
    frame = [ob(c, (x, y, 0.5), rng.normal(size=(20, 8)).astype(np.float32))
             for c, x, y in items]
    ikg = InternalKnowledgeGraph(CATS)
    first = ikg.add_observations(frame, stamp=0.0)
    n = len(ikg)
    for t in range(1, 3):
        again = ikg.add_observations(frame, stamp=float(t))
        assert again == first and len(ikg) == n


def _random_ikg(seed):
    rng = np.random.default_rng(seed)
    ikg = InternalKnowledgeGraph(CATS)
    g = OccupancyGrid(0.1, (-5.0, -5.0), (100, 100))
    g.mark_obstacles(rng.uniform(-4, 4, size=(50, 2)))
    for t in range(4):
        frame = [ob(CATS[rng.integers(5)], (*rng.uniform(-4, 4, 2), 0.5),
                    rng.normal(size=(int(rng.integers(0, 12)), 8)).astype(np.float32))
                 for _ in range(int(rng.integers(1, 6)))]
        ikg.add_observations(frame, g, (0.0, 0.0), stamp=float(t))
    ikg.mark_visited(0)
    return ikg


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000))
def test_ikg_save_load_identity(tmp_path_factory, seed):
    ikg = _random_ikg(seed)
    p = tmp_path_factory.mktemp("ikg") / "g.json"
    ikg.save(p)
    back = InternalKnowledgeGraph.load(p)
    assert back.to_dict() == ikg.to_dict()
    for nid in ikg.node_ids:
        for key in ("f_ext", "keypoints", "descriptors", "position"):
            assert np.array_equal(back.node(nid)[key], ikg.node(nid)[key])


def test_ikg_bad_files(tmp_path):
    ikg = _random_ikg(3)
    d = ikg.to_dict()
    p = tmp_path / "g.json"
    p.write_text(json.dumps(dict(d, version=0)))
    with pytest.raises(IKGFormatError, match="version"):
        InternalKnowledgeGraph.load(p)
    p.write_text(json.dumps(d)[:300])
    with pytest.raises(IKGFormatError, match="damaged"):
        InternalKnowledgeGraph.load(p)
    d["nodes"][0]["f_ext"]["data"] = "AAAA"
    p.write_text(json.dumps(d))
    with pytest.raises(IKGFormatError, match=r"nodes\[0\]"):
        InternalKnowledgeGraph.load(p)


def test_eq5_eq6_terms_hand_computed():
    assert np.allclose(g_fre([1, 2, 4]), [-0.25, -0.5, -1.0])
    assert np.allclose(g_dis([1.0, 4.0]), [0.25, 1.0])
    assert np.allclose(g_target([True, False], [0.5, 0.9]), [0.75, 0.0])
    assert priority(0.75, -0.25, 0.5, 0.2) == pytest.approx(1.2)


def _ctx(ikg, goal, prior, robot=(0.0, 0.0), **kw):
    return DecisionContext(ikg, goal, prior, robot, None, DecisionConfig(**kw),
                           MutualNearestNeighbourMatcher())


def test_crafted_scene_priority_picks_known_instance(shipped_ekg):
    # goal: a Pillow. In view: a Sofa 2 m away and a Bed 4 m away, a Toilet (unrelated).
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    ikg.add_observations([ob("Sofa", (2, 0, 0.4)), ob("Bed", (0, 4, 0.3)),
                          ob("Toilet", (-3, 0, 0.4))])
    goal = GoalDescription("Pillow")
    prior = lambda c: shipped_ekg.prob(c, "Pillow")
    d = PriorityRule().decide(_ctx(ikg, goal, prior))
    # Sofa: P=.13 + g_dis .5 ; Bed: P=.21 + g_dis 1 ; Toilet below tau
    assert d.kind == "instance" and d.node_id == 1
    assert d.terms["g_dis"] == pytest.approx(1.0)
    ikg.mark_visited(1)
    assert PriorityRule().decide(_ctx(ikg, goal, prior)).node_id == 0
    ikg.mark_visited(0)
    assert PriorityRule().decide(_ctx(ikg, goal, prior)).kind == "none"  # no map to explore


def test_eq5_weights_goal_candidates_and_distance_preference(shipped_ekg):
    rng = np.random.default_rng(7)
    goal_desc = rng.normal(size=(40, 16)).astype(np.float32)
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    # a pillow 1 m away that does not match the goal image (unconfirmed), a bed 4 m away
    ikg.add_observations([ob("Pillow", (1, 0, 0.6), rng.normal(size=(40, 16)).astype(np.float32)),
                          ob("Bed", (0, 4, 0.3))])
    goal = GoalDescription("Pillow", np.zeros((40, 2)), goal_desc)
    prior = lambda c: shipped_ekg.prob(c, "Pillow")
    # weight 1: the far bed (g_dis 1 + P .21) outranks the unconfirmed pillow (~.5 + .25 + P),
    # with the paper's g_dis for both (goal_candidate_distance "same")
    d = PriorityRule().decide(_ctx(ikg, goal, prior, goal_term_weight=1.0,
                                   goal_candidate_distance="same"))
    assert d.node_id == 1 and not d.is_goal
    d = PriorityRule().decide(_ctx(ikg, goal, prior, goal_term_weight=3.0,
                                   goal_candidate_distance="same"))
    assert d.node_id == 0 and not d.is_goal and d.terms["g_target"] > 1.5   # look closer first
    # g_dis: the paper prefers farther instances; "nearer" turns it round
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    ikg.add_observations([ob("Sofa", (2, 0, 0.4)), ob("Bed", (0, 4, 0.3))])
    goal = GoalDescription("Pillow")
    assert PriorityRule().decide(_ctx(ikg, goal, prior)).node_id == 1
    d = PriorityRule().decide(_ctx(ikg, goal, prior, distance_preference="nearer"))
    assert d.node_id == 0 and d.terms["g_dis"] == pytest.approx(0.5)
    with pytest.raises(Exception, match="distance_preference"):
        load_config(overrides={"decision.distance_preference": "sideways"})


@pytest.mark.parametrize("mode,expected,g_dis", [("nearer", 0, 0.75), ("same", 1, 1.0)])
def test_eq5_looks_at_the_nearest_unconfirmed_goal_instance_first(shipped_ekg, mode, expected,
                                                                  g_dis):
    """Two chairs whose keypoints fail the goal image's alike: with goal_candidate_distance
    "nearer" the one 1 m off is looked at before the one 4 m off; "same" keeps the paper's
    farther-preferring g_dis for them too (distance_preference)."""
    rng = np.random.default_rng(3)
    goal_desc = rng.normal(size=(40, 16)).astype(np.float32)
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    ikg.add_observations([ob("Chair", (1, 0, 0.4), rng.normal(size=(40, 16)).astype(np.float32)),
                          ob("Chair", (0, 4, 0.4), rng.normal(size=(40, 16)).astype(np.float32))])
    goal = GoalDescription("Chair", np.zeros((40, 2)), goal_desc)
    prior = lambda c: shipped_ekg.prob(c, "Chair")
    d = PriorityRule().decide(_ctx(ikg, goal, prior, goal_candidate_distance=mode))
    assert d.kind == "instance" and not d.is_goal and d.node_id == expected
    assert d.terms["g_dis"] == pytest.approx(g_dis)
    with pytest.raises(Exception, match="goal_candidate_distance"):
        load_config(overrides={"decision.goal_candidate_distance": "farther"})


@pytest.mark.parametrize("radius", [1.5, 0.0])
def test_chairs_at_a_rejected_goal_table_are_not_candidates(shipped_ekg, radius):
    """The goal is a dining table. One was gone to and not confirmed (its appearance differs
    from the goal's); the chair beside it is explained by it, so the farther-preferring Eq. 5
    takes the chair standing alone instead of touring the rejected table's (off at 0)."""
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    ikg.add_observations([ob("DiningTable", (4, 0, 0.4)), ob("Chair", (4.8, 0, 0.4)),
                          ob("Chair", (2, 2, 0.4))])
    table, beside, alone = 0, 1, 2
    ikg.node(table)["appearance"] = np.array([1.0, 0.0], np.float32)
    goal = GoalDescription("DiningTable", appearance=np.array([0.0, 1.0], np.float32))
    prior = lambda c: shipped_ekg.prob(c, "DiningTable")
    assert prior("Chair") > DecisionConfig().tau
    ctx = lambda: _ctx(ikg, goal, prior, rejected_goal_radius_m=radius)
    first = PriorityRule().decide(ctx())
    assert first.node_id == table and not first.is_goal   # looked at closer first
    ikg.mark_visited(table)
    d = PriorityRule().decide(ctx())
    assert d.kind == "instance" and d.node_id == (alone if radius > 0 else beside)
    ikg.mark_visited(d.node_id)
    if radius > 0:   # with nothing else left the best guess, never the explained chair
        last = PriorityRule().decide(ctx())
        assert last.node_id == table and last.is_goal and "best unconfirmed" in last.reason


def test_goal_match_needs_keypoints_and_gives_done(shipped_ekg):
    rng = np.random.default_rng(5)
    goal_desc = rng.normal(size=(40, 16)).astype(np.float32)
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    ikg.add_observations([ob("Chair", (3, 0, 0.4), rng.normal(size=(40, 16)).astype(np.float32)),
                          ob("Chair", (0, 3, 0.4), goal_desc + 0.01)])
    goal = GoalDescription("Chair", np.zeros((40, 2)), goal_desc)
    prior = lambda c: shipped_ekg.prob(c, "Chair")
    for rule in (PriorityRule(), FallbackChainRule()):
        d = rule.decide(_ctx(ikg, goal, prior))
        assert d.is_goal and d.node_id == 1 and d.kind == "instance"
        assert rule.decide(_ctx(ikg, goal, prior, robot=(0.0, 2.5))).kind == "done"


def test_fallback_prefers_most_correlated(shipped_ekg):
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    ikg.add_observations([ob("Sofa", (2, 0, 0.4)), ob("Bed", (0, 4, 0.3))])
    prior = lambda c: shipped_ekg.prob(c, "Pillow")
    d = FallbackChainRule().decide(_ctx(ikg, GoalDescription("Pillow"), prior))
    assert d.node_id == 1  # P(Bed|Pillow) > P(Sofa|Pillow)


def test_vocabulary():
    assert coco_to_thor("couch") == "Sofa" and coco_to_thor("tvmonitor") == "Television"
    assert coco_to_thor("person") is None and coco_to_thor("Sofa") == "Sofa"


S = np.arange(-4.0, 4.0, 0.05)
WALLS = np.concatenate([np.stack([S, np.full_like(S, v)], 1) for v in (-4.0, 3.95)] +
                       [np.stack([np.full_like(S, v), S], 1) for v in (-4.0, 3.95)] +
                       [np.stack([np.full(60, 1.0), np.linspace(-4, -1, 60)], 1)])
XX, YY = np.meshgrid(np.arange(-3.9, 3.9, 0.05), np.arange(-3.9, 3.9, 0.05))
FLOOR = np.stack([XX.ravel(), YY.ravel()], 1)


def _sense(grid, pose, view):
    """A crude range sensor: floor and walls within ``view`` metres become known."""
    near = lambda pts: pts[np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]) < view]
    floor = near(FLOOR)
    floor = floor[np.min(np.abs(floor[:, None, :] - WALLS[None, ::4, :]).max(2), 1) > 0.1]
    grid.mark_free(floor)
    for _ in range(3):
        grid.mark_obstacles(near(WALLS))


def _room_navigator(ekg, goal="Pillow", **over):
    cfg = load_config(overrides=over)
    nav = Navigator(cfg, ekg)
    nav.set_goal(GoalDescription(goal))
    nav.observe([], robot_pose_xyyaw=(0.0, 0.0, 0.0))
    return nav


def _run(nav, objs, view=3.0, steps=200):
    pose = (0.0, 0.0, 0.0)
    wall_grid = OccupancyGrid(0.1, (-5.0, -5.0), (100, 100))
    wall_grid.mark_obstacles(WALLS)
    for t in range(steps):
        _sense(nav.grid, pose, view)
        vis = [ob(c, p) for c, p in objs if math.hypot(p[0] - pose[0], p[1] - pose[1]) < view]
        a = nav.step(vis, None, None, None, pose, stamp=float(t))
        if a == "Done":
            return pose, t
        new = apply_action(pose, a)
        if not wall_grid.occupied()[wall_grid.world_to_cell(new[0], new[1])]:
            pose = new
    return pose, steps


def test_navigator_finds_goal_in_crafted_room(shipped_ekg, ekg):
    objs = [("Bed", (2.5, -2.5, 0.3)), ("Pillow", (3.0, -3.0, 0.6)), ("Sofa", (-2.0, 2.0, 0.4)),
            ("Toilet", (-3.0, -3.0, 0.4))]
    nav = _room_navigator(ekg)
    pose, t = _run(nav, objs)
    assert t < 200 and math.hypot(pose[0] - 3.0, pose[1] + 3.0) <= 1.0
    updated = nav.finish_episode()
    assert "Pillow" in updated and np.allclose(nav.ekg.matrix.sum(1), 1.0)
    assert not np.allclose(nav.ekg.matrix, shipped_ekg.matrix)


@pytest.mark.parametrize("over", [{"decision.rule": "fallback"}, {"navigator.use_ekg": False},
                                  {"navigator.use_ikg": False}])
def test_navigator_variants_run(ekg, over):
    objs = [("Bed", (2.5, -2.5, 0.3)), ("Pillow", (3.0, -3.0, 0.6)), ("Sofa", (-2.0, 2.0, 0.4))]
    nav = _room_navigator(ekg, **over)
    pose, t = _run(nav, objs, steps=150)
    assert t <= 150


@pytest.mark.parametrize("prompts", [True, False])
def test_without_prompts_eq5_weighs_the_goal_category_alone(ekg, prompts):
    """The dgn-no-prompts ablation: the EKG's P(c | goal) is 0 for every other category, so
    a bed and a sofa seen while looking for a pillow are no candidates; a pillow still is."""
    nav = _room_navigator(ekg, **{"navigator.use_prompts": prompts})
    assert (nav.prior("Bed") > 0.1) is prompts and nav.prior("Pillow") > 0.0
    nav.observe([ob("Sofa", (2.0, 0.0, 0.4)), ob("Bed", (0.0, 3.0, 0.3))],
                robot_pose_xyyaw=(0.0, 0.0, 0.0))
    d = nav.decide((0.0, 0.0, 0.0))
    assert (d.kind == "instance") is prompts
    nav.observe([ob("Pillow", (-2.0, 0.0, 0.6))], robot_pose_xyyaw=(0.0, 0.0, 0.0))
    d = nav.decide((0.0, 0.0, 0.0))
    assert d.kind == "instance" and nav.ikg.node(d.node_id)["category"] == "Pillow"


def _run_with_camera(nav, objs, steps=60, view=3.0, hfov_deg=90.0):
    """Like _run, but an object is seen only within the camera's field of view."""
    pose, actions = (0.0, 0.0, 0.0), []
    for t in range(steps):
        _sense(nav.grid, pose, view)
        vis = []
        for c, p in objs:
            bearing = math.atan2(p[1] - pose[1], p[0] - pose[0]) - pose[2]
            bearing = math.atan2(math.sin(bearing), math.cos(bearing))
            if (math.hypot(p[0] - pose[0], p[1] - pose[1]) < view
                    and abs(bearing) <= math.radians(hfov_deg / 2)):
                vis.append(ob(c, p))
        a = nav.step(vis, None, None, None, pose, stamp=float(t))
        actions.append(a)
        if a == "Done":
            break
        pose = apply_action(pose, a)
    return pose, actions


def test_a_target_behind_an_obstacle_the_map_cannot_show_is_given_up(ekg):
    """Bumps the grid cannot record (here: the bump marks are dropped, as when A* finds a
    diagonal gap beside them) used to send the same MoveAhead into the obstacle until the
    step budget was spent; after three bumps in a row the target is given up."""
    pillow = [("Pillow", (3.0, 0.0, 0.6))]
    nav = _room_navigator(ekg, **{"navigator.scan_at_start": False})
    nav._mark_bump = lambda pose, action: None
    pose, bumps, run = (0.0, 0.0, 0.0), {}, (None, 0)   # most bumps in a row per target
    for t in range(60):
        _sense(nav.grid, pose, 3.0)
        a = nav.step([ob(c, p) for c, p in pillow], None, None, None, pose, stamp=float(t))
        if a == "Done":
            break
        new = apply_action(pose, a)
        if new[0] > 0.3:                 # an invisible wall at x = 0.3
            target = nav._state.plan.decision.target_xy
            run = (target, run[1] + 1 if run[0] == target else 1)
            bumps[target] = max(bumps.get(target, 0), run[1])
        else:
            pose = new
            if a.startswith("Move"):
                run = (None, 0)
    pillow_node = nav.ikg.nodes_of("Pillow")[0]
    pillow_xy = tuple(float(v) for v in nav.ikg.node(pillow_node)["position"][:2])
    # three bumps on the way to the pillow, then never again; other targets beyond the wall
    # are given up alike. 3 m away, the pillow is unreachable, not reached
    assert bumps[pillow_xy] == 3 and max(bumps.values()) <= 3
    assert pillow_node in nav.excluded and not nav.at_goal_approach()


def test_a_mapped_room_is_searched_from_close_by_before_giving_up(ekg):
    """The whole room is mapped from the start (no frontier), but the pillow is seen only
    from within 1 m (a small object, a few pixels from across the room). The robot used to
    say Done at once; the coverage search drives it where it has not been until it sees the
    pillow."""
    pillow = [("Pillow", (-3.0, 3.0, 0.6))]

    def run(nav, steps=300):
        pose = (0.0, 0.0, 0.0)
        _sense(nav.grid, pose, 12.0)     # the whole room, once
        for t in range(steps):
            vis = [ob(c, p) for c, p in pillow
                   if math.hypot(p[0] - pose[0], p[1] - pose[1]) < 1.0]
            if nav.step(vis, None, None, None, pose, stamp=float(t)) == "Done":
                return pose, t
            a = nav._state.last_action
            pose = apply_action(pose, a)
        return pose, steps

    pose, t = run(_room_navigator(ekg, **{"decision.coverage_radius_m": 0.0}))
    assert t < 30 and math.hypot(pose[0] + 3.0, pose[1] - 3.0) > 3.0       # gave up at once
    nav = _room_navigator(ekg)
    pose, t = run(nav)
    assert t < 300 and math.hypot(pose[0] + 3.0, pose[1] - 3.0) <= 1.0      # found it
    assert len(nav.travelled_xy) > 5


def test_cover_unvisited_picks_the_nearest_place_not_yet_passed():
    from dgn_ros.core.decision import cover_unvisited

    grid = OccupancyGrid(0.1, (0.0, 0.0), (20, 60))      # a mapped 6 m x 2 m corridor
    xs, ys = np.meshgrid(np.arange(0.05, 6.0, 0.05), np.arange(0.05, 2.0, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    ikg = InternalKnowledgeGraph(CATS)

    def decide(travelled, radius=1.5, robot=(0.5, 1.0)):
        ctx = DecisionContext(ikg, GoalDescription("Pillow"), lambda c: 0.0, robot, grid,
                              DecisionConfig(coverage_radius_m=radius),
                              MutualNearestNeighbourMatcher(), travelled_xy=tuple(travelled))
        return cover_unvisited(ctx)

    d = decide([(0.5, 1.0), (1.5, 1.0)])
    x, y = d.target_xy                    # a corner cell just beyond 1.5 m of (1.5, 1.0)
    assert d.kind == "explore" and 1.5 < math.hypot(x - 1.5, y - 1.0) < 1.6 and x < 3.0
    assert "not yet passed within 1.5 m" in d.reason
    assert decide([(x, 1.0) for x in np.arange(0.5, 6.0, 0.5)]).kind == "none"  # all covered
    assert decide([(0.5, 1.0)], radius=0.0).kind == "none"              # off


def test_a_final_tighter_coverage_pass_comes_before_giving_up_but_after_the_best_guess():
    """decision.coverage_final_radius_m: a corridor covered at 1.5 m is searched once more
    at 0.75 m before the decision is none (a goal hidden from every place passed: dev-C's
    dev-133-0 said Done after 52 of its 500 steps); a goal-category instance seen, the best
    guess comes first; 0 turns the pass off."""
    grid = OccupancyGrid(0.1, (-0.1, -0.1), (22, 62))    # a walled 6 m x 2 m corridor
    xs, ys = np.meshgrid(np.arange(0.05, 6.0, 0.05), np.arange(0.05, 2.0, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    walls = [(x, y) for x in np.arange(-0.05, 6.1, 0.05) for y in (-0.05, 2.05)] + \
            [(x, y) for x in (-0.05, 6.05) for y in np.arange(-0.05, 2.1, 0.05)]
    for _ in range(5):
        grid.mark_obstacles(np.array(walls))
    travelled = tuple((x, 1.0) for x in np.arange(0.5, 6.0, 0.5))   # along the middle

    rng = np.random.default_rng(3)
    goal = GoalDescription("Pillow", np.zeros((40, 2)),
                           rng.normal(size=(40, 16)).astype(np.float32))

    def decide(ikg, final=0.75):
        ctx = DecisionContext(ikg, goal, lambda c: 0.0, (0.5, 1.0), grid,
                              DecisionConfig(coverage_final_radius_m=final),
                              MutualNearestNeighbourMatcher(), travelled_xy=travelled)
        return PriorityRule().decide(ctx)

    d = decide(InternalKnowledgeGraph(CATS))
    assert d.kind == "explore" and "within 0.75 m" in d.reason
    assert min(math.dist(d.target_xy, p) for p in travelled) > 0.65  # off the path (cells)
    assert decide(InternalKnowledgeGraph(CATS), final=0.0).kind == "none"
    ikg = InternalKnowledgeGraph(CATS)
    ikg.add_observations([ob("Pillow", (5.5, 1.0, 0.4),       # unlike the goal image
                             rng.normal(size=(40, 16)).astype(np.float32))])
    ikg.mark_visited(ikg.node_ids[0])
    d = decide(ikg)
    assert d.is_goal and d.kind == "instance" and "best unconfirmed" in d.reason


def test_the_travelled_path_is_never_blocked_by_the_inflation(ekg):
    """planning.clear_travelled_path: a 0.4 m gap in a wall is shut at the robot's
    0.2 m inflation; once the robot has driven through it, its centre line is open again
    (an occupied cell on the path stays blocked), and the room beyond stays reachable from
    wherever the robot stands."""
    def blocked(clear):
        nav = _room_navigator(ekg, **{"navigator.scan_at_start": False,
                                      "planning.clear_travelled_path": clear})
        grid = OccupancyGrid(0.1, (-2.0, -2.0), (40, 40))
        xs, ys = np.meshgrid(np.arange(-1.95, 2.0, 0.1), np.arange(-1.95, 2.0, 0.1))
        grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
        wall = np.array([(0.05, y) for y in np.arange(-1.95, 2.0, 0.1) if abs(y) > 0.2]
                        + [(-1.05, 1.05)])    # and one obstacle on the path's second leg
        for _ in range(5):
            grid.mark_obstacles(wall)
        nav.grid = grid
        nav.travelled_xy = [(-1.5, 0.0), (1.5, 0.0), (1.5, 1.05), (-1.5, 1.05)]
        return nav, nav._blocked((1.5, -1.5))

    nav, b = blocked(True)
    gap, occ = nav.grid.world_to_cell(0.05, 0.0), nav.grid.world_to_cell(-1.05, 1.05)
    beside = nav.grid.world_to_cell(-0.95, 1.05)       # inflated by the obstacle, on the path
    assert not b[gap] and b[occ] and not b[beside]
    reach = nav._context((1.5, -1.5, 0.0)).reachable()
    assert reach[nav.grid.world_to_cell(-1.5, -1.5)]   # beyond the gap
    nav, b = blocked(False)
    assert b[gap] and b[beside]
    assert not nav._context((1.5, -1.5, 0.0)).reachable()[nav.grid.world_to_cell(-1.5, -1.5)]


def _sealed_doorway_grid() -> OccupancyGrid:
    """A mapped 3 x 4 m room, its east wall at x = 1 with a 0.4 m doorway (unknown beyond)."""
    grid = OccupancyGrid(0.1, (-2.0, -2.0), (40, 40))
    xs, ys = np.meshgrid(np.arange(-1.95, 1.95, 0.05), np.arange(-1.95, 1.95, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    wall = [(1.05, y) for y in np.arange(-1.95, 1.95, 0.05) if abs(y) > 0.2]
    box = [(x, y) for x in np.arange(-1.95, 1.0, 0.05) for y in (-1.95, 1.95)] + \
          [(-1.95, y) for y in np.arange(-1.95, 1.95, 0.05)]
    for _ in range(5):
        grid.mark_obstacles(np.array(wall + box))
    return grid


def test_a_doorway_the_inflation_seals_is_planned_through_once_nothing_else_is_left(ekg):
    """A wall at x = 1 with a 0.4 m doorway: inflated by the robot's 0.2 m the doorway is
    shut and the unknown beyond x = 1.9 unreachable, so the robot used to give up; with
    nothing else left it plans with narrow_passage_radius_m (0.1 m) and goes through."""
    def navigator(**over):   # no coverage search: the room itself counts as seen
        nav = _room_navigator(ekg, **{"navigator.scan_at_start": False,
                                      "decision.coverage_radius_m": 0.0, **over})
        nav.grid = _sealed_doorway_grid()
        return nav

    nav = navigator()
    assert nav.step([], None, None, None, (0.0, 0.0, 0.0)) != "RotateLeft"
    assert nav._narrow and nav._state.plan.decision.target_xy[0] > 1.0   # through the door
    off = navigator(**{"planning.narrow_passage_radius_m": 0.2})
    assert off.step([], None, None, None, (0.0, 0.0, 0.0)) == "RotateLeft"   # nothing to do
    assert not off._narrow and off._state.plan is None


def test_a_sealed_doorway_is_tried_before_the_coverage_search(ekg):
    """The same room with the coverage search on: its corners lie farther than 1.5 m from the
    robot, so the search used to tour them before the doorway (dev-10-0: 140 steps of nooks
    before the narrow inflation opened the way to the goal's room; dev-55-0 went to a wrong
    guess instead). The rooms beyond come first now; the corners stay for later."""
    from dgn_ros.core.decision import cover_unvisited

    nav = _room_navigator(ekg, **{"navigator.scan_at_start": False})
    nav.grid = _sealed_doorway_grid()
    ctx = nav._context((0.0, 0.0, 0.0))
    assert ctx.can_narrow and cover_unvisited(ctx).kind == "explore"   # corners to cover
    nav.step([], None, None, None, (0.0, 0.0, 0.0))
    assert nav._narrow and nav._state.plan.decision.target_xy[0] > 1.0   # through the door
    assert not nav._context((0.0, 0.0, 0.0)).can_narrow


def test_after_the_look_before_done_only_a_copy_nearby_is_gone_to(ekg):
    """The look before Done was made for a goal node at (1, 0). A goal node the decision
    prefers after it within 3.5 m is approached (a copy round the same table); one 5 m off is
    not: the robot says Done where it stands (dev-28-0: a bed in another room). A decision for
    no goal node (the look withdrew every confirmation) is followed (dev-72-0)."""
    from dgn_ros.core.decision import Decision

    for target, done in (((6.0, 0.0), True), ((2.0, 0.5), False)):
        nav = _room_navigator(ekg, **{"navigator.scan_at_start": False})
        nav._look_xy = (1.0, 0.0)
        nav.decide = lambda pose, t=target: Decision("instance", 7, t, is_goal=True)
        assert (nav.step([], None, None, None, (0.0, 0.0, 0.0)) == "Done") is done
        assert nav._look_xy is None                 # only the decision after the look
    # the look's views withdrew every confirmation: the decision is followed, no Done
    nav = _room_navigator(ekg, **{"navigator.scan_at_start": False})
    nav._look_xy = (1.0, 0.0)
    nid, = nav.observe([ob("Pillow", (2.5, 0.0, 0.4))], robot_pose_xyyaw=(0.0, 0.0, 0.0))
    nav.decide = lambda pose: Decision("instance", nid, (2.5, 0.0))
    assert nav.step([], None, None, None, (0.0, 0.0, 0.0)) != "Done"
    assert nav._state.plan is not None and nav._state.plan.decision.node_id == nid


def test_after_the_look_before_done_a_far_goal_is_gone_to_once_the_looked_at_one_lapses(ekg):
    """The look before Done was made for a pillow at (1, 0); the decision after it prefers a
    goal node 5 m off. While the pillow stays confirmed the robot says Done at it (a copy in
    another room is no reason to leave); once the look withdrew its confirmation (here: its
    colours no longer the goal's) the far goal is gone to (dev-D's dev-28-0: the bed the
    look was made for failed the place test against the goal bed it showed, and the robot
    said Done at the wrong one, 4.7 m from the goal)."""
    from dgn_ros.core.appearance import HISTOGRAM_SIZE
    from dgn_ros.core.decision import Decision

    red, blue = (np.zeros(HISTOGRAM_SIZE, np.float32) for _ in range(2))
    red[0], blue[100] = 50, 50
    for colours, done in ((red, True), (blue, False)):
        nav = _room_navigator(ekg, **{"navigator.scan_at_start": False})
        nav.set_goal(GoalDescription("Pillow", appearance=red))
        pillow = ob("Pillow", (1.0, 0.0, 0.4))
        pillow.appearance = colours
        nid, = nav.observe([pillow], robot_pose_xyyaw=(0.0, 0.0, 0.0))
        assert nav._still_confirmed(nid, (0.0, 0.0, 0.0)) is done
        nav._look_xy, nav._look_node = (1.0, 0.0), nid
        nav.decide = lambda pose: Decision("instance", 7, (6.0, 0.0), is_goal=True)
        assert (nav.step([], None, None, None, (0.0, 0.0, 0.0)) == "Done") is done
        assert nav._look_xy is None and nav._look_node is None
        if not done:
            assert nav._state.plan is not None and \
                nav._state.plan.decision.target_xy == (6.0, 0.0)


def test_the_one_goal_instance_seen_does_not_cut_a_scan_and_is_looked_round_before_done(ekg):
    """decision.goal_min_surround_sole: a pillow with the goal's colours whose surround is
    only half like the goal image's (0.5, under goal_min_surround's 0.6) is the goal while it
    is the one pillow seen. It does not cut the start scan short (dev-C's dev-65-0 with the
    bar's first version, which asked only that no other node look alike: a copy of the goal
    bed confirmed at the scan's first turn, the goal bed in view at the next), and
    before its Done the robot looks round for a second pillow, with no place test (no goal
    depth here). A pillow that passes the surround test does neither."""
    from dgn_ros.core.appearance import HISTOGRAM_SIZE

    red, green, blue = (np.zeros(HISTOGRAM_SIZE, np.float32) for _ in range(3))
    red[0], green[50], blue[100] = 50, 50, 50
    goal = GoalDescription("Pillow", appearance=red, surround=green)
    for surround, sole in ((green * 0.25 + blue * 0.75, True), (green, False)):
        pillow = ob("Pillow", (0.6, 0.0, 0.4))
        pillow.appearance, pillow.surround = red, surround
        nav = _room_navigator(ekg, **{"decision.goal_min_surround_sole": 0.45})  # scan on
        nav.set_goal(goal)
        turns = nav._state.scan_turns
        nav.observe([pillow], robot_pose_xyyaw=(0.0, 0.0, 0.0))
        assert nav.goal_in_sight((0.0, 0.0, 0.0)).confirmed    # the goal, either way
        first = nav.step([], None, None, None, (0.0, 0.0, 0.0))
        if sole:    # the scan goes on; at its end the look before Done, then the Done
            assert first == "RotateLeft" and nav._state.scan_turns == turns - 1
            nav._state.scan_turns = 0
            assert nav.step([], None, None, None, (0.0, 0.0, 0.0)) == "RotateLeft"
            assert nav._looked_before_done
        else:       # the goal in sight cuts the scan short; no look without the place test
            assert first == "Done" and not nav._looked_before_done
    # the bar off: the half-alike pillow is no goal at all
    nav = _room_navigator(ekg, **{"decision.goal_min_surround_sole": 0.0})
    nav.set_goal(goal)
    pillow.surround = green * 0.25 + blue * 0.75
    nav.observe([pillow], robot_pose_xyyaw=(0.0, 0.0, 0.0))
    assert nav.goal_in_sight((0.0, 0.0, 0.0)) is None


def test_no_look_before_done_without_the_steps_for_it(ekg, monkeypatch):
    """The look before Done is four quarter turns and then the Done: with four steps or
    fewer left it would spend the budget and never say Done (dev-87-0 stood 0.8 m from the
    apple when its last four steps turned it round)."""
    from dgn_ros.core.decision import Decision

    for left, first in ((5, "RotateLeft"), (4, "Done")):
        nav = _room_navigator(ekg, **{"navigator.scan_at_start": False})
        nav.set_goal(GoalDescription("Pillow"), max_steps=500)
        nav._state.steps = 500 - left
        monkeypatch.setattr(nav, "_goal_fit_function", lambda: (lambda nid: 0.0))
        nav.decide = lambda pose: Decision("done", 7, (0.5, 0.0), is_goal=True)
        assert nav.step([], None, None, None, (0.0, 0.0, 0.0)) == first


def test_a_correlated_object_behind_a_long_wall_is_not_toured_to(ekg):
    """planning.max_detour_ratio: a bed 2 m away behind a wall whose only gap is 8 m off is
    a 17 m drive; that sub-target is given up like an unreachable one. The goal (here a
    category-only goal: every pillow is it) is driven to all the same."""
    def step(category, goal=None, **over):
        nav = _room_navigator(ekg, **{"navigator.scan_at_start": False, **over})
        if goal is not None:
            nav.set_goal(goal)
        grid = OccupancyGrid(0.1, (-1.5, -1.5), (50, 110))      # x in [-1.5, 9.5], y in [-1.5, 3.5]
        xs, ys = np.meshgrid(np.arange(-1.45, 9.45, 0.05), np.arange(-1.45, 3.45, 0.05))
        grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
        walls = [(x, y) for x in np.arange(-1.45, 9.45, 0.05) for y in (-1.45, 3.4)] + \
                [(x, y) for x in (-1.45, 9.4) for y in np.arange(-1.45, 3.45, 0.05)] + \
                [(x, 1.0) for x in np.arange(-1.45, 8.0, 0.05)]
        for _ in range(5):
            grid.mark_obstacles(np.array(walls))
        nav.grid = grid
        seen = ob(category, (0.0, 2.2, 0.4))
        if goal is not None:    # colours unlike the goal image's
            seen.appearance = np.array([0.0, 1.0], np.float32)
        nid, = nav.observe([seen], robot_pose_xyyaw=(0.0, 0.0, 0.0))
        nav.step([], None, None, None, (0.0, 0.0, 0.0))
        return nav, nid

    nav, bed = step("Bed")
    assert bed in nav.excluded
    assert nav._state.plan is None or nav._state.plan.decision.node_id != bed
    nav, bed = step("Bed", **{"planning.max_detour_ratio": 0.0})        # off
    assert nav._state.plan.decision.node_id == bed and nav._state.plan.length > 15.0
    nav, pillow = step("Pillow")
    assert pillow not in nav.excluded and nav._state.plan.decision.node_id == pillow
    # planning.candidate_detour_ratio: a pillow not confirmed as the goal (the goal image's
    # colours differ from the observation's) is given up too, but only as
    # visited (not unreachable): the goal tests and the best guess still see it
    unconfirmed = GoalDescription("Pillow", appearance=np.array([1.0, 0.0], np.float32))
    for ratio in (0.0, 3.0, 10.0):
        nav, pillow = step("Pillow", unconfirmed, **{"planning.candidate_detour_ratio": ratio})
        plan = nav._state.plan
        if ratio == 3.0:    # 17 m > 3 * 2.2 + 2
            assert pillow not in nav.excluded and nav.ikg.node(pillow)["visited"]
            assert plan is None or plan.decision.node_id != pillow
            assert pillow in goal_match_degrees(nav._context((0.0, 0.0, 0.0)))
        else:               # off, or 17 m < 10 * 2.2 + 2
            assert plan.decision.node_id == pillow and not plan.decision.is_goal


def test_the_whole_drive_to_a_correlated_object_is_bounded_not_each_replan(ekg):
    """planning.max_detour_ratio bounds the drive since the instance was first planned to:
    re-plans from farther round each pass the per-plan test on their own (dev-26-1: a pillow
    2.65 m off when chosen, 4 m driven, then a 6 m re-plan from 4.65 m away). A plan to
    another target starts a new pursuit; an unconfirmed instance of the goal's category only
    at planning.candidate_detour_ratio."""
    from dgn_ros.core.decision import Decision
    from dgn_ros.core.navigator import PlannedPath

    ratios = {"planning.max_detour_ratio": 3.0, "planning.candidate_detour_ratio": 3.0}
    nav = _room_navigator(ekg, **{"navigator.scan_at_start": False, **ratios})
    bed, = nav.observe([ob("Bed", (2.0, 0.0, 0.4))], robot_pose_xyyaw=(0.0, 0.0, 0.0))

    def plan(node, length, end=(2.0, 0.0)):
        return PlannedPath([], [], ["MoveAhead"], length, Decision("instance", node, end),
                           goal_xy=end)

    nav._follow(plan(bed, 2.0), (0.0, 0.0, 0.0))          # chosen 2 m away
    nav._driven_m += 6.0                                  # driven round since
    here = (2.0, -2.5, 0.0)                               # 2.5 m from the bed now
    again = plan(bed, 3.0)
    assert 3.0 <= 3.0 * 2.5 + 2.0                         # the per-plan test alone passes
    assert nav._is_detour(again, here)                    # 6 + 3 > 3 * 2 + 2
    assert not nav._is_detour(plan(bed, 1.5), here)       # 6 + 1.5 is within it
    off = _room_navigator(ekg, **{"navigator.scan_at_start": False,
                                  "planning.max_detour_ratio": 0.0})
    off._follow(plan(bed, 2.0), (0.0, 0.0, 0.0))
    off._driven_m += 6.0
    assert not off._is_detour(again, here)                # off

    nav._follow(plan(None, 1.0, (0.0, 1.0)), here)        # a frontier in between
    assert nav._pursuit is None
    nav._follow(again, here)                              # the bed again: a new pursuit
    assert not nav._is_detour(plan(bed, 3.0), here)
    pillow, = nav.observe([ob("Pillow", (2.0, 0.5, 0.4))], robot_pose_xyyaw=here)
    nav._follow(plan(pillow, 2.0, (2.0, 0.5)), (0.0, 0.0, 0.0))
    nav._driven_m += 20.0
    assert nav._is_detour(plan(pillow, 3.0, (2.0, 0.5)), here)       # 20 + 3 > 3 * 2 + 2
    loose = _room_navigator(ekg, **{"navigator.scan_at_start": False, **ratios,
                                    "planning.candidate_detour_ratio": 0.0})
    pillow, = loose.observe([ob("Pillow", (2.0, 0.5, 0.4))], robot_pose_xyyaw=here)
    loose._follow(plan(pillow, 2.0, (2.0, 0.5)), (0.0, 0.0, 0.0))
    loose._driven_m += 20.0
    assert not loose._is_detour(plan(pillow, 3.0, (2.0, 0.5)), here)  # the goal's category


def test_scan_at_start_finds_a_goal_behind_the_robot(ekg):
    behind = [("Pillow", (-2.0, 0.0, 0.6))]
    nav = _room_navigator(ekg)  # scan_at_start is the default
    pose, actions = _run_with_camera(nav, behind)
    # two quarter turns bring the pillow into view; the scan stops there and the robot goes
    assert actions[:2] == ["RotateLeft", "RotateLeft"] and actions[2] != "RotateLeft"
    assert actions[-1] == "Done" and math.hypot(pose[0] + 2.0, pose[1]) <= 1.0
    # nothing in view: the scan is a full circle (3 more quarter turns), then a decision
    nav = _room_navigator(ekg)
    _, actions = _run_with_camera(nav, [], steps=4)
    assert actions[:3] == ["RotateLeft"] * 3 and actions[3] != "RotateLeft"
    # a goal in view at the start: no scan at all
    nav = _room_navigator(ekg)
    _, actions = _run_with_camera(nav, [("Pillow", (2.0, 0.0, 0.6))])
    assert actions[0] != "RotateLeft" and actions[-1] == "Done"
    # switched off: the robot decides at once, without the goal, so it never turns round
    nav = _room_navigator(ekg, **{"navigator.scan_at_start": False})
    _, actions = _run_with_camera(nav, behind, steps=3)
    assert actions[:2] != ["RotateLeft", "RotateLeft"]


def _walled_corridor(y_max, wall_y_max, wall_points):
    """Free floor x in [-2.95, 1.95], y in [-1.95, y_max], closed by walls along its long
    sides (unknown beyond both ends) and cut by a wall at x = 1 up to ``wall_y_max``."""
    grid = OccupancyGrid(0.1, (-4.0, -2.0 if y_max < 2.0 else -3.0),
                         (40 if y_max < 2.0 else 70, 80))
    xs, ys = np.meshgrid(np.arange(-2.95, 1.95, 0.05), np.arange(-1.95, y_max, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    wall = np.stack([np.full(wall_points, 1.0), np.linspace(-1.95, wall_y_max, wall_points)], 1)
    sides = np.concatenate([np.stack([np.linspace(-2.95, 1.95, 99), np.full(99, y)], 1)
                            for y in (-1.95, y_max)])
    for _ in range(5):
        grid.mark_obstacles(np.concatenate([wall, sides]))
    return grid


def test_exploration_skips_frontiers_the_robot_cannot_reach(shipped_ekg):
    from dgn_ros.core.decision import explore_nearest_frontier
    from dgn_ros.core.occupancy import reachable_from

    # free floor on both sides of a wall at x = 1; unknown beyond x = 1.9 (east, 1 m away
    # behind the wall) and beyond x = -2.9 (west, 2.9 m away, reachable)
    grid = _walled_corridor(y_max=1.95, wall_y_max=1.95, wall_points=80)
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    robot = (0.0, 0.0)
    blind = DecisionContext(ikg, GoalDescription("Pillow"), lambda c: 0.0, robot, grid,
                            DecisionConfig(), MutualNearestNeighbourMatcher())
    assert explore_nearest_frontier(blind).target_xy[0] > 1.0   # behind the wall
    seeing = DecisionContext(ikg, GoalDescription("Pillow"), lambda c: 0.0, robot, grid,
                             DecisionConfig(), MutualNearestNeighbourMatcher(),
                             reachable=lambda: reachable_from(grid.occupied(),
                                                              grid.world_to_cell(*robot)))
    d = explore_nearest_frontier(seeing)
    assert d.kind == "explore" and d.target_xy[0] < -2.5      # the reachable west edge


def test_a_frontier_behind_a_wall_beside_the_robot_is_not_taken(shipped_ekg):
    """Through a window the depth camera maps a strip of floor outside the house. With the
    robot beside the wall, a reachable cell lies two cells from that strip's frontier across
    the one-cell wall; the reach tolerance must not cross the wall (the front door's hole made
    the same kind of strip, and dev-11-1 spent 80 steps beside it)."""
    from dgn_ros.core.decision import explore_nearest_frontier
    from dgn_ros.core.occupancy import dilate

    grid = OccupancyGrid(0.1, (-2.0, -2.0), (40, 40))
    xs, ys = np.meshgrid(np.arange(-1.95, 1.2, 0.05), np.arange(-1.95, 1.95, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))       # room + a strip to x = 1.2
    walls = [(1.05, y) for y in np.arange(-1.95, 1.95, 0.05)] + \
            [(x, y) for x in np.arange(-1.95, 1.05, 0.05) for y in (-1.95, 1.9)] + \
            [(-1.95, y) for y in np.arange(-1.95, 1.95, 0.05)]
    for _ in range(5):
        grid.mark_obstacles(np.array(walls))
    nav = Navigator(load_config(), shipped_ekg)
    nav.set_goal(GoalDescription("Pillow"))
    nav.grid = grid
    ctx = nav._context((0.75, 0.0, 0.0))
    reach = ctx.reachable()
    strip = grid.frontier_mask() & ~reach
    assert strip.any() and (dilate(reach, ctx.reach_tolerance_cells) & strip).any()
    d = explore_nearest_frontier(ctx)
    assert d.kind == "none", d          # the strip's frontier is not a target


def test_the_nearest_frontier_is_the_nearest_to_drive_to(shipped_ekg):
    from dgn_ros.core.decision import explore_nearest_frontier
    from dgn_ros.core.occupancy import path_distances, reachable_from

    # a closed corridor y in [-2, 3.5]; unknown beyond x = 1.95 (east) and x = -2.95 (west).
    # A wall at x = 1 leaves a gap at its top only: the east frontier is 1.95 m away in a
    # straight line and about 5 m to drive, the west one 2.95 m either way
    grid = _walled_corridor(y_max=3.45, wall_y_max=2.9, wall_points=50)
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    robot = (0.0, 0.0)
    cell = grid.world_to_cell(*robot)
    blocked = grid.occupied()
    common = dict(reachable=lambda: reachable_from(blocked, cell))
    straight = DecisionContext(ikg, GoalDescription("Pillow"), lambda c: 0.0, robot, grid,
                               DecisionConfig(), MutualNearestNeighbourMatcher(), **common)
    assert explore_nearest_frontier(straight).target_xy[0] > 1.5      # east, behind the wall
    driving = DecisionContext(
        ikg, GoalDescription("Pillow"), lambda c: 0.0, robot, grid, DecisionConfig(),
        MutualNearestNeighbourMatcher(), **common,
        path_distances=lambda ends: path_distances(blocked, cell, ends) * grid.resolution)
    d = explore_nearest_frontier(driving)
    assert d.kind == "explore" and d.target_xy[0] < -2.5              # west, the open way
    assert "3.00 m to drive" in d.reason
    # the navigator measures driving distances only when decision.frontier_distance says so
    for choice, wired in (("straight", False), ("driving", True)):
        nav = Navigator(load_config(overrides={"decision.frontier_distance": choice}),
                        shipped_ekg)
        nav.set_goal(GoalDescription("Pillow"))
        nav.grid = grid
        ctx = nav._context((0.0, 0.0, 0.0))
        assert (ctx.path_distances is not None) == wired
        if wired:
            assert explore_nearest_frontier(ctx).target_xy[0] < -2.5
    with pytest.raises(Exception, match="frontier_distance"):
        load_config(overrides={"decision.frontier_distance": "diagonal"})


def test_resumed_ikg_makes_a_remembered_goal_a_candidate_at_once(ekg):
    """A robot that keeps its map: the IKG of an earlier goal (ikg_node's, through ikg/get)
    seeds the navigator, so a pillow seen before is approached with no exploration although
    it is not in view now; visited marks of the earlier goal are cleared."""
    objs = [("Bed", (2.5, -2.5, 0.3)), ("Pillow", (3.0, -3.0, 0.6))]
    first = _room_navigator(ekg, goal="Bed")
    pose, t = _run(first, objs)
    assert t < 200 and first.ikg.nodes_of("Pillow")
    saved = json.loads(json.dumps(first.ikg.to_dict()))  # through the wire format
    for node in saved["nodes"]:
        node["visited"] = True  # as sub-targets reached during the earlier goal

    resumed = _room_navigator(ekg, goal="Pillow", **{"navigator.scan_at_start": False})
    assert resumed.resume_ikg(saved, where="test") == len(first.ikg)
    assert not any(resumed.ikg.node(n)["visited"] for n in resumed.ikg.node_ids)
    pillow = resumed.ikg.nodes_of("Pillow")[0]
    assert resumed.decide((0.0, 0.0, 0.0)).node_id == pillow   # no exploring first
    pose, actions = _run_with_camera(resumed, [], steps=80)    # never in view this time
    assert actions[-1] == "Done" and math.hypot(pose[0] - 3.0, pose[1] + 3.0) <= 1.0

    fresh = _room_navigator(ekg, goal="Pillow", **{"navigator.scan_at_start": False})
    _sense(fresh.grid, (0.0, 0.0, 0.0), 3.0)
    assert fresh.decide((0.0, 0.0, 0.0)).kind == "explore"     # what resuming saves
    bad = dict(saved, categories=saved["categories"][:-1])
    with pytest.raises(IKGFormatError, match="test"):
        fresh.resume_ikg(bad, where="test")


def test_done_at_the_goal_approach_holds_only_where_it_was_reached(ekg):
    """The robot reaches the pillow's approach point, but the views from there make the
    pillow fail its appearance test, and it drives on towards the bed. When the pillow passes
    again the robot is 1.5 m from it: it must approach it again, not say Done from there (it
    did, with the permission of the approach point kept for the rest of the goal: dev-3-0)."""
    pillow_xyz, bed_xyz = (2.5, 0.0, 0.4), (-3.0, 2.5, 0.3)
    same, other = np.array([1.0, 0.0, 0.0, 0.0], np.float32), np.array([0, 0, 0, 1.0], np.float32)
    nav = Navigator(load_config(overrides={"navigator.scan_at_start": False}), ekg)
    nav.set_goal(GoalDescription("Pillow", appearance=same))
    nav.observe([], robot_pose_xyyaw=(0.0, 0.0, 0.0))

    def seen(cat, xyz, hist):
        return InstanceObservation(cat, 0.9, (0, 0, 1, 1), np.array(xyz, float),
                                   appearance=hist)

    pose, phase, approached, done_at = (0.0, 0.0, 0.0), "far", False, None
    for t in range(300):
        _sense(nav.grid, pose, 8.0)
        d = math.hypot(pose[0] - pillow_xyz[0], pose[1] - pillow_xyz[1])
        if phase == "far" and d < 1.3:
            phase = "close"            # the views from close by look different
        elif phase == "close" and approached and d > 1.4:
            phase = "again"            # ... and from farther away the pillow passes again
        hist = {"far": 50 * same, "close": 5000 * other, "again": 50000 * same}[phase]
        a = nav.step([seen("Pillow", pillow_xyz, hist), seen("Bed", bed_xyz, 50 * other)],
                     None, None, None, pose, stamp=float(t))
        approached |= nav.at_goal_approach()
        if a == "Done":
            done_at = d
            break
        pose = apply_action(pose, a)
    assert approached and phase == "again"
    assert done_at is not None and done_at <= 1.0


@pytest.mark.parametrize("keep", [True, False])
def test_a_path_cut_short_is_planned_again_to_the_same_instance(ekg, keep):
    """navigator.keep_instance_target: the robot heads for the farther of two beds (Eq. 5's
    distance term); a box on the way, seen once it is near, blocks the path. Planned again,
    the path goes round the box to the same bed; deciding again instead switched to the
    other bed, now the farther one (dev-3-0 circled a table that way for 190 steps)."""
    beds = [("Bed", (2.6, 0.0, 0.3)), ("Bed", (-2.4, 0.0, 0.3))]
    nav = _room_navigator(ekg, **{"navigator.scan_at_start": False,
                                  "navigator.keep_instance_target": keep})
    pose, first, box_seen = (0.0, 0.0, 0.0), None, False
    for t in range(12):
        _sense(nav.grid, pose, 8.0)
        if pose[0] >= 0.5 and not box_seen:
            box = np.stack([np.full(21, 1.3), np.linspace(-0.5, 0.5, 21)], 1)
            for _ in range(5):
                nav.grid.mark_obstacles(box)
            box_seen = True
        a = nav.step([ob(c, p) for c, p in beds], None, None, None, pose, stamp=float(t))
        target = nav._state.plan.decision.node_id
        first = target if first is None else first
        if box_seen:
            break
        pose = apply_action(pose, a)
    east = min(nav.ikg.nodes_of("Bed"), key=lambda n: -nav.ikg.node(n)["position"][0])
    assert first == east and box_seen
    assert (target == east) == keep
    if keep:   # round the box
        assert max(abs(p[1]) for p in nav._state.plan.poses) > 0.5


def _at_approach_point(ekg, hop_moves, pillow_xy=(1.2, 0.0), wall=None, origin=(-2.0, -2.0)):
    """A robot at (0, 0) facing +x, stopped at its approach point for a pillow (the goal)
    beyond success_radius_m of it, as when the moves ended off the planned cell; the map
    is free but for ``wall`` (occupied map points); its cells start at ``origin``."""
    nav = Navigator(load_config(overrides={"planning.goal_hop_max_moves": hop_moves,
                                           "navigator.scan_at_start": False}), ekg)
    nav.set_goal(GoalDescription("Pillow"))
    grid = OccupancyGrid(0.1, origin, (40, 60))
    xs, ys = np.meshgrid(np.arange(-1.95, 3.95, 0.05), np.arange(-1.95, 1.95, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    if wall is not None:
        for _ in range(5):
            grid.mark_obstacles(wall)
    nav.grid = grid
    seen = [ob("Pillow", (*pillow_xy, 0.4))]
    nav.observe(seen, robot_pose_xyyaw=(0.0, 0.0, 0.0))
    (nid,) = nav.ikg.nodes_of("Pillow")
    nav._goal_approach_xy, nav._goal_approach_node = (0.0, 0.0), nid
    return nav, seen


def _until_done(nav, seen, bumps=lambda a, b: False, steps=16):
    """Step until Done; a move for which ``bumps(from, to)`` leaves the robot where it was."""
    pose, acts = (0.0, 0.0, 0.0), []
    for t in range(steps):
        a = nav.step(seen, None, None, None, pose, stamp=float(t))
        if a == "Done":
            return pose, acts
        acts.append(a)
        new = apply_action(pose, a)
        if not bumps(pose[:2], new[:2]):
            pose = new
    raise AssertionError(f"no Done in {steps} steps: {acts}")


def test_a_done_beyond_the_success_radius_takes_the_last_moves_first(ekg):
    """planning.goal_hop_max_moves: the approach point permits a Done 1.2 m from the goal
    node (dev-D's dev-5-1 said Done 1.17 m from the node, 1.00 m from the bear). On, the robot
    first makes the fewest moves on its own lattice to 0.1 m inside success_radius_m; off, it
    says Done where it stands."""
    pose, acts = _until_done(*_at_approach_point(ekg, 0))
    assert acts == [] and pose[:2] == (0.0, 0.0)
    pose, acts = _until_done(*_at_approach_point(ekg, 4))
    assert acts == ["MoveAhead", "MoveAhead"] and math.hypot(pose[0] - 1.2, pose[1]) <= 0.9
    # a table edge the map shows right ahead: round it (the map's cells, not the inflation)
    edge = np.stack([np.full(7, 0.45), np.linspace(-0.15, 0.15, 7)], 1)
    pose, acts = _until_done(*_at_approach_point(ekg, 4, wall=edge))
    assert 2 <= sum(a.startswith("Move") for a in acts) <= 4
    assert math.hypot(pose[0] - 1.2, pose[1]) <= 0.9 and abs(pose[1]) > 0.1
    # too far for the moves allowed: Done where it stands, as before
    pose, acts = _until_done(*_at_approach_point(ekg, 1, pillow_xy=(1.6, 0.0)))
    assert acts == [] and pose[:2] == (0.0, 0.0)


def test_a_hop_that_bumps_goes_back_and_says_done_where_it_set_off(ekg):
    """The second move of the hop bumps into what the map does not show (dev-109-2: the
    robot stood within 1 m of a teddy bear's footprint, 1.05 m from its node; a second hop
    from where the first had bumped left it 1.03 m from the bear). The robot goes back to
    where the hop set off; the next Done there tries again round the bump, GOAL_HOP_TRIES
    times, and the last Done comes where it would have come without the hops. No hop is
    made within the success radius."""
    from dgn_ros.core.decision import Decision

    wall_ahead = lambda a, b: b[0] > 0.3 and abs(b[1]) < 0.6
    pose, acts = _until_done(*_at_approach_point(ekg, 4), bumps=wall_ahead, steps=40)
    assert pose[:2] == pytest.approx((0.0, 0.0)) and acts[:2] == ["MoveAhead", "MoveAhead"]
    # each bump is marked and the next try goes round it, back each time, then the Done
    moves = [a for a in acts if a.startswith("Move")]
    assert len(moves) > 3 and any(m != "MoveAhead" for m in moves)
    # a way round that is free: the second try takes it and ends within the radius
    post = lambda a, b: 0.3 < b[0] < 0.6 and abs(b[1]) < 0.1
    pose, acts = _until_done(*_at_approach_point(ekg, 4), bumps=post, steps=40)
    assert math.hypot(pose[0] - 1.2, pose[1]) <= 0.9 and abs(pose[1]) > 0.1
    nav, seen = _at_approach_point(ekg, 4)
    done = Decision("done", nav.ikg.nodes_of("Pillow")[0], (1.2, 0.0), is_goal=True,
                    confirmed=True)
    for _ in range(navigator_module.GOAL_HOP_TRIES):
        hop = nav._goal_hop((0.0, 0.0, 0.0), done)
        assert hop is not None and hop.decision.is_goal and hop.decision.kind == "instance"
        assert hop.length == pytest.approx(0.5) and hop.hop_from == (0.0, 0.0, 0.0)
    assert nav._goal_hop((0.0, 0.0, 0.0), done) is None
    nav, seen = _at_approach_point(ekg, 4, pillow_xy=(0.95, 0.0))
    assert nav._goal_hop((0.0, 0.0, 0.0), dataclasses.replace(
        done, node_id=nav.ikg.nodes_of("Pillow")[0])) is None


def test_a_hop_round_a_bump_takes_the_next_lane_which_the_mark_only_grazes(ekg):
    """A post stands in the robot's lane 0.4 m ahead, unseen; the hop's second move bumps
    into it and the robot goes back. The bump's mark, as wide as the robot, also covers the
    0.1 m cell of the next lane 0.25 m to the side (the map's cells start 0.03 m off the
    moves' lattice), the one way within three moves to 0.9 m of the pillow, and the robot
    said Done 1.28 m off (dev-D's dev-64-2 and dev-123-1, 1.03 and 1.05 m from a bowl and a
    book). The last try goes through the mark's edge, never to where the bumped move would
    have ended, and ends within the radius."""
    post = lambda a, b: b[0] > 0.3 and abs(b[1]) < 0.1
    nav, seen = _at_approach_point(ekg, 3, pillow_xy=(1.2, 0.45), origin=(-2.0, -2.03))
    pose, acts = _until_done(nav, seen, bumps=post, steps=40)
    assert math.hypot(pose[0] - 1.2, pose[1] - 0.45) <= 0.9
    assert pose[:2] == pytest.approx((0.5, 0.25))
    assert [end for end, _ in nav._bumped_moves] == [pytest.approx((0.5, 0.0))]
    # the lane's last cell is the mark's: blocked at every inflation but for the last try
    blocked = nav._blocked((0.0, 0.0), 0.0)
    r, c = nav.grid.world_to_cell(0.5, 0.25)
    assert blocked[r, c] and not nav._without_bump_marks(blocked)[r, c]


def test_the_goal_behind_a_counter_edge_is_approached_at_the_thinner_inflation(ekg):
    """A cup 0.7 m behind a counter's edge: at the robot's inflation no cell within
    success_radius_m of it can be planned to (the nearest is 1.3 m off; dev-20-0 said Done
    1.27 m from a knife that way); at narrow_passage_radius_m one is. The plan keeps that
    inflation, and its path is not found blocked on the way. Not for a sub-target."""
    from dgn_ros.core.decision import Decision

    cup = (1.85, 0.0)

    def plan(is_goal, narrow=0.1):
        nav = Navigator(load_config(overrides={"planning.narrow_passage_radius_m": narrow}),
                        ekg)
        nav.set_goal(GoalDescription("Cup"))
        grid = OccupancyGrid(0.1, (-2.0, -2.0), (40, 60))
        xs, ys = np.meshgrid(np.arange(-1.95, 3.95, 0.05), np.arange(-1.95, 1.95, 0.05))
        grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
        edge = np.stack([np.full(40, 1.15), np.linspace(-1.95, 1.95, 40)], 1)
        for _ in range(5):
            grid.mark_obstacles(edge)
        nav.grid = grid
        return nav, nav.plan((0.0, 0.0, 0.0), Decision("instance", 0, cup, is_goal=is_goal))

    nav, p = plan(True)
    assert math.dist(p.goal_xy, cup) <= 1.0 and p.inflation_m == 0.1
    assert not nav._path_blocked(p, (0.0, 0.0))
    for nav, p in (plan(True, narrow=0.2), plan(False)):     # thinner inflation off; sub-target
        assert math.dist(p.goal_xy, cup) > 1.0 and p.inflation_m is None


def test_the_goal_at_a_table_edge_is_approached_from_the_near_side(ekg):
    """A remote 0.65 m inside a table's east edge, the robot east of the table: within
    success_radius_m the near side is open only at the thinner inflation; at the robot's
    the approach ring (0.8 m) is reached round the table's far end, 4.1 m. The near side is
    taken: a way within the success radius GOAL_APPROACH_SAVING_M shorter wins over the
    nearer ring (dev-107-0 drove 17.8 m round a coffee table for a remote 2 m away)."""
    from dgn_ros.core.decision import Decision

    nav = Navigator(load_config(), ekg)
    nav.set_goal(GoalDescription("RemoteControl"))
    grid = OccupancyGrid(0.1, (-3.0, -2.5), (50, 60))
    xs, ys = np.meshgrid(np.arange(-2.95, 2.95, 0.05), np.arange(-1.95, 1.95, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    tx, ty = np.meshgrid(np.arange(-1.0, 0.01, 0.05), np.arange(-2.0, 1.21, 0.05))
    walls = np.array([(x, y) for x in np.arange(-2.95, 2.95, 0.05) for y in (-2.0, 2.0)])
    for _ in range(5):
        grid.mark_obstacles(np.stack([tx.ravel(), ty.ravel()], 1))
        grid.mark_obstacles(walls)
    nav.grid = grid
    remote = (-0.65, 0.0)
    p = nav.plan((0.9, 0.0, 0.0), Decision("instance", 0, remote, is_goal=True))
    assert p is not None and p.length < 1.5
    assert math.dist(p.goal_xy, remote) <= 1.0
    assert p.goal_xy[0] > 0.0                                   # the table's near side
    assert not nav._path_blocked(p, (0.9, 0.0))


@pytest.mark.parametrize("retry", [3.0, 0.0])
def test_a_given_up_frontier_is_tried_again_once_the_robot_is_elsewhere(shipped_ekg, retry):
    """A frontier given up from beside a wall (a detour from there) used to stay out of the
    choice for the rest of the goal, when from elsewhere it was the way on (dev-35-0 walked a
    mapped room for 70 steps instead). Given up, it stays out only while the robot is within
    navigator.retry_given_up_beyond_m of where it gave up; 0 keeps the old behaviour."""
    from dgn_ros.core.decision import _frontiers

    grid = _walled_corridor(y_max=3.45, wall_y_max=2.9, wall_points=50)
    nav = Navigator(load_config(overrides={"navigator.retry_given_up_beyond_m": retry}),
                    shipped_ekg)
    nav.set_goal(GoalDescription("Pillow"))
    nav.grid = grid

    def east_cell_is_a_frontier(pose):
        cells = [grid.cells_to_world(f.cells) for f in _frontiers(nav._context(pose))]
        xy = np.concatenate(cells) if cells else np.zeros((0, 2))
        return bool((np.hypot(xy[:, 0] - 1.95, xy[:, 1]) < 0.5).any())

    assert east_cell_is_a_frontier((0.5, 0.0, 0.0))
    nav._step_xy = (0.5, 0.0)
    nav._give_up((1.95, 0.0))
    assert not east_cell_is_a_frontier((0.5, 0.0, 0.0))
    assert not east_cell_is_a_frontier((-1.5, 1.5, 0.0))        # 2.5 m from where given up
    assert east_cell_is_a_frontier((-1.0, 3.0, 0.0)) == (retry > 0)    # 3.4 m
    assert not nav.explored_xy                   # a target given up is not one reached


def test_frontiers_by_correlated_objects_are_preferred_when_weighted(shipped_ekg):
    """Eq. 5 prompts only instances above tau; decision.frontier_prior_weight_m lets the
    weaker correlations of the objects beside a frontier (cabinets for a fridge) pull the
    exploration there: the west frontier, 3.5 m away beside two cabinets, beats the east one
    2.5 m away beside a toilet once their summed P is worth more than the metre between."""
    from dgn_ros.core.decision import explore_nearest_frontier, frontier_prior

    grid = corridor_grid()
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    ikg.add_observations([ob("Cabinet", (-2.5, 0.7, 0.4)), ob("Cabinet", (-2.5, -0.7, 0.4)),
                          ob("Toilet", (2.5, 0.7, 0.4))])
    prior = {"Cabinet": 0.3, "Toilet": 0.01}.get

    def choice(weight):
        ctx = DecisionContext(ikg, GoalDescription("Fridge"), lambda c: prior(c, 0.0),
                              (0.5, 0.0), grid, DecisionConfig(frontier_prior_weight_m=weight),
                              MutualNearestNeighbourMatcher())
        return ctx, explore_nearest_frontier(ctx)

    ctx, east = choice(0.0)
    assert east.target_xy[0] > 2.5 and "prompt" not in east.reason
    assert frontier_prior(ctx, (-3.0, 0.0)) == 0.0          # weight 0: not computed
    ctx, west = choice(3.0)                                  # 3.5 - 3 * 0.6 < 2.5 - 3 * 0.01
    assert west.target_xy[0] < -2.5 and "prompt 0.60" in west.reason
    assert frontier_prior(ctx, (-3.0, 0.0)) == pytest.approx(0.6)
    assert choice(1.0)[1].target_xy[0] > 2.5                 # 3.5 - 0.6 > 2.5 - 0.01


def test_a_nook_smaller_than_min_frontier_cells_is_left_for_later(shipped_ekg):
    """Frontier clusters under decision.min_frontier_cells (10: 1 m of boundary) are nooks
    behind furniture more often than ways on (dev-14-1 went from one to the next for 36
    steps); the coverage search looks at them once the rooms are done. Here a 0.5 m gap in
    the west wall, 1.5 m away, loses to the open east end 4.5 m away; at 3 cells it won."""
    from dgn_ros.core.decision import explore_nearest_frontier

    grid = OccupancyGrid(0.1, (-4.0, -2.0), (40, 80))
    xs, ys = np.meshgrid(np.arange(-2.95, 2.95, 0.05), np.arange(-0.95, 0.95, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    walls = [(x, y) for x in np.arange(-2.95, 2.95, 0.05) for y in (-1.0, 1.0)] + \
            [(-2.95, y) for y in np.arange(-0.95, 0.95, 0.05) if abs(y) > 0.25]
    for _ in range(5):
        grid.mark_obstacles(np.array(walls))
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    assert DecisionConfig().min_frontier_cells == 10

    def target_x(**kw):
        ctx = DecisionContext(ikg, GoalDescription("Pillow"), lambda c: 0.0, (-1.5, 0.0), grid,
                              DecisionConfig(**kw), MutualNearestNeighbourMatcher())
        return explore_nearest_frontier(ctx).target_xy[0]

    assert target_x() > 2.5
    assert target_x(min_frontier_cells=3) < -2.5


def test_unknown_in_view_counts_what_the_camera_would_see():
    """A corridor along x, walled on the north side only: looking south sees the unknown
    beyond the corridor, looking north sees the wall, looking along it sees the corridor and
    the unknown in the south half of the cone."""
    grid = OccupancyGrid(0.1, (-5.0, -5.0), (100, 100))
    xs, ys = np.meshgrid(np.arange(-4.95, 4.95, 0.05), np.arange(-0.45, 0.46, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    for _ in range(5):
        grid.mark_obstacles(np.array([(x, 0.5) for x in np.arange(-4.95, 4.95, 0.05)]))
    quarter = math.pi / 2

    def seen(heading):
        return grid.unknown_in_view((0.0, 0.0), heading, quarter, 5.0)

    north, east, south = seen(quarter), seen(0.0), seen(-quarter)
    assert north == 0                     # every ray stops at the wall
    assert 0 < east < south               # the corridor is known, the south half is not
    # the cone of 90 degrees and 5 m holds 19.6 m^2, 1963 cells: most of it unknown
    assert 1200 < south < 1963
    assert grid.unknown_in_view((0.0, 0.0), -quarter, quarter, 2.0) < south / 4


def _corridor_with_two_unknown_ends():
    """Free from x = -3.45 to 2.45 between walls at y = +-0.5; the south wall ends at x = 1.5
    and the east end is open: unknown south of x > 1.5 and east of x = 2.5."""
    grid = OccupancyGrid(0.1, (-5.0, -5.0), (100, 100))
    xs, ys = np.meshgrid(np.arange(-3.45, 2.5, 0.05), np.arange(-0.45, 0.46, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    walls = [(x, 0.5) for x in np.arange(-3.5, 2.5, 0.05)] + \
            [(x, -0.5) for x in np.arange(-3.5, 1.5, 0.05)] + \
            [(-3.5, y) for y in np.arange(-0.5, 0.5, 0.05)]
    for _ in range(5):
        grid.mark_obstacles(np.array(walls))
    return grid


@pytest.mark.parametrize("cells", [0, 100])
def test_a_reached_frontier_is_followed_by_a_look_at_the_unknown_beside_it(ekg, cells):
    """The robot drives to the nearest frontier (the gap in the south wall) and arrives
    facing south; the camera has not seen the open east end beside it. With
    navigator.look_at_unknown_cells it turns east to look there before deciding; without, the
    next decision sends it west along the mapped corridor (the map here never changes: the
    camera sees nothing, so the decision after the look is the same)."""
    nav = Navigator(load_config(overrides={"navigator.scan_at_start": False,
                                           "navigator.look_at_unknown_cells": cells}), ekg)
    nav.set_goal(GoalDescription("Pillow"))
    nav.grid = _corridor_with_two_unknown_ends()
    K = np.array([[160.0, 0.0, 160.0], [0.0, 160.0, 120.0], [0.0, 0.0, 1.0]])
    nothing = np.zeros((240, 320), np.float32)    # no return within range: the map stays
    pose, poses, actions = (0.0, 0.0, 0.0), [], []
    for t in range(12):
        a = nav.step([], nothing, K, np.eye(4), pose, stamp=float(t))
        actions.append(a)
        poses.append(pose)
        pose = apply_action(pose, a)
    facing_south = [abs(p[2] + math.pi / 2) < 1e-6 for p in poses]
    southward = [i for i in range(1, len(actions))
                 if actions[i - 1] == "MoveAhead" and facing_south[i - 1]]
    assert nav.explored_xy and southward       # the gap was reached, driving south
    arrived = southward[0]
    assert facing_south[arrived]
    if cells:
        assert actions[arrived] == "RotateLeft"        # a quarter turn: faces east
    else:
        assert actions[arrived] == "RotateRight"       # turns west at once


def _room_with_a_closed_nook_west_and_an_open_east_end():
    """Free from x = -2.95 to 2.95 between walls at y = +-1. The west wall has a 1.2 m gap
    onto a 0.3 m pocket closed by another wall (a nook: few unknown cells behind it); the
    east end is open onto unknown space."""
    grid = OccupancyGrid(0.1, (-5.0, -3.0), (60, 100))
    xs, ys = np.meshgrid(np.arange(-2.95, 2.95, 0.05), np.arange(-0.95, 0.95, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))
    walls = [(x, y) for x in np.arange(-3.45, 2.95, 0.05) for y in (-1.0, 1.0)] + \
            [(-3.0, y) for y in np.arange(-0.95, 0.95, 0.05) if abs(y) > 0.6] + \
            [(-3.4, y) for y in np.arange(-0.95, 0.95, 0.05)]
    for _ in range(5):
        grid.mark_obstacles(np.array(walls))
    return grid


def test_a_frontier_onto_much_unknown_beats_a_nearer_nook_when_weighted(shipped_ekg):
    """decision.frontier_gain_weight_m: a frontier counts as nearer by what a view from it
    would show. The west gap, 2 m away, shows a closed pocket; the open east end, 3.9 m
    away, shows the unknown beyond it: the plain nearest frontier is the nook, the weighted
    choice the open end."""
    from dgn_ros.core.decision import explore_nearest_frontier

    grid = _room_with_a_closed_nook_west_and_an_open_east_end()
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    quarter = math.pi / 2

    def most(xy):
        return max(grid.unknown_in_view(xy, k * quarter, quarter, 5.0) for k in range(4))

    def choice(weight, view=most):
        ctx = DecisionContext(ikg, GoalDescription("Pillow"), lambda c: 0.0, (-1.0, 0.0), grid,
                              DecisionConfig(frontier_gain_weight_m=weight),
                              MutualNearestNeighbourMatcher(), unknown_in_view=view)
        return explore_nearest_frontier(ctx)

    west, east = most((-2.95, 0.0)), most((2.9, 0.0))
    assert west < 100 < 1000 < east
    plain = choice(0.0)
    assert plain.target_xy[0] < -2.5 and "unknown cells" not in plain.reason
    weighted = choice(0.5)
    assert weighted.target_xy[0] > 2.5 and "unknown cells in view" in weighted.reason
    assert choice(0.5, view=None).target_xy[0] < -2.5      # no field of view yet: plain
    assert choice(0.05).target_xy[0] < -2.5                # 2 - 0.05 * w/100 < 3.9 - 0.05 * e/100


def test_the_navigator_gives_the_frontier_gain_its_camera_and_headings(ekg):
    """The context's unknown_in_view is the navigator's: the best of the four headings from
    a cell, with the field of view of the depth images seen so far (none before them)."""
    assert load_config().decision.frontier_gain_weight_m == 0.25     # on by default
    nav = _room_navigator(ekg, **{"decision.frontier_gain_weight_m": 0.5})
    nav.grid = _room_with_a_closed_nook_west_and_an_open_east_end()
    assert nav._context((-1.0, 0.0, 0.0)).unknown_in_view is None     # no depth seen yet
    nav._hfov = math.pi / 2
    view = nav._context((-1.0, 0.0, 0.0)).unknown_in_view
    assert view((2.9, 0.0)) == max(nav.grid.unknown_in_view((2.9, 0.0), k * math.pi / 2,
                                                            math.pi / 2, 5.0) for k in range(4))
    off = _room_navigator(ekg, **{"decision.frontier_gain_weight_m": 0.0})
    off.grid, off._hfov = nav.grid, nav._hfov
    assert off._context((-1.0, 0.0, 0.0)).unknown_in_view is None     # weight 0: not computed


@pytest.mark.parametrize("max_steps, goal_extent_m, again", [
    (2, None, True), (0, None, False), (0, 1.6, False), (0, 0.3, True)])
def test_a_robot_that_stops_short_of_the_goal_approaches_it_once_more(
        ekg, monkeypatch, max_steps, goal_extent_m, again):
    """The robot's moves come up 15 % short (a real base does not drive its commanded
    0.25 m): at the end of the pillow's approach path it stands beyond the success radius,
    though the planned cell was within it. It must approach once more, not say Done there
    (in the simulator the moves of 0.25 m end off the planned 0.1 m cell: dev-C's dev-119-0
    said Done 1.06 m from the chair's node). Only a short way is taken: with
    ``REAPPROACH_MAX_STEPS`` 0 the robot says Done where it stands (a way round a large goal
    it may already be within 1 m of), unless the goal image's depth shows the goal small
    (``goal_extent_m``: its visible spread), when a way up to ``REAPPROACH_SMALL_GOAL_MAX_M``
    is taken (dev-C's dev-32-0, a teddy bear: a Done 1.13 m from its node failed). The goal
    hop, which would take the last moves too, is off here."""
    monkeypatch.setattr(navigator_module, "REAPPROACH_MAX_STEPS", max_steps)
    pillow, same = (3.0, 0.0, 0.4), np.array([1.0, 0.0, 0.0, 0.0], np.float32)
    nav = Navigator(load_config(overrides={"navigator.scan_at_start": False,
                                           "planning.goal_hop_max_moves": 0}), ekg)
    nav.set_goal(GoalDescription("Pillow", appearance=same))
    if goal_extent_m is not None:
        # what the navigator lays flat from a goal image with depth on its first camera pose
        # (this test has no camera): a wall behind the goal, the goal this wide
        wall = np.stack([np.full(40, 2.0), np.linspace(-2.0, 2.0, 40)], axis=1)
        nav._goal_scan = GoalScan(wall, np.zeros((0, 2)), np.array([1.0, 0.0]), goal_extent_m)
    nav.observe([], robot_pose_xyyaw=(0.0, 0.0, 0.0))
    pose, stood_beyond, done_at = (0.0, 0.0, 0.0), False, None
    for t in range(40):
        _sense(nav.grid, pose, 8.0)
        a = nav.step([InstanceObservation("Pillow", 0.9, (0, 0, 1, 1), np.array(pillow),
                                          appearance=50 * same)],
                     None, None, None, pose, stamp=float(t))
        if a == "Done":
            done_at = math.hypot(pose[0] - pillow[0], pose[1] - pillow[1])
            break
        pose = apply_action(pose, a, move_step=0.85 * 0.25)
        plan = nav._state.plan
        if plan is not None and plan.decision.is_goal and not nav._state.queue and \
                math.hypot(plan.goal_xy[0] - pillow[0], plan.goal_xy[1] - pillow[1]) <= 1.0:
            # the last move of a path to a cell within the radius
            stood_beyond |= math.hypot(pose[0] - pillow[0], pose[1] - pillow[1]) > 1.0
    assert stood_beyond and done_at is not None
    assert (done_at <= 1.0) == again


def test_the_navigator_takes_the_copy_with_the_goal_images_company(ekg):
    """Two chairs of one asset; the goal image shows a sofa, a television and a floor lamp
    round the goal chair. They stand round the farther chair, so once the map has seen round
    both, with the context test (``decision.goal_min_context``) the nearer chair is not the
    goal; without, it is (the nearer of two confirmed look-alikes). The shares are kept until
    a node moves or joins, or the map changes."""
    chairs = [(1.0, 0.0, 0.5), (3.0, 0.0, 0.5)]
    company = [("Sofa", (3.0, 1.2, 0.4)), ("Television", (4.0, 0.0, 1.0)),
               ("FloorLamp", (3.0, -1.0, 0.8))]
    # the goal image laid flat: the goal 1 m ahead, its company round it
    scan = GoalScan(np.stack([np.full(40, 2.5), np.linspace(-2.0, 2.0, 40)], axis=1),
                    np.zeros((0, 2)), np.array([1.0, 0.0]), 0.4,
                    ("Sofa", "Television", "FloorLamp"),
                    np.array([[1.0, 1.2], [2.0, 0.0], [1.0, -1.0]]))
    chosen = {}
    for bar in (0.35, 0.0):
        nav = _room_navigator(ekg, goal="Chair", **{"decision.goal_min_context": bar})
        nav._goal_scan = scan
        nav.observe([InstanceObservation("Chair", 0.9, (0, 0, 1, 1), np.array(p))
                     for p in chairs] +
                    [InstanceObservation(c, 0.9, (0, 0, 1, 1), np.array(p)) for c, p in company],
                    robot_pose_xyyaw=(0.0, 0.0, 0.0))
        if bar > 0:
            # the map has not seen round the nearer chair: its missing company says nothing
            d = nav.decide((0.0, 0.0, 0.0))
            assert d.is_goal and d.confirmed and d.node_id == nav.ikg.nodes_of("Chair")[0]
        nav.grid.mark_free(np.array([(x, y) for x in np.arange(-1.0, 5.0, 0.1)
                                     for y in np.arange(-2.5, 2.5, 0.1)]))
        d = nav.decide((0.0, 0.0, 0.0))
        assert d.is_goal and d.confirmed
        chosen[bar] = tuple(nav.ikg.node(d.node_id)["position"][:2])
        if bar > 0:
            share = nav._context((0.0, 0.0, 0.0)).goal_context
            by_xy = {tuple(nav.ikg.node(n)["position"][:2]): n for n in nav.ikg.nodes_of("Chair")}
            assert share(by_xy[(3.0, 0.0)]) == pytest.approx(1.0, abs=0.01)
            assert share(by_xy[(1.0, 0.0)]) < 0.35
            kept = dict(nav._goal_context_shares)
            share(by_xy[(1.0, 0.0)])
            assert nav._goal_context_shares == kept
            # a goal spanning more than goal_geometry_max_goal_m (a bed): no context test
            nav._goal_scan = dataclasses.replace(scan, target_extent_m=1.6)
            assert nav._context((0.0, 0.0, 0.0)).goal_context is None
        else:
            assert nav._context((0.0, 0.0, 0.0)).goal_context is None     # off: not computed
    assert chosen == {0.35: (3.0, 0.0), 0.0: (1.0, 0.0)}
