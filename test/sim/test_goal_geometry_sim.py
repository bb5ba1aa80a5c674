"""The place test in the simulator: two chairs of one asset, the goal the one in the corner."""

import dataclasses
import math

import pytest

from dgn_ros.sim.config import PerceptionConfig, SimulatorConfig
from dgn_ros.sim.dgn_agent import DGNAgent, goal_description
from dgn_ros.sim.episodes import Episode
from dgn_ros.sim.evaluation import run_episode
from dgn_ros.sim.house import parse_house
from dgn_ros.sim.perception import GroundTruthPerception
from dgn_ros.sim.simulator import HouseSimulator
from helpers import TEST_ASSETS, box_object, rect_house

# a 6 x 4 m room: the goal chair "a" in the south-west corner, a copy "b" in the open
COPIES = rect_house(width=6.0, depth=4.0, objects=[
    box_object("Test_Box_1", 1.0, 1.0, 0.5, oid="a"),
    box_object("Test_Box_1", 3.5, 2.0, 0.5, oid="b")])
GOAL_POSE = (2.0, 1.0, math.pi)          # 1 m east of "a", facing it and the wall behind
START = (5.0, 2.0, math.pi)              # 1.5 m from the copy, facing it and "a" beyond


#: 1 m west of the copy, facing it: the goal chair is behind, out of view
BESIDE_COPY = (2.5, 2.0, 0.0)


def _episode(sim, start=START) -> Episode:
    target = next(i for i, info in sim.instances.items() if info.object_id == "a")
    return Episode("copies-0", "", 0, target, "a", "Chair", "Test_Box_1", [1.0, 1.0, 0.5],
                   [[0.75, 0.75], [1.25, 0.75], [1.25, 1.25], [0.75, 1.25]], list(start),
                   list(GOAL_POSE), 4.6, 1.0, 200, 0)


def _run(margin: float, start=START, scan_at_start: bool = True, look_before_done: bool = True):
    with HouseSimulator(parse_house(COPIES, 0, TEST_ASSETS),
                        SimulatorConfig(width=320, height=240)) as sim:
        per = GroundTruthPerception(sim.instances, PerceptionConfig())
        agent = DGNAgent(per, "dgn", 0.25, 90.0)
        nav = agent.navigator
        # the surround histogram alone would tell these two apart; the test is the layout's
        nav.cfg = dataclasses.replace(
            nav.cfg, decision=dataclasses.replace(
                nav.cfg.decision, goal_min_surround=0.0, goal_geometry_margin=margin),
            navigator=dataclasses.replace(nav.cfg.navigator, scan_at_start=scan_at_start,
                                          look_before_done=look_before_done))
        return run_episode(sim, _episode(sim, start), agent, "dgn"), agent


def test_goal_description_carries_the_goal_image_depth():
    with HouseSimulator(parse_house(COPIES, 0, TEST_ASSETS),
                        SimulatorConfig(width=320, height=240)) as sim:
        per = GroundTruthPerception(sim.instances, PerceptionConfig())
        frame = sim.render_at(GOAL_POSE)
        goal = goal_description(frame, per)
        assert goal.category == "Chair" and goal.geometry is not None
        assert goal.geometry.depth_m.shape == (240, 320) and goal.geometry.mask.any()
        assert goal_description(frame, per, use_depth=False).geometry is None
        # the share of the ring round the goal's box inside the goal image, computed by hand
        from dgn_ros.sim.dgn_agent import goal_detection

        x0, y0, x1, y1 = goal_detection(frame, per).bbox
        bw, bh = x1 - x0 + 1, y1 - y0 + 1
        inside = (min(x1 + bw, 319) - max(x0 - bw, 0) + 1) * \
            (min(y1 + bh, 239) - max(y0 - bh, 0) + 1) - bw * bh
        assert 0 < goal.surround_coverage < 1
        assert goal.surround_coverage == pytest.approx(inside / (8 * bw * bh))
        # from 0.5 m the chair fills more of the image and less of its ring is in it
        near = goal_description(sim.render_at((1.5, 1.0, math.pi)), per)
        assert near.surround_coverage < goal.surround_coverage


@pytest.mark.parametrize("margin,found", [(0.1, True), (0.0, False)])
def test_the_place_test_finds_the_goal_not_its_nearer_copy(margin, found):
    r, agent = _run(margin)
    assert r.called_done and not r.error
    assert r.success is found, (r.final_distance, r.steps)
    if not found:                        # without the test it says Done at the copy
        assert r.final_distance > 2.0


@pytest.mark.parametrize("look,found", [(True, True), (False, False)])
def test_a_copy_seen_alone_is_not_the_goal_once_the_robot_looked_around(look, found):
    """The robot starts beside the copy, the goal chair behind it: the copy is the only
    look-alike known, so the place test has nothing to compare it with. The look-around
    before Done brings the goal chair into view; without it the robot says Done at once."""
    r, agent = _run(0.1, start=BESIDE_COPY, scan_at_start=False, look_before_done=look)
    assert r.called_done and not r.error
    assert r.success is found, (r.final_distance, r.steps)
    if not found:
        assert r.steps <= 2 and r.final_distance > 1.0


# the goal chair "a" before a sofa along the west wall, a copy "b" in the open
COMPANY = rect_house(width=6.0, depth=4.0, objects=[
    box_object("Test_Box_1", 1.5, 1.0, 0.5, oid="a"),
    box_object("Test_Bar", 0.3, 1.25, 0.4, oid="sofa"),
    box_object("Test_Box_1", 4.0, 3.0, 0.5, oid="b")])
COMPANY_GOAL_POSE = (2.5, 1.0, math.pi)   # 1 m east of "a", facing it and the sofa behind it
COMPANY_START = (3.0, 3.0, 0.0)            # 1 m west of the copy, facing it


@pytest.mark.parametrize("min_context,found", [(0.35, True), (0.0, False)])
def test_the_context_test_finds_the_chair_before_the_sofa(min_context, found):
    """Two chairs of one asset, the place test off: the goal image shows the sofa behind the
    goal chair, and only that chair has a sofa there (``decision.goal_min_context``). Without
    the test the robot says Done at the nearer copy."""
    with HouseSimulator(parse_house(COMPANY, 0, TEST_ASSETS),
                        SimulatorConfig(width=320, height=240)) as sim:
        per = GroundTruthPerception(sim.instances, PerceptionConfig())
        goal = goal_description(sim.render_at(COMPANY_GOAL_POSE), per)
        assert goal.category == "Chair"
        assert [o.category for o in goal.geometry.context] == ["Sofa"]
        assert goal.geometry.context[0].mask.any()
        agent = DGNAgent(per, "dgn", 0.25, 90.0)
        nav = agent.navigator
        nav.cfg = dataclasses.replace(nav.cfg, decision=dataclasses.replace(
            nav.cfg.decision, goal_min_surround=0.0, goal_geometry_margin=0.0,
            goal_min_context=min_context, goal_context_min_objects=1))
        target = next(i for i, info in sim.instances.items() if info.object_id == "a")
        ep = Episode("company-0", "", 0, target, "a", "Chair", "Test_Box_1", [1.5, 1.0, 0.5],
                     [[1.25, 0.75], [1.75, 0.75], [1.75, 1.25], [1.25, 1.25]],
                     list(COMPANY_START), list(COMPANY_GOAL_POSE), 3.0, 1.0, 200, 0)
        r = run_episode(sim, ep, agent, "dgn")
    assert r.called_done and not r.error
    assert r.success is found, (r.final_distance, r.steps)
    if not found:
        assert r.final_distance > 2.0
