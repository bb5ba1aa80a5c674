"""Ground-truth perception from the simulator's instance segmentation, and a noisy variant.

``GroundTruthPerception`` is the paper's "GT SemSeg" row: every instance with enough visible
pixels within range is reported with its true category. ``NoisyPerception`` degrades it with a
seeded miss rate, label-confusion rate and false positives, to measure how DGN's results depend
on perception quality. Both return :class:`Detection` (a mask and a box) and can lift detections
to the core's :class:`InstanceObservation` (map-frame centre from depth).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from dgn_ros.core.appearance import instance_histograms
from dgn_ros.core.footprint import footprint_from_points
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.vocabulary import COCO_TO_THOR, coco_to_thor
from dgn_ros.perception.backprojection import (CameraIntrinsics, backproject as backproject_pixel,
                                               depth_to_metres, robust_depth, to_map)
from dgn_ros.perception.keypoints import KeypointExtractor, Keypoints, make_keypoint_extractor
from dgn_ros.perception.segmentation import instance_pixels, pixel_box
from dgn_ros.sim.config import PerceptionConfig, SimConfigError
from dgn_ros.sim.simulator import Frame, InstanceInfo


@dataclass
class Detection:
    category: str
    mask: np.ndarray | None  # (H, W) bool; None for a box-only detection (onnx mode)
    bbox: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max (pixels)
    score: float = 1.0
    instance_hint: int = -1  # ground-truth instance id; -1 for a false positive
    #: the mask's pixels as ascending flat indices (row-major, ``np.flatnonzero(mask)``),
    #: when the detector has them: saves a scan of the whole image per use
    pixel_index: np.ndarray | None = None

    @property
    def pixels(self) -> int:
        if self.mask is None:
            x0, y0, x1, y1 = self.bbox
            return int(max(x1 - x0, 0) * max(y1 - y0, 0))
        return int(np.count_nonzero(self.mask))


def _bbox(mask: np.ndarray) -> tuple[float, float, float, float]:
    ys, xs = np.nonzero(mask)
    return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())


class GroundTruthPerception:
    """Per-instance masks with categories straight from the segmentation image."""

    def __init__(self, instances: dict[int, InstanceInfo], config: PerceptionConfig | None = None):
        self.instances = instances
        self.config = config or PerceptionConfig()
        #: F_int extractor (None: observations and the goal carry no keypoints)
        self.extractor: KeypointExtractor | None = keypoint_extractor(self.config.keypoints,
                                                                      self.config.max_keypoints)

    def detect(self, frame: Frame) -> list[Detection]:
        ids = frame.instance_ids
        depth_flat = frame.depth_m.reshape(-1)
        out = []
        for inst_id, index in instance_pixels(ids):
            if inst_id < 0 or index.size < self.config.min_pixels or \
                    inst_id not in self.instances:
                continue
            depth = depth_flat[index]
            depth = depth[depth > 0]
            if depth.size == 0 or float(np.median(depth)) > self.config.max_depth_m:
                continue
            box = tuple(float(v) for v in pixel_box(index, ids.shape[1]))
            out.append(Detection(self.instances[inst_id].object_type, ids == inst_id, box,
                                 1.0, inst_id, pixel_index=index))
        return out


class NoisyPerception(GroundTruthPerception):
    """Ground truth with seeded misses, label confusions and false positives."""

    def __init__(self, instances: dict[int, InstanceInfo], config: PerceptionConfig,
                 seed: int = 0, vocabulary: list[str] | None = None):
        super().__init__(instances, config)
        self.rng = np.random.default_rng(seed)
        self.vocabulary = sorted(vocabulary or {i.object_type for i in instances.values()})

    def detect(self, frame: Frame) -> list[Detection]:
        cfg = self.config
        out = []
        for det in super().detect(frame):
            if self.rng.random() < cfg.miss_rate:
                continue
            if self.rng.random() < cfg.confusion_rate and len(self.vocabulary) > 1:
                others = [c for c in self.vocabulary if c != det.category]
                det.category = others[int(self.rng.integers(len(others)))]
                det.score = 0.5
            out.append(det)
        h, w = frame.instance_ids.shape
        for _ in range(int(self.rng.poisson(cfg.false_positive_rate))):
            bw, bh = int(self.rng.integers(w // 10, w // 3)), int(self.rng.integers(h // 10, h // 3))
            x0, y0 = int(self.rng.integers(0, w - bw)), int(self.rng.integers(0, h - bh))
            mask = np.zeros((h, w), bool)
            mask[y0:y0 + bh, x0:x0 + bw] = True
            if not (frame.depth_m[mask] > 0).any():
                continue
            cat = self.vocabulary[int(self.rng.integers(len(self.vocabulary)))]
            out.append(Detection(cat, mask, _bbox(mask), 0.4, -1))
        return out


def backproject(frame: Frame, mask: np.ndarray, pixel_index: np.ndarray | None = None
                ) -> np.ndarray:
    """Map-frame points (N, 3) of the mask's pixels that have depth (``pixel_index``: the
    mask's pixels as ascending flat indices, when known)."""
    if pixel_index is None:
        ys, xs = np.nonzero(mask & (frame.depth_m > 0))
    else:
        index = pixel_index[frame.depth_m.reshape(-1)[pixel_index] > 0]
        ys, xs = np.divmod(index, frame.depth_m.shape[1])
    z = frame.depth_m[ys, xs].astype(np.float64)
    K = frame.K
    x = (xs - K[0, 2]) / K[0, 0] * z
    y = (ys - K[1, 2]) / K[1, 1] * z
    pts_cam = np.stack([x, y, z], axis=1)
    T = frame.T_map_camera
    return pts_cam @ T[:3, :3].T + T[:3, 3]


def observation_geometry(frame: Frame, det: Detection, max_depth_m: float = 10.0
                         ) -> tuple[np.ndarray | None, np.ndarray]:
    """Map-frame centre of a detection (None without valid depth) and its footprint.

    With a mask: the median of its back-projected pixels, and their floor points, one per
    cell (:func:`dgn_ros.core.footprint.footprint_from_points`). Box only (onnx mode): the
    perception module's rule (median valid depth of the box's central half, back-projected at
    the box centre), as the robot's perception node computes it, and no footprint (a box
    holds its background too).
    """
    none = np.zeros((0, 2), np.float32)
    if det.mask is not None:
        pts = backproject(frame, det.mask, det.pixel_index)
        if not len(pts):
            return None, none
        return np.median(pts, axis=0), footprint_from_points(pts)
    depth = depth_to_metres(frame.depth_m, "32FC1", min_m=0.05, max_m=max_depth_m)
    z = robust_depth(depth, det.bbox)
    if z is None:
        return None, none
    h, w = frame.depth_m.shape
    intr = CameraIntrinsics.from_k(np.asarray(frame.K).ravel().tolist(), w, h)
    u, v = (det.bbox[0] + det.bbox[2]) / 2.0, (det.bbox[1] + det.bbox[3]) / 2.0
    return to_map(backproject_pixel(u, v, z, intr), frame.T_map_camera), none


def to_observations(frame: Frame, detections: list[Detection],
                    extractor: KeypointExtractor | None = None,
                    max_depth_m: float = 10.0, appearance: bool = False
                    ) -> list[InstanceObservation]:
    """Lift detections to :class:`InstanceObservation` (centre and footprint from depth, see
    :func:`observation_geometry`). With an extractor, each observation's F_int is the frame's
    keypoints inside its box and mask (extracted once per frame); without, they stay empty.
    With ``appearance``, each carries the colour histogram of its mask (box in onnx mode) and
    of the ring around it."""
    kps = extractor.extract(frame.rgb) if extractor is not None and detections else None
    out = []
    for det in detections:
        position, footprint = observation_geometry(frame, det, max_depth_m)
        if position is None:
            continue
        ob = InstanceObservation(category=det.category, score=det.score, bbox=det.bbox,
                                 position=position, stamp=frame.stamp,
                                 instance_hint=det.instance_hint, footprint=footprint)
        if kps is not None:
            inside = kps.inside(det.bbox, det.mask)
            ob.keypoints, ob.descriptors = inside.points, inside.descriptors
        if appearance:
            ob.appearance, ob.surround = instance_histograms(frame.rgb, det.mask, det.bbox)
        out.append(ob)
    return out


def keypoints_of(frame: Frame, det: Detection, extractor: KeypointExtractor) -> Keypoints:
    """F_int of one detection of one frame (the goal image's target)."""
    return extractor.extract(frame.rgb).inside(det.bbox, det.mask)


@lru_cache(maxsize=4)
def keypoint_extractor(backend: str, max_keypoints: int) -> KeypointExtractor | None:
    """The extractor named in ``perception.keypoints``, one per process (model loads once);
    None for ``none``. One onnxruntime thread: the harness parallelises by worker process."""
    if backend == "none":
        return None
    return make_keypoint_extractor(backend, None, max_keypoints, threads=1)


@lru_cache(maxsize=2)
def _onnx_detector(detector_config: str):
    from dgn_ros.perception.config import load_perception_config
    from dgn_ros.perception.detectors import make_detector

    cfg = load_perception_config(detector_config or None, overrides={"threads": 1})
    d = cfg.detector
    if d.backend == "ground_truth":
        raise SimConfigError(f"{detector_config or 'perception.yaml'}: detector.backend: the onnx "
                         "perception mode needs an ONNX detector, not ground_truth")
    return make_detector(d.backend, d.model, d.class_names, d.input_size, d.score_threshold,
                         d.iou_threshold, d.max_detections, 1, d.letterbox)


class OnnxPerception:
    """An ONNX detector on the RGB image: what the robot sees, no ground truth used.

    Labels are mapped to AI2-THOR types with :func:`coco_to_thor` (unmapped labels dropped);
    detections are boxes without masks, ``instance_hint`` -1; instances farther than
    ``max_depth_m`` (box depth) are dropped like in the ground-truth mode.
    """

    def __init__(self, config: PerceptionConfig | None = None):
        self.config = config or PerceptionConfig()
        self.detector = _onnx_detector(self.config.detector_config)
        self.extractor = keypoint_extractor(self.config.keypoints, self.config.max_keypoints)
        self._thor = frozenset(COCO_TO_THOR.values())

    def detect(self, frame: Frame) -> list[Detection]:
        out = []
        for det in self.detector.detect(frame.rgb):
            category = coco_to_thor(det.label, self._thor)
            if category is None:
                continue
            x0, y0, x1, y1 = (float(v) for v in det.box_xyxy)
            out.append(Detection(category, None, (x0, y0, x1, y1), float(det.score), -1))
        return out


def make_perception(mode: str, instances: dict[int, InstanceInfo], config: PerceptionConfig,
                    seed: int = 0) -> GroundTruthPerception | OnnxPerception:
    """The perception of ``evaluation.perception``: ``gt``, ``noisy`` or ``onnx``."""
    if mode == "gt":
        return GroundTruthPerception(instances, config)
    if mode == "noisy":
        return NoisyPerception(instances, config, seed)
    if mode == "onnx":
        return OnnxPerception(config)
    raise ValueError(f"perception mode {mode!r}: expected 'gt', 'noisy' or 'onnx'")
