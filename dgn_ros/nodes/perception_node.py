"""perception_node: RGB-D camera topics + TF (or odometry) → ``dgn/observations`` (Sec. III-A.1).

Colour, aligned depth and (ground-truth backend only) ``sim/instance_ids`` are synchronised by
stamp in small stamp-keyed buffers (``sync_tolerance_s``; 0 = exact). Each matched frame uses
the latest ``camera_info`` and the camera and base poses at its stamp
(:class:`dgn_ros.nodes.pose_source.RobotPoses`: by default the TF lookup ``map_frame →`` the
image's frame_id, waiting up to ``pose_wait_s`` for TF at or after the stamp; with
``pose_source: odom`` the odometry times the ``camera_*`` extrinsics). It then runs
:class:`dgn_ros.perception.pipeline.InstancePerception` and publishes an
``InstanceObservationArray`` in ``map_frame``.

Faults never stop the node. A frame with a wrong encoding, colour/depth size mismatch, missing
or mis-sized camera_info, depth with no valid pixel, no transform to its frame ("missing TF";
"missing pose" with odometry) or only transforms further than ``max_pose_age_s`` from its
stamp ("stale TF" / "stale pose") is skipped with one warning, reported as WARN on
/diagnostics. NaN/inf depth pixels are treated as invalid (like 0): such a
frame is still processed, from its valid pixels only (counted as ``frames_with_invalid_depth``).

Serves ``describe_goal_image``; the request's optional aligned depth (16UC1 mm or 32FC1 m, the
goal image's size) lets the goal choice prefer what is near and the object standing on a
surface (dgn_ros/perception/goal.py); the answer also names the goal image's other objects of
the vocabulary and their boxes (the context test). With the ground_truth backend the goal image
is segmented with ``sim/goal_instance_ids`` (latched by sim_node, same stamp as the goal image;
a request image with a zero stamp takes the latest goal ids).

    ros2 run dgn_ros perception_node --ros-args -p detector_backend:=nanodet \\
        -r camera/camera/color/image_raw:=/camera/color/image_raw
"""

from __future__ import annotations

import array
import json
import time
from collections import OrderedDict

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from dgn_ros.nodes.diagnostics import NodeDiagnostics
from dgn_ros.nodes.parameters import ParameterSpec, declare_parameters
from dgn_ros.nodes.pose_source import RobotPoses, pose_parameters
from dgn_ros.nodes.ros_conversions import (FrameError, array_to_image, color_to_rgb,
                                           depth_to_metres, image_to_array, intrinsics_matrix,
                                           pose_to_msg, stamp_to_ns)
from dgn_ros.nodes.runner import run_node
from dgn_ros.nodes.sim_node import COLOR_TOPIC, DEPTH_TOPIC, INFO_TOPIC

PARAMETERS = [
    ParameterSpec("config_file", "", "perception config YAML; empty: config/perception.yaml"),
    ParameterSpec("ekg_file", "", "EKG whose categories are the observation vocabulary and the "
                  "F_ext columns (as in ikg_node and decision_node); empty: config/ekg.json"),
    ParameterSpec("detector_backend", "", "overrides detector.backend of the config; empty: "
                  "the config's", choices=("", "nanodet", "yolov5", "yolov8", "ground_truth")),
    ParameterSpec("detector_model", "", "overrides detector.model (ONNX path); empty: config's"),
    ParameterSpec("detector_input_size", 0, "overrides detector.input_size (network input "
                  "side; the fetched NanoDet-m has 416 and 320); 0: the config's", minimum=0,
                  maximum=4096),
    ParameterSpec("keypoint_backend", "", "overrides keypoints.backend; empty: the config's",
                  choices=("", "xfeat", "orb", "akaze", "superpoint", "none")),
    ParameterSpec("reliability", "reliable", "QoS reliability of the camera subscriptions "
                  "(best_effort also matches reliable publishers)",
                  choices=("reliable", "best_effort")),
    ParameterSpec("sync_tolerance_s", 0.0, "largest colour/depth stamp difference that still "
                  "pairs them; 0: exact stamps", minimum=0.0, maximum=1.0),
    ParameterSpec("sync_buffer_size", 10, "frames kept per stream while waiting for a partner",
                  minimum=1, maximum=1000),
    ParameterSpec("pose_wait_s", 0.1, "wall seconds a synchronised frame waits for a pose "
                  "(TF or odometry) at or after its stamp, and for the first camera_info, "
                  "before the nearest older pose is used (or the frame skipped)",
                  minimum=0.0, maximum=5.0),
    *pose_parameters(max_pose_age_s=0.25),
]

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class StampBuffer:
    """The last few messages of one stream keyed by stamp (ns)."""

    def __init__(self, size: int):
        self.size = size
        self.items: OrderedDict[int, object] = OrderedDict()
        self.arrival: dict[int, float] = {}  # stamp -> time.monotonic() of arrival

    def add(self, stamp_ns: int, msg) -> None:
        self.items[stamp_ns] = msg
        self.arrival[stamp_ns] = time.monotonic()
        while len(self.items) > self.size:
            old, _ = self.items.popitem(last=False)
            self.arrival.pop(old, None)

    def nearest(self, stamp_ns: int, tolerance_ns: int):
        """(stamp, msg) closest to ``stamp_ns`` within the tolerance, or None."""
        if stamp_ns in self.items:
            return stamp_ns, self.items[stamp_ns]
        best = min(self.items, key=lambda s: abs(s - stamp_ns), default=None)
        if best is None or abs(best - stamp_ns) > tolerance_ns:
            return None
        return best, self.items[best]

    def drop_through(self, stamp_ns: int) -> None:
        for s in [s for s in self.items if s <= stamp_ns]:
            del self.items[s]
            self.arrival.pop(s, None)


class _FixedSegmentation:
    """A detector stand-in that always segments with one given instance-id image."""

    def __init__(self, detector, segmentation: np.ndarray):
        self.detector, self.segmentation, self.name = detector, segmentation, detector.name

    def detect(self, rgb, segmentation=None):
        return self.detector.detect(rgb, segmentation=self.segmentation)


class PerceptionNode(Node):
    def __init__(self):
        super().__init__("perception_node")
        from dgn_interfaces.msg import InstanceObservationArray
        from dgn_interfaces.srv import DescribeGoalImage
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import String

        from dgn_ros.nodes.ros_conversions import sensor_qos
        from dgn_ros.perception.backprojection import CameraIntrinsics
        from dgn_ros.perception.config import load_perception_config
        from dgn_ros.perception.pipeline import InstancePerception

        self.params = p = declare_parameters(self, PARAMETERS)
        overrides = {}
        if p["detector_backend"]:
            overrides["detector.backend"] = p["detector_backend"]
        if p["detector_model"]:
            overrides["detector.model"] = p["detector_model"]
        if p["detector_input_size"]:
            overrides["detector.input_size"] = p["detector_input_size"]
        if p["keypoint_backend"]:
            overrides["keypoints.backend"] = p["keypoint_backend"]
        self.config = load_perception_config(p["config_file"] or None, overrides)
        self.ground_truth = self.config.detector.backend == "ground_truth"
        from dgn_ros.core.ekg import ExternalKnowledgeGraph

        vocabulary = ExternalKnowledgeGraph.load(p["ekg_file"] or None).categories
        self.perception = InstancePerception.from_config(
            self.config, CameraIntrinsics.from_fov(640, 480, 90.0), vocabulary,
            id_to_category={})
        size = p["sync_buffer_size"]
        self.color = StampBuffer(size)
        self.depth = StampBuffer(size)
        self.ids = StampBuffer(size)
        self.camera_info = None
        self.labels: dict[int, str] | None = None
        self.goal_ids: dict[int, np.ndarray] = {}  # goal image stamp -> instance ids
        self.tolerance_ns = int(p["sync_tolerance_s"] * 1e9)
        self.diag = NodeDiagnostics(self)
        self.poses = RobotPoses(self, p, on_error=self.diag.problem,
                                on_update=self._on_pose, odom_qos=RELIABLE)
        self.diag.set("pose_source", p["pose_source"])
        self.diag.set("detector", self.config.detector.backend)
        self.diag.set("keypoints", self.config.keypoints.backend)

        qos = sensor_qos(p["reliability"])
        self.pub = self.create_publisher(InstanceObservationArray, "dgn/observations", RELIABLE)
        self.create_subscription(Image, COLOR_TOPIC, self.on_color, qos)
        self.create_subscription(Image, DEPTH_TOPIC, self.on_depth, qos)
        self.create_subscription(CameraInfo, INFO_TOPIC, self.on_info, qos)
        if self.ground_truth:
            self.create_subscription(Image, "sim/instance_ids", self.on_ids, qos)
            self.create_subscription(String, "sim/instance_labels", self.on_labels, LATCHED)
            self.create_subscription(Image, "sim/goal_instance_ids", self.on_goal_ids, LATCHED)
        self.create_service(DescribeGoalImage, "describe_goal_image", self.on_describe)
        self.create_timer(0.05, self._on_timer)
        self.get_logger().info(f"perception_node ready: detector {self.config.detector.backend}"
                               f", keypoints {self.config.keypoints.backend}")

    # -- inputs ---------------------------------------------------------------------------
    def on_color(self, msg) -> None:
        if len(self.color.items) >= self.color.size:
            self._report_unmatched(next(iter(self.color.items)))
        self.color.add(stamp_to_ns(msg.header.stamp), msg)
        self.try_frames()

    def _report_unmatched(self, stamp: int) -> None:
        """The oldest colour frame leaves the buffer without partner: say which is missing."""
        missing = []
        if self.depth.nearest(stamp, self.tolerance_ns) is None:
            missing.append(f"depth image ({DEPTH_TOPIC})")
        if self.ground_truth and self.ids.nearest(stamp, self.tolerance_ns) is None:
            missing.append("sim/instance_ids (the ground_truth backend needs sim_node's "
                           "publish_segmentation)")
        if missing:
            self.diag.problem(f"frame {stamp / 1e9:.3f} skipped: no {' and no '.join(missing)} "
                              f"with its stamp within sync_tolerance_s "
                              f"{self.params['sync_tolerance_s']:g}")

    def on_depth(self, msg) -> None:
        self.depth.add(stamp_to_ns(msg.header.stamp), msg)
        self.try_frames()

    def on_ids(self, msg) -> None:
        self.ids.add(stamp_to_ns(msg.header.stamp), msg)
        self.try_frames()

    def on_info(self, msg) -> None:
        first = self.camera_info is None
        self.camera_info = msg
        if first and self.color.items:
            self.try_frames()

    def _on_pose(self) -> None:
        if self.color.items:
            self.try_frames()

    def on_labels(self, msg) -> None:
        try:
            data = json.loads(msg.data)
            self.labels = {int(k): str(v) for k, v in data.items()}
        except (ValueError, AttributeError) as exc:
            self.diag.problem(f"sim/instance_labels: not a JSON object of id -> type ({exc})")
            return
        self.perception.detector.id_to_category = dict(self.labels)
        self.diag.set("instance_labels", len(self.labels))

    def on_goal_ids(self, msg) -> None:
        try:
            ids = image_to_array(msg, ("32SC1",), "sim/goal_instance_ids")
        except FrameError as exc:
            self.diag.problem(str(exc))
            return
        self.goal_ids = {stamp_to_ns(msg.header.stamp): ids}

    def _on_timer(self) -> None:
        if self.color.items:
            self.try_frames()

    # -- synchronisation ------------------------------------------------------------------
    def try_frames(self) -> None:
        """Process every colour frame whose partners (depth, ids) are there, oldest first."""
        for stamp in list(self.color.items):
            depth = self.depth.nearest(stamp, self.tolerance_ns)
            if depth is None:
                continue
            ids = None
            if self.ground_truth:
                ids = self.ids.nearest(stamp, self.tolerance_ns)
                if ids is None:
                    continue
            if self._inputs_may_come(stamp):
                break  # keep frame order: later frames wait behind this one
            color = self.color.items[stamp]
            self.color.drop_through(stamp)
            self.depth.drop_through(depth[0])
            if ids is not None:
                self.ids.drop_through(ids[0])
            self.process(stamp, color, depth[1], ids[1] if ids is not None else None)

    def _inputs_may_come(self, stamp: int) -> bool:
        """True while a pose at or after the frame, or the first camera_info, has not arrived
        yet but may (TF, odometry and camera_info travel on other topics and can be delivered
        after the images): wait up to ``pose_wait_s``."""
        frame = self.color.items[stamp].header.frame_id
        if self.camera_info is not None and self.poses.has_pose_after(stamp, frame):
            return False
        arrived = self.color.arrival.get(stamp, 0.0)
        return time.monotonic() - arrived < self.params["pose_wait_s"]

    # -- one frame ------------------------------------------------------------------------
    def process(self, stamp: int, color_msg, depth_msg, ids_msg) -> None:
        t0 = time.perf_counter()
        try:
            rgb = color_to_rgb(color_msg)
            depth = depth_to_metres(depth_msg, max_m=1e9)
            if depth.shape != rgb.shape[:2]:
                raise FrameError(f"depth image is {depth.shape[1]}x{depth.shape[0]} but the "
                                 f"colour image is {rgb.shape[1]}x{rgb.shape[0]}: depth must "
                                 "be aligned to colour")
            T_map_base, T_map_camera = self.poses.poses_at(stamp, color_msg.header.frame_id)
            if self.camera_info is None:
                raise FrameError("missing camera_info: none received yet on "
                                 f"{self.resolve_topic_name(INFO_TOPIC)}")
            h, w = depth.shape
            k = intrinsics_matrix(self.camera_info, w, h)
            non_finite = depth_msg.encoding == "32FC1" and not np.isfinite(
                image_to_array(depth_msg, None, "depth image")).all()
            no_depth = not (depth > 0).any()
            segmentation = None
            if ids_msg is not None:
                segmentation = image_to_array(ids_msg, ("32SC1",), "sim/instance_ids")
                if segmentation.shape != depth.shape:
                    raise FrameError(f"sim/instance_ids is {segmentation.shape[1]}x"
                                     f"{segmentation.shape[0]}, the colour image {w}x{h}")
                if self.labels is None:
                    raise FrameError("ground_truth backend: no sim/instance_labels received")
        except FrameError as exc:
            self.diag.problem(f"frame {stamp / 1e9:.3f} skipped: {exc}")
            return
        if non_finite:
            self.diag.count("frames_with_invalid_depth")
        from dgn_ros.perception.backprojection import CameraIntrinsics

        self.perception.intrinsics = CameraIntrinsics.from_k(k.reshape(-1), w, h)
        if no_depth:
            # Nothing can be placed in 3-D. The frame is skipped for perception (warning +
            # /diagnostics) but an empty observation array still goes out with the poses, so
            # that a consumer waiting for this frame (the decision loop) does not stall.
            self.diag.problem(f"frame {stamp / 1e9:.3f} skipped: depth image has no valid "
                              "pixel (all zero, NaN or inf)")
            self.pub.publish(self.to_message(color_msg, None, T_map_base, T_map_camera))
            return
        try:
            result = self.perception.process(rgb, depth, T_map_camera, stamp / 1e9, "32FC1",
                                             segmentation)
        except ValueError as exc:
            self.diag.problem(f"frame {stamp / 1e9:.3f} skipped: perception failed: {exc}")
            return
        self.pub.publish(self.to_message(color_msg, result, T_map_base, T_map_camera))
        self.diag.count("frames")
        self.diag.latency("frame", time.perf_counter() - t0)
        for key, ms in result.timings_ms.items():
            self.diag.latency(key, ms / 1e3)
        self.diag.set("last_observations", len(result.observations))

    def to_message(self, color_msg, result, T_map_base, T_map_camera):
        """The observation array of one frame; ``result`` None gives an empty array."""
        from dgn_interfaces.msg import InstanceObservation, InstanceObservationArray
        from geometry_msgs.msg import Point

        out = InstanceObservationArray()
        out.header.stamp = color_msg.header.stamp
        out.header.frame_id = self.params["map_frame"]
        out.robot_pose = pose_to_msg(T_map_base)
        out.camera_pose = pose_to_msg(T_map_camera)
        out.f_ext_categories = list(self.perception.categories)
        if result is None:  # a frame with nothing to report (see process)
            return out
        labels = {tuple(d.box_xyxy): d.label for d in result.detections}
        for i, obs in enumerate(result.observations):
            m = InstanceObservation()
            m.category = obs.category
            m.detector_label = "" if self.ground_truth else labels.get(tuple(obs.bbox), "")
            m.score = float(obs.score)
            m.bbox = [float(v) for v in obs.bbox]
            m.position = Point(x=float(obs.position[0]), y=float(obs.position[1]),
                               z=float(obs.position[2]))
            m.f_ext = [float(v) for v in result.fext[i]] if len(result.fext) else []
            kp = np.asarray(obs.keypoints, np.float32).reshape(-1)
            desc = np.asarray(obs.descriptors, np.float32)
            m.keypoints = array.array("f", kp.tobytes())
            m.descriptors = array.array("f", np.ascontiguousarray(desc).tobytes())
            m.descriptor_size = int(desc.shape[1]) if desc.ndim == 2 else 0
            m.stamp = color_msg.header.stamp  # every instance of the frame: the frame time
            m.instance_hint = int(obs.instance_hint)
            m.appearance = array.array(
                "f", np.ascontiguousarray(obs.appearance, np.float32).reshape(-1).tobytes())
            m.surround = array.array(
                "f", np.ascontiguousarray(obs.surround, np.float32).reshape(-1).tobytes())
            m.footprint = array.array(
                "f", np.ascontiguousarray(obs.footprint, np.float32).reshape(-1).tobytes())
            out.observations.append(m)
        return out

    # -- goal image ---------------------------------------------------------------------
    def on_describe(self, request, response):
        try:
            rgb = color_to_rgb(request.image, "goal image")
            goal_depth = None
            if len(request.depth.data):     # optional: empty when the goal has none
                goal_depth = depth_to_metres(request.depth, "goal depth image", max_m=1e9)
                if goal_depth.shape != rgb.shape[:2]:
                    raise FrameError(f"goal depth image is {goal_depth.shape[1]}x"
                                     f"{goal_depth.shape[0]}, the goal image "
                                     f"{rgb.shape[1]}x{rgb.shape[0]}")
        except FrameError as exc:
            response.success = False
            response.message = str(exc)
            self.diag.problem(f"describe_goal_image: {exc}")
            return response
        detector = self.perception.detector
        if self.ground_truth:
            stamp = stamp_to_ns(request.image.header.stamp)
            # an unstamped goal image (e.g. loaded from a file) takes the latest goal ids
            seg = self.goal_ids.get(stamp) if stamp else next(iter(self.goal_ids.values()),
                                                               None)
            if seg is None or seg.shape != rgb.shape[:2]:
                response.success = False
                response.message = ("ground_truth backend: no sim/goal_instance_ids with the "
                                    "goal image's stamp and size (load the episode first)")
                self.diag.problem(f"describe_goal_image: {response.message}")
                return response
            detector = _FixedSegmentation(detector, seg)
        saved = self.perception.detector
        self.perception.detector = detector
        try:
            goal = self.perception.describe_goal(rgb, goal_depth)
        except ValueError as exc:
            response.success = False
            response.message = f"describe_goal_image failed: {exc}"
            return response
        finally:
            self.perception.detector = saved
        if goal.category is None:
            response.success = False
            response.message = "no object of the vocabulary found in the goal image"
        else:
            response.success = True
            response.message = f"goal: {goal.category}"
            response.category = goal.category
            response.score = float(goal.detection.score)
            response.bbox = [float(v) for v in goal.detection.box_xyxy]
            response.appearance = array.array(
                "f", np.ascontiguousarray(goal.appearance, np.float32).tobytes())
            response.surround = array.array(
                "f", np.ascontiguousarray(goal.surround, np.float32).tobytes())
            response.context_categories = [c for c, _ in goal.context]
            response.context_boxes = array.array(
                "f", np.asarray([d.box_xyxy for _, d in goal.context], np.float32
                                ).reshape(-1).tobytes())
            mask = goal.detection.mask
            if mask is not None and mask.shape == rgb.shape[:2]:
                response.mask = array_to_image(np.asarray(mask, bool).astype(np.uint8) * 255,
                                               "mono8", request.image.header.stamp,
                                               request.image.header.frame_id)
        points = np.asarray(goal.keypoints, np.float32)
        descriptors = np.asarray(goal.descriptors, np.float32)
        response.keypoints = array.array("f", np.ascontiguousarray(points).tobytes())
        response.descriptors = array.array("f", np.ascontiguousarray(descriptors).tobytes())
        response.descriptor_size = int(descriptors.shape[1]) if descriptors.ndim == 2 else 0
        return response


def main(argv: list[str] | None = None) -> int:
    return run_node(PerceptionNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
