"""ikg_node: the Internal Knowledge Graph (Sec. III-A.2) as a ROS node.

Subscribes ``dgn/observations`` (dgn_interfaces/InstanceObservationArray) and fuses every frame
into :class:`dgn_ros.core.ikg.InternalKnowledgeGraph`; publishes the whole graph as
``dgn/ikg`` (IkgSnapshot, reliable + transient_local depth 1) after every update and RViz
markers on ``dgn/ikg_markers`` (throttled by ``marker_period_s``).

Reachability (Eq. 3) needs an occupancy grid. The node builds its own
:class:`dgn_ros.core.occupancy.OccupancyGrid` from the aligned depth image and camera_info,
placed with the *camera pose carried by the observation array of the same stamp* (the pose
perception used, so no odometry/extrinsics are duplicated here). A depth frame without a
matching observation array is kept in a short buffer and dropped when it ages out; an
observation array without a matching depth frame is fused with the grid as it is (edges then
see only the obstacles integrated so far; with no grid at all the obstacle fraction is 0).

Persistence: the graph is saved atomically to ``save_file`` every ``save_period_s`` (0: after
every update), on ``ikg/save`` and on shutdown; on start it resumes from ``save_file`` when it
exists (``resume``). A damaged file stops the node with one error line (exit code 2) instead
of silently starting empty. ``ikg/reset`` clears the graph for a new episode. ``ikg/get``
(dgn_interfaces/GetIkg) answers the whole graph in the file format, descriptors and colour
histograms included (decision_node starts a goal from it when the robot keeps its map).

    ros2 run dgn_ros ikg_node --ros-args -p save_file:=/tmp/ikg.json
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
import zlib
from collections import OrderedDict
from pathlib import Path

import numpy as np
from rclpy.node import Node

from dgn_ros.core.atomic_io import write_json_atomic
from dgn_ros.core.config import DGNConfig, load_config
from dgn_ros.core.ekg import ExternalKnowledgeGraph
from dgn_ros.core.ikg import IKGFormatError, InternalKnowledgeGraph
from dgn_ros.core.matching import MutualNearestNeighbourMatcher
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.core.occupancy import OccupancyGrid
from dgn_ros.core.vocabulary import coco_to_thor
from dgn_ros.nodes.parameters import ParameterSpec, declare_parameters
from dgn_ros.nodes.ros_conversions import footprint_from_msg
from dgn_ros.nodes.runner import run_node

DEFAULT_SAVE_FILE = "~/.ros/dgn/ikg.json"

PARAMETERS = [
    ParameterSpec("config_file", "", "DGN config (ikg/grid/matching sections); empty: "
                  "the shipped config/dgn.yaml"),
    ParameterSpec("ekg_file", "", "EKG whose categories are the F_ext vocabulary; empty: the "
                  "config's ekg.path"),
    ParameterSpec("frame_id", "map", "frame of the snapshot and marker positions"),
    ParameterSpec("save_file", DEFAULT_SAVE_FILE, "IKG JSON saved periodically and on "
                  "shutdown; empty disables saving and resuming"),
    ParameterSpec("save_period_s", 5.0, "seconds between periodic saves; 0 saves after every "
                  "update", minimum=0.0, maximum=3600.0),
    ParameterSpec("resume", True, "load save_file at start when it exists"),
    ParameterSpec("marker_period_s", 1.0, "minimum seconds between MarkerArray messages",
                  minimum=0.05, maximum=60.0),
    ParameterSpec("use_depth_grid", True, "build an occupancy grid from the aligned depth "
                  "image for the obstacle term of Eq. 3"),
    ParameterSpec("depth_buffer", 30, "depth frames kept while waiting for the observations of "
                  "the same stamp", minimum=1, maximum=1000),
    ParameterSpec("sensor_reliability", "best_effort", "QoS reliability of the depth and "
                  "camera_info subscriptions", choices=("best_effort", "reliable")),
]


class IkgMapper:
    """IKG + occupancy grid + revision + persistence, without ROS (used by the node and by
    dgn-replay-eval so that both build the graph with the same code)."""

    def __init__(self, config: DGNConfig, categories: list[str]):
        self.cfg = config
        self.categories = list(categories)
        self.matcher = MutualNearestNeighbourMatcher(config.matching.ratio)
        self.ikg = InternalKnowledgeGraph(self.categories, config.ikg, self.matcher)
        self.grid: OccupancyGrid | None = None
        self.revision = 0
        self._known = frozenset(self.categories)

    def reset(self) -> None:
        self.ikg = InternalKnowledgeGraph(self.categories, self.cfg.ikg, self.matcher)
        self.grid = None
        self.revision += 1

    def integrate_depth(self, depth_m: np.ndarray, K: np.ndarray,
                        T_map_camera: np.ndarray) -> None:
        T = np.asarray(T_map_camera, dtype=np.float64)
        if self.grid is None:
            self.grid = OccupancyGrid.around(float(T[0, 3]), float(T[1, 3]), self.cfg.grid)
        self.grid.integrate_depth(depth_m, K, T)

    def add(self, observations: list[InstanceObservation], robot_xy=None,
            stamp: float | None = None) -> list[int]:
        """Fuse one frame (categories mapped to the EKG vocabulary like the Navigator does);
        returns the node id per kept observation (None for dropped ones)."""
        kept, index = [], []
        for k, ob in enumerate(observations):
            cat = coco_to_thor(ob.category, self._known)
            if cat is None:
                continue
            if cat != ob.category:
                ob = dataclasses.replace(ob, category=cat)
            kept.append(ob)
            index.append(k)
        ids = self.ikg.add_observations(kept, self.grid, robot_xy, stamp)
        out: list[int | None] = [None] * len(observations)
        for k, nid in zip(index, ids):
            out[k] = nid
        self.revision += 1
        return out

    # ---- files --------------------------------------------------------------------------

    def save(self, path: str | os.PathLike) -> Path:
        """Atomic save in the IKG file format, plus the snapshot revision (ignored by
        InternalKnowledgeGraph.load, used here so that revisions keep increasing)."""
        data = self.ikg.to_dict()
        data["revision"] = int(self.revision)
        write_json_atomic(path, data)
        return Path(path)

    def resume(self, path: str | os.PathLike) -> None:
        where = str(path)
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as exc:
            raise IKGFormatError(f"{where}: cannot read the saved IKG ({exc})") from exc
        except json.JSONDecodeError as exc:
            raise IKGFormatError(f"{where}: saved IKG is not valid JSON (damaged file?): "
                                 f"{exc}; remove it or set resume:=false") from exc
        ikg = InternalKnowledgeGraph.from_dict(data, self.cfg.ikg, self.matcher, where=where)
        if ikg.categories != self.categories:
            raise IKGFormatError(f"{where}: saved IKG has {len(ikg.categories)} categories "
                                 f"that differ from the EKG vocabulary ({len(self.categories)})")
        self.ikg = ikg
        rev = data.get("revision", 0)
        self.revision = int(rev) if isinstance(rev, int) else 0


def observation_from_msg(m, stamp_s: float) -> InstanceObservation:
    """dgn_interfaces/InstanceObservation -> core InstanceObservation."""
    kp = np.asarray(m.keypoints, dtype=np.float32).reshape(-1, 2)
    d = int(m.descriptor_size)
    de = np.asarray(m.descriptors, dtype=np.float32)
    de = de.reshape(-1, d) if d > 0 else np.zeros((0, 0), np.float32)
    st = m.stamp.sec + m.stamp.nanosec * 1e-9 if (m.stamp.sec or m.stamp.nanosec) else stamp_s
    return InstanceObservation(
        category=m.category, score=float(m.score), bbox=tuple(float(v) for v in m.bbox),
        position=np.array([m.position.x, m.position.y, m.position.z], dtype=np.float64),
        keypoints=kp, descriptors=de, stamp=float(st), instance_hint=int(m.instance_hint),
        appearance=np.asarray(m.appearance, dtype=np.float32),
        surround=np.asarray(m.surround, dtype=np.float32),
        footprint=footprint_from_msg(m.footprint))


def snapshot_msg(mapper: IkgMapper, frame_id: str, stamp):
    """The whole IKG as a dgn_interfaces/IkgSnapshot."""
    from dgn_interfaces.msg import IkgEdge, IkgNode, IkgSnapshot
    from geometry_msgs.msg import Point

    from dgn_ros.nodes.ros_conversions import ns_to_stamp

    ikg = mapper.ikg
    msg = IkgSnapshot()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.revision = int(mapper.revision)
    msg.f_ext_categories = list(ikg.categories)
    nodes = []
    for nid in ikg.node_ids:
        d = ikg.node(nid)
        p = d["position"]
        nodes.append(IkgNode(
            id=int(nid), category=d["category"],
            position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            f_ext=[float(v) for v in d["f_ext"]], sigma=int(d["sigma"]),
            last_seen=ns_to_stamp(int(round(max(d["last_seen"], 0.0) * 1e9))),
            visited=bool(d["visited"]), num_keypoints=int(d["keypoints"].shape[0])))
    msg.nodes = nodes
    msg.edges = [IkgEdge(source=int(u), target=int(v), weight=float(e["weight"]),
                         path_length=float(e["distance"]),
                         obstacle_ratio=float(e["obstacle_fraction"]))
                 for u, v, e in ikg.graph.edges(data=True)]
    return msg


def markers_msg(mapper: IkgMapper, frame_id: str, stamp):
    """RViz markers: a sphere and a text label per instance, one line list for the edges."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    ikg = mapper.ikg
    out = MarkerArray()
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame_id
    out.markers.append(clear)
    for nid in ikg.node_ids:
        d = ikg.node(nid)
        p = d["position"]
        hue = (zlib.crc32(d["category"].encode()) % 360) / 360.0   # stable across restarts
        color = ColorRGBA(r=float(0.5 + 0.5 * np.cos(2 * np.pi * hue)),
                          g=float(0.5 + 0.5 * np.cos(2 * np.pi * (hue - 1 / 3))),
                          b=float(0.5 + 0.5 * np.cos(2 * np.pi * (hue - 2 / 3))), a=0.9)
        for ns, kind in (("instances", Marker.SPHERE), ("labels", Marker.TEXT_VIEW_FACING)):
            m = Marker(ns=ns, id=int(nid), type=kind, action=Marker.ADD)
            m.header.frame_id = frame_id
            m.header.stamp = stamp
            m.pose.position = Point(x=float(p[0]), y=float(p[1]),
                                    z=float(p[2]) + (0.3 if kind != Marker.SPHERE else 0.0))
            m.pose.orientation.w = 1.0
            if kind == Marker.SPHERE:
                m.scale.x = m.scale.y = m.scale.z = 0.2
                m.color = color
            else:
                m.scale.z = 0.15
                m.text = f"{d['category']}#{nid} ({d['sigma']})"
                m.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
            out.markers.append(m)
    lines = Marker(ns="edges", id=0, type=Marker.LINE_LIST, action=Marker.ADD)
    lines.header.frame_id = frame_id
    lines.header.stamp = stamp
    lines.pose.orientation.w = 1.0
    lines.scale.x = 0.02
    lines.color = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.6)
    for u, v in ikg.graph.edges():
        for n in (u, v):
            p = ikg.node(n)["position"]
            lines.points.append(Point(x=float(p[0]), y=float(p[1]), z=float(p[2])))
    out.markers.append(lines)
    return out


def load_mapper(config_file: str = "", ekg_file: str = "") -> IkgMapper:
    cfg = load_config(config_file or None)
    ekg = ExternalKnowledgeGraph.load(ekg_file or cfg.ekg_path())
    return IkgMapper(cfg, list(ekg.categories))


class IkgNode(Node):
    def __init__(self):
        super().__init__("ikg_node")
        from dgn_interfaces.msg import IkgSnapshot, InstanceObservationArray
        from dgn_interfaces.srv import GetIkg
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, Image
        from std_srvs.srv import Trigger
        from visualization_msgs.msg import MarkerArray

        from dgn_ros.nodes.diagnostics import NodeDiagnostics
        from dgn_ros.nodes.ros_conversions import sensor_qos

        self.params = p = declare_parameters(self, PARAMETERS)
        self.mapper = load_mapper(p["config_file"], p["ekg_file"])
        self.save_file = Path(os.path.expanduser(p["save_file"])) if p["save_file"] else None
        self._closed = False
        if self.save_file is not None and p["resume"] and self.save_file.exists():
            self.mapper.resume(self.save_file)   # IKGFormatError -> one line, exit 2
            self.get_logger().info(f"resumed IKG from {self.save_file}: "
                                   f"{len(self.mapper.ikg)} nodes, "
                                   f"{self.mapper.ikg.graph.number_of_edges()} edges, "
                                   f"revision {self.mapper.revision}")
        self.diag = NodeDiagnostics(self)
        self._depth: OrderedDict[int, np.ndarray] = OrderedDict()
        self._K: np.ndarray | None = None
        self._info_size: tuple[int, int] | None = None
        self._dirty_save = False
        self._marker_revision = -1
        self._last_save = time.monotonic()
        self._last_stamp = self.get_clock().now().to_msg()

        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.snapshot_pub = self.create_publisher(IkgSnapshot, "dgn/ikg", latched)
        # latched too, so that an RViz started later still shows the current graph
        self.marker_pub = self.create_publisher(MarkerArray, "dgn/ikg_markers", latched)
        self.create_subscription(InstanceObservationArray, "dgn/observations",
                                 self.on_observations, 10)
        if p["use_depth_grid"]:
            qos = sensor_qos(p["sensor_reliability"], depth=10)
            self.create_subscription(Image, "camera/camera/aligned_depth_to_color/image_raw",
                                     self.on_depth, qos)
            self.create_subscription(CameraInfo, "camera/camera/color/camera_info",
                                     self.on_info, qos)
        self.create_service(Trigger, "ikg/save", self.on_save)
        self.create_service(Trigger, "ikg/reset", self.on_reset)
        self.create_service(GetIkg, "ikg/get", self.on_get)
        self.create_timer(p["marker_period_s"], self.publish_markers)
        if p["save_period_s"] > 0 and self.save_file is not None:
            self.create_timer(p["save_period_s"], self.periodic_save)
        self._update_diag()
        self.publish_snapshot()
        self.get_logger().info(f"IKG ready ({len(self.mapper.categories)} categories) on "
                               f"{self.resolve_topic_name('dgn/observations')}")

    # ---- inputs --------------------------------------------------------------------------

    def on_info(self, msg) -> None:
        k = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
        if k[0, 0] > 0 and k[1, 1] > 0:
            self._K, self._info_size = k, (int(msg.width), int(msg.height))
            self.diag.count("camera_info")
        else:
            self.diag.problem("camera_info skipped: K has no valid focal length")

    def on_depth(self, msg) -> None:
        from dgn_ros.nodes.ros_conversions import FrameError, depth_to_metres, stamp_to_ns

        try:
            depth = depth_to_metres(msg)
        except FrameError as exc:
            self.diag.problem(f"depth frame skipped: {exc}")
            return
        self._depth[stamp_to_ns(msg.header.stamp)] = depth
        self.diag.count("depth_frames")
        while len(self._depth) > self.params["depth_buffer"]:
            self._depth.popitem(last=False)

    def on_observations(self, msg) -> None:
        from dgn_ros.nodes.ros_conversions import pose_matrix, stamp_to_ns

        t0 = time.perf_counter()
        stamp_ns = stamp_to_ns(msg.header.stamp)
        stamp_s = stamp_ns * 1e-9
        try:
            obs = [observation_from_msg(m, stamp_s) for m in msg.observations]
        except ValueError as exc:
            self.diag.problem(f"observation array skipped: {exc}")
            return
        depth = self._depth.pop(stamp_ns, None)
        if depth is not None and self._K is None:
            self.diag.problem("no camera_info received yet: depth not integrated into the grid")
        elif depth is not None:
            if self._info_size != (depth.shape[1], depth.shape[0]):
                self.diag.problem(f"camera_info describes {self._info_size} but depth is "
                                  f"{depth.shape[1]}x{depth.shape[0]}: grid not updated")
            else:
                try:
                    T = pose_matrix(msg.camera_pose.position, msg.camera_pose.orientation)
                    self.mapper.integrate_depth(depth, self._K, T)
                    self.diag.count("depth_integrated")
                except ValueError as exc:
                    self.diag.problem(f"depth not integrated: {exc}")
        rp = msg.robot_pose.position
        try:
            self.mapper.add(obs, (rp.x, rp.y), stamp_s)
        except ValueError as exc:
            self.diag.problem(f"observation array skipped: {exc}")
            return
        self._last_stamp = msg.header.stamp
        self._dirty_save = True
        self.publish_snapshot()
        if self.params["save_period_s"] == 0:
            self.save()
        self.diag.count("observation_arrays")
        self.diag.latency("update", time.perf_counter() - t0)
        self._update_diag()

    # ---- outputs ------------------------------------------------------------------------

    def _update_diag(self) -> None:
        self.diag.set("nodes", len(self.mapper.ikg))
        self.diag.set("edges", self.mapper.ikg.graph.number_of_edges())
        self.diag.set("revision", self.mapper.revision)

    def publish_snapshot(self) -> None:
        self.snapshot_pub.publish(snapshot_msg(self.mapper, self.params["frame_id"],
                                               self._last_stamp))

    def publish_markers(self) -> None:
        if self.mapper.revision == self._marker_revision:
            return
        self._marker_revision = self.mapper.revision
        self.marker_pub.publish(markers_msg(self.mapper, self.params["frame_id"],
                                            self._last_stamp))

    def save(self) -> Path | None:
        if self.save_file is None:
            return None
        path = self.mapper.save(self.save_file)
        self._dirty_save = False
        self._last_save = time.monotonic()
        self.diag.count("saves")
        return path

    def periodic_save(self) -> None:
        if self._dirty_save:
            try:
                self.save()
            except OSError as exc:
                self.diag.problem(f"cannot save the IKG to {self.save_file}: {exc}")

    def on_save(self, request, response):
        try:
            path = self.save()
        except OSError as exc:
            response.success, response.message = False, f"cannot save: {exc}"
            return response
        response.success = path is not None
        response.message = (f"saved {len(self.mapper.ikg)} nodes to {path}" if path
                            else "save_file is empty: saving is disabled")
        return response

    def on_get(self, request, response):
        response.header.frame_id = self.params["frame_id"]
        response.header.stamp = self._last_stamp
        response.revision = int(self.mapper.revision)
        response.graph_json = json.dumps(self.mapper.ikg.to_dict())
        response.success = True
        response.message = (f"{len(self.mapper.ikg)} nodes, "
                            f"{self.mapper.ikg.graph.number_of_edges()} edges")
        return response

    def on_reset(self, request, response):
        n = len(self.mapper.ikg)
        self.mapper.reset()
        self._depth.clear()
        self.publish_snapshot()
        if self.save_file is not None:
            self.save()
        self._update_diag()
        self.get_logger().info(f"IKG reset ({n} nodes dropped), revision {self.mapper.revision}")
        response.success, response.message = True, f"cleared {n} nodes"
        return response

    def close(self) -> None:
        """Final save on shutdown (runner.run_node calls this after SIGINT/SIGTERM)."""
        if self._closed:
            return
        self._closed = True
        if self.save_file is not None:
            try:
                self.save()
                print(f"ikg_node: saved {len(self.mapper.ikg)} nodes to {self.save_file}",
                      flush=True)
            except OSError as exc:
                print(f"ikg_node: error: cannot save the IKG to {self.save_file}: {exc}",
                      flush=True)


def main(argv: list[str] | None = None) -> int:
    return run_node(IkgNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
