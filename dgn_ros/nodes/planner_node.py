"""planner_node: occupancy grid, A* service and path execution (paper Sec. III-C).

- Mapping: aligned depth + camera_info + the camera pose at the depth stamp ->
  :class:`dgn_ros.core.occupancy.OccupancyGrid`. The pose comes from TF (``map_frame →`` the
  depth image's frame_id) or, with ``pose_source: odom``, from odometry times the extrinsics
  parameters (:class:`dgn_ros.nodes.pose_source.RobotPoses`). The grid is published as
  nav_msgs/OccupancyGrid on ``dgn/map`` at most every ``map_period_s``.
- ``plan_path`` (dgn_interfaces/PlanPath): A* (:func:`dgn_ros.core.astar.astar`) on the grid
  inflated by the robot radius, the path as nav_msgs/Path, its length and the discrete actions
  (:func:`dgn_ros.core.actions.compile_actions`).
- Execution on a velocity base: a nav_msgs/Path on ``dgn/path`` is followed by a pure-pursuit
  controller (:class:`PurePursuit`) publishing geometry_msgs/Twist on ``cmd_vel`` from the
  newest base pose (TF ``map_frame → base_frame``, or odometry),
  stopping (zero twist) at the end. With ``execute_actions`` the decision node's discrete
  actions (``dgn/action``) are executed the same way (:class:`PoseGoal`: drive to the action's
  end pose, turn to its heading) and each is reported on ``dgn/step_done`` (the robot graph
  remaps the decision node's ``sim/step_done`` to it). In the simulator sim_node executes the
  actions itself, so all of this is for a real base.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from dgn_ros.core.actions import compile_actions
from dgn_ros.core.astar import astar
from dgn_ros.core.config import load_config as load_dgn_config
from dgn_ros.core.occupancy import OccupancyGrid
from dgn_ros.nodes.diagnostics import NodeDiagnostics
from dgn_ros.nodes.parameters import ParameterSpec, declare_parameters
from dgn_ros.nodes.pose_source import RobotPoses, pose_parameters
from dgn_ros.nodes.ros_conversions import (FrameError, depth_to_metres, intrinsics_matrix,
                                          quaternion_from_yaw, sensor_qos, stamp_to_ns,
                                          yaw_from_quaternion)
from dgn_ros.nodes.runner import run_node

PARAMETERS = [
    ParameterSpec("dgn_config", "",
                  "DGN core config YAML (grid, planning); empty: config/dgn.yaml"),
    ParameterSpec("reliability", "reliable", "QoS reliability of the sensor topics",
                  choices=("reliable", "best_effort")),
    ParameterSpec("depth_max_m", 20.0, "depth beyond this is invalid", minimum=0.1,
                  maximum=100.0),
    ParameterSpec("pose_wait_s", 0.2, "wall seconds a depth frame waits for a pose (TF or "
                  "odometry) at or after its stamp before the nearest older one is used",
                  minimum=0.0, maximum=5.0),
    *pose_parameters(max_pose_age_s=0.5),
    ParameterSpec("map_period_s", 1.0, "minimum time between dgn/map messages", minimum=0.0,
                  maximum=60.0),
    ParameterSpec("max_linear_speed", 0.3, "m/s", minimum=0.0, maximum=5.0),
    ParameterSpec("max_angular_speed", 1.0, "rad/s", minimum=0.0, maximum=10.0),
    ParameterSpec("lookahead_m", 0.4, "pure-pursuit lookahead", minimum=0.05, maximum=5.0),
    ParameterSpec("goal_tolerance_m", 0.1, "stop this close to the path's end", minimum=0.01,
                  maximum=5.0),
    ParameterSpec("execute_actions", False, "execute dgn/action discrete actions on cmd_vel "
                  "and report each on dgn/step_done (a real base; sim_node does it itself)"),
    ParameterSpec("move_step_m", 0.25, "translation of one discrete move", minimum=0.01,
                  maximum=5.0),
    ParameterSpec("rotate_step_deg", 90.0, "rotation of one discrete turn", minimum=1.0,
                  maximum=180.0),
    ParameterSpec("yaw_tolerance_deg", 3.0, "heading tolerance of an executed action",
                  minimum=0.1, maximum=45.0),
    ParameterSpec("control_rate_hz", 20.0, "cmd_vel rate while following", minimum=1.0,
                  maximum=200.0),
]


# ---- pure pursuit ---------------------------------------------------------------------------

@dataclass
class PurePursuit:
    """Pure-pursuit path follower for a differential-drive base.

    Steers towards the point ``lookahead`` metres ahead along the path (curvature
    2 sin(alpha) / L); turns in place when that point is more than 60 degrees off the
    heading; slows down near the end; reports done within ``goal_tolerance`` of the last point.
    """

    max_linear: float = 0.3
    max_angular: float = 1.0
    lookahead: float = 0.4
    goal_tolerance: float = 0.1

    def __post_init__(self) -> None:
        self.path = np.zeros((0, 2))
        self._progress = 0  # index of the segment the robot is on (never goes back)

    def set_path(self, xy) -> None:
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        self.path = pts
        self._progress = 0

    @property
    def active(self) -> bool:
        return len(self.path) > 0

    def command(self, x: float, y: float, yaw: float) -> tuple[float, float, bool]:
        """(linear m/s, angular rad/s, done) for the robot at (x, y, yaw)."""
        if not self.active:
            return 0.0, 0.0, True
        end = self.path[-1]
        dist_end = math.hypot(end[0] - x, end[1] - y)
        if dist_end <= self.goal_tolerance:
            self.path = np.zeros((0, 2))
            return 0.0, 0.0, True
        target = self._lookahead_point(np.array([x, y]))
        dx, dy = target[0] - x, target[1] - y
        alpha = math.atan2(dy, dx) - yaw
        alpha = math.atan2(math.sin(alpha), math.cos(alpha))
        if abs(alpha) > math.radians(60):
            w = math.copysign(self.max_angular, alpha)
            return 0.0, w, False
        L = max(math.hypot(dx, dy), 1e-6)
        v = min(self.max_linear, max(dist_end, 0.05))
        w = v * 2.0 * math.sin(alpha) / L
        if abs(w) > self.max_angular:
            v *= self.max_angular / abs(w)
            w = math.copysign(self.max_angular, w)
        return v, w, False

    def _lookahead_point(self, p: np.ndarray) -> np.ndarray:
        pts = self.path
        if len(pts) == 1:
            return pts[0]
        # advance the progress index to the nearest segment ahead
        best, best_d = self._progress, float("inf")
        for i in range(self._progress, len(pts) - 1):
            a, b = pts[i], pts[i + 1]
            ab = b - a
            t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
            d = float(np.linalg.norm(a + t * ab - p))
            if d < best_d - 1e-9:
                best, best_d = i, d
        self._progress = best
        # walk lookahead metres from the projection
        a, b = pts[best], pts[best + 1]
        ab = b - a
        t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
        cur = a + t * ab
        remaining = self.lookahead
        i = best
        while True:
            nxt = pts[i + 1]
            seg = float(np.linalg.norm(nxt - cur))
            if seg >= remaining:
                return cur + (nxt - cur) * (remaining / max(seg, 1e-12))
            remaining -= seg
            cur = nxt
            i += 1
            if i >= len(pts) - 1:
                return pts[-1]


class PoseGoal:
    """Carries a differential-drive base to one pose: pure pursuit to the position (turning
    towards it first), then a proportional turn in place to the heading. This is how one
    discrete action (``MoveAhead`` 0.25 m, ``RotateLeft`` 90 deg, a strafe as turn-drive-turn)
    is executed on a real base."""

    def __init__(self, follower: PurePursuit, yaw_tolerance: float = math.radians(3.0)):
        self.follower = follower
        self.yaw_tolerance = yaw_tolerance
        self.target: tuple[float, float, float] | None = None

    def set_target(self, start: tuple[float, float, float],
                   target: tuple[float, float, float]) -> None:
        self.target = tuple(float(v) for v in target)
        if math.hypot(target[0] - start[0], target[1] - start[1]) > self.follower.goal_tolerance:
            self.follower.set_path([start[:2], target[:2]])
        else:
            self.follower.set_path([])

    @property
    def active(self) -> bool:
        return self.target is not None

    def command(self, x: float, y: float, yaw: float) -> tuple[float, float, bool]:
        if self.target is None:
            return 0.0, 0.0, True
        if self.follower.active:
            v, w, done = self.follower.command(x, y, yaw)
            if not done:
                return v, w, False
        err = self.target[2] - yaw
        err = math.atan2(math.sin(err), math.cos(err))
        if abs(err) <= self.yaw_tolerance:
            self.target = None
            return 0.0, 0.0, True
        w = max(-self.follower.max_angular, min(self.follower.max_angular, 2.0 * err))
        if abs(w) < 0.2 * self.follower.max_angular:
            w = math.copysign(0.2 * self.follower.max_angular, err)
        return 0.0, w, False


# ---- planning on a grid ---------------------------------------------------------------------

class PlanError(ValueError):
    """A plan request that cannot be answered (no map yet, start/goal outside, no path)."""


def plan_on_grid(grid: OccupancyGrid, start_pose: tuple[float, float, float],
                 goal_xy: tuple[float, float], robot_radius: float, tolerance: float,
                 unknown_is_blocked: bool, move_step: float, rotate_step_deg: float,
                 allow_strafe: bool, max_actions: int):
    """(path xy (n, 2), length m, actions) from A* on the inflated grid (Sec. III-C)."""
    x, y, _ = start_pose
    grid.ensure_contains(min(x, goal_xy[0]), min(y, goal_xy[1]),
                         max(x, goal_xy[0]), max(y, goal_xy[1]))
    blocked = grid.inflated(robot_radius, unknown_is_blocked)
    start = grid.world_to_cell(x, y)
    goal = grid.world_to_cell(*goal_xy)
    path, cost = astar(blocked, start, goal, goal_radius=tolerance / grid.resolution)
    if path is None:
        raise PlanError(f"no collision-free path from ({x:.2f}, {y:.2f}) to "
                        f"({goal_xy[0]:.2f}, {goal_xy[1]:.2f})")
    xy = grid.cells_to_world(np.array(path))
    xy[0] = (x, y)
    actions = compile_actions(xy, start_pose, move_step, rotate_step_deg, allow_strafe,
                              max_actions=max_actions)
    return xy, float(cost) * grid.resolution, actions


def grid_to_msg(grid: OccupancyGrid, stamp, frame_id: str = "map"):
    """nav_msgs/OccupancyGrid: 0 free, 100 occupied, -1 unknown (row = y, col = x)."""
    from nav_msgs.msg import OccupancyGrid as GridMsg

    msg = GridMsg()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    rows, cols = grid.shape
    msg.info.resolution = float(grid.resolution)
    msg.info.width, msg.info.height = int(cols), int(rows)
    msg.info.origin.position.x, msg.info.origin.position.y = grid.origin
    msg.info.origin.orientation.w = 1.0
    data = np.full((rows, cols), -1, dtype=np.int8)
    data[grid.free()] = 0
    data[grid.occupied()] = 100
    msg.data = data.reshape(-1).tolist()
    return msg


class PlannerNode(Node):
    def __init__(self):
        super().__init__("planner_node")
        from dgn_interfaces.srv import PlanPath
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import OccupancyGrid as GridMsg
        from nav_msgs.msg import Path
        from sensor_msgs.msg import CameraInfo, Image

        self.params = p = declare_parameters(self, PARAMETERS)
        self.cfg = load_dgn_config(p["dgn_config"] or None)
        self.diag = NodeDiagnostics(self)
        self.poses = RobotPoses(self, p, on_error=self.diag.problem,
                                on_update=self._try_depth,
                                odom_qos=sensor_qos(p["reliability"], 20))
        self._waiting_depth: list[tuple[float, object]] = []  # (arrival, msg), oldest first
        self.grid: OccupancyGrid | None = None
        self._lock = threading.Lock()
        self._info = None
        self._last_map = -1e9
        self._Twist = Twist
        self.controller = PurePursuit(p["max_linear_speed"], p["max_angular_speed"],
                                      p["lookahead_m"], p["goal_tolerance_m"])
        sq = sensor_qos(p["reliability"], depth=5)
        self.create_subscription(Image, "camera/camera/aligned_depth_to_color/image_raw",
                                 self.on_depth, sq)
        self.create_subscription(CameraInfo, "camera/camera/color/camera_info", self.on_info, sq)
        self.create_subscription(Path, "dgn/path", self.on_path, 10)
        self.map_pub = self.create_publisher(
            GridMsg, "dgn/map", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                           durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", 10)
        self.create_service(PlanPath, "plan_path", self.on_plan)
        self.pose_goal = PoseGoal(PurePursuit(p["max_linear_speed"], p["max_angular_speed"],
                                              p["lookahead_m"], p["goal_tolerance_m"]),
                                  math.radians(p["yaw_tolerance_deg"]))
        self._action_seq: int | None = None
        if p["execute_actions"]:
            from dgn_interfaces.msg import DiscreteAction
            from std_msgs.msg import UInt64

            self._UInt64 = UInt64
            reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            self.done_pub = self.create_publisher(UInt64, "dgn/step_done", reliable)
            self.create_subscription(DiscreteAction, "dgn/action", self.on_action, reliable)
        self.create_timer(1.0 / p["control_rate_hz"], self.on_control)
        self.get_logger().info("planner node ready: plan_path, dgn/map, dgn/path -> cmd_vel")

    # ---- mapping --------------------------------------------------------------------------

    def on_info(self, msg) -> None:
        self._info = msg

    def latest_pose(self) -> tuple[float, float, float] | None:
        """(x, y, yaw) of the base in map_frame at the newest time known, or None."""
        T = self.poses.latest_base_pose()
        if T is None:
            return None
        return float(T[0, 3]), float(T[1, 3]), math.atan2(T[1, 0], T[0, 0])

    def on_depth(self, msg) -> None:
        """Queue the frame until its pose has arrived (or ``pose_wait_s`` has passed)."""
        self._waiting_depth.append((time.monotonic(), msg))
        del self._waiting_depth[:-5]
        self._try_depth()

    def _try_depth(self) -> None:
        while self._waiting_depth:
            arrival, msg = self._waiting_depth[0]
            if (not self.poses.has_pose_after(stamp_to_ns(msg.header.stamp),
                                              msg.header.frame_id)
                    and time.monotonic() - arrival < self.params["pose_wait_s"]):
                return  # keep frame order: later frames wait behind this one
            self._waiting_depth.pop(0)
            self.integrate(msg)

    def integrate(self, msg) -> None:
        t0 = time.perf_counter()
        try:
            if self._info is None:
                raise FrameError("no camera_info received yet")
            depth = depth_to_metres(msg, max_m=self.params["depth_max_m"])
            K = intrinsics_matrix(self._info, depth.shape[1], depth.shape[0])
        except FrameError as exc:
            self.diag.problem(f"depth frame skipped: {exc}")
            return
        stamp = stamp_to_ns(msg.header.stamp)
        try:
            T_map_base, T_map_camera = self.poses.poses_at(stamp, msg.header.frame_id)
        except FrameError as exc:
            self.diag.problem(f"depth frame skipped: {exc}")
            return
        with self._lock:
            if self.grid is None:
                self.grid = OccupancyGrid.around(T_map_base[0, 3], T_map_base[1, 3],
                                                 self.cfg.grid)
            self.grid.integrate_depth(depth, K, T_map_camera)
        self.diag.count("depth_frames")
        self.diag.latency("integrate", time.perf_counter() - t0)
        now = time.monotonic()
        if now - self._last_map >= self.params["map_period_s"]:
            self._last_map = now
            with self._lock:
                msg_out = grid_to_msg(self.grid, msg.header.stamp)
                self.diag.set("grid_cells", f"{self.grid.shape[0]}x{self.grid.shape[1]}")
            self.map_pub.publish(msg_out)

    # ---- plan_path ------------------------------------------------------------------------

    def on_plan(self, request, response):
        from geometry_msgs.msg import PoseStamped

        t0 = time.perf_counter()
        pl = self.cfg.planning
        start = request.start.pose
        start_pose = (start.position.x, start.position.y, yaw_from_quaternion(start.orientation))
        if start.orientation.w == 0 and start.orientation.z == 0 and start.orientation.x == 0 \
                and start.orientation.y == 0:
            start_pose = (start.position.x, start.position.y, 0.0)
        goal_xy = (request.goal.pose.position.x, request.goal.pose.position.y)
        tol = float(request.goal_tolerance) or max(pl.robot_radius_m, 0.1)
        with self._lock:
            grid = self.grid
            if grid is None:
                response.success = False
                response.message = "no occupancy grid yet (no depth frame integrated)"
                return response
            try:
                xy, length, actions = plan_on_grid(
                    grid, start_pose, goal_xy, pl.robot_radius_m, tol, pl.unknown_is_blocked,
                    pl.move_step_m, pl.rotate_step_deg, pl.allow_strafe, pl.max_actions)
            except (PlanError, ValueError) as exc:
                response.success = False
                response.message = str(exc)
                return response
        response.path.header.frame_id = self.params["map_frame"]
        response.path.header.stamp = self.get_clock().now().to_msg()
        for i, (px, py) in enumerate(xy):
            ps = PoseStamped()
            ps.header = response.path.header
            ps.pose.position.x, ps.pose.position.y = float(px), float(py)
            nxt = xy[min(i + 1, len(xy) - 1)]
            prv = xy[max(i - 1, 0)]
            heading = math.atan2(nxt[1] - prv[1], nxt[0] - prv[0]) if len(xy) > 1 else \
                start_pose[2]
            ps.pose.orientation = quaternion_from_yaw(heading)
            response.path.poses.append(ps)
        response.length = float(length)
        response.actions = list(actions)
        response.success = True
        self.diag.latency("plan", time.perf_counter() - t0)
        return response

    # ---- execution ------------------------------------------------------------------------

    def on_path(self, msg) -> None:
        xy = [(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]
        self.controller.set_path(xy)
        self.get_logger().info(f"following a path of {len(xy)} poses")

    def on_action(self, msg) -> None:
        """Start executing one discrete action from the current odometry pose."""
        from dgn_ros.core.actions import apply_action

        pose = self.latest_pose()
        if msg.action == "Done" or pose is None:
            if pose is None and msg.action != "Done":
                self.diag.problem(f"action {msg.action} (sequence {msg.sequence}) not "
                                  "executed: no base pose (TF or odometry)")
            self.done_pub.publish(self._UInt64(data=int(msg.sequence)))
            return
        try:
            target = apply_action(pose, msg.action, self.params["move_step_m"],
                                  self.params["rotate_step_deg"])
        except ValueError as exc:
            self.diag.problem(f"action sequence {msg.sequence}: {exc}")
            self.done_pub.publish(self._UInt64(data=int(msg.sequence)))
            return
        self.pose_goal.set_target(pose, target)
        self._action_seq = int(msg.sequence)

    def on_control(self) -> None:
        if self._waiting_depth:
            self._try_depth()
        if self.pose_goal.active:
            pose = self.latest_pose()
            if pose is None:
                return
            v, w, done = self.pose_goal.command(*pose)
            cmd = self._Twist()
            cmd.linear.x, cmd.angular.z = float(v), float(w)
            self.cmd_pub.publish(cmd)
            if done and self._action_seq is not None:
                self.done_pub.publish(self._UInt64(data=self._action_seq))
                self.diag.count("actions_executed")
                self._action_seq = None
            return
        if not self.controller.active:
            return
        pose = self.latest_pose()
        if pose is None:
            self.diag.problem("path following paused: no base pose (TF or odometry)")
            return
        v, w, done = self.controller.command(*pose)
        cmd = self._Twist()
        cmd.linear.x, cmd.angular.z = float(v), float(w)
        self.cmd_pub.publish(cmd)
        if done:
            self.get_logger().info("path end reached")
            self.diag.count("paths_completed")


def main(argv: list[str] | None = None) -> int:
    return run_node(PlannerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
