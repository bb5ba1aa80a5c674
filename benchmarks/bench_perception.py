"""Per-frame cost of perception at 640x480 on this machine (Table V of the paper, our numbers).

Runs the real TUM RGB-D office frames through detector, keypoints and back-projection +
association, each alone and as the full pipeline, for the detector backends (NanoDet-m at 416,
the default, and at 320; yolov3-tiny) and the keypoint backends, and prints median / p95 in ms, plus the
ratio of each detector to yolov3-tiny and of each keypoint backend to ORB (the simple
baselines), measured in the same process. Also counts the AI2-THOR renders in which each
detector finds a chair, a bed, a dining table (what made NanoDet-m the default).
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
from dgn_ros.perception.detectors import Detection, make_detector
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
    detectors = {  # name → (backend, threshold); yolov3-tiny is the baseline for the ratios
        "yolov5 (yolov3-tiny 416)": make_detector("yolov5", score_threshold=0.3,
                                                  threads=args.threads),
        "nanodet (NanoDet-m 416)": make_detector("nanodet", score_threshold=0.3,
                                                 threads=args.threads),
        "nanodet (NanoDet-m 320)": make_detector("nanodet", input_size=320,
                                                 score_threshold=0.3, threads=args.threads),
    }
    det_ms = {}
    for name, det in detectors.items():
        det_ms[name] = timed(lambda f, d=det: d.detect(f[0]), frames, args.repeats)
        base = np.median(det_ms["yolov5 (yolov3-tiny 416)"])
        print(f"detector {name:<25}: {stats(det_ms[name])}  "
              f"x{np.median(det_ms[name]) / base:.2f} of yolov3-tiny")
    thor = sorted((data_dir() / "frames" / "thor-render").glob("*/*_rgb.png"))
    targets = ("chair", "bed", "diningtable")
    for name, det in detectors.items():
        hits = {t: 0 for t in targets}
        for p in thor:
            labels = {d.label for d in det.detect(cv2.cvtColor(cv2.imread(str(p)),
                                                                 cv2.COLOR_BGR2RGB))}
            for t in targets:
                hits[t] += t in labels
        print(f"  {name:<25} THOR renders ({len(thor)} frames, score>=0.3) with "
              + ", ".join(f"{t}: {n}" for t, n in hits.items()))
    kp_ms = {}
    for name in ("orb", "akaze", "xfeat"):
        ext = make_keypoint_extractor(name, max_keypoints=2048, threads=args.threads)
        kp_ms[name] = timed(lambda f: ext.extract(f[0]), frames, args.repeats)
        print(f"keypoints {name:<24}: {stats(kp_ms[name])}  "
              f"x{np.median(kp_ms[name]) / np.median(kp_ms['orb']):.2f} of ORB")
    cfg = PerceptionConfig()
    cfg.depth.mm_scale = 0.0002
    pose = camera_pose_in_map(0, 0, 0, 1.2)
    for det_name, det in detectors.items():
        for kp_name in ("xfeat", "orb"):
            perc = InstancePerception(det, make_keypoint_extractor(kp_name,
                                                                   threads=args.threads),
                                      intr, cfg)
            parts: dict[str, list[float]] = {}
            # force the keypoint stage on every frame (the pipeline skips it with no detections)
            fallback = [Detection("chair", 0.5, (200.0, 150.0, 440.0, 330.0))]
            perc.detector = type("D", (), {"name": det.name, "detect": staticmethod(
                lambda rgb, segmentation=None, d=det: d.detect(rgb) or fallback)})()
            for _ in range(args.repeats):
                for rgb, depth in frames:
                    r = perc.process(rgb, depth, pose)
                    for k, v in r.timings_ms.items():
                        parts.setdefault(k, []).append(v)
            print(f"pipeline {det_name} + {kp_name}:")
            for k in ("detector", "keypoints", "backprojection", "association", "total"):
                print(f"  {k:<15}: {stats(parts[k])}")
            print(f"  total / 50 ms target: {np.median(parts['total']) / 50.0:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
