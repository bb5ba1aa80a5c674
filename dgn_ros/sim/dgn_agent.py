"""DGN agents for the harness, on the core's :class:`~dgn_ros.core.navigator.Navigator`.

The same Navigator object the ROS decision node drives, fed from the simulator's frames through
the harness's perception (ground truth or noisy): a result measured here is the result of the
code the robot runs. Three rows of the paper's Table III:

- ``dgn``: full DGN;
- ``dgn-no-ekg``: random prompts instead of P(c_i | c_target) (``navigator.use_ekg: false``);
- ``dgn-no-ikg``: no memory, the most correlated object in view (``navigator.use_ikg: false``);

and one the paper does not have: ``dgn-no-prompts``, no EKG at all (``navigator.use_prompts:
false``: Eq. 5 weighs the goal-category instances alone, the frontiers do the rest). Random
prompts measure what wrong knowledge costs, this what the EKG's knowledge earns.

The goal is recognised from the goal image with the same perception the agent uses
(:func:`goal_detection`); its keypoints (F_int, ``perception.keypoints``) let the navigator tell
the goal instance from other objects of its category, as each observation's keypoints let the
IKG tell instances apart.
"""

from __future__ import annotations

from collections.abc import Callable

from dgn_ros.core.appearance import instance_histograms, surround_coverage
from dgn_ros.core.config import load_config as load_dgn_config
from dgn_ros.core.decision import GoalDescription
from dgn_ros.core.ekg import ExternalKnowledgeGraph
from dgn_ros.core.goal_geometry import GoalContextObject, GoalImageGeometry
from dgn_ros.core.navigator import Navigator
from dgn_ros.core.vocabulary import COCO_TO_THOR
from dgn_ros.sim.episodes import Episode
from dgn_ros.sim.perception import Detection, keypoints_of, to_observations
from dgn_ros.sim.simulator import Frame

VARIANTS: dict[str, dict[str, bool]] = {
    "dgn": {"use_ekg": True, "use_ikg": True, "use_prompts": True},
    "dgn-no-ekg": {"use_ekg": False, "use_ikg": True, "use_prompts": True},
    "dgn-no-ikg": {"use_ekg": True, "use_ikg": False, "use_prompts": True},
    "dgn-no-prompts": {"use_ekg": True, "use_ikg": True, "use_prompts": False},
}

_EKG: ExternalKnowledgeGraph | None = None


def _shared_ekg() -> ExternalKnowledgeGraph:
    global _EKG
    if _EKG is None:
        _EKG = ExternalKnowledgeGraph.load()
    return _EKG


def goal_detection(frame: Frame, perception, use_depth: bool = True) -> Detection | None:
    """The goal's detection in the goal image (its category, and its pixels for F_int).

    The rule is :func:`dgn_ros.perception.goal.choose_goal`, shared with perception_node's
    ``describe_goal_image``: the object the goal image faces (the goal image is taken facing
    the goal's centre), COCO-covered categories first - not the largest detection, which is
    often the surface the goal stands on. With ``use_depth`` the goal image's depth is used
    too (the rule's cues 4 and 5: what is near, and the object on the surface). None when
    nothing qualifies (the agent then knows no goal: it is never told the episode's category).
    The depth rule's range is the perception config's ``goal_max_depth_m``.
    """
    return goal_detections(frame, perception, use_depth)[0]


def goal_detections(frame: Frame, perception, use_depth: bool = True
                    ) -> tuple[Detection | None, list[Detection]]:
    """The goal's detection (:func:`goal_detection`) and the goal image's other detections,
    from one run of the perception (the noisy mode draws anew on each)."""
    from dgn_ros.perception.goal import GoalCandidate, choose_goal, detection_depth_m

    h, w = frame.rgb.shape[:2]
    dets = perception.detect(frame)
    cands = [GoalCandidate(d.category, d.bbox, d.mask, d.score,
                           detection_depth_m(frame.depth_m, d.mask, d.bbox) if use_depth
                           else None) for d in dets]
    pick = choose_goal(cands, w, h, preferred=COCO_TO_THOR.values(),
                       min_pixels=_MIN_GOAL_PIXELS,
                       max_depth_m=perception.config.goal_max_depth_m)
    if pick is None:
        return None, dets
    return dets[pick], dets[:pick] + dets[pick + 1:]


def goal_category(frame: Frame, perception) -> str | None:
    """The goal's category, recognised from the goal image (:func:`goal_detection`)."""
    det = goal_detection(frame, perception)
    return det.category if det is not None else None


def goal_description(frame: Frame, perception, min_keypoints: int = 1,
                     use_depth: bool = True) -> GoalDescription | None:
    """What the navigator looks for: the goal image's category and F_int (Sec. III-A.1),
    and with ``use_depth`` the goal image's depth (where the goal was: copies told apart).

    F_int is the keypoints of the goal image inside the goal detection's mask (box in onnx
    mode), from the perception's extractor. A goal with fewer than ``min_keypoints`` (the
    decision's ``goal_min_matches``) could never be confirmed by matching, so it is described
    by its category alone - the category-only behaviour, not a goal that can never be reached.
    None when the perception recognises nothing in the goal image: the agent then knows no
    goal (it never falls back to the episode's true category, which would leak ground truth
    into the onnx and noisy modes).
    """
    det, others = goal_detections(frame, perception, use_depth)
    if det is None:
        return None
    category = det.category
    appearance, surround = instance_histograms(frame.rgb, det.mask, det.bbox,
                                               perception.config.appearance)
    coverage = surround_coverage(det.bbox, frame.rgb.shape[1], frame.rgb.shape[0])
    context = tuple(GoalContextObject(d.category, d.bbox, d.mask) for d in others)
    geometry = GoalImageGeometry(frame.depth_m, frame.K, det.bbox, det.mask, context) \
        if use_depth else None
    extractor = getattr(perception, "extractor", None)
    kps = keypoints_of(frame, det, extractor) if extractor is not None else None
    if kps is None or len(kps) < min_keypoints:
        return GoalDescription(category, appearance=appearance, surround=surround,
                               geometry=geometry, surround_coverage=coverage)
    return GoalDescription(category, kps.points, kps.descriptors, appearance, surround,
                           geometry, coverage)


_MIN_GOAL_PIXELS = 20


class DGNAgent:
    needs_frames = True

    def __init__(self, perception, variant: str, sim_step_m: float, sim_rotate_deg: float,
                 dgn_config: str = "", goal_depth: bool = True):
        overrides = {"navigator": VARIANTS[variant],
                     "planning": {"move_step_m": sim_step_m, "rotate_step_deg": sim_rotate_deg}}
        cfg = load_dgn_config(dgn_config or None, overrides=overrides)
        # each agent gets a private copy of the EKG: online updates stay within one run
        self.navigator = Navigator(cfg, ExternalKnowledgeGraph.from_dict(_shared_ekg().to_dict()))
        self.perception = perception
        self.goal_depth = goal_depth

    def reset(self, episode: Episode, goal_frame: Frame | None) -> None:
        assert goal_frame is not None
        self.navigator.reset()
        self.goal = goal_description(goal_frame, self.perception,
                                     self.navigator.cfg.decision.goal_min_matches,
                                     use_depth=self.goal_depth)
        if self.goal is None:
            # nothing recognised in the goal image: the episode ends at once, unsuccessful
            self.goal_category = ""
            self.failure = "goal image: the perception recognised no object in it"
            return
        self.failure = ""
        self.navigator.set_goal(self.goal, episode.max_steps)
        self.goal_category = self.navigator.goal.category  # recorded with the result

    @property
    def activity(self) -> str:
        """What the last action was for (:attr:`Navigator.activity`)."""
        return self.navigator.activity if self.goal is not None else ""

    def act(self, frame: Frame | None) -> str:
        assert frame is not None
        if self.goal is None:
            return "Done"
        obs = to_observations(frame, self.perception.detect(frame),
                              getattr(self.perception, "extractor", None),
                              self.perception.config.max_depth_m,
                              self.perception.config.appearance)
        return self.navigator.step(obs, frame.depth_m, frame.K, frame.T_map_camera,
                                   frame.robot_pose, frame.stamp)


def register(register_agent: Callable) -> list[str]:
    for name in VARIANTS:
        register_agent(name, lambda ctx, name=name: DGNAgent(
            ctx.perception, name, ctx.config.simulator.step_m, ctx.config.simulator.rotate_deg,
            ctx.config.evaluation.dgn_config, ctx.config.evaluation.goal_depth))
    return list(VARIANTS)
