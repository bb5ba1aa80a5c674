"""A simulator run of the real nodes, recorded with dgn-bag-record, replayed by dgn-replay-eval.

sim_node + perception_node (ground truth) + ikg_node run as separate processes; the test drives
the robot with DiscreteActions while dgn-bag-record records the camera topics, odometry, /tf and
/tf_static, the ground truth (sim/instance_ids, sim/instance_labels, sim/episode) and the IKG
snapshots. The replay rebuilds the IKG from the bag with the nodes' own code (camera poses from
the recorded TF tree, as perception_node took them, and once more from odometry + the
extrinsics, which must give the same graph): it must find the visible
instances (recall) without many duplicates (precision), and reproduce the nodes the live
ikg_node built within the position tolerance (same code, same frames: the tolerance only
absorbs the live graph's extra frames at start and the order of fusion).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from ros_procs import tool

sys.path.insert(0, str(Path(__file__).parents[1] / "nodes_sensing"))
from sensing_probe import HEIGHT, HOUSES, WIDTH, episodes_file, probe, reliable  # noqa: E402,F401

TOPICS = ["camera/camera/color/image_raw", "camera/camera/aligned_depth_to_color/image_raw",
          "camera/camera/color/camera_info", "sim/instance_ids", "sim/instance_labels",
          "sim/episode", "odom", "tf", "tf_static", "dgn/ikg", "dgn/observations"]
ACTIONS = ["RotateLeft", "RotateLeft", "RotateLeft", "RotateLeft", "MoveAhead", "RotateRight",
           "RotateRight"]


def test_recorded_sim_run_rebuilds_the_ikg(tmp_path, ros_env, procs, probe, episodes_file):
    from dgn_interfaces.msg import DiscreteAction, IkgSnapshot
    from dgn_interfaces.srv import LoadEpisode
    from std_msgs.msg import UInt64

    sim = procs([tool("sim_node"), "--ros-args", "-p", f"houses_file:={HOUSES}",
                 "-p", f"width:={WIDTH}", "-p", f"height:={HEIGHT}"], ros_env)
    perception = procs([tool("perception_node"), "--ros-args", "-p",
                        "detector_backend:=ground_truth", "-p", "keypoint_backend:=orb"], ros_env)
    ikg = procs([tool("ikg_node"), "--ros-args", "-p", f"save_file:={tmp_path / 'ikg.json'}",
                 "-p", "sensor_reliability:=reliable"], ros_env)
    for p, text in ((sim, "sim_node ready"), (perception, "perception_node ready"),
                    (ikg, "IKG ready")):
        p.wait_for(text, timeout=90)
    bag = tmp_path / "run"
    rec = procs([tool("dgn-bag-record"), "-o", bag, *[f"/{t}" for t in TOPICS]], ros_env)
    rec.wait_for("recording 11 topic", timeout=60)

    snaps = probe.listen(IkgSnapshot, "dgn/ikg", reliable())
    dones = probe.listen(UInt64, "sim/step_done", reliable())
    actions = probe.node.create_publisher(DiscreteAction, "dgn/action", reliable())
    # every consumer discovered, TF included (perception + recorder): a frame whose transform
    # went out before perception's /tf reader was matched is skipped as "missing TF"
    probe.spin_until(lambda: probe.node.count_subscribers(
        "camera/camera/color/image_raw") >= 2 and probe.node.count_subscribers(
        "dgn/observations") >= 1 and probe.node.count_subscribers("/tf") >= 2 and
        probe.node.count_subscribers("/tf_static") >= 2, 30, "the graph connected")
    res = probe.call(LoadEpisode, "sim/load_episode",
                     LoadEpisode.Request(episodes_file=str(episodes_file), episode_index=0))
    assert res.success, res.message
    probe.wait_subscribed(actions)
    for seq, name in enumerate(ACTIONS, start=1):
        actions.publish(DiscreteAction(action=name, sequence=seq))
        probe.spin_until(lambda: any(d.data == seq for d in dones), 30, f"step_done {seq}")
    # the live IKG has fused the last frame: its revision stops changing
    probe.spin_until(lambda: snaps and len(snaps[-1].nodes) > 0, 30, "a non-empty IKG")
    last = [None]

    def settled():
        rev = snaps[-1].revision
        done = last[0] == rev
        last[0] = rev
        return done

    probe.spin_until(settled, 30, "the IKG settling", period=1.0, every=lambda: None)
    assert rec.stop() == 0, rec.output

    out = subprocess.run([tool("dgn-replay-eval"), str(bag), "--keypoints", "orb",
                          "--out", str(tmp_path / "report.json")], env=ros_env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    full = json.loads((tmp_path / "report.json").read_text())
    assert full["pose_source"] == "tf"  # auto: the bag has /tf and /tf_static
    report = full["total"]
    print(out.stdout)
    assert report["frames"] >= len(ACTIONS)
    assert report["visible_instances"] >= 3
    assert report["recall"] >= 0.8, out.stdout
    assert report["precision"] >= 0.6, out.stdout
    assert report["recorded_nodes"] >= 3
    assert report["recorded_reproduced"] >= 0.8 * report["recorded_nodes"], out.stdout
    assert report["frames_without_pose"] == 0
    odom = subprocess.run([tool("dgn-replay-eval"), str(bag), "--keypoints", "orb",
                           "--pose-source", "odom", "--out", str(tmp_path / "odom.json")],
                          env=ros_env, capture_output=True, text=True, timeout=300)
    assert odom.returncode == 0, odom.stdout + odom.stderr
    by_odom = json.loads((tmp_path / "odom.json").read_text())["total"]
    assert (by_odom["ikg_nodes"], by_odom["true_positives"]) == (report["ikg_nodes"],
                                                                 report["true_positives"])
