"""Typed, validated configuration of the simulator, the episodes and the evaluation harness.

Loaded from ``config/sim.yaml`` (sections ``simulator``, ``episodes``, ``perception``,
``evaluation``). An unknown key, a wrong type or an out-of-range value raises
:class:`SimConfigError` naming the key, e.g. ``sim.yaml: simulator.width: must be >= 16``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dgn_ros.core.yaml_io import read_yaml_mapping
from dgn_ros.perception.goal import GOAL_MAX_DEPTH_M


class SimConfigError(ValueError):
    """A configuration value that is unknown, of the wrong type or out of range."""


@dataclass(frozen=True)
class SimulatorConfig:
    """The robot, its RealSense-like camera and the scene build."""

    width: int = 320  # image width, pixels (paper: 600)
    height: int = 240  # image height, pixels (paper: 600)
    hfov_deg: float = 90.0  # horizontal field of view (paper: 90°)
    camera_height_m: float = 0.9  # optical centre above the floor
    camera_pitch_deg: float = 0.0  # positive looks down
    robot_radius_m: float = 0.2  # collision cylinder radius (authors' sim value)
    robot_height_m: float = 1.0  # collision cylinder top above the floor
    floor_clearance_m: float = 0.05  # collision cylinder bottom above the floor (rugs ignored)
    step_m: float = 0.25  # MoveAhead / MoveLeft / MoveRight distance
    rotate_deg: float = 90.0  # RotateLeft / RotateRight angle
    wall_thickness_m: float = 0.04  # each room's wall is a box this thick on its own side
    texture_px: int = 64  # side of each per-asset texture
    depth_max_m: float = 20.0  # beyond this (or background) depth is 0 = invalid

    def validate(self, where: str) -> None:
        _at_least(where, "width", self.width, 16)
        _at_least(where, "height", self.height, 16)
        _in_range(where, "hfov_deg", self.hfov_deg, 10.0, 170.0)
        _in_range(where, "camera_height_m", self.camera_height_m, 0.05, 2.5)
        _in_range(where, "camera_pitch_deg", self.camera_pitch_deg, -60.0, 60.0)
        _in_range(where, "robot_radius_m", self.robot_radius_m, 0.05, 1.0)
        _in_range(where, "robot_height_m", self.robot_height_m, 0.1, 3.0)
        _in_range(where, "floor_clearance_m", self.floor_clearance_m, 0.0, 0.5)
        _in_range(where, "step_m", self.step_m, 0.01, 2.0)
        _in_range(where, "rotate_deg", self.rotate_deg, 1.0, 180.0)
        _in_range(where, "wall_thickness_m", self.wall_thickness_m, 0.001, 0.5)
        _in_range(where, "texture_px", self.texture_px, 4, 1024)
        _in_range(where, "depth_max_m", self.depth_max_m, 1.0, 1000.0)
        if self.floor_clearance_m >= self.robot_height_m:
            raise SimConfigError(f"{where}.floor_clearance_m: must be below robot_height_m")


@dataclass(frozen=True)
class EpisodeConfig:
    """How episodes are drawn (Sec. IV-A of the paper)."""

    seed: int = 0
    episodes_per_house: int = 5
    grid_m: float = 0.25  # reachable-grid spacing
    success_distance_m: float = 1.0  # Done within this of the target's footprint
    goal_distance_m: float = 1.0  # goal image taken within this of the target
    #: target pixels the goal image must show (at its resolution), its centre column crossing
    #: them (episodes.goal_view_shows_target)
    min_goal_pixels: int = 40
    min_path_m: float = 1.0  # shortest path at least this long (no trivial episodes)
    max_steps: int = 500
    target_categories: tuple[str, ...] = ()  # empty: the default COCO-covered list

    def validate(self, where: str) -> None:
        _at_least(where, "seed", self.seed, 0)
        _at_least(where, "episodes_per_house", self.episodes_per_house, 1)
        _in_range(where, "grid_m", self.grid_m, 0.05, 1.0)
        _in_range(where, "success_distance_m", self.success_distance_m, 0.1, 5.0)
        _in_range(where, "goal_distance_m", self.goal_distance_m, 0.1, 5.0)
        _at_least(where, "min_goal_pixels", self.min_goal_pixels, 1)
        _in_range(where, "min_path_m", self.min_path_m, 0.0, 100.0)
        _at_least(where, "max_steps", self.max_steps, 1)


#: keypoint extractors the harness can run (``none``: no F_int, the pre-keypoint behaviour)
KEYPOINT_BACKENDS = ("orb", "akaze", "xfeat", "none")
#: perception modes: ground truth, noisy ground truth, an ONNX detector on the RGB image
PERCEPTION_MODES = ("gt", "noisy", "onnx")


@dataclass(frozen=True)
class PerceptionConfig:
    """Ground-truth perception and its noisy variant."""

    min_pixels: int = 15  # an instance needs this many visible pixels to be detected
    max_depth_m: float = 6.0  # instances farther than this are not reported
    miss_rate: float = 0.0  # probability a visible instance is not reported (noisy mode)
    false_positive_rate: float = 0.0  # expected spurious detections per frame (noisy mode)
    confusion_rate: float = 0.0  # probability a reported label is swapped (noisy mode)
    #: F_int extractor (Sec. III-A.1) run on every frame and on the goal image: orb, akaze,
    #: xfeat (dgn_ros/perception/keypoints.py) or none (category-only goals and nodes). Default
    #: none: on the simulator's 64-px textures neither ORB nor XFeat descriptors survive the
    #: scale change between the goal image (<= 1 m) and the approach views at the core's Lowe
    #: ratio 0.8, so goals are never confirmed (dev: DGN SR 13.3 with orb, see results)
    keypoints: str = "none"
    max_keypoints: int = 1024  # per image, strongest first
    #: colour histograms of every observation and of the goal, of the instance and of the ring
    #: around it (dgn_ros/core/appearance.py): tell the goal instance from other instances of
    #: its category (and copies of its asset in other rooms), from any viewpoint
    appearance: bool = True
    #: detector config of the ``onnx`` mode; "" = config/perception.yaml (nanodet)
    detector_config: str = ""
    #: with the goal image's depth (``evaluation.goal_depth``): a detection farther than this
    #: is not the goal unless nothing nearer qualifies (perception_node's
    #: ``goal_max_depth_m``, dgn_ros/perception/goal.py); 0: the depth is not used
    goal_max_depth_m: float = GOAL_MAX_DEPTH_M

    def validate(self, where: str) -> None:
        _at_least(where, "min_pixels", self.min_pixels, 1)
        if self.keypoints not in KEYPOINT_BACKENDS:
            raise SimConfigError(f"{where}.keypoints: must be one of "
                                 f"{', '.join(KEYPOINT_BACKENDS)}, got {self.keypoints!r}")
        _in_range(where, "max_keypoints", self.max_keypoints, 1, 100_000)
        _in_range(where, "max_depth_m", self.max_depth_m, 0.1, 100.0)
        _in_range(where, "miss_rate", self.miss_rate, 0.0, 1.0)
        _in_range(where, "false_positive_rate", self.false_positive_rate, 0.0, 20.0)
        _in_range(where, "confusion_rate", self.confusion_rate, 0.0, 1.0)
        _in_range(where, "goal_max_depth_m", self.goal_max_depth_m, 0.0, 100.0)


@dataclass(frozen=True)
class EvaluationConfig:
    workers: int = 1
    agents: tuple[str, ...] = ("oracle", "random")
    perception: str = "gt"  # gt, noisy or onnx (PERCEPTION_MODES)
    pictures: int = 20  # trajectory PNGs written (first N episodes per agent)
    agent_seed: int = 0
    #: DGN core config YAML of the DGN agents ("" = the shipped config/dgn.yaml); relative
    #: paths are relative to the working directory
    dgn_config: str = ""
    #: the DGN agents see the goal image's depth too (the goal choice's cues of what is near
    #: and of the object on a surface, dgn_ros/perception/goal.py); false: the RGB image
    #: alone, as in the paper
    goal_depth: bool = True

    def validate(self, where: str) -> None:
        _at_least(where, "workers", self.workers, 1)
        _at_least(where, "pictures", self.pictures, 0)
        _at_least(where, "agent_seed", self.agent_seed, 0)
        if self.perception not in PERCEPTION_MODES:
            raise SimConfigError(f"{where}.perception: must be one of "
                                 f"{', '.join(PERCEPTION_MODES)}, got {self.perception!r}")
        if not self.agents:
            raise SimConfigError(f"{where}.agents: must name at least one agent")
        if self.dgn_config and not Path(self.dgn_config).is_file():
            raise SimConfigError(f"{where}.dgn_config: {self.dgn_config} does not exist")


@dataclass(frozen=True)
class SimSuiteConfig:
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)
    episodes: EpisodeConfig = field(default_factory=EpisodeConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """Short sha256 of the config, recorded with episodes and results."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


def _at_least(where: str, key: str, value: float, low: float) -> None:
    if value < low:
        raise SimConfigError(f"{where}.{key}: must be >= {low}, got {value!r}")


def _in_range(where: str, key: str, value: float, low: float, high: float) -> None:
    if not low <= value <= high:
        raise SimConfigError(f"{where}.{key}: must be in [{low}, {high}], got {value!r}")


def _coerce(where: str, key: str, ftype: Any, value: Any) -> Any:
    type_name = ftype if isinstance(ftype, str) else getattr(ftype, "__name__", str(ftype))
    if type_name in ("int",):
        if isinstance(value, bool) or not isinstance(value, int):
            raise SimConfigError(f"{where}.{key}: expected an integer, got {value!r}")
        return value
    if type_name in ("float",):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SimConfigError(f"{where}.{key}: expected a number, got {value!r}")
        return float(value)
    if type_name in ("bool",):
        if not isinstance(value, bool):
            raise SimConfigError(f"{where}.{key}: expected true or false, got {value!r}")
        return value
    if type_name in ("str",):
        if not isinstance(value, str):
            raise SimConfigError(f"{where}.{key}: expected a string, got {value!r}")
        return value
    if type_name.startswith("tuple"):
        if isinstance(value, str):
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise SimConfigError(f"{where}.{key}: expected a list of strings, got {value!r}")
        return tuple(value)
    raise SimConfigError(f"{where}.{key}: unsupported type {type_name}")  # pragma: no cover


def build_section(cls: type, data: Any, where: str) -> Any:
    """Instantiate one dataclass section from a mapping, rejecting unknown keys."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise SimConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise SimConfigError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(fields)})")
    kwargs = {k: _coerce(where, k, fields[k].type, v) for k, v in data.items()}
    obj = cls(**kwargs)
    obj.validate(where)
    return obj


def config_from_dict(data: Any, where: str = "sim") -> SimSuiteConfig:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise SimConfigError(f"{where}: expected a mapping at top level")
    sections = {"simulator": SimulatorConfig, "episodes": EpisodeConfig,
                "perception": PerceptionConfig, "evaluation": EvaluationConfig}
    unknown = sorted(set(data) - set(sections))
    if unknown:
        raise SimConfigError(f"{where}.{unknown[0]}: unknown section "
                             f"(known: {', '.join(sections)})")
    return SimSuiteConfig(**{name: build_section(cls, data.get(name), f"{where}.{name}")
                             for name, cls in sections.items()})


def load_config(path: str | os.PathLike | None = None) -> SimSuiteConfig:
    """The config from a YAML file (default ``config/sim.yaml``); missing keys take defaults."""
    if path is None:
        from dgn_ros.paths import config_dir

        path = config_dir() / "sim.yaml"
    path = Path(path)
    data = read_yaml_mapping(path, SimConfigError, "config file")
    return config_from_dict(data, where=path.name)


def with_overrides(config: SimSuiteConfig, section: str, **values: Any) -> SimSuiteConfig:
    """A copy with some keys of one section replaced (validated like the YAML)."""
    current = dataclasses.asdict(getattr(config, section))
    current.update(values)
    cls = type(getattr(config, section))
    return dataclasses.replace(config, **{section: build_section(cls, current, section)})
