"""Typed, validated parameters of the perception module, loaded from ``config/perception.yaml``.

Validation follows the core's rules (unknown key, wrong type, out of range → ``ConfigError``
naming the file and the dotted key) and reuses its checker, so both files behave alike.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal


from dgn_ros.core.config import (ConfigError, build_section, deep_merge, nest_dotted,
                                  value_range)
from dgn_ros.core.yaml_io import read_yaml_mapping
from dgn_ros.paths import config_dir
from dgn_ros.perception.goal import GOAL_MAX_DEPTH_M

DEFAULT_CONFIG_NAME = "perception.yaml"


@dataclass
class DetectorConfig:
    """Which detector runs and how its raw output becomes detections."""

    #: nanodet (NanoDet-m, fetched; the default: far better than yolov3-tiny on indoor renders)
    backend: Literal["yolov5", "yolov8", "nanodet", "ground_truth"] = "nanodet"
    #: ONNX file; None takes the model ``make models`` built for the backend.
    model: str | None = None
    #: One class name per line; None takes the fetched model's (or the ONNX metadata's).
    class_names: str | None = None
    #: Network input side in pixels (0: take the model's fixed size).
    input_size: int = field(default=416, metadata=value_range(0, 4096))
    #: NanoDet-m scores of true indoor objects are mostly 0.3-0.7; at 0.25 false birds/cats creep in
    score_threshold: float = field(default=0.3, metadata=value_range(0.0, 1.0))
    iou_threshold: float = field(default=0.45, metadata=value_range(0.0, 1.0, lo_open=True))
    max_detections: int = field(default=100, metadata=value_range(1, 10000))
    #: Keep the aspect ratio (pad) instead of stretching; None: the backend's default.
    letterbox: bool | None = None
    #: ground_truth backend: an instance needs this many visible pixels (= config/sim.yaml
    #: perception.min_pixels, so that the nodes and the in-process harness see the same)
    min_mask_pixels: int = field(default=15, metadata=value_range(1, 10_000_000))


@dataclass
class KeypointConfig:
    """Keypoint extractor for F_int."""

    #: ``none``: no F_int at all (observations and goals carry no keypoints: category-only
    #: goals, the simulator harness's default); saves the extractor's time per frame
    backend: Literal["xfeat", "orb", "akaze", "superpoint", "none"] = "xfeat"
    model: str | None = None
    max_keypoints: int = field(default=2048, metadata=value_range(1, 100_000))


@dataclass
class MatcherConfig:
    """Mutual-nearest-neighbour matcher with Lowe's ratio test."""

    ratio: float = field(default=0.9, metadata=value_range(0.0, 1.0, lo_open=True))


@dataclass
class DepthConfig:
    """How depth images are read and summarised per instance."""

    #: Metres per unit of a 16UC1 image (0.001: millimetres; TUM files: 0.0002).
    mm_scale: float = field(default=0.001, metadata=value_range(0.0, 1.0, lo_open=True))
    min_m: float = field(default=0.1, metadata=value_range(0.0, 100.0))
    max_m: float = field(default=10.0, metadata=value_range(0.0, 1000.0, lo_open=True))
    #: Side of the central box region used for the median, relative to the box.
    central_fraction: float = field(default=0.5, metadata=value_range(0.0, 1.0, lo_open=True))
    min_valid_pixels: int = field(default=10, metadata=value_range(1, 10_000_000))


@dataclass
class PerceptionConfig:
    """All perception parameters."""

    detector: DetectorConfig = field(default_factory=DetectorConfig)
    keypoints: KeypointConfig = field(default_factory=KeypointConfig)
    matcher: MatcherConfig = field(default_factory=MatcherConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    #: Robot size S of Eq. 1-2 (neighbours within 2 S count in F_ext), metres.
    robot_size_m: float = field(default=0.2, metadata=value_range(0.0, 10.0, lo_open=True))
    #: onnxruntime intra-op threads (0: all cores).
    threads: int = field(default=0, metadata=value_range(0, 256))
    #: Colour histograms of every observation and of the goal, of the instance and of the ring
    #: around it (dgn_ros/core/appearance.py), so that the goal instance is told from other
    #: instances of its category and from copies of its asset.
    appearance: bool = True
    #: With the goal image's depth: detections farther than this are not the goal unless
    #: nothing nearer qualifies (dgn_ros/perception/goal.py; 0: the depth is not used).
    goal_max_depth_m: float = field(default=GOAL_MAX_DEPTH_M,
                                    metadata=value_range(0.0, 100.0))


def load_perception_config(path: str | os.PathLike | None = None,
                           overrides: dict[str, Any] | None = None) -> PerceptionConfig:
    """Load and validate ``perception.yaml`` (default: the shipped one), then apply overrides."""
    path = Path(path) if path is not None else config_dir() / DEFAULT_CONFIG_NAME
    source = str(path)
    data = read_yaml_mapping(path, ConfigError, "config file")
    data = deep_merge(data, nest_dotted(overrides or {}, source="overrides"))
    cfg = build_section(PerceptionConfig, data, prefix="", source=source)
    if cfg.depth.max_m <= cfg.depth.min_m:
        raise ConfigError(f"{source}: depth.max_m must exceed depth.min_m")
    return cfg
