"""dgn-launch: start, stop and respawn a graph of real processes; refuse bad graphs up front."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import textwrap

import pytest

from ros_procs import REPO, tool
from bag_fixtures import custom_messages, write_bag
from dgn_ros.tools.graph import GraphError, load_graph


def _graph(tmp_path, body: str, name="graph.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(body))
    return path


@pytest.fixture
def small_bag(tmp_path):
    write_bag(tmp_path / "bag", custom_messages(5))
    return tmp_path / "bag"


def test_start_respawn_and_stop(tmp_path, small_bag, ros_env, procs):
    graph = _graph(tmp_path, f"""
        dgn_graph: 1
        name: t
        arguments:
          bag: {{default: {small_bag}}}
          minp: {{default: "0.01"}}
        nodes:
          - name: player
            executable: dgn-bag-play
            arguments: ["$(arg bag)", "--loop", "--rate", "5", "--topics", "/dgn/action"]
            ros_args: false
          - name: recorder
            executable: dgn-bag-record
            arguments: ["-o", "{tmp_path / 'rec'}", "/dgn/action"]
            ros_args: false
          - name: ekg_node
            executable: ekg_node
            namespace: robot1
            parameters: ["$(find-pkg-share dgn_ros)/config/ekg_node.yaml"]
            parameter_overrides: {{default_min_probability: "$(arg minp)", ekg_file: ""}}
            respawn: true
            respawn_delay: 0.5
        """)
    launch = procs([tool("dgn-launch"), graph], ros_env)
    pid = int(launch.wait_for(r"ekg_node started, pid (\d+)").group(1))
    launch.wait_for(r"\[ekg_node\] .*EKG with \d+ categories ready on /robot1/query_priors")
    launch.wait_for(r"\[recorder\] dgn-bag-record: recording 1 topic")
    # discovery can lag on a loaded machine: the bag checked below must hold a message
    launch.wait_for(r"\[recorder\] dgn-bag-record: first message on /dgn/action", timeout=30)
    os.kill(pid, signal.SIGKILL)
    launch.wait_for(r"ekg_node exited \(killed by SIGKILL\); respawning in 0.5 s")
    new_pid = int(launch.wait_for(r"ekg_node respawned \(start 2\), pid (\d+)").group(1))
    assert new_pid != pid
    # A second "ready" line comes from the respawned process.
    launch.wait_for(r"\[ekg_node\] .*ready", timeout=20, count=2)
    assert launch.stop(signal.SIGINT, timeout=30) == 0, launch.output
    for name in ("player", "recorder", "ekg_node"):
        assert re.search(rf"{name} stopped \(code 0\)", launch.output), launch.output
    # The recorder shut down cleanly on SIGINT: its bag is complete and readable.
    from bag_fixtures import read_bag

    assert len(read_bag(tmp_path / "rec")["/dgn/action"]) >= 1


def test_required_node_stops_graph(tmp_path, ros_env, procs):
    graph = _graph(tmp_path, """
        dgn_graph: 1
        nodes:
          - name: player
            executable: dgn-bag-play
            arguments: ["/nonexistent/bag"]
            ros_args: false
            required: true
          - name: ekg_node
            executable: ekg_node
        """)
    launch = procs([tool("dgn-launch"), graph], ros_env)
    assert launch.wait(60) == 1
    assert "player exited (code 2); it is required, stopping the graph" in launch.output
    assert re.search(r"ekg_node stopped", launch.output)


def test_dry_run_prints_commands(tmp_path, ros_env):
    out = subprocess.run([tool("dgn-launch"), REPO / "launch_scripts" / "replay.yaml",
                          "bag:=/data/run1", "--dry-run"], env=ros_env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert re.search(r"^bag_player: \S+/dgn-bag-play /data/run1 --clock --rate 1.0$",
                     out.stdout, re.M)
    assert re.search(r"^ekg_node: \S+/ekg_node --ros-args -r __node:=ekg_node "
                     r"--params-file \S+/config/ekg_node.yaml  \[respawn\]$", out.stdout, re.M)


def test_robot_and_sim_graphs_validate(ros_env):
    """The shipped robot and simulator graphs resolve with their defaults: every node's
    parameter file and override is checked against its declared parameters."""
    out = subprocess.run([tool("dgn-launch"), REPO / "launch_scripts" / "robot.yaml",
                          "--dry-run"], env=ros_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = dict(line.split(": ", 1) for line in out.stdout.splitlines() if ": " in line)
    assert set(lines) == {"perception_node", "ikg_node", "ekg_node", "decision_node",
                          "planner_node"}
    for name in ("perception_node", "decision_node", "planner_node"):
        assert "-p pose_source:=tf" in lines[name] and lines[name].endswith("[respawn]")
    assert "-p execute_actions:=true" in lines["planner_node"]
    assert "-r sim/step_done:=dgn/step_done" in lines["decision_node"]
    assert "save_file:=~/.ros/dgn/ekg.json" in lines["ekg_node"]
    out = subprocess.run([tool("dgn-launch"), REPO / "launch_scripts" / "sim.yaml",
                          "detector:=nanodet", "detector_input_size:=320", "--dry-run"],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = dict(line.split(": ", 1) for line in out.stdout.splitlines() if ": " in line)
    assert "sim_node" in lines and "[required]" in lines["sim_node"]
    assert "-p detector_input_size:=320" in lines["perception_node"]
    assert "-p priors_from_ekg_node:=false" in lines["decision_node"]


BAD_GRAPHS = {
    "missing executable": ("""
        dgn_graph: 1
        nodes:
          - executable: no_such_node
        """, "executable 'no_such_node' of package 'dgn_ros' not found"),
    "missing parameter file": ("""
        dgn_graph: 1
        nodes:
          - executable: ekg_node
            parameters: [does/not/exist.yaml]
        """, "parameter file"),
    "wrong parameter type": ("""
        dgn_graph: 1
        nodes:
          - executable: ekg_node
            parameters: [params.yaml]
        """, "params.yaml (ekg_node): parameter 'default_min_probability': expected double, "
             "got str 'lots'"),
    "unknown parameter": ("""
        dgn_graph: 1
        nodes:
          - executable: ekg_node
            parameter_overrides: {ekg_fle: x.json}
        """, "unknown parameter 'ekg_fle'"),
    "out of range": ("""
        dgn_graph: 1
        nodes:
          - executable: ekg_node
            parameter_overrides: {default_min_probability: 1.5}
        """, "1.5 is above the maximum 1"),
    "misspelt key": ("""
        dgn_graph: 1
        nodes:
          - executable: ekg_node
            respwan: true
        """, "unknown key(s) respwan"),
    "undeclared argument": ("""
        dgn_graph: 1
        nodes:
          - executable: dgn-bag-play
            arguments: ["$(arg bag)"]
        """, "$(arg bag) is not a declared argument"),
    "no version": ("""
        nodes:
          - executable: ekg_node
        """, "'dgn_graph: 1'"),
    "duplicate names": ("""
        dgn_graph: 1
        nodes:
          - executable: ekg_node
          - executable: ekg_node
        """, "are both named /ekg_node"),
}


@pytest.mark.parametrize("case", sorted(BAD_GRAPHS))
def test_bad_graph_is_one_error_line(case, tmp_path, ros_env):
    body, fragment = BAD_GRAPHS[case]
    (tmp_path / "params.yaml").write_text(
        "/**/ekg_node:\n  ros__parameters:\n    default_min_probability: lots\n")
    graph = _graph(tmp_path, body)
    out = subprocess.run([tool("dgn-launch"), graph], env=ros_env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert lines[0].startswith(f"dgn-launch: error: {graph}") or str(tmp_path) in lines[0]
    assert fragment in lines[0], lines[0]
    assert "started" not in out.stdout


def test_missing_graph_file(tmp_path):
    with pytest.raises(GraphError, match="graph file does not exist"):
        load_graph(tmp_path / "nope.yaml")


def test_substituted_parameters_are_typed(tmp_path):
    """$(arg) results are read as YAML (a number stays a number); '' stays a string."""
    graph = _graph(tmp_path, """
        dgn_graph: 1
        arguments: {minp: {default: "0.25"}}
        nodes:
          - executable: ekg_node
            parameter_overrides: {default_min_probability: "$(arg minp)", ekg_file: ""}
        """)
    node = load_graph(graph).nodes[0]
    assert node.parameter_overrides == {"default_min_probability": 0.25, "ekg_file": ""}
    cmd = node.command()
    assert "default_min_probability:=0.25" in cmd and "ekg_file:=''" in cmd
    with pytest.raises(GraphError, match="expected double"):
        load_graph(graph, {"minp": "lots"})


def test_launch_ros_translation_matches_command():
    graph = load_graph(REPO / "launch_scripts" / "replay.yaml", {"bag": "/data/b"})
    ekg = next(n for n in graph.nodes if n.name == "ekg_node")
    kwargs = ekg.launch_ros_kwargs()
    assert kwargs["package"] == "dgn_ros" and kwargs["executable"] == "ekg_node"
    assert kwargs["respawn"] is True and kwargs["respawn_delay"] == 1.0
    assert kwargs["parameters"] == [str(REPO / "config" / "ekg_node.yaml")]
    player = next(n for n in graph.nodes if n.name == "bag_player")
    assert player.launch_ros_kwargs()["arguments"][:2] == ["/data/b", "--clock"]
    perception = next(n for n in graph.nodes if n.name == "perception_node")
    assert {"detector_backend": "nanodet", "reliability": "reliable", "pose_source": "tf"} in \
        perception.launch_ros_kwargs()["parameters"]


def test_node_itself_rejects_wrong_type(tmp_path, ros_env):
    """Started by hand (ros2 run style) with a bad -p value: one line, exit 2."""
    out = subprocess.run([tool("ekg_node"), "--ros-args", "-p", "default_min_probability:=abc"],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "Traceback" not in out.stderr, out.stderr
    assert "default_min_probability" in out.stderr
