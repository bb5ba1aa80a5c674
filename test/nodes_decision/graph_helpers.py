"""Helpers of the decision/planner graph tests: synthetic RGB-D frames, a minimal lock-step
simulator node, waiting on rclpy futures from the test thread."""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from dgn_ros.core.actions import apply_action
from dgn_ros.nodes.ros_conversions import (array_to_image, base_to_optical, camera_info_from_k,
                                          ns_to_stamp, pose_to_msg, quaternion_from_yaw)

W, H = 64, 48
K = np.array([[32.0, 0, 32.0], [0, 32.0, 24.0], [0, 0, 1]])


def wait_future(future, timeout: float = 30.0):
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    assert done.wait(timeout), "future not done in time"
    return future.result()


def wait_until(cond, timeout: float = 30.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"{what} not met within {timeout} s"
        time.sleep(0.02)


def wait_matched(node, *publishers, timeout: float = 20.0) -> None:
    """Each publisher matched with its subscribers and settled, for a node spun elsewhere
    (a message sent into a half-finished match is lost: dgn_ros.nodes.discovery)."""
    from dgn_ros.nodes.discovery import ReaderMatchMonitor

    lacking = ReaderMatchMonitor(node, publishers, minimum=1).wait(timeout, settle_s=0.5)
    assert not lacking, f"not matched within {timeout} s: {'; '.join(lacking)}"



def camera_matrix(pose) -> np.ndarray:
    x, y, yaw = pose
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = [x, y]
    return T @ base_to_optical(0.9)


class FakeSim:
    """A lock-step stand-in for sim_node + perception_node on one node: publishes depth
    (a wall ``wall_m`` ahead in every direction), camera_info, odom and an observation array
    (``objects`` = [(category, x, y)] always reported), executes ``dgn/action`` kinematically
    and answers with ``sim/step_done``."""

    def __init__(self, node, objects=(), wall_m: float = 3.0, pose=(0.0, 0.0, 0.0)):
        from dgn_interfaces.msg import DiscreteAction, InstanceObservationArray
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import UInt64

        rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node = node
        self.objects = list(objects)
        self.wall_m = wall_m
        self.pose = tuple(pose)
        self.clock_ns = 1_000_000_000
        self.actions: list[tuple[str, int]] = []
        self.pub_depth = node.create_publisher(
            Image, "camera/camera/aligned_depth_to_color/image_raw", rel)
        self.pub_info = node.create_publisher(CameraInfo, "camera/camera/color/camera_info", rel)
        self.pub_odom = node.create_publisher(Odometry, "odom", rel)
        self.pub_obs = node.create_publisher(InstanceObservationArray, "dgn/observations", rel)
        self.pub_done = node.create_publisher(UInt64, "sim/step_done", rel)
        node.create_subscription(DiscreteAction, "dgn/action", self.on_action, rel)
        self._UInt64 = UInt64

    def wait_connected(self, timeout: float = 20.0) -> None:
        """The decision node is subscribed to the frames and step_done (and settled)."""
        wait_matched(self.node, self.pub_obs, self.pub_depth, self.pub_info, self.pub_odom,
                     self.pub_done, timeout=timeout)

    def publish_frame(self) -> None:
        from dgn_interfaces.msg import InstanceObservation, InstanceObservationArray
        from nav_msgs.msg import Odometry

        stamp = ns_to_stamp(self.clock_ns)
        x, y, yaw = self.pose
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, "odom", "base_link"
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(x), float(y)
        odom.pose.pose.orientation = quaternion_from_yaw(yaw)
        self.pub_odom.publish(odom)
        self.pub_info.publish(camera_info_from_k(K, W, H, stamp, "cam"))
        depth = np.full((H, W), self.wall_m, np.float32)
        self.pub_depth.publish(array_to_image(depth, "32FC1", stamp, "cam"))
        arr = InstanceObservationArray()
        arr.header.stamp, arr.header.frame_id = stamp, "map"
        arr.robot_pose = odom.pose.pose
        T = camera_matrix(self.pose)
        arr.camera_pose = pose_to_msg(T)
        for i, (cat, ox, oy) in enumerate(self.objects):
            o = InstanceObservation(category=cat, score=1.0, bbox=[10.0, 10.0, 30.0, 30.0],
                                    instance_hint=i)
            o.position.x, o.position.y, o.position.z = float(ox), float(oy), 0.5
            kp = np.random.default_rng(i).uniform(10, 30, (12, 2)).astype(np.float32)
            o.keypoints = kp.reshape(-1).tolist()
            o.descriptors = np.random.default_rng(100 + i).standard_normal(
                (12, 8)).astype(np.float32).reshape(-1).tolist()
            o.descriptor_size = 8
            o.stamp = stamp
            arr.observations.append(o)
        self.pub_obs.publish(arr)

    def on_action(self, msg) -> None:
        self.actions.append((msg.action, int(msg.sequence)))
        if msg.action != "Done":
            self.pose = apply_action(self.pose, msg.action, 0.25, 90.0)
        self.clock_ns += 500_000_000
        self.publish_frame()
        self.pub_done.publish(self._UInt64(data=int(msg.sequence)))
