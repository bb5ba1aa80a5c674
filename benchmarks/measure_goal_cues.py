"""How well the goal cues tell the goal instance from the others, measured on rendered views.

For every episode whose house holds other instances of the target's category, the goal image
is rendered at the episode's goal pose and each instance (the target and the others) is
rendered from up to ``--views`` reachable grid points 1-3 m away, facing it (ground-truth
masks, at least 100 pixels visible). Printed per cue - the instance's colour histogram
(``appearance``) and the histogram of the ring around it (``surround``) - the Bhattacharyya
coefficient of the goal image's histogram with the views': median for the target's views and
for the others', the share of each kept at a few thresholds (the decision's
``goal_min_appearance`` / ``goal_min_surround``) and the ROC AUC. Two kinds of "other":
instances of another asset, and copies of the target's own asset (which the appearance cannot
separate and the surround is for).

    .venv/bin/python benchmarks/measure_goal_cues.py --episodes-file out/eval-dev118/episodes.json

(``dgn-eval`` writes ``episodes.json`` into its ``--out`` folder.)
"""

from __future__ import annotations

import argparse
import math
import random
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dgn_ros.core.appearance import (appearance_similarity, colour_histogram,  # noqa: E402
                                     surround_histogram)

MIN_PIXELS = 100
THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7)


def cues(frame, instance_id: int):
    mask = frame.instance_ids == instance_id
    if mask.sum() < MIN_PIXELS:
        return None
    return colour_histogram(frame.rgb, mask), surround_histogram(frame.rgb, mask, None)


def auc(pos: np.ndarray, neg: np.ndarray) -> float:
    if not len(pos) or not len(neg):
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).mean()
    ties = (pos[:, None] == neg[None, :]).mean()
    return float(greater + 0.5 * ties)


def main(argv: list[str] | None = None) -> int:
    from dgn_ros.paths import data_dir
    from dgn_ros.sim.config import load_config
    from dgn_ros.sim.episodes import load_episodes
    from dgn_ros.sim.house import AssetIndex, load_houses
    from dgn_ros.sim.navmesh import ReachableGrid
    from dgn_ros.sim.simulator import HouseSimulator

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes-file", required=True, help="episodes JSON (from dgn-eval --out)")
    ap.add_argument("--houses", default=None, help="houses JSONL(.gz); default: the episodes' "
                    "houses file in <data_dir>/houses")
    ap.add_argument("--views", type=int, default=4, help="views per instance")
    ap.add_argument("--max-episodes", type=int, default=0, help="0: all")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    meta, episodes = load_episodes(args.episodes_file)
    houses_file = Path(args.houses) if args.houses else \
        data_dir() / "houses" / str(meta.get("houses", "dev.jsonl.gz"))
    if args.max_episodes:
        episodes = episodes[:args.max_episodes]
    cfg = load_config(None)
    houses = dict(load_houses(houses_file, AssetIndex.load(),
                              indices={e.house_index for e in episodes}))
    rng = random.Random(args.seed)
    sims = {"target": ([], []), "other asset": ([], []), "same asset": ([], [])}
    used = 0
    for ep in episodes:
        house = houses.get(ep.house_index)
        if house is None or isinstance(house, Exception):
            continue
        target = house.objects[ep.target_instance]
        others = [o for o in house.objects
                  if o.object_type == target.object_type and o.instance_id != target.instance_id]
        if not others:
            continue
        with HouseSimulator(house, cfg.simulator) as sim:
            goal = cues(sim.render_at(tuple(ep.goal_pose)), target.instance_id)
            if goal is None:
                continue
            used += 1
            grid = ReachableGrid(sim, cfg.episodes.grid_m)
            nodes = grid.nodes()
            for obj in [target, *others]:
                kind = ("target" if obj is target else
                        "same asset" if obj.asset_id == target.asset_id else "other asset")
                ring = [n for n in nodes if 1.0 <= math.hypot(
                    grid.position(n)[0] - obj.centre[0], grid.position(n)[1] - obj.centre[1]) <= 3.0]
                rng.shuffle(ring)
                got = 0
                for n in ring[:8 * args.views]:
                    x, y = grid.position(n)
                    view = cues(sim.render_at((x, y, math.atan2(obj.centre[1] - y,
                                                                obj.centre[0] - x))),
                                obj.instance_id)
                    if view is None:
                        continue
                    for k in (0, 1):
                        s = appearance_similarity(goal[k], view[k])
                        sims[kind][k].append(np.nan if s is None else s)
                    got += 1
                    if got >= args.views:
                        break
    print(f"{used} episodes with other instances of the goal's category "
          f"({args.episodes_file}); views per kind: "
          + ", ".join(f"{k} {len(v[0])}" for k, v in sims.items()))
    for k, cue in enumerate(("appearance", "surround")):
        print(f"\n{cue}: Bhattacharyya coefficient, goal image vs views")
        t = np.asarray(sims["target"][k], float)
        t = t[np.isfinite(t)]
        print(f"  {'threshold':>12}" + "".join(f"{x:>8.1f}" for x in THRESHOLDS) + "   median")
        for kind in sims:
            v = np.asarray(sims[kind][k], float)
            v = v[np.isfinite(v)]
            if not len(v):
                continue
            kept = "".join(f"{(v >= x).mean():>8.2f}" for x in THRESHOLDS)
            print(f"  {kind:>12}{kept}   {np.median(v):.2f}")
        for kind in ("other asset", "same asset"):
            v = np.asarray(sims[kind][k], float)
            print(f"  ROC AUC target vs {kind}: {auc(t, v[np.isfinite(v)]):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
