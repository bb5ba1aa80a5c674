"""The house simulator: a robot with a RealSense-like RGB-D camera in a MuJoCo house.

Discrete actions are the paper's (Sec. IV-A): MoveAhead, MoveLeft, MoveRight (strafe, 0.25 m),
RotateLeft, RotateRight (90°), Done; MoveBack is accepted too. A move that would put the robot
cylinder into a wall or object, or off the house floor, is refused and the robot stays put
(``step`` returns False). Continuous poses (``set_pose``, ``apply_velocity``) serve the velocity
follower. Collision uses MuJoCo's own narrow phase on the robot cylinder (``mj_collision``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

import dgn_ros.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from dgn_ros.sim.config import SimulatorConfig
from dgn_ros.sim.geometry import point_in_edges, polygon_edges
from dgn_ros.sim.house import House
from dgn_ros.sim.scene import ROBOT_GROUP, build_scene

ACTIONS = ("MoveAhead", "MoveLeft", "MoveRight", "RotateLeft", "RotateRight", "Done")
EXTRA_ACTIONS = ("MoveBack",)
# Camera optical frame (z forward, x right, y down) from MuJoCo's camera frame (y up, looks −z).
MJ_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])
# Compare segmentation object types with a plain int: the enum costs ~600 ms a frame (DESIGN §5).
GEOM_OBJTYPE = int(mujoco.mjtObj.mjOBJ_GEOM)


def depth_and_segmentation(renderer: mujoco.Renderer) -> tuple[np.ndarray, np.ndarray] | None:
    """Metric depth (H, W) float32 and segmentation (H, W, 2) int32 (object id, object type)
    of the renderer's current scene from one render pass, as ``mujoco.Renderer``'s depth and
    segmentation modes give them from two: both modes render with the same segment flags,
    and one ``mjr_readPixels`` reads the colour and depth buffers together. A third of a
    step's rendering saved (a test compares the two ways pixel for pixel). None when this
    mujoco's Renderer lacks the attributes used here (its internals), so the caller renders
    twice instead."""
    try:
        scene, rect, context = renderer._scene, renderer._rect, renderer._mjr_context
        model, gl, h, w = renderer._model, renderer._gl_context, renderer._height, renderer._width
    except AttributeError:
        return None
    if context is None:
        raise RuntimeError("render cannot be called after close")
    flags = scene.flags.copy()
    try:
        scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        if gl:
            gl.make_current()
        colour = np.empty((h, w, 3), dtype=np.uint8)
        depth = np.empty((h, w), dtype=np.float32)
        mujoco.mjr_render(rect, scene, context)
        mujoco.mjr_readPixels(colour, depth, rect, context)
    finally:
        np.copyto(scene.flags, flags)
    # the depth buffer to metres, in the precision mujoco.Renderer uses
    extent = model.stat.extent
    zfar, znear = np.float32(model.vis.map.zfar * extent), np.float32(model.vis.map.znear * extent)
    z = depth.astype(np.float64)
    if scene.camera[0].orthographic:
        z = zfar - z * (zfar - znear)
    else:
        c_coef = -(zfar + znear) / (zfar - znear)
        d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)    # reversed Z
        d_coef = np.float32(-0.5) * d_coef
        z = d_coef / (z + c_coef)
    depth = z.astype(np.float32)
    # segment colours to (object id, object type); segment id 0 is the background
    ids = colour.astype(np.uint32)
    segid = ids[:, :, 0] + ids[:, :, 1] * (2 ** 8) + ids[:, :, 2] * (2 ** 16)
    lut = np.full((scene.ngeom + 1, 2), -1, dtype=np.int32)
    visible = [g for g in scene.geoms[:scene.ngeom] if g.segid != -1]
    rows = np.array([g.segid + 1 for g in visible], np.int32)
    lut[rows, 0] = np.array([g.objid for g in visible], np.int32)
    lut[rows, 1] = np.array([g.objtype for g in visible], np.int32)
    seg = lut[segid]
    if gl:    # EGL and OSMesa images come upside down
        depth, seg = np.flipud(depth), np.flipud(seg)
    return np.ascontiguousarray(depth), np.ascontiguousarray(seg)


class SimulatorError(ValueError):
    """A request the simulator cannot honour: unknown action, pose in collision, bad config."""


@dataclass
class Frame:
    """One RGB-D observation with ground truth, as a RealSense on the robot would give it."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32 metres along the optical axis; 0 = no return
    instance_ids: np.ndarray  # (H, W) int32 instance id per pixel, -1 for structure/background
    K: np.ndarray  # (3, 3) float64 pinhole intrinsics (OpenCV convention, pixel centres at ints)
    T_map_camera: np.ndarray  # (4, 4) pose of the optical frame in the map frame
    robot_pose: tuple[float, float, float]  # x, y, yaw (rad, CCW) in the map frame
    stamp: float  # simulated seconds since reset


@dataclass(frozen=True)
class InstanceInfo:
    """Ground truth of one object instance, map frame."""

    instance_id: int
    object_id: str
    object_type: str
    asset_id: str
    centre: np.ndarray  # (3,)
    size: np.ndarray  # (3,) box extents along its own axes
    footprint: np.ndarray  # (K, 2) floor-projected convex outline
    parent: int


def intrinsics(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """Pinhole K for a square-pixel camera of the given horizontal field of view."""
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class HouseSimulator:
    """A MuJoCo scene of one house with a movable robot and its camera.

    ``dt_per_step`` advances the frame stamp per discrete action, so stamps are reproducible.
    """

    def __init__(self, house: House, config: SimulatorConfig | None = None,
                 dt_per_step: float = 0.5):
        self.house = house
        self.config = config or SimulatorConfig()
        self.config.validate("simulator")
        self.scene = build_scene(house, self.config)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.dt_per_step = dt_per_step
        self.K = intrinsics(self.config.width, self.config.height, self.config.hfov_deg)
        self.instances: dict[int, InstanceInfo] = {
            o.instance_id: InstanceInfo(o.instance_id, o.object_id, o.object_type, o.asset_id,
                                        o.centre.copy(), o.size.copy(), o.footprint(), o.parent)
            for o in house.objects}
        self._room_edges = [polygon_edges(r.polygon) for r in house.rooms]
        self._renderer: mujoco.Renderer | None = None
        self._free_cache: dict[tuple[int, int], bool] = {}
        self._pose = (0.0, 0.0, 0.0)
        self.stamp = 0.0
        start = house.agent_start
        x0, y0 = (start.x, start.y) if start else tuple((house.rooms[0].polygon.mean(axis=0)))
        self._apply_pose(float(x0), float(y0), start.yaw if start else 0.0)

    # -- poses and collision ------------------------------------------------------------
    @property
    def pose(self) -> tuple[float, float, float]:
        return self._pose

    def _apply_pose(self, x: float, y: float, yaw: float) -> None:
        self._pose = (x, y, wrap_angle(yaw))
        self.data.qpos[:3] = [x, y, self._pose[2]]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # camera poses are computed here, not above

    def on_floor(self, x: float, y: float) -> bool:
        return any(point_in_edges(x, y, edges) for edges in self._room_edges)

    def is_free(self, x: float, y: float) -> bool:
        """True when the robot cylinder at (x, y) is on the floor and touches nothing."""
        key = (round(x * 1000.0), round(y * 1000.0))
        cached = self._free_cache.get(key)
        if cached is not None:
            return cached
        free = self.on_floor(x, y) and not self._collides_at(x, y)
        self._free_cache[key] = free
        return free

    def _collides_at(self, x: float, y: float) -> bool:
        saved = self.data.qpos[:3].copy()
        self.data.qpos[:3] = [x, y, 0.0]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        hit = any(self.data.contact[i].dist < 0.0 for i in range(self.data.ncon))
        self.data.qpos[:3] = saved
        mujoco.mj_kinematics(self.model, self.data)
        return hit

    def segment_free(self, a: Iterable[float], b: Iterable[float]) -> bool:
        """Every point of the straight move a→b is free (sampled at ≤ radius/2 spacing)."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / (self.config.robot_radius_m / 2.0))))
        return all(self.is_free(*(a + (b - a) * k / n)) for k in range(n + 1))

    def set_pose(self, x: float, y: float, yaw: float, check: bool = True) -> bool:
        """Teleport the robot; with ``check`` a pose in collision is refused (returns False)."""
        if check and not self.is_free(x, y):
            return False
        self._apply_pose(float(x), float(y), float(yaw))
        return True

    def reset(self, pose: tuple[float, float, float] | None = None) -> Frame | None:
        """Put the robot at ``pose`` (default: the house's agent start); raises
        :class:`SimulatorError` if that pose is in collision or off the floor."""
        if pose is None:
            start = self.house.agent_start
            if start is None:
                raise SimulatorError(f"house {self.house.index}: field 'metadata.agent': "
                                     "no start pose and none given")
            pose = (start.x, start.y, start.yaw)
        x, y, yaw = (float(v) for v in pose)
        if not self.is_free(x, y):
            raise SimulatorError(f"house {self.house.index}: start pose ({x:.3f}, {y:.3f}) is "
                                 "in collision or off the floor")
        self._apply_pose(x, y, yaw)
        self.stamp = 0.0
        return None

    # -- actions ------------------------------------------------------------------------
    def step(self, action: str) -> bool:
        """Execute one discrete action; True when the robot moved or turned."""
        x, y, yaw = self._pose
        self.stamp += self.dt_per_step
        step = self.config.step_m
        turn = math.radians(self.config.rotate_deg)
        offsets = {"MoveAhead": 0.0, "MoveLeft": math.pi / 2.0, "MoveRight": -math.pi / 2.0,
                   "MoveBack": math.pi}
        if action in offsets:
            heading = yaw + offsets[action]
            nx = round(x + step * math.cos(heading), 6)
            ny = round(y + step * math.sin(heading), 6)
            if not self.segment_free((x, y), (nx, ny)):
                return False
            self._apply_pose(nx, ny, yaw)
            return True
        if action in ("RotateLeft", "RotateRight"):
            new_yaw = yaw + (turn if action == "RotateLeft" else -turn)
            # keep grid-aligned headings exact, so repeated turns do not drift
            quarter = round(new_yaw / (math.pi / 2.0))
            if abs(new_yaw - quarter * math.pi / 2.0) < 1e-6:
                new_yaw = quarter * math.pi / 2.0
            self._apply_pose(x, y, new_yaw)
            return True
        if action == "Done":
            return False
        raise SimulatorError(f"unknown action {action!r}; expected one of "
                             f"{', '.join(ACTIONS + EXTRA_ACTIONS)}")

    def apply_velocity(self, v: float, omega: float, dt: float) -> bool:
        """Integrate a unicycle command (m/s forward, rad/s CCW) for ``dt`` seconds; the motion
        is refused (False) if the swept path would collide. Used by the velocity follower."""
        x, y, yaw = self._pose
        n = max(1, int(math.ceil(abs(v * dt) / (self.config.robot_radius_m / 2.0))))
        pts = [(x, y)]
        th = yaw
        for _ in range(n):
            th_mid = th + omega * dt / (2 * n)
            x += v * dt / n * math.cos(th_mid)
            y += v * dt / n * math.sin(th_mid)
            th += omega * dt / n
            pts.append((x, y))
        self.stamp += dt
        if not all(self.is_free(px, py) for px, py in pts[1:]):
            return False
        self._apply_pose(x, y, th)
        return True

    # -- sensing ------------------------------------------------------------------------
    def _get_renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.config.height, self.config.width)
            self._option = mujoco.MjvOption()
            self._option.geomgroup[ROBOT_GROUP] = 0
        return self._renderer

    def camera_pose(self) -> np.ndarray:
        """T_map_camera (4×4) of the optical frame (z forward, x right, y down)."""
        cam = self.scene.camera_id
        T = np.eye(4)
        T[:3, :3] = self.data.cam_xmat[cam].reshape(3, 3) @ MJ_TO_OPTICAL
        T[:3, 3] = self.data.cam_xpos[cam]
        return T

    def render(self) -> Frame:
        """RGB, metric depth and instance ids from the robot's camera at its current pose."""
        renderer = self._get_renderer()
        cam = self.scene.camera_id
        renderer.update_scene(self.data, camera=cam, scene_option=self._option)
        rgb = renderer.render().copy()
        both = depth_and_segmentation(renderer)
        if both is not None:
            depth, seg = both
        else:
            depth, seg = self._depth_and_segmentation_apart(renderer)
        is_geom = (seg[..., 1] == GEOM_OBJTYPE) & (seg[..., 0] >= 0)
        instance_ids = self._instance_ids(seg)
        depth[(~is_geom) | (depth >= self.config.depth_max_m)] = 0.0
        return Frame(rgb=rgb, depth_m=depth, instance_ids=instance_ids,
                     K=self.K.copy(), T_map_camera=self.camera_pose(), robot_pose=self._pose,
                     stamp=self.stamp)

    def _depth_and_segmentation_apart(self, renderer: mujoco.Renderer
                                      ) -> tuple[np.ndarray, np.ndarray]:
        """Depth and segmentation from two passes of ``mujoco.Renderer``'s own modes (the
        reference :func:`depth_and_segmentation` is tested against)."""
        cam = self.scene.camera_id
        renderer.enable_depth_rendering()
        renderer.update_scene(self.data, camera=cam, scene_option=self._option)
        depth = renderer.render().astype(np.float32, copy=True)
        renderer.disable_depth_rendering()
        renderer.enable_segmentation_rendering()
        renderer.update_scene(self.data, camera=cam, scene_option=self._option)
        seg = renderer.render()
        renderer.disable_segmentation_rendering()
        return depth, seg

    def render_instance_ids_at(self, pose: tuple[float, float, float]) -> np.ndarray:
        """Only the instance-id image from ``pose`` (one render pass: visibility checks)."""
        saved = self._pose
        self._apply_pose(*pose)
        try:
            renderer = self._get_renderer()
            renderer.enable_segmentation_rendering()
            renderer.update_scene(self.data, camera=self.scene.camera_id,
                                  scene_option=self._option)
            seg = renderer.render()
            renderer.disable_segmentation_rendering()
            return self._instance_ids(seg)
        finally:
            self._apply_pose(*saved)

    def _instance_ids(self, seg: np.ndarray) -> np.ndarray:
        geom_ids = seg[..., 0]
        is_geom = (seg[..., 1] == GEOM_OBJTYPE) & (geom_ids >= 0)
        lut = self.scene.geom_instance
        return np.where(is_geom, lut[np.clip(geom_ids, 0, len(lut) - 1)], -1).astype(np.int32)

    def render_at(self, pose: tuple[float, float, float]) -> Frame:
        """Render from another pose (goal images) and put the robot back where it was."""
        saved = self._pose
        self._apply_pose(*pose)
        try:
            return self.render()
        finally:
            self._apply_pose(*saved)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "HouseSimulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
