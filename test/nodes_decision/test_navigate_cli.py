"""dgn-navigate: clear errors for a bad image, exit 1 without a decision node, success path
against a real decision_node + the stand-in simulator."""

import subprocess

import cv2
import numpy as np

from graph_helpers import FakeSim, wait_until
from ros_procs import tool


def run(args, env, timeout=60):
    return subprocess.run([tool("dgn-navigate"), *args], env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_missing_and_unreadable_image(ros_env, tmp_path):
    r = run(["--image", str(tmp_path / "nope.png")], ros_env)
    assert r.returncode == 2 and "nope.png: goal image does not exist" in r.stderr
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png")
    r = run(["--image", str(junk)], ros_env)
    assert r.returncode == 2 and "junk.png: not a readable image" in r.stderr
    img = tmp_path / "g.png"
    cv2.imwrite(str(img), np.zeros((48, 64, 3), np.uint8))
    cam = tmp_path / "cam.yaml"
    cam.write_text("image_width: 32\nimage_height: 48\n"
                   "camera_matrix: {data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\n")
    r = run(["--image", str(img), "--camera-info", str(cam)], ros_env)
    assert r.returncode == 2 and "describes 32x48 but the goal image is 64x48" in r.stderr
    # the optional goal depth: 16-bit single-channel millimetres of the goal image's size
    r = run(["--image", str(img), "--depth", str(tmp_path / "nod.png")], ros_env)
    assert r.returncode == 2 and "nod.png: goal depth image does not exist" in r.stderr
    r = run(["--image", str(img), "--depth", str(img)], ros_env)       # 8-bit colour
    assert r.returncode == 2 and "must be 16-bit single-channel" in r.stderr
    small = tmp_path / "d.png"
    cv2.imwrite(str(small), np.full((24, 32), 900, np.uint16))
    r = run(["--image", str(img), "--depth", str(small)], ros_env)
    assert r.returncode == 2 and "is 32x24 but the goal image is 64x48" in r.stderr


def test_no_server_is_a_failure(ros_env, tmp_path):
    img = tmp_path / "g.png"
    cv2.imwrite(str(img), np.zeros((48, 64, 3), np.uint8))
    r = run(["--image", str(img), "--server-timeout", "1"], ros_env)
    assert r.returncode == 1 and "no action server" in r.stderr


def test_navigate_prints_feedback_and_result(procs, ros_env, client_node, tmp_path):
    dec = procs([tool("decision_node"), "--ros-args", "-p", "goal_category:=Television",
                 "-p", "log_priors:=false", "-p", "describe_timeout_s:=0.5",
                 "-p", "pose_source:=odom"], ros_env)
    dec.wait_for(r"decision node ready", timeout=40)
    sim = FakeSim(client_node, objects=[("Television", 1.5, 0.0)])
    sim.wait_connected()
    sim.publish_frame()
    img = tmp_path / "g.png"
    cv2.imwrite(str(img), np.zeros((48, 64, 3), np.uint8))
    depth = tmp_path / "gd.png"
    cv2.imwrite(str(depth), np.full((48, 64), 1200, np.uint16))
    r = run(["--image", str(img), "--depth", str(depth), "--max-steps", "30", "--timeout", "60"],
            ros_env, 90)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "step 0 state describing_goal" in r.stdout
    assert "result: success=true" in r.stdout
