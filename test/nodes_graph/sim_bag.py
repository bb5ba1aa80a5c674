"""A small sim recording written straight with BagWriter (the topics sim_node publishes):
a synthetic one-room house rendered by HouseSimulator at low resolution along a scripted path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from dgn_ros.sim.config import SimulatorConfig
from dgn_ros.sim.house import AssetIndex, AssetInfo, parse_house
from dgn_ros.sim.simulator import HouseSimulator

ASSETS = AssetIndex({
    "Test_Chair": AssetInfo("Test_Chair", "Chair", (0.5, 0.9, 0.5)),
    "Test_Table": AssetInfo("Test_Table", "DiningTable", (1.0, 0.75, 0.8)),
    "Test_Sofa": AssetInfo("Test_Sofa", "Sofa", (0.8, 0.8, 2.0)),
})
PATH = ["RotateLeft", "RotateLeft", "RotateLeft", "RotateLeft", "MoveAhead", "MoveAhead",
        "RotateRight", "RotateRight", "RotateRight", "RotateRight"]


def _pt(x, y, z):
    return {"x": x, "y": y, "z": z}


def house_record(width=6.0, depth=5.0) -> dict:
    corners = [(0.0, 0.0), (width, 0.0), (width, depth), (0.0, depth)]
    walls = [{"id": f"wall|1|{k}", "roomId": "room|1", "polygon": [
        _pt(corners[k][0], 0, corners[k][1]), _pt(corners[(k + 1) % 4][0], 0,
                                                  corners[(k + 1) % 4][1]),
        _pt(corners[k][0], 2.5, corners[k][1]),
        _pt(corners[(k + 1) % 4][0], 2.5, corners[(k + 1) % 4][1])]} for k in range(4)]

    def obj(oid, asset, x, y, z, yaw=0.0):
        return {"id": oid, "assetId": asset, "position": _pt(x, z, y),
                "rotation": _pt(0, yaw, 0), "children": []}

    return {"id": "replay-test", "rooms": [{"id": "room|1", "roomType": "LivingRoom",
                                            "floorPolygon": [_pt(x, 0, y) for x, y in corners]}],
            "walls": walls, "doors": [], "windows": [],
            "objects": [obj("chair1", "Test_Chair", 4.5, 1.2, 0.45),
                        obj("chair2", "Test_Chair", 4.5, 3.6, 0.45),
                        obj("table", "Test_Table", 1.2, 4.2, 0.375),
                        obj("sofa", "Test_Sofa", 0.6, 1.0, 0.4)],
            "metadata": {"agent": {"position": _pt(2.5, 0.9, 2.5), "rotation": _pt(0, 90, 0)},
                         "schema": "1.0.0"}}


def write_sim_bag(path: Path, snapshot=None, house=None, cfg: SimulatorConfig | None = None,
                  path_actions: list[str] | None = None, episode: str = "replay-test/0",
                  episodes: int = 1) -> dict:
    """Write the bag; returns {"instances": {id: (type, centre)}, "frames": n,
    "camera_errors": [max |T_odom∘extrinsics - T_sim|]}."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from dgn_ros.nodes.ros_conversions import (array_to_image, base_to_optical,
                                               camera_info_from_k, ns_to_stamp, pose_matrix,
                                               quaternion_from_yaw)
    from dgn_ros.tools.bag_io import BagWriter

    house = house or parse_house(house_record(), 0, ASSETS)
    cfg = cfg or SimulatorConfig(width=96, height=72)
    actions = path_actions or PATH
    writer = BagWriter(path)
    topics = {"/camera/camera/color/image_raw": "sensor_msgs/msg/Image",
              "/camera/camera/aligned_depth_to_color/image_raw": "sensor_msgs/msg/Image",
              "/camera/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
              "/sim/instance_ids": "sensor_msgs/msg/Image", "/odom": "nav_msgs/msg/Odometry",
              "/sim/instance_labels": "std_msgs/msg/String",
              "/sim/episode": "std_msgs/msg/String"}
    if snapshot is not None:
        topics["/dgn/ikg"] = "dgn_interfaces/msg/IkgSnapshot"
    for t, ty in topics.items():
        writer.add_topic(t, ty)
    errors = []
    with HouseSimulator(house, cfg) as sim:
        labels = {str(i): info.object_type for i, info in sim.instances.items()}
        T_base_cam = base_to_optical(cfg.camera_height_m, cfg.camera_pitch_deg, 0.0)
        ns = 0
        for e in range(episodes):
            sim.reset()
            ns += 1
            name = episode if episodes == 1 else f"{episode[:-2]}/{e}"
            writer.write("/sim/episode", ns, serialize_message(String(data=name)))
            writer.write("/sim/instance_labels", ns + 1,
                         serialize_message(String(data=json.dumps(labels))))
            for k in range(len(actions) + 1):
                if k:
                    sim.step(actions[k - 1])
                f = sim.render()
                ns += 500_000_000
                st = ns_to_stamp(ns)
                odom = Odometry()
                odom.header.stamp, odom.header.frame_id = st, "odom"
                odom.child_frame_id = "base_link"
                odom.pose.pose.position.x, odom.pose.pose.position.y = f.robot_pose[:2]
                odom.pose.pose.orientation = quaternion_from_yaw(f.robot_pose[2])
                T = pose_matrix(odom.pose.pose.position, odom.pose.pose.orientation) @ T_base_cam
                errors.append(float(np.abs(T - f.T_map_camera).max()))
                depth_mm = np.clip(np.rint(f.depth_m * 1000.0), 0, 65535).astype(np.uint16)
                fid = "camera_color_optical_frame"
                for topic, msg in (
                        ("/camera/camera/color/image_raw", array_to_image(f.rgb, "rgb8", st, fid)),
                        ("/camera/camera/aligned_depth_to_color/image_raw",
                         array_to_image(depth_mm, "16UC1", st, fid)),
                        ("/sim/instance_ids", array_to_image(f.instance_ids, "32SC1", st, fid)),
                        ("/camera/camera/color/camera_info",
                         camera_info_from_k(f.K, f.rgb.shape[1], f.rgb.shape[0], st, fid)),
                        ("/odom", odom)):
                    writer.write(topic, ns, serialize_message(msg))
            if snapshot is not None:
                ns += 500_000_000
                writer.write("/dgn/ikg", ns, serialize_message(snapshot))
        instances = {i: (info.object_type, np.asarray(info.centre, float))
                     for i, info in sim.instances.items()}
    writer.close()
    assert math.isfinite(max(errors))
    return {"instances": instances, "frames": episodes * (len(actions) + 1),
            "camera_errors": errors}
