"""dgn-demo (make demo): the graph navigates in a small house and writes its outputs."""

from __future__ import annotations

import json
import subprocess

import yaml

from ros_procs import REPO, tool


def test_demo_runs_the_graph_and_writes_result_and_picture(tmp_path, ros_env):
    from dgn_ros.paths import data_dir

    cfg = yaml.safe_load((REPO / "config" / "sim.yaml").read_text())
    cfg["simulator"].update(width=160, height=120)
    cfg["episodes"].update(max_steps=120)
    (tmp_path / "sim.yaml").write_text(yaml.safe_dump(cfg))
    out = tmp_path / "demo"
    proc = subprocess.run([tool("dgn-demo"), "--houses",
                           str(data_dir() / "houses" / "single-room.jsonl.gz"), "--house", "1",
                           "--config", str(tmp_path / "sim.yaml"), "--out", str(out)],
                          env=ros_env, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "dgn-demo: episode single-room-1-0: find the" in proc.stdout
    assert "  step   1 " in proc.stdout
    assert ("SUCCESS" in proc.stdout) or ("FAILURE" in proc.stdout)
    result = json.loads((out / "result.json").read_text())
    assert result["episode"] == "single-room-1-0" and result["steps"] >= 1
    assert 0.0 <= result["spl"] <= 1.0
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "decision_node started" in (out / "graph.log").read_text()
