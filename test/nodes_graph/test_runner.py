"""run_node (every node's main()): a shutdown that races the executor is a clean stop."""

import pytest


class _Node:
    def __init__(self):
        self.closed = self.destroyed = False

    def close(self):
        self.closed = True

    def destroy_node(self):
        self.destroyed = True


@pytest.fixture
def local_ros(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", "97")


def test_sigterm_racing_the_executor_stops_cleanly(local_ros, monkeypatch):
    """rclpy's signal handler shuts the context down from another thread; an executor
    between two waits then raises RCLError ("failed to initialize wait set: the given context
    is not valid") instead of ExternalShutdownException. ikg_node exited 1 that way on a
    SIGTERM in one CI run; it must exit 0 and still close (save) and destroy the node."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError

    from dgn_ros.nodes.runner import run_node

    def spin_racing_shutdown(node):
        rclpy.shutdown()
        raise RCLError("failed to initialize wait set: the given context is not valid")

    monkeypatch.setattr(rclpy, "spin", spin_racing_shutdown)
    node = _Node()
    assert run_node(lambda: node, []) == 0
    assert node.closed and node.destroyed


def test_a_runtime_error_while_the_context_is_up_is_not_swallowed(local_ros, monkeypatch):
    import rclpy

    from dgn_ros.nodes.runner import run_node

    def spin_failing(node):
        raise RuntimeError("a real fault")

    monkeypatch.setattr(rclpy, "spin", spin_failing)
    node = _Node()
    with pytest.raises(RuntimeError, match="a real fault"):
        run_node(lambda: node, [])
    assert node.closed and node.destroyed and not rclpy.ok()
