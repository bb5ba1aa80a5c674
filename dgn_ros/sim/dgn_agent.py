"""DGN agents for the harness, on the core's :class:`~dgn_ros.core.navigator.Navigator`.

The same Navigator object the ROS decision node drives, fed from the simulator's frames through
the harness's perception (ground truth or noisy): a result measured here is the result of the
code the robot runs. Three rows of the paper's Table III:

- ``dgn``: full DGN;
- ``dgn-no-ekg``: random prompts instead of P(c_i | c_target) (``navigator.use_ekg: false``);
- ``dgn-no-ikg``: no memory, the most correlated object in view (``navigator.use_ikg: false``).

The goal category is recognised from the goal image with the same perception the agent uses:
the detection with the most pixels in the central half of the image.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dgn_ros.core.config import load_config as load_dgn_config
from dgn_ros.core.decision import GoalDescription
from dgn_ros.core.ekg import ExternalKnowledgeGraph
from dgn_ros.core.navigator import Navigator
from dgn_ros.core.vocabulary import COCO_TO_THOR, coco_to_thor
from dgn_ros.sim.episodes import Episode
from dgn_ros.sim.perception import to_observations
from dgn_ros.sim.simulator import Frame

VARIANTS: dict[str, dict[str, bool]] = {
    "dgn": {"use_ekg": True, "use_ikg": True},
    "dgn-no-ekg": {"use_ekg": False, "use_ikg": True},
    "dgn-no-ikg": {"use_ekg": True, "use_ikg": False},
}

_EKG: ExternalKnowledgeGraph | None = None


def _shared_ekg() -> ExternalKnowledgeGraph:
    global _EKG
    if _EKG is None:
        _EKG = ExternalKnowledgeGraph.load()
    return _EKG


def goal_category(frame: Frame, perception) -> str | None:
    """The goal's category, recognised from the goal image.

    The goal image is taken facing the goal's centre, so the goal's pixels straddle the
    image's central column and their centroid lies close to it. The old rule (most pixels in
    the central half) picked the surface the goal stands on - ``DiningTable`` under a laptop,
    ``Bed`` under a teddy bear, even ``SideTable`` - because it fills more of the image.
    Rule: among detections with at least ``_MIN_GOAL_PIXELS`` pixels whose mask crosses the
    central column, prefer categories the robot's detector can name (the COCO-covered
    AI2-THOR types of :data:`~dgn_ros.core.vocabulary.COCO_TO_THOR`, also the episodes' goal
    vocabulary; ground-truth perception reports furniture like ``SideTable`` too), then the
    one whose mask centroid is horizontally nearest the image centre.
    """
    h, w = frame.instance_ids.shape
    nameable = set(COCO_TO_THOR.values())
    best, best_key = None, None
    for det in perception.detect(frame):
        cols = np.nonzero(det.mask)[1]
        if cols.size < _MIN_GOAL_PIXELS or not (cols.min() <= w // 2 <= cols.max()):
            continue
        key = (coco_to_thor(det.category, nameable) is not None,
               -abs(float(cols.mean()) - 0.5 * w))
        if best_key is None or key > best_key:
            best, best_key = det.category, key
    return best


_MIN_GOAL_PIXELS = 20


class DGNAgent:
    needs_frames = True

    def __init__(self, perception, variant: str, sim_step_m: float, sim_rotate_deg: float):
        overrides = {"navigator": VARIANTS[variant],
                     "planning": {"move_step_m": sim_step_m, "rotate_step_deg": sim_rotate_deg}}
        cfg = load_dgn_config(overrides=overrides)
        # each agent gets a private copy of the EKG: online updates stay within one run
        self.navigator = Navigator(cfg, ExternalKnowledgeGraph.from_dict(_shared_ekg().to_dict()))
        self.perception = perception

    def reset(self, episode: Episode, goal_frame: Frame | None) -> None:
        self.navigator.reset()
        category = goal_category(goal_frame, self.perception) if goal_frame is not None else None
        self.navigator.set_goal(GoalDescription(category or episode.target_category))

    def act(self, frame: Frame | None) -> str:
        assert frame is not None
        obs = to_observations(frame, self.perception.detect(frame))
        return self.navigator.step(obs, frame.depth_m, frame.K, frame.T_map_camera,
                                   frame.robot_pose, frame.stamp)


def register(register_agent: Callable) -> list[str]:
    for name in VARIANTS:
        register_agent(name, lambda ctx, name=name: DGNAgent(
            ctx.perception, name, ctx.config.simulator.step_m, ctx.config.simulator.rotate_deg))
    return list(VARIANTS)
