"""The whole graph as separate processes on loopback DDS solves sim episodes, and its success
rate matches the in-process dgn-eval harness on the same episodes (issue 6).

Episodes: N = 3 drawn on house 1 of the shared single-room set at 160x120 with a 200-step
budget (the in-process run takes about 2 s; the graph about a minute). The in-process side is
``run_house`` with the ``dgn`` agent and ground-truth perception (what ``dgn-eval --agents dgn``
runs); the graph side is ``dgn-launch launch_scripts/sim.yaml`` (detector ground_truth), and
for each episode ``sim/load_episode`` then the ``navigate_to_image`` action with the returned
goal image, described by perception_node (neither side is told the episode's target category);
success = the decision node said Done and the final odometry pose lies within the episode's
success distance of the target (the harness's rule).

Tolerance: SR equal within 1 episode of 3. The decision logic is the same Navigator object,
the goal-image rule is the same function (dgn_ros.perception.goal.choose_goal) and both see
the same vocabulary and 30-pixel visibility threshold, but the inputs are not bit-identical:
the graph's observations come from perception_node's pipeline (its own 3-D lifting; no
keypoints on either side: sim.yaml's ``keypoints`` is none like the harness), and depth travels as 16UC1 millimetres instead of
float metres. A small difference in an instance position can change one decision and with it
one episode's outcome; a systematic fault (wrong frames, stale poses, a broken loop) changes
more than one. (Measured on this machine: all 3 episodes agree, steps 31/31, 54/54, 10/12.)
"""

from __future__ import annotations

import math

import pytest

from graph_helpers import wait_future, wait_until
from ros_procs import REPO, tool

from dgn_ros.nodes.service_call import call_with_resend

HOUSES = "single-room.jsonl.gz"
HOUSE_INDEX = 1
SIM_CFG = {"simulator": {"width": 160, "height": 120},
           "episodes": {"episodes_per_house": 3, "max_steps": 200}}


@pytest.fixture(scope="module")
def in_process():
    from dgn_ros.paths import data_dir
    from dgn_ros.sim.config import config_from_dict
    from dgn_ros.sim.evaluation import HouseJob, run_house

    houses = str(data_dir() / "houses" / HOUSES)
    out = run_house(HouseJob(houses, HOUSE_INDEX, ["dgn"], config_from_dict(SIM_CFG), count=3))
    assert not out.skipped, out.skipped
    assert len(out.episodes) == 3
    return houses, out


def test_graph_success_rate_matches_in_process(in_process, procs, ros_env, client_node,
                                               tmp_path):
    import yaml
    from nav_msgs.msg import Odometry
    from dgn_ros.tools.action_client import LockedActionClient

    from action_msgs.msg import GoalStatus

    from dgn_interfaces.action import NavigateToImage
    from dgn_interfaces.srv import LoadEpisode
    from dgn_ros.nodes.ros_conversions import yaw_from_quaternion
    from dgn_ros.sim.episodes import save_episodes

    houses, out = in_process
    episodes_file = tmp_path / "episodes.json"
    save_episodes(episodes_file, out.episodes)
    sim_cfg = tmp_path / "sim.yaml"
    sim_cfg.write_text(yaml.safe_dump(SIM_CFG))
    sim_params = tmp_path / "sim_node.yaml"
    sim_params.write_text(yaml.safe_dump({"/**/sim_node": {"ros__parameters": {
        "houses_file": houses, "config_file": str(sim_cfg)}}}))
    graph = procs([tool("dgn-launch"), REPO / "launch_scripts" / "sim.yaml",
                   f"sim_params:={sim_params}",
                   f"ikg_save_file:={tmp_path / 'ikg.json'}"], ros_env)
    graph.wait_for(r"\[decision_node\].*decision node ready", timeout=90)
    graph.wait_for(r"\[perception_node\].*ready", timeout=90)

    node = client_node
    poses = []
    node.create_subscription(Odometry, "odom", lambda m: poses.append(
        (m.pose.pose.position.x, m.pose.pose.position.y,
         yaw_from_quaternion(m.pose.pose.orientation))), 10)
    load = node.create_client(LoadEpisode, "sim/load_episode")
    assert load.wait_for_service(timeout_sec=60)
    action = LockedActionClient(node, NavigateToImage, "navigate_to_image")
    assert action.wait_for_server(timeout_sec=60)

    # every consumer of the camera topics has been discovered (the simulator publishes one
    # frame per load/action: a frame sent before discovery finished would be lost)
    wait_until(lambda: node.count_subscribers("camera/camera/color/image_raw") >= 1 and
               node.count_subscribers("camera/camera/aligned_depth_to_color/image_raw") >= 2
               and node.count_subscribers("dgn/observations") >= 2 and
               node.count_subscribers("dgn/action") >= 1 and
               node.count_subscribers("/tf") >= 3 and
               node.count_subscribers("/tf_static") >= 3, 60, "graph connected")

    rows = []
    for i, ep in enumerate(out.episodes):
        resp = call_with_resend(load, LoadEpisode.Request(
            episodes_file=str(episodes_file), episode_index=i), 60, first_resend_s=10.0)
        assert resp is not None, "sim/load_episode: no answer"
        assert resp.success, resp.message
        wait_until(lambda: poses and math.hypot(poses[-1][0] - ep.start[0],
                                                poses[-1][1] - ep.start[1]) < 1e-3,
                   30, "odometry at the episode's start")
        goal = NavigateToImage.Goal(goal_image=resp.goal_image, goal_depth=resp.goal_depth,
                                    has_camera_info=True,
                                    camera_info=resp.goal_camera_info, max_steps=ep.max_steps)
        handle = wait_future(action.send_goal_async(goal), 30)
        assert handle.accepted
        res = wait_future(handle.get_result_async(), 240)
        result = res.result
        assert res.status == GoalStatus.STATUS_SUCCEEDED, result.message  # not aborted
        wait_until(lambda: len(poses) > 0, 5)
        x, y, _ = poses[-1]
        dist = ep.distance_to_target(x, y)
        success = bool(result.success and dist <= ep.success_distance)
        ref = next(r for r in out.results if r.episode_id == ep.episode_id)
        goal_line = [ln for ln in graph.lines if "[decision_node]" in ln and "]: goal: " in ln]
        rows.append((ep.episode_id, ep.target_category, ref.success, ref.steps, success,
                     result.steps, round(dist, 2), result.message,
                     goal_line[-1].rsplit("goal: ", 1)[-1] if goal_line else "?"))
    print("\nepisode, target, in-process success, steps, graph success, steps, final dist, "
          "msg, graph goal category")
    for row in rows:
        print(*row, sep=", ")
    # the goal's depth and mask reach the navigator's place test, as in the harness, and the
    # goal image's other objects its context test
    place = [ln for ln in graph.lines if "[decision_node]" in ln and
             "place test: goal depth" in ln and "goal mask" in ln]
    assert len(place) == len(rows)
    assert any(" other objects" in ln and ", 0 other objects" not in ln for ln in place), place
    sr_in = sum(r[2] for r in rows)
    sr_graph = sum(r[4] for r in rows)
    assert abs(sr_in - sr_graph) <= 1, rows
    # the graph solves episodes at all (the in-process run solves 2 of these 3)
    assert sr_graph >= 1, rows
