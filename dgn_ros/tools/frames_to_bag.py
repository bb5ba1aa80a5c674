"""Recorded camera frames (TUM RGB-D folders, AI2-THOR renders) → rosbag2 MCAP bags, and back.

Why: the perception node and the tests replay bags instead of a camera. These bags carry what a
RealSense D455 running realsense-ros 4.x publishes (DESIGN.md §2): ``/camera/camera/color/
image_raw`` (rgb8), ``/camera/camera/aligned_depth_to_color/image_raw`` (16UC1 millimetres) and
``/camera/camera/color/camera_info``, all in frame ``camera_color_optical_frame``.

Sources:

* TUM RGB-D format (``rgb/``, ``depth/`` 16-bit PNGs at 5000 units per metre,
  ``associations.txt``): the associated pairs whose files both exist are written; depth is
  rescaled to millimetres (value / 5, rounded; 0 stays 0 = invalid). The shared
  ``tum-office`` folder ships no intrinsics and is not one of the TUM benchmark sequences
  (its stamps are from 2021), so CameraInfo carries the TUM RGB-D default pinhole
  (fx = fy = 525, cx = 319.5, cy = 239.5 at 640×480), which can be overridden.
* AI2-THOR renders (``waypoint_NN_rgb.png``, 640×640): their ``*_depth.png`` are 8-bit
  normalised images, not metric, so **no depth topic is written** for them; RGB + CameraInfo
  of a 90° FoV pinhole (the renders' camera, DESIGN.md §8) only, one frame per second.

Written with :class:`dgn_ros.tools.bag_io.BagWriter` (atomic: the bag folder appears only when
complete); messages serialised with rclpy. rclpy and the message packages are imported inside
the functions that need them, so importing this module (and ``dgn_ros.perception``) stays free
of ROS. Console entry point: :func:`main` (``dgn-frames-to-bag``).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import cv2
import numpy as np

from dgn_ros.paths import REPO_ROOT, data_dir
from dgn_ros.perception.backprojection import CameraIntrinsics
from dgn_ros.tools.cli import ToolError

COLOR_TOPIC = "/camera/camera/color/image_raw"
DEPTH_TOPIC = "/camera/camera/aligned_depth_to_color/image_raw"
INFO_TOPIC = "/camera/camera/color/camera_info"
FRAME_ID = "camera_color_optical_frame"
TUM_UNITS_PER_METRE = 5000.0
#: TUM RGB-D's documented default intrinsics (Kinect, 640×480), used when none are given
TUM_DEFAULT_INTRINSICS = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
THOR_HFOV_DEG = 90.0
THOR_FRAME_PERIOD_NS = 1_000_000_000


class FramesError(ValueError):
    """A frames folder that cannot be converted (missing files, unreadable images, ...)."""


@dataclass
class Frame:
    """One camera frame on disk: stamp, colour file, optional TUM depth file."""

    stamp_ns: int
    rgb_path: Path
    depth_path: Path | None = None


@dataclass
class FrameSource:
    """A sequence of frames with the camera that took them."""

    name: str
    frames: list[Frame]
    intrinsics: CameraIntrinsics
    has_metric_depth: bool
    notes: list[str] = field(default_factory=list)


def _stamp_ns(text: str, where: str) -> int:
    try:
        sec, _, frac = text.partition(".")
        return int(sec) * 1_000_000_000 + int((frac + "000000000")[:9])
    except ValueError:
        raise FramesError(f"{where}: {text!r} is not a timestamp in seconds") from None


def tum_source(folder: str | Path, intrinsics: CameraIntrinsics | None = None,
               name: str | None = None) -> FrameSource:
    """Frames of a TUM RGB-D folder: the pairs of ``associations.txt`` whose files exist."""
    root = Path(folder)
    assoc = root / "associations.txt"
    if not assoc.is_file():
        raise FramesError(f"{root}: no associations.txt (not a TUM RGB-D folder)")
    frames, missing = [], 0
    for lineno, line in enumerate(assoc.read_text().splitlines(), 1):
        parts = line.split()
        if not parts or line.lstrip().startswith("#"):
            continue
        if len(parts) != 4:
            raise FramesError(f"{assoc}:{lineno}: expected 'stamp file stamp file', got {line!r}")
        items = {parts[1].split("/")[0]: (parts[0], parts[1]),
                 parts[3].split("/")[0]: (parts[2], parts[3])}
        if set(items) != {"rgb", "depth"}:
            raise FramesError(f"{assoc}:{lineno}: expected one rgb/ and one depth/ file")
        rgb, depth = root / items["rgb"][1], root / items["depth"][1]
        if not (rgb.is_file() and depth.is_file()):
            missing += 1
            continue
        frames.append(Frame(_stamp_ns(items["rgb"][0], f"{assoc}:{lineno}"), rgb, depth))
    if not frames:
        raise FramesError(f"{assoc}: none of the associated rgb/depth pairs exist")
    frames.sort(key=lambda f: f.stamp_ns)
    notes = [f"{len(frames)} associated RGB-D pairs written"
             + (f"; {missing} listed pairs have no files and were skipped" if missing else ""),
             "depth: TUM 16-bit (5000/m) rescaled to 16UC1 millimetres",
             "camera_info: TUM RGB-D default intrinsics (the folder ships none)"
             if intrinsics is None else "camera_info: intrinsics given by the caller"]
    return FrameSource(name or root.name, frames, intrinsics or TUM_DEFAULT_INTRINSICS, True,
                       notes)


def thor_source(folder: str | Path, name: str | None = None) -> FrameSource:
    """Frames of an AI2-THOR render path (``waypoint_NN_rgb.png``), one per second, no depth."""
    root = Path(folder)
    paths = sorted(root.glob("waypoint_*_rgb.png"))
    if not paths:
        raise FramesError(f"{root}: no waypoint_*_rgb.png files (not a thor-render path)")
    first = cv2.imread(str(paths[0]), cv2.IMREAD_COLOR)
    if first is None:
        raise FramesError(f"{paths[0]}: cannot read the image")
    h, w = first.shape[:2]
    frames = [Frame(i * THOR_FRAME_PERIOD_NS, p) for i, p in enumerate(paths)]
    notes = [f"{len(frames)} renders, 1 s apart",
             "no depth topic: the renders' *_depth.png are 8-bit normalised, not metric",
             f"camera_info: {THOR_HFOV_DEG:.0f} deg FoV pinhole at {w}x{h}"]
    return FrameSource(name or f"thor-{'_'.join(root.name.split('_')[:2])}", frames,
                       CameraIntrinsics.from_fov(w, h, THOR_HFOV_DEG), False, notes)


def _read_rgb(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FramesError(f"{path}: cannot read the colour image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _read_tum_depth_mm(path: Path, shape: tuple[int, int]) -> np.ndarray:
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        raise FramesError(f"{path}: expected a 16-bit single-channel depth PNG, got "
                          f"{None if raw is None else (raw.dtype, raw.shape)}")
    if raw.shape != shape:
        raise FramesError(f"{path}: depth is {raw.shape[::-1]}, colour is {shape[::-1]}: "
                          "depth must be aligned to colour")
    mm = np.rint(raw.astype(np.float64) * (1000.0 / TUM_UNITS_PER_METRE))
    return np.clip(mm, 0, 65535).astype(np.uint16)


def _header(stamp_ns: int):
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    return Header(stamp=Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
                  frame_id=FRAME_ID)


def image_message(array: np.ndarray, encoding: str, stamp_ns: int):
    """A ``sensor_msgs/Image`` for an (H, W, 3) rgb8 or (H, W) 16UC1 array."""
    from sensor_msgs.msg import Image

    arr = np.ascontiguousarray(array)
    h, w = arr.shape[:2]
    msg = Image(header=_header(stamp_ns), height=h, width=w, encoding=encoding,
                is_bigendian=0, step=int(arr.strides[0]))
    msg.data = arr.tobytes()
    return msg


def camera_info_message(intr: CameraIntrinsics, stamp_ns: int):
    """A ``sensor_msgs/CameraInfo``: pinhole K, no distortion (plumb_bob zeros), P = [K | 0]."""
    from sensor_msgs.msg import CameraInfo

    k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    p = [intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return CameraInfo(header=_header(stamp_ns), height=intr.height, width=intr.width,
                      distortion_model="plumb_bob", d=[0.0] * 5, k=k,
                      r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], p=p)


def write_bag(source: FrameSource, out: str | Path, overwrite: bool = False) -> Path:
    """Write ``source`` as an MCAP bag folder at ``out``; returns the bag path."""
    from rclpy.serialization import serialize_message

    from dgn_ros.tools.bag_io import BagWriter

    writer = BagWriter(out, overwrite=overwrite)
    finished = False
    try:
        writer.add_topic(COLOR_TOPIC, "sensor_msgs/msg/Image")
        writer.add_topic(INFO_TOPIC, "sensor_msgs/msg/CameraInfo")
        if source.has_metric_depth:
            writer.add_topic(DEPTH_TOPIC, "sensor_msgs/msg/Image")
        for frame in source.frames:
            rgb = _read_rgb(frame.rgb_path)
            if rgb.shape[:2] != (source.intrinsics.height, source.intrinsics.width):
                raise FramesError(f"{frame.rgb_path}: image is {rgb.shape[1]}x{rgb.shape[0]}, "
                                  f"camera is {source.intrinsics.width}x"
                                  f"{source.intrinsics.height}")
            t = frame.stamp_ns
            writer.write(COLOR_TOPIC, t, serialize_message(image_message(rgb, "rgb8", t)))
            if source.has_metric_depth and frame.depth_path is not None:
                depth = _read_tum_depth_mm(frame.depth_path, rgb.shape[:2])
                writer.write(DEPTH_TOPIC, t, serialize_message(image_message(depth, "16UC1", t)))
            writer.write(INFO_TOPIC, t,
                         serialize_message(camera_info_message(source.intrinsics, t)))
        path = writer.close()
        finished = True
        return path
    finally:
        if not finished:
            try:
                writer._writer.close()
            except Exception:  # noqa: BLE001 - the original error matters, not this one
                pass
            import shutil

            shutil.rmtree(writer._partial, ignore_errors=True)


@dataclass
class ReplayedFrame:
    """One frame read back from a bag: numpy images and the camera."""

    stamp_ns: int
    rgb: np.ndarray                 # (H, W, 3) uint8
    depth: np.ndarray | None        # (H, W) uint16 millimetres, or None
    depth_encoding: str | None
    intrinsics: CameraIntrinsics


def image_to_array(msg) -> np.ndarray:
    """``sensor_msgs/Image`` (rgb8, bgr8, 16UC1, 32FC1) → numpy, honouring ``step``."""
    layouts = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "16UC1": (np.uint16, 1),
               "mono16": (np.uint16, 1), "32FC1": (np.float32, 1)}
    if msg.encoding not in layouts:
        raise FramesError(f"image encoding {msg.encoding!r} not supported "
                          f"(expected one of {', '.join(layouts)})")
    dtype, channels = layouts[msg.encoding]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row = msg.width * channels * dt.itemsize
    buf = np.frombuffer(bytes(msg.data), np.uint8)
    if msg.step < row or len(buf) < msg.step * msg.height:
        raise FramesError(f"image {msg.width}x{msg.height} {msg.encoding}: step {msg.step} / "
                          f"{len(buf)} data bytes are too small")
    rows = buf[:msg.step * msg.height].reshape(msg.height, msg.step)[:, :row]
    arr = np.ascontiguousarray(rows).view(dt).astype(dtype, copy=False)
    arr = arr.reshape(msg.height, msg.width, channels) if channels > 1 else arr.reshape(
        msg.height, msg.width)
    return arr[:, :, ::-1].copy() if msg.encoding == "bgr8" else arr


def replay_frames(bag: str | Path) -> Iterator[ReplayedFrame]:
    """Frames of a bag written by :func:`write_bag` (or realsense-ros), colour with its depth
    and camera_info matched by header stamp, in time order."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CameraInfo, Image

    from dgn_ros.tools.bag_io import BagReader

    with BagReader(bag) as reader:
        topics = {i.name for i in reader.topic_infos()}
        for needed in (COLOR_TOPIC, INFO_TOPIC):
            if needed not in topics:
                raise FramesError(f"bag {bag}: no {needed} topic (has {', '.join(sorted(topics))})")
        pending: dict[int, dict[str, object]] = {}
        want = {COLOR_TOPIC, INFO_TOPIC} | ({DEPTH_TOPIC} if DEPTH_TOPIC in topics else set())
        for topic, _, data in reader.messages():
            if topic not in want:
                continue
            msg = deserialize_message(data, CameraInfo if topic == INFO_TOPIC else Image)
            key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            parts = pending.setdefault(key, {})
            parts[topic] = msg
            if set(parts) == want:
                del pending[key]
                info = parts[INFO_TOPIC]
                depth = parts.get(DEPTH_TOPIC)
                yield ReplayedFrame(
                    key, image_to_array(parts[COLOR_TOPIC]),
                    image_to_array(depth) if depth is not None else None,
                    depth.encoding if depth is not None else None,
                    CameraIntrinsics.from_k(list(info.k), info.width, info.height))


def default_sources(frames_root: Path) -> list[FrameSource]:
    """Every folder of the shared ``frames/`` data: tum-office and each thor-render path."""
    sources = [tum_source(frames_root / "tum-office")]
    sources += [thor_source(p) for p in sorted((frames_root / "thor-render").iterdir())
                if p.is_dir()]
    return sources


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point (``dgn-frames-to-bag``)."""
    parser = argparse.ArgumentParser(
        prog="dgn-frames-to-bag",
        description="Write the shared camera frames (TUM RGB-D, AI2-THOR renders) as rosbag2 "
                    "MCAP bags with realsense-ros topic names.")
    parser.add_argument("sources", nargs="*", type=Path,
                        help="frames folders (TUM format or a thor-render path); default: "
                             "tum-office and every thor-render path under --data-dir")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="shared data folder (default: DGN_DATA_DIR or ../shared/data)")
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "bags",
                        help="folder that receives one bag folder per source (default: bags/)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing bags")
    parser.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"),
                        help="camera intrinsics for TUM folders (default: TUM RGB-D defaults)")
    args = parser.parse_args(list(argv) if argv is not None else None)
    try:
        if args.sources:
            sources = []
            for folder in args.sources:
                if (folder / "associations.txt").is_file():
                    intr = None
                    if args.intrinsics:
                        tum = tum_source(folder)
                        first = _read_rgb(tum.frames[0].rgb_path)
                        intr = CameraIntrinsics(*args.intrinsics, first.shape[1], first.shape[0])
                    sources.append(tum_source(folder, intr))
                else:
                    sources.append(thor_source(folder))
        else:
            sources = default_sources(data_dir(args.data_dir) / "frames")
        for source in sources:
            path = write_bag(source, args.out / source.name, overwrite=args.overwrite)
            print(f"{path}: {'; '.join(source.notes)}")
    except (FramesError, ToolError, OSError) as exc:
        print(f"dgn-frames-to-bag: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
