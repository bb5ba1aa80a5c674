"""Simulator step time and evaluation throughput. Prints numbers, asserts nothing.

    taskset -c 0 python benchmarks/bench_sim.py [--houses FILE] [--width 320 --height 240]

- sim step = one discrete action + one full render (RGB + depth + instance ids), median / p95
  over a random walk in a few dev houses; baseline: one plain RGB render pass (MuJoCo alone).
- depth + instance ids from the one pass the simulator uses (``depth_and_segmentation``)
  against ``mujoco.Renderer``'s depth and segmentation modes, two passes, at the same poses.
- episodes per minute of the harness for the blind oracle, and for a random walk that renders
  every step (what a perceiving agent pays), single process.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dgn_ros.paths import data_dir
from dgn_ros.sim.agents import RandomWalkAgent
from dgn_ros.sim.config import config_from_dict
from dgn_ros.sim.evaluation import HouseJob, run_house
from dgn_ros.sim.house import AssetIndex, HouseError, load_houses
from dgn_ros.sim.simulator import ACTIONS, HouseSimulator, depth_and_segmentation


class SeeingRandomAgent(RandomWalkAgent):
    needs_frames = True


def main(argv=None) -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--houses", default=str(data_dir() / "houses" / "dev.jsonl.gz"))
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--n-houses", type=int, default=3)
    p.add_argument("--steps", type=int, default=150)
    args = p.parse_args(argv)
    cfg = config_from_dict({"simulator": {"width": args.width, "height": args.height},
                            "episodes": {"episodes_per_house": 2}})
    assets = AssetIndex.load()
    houses = [h for _, h in load_houses(args.houses, assets, indices=set(range(args.n_houses)))
              if not isinstance(h, HouseError)]
    step_ms, base_ms, build_s, one_ms, two_ms = [], [], [], [], []
    rng = np.random.default_rng(0)
    for house in houses:
        t = time.perf_counter()
        sim = HouseSimulator(house, cfg.simulator)
        build_s.append(time.perf_counter() - t)
        sim.reset()
        sim.render()  # warm-up: GL context
        renderer = sim._get_renderer()
        for _ in range(args.steps):
            t = time.perf_counter()
            renderer.update_scene(sim.data, camera=sim.scene.camera_id)
            renderer.render()
            base_ms.append((time.perf_counter() - t) * 1e3)
            t = time.perf_counter()
            sim.step(ACTIONS[int(rng.integers(5))])
            sim.render()
            step_ms.append((time.perf_counter() - t) * 1e3)
            renderer.update_scene(sim.data, camera=sim.scene.camera_id, scene_option=sim._option)
            t = time.perf_counter()
            depth_and_segmentation(renderer)
            one_ms.append((time.perf_counter() - t) * 1e3)
            t = time.perf_counter()
            sim._depth_and_segmentation_apart(renderer)
            two_ms.append((time.perf_counter() - t) * 1e3)
        sim.close()
    s, b = np.array(step_ms), np.array(base_ms)
    print(f"houses {len(houses)}, {args.width}x{args.height}, {len(s)} steps")
    print(f"scene build: median {np.median(build_s) * 1e3:.1f} ms")
    print(f"sim step (action + rgb/depth/seg): median {np.median(s):.2f} ms, "
          f"p95 {np.percentile(s, 95):.2f} ms")
    print(f"baseline rgb-only render:          median {np.median(b):.2f} ms, "
          f"p95 {np.percentile(b, 95):.2f} ms")
    print(f"ratio step / baseline (median): {np.median(s) / np.median(b):.2f}")
    one, two = np.array(one_ms), np.array(two_ms)
    print(f"depth + ids, one pass:  median {np.median(one):.2f} ms; mujoco.Renderer's two "
          f"modes: median {np.median(two):.2f} ms; ratio {np.median(one) / np.median(two):.2f}")

    from dgn_ros.sim import agents

    agents.register_agent("random-seeing", lambda ctx: SeeingRandomAgent(ctx.seed))
    for names in (["oracle"], ["random-seeing"]):
        t = time.perf_counter()
        n = 0
        for h in range(args.n_houses):
            out = run_house(HouseJob(args.houses, h, names, cfg, count=2))
            n += len(out.results)
        dt = time.perf_counter() - t
        print(f"{names[0]}: {n} episodes in {dt:.1f} s = {n / dt * 60:.1f} episodes/minute "
              f"(one process, incl. grid + episode generation)")


if __name__ == "__main__":
    main()
