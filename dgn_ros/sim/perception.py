"""Ground-truth perception from the simulator's instance segmentation, and a noisy variant.

``GroundTruthPerception`` is the paper's "GT SemSeg" row: every instance with enough visible
pixels within range is reported with its true category. ``NoisyPerception`` degrades it with a
seeded miss rate, label-confusion rate and false positives, to measure how DGN's results depend
on perception quality. Both return :class:`Detection` (a mask and a box) and can lift detections
to the core's :class:`InstanceObservation` (map-frame centre from depth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dgn_ros.core.observation import InstanceObservation
from dgn_ros.sim.config import PerceptionConfig
from dgn_ros.sim.simulator import Frame, InstanceInfo


@dataclass
class Detection:
    category: str
    mask: np.ndarray  # (H, W) bool
    bbox: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max (pixels)
    score: float = 1.0
    instance_hint: int = -1  # ground-truth instance id; -1 for a false positive

    @property
    def pixels(self) -> int:
        return int(np.count_nonzero(self.mask))


def _bbox(mask: np.ndarray) -> tuple[float, float, float, float]:
    ys, xs = np.nonzero(mask)
    return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())


class GroundTruthPerception:
    """Per-instance masks with categories straight from the segmentation image."""

    def __init__(self, instances: dict[int, InstanceInfo], config: PerceptionConfig | None = None):
        self.instances = instances
        self.config = config or PerceptionConfig()

    def detect(self, frame: Frame) -> list[Detection]:
        ids = frame.instance_ids
        valid = ids >= 0
        if not valid.any():
            return []
        present, counts = np.unique(ids[valid], return_counts=True)
        out = []
        for inst_id, count in zip(present.tolist(), counts.tolist()):
            if count < self.config.min_pixels or inst_id not in self.instances:
                continue
            mask = ids == inst_id
            depth = frame.depth_m[mask]
            depth = depth[depth > 0]
            if depth.size == 0 or float(np.median(depth)) > self.config.max_depth_m:
                continue
            out.append(Detection(self.instances[inst_id].object_type, mask, _bbox(mask), 1.0,
                                 inst_id))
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


def backproject(frame: Frame, mask: np.ndarray) -> np.ndarray:
    """Map-frame points (N, 3) of the mask's pixels that have depth."""
    ys, xs = np.nonzero(mask & (frame.depth_m > 0))
    z = frame.depth_m[ys, xs].astype(np.float64)
    K = frame.K
    x = (xs - K[0, 2]) / K[0, 0] * z
    y = (ys - K[1, 2]) / K[1, 1] * z
    pts_cam = np.stack([x, y, z], axis=1)
    T = frame.T_map_camera
    return pts_cam @ T[:3, :3].T + T[:3, 3]


def to_observations(frame: Frame, detections: list[Detection]) -> list[InstanceObservation]:
    """Lift detections to :class:`InstanceObservation` (centre = median of back-projected
    pixels). Keypoints/descriptors are left empty for the core's feature extractor to fill."""
    out = []
    for det in detections:
        pts = backproject(frame, det.mask)
        if len(pts) == 0:
            continue
        out.append(InstanceObservation(category=det.category, score=det.score, bbox=det.bbox,
                                       position=np.median(pts, axis=0), stamp=frame.stamp,
                                       instance_hint=det.instance_hint))
    return out


def make_perception(mode: str, instances: dict[int, InstanceInfo], config: PerceptionConfig,
                    seed: int = 0) -> GroundTruthPerception:
    if mode == "gt":
        return GroundTruthPerception(instances, config)
    if mode == "noisy":
        return NoisyPerception(instances, config, seed)
    raise ValueError(f"perception mode {mode!r}: expected 'gt' or 'noisy'")
