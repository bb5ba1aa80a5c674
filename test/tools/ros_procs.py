"""Process helpers and fixtures for the cross-process ROS tests (imported by conftest.py).

Every test graph gets its own ROS_DOMAIN_ID and discovery on loopback only, so that DDS traffic
never leaves this machine and concurrent graphs never see each other.
"""

from __future__ import annotations

import fcntl
import os
import random
import queue
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from dgn_ros.tools.ros_env import ros_environment

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.prefix) / "lib" / "dgn_ros"
DOMAINS = range(1, 102)  # ROS_DOMAIN_IDs safe on every platform


@pytest.fixture
def ros_env():
    """Environment for child processes: a private domain, loopback discovery, shipped profile.

    The domain is held with an exclusive lock file for the test's duration, so that concurrent
    pytest sessions on one machine (or concurrent graphs in one) never share a domain.
    """
    candidates = list(DOMAINS)
    random.Random(os.getpid()).shuffle(candidates)
    for domain in candidates:
        path = Path(tempfile.gettempdir()) / f"dgn_ros_domain_{domain}.lock"
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        try:
            yield ros_environment(domain_id=domain, localhost_only=True)
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        return
    pytest.fail(f"every ROS domain in {DOMAINS.start}..{DOMAINS.stop - 1} is held by another "
                "test graph")


#: what a test process adopts from ``ros_env`` to join the test graph
TEST_PROCESS_KEYS = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY",
                     "RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE",
                     "FASTDDS_DEFAULT_PROFILES_FILE")


def init_test_context(ros_env: dict, monkeypatch):
    """A fresh rclpy context of this test process in the test graph's ROS environment (its
    private domain, loopback discovery, DDS profile; set with ``monkeypatch`` for the test's
    duration). The caller shuts it down with ``rclpy.shutdown(context=ctx)``."""
    import rclpy
    from rclpy.context import Context

    for key in TEST_PROCESS_KEYS:
        if key in ros_env:
            monkeypatch.setenv(key, ros_env[key])
    ctx = Context()
    rclpy.init(context=ctx)
    return ctx


class Proc:
    """A child process whose combined output is collected line by line in a thread."""

    def __init__(self, args, env, cwd=REPO):
        self.args = [str(a) for a in args]
        self.popen = subprocess.Popen(
            self.args, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1, start_new_session=True)
        self.lines: list[str] = []
        self._queue: queue.Queue[str] = queue.Queue()
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def _pump(self):
        for line in self.popen.stdout:
            self.lines.append(line.rstrip("\n"))
            self._queue.put(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout: float = 20.0, count: int = 1) -> re.Match:
        """Block until ``count`` lines match ``pattern`` (returns the last match)."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            matches = [m for m in map(rx.search, list(self.lines)) if m]
            if len(matches) >= count:
                return matches[count - 1]
            if time.monotonic() >= deadline:
                break
            if self.popen.poll() is not None and self._queue.empty():
                self._thread.join(1)
                if len([m for m in map(rx.search, list(self.lines)) if m]) >= count:
                    continue
                break
            try:
                self._queue.get(timeout=0.1)
            except queue.Empty:
                pass
        raise AssertionError(f"{pattern!r} (x{count}) not seen from {self.args[0]} within "
                             f"{timeout} s; output:\n" + "\n".join(self.lines[-60:]))

    def wait(self, timeout: float = 30.0) -> int:
        code = self.popen.wait(timeout)
        self._thread.join(2)
        return code

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def stop(self, sig=2, timeout: float = 15.0) -> int | None:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                return self.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                return self.wait(5)
        return self.popen.returncode


@pytest.fixture
def procs():
    """Start child processes with ``procs(args, env)``; all are stopped after the test."""
    started: list[Proc] = []

    def start(args, env, **kw):
        p = Proc(args, env, **kw)
        started.append(p)
        return p

    yield start
    for p in started:
        if p.popen.poll() is None:
            try:
                os.killpg(p.popen.pid, 2)
                p.popen.wait(10)
            except Exception:  # noqa: BLE001
                os.killpg(p.popen.pid, 9)


def tool(name: str) -> str:
    """Path of an installed console script of this package."""
    path = BIN / name
    assert path.exists(), f"{path} missing: run make setup"
    return str(path)


def record_action_feedback(node, action_type, action_name: str, timeout: float = 20.0) -> list:
    """Subscribe to an action's feedback topic directly, wait until the running action
    server's feedback publisher is matched, and return the list the subscription fills.

    rclpy's ActionClient forgets a goal's feedback callback once the result response has
    arrived, and the result (a service) and the feedback (a topic) travel separately, so the
    last feedback messages can reach the client after the result and be dropped. A test that
    checks every feedback message subscribes to the topic itself, with the action's QoS.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    received: list = []
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    sub = node.create_subscription(action_type.Impl.FeedbackMessage,
                                   f"{action_name}/_action/feedback",
                                   lambda msg: received.append(msg.feedback), qos)
    deadline = time.monotonic() + timeout
    while sub.get_publisher_count() == 0:
        assert time.monotonic() < deadline, f"no {action_name} feedback publisher within {timeout} s"
        time.sleep(0.02)
    return received
