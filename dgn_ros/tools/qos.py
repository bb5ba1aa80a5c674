"""QoS conversions between rclpy profiles and the rosbag2 metadata (rosbags.interfaces.Qos)."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)

_INFINITE = QosTime(sec=2147483647, nsec=4294967295)


def _bag_time(d: Duration) -> QosTime:
    ns = d.nanoseconds
    if ns <= 0 or ns >= 2**62:
        return _INFINITE if ns else QosTime(sec=0, nsec=0)
    return QosTime(sec=ns // 10**9, nsec=ns % 10**9)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """The rosbag2 metadata form of an rclpy QoS profile (enum values are identical)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_bag_time(profile.deadline),
        lifespan=_bag_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_bag_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos_for(publisher_profiles: list[QoSProfile], depth: int = 100) -> QoSProfile:
    """A subscription profile compatible with every given publisher and losing as little as can be.

    Reliable only when every publisher is reliable; transient-local only when every publisher is
    (so that latched topics such as /tf_static are recorded too).
    """
    reliable = bool(publisher_profiles) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in publisher_profiles)
    latched = bool(publisher_profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC)


def playback_qos_for(offered: tuple | list, reliability: str = "reliable",
                     depth: int = 100) -> QoSProfile:
    """Publisher profile for replaying a topic.

    Reliable by default: a reliable publisher matches both reliable and best-effort
    subscribers, whereas a best-effort one (what a camera offers) would not match a reliable
    subscriber. Transient-local is kept when the recording offered it.
    """
    latched = any(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    if reliability not in ("reliable", "best_effort"):
        raise ValueError(f"reliability must be 'reliable' or 'best_effort', got {reliability!r}")
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=(ReliabilityPolicy.RELIABLE if reliability == "reliable"
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
