"""Agents the harness can run, behind one protocol, and the registry that names them.

An agent sees what a robot would: the goal image at ``reset`` and one :class:`Frame` per step,
and answers an action name. Two reference agents live here: a random walk (the paper's lower
bound) and an oracle that follows the geodesic shortest path with strafing moves, so that its
path length equals ℓ and its SPL is 1 — a check of the harness, not a method. The DGN agents
(full, w/o EKG, w/o IKG) are registered by :func:`register_dgn_agents` once the core's
navigator exists.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from dgn_ros.sim.episodes import Episode, success_region
from dgn_ros.sim.navmesh import ReachableGrid
from dgn_ros.sim.simulator import ACTIONS, Frame, HouseSimulator


@runtime_checkable
class Agent(Protocol):
    """What the harness drives. ``needs_frames = False`` lets blind agents skip rendering."""

    needs_frames: bool

    def reset(self, episode: Episode, goal_frame: Frame | None) -> None: ...

    def act(self, frame: Frame | None) -> str: ...


@dataclass
class AgentContext:
    """What an agent factory may use. Only the oracle reads the simulator and grid (it is a
    privileged reference); real agents use the perception callable and frames."""

    sim: HouseSimulator
    grid: ReachableGrid
    perception: Any  # .detect(frame) -> list[Detection]
    seed: int
    config: Any  # SimSuiteConfig


AgentFactory = Callable[[AgentContext], Agent]


class RandomWalkAgent:
    """Uniform over the paper's six actions, Done included (the standard random baseline)."""

    needs_frames = False

    def __init__(self, seed: int = 0):
        self._seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, episode: Episode, goal_frame: Frame | None) -> None:
        self.rng = np.random.default_rng(_episode_seed(self._seed, episode))

    def act(self, frame: Frame | None) -> str:
        return ACTIONS[int(self.rng.integers(len(ACTIONS)))]


def _episode_seed(seed: int, episode: Episode) -> list[int]:
    """A per-episode seed independent of Python's salted ``hash`` and of worker order."""
    import hashlib

    digest = hashlib.sha256(episode.episode_id.encode()).digest()
    return [seed, int.from_bytes(digest[:4], "little")]


class OracleAgent:
    """Follows the grid's shortest path to the success region, strafing instead of turning."""

    needs_frames = False

    def __init__(self, sim: HouseSimulator, grid: ReachableGrid):
        self.sim = sim
        self.grid = grid
        self.path: list = []
        self.region: set = set()

    def reset(self, episode: Episode, goal_frame: Frame | None) -> None:
        self.region = set(success_region(self.grid, np.array(episode.target_footprint),
                                         episode.success_distance))
        self._plan()

    def _plan(self) -> None:
        x, y, _ = self.sim.pose
        start = self.grid.node_at(x, y) or self.grid.nearest_node(x, y)
        self.path = self.grid.shortest_path(start, self.region) if start else []

    def act(self, frame: Frame | None) -> str:
        x, y, yaw = self.sim.pose
        here = self.grid.node_at(x, y)
        if here in self.region:
            return "Done"
        if here is None or here not in self.path:
            self._plan()
            if not self.path:
                return "Done"
        k = self.path.index(here) if here in self.path else 0
        if k + 1 >= len(self.path):
            return "Done"
        nx, ny = self.grid.position(self.path[k + 1])
        heading = math.atan2(ny - y, nx - x)
        rel = (heading - yaw + math.pi) % (2 * math.pi) - math.pi
        quarter = round(rel / (math.pi / 2))
        return {0: "MoveAhead", 1: "MoveLeft", -1: "MoveRight"}.get(quarter, "RotateLeft")


AGENTS: dict[str, AgentFactory] = {
    "random": lambda ctx: RandomWalkAgent(ctx.seed),
    "oracle": lambda ctx: OracleAgent(ctx.sim, ctx.grid),
}

# Rows the paper reports for these agents with ground-truth perception (ProcTHOR-10K, SR/SPL %).
PAPER_RESULTS: dict[str, tuple[float, float]] = {
    "dgn": (78.5, 51.5),  # "DGN w. GT SemSeg"
    "dgn-detector": (62.3, 40.8),
    "dgn-no-ekg": (16.8, 12.9),
    "dgn-no-ikg": (59.3, 33.8),
    "random": (12.2, 12.2),
}


def register_agent(name: str, factory: AgentFactory) -> None:
    AGENTS[name] = factory


def register_dgn_agents() -> list[str]:
    """Register the DGN agents when the core's navigator is importable; returns their names.

    The navigator (dgn_ros/core/navigator.py) is being written in the core issue; until it
    lands this registers nothing and ``dgn-eval --agents dgn`` reports the agent as unknown.
    """
    try:
        from dgn_ros.sim import dgn_agent  # noqa: F401  (imports the core navigator)
    except ImportError:
        return []
    return dgn_agent.register(register_agent)


def make_agent(name: str, ctx: AgentContext) -> Agent:
    if name not in AGENTS:
        register_dgn_agents()
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; available: {', '.join(sorted(AGENTS))}")
    return AGENTS[name](ctx)
