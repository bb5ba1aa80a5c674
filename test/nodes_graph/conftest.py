"""Fixtures of the node-graph tests: isolated ROS 2 environment per test (own ROS_DOMAIN_ID,
loopback discovery) and child processes that are always stopped. Test modules import helpers
from ros_procs (test/tools), never from conftest."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1] / "tools"))
sys.path.insert(0, str(Path(__file__).parent))

from ros_procs import procs, ros_env  # noqa: E402,F401  (pytest fixtures)
