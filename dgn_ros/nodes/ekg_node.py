"""ekg_node: the External Knowledge Graph as a ROS service, updated online from the IKG.

Loads the EKG file (config/ekg.json by default, built by dgn-build-ekg) and answers
``query_priors`` (dgn_interfaces/srv/QueryPriors) with P(c | target) (paper Eq. 4).

Online update (Sec. III-A.4): with ``online_update`` the node keeps the latest ``dgn/ikg``
snapshot (IkgSnapshot, latched) and, on ``ekg/update_from_ikg`` (std_srvs/Trigger, called
e.g. by the decision node at the end of an episode), blends it into the prior with
:meth:`ExternalKnowledgeGraph.update_from_ikg` at ``update_rate``, bumps the revision reported
in every query answer and saves the updated EKG atomically to ``save_file``. On start the node
loads ``save_file`` instead of ``ekg_file`` when it exists, so the learned prior survives a
restart. ``ekg/save`` saves now.

    ros2 run dgn_ros ekg_node --ros-args -p ekg_file:=/path/ekg.json
"""

from __future__ import annotations

import os
from pathlib import Path

from rclpy.node import Node

from dgn_ros.core.ekg import ExternalKnowledgeGraph
from dgn_ros.core.ikg import InternalKnowledgeGraph
from dgn_ros.nodes.parameters import ParameterSpec, declare_parameters
from dgn_ros.nodes.runner import run_node

PARAMETERS = [
    ParameterSpec("ekg_file", "", "EKG JSON file to load; empty uses the shipped config/ekg.json"),
    ParameterSpec("default_min_probability", 0.0,
                  "entries below this are left out when a request asks for 0",
                  minimum=0.0, maximum=1.0),
    ParameterSpec("online_update", True, "accept ekg/update_from_ikg (blend the latest "
                  "dgn/ikg snapshot into the prior)"),
    ParameterSpec("update_rate", 0.3, "P <- rate * P_ikg + (1 - rate) * P_old (config "
                  "ekg.update_rate)", minimum=0.0, maximum=1.0),
    ParameterSpec("neighbour_radius_m", 1.5, "IKG edges longer than this do not count as a "
                  "co-occurrence (config ekg.neighbour_radius_m)", minimum=0.01, maximum=20.0),
    ParameterSpec("smoothing", 0.01, "additive smoothing of the observed matrix (config "
                  "ekg.smoothing)", minimum=1e-9, maximum=100.0),
    ParameterSpec("save_file", "", "where the updated EKG is saved (atomically) and loaded "
                  "from at start when it exists; empty: updates are kept in memory only"),
]


def ikg_from_snapshot(msg) -> InternalKnowledgeGraph:
    """A minimal IKG from an IkgSnapshot: what update_from_ikg reads (node categories and
    edges with ``distance`` = path_length and ``obstacle_fraction`` = obstacle_ratio), filled
    into ``InternalKnowledgeGraph.graph``. F_int is not in the snapshot and not needed here."""
    import numpy as np

    ikg = InternalKnowledgeGraph(list(msg.f_ext_categories))
    for n in msg.nodes:
        ikg.graph.add_node(int(n.id), category=n.category,
                           position=np.array([n.position.x, n.position.y, n.position.z]),
                           sigma=int(n.sigma), visited=bool(n.visited))
    for e in msg.edges:
        if int(e.source) in ikg.graph and int(e.target) in ikg.graph:
            ikg.graph.add_edge(int(e.source), int(e.target), weight=float(e.weight),
                               distance=float(e.path_length),
                               obstacle_fraction=float(e.obstacle_ratio))
    return ikg


class EkgNode(Node):
    def __init__(self):
        super().__init__("ekg_node")
        from dgn_interfaces.srv import QueryPriors

        self.params = p = declare_parameters(self, PARAMETERS)
        self.save_file = Path(os.path.expanduser(p["save_file"])) if p["save_file"] else None
        if self.save_file is not None and self.save_file.exists():
            self.ekg = ExternalKnowledgeGraph.load(self.save_file)
            origin = f"saved {self.save_file}"
        else:
            self.ekg = ExternalKnowledgeGraph.load(p["ekg_file"] or None)
            origin = p["ekg_file"] or "the shipped config/ekg.json"
        self.revision = int(self.ekg.updates.get("count", 0))
        self.latest_ikg = None
        self.service = self.create_service(QueryPriors, "query_priors", self.on_query)
        self._init_online()
        self.get_logger().info(f"EKG with {len(self.ekg)} categories ready on "
                               f"{self.resolve_service_name('query_priors')} "
                               f"(from {origin}, revision {self.revision})")

    def _init_online(self) -> None:
        from dgn_interfaces.msg import IkgSnapshot
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_srvs.srv import Trigger

        if self.params["online_update"]:
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(IkgSnapshot, "dgn/ikg", self.on_ikg, latched)
        self.create_service(Trigger, "ekg/update_from_ikg", self.on_update)
        self.create_service(Trigger, "ekg/save", self.on_save)

    def on_ikg(self, msg) -> None:
        self.latest_ikg = msg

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

    def on_update(self, request, response):
        if not self.params["online_update"]:
            response.success, response.message = False, "online_update is false"
            return response
        if self.latest_ikg is None:
            response.success, response.message = False, "no dgn/ikg snapshot received yet"
            return response
        ikg = ikg_from_snapshot(self.latest_ikg)
        try:
            rows = self.ekg.update_from_ikg(ikg, self.params["update_rate"],
                                            self.params["neighbour_radius_m"],
                                            self.params["smoothing"])
        except ValueError as exc:
            response.success, response.message = False, f"update failed: {exc}"
            return response
        if rows:
            self.revision += 1
        saved = ""
        if rows and self.save_file is not None:
            try:
                self.ekg.save(self.save_file)
                saved = f"; saved to {self.save_file}"
            except OSError as exc:
                response.success, response.message = False, f"updated but not saved: {exc}"
                return response
        response.success = True
        response.message = (f"updated {len(rows)} rows from an IKG of {len(ikg)} nodes and "
                            f"{ikg.graph.number_of_edges()} edges (revision {self.revision})"
                            f"{saved}: {', '.join(rows[:20])}")
        self.get_logger().info(response.message)
        return response

    def on_save(self, request, response):
        if self.save_file is None:
            response.success, response.message = False, "save_file is empty: saving disabled"
            return response
        try:
            self.ekg.save(self.save_file)
        except OSError as exc:
            response.success, response.message = False, f"cannot save: {exc}"
            return response
        response.success, response.message = True, f"saved to {self.save_file}"
        return response


def main(argv: list[str] | None = None) -> int:
    return run_node(EkgNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
