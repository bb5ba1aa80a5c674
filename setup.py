"""ament_python package dgn_ros.

Dependencies are declared in package.xml (rosdep keys) and pinned in requirements.txt, which
`make setup` installs; console scripts go to lib/dgn_ros (setup.cfg) so that
`ros2 run dgn_ros <exe>` finds them on a robot with a full ROS install.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dgn_ros"

# Executables: ROS nodes (ros2 run dgn_ros <name>) and the tools that replace the ros2 CLI here.
CONSOLE_SCRIPTS = [
    "dgn-launch = dgn_ros.tools.launcher:main",
    "dgn-bag-record = dgn_ros.tools.bag_record:main",
    "dgn-bag-play = dgn_ros.tools.bag_play:main",
    "dgn-bag-info = dgn_ros.tools.bag_info:main",
    "dgn-build-ekg = dgn_ros.core.ekg_builder:main",
    "dgn-fetch-models = dgn_ros.perception.models.fetch:main",
    "dgn-frames-to-bag = dgn_ros.tools.frames_to_bag:main",
    "dgn-eval = dgn_ros.sim.eval_cli:main",
    "dgn-eval-compare = dgn_ros.sim.compare:main",
    "dgn-navigate = dgn_ros.tools.navigate:main",
    "dgn-demo = dgn_ros.tools.demo:main",
    "dgn-replay-eval = dgn_ros.tools.replay_eval:main",
    "ekg_node = dgn_ros.nodes.ekg_node:main",
    "ikg_node = dgn_ros.nodes.ikg_node:main",
    "perception_node = dgn_ros.nodes.perception_node:main",
    "decision_node = dgn_ros.nodes.decision_node:main",
    "planner_node = dgn_ros.nodes.planner_node:main",
    "sim_node = dgn_ros.nodes.sim_node:main",
]


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml") + glob("config/*.xml")
                                           + glob("config/*.json"))),
        (f"share/{PACKAGE}/launch_scripts", sorted(glob("launch_scripts/*"))),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="dgn_ros maintainers",
    maintainer_email="dgn@example.com",
    description="Dual Graph Navigation for ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
