"""Typed, validated configuration of the DGN core, loaded from ``config/dgn.yaml``.

Every tunable number of the algorithms lives here, in one nested dataclass per module, so that the
ROS nodes and the evaluation harness run with the same values. Loading is strict: an unknown key,
a value of the wrong type or a value out of its documented range raises :class:`ConfigError`
naming the file and the dotted key (``ikg.robot_size_m``), because a silently ignored typo in a
robot's parameter file is much harder to find than a refused start.
"""

from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from dgn_ros.core.yaml_io import read_yaml_mapping
from dgn_ros.paths import config_dir

DEFAULT_CONFIG_NAME = "dgn.yaml"


class ConfigError(ValueError):
    """A configuration file or override is invalid; the message names the file and key."""


def value_range(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                hi_open: bool = False) -> dict[str, Any]:
    """Field metadata: the allowed range of a numeric config key (checked by build_section).
    Public, with nest_dotted, deep_merge and build_section, so that other config modules
    (perception) validate their YAML the same way."""
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open}


@dataclass
class EKGConfig:
    """External Knowledge Graph: how the prior is built (Sec. III-A.3) and updated (III-A.4)."""

    #: EKG file, relative to the config folder unless absolute.
    path: str = "ekg.json"
    #: Two objects of one room are "nearby" when their bounding boxes are at most this far apart.
    neighbour_radius_m: float = field(default=1.5, metadata=value_range(0.0, 20.0, lo_open=True))
    #: Extra relation weight when one object sits in the other (``parentReceptacles``).
    receptacle_weight: float = field(default=1.0, metadata=value_range(0.0, 100.0))
    #: Pseudo-weight added to every category pair before normalising (unseen pairs stay > 0).
    smoothing: float = field(default=0.01, metadata=value_range(0.0, 100.0, lo_open=True))
    #: Object types left out of the graph (the floor is "near" everything).
    exclude_types: list[str] = field(default_factory=lambda: ["Floor"])
    #: Count relations between two different objects of the same category.
    include_self_pairs: bool = True
    #: Online update rate: P <- rate * P_ikg + (1 - rate) * P_old (authors: 0.3).
    update_rate: float = field(default=0.3, metadata=value_range(0.0, 1.0))
    #: Update the EKG from the IKG when an episode ends (Navigator.finish_episode).
    online_update: bool = True


@dataclass
class IKGConfig:
    """Internal Knowledge Graph: features, association and reachability (Sec. III-A.1/2)."""

    #: Robot size S of Eq. 2; neighbours farther than 2 S do not count in F_ext.
    robot_size_m: float = field(default=0.4, metadata=value_range(0.0, 5.0, lo_open=True))
    #: A new observation is compared only with same-category nodes at most this far away.
    position_gate_m: float = field(default=1.0, metadata=value_range(0.0, lo_open=True))
    #: Largest L2 distance of F_ext (metres, Eq. 1-2) for two observations of one instance.
    fext_max_distance: float = field(default=1.5, metadata=value_range(0.0))
    #: Same-category observations this close to a node are that node whatever their keypoints
    #: say: keypoints change with the viewpoint (a chair seen from the side shares few with
    #: its front view), metric position does not. Keypoints decide beyond this radius.
    merge_radius_m: float = field(default=0.35, metadata=value_range(0.0))
    #: Keypoint test (only when both sides carry keypoints): at least this many matches ...
    min_keypoint_matches: int = field(default=8, metadata=value_range(0))
    #: ... and a match degree (matches / min(K_a, K_b)) of at least this.
    min_match_degree: float = field(default=0.1, metadata=value_range(0.0, 1.0))
    #: Keypoints kept per node (memory bound); the first ones (perception sorts by score).
    max_keypoints_per_node: int = field(default=128, metadata=value_range(1))
    #: lambda of Eq. 3, the weight of obstacle coverage against distance.
    reachability_lambda: float = field(default=0.6, metadata=value_range(0.0, 1.0, lo_open=True,
                                                                    hi_open=True))
    #: Instances farther apart than this are not connected.
    max_edge_length_m: float = field(default=6.0, metadata=value_range(0.0, lo_open=True))
    #: Instances whose straight line is more obstacle than this fraction are not reachable.
    max_obstacle_fraction: float = field(default=0.5, metadata=value_range(0.0, 1.0))
    #: Line samples this close to either instance are ignored (the object's own cells).
    endpoint_clearance_m: float = field(default=0.3, metadata=value_range(0.0))
    #: Edges of an updated node are recomputed only when it moved more than this.
    edge_update_min_shift_m: float = field(default=0.25, metadata=value_range(0.0))


@dataclass
class MatchingConfig:
    """Default keypoint matcher: mutual nearest neighbour with Lowe's ratio test."""

    ratio: float = field(default=0.8, metadata=value_range(0.0, 1.0, lo_open=True))


@dataclass
class GridConfig:
    """The coarse 2-D occupancy grid built from depth + pose."""

    resolution_m: float = field(default=0.1, metadata=value_range(0.01, 1.0))
    #: Points between these heights (map z, metres) are obstacles; below the lower one, floor.
    obstacle_min_height_m: float = field(default=0.1, metadata=value_range(-1.0, 5.0))
    obstacle_max_height_m: float = field(default=1.5, metadata=value_range(0.0, 10.0))
    #: Depth beyond this is ignored (noise grows with range).
    max_range_m: float = field(default=5.0, metadata=value_range(0.1, 100.0))
    #: Every n-th pixel in both directions is used.
    pixel_stride: int = field(default=4, metadata=value_range(1, 64))
    hit_log_odds: float = field(default=0.85, metadata=value_range(0.0, 10.0, lo_open=True))
    miss_log_odds: float = field(default=0.4, metadata=value_range(0.0, 10.0, lo_open=True))
    max_log_odds: float = field(default=3.5, metadata=value_range(0.0, 100.0, lo_open=True))
    #: Initial half extent around the first pose and the margin added when the map grows.
    initial_half_extent_m: float = field(default=5.0, metadata=value_range(0.5, 500.0))
    grow_margin_m: float = field(default=2.0, metadata=value_range(0.1, 100.0))


@dataclass
class DecisionConfig:
    """Navigation decision (Sec. III-B)."""

    #: "priority" = Eq. 5 (default); "fallback" = the authors' code's fallback chain.
    rule: Literal["priority", "fallback"] = "priority"
    #: Candidate threshold: {v_i | P(c_i | c_target) > tau}.
    tau: float = field(default=0.1, metadata=value_range(0.0, 1.0, hi_open=True))
    #: Weight of g_target in Eq. 5 (the paper leaves its scale open). At 1 a far correlated
    #: object (g_dis + P up to 2) can outrank a goal-category instance the goal test has not
    #: confirmed yet, and the robot came back to it later (dev SR 77.1 at 1, 78.8 at 3); at 3
    #: the goal-category instances are looked at first.
    goal_term_weight: float = field(default=3.0, metadata=value_range(0.0))
    #: A correlated instance (not of the goal's category) within this distance of a
    #: goal-category instance the robot went to and did not confirm is not an Eq. 5
    #: candidate: its correlation with the goal category comes from standing beside that
    #: instance (the chairs round a dining table that is not the goal one). 0: off.
    rejected_goal_radius_m: float = field(default=1.5, metadata=value_range(0.0))
    #: g_dis of Eq. 5: "farther" (the paper: d_i / max d, "encouraging exploration of
    #: farther areas") or "nearer" (1 - d_i / max d). Nearer saved no metres on dev (SPL 42.8
    #: either way, SR 78.0 against 78.8), so the paper's term stays.
    distance_preference: Literal["farther", "nearer"] = "farther"
    #: g_dis for the unconfirmed instances of the goal's own category: "nearer" (1 - d_i /
    #: max d: the nearest look-alike is looked at first) or "same" (as distance_preference).
    #: The farther-preferring term sent the robot to the chairs 4-5 m off before the goal
    #: chair 1 m away (dev-D's dev-134-0: 20.8 m driven, 4.0 m with "nearer"); stop 38:
    #: +0.42 +- 0.38 SPL on dev-D, paired (docs/results.md).
    goal_candidate_distance: Literal["nearer", "same"] = "nearer"
    #: Done when the matched goal instance is within this distance of the robot.
    success_radius_m: float = field(default=1.0, metadata=value_range(0.0, lo_open=True))
    #: The goal's distance, for its approach and for Done, measured to its footprint (the
    #: floor points seen of it, one per 0.1 m cell, dgn_ros/core/footprint.py) instead of
    #: its centre: a bed's centre lies up to a metre inside it. A node without a footprint
    #: (box-only detections) keeps its centre. False: the centre always (stop 36: +1.4 ±
    #: 0.9 SPL on dev-D, paired; docs/results.md).
    goal_by_footprint: bool = True
    #: A goal-category instance is the goal when its keypoint match degree reaches this
    #: (the test is skipped when the goal image or the node has no keypoints).
    goal_min_match_degree: float = field(default=0.2, metadata=value_range(0.0, 1.0))
    goal_min_matches: int = field(default=8, metadata=value_range(0))
    #: A goal-category instance is the goal when the Bhattacharyya coefficient of its colour
    #: histogram and the goal's reaches this (when both have one; 0: appearance is ignored).
    #: The goal image sees one face of the goal from within 1 m (of a sink or a counter
    #: often a part), the robot two or three faces in other light: at 0.5 the goal instance
    #: failed from every robot view in 8 of 118 dev episodes and was found only by the best
    #: guess at the budget's end. At 0.3 the test keeps 98 % of the goal instance's views and
    #: 4 % of other assets' (``benchmarks/measure_goal_cues.py``; 0.5: 91 % and 1 %).
    goal_min_appearance: float = field(default=0.3, metadata=value_range(0.0, 1.0))
    #: ... or this, when the node's surround (below) reaches ``goal_ring_vouch_margin``
    #: above its bar: the ring round the goal vouches for its colours. A sink whose own
    #: colours reached 0.06-0.27 from the robot's views, its ring 0.62-0.82 against a bar of
    #: 0.3, was taken 211 steps after it was first seen (dev-D's dev-86-2); a plant at
    #: 0.27-0.29 with a ring of 0.94 against 0.6, 61 steps after (dev-18-1). At 0.15 with a
    #: margin of 0.3, dev-D's decisions (a script outside the package recorded every
    #: goal-category node's tests) would have confirmed the goal earlier in 9 episodes and
    #: another instance first in none; 0: off.
    goal_min_appearance_ringed: float = field(default=0.15, metadata=value_range(0.0, 1.0))
    #: ... the margin above the surround bar (:func:`~dgn_ros.core.decision.goal_surround_bar`)
    goal_ring_vouch_margin: float = field(default=0.3, metadata=value_range(0.0, 1.0))
    #: ... and when the histogram of its surroundings (a ring around its box) and the goal
    #: image's reach this (when both have one; 0: ignored). Copies of one asset look alike;
    #: their rooms and neighbours may not.
    goal_min_surround: float = field(default=0.6, metadata=value_range(0.0, 1.0))
    #: ... or this, for the one goal-category node while no other is in the IKG (nodes
    #: left out as unreachable not counted): the surround test is there to tell copies of
    #: one asset apart, and with no other instance in sight a true goal whose ring was seen
    #: in other light (its surround 0.45-0.6 from the robot's views) was left for a search
    #: of the whole house and taken as the best guess at its end (dev-23-1: a toaster seen
    #: at step 3, Done at step 484). A second goal-category node seen later withdraws it.
    #: 0: off (``goal_min_surround`` for every node), the default: 0.45 gained SPL on both
    #: dev sets and lost SR and SPL on holdout, whose houses hold more copies (stop 29 in
    #: ``docs/results.md``).
    goal_min_surround_sole: float = field(default=0.0, metadata=value_range(0.0, 1.0))
    #: ``goal_min_surround`` applies when the goal image holds at least this share of the
    #: ring round the goal (:func:`dgn_ros.core.appearance.surround_coverage`); below it (a
    #: fridge, a bed, a television filling the goal image from within a metre: the ring is a
    #: strip at the image's edges, unlike the ring the robot sees round it) the bar is
    #: ``goal_min_surround_clipped``; 0: ``goal_min_surround`` always.
    goal_surround_min_coverage: float = field(default=0.25, metadata=value_range(0.0, 1.0))
    #: ... the surround bar for such a goal (0: no surround test for it).
    goal_min_surround_clipped: float = field(default=0.3, metadata=value_range(0.0, 1.0))
    #: With the goal image's depth: the surround bar for a look-alike node (it passes the
    #: keypoint and appearance tests) whose place vouches for it: its place fits the goal
    #: image's layout at least ``goal_placed_min_fit`` (``scan_fit``) and at least
    #: ``goal_placed_min_context`` of the goal image's other objects stand round it where the
    #: goal image shows them (not judged while their places are unknown); 0: off.
    goal_min_surround_placed: float = field(default=0.4, metadata=value_range(0.0, 1.0))
    goal_placed_min_fit: float = field(default=0.5, metadata=value_range(-1.5, 1.0))
    goal_placed_min_context: float = field(default=0.8, metadata=value_range(0.0, 1.0))
    #: With a step budget: once this few decisions are left, the best unconfirmed
    #: goal-category node is taken as the goal instead of exploring on (0: only when nothing
    #: is left to explore).
    guess_reserve_steps: int = field(default=80, metadata=value_range(0))
    #: With the goal image's depth (the place test): a confirmed goal node whose place fits
    #: the goal image's layout (:func:`dgn_ros.core.goal_geometry.scan_fit`) this much worse
    #: than another look-alike's (a goal-category node passing the keypoint and appearance
    #: tests) is not confirmed: copies of one asset round one table; 0: off.
    goal_geometry_margin: float = field(default=0.1, metadata=value_range(0.0, 2.0))
    #: ... and one whose place fits it worse than this (more of the goal image's obstacles
    #: land in the map's free space than on its obstacles below 0), even when no other
    #: goal-category node is known; -1.5: off (the lowest fit).
    goal_geometry_min_fit: float = field(default=-1.5, metadata=value_range(-1.5, 1.0))
    #: ... applied only when the goal image's layout has at least this many obstacle cells
    #: (a goal image filled by the goal alone says nothing of its place).
    goal_geometry_min_cells: int = field(default=30, metadata=value_range(1))
    #: ... and only to a goal whose visible part spans at most this (metres, in the goal
    #: image): a bed or a sofa is split into several nodes whose centroids are not the goal
    #: image's, and its place fits no better at the right one.
    goal_geometry_max_goal_m: float = field(default=1.0, metadata=value_range(0.0,
                                                                              lo_open=True))
    #: With the place test: of several confirmed copies, the one the robot is already on its
    #: way to keeps its place while its fit plus share (the ranking of ``_goal_decision``) is
    #: within this of the best: copies round one table differ by a few hundredths, which
    #: change as the map fills in round the copy the robot drives past; 0: none.
    goal_pursuit_margin: float = field(default=0.05, metadata=value_range(0.0, 2.0))
    #: The context test, with the goal image's depth: a goal-category node is not confirmed
    #: while less than this share of the goal image's other objects
    #: (:class:`~dgn_ros.core.goal_geometry.GoalContextObject`, weighted by size) stand near
    #: an IKG node of their category where the goal image shows them, with the goal on the
    #: node, of those whose places the map has seen
    #: (:func:`~dgn_ros.core.goal_geometry.context_share`): a sink whose goal image shows a
    #: toilet beside it is not the kitchen's; 0: off.
    goal_min_context: float = field(default=0.35, metadata=value_range(0.0, 1.0))
    #: ... applied only when the goal image shows at least this many other objects within the
    #: grid's range (with fewer, one missed detection decides), and, like the place test,
    #: only to a goal spanning at most ``goal_geometry_max_goal_m``.
    goal_context_min_objects: int = field(default=3, metadata=value_range(1))
    #: ... "near": the Gaussian's sigma (metres) over the distance from where the goal image
    #: puts an object to the nearest node of its category.
    goal_context_sigma_m: float = field(default=0.5, metadata=value_range(0.0, lo_open=True))
    #: Frontier cells this close to an exploration target the robot reached (or gave up from
    #: nearby, ``navigator.retry_given_up_beyond_m``) are not explored again. (An instance is
    #: visited when the robot reaches its approach point.)
    visit_radius_m: float = field(default=1.0, metadata=value_range(0.0, lo_open=True))
    #: Frontier clusters smaller than this many cells are ignored when exploring: at 0.1 m
    #: cells, under 1 m of boundary is mostly a nook behind furniture, which the coverage
    #: search (``coverage_radius_m``) looks at once the rooms are done (3 cells: the robot
    #: went from one nook to the next, dev-14-1 for 36 steps).
    min_frontier_cells: int = field(default=10, metadata=value_range(1))
    #: Once no frontier is left: drive to the nearest reachable free cell farther than this
    #: from everywhere the robot has been, to see small objects from close by (a phone
    #: across a fully mapped room is a few pixels); 0: give up at once, as before.
    coverage_radius_m: float = field(default=1.5, metadata=value_range(0.0))
    #: With that search done and no goal-category instance left to take as the best guess
    #: (none seen, or none reachable), the search once more at this tighter radius before
    #: giving up: a goal hidden from every place passed within ``coverage_radius_m`` (a
    #: television on the far side of a wall, a ball on a dresser's shelf) is otherwise never
    #: seen, and the robot said Done with most of its budget left (dev-C's dev-133-0 after 52
    #: steps). 0, or not under ``coverage_radius_m``: give up there.
    coverage_final_radius_m: float = field(default=0.75, metadata=value_range(0.0))
    #: How "the nearest frontier" is measured: "straight" (line of sight, the default) or
    #: "driving" (along the free cells). Driving distance wastes fewer metres per success
    #: but finds fewer goals on dev (it prefers the nooks of the room the robot is in to the
    #: unknown room behind a wall), so it is not the default.
    frontier_distance: Literal["straight", "driving"] = "straight"
    #: The EKG's prompt for exploring: a frontier with objects correlated with the goal
    #: category near it counts as this many metres nearer per unit of the summed
    #: P(c_i | c_target) of the IKG instances within ``frontier_prior_radius_m`` (the sum
    #: capped at 1): the kitchen's frontier for a toaster. 0: the plain nearest frontier.
    frontier_prior_weight_m: float = field(default=0.0, metadata=value_range(0.0))
    frontier_prior_radius_m: float = field(default=2.0, metadata=value_range(0.0, lo_open=True))
    #: What a frontier would show: a frontier counts as this many metres nearer per 100
    #: unknown cells that the best of the four headings from its cell would bring into view
    #: (``OccupancyGrid.unknown_in_view``): the doorway to an unknown room before the nook
    #: behind a sofa. 0: the plain nearest frontier.
    frontier_gain_weight_m: float = field(default=0.25, metadata=value_range(0.0))
    #: The kind of room a frontier is in: a frontier counts as this many metres nearer per
    #: unit of its room affinity (:mod:`dgn_ros.core.room_types`: the natural log of how much
    #: likelier the goal's kind of room is there, judged by the room types of the IKG
    #: instances within ``frontier_room_radius_m`` of it, than with nothing seen), when that
    #: is positive: a kitchen's frontiers before a bedroom's for a fridge. Another kind of
    #: room counts as nothing seen, not as farther: the doorway out of it stands beside its
    #: objects too. Needs an EKG file with room-type counts (``dgn-build-ekg`` writes
    #: them). 0: off; tried at stop 33 on dev-D and not adopted (1.5 m: +0.2 ± 1.3 SPL over
    #: 409 episodes, paired; 3 m: +0.1 ± 1.8 over the first 258; docs/results.md).
    frontier_room_weight_m: float = field(default=0.0, metadata=value_range(0.0))
    frontier_room_radius_m: float = field(default=2.0, metadata=value_range(0.0, lo_open=True))
    #: Seed of the random prompts of the w/o-EKG ablation.
    random_seed: int = 0


@dataclass
class PlanningConfig:
    """A* on the grid and action compilation (Sec. III-C)."""

    robot_radius_m: float = field(default=0.2, metadata=value_range(0.0, 5.0))
    #: Plan to any free cell within this distance of an instance (objects are obstacles).
    #: For the goal a way to a cell a grid cell inside decision.success_radius_m, or at
    #: narrow_passage_radius_m, is taken instead when it is 1 m shorter (Navigator.plan).
    approach_radius_m: float = field(default=0.8, metadata=value_range(0.0, lo_open=True))
    #: When nothing is free within the approach radius, widen it up to this.
    max_approach_radius_m: float = field(default=2.0, metadata=value_range(0.0, lo_open=True))
    #: Once no frontier is reachable (before the coverage search and the best guess),
    #: obstacles are inflated by this instead of robot_radius_m until the next exploration
    #: target is reached: the map's noise, or furniture beside a doorway, can narrow it shut
    #: and seal the rest of the house off (>= robot_radius_m: off). The goal's approach
    #: tries it too (an object at the back of a counter, beside a table).
    narrow_passage_radius_m: float = field(default=0.1, metadata=value_range(0.0, 5.0))
    #: A sub-target that is not the goal (a frontier, an object of another category) whose
    #: path is longer than this times the straight line (plus 2 m) is given up like an
    #: unreachable one: the walls A* could not see yet make it a tour of the house (0: off;
    #: below 1 most sub-targets would be given up). 2 rather than 3 (with
    #: candidate_detour_ratio): SPL 55.1 -> 56.2 on dev and 53.7 -> 53.9 on dev-C, one
    #: success fewer in their 255 episodes (docs/results.md, stop 27).
    max_detour_ratio: float = field(default=2.0, metadata=value_range(0.0))
    #: The same bound for an instance of the goal's category not confirmed as the goal (0:
    #: none, it is driven to however far round). One given up this way is marked visited,
    #: not unreachable: the goal tests and the best guess still consider it. Like one looked
    #: at and not confirmed, it leaves the correlated objects beside it out of Eq. 5's
    #: candidates (decision.rejected_goal_radius_m): they stand behind the same detour.
    candidate_detour_ratio: float = field(default=2.0, metadata=value_range(0.0))
    #: The cells the robot's centre has driven through are never blocked by the inflation
    #: (occupied cells stay blocked): the robot stood there, so it fits. Obstacle cells mapped
    #: later beside a passage inflated it shut behind the robot: a path back through it was
    #: cut short as blocked, the frontiers beyond it were dropped as unreachable, and the
    #: robot turned to other targets (False: the inflation alone, as before).
    clear_travelled_path: bool = True
    #: Treat never-observed cells as blocked (pessimistic) instead of free (optimistic).
    unknown_is_blocked: bool = False
    move_step_m: float = field(default=0.25, metadata=value_range(0.01, 5.0))
    rotate_step_deg: float = field(default=90.0, metadata=value_range(1.0, 180.0))
    #: Use MoveLeft/MoveRight for sideways corrections (the robot still turns to face the
    #: path 1 m ahead); False: turn instead.
    allow_strafe: bool = True
    #: Upper bound on the actions compiled from one path.
    max_actions: int = field(default=400, metadata=value_range(1))
    #: A Done permitted at the goal's approach point with the robot beyond
    #: decision.success_radius_m of the goal (of its footprint with
    #: decision.goal_by_footprint, else of its node: the moves ended off the planned cell,
    #: or the last one bumped): first up to this many moves, searched on the places the
    #: actions reach, to 0.1 m inside that radius; back where they set off if one bumps, and
    #: tried again round the bump, 3 times per goal node; the last search of each goes
    #: through the edges of the bump marks (0: off; Navigator._goal_hop). On
    #: since stop 36, with the footprint: its approach ends nearer the radius than the
    #: centre's did.
    goal_hop_max_moves: int = field(default=4, metadata=value_range(0, 20))
    #: At a Done within the success radius of the goal, up to this many moves to 0.1 m inside
    #: it of the goal's look-alike copies near it as well, once per goal (the hedge hop,
    #: Navigator._hedge_hop, stop 40; 0: off). 6 rather than goal_hop_max_moves' 4 (stop 42):
    #: round a table the place near two chairs is often five moves off.
    hedge_hop_max_moves: int = field(default=6, metadata=value_range(0, 20))
    #: On the way to a confirmed goal node with no other goal-category node near it
    #: (Navigator._near_enough_to_stop), decide again (and say Done there) as soon as the
    #: robot stands this near it (its footprint with decision.goal_by_footprint), instead of
    #: driving on to the end of the approach ring's path (0: off, the path is driven to its
    #: end; stop 44). The ring is approach_radius_m, and the path crosses the success
    #: radius a move or two before it ends (dev-D's successes drove 66 m within 1 m of
    #: their targets before their Dones, the hedge hops' moves included).
    goal_stop_within_m: float = field(default=0.9, metadata=value_range(0.0))


@dataclass
class NavigatorConfig:
    """Ablation switches of Table III, and the look-around scans."""

    #: False: random prompts instead of P(c_i | c_target) ("w/o EKG").
    use_ekg: bool = True
    #: False: no memory, only the instances of the latest frame ("w/o IKG").
    use_ikg: bool = True
    #: False: the EKG prompts nothing - P(c_i | c_target) is 0 for every other category, so
    #: Eq. 5's candidates are the goal-category instances alone and the rest of the search is
    #: the frontiers' ("w/o prompts"). Random prompts (``use_ekg: false``) measure what wrong
    #: knowledge costs; this measures what the EKG's knowledge earns over none.
    use_prompts: bool = True
    #: Turn on the spot through a full circle before the first decision of a goal, so that
    #: the first decision sees everything around the start (turning adds no path length).
    scan_at_start: bool = True
    #: The same scan on reaching each exploration (frontier) target.
    scan_at_frontier: bool = False
    #: On reaching an exploration target, turn toward the heading (left, right or behind with
    #: 90-degree turns) whose view holds the most unknown map cells before deciding, when it
    #: holds at least this many (0: off; counted along 32 rays to the map's ``max_range_m``,
    #: OccupancyGrid.unknown_in_view). The camera sees only ahead: a room beside the frontier
    #: reached stayed unseen, and the next frontier chosen led away from it.
    look_at_unknown_cells: int = field(default=300, metadata=value_range(0))
    #: A path to an instance (not the goal) cut short - blocked by what the map showed on
    #: the way, or the robot off its expected pose - is planned again to the same instance
    #: instead of deciding again; False: Eq. 5 decides again each time.
    keep_instance_target: bool = True
    #: An exploration target given up (no path, a detour, or bumped into) keeps the frontier
    #: and coverage cells near it out of the choice only while the robot stays within this
    #: many metres of where it gave up: a detour from one place is the way on from another
    #: (0: given up for the rest of the goal).
    retry_given_up_beyond_m: float = field(default=3.0, metadata=value_range(0.0))
    #: Before the first Done of a goal whose place test can run (the goal image's depth),
    #: turn through a full circle at the goal and decide again: the place test needs the
    #: copies to compare, and a chair seen first was confirmed before the one beside it,
    #: the goal, had come into view (turning adds no path length).
    look_before_done: bool = True


@dataclass
class DGNConfig:
    """The whole core configuration; ``load_config()`` returns the shipped defaults."""

    ekg: EKGConfig = field(default_factory=EKGConfig)
    ikg: IKGConfig = field(default_factory=IKGConfig)
    matching: MatchingConfig = field(default_factory=MatchingConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    decision: DecisionConfig = field(default_factory=DecisionConfig)
    planning: PlanningConfig = field(default_factory=PlanningConfig)
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)

    def ekg_path(self) -> Path:
        """The EKG file named by ``ekg.path``, resolved against the config folder."""
        p = Path(os.path.expanduser(self.ekg.path))
        return p if p.is_absolute() else config_dir() / p

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def default_config_path() -> Path:
    return config_dir() / DEFAULT_CONFIG_NAME


def load_config(path: str | os.PathLike | None = None,
                overrides: dict[str, Any] | None = None) -> DGNConfig:
    """Load and validate a config file (default ``config/dgn.yaml``), then apply overrides.

    ``overrides`` is a nested dict (``{"decision": {"tau": 0.2}}``) or flat dotted keys
    (``{"decision.tau": 0.2}``); it is validated like the file. A missing key keeps its default.
    """
    path = Path(path) if path is not None else default_config_path()
    source = str(path)
    data = read_yaml_mapping(path, ConfigError, "config file")
    merged = deep_merge(data, nest_dotted(overrides or {}, source="overrides"))
    return config_from_dict(merged, source=source)


def config_from_dict(data: dict[str, Any], source: str = "<dict>") -> DGNConfig:
    """Build a :class:`DGNConfig` from a nested dict, validating every key."""
    cfg = build_section(DGNConfig, data, prefix="", source=source)
    _cross_checks(cfg, source)
    return cfg


def nest_dotted(flat: dict[str, Any], source: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        if not isinstance(key, str):
            raise ConfigError(f"{source}: key {key!r} is not a string")
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{source}: {key} conflicts with another override")
        if isinstance(value, dict) and isinstance(node.get(parts[-1]), dict):
            node[parts[-1]] = deep_merge(node[parts[-1]], value)
        else:
            node[parts[-1]] = value
    return out


def deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def build_section(cls: type, data: Any, prefix: str, source: str) -> Any:
    where = prefix.rstrip(".") or "<top level>"
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {where} must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(map(str, data)) - set(fields))
    if unknown:
        raise ConfigError(f"{source}: unknown key {prefix}{unknown[0]} "
                          f"(known: {', '.join(sorted(fields))})")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        hint = hints[name]
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(hint):
            kwargs[name] = build_section(hint, value, prefix=f"{key}.", source=source)
        else:
            kwargs[name] = _check_value(hint, value, key, source, fields[name].metadata)
    return cls(**kwargs)


def _check_value(hint: Any, value: Any, key: str, source: str, meta: Any) -> Any:
    origin = typing.get_origin(hint)
    if origin is Literal:
        choices = typing.get_args(hint)
        if value not in choices:
            raise ConfigError(f"{source}: {key} must be one of {list(choices)}, got {value!r}")
        return value
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ConfigError(f"{source}: {key} must be a list, got {type(value).__name__}")
        return [_check_value(item, v, f"{key}[{i}]", source, {}) for i, v in enumerate(value)]
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _check_value(inner, value, key, source, meta)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: {key} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: {key} must be an integer, got {value!r}")
        _check_range(float(value), key, source, meta)
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: {key} must be a number, got {value!r}")
        value = float(value)
        if math.isnan(value):
            raise ConfigError(f"{source}: {key} must not be NaN")
        _check_range(value, key, source, meta)
        return value
    if hint is str:
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{source}: {key} must be a non-empty string, got {value!r}")
        return value
    raise ConfigError(f"{source}: {key} has an unsupported type {hint!r}")  # pragma: no cover


def _check_range(value: float, key: str, source: str, meta: Any) -> None:
    if not meta:
        return
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
        op = ">" if meta.get("lo_open") else ">="
        raise ConfigError(f"{source}: {key} = {value} out of range: must be {op} {lo}")
    if hi is not None and (value > hi or (meta.get("hi_open") and value == hi)):
        op = "<" if meta.get("hi_open") else "<="
        raise ConfigError(f"{source}: {key} = {value} out of range: must be {op} {hi}")


def _cross_checks(cfg: DGNConfig, source: str) -> None:
    g = cfg.grid
    if g.obstacle_max_height_m <= g.obstacle_min_height_m:
        raise ConfigError(f"{source}: grid.obstacle_max_height_m must exceed "
                          f"grid.obstacle_min_height_m")
    p = cfg.planning
    if p.max_approach_radius_m < p.approach_radius_m:
        raise ConfigError(f"{source}: planning.max_approach_radius_m must be >= "
                          f"planning.approach_radius_m")
