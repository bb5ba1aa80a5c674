"""dgn-replay-eval: rebuild the IKG from a recorded sim bag and score it against ground truth.

    dgn-replay-eval BAG [--backend ground_truth|nanodet|yolov5|yolov8] [--keypoints orb]
                        [--out report.json]

The bag holds what sim_node publishes (graph.md topic names): the colour and aligned depth
images, camera_info, the poses (``/tf`` + ``/tf_static``, or ``odom``), and the simulator's
ground truth ``sim/instance_ids`` (32SC1, same stamp as the colour image) with
``sim/instance_labels`` (latched JSON {id: type}); the optional ``sim/episode`` marks episode
boundaries (without it a changed label map does). Every frame is run in-process through the
same code as the nodes: the perception pipeline (:class:`InstancePerception`, as
perception_node) and :class:`IkgMapper` (as ikg_node). The camera pose is, as in
perception_node, the TF lookup ``--map-frame →`` the image's frame_id at its stamp (the
recorded tree in a :class:`TransformBuffer`; ``--pose-source auto`` takes TF when the bag has
``/tf`` and ``/tf_static``), or the nearest odometry pose composed with the camera extrinsics
(``--camera-height-m``, ``--camera-pitch-deg``, ``--camera-forward-m``). A frame with no pose
within ``--max-pose-age-s`` is skipped and counted (``frames_without_pose``).

Scoring, per episode and in total:

* *visible ground truth*: instances whose id covers at least ``--min-pixels`` pixels of an
  instance-id image in some frame (default: the ground_truth detector's ``min_mask_pixels``),
  with a type in the EKG vocabulary;
* each fused observation votes for a ground-truth id: its ``instance_hint`` (the ground-truth
  detector sets it) or else the most frequent instance id inside the central half of its box;
* an IKG node is a *true positive* when its majority vote is a visible instance of the same
  category that no node with more votes already claimed (a second node of the same instance
  is a duplicate, i.e. a false positive);
* recall = matched visible instances / visible instances; precision = true positives / nodes.

When the bag also carries ``dgn/ikg`` snapshots (a recorded live run), the last snapshot of each
episode is compared with the rebuilt graph: a recorded node is reproduced when a rebuilt node
of the same category lies within ``--position-tolerance-m``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from dgn_ros.tools.cli import ToolError, run_tool

PROG = "dgn-replay-eval"
COLOR_TOPIC = "/camera/camera/color/image_raw"
DEPTH_TOPIC = "/camera/camera/aligned_depth_to_color/image_raw"
INFO_TOPIC = "/camera/camera/color/camera_info"
ODOM_TOPIC = "/odom"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
IDS_TOPIC = "/sim/instance_ids"
LABELS_TOPIC = "/sim/instance_labels"
EPISODE_TOPIC = "/sim/episode"
IKG_TOPIC = "/dgn/ikg"


@dataclass
class EpisodeScore:
    """The scores of one episode (or of all, in ``total``)."""

    episode: str
    frames: int = 0
    frames_without_pose: int = 0
    visible_instances: int = 0
    ikg_nodes: int = 0
    true_positives: int = 0
    matched_instances: int = 0
    duplicates: int = 0
    wrong_category: int = 0
    unassigned: int = 0
    recorded_nodes: int | None = None
    recorded_reproduced: int | None = None
    missed: list[str] = field(default_factory=list)
    nodes: list[dict] = field(default_factory=list)   # id, category, position, gt (or -1)

    @property
    def recall(self) -> float:
        return self.matched_instances / self.visible_instances if self.visible_instances else 0.0

    @property
    def precision(self) -> float:
        return self.true_positives / self.ikg_nodes if self.ikg_nodes else 0.0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.update(recall=self.recall, precision=self.precision)
        return d


class _Episode:
    """Replay state of one episode: perception, IKG, votes and the ground truth seen."""

    def __init__(self, name: str, labels: dict[int, str], mapper):
        self.name = name
        self.labels = labels
        self.mapper = mapper
        self.votes: dict[int, Counter] = defaultdict(Counter)
        self.visible: set[int] = set()
        self.frames = 0
        self.frames_without_pose = 0
        self.perception = None
        self.perception_key = None
        self.recorded = None


def _parse_args(argv):
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("bag", help="bag folder recorded from the sim graph")
    p.add_argument("--backend", default="ground_truth",
                   choices=("ground_truth", "nanodet", "yolov5", "yolov8"),
                   help="detector backend (default ground_truth: the recorded segmentation)")
    p.add_argument("--keypoints", default=None,
                   help="keypoint backend override (orb, akaze, xfeat, superpoint); default: "
                        "config/perception.yaml")
    p.add_argument("--perception-config", default=None, help="perception YAML (default shipped)")
    p.add_argument("--config", default=None, help="DGN config YAML (default config/dgn.yaml)")
    p.add_argument("--ekg", default=None, help="EKG file (vocabulary); default the config's")
    p.add_argument("--pose-source", default="auto", choices=("auto", "tf", "odom"),
                   help="camera poses from the recorded TF tree or from odometry + extrinsics "
                        "(auto: tf when the bag has /tf and /tf_static)")
    p.add_argument("--map-frame", default="map", help="TF: fixed frame (default map)")
    p.add_argument("--base-frame", default="base_link", help="TF: base frame")
    p.add_argument("--max-pose-age-s", type=float, default=0.25,
                   help="largest gap between a frame and its nearest pose sample")
    p.add_argument("--camera-height-m", type=float, default=0.9, help="odom only")
    p.add_argument("--camera-pitch-deg", type=float, default=0.0, help="odom only")
    p.add_argument("--camera-forward-m", type=float, default=0.0, help="odom only")
    p.add_argument("--min-pixels", type=int, default=None,
                   help="pixels an instance needs in one frame to count as visible (default: "
                        "the ground_truth detector's min_mask_pixels, so that what the "
                        "perception may report is what the score expects)")
    p.add_argument("--position-tolerance-m", type=float, default=0.3,
                   help="recorded-vs-rebuilt IKG node distance tolerance")
    p.add_argument("--namespace", default="",
                   help="namespace the graph was recorded under (e.g. robot1)")
    p.add_argument("--out", default=None, help="write the report as JSON here")
    return p.parse_args(argv)


def _episode_key(msg) -> str:
    data = getattr(msg, "data", None)
    return str(data) if data is not None else str(msg)


def _hint_from_ids(ob, ids_img: np.ndarray) -> int:
    x0, y0, x1, y1 = ob.bbox
    cx, cy, hw, hh = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 4, (y1 - y0) / 4
    h, w = ids_img.shape
    r0, r1 = int(max(cy - hh, 0)), int(min(cy + hh + 1, h))
    c0, c1 = int(max(cx - hw, 0)), int(min(cx + hw + 1, w))
    patch = ids_img[r0:r1, c0:c1]
    patch = patch[patch >= 0]
    if patch.size == 0:
        return -1
    vals, counts = np.unique(patch, return_counts=True)
    return int(vals[np.argmax(counts)])


class ReplayEvaluation:
    """Drives the replay; :meth:`run` returns the per-episode scores and the total."""

    def __init__(self, args):
        from dgn_ros.nodes.ikg_node import load_mapper
        from dgn_ros.perception.config import load_perception_config

        self.args = args
        self._load_mapper = lambda: load_mapper(args.config or "", args.ekg or "")
        overrides: dict[str, Any] = {"detector.backend": args.backend}
        if args.keypoints:
            overrides["keypoints.backend"] = args.keypoints
        self.pcfg = load_perception_config(args.perception_config, overrides=overrides)
        # an instance counts as visible from what the detector may report: a node of one the
        # score called invisible would count as a false positive
        self.min_pixels = (self.pcfg.detector.min_mask_pixels if args.min_pixels is None
                           else args.min_pixels)
        from dgn_ros.nodes.ros_conversions import base_to_optical

        self.T_base_camera = base_to_optical(args.camera_height_m, args.camera_pitch_deg,
                                             args.camera_forward_m)
        self.scores: list[EpisodeScore] = []
        self.pose_source = args.pose_source

    # ---- frame handling -----------------------------------------------------------------

    def _perception(self, ep: _Episode, info) -> Any:
        from dgn_ros.perception.backprojection import CameraIntrinsics
        from dgn_ros.perception.pipeline import InstancePerception

        key = (tuple(info.k), int(info.width), int(info.height))
        if ep.perception is None or ep.perception_key != key:
            intr = CameraIntrinsics.from_k(list(info.k), int(info.width), int(info.height))
            ep.perception = InstancePerception.from_config(
                self.pcfg, intr, ep.mapper.categories, id_to_category=ep.labels)
            ep.perception_key = key
        return ep.perception

    def _poses(self, frame: dict, odom_poses: list, tf) -> tuple[np.ndarray, np.ndarray] | None:
        """(T_map_base, T_map_camera) of the frame, None when no pose is near enough."""
        from dgn_ros.core.transform_buffer import TransformError
        from dgn_ros.nodes.ros_conversions import pose_matrix

        st, tol = frame["stamp"], int(self.args.max_pose_age_s * 1e9)
        if tf is not None:
            camera = frame["color"].header.frame_id
            try:
                return (tf.lookup(self.args.map_frame, self.args.base_frame, st, tol),
                        tf.lookup(self.args.map_frame, camera, st, tol))
            except TransformError:
                return None
        if not odom_poses:
            return None
        s, odom = min(odom_poses, key=lambda o: abs(o[0] - st))
        if abs(s - st) > tol:
            return None
        T_map_base = pose_matrix(odom.position, odom.orientation)
        return T_map_base, T_map_base @ self.T_base_camera

    def _process(self, ep: _Episode, frame: dict, info, odom_poses: list, tf=None) -> None:
        from dgn_ros.nodes.ros_conversions import color_to_rgb, depth_to_metres, intrinsics_matrix

        rgb = color_to_rgb(frame["color"])
        depth = depth_to_metres(frame["depth"])
        ids_img = frame["ids"]
        if depth.shape != rgb.shape[:2] or ids_img.shape != rgb.shape[:2]:
            raise ToolError(f"frame at {frame['stamp']} ns: colour {rgb.shape[:2]}, depth "
                            f"{depth.shape}, instance ids {ids_img.shape} differ in size")
        K = intrinsics_matrix(info, rgb.shape[1], rgb.shape[0])
        poses = self._poses(frame, odom_poses, tf)
        if poses is None:
            ep.frames_without_pose += 1
            return
        T_map_base, T = poses
        ids, counts = np.unique(ids_img[ids_img >= 0], return_counts=True)
        known = set(ep.mapper.categories)
        for i, c in zip(ids, counts):
            label = ep.labels.get(int(i))
            if c >= self.min_pixels and label in known:
                ep.visible.add(int(i))
        perc = self._perception(ep, info)
        res = perc.process(rgb, depth, T, frame["stamp"] * 1e-9, depth_encoding="32FC1",
                           segmentation=ids_img)
        ep.mapper.integrate_depth(depth, K, T)
        node_ids = ep.mapper.add(res.observations, (T_map_base[0, 3], T_map_base[1, 3]),
                                 frame["stamp"] * 1e-9)
        for ob, nid in zip(res.observations, node_ids):
            if nid is None:
                continue
            hint = ob.instance_hint if ob.instance_hint >= 0 else _hint_from_ids(ob, ids_img)
            ep.votes[nid][hint] += 1
        ep.frames += 1

    # ---- scoring ------------------------------------------------------------------------

    def _score(self, ep: _Episode) -> EpisodeScore:
        ikg = ep.mapper.ikg
        s = EpisodeScore(ep.name, frames=ep.frames, visible_instances=len(ep.visible),
                         ikg_nodes=len(ikg), frames_without_pose=ep.frames_without_pose)
        ranked = sorted(ikg.node_ids, key=lambda n: -sum(ep.votes[n].values()))
        claimed: set[int] = set()
        for nid in ranked:
            votes = Counter({h: v for h, v in ep.votes[nid].items() if h >= 0})
            gt = votes.most_common(1)[0][0] if votes else -1
            s.nodes.append({"id": int(nid), "category": ikg.node(nid)["category"],
                            "position": [float(v) for v in ikg.node(nid)["position"]],
                            "sigma": int(ikg.node(nid)["sigma"]), "gt": int(gt)})
            if not votes:
                s.unassigned += 1
                continue
            if gt not in ep.visible or ep.labels.get(gt) != ikg.node(nid)["category"]:
                s.wrong_category += 1
            elif gt in claimed:
                s.duplicates += 1
            else:
                claimed.add(gt)
                s.true_positives += 1
        s.matched_instances = len(claimed)
        s.missed = sorted(f"{ep.labels.get(i)}#{i}" for i in ep.visible - claimed)
        if ep.recorded is not None:
            s.recorded_nodes = len(ep.recorded.nodes)
            s.recorded_reproduced = 0
            tol = self.args.position_tolerance_m
            for n in ep.recorded.nodes:
                p = np.array([n.position.x, n.position.y, n.position.z])
                if any(np.linalg.norm(ikg.node(m)["position"] - p) <= tol
                       for m in ikg.nodes_of(n.category)):
                    s.recorded_reproduced += 1
        return s

    # ---- the bag ------------------------------------------------------------------------

    def run(self) -> list[EpisodeScore]:
        from rclpy.serialization import deserialize_message

        from dgn_ros.nodes.ros_conversions import image_to_array, stamp_to_ns
        from dgn_ros.nodes.tf_io import store_transforms
        from dgn_ros.tools.bag_io import BagReader

        ns = "/" + self.args.namespace.strip("/") if self.args.namespace.strip("/") else ""
        COLOR, DEPTH, INFO, ODOM, IDS, LABELS, EPISODE, IKG = (
            ns + t for t in (COLOR_TOPIC, DEPTH_TOPIC, INFO_TOPIC, ODOM_TOPIC, IDS_TOPIC,
                             LABELS_TOPIC, EPISODE_TOPIC, IKG_TOPIC))
        with BagReader(self.args.bag) as reader:
            topics = {i.name for i in reader.topic_infos()}
            source = self.args.pose_source
            if source == "auto":
                source = "tf" if {TF_TOPIC, TF_STATIC_TOPIC} <= topics else "odom"
            self.pose_source = source
            poses_needed = [TF_TOPIC, TF_STATIC_TOPIC] if source == "tf" else [ODOM]
            need = [COLOR, DEPTH, INFO, *poses_needed, IDS, LABELS]
            missing = [t for t in need if t not in topics]
            if missing:
                raise ToolError(f"bag {self.args.bag}: no topic {', '.join(missing)} (a sim "
                                f"recording with ground truth is needed; it has "
                                f"{', '.join(sorted(topics))})")
            classes = reader.message_classes()
            use_episode = EPISODE in topics
            ep: _Episode | None = None
            episode_name, labels, info = "episode 0", None, None
            odom_poses: list = []
            tf = None
            if source == "tf":
                from dgn_ros.core.transform_buffer import TransformBuffer

                tf = TransformBuffer(cache_s=max(10.0, 2 * self.args.max_pose_age_s))
            pending: dict[int, dict] = {}

            def flush(before_ns: int | None) -> None:
                for st in sorted(pending):
                    if before_ns is not None and st >= before_ns:
                        break
                    fr = pending.pop(st)
                    if ep is None or info is None or not all(
                            k in fr for k in ("color", "depth", "ids")):
                        continue    # an incomplete frame (start of the bag): skipped
                    self._process(ep, fr, info, odom_poses, tf)

            def new_episode(name: str) -> None:
                nonlocal ep
                flush(None)
                if ep is not None and ep.frames:
                    self.scores.append(self._score(ep))
                ep = _Episode(name, labels or {}, self._load_mapper())

            for topic, _, data in reader.messages():
                if topic not in classes or topic not in (*need, EPISODE, IKG):
                    continue
                msg = deserialize_message(data, classes[topic])
                if topic == LABELS:
                    try:
                        raw = json.loads(msg.data)
                        new = {int(k): str(v) for k, v in raw.items()}
                    except (ValueError, AttributeError, TypeError) as exc:
                        raise ToolError(f"bag {self.args.bag}: {LABELS} is not a JSON "
                                        f"object of id -> type ({exc})") from None
                    if new != labels:
                        labels = new
                        if not use_episode or ep is None:
                            new_episode(episode_name if ep is None else
                                        f"episode {len(self.scores) + 1}")
                        else:
                            ep.labels = labels
                            ep.perception = None
                elif topic == EPISODE:
                    episode_name = _episode_key(msg)
                    new_episode(episode_name)
                elif topic == INFO:
                    info = msg
                elif topic == ODOM:
                    odom_poses.append((stamp_to_ns(msg.header.stamp), msg.pose.pose))
                    del odom_poses[:-50]
                elif topic in (TF_TOPIC, TF_STATIC_TOPIC):
                    refused = store_transforms(tf, msg, static=topic == TF_STATIC_TOPIC)
                    if refused:
                        raise ToolError(f"bag {self.args.bag}: {refused[0]}")
                elif topic == IKG:
                    if ep is not None:
                        ep.recorded = msg
                else:
                    st = stamp_to_ns(msg.header.stamp)
                    if topic == COLOR:
                        flush(st)
                        pending.setdefault(st, {"stamp": st})["color"] = msg
                    elif topic == DEPTH:
                        pending.setdefault(st, {"stamp": st})["depth"] = msg
                    else:
                        pending.setdefault(st, {"stamp": st})["ids"] = image_to_array(
                            msg, ("32SC1",), IDS)
            flush(None)
            if ep is not None and ep.frames:
                self.scores.append(self._score(ep))
        if not self.scores:
            raise ToolError(f"bag {self.args.bag}: no complete frame (colour + depth + "
                            f"instance ids + camera_info + a {source} pose after the labels)")
        return self.scores


def total(scores: list[EpisodeScore]) -> EpisodeScore:
    t = EpisodeScore("total")
    for s in scores:
        for k in ("frames", "frames_without_pose", "visible_instances", "ikg_nodes",
                  "true_positives", "matched_instances", "duplicates", "wrong_category",
                  "unassigned"):
            setattr(t, k, getattr(t, k) + getattr(s, k))
        if s.recorded_nodes is not None:
            t.recorded_nodes = (t.recorded_nodes or 0) + s.recorded_nodes
            t.recorded_reproduced = (t.recorded_reproduced or 0) + s.recorded_reproduced
        t.missed += [f"{s.episode}: {m}" for m in s.missed]
        t.nodes += [{**n, "episode": s.episode} for n in s.nodes]
    return t


def format_table(scores: list[EpisodeScore]) -> str:
    rows = [*scores, total(scores)]
    head = f"{'episode':<24} {'frames':>6} {'visible':>7} {'nodes':>5} {'TP':>4} " \
           f"{'dup':>4} {'recall':>7} {'precision':>9}  recorded"
    lines = [head, "-" * len(head)]
    for s in rows:
        rec = "-" if s.recorded_nodes is None else f"{s.recorded_reproduced}/{s.recorded_nodes}"
        lines.append(f"{s.episode[:24]:<24} {s.frames:>6} {s.visible_instances:>7} "
                     f"{s.ikg_nodes:>5} {s.true_positives:>4} {s.duplicates:>4} "
                     f"{s.recall:>7.3f} {s.precision:>9.3f}  {rec}")
    return "\n".join(lines)


def _main(argv) -> int:
    args = _parse_args(argv)
    replay = ReplayEvaluation(args)
    scores = replay.run()
    print(format_table(scores), flush=True)
    print(f"camera poses from {replay.pose_source}", flush=True)
    if args.out:
        from dgn_ros.core.atomic_io import write_json_atomic

        write_json_atomic(args.out, {"bag": str(args.bag), "backend": args.backend,
                                     "pose_source": replay.pose_source,
                                     "episodes": [s.to_dict() for s in scores],
                                     "total": total(scores).to_dict()})
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_tool(PROG, lambda: _main(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    raise SystemExit(main())
