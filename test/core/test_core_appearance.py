"""The colour-histogram appearance descriptor and how the IKG and the decision use it."""

import numpy as np
import pytest

from dgn_ros.core.appearance import HISTOGRAM_SIZE, appearance_similarity, colour_histogram
from dgn_ros.core.config import DecisionConfig, load_config
from dgn_ros.core.decision import (DecisionContext, GoalDescription, PriorityRule,
                                   goal_match_degrees)
from dgn_ros.core.ikg import InternalKnowledgeGraph
from dgn_ros.core.matching import MutualNearestNeighbourMatcher
from dgn_ros.core.observation import InstanceObservation


def _image(colour_left, colour_right, h=40, w=60):
    img = np.zeros((h, w, 3), np.uint8)
    img[:, : w // 2] = colour_left
    img[:, w // 2:] = colour_right
    return img


def test_histogram_counts_pixels_of_the_mask_or_the_box():
    img = _image((200, 30, 30), (30, 30, 200))
    mask = np.zeros(img.shape[:2], bool)
    mask[5:15, 2:12] = True                      # 100 red pixels
    h = colour_histogram(img, mask)
    assert h.shape == (HISTOGRAM_SIZE,) and h.dtype == np.float32 and h.sum() == 100
    assert np.count_nonzero(h) == 1              # one colour: one bin
    box = colour_histogram(img, None, (0.0, 0.0, 59.0, 39.0))
    assert box.sum() == 40 * 60 and np.count_nonzero(box) == 2
    assert colour_histogram(img, np.zeros(img.shape[:2], bool)).size == 0
    assert colour_histogram(img).size == 0
    with pytest.raises(ValueError, match="uint8"):
        colour_histogram(img.astype(np.float32), mask)
    with pytest.raises(ValueError, match="mask"):
        colour_histogram(img, mask[:10])


def test_similarity_is_the_bhattacharyya_coefficient():
    red = colour_histogram(_image((200, 30, 30), (200, 30, 30)), None, (0, 0, 59, 39))
    blue = colour_histogram(_image((30, 30, 200), (30, 30, 200)), None, (0, 0, 59, 39))
    half = colour_histogram(_image((200, 30, 30), (30, 30, 200)), None, (0, 0, 59, 39))
    assert appearance_similarity(red, red * 7) == pytest.approx(1.0)   # scale-free
    assert appearance_similarity(red, blue) == pytest.approx(0.0)
    assert appearance_similarity(red, half) == pytest.approx(np.sqrt(0.5))
    assert appearance_similarity(red, np.zeros(0)) is None
    assert appearance_similarity(red, np.ones(5)) is None


def _ob(cat, xyz, app):
    return InstanceObservation(cat, 1.0, (0, 0, 1, 1), np.asarray(xyz, float),
                               appearance=np.asarray(app, np.float32))


def test_ikg_adds_up_views_and_keeps_them_in_its_file(tmp_path):
    a = np.zeros(HISTOGRAM_SIZE, np.float32)
    a[3] = 100
    b = np.zeros(HISTOGRAM_SIZE, np.float32)
    b[5] = 20
    ikg = InternalKnowledgeGraph(["Chair"])
    nid, = ikg.add_observations([_ob("Chair", (1, 0, 0.4), a)])
    assert ikg.add_observations([_ob("Chair", (1.05, 0, 0.4), b)]) == [nid]
    assert np.array_equal(ikg.node(nid)["appearance"], a + b)   # the close view weighs most
    ikg.save(tmp_path / "ikg.json")
    back = InternalKnowledgeGraph.load(tmp_path / "ikg.json")
    assert np.array_equal(back.node(nid)["appearance"], a + b)
    # a file written before appearance existed still loads, with none
    data = ikg.to_dict()
    del data["nodes"][0]["appearance"]
    old = InternalKnowledgeGraph.from_dict(data)
    assert old.node(nid)["appearance"].size == 0


def _two_sofas(goal_app, app_near, app_far):
    ikg = InternalKnowledgeGraph(["Sofa", "Bed"])
    ikg.add_observations([_ob("Sofa", (1.0, 0, 0.4), app_near),
                          _ob("Sofa", (4.0, 0, 0.4), app_far)])
    return ikg, GoalDescription("Sofa", appearance=goal_app)


def test_goal_is_the_instance_that_looks_like_the_goal_image():
    red, blue = np.zeros(HISTOGRAM_SIZE, np.float32), np.zeros(HISTOGRAM_SIZE, np.float32)
    red[0], blue[100] = 50, 50
    ikg, goal = _two_sofas(red, blue, red)      # the near sofa is blue, the goal red
    ctx = DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), None, DecisionConfig(),
                          MutualNearestNeighbourMatcher())
    m = goal_match_degrees(ctx)
    assert m[0] == (pytest.approx(0.0), False) and m[1] == (pytest.approx(1.0), True)
    d = PriorityRule().decide(ctx)
    assert d.is_goal and d.node_id == 1 and "goal matched" in d.reason
    # appearance switched off: the category decides, the nearer sofa is the goal
    off = DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), None,
                          DecisionConfig(goal_min_appearance=0.0),
                          MutualNearestNeighbourMatcher())
    assert PriorityRule().decide(off).node_id == 0
    # no sofa looks like the goal: both stay candidates to look at (not the goal) ...
    ikg, goal = _two_sofas(red, blue, blue)
    ctx = DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), None, DecisionConfig(),
                          MutualNearestNeighbourMatcher())
    d = PriorityRule().decide(ctx)
    assert d.kind == "instance" and not d.is_goal
    # ... until nothing is left to look at: then the best guess is taken as the goal
    for nid in ikg.node_ids:
        ikg.mark_visited(nid)
    d = PriorityRule().decide(ctx)
    assert d.is_goal and "best unconfirmed goal candidate" in d.reason


def test_goal_min_appearance_is_validated():
    assert load_config().decision.goal_min_appearance == 0.3
    with pytest.raises(Exception, match="goal_min_appearance"):
        load_config(overrides={"decision.goal_min_appearance": 1.5})


def test_surround_is_the_ring_around_the_box_without_the_instance():
    from dgn_ros.core.appearance import surround_histogram

    img = np.zeros((60, 60, 3), np.uint8)
    img[:] = (30, 30, 200)                       # blue "wall"
    img[25:35, 25:35] = (200, 30, 30)            # a red 10 x 10 object
    mask = np.zeros(img.shape[:2], bool)
    mask[25:35, 25:35] = True
    s = surround_histogram(img, mask, None)      # ring: one box size beyond each side
    assert s.shape == (HISTOGRAM_SIZE,) and s.dtype == np.float32
    assert s.sum() == (30 * 30 - 100) // 4 and np.count_nonzero(s) == 1   # blue, sampled 1 in 4
    wall = colour_histogram(img, None, (0, 0, 9, 9))
    assert appearance_similarity(s, wall) == pytest.approx(1.0)
    # a box without a mask leaves the whole box out; a narrower ring, fewer pixels
    assert surround_histogram(img, None, (25, 25, 34, 34)).sum() == (30 * 30 - 100) // 4
    assert surround_histogram(img, mask, None, ring=0.5).sum() == (20 * 20 - 100) // 4
    # clipped at the image border
    corner = np.zeros(img.shape[:2], bool)
    corner[0:10, 0:10] = True
    assert surround_histogram(img, corner, None).sum() == (20 * 20 - 100) // 4
    assert surround_histogram(img, np.zeros(img.shape[:2], bool), None).size == 0
    assert surround_histogram(img, None, None).size == 0
    with pytest.raises(ValueError, match="uint8"):
        surround_histogram(img.astype(np.float32), mask, None)
    with pytest.raises(ValueError, match="mask"):
        surround_histogram(img, mask[:10], None)


def test_surround_tells_copies_of_one_asset_apart_and_is_kept_by_the_ikg(tmp_path):
    red, blue, green = (np.zeros(HISTOGRAM_SIZE, np.float32) for _ in range(3))
    red[0], blue[100], green[50] = 50, 50, 50
    ikg = InternalKnowledgeGraph(["Sofa"])
    # two copies of one sofa (same appearance): blue walls around the near one, green far
    ikg.add_observations([
        InstanceObservation("Sofa", 1.0, (0, 0, 1, 1), np.array([1.0, 0, 0.4]),
                            appearance=red, surround=blue),
        InstanceObservation("Sofa", 1.0, (0, 0, 1, 1), np.array([4.0, 0, 0.4]),
                            appearance=red, surround=green)])
    goal = GoalDescription("Sofa", appearance=red, surround=green)
    cfg = DecisionConfig(goal_min_surround=0.6)
    ctx = DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), None, cfg,
                          MutualNearestNeighbourMatcher())
    m = goal_match_degrees(ctx)
    assert m[0] == (pytest.approx(0.5), False) and m[1] == (pytest.approx(1.0), True)
    assert PriorityRule().decide(ctx).node_id == 1
    # the test off (0), or a goal without a surround: the nearer copy is the goal again
    for c, g in ((DecisionConfig(goal_min_surround=0.0), goal),
                 (cfg, GoalDescription("Sofa", appearance=red))):
        off = DecisionContext(ikg, g, lambda c: 0.5, (0.0, 0.0), None, c,
                              MutualNearestNeighbourMatcher())
        assert PriorityRule().decide(off).node_id == 0
    # views add up and survive the file; an older file without it loads with none
    ikg.add_observations([InstanceObservation("Sofa", 1.0, (0, 0, 1, 1),
                                              np.array([4.02, 0, 0.4]), surround=blue)])
    assert np.array_equal(ikg.node(1)["surround"], green + blue)
    ikg.save(tmp_path / "ikg.json")
    assert np.array_equal(InternalKnowledgeGraph.load(tmp_path / "ikg.json").node(1)["surround"],
                          green + blue)
    data = ikg.to_dict()
    del data["nodes"][1]["surround"]
    assert InternalKnowledgeGraph.from_dict(data).node(1)["surround"].size == 0
    with pytest.raises(Exception, match="goal_min_surround"):
        load_config(overrides={"decision.goal_min_surround": -0.1})


def test_surround_coverage_is_the_share_of_the_ring_inside_the_image():
    from dgn_ros.core.appearance import surround_coverage

    # a 10 x 10 box in the middle of a 60 x 60 image: its 30 x 30 ring region is all inside
    assert surround_coverage((25, 25, 34, 34), 60, 60) == pytest.approx(1.0)
    # in the corner: 20 x 20 of the 30 x 30 region inside, the box (100) left out of both
    assert surround_coverage((0, 0, 9, 9), 60, 60) == pytest.approx((400 - 100) / 800)
    # a narrower ring reaches less far: the corner box keeps 15 x 15 of its 20 x 20
    assert surround_coverage((0, 0, 9, 9), 60, 60, ring=0.5) == pytest.approx(
        (225 - 100) / 300)
    # a goal filling the image leaves no ring; no box, or no image, judges nothing
    assert surround_coverage((0, 0, 59, 59), 60, 60) == pytest.approx(0.0)
    assert surround_coverage(None, 60, 60) == 1.0
    assert surround_coverage((0, 0, 9, 9), 0, 0) == 1.0
    # a box wider than it is tall across the whole width: only the strips above and below
    cov = surround_coverage((0, 20, 59, 29), 60, 60)
    assert cov == pytest.approx((60 * 30 - 600) / (180 * 30 - 600))


def test_a_goal_filling_its_image_gets_the_lower_surround_bar():
    """The surround bar is goal_min_surround_clipped when the goal image holds less than
    goal_surround_min_coverage of the ring: a fridge filling the goal image was refused
    from 0.8 m by a strip of it (dev-110-1)."""
    red, green, blue = (np.zeros(HISTOGRAM_SIZE, np.float32) for _ in range(3))
    red[0], green[50], blue[100] = 50, 50, 50
    ikg = InternalKnowledgeGraph(["Fridge"])
    ikg.add_observations([InstanceObservation("Fridge", 1.0, (0, 0, 1, 1),
                                              np.array([2.0, 0, 0.9]), appearance=red,
                                              surround=blue)])

    def confirmed(coverage, min_coverage=0.25, clipped=0.2, node=0):
        goal = GoalDescription("Fridge", appearance=red, surround=green,
                               surround_coverage=coverage)
        cfg = DecisionConfig(goal_min_surround=0.6, goal_surround_min_coverage=min_coverage,
                             goal_min_surround_clipped=clipped)
        ctx = DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), None, cfg,
                              MutualNearestNeighbourMatcher())
        return goal_match_degrees(ctx)[node]

    # the ring in the goal image: the surround differs, the fridge is not the goal
    assert confirmed(0.9) == (pytest.approx(0.5), False)
    # the fridge fills the goal image: a surround 0.5 like the goal's passes the lower bar
    half = green * 0.25 + blue * 0.75                    # Bhattacharyya 0.5 with green
    ikg.add_observations([InstanceObservation("Fridge", 1.0, (0, 0, 1, 1),
                                              np.array([6.0, 0, 0.9]), appearance=red,
                                              surround=half)])
    assert confirmed(0.9, node=1)[1] is False and confirmed(0.01, node=1)[1] is True
    assert confirmed(0.01, node=1)[0] == pytest.approx(0.75)   # m: colours 1, surround 0.5
    # ... and one with nothing of the goal's round it does not
    assert confirmed(0.01) == (pytest.approx(0.5), False)
    assert confirmed(0.25, node=1)[1] is False          # at the coverage bar: 0.6 again
    assert confirmed(0.01, min_coverage=0.0, node=1)[1] is False   # 0: always 0.6
    # a clipped bar of 0: no surround test for such a goal, its colours alone decide
    assert confirmed(0.01, clipped=0.0) == (pytest.approx(1.0), True)
    # the navigator keeps the coverage of the goal it is given
    from dgn_ros.core.ekg import ExternalKnowledgeGraph
    from dgn_ros.core.navigator import Navigator

    nav = Navigator(load_config(), ExternalKnowledgeGraph.load())
    nav.set_goal(GoalDescription("Fridge", appearance=red, surround=green,
                                 surround_coverage=0.01))
    assert nav.goal.surround_coverage == pytest.approx(0.01)
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="surround_coverage"):
            GoalDescription("Fridge", surround_coverage=bad)
    with pytest.raises(Exception, match="goal_surround_min_coverage"):
        load_config(overrides={"decision.goal_surround_min_coverage": 1.5})
    with pytest.raises(Exception, match="goal_min_surround_clipped"):
        load_config(overrides={"decision.goal_min_surround_clipped": -0.2})


def test_the_one_goal_category_node_passes_a_lower_surround_bar_until_a_second_is_seen():
    red, other, green, blue = (np.zeros(HISTOGRAM_SIZE, np.float32) for _ in range(4))
    red[0], other[150], green[50], blue[100] = 50, 50, 50, 50
    half = green * 0.25 + blue * 0.75           # Bhattacharyya 0.5 with green
    ikg = InternalKnowledgeGraph(["Sofa"])
    ikg.add_observations([InstanceObservation("Sofa", 1.0, (0, 0, 1, 1), np.array([2.0, 0, 0.4]),
                                              appearance=red, surround=half)])
    goal = GoalDescription("Sofa", appearance=red, surround=green)

    def matches(sole, excluded=()):
        cfg = DecisionConfig(goal_min_surround=0.6, goal_min_surround_sole=sole)
        return goal_match_degrees(DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), None,
                                                  cfg, MutualNearestNeighbourMatcher(),
                                                  excluded=frozenset(excluded)))

    assert appearance_similarity(green, half) == pytest.approx(0.5)
    assert matches(0.45)[0][1] and not matches(0.55)[0][1] and not matches(0.0)[0][1]
    # a second sofa, even one that looks otherwise (no copy): the lower bar no longer applies
    ikg.add_observations([InstanceObservation("Sofa", 1.0, (0, 0, 1, 1), np.array([6.0, 0, 0.4]),
                                              appearance=other, surround=blue)])
    assert not any(ok for _, ok in matches(0.45).values())
    # ... unless it is left out as unreachable
    m = matches(0.45, excluded=[1])
    assert m[0][1] and 1 not in m
    with pytest.raises(Exception, match="goal_min_surround_sole"):
        load_config(overrides={"decision.goal_min_surround_sole": 1.5})


def test_a_ring_far_above_its_bar_vouches_for_colours_below_the_appearance_bar():
    """goal_min_appearance_ringed: colours between it and goal_min_appearance pass when the
    ring round the node matches goal_ring_vouch_margin above the surround bar."""
    red, blue, green, grey = (np.zeros(HISTOGRAM_SIZE, np.float32) for _ in range(4))
    red[0], blue[100], green[50], grey[150] = 50, 50, 50, 50
    dull = red * 0.04 + blue * 0.96              # Bhattacharyya 0.2 with red: below 0.3
    ikg = InternalKnowledgeGraph(["Sink"])
    ikg.add_observations([
        InstanceObservation("Sink", 1.0, (0, 0, 1, 1), np.array([2.0, 0, 0.4]),
                            appearance=dull, surround=green),          # its ring: 1.0
        InstanceObservation("Sink", 1.0, (0, 0, 1, 1), np.array([5.0, 0, 0.4]),
                            appearance=dull, surround=green * 0.64 + grey * 0.36)])  # 0.8
    goal = GoalDescription("Sink", appearance=red, surround=green)
    assert appearance_similarity(red, dull) == pytest.approx(0.2)

    def confirmed(**kw):
        cfg = DecisionConfig(**{"goal_min_surround": 0.6, **kw})
        m = goal_match_degrees(DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), None,
                                               cfg, MutualNearestNeighbourMatcher()))
        return [nid for nid, (_, ok) in sorted(m.items()) if ok]

    # the defaults: 0.2 >= 0.15 and a ring of 1.0 >= 0.6 + 0.3; the other's 0.8 is not enough
    assert confirmed() == [0]
    assert confirmed(goal_ring_vouch_margin=0.2) == [0, 1]
    assert confirmed(goal_min_appearance_ringed=0.25) == []       # colours below the floor
    assert confirmed(goal_min_appearance_ringed=0.0) == []        # off
    # the ring cannot vouch where the surround test does not run
    assert confirmed(goal_min_surround=0.0) == []
    cfg = load_config().decision
    assert (cfg.goal_min_appearance_ringed, cfg.goal_ring_vouch_margin) == (0.15, 0.3)
    for key in ("goal_min_appearance_ringed", "goal_ring_vouch_margin"):
        with pytest.raises(Exception, match=key):
            load_config(overrides={f"decision.{key}": 1.5})


def test_a_nearly_spent_budget_takes_the_best_guess_before_exploring():
    from dgn_ros.core.occupancy import OccupancyGrid

    red, blue = np.zeros(HISTOGRAM_SIZE, np.float32), np.zeros(HISTOGRAM_SIZE, np.float32)
    red[0], blue[100] = 50, 50
    ikg, goal = _two_sofas(red, blue, blue)      # no sofa confirmed as the goal
    for nid in ikg.node_ids:
        ikg.mark_visited(nid)                    # both looked at already
    grid = OccupancyGrid(0.1, (-5.0, -5.0), (100, 100))
    xs, ys = np.meshgrid(np.arange(-1.95, 1.95, 0.05), np.arange(-1.95, 1.95, 0.05))
    grid.mark_free(np.stack([xs.ravel(), ys.ravel()], 1))   # unknown beyond: frontiers

    def decide(steps_left, reserve=80):
        ctx = DecisionContext(ikg, goal, lambda c: 0.5, (0.0, 0.0), grid,
                              DecisionConfig(guess_reserve_steps=reserve),
                              MutualNearestNeighbourMatcher(), steps_left=steps_left)
        return PriorityRule().decide(ctx)

    assert decide(None).kind == "explore"        # no budget known
    assert decide(81).kind == "explore"
    d = decide(80)
    assert d.is_goal and "best unconfirmed goal candidate" in d.reason
    assert decide(5, reserve=0).kind == "explore"   # off
    assert load_config().decision.guess_reserve_steps == 80
    with pytest.raises(Exception, match="guess_reserve_steps"):
        load_config(overrides={"decision.guess_reserve_steps": -1})


def test_the_navigator_counts_its_decisions_against_the_budget():
    from dgn_ros.core.ekg import ExternalKnowledgeGraph
    from dgn_ros.core.navigator import Navigator

    # no look-around scan: with nothing in view and no map, each step runs the rule
    nav = Navigator(load_config(overrides={"navigator.scan_at_start": False}),
                    ExternalKnowledgeGraph.load())
    seen = []
    rule = nav.rule

    class Spy:
        name = rule.name

        def decide(self, ctx):
            seen.append(ctx.steps_left)
            return rule.decide(ctx)

    nav.rule = Spy()
    nav.set_goal(GoalDescription("Sofa"), max_steps=10)
    pose = (0.0, 0.0, 0.0)
    for _ in range(3):
        nav.step([], None, None, None, pose)
    assert seen and seen[0] == 10 and seen[-1] == 8 and sorted(seen, reverse=True) == seen
    nav.set_goal(GoalDescription("Sofa"))            # no budget: nothing counted down
    seen.clear()
    nav.step([], None, None, None, pose)
    assert seen and all(s is None for s in seen)
