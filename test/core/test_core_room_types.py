"""The room-type prior (dgn_ros.core.room_types) and the frontier choice it weighs
(decision.frontier_room_weight_m)."""

import math

import numpy as np
import pytest

from dgn_ros.core.config import DecisionConfig, load_config
from dgn_ros.core.decision import DecisionContext, GoalDescription, explore_nearest_frontier
from dgn_ros.core.ekg import ExternalKnowledgeGraph
from dgn_ros.core.ekg_builder import ROOM_TYPES
from dgn_ros.core.ikg import InternalKnowledgeGraph
from dgn_ros.core.matching import MutualNearestNeighbourMatcher
from dgn_ros.core.navigator import Navigator
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.room_types import (AFFINITY_LIMIT, RoomTypeFormatError, RoomTypePrior,
                                     room_type_counts)
from grid_helpers import corridor_grid

TYPES = ("Kitchen", "LivingRoom", "Bedroom", "Bathroom")


def small_prior():
    return RoomTypePrior(TYPES, {"Fridge": [9, 0, 0, 0], "Bed": [0, 0, 9, 0],
                                 "Chair": [3, 3, 3, 0], "Book": [0, 2, 6, 0]}, smoothing=0.5)


def test_distribution_posterior_and_affinity_by_hand():
    rt = small_prior()
    assert rt.distribution("Fridge") == pytest.approx([9.5 / 11, 0.5 / 11, 0.5 / 11, 0.5 / 11])
    assert rt.distribution("Spaceship") is None
    # naive Bayes: a bed and a book say bedroom; a category the rooms lack says nothing
    post = rt.posterior(["Bed", "Book", "Spaceship"])
    bed, book = rt.distribution("Bed"), rt.distribution("Book")
    assert post == pytest.approx(bed * book / (bed * book).sum())
    assert rt.posterior([]) == pytest.approx([0.25] * 4)
    q = rt.posterior(["Fridge"])
    assert rt.affinity(q, []) == pytest.approx(0.0)           # nothing seen: neutral
    assert rt.affinity(q, ["Fridge"]) == pytest.approx(math.log((q @ q) / q.mean()))
    assert rt.affinity(q, ["Fridge"]) > 1.0                   # a kitchen for a fridge
    assert rt.affinity(q, ["Bed", "Book"]) < -1.0             # a bedroom for a fridge
    assert 0 < rt.affinity(q, ["Chair"]) < 0.3                # in three kinds of room of four
    # a goal whose room type nothing tells (uniform q) makes every place neutral
    assert rt.affinity(np.full(4, 0.25), ["Bed"]) == pytest.approx(0.0)
    many = RoomTypePrior(TYPES, {"Fridge": [1000, 0, 0, 0], "Bed": [0, 0, 1000, 0]})
    assert many.affinity(many.posterior(["Fridge"]), ["Bed"] * 5) == -AFFINITY_LIMIT


def test_counts_round_trip_and_refusals():
    rt = small_prior()
    cats = ["Bed", "Book", "Chair", "Fridge", "Sofa"]
    d = rt.to_dict(cats)
    assert d["counts"][4] == [0, 0, 0, 0]                     # Sofa: no counts
    back = RoomTypePrior.from_dict(d, cats)
    assert back.types == TYPES and back.distribution("Sofa") is None
    assert back.distribution("Book") == pytest.approx(rt.distribution("Book"))
    with pytest.raises(RoomTypeFormatError, match="one row per category"):
        RoomTypePrior.from_dict(d, cats[:4])
    with pytest.raises(RoomTypeFormatError, match="types"):
        RoomTypePrior.from_dict({"types": "Kitchen", "counts": d["counts"]}, cats)
    with pytest.raises(RoomTypeFormatError, match="smoothing"):
        RoomTypePrior(TYPES, {}, smoothing=0.0)
    with pytest.raises(RoomTypeFormatError, match="'Bed'"):
        RoomTypePrior(TYPES, {"Bed": [1, 2, 3]})


def test_room_type_counts_of_rooms():
    rooms = [[{"objectType": "Fridge"}, {"objectType": "Chair"}, {"objectType": "Floor"}],
             [{"objectType": "Bed"}, {"objectType": "Chair"}], [{"objectType": "Chair"}]]
    counts = room_type_counts(rooms, ["Kitchen", "Bedroom", "Kitchen"], TYPES, exclude=["Floor"])
    assert set(counts) == {"Fridge", "Chair", "Bed"}
    assert counts["Chair"].tolist() == [2, 0, 1, 0] and counts["Bed"].tolist() == [0, 0, 1, 0]


def test_shipped_ekg_knows_where_things_stand(shipped_ekg):
    """The 120 iTHOR rooms are 30 of each type; what only one type holds says so."""
    rt = shipped_ekg.room_types
    assert rt is not None and rt.types == tuple(ROOM_TYPES.values())
    for category, kind in [("Fridge", "Kitchen"), ("Toilet", "Bathroom"), ("Bed", "Bedroom"),
                           ("Sofa", "LivingRoom")]:
        d = rt.distribution(category)
        assert rt.types[int(np.argmax(d))] == kind and d.max() > 0.9, category
    assert rt.distribution("Floor") is None


def ob(cat, xyz):
    return InstanceObservation(cat, 0.9, (0, 0, 1, 1), np.array(xyz, float),
                               np.zeros((0, 2), np.float32), np.zeros((0, 0), np.float32), 0.0)


def corridor(shipped_ekg, objects):
    """A 6 m x 2 m corridor open at both ends, the robot at x = 0.5, the given objects
    (category, x, y) observed in it."""
    grid = corridor_grid()
    ikg = InternalKnowledgeGraph(shipped_ekg.categories)
    ikg.add_observations([ob(c, (x, y, 0.4)) for c, x, y in objects])
    return grid, ikg


def test_frontier_in_the_goals_kind_of_room_is_preferred_when_weighted(shipped_ekg):
    """A fridge: the east frontier, 2.5 m away beside a bed and a dresser, loses to the west
    one, 3.5 m away beside a counter top and a stove burner, once the west's room affinity is
    worth more than the metre between; with the weight 0 the nearest wins. Another kind of
    room is no penalty: the doorway out of it stands beside its objects too."""
    grid, ikg = corridor(shipped_ekg, [("Bed", 2.5, 0.6), ("Dresser", 2.5, -0.6),
                                       ("CounterTop", -2.5, 0.6), ("StoveBurner", -2.5, -0.6)])
    rt = shipped_ekg.room_types
    q = rt.posterior(["Fridge"])
    east, west = rt.affinity(q, ["Bed", "Dresser"]), rt.affinity(q, ["CounterTop", "StoveBurner"])
    assert west > 1.0 and east < -1.0

    def choice(weight, west_affinity=west, affinity=True):
        def room(xy):
            return west_affinity if xy[0] < 0 else east
        ctx = DecisionContext(ikg, GoalDescription("Fridge"), lambda c: 0.0, (0.5, 0.0), grid,
                              DecisionConfig(frontier_room_weight_m=weight),
                              MutualNearestNeighbourMatcher(),
                              room_affinity=room if affinity else None)
        return explore_nearest_frontier(ctx)

    assert choice(0.0, affinity=False).target_xy[0] > 2.5
    assert choice(0.9 / west).target_xy[0] > 2.5              # 0.9 m worth: still east
    w = choice(1.1 / west)
    assert w.target_xy[0] < -2.5 and f"room affinity {west:+.2f}" in w.reason
    # the bedroom's negative affinity counts as 0, not as a penalty for the east frontier
    assert choice(10.0, west_affinity=0.0).target_xy[0] > 2.5


def navigator(shipped_ekg, weight=1.5, use_ekg=True):
    cfg = load_config()
    cfg.decision.frontier_room_weight_m = weight
    cfg.navigator.use_ekg = use_ekg
    return Navigator(cfg, ExternalKnowledgeGraph.from_dict(shipped_ekg.to_dict()))


def test_navigator_room_affinity_from_its_ikg(shipped_ekg):
    """The navigator's affinity at a place is that of the IKG instances within
    frontier_room_radius_m of it; the goal image's other objects sharpen the goal's room type;
    the w/o-EKG ablation and a weight of 0 do without."""
    nav = navigator(shipped_ekg)
    nav.set_goal(GoalDescription("Book"))
    nav.ikg.add_observations([ob("Bed", (3.0, 0.0, 0.4)), ob("Toilet", (-3.0, 0.0, 0.4))])
    f = nav._room_affinity_function()
    rt = shipped_ekg.room_types
    q = rt.posterior(["Book"])
    assert f((3.5, 0.0)) == pytest.approx(rt.affinity(q, ["Bed"]))
    assert f((-3.5, 0.0)) == pytest.approx(rt.affinity(q, ["Toilet"]))
    assert f((0.0, 0.0)) == 0.0                               # 3 m from both: nothing near
    assert f((3.5, 0.0)) > 0 > f((-3.5, 0.0))
    assert nav.goal_room_types() == pytest.approx(q)
    assert navigator(shipped_ekg, weight=0.0)._room_affinity_function() is None
    ablation = navigator(shipped_ekg, use_ekg=False)
    ablation.set_goal(GoalDescription("Book"))
    assert ablation._room_affinity_function() is None


def test_navigator_refuses_the_weight_without_room_type_counts(shipped_ekg):
    d = shipped_ekg.to_dict()
    d.pop("room_types")
    old = ExternalKnowledgeGraph.from_dict(d)
    assert old.room_types is None
    cfg = load_config()
    Navigator(cfg, old)                                        # off: an old file is fine
    cfg.decision.frontier_room_weight_m = 1.0
    with pytest.raises(ValueError, match="frontier_room_weight_m needs an EKG file with "
                                         "room-type counts"):
        Navigator(cfg, old)
