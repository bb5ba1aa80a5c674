"""``/tf`` and ``/tf_static`` in and out, for nodes that cannot use tf2_ros (not on PyPI).

:class:`TransformListener` fills a :class:`dgn_ros.core.transform_buffer.TransformBuffer`
from both topics with tf2_ros's QoS (``/tf``: reliable, volatile, depth 100; ``/tf_static``:
reliable, transient-local, so late joiners get the static tree). :class:`StaticTransformPublisher`
latches the static tree the way ``tf2_ros.StaticTransformBroadcaster`` does: one message that
holds every static transform, republished whole when one is added. The message type is
``tf2_msgs/msg/TFMessage`` (vendor/tf2_msgs in this repository for a PyPI install, the system
package on a robot), so a real robot's TF tree, RViz and rosbag2 interoperate.
"""

from __future__ import annotations

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from dgn_ros.core.transform_buffer import TransformBuffer, matrix_to_quaternion
from dgn_ros.nodes.ros_conversions import stamp_to_ns

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def transform_stamped(parent: str, child: str, stamp, T: np.ndarray):
    """geometry_msgs/TransformStamped of the 4x4 ``T_parent_child``."""
    from geometry_msgs.msg import TransformStamped

    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id, msg.child_frame_id = parent, child
    t, q = T[:3, 3], matrix_to_quaternion(T[:3, :3])
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = (
        float(v) for v in t)
    (msg.transform.rotation.x, msg.transform.rotation.y, msg.transform.rotation.z,
     msg.transform.rotation.w) = (float(v) for v in q)
    return msg


def store_transforms(buffer: TransformBuffer, msg, static: bool) -> list[str]:
    """Put every transform of a tf2_msgs/TFMessage into ``buffer``; returns one line per
    transform that was refused (empty frame id, non-finite value, a loop in the tree)."""
    refused = []
    for tf in msg.transforms:
        r, t = tf.transform.rotation, tf.transform.translation
        try:
            buffer.set_transform(tf.header.frame_id, tf.child_frame_id,
                                 stamp_to_ns(tf.header.stamp), (t.x, t.y, t.z),
                                 (r.x, r.y, r.z, r.w), static=static)
        except ValueError as exc:
            topic = TF_STATIC_TOPIC if static else TF_TOPIC
            refused.append(f"{topic}: transform {tf.header.frame_id!r} → "
                           f"{tf.child_frame_id!r} ignored: {exc}")
    return refused


class TransformListener:
    """Subscribes ``/tf`` and ``/tf_static`` into ``buffer``.

    ``on_error(text)`` gets one line per transform that cannot be stored (empty frame id,
    non-finite value, a loop); ``on_update()`` runs after every message, so that a node
    waiting for a pose can try again.
    """

    def __init__(self, node, buffer: TransformBuffer, on_error=None, on_update=None,
                 lock=None):
        from tf2_msgs.msg import TFMessage

        self.buffer, self.on_error, self.on_update, self.lock = buffer, on_error, on_update, lock
        node.create_subscription(TFMessage, TF_TOPIC, lambda m: self._store(m, False), TF_QOS)
        node.create_subscription(TFMessage, TF_STATIC_TOPIC, lambda m: self._store(m, True),
                                 TF_STATIC_QOS)

    def _store(self, msg, static: bool) -> None:
        if self.lock is not None:
            with self.lock:
                refused = store_transforms(self.buffer, msg, static)
        else:
            refused = store_transforms(self.buffer, msg, static)
        if self.on_error is not None:
            for text in refused:
                self.on_error(text)
        if self.on_update is not None:
            self.on_update()


class StaticTransformPublisher:
    """Latches the static transform tree on ``/tf_static`` (all transforms in one message)."""

    def __init__(self, node):
        from tf2_msgs.msg import TFMessage

        self._msg_type = TFMessage
        self.publisher = node.create_publisher(TFMessage, TF_STATIC_TOPIC, TF_STATIC_QOS)
        self._by_child: dict[str, object] = {}

    def send(self, transforms) -> None:
        for tf in transforms:
            self._by_child[tf.child_frame_id] = tf
        self.publisher.publish(self._msg_type(transforms=list(self._by_child.values())))


class TransformPublisher:
    """Publishes dynamic transforms on ``/tf``."""

    def __init__(self, node):
        from tf2_msgs.msg import TFMessage

        self._msg_type = TFMessage
        self.publisher = node.create_publisher(TFMessage, TF_TOPIC, TF_QOS)

    def send(self, transforms) -> None:
        self.publisher.publish(self._msg_type(transforms=list(transforms)))
