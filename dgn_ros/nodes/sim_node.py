"""sim_node: the MuJoCo house simulator on ROS, looking like a RealSense on a mobile base.

Wraps :class:`dgn_ros.sim.simulator.HouseSimulator`. After every executed command it renders
and publishes, all with one stamp (the simulated clock):

- ``camera/camera/color/image_raw`` (rgb8), ``camera/camera/aligned_depth_to_color/image_raw``
  (16UC1 millimetres, 0 = no return), ``camera/camera/color/camera_info``
- ``sim/instance_ids`` (32SC1, -1 = structure) when ``publish_segmentation``
- ``odom`` (odom == map: the simulator's pose is ground truth), ``/tf`` ``odom → base_link``
  (when ``publish_tf``) and ``/clock``
- then ``sim/step_done`` (UInt64 = the DiscreteAction.sequence just executed).

Latched at start-up on ``/tf_static`` (when ``publish_tf``), as a RealSense on a robot with a
localisation would have them: ``map → odom`` (identity), ``base_link → camera_link`` (the
simulator's camera height and pitch) and ``camera_link → camera_color_optical_frame`` (REP 103
optical axes).

Latched (reliable, transient_local) on every episode load: ``sim/instance_labels`` (JSON
{"<id>": "<objectType>"}), ``sim/episode`` (JSON ground truth, so a recorded bag carries it:
the episode's fields plus ``houses_file``, ``episodes_file``, ``episode_index`` and
``instances`` = [{"id", "category", "position"}]) and ``sim/goal_instance_ids`` (32SC1 instance
ids of the goal image, same stamp as the goal image: lets a ground-truth perception node
describe the goal image).

Before an episode's first frame the node waits (``match_wait_s``, ``match_settle_s``) until its
camera and ``/tf`` publishers are matched with every subscriber discovery knows of: in lock-step
a frame lost to a half-finished match is never sent again (:mod:`dgn_ros.nodes.discovery`). A
subscriber that never matches (an incompatible QoS) is named in a WARN after the wait.

The clock never goes backwards: it starts at 1 s and advances ``step_period_s`` per discrete
action and per episode load, and by 1 / ``cmd_vel_rate_hz`` per velocity tick, so a replay is
deterministic whatever the wall-clock speed.

    ros2 run dgn_ros sim_node --ros-args -p episodes_file:=out/episodes.json -p episode_index:=0
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from dgn_ros.nodes.diagnostics import NodeDiagnostics
from dgn_ros.nodes.discovery import ReaderMatchMonitor
from dgn_ros.nodes.parameters import ParameterSpec, declare_parameters
from dgn_ros.nodes.ros_conversions import (array_to_image, base_to_optical, camera_info_from_k,
                                           ns_to_stamp, quaternion_from_yaw, sensor_qos)
from dgn_ros.nodes.runner import run_node
from dgn_ros.nodes.tf_io import StaticTransformPublisher, TransformPublisher, transform_stamped

COLOR_TOPIC = "camera/camera/color/image_raw"
DEPTH_TOPIC = "camera/camera/aligned_depth_to_color/image_raw"
INFO_TOPIC = "camera/camera/color/camera_info"

PARAMETERS = [
    ParameterSpec("houses_file", "", "ProcTHOR houses JSONL(.gz); empty: <data_dir>/houses/"
                  "dev.jsonl.gz (an episode's own house_file name is looked up next to it)"),
    ParameterSpec("house_index", -1, "house loaded at start-up at its agent start; -1: none "
                  "until an episode is loaded", minimum=-1),
    ParameterSpec("episodes_file", "", "episodes JSON loaded at start-up (and the default of "
                  "sim/load_episode requests with an empty episodes_file); empty: none"),
    ParameterSpec("episode_index", 0, "episode of episodes_file loaded at start-up", minimum=0),
    ParameterSpec("config_file", "", "simulator config YAML; empty: config/sim.yaml"),
    ParameterSpec("width", 0, "image width override, pixels; 0: the config's", minimum=0,
                  maximum=4096),
    ParameterSpec("height", 0, "image height override, pixels; 0: the config's", minimum=0,
                  maximum=4096),
    ParameterSpec("hfov_deg", 0.0, "horizontal field of view override; 0: the config's",
                  minimum=0.0, maximum=170.0),
    ParameterSpec("publish_segmentation", True, "publish sim/instance_ids with every frame"),
    ParameterSpec("step_period_s", 0.5, "simulated seconds per discrete action", minimum=0.001,
                  maximum=60.0),
    ParameterSpec("cmd_vel_rate_hz", 10.0, "integration rate of cmd_vel Twists", minimum=0.1,
                  maximum=200.0),
    ParameterSpec("cmd_vel_timeout_s", 0.5, "wall seconds after the last Twist before the base "
                  "stops", minimum=0.01, maximum=10.0),
    ParameterSpec("reliability", "reliable", "QoS reliability of the camera topics",
                  choices=("reliable", "best_effort")),
    ParameterSpec("camera_frame", "camera_color_optical_frame", "frame_id of the images"),
    ParameterSpec("odom_frame", "odom", "frame_id of the odometry"),
    ParameterSpec("base_frame", "base_link", "child_frame_id of the odometry"),
    ParameterSpec("map_frame", "map", "parent of the static identity map -> odom transform"),
    ParameterSpec("camera_link_frame", "camera_link", "camera body frame between base_frame "
                  "and camera_frame in the published TF tree"),
    ParameterSpec("publish_tf", True, "publish /tf (odom -> base) and /tf_static (map -> "
                  "odom, base -> camera)"),
    ParameterSpec("match_wait_s", 5.0, "before an episode's first frame, wait up to this long "
                  "until the camera and /tf publishers are matched with every subscriber "
                  "discovery knows of (a frame sent into an unfinished match is lost, and in "
                  "lock-step nothing is sent again); 0: do not wait", minimum=0.0,
                  maximum=120.0),
    ParameterSpec("match_settle_s", 0.5, "how long those matches must have held (the "
                  "subscribers' side of a match cannot be seen from here)", minimum=0.0,
                  maximum=10.0),
]

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class SimNodeError(ValueError):
    """An episode or house that cannot be loaded (message names the file and field)."""


def depth_to_millimetres(depth_m: np.ndarray) -> np.ndarray:
    """16UC1 millimetres from metric depth; 0 (invalid) stays 0, far values saturate."""
    mm = np.rint(np.nan_to_num(depth_m, nan=0.0, posinf=0.0, neginf=0.0) * 1000.0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


class SimNode(Node):
    def __init__(self):
        super().__init__("sim_node")
        from dgn_interfaces.msg import DiscreteAction
        from dgn_interfaces.srv import LoadEpisode
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import String, UInt64

        from dgn_ros.sim.config import load_config, with_overrides

        self.params = p = declare_parameters(self, PARAMETERS)
        config = load_config(p["config_file"] or None)
        overrides = {k: v for k, v in (("width", p["width"]), ("height", p["height"]),
                                       ("hfov_deg", p["hfov_deg"])) if v}
        if overrides:
            config = with_overrides(config, "simulator", **overrides)
        self.sim_config = config.simulator
        self.houses_file = Path(p["houses_file"]) if p["houses_file"] else \
            self._default_houses_file()
        self.sim = None
        self.sim_key: tuple[str, int] | None = None
        self.episode = None
        self.clock_ns = 1_000_000_000
        self._assets = None
        self._twist = None
        self._twist_time = -1e9

        qos = sensor_qos(p["reliability"])
        self.pub_color = self.create_publisher(Image, COLOR_TOPIC, qos)
        self.pub_depth = self.create_publisher(Image, DEPTH_TOPIC, qos)
        self.pub_info = self.create_publisher(CameraInfo, INFO_TOPIC, qos)
        self.pub_ids = self.create_publisher(Image, "sim/instance_ids", qos)
        self.pub_odom = self.create_publisher(Odometry, "odom", RELIABLE)
        self.pub_clock = self.create_publisher(Clock, "/clock", RELIABLE)
        self.pub_done = self.create_publisher(UInt64, "sim/step_done", RELIABLE)
        self.pub_labels = self.create_publisher(String, "sim/instance_labels", LATCHED)
        self.pub_episode = self.create_publisher(String, "sim/episode", LATCHED)
        self.pub_goal_ids = self.create_publisher(Image, "sim/goal_instance_ids", LATCHED)
        self.diag = NodeDiagnostics(self)
        self.create_subscription(DiscreteAction, "dgn/action", self.on_action, RELIABLE)
        self.create_subscription(Twist, "cmd_vel", self.on_twist, 10)
        self.create_service(LoadEpisode, "sim/load_episode", self.on_load_episode)
        self.create_timer(1.0 / p["cmd_vel_rate_hz"], self.on_velocity_tick)
        self.tf_pub = None
        if p["publish_tf"]:
            self.tf_pub = TransformPublisher(self)
            self.tf_static = StaticTransformPublisher(self)
            self.tf_static.send(self.static_transforms())
        frame_pubs = [self.pub_color, self.pub_depth, self.pub_info]
        frame_pubs += [self.pub_ids] if p["publish_segmentation"] else []
        frame_pubs += [self.tf_pub.publisher] if self.tf_pub is not None else []
        self.frame_matches = ReaderMatchMonitor(self, frame_pubs, minimum=0)

        if p["episodes_file"]:
            self.load_episode(p["episodes_file"], p["episode_index"])
        elif p["house_index"] >= 0:
            self.load_house(self.houses_file, p["house_index"])
            self.sim.reset()
            self.publish_ground_truth(None, "", -1)
            self.publish_frame()
        self.get_logger().info(
            f"sim_node ready: {self.sim_config.width}x{self.sim_config.height}, "
            f"service {self.resolve_service_name('sim/load_episode')}")

    # -- loading ------------------------------------------------------------------------
    @staticmethod
    def _default_houses_file() -> Path:
        from dgn_ros.paths import data_dir

        return data_dir() / "houses" / "dev.jsonl.gz"

    def load_house(self, houses_file: Path, index: int) -> None:
        """Build the simulator for one house (kept when the same house is asked again)."""
        from dgn_ros.sim.house import AssetIndex, HouseError, load_houses
        from dgn_ros.sim.simulator import HouseSimulator

        key = (str(houses_file), int(index))
        if self.sim is not None and self.sim_key == key:
            return
        if self._assets is None:
            self._assets = AssetIndex.load()
        try:
            found = list(load_houses(houses_file, self._assets, indices={int(index)}))
        except FileNotFoundError as exc:
            raise SimNodeError(str(exc)) from None
        if not found:
            raise SimNodeError(f"{houses_file}: no house at index {index}")
        house = found[0][1]
        if isinstance(house, HouseError):
            raise SimNodeError(f"{houses_file}: {house}")
        if self.sim is not None:
            self.sim.close()
        self.sim = HouseSimulator(house, self.sim_config, dt_per_step=self.params["step_period_s"])
        self.sim_key = key

    def _houses_file_for(self, episode) -> Path:
        """The houses file an episode names (by file name), next to the configured one."""
        if self.houses_file.name == episode.house_file:
            return self.houses_file
        for candidate in (self.houses_file.parent / episode.house_file,
                          self._default_houses_file().parent / episode.house_file):
            if candidate.is_file():
                return candidate
        self.get_logger().warning(f"episode {episode.episode_id} names houses file "
                                  f"{episode.house_file!r}, not found; using {self.houses_file}")
        return self.houses_file

    def load_episode(self, episodes_file: str, index: int):
        """Load, reset to the start, publish ground truth and the first frame; returns the
        episode and the goal frame. Raises :class:`SimNodeError` with a clear message."""
        from dgn_ros.sim.episodes import load_episodes
        from dgn_ros.sim.simulator import SimulatorError

        if not episodes_file:
            raise SimNodeError("no episodes_file given (request field and parameter are empty)")
        try:
            _, episodes = load_episodes(episodes_file)
        except ValueError as exc:
            raise SimNodeError(str(exc)) from None
        if not 0 <= index < len(episodes):
            raise SimNodeError(f"{episodes_file}: episode_index {index} out of range "
                               f"({len(episodes)} episodes)")
        episode = episodes[index]
        self.load_house(self._houses_file_for(episode), episode.house_index)
        try:
            self.sim.reset(tuple(episode.start))
            goal = self.sim.render_at(tuple(episode.goal_pose))
        except SimulatorError as exc:
            raise SimNodeError(f"{episodes_file}: episodes[{index}]: {exc}") from None
        self.episode = episode
        self.clock_ns += int(self.params["step_period_s"] * 1e9)
        self.publish_ground_truth(episode, episodes_file, index)
        self.goal_stamp = ns_to_stamp(self.clock_ns)
        self.pub_goal_ids.publish(array_to_image(goal.instance_ids, "32SC1", self.goal_stamp,
                                                 self.params["camera_frame"]))
        if self.params["match_wait_s"] > 0:
            lacking = self.frame_matches.wait(self.params["match_wait_s"],
                                              self.params["match_settle_s"])
            if lacking:
                self.diag.problem(f"first frame of episode {episode.episode_id} sent after "
                                  f"match_wait_s {self.params['match_wait_s']} s with "
                                  f"discovery unfinished: {'; '.join(lacking)}")
        self.publish_frame()
        self.diag.set("episode", episode.episode_id)
        self.get_logger().info(f"episode {episode.episode_id} loaded: house "
                               f"{episode.house_index}, target {episode.target_category} "
                               f"(instance {episode.target_instance})")
        return episode, goal

    def publish_ground_truth(self, episode, episodes_file: str, index: int) -> None:
        from std_msgs.msg import String

        sim = self.sim
        labels = {str(i): inst.object_type for i, inst in sorted(sim.instances.items())}
        self.pub_labels.publish(String(data=json.dumps(labels)))
        truth = episode.to_dict() if episode is not None else {"house_index": self.sim_key[1]}
        truth.update(
            houses_file=self.sim_key[0], episodes_file=str(episodes_file), episode_index=index,
            instances=[{"id": int(i), "category": inst.object_type,
                        "position": [float(v) for v in inst.centre]}
                       for i, inst in sorted(sim.instances.items())])
        self.pub_episode.publish(String(data=json.dumps(truth)))

    def on_load_episode(self, request, response):
        from geometry_msgs.msg import PoseStamped

        path = request.episodes_file or self.params["episodes_file"]
        try:
            episode, goal = self.load_episode(path, int(request.episode_index))
        except SimNodeError as exc:
            response.success = False
            response.message = str(exc)
            self.diag.problem(f"load_episode failed: {exc}")
            return response
        h, w = goal.rgb.shape[:2]
        response.goal_image = array_to_image(goal.rgb, "rgb8", self.goal_stamp,
                                             self.params["camera_frame"])
        response.goal_camera_info = camera_info_from_k(goal.K, w, h, self.goal_stamp,
                                                       self.params["camera_frame"])
        response.goal_depth = array_to_image(depth_to_millimetres(goal.depth_m), "16UC1",
                                             self.goal_stamp, self.params["camera_frame"])
        start = PoseStamped()
        start.header.frame_id = "map"
        start.header.stamp = self.goal_stamp
        start.pose.position.x, start.pose.position.y = float(episode.start[0]), \
            float(episode.start[1])
        start.pose.orientation = quaternion_from_yaw(float(episode.start[2]))
        response.start_pose = start
        response.shortest_path_length = float(episode.shortest_path_length)
        response.success = True
        response.message = f"episode {episode.episode_id}: find a {episode.target_category}"
        return response

    # -- commands -----------------------------------------------------------------------
    def on_action(self, msg) -> None:
        from std_msgs.msg import UInt64

        from dgn_ros.sim.simulator import SimulatorError

        if self.sim is None:
            self.diag.problem(f"action {msg.action!r} (sequence {msg.sequence}) ignored: "
                              "no house loaded (call sim/load_episode)")
            return
        t0 = time.perf_counter()
        try:
            moved = self.sim.step(msg.action)
        except SimulatorError as exc:
            self.diag.problem(f"action sequence {msg.sequence}: {exc}; robot not moved")
            moved = False
        self.clock_ns += int(self.params["step_period_s"] * 1e9)
        self.diag.count("actions")
        if not moved and msg.action not in ("Done",):
            self.diag.count("blocked_actions")
        self.publish_frame()
        self.pub_done.publish(UInt64(data=int(msg.sequence)))
        self.diag.latency("step", time.perf_counter() - t0)

    def on_twist(self, msg) -> None:
        self._twist = msg
        self._twist_time = time.monotonic()

    def on_velocity_tick(self) -> None:
        if self._twist is None or self.sim is None:
            return
        if time.monotonic() - self._twist_time > self.params["cmd_vel_timeout_s"]:
            self._twist = None
            return
        dt = 1.0 / self.params["cmd_vel_rate_hz"]
        v, w = float(self._twist.linear.x), float(self._twist.angular.z)
        if not self.sim.apply_velocity(v, w, dt):
            self.diag.count("blocked_velocity")
        self.clock_ns += int(dt * 1e9)
        self.publish_frame(velocity=(v, w))

    # -- output -------------------------------------------------------------------------
    def static_transforms(self) -> list:
        """map → odom (identity), base → camera_link (height, pitch), camera_link → optical."""
        p = self.params
        stamp = ns_to_stamp(self.clock_ns)
        pitch = math.radians(self.sim_config.camera_pitch_deg)
        T_base_link = np.eye(4)
        T_base_link[:3, :3] = [[math.cos(pitch), 0.0, math.sin(pitch)], [0.0, 1.0, 0.0],
                               [-math.sin(pitch), 0.0, math.cos(pitch)]]
        T_base_link[2, 3] = self.sim_config.camera_height_m
        return [transform_stamped(p["map_frame"], p["odom_frame"], stamp, np.eye(4)),
                transform_stamped(p["base_frame"], p["camera_link_frame"], stamp, T_base_link),
                transform_stamped(p["camera_link_frame"], p["camera_frame"], stamp,
                                  base_to_optical(0.0))]

    def publish_frame(self, velocity: tuple[float, float] = (0.0, 0.0)) -> None:
        """Render at the current pose and publish clock, odometry, camera topics."""
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock

        t0 = time.perf_counter()
        frame = self.sim.render()
        self.diag.latency("render", time.perf_counter() - t0)
        stamp = ns_to_stamp(self.clock_ns)
        cam = self.params["camera_frame"]
        self.pub_clock.publish(Clock(clock=stamp))
        x, y, yaw = frame.robot_pose
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = self.params["odom_frame"]
        odom.child_frame_id = self.params["base_frame"]
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(x), float(y)
        odom.pose.pose.orientation = quaternion_from_yaw(float(yaw))
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = velocity
        self.pub_odom.publish(odom)
        if self.tf_pub is not None:
            T = np.eye(4)
            c, s = math.cos(yaw), math.sin(yaw)
            T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
            T[:2, 3] = x, y
            self.tf_pub.send([transform_stamped(self.params["odom_frame"],
                                                self.params["base_frame"], stamp, T)])
        h, w = frame.rgb.shape[:2]
        self.pub_info.publish(camera_info_from_k(frame.K, w, h, stamp, cam))
        if self.params["publish_segmentation"]:
            self.pub_ids.publish(array_to_image(frame.instance_ids, "32SC1", stamp, cam))
        self.pub_depth.publish(array_to_image(depth_to_millimetres(frame.depth_m), "16UC1",
                                              stamp, cam))
        self.pub_color.publish(array_to_image(frame.rgb, "rgb8", stamp, cam))
        self.diag.count("frames")
        self.diag.set("pose", f"{x:.3f} {y:.3f} {math.degrees(yaw):.1f}deg")
        self.diag.set("sim_time_s", f"{self.clock_ns / 1e9:.3f}")

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()
            self.sim = None


def main(argv: list[str] | None = None) -> int:
    return run_node(SimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
