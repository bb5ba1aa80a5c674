"""``dgn-eval``: closed-loop SR/SPL evaluation of agents on ProcTHOR houses.

    dgn-eval --houses ../shared/data/houses/dev.jsonl.gz --episodes 20 \\
             --agents oracle,random --workers 2 --out out/eval

Writes into ``--out``: ``episodes.json`` (the episodes, reusable with ``--episodes-file`` so
every agent runs the same ones), ``results/<agent>/<episode>.json`` per episode, ``results.md``
(a table in the form of the paper's Tables II/III, and each agent's results by target category,
:mod:`dgn_ros.sim.breakdown`), ``summary.json`` and ``trajectories/*.png``
(Fig. 3-style pictures). A run is reproducible from its seed and config; bad houses are listed
as skipped, never dropped silently.

Each house is saved in ``houses/`` as soon as its episodes are done, with its results, so an
interrupted run (Ctrl-C, a killed job) loses only the houses in progress: ``--resume`` into
the same ``--out`` runs the rest, and refuses a folder whose run had other houses, episodes,
agents or configs. Exit code 0 on a completed run, 2 on bad arguments, 130 when interrupted
(the outputs then cover the houses done so far).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import multiprocessing as mp
import shutil
import sys
import time
from pathlib import Path

from tqdm import tqdm

from dgn_ros.sim.breakdown import (breakdown_markdown, category_breakdown, driving_breakdown,
                                   driving_markdown)
from dgn_ros.sim.config import (KEYPOINT_BACKENDS, PERCEPTION_MODES, SimConfigError,
                                load_config, with_overrides)
from dgn_ros.sim.episodes import (Episode, EpisodeError, load_episodes, save_episodes,
                                  write_json_atomic)
from dgn_ros.sim.evaluation import (EpisodeResult, HouseJob, HouseOutcome, houses_in_file,
                                    markdown_table, run_house, summarise, write_text_atomic)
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
    p.add_argument("--resume", action="store_true",
                   help="keep the houses an interrupted run into the same --out finished "
                        "(same houses, episodes, agents and configs) and run only the rest")
    return p


def _jobs(args, config) -> tuple[list[HouseJob], dict]:
    agents = list(config.evaluation.agents)
    if args.episodes_file:
        header, episodes = load_episodes(args.episodes_file)
        drawn_in = sorted({ep.house_file for ep in episodes} - {""})
        if drawn_in and drawn_in != [Path(args.houses).name]:
            # the episodes name their houses by index: run in another file's houses they
            # would set goals at whatever stands there (a silent, meaningless result)
            raise SimConfigError(
                f"--episodes-file: {args.episodes_file} holds episodes drawn in "
                f"{', '.join(drawn_in)}, but --houses is {args.houses}; pass the houses "
                f"file they were drawn in")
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
    dgn, dgn_digest = _dgn_config(config)
    run_header = _run_header(args, config, dgn, dgn_digest)
    try:
        finished = _finished_houses(out, jobs, _run_identity(jobs, args, config, dgn_digest),
                                    args.resume)
    except SimConfigError as exc:
        print(f"dgn-eval: error: {exc}", file=sys.stderr)
        return 2
    outcomes: list[HouseOutcome] = list(finished.values())
    todo = [j for j in jobs if j.house_index not in finished]
    if finished:
        print(f"dgn-eval: resuming: {len(finished)} of {len(jobs)} houses already done in "
              f"{out / HOUSES_DIR}", file=sys.stderr)
    t0 = time.perf_counter()
    workers = min(config.evaluation.workers, max(1, len(todo)))
    bar = tqdm(total=len(todo), desc="houses", unit="house", disable=args.no_progress,
               file=sys.stderr)
    interrupted = finished_all = False
    pool = None
    try:
        if workers == 1:
            done = map(run_house, todo)
        else:
            pool = mp.get_context("spawn").Pool(workers)
            done = pool.imap_unordered(run_house, todo)
        for outcome in done:
            save_house(out, outcome)
            outcomes.append(outcome)
            bar.update(1)
        finished_all = True
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if pool is not None:
            if not finished_all:
                # interrupted, or a house could not be saved: the houses in progress are
                # lost (the finished ones are saved), rather than waited for
                pool.terminate()
            else:
                pool.close()
            pool.join()
        bar.close()
    wall_s = time.perf_counter() - t0
    outcomes.sort(key=lambda o: o.house_index)
    ran = sum(len(o.results) for o in outcomes if o.house_index not in finished)
    write_outputs(out, args, config, outcomes, header, wall_s, run_header, ran)
    if interrupted:
        print(f"dgn-eval: interrupted: {len(outcomes)} of {len(jobs)} houses done; the outputs "
              f"cover those. Run the same command with --resume to finish.", file=sys.stderr)
        return 130
    return 0


#: the folder of ``--out`` where each house is saved when done, and the run they belong to
HOUSES_DIR = "houses"
RUN_FILE = "run.json"


def _dgn_config(config) -> tuple[dict, str]:
    """The DGN agents' core config, resolved, and its short digest: a run records everything
    it depended on."""
    from dgn_ros.core.config import load_config as load_dgn_config

    dgn = dataclasses.asdict(load_dgn_config(config.evaluation.dgn_config or None))
    return dgn, hashlib.sha256(json.dumps(dgn, sort_keys=True, default=str).encode()
                               ).hexdigest()[:16]


def _run_header(args, config, dgn: dict, dgn_digest: str) -> dict:
    """What a run depends on, recorded with its outputs."""
    return {"houses": Path(args.houses).name, "seed": config.episodes.seed,
            "config_digest": f"{config.digest()}+dgn:{dgn_digest}",
            "config": config.to_dict(), "dgn_config": dgn}


def _run_identity(jobs: list[HouseJob], args, config, dgn_digest: str) -> dict:
    """The houses, episodes, agents and configs of a run: a resumed run must match them. The
    worker count and the number of pictures do not change a result, so they may differ; the
    agents are compared on their own (the digest takes a placeholder), to name the difference."""
    neutral = with_overrides(config, "evaluation", workers=1, pictures=0, agents=["oracle"])
    return {"houses": str(Path(args.houses).resolve()),
            "config_digest": f"{neutral.digest()}+dgn:{dgn_digest}",
            "agents": list(config.evaluation.agents),
            "jobs": [[j.house_index, j.count,
                      None if j.episodes is None else [e.episode_id for e in j.episodes]]
                     for j in jobs]}


def _finished_houses(out: Path, jobs: list[HouseJob], identity: dict,
                     resume: bool) -> dict[int, HouseOutcome]:
    """The houses a previous run into ``out`` finished (``--resume``), by house index.

    Without ``resume`` the folder's saved houses are cleared, so a new run never mixes with an
    old one. With it, the saved run must be this one (:func:`_run_identity`); a house file that
    cannot be read is run again rather than trusted.
    """
    folder = out / HOUSES_DIR
    if not resume:
        if folder.exists():
            shutil.rmtree(folder)
        write_json_atomic(folder / RUN_FILE, identity)
        return {}
    try:
        saved = json.loads((folder / RUN_FILE).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SimConfigError(f"--resume: {folder / RUN_FILE} not found: {out} holds no run to "
                             "resume (drop --resume to start one)") from None
    except (OSError, ValueError) as exc:
        raise SimConfigError(f"--resume: {folder / RUN_FILE} is unreadable ({exc})") from None
    for key, what in (("houses", "houses file"), ("config_digest", "configuration"),
                      ("agents", "agents"), ("jobs", "houses or episodes")):
        if saved.get(key) != identity[key]:
            raise SimConfigError(f"--resume: the run saved in {out} has other {what} than "
                                 f"this one ({key}: {_short(saved.get(key))} there, "
                                 f"{_short(identity[key])} here); use another --out or drop "
                                 "--resume")
    wanted = {j.house_index for j in jobs}
    finished: dict[int, HouseOutcome] = {}
    for path in sorted(folder.glob("house-*.json")):
        try:
            outcome = load_house(path)
        except (OSError, ValueError, TypeError, KeyError) as exc:
            print(f"dgn-eval: {path} is unreadable ({exc}); that house runs again",
                  file=sys.stderr)
            continue
        if outcome.house_index in wanted:
            finished[outcome.house_index] = outcome
    return finished


def _short(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def save_house(out: Path, outcome: HouseOutcome) -> None:
    """One finished house and its per-episode results, written atomically as soon as it is
    done (the house file last: it marks the house as finished for ``--resume``)."""
    for r in outcome.results:
        write_json_atomic(out / "results" / r.agent / f"{r.episode_id}.json", r.to_dict())
    write_json_atomic(out / HOUSES_DIR / f"house-{outcome.house_index}.json",
                      dataclasses.asdict(outcome))


def load_house(path: Path) -> HouseOutcome:
    """A house saved by :func:`save_house`."""
    data = json.loads(path.read_text(encoding="utf-8"))
    return HouseOutcome(
        house_index=int(data["house_index"]),
        episodes=[Episode.from_dict(e, where=f"{path.name}: episode") for e in data["episodes"]],
        results=[EpisodeResult(**r) for r in data["results"]],
        skipped=str(data.get("skipped", "")), walls=data.get("walls", []),
        footprints=data.get("footprints", []), rooms=data.get("rooms", []),
        paths=data.get("paths", {}), sim_ms=data.get("sim_ms", []),
        unreachable_goals=data.get("unreachable_goals", []))


def write_outputs(out: Path, args, config, outcomes: list[HouseOutcome], header: dict,
                  wall_s: float, run_header: dict, ran: int) -> None:
    """results.md, summary.json, episodes.json and the pictures of ``outcomes`` (their
    per-episode JSON was written with each house, :func:`save_house`); ``wall_s`` is the time this invocation ran for its ``ran`` agent-episodes
    (all of them unless a resumed run loaded some); ``run_header`` is :func:`_run_header`'s."""
    episodes = [ep for o in outcomes for ep in o.episodes]
    results = [r for o in outcomes for r in o.results]
    skipped = [o.skipped for o in outcomes if o.skipped]
    unreachable = [eid for o in outcomes for eid in o.unreachable_goals]
    if not args.episodes_file:
        save_episodes(out / "episodes.json", episodes, run_header)
    summaries = summarise(results)
    table_header = {**run_header, "episodes": len(episodes),
                    "houses_used": sum(1 for o in outcomes if not o.skipped),
                    "perception": config.evaluation.perception}
    by_category = category_breakdown(results)
    driving = driving_breakdown(results)
    driving_md = driving_markdown(driving)
    write_text_atomic(out / "results.md", markdown_table(summaries, skipped, table_header)
                      + "\n" + breakdown_markdown(by_category)
                      + ("\n" + driving_md if driving_md else ""))
    write_json_atomic(out / "summary.json", {
        "summaries": [dataclasses.asdict(s) for s in summaries], "skipped": skipped,
        "unreachable_goals": unreachable,
        "by_category": {agent: [dataclasses.asdict(row) for row in rows]
                        for agent, rows in by_category.items()},
        "driving": [dataclasses.asdict(row) for row in driving],
        "episodes": len(episodes), "wall_s": wall_s, "agent_episodes_run": ran,
        "episodes_per_minute": (ran / wall_s * 60.0) if wall_s > 0 else 0.0,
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
    if unreachable:
        print(f"warning: in {len(unreachable)} episode(s) the start cannot reach the goal "
              f"image's pose (an episodes file drawn before the start was drawn from the goal "
              f"pose's free space; draw it again): {', '.join(unreachable)}", file=sys.stderr)
    print(f"{ran} agent-episodes in {wall_s:.1f} s "
          f"({ran / max(wall_s, 1e-9) * 60.0:.1f} per minute)"
          + (f", {len(results) - ran} more loaded from the resumed run" if ran < len(results)
             else "") + f"; output in {out}")


if __name__ == "__main__":
    sys.exit(main())
