"""ikg_node and ekg_node as separate processes on loopback DDS: snapshots, persistence,
respawn after kill -9 with no instance lost, damaged files, the online EKG update."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ros_procs import tool

PEER = Path(__file__).with_name("graph_peer.py")

# Two stable rooms' worth of instances; every frame sees the same set, so F_ext agrees.
ROOM_A = [{"category": "Chair", "position": [1.0, 0.0, 0.5], "hint": 1},
          {"category": "DiningTable", "position": [1.8, 0.3, 0.4], "hint": 2},
          {"category": "Sofa", "position": [3.0, 2.0, 0.4], "hint": 3}]
ROOM_B = [{"category": "Bed", "position": [8.0, 6.0, 0.5], "hint": 4},
          {"category": "Television", "position": [8.5, 7.0, 1.0], "hint": 5}]


def jitter(frame, k):
    return [{**o, "position": [o["position"][0] + 0.02 * k, o["position"][1] - 0.01 * k,
                               o["position"][2]]} for o in frame]


def frames_file(tmp_path: Path, name: str, frames) -> Path:
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(frames))
    return path


def peer(env, *args, timeout=60) -> dict:
    out = subprocess.run([sys.executable, str(PEER), *map(str, args)], env=env,
                         capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stdout + out.stderr
    line = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def ikg_args(save_file: Path, *extra: str) -> list[str]:
    return [tool("ikg_node"), "--ros-args", "-p", f"save_file:={save_file}",
            "-p", "marker_period_s:=0.2", *extra]


def test_snapshots_and_save_on_sigterm(tmp_path, ros_env, procs):
    save = tmp_path / "ikg.json"
    node = procs(ikg_args(save, "-p", "save_period_s:=3600.0"), ros_env)
    node.wait_for(r"IKG ready \(\d+ categories\) on /dgn/observations")
    snap = peer(ros_env, "publish", frames_file(tmp_path, "a",
                                                [jitter(ROOM_A, k) for k in range(3)]))
    cats = sorted(n["category"] for n in snap["nodes"])
    assert cats == ["Chair", "DiningTable", "Sofa"], snap
    assert all(n["sigma"] == 3 for n in snap["nodes"]), snap   # associated, not duplicated
    assert snap["f_ext_categories"] > 100
    # Eq. 3 edges between reachable instances, distances in metres (no grid: o = 0).
    assert len(snap["edges"]) == 3 and all(0.5 < e[2] < 4.0 for e in snap["edges"]), snap
    chair = next(n for n in snap["nodes"] if n["category"] == "Chair")
    assert abs(chair["position"][0] - 1.02) < 1e-6     # running mean of 1.00, 1.02, 1.04
    assert not save.exists()                          # periodic save far away: not yet saved
    assert node.stop(signal.SIGTERM) == 0, node.output
    assert f"saved 3 nodes to {save}" in node.output
    data = json.loads(save.read_text())
    assert data["format"] == "dgn_ros.ikg" and len(data["nodes"]) == 3
    assert data["revision"] == snap["revision"]


def test_killed_ikg_node_is_respawned_and_resumes_without_losing_instances(
        tmp_path, ros_env, procs):
    save = tmp_path / "state" / "ikg.json"
    graph = tmp_path / "graph.yaml"
    graph.write_text(textwrap.dedent(f"""
        dgn_graph: 1
        name: ikg_respawn
        nodes:
          - name: ikg_node
            executable: ikg_node
            parameters: ["$(find-pkg-share dgn_ros)/config/ikg_node.yaml"]
            parameter_overrides: {{save_file: "{save}", save_period_s: 0.0}}
            respawn: true
            respawn_delay: 0.5
        """))
    launch = procs([tool("dgn-launch"), graph], ros_env)
    pid = int(launch.wait_for(r"ikg_node started, pid (\d+)").group(1))
    launch.wait_for(r"\[ikg_node\] .*IKG ready")
    before = peer(ros_env, "publish", frames_file(tmp_path, "a",
                                                  [jitter(ROOM_A, k) for k in range(2)]))
    assert len(before["nodes"]) == 3
    os.kill(pid, signal.SIGKILL)                      # mid-episode, no chance to save
    launch.wait_for(r"ikg_node exited \(killed by SIGKILL\); respawning")
    new_pid = int(launch.wait_for(r"ikg_node respawned \(start 2\), pid (\d+)").group(1))
    assert new_pid != pid
    launch.wait_for(r"\[ikg_node\] .*resumed IKG from .*: 3 nodes, 3 edges")
    resumed = peer(ros_env, "snapshot")
    assert {(n["id"], n["category"]) for n in resumed["nodes"]} == \
        {(n["id"], n["category"]) for n in before["nodes"]}
    assert resumed["revision"] >= before["revision"]
    # The episode goes on: known instances are re-associated, new ones join.
    after = peer(ros_env, "publish", frames_file(tmp_path, "b", [jitter(ROOM_A, 2), ROOM_B]))
    ids_before = {n["id"] for n in before["nodes"]}
    assert ids_before <= {n["id"] for n in after["nodes"]}
    assert len(after["nodes"]) == 5, after
    assert all(n["sigma"] == 3 for n in after["nodes"] if n["id"] in ids_before), after
    assert launch.stop(signal.SIGINT, timeout=30) == 0, launch.output


def test_reset_service_and_damaged_save_file(tmp_path, ros_env, procs):
    save = tmp_path / "ikg.json"
    node = procs(ikg_args(save, "-p", "save_period_s:=0.0"), ros_env)
    node.wait_for(r"IKG ready")
    snap = peer(ros_env, "publish", frames_file(tmp_path, "a", [ROOM_A]))
    assert len(snap["nodes"]) == 3
    res = peer(ros_env, "trigger", "ikg/reset")
    assert res == {"success": True, "message": "cleared 3 nodes"}
    assert peer(ros_env, "snapshot")["nodes"] == []
    assert json.loads(save.read_text())["nodes"] == []   # a respawn would not bring them back
    res = peer(ros_env, "trigger", "ikg/save")
    assert res["success"] and str(save) in res["message"]
    assert node.stop(signal.SIGINT) == 0

    save.write_text('{"format": "dgn_ros.ikg", "version": 1, "nodes": [')   # torn write
    out = subprocess.run(ikg_args(save), env=ros_env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    errors = [x for x in out.stderr.splitlines() if "error" in x]
    assert len(errors) == 1 and errors[0].startswith(f"ikg_node: error: {save}: saved IKG is "
                                                     "not valid JSON (damaged file?)"), out.stderr
    assert "Traceback" not in out.stderr
    save.write_text(json.dumps({"format": "dgn_ros.ikg", "version": 1, "categories": [],
                                "next_id": 0, "nodes": [{"id": 0}], "edges": []}))
    out = subprocess.run(ikg_args(save), env=ros_env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "nodes[0]: missing or bad field" in out.stderr, out.stderr


def test_ekg_online_update_changes_the_row_and_persists(tmp_path, ros_env, procs):
    ekg_save = tmp_path / "ekg_updated.json"
    ekg_args = [tool("ekg_node"), "--ros-args", "-p", f"save_file:={ekg_save}",
                "-p", "update_rate:=0.5"]
    ekg = procs(ekg_args, ros_env)
    ekg.wait_for(r"EKG with \d+ categories ready on /query_priors \(from the shipped "
                 r"config/ekg.json, revision (\d+)\)")
    prior = peer(ros_env, "query", "Chair")
    assert prior["success"]
    res = peer(ros_env, "trigger", "ekg/update_from_ikg")   # no ikg_node yet
    assert res == {"success": False, "message": "no dgn/ikg snapshot received yet"}
    assert not ekg_save.exists()
    ikg = procs(ikg_args(tmp_path / "ikg.json"), ros_env)
    ikg.wait_for(r"IKG ready")
    snap = peer(ros_env, "publish", frames_file(tmp_path, "a", [ROOM_A]))
    # Chair-DiningTable edge is 0.85 m (< neighbour radius 1.5 m): a co-occurrence.
    assert any(e[2] < 1.5 for e in snap["edges"]), snap
    res = peer(ros_env, "trigger", "ekg/update_from_ikg")
    assert res["success"] and "Chair" in res["message"] and str(ekg_save) in res["message"], res
    updated = peer(ros_env, "query", "Chair")
    assert updated["revision"] == prior["revision"] + 1
    assert updated["priors"]["DiningTable"] > prior["priors"]["DiningTable"] + 0.01
    assert abs(sum(updated["priors"].values()) - 1.0) < 1e-3
    assert ekg.stop(signal.SIGINT) == 0

    ekg2 = procs(ekg_args, ros_env)
    ekg2.wait_for(rf"ready on /query_priors \(from saved {ekg_save}, revision "
                  rf"{updated['revision']}\)")
    again = peer(ros_env, "query", "Chair")
    assert again["revision"] == updated["revision"]
    assert again["priors"] == updated["priors"]


def test_depth_grid_feeds_eq3_obstacles_markers_and_diagnostics(tmp_path, ros_env, procs):
    node = procs(ikg_args(tmp_path / "ikg.json"), ros_env)
    node.wait_for(r"IKG ready")
    # A chair before and a sofa behind a wall 2 m ahead of the camera (which looks along x).
    pair = [{"category": "Chair", "position": [1.0, 0.0, 0.5]},
            {"category": "Sofa", "position": [3.0, 0.0, 0.5]}]
    snap = peer(ros_env, "publish", frames_file(tmp_path, "wall",
                                                [{"observations": pair, "depth_m": 2.0}]))
    (edge,) = snap["edges"]
    assert abs(edge[2] - 2.0) < 1e-6 and 0.0 < edge[3] <= 0.5, snap   # o(v_i, v_j) of Eq. 3
    diag = peer(ros_env, "diagnostics", "ikg_node", "depth_integrated", 1)
    assert diag["nodes"] == "2" and diag["edges"] == "1" and "update_ms_median" in diag, diag
    m = peer(ros_env, "markers")
    assert m["namespaces"] == ["edges", "instances", "labels"], m
    assert m["texts"] == ["Chair#0 (1)", "Sofa#1 (1)"] and m["line_points"] == 2, m


def test_observation_message_keeps_the_colour_histogram():
    import numpy as np

    from dgn_interfaces.msg import InstanceObservation

    from dgn_ros.nodes.ikg_node import observation_from_msg

    m = InstanceObservation(category="Sofa", score=0.9, bbox=[0.0, 0.0, 4.0, 4.0])
    m.appearance = [1.0, 0.0, 5.0]
    m.surround = [2.0, 3.0]
    ob = observation_from_msg(m, 2.5)
    assert ob.stamp == 2.5 and list(ob.appearance) == [1.0, 0.0, 5.0]
    assert ob.appearance.dtype == np.float32 == ob.surround.dtype
    assert list(ob.surround) == [2.0, 3.0]
    assert ob.footprint.shape == (0, 2)
    m.footprint = [0.05, 0.15, 0.25, 0.15]
    ob = observation_from_msg(m, 2.5)
    assert ob.footprint.dtype == np.float32
    assert np.allclose(ob.footprint, [[0.05, 0.15], [0.25, 0.15]])
    m.footprint = [0.05]
    with pytest.raises(ValueError, match="1 footprint values, not"):
        observation_from_msg(m, 2.5)
