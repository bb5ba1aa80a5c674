"""The vendored tf2_msgs/TFMessage is upstream's type: same RIHS01 hash as ROS 2 Jazzy's
tf2_msgs, so /tf from a real robot, RViz or rosbag2 interoperates with these nodes and bags."""

from __future__ import annotations

import json
from pathlib import Path

# rosidl's golden value for tf2_msgs/msg/TFMessage in Jazzy (rosidl_generator_tests)
UPSTREAM_TFMESSAGE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def test_tfmessage_hash_equals_upstream_jazzy():
    import tf2_msgs

    from dgn_ros.tools.msg_types import typestore_for

    prefix = Path(tf2_msgs.__file__).parents[4]  # <prefix>/lib/python3.X/site-packages/
    description = json.loads((prefix / "share" / "tf2_msgs" / "msg" / "TFMessage.json")
                             .read_text())
    generated = description["type_hashes"][0]
    assert generated["type_name"] == "tf2_msgs/msg/TFMessage"
    assert generated["hash_string"] == UPSTREAM_TFMESSAGE_HASH
    store = typestore_for(["tf2_msgs/msg/TFMessage"])
    assert store.hash_rihs01("tf2_msgs/msg/TFMessage") == UPSTREAM_TFMESSAGE_HASH


def test_transform_stamped_round_trip():
    import numpy as np

    from dgn_ros.core.transform_buffer import TransformBuffer, transform_matrix
    from dgn_ros.nodes.ros_conversions import ns_to_stamp, stamp_to_ns
    from dgn_ros.nodes.tf_io import TransformListener, transform_stamped

    T = transform_matrix((1.0, -2.0, 0.5), (0.1, 0.2, 0.3, 0.9))
    msg = transform_stamped("/odom", "base_link", ns_to_stamp(1_500_000_000), T)
    assert stamp_to_ns(msg.header.stamp) == 1_500_000_000

    class FakeNode:
        def create_subscription(self, *args):
            return None

    from tf2_msgs.msg import TFMessage

    buf, errors = TransformBuffer(), []
    listener = TransformListener(FakeNode(), buf, on_error=errors.append)
    bad = transform_stamped("odom", "laser", ns_to_stamp(0), T)
    bad.transform.rotation.w = bad.transform.rotation.x = 0.0
    bad.transform.rotation.y = bad.transform.rotation.z = 0.0
    listener._store(TFMessage(transforms=[msg, bad]), static=False)  # noqa: SLF001
    # the leading slash is stripped as tf2 does; the bad transform is reported, not stored
    assert np.allclose(buf.lookup("odom", "base_link", 1_500_000_000), T)
    assert errors == ["/tf: transform 'odom' → 'laser' ignored: quaternion (0.0, 0.0, 0.0, "
                      "0.0) has no direction (norm 0)"]
    assert "laser" not in buf.frames
