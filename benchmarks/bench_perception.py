"""Per-frame cost of perception at 640x480 on this machine (Table V of the paper, our numbers).

Runs the real TUM RGB-D office frames through detector, keypoints and back-projection +
association, each alone and as the full pipeline, and prints median / p95 in ms, plus the
ratio of each keypoint backend to ORB (the simple baseline) measured in the same process.
Asserts nothing. Usage: python benchmarks/bench_perception.py [--repeats 3] [--threads 0]
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from dgn_ros.paths import data_dir
from dgn_ros.perception.backprojection import CameraIntrinsics, camera_pose_in_map
from dgn_ros.perception.config import PerceptionConfig
from dgn_ros.perception.detectors import make_detector
from dgn_ros.perception.keypoints import make_keypoint_extractor
from dgn_ros.perception.pipeline import InstancePerception


def stats(ms: list[float]) -> str:
    a = np.asarray(ms)
    return f"median {np.median(a):7.1f} ms  p95 {np.percentile(a, 95):7.1f} ms  (n={a.size})"


def timed(fn, frames, repeats: int) -> list[float]:
    fn(frames[0])  # warm-up
    out = []
    for _ in range(repeats):
        for f in frames:
            t = time.perf_counter()
            fn(f)
            out.append((time.perf_counter() - t) * 1e3)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0)
    args = ap.parse_args(argv)
    root = data_dir() / "frames" / "tum-office"
    frames = []
    for p in sorted((root / "rgb").glob("*.png")):
        dep = root / "depth" / p.name
        if dep.is_file():
            frames.append((cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB),
                           cv2.imread(str(dep), cv2.IMREAD_UNCHANGED)))
    print(f"{len(frames)} TUM office RGB-D frames, 640x480, repeats={args.repeats}, "
          f"onnxruntime threads={args.threads or 'all'}")
    intr = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
    det = make_detector("yolov5", score_threshold=0.08, threads=args.threads)
    print(f"detector yolov5 (yolov3-tiny 416) : {stats(timed(lambda f: det.detect(f[0]), frames, args.repeats))}")
    kp_ms = {}
    for name in ("orb", "akaze", "xfeat"):
        ext = make_keypoint_extractor(name, max_keypoints=2048, threads=args.threads)
        kp_ms[name] = timed(lambda f: ext.extract(f[0]), frames, args.repeats)
        print(f"keypoints {name:<24}: {stats(kp_ms[name])}  "
              f"x{np.median(kp_ms[name]) / np.median(kp_ms['orb']):.2f} of ORB")
    cfg = PerceptionConfig()
    cfg.depth.mm_scale = 0.0002
    pose = camera_pose_in_map(0, 0, 0, 1.2)
    for kp_name in ("xfeat", "orb"):
        perc = InstancePerception(det, make_keypoint_extractor(kp_name, threads=args.threads),
                                  intr, cfg)
        parts: dict[str, list[float]] = {}
        # force the keypoint stage on every frame (the pipeline skips it with no detections)
        orig = det.detect
        fake = lambda rgb, segmentation=None: orig(rgb) or [__import__(
            "dgn_ros.perception.detectors", fromlist=["Detection"]).Detection(
            "chair", 0.5, (200.0, 150.0, 440.0, 330.0))]
        perc.detector = type("D", (), {"name": "yolo+", "detect": staticmethod(fake)})()
        for _ in range(args.repeats):
            for rgb, depth in frames:
                r = perc.process(rgb, depth, pose)
                for k, v in r.timings_ms.items():
                    parts.setdefault(k, []).append(v)
        print(f"pipeline yolov5 + {kp_name}:")
        for k in ("detector", "keypoints", "backprojection", "association", "total"):
            print(f"  {k:<15}: {stats(parts[k])}")
        print(f"  total / 50 ms target: {np.median(parts['total']) / 50.0:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
