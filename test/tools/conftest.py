"""Fixtures of the cross-process tests: an isolated ROS 2 environment per test graph
(its own ROS_DOMAIN_ID, discovery on loopback only) and child processes that are always
stopped. Test modules import helpers from ros_procs, never from conftest."""

from ros_procs import procs, ros_env  # noqa: F401  (pytest fixtures)
