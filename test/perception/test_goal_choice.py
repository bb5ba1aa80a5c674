"""The goal-detection rule shared by perception_node and the simulator agents."""

import numpy as np
import pytest

from dgn_ros.perception.goal import GoalCandidate, choose_goal


def _mask(w, h, x0, x1, y0=10, y1=30):
    m = np.zeros((h, w), bool)
    m[y0:y1, x0:x1] = True
    return m


def test_the_object_faced_wins_over_the_larger_surface_under_it():
    w, h = 160, 120
    table = GoalCandidate("DiningTable", (0, 60, 150, 120), _mask(w, h, 0, 150, 60, 120), 0.9)
    laptop = GoalCandidate("Laptop", (70, 40, 95, 60), _mask(w, h, 70, 95, 40, 60), 0.6)
    # Both are COCO-covered; the laptop's centroid is nearer the centre column.
    assert choose_goal([table, laptop], w, h, preferred={"DiningTable", "Laptop"}) == 1


def test_preferred_categories_first_and_central_column_required():
    w, h = 160, 120
    side_table = GoalCandidate("SideTable", (60, 0, 100, 40), _mask(w, h, 75, 85))
    vase = GoalCandidate("Vase", (50, 0, 90, 40), _mask(w, h, 50, 90))
    off_centre = GoalCandidate("Chair", (0, 0, 40, 40), _mask(w, h, 0, 40))
    assert choose_goal([side_table, vase, off_centre], w, h, preferred={"Vase", "Chair"}) == 1
    assert choose_goal([off_centre], w, h, preferred={"Chair"}) is None
    tiny = GoalCandidate("Vase", (79, 0, 81, 2), _mask(w, h, 79, 81, 0, 2))
    assert choose_goal([tiny], w, h, preferred={"Vase"}) is None   # 4 pixels < min_pixels


def test_boxes_without_masks():
    w, h = 200, 100
    a = GoalCandidate("Chair", (0, 0, 120, 100), None, 0.9)    # contains the centre
    b = GoalCandidate("Bed", (90, 30, 110, 70), None, 0.4)     # too, and nearer to it
    assert choose_goal([a, b], w, h, preferred={"Chair", "Bed"}) == 1
    # No box contains the centre: the nearest one is still the best guess.
    c = GoalCandidate("Vase", (0, 0, 20, 20), None, 0.9)
    d = GoalCandidate("Cup", (120, 40, 140, 60), None, 0.5)
    assert choose_goal([c, d], w, h, preferred={"Vase", "Cup"}) == 1


def test_with_the_goal_depth_the_object_on_the_surface_and_what_is_near_win():
    """Rules 4 and 5: the goal image's depth. A bowl whose columns miss the centre by a few
    pixels, on a table whose columns hold it: without depth the table, with depth the bowl
    (dev-27-0 drove to the table's middle and stopped 1.06 m from the bowl). A remote whose
    centroid is a pixel farther from the centre than the table's under it: with depth the
    smaller wins. A teddy bear 2 m away centred above the bed 1 m away loses to the bed;
    with nothing near enough the other rules still pick one."""
    w, h = 160, 120
    pref = {"DiningTable", "Bowl", "RemoteControl", "Bed", "TeddyBear"}

    def cand(cat, x0, x1, y0, y1, depth=None):
        return GoalCandidate(cat, (x0, y0, x1, y1), _mask(w, h, x0, x1, y0, y1), 0.9, depth)

    table, bowl = cand("DiningTable", 10, 130, 60, 120), cand("Bowl", 82, 92, 50, 60)
    assert choose_goal([table, bowl], w, h, preferred=pref) == 0
    table, bowl = cand("DiningTable", 10, 130, 60, 120, 0.6), cand("Bowl", 82, 92, 50, 60, 0.9)
    assert choose_goal([table, bowl], w, h, preferred=pref) == 1
    assert choose_goal([table, bowl], w, h, preferred=pref, max_depth_m=0.0) == 0   # off
    table, remote = cand("DiningTable", 10, 150, 60, 120), cand("RemoteControl", 76, 82, 55, 60)
    assert choose_goal([table, remote], w, h, preferred=pref) == 0
    table, remote = (cand("DiningTable", 10, 150, 60, 120, 0.5),
                     cand("RemoteControl", 76, 82, 55, 60, 0.8))
    assert choose_goal([table, remote], w, h, preferred=pref) == 1
    bed, bear = cand("Bed", 0, 150, 50, 120, 1.0), cand("TeddyBear", 76, 84, 30, 45, 2.0)
    assert choose_goal([bed, bear], w, h, preferred=pref) == 0
    assert choose_goal([bed, bear], w, h, preferred=pref, max_depth_m=2.5) == 1
    assert choose_goal([cand("TeddyBear", 76, 84, 30, 45, 3.0)], w, h, preferred=pref) == 0


def test_detection_depth_is_the_median_of_valid_pixels():
    from dgn_ros.perception.goal import detection_depth_m

    depth = np.full((40, 60), 2.0, np.float32)
    depth[10:20, 10:20] = 0.8
    depth[10:12, 10:20] = np.nan                 # invalid pixels do not count
    depth[12, 10:20] = 0.0
    mask = np.zeros((40, 60), bool)
    mask[10:20, 10:20] = True
    assert detection_depth_m(depth, mask, (10, 10, 20, 20)) == pytest.approx(0.8)
    assert detection_depth_m(depth, None, (10, 10, 20, 20)) == pytest.approx(0.8)   # the box
    assert detection_depth_m(None, mask, (10, 10, 20, 20)) is None
    assert detection_depth_m(np.zeros((40, 60)), mask, (10, 10, 20, 20)) is None


def test_a_surface_seen_behind_an_object_in_front_of_it_is_not_the_goal():
    """Rule 5's exception: a chair 0.5 m before the camera hides all but the edges of the
    table 0.9 m away, so the table has the fewer pixels, its centroid as near the centre:
    the chair is the goal (dev-D's dev-20-1 and dev-57-2 drove to the table and said Done
    1.45 and 1.16 m from the goal chair). A table only 0.1 m beyond the chair is not behind
    it, and rule 5 keeps the fewer pixels (dev-47-0: the goal was the table); without depth
    nothing changes; a bowl on the table is no surface and still wins when it is not seen
    behind the chair too (rule 6)."""
    w, h = 160, 120
    pref = {"DiningTable", "Chair", "Bowl"}

    def cand(cat, mask, depth=None):
        return GoalCandidate(cat, (0, 0, w, h), mask, 0.9, depth)

    chair_mask = _mask(w, h, 50, 112, 20, 120)
    table_mask = _mask(w, h, 20, 50, 40, 70) | _mask(w, h, 112, 142, 40, 70)
    chair, table = cand("Chair", chair_mask, 0.5), cand("DiningTable", table_mask, 0.9)
    assert table_mask.sum() < chair_mask.sum()
    assert choose_goal([table, chair], w, h, preferred=pref) == 1
    near_table = cand("DiningTable", table_mask, 0.6)
    assert choose_goal([near_table, chair], w, h, preferred=pref) == 0
    assert choose_goal([cand("DiningTable", table_mask), cand("Chair", chair_mask)], w, h,
                       preferred=pref) == 0
    bowl = cand("Bowl", _mask(w, h, 78, 84, 30, 36), 0.65)
    assert choose_goal([table, chair, bowl], w, h, preferred=pref) == 2


def test_an_object_seen_past_a_nearer_one_of_another_kind_is_not_the_goal():
    """Rule 6: a chair 1.29 m away shows 72 pixels above the bowl 0.8 m away that the goal
    image was taken of; by the fewest pixels the chair won (dev-D's dev-61-2). More than 0.2 m
    beyond the nearest object of another kind, it peeks past it and is left out; 0.1 m beyond,
    or of the same kind (two chairs, the goal the farther), the fewest pixels still win."""
    w, h = 160, 120
    pref = {"Bowl", "Chair", "DiningTable"}

    def cand(cat, x0, x1, y0, y1, depth=None):
        return GoalCandidate(cat, (x0, y0, x1, y1), _mask(w, h, x0, x1, y0, y1), 0.9, depth)

    bowl, chair = cand("Bowl", 72, 88, 60, 70, 0.8), cand("Chair", 76, 84, 50, 59, 1.29)
    table = cand("DiningTable", 10, 150, 70, 120, 0.5)
    assert choose_goal([table, bowl, chair], w, h, preferred=pref) == 1
    assert choose_goal([table, bowl, cand("Chair", 76, 84, 50, 59, 0.9)], w, h,
                       preferred=pref) == 2
    assert choose_goal([table, bowl, cand("Chair", 76, 84, 50, 59)], w, h,
                       preferred=pref) == 2          # without depth: as before
    near_chair = cand("Chair", 60, 100, 40, 120, 0.4)
    assert choose_goal([near_chair, chair], w, h, preferred=pref) == 1


def test_a_far_object_on_a_nearer_surface_leaves_the_goal_to_the_surface():
    """Rule 7: a goal image taken within 1 m of a dining table's edge sees the basketball at
    its middle 1.48 m away, and the fewest pixels chose the ball (dev-D's dev-41-1). An object
    that wins beyond GOAL_OBJECT_DEPTH_SHARE of max_depth_m (1.2 m of 1.5) while a surface
    among its equals is nearer stands on the surface the image was taken of: the table is the
    goal. A ball 1.0 m away, one with no nearer surface under it, or one in a goal image whose
    max_depth_m says it was taken from farther away stays the goal."""
    from dgn_ros.perception.goal import GOAL_OBJECT_DEPTH_SHARE

    w, h = 160, 120
    pref = {"BasketBall", "DiningTable"}

    def cand(cat, x0, x1, y0, y1, depth=None):
        return GoalCandidate(cat, (x0, y0, x1, y1), _mask(w, h, x0, x1, y0, y1), 0.9, depth)

    table = cand("DiningTable", 10, 150, 70, 120, 0.43)
    assert GOAL_OBJECT_DEPTH_SHARE * 1.5 < 1.48
    assert choose_goal([cand("BasketBall", 74, 86, 55, 70, 1.48), table], w, h,
                       preferred=pref) == 1
    assert choose_goal([cand("BasketBall", 74, 86, 55, 70, 1.0), table], w, h,
                       preferred=pref) == 0
    assert choose_goal([cand("BasketBall", 74, 86, 55, 70, 1.48),
                        cand("DiningTable", 10, 150, 70, 120, 1.6)], w, h,
                       preferred=pref) == 0
    assert choose_goal([cand("BasketBall", 74, 86, 55, 70, 1.48)], w, h, preferred=pref) == 0
    assert choose_goal([cand("BasketBall", 74, 86, 55, 70, 1.48), table], w, h,
                       preferred=pref, max_depth_m=2.5) == 0
