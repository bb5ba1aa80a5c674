"""The DGN facade: one object that the simulator harness and the ROS decision node both drive.

Loop: ``observe`` (fuse detections into the IKG and depth into the grid) -> ``decide`` (the
decision rule, Sec. III-B) -> ``plan`` (A* + action compilation, Sec. III-C). ``step`` wraps the
loop for a discrete-action agent and re-plans only when the sub-target is reached, the path
became blocked, an action did not have its expected effect, or the goal was just recognised -
"a new navigation decision is made only after the robot reaches an accessible point around the
target".

Ablations (Table III): ``use_ekg=False`` replaces P(c_i | c_target) with random prompts (one
uniform random number per category and episode); ``use_ikg=False`` forgets every frame, so the
decision sees only the instances in view and picks the most correlated one; ``use_prompts=False``
(not in the paper) asks the EKG nothing, so Eq. 5 weighs the goal-category instances alone.

Look-around scans (``navigator.scan_at_start`` / ``scan_at_frontier``): the camera sees one
90-degree sector, so the robot turns on the spot through a full circle before the first decision
of a goal (and, optionally, on reaching each frontier) - a goal standing behind the start was
otherwise found only after a long detour. Turning adds no path length (SPL counts metres), only
steps; a scan ends early as soon as the goal is recognised. A full scan at every frontier costs
too many steps; ``navigator.look_at_unknown_cells`` instead turns, on reaching a frontier,
toward the one side whose view holds the most unknown map cells (a room beside the frontier
that the robot drove past facing elsewhere), when that side holds enough of them.

The place test (``decision.goal_geometry_margin``, :mod:`dgn_ros.core.goal_geometry`): a goal
given with its depth image is laid flat once, at the first frame, with this camera's height and
tilt; each confirmed look-alike goal node's place is then scored against the map
(``DecisionContext.goal_fit``, cached until the node moves or the map grows). Before the first
Done of such a goal the robot turns through a full circle at it (``navigator.look_before_done``;
this scan is not cut short by the goal in sight): a copy seen alone has nothing to be compared
with, and the goal often stands beside it. A goal node confirmed only because it is the one
goal-category node seen (``decision.goal_min_surround_sole``) gets the same look before its
Done, with or without the place test, and does not cut a scan short: a second instance in view
withdraws it.

A doorway closed on the map at the robot's inflation (furniture beside it, the map's noise) is
planned through at ``planning.narrow_passage_radius_m`` once no frontier is reachable, before
the coverage search of the rooms already seen, until the next exploration target is reached.
A passage the robot has driven through is never closed by the inflation
(``planning.clear_travelled_path``): its occupied cells alone block it.

The goal is approached by the shortest of a few ways (:meth:`Navigator._goal_approach`): the
first approach ring reached, or a ring within the success radius, at the robot's inflation or
the narrow one, when that is ``GOAL_APPROACH_SAVING_M`` shorter. The rings are round the
goal's footprint where it has one (``decision.goal_by_footprint``, :mod:`dgn_ros.core.footprint`),
else round its centre.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from dgn_ros.core.actions import (apply_action, compile_actions, lattice_moves_within,
                                  path_to_poses)
from dgn_ros.core.appearance import appearance_similarity
from dgn_ros.core.astar import astar
from dgn_ros.core.config import DGNConfig
from dgn_ros.core.decision import (Decision, DecisionContext, DecisionRule, GoalDescription,
                                   goal_distance, goal_look_alikes, goal_match_degrees,
                                   goal_surround_bar, make_rule, preempting_goal)
from dgn_ros.core.ekg import ExternalKnowledgeGraph
from dgn_ros.core.footprint import distance_field, distance_to_footprint
from dgn_ros.core.goal_geometry import (GoalScan, MapLayers, context_anchors, context_share,
                                        goal_scan, scan_fit)
from dgn_ros.core.ikg import IKGFormatError, InternalKnowledgeGraph
from dgn_ros.core.matching import KeypointMatcher, MutualNearestNeighbourMatcher
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.occupancy import OccupancyGrid, path_distances, reachable_from
from dgn_ros.core.room_types import affinity_from_posterior, posterior_from_log
from dgn_ros.core.vocabulary import coco_to_thor


_MOVES = frozenset({"MoveAhead", "MoveLeft", "MoveRight", "MoveBack"})
#: moves in a row that hit something unseen before the navigator gives up the target
_MAX_BUMPS = 3
#: a goal node's place fit is recomputed when the map's known cells grew by this fraction
#: (or when the node moved)
_GOAL_FIT_MAP_GROWTH = 0.01


@dataclass
class PlannedPath:
    """A path to a decision's target: grid cells, follower poses, discrete actions, metres."""

    cells: list[tuple[int, int]]
    poses: list[tuple[float, float, float]]
    actions: list[str]
    length: float
    decision: Decision
    goal_xy: tuple[float, float] = (0.0, 0.0)   # the reached cell (the approach point)
    inflation_m: float | None = None   # obstacles were inflated by this (None: the default)
    #: the pose a goal hop (Navigator._goal_hop) set off from; None for every other plan
    hop_from: tuple[float, float, float] | None = None
    #: a goal hop planned through the edges of the bump marks (Navigator._free_beside_bumps)
    beside_bumps: bool = False


#: goal hops (Navigator._goal_hop) tried per goal node, each from where the first set off
GOAL_HOP_TRIES = 3

#: a goal hop (Navigator._goal_hop) ends this much inside decision.success_radius_m of the
#: goal node: a node stands within about a tenth of a metre of a small goal's footprint
GOAL_HOP_MARGIN_M = 0.1

#: ... or, when no place that far inside is within reach, this much inside it of the goal's
#: footprint (``decision.goal_by_footprint``): its points lie on the object, so a place this
#: near them is as near the object (the margin is for depth noise of a few centimetres)
GOAL_HOP_FOOTPRINT_MARGIN_M = 0.03

#: metres a wider or thinner way to the goal must save to be taken (see Navigator._goal_approach)
GOAL_APPROACH_SAVING_M = 1.0

#: the look-alike copies of the goal node a hedge hop tries to stand near too, at most
#: (Navigator._hedge_hop: each set of them is one search of the action lattice)
GOAL_HEDGE_MAX_COPIES = 3

#: metres a sub-target's path may run beyond ``max_detour_ratio`` times the straight line
#: (a short hop round a table is no detour)
DETOUR_SLACK_M = 2.0


@dataclass
class _StepState:
    queue: list[str] = field(default_factory=list)
    expected_pose: tuple[float, float, float] | None = None
    plan: PlannedPath | None = None
    idle_turns: int = 0
    last_action: str | None = None
    last_pose: tuple[float, float, float] | None = None
    scan_turns: int = 0   # turns of a look-around scan still to come
    scan_action: str = "RotateLeft"   # ... and their direction
    scan_past_goal: bool = False   # ... not cut short by a goal in sight (the look before Done)
    steps: int = 0        # actions returned since set_goal
    bumps: int = 0        # moves in a row that left the robot where it stood


#: The look before Done redirects the robot only to a copy this near the goal node it was made
#: for: copies round one table (dev-B's stood 1.1 to 3.2 m from the goal chair).
_LOOK_BEFORE_DONE_RADIUS_M = 3.5

#: A robot that stopped beyond success_radius_m of the goal at the end of its approach path
#: approaches once more when the path from there is at most this many moves: the moves end
#: up to half a step off the planned cell. A longer one is a way round a large goal that the
#: robot may well stand within 1 m of already (dev-C's dev-57-0, a bed: 1.18 m from its
#: node, 0.42 m from its side; the way round cost 1.5 m).
REAPPROACH_MAX_STEPS = 2

#: ... and when the goal image shows a small goal (its visible part spreads at most
#: SMALL_GOAL_EXTENT_M), a way of up to this many metres: a small goal's node lies within a
#: few tenths of a metre of all of it, so a robot beyond success_radius_m of the node is
#: seldom within it of the goal, and a Done there fails (dev-C's dev-32-0: a teddy bear on a
#: bed, the approach made at the narrow inflation ended 1.13 m from the node, 1.12 m from the
#: bear; the way back in was 1.85 m).
REAPPROACH_SMALL_GOAL_MAX_M = 3.0
SMALL_GOAL_EXTENT_M = 0.5


def _first_ring(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                radii: np.ndarray, res: float, footprint_field: np.ndarray | None = None
                ) -> tuple[list, float, float] | None:
    """``(path, cost in cells, radius)`` of A* to the first of the rings ``radii`` (metres)
    around ``goal`` that can be reached; None when none can. With ``footprint_field`` (each
    cell's distance in metres to the goal's footprint points, :func:`distance_field`) the
    rings are round the footprint, as
    :meth:`InternalKnowledgeGraph.distance_to_instance` measures it."""
    cells = None if footprint_field is None else footprint_field / res
    for r in radii:
        path, cost = astar(blocked, start, goal, goal_radius=float(r) / res,
                           goal_distance=cells)
        if path is not None:
            return path, cost, float(r)
    return None


def check_ekg_for_config(config: DGNConfig, ekg: ExternalKnowledgeGraph,
                         where: str = "the EKG") -> None:
    """ValueError when ``config`` needs what ``ekg`` lacks: room-type counts for
    ``decision.frontier_room_weight_m`` (an EKG file written before they were)."""
    if config.decision.frontier_room_weight_m > 0 and ekg.room_types is None:
        raise ValueError(f"decision.frontier_room_weight_m needs an EKG file with room-type "
                         f"counts ('room_types'); {where} has none: rebuild it with "
                         f"dgn-build-ekg, or set the weight to 0")


class Navigator:
    """DGN on top of the core modules (see the module docstring)."""

    def __init__(self, config: DGNConfig, ekg: ExternalKnowledgeGraph,
                 matcher: KeypointMatcher | None = None, rule: DecisionRule | None = None):
        self.cfg = config
        self.ekg = ekg
        self.matcher = matcher or MutualNearestNeighbourMatcher(config.matching.ratio)
        self.rule = rule or make_rule(config.decision.rule)
        self.use_ekg = config.navigator.use_ekg
        self.use_prompts = config.navigator.use_prompts
        self.use_ikg = config.navigator.use_ikg
        check_ekg_for_config(config, ekg)
        self._episode = 0
        self.goal: GoalDescription | None = None
        self.max_steps: int | None = None
        self.reset()

    # ---- episode --------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the map and the IKG (a new episode / environment); the EKG is kept."""
        self.ikg = InternalKnowledgeGraph(self.ekg.categories, self.cfg.ikg, self.matcher)
        self.grid: OccupancyGrid | None = None
        self._blocked_cache: tuple[OccupancyGrid, tuple, np.ndarray] | None = None
        self.excluded: set[int] = set()
        self.explored_xy: list[tuple[float, float]] = []
        #: exploration targets given up, and where from (x, y, robot x, robot y): see
        #: _exploration_marks
        self.given_up_xy: list[tuple[float, float, float, float]] = []
        self.travelled_xy: list[tuple[float, float]] = []
        self._state = _StepState()
        self._goal_approach_xy: tuple[float, float] | None = None
        self._goal_approach_node: int | None = None   # the goal node that approach was for
        #: the goal node approached once more because the robot stopped beyond
        #: success_radius_m of it (see _reached)
        self._goal_reapproached: int | None = None
        #: hops on the action lattice made per goal node (see _goal_hop)
        self._goal_hops: dict[int, int] = {}
        self._hedged = False   # the hedge hop was made (this goal; see _hedge_hop)
        #: the moves that bumped (see _mark_bump): where each would have ended, and the map
        #: points its mark was put on
        self._bumped_moves: list[tuple[tuple[float, float], np.ndarray]] = []
        self._step_xy: tuple[float, float] | None = None   # where the last step was decided
        self._driven_m = 0.0   # metres between the poses the steps were decided at
        #: the instance sub-target being driven to: (node id, where the robot was when it was
        #: first planned to, _driven_m then); see _is_detour
        self._pursuit: tuple[int, tuple[float, float], float] | None = None
        self._narrow = False   # planning with narrow_passage_radius_m (see _step)
        self._looked_before_done = False   # the look-around before Done was made (this goal)
        #: the goal node's position the look before Done was made for, and its id, until the
        #: decision after it
        self._look_xy: tuple[float, float] | None = None
        self._look_node: int | None = None
        self._hfov: float | None = None   # the depth camera's horizontal field of view (rad)
        #: the goal image laid flat (goal_geometry), made from the first camera pose's mount
        self._goal_scan: GoalScan | None = None
        self._map_layers: MapLayers | None = None
        self._goal_fits: dict[int, tuple[float, int, tuple[float, float]]] = {}  # fit, known, xy
        self._goal_context_shares: dict[int, tuple[tuple, float | None]] = {}   # key, share
        self._episode += 1
        rng = np.random.default_rng([self.cfg.decision.random_seed, self._episode])
        self._random_prior = dict(zip(self.ekg.categories, rng.random(len(self.ekg.categories))))

    def resume_ikg(self, data: dict, where: str = "<IKG>") -> int:
        """Go on from an IKG built before, given in the IKG file format (on a robot that keeps
        its map: ikg_node's persistent graph at the start of a goal), so that the instances
        seen during earlier goals are candidates from the first decision. The map grid is not
        resumed: unknown cells are planned through (``planning.unknown_is_blocked`` false by
        default) and the obstacles are seen again on the way. Visited marks belong to earlier
        goals and are cleared. Returns the number of nodes; raises IKGFormatError for a graph
        that cannot be read or whose categories are not the EKG's."""
        ikg = InternalKnowledgeGraph.from_dict(data, self.cfg.ikg, self.matcher, where=where)
        if list(ikg.categories) != list(self.ekg.categories):
            raise IKGFormatError(f"{where}: the IKG's {len(ikg.categories)} categories are not "
                                 f"the EKG's {len(self.ekg.categories)}")
        for nid in ikg.node_ids:
            ikg.mark_visited(nid, False)
        self.ikg = ikg
        self.excluded = set()
        return len(ikg)

    def set_goal(self, goal: GoalDescription, max_steps: int | None = None) -> None:
        """The goal, and its step budget (None: unknown; the decision's
        ``guess_reserve_steps`` needs it)."""
        self.max_steps = max_steps
        cat = coco_to_thor(goal.category, set(self.ekg.categories)) or goal.category
        self.goal = dataclasses.replace(goal, category=cat)
        self._goal_scan = None
        self._goal_fits = {}
        self._goal_context_shares = {}
        self._state = _StepState()
        self._pursuit = None
        self._goal_approach_xy = None
        self._goal_approach_node = None
        self._goal_reapproached = None
        self._goal_hops = {}
        self._hedged = False
        self._narrow = False
        self._looked_before_done = False
        self._look_xy = None
        self._look_node = None
        if self.cfg.navigator.scan_at_start:
            self._state.scan_turns = self._full_circle_turns() - 1

    @property
    def activity(self) -> str:
        """What the action just returned is for, by the plan it follows: ``"goal"`` (the way
        to a goal-category instance, its hops included), ``"prompt"`` (to an instance of
        another category, Eq. 5's prompt), ``"explore"`` (to a frontier or, none left, a
        place not yet visited) or ``""`` (no plan: a turn on the spot, or Done). The
        evaluation sums the metres driven under each (``EpisodeResult.driven_m``): most of
        an SPL lost in a success is driven before the goal is in view, and this says on
        which part of the search."""
        plan = self._state.plan
        if plan is None:
            return ""
        if plan.decision.is_goal:
            return "goal"
        return {"instance": "prompt", "explore": "explore"}.get(plan.decision.kind, "")

    def prior(self, category: str) -> float:
        """P(category | goal category), or the random prompt of the w/o-EKG ablation; 0 for
        every category but the goal's without prompts (``navigator.use_prompts: false``)."""
        if self.goal is None:
            raise RuntimeError("set_goal() must be called before deciding")
        if not self.use_prompts and category != self.goal.category:
            return 0.0
        if not self.use_ekg:
            return float(self._random_prior.get(category, 0.0))
        return self.ekg.prob(category, self.goal.category)

    def finish_episode(self) -> list[str]:
        """Online EKG update from this episode's IKG (Sec. III-A.4); returns updated rows."""
        if not (self.cfg.ekg.online_update and self.use_ikg and self.use_ekg):
            return []
        self.ikg.refresh_edges(self.grid)
        return self.ekg.update_from_ikg(self.ikg, self.cfg.ekg.update_rate,
                                        self.cfg.ekg.neighbour_radius_m,
                                        self.cfg.ekg.smoothing)

    # ---- perception -----------------------------------------------------------------------

    def observe(self, observations: Sequence[InstanceObservation],
                depth_m: np.ndarray | None = None, K: np.ndarray | None = None,
                T_map_camera: np.ndarray | None = None,
                robot_pose_xyyaw: Sequence[float] | None = None,
                stamp: float = 0.0) -> list[int]:
        """Fuse one frame: depth into the grid (when given), detections into the IKG."""
        if robot_pose_xyyaw is not None and self.grid is None:
            self.grid = OccupancyGrid.around(float(robot_pose_xyyaw[0]),
                                             float(robot_pose_xyyaw[1]), self.cfg.grid)
        if depth_m is not None:
            if K is None or T_map_camera is None:
                raise ValueError("observe(): depth_m needs K and T_map_camera")
            if self.grid is None:
                T = np.asarray(T_map_camera, dtype=np.float64)
                self.grid = OccupancyGrid.around(T[0, 3], T[1, 3], self.cfg.grid)
            self.grid.integrate_depth(depth_m, K, T_map_camera)
            if robot_pose_xyyaw is not None:
                self._make_goal_scan(np.asarray(T_map_camera, np.float64),
                                     float(robot_pose_xyyaw[2]))
            k = np.asarray(K, dtype=np.float64).reshape(3, 3)
            self._hfov = 2.0 * math.atan2(0.5 * depth_m.shape[1], k[0, 0])
        known = set(self.ekg.categories)
        obs = []
        for ob in observations:
            cat = coco_to_thor(ob.category, known)
            if cat is None:
                continue  # no household counterpart: the EKG cannot use it
            if cat != ob.category:
                ob = dataclasses.replace(ob, category=cat)
            obs.append(ob)
        if not self.use_ikg:
            self.ikg = InternalKnowledgeGraph(self.ekg.categories, self.cfg.ikg, self.matcher)
            self.excluded = set()
        robot_xy = None if robot_pose_xyyaw is None else robot_pose_xyyaw[:2]
        return self.ikg.add_observations(obs, self.grid, robot_xy, stamp)

    def _make_goal_scan(self, T_map_camera: np.ndarray, robot_yaw: float) -> None:
        """Lay the goal image flat once, with this camera's mount (height, tilt): the goal
        image is assumed taken by this camera."""
        goal = self.goal
        cfg = self.cfg.decision
        if goal is None or goal.geometry is None or self._goal_scan is not None or \
                (cfg.goal_geometry_margin <= 0 and cfg.goal_min_context <= 0):
            return
        c, s = math.cos(-robot_yaw), math.sin(-robot_yaw)
        R_mount = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ T_map_camera[:3, :3]
        scan = goal_scan(goal.geometry, R_mount, float(T_map_camera[2, 3]), self.cfg.grid)
        empty = GoalScan(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(2))
        self._goal_scan = scan if scan is not None else empty

    def _goal_fit_function(self) -> Callable[[int], float] | None:
        """node id -> :func:`scan_fit` of the goal scan round it, kept until the node moves
        or the map's known cells grow by ``_GOAL_FIT_MAP_GROWTH`` (a fit costs tens of ms; a
        robot that stands or drives through mapped rooms changes little)."""
        scan, cfg = self._goal_scan, self.cfg.decision
        if scan is None or self.grid is None or scan.size < cfg.goal_geometry_min_cells or \
                scan.target_extent_m > cfg.goal_geometry_max_goal_m:
            return None

        def fit(nid: int) -> float:
            xy = tuple(float(v) for v in self.ikg.node(nid)["position"][:2])
            layers = self._map_layers
            fresh = layers is not None and layers.grid is self.grid and \
                layers.version == self.grid.version
            known = layers.known_cells if fresh else int(self.grid.observed.sum())
            kept = self._goal_fits.get(nid)
            if kept is not None and known < kept[1] * (1.0 + _GOAL_FIT_MAP_GROWTH) and \
                    math.dist(kept[2], xy) < 0.1:
                return kept[0]
            if not fresh:   # the distance transform only when a fit is due
                self._map_layers = MapLayers(self.grid)
            value = scan_fit(self._map_layers, scan, xy)
            self._goal_fits[nid] = (value, known, xy)
            return value

        return fit

    def _goal_context_function(self) -> Callable[[int], float | None] | None:
        """node id -> :func:`context_share` of the goal image's other objects round it, for
        the context test (``decision.goal_min_context``); None when the test is off, the goal
        image shows fewer than ``goal_context_min_objects`` other objects, or the goal spans
        more than ``goal_geometry_max_goal_m`` in it (a bed's node is not where the goal
        image's part of it is, so its company is not where the image shows it). The map's
        observed cells say where the robot has looked. A share is kept until the node or one
        of its anchors (the IKG nodes of the categories the goal image shows) moves, a node
        joins, or the map changes."""
        scan, cfg = self._goal_scan, self.cfg.decision
        if cfg.goal_min_context <= 0 or scan is None or \
                len(scan.context_categories) < cfg.goal_context_min_objects or \
                scan.target_extent_m > cfg.goal_geometry_max_goal_m:
            return None
        wanted = set(scan.context_categories)

        def share(nid: int) -> float | None:
            grid = self.grid
            if grid is None:
                return None     # nothing seen yet: nothing to judge by
            xy = tuple(float(v) for v in self.ikg.node(nid)["position"][:2])
            anchors = context_anchors(scan, (
                (data["category"], data["position"])
                for other, data in self.ikg.graph.nodes(data=True)
                if other != nid and data["category"] in wanted))
            key = (xy, anchors.xy.tobytes(), id(grid), grid.version)
            kept = self._goal_context_shares.get(nid)
            if kept is not None and kept[0] == key:
                return kept[1]
            value = context_share(scan, anchors, xy, grid.seen,
                                  sigma_m=cfg.goal_context_sigma_m)
            self._goal_context_shares[nid] = (key, value)
            return value

        return share

    def goal_room_types(self) -> np.ndarray | None:
        """q(t), the goal's room type (:mod:`dgn_ros.core.room_types`): naive Bayes over the
        goal category and the goal image's other objects (once the goal image is laid flat);
        None without room-type counts."""
        rt = self.ekg.room_types
        if rt is None or self.goal is None:
            return None
        scan = self._goal_scan
        return rt.posterior((self.goal.category,) +
                            (scan.context_categories if scan is not None else ()))

    def _room_affinity_function(self) -> Callable[[tuple[float, float]], float] | None:
        """(x, y) -> the room affinity of the IKG instances within ``frontier_room_radius_m``
        (0 with none); None when ``decision.frontier_room_weight_m`` is off or in the w/o-EKG
        ablation (the room types are the EKG's knowledge)."""
        cfg = self.cfg.decision
        rt = self.ekg.room_types
        if cfg.frontier_room_weight_m <= 0 or rt is None or not self.use_ekg:
            return None
        r = cfg.frontier_room_radius_m
        made: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []   # on first use: most
        # contexts (the goal-in-sight checks between decisions) never ask

        def affinity(xy: tuple[float, float]) -> float:
            if not made:
                nodes = [(data["category"], data["position"])
                         for _, data in self.ikg.graph.nodes(data=True)]
                logs = np.array([rt.log_distribution(c) for c, _ in nodes]).reshape(
                    len(nodes), len(rt.types))
                at = np.array([[float(p[0]), float(p[1])] for _, p in nodes]).reshape(-1, 2)
                made.append((self.goal_room_types(), logs, at))
            q, logs, at = made[0]
            near = np.hypot(at[:, 0] - xy[0], at[:, 1] - xy[1]) <= r
            if q is None or not near.any():
                return 0.0
            return affinity_from_posterior(posterior_from_log(logs[near].sum(axis=0)), q)

        return affinity

    # ---- decision + planning --------------------------------------------------------------

    def decide(self, robot_pose: Sequence[float]) -> Decision:
        """The decision rule's choice from ``robot_pose`` (Sec. III-B)."""
        return self.rule.decide(self._context(robot_pose))

    def goal_in_sight(self, robot_pose: Sequence[float]) -> Decision | None:
        """The goal decision that would cut the current plan short (a confirmed goal, or the
        best guess once the budget is nearly spent), without running the whole rule."""
        return preempting_goal(self._context(robot_pose))

    def _context(self, robot_pose: Sequence[float]) -> DecisionContext:
        if self.goal is None:
            raise RuntimeError("set_goal() must be called before decide()")
        xy = (float(robot_pose[0]), float(robot_pose[1]))

        def reachable() -> np.ndarray | None:
            if self.grid is None:
                return None
            return reachable_from(self._blocked(xy), self.grid.world_to_cell(*xy))

        def driving_distances(ends: np.ndarray) -> np.ndarray | None:
            if self.grid is None:
                return None
            cell = self.grid.world_to_cell(*xy)
            if not self.grid.in_bounds(*cell):
                return None
            return path_distances(self._blocked(xy), cell, ends) * self.grid.resolution

        return DecisionContext(self.ikg, self.goal, self.prior, xy, self.grid,
                               self.cfg.decision, self.matcher, self._at_goal_approach(xy),
                               self._goal_approach_node,
                               frozenset(self.excluded), self._exploration_marks(xy), reachable,
                               max(self.cfg.planning.robot_radius_m, self.grid.resolution)
                               / self.grid.resolution if self.grid is not None else 2.0,
                               steps_left=None if self.max_steps is None
                               else self.max_steps - self._state.steps,
                               path_distances=driving_distances
                               if self.cfg.decision.frontier_distance == "driving" else None,
                               travelled_xy=tuple(self.travelled_xy),
                               unknown_in_view=self._most_unknown_in_view(robot_pose)
                               if self.cfg.decision.frontier_gain_weight_m > 0 else None,
                               goal_fit=self._goal_fit_function(),
                               goal_context=self._goal_context_function(),
                               room_affinity=self._room_affinity_function(),
                               can_narrow=self._can_narrow(),
                               goal_pursued=self._goal_pursued())

    def _goal_pursued(self) -> int | None:
        """The goal node the current plan goes to (``DecisionContext.goal_pursued``)."""
        plan = self._state.plan
        return plan.decision.node_id if plan is not None and plan.decision.is_goal else None

    def _can_narrow(self) -> bool:
        """Planning could still switch to ``narrow_passage_radius_m`` (see :meth:`_step`)."""
        p = self.cfg.planning
        return (not self._narrow and self.grid is not None
                and p.narrow_passage_radius_m < p.robot_radius_m)

    def _most_unknown_in_view(self, robot_pose: Sequence[float]
                              ) -> Callable[[tuple[float, float]], int] | None:
        """(x, y) -> the most unknown cells a view from there shows, over the headings the
        robot can face (its own plus multiples of the rotation step). None without a grid or
        before the first depth image gave the field of view."""
        if self.grid is None or self._hfov is None:
            return None
        grid, hfov, rng = self.grid, self._hfov, self.cfg.grid.max_range_m
        step = math.radians(self.cfg.planning.rotate_step_deg)
        headings = [float(robot_pose[2]) + k * step for k in range(self._full_circle_turns())]
        occupied: list[np.ndarray] = []   # computed on first use: most contexts never ask

        def most(xy: tuple[float, float]) -> int:
            if not occupied:
                occupied.append(grid.occupied())
            return max(grid.unknown_in_view(xy, h, hfov, rng, occupied=occupied[0])
                       for h in headings)
        return most

    def _blocked(self, around_xy: tuple[float, float] | None = None,
                 inflation_m: float | None = None) -> np.ndarray:
        """Cells the robot may not enter: obstacles inflated by the robot radius.

        With ``around_xy`` (the robot's position) the inflated-but-not-occupied cells within
        ``robot_radius_m + resolution`` of it are cleared: the robot physically stands there,
        so the inflation around it is over-conservative. Without this, a robot that ends up
        within a radius of an obstacle (a bump, a tight doorway, 0.1 m discretisation) sits
        in a pocket of blocked cells from which A* finds no path, every target is declared
        unreachable and the episode ends in a premature Done. With
        ``planning.clear_travelled_path`` the same holds along the robot's whole path so far
        (:meth:`_travelled_cells`): where it drove, it fits.
        """
        assert self.grid is not None
        # one step asks for this up to four times (path check, frontier reachability, A*):
        # the map has not changed in between unless its version moved
        radius = self._inflation_m() if inflation_m is None else inflation_m
        key = (self.grid.version, radius, None if around_xy is None else
               (float(around_xy[0]), float(around_xy[1])), len(self.travelled_xy))
        cached = self._blocked_cache
        if cached is not None and cached[0] is self.grid and cached[1] == key:
            return cached[2]
        blocked = self._compute_blocked(around_xy, radius)
        blocked.flags.writeable = False  # shared by the callers of this step
        self._blocked_cache = (self.grid, key, blocked)
        return blocked

    def _inflation_m(self) -> float:
        return self._thin_inflation_m() if self._narrow else self.cfg.planning.robot_radius_m

    def _thin_inflation_m(self) -> float:
        """The inflation of a narrowed doorway or of the goal's last approach."""
        p = self.cfg.planning
        return min(p.robot_radius_m, p.narrow_passage_radius_m)

    def _compute_blocked(self, around_xy: tuple[float, float] | None,
                         radius: float) -> np.ndarray:
        p = self.cfg.planning
        blocked = self.grid.inflated(radius, p.unknown_is_blocked)
        if around_xy is not None:
            res = self.grid.resolution
            r, c = self.grid.world_to_cell(float(around_xy[0]), float(around_xy[1]))
            k = int(math.ceil((radius + res) / res))
            r0, r1 = max(r - k, 0), min(r + k + 1, blocked.shape[0])
            c0, c1 = max(c - k, 0), min(c + k + 1, blocked.shape[1])
            if r0 < r1 and c0 < c1:
                rr, cc = np.mgrid[r0:r1, c0:c1]
                near = np.hypot(rr - r, cc - c) * res <= radius + res
                occ = self.grid.occupied()[r0:r1, c0:c1]
                blocked[r0:r1, c0:c1] &= ~(near & ~occ)
        if p.clear_travelled_path and self.travelled_xy:
            blocked &= ~(self._travelled_cells() & ~self.grid.occupied())
        return blocked

    def _travelled_cells(self) -> np.ndarray:
        """The cells on the polyline through the robot's travelled positions, 4-connected
        (A* steps diagonally only between two free orthogonal cells)."""
        import cv2

        assert self.grid is not None
        rc = self.grid.world_to_cells(np.array(self.travelled_xy, dtype=np.float64))
        mask = np.zeros(self.grid.shape, dtype=np.uint8)
        cv2.polylines(mask, [rc[:, ::-1].astype(np.int32).reshape(-1, 1, 2)], False, 1,
                      thickness=1, lineType=4)
        return mask.astype(bool)

    def plan(self, robot_pose: Sequence[float], decision: Decision) -> PlannedPath | None:
        """A* from the robot to the decision's target (any free cell within the approach
        radius for an instance); ``None`` when nothing reachable was found.

        The goal's path is the shortest of a few ways within ``success_radius_m`` of it
        (:meth:`_goal_approach`), at the robot's inflation or at ``narrow_passage_radius_m``.
        The plan keeps the inflation it was made with, and the check of its path on the way
        uses the same."""
        if decision.target_xy is None or decision.kind in ("done", "none"):
            return None
        p = self.cfg.planning
        x, y = float(robot_pose[0]), float(robot_pose[1])
        if self.grid is None:
            self.grid = OccupancyGrid.around(x, y, self.cfg.grid)
        tx, ty = decision.target_xy
        self.grid.ensure_contains(min(x, tx), min(y, ty), max(x, tx), max(y, ty))
        footprint = self._goal_footprint(decision)
        if footprint is not None:
            self.grid.ensure_contains(*footprint.min(axis=0), *footprint.max(axis=0))
        blocked = self._blocked((x, y))
        start = self.grid.world_to_cell(x, y)
        goal = self.grid.world_to_cell(tx, ty)
        res = self.grid.resolution
        if decision.kind == "instance":
            radii = np.arange(p.approach_radius_m, p.max_approach_radius_m + 1e-9, 0.5)
            if len(radii) == 0 or radii[-1] < p.max_approach_radius_m - 1e-9:
                radii = np.append(radii, p.max_approach_radius_m)
        else:
            radii = np.array([max(p.robot_radius_m, res)])
        field = None if footprint is None else distance_field(
            footprint, self.grid.origin, res, self.grid.shape, p.max_approach_radius_m + 0.5)
        found, inflation = _first_ring(blocked, start, goal, radii, res, field), None
        if decision.is_goal:
            found, inflation = self._goal_approach(found, blocked, start, goal, (x, y), field)
        if found is None:
            return None
        path, cost, _ = found
        xy = self.grid.cells_to_world(np.array(path))
        xy[0] = (x, y)
        actions = compile_actions(xy, robot_pose, p.move_step_m, p.rotate_step_deg,
                                  p.allow_strafe, max_actions=p.max_actions)
        return PlannedPath(list(path), path_to_poses(xy), actions, float(cost) * res, decision,
                           (float(xy[-1, 0]), float(xy[-1, 1])), inflation)

    def _goal_footprint(self, decision: Decision) -> np.ndarray | None:
        """The goal node's footprint points when the goal is measured by them
        (``decision.goal_by_footprint``) and it has some; None otherwise."""
        if not (decision.is_goal and self.cfg.decision.goal_by_footprint) or \
                decision.node_id is None or decision.node_id not in self.ikg.graph:
            return None
        fp = self.ikg.node(decision.node_id).get("footprint")
        return None if fp is None or not len(fp) else np.asarray(fp, np.float64)

    def _goal_rivals(self, decision: Decision, footprint: np.ndarray,
                     robot_pose: Sequence[float]) -> list[np.ndarray]:
        """The footprints of the look-alike copies
        (:func:`~dgn_ros.core.decision.goal_look_alikes`) of the goal node (its footprint
        ``footprint``) that stand near enough to it for a place within ``success_radius_m``
        of both (their nearest points at most twice the radius less a cell apart): the
        ``GOAL_HEDGE_MAX_COPIES`` whose places fit the goal image's layout best (the nearest
        without the place test)."""
        ctx = self._context(robot_pose)
        reach = 2.0 * (self.cfg.decision.success_radius_m - self.grid.resolution)
        near: list[tuple[float, np.ndarray]] = []
        for nid in goal_look_alikes(ctx):
            fp = self.ikg.node(nid).get("footprint")
            if nid == decision.node_id or fp is None or not len(fp):
                continue
            fp = np.asarray(fp, np.float64).reshape(-1, 2)
            gap = float(np.sqrt(((fp[:, None, :] - footprint[None, :, :]) ** 2
                                 ).sum(axis=2).min()))
            if gap <= reach:
                rank = -ctx.goal_fit(nid) if ctx.goal_fit is not None else gap
                near.append((rank, fp))
        near.sort(key=lambda g: g[0])
        return [fp for _, fp in near[:GOAL_HEDGE_MAX_COPIES]]

    def _goal_distance(self, node_id: int, xy: Sequence[float]) -> float:
        """How far ``xy`` is from goal node ``node_id`` for Done (decision.goal_distance)."""
        return goal_distance(self.ikg, self.cfg.decision, node_id, xy)

    def _goal_approach(self, found: tuple[list, float, float] | None, blocked: np.ndarray,
                       start: tuple[int, int], goal: tuple[int, int],
                       xy: tuple[float, float], field: np.ndarray | None = None
                       ) -> tuple[tuple[list, float, float] | None, float | None]:
        """The path to the goal: ``(path, cost in cells, ring)`` and its inflation (None:
        the default), from ``found`` (the first approach ring reached at the robot's
        inflation) and three more ways within ``success_radius_m``, in this order: the ring
        a cell inside the success radius at the robot's inflation, then the two rings at
        ``narrow_passage_radius_m``. A later way is taken when no way before it was found,
        or when it is ``GOAL_APPROACH_SAVING_M`` shorter than the best of them: each step of
        the order stands the robot farther from the goal or nearer to furniture (the narrow
        way first cost dev-16-0, a laptop at a table, bumps and a Done 1.17 m off).

        The first ring alone ignored the length: a remote at a coffee table's edge, 2 m from
        the robot, was reached through 17.8 m of driving round the table and back to points
        0.8 m off, while a point 0.9 m off beside the table was 1.4 m away at the narrow
        inflation (dev-C's dev-107-0: 1.8 m now). With no ring within the success radius at
        either inflation, ``found`` stands (a wider ring; the robot re-plans on arrival, see
        :meth:`_reached`). The knife at the back of a counter (dev-20-0) is the narrow way's
        other reason: beyond the inflated counter's edge the robot said Done 1.27 m away; at
        0.1 m it stopped 0.8 m away."""
        success = self.cfg.decision.success_radius_m
        res = self.grid.resolution
        best = found if found is not None and found[2] <= success + 1e-9 else None
        best_inflation: float | None = None
        thin = self._thin_inflation_m()
        thin_grid = self._blocked(xy, thin) if thin < self._inflation_m() else None
        ways = [(blocked, None, success - res),
                (thin_grid, thin, self.cfg.planning.approach_radius_m),
                (thin_grid, thin, success - res)]
        for grid, inflation, ring in ways:
            if grid is None or not 0 < ring <= success + 1e-9:
                continue
            way = _first_ring(grid, start, goal, np.array([ring]), res, field)
            if way is not None and (best is None or
                                    (way[1] - best[1]) * res < -GOAL_APPROACH_SAVING_M):
                best, best_inflation = way, inflation
        if best is None:
            return found, None
        return best, best_inflation

    # ---- discrete-action agent ------------------------------------------------------------

    def _is_detour(self, plan: PlannedPath, pose: tuple[float, float, float]) -> bool:
        """A path to a sub-target (a frontier, a coverage point, an object of another category
        than the goal's) longer than ``planning.max_detour_ratio`` times the straight line to
        its end, plus DETOUR_SLACK_M. A* plans through unknown space; as the map fills in,
        each re-plan to a target the walls hide goes round farther (dev-56-0: 3.9 m to a
        pillow 2 m away, then 10, 17, 31 and 61 m, the robot driving after it through the
        house). The goal itself is never given up this way; an instance of its category not
        confirmed yet only at ``planning.candidate_detour_ratio`` (0: never)."""
        ratio = self.cfg.planning.max_detour_ratio
        dec = plan.decision
        if dec.is_goal:
            return False
        if self._is_goal_candidate(dec):
            ratio = self.cfg.planning.candidate_detour_ratio
        if ratio <= 0:
            return False
        straight = math.hypot(plan.goal_xy[0] - pose[0], plan.goal_xy[1] - pose[1])
        if plan.length > ratio * straight + DETOUR_SLACK_M:
            return True
        # the same bound on the whole drive to an instance since it was first planned to:
        # each re-plan from farther round may pass the test above on its own (dev-26-1: a
        # pillow 2.65 m off when chosen, 4 m driven, then a 6 m re-plan from 4.65 m away)
        pursuit = self._pursuit
        if dec.node_id is None or pursuit is None or pursuit[0] != dec.node_id:
            return False
        origin, driven = pursuit[1], self._driven_m - pursuit[2]
        straight = math.hypot(plan.goal_xy[0] - origin[0], plan.goal_xy[1] - origin[1])
        return driven + plan.length > ratio * straight + DETOUR_SLACK_M

    def _is_goal_candidate(self, dec: Decision) -> bool:
        """A decision for an instance of the goal's category that is not (yet) the goal."""
        return (not dec.is_goal and dec.node_id is not None and dec.node_id in self.ikg.graph
                and self.goal is not None
                and self.ikg.node(dec.node_id)["category"] == self.goal.category)

    def _follow(self, plan: PlannedPath, pose: tuple[float, float, float]) -> None:
        """Drive ``plan`` from now on; a plan to another instance than the one being driven
        to starts a new pursuit (see _is_detour)."""
        st = self._state
        st.plan, st.queue = plan, list(plan.actions)
        nid = plan.decision.node_id
        if nid is None:
            self._pursuit = None
        elif self._pursuit is None or self._pursuit[0] != nid:
            self._pursuit = (nid, (pose[0], pose[1]), self._driven_m)

    def _path_blocked(self, plan: PlannedPath, robot_xy: tuple[float, float]) -> bool:
        blocked = self._blocked(robot_xy, plan.inflation_m)
        if plan.beside_bumps:
            blocked = self._without_bump_marks(blocked)
        cells = np.array(plan.cells[1:], dtype=np.int64).reshape(-1, 2)
        inside = ((cells[:, 0] >= 0) & (cells[:, 0] < blocked.shape[0]) &
                  (cells[:, 1] >= 0) & (cells[:, 1] < blocked.shape[1]))
        return bool(np.any(blocked[cells[inside, 0], cells[inside, 1]]))

    def step(self, observations: Sequence[InstanceObservation], depth_m: np.ndarray | None,
             K: np.ndarray | None, T_map_camera: np.ndarray | None,
             robot_pose: Sequence[float], stamp: float = 0.0) -> str:
        """Observe, then return the next discrete action (``"Done"`` ends the episode)."""
        action = self._step(observations, depth_m, K, T_map_camera, robot_pose, stamp)
        self._state.steps += 1
        return action

    def _step(self, observations, depth_m, K, T_map_camera, robot_pose, stamp) -> str:
        self.observe(observations, depth_m, K, T_map_camera, robot_pose, stamp)
        st = self._state
        p = self.cfg.planning
        pose = (float(robot_pose[0]), float(robot_pose[1]), float(robot_pose[2]))
        if self._step_xy is not None:
            self._driven_m += math.hypot(pose[0] - self._step_xy[0], pose[1] - self._step_xy[1])
        self._step_xy = (pose[0], pose[1])
        last = self.travelled_xy[-1] if self.travelled_xy else None
        if last is None or math.hypot(pose[0] - last[0], pose[1] - last[1]) >= p.move_step_m:
            self.travelled_xy.append((pose[0], pose[1]))
        if st.last_action in _MOVES and st.last_pose is not None and math.hypot(
                pose[0] - st.last_pose[0], pose[1] - st.last_pose[1]) < 0.25 * p.move_step_m:
            self._mark_bump(st.last_pose, st.last_action)
            st.bumps += 1
            if st.bumps >= _MAX_BUMPS and st.plan is not None:
                self._abandon(st.plan, pose)
                st.plan, st.queue, st.bumps = None, [], 0
        elif st.last_action in _MOVES:
            st.bumps = 0
        if st.scan_turns > 0:
            if not st.scan_past_goal and self._goal_ends_scan(pose):
                st.scan_turns = 0  # the goal is in sight: go for it
            else:
                st.scan_turns -= 1
                return self._turn(pose, st.scan_action)
        st.scan_past_goal = False
        replan = not st.queue or st.plan is None
        if not replan and st.expected_pose is not None:
            ex = st.expected_pose
            off = math.hypot(pose[0] - ex[0], pose[1] - ex[1])
            dyaw = abs(math.atan2(math.sin(pose[2] - ex[2]), math.cos(pose[2] - ex[2])))
            replan = off > 0.5 * p.move_step_m or dyaw > math.radians(10)
        goal_seen: bool | None = None   # goal_in_sight(pose) once asked this step
        stop_at_goal = False
        if not replan and st.plan is not None:
            if not st.plan.decision.is_goal:
                goal_seen = self.goal_in_sight(pose) is not None
            else:
                stop_at_goal = self._near_enough_to_stop(st.plan, pose)
            if goal_seen or stop_at_goal or self._path_blocked(st.plan, pose[:2]):
                replan = True
        if not replan:
            return self._emit(pose)
        back = self._back_from_failed_hop(st.plan, pose)
        if back is not None:
            self._follow(back, pose)
            return self._emit(pose)
        if st.plan is not None and not st.queue:
            self._reached(st.plan, pose)
            if st.scan_turns > 0:  # a frontier reached: look around before deciding
                st.plan = None
                st.scan_turns -= 1
                return self._turn(pose, st.scan_action)
        elif st.plan is not None and not stop_at_goal:
            kept = self._replan_same_instance(st.plan, pose, goal_seen)
            if kept is not None:
                self._follow(kept, pose)
                return self._emit(pose)
        for _ in range(4):  # a reached target may need another decision at once
            decision = self.decide(pose)
            look_xy, self._look_xy = self._look_xy, None
            # after the look: Done, unless a goal node near the one it was made for is now
            # preferred, or the look withdrew that one's confirmation (dev-D's dev-28-0: the
            # bed it was made for failed the place test against the goal bed the look showed
            # 5.5 m off); a decision for no goal node at all (the look's views withdrew every
            # confirmation) is followed instead (dev-C's dev-72-0: a copy unconfirmed, the
            # robot said Done there while Eq. 5 had picked the goal chair 2.5 m on)
            look_node, self._look_node = self._look_node, None
            if look_xy is not None and decision.is_goal and not (
                    decision.kind == "instance" and
                    decision.target_xy is not None and
                    math.dist(decision.target_xy, look_xy) <= _LOOK_BEFORE_DONE_RADIUS_M) \
                    and self._still_confirmed(look_node, pose):
                decision = dataclasses.replace(decision, kind="done",
                                               reason="the goal, after the look before Done")
            if decision.kind == "done":
                st.plan, st.queue = None, []
                if self._look_before_done(decision):
                    return self._turn(pose, st.scan_action)
                hop = self._goal_hop(pose, decision) or self._hedge_hop(pose, decision)
                if hop is not None:   # after the look: it may have sent the robot elsewhere
                    self._follow(hop, pose)
                    return self._emit(pose)
                return "Done"
            if decision.kind == "none":
                if self._can_narrow():
                    # nothing reachable at the robot's radius: the map may have narrowed a
                    # doorway shut; plan with the thinner inflation until an exploration
                    # target is reached (see _reached)
                    self._narrow = True
                    continue
                break
            plan = self.plan(pose, decision)
            if plan is not None and self._is_detour(plan, pose):
                if self._is_goal_candidate(decision):
                    # not worth the drive, but maybe the goal: the goal tests and the best
                    # guess keep it (an excluded node is neither)
                    self.ikg.mark_visited(decision.node_id)
                    continue
                plan = None   # worth as little as an unreachable one
            if plan is None:  # unreachable: never pick it again
                if decision.node_id is not None:
                    self.excluded.add(decision.node_id)
                    continue
                if decision.target_xy is not None:
                    self._give_up(decision.target_xy)
                    continue
                break
            if not plan.actions:
                self._reached(plan, pose, closest=True)
                continue
            self._follow(plan, pose)
            st.idle_turns = 0
            return self._emit(pose)
        # nothing to go to: look around, then give up
        st.plan, st.queue = None, []
        st.idle_turns += 1
        if st.idle_turns > self._full_circle_turns():
            return "Done"
        return self._turn(pose)

    def _near_enough_to_stop(self, plan: PlannedPath, pose: tuple[float, float, float]
                             ) -> bool:
        """The robot, on its way to a confirmed goal node with no other goal-category node
        within ``_LOOK_BEFORE_DONE_RADIUS_M`` of it, stands within
        ``planning.goal_stop_within_m`` of it: the decision made again says Done here.
        Among copies (chairs round one table) the way on is a nearer view that the goal
        tests and the hedge hop need: stopped early, the robot said Done at a copy 1.6 m
        from the goal chair (dev-D's dev-25-0 and dev-35-1)."""
        within = self.cfg.planning.goal_stop_within_m
        dec = plan.decision
        nid = dec.node_id
        if within <= 0 or dec.kind != "instance" or not dec.confirmed or nid is None \
                or not self.ikg.graph.has_node(nid) or self.goal is None:
            return False
        if self._goal_distance(nid, pose[:2]) > within:
            return False   # the usual case on the way: no need to look for copies
        p = self.ikg.node(nid)["position"][:2]
        return not any(other != nid and math.dist(self.ikg.node(other)["position"][:2], p)
                       <= _LOOK_BEFORE_DONE_RADIUS_M
                       for other in self.ikg.nodes_of(self.goal.category))

    def _replan_same_instance(self, plan: PlannedPath, pose: tuple[float, float, float],
                              goal_seen: bool | None = None) -> PlannedPath | None:
        """A new path to the instance a plan cut short (its path blocked by what the map
        showed on the way, or the robot off its expected pose) was heading for, or None when
        the rule must decide again: the goal is in sight, the instance is gone from the IKG
        (merged), visited or excluded, or no longer reachable.

        Deciding again there let Eq. 5 switch targets every few steps: its distance term
        favours the farthest candidate, so the one being approached loses to the others as
        the robot nears it, and the robot drove in circles round a table among the
        unconfirmed chairs around it (dev-3-0: 190 steps). ``goal_seen``: what
        :meth:`goal_in_sight` said this step (None: not asked yet)."""
        dec = plan.decision
        if not self.cfg.navigator.keep_instance_target or dec.kind != "instance" \
                or dec.is_goal or dec.node_id is None:
            return None
        nid = dec.node_id
        if nid not in self.ikg.graph or nid in self.excluded or self.ikg.node(nid)["visited"]:
            return None
        if goal_seen is None:
            goal_seen = self.goal_in_sight(pose) is not None
        if goal_seen:
            return None
        p = self.ikg.node(nid)["position"]
        again = dataclasses.replace(dec, target_xy=(float(p[0]), float(p[1])))
        new = self.plan(pose, again)
        if new is None or not new.actions or self._is_detour(new, pose):
            return None
        return new

    def _look_before_done(self, decision: Decision) -> bool:
        """Start the look-around before the goal's first Done (``navigator.look_before_done``)
        when the place test can run; True when it started. The robot decides again after it:
        Done, or a copy within ``_LOOK_BEFORE_DONE_RADIUS_M`` of the goal node that the place
        test now prefers. A copy the look shows farther off (another room, through a door) is
        no reason to leave while the goal node stays confirmed: the place test fits a bed
        split into several nodes worse than a bed elsewhere (dev 118's dev-28-0). Once the
        look withdrew its confirmation (:meth:`_still_confirmed`) the robot goes to the one
        preferred, wherever it is (dev-D's dev-28-0)."""
        st = self._state
        # no fit function: no goal depth, the place test off (no goal scan is made), or a
        # goal image whose layout cannot tell places apart; a goal confirmed only as the one
        # goal-category node seen gets the look all the same (another may come into view)
        if not self.cfg.navigator.look_before_done or self._looked_before_done or (
                self._goal_fit_function() is None and not self._sole_instance(decision)):
            return False
        if self.max_steps is not None and \
                self.max_steps - self._state.steps <= self._full_circle_turns():
            return False   # no step would be left for the Done (dev-C's dev-87-0)
        self._looked_before_done = True
        self._look_xy = decision.target_xy
        self._look_node = decision.node_id
        st.scan_turns, st.scan_action, st.scan_past_goal = \
            self._full_circle_turns() - 1, "RotateLeft", True
        return True

    def _still_confirmed(self, node_id: int | None, pose: Sequence[float]) -> bool:
        """Whether goal node ``node_id`` (the one the look before Done was made for) is still
        a confirmed goal after the look; True for a look made for no node."""
        if node_id is None:
            return True
        return goal_match_degrees(self._context(pose)).get(node_id, (0.0, False))[1]

    def _goal_ends_scan(self, pose: tuple[float, float, float]) -> bool:
        """A scan is cut short by a goal in sight, unless the goal is confirmed only as the
        one goal-category node seen (:meth:`_sole_instance`): the rest of the scan may show
        another (dev-C's dev-65-0 with stop 29's first version of the bar, which asked only
        that no other node look alike: a copy of the goal bed confirmed at the start scan's
        first turn, the goal bed beside it in view at the next)."""
        goal = self.goal_in_sight(pose)
        return goal is not None and not self._sole_instance(goal)

    def _sole_instance(self, decision: Decision | None) -> bool:
        """Whether ``decision`` is for a goal node confirmed by
        ``decision.goal_min_surround_sole`` alone: its surround is below
        ``goal_min_surround``. A best guess (not confirmed) is not."""
        d = self.cfg.decision
        if decision is None or not decision.confirmed or d.goal_min_surround_sole <= 0 or \
                self.goal is None or decision.node_id not in self.ikg.graph:
            return False
        bar = goal_surround_bar(self.goal, d)
        sim = appearance_similarity(self.goal.surround,
                                    self.ikg.node(decision.node_id).get("surround", ())) \
            if bar > 0 else None
        return sim is not None and sim < bar

    def _full_circle_turns(self) -> int:
        return max(1, int(round(360.0 / self.cfg.planning.rotate_step_deg)))

    def _turn(self, pose: tuple[float, float, float], action: str = "RotateLeft") -> str:
        p = self.cfg.planning
        st = self._state
        st.expected_pose = apply_action(pose, action, p.move_step_m, p.rotate_step_deg)
        st.last_action, st.last_pose = action, pose
        return action

    def _look_at_unknown(self, pose: tuple[float, float, float]) -> None:
        """Schedule the turns toward the heading (a multiple of the rotation step away) whose
        view holds the most unknown cells, at least ``navigator.look_at_unknown_cells`` of
        them; fewer turns on a tie (see NavigatorConfig.look_at_unknown_cells)."""
        need = self.cfg.navigator.look_at_unknown_cells
        if need <= 0 or self.grid is None or self._hfov is None:
            return
        n = self._full_circle_turns()
        step = math.radians(self.cfg.planning.rotate_step_deg)
        best, best_k = need - 1, 0
        occupied = self.grid.occupied()
        for k in sorted(range(1, n), key=lambda k: min(k, n - k)):
            count = self.grid.unknown_in_view(pose[:2], pose[2] + k * step, self._hfov,
                                              self.cfg.grid.max_range_m, occupied=occupied)
            if count > best:
                best, best_k = count, k
        if best_k:
            st = self._state
            st.scan_turns = min(best_k, n - best_k)
            st.scan_action = "RotateLeft" if best_k <= n - best_k else "RotateRight"

    def _reached(self, plan: PlannedPath, pose: tuple[float, float, float],
                 closest: bool = False) -> None:
        """Bookkeeping when a plan's last action was issued (or it needed none).

        Reaching the goal's approach point allows Done (``at_goal_approach``) only when that
        point is within ``success_radius_m`` of the goal or ``closest`` is set (a fresh plan
        from here needed no action: no nearer free cell is reachable). An approach point taken
        on a wider ring (``max_approach_radius_m``) because the nearer rings were blocked in the
        map *at planning time* is not enough: the map has grown on the way, so the navigator
        re-plans once before saying Done (it used to say Done up to 2 m from small goals).
        So does a robot that reached the approach point's plan but stands beyond
        ``success_radius_m`` of the goal node, when the path from there is short
        (:meth:`_reapproach_max_m`): the moves of ``move_step_m`` end up to half a step off the
        planned cell. The permission holds only where it was given
        (:meth:`_at_goal_approach`).
        """
        dec = plan.decision
        if dec.kind == "explore":
            self.explored_xy.append(plan.goal_xy)
            # the narrow passage, if one was planned through, is behind: paths at the thin
            # inflation graze furniture (collisions), so it is kept only while needed
            self._narrow = False
            if self.cfg.navigator.scan_at_frontier and not closest:
                self._state.scan_turns = self._full_circle_turns() - 1
                self._state.scan_action = "RotateLeft"
            elif not closest:
                self._look_at_unknown(pose)
        if dec.kind == "instance" and dec.node_id is not None and dec.node_id in self.ikg.graph:
            if dec.is_goal:
                pos = self.ikg.node(dec.node_id)["position"]
                success = self.cfg.decision.success_radius_m
                near = self._goal_distance(dec.node_id, plan.goal_xy) <= success
                if near and not closest and self._goal_reapproached != dec.node_id and \
                        self._goal_distance(dec.node_id, pose) > success:
                    # the moves of move_step_m ended off the planned cell, beyond the radius
                    # (dev-C's dev-119-0: Done 1.06 m from the chair's node, 1.006 m from the
                    # chair): one more approach from where the robot stands, when it is short
                    self._goal_reapproached = dec.node_id
                    again = self.plan(pose, dataclasses.replace(
                        dec, target_xy=(float(pos[0]), float(pos[1]))))
                    near = again is None or not again.actions or \
                        again.length > self._reapproach_max_m() + 1e-9
                if near or closest:
                    self._goal_approach_xy = (pose[0], pose[1])
                    self._goal_approach_node = dec.node_id
            else:
                self.ikg.mark_visited(dec.node_id)

    def _goal_hop(self, pose: tuple[float, float, float], decision: Decision
                  ) -> PlannedPath | None:
        """The last moves to the goal (``planning.goal_hop_max_moves``), or None.

        A Done the approach point permits (:meth:`_at_goal_approach`) can come with the robot
        beyond ``success_radius_m`` of the goal node: the path was planned on the map's cells,
        and the moves of ``move_step_m`` ended up to half a step or more off its last one, or
        the way back in planned from there compiled to a turn alone. dev-D's dev-64-2 (a
        bowl) said Done 1.05 m from the node, 1.03 m from the bowl; dev-5-1 (a teddy bear)
        1.17 m from the node, 1.00 m from the bear. This searches the places the actions
        themselves reach (:func:`~dgn_ros.core.actions.lattice_moves_within`) for the fewest
        moves to within ``success_radius_m - GOAL_HOP_MARGIN_M`` of the goal (of its
        footprint with ``decision.goal_by_footprint``, else of its node), through cells
        free at the robot's inflation, else at the thinner one, else through any cell the map
        does not show occupied: the 0.1 m cells of a wall and a table's edge closed a gap
        that the robot fits (dev-64-2), and a move that bumps costs a step, not a metre.
        With no such place in reach, a goal with a footprint takes the fewest moves to
        within ``success_radius_m - GOAL_HOP_FOOTPRINT_MARGIN_M`` of it instead: its points
        lie on the object, so that is within the radius of the object too (dev-60-2, a
        cell phone: a bump mark shut the way to 0.9 m, and the Done came 1.04 m from it).
        With none of those, the last search goes through the edges of the bump marks
        (:meth:`_free_beside_bumps`): a mark as wide as the robot shuts the next lane's cell.
        A hop cut short by a bump goes back to where it set off
        (:meth:`_back_from_failed_hop`); the bump is on the map now (:meth:`_mark_bump`), so
        the next Done there searches again round it, :data:`GOAL_HOP_TRIES` times per goal
        node, and after the last the Done comes where it would have come without the hops:
        a robot that stood within the success radius of a large goal's footprint, beyond it
        of the node, must not end up elsewhere (dev-109-2 lost a teddy bear when a second
        hop set off from where the first had bumped)."""
        p = self.cfg.planning
        nid = decision.node_id
        if p.goal_hop_max_moves <= 0 or nid is None or nid not in self.ikg.graph or \
                self._goal_hops.get(nid, 0) >= GOAL_HOP_TRIES or self.grid is None:
            return None
        pos = self.ikg.node(nid)["position"]
        node_xy = (float(pos[0]), float(pos[1]))
        success = self.cfg.decision.success_radius_m
        if self._goal_distance(nid, pose) <= success:
            return None
        self._goal_hops[nid] = self._goal_hops.get(nid, 0) + 1
        radii = [success - GOAL_HOP_MARGIN_M]
        if self._goal_footprint(decision) is not None:
            radii.append(success - GOAL_HOP_FOOTPRINT_MARGIN_M)
        inflations = sorted({p.robot_radius_m, self._thin_inflation_m(), 0.0}, reverse=True)
        searches = [(radius, inflation, False) for radius in radii for inflation in inflations]
        if self._bumped_moves:
            searches += [(radius, 0.0, True) for radius in radii]
        tests: dict[tuple[float, bool], Callable] = {}
        for radius, inflation, beside in searches:
            if radius <= 0:
                continue
            if (inflation, beside) not in tests:
                tests[inflation, beside] = self._free_beside_bumps(pose) if beside else \
                    self._segment_free(self._blocked(pose[:2], inflation))
            acts = lattice_moves_within(
                pose, node_xy, radius, tests[inflation, beside], p.move_step_m,
                p.rotate_step_deg, p.allow_strafe, p.goal_hop_max_moves,
                distance=lambda x, y: self._goal_distance(nid, (x, y)))
            if not acts:
                continue
            where = ", beside a bump" if beside else ""
            dec = dataclasses.replace(
                decision, kind="instance", is_goal=True, target_xy=node_xy,
                reason=f"{decision.reason}; the last moves to within {radius:.2f} m{where}")
            return self._lattice_plan(pose, acts, dec, inflation, hop_from=pose,
                                      beside_bumps=beside)
        return None

    def _free_beside_bumps(self, pose: tuple[float, float, float]
                           ) -> Callable[[tuple[float, float], tuple[float, float]], bool]:
        """The goal hop's last test of a move (:meth:`_goal_hop`): the map's occupied cells
        block it, but those of the bump marks (:meth:`_mark_bump`) only where a move that
        bumped would have ended. A mark is as wide as the robot, so that the planner keeps
        off it; on the 0.1 m cells it also closes the lane one move to the side, which the
        robot may fit. dev-D's dev-64-2 (a bowl) and dev-123-1 (a book) bumped 1.03 and
        1.05 m from the goal, and said Done there: the one way within the radius was the
        next lane, shut by the mark's edge at every inflation. A move there that bumps too
        is marked, and the hop goes back and tries again (:data:`GOAL_HOP_TRIES`)."""
        segment_free = self._segment_free(self._without_bump_marks(self._blocked(pose[:2], 0.0)))
        ends = np.array([end for end, _ in self._bumped_moves], dtype=np.float64)
        near = 0.5 * self.cfg.planning.move_step_m

        def free(a: tuple[float, float], b: tuple[float, float]) -> bool:
            if (np.hypot(ends[:, 0] - b[0], ends[:, 1] - b[1]) <= near).any():
                return False
            return segment_free(a, b)

        return free

    def _without_bump_marks(self, blocked: np.ndarray) -> np.ndarray:
        """A copy of ``blocked`` with the cells of the bump marks free."""
        assert self.grid is not None
        out = blocked.copy()
        if self._bumped_moves:
            rc = self.grid.world_to_cells(np.concatenate([pts for _, pts in self._bumped_moves]))
            inside = ((rc[:, 0] >= 0) & (rc[:, 0] < out.shape[0]) &
                      (rc[:, 1] >= 0) & (rc[:, 1] < out.shape[1]))
            out[rc[inside, 0], rc[inside, 1]] = False
        return out

    def _hedge_hop(self, pose: tuple[float, float, float], decision: Decision
                   ) -> PlannedPath | None:
        """The fewest moves (``planning.hedge_hop_max_moves``) to a place within
        ``success_radius_m - GOAL_HOP_MARGIN_M`` of the goal node and of as many of its
        look-alike copies near it as can be (:meth:`_goal_rivals`, at most
        ``GOAL_HEDGE_MAX_COPIES``, best first), at a Done the robot says within the radius
        of the goal node and not of them; None when no such place is in reach, the goal is
        not measured by its footprint, or a hedge hop was made for this goal already (once:
        after it the goal node may change to a copy, which would hedge again).

        Copies of one chair round one table look alike; their places differ by a chair's
        width, and the goal image's layout fits neighbours about as well (the place test did
        not tell them apart on 7 traced dev-D failures). A robot within the radius of two of
        them is right whichever of the two the goal image showed: stop 39's dev-D run had 11
        wrong Dones 1.2-2.2 m from the goal chair at a copy at most 0.82 m from it."""
        p = self.cfg.planning
        nid = decision.node_id
        footprint = self._goal_footprint(decision)
        if self._hedged or p.hedge_hop_max_moves <= 0 or footprint is None or \
                self.grid is None:
            return None
        success = self.cfg.decision.success_radius_m
        radius = success - GOAL_HOP_MARGIN_M
        if radius <= 0 or self._goal_distance(nid, pose) > success:
            return None
        rivals = self._goal_rivals(decision, footprint, pose)
        uncovered = {k for k, fp in enumerate(rivals)
                     if distance_to_footprint(fp, pose[:2]) > success}
        if not uncovered:
            return None
        self._hedged = True
        pos = self.ikg.node(nid)["position"]
        node_xy = (float(pos[0]), float(pos[1]))
        free = self._segment_free(self._blocked(pose[:2], p.robot_radius_m))
        for size in range(len(rivals), 0, -1):
            for ks in itertools.combinations(range(len(rivals)), size):
                if uncovered.isdisjoint(ks):
                    continue
                chosen = [rivals[k] for k in ks]

                def distance(x: float, y: float, chosen=chosen) -> float:
                    return max([self._goal_distance(nid, (x, y))] +
                               [distance_to_footprint(fp, (x, y)) for fp in chosen])

                acts = lattice_moves_within(pose, node_xy, radius, free, p.move_step_m,
                                            p.rotate_step_deg, p.allow_strafe,
                                            p.hedge_hop_max_moves, distance=distance)
                if acts:
                    dec = dataclasses.replace(
                        decision, kind="instance", is_goal=True, target_xy=node_xy,
                        reason=f"{decision.reason}; the moves to within {radius:.2f} m of "
                               f"{size} look-alike cop{'y' if size == 1 else 'ies'} too")
                    return self._lattice_plan(pose, acts, dec, p.robot_radius_m,
                                              hop_from=pose)
        return None

    def _segment_free(self, blocked: np.ndarray
                      ) -> Callable[[tuple[float, float], tuple[float, float]], bool]:
        """(a, b) -> the straight move from a to b crosses no cell of ``blocked`` and stays
        on the map (the hops' test of a move)."""
        grid = self.grid
        assert grid is not None

        def free(a: tuple[float, float], b: tuple[float, float]) -> bool:
            n = max(2, int(math.ceil(math.dist(a, b) / (0.5 * grid.resolution))) + 1)
            rc = grid.world_to_cells(np.linspace(a, b, n))
            if not all(grid.in_bounds(int(r), int(c)) for r, c in rc):
                return False
            return not bool(blocked[rc[:, 0], rc[:, 1]].any())

        return free

    def _back_from_failed_hop(self, plan: PlannedPath | None, pose: tuple[float, float, float]
                              ) -> PlannedPath | None:
        """The moves back to where a goal hop set off, when it ended (or was cut short)
        anywhere but at its end: a move bumped into what the map did not show. The permission
        to say Done is still held there (:meth:`_at_goal_approach`), so the Done comes where
        it would have come without the hop. None for any other plan, or a hop that arrived."""
        if plan is None or plan.hop_from is None:
            return None
        p = self.cfg.planning
        if math.hypot(pose[0] - plan.goal_xy[0], pose[1] - plan.goal_xy[1]) \
                <= 0.5 * p.move_step_m:
            return None
        start = plan.hop_from
        acts = lattice_moves_within(pose, start[:2], 1e-3, lambda a, b: True, p.move_step_m,
                                    p.rotate_step_deg, p.allow_strafe,
                                    max(p.goal_hop_max_moves, p.hedge_hop_max_moves))
        if not acts:
            return None
        dec = dataclasses.replace(plan.decision,
                                  reason=f"{plan.decision.reason}; a move bumped: back")
        return self._lattice_plan(pose, acts, dec, 0.0)

    def _lattice_plan(self, pose: tuple[float, float, float], actions: list[str],
                      decision: Decision, inflation_m: float,
                      hop_from: tuple[float, float, float] | None = None,
                      beside_bumps: bool = False) -> PlannedPath:
        """A plan of ``actions`` from ``pose``: the places they reach are its path."""
        p = self.cfg.planning
        at, xy = pose, [pose[:2]]
        for a in actions:
            at = apply_action(at, a, p.move_step_m, p.rotate_step_deg)
            if math.dist(at[:2], xy[-1]) > 1e-9:
                xy.append(at[:2])
        assert self.grid is not None
        pts = np.array(xy, dtype=np.float64)
        cells = [(int(r), int(c)) for r, c in self.grid.world_to_cells(pts)]
        return PlannedPath(cells, path_to_poses(pts, at[2]), list(actions),
                           (len(xy) - 1) * p.move_step_m, decision,
                           goal_xy=(float(at[0]), float(at[1])), inflation_m=inflation_m,
                           hop_from=hop_from, beside_bumps=beside_bumps)

    def _reapproach_max_m(self) -> float:
        """The longest way the robot takes to approach the goal once more from beyond the
        success radius (see :data:`REAPPROACH_MAX_STEPS`, :data:`REAPPROACH_SMALL_GOAL_MAX_M`):
        the longer one only when the goal image's depth shows the goal small. That is read off
        the goal scan, which is made only with the place test on
        (``decision.goal_geometry_margin`` > 0) and a goal image with depth; without it every
        goal gets the short bound."""
        short = REAPPROACH_MAX_STEPS * self.cfg.planning.move_step_m
        scan = self._goal_scan
        if scan is not None and scan.size > 0 and \
                0.0 < scan.target_extent_m <= SMALL_GOAL_EXTENT_M:
            return max(short, REAPPROACH_SMALL_GOAL_MAX_M)
        return short

    def at_goal_approach(self) -> bool:
        """Whether the robot stood at the goal's approach point when it last stepped (it is
        verifying the goal there: the next confirmation says Done)."""
        return self._step_xy is not None and self._at_goal_approach(self._step_xy)

    def _at_goal_approach(self, xy: tuple[float, float]) -> bool:
        """The robot stands where it reached (or gave up nearing) the goal's approach point.

        The permission to say Done there is a place, not a state of the episode: the robot
        used to keep it after the goal's confirmation lapsed and it drove on, then said Done
        1.8 m from the goal when the confirmation came back (dev-3-0)."""
        at = self._goal_approach_xy
        return at is not None and math.hypot(xy[0] - at[0], xy[1] - at[1]) \
            <= 0.5 * self.cfg.planning.move_step_m

    def _abandon(self, plan: PlannedPath, pose: tuple[float, float, float]) -> None:
        """Give up a target the robot keeps bumping on the way to: the grid cannot show the
        obstacle (the bump marks beside the path leave A* a diagonal gap that the compiled
        MoveAhead does not take), so re-planning sends the same move into it until the step
        budget is spent. An exploration target counts as explored, another instance as
        unreachable; the goal counts as reached when the robot is within
        ``max_approach_radius_m`` of it (no nearer point can be driven to), else unreachable."""
        dec = plan.decision
        if dec.kind == "explore":
            self._give_up(dec.target_xy if dec.target_xy is not None else plan.goal_xy)
        elif dec.node_id is not None:
            near = False
            if dec.is_goal and dec.node_id in self.ikg.graph:
                pos = self.ikg.node(dec.node_id)["position"]
                near = math.hypot(pose[0] - float(pos[0]), pose[1] - float(pos[1])
                                  ) <= self.cfg.planning.max_approach_radius_m
            if near:
                self._goal_approach_xy = (pose[0], pose[1])
                self._goal_approach_node = dec.node_id
            else:
                self.excluded.add(dec.node_id)

    def _give_up(self, xy: tuple[float, float]) -> None:
        """An exploration target that could not be planned to (no path, or a detour) or that
        the robot kept bumping on the way to, given up from where the robot stands."""
        at = self._step_xy if self._step_xy is not None else (float(xy[0]), float(xy[1]))
        self.given_up_xy.append((float(xy[0]), float(xy[1]), at[0], at[1]))

    def _exploration_marks(self, here: tuple[float, float]) -> tuple[tuple[float, float], ...]:
        """The exploration targets that keep the frontier and coverage cells near them out of
        the choice: those reached, and those given up from within
        ``navigator.retry_given_up_beyond_m`` of where the robot stands. A frontier behind a
        wall, a detour from beside the wall, used to stay given up when it had become the way
        on: with every other frontier done the robot walked the coverage search round a
        mapped room for 70 steps before the doorway came back into its choice (dev-35-0)."""
        retry = self.cfg.navigator.retry_given_up_beyond_m
        kept = [(x, y) for x, y, ax, ay in self.given_up_xy
                if retry <= 0 or math.hypot(here[0] - ax, here[1] - ay) < retry]
        return tuple(self.explored_xy) + tuple(kept)

    def _emit(self, pose: tuple[float, float, float]) -> str:
        st = self._state
        act = st.queue.pop(0)
        p = self.cfg.planning
        st.expected_pose = apply_action(pose, act, p.move_step_m, p.rotate_step_deg)
        st.last_action, st.last_pose = act, pose
        return act

    def _mark_bump(self, pose: tuple[float, float, float], action: str) -> None:
        """A move that left the robot where it was hit something the map does not show
        (the camera looks ahead only, so a strafe goes into unseen space, and obstacles lower
        than ``obstacle_min_height_m`` are never in the depth map). Record that obstacle -
        a segment across the motion direction, as wide as the robot, just beyond the
        robot's rim - with full confidence, so the planner stops re-issuing the same blocked
        move (without this the robot re-plans the identical path and bumps until the step
        limit). The move and its mark are kept too, for the goal hop's last search
        (:meth:`_free_beside_bumps`)."""
        if self.grid is None:
            return
        p = self.cfg.planning
        x, y, yaw = pose
        heading = yaw + {"MoveAhead": 0.0, "MoveLeft": math.pi / 2, "MoveRight": -math.pi / 2,
                         "MoveBack": math.pi}[action]
        ux, uy = math.cos(heading), math.sin(heading)
        res = self.grid.resolution
        # the obstacle lies between the robot's rim and one step beyond it; put it on the rim
        # (occupied cells stay blocked even where the planner clears the inflation around the
        # robot, see _blocked) so the move's next cell is blocked, the robot's own is not
        d = p.robot_radius_m + 0.5 * res
        offs = np.arange(-p.robot_radius_m, p.robot_radius_m + 1e-9, 0.5 * res)
        pts = np.stack([x + d * ux - offs * uy, y + d * uy + offs * ux], axis=1)
        hits = int(math.ceil(self.cfg.grid.max_log_odds / self.cfg.grid.hit_log_odds))
        for _ in range(hits):
            self.grid.mark_obstacles(pts)
        self._bumped_moves.append(((x + p.move_step_m * ux, y + p.move_step_m * uy), pts))
