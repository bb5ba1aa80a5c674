"""Navigation decision: which instance (or frontier) to go to next (Sec. III-B).

Two rules behind one :class:`DecisionRule` protocol so the evaluation can compare them:

* :class:`PriorityRule` (default) - the paper's Eq. 5 over the candidates
  ``{v_i | P(c_i | c_target) > tau}`` (unvisited), plus every unvisited instance of the goal
  category (g_target > 0; without it Eq. 5's g_target could never apply when the goal's own
  category falls under tau), less the instances within ``rejected_goal_radius_m`` of a
  goal-category instance the robot went to and did not confirm (their correlation is
  explained by it). The terms:

  - ``g_target`` in [0, 1]: 0 for another category; for the goal category ``(1 + m) / 2`` where
    m is the keypoint match degree with the goal image (m = 0 when either has no keypoints);
  - ``g_fre`` (Eq. 6): ``-sigma(v_i) / max_k sigma(v_k)`` over all IKG nodes;
  - ``g_dis``: ``d(v_i, robot) / max_k d(v_k, robot)`` over the candidates, in [0, 1], larger
    for farther instances ("encouraging exploration of farther areas"); for the unconfirmed
    goal-category instances ``1 -`` that (``goal_candidate_distance: nearer``): the nearest
    look-alike is looked at first, not the farthest of the chairs round a table;
  - ``P(c_i | c_target)`` from the EKG.

* :class:`FallbackChainRule` - what the authors' code does instead (DESIGN.md section 7): goal
  in the IKG -> best-correlated unvisited instance with P >= tau (nearest on ties) -> doors
  (only if a door category is in the IKG; iTHOR's vocabulary has none) -> largest frontier.

Both rules share the goal test and the exploration fallback:

* the goal is *matched* by a goal-category node whose keypoints match the goal image
  (``goal_min_matches`` and ``goal_min_match_degree``), whose colour histogram resembles
  the goal's (``goal_min_appearance``, or ``goal_min_appearance_ringed`` with a ring far above
  its bar: :func:`_ring_vouches`) and whose surroundings do (``goal_min_surround``, or
  ``goal_min_surround_sole`` for the one goal-category node while it is alone, or
  ``goal_min_surround_clipped`` for a goal filling its image: :func:`goal_surround_bar`), each
  test applied when both sides carry the feature; with the goal image's depth, a node whose
  place fits the goal image's layout ``goal_geometry_margin`` worse than another look-alike's
  (or worse than ``goal_geometry_min_fit``) is not confirmed (the place test,
  :mod:`dgn_ros.core.goal_geometry`: copies of one asset round one table), and of several
  confirmed the best-fitting is the goal (the one the robot is on its way to keeps its place
  within ``goal_pursuit_margin``); nor is one round which less than
  ``goal_min_context`` of the goal image's other objects stand where it shows them (the
  context test);
  with neither (a category-only goal) any goal-category node matches. A matched goal always
  wins; the decision is ``done`` once the robot is within ``success_radius_m`` of it (of its
  footprint with ``goal_by_footprint``: :func:`goal_distance`), or the navigator reports it
  stands at its approach point. Unmatched goal-category nodes stay
  candidates (g_target = ``goal_term_weight`` * (1 + m) / 2): the robot goes to look at them
  closer, before the correlated objects;
* with no candidate the robot explores the *nearest frontier* (free cells bordering unknown
  space, clusters of at least ``min_frontier_cells``), target = the frontier cell nearest to
  the robot; with no frontier reachable at the robot's radius, the navigator first plans with
  its narrow-passage inflation (``DecisionContext.can_narrow``: furniture beside a doorway
  may have closed it on the map); with no frontier either, the nearest place the robot has
  not passed within ``coverage_radius_m`` (small objects are seen only from close by); with
  none left, the best
  unmatched goal-category node (highest m, then nearest) is taken as the goal - a best guess
  rather than giving up - and without one the coverage search once more at
  ``coverage_final_radius_m``, then ``none``. The best guess also
  comes before exploring once the goal's step budget is nearly spent (``guess_reserve_steps``
  decisions left): a true goal instance whose view failed a test is better than a budget
  that runs out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Literal, Protocol, Sequence, runtime_checkable

import numpy as np

from dgn_ros.core.appearance import appearance_similarity
from dgn_ros.core.config import DecisionConfig
from dgn_ros.core.goal_geometry import GoalImageGeometry
from dgn_ros.core.ikg import InternalKnowledgeGraph
from dgn_ros.core.matching import KeypointMatcher, match_degree
from dgn_ros.core.occupancy import OccupancyGrid, grow_within

DOOR_CATEGORIES = ("Door", "Doorway", "Doorframe")


@dataclass
class GoalDescription:
    """What to find: a category (AI2-THOR type) and, optionally, the goal image's F_int
    (keypoints + descriptors), the goal instance's colour histogram (``appearance``) and that
    of what surrounds it in the goal image (``surround``)."""

    category: str
    keypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    descriptors: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    appearance: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    surround: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    #: the goal image's depth and where the goal is in it (``goal_geometry_margin``); None:
    #: an RGB goal image
    geometry: GoalImageGeometry | None = None
    #: the share of the ring round the goal that the goal image holds
    #: (:func:`~dgn_ros.core.appearance.surround_coverage`): 1 when not known
    surround_coverage: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.category, str) or not self.category:
            raise ValueError("GoalDescription.category must be a non-empty string")
        self.keypoints = np.asarray(self.keypoints, dtype=np.float32).reshape(-1, 2)
        d = np.asarray(self.descriptors, dtype=np.float32)
        self.descriptors = d if d.ndim == 2 else d.reshape(0, 0)
        self.appearance = np.asarray(self.appearance, dtype=np.float32).reshape(-1)
        self.surround = np.asarray(self.surround, dtype=np.float32).reshape(-1)
        cov = float(self.surround_coverage)
        if not 0.0 <= cov <= 1.0:   # NaN fails too
            raise ValueError(f"GoalDescription.surround_coverage must be in [0, 1], got "
                             f"{self.surround_coverage!r}")
        self.surround_coverage = cov


@dataclass
class Decision:
    """The outcome of one decision."""

    kind: Literal["instance", "explore", "done", "none"]
    node_id: int | None = None
    target_xy: tuple[float, float] | None = None
    priority: float | None = None
    is_goal: bool = False
    reason: str = ""
    terms: dict[str, float] = field(default_factory=dict)
    #: a goal node the goal tests confirmed (False for the best guess and for the rest)
    confirmed: bool = False


@dataclass
class DecisionContext:
    """Everything a rule may look at."""

    ikg: InternalKnowledgeGraph
    goal: GoalDescription
    prior: Callable[[str], float]        # P(c | c_target) (or the ablation's random prompt)
    robot_xy: tuple[float, float]
    grid: OccupancyGrid | None
    cfg: DecisionConfig
    matcher: KeypointMatcher
    at_goal_approach: bool = False       # the navigator stands at the goal's approach point
    #: ... of this goal node (None: any): standing at one copy's approach point is no
    #: permission to say Done for another node the place test confirmed instead
    goal_approach_node: int | None = None
    excluded: frozenset[int] = frozenset()   # nodes found unreachable by the planner
    #: exploration targets already reached (or given up from nearby): frontier cells within
    #: visit_radius_m are ignored
    explored_xy: tuple[tuple[float, float], ...] = ()
    #: () -> bool mask over ``grid``: the cells the robot can drive to (None: unknown). Frontier
    #: cells farther than ``reach_tolerance_cells`` from them (or behind an occupied cell) are
    #: not candidates: choosing one would only fail in A* (each failure cost a step)
    reachable: Callable[[], np.ndarray | None] | None = None
    reach_tolerance_cells: float = 2.0
    #: (ends mask) -> driving distances in metres from the robot over ``grid``, final at least
    #: up to the nearest end cell (inf: no way there); None: straight-line distances are used
    path_distances: Callable[[np.ndarray], np.ndarray | None] | None = None
    #: where the robot has been (map x, y), for the coverage search once no frontier is left
    travelled_xy: tuple[tuple[float, float], ...] = ()
    #: decisions left in the goal's step budget, this one included (None: no budget known)
    steps_left: int | None = None
    #: (map x, y) -> the most unknown cells one of the robot's headings would bring into view
    #: from there (None: the camera's field of view is not known yet)
    unknown_in_view: Callable[[tuple[float, float]], int] | None = None
    #: the navigator could still plan with its thinner narrow-passage inflation: with no
    #: frontier reachable at the robot's radius the decision is ``none`` (the navigator
    #: switches and decides again) before the coverage search and the best guess
    can_narrow: bool = False
    #: node id -> how well the goal image's layout fits the map round that node
    #: (:func:`~dgn_ros.core.goal_geometry.scan_fit`); None: no goal depth, or a goal image
    #: whose layout is too small to tell places apart
    goal_fit: Callable[[int], float] | None = None
    #: node id -> the share of the goal image's other objects found round that node where the
    #: goal image shows them (:func:`~dgn_ros.core.goal_geometry.context_share`; None: not
    #: judged, the map has not seen where they would stand); None: the context test is off
    #: or cannot run
    goal_context: Callable[[int], float | None] | None = None
    #: (map x, y) -> the room affinity there (:mod:`dgn_ros.core.room_types`) of the IKG
    #: instances within ``frontier_room_radius_m``; None: ``frontier_room_weight_m`` is off
    room_affinity: Callable[[tuple[float, float]], float] | None = None
    #: the goal node the robot is on its way to (its plan's), None: none; of several confirmed
    #: copies it keeps its place within ``goal_pursuit_margin`` (:func:`_goal_decision`)
    goal_pursued: int | None = None


@runtime_checkable
class DecisionRule(Protocol):
    name: str

    def decide(self, ctx: DecisionContext) -> Decision:
        ...


def goal_match_degrees(ctx: DecisionContext) -> dict[int, tuple[float, bool]]:
    """For every goal-category node: ``(match degree m, confirmed goal?)``.

    Three tests, each applied only when both the goal and the node carry its feature: keypoints
    (``goal_min_matches`` matches with a match degree of at least ``goal_min_match_degree``),
    appearance (colour-histogram similarity of at least ``goal_min_appearance``, or of
    ``goal_min_appearance_ringed`` when the surround is ``goal_ring_vouch_margin`` above its
    bar: :func:`_ring_vouches`; 0 turns the test off) and surround (the same for the ring
    around the instance, ``goal_min_surround`` or for a goal filling its image
    ``goal_min_surround_clipped`` (:func:`goal_surround_bar`):
    tells copies of one asset in different rooms apart; the one goal-category node - when
    no other is in the IKG but those left out as unreachable - needs only
    ``goal_min_surround_sole``: with no other instance in sight the test guards only
    against a copy unseen). The node is confirmed when every applicable test passes - with
    none, a category-only goal, every goal-category node is. m is the mean of the
    applicable degrees (the keypoint match degree, the appearance and surround
    similarities), 0 with none. With the goal image's depth the place test
    (:func:`_place_test`) and the context test (:func:`_context_test`) may then withdraw a
    confirmation; they leave m as they are.
    """
    out, alike, surrounds = _feature_tests(ctx)
    sole = ctx.cfg.goal_min_surround_sole
    if sole > 0 and len(out) == 1 and len(alike) == 1 and \
            surrounds.get(alike[0], -1.0) >= sole:
        out[alike[0]] = (out[alike[0]][0], True)
    out = _placed_surround(ctx, out, alike, surrounds)
    return _context_test(ctx, _place_test(ctx, out, alike))


def goal_look_alikes(ctx: DecisionContext) -> list[int]:
    """The goal-category nodes (not excluded) that pass the keypoint and appearance tests,
    whatever their surround, place and company: copies of the goal's asset, which only
    the place and context tests can tell from the goal (and for chairs round one table
    seldom do: see ``Navigator._hedge_hop``)."""
    return _feature_tests(ctx)[1]


def _feature_tests(ctx: DecisionContext
                   ) -> tuple[dict[int, tuple[float, bool]], list[int], dict[int, float]]:
    """The keypoint, appearance and surround tests of :func:`goal_match_degrees` for every
    goal-category node: ``(m and confirmed by them, the look-alikes, surround
    similarities)``."""
    out: dict[int, tuple[float, bool]] = {}
    alike: list[int] = []   # nodes that pass every test but the surround's: copies of the goal
    surrounds: dict[int, float] = {}
    goal = ctx.goal
    gd = goal.descriptors
    use_app = ctx.cfg.goal_min_appearance > 0 and goal.appearance.size > 0
    surround_bar = goal_surround_bar(goal, ctx.cfg)
    for nid in ctx.ikg.nodes_of(goal.category):
        if nid in ctx.excluded:
            continue
        data = ctx.ikg.node(nid)
        degrees, ok = [], True
        de = data["descriptors"]
        if gd.size and de.size and gd.shape[1] == de.shape[1]:
            m = ctx.matcher.match(gd, de)
            deg = match_degree(m, gd.shape[0], de.shape[0])
            degrees.append(deg)
            ok &= len(m) >= ctx.cfg.goal_min_matches and deg >= ctx.cfg.goal_min_match_degree
        app = appearance_similarity(goal.appearance, data.get("appearance", ())) \
            if use_app else None
        ring = appearance_similarity(goal.surround, data.get("surround", ())) \
            if surround_bar > 0 else None
        if app is not None:
            degrees.append(app)
            ok &= app >= ctx.cfg.goal_min_appearance or _ring_vouches(ctx.cfg, app, ring,
                                                                       surround_bar)
        if ok:
            alike.append(nid)
        if ring is not None:
            degrees.append(ring)
            surrounds[nid] = ring
            ok &= ring >= surround_bar
        out[nid] = (float(np.mean(degrees)) if degrees else 0.0, bool(ok))
    return out, alike, surrounds


def _ring_vouches(cfg: DecisionConfig, appearance: float, ring: float | None,
                  surround_bar: float) -> bool:
    """Whether a node whose colours fall short of ``goal_min_appearance`` passes the
    appearance test all the same: they reach ``goal_min_appearance_ringed`` and the ring
    round it matches the goal image's ``goal_ring_vouch_margin`` above the surround bar
    (:func:`goal_surround_bar`). The goal image sees one face of the goal from within a
    metre; the robot's views of a sink and of a plant gave colours of 0.06-0.29 while the
    ring round them matched far above its bar, and each was taken only after a search of
    the house (dev-D's dev-86-2, dev-18-1). The ring tells copies of one asset apart; here
    it stands in for the colours, which tell assets apart."""
    floor = cfg.goal_min_appearance_ringed
    if floor <= 0 or ring is None or surround_bar <= 0:
        return False
    return appearance >= floor and ring >= surround_bar + cfg.goal_ring_vouch_margin


def _placed_surround(ctx: DecisionContext, out: dict[int, tuple[float, bool]],
                     alike: list[int], surrounds: dict[int, float]
                     ) -> dict[int, tuple[float, bool]]:
    """Confirm a look-alike node (it passes the keypoint and appearance tests) whose surround
    fell short of the bar but reaches ``goal_min_surround_placed``, when the goal image's
    depth vouches for its place: the layout fits at least ``goal_placed_min_fit``
    (:func:`~dgn_ros.core.goal_geometry.scan_fit`) and at least ``goal_placed_min_context``
    of the goal image's other objects stand where it shows them round it (or their places
    are not known). The ring round a small goal seen from afar in other light falls short of
    the goal image's: a bowl on a counter, seen from 0.8 m with colours 0.94, its place 0.84
    and its company 0.95 like the goal image's, had 0.53 for its ring and was taken only as
    the best guess 75 m later (dev-D's dev-0-2). Another bowl on a counter alike (place 0.89)
    had 0.22 (dev-19-2): the ring still has a say. The place test still ranks the look-alikes
    confirmed; 0: off."""
    bar = ctx.cfg.goal_min_surround_placed
    if bar <= 0 or ctx.goal_fit is None:
        return out
    result = dict(out)
    for nid in alike:
        if result[nid][1] or surrounds.get(nid, -1.0) < bar:
            continue
        share = ctx.goal_context(nid) if ctx.goal_context is not None else None
        if (share is None or share >= ctx.cfg.goal_placed_min_context) and \
                ctx.goal_fit(nid) >= ctx.cfg.goal_placed_min_fit:
            result[nid] = (result[nid][0], True)
    return result


def goal_surround_bar(goal: GoalDescription, cfg: DecisionConfig) -> float:
    """The surround similarity a goal node needs (0: no surround test): ``goal_min_surround``,
    or ``goal_min_surround_clipped`` when the goal image holds less than
    ``goal_surround_min_coverage`` of the ring round the goal
    (:func:`~dgn_ros.core.appearance.surround_coverage`); 0 when the goal has no surround
    histogram or ``goal_min_surround`` is 0.

    The ring of a goal that fills its image is a strip at the image's edges, unlike the ring
    the robot's views show round it: at 0.6, a fridge filling the goal image (0.52 from the
    robot's view at 0.8 m, 0.88 for its own colours) was left for a search of the whole
    house (dev-D's dev-110-1: 56 m driven, 4.5 m with the lower bar). Some of the strip still
    speaks, so the clipped bar is lowered rather than dropped: beds in another bedroom had
    0.10 and 0.08 (dev-31-2, dev-16-1), dining tables in another room 0.24 and 0.28
    (dev-91-0, dev-82-1), the television and the fridge that were the goals 0.43 and 0.52
    (dev-14-2, dev-110-1)."""
    if cfg.goal_min_surround <= 0 or goal.surround.size == 0:
        return 0.0
    if goal.surround_coverage >= cfg.goal_surround_min_coverage:
        return cfg.goal_min_surround
    return cfg.goal_min_surround_clipped


def _context_test(ctx: DecisionContext, out: dict[int, tuple[float, bool]]
                  ) -> dict[int, tuple[float, bool]]:
    """Unconfirm a confirmed goal node round which less than ``goal_min_context`` of the goal
    image's other objects stand where the goal image shows them, of those whose places the
    map has seen (:func:`~dgn_ros.core.goal_geometry.context_share`): the goal is the one
    instance of its category with that company. A sink whose goal image shows a toilet
    beside it is not the kitchen's, even when the kitchen's is the only sink seen so far,
    which the place test cannot judge (it compares look-alikes); dev's dev-9-0 was that
    Done, and dev-C's dev-35-0 and dev-60-0 were Dones at a chair round another table. A
    node whose company's places the map has not seen yet is not judged (share None), so a
    goal seen from afar is still approached as confirmed. m is left as it is: the best guess
    at the end of the budget is still the best match."""
    if ctx.goal_context is None or ctx.cfg.goal_min_context <= 0:
        return out
    result = {}
    for nid, (m, ok) in out.items():
        if ok:
            share = ctx.goal_context(nid)
            ok = share is None or share >= ctx.cfg.goal_min_context
        result[nid] = (m, ok)
    return result


def _place_test(ctx: DecisionContext, out: dict[int, tuple[float, bool]], alike: list[int]
                ) -> dict[int, tuple[float, bool]]:
    """Unconfirm a confirmed goal node whose place fits the goal image's layout
    ``goal_geometry_margin`` worse than another look-alike node's, or worse than
    ``goal_geometry_min_fit``. The look-alikes (``alike``) pass the keypoint and appearance
    tests, whatever their surround: copies of one asset (a node that looks otherwise is another
    object, whatever its place; a true goal whose surround was seen badly still counts).
    Needs the goal's depth; the fits are computed only when some node is confirmed."""
    margin, least = ctx.cfg.goal_geometry_margin, ctx.cfg.goal_geometry_min_fit
    if margin <= 0 or ctx.goal_fit is None or not any(ok for _, ok in out.values()):
        return out
    if len(alike) < 2 and least <= -1.5:
        return out
    fits = {nid: ctx.goal_fit(nid) for nid in alike}
    bar = max(max(fits.values()) - margin, least)
    return {nid: (m, ok and fits[nid] >= bar) for nid, (m, ok) in out.items()}


def _place_fits(ctx: DecisionContext, confirmed: list[int]) -> dict[int, float] | None:
    """The place test's fits of several confirmed goal nodes, or None (one node, or no
    place test). Confirmed copies of one asset differ in m only by how each was seen (their
    appearance and surround are alike), so the fit, the one feature that tells them apart,
    ranks them: on dev-C (a third dev set) this won dev-123-0 and dev-57-0, where the best m
    was a copy and the best fit the goal. The fits are the ones the place test computed."""
    if len(confirmed) < 2 or ctx.cfg.goal_geometry_margin <= 0 or ctx.goal_fit is None:
        return None
    return {nid: ctx.goal_fit(nid) for nid in confirmed}


def _context_shares(ctx: DecisionContext, confirmed: list[int]) -> dict[int, float] | None:
    """The context test's shares of confirmed goal nodes ranked by their fits
    (:func:`_place_fits`), added to the fits when every one of them is judged; None when one
    is not (its company's places not seen yet: no share to weigh against another's) or the
    context test cannot run. The fit of chairs round one table differs by a few hundredths
    from copy to copy; where the goal image's company stands tells them apart better: on
    dev-D this won dev-67-2 (fits 0.32 and 0.29 for the copy and the goal chair, shares
    0.56 and 0.67) and lost no episode."""
    if ctx.goal_context is None or ctx.cfg.goal_min_context <= 0:
        return None
    shares = {nid: ctx.goal_context(nid) for nid in confirmed}
    if any(v is None for v in shares.values()):
        return None
    return {nid: float(v) for nid, v in shares.items()}


def _dist(ctx: DecisionContext, nid: int) -> float:
    p = ctx.ikg.node(nid)["position"]
    return math.hypot(p[0] - ctx.robot_xy[0], p[1] - ctx.robot_xy[1])


def goal_distance(ikg: InternalKnowledgeGraph, cfg: DecisionConfig, nid: int,
                  xy: Sequence[float]) -> float:
    """The distance from ``xy`` to goal node ``nid`` that Done is judged by: to its footprint
    with ``goal_by_footprint`` (never less than the distance to the object: see
    :meth:`InternalKnowledgeGraph.distance_to_instance`), else to its centre."""
    if cfg.goal_by_footprint:
        return ikg.distance_to_instance(nid, xy)
    p = ikg.node(nid)["position"]
    return math.hypot(float(p[0]) - float(xy[0]), float(p[1]) - float(xy[1]))


def _goal_decision(ctx: DecisionContext, matches: dict[int, tuple[float, bool]],
                   unconfirmed: bool = False) -> Decision | None:
    """Approach the best confirmed goal node, or say Done at it: the highest m, nearest on a
    tie, or among several confirmed with the place test, the best fit (:func:`_place_fits`)
    plus, when the context test has judged each, its share (:func:`_context_shares`), plus
    ``goal_pursuit_margin`` for the one the robot is on its way to (``ctx.goal_pursued``):
    dev-D's dev-8-2 turned back from the goal chair to a copy 2.2 m from it, said Done there,
    when the copy's fit plus share rose 0.01 above the goal's.
    With ``unconfirmed`` (nothing else is left to explore) the best goal-category node counts
    even though its features did not confirm it: the robot's best guess beats giving up."""
    pool = [nid for nid, (_, ok) in matches.items() if ok or unconfirmed]
    if not pool:
        return None
    fits = _place_fits(ctx, pool) if not unconfirmed else None
    if fits is not None:
        shares = _context_shares(ctx, pool) or {}
        keep = ctx.cfg.goal_pursuit_margin
        best = min(pool, key=lambda n: (-(fits[n] + shares.get(n, 0.0)
                                          + (keep if n == ctx.goal_pursued else 0.0)),
                                        -matches[n][0], _dist(ctx, n), n))
    else:
        best = min(pool, key=lambda n: (-matches[n][0], _dist(ctx, n), n))
    p = ctx.ikg.node(best)["position"]
    xy = (float(p[0]), float(p[1]))
    d = goal_distance(ctx.ikg, ctx.cfg, best, ctx.robot_xy)
    what = "goal matched" if matches[best][1] else "best unconfirmed goal candidate"
    at_approach = ctx.at_goal_approach and ctx.goal_approach_node in (None, best)
    if d <= ctx.cfg.success_radius_m or at_approach:
        return Decision("done", best, xy, is_goal=True, confirmed=matches[best][1],
                        reason=f"{what} (m={matches[best][0]:.2f}) at {d:.2f} m")
    return Decision("instance", best, xy, is_goal=True, confirmed=matches[best][1],
                    reason=f"{what} (m={matches[best][0]:.2f}), approaching")


def preempting_goal(ctx: DecisionContext) -> Decision | None:
    """The goal decision that ends whatever the robot is doing: a confirmed goal node, or,
    once the step budget is nearly spent (``guess_reserve_steps``), the best unconfirmed one.
    Both rules put it first, so the navigator asks only this between decisions (while a scan
    turns or a path is followed) instead of running the whole rule each step."""
    matches = goal_match_degrees(ctx)
    goal = _goal_decision(ctx, matches)
    if goal is not None:
        return goal
    if _budget_nearly_spent(ctx):
        return _goal_decision(ctx, matches, unconfirmed=True)
    return None


def _budget_nearly_spent(ctx: DecisionContext) -> bool:
    """``guess_reserve_steps`` decisions or fewer are left in the goal's step budget."""
    reserve = ctx.cfg.guess_reserve_steps
    return reserve > 0 and ctx.steps_left is not None and ctx.steps_left <= reserve


def _explore_or_best_guess(ctx: DecisionContext, matches: dict[int, tuple[float, bool]],
                           explore: Callable[[DecisionContext], "Decision"]) -> "Decision":
    """Explore; when nothing is left to explore, or the step budget is nearly spent
    (``guess_reserve_steps``), go to the best unconfirmed goal candidate. Nothing is left
    once no frontier is reachable at the narrow-passage inflation either (``can_narrow``)
    and the coverage search is done."""
    if _budget_nearly_spent(ctx):
        guess = _goal_decision(ctx, matches, unconfirmed=True)
        if guess is not None:
            return guess
    d = explore(ctx)
    if d.kind == "none" and ctx.can_narrow and ctx.grid is not None:
        # a doorway beside furniture is often closed at the robot's inflation: the rooms
        # beyond it are worth more than the nooks the coverage search would visit first
        return Decision("none", reason="no frontier reachable at the robot's radius")
    if d.kind == "none":
        covered = cover_unvisited(ctx)
        if covered.kind == "explore":
            return covered
        guess = _goal_decision(ctx, matches, unconfirmed=True)
        if guess is not None:
            return guess
        final = ctx.cfg.coverage_final_radius_m
        if 0.0 < final < ctx.cfg.coverage_radius_m:
            covered = cover_unvisited(ctx, final)
            if covered.kind == "explore":
                return covered
    return d


def cover_unvisited(ctx: DecisionContext, radius: float | None = None) -> Decision:
    """With no frontier left, the nearest reachable free cell farther than ``radius``
    (default ``coverage_radius_m``) from everywhere the robot has been (and from every
    exploration target it reached, or gave up on from nearby): a fully mapped room still
    hides what is too small to be detected from across it, and the robot used to say Done
    there with half its budget left. Each target reached covers its surroundings, so the
    search ends once every reachable cell is within the radius of the robot's path."""
    radius = ctx.cfg.coverage_radius_m if radius is None else radius
    grid = ctx.grid
    if radius <= 0 or grid is None:
        return Decision("none", reason="no candidate instance, no frontier, no coverage search")
    import cv2

    pts = np.array(list(ctx.travelled_xy) + list(ctx.explored_xy) + [ctx.robot_xy],
                   dtype=np.float64).reshape(-1, 2)
    cells = grid.world_to_cells(pts)
    inside = ((cells[:, 0] >= 0) & (cells[:, 0] < grid.shape[0]) &
              (cells[:, 1] >= 0) & (cells[:, 1] < grid.shape[1]))
    seeds = np.ones(grid.shape, dtype=np.uint8)
    seeds[cells[inside, 0], cells[inside, 1]] = 0
    far = cv2.distanceTransform(seeds, cv2.DIST_L2, 5) * grid.resolution > radius
    cand = grid.free() & far
    reach = ctx.reachable() if ctx.reachable is not None else None
    if reach is not None:
        cand &= reach
    if not cand.any():
        return Decision("none", reason="no candidate instance, no frontier, all covered")
    rc = np.argwhere(cand)
    xy = grid.cells_to_world(rc)
    d = np.hypot(xy[:, 0] - ctx.robot_xy[0], xy[:, 1] - ctx.robot_xy[1])
    i = int(np.argmin(d))
    return Decision("explore", None, (float(xy[i, 0]), float(xy[i, 1])),
                    reason=f"no frontier left: nearest place not yet passed within "
                           f"{radius:g} m ({d[i]:.2f} m)")


def _frontiers(ctx: DecisionContext) -> list:
    """Frontier clusters without the cells near reached exploration targets and, when the
    context knows it, without the cells the robot cannot reach."""
    assert ctx.grid is not None
    fronts = ctx.grid.frontiers(ctx.cfg.min_frontier_cells)
    reach = ctx.reachable() if ctx.reachable is not None else None
    if reach is not None:
        reach = _near_through_open(ctx, reach)
    if not ctx.explored_xy and reach is None:
        return fronts
    done = np.array(ctx.explored_xy, dtype=np.float64).reshape(-1, 2)
    keep = []
    for f in fronts:
        ok = np.ones(len(f.cells), dtype=bool)
        if reach is not None:
            ok &= reach[f.cells[:, 0], f.cells[:, 1]]
        if len(done):
            xy = ctx.grid.cells_to_world(f.cells)
            ok &= ~(np.hypot(xy[:, None, 0] - done[None, :, 0], xy[:, None, 1] - done[None, :, 1])
                    <= ctx.cfg.visit_radius_m).any(axis=1)
        if ok.sum() >= ctx.cfg.min_frontier_cells:
            keep.append(type(f)(f.cells[ok], f.centroid_xy))
    keep.sort(key=lambda f: -f.size)
    return keep


def _near_through_open(ctx: DecisionContext, mask: np.ndarray) -> np.ndarray:
    """The cells within ``reach_tolerance_cells`` of ``mask`` without crossing an occupied
    cell. A plain dilation reached across walls: through a window the depth camera maps a
    strip of floor outside the house that no view can clear, and with the robot beside the
    wall a reachable cell lies two cells from its frontier."""
    assert ctx.grid is not None
    return grow_within(mask, ~ctx.grid.occupied(), math.ceil(ctx.reach_tolerance_cells))


def explore_nearest_frontier(ctx: DecisionContext) -> Decision:
    """Go to the frontier cell nearest to the robot (clusters >= min_frontier_cells; cells near
    already-reached exploration targets are ignored).

    Nearest in a straight line, or by driving distance when the context measures it
    (``path_distances``, ``decision.frontier_distance: driving``): a frontier beyond a wall
    can be 0.8 m away in a straight line and 20 m by the corridor. On dev the straight line
    finds more goals all the same (the unknown beyond a wall is often the next room, which
    the driving choice leaves for the nooks of this one), so it stays the default.
    """
    if ctx.grid is None:
        return Decision("none", reason="no map yet")
    fronts = _frontiers(ctx)
    if not fronts:
        return Decision("none", reason="no candidate instance and no frontier")
    if ctx.path_distances is not None:
        d = _nearest_frontier_by_path(ctx, fronts)
        if d is not None:
            return d
    best_xy, best_cost, best_d, best_size, best_s = None, math.inf, math.inf, 0, 0.0
    for f in fronts:
        xy = ctx.grid.cells_to_world(f.cells)
        d = np.hypot(xy[:, 0] - ctx.robot_xy[0], xy[:, 1] - ctx.robot_xy[1])
        i = int(np.argmin(d))
        at = (float(xy[i, 0]), float(xy[i, 1]))
        s = frontier_prior(ctx, at)
        gain = frontier_gain(ctx, at)
        # a bonus only: the doorway out of a room of the wrong kind is beside that room's
        # objects too (with a penalty dev-0-0's robot left the frontier 2.3 m away toward
        # the bedroom for one 6.9 m away)
        room = max(0.0, ctx.room_affinity(at)) if ctx.room_affinity is not None else 0.0
        cost = float(d[i]) - ctx.cfg.frontier_prior_weight_m * s \
            - ctx.cfg.frontier_gain_weight_m * gain / 100.0 \
            - ctx.cfg.frontier_room_weight_m * room
        if cost < best_cost:
            best_xy, best_cost, best_d, best_size, best_s, best_g, best_r = \
                at, cost, float(d[i]), f.size, s, gain, room
    prompt = f", prompt {best_s:.2f}" if ctx.cfg.frontier_prior_weight_m > 0 else ""
    if ctx.cfg.frontier_gain_weight_m > 0:
        prompt += f", {best_g} unknown cells in view"
    if ctx.room_affinity is not None:
        prompt += f", room affinity {best_r:+.2f}"
    return Decision("explore", None, best_xy, reason=f"nearest frontier ({best_size} cells, "
                                                     f"{best_d:.2f} m{prompt})")


def frontier_gain(ctx: DecisionContext, xy: tuple[float, float]) -> int:
    """The unknown cells a view from a frontier cell would show (0 when the weight is off or
    the context cannot tell). The nearest frontier is often a nook behind furniture whose
    few unknown cells a glance clears, while a doorway beside it opens onto a room."""
    if ctx.cfg.frontier_gain_weight_m <= 0 or ctx.unknown_in_view is None:
        return 0
    return int(ctx.unknown_in_view(xy))


def frontier_prior(ctx: DecisionContext, xy: tuple[float, float]) -> float:
    """The EKG's prompt at a frontier cell: the summed P(c_i | c_target) of the IKG instances
    within ``frontier_prior_radius_m`` of it, capped at 1 (0 when the weight is off).

    Eq. 5 prompts only instances above tau; most goal categories have one or no category
    above it (P is a distribution over about 100 categories), so most of a search follows
    the plain nearest frontier. Summed, the weaker correlations still say which room lies
    behind a frontier."""
    if ctx.cfg.frontier_prior_weight_m <= 0:
        return 0.0
    r = ctx.cfg.frontier_prior_radius_m
    total = 0.0
    for nid in ctx.ikg.node_ids:
        data = ctx.ikg.node(nid)
        p = data["position"]
        if math.hypot(float(p[0]) - xy[0], float(p[1]) - xy[1]) <= r:
            total += ctx.prior(data["category"])
    return min(1.0, total)


def _nearest_frontier_by_path(ctx: DecisionContext, fronts: list) -> Decision | None:
    """The frontier cell nearest to the robot by driving distance: the driving search stops
    at the first free cell within ``reach_tolerance_cells`` of a frontier cell (frontier cells
    lie beside unknown space, often inside the inflation of a wall), and the target is the
    frontier cell nearest to it. None when no frontier can be driven to."""
    assert ctx.grid is not None
    shape = ctx.grid.shape
    cells = np.concatenate([f.cells for f in fronts])
    owner = np.concatenate([np.full(len(f.cells), k) for k, f in enumerate(fronts)])
    mask = np.zeros(shape, dtype=bool)
    mask[cells[:, 0], cells[:, 1]] = True
    ends = _near_through_open(ctx, mask)
    dist = ctx.path_distances(ends)
    if dist is None:
        return None
    near = ends & np.isfinite(dist)
    if not near.any():
        return None
    flat = np.flatnonzero(near)
    end = flat[int(np.argmin(dist.reshape(-1)[flat]))]
    er, ec = divmod(int(end), shape[1])
    k = int(np.argmin(np.hypot(cells[:, 0] - er, cells[:, 1] - ec)))
    xy = ctx.grid.cells_to_world(cells[k:k + 1])[0]
    metres = float(dist[er, ec]) + float(np.hypot(cells[k, 0] - er, cells[k, 1] - ec)
                                         ) * ctx.grid.resolution
    return Decision("explore", None, (float(xy[0]), float(xy[1])),
                    reason=f"nearest frontier ({fronts[int(owner[k])].size} cells, "
                           f"{metres:.2f} m to drive)")


def explore_largest_frontier(ctx: DecisionContext) -> Decision:
    """The authors' "largest free area": the biggest frontier cluster, its cell nearest its
    centroid."""
    if ctx.grid is None:
        return Decision("none", reason="no map yet")
    fronts = _frontiers(ctx)
    if not fronts:
        return Decision("none", reason="no candidate instance and no frontier")
    f = fronts[0]
    xy = ctx.grid.cells_to_world(f.cells)
    i = int(np.argmin(np.hypot(xy[:, 0] - f.centroid_xy[0], xy[:, 1] - f.centroid_xy[1])))
    return Decision("explore", None, (float(xy[i, 0]), float(xy[i, 1])),
                    reason=f"largest frontier ({f.size} cells)")


def g_fre(sigma: np.ndarray) -> np.ndarray:
    """Eq. 6: ``g_fre(v_i) = -sigma(v_i) / max_k sigma(v_k)``."""
    sigma = np.asarray(sigma, dtype=np.float64)
    top = sigma.max() if sigma.size else 0.0
    return -sigma / top if top > 0 else np.zeros_like(sigma)


def g_dis(distances: np.ndarray) -> np.ndarray:
    """Distance term of Eq. 5: ``d_i / max_k d_k`` in [0, 1], farther is higher."""
    d = np.asarray(distances, dtype=np.float64)
    top = d.max() if d.size else 0.0
    return d / top if top > 0 else np.zeros_like(d)


def g_target(same_category: np.ndarray, degree: np.ndarray) -> np.ndarray:
    """Goal term of Eq. 5: ``(1 + m) / 2`` for the goal category, 0 otherwise."""
    return np.where(np.asarray(same_category, bool), 0.5 * (1.0 + np.asarray(degree)), 0.0)


def priority(gt: np.ndarray, gf: np.ndarray, gd: np.ndarray, prob: np.ndarray) -> np.ndarray:
    """Eq. 5: ``p(v_i) = g_target(v_i) + g_fre(v_i) + g_dis(v_i) + P(c_i | c_j)``."""
    return np.asarray(gt) + np.asarray(gf) + np.asarray(gd) + np.asarray(prob)


def _explained_by_rejected_goal(ctx: DecisionContext, matches: dict[int, tuple[float, bool]]
                                ) -> set[int]:
    """The instances of other categories within ``rejected_goal_radius_m`` of a goal-category
    node the robot went to (visited) and that is not confirmed.

    P(c_i | c_target) of Eq. 5 says that c_i stands near the goal's category; the EKG counts
    neighbours within ``ekg.neighbour_radius_m`` (1.5 m). Beside a goal-category instance the
    robot has looked at closely and rejected, that nearness is explained by the rejected one:
    going to each chair round a dining table that is not the goal's shows nothing new (dev-C's
    dev-79-0 toured the chairs of the wrong dining table for 260 steps)."""
    radius = ctx.cfg.rejected_goal_radius_m
    if radius <= 0:
        return set()
    ikg = ctx.ikg
    rejected = [ikg.node(n)["position"] for n in ikg.nodes_of(ctx.goal.category)
                if ikg.node(n)["visited"] and not matches.get(n, (0.0, False))[1]]
    if not rejected:
        return set()
    at = np.array([[float(p[0]), float(p[1])] for p in rejected])
    out = set()
    for nid in ikg.node_ids:
        data = ikg.node(nid)
        if data["category"] == ctx.goal.category:
            continue
        p = data["position"]
        if np.hypot(at[:, 0] - float(p[0]), at[:, 1] - float(p[1])).min() <= radius:
            out.add(nid)
    return out


class PriorityRule:
    """Eq. 5 (the paper's rule, the default)."""

    name = "priority"

    def decide(self, ctx: DecisionContext) -> Decision:
        matches = goal_match_degrees(ctx)
        goal = _goal_decision(ctx, matches)
        if goal is not None:
            return goal
        ikg = ctx.ikg
        ids = ikg.node_ids
        if not ids:
            return _explore_or_best_guess(ctx, matches, explore_nearest_frontier)
        sigma_all = np.array([ikg.node(n)["sigma"] for n in ids], dtype=np.float64)
        fre_all = g_fre(sigma_all)
        cand, probs, degs, fres = [], [], [], []
        explained = _explained_by_rejected_goal(ctx, matches)
        for k, nid in enumerate(ids):
            data = ikg.node(nid)
            if data["visited"] or nid in ctx.excluded or nid in explained:
                continue
            p = ctx.prior(data["category"])
            if p > ctx.cfg.tau or nid in matches:
                cand.append(nid)
                probs.append(p)
                degs.append(matches.get(nid, (0.0, False))[0])
                fres.append(fre_all[k])
        if not cand:
            return _explore_or_best_guess(ctx, matches, explore_nearest_frontier)
        same = np.array([n in matches for n in cand])
        gt = ctx.cfg.goal_term_weight * g_target(same, np.array(degs))
        raw = g_dis(np.array([_dist(ctx, n) for n in cand]))
        gd = 1.0 - raw if ctx.cfg.distance_preference == "nearer" else raw
        if ctx.cfg.goal_candidate_distance == "nearer":
            gd = np.where(same, 1.0 - raw, gd)
        pr = priority(gt, np.array(fres), gd, np.array(probs))
        best = int(np.argmax(pr))
        nid = cand[best]
        pos = ikg.node(nid)["position"]
        return Decision("instance", nid, (float(pos[0]), float(pos[1])), float(pr[best]),
                        reason=f"Eq. 5 best of {len(cand)} candidates",
                        terms={"g_target": float(gt[best]), "g_fre": float(fres[best]),
                               "g_dis": float(gd[best]), "P": float(probs[best])})


class FallbackChainRule:
    """The authors' code's fallback chain (for comparison with Eq. 5)."""

    name = "fallback"

    def decide(self, ctx: DecisionContext) -> Decision:
        matches = goal_match_degrees(ctx)
        goal = _goal_decision(ctx, matches)
        if goal is not None:
            return goal
        ikg = ctx.ikg
        best, best_key = None, None
        for nid in ikg.node_ids:
            data = ikg.node(nid)
            if data["visited"] or nid in ctx.excluded:
                continue
            p = ctx.prior(data["category"])
            if p >= ctx.cfg.tau:
                key = (-p, _dist(ctx, nid), nid)
                if best_key is None or key < best_key:
                    best, best_key = nid, key
        if best is not None:
            pos = ikg.node(best)["position"]
            return Decision("instance", best, (float(pos[0]), float(pos[1])), -best_key[0],
                            reason="most correlated unvisited instance")
        doors = [n for c in DOOR_CATEGORIES for n in ikg.nodes_of(c)
                 if not ikg.node(n)["visited"] and n not in ctx.excluded]
        if doors:
            nid = min(doors, key=lambda n: (_dist(ctx, n), n))
            pos = ikg.node(nid)["position"]
            return Decision("instance", nid, (float(pos[0]), float(pos[1])), reason="door")
        return _explore_or_best_guess(ctx, matches, explore_largest_frontier)


def make_rule(name: str) -> DecisionRule:
    """The rule named in ``decision.rule``."""
    if name == "priority":
        return PriorityRule()
    if name == "fallback":
        return FallbackChainRule()
    raise ValueError(f"decision.rule must be 'priority' or 'fallback', got {name!r}")
