"""dgn_ros: Dual Graph Navigation (DGN) for a robot with one RGB-D camera.

Algorithms live in :mod:`dgn_ros.core` (no ROS import); :mod:`dgn_ros.nodes` holds the thin
rclpy adapters; :mod:`dgn_ros.tools` the launcher and bag tools that replace the ``ros2`` CLI.
"""

__version__ = "0.1.0"
