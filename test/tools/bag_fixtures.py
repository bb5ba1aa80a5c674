"""Deterministic messages of every kind a bag must carry, and a helper to write them."""

from __future__ import annotations

import numpy as np
from rclpy.serialization import serialize_message

from dgn_ros.tools.bag_io import BagWriter

RGB_TOPIC = "/camera/camera/color/image_raw"
DEPTH_TOPIC = "/camera/camera/aligned_depth_to_color/image_raw"
INFO_TOPIC = "/camera/camera/color/camera_info"


def camera_messages(n: int, width: int = 640, height: int = 480, period_ns: int = 33_333_333):
    """n frames of rgb8 + 16UC1 depth + camera_info with distinct pixel content."""
    from sensor_msgs.msg import CameraInfo, Image

    rng = np.random.default_rng(7)
    base_rgb = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    base_depth = rng.integers(300, 6000, (height, width), dtype=np.uint16)
    out = []
    for i in range(n):
        stamp_ns = 1_700_000_000_000_000_000 + i * period_ns
        rgb = Image()
        rgb.header.stamp.sec, rgb.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        rgb.header.frame_id = "camera_color_optical_frame"
        rgb.height, rgb.width, rgb.encoding, rgb.step = height, width, "rgb8", width * 3
        rgb.data = np.roll(base_rgb, i, axis=1).tobytes()
        depth = Image()
        depth.header = rgb.header
        depth.height, depth.width, depth.encoding, depth.step = height, width, "16UC1", width * 2
        depth.data = np.roll(base_depth, i, axis=0).tobytes()
        info = CameraInfo()
        info.header = rgb.header
        info.height, info.width = height, width
        info.distortion_model = "plumb_bob"
        info.d = [0.0] * 5
        info.k = [380.0, 0.0, 320.0, 0.0, 380.0, 240.0, 0.0, 0.0, 1.0]
        info.p = [380.0, 0.0, 320.0, 0.0, 0.0, 380.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        out += [(RGB_TOPIC, "sensor_msgs/msg/Image", stamp_ns, rgb),
                (DEPTH_TOPIC, "sensor_msgs/msg/Image", stamp_ns + 1000, depth),
                (INFO_TOPIC, "sensor_msgs/msg/CameraInfo", stamp_ns + 2000, info)]
    return out


def custom_messages(n: int):
    """n of each dgn_interfaces message that travels on topics, all fields populated."""
    from dgn_interfaces.msg import (CategoryPrior, CategoryPriorList, DiscreteAction, IkgEdge,
                                    IkgNode, IkgSnapshot, InstanceObservation,
                                    InstanceObservationArray)

    out = []
    for i in range(n):
        stamp_ns = 1_700_000_000_010_000_000 + i * 100_000_000
        sec, nsec = divmod(stamp_ns, 10**9)
        obs = InstanceObservation(category="Chair", detector_label="chair", score=0.5 + i / 100,
                                  descriptor_size=2, instance_hint=i)
        obs.bbox = [1.0, 2.0, 30.0, 40.5 + i]
        obs.position.x, obs.position.y, obs.position.z = 1.0 + i, -2.0, 0.45
        obs.f_ext = [0.0, 1.5, float(i)]
        obs.keypoints = [10.0, 11.0, 12.5, 13.0]
        obs.descriptors = [0.1, 0.2, 0.3, 0.4 + i]
        obs.stamp.sec, obs.stamp.nanosec = sec, nsec
        arr = InstanceObservationArray(f_ext_categories=["Bed", "Chair", "Sofa"], observations=[obs])
        arr.header.frame_id = "map"
        arr.header.stamp.sec, arr.header.stamp.nanosec = sec, nsec
        arr.robot_pose.position.x = float(i)
        arr.robot_pose.orientation.w = 1.0
        arr.camera_pose.orientation.z = 1.0
        node = IkgNode(id=i, category="Bed", sigma=i + 1, visited=bool(i % 2), num_keypoints=7)
        node.position.y = 3.0
        node.f_ext = [0.25]
        edge = IkgEdge(source=i, target=i + 1, weight=1.25, path_length=2.0, obstacle_ratio=0.5)
        snap = IkgSnapshot(revision=i, f_ext_categories=["Bed"], nodes=[node], edges=[edge])
        snap.header = arr.header
        priors = CategoryPriorList(target_category="Book", ekg_revision=i, priors=[
            CategoryPrior(category="Shelf", probability=0.3),
            CategoryPrior(category="Desk", probability=0.2)])
        action = DiscreteAction(action=DiscreteAction.MOVE_AHEAD, sequence=i)
        action.header = arr.header
        out += [("/dgn/observations", "dgn_interfaces/msg/InstanceObservationArray", stamp_ns, arr),
                ("/dgn/ikg", "dgn_interfaces/msg/IkgSnapshot", stamp_ns + 1, snap),
                ("/dgn/priors", "dgn_interfaces/msg/CategoryPriorList", stamp_ns + 2, priors),
                ("/dgn/action", "dgn_interfaces/msg/DiscreteAction", stamp_ns + 3, action)]
    return out


def write_bag(path, messages) -> dict[str, list[bytes]]:
    """Write (topic, type, stamp, msg) tuples; returns the serialized bytes per topic."""
    writer = BagWriter(path)
    by_topic: dict[str, list[bytes]] = {}
    for topic, msgtype, stamp, msg in sorted(messages, key=lambda m: m[2]):
        writer.add_topic(topic, msgtype)
        data = serialize_message(msg)
        writer.write(topic, stamp, data)
        by_topic.setdefault(topic, []).append(data)
    writer.close()
    return by_topic


def read_bag(path) -> dict[str, list[bytes]]:
    from dgn_ros.tools.bag_io import BagReader

    out: dict[str, list[bytes]] = {}
    with BagReader(path) as reader:
        for topic, _stamp, data in reader.messages():
            out.setdefault(topic, []).append(data)
    return out
