"""Per-step latency of the whole graph through DDS, and memory per node. Prints, asserts nothing.

    taskset -c 0,1 python benchmarks/bench_graph.py \
        [--detectors ground_truth,nanodet,nanodet@320,nanodet@320+xfeat]
        [--width 320 --height 240] [--episodes 3] [--max-steps 60]

For each perception backend: start ``launch_scripts/sim.yaml`` (separate processes, loopback
DDS, its own domain), load episodes drawn on a single-room house, send each as a
``navigate_to_image`` goal and measure, in this process, per step: the time from the arrival of
the colour image with stamp S to the arrival of the ``dgn/action`` with header stamp S (the
decision node stamps each action with the frame it decided on) - "image arrival to action
out": perception + IKG-free decision + two DDS hops. Median / p95 over all steps.
Baseline (same process, same episodes): the in-process harness's decision time per step
(``run_episode``: GT perception + Navigator.step, no DDS).
Memory: VmRSS of every node process (read from /proc) at the end of the run.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.prefix) / "lib" / "dgn_ros"


def rss_mib(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def wait_until(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise RuntimeError(f"{what} not met within {timeout} s")
        time.sleep(0.02)


def wait_future(future, timeout: float):
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise RuntimeError("no answer in time")
    return future.result()


def run_graph(detector: str, input_size: int, keypoints: str, episodes_file: Path, episodes,
              sim_params: Path, domain: int, max_steps: int
              ) -> tuple[list[float], dict[str, float], list[bool]]:
    import subprocess

    import rclpy
    from dgn_ros.tools.action_client import LockedActionClient
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    from dgn_interfaces.action import NavigateToImage
    from dgn_interfaces.msg import DiscreteAction
    from dgn_interfaces.srv import LoadEpisode
    from dgn_ros.nodes.ros_conversions import stamp_to_ns
    from dgn_ros.tools.ros_env import ros_environment

    env = ros_environment(domain_id=domain, localhost_only=True)
    tmp = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    proc = subprocess.Popen([str(BIN / "dgn-launch"), str(REPO / "launch_scripts" / "sim.yaml"),
                             f"detector:={detector}", f"keypoints:={keypoints}",
                             f"detector_input_size:={input_size}",
                             f"sim_params:={sim_params}",
                             f"ikg_save_file:={tmp / 'ikg.json'}"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            bufsize=1, start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: [lines.append(ln.rstrip()) for ln in proc.stdout],
                     daemon=True).start()
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        if key in env:
            os.environ[key] = env[key]
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_graph", context=ctx)
    ex = MultiThreadedExecutor(num_threads=3, context=ctx)
    ex.add_node(node)
    threading.Thread(target=ex.spin, daemon=True).start()
    image_t: dict[int, float] = {}
    latencies: dict[int, float] = {}
    rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

    def on_image(msg):
        image_t[stamp_to_ns(msg.header.stamp)] = time.perf_counter()

    def on_action(msg):
        t = image_t.get(stamp_to_ns(msg.header.stamp))
        if t is not None:
            latencies.setdefault(stamp_to_ns(msg.header.stamp),
                                 (time.perf_counter() - t) * 1000.0)

    node.create_subscription(Image, "camera/camera/color/image_raw", on_image, rel)
    node.create_subscription(DiscreteAction, "dgn/action", on_action, rel)
    successes = []
    try:
        wait_until(lambda: any("decision node ready" in ln for ln in lines) and
                   any("perception_node ready" in ln for ln in lines), 120, "graph ready")
        load = node.create_client(LoadEpisode, "sim/load_episode")
        action = LockedActionClient(node, NavigateToImage, "navigate_to_image")
        if not (load.wait_for_service(timeout_sec=60) and action.wait_for_server(timeout_sec=60)):
            raise RuntimeError("sim_node / decision_node services not found")
        # every consumer discovered: a frame sent before would be skipped ("missing
        # camera_info") and cost the decision node observation_wait_s
        wait_until(lambda: node.count_subscribers("camera/camera/color/image_raw") >= 2 and
                   node.count_subscribers("camera/camera/color/camera_info") >= 4 and
                   node.count_subscribers("/tf") >= 3 and
                   node.count_subscribers("dgn/observations") >= 2, 60, "graph connected")
        for i, ep in enumerate(episodes):
            resp = wait_future(load.call_async(LoadEpisode.Request(
                episodes_file=str(episodes_file), episode_index=i)), 60)
            if not resp.success:
                raise RuntimeError(resp.message)
            goal = NavigateToImage.Goal(goal_image=resp.goal_image, has_camera_info=True,
                                        camera_info=resp.goal_camera_info, max_steps=max_steps)
            handle = wait_future(action.send_goal_async(goal), 30)
            res = wait_future(handle.get_result_async(), 600).result
            successes.append(bool(res.success))
        pids = {m.group(1): int(m.group(2)) for m in
                (re.search(r"\[dgn-launch\] (\S+) started, pid (\d+)", ln) for ln in lines) if m}
        memory = {name: rss_mib(pid) for name, pid in pids.items()}
        for ln in lines:
            if re.search(r"\[dgn-launch\] \S+ (exited|respawned)", ln):
                print(f"      {ln.strip()}")
        skipped = [m for m in (re.search(r"\[perception_node\].*frame (\d+\.\d+) skipped: (.*)",
                                         ln) for ln in lines) if m]
        skipped_ns = {int(round(float(m.group(1)) * 1e9)) for m in skipped}
        if skipped:
            from collections import Counter

            why = Counter(m.group(2).split(":")[0] for m in skipped)
            print(f"      perception_node skipped {len(skipped_ns)} frames: " +
                  "; ".join(f"{n} x {reason}" for reason, n in why.most_common()))
    finally:
        ex.shutdown(timeout_sec=2)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        os.killpg(proc.pid, 2)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
    return latencies, skipped_ns, memory, successes


def main(argv=None) -> None:
    import yaml

    from dgn_ros.paths import data_dir
    from dgn_ros.sim.config import config_from_dict
    from dgn_ros.sim.episodes import save_episodes
    from dgn_ros.sim.evaluation import HouseJob, run_house

    p = argparse.ArgumentParser()
    p.add_argument("--detectors", default="ground_truth,nanodet,nanodet@320,nanodet@320+xfeat",
                   help="comma list of DETECTOR[@INPUT_SIZE][+KEYPOINTS] (input size default "
                        "config/perception.yaml's, keypoints default none, as "
                        "launch_scripts/sim.yaml)")
    p.add_argument("--houses", default=str(data_dir() / "houses" / "single-room.jsonl.gz"))
    p.add_argument("--house-index", type=int, default=1)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--max-steps", type=int, default=60)
    p.add_argument("--domain-id", type=int, default=90 + os.getpid() % 10)
    args = p.parse_args(argv)
    sim_cfg = {"simulator": {"width": args.width, "height": args.height},
               "episodes": {"episodes_per_house": args.episodes, "max_steps": args.max_steps}}
    out = run_house(HouseJob(args.houses, args.house_index, ["dgn"], config_from_dict(sim_cfg),
                             count=args.episodes))
    if out.skipped or not out.episodes:
        raise SystemExit(f"no episodes: {out.skipped}")
    base = [r.decision_ms_mean for r in out.results]
    tmp = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    episodes_file = tmp / "episodes.json"
    save_episodes(episodes_file, out.episodes)
    (tmp / "sim.yaml").write_text(yaml.safe_dump(sim_cfg))
    sim_params = tmp / "sim_node.yaml"
    sim_params.write_text(yaml.safe_dump({"/**/sim_node": {"ros__parameters": {
        "houses_file": args.houses, "config_file": str(tmp / "sim.yaml")}}}))
    print(f"graph per-step latency, image arrival -> action out, {args.width}x{args.height}, "
          f"{len(out.episodes)} episodes, <= {args.max_steps} steps, {os.cpu_count()} cores")
    steps_ms = [ms for r in out.results for ms in [r.decision_ms_mean] * max(r.steps, 1)]
    print(f"  baseline in-process harness (GT perception + Navigator.step, no DDS): mean of "
          f"episode means {np.mean(base):.1f} ms (per-step weighted {np.mean(steps_ms):.1f} ms), "
          f"p95 {np.max([r.decision_ms_p95 for r in out.results]):.1f} ms")
    for det in args.detectors.split(","):
        detector, _, keypoints = det.partition("+")
        detector, _, size = detector.partition("@")
        try:
            lat, skipped_ns, mem, succ = run_graph(detector, int(size or 0), keypoints or "none",
                                                   episodes_file, out.episodes, sim_params,
                                                   args.domain_id, args.max_steps)
        except RuntimeError as exc:
            print(f"  {det}: not measured ({exc})")
            continue
        if not lat:
            print(f"  {det}: no steps measured")
            continue
        a = np.asarray(list(lat.values()))
        kept = np.asarray([v for k, v in lat.items() if k not in skipped_ns] or [np.nan])
        med, p95 = float(np.median(a)), float(np.percentile(a, 95))
        print(f"  {det:>12}: {len(a)} steps, median {med:.1f} ms, p95 {p95:.1f} ms "
              f"(x{med / max(np.mean(base), 1e-9):.1f} the in-process baseline); "
              f"said Done {sum(succ)}/{len(succ)}")
        print("      RSS MiB: " + ", ".join(f"{k} {v:.0f}" for k, v in sorted(mem.items())
                                          if v is not None))
        if skipped_ns:
            print(f"      without the skipped frames (the decision node waits observation_wait_s "
                  f"for each): median {np.median(kept):.1f} ms, p95 {np.percentile(kept, 95):.1f}"
                  f" ms over {len(kept)} steps")


if __name__ == "__main__":
    main()
