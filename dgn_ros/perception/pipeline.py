"""The instance-aware module (Sec. III-A.1): RGB-D frame → 3-D instances with F_ext and F_int.

Detector → label mapped to the EKG vocabulary (AI2-THOR types, :func:`coco_to_thor`) → robust
depth in the box or mask → pinhole back-projection → map frame → keypoints inside the box
(F_int), the colour histogram of the mask or box (:mod:`dgn_ros.core.appearance`) and, with a
mask, its floor points, one per cell (:mod:`dgn_ros.core.footprint`) → F_ext
of every instance of the frame (Eq. 1-2, :func:`external_features`). The same
object serves the ROS perception node and the in-process evaluation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from dgn_ros.core.appearance import instance_histograms
from dgn_ros.core.features import external_features
from dgn_ros.core.footprint import footprint_from_points
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.vocabulary import COCO_TO_THOR, coco_to_thor
from dgn_ros.perception.backprojection import (
    CameraIntrinsics, backproject, depth_to_metres, mask_points, robust_depth, to_map)
from dgn_ros.perception.config import PerceptionConfig
from dgn_ros.perception.detectors import Detection, Detector, make_detector
from dgn_ros.perception.keypoints import KeypointExtractor, Keypoints, make_keypoint_extractor


@dataclass
class GoalImageDescription:
    """What :meth:`InstancePerception.describe_goal` found in a goal image."""

    category: str | None
    detection: Detection | None
    keypoints: np.ndarray
    descriptors: np.ndarray
    appearance: np.ndarray
    surround: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    #: the goal image's other detections of the vocabulary: (category, detection)
    context: list[tuple[str, Detection]] = field(default_factory=list)


@dataclass
class PerceptionResult:
    """What one frame yields: the instances, their F_ext rows, the raw detections, timings."""

    observations: list[InstanceObservation]
    fext: np.ndarray                      # (K, N) float32, Eq. 1-2, rows align with observations
    detections: list[Detection]
    keypoints: Keypoints | None
    timings_ms: dict[str, float] = field(default_factory=dict)


class InstancePerception:
    """Detector + keypoint extractor + back-projection, configured once, run per frame."""

    def __init__(self, detector: Detector, extractor: KeypointExtractor | None,
                 intrinsics: CameraIntrinsics, config: PerceptionConfig | None = None,
                 categories: Sequence[str] | None = None):
        self.detector = detector
        self.extractor = extractor
        self.intrinsics = intrinsics
        self.config = config or PerceptionConfig()
        #: the EKG vocabulary: F_ext columns; default all mapped AI2-THOR types, sorted
        self.categories = list(categories) if categories is not None else sorted(
            set(COCO_TO_THOR.values()))
        self._index = {c: i for i, c in enumerate(self.categories)}

    @classmethod
    def from_config(cls, config: PerceptionConfig, intrinsics: CameraIntrinsics,
                    categories: Sequence[str] | None = None,
                    id_to_category: dict[int, str] | None = None) -> "InstancePerception":
        """Build detector and extractor from the parameters (fetching models if needed)."""
        d = config.detector
        detector = make_detector(
            d.backend, d.model, d.class_names, d.input_size, d.score_threshold,
            d.iou_threshold, d.max_detections, config.threads, d.letterbox, id_to_category,
            d.min_mask_pixels)
        k = config.keypoints
        extractor = (None if k.backend == "none" else
                     make_keypoint_extractor(k.backend, k.model, k.max_keypoints, config.threads))
        return cls(detector, extractor, intrinsics, config, categories)

    def process(self, rgb: np.ndarray, depth: np.ndarray, t_map_camera: np.ndarray,
                stamp: float = 0.0, depth_encoding: str | None = None,
                segmentation: np.ndarray | None = None) -> PerceptionResult:
        """One RGB-D frame → instances in the map frame. ``depth`` aligned to ``rgb``."""
        cfg = self.config.depth
        if depth.shape[:2] != rgb.shape[:2]:
            raise ValueError(f"depth {depth.shape[:2]} and rgb {rgb.shape[:2]} differ in size: "
                             "depth must be aligned to colour")
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        detections = self.detector.detect(rgb, segmentation=segmentation)
        t1 = time.perf_counter()
        kps = self.extractor.extract(rgb) if self.extractor is not None and detections else None
        t2 = time.perf_counter()
        depth_m = depth_to_metres(depth, depth_encoding, cfg.mm_scale, cfg.min_m, cfg.max_m)
        observations: list[InstanceObservation] = []
        for det in detections:
            category = coco_to_thor(det.label, frozenset(self.categories))
            if category is None:
                continue
            z = robust_depth(depth_m, det.box_xyxy, det.mask, cfg.central_fraction,
                             cfg.min_valid_pixels)
            if z is None:
                continue
            if det.mask is not None:
                ys, xs = np.nonzero(det.mask)
                u, v = float(xs.mean()) + 0.5, float(ys.mean()) + 0.5
            else:
                u = (det.box_xyxy[0] + det.box_xyxy[2]) / 2.0
                v = (det.box_xyxy[1] + det.box_xyxy[3]) / 2.0
            position = to_map(backproject(u, v, z, self.intrinsics), t_map_camera)
            footprint = footprint_from_points(
                mask_points(depth_m, det.mask, self.intrinsics, t_map_camera)) \
                if det.mask is not None else np.zeros((0, 2), np.float32)
            inside = kps.inside(det.box_xyxy, det.mask) if kps is not None else None
            appearance, surround = instance_histograms(rgb, det.mask, det.box_xyxy,
                                                       self.config.appearance)
            observations.append(InstanceObservation(
                category=category, score=det.score, bbox=det.box_xyxy, position=position,
                keypoints=inside.points if inside is not None else np.zeros((0, 2), np.float32),
                descriptors=inside.descriptors if inside is not None else np.zeros(
                    (0, 0), np.float32),
                stamp=stamp, instance_hint=det.instance_hint, appearance=appearance,
                surround=surround, footprint=footprint))
        t3 = time.perf_counter()
        fext = self.external_features(observations)
        t4 = time.perf_counter()
        timings.update(detector=(t1 - t0) * 1e3, keypoints=(t2 - t1) * 1e3,
                       backprojection=(t3 - t2) * 1e3, association=(t4 - t3) * 1e3,
                       total=(t4 - t0) * 1e3)
        return PerceptionResult(observations, fext, detections, kps, timings)

    def external_features(self, observations: Sequence[InstanceObservation]) -> np.ndarray:
        """Eq. 1-2 for the instances of one frame, columns in :attr:`categories` order."""
        if not observations:
            return np.zeros((0, len(self.categories)), np.float32)
        pos = np.stack([o.position for o in observations])
        idx = [self._index.get(o.category, -1) for o in observations]
        return external_features(pos, idx, len(self.categories), self.config.robot_size_m)

    def describe_goal(self, rgb: np.ndarray, depth_m: np.ndarray | None = None
                      ) -> GoalImageDescription:
        """The goal image's target: category, detection, keypoints inside it (F_int), its
        colour histogram and that of its surroundings.

        The target is chosen by :func:`dgn_ros.perception.goal.choose_goal` (the detection the
        image faces, preferring COCO-covered categories), the same rule the simulator agents
        use; with the goal image's aligned depth in metres (``depth_m``, 0 or NaN where
        invalid) the rule also prefers what is within ``goal_max_depth_m`` and, of the
        detections the image faces, the object standing on the surface. Its keypoints are
        those inside its box (mask); the other mapped detections are its ``context``. With no
        mapped detection the category and detection are None, the keypoints are all of the
        image's and the histogram is empty. Raises
        ValueError for a depth image of another size than ``rgb``.
        """
        from dgn_ros.core.vocabulary import COCO_TO_THOR
        from dgn_ros.perception.goal import GoalCandidate, choose_goal, detection_depth_m

        if depth_m is not None and np.asarray(depth_m).shape[:2] != rgb.shape[:2]:
            raise ValueError(f"goal depth is {np.asarray(depth_m).shape[1]}x"
                             f"{np.asarray(depth_m).shape[0]}, the goal image "
                             f"{rgb.shape[1]}x{rgb.shape[0]}")
        detections = self.detector.detect(rgb)
        kps = self.extractor.extract(rgb) if self.extractor is not None else None
        h, w = rgb.shape[:2]
        mapped = []
        for det in detections:
            category = coco_to_thor(det.label, frozenset(self.categories))
            if category is not None:
                mapped.append((det, category))
        pick = choose_goal([GoalCandidate(c, d.box_xyxy, d.mask, d.score,
                                          detection_depth_m(depth_m, d.mask, d.box_xyxy))
                            for d, c in mapped],
                           w, h, preferred=COCO_TO_THOR.values(),
                           max_depth_m=self.config.goal_max_depth_m)
        no_app = np.zeros(0, np.float32)
        if pick is None:
            points = kps.points if kps is not None else np.zeros((0, 2), np.float32)
            desc = kps.descriptors if kps is not None else np.zeros((0, 0), np.float32)
            return GoalImageDescription(None, None, points, desc, no_app)
        det, category = mapped[pick]
        app, sur = instance_histograms(rgb, det.mask, det.box_xyxy, self.config.appearance)
        context = [(c, d) for i, (d, c) in enumerate(mapped) if i != pick]
        if kps is None:
            return GoalImageDescription(category, det, np.zeros((0, 2), np.float32),
                                        np.zeros((0, 0), np.float32), app, sur, context)
        inside = kps.inside(det.box_xyxy, det.mask)
        return GoalImageDescription(category, det, inside.points, inside.descriptors, app, sur,
                                    context)

    def describe_goal_image(self, rgb: np.ndarray, depth: np.ndarray | None = None
                            ) -> tuple[str | None, np.ndarray, np.ndarray]:
        """The goal image's target category and keypoints (F_int of the target); see
        :meth:`describe_goal`, which also gives the detection and the colour histogram.
        ``depth``: the goal image's aligned depth in metres, optional."""
        d = self.describe_goal(rgb, depth)
        return d.category, d.keypoints, d.descriptors


def describe_goal_image(rgb: np.ndarray, depth: np.ndarray | None = None,
                        perception: InstancePerception | None = None,
                        config: PerceptionConfig | None = None
                        ) -> tuple[str | None, np.ndarray, np.ndarray]:
    """Module-level form of :meth:`InstancePerception.describe_goal_image`."""
    if perception is None:
        cfg = config or PerceptionConfig()
        h, w = rgb.shape[:2]
        perception = InstancePerception.from_config(cfg, CameraIntrinsics.from_fov(w, h, 90.0))
    return perception.describe_goal_image(rgb, depth)
