"""dgn-navigate: send a goal image to the decision node and print feedback and the result.

    dgn-navigate --image goal.png [--depth goal_depth.png] [--camera-info cam.yaml]
                 [--max-steps N] [--timeout S]

Prints one line per feedback message (``step N state ... subtarget ...``) and the result line
``result: success=... steps=... path_length=... message=...``. Exit code 0 when the decision
node reports success, 1 on failure (no success, aborted, canceled, timeout, no server), 2 for a
bad argument (missing or unreadable image, bad camera-info YAML). ``--camera-info`` takes the
ROS camera calibration YAML (image_width, image_height, camera_matrix.data). ``--depth`` takes
the goal image's aligned depth as a 16-bit PNG in millimetres (what a RealSense records): the
goal choice then prefers what is near (describe_goal_image).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from dgn_ros.tools.cli import ToolError, run_tool, strip_ros_args

PROG = "dgn-navigate"


def _decode_image_file(path: str, flags: int, what: str, expected: str) -> np.ndarray:
    """The decoded image file; ToolError naming the file when it is missing or unreadable."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise ToolError(f"{path}: {what} does not exist")
    data = np.fromfile(str(p), dtype=np.uint8)
    img = cv2.imdecode(data, flags) if data.size else None
    if img is None:
        raise ToolError(f"{path}: not a readable image ({expected} expected)")
    return img


def read_goal_image(path: str) -> np.ndarray:
    """The goal image as (H, W, 3) uint8 RGB; ToolError naming the file when it cannot be."""
    import cv2

    img = _decode_image_file(path, cv2.IMREAD_COLOR, "goal image", "PNG/JPEG")
    return np.ascontiguousarray(img[..., ::-1])


def read_goal_depth(path: str, width: int, height: int) -> np.ndarray:
    """The goal image's depth as (H, W) uint16 millimetres; ToolError naming the file when it
    cannot be read, is not 16-bit single-channel or is not the goal image's size."""
    import cv2

    img = _decode_image_file(path, cv2.IMREAD_UNCHANGED, "goal depth image", "16-bit PNG")
    if img.dtype != np.uint16 or img.ndim != 2:
        raise ToolError(f"{path}: a depth image must be 16-bit single-channel (millimetres), "
                        f"got {img.dtype} with {1 if img.ndim == 2 else img.shape[2]} channels")
    if img.shape != (height, width):
        raise ToolError(f"{path}: is {img.shape[1]}x{img.shape[0]} but the goal image is "
                        f"{width}x{height}")
    return np.ascontiguousarray(img)


def read_camera_info(path: str, width: int, height: int):
    """A sensor_msgs/CameraInfo from a ROS calibration YAML, checked against the image size."""
    import yaml

    from dgn_ros.nodes.ros_conversions import camera_info_from_k

    p = Path(path)
    if not p.is_file():
        raise ToolError(f"{path}: camera-info file does not exist")
    try:
        data = yaml.safe_load(p.read_text())
        k = np.asarray(data["camera_matrix"]["data"], dtype=np.float64).reshape(3, 3)
        w, h = int(data["image_width"]), int(data["image_height"])
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ToolError(f"{path}: not a camera calibration YAML (need image_width, "
                        f"image_height, camera_matrix.data with 9 numbers): {exc}") from None
    if (w, h) != (width, height):
        raise ToolError(f"{path}: describes {w}x{h} but the goal image is {width}x{height}")
    return camera_info_from_k(k, w, h)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--image", required=True, help="goal image (PNG/JPEG)")
    ap.add_argument("--depth", help="aligned depth of the goal image (16-bit PNG, millimetres)")
    ap.add_argument("--camera-info", help="ROS calibration YAML of the goal image")
    ap.add_argument("--max-steps", type=int, default=0, help="step budget (0: node default)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds to wait for the result")
    ap.add_argument("--server-timeout", type=float, default=30.0,
                    help="seconds to wait for the action server")
    ap.add_argument("--action", default="navigate_to_image", help="action name")
    return ap


def navigate(args) -> int:
    rgb = read_goal_image(args.image)
    info = read_camera_info(args.camera_info, rgb.shape[1], rgb.shape[0]) \
        if args.camera_info else None
    depth = read_goal_depth(args.depth, rgb.shape[1], rgb.shape[0]) if args.depth else None
    if args.max_steps < 0:
        raise ToolError("--max-steps must be >= 0")
    import rclpy
    from dgn_ros.tools.action_client import LockedActionClient

    from dgn_interfaces.action import NavigateToImage
    from dgn_ros.nodes.ros_conversions import array_to_image

    rclpy.init()
    node = rclpy.create_node("dgn_navigate")
    try:
        client = LockedActionClient(node, NavigateToImage, args.action)
        if not client.wait_for_server(timeout_sec=args.server_timeout):
            print(f"{PROG}: no action server '{args.action}' within {args.server_timeout} s",
                  file=sys.stderr, flush=True)
            return 1
        goal = NavigateToImage.Goal(goal_image=array_to_image(rgb, "rgb8"),
                                    max_steps=int(args.max_steps))
        if info is not None:
            goal.has_camera_info, goal.camera_info = True, info
        if depth is not None:
            goal.goal_depth = array_to_image(depth, "16UC1")

        def on_feedback(msg):
            f = msg.feedback
            pos = f.current_subtarget_position
            print(f"step {f.step} state {f.state} subtarget {f.current_subtarget_id} "
                  f"{f.current_subtarget_category or '-'} ({pos.x:.2f}, {pos.y:.2f})",
                  flush=True)

        sent = client.send_goal_async(goal, feedback_callback=on_feedback)
        deadline = time.monotonic() + args.timeout
        rclpy.spin_until_future_complete(node, sent, timeout_sec=args.server_timeout)
        handle = sent.result()
        if handle is None or not handle.accepted:
            print(f"{PROG}: goal rejected by the decision node", file=sys.stderr, flush=True)
            return 1
        res_future = handle.get_result_async()
        while not res_future.done() and time.monotonic() < deadline:
            rclpy.spin_until_future_complete(node, res_future, timeout_sec=0.5)
        if not res_future.done():
            handle.cancel_goal_async()
            print(f"{PROG}: no result within {args.timeout} s; goal canceled", file=sys.stderr,
                  flush=True)
            return 1
        r = res_future.result().result
        print(f"result: success={str(r.success).lower()} steps={r.steps} "
              f"path_length={r.path_length:.2f} message={r.message}", flush=True)
        return 0 if r.success else 1
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(strip_ros_args(argv))
    return run_tool(PROG, lambda: navigate(args))


if __name__ == "__main__":
    raise SystemExit(main())
