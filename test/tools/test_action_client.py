"""LockedActionClient: the goal response that arrives before send_goal_async has recorded its
sequence number is not lost (ros2/rclpy#1123). The race is made certain by delaying the
client's bookkeeping right after the request went out."""

from __future__ import annotations

import threading
import time

import pytest


class _SlowAfterSend:
    """Delegates to the client's rcl handle; sleeps after each request is sent, so the
    response is taken and executed before send_goal_async records the sequence number."""

    def __init__(self, handle, delay_s: float):
        self._handle, self._delay = handle, delay_s

    def send_goal_request(self, request):
        seq = self._handle.send_goal_request(request)
        time.sleep(self._delay)
        return seq

    def __getattr__(self, name):
        return getattr(self._handle, name)


@pytest.fixture
def graph(ros_env, monkeypatch):
    import rclpy
    from rclpy.action import ActionServer
    from rclpy.executors import MultiThreadedExecutor

    from dgn_interfaces.action import NavigateToImage
    from ros_procs import init_test_context

    ctx = init_test_context(ros_env, monkeypatch)
    server_node = rclpy.create_node("race_server", context=ctx)
    client_node = rclpy.create_node("race_client", context=ctx)

    def execute(handle):
        handle.succeed()
        return NavigateToImage.Result(success=True, steps=7)

    ActionServer(server_node, NavigateToImage, "navigate_to_image", execute)
    executor = MultiThreadedExecutor(num_threads=4, context=ctx)
    executor.add_node(server_node)
    executor.add_node(client_node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    yield client_node
    executor.shutdown()
    server_node.destroy_node()
    client_node.destroy_node()
    rclpy.shutdown(context=ctx)


def _goal_answered(client, timeout_s: float) -> bool:
    from dgn_interfaces.action import NavigateToImage

    assert client.wait_for_server(timeout_sec=20)
    client._client_handle = _SlowAfterSend(client._client_handle, 0.5)  # noqa: SLF001
    done = threading.Event()
    client.send_goal_async(NavigateToImage.Goal(max_steps=3)).add_done_callback(
        lambda _f: done.set())
    return done.wait(timeout_s)


def test_plain_client_loses_the_early_goal_response(graph):
    from rclpy.action import ActionClient

    from dgn_interfaces.action import NavigateToImage

    # the bug this module works around, so that the test below is known to exercise it
    assert not _goal_answered(ActionClient(graph, NavigateToImage, "navigate_to_image"), 3.0)


def test_locked_client_gets_the_goal_and_the_result(graph):
    from dgn_interfaces.action import NavigateToImage

    from dgn_ros.tools.action_client import LockedActionClient

    client = LockedActionClient(graph, NavigateToImage, "navigate_to_image")
    assert _goal_answered(client, 10.0)
    client._client_handle = client._client_handle._handle  # noqa: SLF001 - undo the delay
    done = threading.Event()
    holder = {}

    def on_goal(future):
        holder["result"] = future.result().get_result_async()
        holder["result"].add_done_callback(lambda _f: done.set())

    client.send_goal_async(NavigateToImage.Goal(max_steps=3)).add_done_callback(on_goal)
    assert done.wait(10.0) and holder["result"].result().result.steps == 7
