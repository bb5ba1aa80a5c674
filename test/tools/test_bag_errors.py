"""Damaged bags and unknown types: one clear error line naming the bag, nothing published."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ros_procs import tool
from bag_fixtures import camera_messages, custom_messages, write_bag
from dgn_ros.tools.bag_io import BagError, BagReader


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "good"
    write_bag(path, camera_messages(3) + custom_messages(3))
    return path


def _copy(good, tmp_path, name):
    dst = tmp_path / name
    shutil.copytree(good, dst)
    return dst, next(dst.glob("*.mcap"))


def _play(bag, env):
    return subprocess.run([tool("dgn-bag-play"), str(bag), "--wait-for-subscribers", "0"],
                          env=env, capture_output=True, text=True, timeout=60)


def _assert_one_line_error(proc, *fragments):
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("dgn-bag-play: error: bag ")
    assert "Traceback" not in proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert "playing" not in proc.stdout


def test_good_bag_validates(good_bag):
    with BagReader(good_bag) as reader:
        assert reader.validate() == 21


@pytest.mark.parametrize("fraction", [0.2, 0.95])
def test_truncated_bag(good_bag, tmp_path, ros_env, fraction):
    bag, mcap = _copy(good_bag, tmp_path, f"cut{fraction}")
    with open(mcap, "r+b") as f:
        f.truncate(int(os.path.getsize(mcap) * fraction))
    _assert_one_line_error(_play(bag, ros_env), str(bag), "cannot be read")


def test_garbage_header(good_bag, tmp_path, ros_env):
    bag, mcap = _copy(good_bag, tmp_path, "garbage")
    data = bytearray(mcap.read_bytes())
    data[8:24] = b"\xff" * 16
    mcap.write_bytes(bytes(data))
    _assert_one_line_error(_play(bag, ros_env), str(bag))


def test_payload_that_does_not_decode(tmp_path, ros_env):
    """A CameraInfo whose string length field claims far more bytes than the message has."""
    from rclpy.serialization import serialize_message
    from dgn_ros.tools.bag_io import BagWriter

    msg = camera_messages(1)[2][3]
    data = bytearray(serialize_message(msg))
    # Offset 12: header.frame_id length (after 4-byte encapsulation + 8-byte stamp).
    data[12:16] = (10**6).to_bytes(4, "little")
    writer = BagWriter(tmp_path / "bad")
    writer.add_topic("/camera/camera/color/camera_info", "sensor_msgs/msg/CameraInfo")
    writer.write("/camera/camera/color/camera_info", 1, bytes(data))
    writer.close()
    _assert_one_line_error(_play(tmp_path / "bad", ros_env), "does not decode",
                           "/camera/camera/color/camera_info")


def test_type_unknown_here(tmp_path, ros_env):
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg("int32 value\n", "robot_secret_msgs/msg/Odd"))
    writer = Writer(tmp_path / "odd", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection("/odd", "robot_secret_msgs/msg/Odd", typestore=store)
    writer.write(conn, 1, store.serialize_cdr(store.types["robot_secret_msgs/msg/Odd"](value=3),
                                              "robot_secret_msgs/msg/Odd"))
    writer.close()
    _assert_one_line_error(_play(tmp_path / "odd", ros_env), "/odd", "robot_secret_msgs")


def test_definition_changed_since_recording(tmp_path, ros_env):
    """A bag recorded with another version of a type: refused, not misread."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg("string action\nuint32 sequence\n",
                                      "dgn_interfaces/msg/DiscreteAction"))
    writer = Writer(tmp_path / "old", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection("/dgn/action", "dgn_interfaces/msg/DiscreteAction",
                                 typestore=store)
    cls = store.types["dgn_interfaces/msg/DiscreteAction"]
    writer.write(conn, 1, store.serialize_cdr(cls(action="MoveAhead", sequence=1),
                                              "dgn_interfaces/msg/DiscreteAction"))
    writer.close()
    _assert_one_line_error(_play(tmp_path / "old", ros_env), "differs from the installed one")


def test_not_a_bag(tmp_path, ros_env):
    _assert_one_line_error(_play(tmp_path / "missing", ros_env), "does not exist")
    (tmp_path / "empty").mkdir()
    _assert_one_line_error(_play(tmp_path / "empty", ros_env), "no metadata.yaml")


def test_reader_rejects_unknown_topic(good_bag):
    with pytest.raises(BagError, match="no topic /nope"):
        BagReader(good_bag, topics=["/nope"])
