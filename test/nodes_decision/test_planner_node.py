"""planner_node as a separate process: a synthetic depth stream (a wall 2 m ahead) builds the
grid published on dgn/map; plan_path goes around the wall; a dgn/path is followed on cmd_vel.
Poses travel on /tf and /tf_static as on a robot (the default pose_source)."""

import math

import numpy as np

from graph_helpers import K, H, W, wait_matched, wait_until
from ros_procs import tool

from dgn_ros.nodes.service_call import call_with_resend


def test_map_plan_path_and_path_following(procs, ros_env, client_node):
    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import OccupancyGrid, Path
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image

    from dgn_interfaces.srv import PlanPath
    from dgn_ros.nodes.ros_conversions import (array_to_image, base_to_optical,
                                              camera_info_from_k, ns_to_stamp,
                                              quaternion_from_yaw)
    from dgn_ros.nodes.tf_io import StaticTransformPublisher, TransformPublisher, transform_stamped

    planner = procs([tool("planner_node"), "--ros-args", "-p", "map_period_s:=0.0",
                     "-p", "execute_actions:=true",
                     "-p", "reliability:=reliable"], ros_env)
    planner.wait_for(r"planner node ready", timeout=40)
    node = client_node
    rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub_depth = node.create_publisher(Image, "camera/camera/aligned_depth_to_color/image_raw",
                                      rel)
    pub_info = node.create_publisher(CameraInfo, "camera/camera/color/camera_info", rel)
    tf, tf_static = TransformPublisher(node), StaticTransformPublisher(node)
    tf_static.send([transform_stamped("map", "odom", ns_to_stamp(0), np.eye(4)),
                    transform_stamped("base_link", "cam", ns_to_stamp(0), base_to_optical(0.9))])

    def send_pose(stamp, x, yaw):
        T = np.eye(4)
        T[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        T[0, 3] = x
        tf.send([transform_stamped("odom", "base_link", stamp, T)])

    pub_path = node.create_publisher(Path, "dgn/path", 10)
    maps, cmds = [], []
    node.create_subscription(OccupancyGrid, "dgn/map", maps.append, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    node.create_subscription(Twist, "cmd_vel", cmds.append, 10)
    wait_matched(node, pub_depth, tf.publisher, pub_info)

    # a wall 2 m ahead, 1.4 m wide (x right in the optical frame: columns), floor to 1.2 m
    u = np.arange(W)
    lateral = (u - K[0, 2]) / K[0, 0] * 2.0
    depth = np.zeros((H, W), np.float32)
    depth[:, np.abs(lateral) <= 0.7] = 2.0
    stamp_ns = 1_000_000_000

    def send(yaw):
        nonlocal stamp_ns
        stamp_ns += 100_000_000
        stamp = ns_to_stamp(stamp_ns)
        send_pose(stamp, 0.0, yaw)
        pub_info.publish(camera_info_from_k(K, W, H, stamp, "cam"))
        pub_depth.publish(array_to_image(depth, "32FC1", stamp, "cam"))

    for _ in range(3):
        send(0.0)
    wait_until(lambda: len(maps) > 0, 20, "dgn/map")
    grid = maps[-1]
    res = grid.info.resolution
    data = np.array(grid.data, np.int8).reshape(grid.info.height, grid.info.width)
    col = int((2.05 - grid.info.origin.position.x) / res)
    row = int((0.0 - grid.info.origin.position.y) / res)
    assert (data[row - 2:row + 3, col - 1:col + 2] == 100).any()    # the wall
    assert data[row, int((1.0 - grid.info.origin.position.x) / res)] == 0  # free before it

    # a depth frame whose stamp TF has not reached (the base driver stopped): skipped, named
    late = ns_to_stamp(stamp_ns + 5_000_000_000)
    pub_info.publish(camera_info_from_k(K, W, H, late, "cam"))
    pub_depth.publish(array_to_image(depth, "32FC1", late, "cam"))
    planner.wait_for(r"depth frame skipped: stale TF: odom → base_link at", timeout=20)
    # and one in a frame the tree does not hold
    pub_depth.publish(array_to_image(depth, "32FC1", ns_to_stamp(stamp_ns), "lidar"))
    planner.wait_for(r"depth frame skipped: missing TF map → lidar: source frame 'lidar' is "
                     r"unknown", timeout=20)

    client = node.create_client(PlanPath, "plan_path")
    assert client.wait_for_service(timeout_sec=20)
    req = PlanPath.Request()
    req.start.pose.orientation = quaternion_from_yaw(0.0)
    req.goal.pose.position.x = 3.0
    req.goal_tolerance = 0.2
    resp = call_with_resend(client, req, 20)
    assert resp is not None and resp.success, resp and resp.message
    xy = np.array([(p.pose.position.x, p.pose.position.y) for p in resp.path.poses])
    assert math.hypot(xy[-1, 0] - 3.0, xy[-1, 1]) <= 0.25
    assert np.abs(xy[:, 1]).max() > 0.7       # around the wall, not through it
    assert resp.length > 3.0 and resp.actions

    far = PlanPath.Request()
    far.goal.pose.position.x = 2.05           # inside the wall, no tolerance to step off
    far.goal_tolerance = 0.01
    bad = call_with_resend(client, far, 20)
    assert bad is not None and not bad.success and "no collision-free path" in bad.message

    # execution: follow a straight path from the current pose (0, 0, 0)
    path = Path()
    path.header.frame_id = "map"
    for x in (0.0, 0.5, 1.0):
        ps = PoseStamped()
        ps.pose.position.x = x
        path.poses.append(ps)
    wait_matched(node, pub_path)
    pub_path.publish(path)
    wait_until(lambda: len(cmds) >= 3, 20, "cmd_vel")
    assert all(0.0 < c.linear.x <= 0.3 + 1e-9 for c in cmds[:3])
    assert all(abs(c.angular.z) < 1e-6 for c in cmds[:3])   # straight ahead
    # the base at the end: a zero twist, then nothing more
    send_pose(ns_to_stamp(stamp_ns + 1), 0.98, 0.0)
    planner.wait_for(r"path end reached", timeout=20)
    wait_until(lambda: any(c.linear.x == 0.0 and c.angular.z == 0.0 for c in cmds), 10,
               "a zero twist at the path's end")

    # a discrete action on a real base: RotateLeft turns left in place until the pose shows
    # the new heading, then dgn/step_done reports its sequence
    from dgn_interfaces.msg import DiscreteAction
    from std_msgs.msg import UInt64

    done = []
    node.create_subscription(UInt64, "dgn/step_done", lambda m: done.append(m.data), rel)
    pub_action = node.create_publisher(DiscreteAction, "dgn/action", rel)
    wait_matched(node, pub_action)
    n = len(cmds)
    pub_action.publish(DiscreteAction(action="RotateLeft", sequence=7))
    wait_until(lambda: len(cmds) >= n + 3, 20, "cmd_vel for the action")
    assert all(c.linear.x == 0.0 and c.angular.z > 0 for c in cmds[n:n + 3])
    assert not done
    send_pose(ns_to_stamp(stamp_ns + 2), 0.98, math.pi / 2)
    wait_until(lambda: done == [7], 20, "dgn/step_done 7")
