"""A ProcTHOR house record, parsed, validated and converted to the map frame.

ProcTHOR (Unity) is left-handed with y up and the floor in x–z. Everything here is converted
once, at parse time, to the REP 103 map frame: ``map_x = unity_x``, ``map_y = unity_z``,
``map_z = unity_y``. Swapping two axes flips handedness, so the map frame is right-handed and a
Unity rotation matrix ``R_u`` becomes ``P @ R_u @ P`` with ``P`` the y/z swap.

Bad input raises :class:`HouseError` naming the house index and the field, so that an evaluation
run can count the house as skipped and go on with the rest (never a silent drop).
"""

from __future__ import annotations

import gzip
import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

# The y/z swap between Unity and the map frame (its own inverse).
UNITY_TO_MAP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])

MIN_POLYGON_AREA_M2 = 1e-3
MIN_WALL_LENGTH_M = 1e-3


class HouseError(ValueError):
    """A house record that cannot be simulated; names the house index and the field."""

    def __init__(self, house_index: int | None, field_name: str, problem: str):
        self.house_index = house_index
        self.field_name = field_name
        self.problem = problem
        where = f"house {house_index}" if house_index is not None else "house"
        super().__init__(f"{where}: field {field_name!r}: {problem}")


@dataclass(frozen=True)
class AssetInfo:
    """Size and category of one AI2-THOR asset (from the procthor asset database)."""

    asset_id: str
    object_type: str
    size_unity: tuple[float, float, float]  # bounding box x, y, z sizes in the asset frame


class AssetIndex(Mapping[str, AssetInfo]):
    """assetId → :class:`AssetInfo`, built from ``asset-database.json`` (objectType → assets)."""

    def __init__(self, assets: dict[str, AssetInfo]):
        self._assets = assets

    @classmethod
    def from_database(cls, database: Mapping[str, Any]) -> "AssetIndex":
        assets: dict[str, AssetInfo] = {}
        for object_type, entries in database.items():
            for entry in entries:
                box = entry["boundingBox"]
                assets[entry["assetId"]] = AssetInfo(
                    asset_id=entry["assetId"],
                    object_type=entry.get("objectType", object_type),
                    size_unity=(float(box["x"]), float(box["y"]), float(box["z"])))
        return cls(assets)

    @classmethod
    def load(cls, cache: str | os.PathLike | None = None) -> "AssetIndex":
        """The index of the procthor wheel's asset database (cached download, offline after)."""
        from dgn_ros.procthor_data import ASSET_DATABASE, read_member

        return cls.from_database(json.loads(read_member(ASSET_DATABASE, cache)))

    def __getitem__(self, key: str) -> AssetInfo:
        return self._assets[key]

    def __iter__(self):
        return iter(self._assets)

    def __len__(self) -> int:
        return len(self._assets)


@dataclass(frozen=True)
class Room:
    room_id: str
    room_type: str
    polygon: np.ndarray  # (N, 2) map-frame x, y of the floor polygon


@dataclass(frozen=True)
class Hole:
    """A door or window opening: an interval along the wall and a height interval."""

    hole_id: str
    start: float  # metres along the wall from its first point
    end: float
    bottom: float
    top: float
    is_door: bool


@dataclass(frozen=True)
class Wall:
    wall_id: str
    room_id: str
    p0: np.ndarray  # (2,) map x, y of the wall's first floor point
    p1: np.ndarray  # (2,) second floor point
    height: float
    holes: tuple[Hole, ...] = ()

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0))

    @property
    def direction(self) -> np.ndarray:
        return (self.p1 - self.p0) / self.length


@dataclass(frozen=True)
class HouseObject:
    """One object instance (top-level or nested child), as an oriented box in the map frame."""

    instance_id: int  # index in House.objects, dense from 0
    object_id: str  # the house record's id, e.g. "2|0"
    asset_id: str
    object_type: str
    centre: np.ndarray  # (3,) map frame, metres
    rotation: np.ndarray  # (3, 3) map-frame rotation of the box
    size: np.ndarray  # (3,) full box extents along its own map-frame axes (x, y, z up)
    parent: int = -1  # instance id of the object it sits in/on, -1 for top-level

    def footprint(self) -> np.ndarray:
        """(4, 2) map x, y corners of the box projected on the floor (convex hull order)."""
        corners = self.corners()
        from dgn_ros.sim.geometry import convex_hull

        return convex_hull(corners[:, :2])

    def corners(self) -> np.ndarray:
        half = self.size / 2.0
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                         float)
        return self.centre + (signs * half) @ self.rotation.T


@dataclass(frozen=True)
class AgentStart:
    x: float
    y: float
    yaw: float  # radians, CCW about map z


@dataclass
class House:
    index: int
    rooms: list[Room]
    walls: list[Wall]
    objects: list[HouseObject]
    agent_start: AgentStart | None
    record_id: str = ""
    metadata: dict = field(default_factory=dict)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min_xy, max_xy) over all room polygons."""
        pts = np.concatenate([r.polygon for r in self.rooms])
        return pts.min(axis=0), pts.max(axis=0)

    def room_at(self, x: float, y: float) -> Room | None:
        from dgn_ros.sim.geometry import points_in_polygon

        for room in self.rooms:
            if points_in_polygon(np.array([[x, y]]), room.polygon)[0]:
                return room
        return None


def unity_yaw_to_map(unity_yaw_deg: float) -> float:
    """Unity's heading about y (degrees, clockwise seen from above, 0 = facing +z) → map yaw
    (radians, CCW from +x). Unity +z is map +y, so heading 0 is map yaw π/2."""
    return (math.pi / 2.0 - math.radians(unity_yaw_deg) + math.pi) % (2.0 * math.pi) - math.pi


def unity_euler_to_map_matrix(rx_deg: float, ry_deg: float, rz_deg: float) -> np.ndarray:
    """Unity Euler angles (applied z, then x, then y) → a map-frame rotation matrix."""
    ax, ay, az = (math.radians(v) for v in (rx_deg, ry_deg, rz_deg))
    cx, sx, cy, sy, cz, sz = math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay), \
        math.cos(az), math.sin(az)
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    r_unity = rot_y @ rot_x @ rot_z
    return UNITY_TO_MAP @ r_unity @ UNITY_TO_MAP


def _number(value: Any, index: int, field_name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise HouseError(index, field_name, f"expected a finite number, got {value!r}")
    return float(value)


def _vec3(value: Any, index: int, field_name: str) -> np.ndarray:
    """A Unity {x, y, z} dict → map-frame (3,) array."""
    if not isinstance(value, dict):
        raise HouseError(index, field_name, f"expected an object with x, y, z, got {value!r}")
    try:
        ux, uy, uz = (_number(value[k], index, f"{field_name}.{k}") for k in "xyz")
    except KeyError as exc:
        raise HouseError(index, field_name, f"missing coordinate {exc.args[0]!r}") from None
    return np.array([ux, uz, uy])


def _list(record: Mapping[str, Any], key: str, index: int, required: bool = True) -> list:
    value = record.get(key)
    if value is None and not required:
        return []
    if not isinstance(value, list):
        raise HouseError(index, key, f"expected a list, got {type(value).__name__}")
    return value


def _polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _segments_cross(a, b, c, d) -> bool:
    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    return o1 * o2 < -1e-12 and o3 * o4 < -1e-12


def _check_simple_polygon(poly: np.ndarray, index: int, field_name: str) -> None:
    n = len(poly)
    if n < 3:
        raise HouseError(index, field_name, f"degenerate polygon: {n} points, need at least 3")
    if abs(_polygon_area(poly)) < MIN_POLYGON_AREA_M2:
        raise HouseError(index, field_name,
                         f"degenerate polygon: area {abs(_polygon_area(poly)):.2g} m²")
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_cross(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                raise HouseError(index, field_name,
                                 f"degenerate polygon: edges {i} and {j} cross")


def _parse_rooms(record: Mapping[str, Any], index: int) -> list[Room]:
    rooms_raw = _list(record, "rooms", index)
    if not rooms_raw:
        raise HouseError(index, "rooms", "the house has no rooms")
    rooms = []
    for i, room in enumerate(rooms_raw):
        fname = f"rooms[{i}].floorPolygon"
        pts = room.get("floorPolygon") if isinstance(room, dict) else None
        if not isinstance(pts, list):
            raise HouseError(index, fname, "missing or not a list")
        poly = np.array([_vec3(p, index, f"{fname}[{k}]")[:2] for k, p in enumerate(pts)],
                        float).reshape(-1, 2)
        _check_simple_polygon(poly, index, fname)
        rooms.append(Room(str(room.get("id", f"room{i}")), str(room.get("roomType", "")), poly))
    return rooms


def _parse_walls(record: Mapping[str, Any], index: int) -> tuple[list[dict], dict[str, int]]:
    """Raw wall geometry (floor segment and height) keyed by id, exterior walls included."""
    walls_raw = _list(record, "walls", index)
    parsed: list[dict] = []
    by_id: dict[str, int] = {}
    for i, wall in enumerate(walls_raw):
        fname = f"walls[{i}].polygon"
        pts = wall.get("polygon") if isinstance(wall, dict) else None
        if not isinstance(pts, list) or len(pts) < 3:
            raise HouseError(index, fname, "missing or fewer than 3 points")
        p3 = np.array([_vec3(p, index, f"{fname}[{k}]") for k, p in enumerate(pts)])
        zmin, zmax = p3[:, 2].min(), p3[:, 2].max()
        bottom = [p[:2] for p in p3 if abs(p[2] - zmin) < 1e-6]
        height = zmax - zmin
        if len(bottom) < 2 or height < MIN_WALL_LENGTH_M:
            raise HouseError(index, fname, "degenerate polygon: wall has no height")
        p0, p1 = bottom[0], bottom[1]
        if np.linalg.norm(p1 - p0) < MIN_WALL_LENGTH_M:
            raise HouseError(index, fname, "degenerate polygon: wall has zero length")
        wall_id = str(wall.get("id", f"wall{i}"))
        by_id[wall_id] = len(parsed)
        parsed.append({"id": wall_id, "room": str(wall.get("roomId", "")),
                       "p0": p0, "p1": p1, "height": float(height), "bottom": float(zmin),
                       "exterior": "exterior" in wall_id})
    return parsed, by_id


def _is_closed_door(item: Mapping[str, Any], index: int, fname: str) -> bool:
    """A door whose ``openness`` is 0: ProcTHOR's front door, in the exterior wall, closed
    and not openable. It stays wall: cut as a hole, it showed the depth camera the strip of
    floor the scene has outside the house, a frontier no view could clear, which the robot
    kept going back to. Doorways and frames (openness 1 or none) are open."""
    openness = item.get("openness")
    return openness is not None and _number(openness, index, f"{fname}.openness") <= 0.0


def _parse_holes(record: Mapping[str, Any], index: int, walls: list[dict],
                 by_id: dict[str, int]) -> dict[int, list[Hole]]:
    holes: dict[int, list[Hole]] = {}
    for key in ("doors", "windows"):
        for i, item in enumerate(_list(record, key, index, required=False)):
            fname = f"{key}[{i}]"
            if not isinstance(item, dict):
                raise HouseError(index, fname, "expected an object")
            wall0 = item.get("wall0")
            if wall0 not in by_id:
                raise HouseError(index, f"{fname}.wall0", f"unknown wall id {wall0!r}")
            if key == "doors" and _is_closed_door(item, index, fname):
                continue
            hp = item.get("holePolygon")
            if not isinstance(hp, list) or len(hp) != 2:
                raise HouseError(index, f"{fname}.holePolygon", "expected two corner points")
            lo = [_number(hp[0].get(k), index, f"{fname}.holePolygon[0].{k}") for k in "xy"]
            hi = [_number(hp[1].get(k), index, f"{fname}.holePolygon[1].{k}") for k in "xy"]
            w0 = walls[by_id[wall0]]
            d0 = (w0["p1"] - w0["p0"]) / np.linalg.norm(w0["p1"] - w0["p0"])
            a_world = w0["p0"] + d0 * min(lo[0], hi[0])
            b_world = w0["p0"] + d0 * max(lo[0], hi[0])
            for wid in {wall0, item.get("wall1")}:
                if wid not in by_id:
                    continue
                w = walls[by_id[wid]]
                d = (w["p1"] - w["p0"]) / np.linalg.norm(w["p1"] - w["p0"])
                s, e = sorted((float(np.dot(a_world - w["p0"], d)),
                               float(np.dot(b_world - w["p0"], d))))
                holes.setdefault(by_id[wid], []).append(Hole(
                    str(item.get("id", fname)), s, e, min(lo[1], hi[1]), max(lo[1], hi[1]),
                    key == "doors"))
    return holes


def _parse_objects(record: Mapping[str, Any], index: int,
                   assets: Mapping[str, AssetInfo]) -> list[HouseObject]:
    out: list[HouseObject] = []

    def visit(items: list, prefix: str, parent: int) -> None:
        for i, obj in enumerate(items):
            fname = f"{prefix}[{i}]"
            if not isinstance(obj, dict):
                raise HouseError(index, fname, "expected an object")
            asset_id = obj.get("assetId")
            if asset_id not in assets:
                raise HouseError(index, f"{fname}.assetId",
                                 f"unknown assetId {asset_id!r} (not in the asset database)")
            info = assets[asset_id]
            centre = _vec3(obj.get("position"), index, f"{fname}.position")
            rot = obj.get("rotation", {"x": 0, "y": 0, "z": 0})
            if not isinstance(rot, dict):
                raise HouseError(index, f"{fname}.rotation", "expected an object with x, y, z")
            angles = [_number(rot.get(k, 0.0), index, f"{fname}.rotation.{k}") for k in "xyz"]
            sx, sy, sz = info.size_unity
            me = len(out)
            out.append(HouseObject(
                instance_id=me, object_id=str(obj.get("id", fname)), asset_id=asset_id,
                object_type=info.object_type, centre=centre,
                rotation=unity_euler_to_map_matrix(*angles),
                size=np.array([sx, sz, sy]), parent=parent))
            children = obj.get("children") or []
            if not isinstance(children, list):
                raise HouseError(index, f"{fname}.children", "expected a list")
            visit(children, f"{fname}.children", me)

    visit(_list(record, "objects", index), "objects", -1)
    return out


def _parse_agent(record: Mapping[str, Any], index: int) -> AgentStart | None:
    agent = (record.get("metadata") or {}).get("agent")
    if agent is None:
        return None
    pos = _vec3(agent.get("position"), index, "metadata.agent.position")
    yaw = _number((agent.get("rotation") or {}).get("y", 0.0), index,
                  "metadata.agent.rotation.y")
    return AgentStart(float(pos[0]), float(pos[1]), unity_yaw_to_map(yaw))


def parse_house(record: Any, index: int, assets: Mapping[str, AssetInfo]) -> House:
    """A validated :class:`House` from one ProcTHOR record; :class:`HouseError` if unusable."""
    if not isinstance(record, dict):
        raise HouseError(index, "<record>", f"expected a JSON object, got {type(record).__name__}")
    rooms = _parse_rooms(record, index)
    raw_walls, by_id = _parse_walls(record, index)
    holes = _parse_holes(record, index, raw_walls, by_id)
    walls = [Wall(w["id"], w["room"], w["p0"], w["p1"], w["height"],
                  tuple(sorted(holes.get(k, []), key=lambda h: h.start)))
             for k, w in enumerate(raw_walls) if not w["exterior"]]
    objects = _parse_objects(record, index, assets)
    agent = _parse_agent(record, index)
    return House(index=index, rooms=rooms, walls=walls, objects=objects, agent_start=agent,
                 record_id=str(record.get("id", index)),
                 metadata={k: v for k, v in (record.get("metadata") or {}).items()
                           if k in ("roomSpecId", "schema")})


def _open_text(path: Path):
    return gzip.open(path, "rt", encoding="utf-8") if path.suffix == ".gz" else \
        open(path, encoding="utf-8")


def load_houses(path: str | os.PathLike, assets: Mapping[str, AssetInfo] | None = None,
                indices: set[int] | None = None) -> Iterator[tuple[int, House | HouseError]]:
    """Yield ``(index, House)`` or ``(index, HouseError)`` for each line of a JSONL(.gz) file.

    A bad line never stops the iteration: the caller counts it as skipped. ``indices`` limits
    parsing to those line numbers (others are not even decoded).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"houses file {path} does not exist")
    assets = assets if assets is not None else AssetIndex.load()
    with _open_text(path) as f:
        for index, line in enumerate(f):
            if indices is not None and index not in indices:
                continue
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as exc:
                yield index, HouseError(index, "<line>", f"{path.name}: invalid JSON: {exc}")
                continue
            try:
                yield index, parse_house(record, index, assets)
            except HouseError as exc:
                yield index, exc
