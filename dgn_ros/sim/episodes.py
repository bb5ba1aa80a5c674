"""Image-goal navigation episodes, drawn deterministically by seed and saved as JSON.

An episode (paper Sec. IV-A): a target instance of a category the detector vocabulary covers, a
goal image rendered from a reachable pose within ``goal_distance_m`` of the target and facing it
(the image's centre column crosses the target: :func:`goal_view_shows_target`), a random
start in the connected free space of the goal image's pose, and the geodesic shortest-path
length ℓ on the reachable grid from the start to the success region (grid nodes within
``success_distance_m`` of the target's floor footprint).

The start is drawn from the goal pose's connected free space, not from every node that can
reach the success region: the region is measured through walls (within 1 m of the target), so
a target by the wall of a room with no door to the rest of the house had a region on both
sides, and a start drawn on the far side could never reach the place the goal image was taken
from, nor see the target (AI2-THOR's reachable positions, from which the paper's episodes
come, are one flood fill from the agent). Before stop 47, 17 of dev-D's 409 episodes were
such (DGN: 6 successes), and 17 of dev seed 23's 409. The random stream of a house is
seeded with ``(seed, house index)``, so episodes do not depend on worker order.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dgn_ros.core.atomic_io import write_bytes_atomic
from dgn_ros.sim.config import EpisodeConfig
from dgn_ros.sim.geometry import distance_to_polygon, distances_to_polygon
from dgn_ros.sim.navmesh import Node, ReachableGrid
from dgn_ros.sim.simulator import Frame, HouseSimulator

EPISODES_FORMAT = "dgn_ros.sim.episodes/1"
GOAL_POSE_TRIES = 8  # goal-image poses tried per target before giving up on it

# AI2-THOR object types with a COCO-80 counterpart (the detector vocabulary). The core's
# dgn_ros/core/vocabulary.py carries the full COCO→THOR map; this is the navigation-target subset.
COCO_TARGET_CATEGORIES: tuple[str, ...] = (
    "Chair", "ArmChair", "Sofa", "Bed", "DiningTable", "Toilet", "Television", "Laptop",
    "Microwave", "Sink", "Fridge", "Book", "AlarmClock", "Vase", "HousePlant", "Bowl", "Mug",
    "Cup", "Bottle", "WineBottle", "Toaster", "RemoteControl", "CellPhone", "TeddyBear",
    "BaseballBat", "TennisRacket", "BasketBall", "Apple", "Knife", "Fork", "Spoon",
)


class EpisodeError(ValueError):
    """An episodes file that is malformed; names the file and the field."""


def target_categories(config: EpisodeConfig) -> tuple[str, ...]:
    if config.target_categories:
        return tuple(config.target_categories)
    try:  # prefer the core's COCO→THOR map: the detector vocabulary, decided once
        from dgn_ros.core.vocabulary import COCO_TO_THOR

        return tuple(sorted(set(COCO_TO_THOR.values())))
    except ImportError:
        pass
    return COCO_TARGET_CATEGORIES


@dataclass
class Episode:
    episode_id: str
    house_file: str
    house_index: int
    target_instance: int
    target_object_id: str
    target_category: str
    target_asset_id: str
    target_position: list[float]  # map frame centre (x, y, z)
    target_footprint: list[list[float]]  # floor outline used for the success distance
    start: list[float]  # x, y, yaw
    goal_pose: list[float]  # x, y, yaw of the goal image's camera
    shortest_path_length: float  # ℓ, metres
    success_distance: float
    max_steps: int
    seed: int
    extra: dict[str, Any] = field(default_factory=dict)

    def distance_to_target(self, x: float, y: float) -> float:
        """Floor-plane distance from (x, y) to the target's footprint (0 when over it)."""
        return distance_to_polygon(np.array([x, y]), np.array(self.target_footprint))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "episode") -> "Episode":
        names = [f for f in cls.__dataclass_fields__]
        missing = [n for n in names if n not in data and n != "extra"]
        if missing:
            raise EpisodeError(f"{where}: missing field {missing[0]!r}")
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise EpisodeError(f"{where}: unknown field {unknown[0]!r}")
        for key in ("start", "goal_pose"):
            v = data[key]
            if not (isinstance(v, list) and len(v) == 3 and
                    all(isinstance(x, (int, float)) for x in v)):
                raise EpisodeError(f"{where}.{key}: expected [x, y, yaw], got {v!r}")
        return cls(**data)


def success_region(grid: ReachableGrid, footprint: np.ndarray, radius: float) -> list[Node]:
    """Grid nodes within ``radius`` of the target's floor footprint."""
    nodes = grid.nodes()
    if not nodes:
        return []
    pts = np.array(nodes, float) * grid.spacing
    near = distances_to_polygon(pts, footprint) <= radius
    return [n for n, ok in zip(nodes, near) if ok]


def target_pixels(frame: Frame, instance_id: int) -> int:
    return int(np.count_nonzero(frame.instance_ids == instance_id))


def goal_view_shows_target(ids: np.ndarray, instance_id: int, min_pixels: int) -> bool:
    """True when an instance-id image taken facing the target is a view of it: at least
    ``min_pixels`` of the target, and the image's centre column crosses them.

    A view turned to the target's centre can still show only what pokes past something
    nearer: dev-C drew a toilet seen as a strip 3 pixels wide at the image's edge behind a
    wall corner, and a wall television as 3 rows at the top, both over the pixel count. No
    one would hand a robot such a goal image, and no goal rule reads the target from it
    (both episodes ended at once, the goal image read as nothing)."""
    target = ids == instance_id
    if int(np.count_nonzero(target)) < min_pixels:
        return False
    return bool(target[:, ids.shape[1] // 2].any())


def generate_house_episodes(sim: HouseSimulator, grid: ReachableGrid, config: EpisodeConfig,
                            house_file: str, count: int | None = None) -> list[Episode]:
    """Up to ``count`` (default ``episodes_per_house``) episodes in one house, deterministic."""
    house = sim.house
    count = config.episodes_per_house if count is None else count
    rng = np.random.default_rng([config.seed, house.index])
    cats = set(target_categories(config))
    candidates = [inst for inst in sim.instances.values() if inst.object_type in cats]
    rng.shuffle(candidates)
    stem = Path(house_file).name.split(".")[0]
    episodes: list[Episode] = []
    for inst in candidates:
        if len(episodes) >= count:
            break
        footprint = inst.footprint
        region = success_region(grid, footprint, config.success_distance_m)
        if not region:
            continue
        dist = grid.distances_to(region)
        goal_nodes = success_region(grid, footprint, config.goal_distance_m)
        goal_pose, goal_node = None, None
        for k in rng.permutation(len(goal_nodes))[:GOAL_POSE_TRIES]:
            goal_node = goal_nodes[int(k)]
            gx, gy = grid.position(goal_node)
            yaw = math.atan2(inst.centre[1] - gy, inst.centre[0] - gx)
            ids = sim.render_instance_ids_at((gx, gy, yaw))
            if goal_view_shows_target(ids, inst.instance_id, config.min_goal_pixels):
                goal_pose = [gx, gy, yaw]
                break
        if goal_pose is None:
            continue
        reachable = grid.component_of(goal_node)
        starts = sorted(n for n, d in dist.items() if d >= config.min_path_m and n in reachable)
        if not starts:
            continue
        start = starts[int(rng.integers(len(starts)))]
        sx, sy = grid.position(start)
        syaw = float(rng.integers(4)) * math.pi / 2.0
        syaw = math.atan2(math.sin(syaw), math.cos(syaw))
        episodes.append(Episode(
            episode_id=f"{stem}-{house.index}-{len(episodes)}", house_file=Path(house_file).name,
            house_index=house.index, target_instance=inst.instance_id,
            target_object_id=inst.object_id, target_category=inst.object_type,
            target_asset_id=inst.asset_id, target_position=[float(v) for v in inst.centre],
            target_footprint=[[float(a), float(b)] for a, b in footprint],
            start=[sx, sy, syaw], goal_pose=[float(v) for v in goal_pose],
            shortest_path_length=float(dist[start]),
            success_distance=config.success_distance_m, max_steps=config.max_steps,
            seed=config.seed))
    return episodes


def save_episodes(path: str | os.PathLike, episodes: list[Episode],
                  header: dict[str, Any] | None = None) -> None:
    """Write episodes as one JSON document, atomically (temp file, fsync, replace)."""
    doc = {"format": EPISODES_FORMAT, **(header or {}),
           "episodes": [e.to_dict() for e in episodes]}
    write_json_atomic(path, doc)


def load_episodes(path: str | os.PathLike) -> tuple[dict[str, Any], list[Episode]]:
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise EpisodeError(f"{path}: episodes file not found") from None
    except json.JSONDecodeError as exc:
        raise EpisodeError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != EPISODES_FORMAT:
        raise EpisodeError(f"{path}: field 'format' must be {EPISODES_FORMAT!r}")
    if not isinstance(doc.get("episodes"), list):
        raise EpisodeError(f"{path}: field 'episodes' must be a list")
    episodes = [Episode.from_dict(e, f"{path.name}: episodes[{i}]")
                for i, e in enumerate(doc["episodes"])]
    header = {k: v for k, v in doc.items() if k != "episodes"}
    return header, episodes


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Indented JSON, written atomically (temp file + fsync + rename)."""
    write_bytes_atomic(path, (json.dumps(obj, indent=1) + "\n").encode("utf-8"))

