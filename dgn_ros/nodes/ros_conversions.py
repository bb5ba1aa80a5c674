"""Conversions between ROS messages and numpy for the nodes, with validation.

Every check raises :class:`FrameError` with a message that names the topic problem (encoding,
size, step, missing intrinsics), so that a node can log one warning, report it on
/diagnostics and skip the frame instead of failing deep inside the algorithms.
"""

from __future__ import annotations

import math

import numpy as np

# encoding -> (numpy dtype, channels)
IMAGE_ENCODINGS = {
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4),
    "mono8": (np.uint8, 1), "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1),
    "32FC1": (np.float32, 1), "32SC1": (np.int32, 1),
}
COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")
DEPTH_ENCODINGS = ("16UC1", "32FC1")


class FrameError(ValueError):
    """A message that cannot be used as it is (wrong encoding, sizes, missing intrinsics)."""


def image_to_array(msg, allowed: tuple[str, ...] | None = None, what: str = "image") -> np.ndarray:
    """A sensor_msgs/Image as an (H, W[, C]) numpy array (a copy), checking everything."""
    enc = msg.encoding
    if allowed is not None and enc not in allowed:
        raise FrameError(f"{what}: encoding '{enc}' is not supported (expected one of "
                         f"{', '.join(allowed)})")
    if enc not in IMAGE_ENCODINGS:
        raise FrameError(f"{what}: unknown encoding '{enc}'")
    dtype, channels = IMAGE_ENCODINGS[enc]
    itemsize = np.dtype(dtype).itemsize
    h, w = int(msg.height), int(msg.width)
    if h <= 0 or w <= 0:
        raise FrameError(f"{what}: empty image ({w}x{h})")
    row = w * channels * itemsize
    step = int(msg.step) or row
    if step < row:
        raise FrameError(f"{what}: step {step} is shorter than a row ({row} bytes)")
    data = bytes(msg.data) if not isinstance(msg.data, (bytes, bytearray)) else msg.data
    if len(data) < step * h:
        raise FrameError(f"{what}: {len(data)} bytes of data, {step * h} expected for "
                         f"{w}x{h} {enc}")
    buf = np.frombuffer(data, dtype=np.uint8, count=step * h).reshape(h, step)[:, :row]
    arr = buf.copy().view(dtype)
    if msg.is_bigendian:
        arr = arr.byteswap()
    shape = (h, w) if channels == 1 else (h, w, channels)
    return arr.reshape(shape)


def color_to_rgb(msg, what: str = "color image") -> np.ndarray:
    """An (H, W, 3) uint8 RGB array from any supported colour encoding."""
    arr = image_to_array(msg, COLOR_ENCODINGS, what)
    if msg.encoding in ("bgr8", "bgra8"):
        arr = arr[..., 2::-1] if arr.shape[2] == 3 else arr[..., [2, 1, 0]]
    else:
        arr = arr[..., :3]
    return np.ascontiguousarray(arr)


def depth_to_metres(msg, what: str = "depth image", max_m: float = 20.0) -> np.ndarray:
    """Metric float32 depth; 0 marks invalid (zero, NaN, inf, beyond max_m)."""
    arr = image_to_array(msg, DEPTH_ENCODINGS, what)
    depth = arr.astype(np.float32) * (np.float32(0.001) if msg.encoding == "16UC1" else 1)
    bad = ~np.isfinite(depth) | (depth <= 0) | (depth > max_m)
    depth[bad] = 0.0
    return depth


def array_to_image(arr: np.ndarray, encoding: str, stamp=None, frame_id: str = ""):
    """A sensor_msgs/Image from a numpy array (used by the simulator node and tests)."""
    from sensor_msgs.msg import Image

    if encoding not in IMAGE_ENCODINGS:
        raise ValueError(f"unknown encoding '{encoding}'")
    dtype, channels = IMAGE_ENCODINGS[encoding]
    arr = np.ascontiguousarray(arr, dtype=dtype)
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = msg.width * channels * np.dtype(dtype).itemsize
    msg.data = arr.tobytes()
    return msg


def intrinsics_matrix(info, width: int, height: int, what: str = "camera_info") -> np.ndarray:
    """K (3x3) from a CameraInfo, checking it describes an image of this size."""
    k = np.asarray(info.k, dtype=np.float64).reshape(3, 3)
    if k[0, 0] <= 0 or k[1, 1] <= 0 or not np.isfinite(k).all():
        raise FrameError(f"{what}: K has no valid focal length (fx={k[0, 0]}, fy={k[1, 1]})")
    if (info.width, info.height) != (width, height):
        raise FrameError(f"{what}: describes {info.width}x{info.height} but the image is "
                         f"{width}x{height}")
    return k


def camera_info_from_k(k: np.ndarray, width: int, height: int, stamp=None, frame_id: str = ""):
    from sensor_msgs.msg import CameraInfo

    info = CameraInfo()
    if stamp is not None:
        info.header.stamp = stamp
    info.header.frame_id = frame_id
    info.width, info.height = int(width), int(height)
    info.distortion_model = "plumb_bob"
    info.d = [0.0] * 5
    info.k = [float(v) for v in np.asarray(k, dtype=np.float64).reshape(-1)]
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.p = [info.k[0], 0.0, info.k[2], 0.0, 0.0, info.k[4], info.k[5], 0.0, 0.0, 0.0, 1.0, 0.0]
    return info


def footprint_from_msg(values, what: str = "observation") -> np.ndarray:
    """An InstanceObservation's ``footprint`` (x0, y0, x1, y1, ...) as ``(k, 2)`` float32;
    FrameError for an odd count or a non-finite value."""
    fp = np.asarray(values, dtype=np.float32).reshape(-1)
    if fp.size % 2:
        raise FrameError(f"{what}: {fp.size} footprint values, not (x, y) pairs")
    if not np.all(np.isfinite(fp)):
        raise FrameError(f"{what}: footprint has a non-finite value")
    return fp.reshape(-1, 2)


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int):
    from builtin_interfaces.msg import Time

    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def yaw_from_quaternion(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_from_yaw(yaw: float):
    from geometry_msgs.msg import Quaternion

    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose_matrix(position, orientation) -> np.ndarray:
    """4x4 transform from a geometry_msgs Point/Vector3 and Quaternion."""
    from dgn_ros.perception.backprojection import pose_matrix as from_xyzw

    try:
        return from_xyzw((position.x, position.y, position.z),
                         (orientation.x, orientation.y, orientation.z, orientation.w))
    except ValueError as exc:
        raise FrameError(f"pose: {exc}") from None


def pose_to_msg(T: np.ndarray):
    """geometry_msgs/Pose from a 4x4 transform (the inverse of :func:`pose_matrix`)."""
    from geometry_msgs.msg import Pose

    from dgn_ros.core.transform_buffer import matrix_to_quaternion

    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    (pose.orientation.x, pose.orientation.y, pose.orientation.z,
     pose.orientation.w) = (float(v) for v in matrix_to_quaternion(T[:3, :3]))
    return pose


def base_to_optical(camera_height_m: float, pitch_deg: float = 0.0,
                    forward_m: float = 0.0) -> np.ndarray:
    """T_base_camera for a forward-looking camera (REP 103 optical frame: z fwd, x right, y down).

    ``pitch_deg`` > 0 tilts the camera down.
    """
    p = math.radians(pitch_deg)
    # optical axes expressed in base: z_opt = forward tilted down, x_opt = -y_base (right).
    z_opt = np.array([math.cos(p), 0.0, -math.sin(p)])
    x_opt = np.array([0.0, -1.0, 0.0])
    y_opt = np.cross(z_opt, x_opt)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x_opt, y_opt, z_opt
    T[:3, 3] = [forward_m, 0.0, camera_height_m]
    return T


def sensor_qos(reliability: str = "best_effort", depth: int = 5):
    """Sensor-data QoS (keep-last, volatile) with reliability chosen by a parameter."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    if reliability not in ("best_effort", "reliable"):
        raise ValueError(f"reliability must be 'best_effort' or 'reliable', got {reliability!r}")
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=(ReliabilityPolicy.BEST_EFFORT if reliability == "best_effort"
                                   else ReliabilityPolicy.RELIABLE))
