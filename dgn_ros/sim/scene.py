"""Build a MuJoCo model of a :class:`House`: floor, ceiling, walls cut at door and window holes,
every object as a textured box of its real size and rotation, and a robot cylinder with a camera.

Design choices (DESIGN.md §5):
- Built with ``mujoco.MjSpec`` (no XML strings); one material + 2-D texture per asset, so each
  asset looks the same everywhere (``textures.asset_texture``).
- ProcTHOR walls are zero-thickness planes listed once per side. Exterior copies are dropped and
  each room's wall becomes a box ``wall_thickness_m`` thick on that room's side, so two rooms'
  walls sit back to back instead of z-fighting.
- Collision filtering: static geoms have ``contype=1, conaffinity=2``, the robot
  ``contype=2, conaffinity=1``, so only robot–static pairs are tested. Objects entirely above
  the robot or below its floor clearance do not collide (paintings, rugs).
- The robot geom is in group 3, which the renderer hides; the camera sits on the robot body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from dgn_ros.sim.config import SimulatorConfig
from dgn_ros.sim.geometry import points_in_polygon
from dgn_ros.sim.house import House, Wall
from dgn_ros.sim.textures import asset_texture, structure_texture

ROBOT_GROUP = 3
STATIC_CONTYPE, STATIC_CONAFFINITY = 1, 2
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
CAMERA_NAME = "rgbd"
ROBOT_BODY = "robot"


@dataclass
class SceneModel:
    model: mujoco.MjModel
    geom_instance: np.ndarray  # (ngeom,) int32: instance id of each geom, -1 for structure
    robot_geom: int
    camera_id: int


def _quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot, dtype=np.float64).reshape(9))
    return quat


def camera_quat(pitch_deg: float) -> np.ndarray:
    """Body-frame orientation of a MuJoCo camera (x right, y up, looks along −z) that looks
    along the body's +x, pitched down by ``pitch_deg``."""
    p = math.radians(pitch_deg)
    forward = np.array([math.cos(p), 0.0, -math.sin(p)])
    right = np.array([0.0, -1.0, 0.0])
    up = np.cross(-forward, right)  # y = z × x for a right-handed camera frame
    return _quat_from_matrix(np.column_stack([right, up, -forward]))


def vertical_fov_deg(hfov_deg: float, width: int, height: int) -> float:
    return math.degrees(2.0 * math.atan(math.tan(math.radians(hfov_deg) / 2.0) * height / width))


def _wall_inward_normal(wall: Wall, house: House) -> np.ndarray:
    d = wall.direction
    normal = np.array([-d[1], d[0]])
    mid = (wall.p0 + wall.p1) / 2.0
    room = next((r for r in house.rooms if r.room_id == wall.room_id), None)
    polygons = [room.polygon] if room is not None else [r.polygon for r in house.rooms]
    probe = mid + normal * 0.05
    if any(points_in_polygon(probe[None], poly)[0] for poly in polygons):
        return normal
    return -normal


def wall_pieces(wall: Wall) -> list[tuple[float, float, float, float]]:
    """Solid rectangles ``(s0, s1, z0, z1)`` of a wall (along-wall and height intervals) once
    its door and window holes are cut out (closed doors have none, see house.py)."""
    length, height = wall.length, wall.height
    cuts = {0.0, length}
    for hole in wall.holes:
        for v in (hole.start, hole.end):
            if 0.0 < v < length:
                cuts.add(v)
    edges = sorted(cuts)
    pieces = []
    for s0, s1 in zip(edges[:-1], edges[1:]):
        if s1 - s0 < 1e-4:
            continue
        mid = (s0 + s1) / 2.0
        gaps = sorted((max(0.0, h.bottom), min(height, h.top)) for h in wall.holes
                      if h.start <= mid <= h.end and h.top > h.bottom)
        z = 0.0
        for g0, g1 in gaps:
            if g0 > z + 1e-4:
                pieces.append((s0, s1, z, g0))
            z = max(z, g1)
        if height > z + 1e-4:
            pieces.append((s0, s1, z, height))
    return pieces


def _add_texture_material(spec: mujoco.MjSpec, name: str, image: np.ndarray,
                          repeat: tuple[float, float] = (1.0, 1.0), uniform: bool = False) -> str:
    tex = spec.add_texture(name=f"tex:{name}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           width=image.shape[1], height=image.shape[0], nchannel=3)
    tex.data = np.ascontiguousarray(image, np.uint8).tobytes()
    tex.hflip = True  # opposite box faces otherwise show the picture mirrored (DESIGN §5)
    mat = spec.add_material(name=f"mat:{name}")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"tex:{name}"
    mat.texrepeat = list(repeat)
    mat.texuniform = uniform
    mat.specular = 0.1
    mat.shininess = 0.1
    return f"mat:{name}"


def build_scene(house: House, config: SimulatorConfig) -> SceneModel:
    """Compile the MuJoCo model of ``house`` (see the module docstring for the conventions)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"house_{house.index}"
    spec.visual.global_.offwidth = max(640, config.width)
    spec.visual.global_.offheight = max(480, config.height)
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    world = spec.worldbody
    lo, hi = house.bounds()
    centre = (lo + hi) / 2.0
    half = (hi - lo) / 2.0 + 0.5
    top = max([w.height for w in house.walls] + [2.5])
    light = world.add_light(name="sun")
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.dir = [0.3, 0.2, -1.0]
    light.pos = [float(centre[0]), float(centre[1]), top + 5.0]
    light.diffuse = [0.45, 0.45, 0.45]
    light.castshadow = False

    geom_instance: list[int] = []
    floor_mat = _add_texture_material(spec, "floor", structure_texture("floor", config.texture_px),
                                      repeat=(1.0, 1.0), uniform=True)
    world.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=[centre[0], centre[1], -0.05],
                   size=[half[0], half[1], 0.05], material=floor_mat, contype=0, conaffinity=0)
    geom_instance.append(-1)
    ceil_mat = _add_texture_material(spec, "ceiling",
                                     structure_texture("ceiling", config.texture_px),
                                     repeat=(0.5, 0.5), uniform=True)
    world.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=[centre[0], centre[1], top + 0.05],
                   size=[half[0], half[1], 0.05], material=ceil_mat, contype=0, conaffinity=0)
    geom_instance.append(-1)

    wall_mats: dict[str, str] = {}
    t = config.wall_thickness_m
    for wall in house.walls:
        room_key = wall.room_id or "wall"
        if room_key not in wall_mats:
            wall_mats[room_key] = _add_texture_material(
                spec, f"wall:{room_key}", structure_texture(f"wall:{room_key}",
                                                            config.texture_px),
                repeat=(1.0, 1.0), uniform=True)
        d = wall.direction
        n = _wall_inward_normal(wall, house)
        yaw = math.atan2(d[1], d[0])
        quat = [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]
        for s0, s1, z0, z1 in wall_pieces(wall):
            mid = wall.p0 + d * ((s0 + s1) / 2.0) + n * (t / 2.0)
            world.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX,
                           pos=[mid[0], mid[1], (z0 + z1) / 2.0],
                           size=[(s1 - s0) / 2.0, t / 2.0, (z1 - z0) / 2.0], quat=quat,
                           material=wall_mats[room_key],
                           contype=STATIC_CONTYPE, conaffinity=STATIC_CONAFFINITY)
            geom_instance.append(-1)

    asset_mats: dict[str, str] = {}
    for obj in house.objects:
        if obj.asset_id not in asset_mats:
            asset_mats[obj.asset_id] = _add_texture_material(
                spec, f"asset:{obj.asset_id}", asset_texture(obj.asset_id, config.texture_px))
        corners_z = obj.corners()[:, 2]
        collides = corners_z.max() > config.floor_clearance_m and \
            corners_z.min() < config.robot_height_m
        size = np.maximum(obj.size / 2.0, 0.005)
        world.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=obj.centre.tolist(),
                       size=size.tolist(), quat=_quat_from_matrix(obj.rotation).tolist(),
                       material=asset_mats[obj.asset_id],
                       contype=STATIC_CONTYPE if collides else 0,
                       conaffinity=STATIC_CONAFFINITY if collides else 0)
        geom_instance.append(obj.instance_id)

    robot = world.add_body(name=ROBOT_BODY, mass=1.0, inertia=[0.1, 0.1, 0.1])
    robot.add_joint(name="x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    robot.add_joint(name="y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0])
    robot.add_joint(name="yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    body_half = (config.robot_height_m - config.floor_clearance_m) / 2.0
    robot.add_geom(name="robot", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                   size=[config.robot_radius_m, body_half, 0.0],
                   pos=[0.0, 0.0, config.floor_clearance_m + body_half], group=ROBOT_GROUP,
                   contype=ROBOT_CONTYPE, conaffinity=ROBOT_CONAFFINITY, rgba=[0.2, 0.2, 0.8, 1])
    robot_geom_index = len(geom_instance)
    geom_instance.append(-1)
    robot.add_camera(name=CAMERA_NAME, pos=[0.0, 0.0, config.camera_height_m],
                     quat=camera_quat(config.camera_pitch_deg).tolist(),
                     fovy=vertical_fov_deg(config.hfov_deg, config.width, config.height))

    model = spec.compile()
    if model.ngeom != len(geom_instance):  # pragma: no cover - guards the bookkeeping above
        raise RuntimeError(f"scene built {model.ngeom} geoms but tracked {len(geom_instance)}")
    extent = float(model.stat.extent)
    model.vis.map.znear = 0.02 / extent
    model.vis.map.zfar = max(config.depth_max_m * 2.0, 50.0) / extent
    return SceneModel(model=model, geom_instance=np.asarray(geom_instance, np.int32),
                      robot_geom=robot_geom_index,
                      camera_id=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME))
