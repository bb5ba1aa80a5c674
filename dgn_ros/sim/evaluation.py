"""Closed-loop evaluation: run agents on episodes and score them the paper's way (Sec. IV-A).

Success = the agent itself says Done with the robot within ``success_distance`` of the target's
footprint, in at most ``max_steps`` actions. SPL = S · ℓ / max(p, ℓ) with ℓ the geodesic
shortest path and p the length the robot actually travelled. Decision time is the wall time of
``agent.act`` only (perception that the agent calls inside ``act`` is included, rendering is not).

Work is split by house (a worker builds one simulator per house and runs every agent on that
house's episodes), so results do not depend on the number of workers.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from dgn_ros.core.atomic_io import write_bytes_atomic
from dgn_ros.sim.agents import AgentContext, make_agent
from dgn_ros.sim.compare import ci95_half_width
from dgn_ros.sim.config import SimSuiteConfig
from dgn_ros.sim.episodes import Episode, generate_house_episodes, success_region
from dgn_ros.sim.house import AssetIndex, House, HouseError, load_houses
from dgn_ros.sim.navmesh import ReachableGrid
from dgn_ros.sim.perception import make_perception
from dgn_ros.sim.simulator import HouseSimulator, SimulatorError


def spl(success: bool, shortest: float, travelled: float) -> float:
    """Success weighted by Path Length for one episode: S · ℓ / max(p, ℓ)."""
    if not success:
        return 0.0
    if shortest <= 0.0:
        return 1.0
    return shortest / max(travelled, shortest)


@dataclass
class EpisodeResult:
    episode_id: str
    agent: str
    house_index: int
    target_category: str
    success: bool
    spl: float
    steps: int
    path_length: float
    shortest_path_length: float
    called_done: bool
    final_distance: float
    decision_ms_mean: float
    decision_ms_p95: float
    collisions: int
    trajectory: list[list[float]] = field(default_factory=list)  # x, y, yaw after each action
    actions: list[str] = field(default_factory=list)
    error: str = ""
    #: the category the agent searched for, as it recognised it from the goal image ("" for
    #: blind agents); differs from target_category when goal recognition failed
    goal_category: str = ""
    #: metres driven under each activity the agent names (its ``activity`` after each action:
    #: the DGN agents' "goal", "prompt", "explore"; "other" for a move with none); empty for
    #: an agent that names none
    driven_m: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_episode(sim: HouseSimulator, episode: Episode, agent: Any, agent_name: str) -> EpisodeResult:
    """Drive one agent through one episode."""
    sim.reset(tuple(episode.start))
    goal_frame = sim.render_at(tuple(episode.goal_pose)) if agent.needs_frames else None
    agent.reset(episode, goal_frame)
    trajectory = [list(sim.pose)]
    actions: list[str] = []
    decision_ms: list[float] = []
    path = 0.0
    driven: dict[str, float] = {}
    collisions = 0
    called_done = False
    for _ in range(episode.max_steps):
        frame = sim.render() if agent.needs_frames else None
        t0 = time.perf_counter()
        action = agent.act(frame)
        decision_ms.append((time.perf_counter() - t0) * 1000.0)
        activity = getattr(agent, "activity", None)
        actions.append(action)
        if action == "Done":
            called_done = True
            break
        before = sim.pose
        moved = sim.step(action)
        if not moved and action != "Done":
            collisions += 1
        after = sim.pose
        metres = math.hypot(after[0] - before[0], after[1] - before[1])
        path += metres
        if activity is not None and metres > 0:
            key = activity or "other"
            driven[key] = driven.get(key, 0.0) + metres
        trajectory.append(list(after))
    x, y, _ = sim.pose
    dist = episode.distance_to_target(x, y)
    success = called_done and dist <= episode.success_distance
    ms = np.array(decision_ms) if decision_ms else np.zeros(1)
    return EpisodeResult(
        episode_id=episode.episode_id, agent=agent_name, house_index=episode.house_index,
        target_category=episode.target_category, success=bool(success),
        spl=spl(success, episode.shortest_path_length, path),
        steps=len([a for a in actions if a != "Done"]), path_length=path,
        shortest_path_length=episode.shortest_path_length, called_done=called_done,
        final_distance=float(dist), decision_ms_mean=float(ms.mean()),
        decision_ms_p95=float(np.percentile(ms, 95)), collisions=collisions,
        trajectory=trajectory, actions=actions, error=str(getattr(agent, "failure", "") or ""),
        goal_category=str(getattr(agent, "goal_category", "") or ""), driven_m=driven)


@dataclass
class HouseJob:
    """One worker task: a house, its episodes (or how many to draw) and the agents to run."""

    houses_file: str
    house_index: int
    agents: list[str]
    config: SimSuiteConfig
    episodes: list[Episode] | None = None  # None: draw them here
    count: int | None = None


@dataclass
class HouseOutcome:
    house_index: int
    episodes: list[Episode]
    results: list[EpisodeResult]
    skipped: str = ""  # why the house was skipped ("" when it was not)
    walls: list[list[float]] = field(default_factory=list)  # for pictures
    footprints: list[list[list[float]]] = field(default_factory=list)
    rooms: list[list[list[float]]] = field(default_factory=list)
    paths: dict[str, list[list[float]]] = field(default_factory=dict)  # shortest path per episode
    sim_ms: list[float] = field(default_factory=list)
    #: episodes whose start cannot reach the goal image's pose: an episodes file drawn before
    #: the generator drew the start from the goal pose's free space (stop 47); they still run
    unreachable_goals: list[str] = field(default_factory=list)


_ASSETS: AssetIndex | None = None


def _assets() -> AssetIndex:
    global _ASSETS
    if _ASSETS is None:
        _ASSETS = AssetIndex.load()
    return _ASSETS


def _layout(house: House) -> tuple[list, list, list]:
    from dgn_ros.sim.scene import wall_pieces

    walls = []
    for w in house.walls:  # floor-level pieces only, so door openings show as gaps
        d = w.direction
        for s0, s1, z0, _ in wall_pieces(w):
            if z0 < 0.3:
                a, b = w.p0 + d * s0, w.p0 + d * s1
                walls.append([float(a[0]), float(a[1]), float(b[0]), float(b[1])])
    rooms = [r.polygon.tolist() for r in house.rooms]
    fps = [o.footprint().tolist() for o in house.objects
           if o.parent < 0 and o.centre[2] - o.size[2] / 2 < 1.5]
    return walls, fps, rooms


def run_house(job: HouseJob) -> HouseOutcome:
    """Worker entry: build the house, draw or take its episodes, run every agent on them.

    A bad house (parse error, start pose in collision) comes back as ``skipped`` with the
    error's message; it never raises, so the rest of the run goes on.
    """
    try:
        found = list(load_houses(job.houses_file, _assets(), indices={job.house_index}))
        if not found:
            return HouseOutcome(job.house_index, [], [],
                                skipped=f"house {job.house_index}: not in {job.houses_file}")
        _, house = found[0]
        if isinstance(house, HouseError):
            return HouseOutcome(job.house_index, [], [], skipped=str(house))
        cfg = job.config
        sim = HouseSimulator(house, cfg.simulator)
        try:
            if house.agent_start is not None:
                sim.reset()  # the house's own start must be valid: bad input otherwise
            grid = ReachableGrid(sim, cfg.episodes.grid_m)
            episodes = job.episodes if job.episodes is not None else \
                generate_house_episodes(sim, grid, cfg.episodes, job.houses_file, job.count)
            walls, fps, rooms = _layout(house)
            outcome = HouseOutcome(job.house_index, episodes, [], walls=walls, footprints=fps,
                                   rooms=rooms)
            for ep in episodes:
                start = grid.node_at(ep.start[0], ep.start[1]) or grid.nearest_node(*ep.start[:2])
                region = success_region(grid, np.array(ep.target_footprint), ep.success_distance)
                outcome.paths[ep.episode_id] = [list(grid.position(n)) for n in
                                                grid.shortest_path(start, region)]
                if grid.node_at(ep.goal_pose[0], ep.goal_pose[1]) not in \
                        grid.component_of(start):
                    outcome.unreachable_goals.append(ep.episode_id)
            for name in job.agents:
                for ep in episodes:
                    perception = make_perception(cfg.evaluation.perception, sim.instances,
                                                 cfg.perception,
                                                 seed=cfg.evaluation.agent_seed + ep.house_index)
                    ctx = AgentContext(sim=sim, grid=grid, perception=perception,
                                       seed=cfg.evaluation.agent_seed, config=cfg)
                    agent = make_agent(name, ctx)
                    try:
                        outcome.results.append(run_episode(sim, ep, agent, name))
                    except SimulatorError as exc:
                        outcome.results.append(_failed(ep, name, str(exc)))
            return outcome
        finally:
            sim.close()
    except SimulatorError as exc:
        return HouseOutcome(job.house_index, [], [], skipped=str(exc))
    except HouseError as exc:
        return HouseOutcome(job.house_index, [], [], skipped=str(exc))
    except Exception as exc:  # noqa: BLE001 - one broken house must not end the run
        return HouseOutcome(job.house_index, [], [],
                            skipped=f"house {job.house_index}: unexpected "
                                    f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}")


def _failed(ep: Episode, agent: str, message: str) -> EpisodeResult:
    return EpisodeResult(ep.episode_id, agent, ep.house_index, ep.target_category, False, 0.0, 0,
                         0.0, ep.shortest_path_length, False, math.inf, 0.0, 0.0, 0,
                         error=message)


@dataclass
class AgentSummary:
    agent: str
    episodes: int
    success_rate: float  # percent
    spl: float  # percent
    mean_steps: float
    decision_ms: float  # mean over all steps of all episodes
    #: percent of episodes whose goal image was recognised as the target's category; None
    #: for agents that never look at the goal image (oracle, random)
    goal_recognised: float | None = None
    #: half-widths of the 95 % intervals of success_rate and spl (percent points, normal
    #: approximation): about 6 points each at 136 episodes and 4 at 339, so a change of a
    #: point or two between runs says little (``dgn-eval-compare`` pairs their episodes)
    success_rate_ci95: float = 0.0
    spl_ci95: float = 0.0


def results_by_agent(results: Iterable[EpisodeResult]) -> dict[str, list[EpisodeResult]]:
    """agent -> its results, the agents in the order their first result came."""
    by_agent: dict[str, list[EpisodeResult]] = {}
    for r in results:
        by_agent.setdefault(r.agent, []).append(r)
    return by_agent


def summarise(results: list[EpisodeResult]) -> list[AgentSummary]:
    out = []
    for name, rs in results_by_agent(results).items():
        steps = np.array([len(r.actions) for r in rs], float)
        ms = np.array([r.decision_ms_mean for r in rs], float)
        out.append(AgentSummary(
            agent=name, episodes=len(rs),
            success_rate=100.0 * float(np.mean([r.success for r in rs])),
            spl=100.0 * float(np.mean([r.spl for r in rs])),
            mean_steps=float(np.mean([r.steps for r in rs])),
            decision_ms=float(np.sum(ms * steps) / max(1.0, steps.sum())),
            goal_recognised=(100.0 * float(np.mean([r.goal_category == r.target_category
                                                    for r in rs]))
                             if any(r.goal_category or r.error.startswith("goal image")
                                    for r in rs) else None),
            success_rate_ci95=ci95_half_width([100.0 * r.success for r in rs]),
            spl_ci95=ci95_half_width([100.0 * r.spl for r in rs])))
    return out


def markdown_table(summaries: list[AgentSummary], skipped: list[str], header: dict[str, Any]
                   ) -> str:
    """The results in the form of the paper's Tables II/III, with the paper's numbers beside."""
    from dgn_ros.sim.agents import PAPER_RESULTS

    lines = [
        f"# dgn-eval results ({header.get('houses', '')})", "",
        f"Episodes: {header.get('episodes', 0)} in {header.get('houses_used', 0)} houses; "
        f"skipped houses: {len(skipped)}; perception: {header.get('perception', '')}; "
        f"seed {header.get('seed', '')}; config {header.get('config_digest', '')}.", "",
        "| Method | SR (%) | SPL (%) | ± 95 % SR / SPL | Mean steps | Decision (ms/step) "
        "| Goal recognised (%) | Episodes | Paper SR | Paper SPL |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for s in summaries:
        paper = PAPER_RESULTS.get(s.agent)
        psr, pspl = (f"{paper[0]:.1f}", f"{paper[1]:.1f}") if paper else ("–", "–")
        goal = "–" if s.goal_recognised is None else f"{s.goal_recognised:.1f}"
        lines.append(f"| {s.agent} | {s.success_rate:.1f} | {s.spl:.1f} | "
                     f"{s.success_rate_ci95:.1f} / {s.spl_ci95:.1f} | {s.mean_steps:.1f} | "
                     f"{s.decision_ms:.3f} | {goal} | {s.episodes} | {psr} | {pspl} |")
    lines += ["", "Paper numbers: ProcTHOR-10K in AI2-THOR (Unity renderer, paper Tables II–III). "
              "Ours: MuJoCo boxes with synthetic textures — the renderer and the houses differ, "
              "so compare trends, not digits. The oracle row checks the harness (SPL must be "
              "≈ 100). Goal recognised: the goal image was described as the target's category "
              "(an agent that recognised nothing ends its episode at once, unsuccessful). "
              "± 95 %: half-widths of the normal-approximation intervals of SR and SPL; "
              "compare two runs of the same episodes with `dgn-eval-compare`, which pairs "
              "them."]
    if skipped:
        lines += ["", "## Skipped houses", ""] + [f"- {s.splitlines()[0]}" for s in skipped]
    return "\n".join(lines) + "\n"


def write_text_atomic(path: Path, text: str) -> None:
    """UTF-8 text, written atomically (temp file + fsync + rename)."""
    write_bytes_atomic(path, text.encode("utf-8"))


def houses_in_file(path: str) -> int:
    """Number of lines (houses) in a JSONL(.gz) file, without parsing them."""
    import gzip

    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rt", encoding="utf-8") as f:
        return sum(1 for line in f if line.strip())
