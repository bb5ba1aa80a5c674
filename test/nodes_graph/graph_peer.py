"""A test peer for the node-graph tests, run as its own process on the test's domain.

    graph_peer.py publish FRAMES.json   publish each frame (a list of {category, position,
                                        hint}) on dgn/observations, waiting after each for the
                                        dgn/ikg snapshot that includes it; prints the last one
    graph_peer.py snapshot              print the current (latched) dgn/ikg snapshot
    graph_peer.py trigger SERVICE       call a std_srvs/Trigger service
    graph_peer.py query CATEGORY        call query_priors
    graph_peer.py markers               print a summary of one dgn/ikg_markers message
    graph_peer.py diagnostics NODE KEY MIN   wait until NODE's /diagnostics KEY >= MIN

A frame may also be {"observations": [...], "depth_m": D}: a flat wall at depth D is then
published as aligned depth + camera_info with the same stamp first (camera 0.9 m up, along x).

Every result is one line ``RESULT <json>``; failures exit 1 with a message.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from dgn_ros.nodes.service_call import call_with_resend

TIMEOUT_S = 30.0
HANDLED_ONCE = {"ekg/update_from_ikg"}   # services that must not get a second copy


def snapshot_dict(msg) -> dict:
    return {"revision": int(msg.revision),
            "nodes": [{"id": int(n.id), "category": n.category, "sigma": int(n.sigma),
                       "position": [n.position.x, n.position.y, n.position.z]}
                      for n in msg.nodes],
            "edges": [[int(e.source), int(e.target), float(e.path_length),
                       float(e.obstacle_ratio)] for e in msg.edges],
            "f_ext_categories": len(msg.f_ext_categories)}


class Peer(Node):
    def __init__(self):
        super().__init__("graph_peer")
        from dgn_interfaces.msg import IkgSnapshot

        self.snapshot = None
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(IkgSnapshot, "dgn/ikg", self._on_snapshot, latched)

    def _on_snapshot(self, msg):
        self.snapshot = msg

    def wait_future(self, future, seconds: float) -> bool:
        deadline = time.monotonic() + seconds
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=0.05)
        return future.done()

    def spin_until(self, cond, what: str, timeout_s: float = TIMEOUT_S):
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise SystemExit(f"graph_peer: timed out waiting for {what}")
            rclpy.spin_once(self, timeout_sec=0.1)

    def wait_matched(self, *publishers) -> None:
        """Matched with the ikg_node and settled: a message sent into a half-finished match
        is lost (dgn_ros.nodes.discovery)."""
        from dgn_ros.nodes.discovery import ReaderMatchMonitor

        lacking = ReaderMatchMonitor(self, publishers, minimum=1).wait(
            TIMEOUT_S, settle_s=0.5, spin=lambda: rclpy.spin_once(self, timeout_sec=0.02))
        if lacking:
            raise SystemExit(f"graph_peer: timed out waiting for {'; '.join(lacking)}")


def publish(peer: Peer, frames_file: str) -> dict:
    from dgn_interfaces.msg import InstanceObservation, InstanceObservationArray

    frames = json.loads(open(frames_file).read())
    pub = peer.create_publisher(InstanceObservationArray, "dgn/observations", 10)
    peer.spin_until(lambda: peer.snapshot is not None, "the ikg_node's first snapshot")
    peer.wait_matched(pub)
    for k, frame in enumerate(frames):
        before = int(peer.snapshot.revision)
        msg = InstanceObservationArray()
        msg.header.frame_id = "map"
        t = time.time()
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int((t % 1) * 1e9)
        msg.robot_pose.orientation.w = 1.0
        msg.camera_pose.orientation.w = 1.0
        if isinstance(frame, dict):          # {"observations": [...], "depth_m": wall depth}
            publish_depth(peer, msg, float(frame["depth_m"]))
            frame = frame["observations"]
        for ob in frame:
            m = InstanceObservation(category=ob["category"], score=1.0,
                                    instance_hint=int(ob.get("hint", -1)))
            m.position.x, m.position.y, m.position.z = (float(v) for v in ob["position"])
            m.stamp = msg.header.stamp
            msg.observations.append(m)
        pub.publish(msg)
        peer.spin_until(lambda: int(peer.snapshot.revision) > before,
                        f"the snapshot after frame {k}")
    return snapshot_dict(peer.snapshot)


def diagnostics_value(peer: Peer, node: str, key: str | None, minimum: float = 0.0,
                      timeout_s: float = TIMEOUT_S) -> dict:
    """Wait until the node's /diagnostics status reports ``key`` >= minimum (key None: any
    status of the node; a counter is absent until it first counts)."""
    from diagnostic_msgs.msg import DiagnosticArray

    seen: dict = {}
    got = []

    def on_diag(msg):
        for st in msg.status:
            if st.hardware_id == node:
                got.append(True)
                seen.update({kv.key: kv.value for kv in st.values})

    def ready():
        return bool(got) if key is None else float(seen.get(key, "-1")) >= minimum

    sub = peer.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    try:
        peer.spin_until(ready, f"{node} diagnostics" +
                        ("" if key is None else f" {key} >= {minimum}"), timeout_s)
    finally:
        peer.destroy_subscription(sub)
    return seen


def publish_depth(peer: Peer, msg, depth_m: float, attempts: int = 3) -> None:
    """A camera at 0.9 m looking along map x (base_to_optical) seeing a flat wall at depth_m:
    camera_info + 32FC1 depth with the observation array's stamp, camera_pose filled.

    Sent again (same stamp: the node keeps one depth frame per stamp) until ikg_node's
    diagnostics count one more depth frame and camera_info than before: the subscriptions
    are best effort.
    """
    import numpy as np
    from sensor_msgs.msg import CameraInfo, Image

    from dgn_ros.nodes.ros_conversions import (array_to_image, base_to_optical,
                                               camera_info_from_k, pose_to_msg)

    if not hasattr(peer, "depth_pub"):
        peer.depth_pub = peer.create_publisher(
            Image, "camera/camera/aligned_depth_to_color/image_raw", 10)
        peer.info_pub = peer.create_publisher(CameraInfo, "camera/camera/color/camera_info", 10)
        peer.wait_matched(peer.depth_pub, peer.info_pub)
    before = diagnostics_value(peer, "ikg_node", None)
    want = {k: float(before.get(k, "0")) + 1 for k in ("depth_frames", "camera_info")}
    msg.camera_pose = pose_to_msg(base_to_optical(0.9))
    k = np.array([[128.0, 0, 127.5], [0, 128.0, 95.5], [0, 0, 1]])   # 90 deg, dense enough
    for attempt in range(attempts):
        peer.info_pub.publish(camera_info_from_k(k, 256, 192, msg.header.stamp))
        peer.depth_pub.publish(array_to_image(np.full((192, 256), depth_m, np.float32),
                                              "32FC1", msg.header.stamp))
        try:    # it holds this depth frame and the intrinsics now
            for key, minimum in want.items():
                diagnostics_value(peer, "ikg_node", key, minimum,
                                  TIMEOUT_S if attempt == attempts - 1 else 5.0)
            return
        except SystemExit:
            if attempt == attempts - 1:
                raise


def markers(peer: Peer) -> dict:
    from visualization_msgs.msg import MarkerArray

    got = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sub = peer.create_subscription(MarkerArray, "dgn/ikg_markers", got.append, latched)
    peer.spin_until(lambda: any(len(m.markers) > 1 for m in got), "dgn/ikg_markers")
    peer.destroy_subscription(sub)
    m = next(m for m in got if len(m.markers) > 1)
    return {"namespaces": sorted({x.ns for x in m.markers if x.ns}),
            "texts": sorted(x.text for x in m.markers if x.text),
            "line_points": sum(len(x.points) for x in m.markers if x.ns == "edges")}


def main(argv: list[str]) -> int:
    rclpy.init()
    peer = Peer()
    try:
        cmd = argv[0]
        if cmd == "publish":
            out = publish(peer, argv[1])
        elif cmd == "snapshot":
            peer.spin_until(lambda: peer.snapshot is not None, "a dgn/ikg snapshot")
            out = snapshot_dict(peer.snapshot)
        elif cmd == "markers":
            out = markers(peer)
        elif cmd == "diagnostics":
            out = diagnostics_value(peer, argv[1], argv[2], float(argv[3]))
        elif cmd in ("trigger", "query"):
            if cmd == "trigger":
                from std_srvs.srv import Trigger as Srv
                req, name = Srv.Request(), argv[1]
            else:
                from dgn_interfaces.srv import QueryPriors as Srv
                req, name = Srv.Request(target_category=argv[1]), "query_priors"
            client = peer.create_client(Srv, name)
            if not client.wait_for_service(timeout_sec=TIMEOUT_S):
                raise SystemExit(f"graph_peer: service {name} not available")
            # an EKG update must not be handled twice; the rest may be sent again
            res = call_with_resend(client, req, TIMEOUT_S, peer.wait_future,
                                   first_resend_s=None if name in HANDLED_ONCE else 0.5)
            if res is None:
                raise SystemExit(f"graph_peer: no {name} response in {TIMEOUT_S} s")
            if cmd == "trigger":
                out = {"success": bool(res.success), "message": res.message}
            else:
                out = {"success": bool(res.success), "revision": int(res.priors.ekg_revision),
                       "priors": {p.category: float(p.probability) for p in res.priors.priors}}
        else:
            raise SystemExit(f"graph_peer: unknown command {cmd!r}")
        print("RESULT " + json.dumps(out), flush=True)
    finally:
        peer.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
