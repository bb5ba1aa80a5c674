"""Bag replay through DDS: 640x480 rgb8 + 16UC1 depth pairs from dgn-bag-play's player to
dgn-bag-record in another process. Prints pairs/s, loss and latency (median, p95), at real time
(30 Hz) and as fast as possible (the ceiling), with the shipped Fast DDS profile and, as the
baseline in the same run, with Fast DDS's built-in defaults. Asserts nothing about time.

    make bench-bags                 # or: .venv/bin/python benchmarks/bench_bags.py --pairs 150
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "test" / "tools"))

from dgn_ros.tools.ros_env import ros_environment  # noqa: E402

RGB = "/camera/camera/color/image_raw"
DEPTH = "/camera/camera/aligned_depth_to_color/image_raw"


def make_bag(path: Path, pairs: int) -> None:
    from bag_fixtures import camera_messages, write_bag

    msgs = [m for m in camera_messages(pairs) if m[0] in (RGB, DEPTH)]
    write_bag(path, msgs)


def play_child(bag: str, rate: float, out: str, lossless: bool) -> int:
    """Runs in its own process: plays the bag, writes publish wall times (ns) per topic."""
    import rclpy

    from dgn_ros.tools.bag_io import BagReader
    from dgn_ros.tools.bag_play import BagPlayer

    rclpy.init()
    node = rclpy.create_node("bench_player")
    times: dict[str, list[int]] = {RGB: [], DEPTH: []}
    reader = BagReader(bag)
    player = BagPlayer(node, reader, rate=rate, ack_each=lossless,
                       on_publish=lambda topic, i, ns: times[topic].append(ns))
    player.wait_for_subscribers(1, 20.0, lambda: rclpy.spin_once(node, timeout_sec=0.02))
    player.play_once()
    acked = player.wait_for_acks(10.0)
    Path(out).write_text(json.dumps({"times": times, "acked": acked}))
    node.destroy_node()
    rclpy.shutdown()
    return 0


def run_case(bag: Path, rate: float, profile: str | None, domain: int, work: Path,
             lossless: bool = False) -> dict:
    from dgn_ros.tools.bag_io import BagReader

    env = ros_environment(domain_id=domain, localhost_only=True,
                          fastdds_profile="default" if profile == "shipped" else None)
    if profile != "shipped":
        for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
            env.pop(var, None)
    tag = f"{profile}_{rate:g}_{int(lossless)}"
    rec_path = work / f"rec_{tag}"
    times_path = work / f"times_{tag}.json"
    bin_dir = Path(sys.prefix) / "lib" / "dgn_ros"
    rec = subprocess.Popen([str(bin_dir / "dgn-bag-record"), "-o", str(rec_path), RGB, DEPTH,
                            "--discovery-timeout", "30"], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    play = subprocess.run([sys.executable, __file__, "--play-child", str(bag), str(rate),
                           str(times_path), str(int(lossless))], env=env, capture_output=True,
                          text=True)
    if play.returncode != 0:
        rec.kill()
        raise SystemExit(f"player failed: {play.stderr[-2000:]}")
    time.sleep(0.5)  # let the last acknowledged samples reach the recorder's writer
    rec.send_signal(2)
    rec.wait(60)
    sent = json.loads(times_path.read_text())
    received: dict[str, list[int]] = {RGB: [], DEPTH: []}
    with BagReader(rec_path) as reader:
        for topic, stamp, _data in reader.messages():
            received[topic].append(stamp)
    n_sent = len(sent["times"][RGB])
    lat = []
    for topic in (RGB, DEPTH):
        for pub, got in zip(sent["times"][topic], received[topic]):
            lat.append((got - pub) / 1e6)
    pairs = min(len(received[RGB]), len(received[DEPTH]))
    span = (max(received[RGB][-1], received[DEPTH][-1]) - sent["times"][RGB][0]) / 1e9
    return {"profile": profile, "rate": rate, "lossless": lossless, "sent_pairs": n_sent, "received_pairs": pairs,
            "lost": 2 * n_sent - len(received[RGB]) - len(received[DEPTH]),
            "pairs_per_s": pairs / span if span > 0 else float("nan"),
            "latency_median_ms": float(np.median(lat)) if lat else float("nan"),
            "latency_p95_ms": float(np.percentile(lat, 95)) if lat else float("nan"),
            "acked": sent["acked"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--pairs", type=int, default=150, help="image pairs in the bag (30 Hz)")
    p.add_argument("--fast-rate", type=float, default=50.0,
                   help="playback factor of the ceiling run (50 = 1500 Hz requested)")
    p.add_argument("--domain-id", type=int, default=77)
    p.add_argument("--play-child", nargs=4, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.play_child:
        bag, rate, out, lossless = args.play_child
        return play_child(bag, float(rate), out, lossless == "1")
    with tempfile.TemporaryDirectory(prefix="dgn_bench_bags_") as tmp:
        work = Path(tmp)
        bag = work / "pairs"
        make_bag(bag, args.pairs)
        rows = []
        cases = [(1.0, False), (args.fast_rate, False), (args.fast_rate, True)]
        for profile in ("shipped", "builtin"):
            for rate, lossless in cases:
                rows.append(run_case(bag, rate, profile, args.domain_id, work, lossless))
                r = rows[-1]
                print(f"{r['profile']:8s} rate {r['rate']:5g} lossless {int(lossless)}: "
                      f"{r['received_pairs']}/"
                      f"{r['sent_pairs']} pairs, lost {r['lost']} msgs, "
                      f"{r['pairs_per_s']:7.1f} pairs/s, latency median "
                      f"{r['latency_median_ms']:6.2f} ms, p95 {r['latency_p95_ms']:7.2f} ms",
                      flush=True)
    print()
    print("| Fast DDS profile | playback | pairs/s | lost msgs | latency median ms | p95 ms |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        label = ("real time (30 Hz)" if r["rate"] == 1.0 else
                 f"x{r['rate']:g}, {'paced by acks' if r['lossless'] else 'keep-last 100'}")
        print(f"| {r['profile']} | {label} | {r['pairs_per_s']:.1f} | {r['lost']} | "
              f"{r['latency_median_ms']:.2f} | {r['latency_p95_ms']:.2f} |")
    base = {(r["rate"], r["lossless"]): r for r in rows if r["profile"] == "builtin"}
    for r in rows:
        if r["profile"] == "shipped" and (r["rate"], r["lossless"]) in base:
            b = base[(r["rate"], r["lossless"])]
            print(f"shipped/builtin at rate {r['rate']:g} lossless {int(r['lossless'])}: pairs/s x"
                  f"{r['pairs_per_s'] / b['pairs_per_s']:.2f}, median latency x"
                  f"{r['latency_median_ms'] / b['latency_median_ms']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
