"""Fixtures of the sensing-node tests (sim_node, perception_node): isolated ROS environment,
child processes, a small episodes file and an in-test rclpy probe node.
Test modules import helpers from sensing_probe / ros_procs, never from conftest.

``ros_env`` is overridden here: test/tools' ids 1..100 (pid-derived) can coincide between two
pytest sessions running at once, and a second session's sim_node then feeds this one. These
tests take a domain in 215..232 (Fast DDS ports above the Linux ephemeral range, unused by the
other test folders), held with an exclusive lock file for the test's duration.
"""

import fcntl
import os
import random
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "tools"))
sys.path.insert(0, str(Path(__file__).parent))

from ros_procs import procs  # noqa: E402,F401  (pytest fixture)
from sensing_probe import episodes_file, probe  # noqa: E402,F401  (pytest fixtures)

from dgn_ros.tools.ros_env import ros_environment  # noqa: E402

DOMAINS = range(215, 233)


@pytest.fixture
def ros_env():
    """Environment for child processes: a locked private domain, loopback discovery."""
    candidates = list(DOMAINS)
    random.shuffle(candidates)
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
    pytest.fail(f"every ROS domain in {DOMAINS.start}..{DOMAINS.stop - 1} is locked by "
                "other test sessions")
