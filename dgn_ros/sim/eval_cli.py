"""``dgn-eval``: closed-loop SR/SPL evaluation of agents on ProcTHOR houses.

    dgn-eval --houses ../shared/data/houses/dev.jsonl.gz --episodes 20 \\
             --agents oracle,random --workers 2 --out out/eval

Writes into ``--out``: ``episodes.json`` (the episodes, reusable with ``--episodes-file`` so
every agent runs the same ones), ``results/<agent>/<episode>.json`` per episode, ``results.md``
(a table in the form of the paper's Tables II/III), ``summary.json`` and ``trajectories/*.png``
(Fig. 3-style pictures). A run is reproducible from its seed and config; bad houses are listed
as skipped, never dropped silently. Exit code 0 on a completed run, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

from tqdm import tqdm

from dgn_ros.sim.config import (KEYPOINT_BACKENDS, PERCEPTION_MODES, SimConfigError,
                                load_config, with_overrides)
from dgn_ros.sim.episodes import EpisodeError, load_episodes, save_episodes, write_json_atomic
from dgn_ros.sim.evaluation import (HouseJob, HouseOutcome, houses_in_file, markdown_table,
                                    run_house, summarise, write_text_atomic)
from dgn_ros.sim.trajectory_plot import draw_trajectory, write_png_atomic


def build_parser() -> argparse.ArgumentParser:
    from dgn_ros.paths import data_dir

    p = argparse.ArgumentParser(prog="dgn-eval", description=__doc__.split("\n\n")[0])
    p.add_argument("--houses", default=str(data_dir() / "houses" / "dev.jsonl.gz"),
                   help="ProcTHOR houses, JSONL(.gz) (default: shared dev set)")
    p.add_argument("--episodes", type=int, default=None,
                   help="total episodes to draw (default: episodes_per_house × houses); "
                        "with --episodes-file: run the file's first N")
    p.add_argument("--episodes-file", default=None, help="run these saved episodes instead")
    p.add_argument("--episodes-per-house", type=int, default=None)
    p.add_argument("--max-houses", type=int, default=None, help="use at most this many houses")
    p.add_argument("--first-house", type=int, default=0,
                   help="draw episodes from this house index on (0: the first); e.g. a second "
                        "tuning set from the houses a first one did not use")
    p.add_argument("--agents", default=None, help="comma list, e.g. dgn,dgn-no-ekg,random,oracle")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--perception", choices=PERCEPTION_MODES, default=None,
                   help="gt (ground-truth masks), noisy, or onnx (detector on the RGB image)")
    p.add_argument("--dgn-config", default=None,
                   help="DGN core config YAML for the dgn agents (default config/dgn.yaml)")
    p.add_argument("--keypoints", choices=KEYPOINT_BACKENDS, default=None,
                   help="F_int extractor for observations and the goal (none: category only)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--config", default=None, help="YAML config (default config/sim.yaml)")
    p.add_argument("--out", default="out/eval", help="output folder")
    p.add_argument("--pictures", type=int, default=None, help="trajectory PNGs per agent")
    p.add_argument("--no-progress", action="store_true")
    return p


def _jobs(args, config) -> tuple[list[HouseJob], dict]:
    agents = list(config.evaluation.agents)
    if args.episodes_file:
        header, episodes = load_episodes(args.episodes_file)
        if args.episodes is not None:  # the first N of the file (same episodes, fewer)
            episodes = episodes[:args.episodes]
        by_house: dict[int, list] = {}
        for ep in episodes:
            by_house.setdefault(ep.house_index, []).append(ep)
        jobs = [HouseJob(args.houses, h, agents, config, episodes=eps)
                for h, eps in sorted(by_house.items())]
        return jobs, header
    total = houses_in_file(args.houses)
    first = args.first_house
    if not 0 <= first < total:
        raise SimConfigError(f"--first-house: {first} is not a house index of {args.houses} "
                             f"(0 to {total - 1})")
    n_houses = total - first
    per_house = config.episodes.episodes_per_house
    if args.max_houses is not None:
        n_houses = min(n_houses, args.max_houses)
    wanted = args.episodes if args.episodes is not None else per_house * n_houses
    n_jobs = min(n_houses, -(-wanted // per_house))
    jobs = []
    left = wanted
    for h in range(first, first + n_jobs):
        jobs.append(HouseJob(args.houses, h, agents, config, count=min(per_house, left)))
        left -= per_house
    return jobs, {}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        config = load_config(args.config)
        if args.seed is not None:
            config = with_overrides(config, "episodes", seed=args.seed)
        if args.keypoints is not None:
            config = with_overrides(config, "perception", keypoints=args.keypoints)
        if args.episodes_per_house is not None:
            config = with_overrides(config, "episodes", episodes_per_house=args.episodes_per_house)
        overrides = {k: v for k, v in (("workers", args.workers), ("perception", args.perception),
                                       ("pictures", args.pictures),
                                       ("dgn_config", args.dgn_config)) if v is not None}
        if args.agents:
            overrides["agents"] = [a.strip() for a in args.agents.split(",") if a.strip()]
        if overrides:
            config = with_overrides(config, "evaluation", **overrides)
        if not Path(args.houses).is_file():
            raise SimConfigError(f"--houses: {args.houses} does not exist")
        if args.episodes is not None and args.episodes < 1:
            raise SimConfigError("--episodes: must be >= 1")
        jobs, header = _jobs(args, config)
    except (SimConfigError, EpisodeError) as exc:
        print(f"dgn-eval: error: {exc}", file=sys.stderr)
        return 2
    from dgn_ros.sim.agents import AGENTS, register_dgn_agents

    register_dgn_agents()
    unknown = [a for a in config.evaluation.agents if a not in AGENTS]
    if unknown:
        print(f"dgn-eval: error: --agents: unknown agent {unknown[0]!r}; available: "
              f"{', '.join(sorted(AGENTS))}", file=sys.stderr)
        return 2

    out = Path(args.out)
    t0 = time.perf_counter()
    outcomes: list[HouseOutcome] = []
    workers = min(config.evaluation.workers, max(1, len(jobs)))
    bar = tqdm(total=len(jobs), desc="houses", unit="house", disable=args.no_progress,
               file=sys.stderr)
    if workers == 1:
        for job in jobs:
            outcomes.append(run_house(job))
            bar.update(1)
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for outcome in pool.imap_unordered(run_house, jobs):
                outcomes.append(outcome)
                bar.update(1)
    bar.close()
    wall_s = time.perf_counter() - t0
    outcomes.sort(key=lambda o: o.house_index)
    write_outputs(out, args, config, outcomes, header, wall_s)
    return 0


def write_outputs(out: Path, args, config, outcomes: list[HouseOutcome], header: dict,
                  wall_s: float) -> None:
    episodes = [ep for o in outcomes for ep in o.episodes]
    results = [r for o in outcomes for r in o.results]
    skipped = [o.skipped for o in outcomes if o.skipped]
    from dgn_ros.core.config import load_config as load_dgn_config

    # the DGN agents' core config, resolved, so that a run records everything it depended on
    dgn = dataclasses.asdict(load_dgn_config(config.evaluation.dgn_config or None))
    dgn_digest = hashlib.sha256(json.dumps(dgn, sort_keys=True, default=str).encode()
                                ).hexdigest()[:16]
    run_header = {"houses": Path(args.houses).name, "seed": config.episodes.seed,
                  "config_digest": f"{config.digest()}+dgn:{dgn_digest}",
                  "config": config.to_dict(), "dgn_config": dgn}
    if not args.episodes_file:
        save_episodes(out / "episodes.json", episodes, run_header)
    for r in results:
        write_json_atomic(out / "results" / r.agent / f"{r.episode_id}.json", r.to_dict())
    summaries = summarise(results)
    table_header = {**run_header, "episodes": len(episodes),
                    "houses_used": sum(1 for o in outcomes if not o.skipped),
                    "perception": config.evaluation.perception}
    write_text_atomic(out / "results.md", markdown_table(summaries, skipped, table_header))
    write_json_atomic(out / "summary.json", {
        "summaries": [dataclasses.asdict(s) for s in summaries], "skipped": skipped,
        "episodes": len(episodes), "wall_s": wall_s,
        "episodes_per_minute": (len(results) / wall_s * 60.0) if wall_s > 0 else 0.0,
        **run_header})
    by_id = {ep.episode_id: (o, ep) for o in outcomes for ep in o.episodes}
    drawn: dict[str, int] = {}
    for r in results:
        if drawn.get(r.agent, 0) >= config.evaluation.pictures or r.episode_id not in by_id:
            continue
        o, ep = by_id[r.episode_id]
        img = draw_trajectory(o.rooms, o.walls, o.footprints, ep.target_footprint,
                              o.paths.get(ep.episode_id, []), r.trajectory, ep.start,
                              ep.goal_pose,
                              title=f"{r.agent} {ep.episode_id} {ep.target_category} "
                                    f"{'success' if r.success else 'fail'} SPL {r.spl:.2f}")
        write_png_atomic(out / "trajectories" / f"{r.agent}-{r.episode_id}.png", img)
        drawn[r.agent] = drawn.get(r.agent, 0) + 1
    print(markdown_table(summaries, skipped, table_header))
    print(f"{len(results)} agent-episodes in {wall_s:.1f} s "
          f"({len(results) / max(wall_s, 1e-9) * 60.0:.1f} per minute); output in {out}")


if __name__ == "__main__":
    sys.exit(main())
