"""dgn-demo (``make demo``): the whole DGN node graph navigates to an image goal in the simulator.

1. Draws one episode on a dev house (deterministic by seed) with the evaluation harness's own
   episode generator, so ℓ and the success rule are those of ``dgn-eval``.
2. Starts ``launch_scripts/sim.yaml`` with ``dgn-launch`` (sim_node, perception_node, ikg_node,
   ekg_node, decision_node, planner_node as separate processes on loopback DDS).
3. Loads the episode through ``sim/load_episode``, sends its goal image to the
   ``navigate_to_image`` action, prints the feedback, and prints the result: the node's own
   verdict (it said Done) and the ground truth (within 1 m of the target, SPL).
4. Writes ``trajectory.png`` (walls, objects, shortest path, the robot's path from odometry,
   start, goal), ``result.json`` and the graph's log under ``--out``.

    dgn-demo --house 2 --out out/demo
"""

from __future__ import annotations

import argparse
import fcntl
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from dgn_ros.nodes.service_call import call_with_resend, wait_on_other_thread
from dgn_ros.paths import REPO_ROOT, data_dir
from dgn_ros.tools.cli import ToolError, run_tool
from dgn_ros.tools.ros_env import ros_environment

PROG = "dgn-demo"


def _free_domain() -> tuple[int, int]:
    """A ROS domain no other dgn_ros graph on this machine holds (lock file, kept open)."""
    candidates = list(range(1, 102))
    random.shuffle(candidates)
    for domain in candidates:
        fd = os.open(Path(tempfile.gettempdir()) / f"dgn_ros_domain_{domain}.lock",
                     os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return domain, fd
        except OSError:
            os.close(fd)
    raise ToolError("every ROS domain 1..101 is held by another dgn_ros graph")


def _wait(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise ToolError(f"{what} did not happen within {timeout:g} s (see the graph log)")
        time.sleep(0.05)


def _result_of(future, timeout: float, what: str):
    if not wait_on_other_thread(future, timeout):
        raise ToolError(f"{what}: no answer within {timeout:g} s")
    return future.result()


def draw_episode(houses: str, house: int, seed: int, config_path: Path):
    """One episode and the house layout for the picture (the harness's generator)."""
    from dgn_ros.sim.config import load_config, with_overrides
    from dgn_ros.sim.evaluation import HouseJob, run_house

    cfg = with_overrides(load_config(config_path), "episodes", seed=seed)
    outcome = run_house(HouseJob(houses, house, [], cfg, count=1))
    if outcome.skipped or not outcome.episodes:
        raise ToolError(f"{houses}: house {house}: {outcome.skipped or 'no episode found'}")
    return outcome


def _demo(argv: list[str] | None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--houses", default=str(data_dir() / "houses" / "dev.jsonl.gz"))
    p.add_argument("--house", type=int, default=0, help="house index in --houses")
    p.add_argument("--seed", type=int, default=0, help="episode seed")
    p.add_argument("--config", default=str(REPO_ROOT / "config" / "sim.yaml"),
                   help="simulator config (image size, robot, episodes)")
    p.add_argument("--detector", default="ground_truth",
                   help="perception_node detector backend (ground_truth, nanodet, ...)")
    p.add_argument("--out", default="out/demo-graph")
    p.add_argument("--timeout", type=float, default=600.0, help="seconds for the navigation")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from dgn_ros.sim.episodes import save_episodes

    outcome = draw_episode(args.houses, args.house, args.seed, Path(args.config))
    ep = outcome.episodes[0]
    episodes_file = out / "episodes.json"
    save_episodes(episodes_file, outcome.episodes)
    sim_params = out / "sim_node.yaml"
    sim_params.write_text(yaml.safe_dump({"/**/sim_node": {"ros__parameters": {
        "houses_file": str(Path(args.houses).resolve()),
        "config_file": str(Path(args.config).resolve())}}}))
    print(f"{PROG}: episode {ep.episode_id}: find the {ep.target_category} "
          f"(shortest path {ep.shortest_path_length:.2f} m)", flush=True)

    domain, lock_fd = _free_domain()
    env = ros_environment(domain_id=domain, localhost_only=True)
    log_path = out / "graph.log"
    log = open(log_path, "w")
    graph = subprocess.Popen(
        [str(Path(sys.prefix) / "lib" / "dgn_ros" / "dgn-launch"),
         str(REPO_ROOT / "launch_scripts" / "sim.yaml"), f"sim_params:={sim_params.resolve()}",
         f"ikg_save_file:={(out / 'ikg.json').resolve()}", f"detector:={args.detector}"],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        return _navigate(args, ep, outcome, episodes_file, env, graph, out)
    finally:
        if graph.poll() is None:
            os.killpg(graph.pid, signal.SIGINT)
            try:
                graph.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(graph.pid, signal.SIGKILL)
        log.close()
        os.close(lock_fd)
        print(f"{PROG}: graph log in {log_path}", flush=True)


def _navigate(args, ep, outcome, episodes_file, env, graph, out: Path) -> int:
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        os.environ[key] = env[key]
    import rclpy
    from dgn_ros.tools.action_client import LockedActionClient
    from rclpy.executors import MultiThreadedExecutor

    from dgn_interfaces.action import NavigateToImage
    from dgn_interfaces.srv import LoadEpisode
    from nav_msgs.msg import Odometry

    from dgn_ros.nodes.ros_conversions import yaw_from_quaternion
    from dgn_ros.sim.evaluation import spl
    from dgn_ros.sim.trajectory_plot import draw_trajectory, write_png_atomic

    rclpy.init()
    node = rclpy.create_node("dgn_demo")
    executor = MultiThreadedExecutor(2)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    poses: list[tuple[float, float, float]] = []
    node.create_subscription(Odometry, "odom", lambda m: poses.append(
        (m.pose.pose.position.x, m.pose.pose.position.y,
         yaw_from_quaternion(m.pose.pose.orientation))), 50)
    try:
        load = node.create_client(LoadEpisode, "sim/load_episode")
        action = LockedActionClient(node, NavigateToImage, "navigate_to_image")
        alive = lambda: graph.poll() is None  # noqa: E731
        _wait(lambda: not alive() or (load.service_is_ready() and action.server_is_ready()),
              180, "the graph starting")
        if not alive():
            raise ToolError(f"the graph stopped while starting (exit {graph.returncode})")
        # every frame consumer is discovered (perception, planner and decision read /tf): the
        # simulator sends one frame per action, and before the first one waits until its
        # publishers have matched every subscriber it knows of (sim_node match_wait_s)
        _wait(lambda: node.count_subscribers("camera/camera/color/image_raw") >= 1 and
              node.count_subscribers("camera/camera/aligned_depth_to_color/image_raw") >= 2 and
              node.count_subscribers("dgn/observations") >= 2 and
              node.count_subscribers("/tf") >= 3 and
              node.count_subscribers("dgn/action") >= 1, 120, "the graph connecting")
        # a load may be handled twice (the same episode again); a first answer may be lost
        resp = call_with_resend(load, LoadEpisode.Request(
            episodes_file=str(episodes_file.resolve()), episode_index=0), 120,
            first_resend_s=10.0)
        if resp is None:
            raise ToolError("sim/load_episode: no answer within 120 s")
        if not resp.success:
            raise ToolError(f"sim/load_episode: {resp.message}")
        _wait(lambda: poses and math.hypot(poses[-1][0] - ep.start[0],
                                           poses[-1][1] - ep.start[1]) < 1e-3, 30,
              "odometry at the episode's start")
        start_index = len(poses) - 1
        goal = NavigateToImage.Goal(goal_image=resp.goal_image, goal_depth=resp.goal_depth,
                                    has_camera_info=True,
                                    camera_info=resp.goal_camera_info, max_steps=ep.max_steps)

        def on_feedback(msg):
            fb = msg.feedback
            target = (f"{fb.current_subtarget_category} #{fb.current_subtarget_id} at "
                      f"({fb.current_subtarget_position.x:.2f}, "
                      f"{fb.current_subtarget_position.y:.2f})"
                      if fb.current_subtarget_category else "-")
            print(f"  step {fb.step:3d}  {fb.state:12s} sub-target {target}", flush=True)

        handle = _result_of(action.send_goal_async(goal, feedback_callback=on_feedback), 60,
                            "navigate_to_image goal")
        if not handle.accepted:
            raise ToolError("navigate_to_image rejected the goal")
        result = _result_of(handle.get_result_async(), args.timeout, "navigate_to_image").result
        time.sleep(0.2)  # the last odometry message of the episode
        trajectory = [list(p) for p in poses[start_index:]]
        x, y, _ = trajectory[-1]
        dist = ep.distance_to_target(x, y)
        success = bool(result.success and dist <= ep.success_distance)
        travelled = sum(math.hypot(b[0] - a[0], b[1] - a[1])
                        for a, b in zip(trajectory, trajectory[1:]))
        score = spl(success, ep.shortest_path_length, travelled)
        summary = {"episode": ep.episode_id, "target": ep.target_category,
                   "said_done": bool(result.success), "steps": int(result.steps),
                   "final_distance_m": round(dist, 3), "success": success, "spl": round(score, 3),
                   "path_length_m": round(travelled, 3),
                   "shortest_path_m": round(ep.shortest_path_length, 3),
                   "message": result.message}
        (out / "result.json").write_text(json.dumps(summary, indent=1) + "\n")
        img = draw_trajectory(outcome.rooms, outcome.walls, outcome.footprints,
                              ep.target_footprint, outcome.paths.get(ep.episode_id, []),
                              trajectory, ep.start, ep.goal_pose,
                              title=f"DGN graph {ep.episode_id} {ep.target_category} "
                                    f"{'success' if success else 'fail'} SPL {score:.2f}")
        write_png_atomic(out / "trajectory.png", img)
        print(f"{PROG}: {'SUCCESS' if success else 'FAILURE'}: said Done: {result.success}, "
              f"{result.steps} steps, {travelled:.2f} m travelled (shortest "
              f"{ep.shortest_path_length:.2f} m), {dist:.2f} m from the {ep.target_category}, "
              f"SPL {score:.2f}", flush=True)
        print(f"{PROG}: wrote {out / 'trajectory.png'} and {out / 'result.json'}", flush=True)
        return 0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()


def main(argv: list[str] | None = None) -> int:
    return run_tool(PROG, lambda: _demo(argv))


if __name__ == "__main__":
    sys.exit(main())
