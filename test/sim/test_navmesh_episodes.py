import json
import math

import numpy as np
import pytest

from dgn_ros.paths import data_dir
from dgn_ros.sim.config import EpisodeConfig, SimulatorConfig
from dgn_ros.sim.episodes import (EpisodeError, generate_house_episodes, goal_view_shows_target,
                                  load_episodes, save_episodes)
from dgn_ros.sim.house import AssetIndex, load_houses, parse_house
from dgn_ros.sim.navmesh import ReachableGrid
from dgn_ros.sim.simulator import HouseSimulator
from helpers import TEST_ASSETS, box_object, rect_house

SMALL = SimulatorConfig(width=64, height=48)


def test_geodesic_in_empty_room_is_manhattan():
    with HouseSimulator(parse_house(rect_house(3.0, 2.0), 0, TEST_ASSETS), SMALL) as sim:
        grid = ReachableGrid(sim)
        # free x, y ∈ [0.25, 2.75] × [0.25, 1.75]: 11 × 7 nodes
        assert grid.graph.number_of_nodes() == 77
        assert grid.geodesic_distance((1, 1), (11, 7)) == pytest.approx(10 * 0.25 + 6 * 0.25)


def test_geodesic_detours_around_a_bar():
    # a 0.5 × 2.5 m bar at x = 2 spanning y ∈ [0, 2.5] in a 4 × 4 room: from (1, 1) to (3, 1)
    # the robot must pass above y = 2.5 + 0.2 → first free row y = 2.75
    bar = box_object("Test_Bar", 2.0, 1.25, 0.4)
    with HouseSimulator(parse_house(rect_house(4.0, 4.0, objects=[bar]), 0, TEST_ASSETS),
                        SMALL) as sim:
        grid = ReachableGrid(sim)
        d = grid.geodesic_distance((4, 4), (12, 4))
        # up 1.0 → 2.75 (7 cells), across 1.0 → 3.0 (8 cells), down 2.75 → 1.0 (7 cells)
        assert d == pytest.approx((7 + 8 + 7) * 0.25)
        path = grid.shortest_path((4, 4), [(12, 4)])
        assert grid.path_length(path) == pytest.approx(d)
        assert all(sim.is_free(*grid.position(n)) for n in path)


@pytest.fixture(scope="module")
def dev_house():
    (_, house), = list(load_houses(data_dir() / "houses" / "dev.jsonl.gz", AssetIndex.load(),
                                   indices={1}))
    sim = HouseSimulator(house, SMALL)
    yield sim, ReachableGrid(sim)
    sim.close()


def test_episodes_are_deterministic_and_round_trip(dev_house, tmp_path):
    sim, grid = dev_house
    cfg = EpisodeConfig(seed=3, episodes_per_house=2, min_goal_pixels=10)
    a = generate_house_episodes(sim, grid, cfg, "dev.jsonl.gz")
    b = generate_house_episodes(sim, grid, cfg, "dev.jsonl.gz")
    assert a and [e.to_dict() for e in a] == [e.to_dict() for e in b]
    c = generate_house_episodes(sim, grid, EpisodeConfig(seed=4, episodes_per_house=2,
                                                         min_goal_pixels=10), "dev.jsonl.gz")
    assert [e.start for e in c] != [e.start for e in a]
    for ep in a:
        assert ep.shortest_path_length >= cfg.min_path_m
        assert grid.node_at(*ep.start[:2]) is not None
        assert ep.distance_to_target(*ep.goal_pose[:2]) <= cfg.goal_distance_m + 1e-9
        ids = sim.render_instance_ids_at(tuple(ep.goal_pose))
        assert np.count_nonzero(ids == ep.target_instance) >= cfg.min_goal_pixels
        assert goal_view_shows_target(ids, ep.target_instance, cfg.min_goal_pixels)
    path = tmp_path / "eps.json"
    save_episodes(path, a, {"seed": 3})
    header, loaded = load_episodes(path)
    assert header["seed"] == 3 and [e.to_dict() for e in loaded] == [e.to_dict() for e in a]


def test_a_goal_view_must_show_the_target_where_it_faces():
    """A target over the pixel count but only at the image's edge (behind a wall corner, a
    wall television's lowest rows) is not a goal image: the centre column must cross it."""
    ids = np.full((24, 32), -1, np.int32)
    ids[:, 28:31] = 7                      # 72 pixels at the right edge
    assert not goal_view_shows_target(ids, 7, 40)
    ids[10:14, 14:20] = 7                  # and a patch across the centre column (x = 16)
    assert goal_view_shows_target(ids, 7, 40)
    assert not goal_view_shows_target(ids, 7, 200)   # too few pixels
    assert not goal_view_shows_target(ids, 8, 1)     # another instance


def test_bad_episodes_file(tmp_path):
    p = tmp_path / "e.json"
    p.write_text(json.dumps({"format": "dgn_ros.sim.episodes/1",
                             "episodes": [{"episode_id": "x"}]}))
    with pytest.raises(EpisodeError, match=r"episodes\[0\]: missing field"):
        load_episodes(p)
    p.write_text("{")
    with pytest.raises(EpisodeError, match="not valid JSON"):
        load_episodes(p)


def test_the_start_shares_the_goal_images_free_space():
    """A low sofa across the room parts its free space in two, and the chair beside it has a
    success region on both sides (within 1 m, over the sofa). The goal image may be taken
    from either side, over the sofa; the start must be on the goal image's side, from where
    the robot can reach the place the image was taken from."""
    bar = box_object("Test_Bar", 3.0, 1.25, 0.4, oid="sofa")            # x 2.75-3.25, y 0-2.5
    chair = box_object("Test_Box_1", 3.6, 1.25, 0.5, oid="chair")      # x 3.35-3.85
    house = rect_house(6.0, 2.5, objects=[bar, chair], agent=(5.0, 0.5, 90.0))
    with HouseSimulator(parse_house(house, 0, TEST_ASSETS), SMALL) as sim:
        grid = ReachableGrid(sim)
        left, right = grid.component_of((2, 1)), grid.component_of((20, 1))
        assert left and right and left.isdisjoint(right)
        sides = set()
        for seed in range(12):
            cfg = EpisodeConfig(seed=seed, episodes_per_house=1, min_goal_pixels=10,
                                target_categories=["Chair"])
            for ep in generate_house_episodes(sim, grid, cfg, "synthetic.jsonl"):
                start = grid.node_at(*ep.start[:2])
                goal = grid.node_at(*ep.goal_pose[:2])
                assert goal in grid.component_of(start), (seed, ep.start, ep.goal_pose)
                assert ep.shortest_path_length == pytest.approx(
                    grid.distances_to([n for n in grid.component_of(start)
                                       if ep.distance_to_target(*grid.position(n)) <= 1.0
                                       ])[start])
                sides.add(ep.goal_pose[0] < 3.0)
        assert sides == {True, False}   # goal images from both sides were drawn
