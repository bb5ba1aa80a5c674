"""Every dgn_interfaces service and the action, across two processes on loopback DDS.

(The messages that travel on topics are exercised across processes by the bag round trip.)
The EKG service is answered by the real ekg_node; the others by a test peer process.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from ros_procs import init_test_context, record_action_feedback, tool

HERE = Path(__file__).parent


@pytest.fixture
def client_node(ros_env, monkeypatch):
    import rclpy

    ctx = init_test_context(ros_env, monkeypatch)
    node = rclpy.create_node("interface_client", context=ctx)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _call(node, client, request, timeout=20.0):
    import rclpy
    from dgn_ros.nodes.service_call import call_with_resend

    assert client.wait_for_service(timeout_sec=timeout), f"{client.srv_name} not available"
    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)

    def spin(future, seconds):
        executor.spin_until_future_complete(future, timeout_sec=seconds)
        return future.done()

    try:
        response = call_with_resend(client, request, timeout, spin)
    finally:
        executor.remove_node(node)
    assert response is not None, f"{client.srv_name}: no response"
    return response


def test_query_priors_from_ekg_node(ros_env, procs, client_node):
    from dgn_interfaces.srv import QueryPriors

    server = procs([tool("ekg_node")], ros_env)
    server.wait_for("ready")
    client = client_node.create_client(QueryPriors, "query_priors")
    res = _call(client_node, client, QueryPriors.Request(target_category="Bed",
                                                         min_probability=0.02))
    assert res.success, res.message
    assert res.priors.target_category == "Bed"
    probs = [p.probability for p in res.priors.priors]
    assert probs == sorted(probs, reverse=True) and probs[0] <= 1.0
    assert all(p >= 0.02 for p in probs) and len(probs) >= 3
    bad = _call(client_node, client, QueryPriors.Request(target_category="Spaceship"))
    assert not bad.success and "unknown category 'Spaceship'" in bad.message


def test_services_and_action(ros_env, procs, client_node):
    import rclpy
    from rclpy.action import ActionClient
    from dgn_interfaces.action import NavigateToImage
    from dgn_interfaces.srv import DescribeGoalImage, LoadEpisode, PlanPath

    server = procs([sys.executable, HERE / "interface_server.py"], ros_env)
    server.wait_for("interface server ready")
    node = client_node

    req = PlanPath.Request(goal_tolerance=0.5)
    req.start.header.frame_id, req.goal.header.frame_id = "odom", "map"
    req.start.pose.position.x, req.goal.pose.position.x = 1.0, 3.0
    res = _call(node, node.create_client(PlanPath, "plan_path"), req)
    assert res.success and res.message == "odom->map" and res.length == pytest.approx(1.5)
    assert [p.pose.position.x for p in res.path.poses] == [1.0, 2.0, 3.0]
    assert list(res.actions) == ["RotateLeft", "MoveAhead", "Done"]

    req = DescribeGoalImage.Request()
    req.image.encoding, req.image.width, req.image.height = "rgb8", 4, 2
    req.image.step, req.image.data = 12, bytes(range(24))
    req.depth.encoding, req.depth.data = "16UC1", bytes(range(10, 26))
    req.camera_info.distortion_model = "plumb_bob"
    req.camera_info.k = [525.0, 0, 2, 0, 525.0, 1, 0, 0, 1]
    res = _call(node, node.create_client(DescribeGoalImage, "describe_goal_image"), req)
    assert res.message == "rgb8:4x2:24" and res.category == "plumb_bob" and res.score == 525.0
    assert list(res.bbox) == [0.0, 1.0, 4.0, 2.0]
    assert list(res.keypoints) == [0.0, 1.0, 2.0, 3.0]
    assert list(res.descriptors) == [5.0, 5.5, 6.0, 6.5, 7.0, 7.5] and res.descriptor_size == 3
    assert list(res.appearance) == [2.0, 0.5] and list(res.surround) == [4.0]

    client = node.create_client(LoadEpisode, "load_episode")
    res = _call(node, client, LoadEpisode.Request(episodes_file="e.json", episode_index=7))
    assert res.success and bytes(res.goal_image.data) == bytes(range(6))
    assert res.start_pose.pose.position.x == 7.0 and res.shortest_path_length == 4.25
    res = _call(node, client, LoadEpisode.Request(episodes_file="e.json", episode_index=99))
    assert not res.success and "e.json" in res.message

    feedback = record_action_feedback(node, NavigateToImage, "navigate_to_image")
    action = ActionClient(node, NavigateToImage, "navigate_to_image")
    assert action.wait_for_server(timeout_sec=20)
    goal = NavigateToImage.Goal(max_steps=500, has_camera_info=True)
    goal.goal_image.encoding, goal.goal_image.width = "bgr8", 33
    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    send = action.send_goal_async(goal)
    executor.spin_until_future_complete(send, timeout_sec=20)
    handle = send.result()
    assert handle.accepted
    result_future = handle.get_result_async()
    executor.spin_until_future_complete(result_future, timeout_sec=20)
    deadline = time.monotonic() + 5
    while len(feedback) < 3 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    result = result_future.result().result
    assert result.success and result.steps == 503 and result.path_length == 33.0
    assert result.message == "bgr8"
    assert [f.step for f in feedback] == [1, 2, 3]
    assert feedback[-1].current_subtarget_id == 13
    assert feedback[-1].current_subtarget_category == "Bed"
    assert feedback[-1].current_subtarget_position.x == 3.0
