"""record → play → record through real DDS between processes: every message byte-identical."""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message

from ros_procs import tool
from bag_fixtures import camera_messages, custom_messages, read_bag, write_bag
from dgn_ros.tools.msg_types import import_message_class


def assert_same_messages(got: dict, expected: dict, types: dict, hop: str) -> None:
    """Equal as messages, and equal as bytes up to DDS's zero padding to a 4-byte multiple.

    rclpy's serialize_message does not pad; Fast DDS pads every payload to 4 bytes, so a
    message of 381 bytes comes back as 384 with three zero bytes appended (rosbag2 behaves the
    same). Everything else must be byte-identical.
    """
    assert got.keys() == expected.keys(), hop
    for topic, want in expected.items():
        have = got[topic]
        assert len(have) == len(want), f"{hop}: {topic}: {len(have)} of {len(want)} messages"
        cls = import_message_class(types[topic])
        for i, (a, b) in enumerate(zip(have, want)):
            pad = len(a) - len(b)
            assert 0 <= pad < 4 and a[: len(b)] == b and a[len(b):] == bytes(pad), \
                f"{hop}: {topic}[{i}]: bytes differ"
            assert deserialize_message(a, cls) == deserialize_message(b, cls), \
                f"{hop}: {topic}[{i}]: message differs"


def _replay_into_recorder(src, dst, env, procs):
    topics = sorted(read_bag(src))
    rec = procs([tool("dgn-bag-record"), "-o", dst, *topics], env)
    play = procs([tool("dgn-bag-play"), src, "--rate", "4"], env)
    assert play.wait(120) == 0, play.output
    assert "warning" not in play.output, play.output
    rec.wait_for("recording")
    assert rec.stop() == 0, rec.output
    return read_bag(dst)


def test_record_play_record_is_identical(tmp_path, ros_env, procs):
    src = tmp_path / "source"
    messages = camera_messages(30) + custom_messages(5)
    types = {topic: msgtype for topic, msgtype, _stamp, _msg in messages}
    expected = write_bag(src, messages)
    first = _replay_into_recorder(src, tmp_path / "rec1", ros_env, procs)
    assert_same_messages(first, expected, types, "first replay")
    second = _replay_into_recorder(tmp_path / "rec1", tmp_path / "rec2", ros_env, procs)
    assert second == first, "a recorded bag replayed and recorded again must be byte-identical"


def test_metadata_is_rosbag2_mcap(tmp_path):
    import yaml

    write_bag(tmp_path / "b", custom_messages(2))
    meta = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    assert info["version"] == 9
    assert info["message_count"] == 8
    files = list((tmp_path / "b").glob("*.mcap"))
    assert len(files) == 1
    # The MCAP itself: ros2 profile, ros2msg schemas, cdr messages, readable by the mcap library.
    from mcap.reader import make_reader

    with open(files[0], "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    names = {s.name for s in summary.schemas.values()}
    assert "dgn_interfaces/msg/InstanceObservationArray" in names


def test_mcap_ros2_decoder_reads_custom_types(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    write_bag(tmp_path / "b", custom_messages(3))
    path = next((tmp_path / "b").glob("*.mcap"))
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        seen = {}
        for _schema, channel, _msg, decoded in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, []).append(decoded)
    obs = seen["/dgn/observations"][2].observations[0]
    assert obs.category == "Chair" and obs.instance_hint == 2
    assert list(obs.descriptors) == pytest.approx([0.1, 0.2, 0.3, 0.4 + 2], rel=1e-6)
    assert seen["/dgn/action"][1].action == "MoveAhead"
