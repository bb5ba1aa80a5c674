"""Where a sensing node gets the base and camera poses of a frame: TF or odometry.

``pose_source: tf`` (the default, REP 105): the camera pose is the TF lookup
``map_frame → <the image's frame_id>`` (or ``camera_frame``) at the image stamp, the base pose
``map_frame → base_frame`` at the same stamp. The robot's own tree supplies them: the base
driver's ``odom → base_link``, the robot description's ``base_link → camera_link``, the
RealSense driver's optical frames, and localisation's ``map → odom`` (a static identity when
there is none; sim_node publishes all of them).

``pose_source: odom``: for a base without TF, the nav_msgs/Odometry on ``odom`` nearest to the
stamp is the base pose in ``map`` and the camera pose is it times the extrinsics parameters
``camera_height_m``, ``camera_pitch_deg`` and ``camera_forward_m``.

Both raise :class:`dgn_ros.nodes.ros_conversions.FrameError` whose text starts with
"missing TF" / "stale TF" (or "missing pose" / "stale pose" for odometry), so that the node
logs one line, reports it on /diagnostics and skips the frame.
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

from dgn_ros.core.transform_buffer import (ExtrapolationError, TransformBuffer,
                                           TransformError)
from dgn_ros.nodes.parameters import ParameterSpec
from dgn_ros.nodes.ros_conversions import FrameError, base_to_optical, pose_matrix, stamp_to_ns


def pose_parameters(max_pose_age_s: float) -> list[ParameterSpec]:
    """The parameters of :class:`RobotPoses`, declared by each node that uses it."""
    return [
        ParameterSpec("pose_source", "tf", "where the camera and base poses come from: tf "
                      "(/tf, /tf_static) or odom (nav_msgs/Odometry on odom + the camera_* "
                      "extrinsics)", choices=("tf", "odom")),
        ParameterSpec("map_frame", "map", "fixed frame of the outputs (tf: the lookup target; "
                      "odom: the odometry's frame is taken as this one)"),
        ParameterSpec("base_frame", "base_link", "robot base frame (tf only)"),
        ParameterSpec("camera_frame", "", "camera optical frame (tf only); empty: the "
                      "frame_id of each image"),
        ParameterSpec("max_pose_age_s", max_pose_age_s, "largest gap between the frame stamp "
                      "and the nearest pose sample (odometry, or a TF edge's history) that is "
                      "still used", minimum=0.0, maximum=60.0),
        ParameterSpec("camera_height_m", 0.9, "odom only: optical centre above base_link",
                      minimum=0.0, maximum=5.0),
        ParameterSpec("camera_pitch_deg", 0.0, "odom only: camera tilt, positive looks down",
                      minimum=-90.0, maximum=90.0),
        ParameterSpec("camera_forward_m", 0.0, "odom only: optical centre ahead of base_link",
                      minimum=-5.0, maximum=5.0),
    ]


class RobotPoses:
    """Base and camera poses by stamp, from TF or odometry (see the module docstring).

    ``on_update()`` is called after every pose message (TF or odometry), so that frames
    waiting for their pose can be tried again.
    """

    def __init__(self, node, params: dict, on_error=None, on_update=None,
                 odom_qos=None):
        self.node, self.params = node, params
        self.mode = params["pose_source"]
        self.map_frame = params["map_frame"]
        self.max_age_ns = int(params["max_pose_age_s"] * 1e9)
        self.on_update = on_update
        self._lock = threading.Lock()
        if self.mode == "tf":
            from dgn_ros.nodes.tf_io import TransformListener

            self.buffer = TransformBuffer(cache_s=max(10.0, 2 * params["max_pose_age_s"]))
            self.listener = TransformListener(node, self.buffer, on_error=on_error,
                                              on_update=self._updated, lock=self._lock)
        else:
            from nav_msgs.msg import Odometry
            from rclpy.qos import QoSProfile, ReliabilityPolicy

            self.T_base_camera = base_to_optical(params["camera_height_m"],
                                                 params["camera_pitch_deg"],
                                                 params["camera_forward_m"])
            self.odom: deque = deque(maxlen=200)  # (stamp_ns, T_map_base)
            qos = odom_qos or QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
            node.create_subscription(Odometry, "odom", self._on_odom, qos)

    def _updated(self) -> None:
        if self.on_update is not None:
            self.on_update()

    def _on_odom(self, msg) -> None:
        try:
            T = pose_matrix(msg.pose.pose.position, msg.pose.pose.orientation)
        except FrameError:
            return  # reported when a frame asks for it: "stale pose" from the last good one
        with self._lock:
            self.odom.append((stamp_to_ns(msg.header.stamp), T))
        self._updated()

    def _camera_frame(self, image_frame: str) -> str:
        frame = self.params["camera_frame"] or image_frame
        if not frame:
            raise FrameError("missing TF: the image has no frame_id and camera_frame is "
                             "not set, so the camera's TF frame is unknown")
        return frame

    def has_pose_after(self, stamp_ns: int, image_frame: str = "") -> bool:
        """True once a pose at or after ``stamp_ns`` has arrived (nothing to wait for)."""
        with self._lock:
            if self.mode == "odom":
                return bool(self.odom) and self.odom[-1][0] >= stamp_ns
            try:
                frames = [self.params["base_frame"]]
                if image_frame or self.params["camera_frame"]:
                    frames.append(self._camera_frame(image_frame))
                for frame in frames:
                    newest = self.buffer.latest_common_stamp(self.map_frame, frame)
                    if newest is not None and newest < stamp_ns:
                        return False
                return True
            except (TransformError, FrameError):
                return False

    def poses_at(self, stamp_ns: int, image_frame: str = "") -> tuple[np.ndarray, np.ndarray]:
        """(T_map_base, T_map_camera) at the stamp; FrameError when there is none."""
        with self._lock:
            if self.mode == "odom":
                T_map_base = self._odom_at(stamp_ns)
                return T_map_base, T_map_base @ self.T_base_camera
            camera = self._camera_frame(image_frame)
            return (self._lookup(self.params["base_frame"], stamp_ns),
                    self._lookup(camera, stamp_ns))

    def latest_base_pose(self) -> np.ndarray | None:
        """T_map_base at the newest time known, None when there is none (for control)."""
        with self._lock:
            if self.mode == "odom":
                return self.odom[-1][1] if self.odom else None
            try:
                return self.buffer.lookup(self.map_frame, self.params["base_frame"])
            except TransformError:
                return None

    def _lookup(self, frame: str, stamp_ns: int) -> np.ndarray:
        try:
            return self.buffer.lookup(self.map_frame, frame, stamp_ns, self.max_age_ns)
        except ExtrapolationError as exc:
            raise FrameError(f"stale TF: {exc} (max_pose_age_s)") from None
        except TransformError as exc:
            raise FrameError(f"missing TF {self.map_frame} → {frame}: {exc}") from None

    def _odom_at(self, stamp_ns: int) -> np.ndarray:
        if not self.odom:
            raise FrameError("missing pose: no odometry received yet on "
                             f"{self.node.resolve_topic_name('odom')}")
        s, T = min(self.odom, key=lambda item: abs(item[0] - stamp_ns))
        if abs(s - stamp_ns) > self.max_age_ns:
            raise FrameError(f"stale pose: nearest odometry is {abs(s - stamp_ns) / 1e9:.3f} s "
                             "from the frame "
                             f"(max_pose_age_s {self.params['max_pose_age_s']:g})")
        return T
