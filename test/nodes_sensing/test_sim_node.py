"""sim_node across processes: episode loading (good and bad), actions, odometry, cmd_vel."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dgn_ros.sim.episodes import load_episodes
from ros_procs import tool
from sensing_probe import HEIGHT, HOUSES, WIDTH, image_array, latched, reliable


def sim_args(extra=()):
    return [tool("sim_node"), "--ros-args", "-p", f"houses_file:={HOUSES}",
            "-p", f"width:={WIDTH}", "-p", f"height:={HEIGHT}", *extra]


def test_load_episode_step_and_cmd_vel(ros_env, procs, probe, episodes_file):
    from dgn_interfaces.msg import DiscreteAction
    from dgn_interfaces.srv import LoadEpisode
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import String, UInt64

    from dgn_ros.nodes.ros_conversions import stamp_to_ns, yaw_from_quaternion

    sim = procs(sim_args(), ros_env)
    sim.wait_for("sim_node ready", timeout=60)
    colors = probe.listen(Image, "camera/camera/color/image_raw", reliable())
    depths = probe.listen(Image, "camera/camera/aligned_depth_to_color/image_raw", reliable())
    infos = probe.listen(CameraInfo, "camera/camera/color/camera_info", reliable())
    ids = probe.listen(Image, "sim/instance_ids", reliable())
    odoms = probe.listen(Odometry, "odom", reliable())
    clocks = probe.listen(Clock, "/clock", reliable())
    from tf2_msgs.msg import TFMessage

    from dgn_ros.core.transform_buffer import TransformBuffer
    from dgn_ros.nodes.tf_io import TF_QOS, TF_STATIC_QOS, TransformListener

    tf_dynamic = probe.listen(TFMessage, "/tf", TF_QOS)
    tf_static = probe.listen(TFMessage, "/tf_static", TF_STATIC_QOS)
    tree = TransformBuffer()
    TransformListener(probe.node, tree)
    dones = probe.listen(UInt64, "sim/step_done", reliable())
    labels = probe.listen(String, "sim/instance_labels", latched())
    truth = probe.listen(String, "sim/episode", latched())

    # bad requests: clear message, node keeps serving
    res = probe.call(LoadEpisode, "sim/load_episode",
                     LoadEpisode.Request(episodes_file="/nonexistent/episodes.json"))
    assert not res.success and "episodes file not found" in res.message
    res = probe.call(LoadEpisode, "sim/load_episode",
                     LoadEpisode.Request(episodes_file=str(episodes_file), episode_index=99))
    assert not res.success and "episode_index 99 out of range (2 episodes)" in res.message

    _, episodes = load_episodes(episodes_file)
    ep = episodes[1]
    res = probe.call(LoadEpisode, "sim/load_episode",
                     LoadEpisode.Request(episodes_file=str(episodes_file), episode_index=1))
    assert res.success, res.message
    assert ep.target_category in res.message
    goal = image_array(res.goal_image)
    assert res.goal_image.encoding == "rgb8" and goal.shape == (HEIGHT, WIDTH, 3)
    assert goal.std() > 1.0  # a rendered picture, not a blank
    assert (res.goal_camera_info.width, res.goal_camera_info.height) == (WIDTH, HEIGHT)
    assert res.goal_camera_info.k[0] > 0
    assert math.isclose(res.start_pose.pose.position.x, ep.start[0], abs_tol=1e-6)
    assert math.isclose(res.start_pose.pose.position.y, ep.start[1], abs_tol=1e-6)
    assert math.isclose(yaw_from_quaternion(res.start_pose.pose.orientation), ep.start[2],
                        abs_tol=1e-6)
    assert math.isclose(res.shortest_path_length, ep.shortest_path_length, rel_tol=1e-5)

    # latched ground truth and labels; first frame of the episode
    probe.spin_until(lambda: truth and labels and colors and depths and ids and odoms,
                     what="ground truth and the first frame")
    gt = json.loads(truth[-1].data)
    assert gt["episode_id"] == ep.episode_id and gt["house_index"] == ep.house_index
    assert gt["target_instance"] == ep.target_instance
    assert gt["target_category"] == ep.target_category
    assert gt["episode_index"] == 1
    by_id = {i["id"]: i for i in gt["instances"]}
    assert by_id[ep.target_instance]["category"] == ep.target_category
    assert np.allclose(by_id[ep.target_instance]["position"], ep.target_position)
    label_map = json.loads(labels[-1].data)
    assert label_map[str(ep.target_instance)] == ep.target_category
    first = colors[-1]
    assert first.encoding == "rgb8" and (first.width, first.height) == (WIDTH, HEIGHT)
    depth = image_array(depths[-1])
    assert depths[-1].encoding == "16UC1" and depth.shape == (HEIGHT, WIDTH)
    assert (depth > 0).any() and depth.max() < 20000  # millimetres inside a room
    seg = image_array(ids[-1])
    assert ids[-1].encoding == "32SC1" and seg.min() >= -1
    assert set(np.unique(seg)) - {-1} <= {int(k) for k in label_map}
    assert stamp_to_ns(depths[-1].header.stamp) == stamp_to_ns(first.header.stamp) == \
        stamp_to_ns(ids[-1].header.stamp) == stamp_to_ns(odoms[-1].header.stamp)
    o0 = odoms[-1].pose.pose
    assert (o0.position.x, o0.position.y) == (ep.start[0], ep.start[1])
    assert odoms[-1].header.frame_id == "odom" and odoms[-1].child_frame_id == "base_link"
    probe.spin_until(lambda: infos, what="camera_info")

    # one MoveAhead: new frame, odometry 0.25 m along the heading, then step_done
    n_frames = len(colors)
    pub = probe.node.create_publisher(DiscreteAction, "dgn/action", reliable())
    probe.wait_subscribed(pub)
    pub.publish(DiscreteAction(action="MoveAhead", sequence=7))
    probe.spin_until(lambda: dones, what="sim/step_done")
    assert dones[-1].data == 7
    probe.spin_until(lambda: len(colors) > n_frames, what="the frame after the action")
    dt = stamp_to_ns(colors[-1].header.stamp) - stamp_to_ns(first.header.stamp)
    assert dt == 500_000_000  # step_period_s of simulated time
    assert stamp_to_ns(clocks[-1].clock) == stamp_to_ns(colors[-1].header.stamp)
    o1 = odoms[-1].pose.pose
    yaw = ep.start[2]
    assert math.isclose(o1.position.x - o0.position.x, 0.25 * math.cos(yaw), abs_tol=1e-5)
    assert math.isclose(o1.position.y - o0.position.y, 0.25 * math.sin(yaw), abs_tol=1e-5)
    assert not np.array_equal(image_array(colors[-1]), image_array(first))

    # TF: the latched static tree (map → odom → base_link → camera_link → optical) and
    # odom → base_link with every frame's stamp; the camera pose equals the simulator's
    probe.spin_until(lambda: tf_static and tf_dynamic, what="/tf and /tf_static")
    assert {t.child_frame_id for t in tf_static[-1].transforms} == {
        "odom", "camera_link", "camera_color_optical_frame"}
    assert all(t.header.frame_id == "odom" and t.child_frame_id == "base_link"
               for m in tf_dynamic for t in m.transforms)
    stamp = stamp_to_ns(colors[-1].header.stamp)
    probe.spin_until(lambda: stamp in {stamp_to_ns(t.header.stamp) for m in tf_dynamic
                                       for t in m.transforms}, what="/tf at the frame stamp")
    T = tree.lookup("map", "camera_color_optical_frame", stamp)
    assert T[:3, 3] == pytest.approx([o1.position.x, o1.position.y, 0.9], abs=1e-6)
    assert T[:3, 2] == pytest.approx([math.cos(yaw), math.sin(yaw), 0.0], abs=1e-6)  # optical z
    assert T[:3, 1] == pytest.approx([0.0, 0.0, -1.0], abs=1e-6)  # optical y: down

    # Done: no motion, still a frame and step_done; an unknown action is reported
    pub.publish(DiscreteAction(action="Done", sequence=8))
    probe.spin_until(lambda: dones[-1].data == 8, what="step_done 8")
    assert odoms[-1].pose.pose.position.x == o1.position.x
    pub.publish(DiscreteAction(action="Fly", sequence=9))
    probe.spin_until(lambda: dones[-1].data == 9, what="step_done 9")
    sim.wait_for("unknown action 'Fly'")
    probe.spin_until(lambda: probe.diagnostics_warn("sim_node", "unknown action 'Fly'"),
                     what="WARN on /diagnostics")

    # cmd_vel: forward Twists move the base along its heading
    twist = probe.node.create_publisher(Twist, "cmd_vel", 10)
    probe.wait_subscribed(twist)
    t = Twist()
    t.linear.x = 0.2

    def moved():
        p = odoms[-1].pose.pose.position
        return math.hypot(p.x - o1.position.x, p.y - o1.position.y) > 0.01

    try:
        probe.spin_until(moved, timeout=15, what="motion under cmd_vel",
                         every=lambda: twist.publish(t), period=0.1)
    except AssertionError:
        # facing a wall: turning in place must work anyway
        t.linear.x, t.angular.z = 0.0, 0.5
        probe.spin_until(lambda: abs(yaw_from_quaternion(odoms[-1].pose.pose.orientation)
                                     - yaw) > 0.05, timeout=15, what="turn under cmd_vel",
                         every=lambda: twist.publish(t), period=0.1)
    else:
        p = odoms[-1].pose.pose.position
        heading = math.atan2(p.y - o1.position.y, p.x - o1.position.x)
        assert abs(math.remainder(heading - yaw, 2 * math.pi)) < 0.05
    assert sim.popen.poll() is None


def test_bad_start_up_episode_is_one_error_line(ros_env, procs, tmp_path):
    bad = tmp_path / "episodes.json"
    bad.write_text('{"format": "something else"}')
    sim = procs(sim_args(["-p", f"episodes_file:={bad}"]), ros_env)
    assert sim.wait(60) == 2
    assert "sim_node: error:" in sim.output and "field 'format'" in sim.output


def test_a_subscriber_that_never_matches_is_named_after_match_wait_s(ros_env, procs, probe,
                                                                       episodes_file):
    """A reliable reader of a best-effort camera (an incompatible QoS) is known to discovery
    but never matched: the first frame goes out after match_wait_s, with a WARN naming it."""
    import time

    from dgn_interfaces.srv import LoadEpisode
    from sensor_msgs.msg import Image

    sim = procs(sim_args(["-p", "reliability:=best_effort", "-p", "match_wait_s:=1.0"]),
                ros_env)
    sim.wait_for("sim_node ready", timeout=60)
    probe.listen(Image, "camera/camera/color/image_raw", reliable())
    probe.spin_until(lambda: probe.node.count_subscribers(
        "camera/camera/color/image_raw") >= 1, 20, "the reader discovered")
    t0 = time.monotonic()
    res = probe.call(LoadEpisode, "sim/load_episode",
                     LoadEpisode.Request(episodes_file=str(episodes_file), episode_index=0))
    assert res.success, res.message
    assert time.monotonic() - t0 >= 1.0
    sim.wait_for(r"discovery unfinished: /camera/camera/color/image_raw \(0 of 1 subscribers "
                 r"matched\)", timeout=20)
    probe.spin_until(lambda: probe.diagnostics_warn("sim_node", "discovery unfinished"), 20,
                     "the WARN on /diagnostics")
