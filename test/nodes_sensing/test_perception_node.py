"""perception_node across processes: fed by sim_node (ground-truth detector) and by synthetic
frames from this test with every fault the issue lists."""

from __future__ import annotations

import json
import math

import numpy as np

from dgn_ros.core.appearance import HISTOGRAM_SIZE
from dgn_ros.sim.episodes import load_episodes
from dgn_ros.sim.house import load_houses
from ros_procs import tool
from sensing_probe import HEIGHT, HOUSES, WIDTH, latched, reliable

PERCEPTION_GT = ["-p", "detector_backend:=ground_truth", "-p", "keypoint_backend:=orb"]


def test_ground_truth_observations_from_sim_and_goal_description(ros_env, procs, probe,
                                                                 episodes_file):
    from dgn_interfaces.msg import DiscreteAction, InstanceObservationArray
    from dgn_interfaces.srv import DescribeGoalImage, LoadEpisode
    from std_msgs.msg import String

    from dgn_ros.nodes.ros_conversions import stamp_to_ns

    obs = probe.listen(InstanceObservationArray, "dgn/observations", reliable(50))
    truth = probe.listen(String, "sim/episode", latched())
    perception = procs([tool("perception_node"), "--ros-args", *PERCEPTION_GT], ros_env)
    sim = procs([tool("sim_node"), "--ros-args", "-p", f"houses_file:={HOUSES}",
                 "-p", f"width:={WIDTH}", "-p", f"height:={HEIGHT}",
                 "-p", f"episodes_file:={episodes_file}"], ros_env)
    perception.wait_for("perception_node ready", timeout=60)
    sim.wait_for("sim_node ready", timeout=60)
    _, episodes = load_episodes(episodes_file)
    ep = episodes[0]
    (_, house), = list(load_houses(HOUSES, indices={ep.house_index}))
    objects = {o.instance_id: o for o in house.objects}

    # the sim's start-up frame may have gone out before perception matched: step until seen
    pub = probe.node.create_publisher(DiscreteAction, "dgn/action", reliable())
    probe.wait_subscribed(pub)
    seq = iter(range(1, 1000))
    probe.spin_until(lambda: any(len(a.observations) for a in obs), timeout=60,
                     what="observations", every=lambda: pub.publish(
                         DiscreteAction(action="RotateLeft", sequence=next(seq))), period=1.0)
    probe.spin_until(lambda: truth, what="sim/episode")
    labels = {i["id"]: i["category"] for i in json.loads(truth[-1].data)["instances"]}
    errors = []
    for array in obs:
        assert array.header.frame_id == "map"
        assert math.isclose(array.camera_pose.position.z, 0.9, abs_tol=1e-6)
        assert math.isclose(array.robot_pose.position.x, ep.start[0], abs_tol=1e-6)
        n_cats = len(array.f_ext_categories)
        for o in array.observations:
            assert o.instance_hint in objects, o.instance_hint
            assert o.category == labels[o.instance_hint] == objects[o.instance_hint].object_type
            assert o.detector_label == "" and o.score == 1.0
            assert len(o.f_ext) == n_cats and len(o.keypoints) % 2 == 0
            assert len(o.descriptors) == o.descriptor_size * len(o.keypoints) // 2
            # the colour histogram of the instance's mask: one count per mask pixel
            assert len(o.appearance) == HISTOGRAM_SIZE and sum(o.appearance) >= 30
            # ... and of the ring around its box (the instance left out)
            assert len(o.surround) == HISTOGRAM_SIZE and sum(o.surround) > 0
            assert stamp_to_ns(o.stamp) == stamp_to_ns(array.header.stamp)
            inst = objects[o.instance_hint]
            # the visible surface lies within the object's box (+ margin) around its centre
            p = np.array([o.position.x, o.position.y, o.position.z])
            err = float(np.linalg.norm(p - inst.centre))
            errors.append(err)
            assert err <= 0.5 * float(np.linalg.norm(inst.size)) + 0.3, (inst.object_type, err)
            # ... and so does its footprint: floor points of the mask, one per cell
            fp = np.asarray(o.footprint, np.float64).reshape(-1, 2)
            assert len(fp) > 0 and len(o.footprint) % 2 == 0
            off = np.linalg.norm(fp - inst.centre[:2], axis=1).max()
            assert off <= 0.5 * float(np.linalg.norm(inst.size)) + 0.3, (inst.object_type, off)
    assert errors and float(np.median(errors)) < 0.75
    probe.spin_until(lambda: diagnostic_value(probe, "perception_node", "frame_ms_median"),
                     what="per-frame latency on /diagnostics")

    # the goal image of a sim episode describes as the episode's target category
    res = probe.call(LoadEpisode, "sim/load_episode",
                     LoadEpisode.Request(episodes_file=str(episodes_file), episode_index=1))
    assert res.success, res.message
    req = DescribeGoalImage.Request(image=res.goal_image, camera_info=res.goal_camera_info)
    answers = []

    def described():
        answers.append(probe.call(DescribeGoalImage, "describe_goal_image", req))
        return answers[-1].success  # the latched goal ids may reach perception a bit later

    probe.spin_until(described, timeout=30, what="a goal description")
    ans = answers[-1]
    assert ans.category == episodes[1].target_category, ans.message
    x0, y0, x1, y1 = ans.bbox
    assert 0 <= x0 < x1 <= WIDTH and 0 <= y0 < y1 <= HEIGHT and ans.score == 1.0
    assert len(ans.descriptors) == ans.descriptor_size * len(ans.keypoints) // 2
    assert len(ans.appearance) == HISTOGRAM_SIZE and sum(ans.appearance) >= 30
    assert len(ans.surround) == HISTOGRAM_SIZE and sum(ans.surround) > 0
    # the goal image's other objects: one box of four values each, inside the image
    assert len(ans.context_boxes) == 4 * len(ans.context_categories)
    for k, category in enumerate(ans.context_categories):
        bx0, by0, bx1, by1 = ans.context_boxes[4 * k:4 * k + 4]
        assert category and 0 <= bx0 < bx1 <= WIDTH and 0 <= by0 < by1 <= HEIGHT
    # the goal's mask (ground-truth masks): inside its box, the goal image's size
    from dgn_ros.nodes.ros_conversions import image_to_array
    mask = image_to_array(ans.mask, ("mono8",), "goal mask") > 0
    assert mask.shape == (HEIGHT, WIDTH) and mask.sum() >= 30
    rows, cols = np.nonzero(mask)
    assert x0 <= cols.min() and cols.max() <= x1 and y0 <= rows.min() and rows.max() <= y1
    # ... also with its aligned depth (sim/load_episode gives it, 16UC1 millimetres)
    assert (res.goal_depth.encoding, res.goal_depth.width, res.goal_depth.height) == \
        ("16UC1", WIDTH, HEIGHT)
    req.depth = res.goal_depth
    ans = probe.call(DescribeGoalImage, "describe_goal_image", req)
    assert ans.success and ans.category == episodes[1].target_category, ans.message
    # a depth image of another size than the goal image: a clear error, the node goes on
    from dgn_ros.nodes.ros_conversions import array_to_image
    req.depth = array_to_image(np.full((HEIGHT // 2, WIDTH // 2), 900, np.uint16), "16UC1")
    ans = probe.call(DescribeGoalImage, "describe_goal_image", req)
    assert not ans.success and ans.message == (
        f"goal depth image is {WIDTH // 2}x{HEIGHT // 2}, the goal image {WIDTH}x{HEIGHT}")
    assert perception.popen.poll() is None and sim.popen.poll() is None


def diagnostic_value(probe, node_name: str, key: str) -> str | None:
    for array in reversed(probe.received.get("/diagnostics", [])):
        for st in array.status:
            if node_name in st.name:
                for kv in st.values:
                    if kv.key == key:
                        return kv.value
    return None


def test_onnx_detector_on_sim_frames(ros_env, procs, probe, episodes_file):
    """The default learned detector (NanoDet-m, ONNX) runs on sim frames: arrays come out,
    mapped categories only, detector labels kept, latency reported."""
    from dgn_interfaces.msg import DiscreteAction, InstanceObservationArray

    from dgn_ros.core.vocabulary import COCO_TO_THOR

    obs = probe.listen(InstanceObservationArray, "dgn/observations", reliable(50))
    perception = procs([tool("perception_node"), "--ros-args", "-p",
                        "detector_backend:=nanodet", "-p", "keypoint_backend:=orb"], ros_env)
    sim = procs([tool("sim_node"), "--ros-args", "-p", f"houses_file:={HOUSES}",
                 "-p", "publish_segmentation:=false", "-p", f"episodes_file:={episodes_file}"],
                ros_env)
    perception.wait_for("perception_node ready", timeout=60)
    sim.wait_for("sim_node ready", timeout=60)
    pub = probe.node.create_publisher(DiscreteAction, "dgn/action", reliable())
    probe.wait_subscribed(pub)
    seq = iter(range(1, 1000))
    probe.spin_until(lambda: len(obs) >= 4, timeout=90, what="observation arrays",
                     every=lambda: pub.publish(DiscreteAction(action="RotateLeft",
                                                              sequence=next(seq))), period=1.5)
    thor = set(COCO_TO_THOR.values())
    for array in obs:
        for o in array.observations:
            assert o.category in thor and o.detector_label and 0 < o.score <= 1
            assert o.instance_hint == -1
    probe.spin_until(lambda: diagnostic_value(probe, "perception_node", "detector_ms_median"),
                     what="detector latency on /diagnostics")


class FrameFeeder:
    """Synthetic RGB-D frames of one 'Chair' (instance 5) filling the image centre at 2 m.

    The pose goes out as the node's ``pose_source`` wants it: ``tf`` (a robot's tree: static
    map → odom and base_link → camera optical frame, base_link 0.9 m under the camera, and
    odom → base_link at each frame's stamp on /tf) or ``odom`` (nav_msgs/Odometry).
    """

    def __init__(self, probe, pose_source="tf"):
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import String

        from dgn_ros.nodes.ros_conversions import sensor_qos
        from dgn_ros.nodes.tf_io import StaticTransformPublisher, TransformPublisher

        node = probe.node
        qos = sensor_qos("reliable")
        self.probe, self.pose_source = probe, pose_source
        self.color = node.create_publisher(Image, "camera/camera/color/image_raw", qos)
        self.depth = node.create_publisher(
            Image, "camera/camera/aligned_depth_to_color/image_raw", qos)
        self.info = node.create_publisher(CameraInfo, "camera/camera/color/camera_info", qos)
        self.ids = node.create_publisher(Image, "sim/instance_ids", qos)
        self.labels = node.create_publisher(String, "sim/instance_labels", latched())
        pubs = [self.color, self.depth, self.info, self.ids, self.labels]
        if pose_source == "odom":
            self.odom = node.create_publisher(Odometry, "odom", reliable())
            pubs.append(self.odom)
        else:
            self.tf = TransformPublisher(node)
            self.tf_static = StaticTransformPublisher(node)
            pubs += [self.tf.publisher, self.tf_static.publisher]
        probe.wait_subscribed(*pubs)
        self.labels.publish(String(data=json.dumps({"5": "Chair"})))
        self.stamp_s = 0

    def send_static_tf(self, camera=True):
        from dgn_ros.nodes.ros_conversions import base_to_optical, ns_to_stamp
        from dgn_ros.nodes.tf_io import transform_stamped

        zero = ns_to_stamp(0)
        tfs = [transform_stamped("map", "odom", zero, np.eye(4))]
        if camera:
            tfs.append(transform_stamped("base_link", "camera_color_optical_frame", zero,
                                         base_to_optical(0.9)))
        self.tf_static.send(tfs)

    def next_stamp(self):
        from dgn_ros.nodes.ros_conversions import ns_to_stamp

        self.stamp_s += 1
        return ns_to_stamp(self.stamp_s * 1_000_000_000)

    def send_info(self, width=WIDTH, height=HEIGHT):
        from dgn_ros.nodes.ros_conversions import camera_info_from_k
        from dgn_ros.sim.simulator import intrinsics

        self.info.publish(camera_info_from_k(intrinsics(width, height, 90.0), width, height))

    def send_pose(self, stamp):
        """The base at the origin facing +x, at ``stamp``."""
        from nav_msgs.msg import Odometry

        from dgn_ros.nodes.tf_io import transform_stamped

        if self.pose_source == "tf":
            self.tf.send([transform_stamped("odom", "base_link", stamp, np.eye(4))])
            return
        msg = Odometry()
        msg.header.stamp = stamp
        msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
        msg.pose.pose.orientation.w = 1.0
        self.odom.publish(msg)

    def send_frame(self, *, pose=True, color_encoding="rgb8", depth=None, depth_encoding="16UC1",
                   depth_size=(HEIGHT, WIDTH), ids=True) -> int:
        """Publish one frame (its pose first); returns its stamp in whole seconds."""
        from dgn_ros.nodes.ros_conversions import array_to_image

        stamp = self.next_stamp()
        fid = "camera_color_optical_frame"
        if pose:
            self.send_pose(stamp)
        seg = np.full((HEIGHT, WIDTH), -1, np.int32)
        seg[40:80, 60:100] = 5
        if depth is None:
            depth = np.full(depth_size, 2000, np.uint16)
        rgb = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
        rgb[40:80, 60:100] = (200, 40, 40)
        rgb[::8, ::8] = 255  # texture for the keypoints
        color = rgb if color_encoding == "rgb8" else rgb[..., 0].astype(np.float32)
        if ids:
            self.ids.publish(array_to_image(seg, "32SC1", stamp, fid))
        self.depth.publish(array_to_image(depth, depth_encoding, stamp, fid))
        self.color.publish(array_to_image(color, color_encoding, stamp, fid))
        return self.stamp_s


def fault_checker(probe, node, feed, obs):
    """``fault(text, send, ...)``: a bad frame is skipped with the warning ``text``."""
    stamps = lambda: {a.header.stamp.sec for a in obs}  # noqa: E731

    def fault(text, send, after=None, recover=True, period=1.0, empty_array=False):
        """Send the bad frame until the warning is on /diagnostics and in the log, then good
        frames until one is processed. ``empty_array``: the skipped frame is answered with
        an observation array holding no observation (so that a lock-step consumer goes on)."""
        sent = []
        probe.spin_until(lambda: probe.diagnostics_warn("perception_node", text),
                         timeout=20, what=f"WARN '{text}'", every=lambda: sent.append(send()),
                         period=period)
        node.wait_for(text.replace("(", r"\(").replace(")", r"\)"))
        if empty_array:
            assert all(not a.observations for a in obs if a.header.stamp.sec in set(sent)), \
                f"a frame with '{text}' produced observations"
        else:
            assert not stamps() & set(sent), f"a frame with '{text}' was processed"
        if after is not None:
            after()
        if not recover:
            return
        good = []
        probe.spin_until(lambda: set(good) & stamps(), timeout=20,
                         what=f"a good frame after '{text}'",
                         every=lambda: good.append(feed.send_frame()), period=1.0)

    return fault, stamps


def assert_chair_geometry(obs):
    """The good frame's geometry: camera 0.9 m up looking along +x, box centre at 2 m."""
    o = next(a for a in obs if a.observations).observations[0]
    assert o.category == "Chair" and o.instance_hint == 5
    assert math.isclose(o.position.x, 2.0, abs_tol=0.02)
    assert abs(o.position.y) < 0.05 and math.isclose(o.position.z, 0.9, abs_tol=0.05)
    assert list(o.bbox) == [60.0, 40.0, 100.0, 80.0]


def test_faults_warn_skip_and_recover(ros_env, procs, probe):
    """Every frame fault of the issue with the default pose source, TF."""
    from dgn_interfaces.msg import InstanceObservationArray

    obs = probe.listen(InstanceObservationArray, "dgn/observations", reliable(50))
    node = procs([tool("perception_node"), "--ros-args", *PERCEPTION_GT,
                  "-p", "max_pose_age_s:=0.2"], ros_env)
    node.wait_for("perception_node ready", timeout=60)
    feed = FrameFeeder(probe)
    fault, stamps = fault_checker(probe, node, feed, obs)

    # nothing on /tf at all, then a base pose and map → odom but no camera frame
    fault("missing TF map → base_link: target frame 'map' is unknown (frames received: none)",
          lambda: feed.send_frame(pose=False), recover=False)
    feed.send_static_tf(camera=False)
    fault("missing TF map → camera_color_optical_frame: source frame "
          "'camera_color_optical_frame' is unknown", feed.send_frame, recover=False)
    feed.send_static_tf()
    fault("missing camera_info", feed.send_frame, after=feed.send_info)
    assert node.popen.poll() is None
    assert_chair_geometry(obs)
    # a later frame with no newer transform: odom → base_link is a second old
    fault("stale TF: odom → base_link at", lambda: feed.send_frame(pose=False))

    fault("encoding '32FC1' is not supported", lambda: feed.send_frame(color_encoding="32FC1"))
    fault("depth image: encoding 'mono8' is not supported",
          lambda: feed.send_frame(depth=np.full((HEIGHT, WIDTH), 2, np.uint8),
                                  depth_encoding="mono8"))
    fault("depth image is 80x60 but the colour image is 160x120",
          lambda: feed.send_frame(depth_size=(60, 80)))
    fault("camera_info: describes 80x60 but the image is 160x120",
          lambda: (feed.send_info(80, 60), feed.send_frame())[1], after=feed.send_info)
    fault("no sim/instance_ids", lambda: feed.send_frame(ids=False), period=0.2)
    nan = np.full((HEIGHT, WIDTH), np.nan, np.float32)
    fault("depth image has no valid pixel", lambda: feed.send_frame(depth=nan,
                                                                    depth_encoding="32FC1"),
          empty_array=True)
    # partly NaN depth is no fault: invalid pixels are ignored and the frame is processed
    part = np.full((HEIGHT, WIDTH), 2.0, np.float32)
    part[:, ::2] = np.nan
    part[0, 0] = np.inf
    sent = []
    probe.spin_until(lambda: set(sent) & stamps(), timeout=20, what="a partly-NaN frame",
                     every=lambda: sent.append(feed.send_frame(depth=part,
                                                               depth_encoding="32FC1")))
    a = next(a for a in obs if a.header.stamp.sec in sent)
    assert math.isclose(a.observations[0].position.x, 2.0, abs_tol=0.02)
    assert node.popen.poll() is None


def test_odometry_pose_source(ros_env, procs, probe):
    """pose_source odom: odometry times the camera_* extrinsics; missing and stale odometry."""
    from dgn_interfaces.msg import InstanceObservationArray

    obs = probe.listen(InstanceObservationArray, "dgn/observations", reliable(50))
    node = procs([tool("perception_node"), "--ros-args", *PERCEPTION_GT,
                  "-p", "pose_source:=odom", "-p", "max_pose_age_s:=0.2"], ros_env)
    node.wait_for("perception_node ready", timeout=60)
    feed = FrameFeeder(probe, pose_source="odom")
    feed.send_info()
    fault, _ = fault_checker(probe, node, feed, obs)
    fault("missing pose: no odometry received yet on /odom",
          lambda: feed.send_frame(pose=False))
    assert_chair_geometry(obs)
    fault("stale pose: nearest odometry is", lambda: feed.send_frame(pose=False))
    assert node.popen.poll() is None
