"""Helpers of the sensing-node tests: a generated episodes file and a probe node that
collects messages and publishes test input, in the test's own rclpy context."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from dgn_ros.nodes.service_call import call_with_resend
from dgn_ros.paths import data_dir

WIDTH, HEIGHT = 160, 120
HOUSES = data_dir() / "houses" / "single-room.jsonl.gz"
HOUSE_INDEX = 0


@pytest.fixture(scope="session")
def episodes_file(tmp_path_factory) -> Path:
    """Two episodes in single-room house 0 at 160x120, each with a free MoveAhead at start."""
    from dgn_ros.sim.config import load_config, with_overrides
    from dgn_ros.sim.episodes import generate_house_episodes, save_episodes
    from dgn_ros.sim.house import load_houses
    from dgn_ros.sim.navmesh import ReachableGrid
    from dgn_ros.sim.simulator import HouseSimulator

    cfg = with_overrides(load_config(), "simulator", width=WIDTH, height=HEIGHT)
    (_, house), = list(load_houses(HOUSES, indices={HOUSE_INDEX}))
    with HouseSimulator(house, cfg.simulator) as sim:
        grid = ReachableGrid(sim, cfg.episodes.grid_m)
        episodes = []
        for ep in generate_house_episodes(sim, grid, cfg.episodes, str(HOUSES), 8):
            sim.reset(tuple(ep.start))
            if sim.step("MoveAhead"):
                episodes.append(ep)
    assert len(episodes) >= 2, "house gave too few episodes with a free first MoveAhead"
    path = tmp_path_factory.mktemp("episodes") / "episodes.json"
    save_episodes(path, episodes[:2], {"houses": HOUSES.name})
    return path


class Probe:
    """An rclpy node in the test process: subscriptions that record, publishers, spinning."""

    def __init__(self, node):
        import rclpy

        self.node = node
        self.executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.received: dict[str, list] = {}

    def listen(self, msg_type, topic: str, qos=10) -> list:
        box = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, box.append, qos)
        return box

    def spin_until(self, predicate, timeout: float = 20.0, what: str = "condition",
                   every=None, period: float = 0.3):
        """Spin until ``predicate()`` is truthy (returns it); ``every()`` is called each
        ``period`` seconds meanwhile (republishing input until the node reacts)."""
        deadline = time.monotonic() + timeout
        next_call = 0.0
        while time.monotonic() < deadline:
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call = time.monotonic() + period
            self.executor.spin_once(timeout_sec=0.05)
            value = predicate()
            if value:
                return value
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def call(self, srv_type, name: str, request, timeout: float = 30.0):
        client = self.node.create_client(srv_type, name)
        self.spin_until(client.service_is_ready, timeout, f"service {name}")

        def wait(future, seconds):
            deadline = time.monotonic() + seconds
            while not future.done() and time.monotonic() < deadline:
                self.executor.spin_once(timeout_sec=0.05)
            return future.done()

        response = call_with_resend(client, request, timeout, wait)
        assert response is not None, f"no response of {name} within {timeout} s"
        return response

    def wait_subscribed(self, *publishers, timeout: float = 20.0) -> None:
        """Each publisher matched with its subscribers, and settled (see discovery.py: a
        message sent into a half-finished match is lost)."""
        from dgn_ros.nodes.discovery import ReaderMatchMonitor

        lacking = ReaderMatchMonitor(self.node, publishers, minimum=1).wait(
            timeout, settle_s=0.5, spin=lambda: self.executor.spin_once(timeout_sec=0.02))
        assert not lacking, f"timed out after {timeout} s waiting for {'; '.join(lacking)}"

    def diagnostics_warn(self, node_name: str, text: str):
        """The first /diagnostics WARN status of ``node_name`` whose message contains text."""
        for array in self.received.get("/diagnostics", []):
            for st in array.status:
                level = st.level if isinstance(st.level, int) else ord(st.level)
                if node_name in st.name and level == 1 and text in st.message:
                    return st
        return None


@pytest.fixture
def probe(ros_env, monkeypatch):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    from ros_procs import init_test_context

    ctx = init_test_context(ros_env, monkeypatch)
    node = rclpy.create_node("sensing_probe", context=ctx)
    p = Probe(node)
    p.listen(DiagnosticArray, "/diagnostics")
    yield p
    p.executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def latched():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reliable(depth: int = 10):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def episode_truth(msgs) -> dict:
    return json.loads(msgs[-1].data)


def image_array(msg) -> np.ndarray:
    from dgn_ros.nodes.ros_conversions import image_to_array

    return image_to_array(msg)
