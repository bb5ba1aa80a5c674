"""Benchmark of the DGN core (prints numbers, asserts nothing).

* observation-to-decision time (IKG update with one frame of 5 detections + Eq. 5 decision) at
  IKG sizes 10 / 100 / 1,000 / 10,000 nodes;
* A* on 200x200 and 1,000x1,000 grids (open, 20 % random obstacles, a long wall), against
  networkx's A* on the same 8-connected graph (200x200 only; the baseline is the ratio's 1);
* memory per IKG node (tracemalloc, 128 keypoints x 64-d descriptors per node);
* the place test's fit of a goal image's layout at one node (``goal_geometry.scan_fit``, 72
  headings x 49 shifts) on a 30 x 30 m map, against a 2-D-indexed version of the same search
  (the first implementation; the baseline is the ratio's 1).

Run: ``python benchmarks/bench_core.py [--quick]``. Goal of the issue: update + decision under
5 ms at 1,000 nodes and A* on 200x200 under 10 ms on one core.
"""

from __future__ import annotations

import os

# "on one core": BLAS thread pools make the many small matrix products of keypoint matching
# 100x slower on a loaded 2-core machine; pin them to one thread before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import networkx as nx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dgn_ros.core.astar import astar  # noqa: E402
from dgn_ros.core.config import load_config  # noqa: E402
from dgn_ros.core.decision import DecisionContext, GoalDescription, PriorityRule  # noqa: E402
from dgn_ros.core.ekg import ExternalKnowledgeGraph  # noqa: E402
from dgn_ros.core.ikg import InternalKnowledgeGraph  # noqa: E402
from dgn_ros.core.matching import MutualNearestNeighbourMatcher  # noqa: E402
from dgn_ros.core.observation import InstanceObservation  # noqa: E402
from dgn_ros.core.occupancy import OccupancyGrid  # noqa: E402


def stats(samples: list[float]) -> str:
    s = sorted(samples)
    p95 = s[min(len(s) - 1, int(math.ceil(0.95 * len(s))) - 1)]
    return f"median {statistics.median(s) * 1e3:8.3f} ms  p95 {p95 * 1e3:8.3f} ms"


def make_obs(rng, cats, xy, kp=128, dim=64):
    return InstanceObservation(str(cats[rng.integers(len(cats))]), 0.9, (0, 0, 1, 1),
                               np.array([xy[0], xy[1], 0.5]),
                               np.zeros((kp, 2), np.float32),
                               rng.normal(size=(kp, dim)).astype(np.float32))


def build_ikg(n, cfg, ekg, rng, grid):
    ikg = InternalKnowledgeGraph(ekg.categories, cfg.ikg, MutualNearestNeighbourMatcher())
    side = math.sqrt(n) * 1.5  # ~0.44 instances per m^2, like a cluttered house
    cats = ekg.categories
    while len(ikg) < n:
        k = min(10, n - len(ikg))
        frame = [make_obs(rng, cats, rng.uniform(0, side, 2)) for _ in range(k)]
        ikg.add_observations(frame, grid, (0.0, 0.0), 0.0)
    return ikg, side


def bench_decision(sizes, cfg, ekg, reps):
    rng = np.random.default_rng(0)
    print("observation -> decision (5 detections: 2 re-observed, 3 new; Eq. 5)")
    rule = PriorityRule()
    # a goal image whose keypoints match no node, so the full Eq. 5 ranking runs
    goal = GoalDescription("Pillow", np.zeros((128, 2)), rng.normal(size=(128, 64)))
    prior = lambda c: ekg.prob(c, "Pillow")  # noqa: E731
    for n in sizes:
        side = math.sqrt(n) * 1.5
        grid = OccupancyGrid(0.1, (-1.0, -1.0), (int(side * 10) + 20, int(side * 10) + 20),
                             cfg.grid)
        grid.mark_obstacles(rng.uniform(0, side, size=(int(side * side * 2), 2)))
        t0 = time.perf_counter()
        ikg, side = build_ikg(n, cfg, ekg, rng, grid)
        build = time.perf_counter() - t0
        upd, dec, tot = [], [], []
        for r in range(reps):
            ids = ikg.node_ids
            old = [ikg.node(ids[int(i)]) for i in rng.integers(len(ids), size=2)]
            frame = [InstanceObservation(o["category"], 0.9, (0, 0, 1, 1),
                                         o["position"] + 0.05, o["keypoints"],
                                         o["descriptors"] + 0.01) for o in old]
            frame += [make_obs(rng, ekg.categories, rng.uniform(0, side, 2)) for _ in range(3)]
            robot = tuple(rng.uniform(0, side, 2))
            t0 = time.perf_counter()
            ikg.add_observations(frame, grid, robot, float(r))
            t1 = time.perf_counter()
            ctx = DecisionContext(ikg, goal, prior, robot, None, cfg.decision, ikg.matcher)
            rule.decide(ctx)
            t2 = time.perf_counter()
            upd.append(t1 - t0)
            dec.append(t2 - t1)
            tot.append(t2 - t0)
        print(f"  IKG {n:>6} nodes (built in {build:6.1f} s): update {stats(upd)} | "
              f"decide {stats(dec)} | total {stats(tot)}")


def nx_grid_graph(blocked):
    g = nx.Graph()
    h, w = blocked.shape
    free = ~blocked
    for r in range(h):
        for c in range(w):
            if not free[r, c]:
                continue
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and free[rr, cc]:
                    if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                        continue
                    g.add_edge((r, c), (rr, cc), weight=math.sqrt(2) if dr and dc else 1.0)
    return g


def bench_astar(sizes, reps, baseline):
    rng = np.random.default_rng(1)
    print("A* (8-connected, octile heuristic)")
    for n in sizes:
        cases = {"open": np.zeros((n, n), bool),
                 "random 20%": rng.random((n, n)) < 0.2}
        wall = np.zeros((n, n), bool)
        wall[n // 2, : n - n // 20] = True
        cases["long wall"] = wall
        for name, grid in cases.items():
            grid = grid.copy()
            start, goal = (1, 1), (n - 2, n - 2)
            grid[start] = grid[goal] = False
            times = []
            for _ in range(reps if n <= 200 else 3):
                t0 = time.perf_counter()
                path, cost = astar(grid, start, goal)
                times.append(time.perf_counter() - t0)
            line = f"  {n}x{n} {name:<11} {stats(times)}  cost {cost:8.1f}"
            if baseline and n <= 200:
                g = nx_grid_graph(grid)
                h = lambda a, b: (math.sqrt(2) - 1) * min(abs(a[0] - b[0]), abs(a[1] - b[1])) + \
                    max(abs(a[0] - b[0]), abs(a[1] - b[1]))  # noqa: E731
                bt = []
                for _ in range(max(1, reps // 5)):
                    t0 = time.perf_counter()
                    nx.astar_path_length(g, start, goal, heuristic=h, weight="weight")
                    bt.append(time.perf_counter() - t0)
                line += (f"  | networkx A* median {statistics.median(bt) * 1e3:8.3f} ms, "
                         f"ratio {statistics.median(bt) / statistics.median(times):5.1f}x faster")
            print(line)


def bench_memory(cfg, ekg, n=2000):
    rng = np.random.default_rng(2)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    ikg, _ = build_ikg(n, cfg, ekg, rng, None)
    used = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    edges = ikg.graph.number_of_edges()
    print(f"memory per IKG node: {used / n / 1024:.1f} KiB ({n} nodes, {edges} edges, "
          f"128 x 64-d descriptors + {len(ekg)}-d F_ext; the descriptors alone are "
          f"{128 * 64 * 4 / 1024:.0f} KiB)")


def _scan_fit_2d(grid, scan, p, yaw_step_deg=5.0, k=3, free_weight=0.5):
    """The baseline: scan_fit's search with 2-D fancy indexing into three boolean layers."""
    import cv2

    occ, free, seen = grid.occupied(), grid.free(), grid.observed
    dist = cv2.distanceTransform((~occ).astype(np.uint8), cv2.DIST_L2, 3) * grid.resolution
    near, clear = seen & (dist <= 0.15), free & (dist > 0.15 + grid.resolution)
    h, w = occ.shape
    di, dj = np.mgrid[-k:k + 1, -k:k + 1]
    shifts = np.stack([di.reshape(-1), dj.reshape(-1)], axis=1)
    best = -np.inf
    for a in np.deg2rad(np.arange(0.0, 360.0, yaw_step_deg)):
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        o = grid.world_to_cells((scan.occupied_xy - scan.target_xy) @ R.T + p)[None] + \
            shifts[:, None]
        f = grid.world_to_cells((scan.free_xy - scan.target_xy) @ R.T + p)[None] + \
            shifts[:, None]
        oi = (o[..., 0] >= 0) & (o[..., 0] < h) & (o[..., 1] >= 0) & (o[..., 1] < w)
        fi = (f[..., 0] >= 0) & (f[..., 0] < h) & (f[..., 1] >= 0) & (f[..., 1] < w)
        orow, ocol = np.where(oi, o[..., 0], 0), np.where(oi, o[..., 1], 0)
        frow, fcol = np.where(fi, f[..., 0], 0), np.where(fi, f[..., 1], 0)
        score = ((near[orow, ocol] & oi).sum(1) - (clear[orow, ocol] & oi).sum(1)
                 - free_weight * (occ[frow, fcol] & fi).sum(1)).max()
        best = max(best, float(score))
    return best / len(scan.occupied_xy)


def bench_place_test(cfg, reps):
    from dgn_ros.core.goal_geometry import GoalScan, MapLayers, scan_fit

    rng = np.random.default_rng(3)
    grid = OccupancyGrid(0.1, (0.0, 0.0), (300, 300), cfg.grid)
    grid.mark_free(rng.uniform(0, 30, size=(60000, 2)))
    walls = [(x, y) for x in np.arange(0, 30, 0.1) for y in (0.05, 10.05, 20.05, 29.95)]
    grid.mark_obstacles(np.array(walls + [tuple(v) for v in rng.uniform(0, 30, (3000, 2))]))
    # a goal image's layout as the dev chairs have it: ~120 obstacle cells, 400 free
    ang = rng.uniform(-math.pi / 4, math.pi / 4, 520)
    rad = rng.uniform(0.5, 4.0, 520)
    pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    scan = GoalScan(pts[:120], pts[120:], np.array([1.0, 0.0]))
    layers = MapLayers(grid)
    p = (15.0, 15.0)
    assert abs(scan_fit(layers, scan, p) - _scan_fit_2d(grid, scan, p)) < 1e-9
    t_layers, t_fit, t_base = [], [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        layers = MapLayers(grid)
        t1 = time.perf_counter()
        scan_fit(layers, scan, p)
        t2 = time.perf_counter()
        _scan_fit_2d(grid, scan, p)
        t3 = time.perf_counter()
        t_layers.append(t1 - t0)
        t_fit.append(t2 - t1)
        t_base.append(t3 - t2)
    ratio = statistics.median(t_base) / statistics.median(t_fit)
    print("place test (goal image layout at one node, 300x300 map, 120 + 400 scan cells)")
    print(f"  MapLayers (once per map version): {stats(t_layers)}")
    print(f"  scan_fit: {stats(t_fit)}  | 2-D-indexed baseline: {stats(t_base)}  "
          f"(x{ratio:.1f} faster)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, no 10,000 nodes")
    args = ap.parse_args(argv)
    cfg = load_config()
    ekg = ExternalKnowledgeGraph.load()
    reps = 20 if args.quick else 100
    sizes = (10, 100, 1000) if args.quick else (10, 100, 1000, 10000)
    bench_decision(sizes, cfg, ekg, reps)
    bench_astar((200, 1000), reps, baseline=True)
    bench_memory(cfg, ekg, 500 if args.quick else 2000)
    bench_place_test(cfg, 10 if args.quick else 30)


if __name__ == "__main__":
    main()
