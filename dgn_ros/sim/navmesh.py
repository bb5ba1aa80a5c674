"""The reachable grid: where the robot can stand, 0.25 m apart, and how far apart places are.

Nodes are grid points ``(i·g, j·g)`` of the map frame (AI2-THOR's own 0.25 m lattice) where the
robot cylinder is on the floor and free (the simulator's own collision check, so the grid and
``step`` never disagree). Edges join 4-neighbours whose straight move is free. Geodesic
distances and shortest paths come from networkx (Dijkstra on uniform weights).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import networkx as nx
import numpy as np

from dgn_ros.sim.simulator import HouseSimulator

Node = tuple[int, int]


class ReachableGrid:
    def __init__(self, sim: HouseSimulator, spacing: float = 0.25):
        self.spacing = float(spacing)
        self.sim = sim
        lo, hi = sim.house.bounds()
        g = self.spacing
        i_range = range(int(math.floor(lo[0] / g)), int(math.ceil(hi[0] / g)) + 1)
        j_range = range(int(math.floor(lo[1] / g)), int(math.ceil(hi[1] / g)) + 1)
        graph = nx.Graph()
        free = {(i, j) for i in i_range for j in j_range if sim.is_free(i * g, j * g)}
        graph.add_nodes_from(free)
        for i, j in free:
            for di, dj in ((1, 0), (0, 1)):
                other = (i + di, j + dj)
                if other in free and sim.segment_free((i * g, j * g), (other[0] * g, other[1] * g)):
                    graph.add_edge((i, j), other, weight=g)
        self.graph = graph

    # -- conversions ------------------------------------------------------------------------
    def position(self, node: Node) -> tuple[float, float]:
        return node[0] * self.spacing, node[1] * self.spacing

    def node_at(self, x: float, y: float, tolerance: float = 1e-3) -> Node | None:
        """The grid node exactly at (x, y) (within ``tolerance``), if it is reachable."""
        i, j = round(x / self.spacing), round(y / self.spacing)
        if abs(i * self.spacing - x) > tolerance or abs(j * self.spacing - y) > tolerance:
            return None
        return (i, j) if (i, j) in self.graph else None

    def nearest_node(self, x: float, y: float) -> Node | None:
        if not self.graph:
            return None
        nodes = np.array(list(self.graph.nodes), float)
        d = np.hypot(nodes[:, 0] * self.spacing - x, nodes[:, 1] * self.spacing - y)
        k = int(np.argmin(d))
        return int(nodes[k, 0]), int(nodes[k, 1])

    def nodes(self) -> list[Node]:
        return list(self.graph.nodes)

    def components(self) -> list[set[Node]]:
        return sorted(nx.connected_components(self.graph), key=len, reverse=True)

    def component_of(self, node: Node) -> set[Node]:
        """The nodes ``node`` can reach (itself included); empty for a node not on the grid."""
        if node not in self.graph:
            return set()
        return set(nx.node_connected_component(self.graph, node))

    # -- distances ------------------------------------------------------------------------
    def distances_to(self, goals: Iterable[Node]) -> dict[Node, float]:
        """Geodesic distance (metres) from every node that can reach any of ``goals``."""
        goals = [g for g in goals if g in self.graph]
        if not goals:
            return {}
        return nx.multi_source_dijkstra_path_length(self.graph, goals, weight="weight")

    def geodesic_distance(self, a: Node, b: Node) -> float:
        """Shortest-path length a→b in metres; ``inf`` when b cannot be reached."""
        try:
            return float(nx.dijkstra_path_length(self.graph, a, b, weight="weight"))
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            return math.inf

    def shortest_path(self, start: Node, goals: Iterable[Node]) -> list[Node]:
        """Nodes from ``start`` to the nearest of ``goals`` (empty if none is reachable)."""
        goals = set(g for g in goals if g in self.graph)
        if start not in self.graph or not goals:
            return []
        if start in goals:
            return [start]
        try:
            _, path = nx.multi_source_dijkstra(self.graph, goals, target=start, weight="weight")
        except nx.NetworkXNoPath:
            return []
        return list(reversed(path))

    def path_length(self, path: list[Node]) -> float:
        return self.spacing * max(0, len(path) - 1)
