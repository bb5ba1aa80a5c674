"""ekg_node: the External Knowledge Graph as a ROS service.

Loads the EKG file (config/ekg.json by default, built by dgn-build-ekg) and answers
``query_priors`` (dgn_interfaces/srv/QueryPriors) with P(c | target) (paper Eq. 4).

    ros2 run dgn_ros ekg_node --ros-args -p ekg_file:=/path/ekg.json
"""

from __future__ import annotations

from rclpy.node import Node

from dgn_ros.core.ekg import ExternalKnowledgeGraph
from dgn_ros.nodes.parameters import ParameterSpec, declare_parameters
from dgn_ros.nodes.runner import run_node

PARAMETERS = [
    ParameterSpec("ekg_file", "", "EKG JSON file to load; empty uses the shipped config/ekg.json"),
    ParameterSpec("default_min_probability", 0.0,
                  "entries below this are left out when a request asks for 0",
                  minimum=0.0, maximum=1.0),
]


class EkgNode(Node):
    def __init__(self):
        super().__init__("ekg_node")
        from dgn_interfaces.srv import QueryPriors

        self.params = declare_parameters(self, PARAMETERS)
        self.ekg = ExternalKnowledgeGraph.load(self.params["ekg_file"] or None)
        self.revision = int(self.ekg.updates.get("count", 0))
        self.service = self.create_service(QueryPriors, "query_priors", self.on_query)
        self.get_logger().info(f"EKG with {len(self.ekg)} categories ready on "
                               f"{self.resolve_service_name('query_priors')}")

    def on_query(self, request, response):
        from dgn_interfaces.msg import CategoryPrior

        target = request.target_category
        response.priors.target_category = target
        response.priors.ekg_revision = self.revision
        if target not in self.ekg:
            response.success = False
            response.message = f"unknown category '{target}' (the EKG has {len(self.ekg)})"
            return response
        floor = request.min_probability or self.params["default_min_probability"]
        response.priors.priors = [CategoryPrior(category=c, probability=float(p))
                                  for c, p in self.ekg.top(target, len(self.ekg)) if p >= floor]
        response.success = True
        return response


def main(argv: list[str] | None = None) -> int:
    return run_node(EkgNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
