"""decision_node: the ``navigate_to_image`` action server (paper Sec. III-B, III-C).

Design (decided for issue 6):

- The node runs the core's :class:`dgn_ros.core.navigator.Navigator` - the very object the
  in-process ``dgn-eval`` DGN agent (``dgn_ros/sim/dgn_agent.py``) runs - so that a result
  measured by the harness is the result of the graph. It mirrors that agent exactly: a fresh
  Navigator with a private copy of the EKG per goal (the harness builds one agent per
  episode), the planning step sizes overridden by the parameters ``move_step_m`` /
  ``rotate_step_deg`` (the simulator's), ``navigator.step(observations, depth, K,
  T_map_camera, robot_pose, stamp)`` once per frame, and a goal made of the category and
  the goal's colour histogram, without keypoints (``use_goal_keypoints: false``,
  ``use_goal_appearance: true``, as the harness does).
- Inputs: ``dgn/observations`` (InstanceObservationArray -> core InstanceObservation:
  positions in ``map``, keypoints/descriptors unflattened; robot_pose -> (x, y, yaw);
  camera_pose -> T_map_camera) and the aligned depth + camera_info with the same stamp (for
  the Navigator's occupancy grid).
- The ikg_node keeps the persistent IKG (mapping, RViz, restarts); during a goal this node
  fuses the same observations into the Navigator's working IKG, so that graph results equal
  the in-process harness, and a goal starts from ikg_node's graph (``resume_ikg``) unless
  ``reset_ikg_on_goal`` makes every goal a new environment.
- Its EKG comes from the EKG file (``ekg_file``, same default as dgn_agent), with the goal's
  row P(c | goal) taken from ekg_node's ``query_priors`` at the goal's start
  (``priors_from_ekg_node``: what the robot learned online in earlier goals steers this one;
  off in the simulator graph, like the harness). ``ekg/update_from_ikg`` (std_srvs/Trigger)
  is called after each goal when that service exists (never fails a goal). On a robot that
  keeps its map the goal also starts from ikg_node's IKG (``resume_ikg``, ``ikg/get``).

Goal: the goal image (with the goal's optional ``goal_depth``, which lets the goal choice
prefer what is near, and the navigator tell copies of the goal apart by the layout round them:
the place test, ``decision.goal_geometry_margin`` of the DGN config, dgn_ros.core.goal_geometry)
is described by perception_node's ``describe_goal_image`` service; when that service is absent
(or fails) the parameter ``goal_category`` is used instead, and without it the goal is aborted.
Then the lock-step loop: wait for the observation array of the current
frame (stamp newer than the frame used for the previous action, with a depth image of the
same stamp; the first frame of a goal is the newest depth frame received), ``navigator.step``
-> action, publish ``dgn/action`` (DiscreteAction, increasing
``sequence``), and - with ``wait_for_step_done`` (the simulator) - wait for ``sim/step_done``
to report that sequence. On a real robot (``wait_for_step_done: false``) the base/planner
executes the action and the next newer frame is used. perception_node answers a frame
without valid depth with an empty observation array; a frame it dropped altogether (a fault:
wrong encoding, missing camera_info, stale pose) is decided on after ``observation_wait_s``
with no detections and the camera pose at its stamp from TF (or odometry + the extrinsics
parameters, ``pose_source: odom``; :class:`dgn_ros.nodes.pose_source.RobotPoses`), so the
lock-step loop never stalls (the harness decides on such a frame with no detections too).
Feedback once per step; cancel gives success=false, message "canceled"; the loop stops at
"Done" or the step budget (goal.max_steps, else parameter ``max_steps``).

Result: ``success`` = the navigator said Done (the node cannot know the ground truth: the
evaluation compares the final pose with the target), ``steps``, ``path_length`` = sum of the
base displacements (each TF or odometry update) during the goal. /diagnostics: ``decision``
latency (navigator.step wall time) and ``frame_to_action`` (observation-array arrival to
action published).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from dgn_ros.core.appearance import surround_coverage
from dgn_ros.core.config import load_config as load_dgn_config
from dgn_ros.core.decision import GoalDescription
from dgn_ros.core.ekg import ExternalKnowledgeGraph
from dgn_ros.core.goal_geometry import GoalContextObject, GoalImageGeometry
from dgn_ros.core.navigator import Navigator, check_ekg_for_config
from dgn_ros.core.observation import InstanceObservation
from dgn_ros.nodes.diagnostics import NodeDiagnostics
from dgn_ros.nodes.parameters import ParameterSpec, declare_parameters
from dgn_ros.nodes.pose_source import RobotPoses, pose_parameters
from dgn_ros.nodes.ros_conversions import (FrameError, depth_to_metres, footprint_from_msg,
                                          image_to_array, intrinsics_matrix, pose_matrix,
                                          sensor_qos, stamp_to_ns, yaw_from_quaternion)
from dgn_ros.nodes.runner import run_node
from dgn_ros.nodes.service_call import call_with_resend

PARAMETERS = [
    ParameterSpec("dgn_config", "", "DGN core config YAML; empty uses config/dgn.yaml"),
    ParameterSpec("ekg_file", "", "EKG JSON for the navigator; empty uses config/ekg.json"),
    ParameterSpec("move_step_m", 0.25, "translation of one discrete move (the simulator's)",
                  minimum=0.01, maximum=5.0),
    ParameterSpec("rotate_step_deg", 90.0, "rotation of one discrete turn (the simulator's)",
                  minimum=1.0, maximum=180.0),
    ParameterSpec("use_ekg", True, "false: random prompts (Table III ablation)"),
    ParameterSpec("use_ikg", True, "false: no memory (Table III ablation)"),
    ParameterSpec("goal_category", "",
                  "category used when describe_goal_image is absent or fails; empty: abort "
                  "(read at each goal, so it may be set between goals)"),
    ParameterSpec("use_goal_keypoints", False,
                  "pass the goal image's keypoints to the navigator (the harness does not)"),
    ParameterSpec("use_goal_appearance", True,
                  "pass the goal's colour histograms (the instance and its surround) to "
                  "the navigator (the harness does, config/sim.yaml perception.appearance)"),
    ParameterSpec("describe_timeout_s", 10.0, "wait for describe_goal_image",
                  minimum=0.0, maximum=120.0),
    ParameterSpec("max_steps", 500, "step budget when the goal gives 0 (paper: 500)",
                  minimum=1, maximum=100000),
    ParameterSpec("wait_for_step_done", True,
                  "wait for sim/step_done after each action (simulator); false on a robot"),
    ParameterSpec("step_timeout_s", 30.0, "wait for step_done / the next frame before aborting",
                  minimum=0.1, maximum=600.0),
    ParameterSpec("observation_wait_s", 2.0, "a frame perception skipped (no observation "
                  "array this long after its depth) is decided on with no detections",
                  minimum=0.0, maximum=60.0),
    # the poses of frames perception skipped, and the path length
    *pose_parameters(max_pose_age_s=0.25),
    ParameterSpec("reliability", "reliable", "QoS reliability of depth/camera_info",
                  choices=("reliable", "best_effort")),
    ParameterSpec("depth_max_m", 20.0, "depth beyond this is invalid", minimum=0.1,
                  maximum=100.0),
    ParameterSpec("log_priors", True, "log the goal's top priors (from ekg_node's "
                  "query_priors when it answers)"),
    ParameterSpec("priors_from_ekg_node", True,
                  "navigate on ekg_node's current row P(c | goal) (query_priors at the goal's "
                  "start: its online-updated, persisted EKG) instead of ekg_file's; false in "
                  "launch_scripts/sim.yaml, as the harness gives every episode the shipped EKG"),
    ParameterSpec("update_ekg_at_end", True, "call ekg/update_from_ikg after each goal"),
    ParameterSpec("reset_ikg_on_goal", False,
                  "call ikg/reset when a goal starts (a new environment per goal, as in "
                  "simulator episodes; leave false on a robot that keeps its map)"),
    ParameterSpec("resume_ikg", True,
                  "without reset_ikg_on_goal: start each goal from ikg_node's persistent IKG "
                  "(ikg/get), so that instances seen in earlier goals or before a restart are "
                  "candidates from the first step; false: every goal starts from an empty IKG"),
]


class GoalAborted(RuntimeError):
    """A goal that cannot go on (no goal category, no frames, no step_done)."""


@dataclass
class FrameInput:
    """One frame for the navigator, converted from the messages."""

    stamp_ns: int
    observations: list[InstanceObservation]
    depth_m: np.ndarray | None
    K: np.ndarray | None
    T_map_camera: np.ndarray
    robot_pose: tuple[float, float, float]
    received: float  # time.monotonic() of the observation array's arrival


def observations_from_msg(msg) -> list[InstanceObservation]:
    """InstanceObservationArray -> core InstanceObservations (keypoints/descriptors reshaped)."""
    out = []
    for i, o in enumerate(msg.observations):
        kp = np.asarray(o.keypoints, dtype=np.float32)
        if kp.size % 2:
            raise FrameError(f"observations[{i}]: {kp.size} keypoint values, not pairs")
        kp = kp.reshape(-1, 2)
        desc = np.asarray(o.descriptors, dtype=np.float32)
        d = int(o.descriptor_size)
        if d > 0:
            if desc.size != d * len(kp):
                raise FrameError(f"observations[{i}]: {desc.size} descriptor values for "
                                 f"{len(kp)} keypoints x {d}")
            desc = desc.reshape(-1, d)
        else:
            desc = np.zeros((len(kp), 0), np.float32) if desc.size == 0 else desc.reshape(1, -1)
        out.append(InstanceObservation(
            category=o.category, score=float(o.score), bbox=tuple(float(v) for v in o.bbox),
            position=np.array([o.position.x, o.position.y, o.position.z], dtype=np.float64),
            keypoints=kp, descriptors=desc, stamp=stamp_to_ns(o.stamp) * 1e-9,
            instance_hint=int(o.instance_hint),
            appearance=np.asarray(o.appearance, dtype=np.float32),
            surround=np.asarray(o.surround, dtype=np.float32),
            footprint=footprint_from_msg(o.footprint, f"observations[{i}]")))
    return out


def robot_pose_from_msg(pose) -> tuple[float, float, float]:
    return (float(pose.position.x), float(pose.position.y),
            yaw_from_quaternion(pose.orientation))


def feedback_fields(navigator: Navigator) -> tuple[str, int, str, tuple[float, float, float]]:
    """(state, sub-target id, category, position) from the navigator's current plan."""
    plan = navigator._state.plan  # noqa: SLF001 - the facade exposes no public accessor
    if plan is None:
        return "exploring", 0, "", (0.0, 0.0, 0.0)
    dec = plan.decision
    if dec.kind != "instance" or dec.node_id is None:
        xy = dec.target_xy or (0.0, 0.0)
        return "exploring", 0, "", (float(xy[0]), float(xy[1]), 0.0)
    state = "verifying" if navigator.at_goal_approach() else (
        "approaching" if dec.is_goal else "exploring")
    category, pos = "", (0.0, 0.0, 0.0)
    if dec.node_id in navigator.ikg.graph:
        data = navigator.ikg.graph.nodes[dec.node_id]
        category = str(data.get("category", ""))
        p = data.get("position")
        if p is not None:
            p = np.asarray(p, dtype=float).reshape(-1)
            pos = (float(p[0]), float(p[1]), float(p[2]) if p.size > 2 else 0.0)
    if pos == (0.0, 0.0, 0.0) and dec.target_xy is not None:
        pos = (float(dec.target_xy[0]), float(dec.target_xy[1]), 0.0)
    return state, int(dec.node_id), category, pos


def context_of(resp) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """The goal image's other objects from a DescribeGoalImage response: (category, box)
    pairs. Raises FrameError when the boxes do not come four values per category."""
    categories = list(resp.context_categories)
    boxes = np.asarray(resp.context_boxes, np.float32)
    if boxes.size != 4 * len(categories):
        raise FrameError(f"describe_goal_image: {boxes.size} context box values for "
                         f"{len(categories)} context categories (4 each)")
    return tuple((c, tuple(float(v) for v in b))
                 for c, b in zip(categories, boxes.reshape(-1, 4)) if c)


class DecisionNode(Node):
    def __init__(self):
        super().__init__("decision_node")
        from dgn_interfaces.action import NavigateToImage
        from dgn_interfaces.msg import DiscreteAction, InstanceObservationArray
        from dgn_interfaces.srv import DescribeGoalImage, QueryPriors
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import UInt64
        from std_srvs.srv import Trigger

        self.params = declare_parameters(self, PARAMETERS)
        p = self.params
        # validate the configuration now: a bad file is one error line at start-up
        self.dgn_cfg = self._make_config()
        ekg = ExternalKnowledgeGraph.load(p["ekg_file"] or None)
        check_ekg_for_config(self.dgn_cfg, ekg, p["ekg_file"] or "the shipped EKG")
        self.ekg_dict = ekg.to_dict()
        self.diag = NodeDiagnostics(self)
        self._DiscreteAction = DiscreteAction
        self._cond = threading.Condition()
        self._arrays: OrderedDict[int, tuple[object, float]] = OrderedDict()
        self._depths: OrderedDict[int, tuple[object, float]] = OrderedDict()
        self._info = None
        self._step_done = -1
        self._base_xy: tuple[float, float] | None = None
        self._base_path = 0.0
        self._sequence = 0
        self._busy = False
        self.navigator: Navigator | None = None
        # The action loop blocks while it waits for frames and step_done, so the topics,
        # clients and the action server live on a companion node spun by this node's own
        # multi-threaded executor (run_node spins the main node single-threaded).
        # (its own __node remap wins over the launcher's global one, so names stay unique)
        io = self.io = Node(f"{self.get_name()}_io", namespace=self.get_namespace(),
                            context=self.context,
                            cli_args=["--ros-args", "-r", f"__node:={self.get_name()}_io"])
        cb = ReentrantCallbackGroup()
        sq = sensor_qos(p["reliability"], depth=10)
        io.create_subscription(InstanceObservationArray, "dgn/observations", self.on_array, 10,
                               callback_group=cb)
        io.create_subscription(Image, "camera/camera/aligned_depth_to_color/image_raw",
                               self.on_depth, sq, callback_group=cb)
        io.create_subscription(CameraInfo, "camera/camera/color/camera_info", self.on_info, sq,
                               callback_group=cb)
        io.create_subscription(UInt64, "sim/step_done", self.on_step_done, 10,
                               callback_group=cb)
        self.poses = RobotPoses(io, p, on_error=self.diag.problem, on_update=self.on_pose,
                                odom_qos=sensor_qos(p["reliability"]))
        self.action_pub = io.create_publisher(
            DiscreteAction, "dgn/action",
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE))
        self.describe_client = io.create_client(DescribeGoalImage, "describe_goal_image",
                                                callback_group=cb)
        self.priors_client = io.create_client(QueryPriors, "query_priors", callback_group=cb)
        self.update_client = io.create_client(Trigger, "ekg/update_from_ikg", callback_group=cb)
        self.ikg_reset_client = io.create_client(Trigger, "ikg/reset", callback_group=cb)
        from dgn_interfaces.srv import GetIkg

        self.ikg_get_client = io.create_client(GetIkg, "ikg/get", callback_group=cb)
        self.server = ActionServer(io, NavigateToImage, "navigate_to_image",
                                   execute_callback=self.execute,
                                   goal_callback=self.on_goal, cancel_callback=self.on_cancel,
                                   callback_group=cb)
        self._executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self._executor.add_node(io)
        self._spin_thread = threading.Thread(target=self._spin_io, daemon=True)
        self._spin_thread.start()
        self.get_logger().info(f"decision node ready: action "
                               f"{io.resolve_topic_name('navigate_to_image')}")

    def _spin_io(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            self._executor.spin()
        except (ExternalShutdownException, KeyboardInterrupt):
            pass

    def close(self) -> None:
        """Stop the companion node's executor (called by run_node on shutdown)."""
        self._executor.shutdown(timeout_sec=2.0)
        self.server.destroy()
        self.io.destroy_node()

    def _make_config(self):
        p = self.params
        overrides = {"navigator": {"use_ekg": p["use_ekg"], "use_ikg": p["use_ikg"]},
                     "planning": {"move_step_m": p["move_step_m"],
                                  "rotate_step_deg": p["rotate_step_deg"]}}
        return load_dgn_config(p["dgn_config"] or None, overrides=overrides)

    # ---- inputs ---------------------------------------------------------------------------

    def on_array(self, msg) -> None:
        with self._cond:
            self._arrays[stamp_to_ns(msg.header.stamp)] = (msg, time.monotonic())
            while len(self._arrays) > 20:
                self._arrays.popitem(last=False)
            self._cond.notify_all()

    def on_depth(self, msg) -> None:
        with self._cond:
            self._depths[stamp_to_ns(msg.header.stamp)] = (msg, time.monotonic())
            while len(self._depths) > 20:
                self._depths.popitem(last=False)
            self._cond.notify_all()

    def on_info(self, msg) -> None:
        with self._cond:
            self._info = msg

    def on_step_done(self, msg) -> None:
        with self._cond:
            self._step_done = max(self._step_done, int(msg.data))
            self._cond.notify_all()

    def on_pose(self) -> None:
        """A TF or odometry update: add the base displacement to the path, wake the loop."""
        T = self.poses.latest_base_pose()
        with self._cond:
            if T is not None:
                x, y = float(T[0, 3]), float(T[1, 3])
                if self._base_xy is not None:
                    self._base_path += math.hypot(x - self._base_xy[0], y - self._base_xy[1])
                self._base_xy = (x, y)
            self._cond.notify_all()

    # ---- action ---------------------------------------------------------------------------

    def on_goal(self, goal_request):
        if self._busy:
            self.get_logger().warning("rejecting a goal: one is already running")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def on_cancel(self, goal_handle):
        return CancelResponse.ACCEPT

    def execute(self, goal_handle):
        """Run one goal. This blocks one thread of the node's own multi-threaded executor
        while the others keep serving the topics, service responses and cancel requests the
        loop waits for (an async callback would make rclpy's executor spin busily)."""
        from dgn_interfaces.action import NavigateToImage

        self._busy = True
        try:
            result = self.run_goal(goal_handle)
        except Exception as exc:  # noqa: BLE001 - a goal failure must not kill the node
            text = str(exc) if isinstance(exc, GoalAborted) else f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"goal aborted: {text}")
            self.diag.problem(f"goal aborted: {text}")
            goal_handle.abort()
            return NavigateToImage.Result(success=False, message=text)
        finally:
            self._busy = False
        if result.message == "canceled":
            goal_handle.canceled()
        else:
            goal_handle.succeed()
        return result

    def run_goal(self, goal_handle):
        from dgn_interfaces.action import NavigateToImage

        p = self.params
        goal = goal_handle.request
        feedback = NavigateToImage.Feedback(step=0, state="describing_goal")
        goal_handle.publish_feedback(feedback)
        category, keypoints, descriptors, appearance, surround, box, mask, context = \
            self.describe_goal(goal)
        geometry = self.goal_geometry(goal, box, mask, context)
        self.reset_ikg()
        nav = Navigator(self.dgn_cfg, ExternalKnowledgeGraph.from_dict(self.ekg_dict))
        self.navigator = nav
        nav.reset()
        self.resume_ikg(nav)
        max_steps = int(goal.max_steps) or p["max_steps"]
        nav.set_goal(self.goal_description(goal, category, keypoints, descriptors, appearance,
                                           surround, box, geometry), max_steps)
        self.get_logger().info(f"goal: {nav.goal.category}")
        if geometry is not None:
            h, w = geometry.depth_m.shape
            self.get_logger().info(f"place test: goal depth {w}x{h}, goal "
                                   f"{'mask' if geometry.mask is not None else 'box'}, "
                                   f"{len(geometry.context)} other objects")
        self.take_priors(nav)
        with self._cond:
            self._base_path = 0.0
            # The first frame is the newest one the camera sent (in the simulator the frame
            # published by sim/load_episode; nothing newer comes before the first action).
            # Its observation array may still be on the way; older ones may be stale.
            if self._depths:
                last_stamp = max(self._depths) - 1
            else:
                last_stamp = max(self._arrays, default=0) - 1
        steps, said_done, message = 0, False, ""
        result = NavigateToImage.Result()
        for _ in range(max_steps):  # as the harness: at most max_steps decisions, Done included
            if goal_handle.is_cancel_requested:
                message = "canceled"
                break
            frame = self.wait_frame(last_stamp, goal_handle)
            if frame is None:
                message = "canceled"
                break
            last_stamp = frame.stamp_ns
            t0 = time.perf_counter()
            action = nav.step(frame.observations, frame.depth_m, frame.K, frame.T_map_camera,
                              frame.robot_pose, frame.stamp_ns * 1e-9)
            self.diag.latency("decision", time.perf_counter() - t0)
            if action == "Done":
                said_done = True
                self.publish_action(action, frame.stamp_ns)
                self.diag.latency("frame_to_action", time.monotonic() - frame.received)
                message = "navigator said Done"
                break
            seq = self.publish_action(action, frame.stamp_ns)
            self.diag.latency("frame_to_action", time.monotonic() - frame.received)
            self.diag.count("actions")
            steps += 1
            state, node_id, cat, pos = feedback_fields(nav)
            feedback = NavigateToImage.Feedback(step=steps, state=state,
                                                current_subtarget_id=node_id,
                                                current_subtarget_category=cat)
            feedback.current_subtarget_position.x = pos[0]
            feedback.current_subtarget_position.y = pos[1]
            feedback.current_subtarget_position.z = pos[2]
            goal_handle.publish_feedback(feedback)
            if p["wait_for_step_done"] and not self.wait_step_done(seq, goal_handle):
                message = "canceled"
                break
        else:
            message = f"step budget of {max_steps} used up"
        goal_handle.publish_feedback(NavigateToImage.Feedback(step=steps, state="done"))
        with self._cond:
            path = self._base_path
        result.success = said_done and message != "canceled"
        result.steps = steps
        result.path_length = float(path)
        result.message = message
        self.diag.set("last_result", f"success={result.success} steps={steps} "
                                     f"path={path:.2f} ({message})")
        self.get_logger().info(f"goal finished: success={result.success} steps={steps} "
                               f"path_length={path:.2f} m ({message})")
        self.update_ekg()
        return result

    # ---- pieces of the loop ---------------------------------------------------------------

    def describe_goal(self, goal) -> tuple:
        """(category, keypoints, descriptors, colour histogram, surround histogram, box of
        the goal in the goal image or None, its mask as a sensor_msgs/Image or None, the goal
        image's other objects as (category, box) pairs) of the goal image."""
        from dgn_interfaces.srv import DescribeGoalImage

        p = self.params
        fallback = self.get_parameter("goal_category").value  # may be changed per goal
        reason = "describe_goal_image is not available"
        if self.describe_client.wait_for_service(timeout_sec=min(2.0, p["describe_timeout_s"])):
            req = DescribeGoalImage.Request(image=goal.goal_image, depth=goal.goal_depth)
            if goal.has_camera_info:
                req.camera_info = goal.camera_info
            # a second copy only after a quarter of the wait: describing costs a detector run
            resp = call_with_resend(self.describe_client, req, p["describe_timeout_s"],
                                    first_resend_s=p["describe_timeout_s"] / 4)
            if resp is not None and resp.success and resp.category:
                kp = np.asarray(resp.keypoints, np.float32).reshape(-1, 2)
                d = int(resp.descriptor_size)
                desc = (np.asarray(resp.descriptors, np.float32).reshape(-1, d) if d
                        else np.zeros((len(kp), 0), np.float32))
                app = np.asarray(resp.appearance, np.float32)
                sur = np.asarray(resp.surround, np.float32)
                self.get_logger().info(f"goal image described: {resp.category} "
                                       f"(score {resp.score:.2f}, {len(kp)} keypoints, "
                                       f"{'a' if app.size else 'no'} colour histogram)")
                box = tuple(float(v) for v in resp.bbox)
                try:
                    context = context_of(resp)
                except FrameError as exc:   # the goal is still described; its company is not
                    self.diag.problem(str(exc))
                    self.get_logger().warning(f"{exc}; the context test is left out")
                    context = ()
                return (resp.category, kp, desc, app, sur, box if box[2] > box[0] else None,
                        resp.mask if len(resp.mask.data) else None, context)
            reason = ("describe_goal_image timed out" if resp is None
                      else f"describe_goal_image failed: {resp.message or 'no category'}")
        if not fallback:
            raise GoalAborted(f"{reason} and the parameter goal_category is empty")
        self.get_logger().warning(f"{reason}; using goal_category '{fallback}'")
        return (fallback, np.zeros((0, 2), np.float32), np.zeros((0, 0), np.float32),
                np.zeros(0, np.float32), np.zeros(0, np.float32), None, None, ())

    def goal_description(self, goal, category: str, keypoints: np.ndarray,
                         descriptors: np.ndarray, appearance: np.ndarray, surround: np.ndarray,
                         box: tuple[float, ...] | None,
                         geometry: GoalImageGeometry | None) -> GoalDescription:
        """The goal as the navigator takes it, from describe_goal's parts: the keypoints and
        the colour histograms only where ``use_goal_keypoints`` and ``use_goal_appearance``
        allow them, and the share of the ring round the goal's box that the goal image holds
        (``surround_coverage``: a goal filling its image is not judged by its surround,
        ``decision.goal_surround_min_coverage``)."""
        p = self.params
        return GoalDescription(
            category,
            keypoints if p["use_goal_keypoints"] else np.zeros((0, 2), np.float32),
            descriptors if p["use_goal_keypoints"] else np.zeros((0, 0), np.float32),
            appearance if p["use_goal_appearance"] else np.zeros(0, np.float32),
            surround if p["use_goal_appearance"] else np.zeros(0, np.float32),
            geometry,
            surround_coverage(box, goal.goal_image.width, goal.goal_image.height))

    def goal_geometry(self, goal, box: tuple[float, ...] | None,
                      mask_msg=None, context=()) -> GoalImageGeometry | None:
        """The goal image's depth, intrinsics and the goal's box (and mask, when
        describe_goal_image gave one) and its other objects (``context``: (category, box)
        pairs), for the place test and the context test (``decision.goal_geometry_margin``,
        ``decision.goal_min_context`` of the DGN config): None without a goal depth or a box,
        or with both tests off. The intrinsics are the goal's camera_info, else the robot
        camera's when it has the goal image's size. A goal depth that cannot be used is
        reported and left out (the goal is still searched for by its category and looks)."""
        d = self.dgn_cfg.decision
        if box is None or not len(goal.goal_depth.data) or \
                (d.goal_geometry_margin <= 0 and d.goal_min_context <= 0):
            return None
        try:
            depth = depth_to_metres(goal.goal_depth, "goal depth image", max_m=1e9)
            info = goal.camera_info if goal.has_camera_info else self._info
            if info is None:
                raise FrameError("no camera_info with the goal and none from the camera yet")
            K = intrinsics_matrix(info, depth.shape[1], depth.shape[0], "goal camera_info")
            mask = None if mask_msg is None else \
                image_to_array(mask_msg, ("mono8",), "goal mask") > 0
            return GoalImageGeometry(depth, K, box, mask,
                                     tuple(GoalContextObject(c, b) for c, b in context))
        except (FrameError, ValueError) as exc:
            self.diag.problem(f"goal depth unusable for the place test ({exc})")
            self.get_logger().warning(f"goal depth unusable for the place test: {exc}")
            return None

    def take_priors(self, nav: Navigator) -> None:
        """The goal's EKG row from ekg_node: logged (``log_priors``) and, with
        ``priors_from_ekg_node``, written into the navigator's EKG copy, so that what the
        robot learned in earlier goals (``ekg/update_from_ikg``) steers this one."""
        from dgn_interfaces.srv import QueryPriors

        p, goal = self.params, nav.goal.category
        use = p["priors_from_ekg_node"] and p["use_ekg"]
        if not (use or p["log_priors"]):
            return
        ready = self.priors_client.wait_for_service(timeout_sec=2.0) if use else \
            self.priors_client.service_is_ready()
        resp = call_with_resend(self.priors_client, QueryPriors.Request(target_category=goal),
                                5.0) if ready else None
        source = f"ekg_file ({'ekg_node unavailable' if use else 'priors_from_ekg_node off'})"
        if resp is None or not resp.success:
            if use:
                self.diag.problem("priors_from_ekg_node: query_priors " + (
                    "is not available" if not ready else "gave no answer" if resp is None
                    else f"failed: {resp.message}") + "; using ekg_file's priors")
        elif use:
            try:
                known = nav.ekg.set_row(goal, {e.category: e.probability
                                               for e in resp.priors.priors})
                source = (f"ekg_node (revision {resp.priors.ekg_revision}, {known} of "
                          f"{len(resp.priors.priors)} categories known here)")
            except ValueError as exc:
                self.diag.problem(f"priors_from_ekg_node: {exc}; using ekg_file's priors")
        if p["log_priors"]:
            top = nav.ekg.top(goal, 5)
            self.get_logger().info(f"priors from {source}: " + ", ".join(
                f"{c} {v:.3f}" for c, v in top))

    def reset_ikg(self) -> None:
        from std_srvs.srv import Trigger

        if not self.params["reset_ikg_on_goal"]:
            return
        if not self.ikg_reset_client.wait_for_service(timeout_sec=2.0):
            self.diag.problem("reset_ikg_on_goal: ikg/reset is not available")
            return
        resp = call_with_resend(self.ikg_reset_client, Trigger.Request(), 5.0)
        if resp is None or not resp.success:
            self.diag.problem("ikg/reset failed" + (f": {resp.message}" if resp else ""))

    def resume_ikg(self, nav: Navigator) -> None:
        """Seed the navigator with ikg_node's graph (``resume_ikg``, robot keeping its map)."""
        from dgn_interfaces.srv import GetIkg

        p = self.params
        if p["reset_ikg_on_goal"] or not p["resume_ikg"] or not p["use_ikg"]:
            return
        if not self.ikg_get_client.wait_for_service(timeout_sec=2.0):
            self.diag.problem("resume_ikg: ikg/get is not available (is ikg_node running?): "
                              "starting from an empty IKG")
            return
        resp = call_with_resend(self.ikg_get_client, GetIkg.Request(), 10.0, first_resend_s=1.0)
        if resp is None or not resp.success:
            self.diag.problem("resume_ikg: ikg/get failed" +
                              (f": {resp.message}" if resp else " (no answer in 10 s)") +
                              "; starting from an empty IKG")
            return
        import json

        try:
            n = nav.resume_ikg(json.loads(resp.graph_json), where="ikg/get")
        except ValueError as exc:  # IKGFormatError, JSONDecodeError
            self.diag.problem(f"resume_ikg: {exc}; starting from an empty IKG")
            return
        self.get_logger().info(f"resumed the IKG of ikg_node: {n} nodes, revision "
                               f"{resp.revision}")

    def update_ekg(self) -> None:
        from std_srvs.srv import Trigger

        if not self.params["update_ekg_at_end"] or not self.update_client.service_is_ready():
            return
        # sent once: a second copy would count the IKG into the EKG twice
        resp = call_with_resend(self.update_client, Trigger.Request(), 5.0, first_resend_s=None)
        if resp is not None:
            self.get_logger().info(f"ekg/update_from_ikg: {resp.success} {resp.message}")

    def wait_frame(self, after_ns: int, goal_handle) -> FrameInput | None:
        """The oldest observation array newer than ``after_ns`` with its depth (None: cancel)."""
        deadline = time.monotonic() + self.params["step_timeout_s"]
        with self._cond:
            while True:
                if goal_handle.is_cancel_requested:
                    return None
                newer = [s for s in self._arrays if s > after_ns]
                # a newer depth frame means the array of this stamp will not get its depth
                for s in sorted(newer):
                    if s in self._depths and self._info is not None:
                        msg, received = self._arrays[s]
                        return self._convert(msg, self._depths[s][0], self._info, received)
                    if any(d > s for d in self._depths) and time.monotonic() > deadline - \
                            0.5 * self.params["step_timeout_s"]:
                        msg, received = self._arrays[s]
                        self.diag.problem(f"no depth image for the observations at {s} ns: "
                                          "deciding without the occupancy update")
                        return self._convert(msg, None, None, received)
                # perception skipped a frame (it does for a depth image without valid pixels,
                # a stale pose...): after observation_wait_s decide on it with no detections,
                # the camera pose from TF or odometry - the lock-step loop must go on
                now = time.monotonic()
                for s in sorted(d for d in self._depths if d > after_ns and d not in self._arrays):
                    depth_msg, received = self._depths[s]
                    if now - received >= self.params["observation_wait_s"] and \
                            self._info is not None:
                        frame = self._convert_without_observations(s, depth_msg, received)
                        if frame is not None:
                            self.diag.problem(f"no observation array for the frame at {s} ns "
                                              f"after {self.params['observation_wait_s']} s: "
                                              "deciding with no detections")
                            return frame
                if time.monotonic() > deadline:
                    raise GoalAborted(f"no observation array newer than {after_ns} ns within "
                                      f"{self.params['step_timeout_s']} s (is perception_node "
                                      "running?)")
                self._cond.wait(0.1)

    def _convert_without_observations(self, stamp_ns: int, depth_msg,
                                      received) -> FrameInput | None:
        """The frame with no detections, or None while its pose is unknown."""
        try:
            T_map_base, T_map_camera = self.poses.poses_at(stamp_ns, depth_msg.header.frame_id)
        except FrameError:
            return None
        yaw = math.atan2(T_map_base[1, 0], T_map_base[0, 0])
        depth, K = self._depth_and_k(depth_msg, self._info)
        return FrameInput(stamp_ns, [], depth, K, T_map_camera,
                          (float(T_map_base[0, 3]), float(T_map_base[1, 3]), yaw), received)

    def _depth_and_k(self, depth_msg, info):
        try:
            depth = depth_to_metres(depth_msg, max_m=self.params["depth_max_m"])
            return depth, intrinsics_matrix(info, depth.shape[1], depth.shape[0])
        except FrameError as exc:
            self.diag.problem(f"depth/camera_info unusable ({exc}): no occupancy update")
            return None, None

    def _convert(self, msg, depth_msg, info, received) -> FrameInput:
        obs = observations_from_msg(msg)
        T = pose_matrix(msg.camera_pose.position, msg.camera_pose.orientation)
        depth, K = self._depth_and_k(depth_msg, info) if depth_msg is not None else (None, None)
        return FrameInput(stamp_to_ns(msg.header.stamp), obs, depth, K, T,
                          robot_pose_from_msg(msg.robot_pose), received)

    def publish_action(self, action: str, stamp_ns: int) -> int:
        from dgn_ros.nodes.ros_conversions import ns_to_stamp

        self._sequence += 1
        msg = self._DiscreteAction(action=action, sequence=self._sequence)
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.header.frame_id = "base_link"
        self.action_pub.publish(msg)
        return self._sequence

    def wait_step_done(self, seq: int, goal_handle) -> bool:
        deadline = time.monotonic() + self.params["step_timeout_s"]
        with self._cond:
            while self._step_done < seq:
                if goal_handle.is_cancel_requested:
                    return False
                if time.monotonic() > deadline:
                    raise GoalAborted(f"sim/step_done for action {seq} not seen within "
                                      f"{self.params['step_timeout_s']} s (is sim_node running?)")
                self._cond.wait(0.1)
        return True


def main(argv: list[str] | None = None) -> int:
    return run_node(DecisionNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
