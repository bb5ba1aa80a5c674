"""Fixtures of the sensing-node tests (sim_node, perception_node): isolated ROS environment
(``ros_env``: a locked private domain, loopback discovery), child processes, a small episodes
file and an in-test rclpy probe node.
Test modules import helpers from sensing_probe / ros_procs, never from conftest.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1] / "tools"))
sys.path.insert(0, str(Path(__file__).parent))

from ros_procs import procs, ros_env  # noqa: E402,F401  (pytest fixtures)
from sensing_probe import episodes_file, probe  # noqa: E402,F401  (pytest fixtures)
