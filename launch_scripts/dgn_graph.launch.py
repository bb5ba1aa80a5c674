"""launch_ros entry for robots with a full ROS 2 install: runs a dgn_ros graph file.

    ros2 launch dgn_ros dgn_graph.launch.py graph:=replay.yaml bag:=/data/run1

The graph YAML (launch_scripts/*.yaml) is the one source of truth: this file only turns each
node of it into a launch_ros Node action, exactly as dgn-launch starts it here.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from dgn_ros.tools.graph import find_package_share, load_graph


def _nodes(context, *args, **kwargs):
    graph_arg = LaunchConfiguration("graph").perform(context)
    path = graph_arg if os.path.isabs(graph_arg) else os.path.join(
        str(find_package_share("dgn_ros")), "launch_scripts", graph_arg)
    overrides = {k: v for k, v in context.launch_configurations.items() if k != "graph"}
    graph = load_graph(path, overrides={k: v for k, v in overrides.items()
                                        if k in _declared(path)})
    return [Node(**spec.launch_ros_kwargs()) for spec in graph.nodes]


def _declared(path):
    import yaml

    with open(path) as f:
        return set((yaml.safe_load(f) or {}).get("arguments") or {})


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("graph", default_value="replay.yaml",
                              description="graph file in launch_scripts/ or an absolute path"),
        OpaqueFunction(function=_nodes),
    ])
