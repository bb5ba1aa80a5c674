"""F_int in the harness (keypoints of observations and of the goal) and the onnx perception mode."""

import numpy as np
import pytest

from dgn_ros.core.config import load_config as load_dgn_config
from dgn_ros.core.ikg import InternalKnowledgeGraph
from dgn_ros.core.matching import MutualNearestNeighbourMatcher
from dgn_ros.paths import data_dir
from dgn_ros.sim.config import PerceptionConfig, SimConfigError, SimulatorConfig, config_from_dict
from dgn_ros.sim.dgn_agent import goal_description
from dgn_ros.sim.evaluation import HouseJob, run_house
from dgn_ros.sim.house import AssetIndex, load_houses, parse_house
from dgn_ros.sim.perception import GroundTruthPerception, make_perception, to_observations
from dgn_ros.sim.simulator import ACTIONS, HouseSimulator
from helpers import TEST_ASSETS, box_object, rect_house

# two chairs of different assets side by side; views from two nearby poses of chair "a"
TWO_CHAIRS = rect_house(width=6.0, depth=4.0, objects=[
    box_object("Test_Box_1", 4.0, 1.4, 0.5, oid="a"),
    box_object("Test_Box_2", 4.0, 2.6, 0.5, oid="b")])


@pytest.fixture(scope="module")
def two_chair_views():
    with HouseSimulator(parse_house(TWO_CHAIRS, 0, TEST_ASSETS),
                        SimulatorConfig(width=320, height=240)) as sim:
        per = GroundTruthPerception(sim.instances, PerceptionConfig(keypoints="orb"))
        frames, views = [], []
        for pose in [(2.0, 1.4, 0.0), (2.3, 1.5, 0.08)]:
            sim.set_pose(*pose)
            frame = sim.render()
            frames.append(frame)
            views.append(to_observations(frame, per.detect(frame), per.extractor))
        yield per, frames, views


def test_keypoints_fill_observations_inside_their_masks(two_chair_views):
    per, frames, views = two_chair_views
    for frame, obs in zip(frames, views):
        assert sorted(o.instance_hint for o in obs) == [0, 1]
        for ob in obs:
            assert ob.keypoints.shape[0] >= 20 and ob.keypoints.shape[1] == 2
            assert ob.descriptors.shape == (ob.keypoints.shape[0], per.extractor.descriptor_size)
            xi, yi = ob.keypoints[:, 0].astype(int), ob.keypoints[:, 1].astype(int)
            assert (frame.instance_ids[yi, xi] == ob.instance_hint).all()
    # keypoints none: the pre-keypoint behaviour (empty F_int)
    none = GroundTruthPerception(per.instances, PerceptionConfig(keypoints="none"))
    assert none.extractor is None
    assert all(o.keypoints.shape == (0, 2) for o in
               to_observations(frames[0], none.detect(frames[0]), none.extractor))


def test_reobserved_instance_matches_and_associates_other_asset_does_not(two_chair_views):
    _, _, views = two_chair_views
    cfg = load_dgn_config()
    matcher = MutualNearestNeighbourMatcher(cfg.matching.ratio)
    first = {o.instance_hint: o for o in views[0]}
    second = {o.instance_hint: o for o in views[1]}
    same = matcher.match(first[0].descriptors, second[0].descriptors)
    other = matcher.match(first[0].descriptors, second[1].descriptors)
    assert len(same) >= cfg.ikg.min_keypoint_matches
    assert len(other) < cfg.ikg.min_keypoint_matches
    # the IKG fuses the re-observation into the same node, one node per chair
    ikg = InternalKnowledgeGraph(["Chair"], cfg.ikg, matcher)
    ids0 = ikg.add_observations(views[0])
    ids1 = ikg.add_observations(views[1])
    by_hint0 = dict(zip([o.instance_hint for o in views[0]], ids0))
    by_hint1 = dict(zip([o.instance_hint for o in views[1]], ids1))
    assert by_hint0 == by_hint1 and len(set(ids0)) == 2


def test_goal_description_carries_the_goal_instance_keypoints(two_chair_views):
    per, frames, _ = two_chair_views
    # facing chair "b" from 1.5 m: it straddles the centre column, so it is the goal
    with HouseSimulator(parse_house(TWO_CHAIRS, 0, TEST_ASSETS),
                        SimulatorConfig(width=320, height=240)) as sim:
        sim.set_pose(2.5, 2.6, 0.0)
        goal = goal_description(sim.render(), per, min_keypoints=8)
    assert goal.category == "Chair" and goal.descriptors.shape[0] >= 8
    matcher = MutualNearestNeighbourMatcher(load_dgn_config().matching.ratio)
    obs = {o.instance_hint: o for o in to_observations(frames[1], per.detect(frames[1]),
                                                       per.extractor)}
    assert len(matcher.match(goal.descriptors, obs[1].descriptors)) > \
        len(matcher.match(goal.descriptors, obs[0].descriptors))
    # no extractor: category only
    none = GroundTruthPerception(per.instances, PerceptionConfig(keypoints="none"))
    assert goal_description(frames[0], none).descriptors.size == 0


def test_keypoint_and_perception_keys_are_validated():
    with pytest.raises(SimConfigError, match="perception.keypoints"):
        config_from_dict({"perception": {"keypoints": "sift"}})
    with pytest.raises(SimConfigError, match="evaluation.perception"):
        config_from_dict({"evaluation": {"perception": "yolo"}})
    assert config_from_dict({"evaluation": {"perception": "onnx"}}).evaluation.perception == \
        "onnx"


def test_onnx_perception_detects_boxes_without_ground_truth():
    # dev house 0, in front of the bed (dev-0-4's goal view): NanoDet finds the bed there
    (_, house), = list(load_houses(data_dir() / "houses" / "dev.jsonl.gz", AssetIndex.load(),
                                   indices={0}))
    pose = (7.75, 9.0, -2.962785001900888)  # goal pose of episode dev-0-4 (seed 0)
    with HouseSimulator(house, SimulatorConfig(width=320, height=240)) as sim:
        per = make_perception("onnx", sim.instances, PerceptionConfig(keypoints="orb"))
        frame = sim.render_at(pose)
        dets = per.detect(frame)
        assert dets, "NanoDet found nothing in front of the bed"
        for det in dets:
            assert det.mask is None and det.instance_hint == -1 and 0.0 < det.score <= 1.0
        assert "Bed" in {d.category for d in dets}  # mapped from COCO "bed"
        obs = to_observations(frame, dets, per.extractor, 6.0)
        assert obs and all(np.isfinite(o.position).all() and o.instance_hint == -1 for o in obs)
        bed = next(o for o in obs if o.category == "Bed")
        truth = [i.centre for i in sim.instances.values() if i.object_type == "Bed"]
        assert min(np.linalg.norm(np.asarray(c[:2]) - bed.position[:2]) for c in truth) < 1.5
        assert bed.keypoints.shape[0] > 0  # F_int inside the box
        assert bed.footprint.shape == (0, 2)  # a box holds its background: no footprint
        goal = goal_description(frame, per, min_keypoints=1)
        assert goal.category == "Bed" and goal.descriptors.shape[0] > 0


def test_onnx_mode_runs_one_episode_end_to_end():
    # dev house 0's bed episode (dev-0-4 at seed 0): NanoDet recognises the bed in its goal
    # image (on most synthetic boxes it recognises nothing, and the agent then gives up at
    # once: it never falls back to the episode's true category)
    houses = str(data_dir() / "houses" / "dev.jsonl.gz")
    cfg = config_from_dict({"episodes": {"max_steps": 30}, "perception": {"keypoints": "orb"},
                            "evaluation": {"perception": "onnx"}})
    episodes = run_house(HouseJob(houses, 0, [], cfg, count=5)).episodes
    bed = [ep for ep in episodes if ep.target_category == "Bed"]
    assert bed, [ep.target_category for ep in episodes]
    out = run_house(HouseJob(houses, 0, ["dgn"], cfg, episodes=bed[:1]))
    assert not out.skipped and len(out.results) == 1
    r = out.results[0]
    assert not r.error and r.goal_category == "Bed"
    assert set(r.actions) <= set(ACTIONS) and 0 < len(r.actions) <= 31
    assert 0.0 <= r.spl <= 1.0 and r.decision_ms_mean > 0.0


def test_goal_appearance_tells_the_two_chairs_apart_from_a_new_viewpoint(two_chair_views):
    from dgn_ros.core.appearance import appearance_similarity

    per, _, _ = two_chair_views
    with HouseSimulator(parse_house(TWO_CHAIRS, 0, TEST_ASSETS),
                        SimulatorConfig(width=320, height=240)) as sim:
        sim.set_pose(2.5, 2.6, 0.0)                  # the goal image: facing chair "b"
        goal = goal_description(sim.render(), per)
        sim.set_pose(5.5, 0.6, 2.4)                  # from behind them, diagonally, ~2 m off
        frame = sim.render()
        obs = {o.instance_hint: o for o in to_observations(frame, per.detect(frame), None,
                                                           appearance=True)}
    assert goal.appearance.size and set(obs) == {0, 1}
    assert goal.surround.size == obs[0].surround.size == obs[1].surround.size > 0
    assert appearance_similarity(goal.appearance, obs[1].appearance) >= 0.5
    assert appearance_similarity(goal.appearance, obs[0].appearance) < 0.5
    off = GroundTruthPerception(per.instances, PerceptionConfig(appearance=False))
    with HouseSimulator(parse_house(TWO_CHAIRS, 0, TEST_ASSETS),
                        SimulatorConfig(width=320, height=240)) as sim:
        sim.set_pose(2.5, 2.6, 0.0)
        off_goal = goal_description(sim.render(), off)
        assert off_goal.appearance.size == off_goal.surround.size == 0
