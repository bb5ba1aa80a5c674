"""Fixtures of the decision/planner tests: the isolated ROS 2 environment (``ros_env``) and
child processes (``procs``) of test/tools/ros_procs.py. Test modules import helpers from
ros_procs, never from conftest."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

from ros_procs import procs, ros_env  # noqa: E402,F401  (pytest fixtures)

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pytest  # noqa: E402


@pytest.fixture
def client_node(ros_env, monkeypatch):
    """An rclpy node in this process on the test graph's domain, spun in a background thread."""
    import threading

    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    from ros_procs import init_test_context

    ctx = init_test_context(ros_env, monkeypatch)
    node = rclpy.create_node("decision_test_client", context=ctx)
    executor = MultiThreadedExecutor(num_threads=3, context=ctx)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown(timeout_sec=2.0)
    thread.join(5.0)  # never destroy the node under a spin that is still running
    node.destroy_node()
    rclpy.shutdown(context=ctx)
