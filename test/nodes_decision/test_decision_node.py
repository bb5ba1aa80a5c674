"""decision_node as a separate process against a lock-step stand-in simulator in the test
(graph_helpers.FakeSim): the action loop, feedback, sequences, cancel, the goal_category
fallback without describe_goal_image, a goal started from ikg_node's persistent IKG, and the
message conversions."""

import numpy as np
import pytest

from graph_helpers import FakeSim, wait_future, wait_until
from ros_procs import record_action_feedback, tool


def start_decision(procs, ros_env, *params):
    # the fake world publishes odometry, no TF: the odom pose source
    args = [tool("decision_node"), "--ros-args", "-p", "log_priors:=false",
            "-p", "pose_source:=odom",
            "-p", "describe_timeout_s:=0.5", "-p", "step_timeout_s:=20.0"]
    for p in params:
        args += ["-p", p]
    node = procs(args, ros_env)
    node.wait_for(r"decision node ready", timeout=40)
    return node


def action_client(client_node):
    from dgn_ros.tools.action_client import LockedActionClient

    from dgn_interfaces.action import NavigateToImage

    client = LockedActionClient(client_node, NavigateToImage, "navigate_to_image")
    assert client.wait_for_server(timeout_sec=20.0)
    return client, NavigateToImage


def goal_image_msg():
    from dgn_ros.nodes.ros_conversions import array_to_image

    return array_to_image(np.zeros((48, 64, 3), np.uint8), "rgb8")


def run_goal(client_node, sim, max_steps: int):
    """Send one goal once the FakeSim is connected and has sent its first frame; returns the
    result and the feedback recorded from the action's topic."""
    sim.wait_connected()
    sim.publish_frame()
    client, Action = action_client(client_node)
    feedback = record_action_feedback(client_node, Action, "navigate_to_image")
    handle = wait_future(client.send_goal_async(Action.Goal(goal_image=goal_image_msg(),
                                                            max_steps=max_steps)), 20)
    assert handle.accepted
    return wait_future(handle.get_result_async(), 90).result, feedback


def test_goal_runs_lock_step_with_feedback_and_result(procs, ros_env, client_node):
    dec = start_decision(procs, ros_env, "goal_category:=Television")
    sim = FakeSim(client_node, objects=[("Television", 1.5, 0.0), ("Sofa", -1.0, 1.0)])
    result, feedback = run_goal(client_node, sim, max_steps=40)
    # feedback travels on its own topic: the last one ("done") may come after the result,
    # which is why the test records the feedback topic itself
    wait_until(lambda: feedback and feedback[-1].state == "done", 10, "the final feedback")
    dec.wait_for(r"using goal_category 'Television'", timeout=5)
    moves = [a for a, _ in sim.actions if a != "Done"]
    assert result.steps == len(moves) <= 40
    seqs = [s for _, s in sim.actions]
    assert seqs == list(range(1, len(seqs) + 1))      # increasing, no gaps
    steps = [f.step for f in feedback if f.state not in ("describing_goal", "done")]
    assert steps == list(range(1, result.steps + 1))  # one feedback per step
    assert feedback[0].state == "describing_goal" and feedback[-1].state == "done"
    # the goal stands 1.5 m ahead in plain view: the navigator approaches it and says Done
    assert result.success and sim.actions[-1][0] == "Done"
    # the sub-target of the approach is the IKG node of the television, at its position
    tv = [f for f in feedback if f.current_subtarget_category == "Television"]
    assert tv and tv[0].state in ("approaching", "verifying")
    assert tv[0].current_subtarget_position.x == pytest.approx(1.5, abs=0.01)
    assert result.message == "navigator said Done"
    assert result.path_length == pytest.approx(0.25 * sum(a.startswith("Move") for a in moves),
                                               abs=1e-3)


def test_cancel_and_budget(procs, ros_env, client_node):
    start_decision(procs, ros_env, "goal_category:=Toilet")
    sim = FakeSim(client_node, objects=[("Sofa", -1.0, 1.0)], wall_m=4.0)
    sim.wait_connected()
    sim.publish_frame()
    client, Action = action_client(client_node)
    feedback = []
    handle = wait_future(client.send_goal_async(
        Action.Goal(goal_image=goal_image_msg(), max_steps=400),
        feedback_callback=lambda m: feedback.append(m.feedback)), 20)
    wait_until(lambda: len(feedback) >= 4, 60, "4 feedback messages")
    wait_future(handle.cancel_goal_async(), 20)
    res = wait_future(handle.get_result_async(), 30)
    assert res.result.message == "canceled" and not res.result.success
    # the budget: with a step budget of 3 the goal ends after 3 actions, unsuccessful
    n_before = len(sim.actions)
    handle = wait_future(client.send_goal_async(Action.Goal(goal_image=goal_image_msg(),
                                                            max_steps=3)), 20)
    r = wait_future(handle.get_result_async(), 60).result
    if r.message != "navigator said Done":
        assert not r.success and r.steps == 3 and "step budget of 3" in r.message
    assert len(sim.actions) - n_before == r.steps + (1 if r.success else 0)


def test_goal_without_category_is_aborted_clearly(procs, ros_env, client_node):
    dec = start_decision(procs, ros_env)
    client, Action = action_client(client_node)
    handle = wait_future(client.send_goal_async(Action.Goal(goal_image=goal_image_msg())), 20)
    res = wait_future(handle.get_result_async(), 30)
    assert not res.result.success
    assert "describe_goal_image is not available" in res.result.message
    assert "goal_category is empty" in res.result.message
    dec.wait_for(r"goal aborted", timeout=5)


def test_goal_starts_from_the_ikg_node_graph(procs, ros_env, client_node, tmp_path):
    """A robot that keeps its map: ikg_node resumes its saved IKG (a television 1.5 m ahead,
    seen in an earlier session); at the goal's start decision_node asks ikg/get and heads for
    it at once, although the camera never reports it this time."""
    from dgn_ros.core.ekg import ExternalKnowledgeGraph
    from dgn_ros.core.ikg import InternalKnowledgeGraph
    from dgn_ros.core.observation import InstanceObservation

    ikg = InternalKnowledgeGraph(ExternalKnowledgeGraph.load().categories)
    ikg.add_observations([InstanceObservation(
        "Television", 0.9, (0.0, 0.0, 1.0, 1.0), np.array([1.5, 0.0, 0.5]),
        np.zeros((0, 2), np.float32), np.zeros((0, 0), np.float32), 1.0)], None, (0.0, 0.0))
    ikg.save(tmp_path / "ikg.json")
    ikg_node = procs([tool("ikg_node"), "--ros-args", "-p", f"save_file:={tmp_path / 'ikg.json'}",
                      "-p", "use_depth_grid:=false"], ros_env)
    ikg_node.wait_for(r"resumed IKG from .*: 1 nodes", timeout=40)
    dec = start_decision(procs, ros_env, "goal_category:=Television")
    sim = FakeSim(client_node, objects=[])  # nothing in view, ever
    result, feedback = run_goal(client_node, sim, max_steps=30)
    dec.wait_for(r"resumed the IKG of ikg_node: 1 nodes", timeout=5)
    wait_until(lambda: feedback and feedback[-1].state == "done", 10, "the final feedback")
    first = next(f for f in feedback if f.state not in ("describing_goal",))
    assert first.step == 1 and first.current_subtarget_category == "Television"
    assert first.current_subtarget_position.x == pytest.approx(1.5, abs=0.01)
    assert result.success and result.steps <= 6  # straight there: no look-around, no search
    assert sim.actions[0][0] == "MoveAhead"


def test_goal_takes_its_priors_from_the_ekg_node(procs, ros_env, client_node, tmp_path):
    """priors_from_ekg_node: the goal's EKG row is ekg_node's (what the robot learned online),
    not ekg_file's. The two files disagree on what is found near a toilet, and the first
    instance the robot heads for follows ekg_node's row."""
    from dgn_ros.core.ekg import ExternalKnowledgeGraph

    def ekg_file(name, near):
        ekg = ExternalKnowledgeGraph.load()
        ekg.set_row("Toilet", {near: 0.6, "Toilet": 0.39, ({"Bed", "Sofa"} - {near}).pop(): 0.01})
        return ekg.save(tmp_path / name)

    served, own = ekg_file("served.json", "Bed"), ekg_file("own.json", "Sofa")
    ekg_node = procs([tool("ekg_node"), "--ros-args", "-p", f"ekg_file:={served}"], ros_env)
    ekg_node.wait_for(r"ready", timeout=40)
    dec = start_decision(procs, ros_env, "goal_category:=Toilet", f"ekg_file:={own}",
                         "log_priors:=true", "resume_ikg:=false")
    sim = FakeSim(client_node, objects=[("Bed", 1.5, 0.0), ("Sofa", -1.5, 0.0)], wall_m=4.0)
    _, feedback = run_goal(client_node, sim, max_steps=12)
    dec.wait_for(r"priors from ekg_node \(revision 0, \d+ of \d+ categories known here\): "
                 r"Bed 0\.600", timeout=5)
    first = next(f for f in feedback if f.current_subtarget_category)
    assert first.current_subtarget_category == "Bed"


def test_observation_array_conversion():
    from dgn_interfaces.msg import InstanceObservation, InstanceObservationArray

    from dgn_ros.nodes.decision_node import observations_from_msg
    from dgn_ros.nodes.ros_conversions import FrameError

    arr = InstanceObservationArray()
    o = InstanceObservation(category="Chair", score=0.5, bbox=[1.0, 2.0, 3.0, 4.0])
    o.position.x, o.position.y, o.position.z = 1.0, 2.0, 0.3
    o.keypoints = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    o.descriptors = [float(v) for v in range(12)]
    o.descriptor_size = 4
    o.stamp.sec = 3
    o.appearance = [0.0, 7.0, 2.0]
    o.surround = [4.0]
    o.footprint = [1.05, 2.05, 1.15, 2.05]
    arr.observations.append(o)
    (ob,) = observations_from_msg(arr)
    assert ob.footprint.dtype == np.float32 and ob.footprint.shape == (2, 2)
    assert np.allclose(ob.footprint[1], [1.15, 2.05])
    assert ob.appearance.dtype == np.float32 and list(ob.appearance) == [0.0, 7.0, 2.0]
    assert ob.surround.dtype == np.float32 and list(ob.surround) == [4.0]
    assert ob.category == "Chair" and ob.bbox == (1.0, 2.0, 3.0, 4.0)
    assert np.allclose(ob.position, [1.0, 2.0, 0.3]) and ob.stamp == pytest.approx(3.0)
    assert ob.keypoints.shape == (3, 2) and ob.descriptors.shape == (3, 4)
    assert ob.descriptors[2, 3] == 11.0
    o.descriptor_size = 5
    with pytest.raises(FrameError, match="12 descriptor values for 3 keypoints x 5"):
        observations_from_msg(arr)
    o.descriptor_size = 4
    o.footprint = [1.0, 2.0, 3.0]
    with pytest.raises(FrameError, match=r"observations\[0\]: 3 footprint values, not"):
        observations_from_msg(arr)
    o.footprint = [1.0, float("nan")]
    with pytest.raises(FrameError, match="footprint has a non-finite value"):
        observations_from_msg(arr)


def test_goal_geometry_from_the_goal_message_and_its_bad_input():
    """decision_node's input to the place test: the goal's depth with its camera_info (or the
    camera's) and the goal's mask; what it cannot use is reported and left out."""
    import types

    from dgn_interfaces.action import NavigateToImage

    from dgn_ros.core.config import load_config
    from dgn_ros.nodes.decision_node import DecisionNode
    from dgn_ros.nodes.ros_conversions import array_to_image, camera_info_from_k

    problems, warnings = [], []
    node = types.SimpleNamespace(
        dgn_cfg=load_config(), _info=None,
        diag=types.SimpleNamespace(problem=problems.append),
        get_logger=lambda: types.SimpleNamespace(warning=warnings.append))
    K = np.array([[4.0, 0, 3.5], [0, 4.0, 2.5], [0, 0, 1]])
    goal = NavigateToImage.Goal(goal_depth=array_to_image(np.full((6, 8), 1500, np.uint16),
                                                          "16UC1"),
                                has_camera_info=True, camera_info=camera_info_from_k(K, 8, 6))
    mask = np.zeros((6, 8), np.uint8)
    mask[2:4, 3:5] = 255
    geo = DecisionNode.goal_geometry(node, goal, (3.0, 2.0, 5.0, 4.0),
                                     array_to_image(mask, "mono8"))
    assert geo.depth_m[0, 0] == pytest.approx(1.5) and np.allclose(geo.K, K)
    assert geo.mask.sum() == 4 and geo.box_xyxy == (3.0, 2.0, 5.0, 4.0)
    assert DecisionNode.goal_geometry(node, goal, (3.0, 2.0, 5.0, 4.0)).mask is None
    assert not problems
    # the goal image's other objects, from describe_goal_image's answer
    from dgn_interfaces.srv import DescribeGoalImage

    from dgn_ros.nodes.decision_node import context_of
    from dgn_ros.nodes.ros_conversions import FrameError

    answer = DescribeGoalImage.Response(context_categories=["Sofa", "Television"],
                                        context_boxes=[0.0, 1.0, 2.0, 3.0, 4.0, 1.0, 7.0, 5.0])
    context = context_of(answer)
    assert context == (("Sofa", (0.0, 1.0, 2.0, 3.0)), ("Television", (4.0, 1.0, 7.0, 5.0)))
    geo = DecisionNode.goal_geometry(node, goal, (3.0, 2.0, 5.0, 4.0), None, context)
    assert [(o.category, o.box_xyxy, o.mask) for o in geo.context] == \
        [("Sofa", (0.0, 1.0, 2.0, 3.0), None), ("Television", (4.0, 1.0, 7.0, 5.0), None)]
    assert context_of(DescribeGoalImage.Response()) == ()
    answer.context_boxes = [0.0, 1.0, 2.0]
    with pytest.raises(FrameError, match="3 context box values for 2 context categories"):
        context_of(answer)
    # no box (the goal_category fallback) or no depth: no test, nothing to report
    assert DecisionNode.goal_geometry(node, goal, None) is None
    assert DecisionNode.goal_geometry(node, NavigateToImage.Goal(), (3.0, 2.0, 5.0, 4.0)) is None
    assert not problems
    # intrinsics of another size; none at all; a depth in the wrong encoding
    goal.camera_info = camera_info_from_k(K, 16, 12)
    assert DecisionNode.goal_geometry(node, goal, (3.0, 2.0, 5.0, 4.0)) is None
    assert "goal camera_info: describes 16x12 but the image is 8x6" in problems[-1]
    goal.has_camera_info = False
    assert DecisionNode.goal_geometry(node, goal, (3.0, 2.0, 5.0, 4.0)) is None
    assert "no camera_info with the goal and none from the camera yet" in problems[-1]
    node._info = camera_info_from_k(K, 8, 6)               # the camera's, of the same size
    assert DecisionNode.goal_geometry(node, goal, (3.0, 2.0, 5.0, 4.0)) is not None
    goal.goal_depth = array_to_image(np.zeros((6, 8, 3), np.uint8), "rgb8")
    assert DecisionNode.goal_geometry(node, goal, (3.0, 2.0, 5.0, 4.0)) is None
    assert "goal depth image" in problems[-1] and len(warnings) == len(problems) == 3


def test_goal_description_carries_the_share_of_the_ring_its_image_holds():
    """decision_node's goal for the navigator: the surround coverage of the goal's box in the
    goal image (a goal filling the image is not judged by its surround), and the keypoints
    and colours only where its parameters allow them."""
    import types

    from dgn_interfaces.action import NavigateToImage

    from dgn_ros.nodes.decision_node import DecisionNode
    from dgn_ros.nodes.ros_conversions import array_to_image

    node = types.SimpleNamespace(params={"use_goal_keypoints": True,
                                         "use_goal_appearance": True})
    goal = NavigateToImage.Goal(goal_image=array_to_image(np.zeros((6, 8, 3), np.uint8),
                                                          "rgb8"))
    kp, desc = np.zeros((3, 2), np.float32), np.ones((3, 4), np.float32)
    app, sur = np.ones(4, np.float32), np.full(4, 2.0, np.float32)

    def describe(box, **params):
        node.params.update(params)
        return DecisionNode.goal_description(node, goal, "Fridge", kp, desc, app, sur, box,
                                             None)

    full = describe((0.0, 0.0, 7.0, 5.0))                 # the fridge fills the image
    assert full.surround_coverage == pytest.approx(0.0) and full.category == "Fridge"
    assert len(full.descriptors) == 3 and full.surround.size == 4
    assert describe((3.0, 2.0, 4.0, 3.0)).surround_coverage == pytest.approx(1.0)
    assert describe(None).surround_coverage == 1.0        # the goal_category fallback
    bare = describe((3.0, 2.0, 4.0, 3.0), use_goal_keypoints=False, use_goal_appearance=False)
    assert bare.descriptors.size == 0 and bare.appearance.size == bare.surround.size == 0


def test_room_weight_with_an_ekg_file_lacking_room_types_stops_at_start(ros_env, tmp_path):
    """decision.frontier_room_weight_m needs the EKG file's room-type counts: an EKG written
    before them is refused at start-up, one error line naming the file, not at the first
    goal."""
    import json
    import subprocess

    from dgn_ros.core.ekg import ExternalKnowledgeGraph
    from dgn_ros.paths import config_dir

    old = ExternalKnowledgeGraph.load().to_dict()
    old.pop("room_types")
    ekg = tmp_path / "old-ekg.json"
    ekg.write_text(json.dumps(old))
    cfg = tmp_path / "dgn.yaml"
    cfg.write_text((config_dir() / "dgn.yaml").read_text().replace(
        "frontier_room_weight_m: 0.0", "frontier_room_weight_m: 1.5"))
    out = subprocess.run([tool("decision_node"), "--ros-args", "-p", f"ekg_file:={ekg}",
                          "-p", f"dgn_config:={cfg}"], env=ros_env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    errors = [x for x in out.stderr.splitlines() if "error" in x]
    assert len(errors) == 1 and errors[0].startswith(
        "decision_node: error: decision.frontier_room_weight_m needs an EKG file with "
        f"room-type counts ('room_types'); {ekg} has none"), out.stderr
    assert "Traceback" not in out.stderr
