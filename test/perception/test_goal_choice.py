"""The goal-detection rule shared by perception_node and the simulator agents."""

import numpy as np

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
