"""TransformBuffer: tf2's lookup semantics (chains, inverse, interpolation, static edges) and
its errors (unknown frame, disconnected trees, stale or future stamps, bad transforms)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dgn_ros.core.transform_buffer import (ConnectivityError, ExtrapolationError,
                                           FrameNotFoundError, TransformBuffer,
                                           matrix_to_quaternion, quaternion_to_matrix, slerp,
                                           transform_matrix)

S = 1_000_000_000  # one second in ns


def yaw_q(yaw):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def pose(x, y, yaw):
    return transform_matrix((x, y, 0.0), yaw_q(yaw))


def robot_tree(buf: TransformBuffer) -> None:
    """map → odom (static, shifted), odom → base_link at t = 1 s and 2 s, base → camera."""
    buf.set_transform("map", "odom", 0, (1.0, 0.0, 0.0), yaw_q(0.0), static=True)
    buf.set_transform("odom", "base_link", 1 * S, (0.0, 0.0, 0.0), yaw_q(0.0))
    buf.set_transform("odom", "base_link", 2 * S, (2.0, 0.0, 0.0), yaw_q(math.pi / 2))
    buf.set_transform("base_link", "camera", 0, (0.0, 0.0, 0.9), yaw_q(0.0), static=True)


def test_chain_interpolates_between_samples_and_holds_static_edges():
    buf = TransformBuffer()
    robot_tree(buf)
    T = buf.lookup("map", "camera", int(1.5 * S))
    # base halfway: x = 1 (odom) + 1, yaw 45 degrees (slerp), camera 0.9 m above it
    assert T[:3, 3] == pytest.approx([2.0, 0.0, 0.9])
    assert math.atan2(T[1, 0], T[0, 0]) == pytest.approx(math.pi / 4)
    # at a sample exactly, and the static edges at any time
    assert buf.lookup("map", "base_link", 2 * S)[:3, 3] == pytest.approx([3.0, 0.0, 0.0])
    assert buf.lookup("base_link", "camera", 123 * S)[:3, 3] == pytest.approx([0, 0, 0.9])


def test_inverse_and_sibling_lookups():
    buf = TransformBuffer()
    robot_tree(buf)
    buf.set_transform("base_link", "laser", 0, (0.5, 0.0, 0.2), yaw_q(0.0), static=True)
    T_cam_map = buf.lookup("camera", "map", 2 * S)
    assert T_cam_map @ buf.lookup("map", "camera", 2 * S) == pytest.approx(np.eye(4))
    # laser in camera: both children of base_link (common ancestor below the root)
    assert buf.lookup("camera", "laser", 2 * S)[:3, 3] == pytest.approx([0.5, 0.0, -0.7])
    assert buf.lookup("map", "map") == pytest.approx(np.eye(4))


def test_latest_common_time_is_the_default_stamp():
    buf = TransformBuffer()
    robot_tree(buf)
    assert buf.latest_common_stamp("map", "camera") == 2 * S
    assert buf.lookup("map", "camera")[:3, 3] == pytest.approx([3.0, 0.0, 0.9])
    assert buf.latest_common_stamp("base_link", "camera") is None  # all static


def test_stale_and_future_stamps_fail_beyond_the_tolerance():
    buf = TransformBuffer()
    robot_tree(buf)
    with pytest.raises(ExtrapolationError, match=r"newest transform is from 2\.000 s, "
                                                 r"1\.000 s away \(tolerance 0\.25 s\)"):
        buf.lookup("map", "camera", 3 * S, tolerance_ns=S // 4)
    with pytest.raises(ExtrapolationError, match="oldest transform"):
        buf.lookup("map", "camera", 0)
    # within the tolerance the nearest sample is held
    held = buf.lookup("map", "base_link", 2 * S + S // 10, tolerance_ns=S // 4)
    assert held[:3, 3] == pytest.approx([3.0, 0.0, 0.0])


def test_unknown_and_disconnected_frames_are_named():
    buf = TransformBuffer()
    robot_tree(buf)
    with pytest.raises(FrameNotFoundError, match=r"source frame 'cam' is unknown \(frames "
                                                  r"received: base_link, camera, map, odom\)"):
        buf.lookup("map", "cam", 2 * S)
    buf.set_transform("world", "other_robot", 0, (0, 0, 0), yaw_q(0.0), static=True)
    with pytest.raises(ConnectivityError, match="no chain of transforms joins 'map'"):
        buf.lookup("map", "other_robot")
    with pytest.raises(FrameNotFoundError):
        TransformBuffer().lookup("map", "map")


def test_bad_transforms_are_refused_and_change_nothing():
    buf = TransformBuffer()
    robot_tree(buf)
    before = buf.lookup("map", "camera", 2 * S)
    for args, text in ((("", "x", 0, (0, 0, 0), yaw_q(0)), "empty frame id"),
                       (("a", "a", 0, (0, 0, 0), yaw_q(0)), "to itself"),
                       (("odom", "base_link", 3 * S, (0, 0, 0), (0, 0, 0, 0)), "no direction"),
                       (("odom", "base_link", 3 * S, (math.nan, 0, 0), yaw_q(0)), "not finite"),
                       (("camera", "map", 0, (0, 0, 0), yaw_q(0)), "close a loop")):
        with pytest.raises(ValueError, match=text):
            buf.set_transform(*args)
    assert buf.lookup("map", "camera", 2 * S) == pytest.approx(before)
    assert buf.latest_common_stamp("map", "camera") == 2 * S


def test_history_is_cut_to_the_cache_and_out_of_order_samples_sort():
    buf = TransformBuffer(cache_s=3.0)
    for k in (5, 1, 3, 2, 4):  # out of order
        buf.set_transform("odom", "base", k * S, (float(k), 0, 0), yaw_q(0))
    assert buf.lookup("odom", "base", int(3.5 * S))[0, 3] == pytest.approx(3.5)
    buf.set_transform("odom", "base", 10 * S, (10.0, 0, 0), yaw_q(0))
    with pytest.raises(ExtrapolationError):
        buf.lookup("odom", "base", 5 * S)  # more than cache_s before the newest
    with pytest.raises(ValueError, match="cache_s"):
        TransformBuffer(cache_s=0)


def test_a_new_parent_restarts_the_edge():
    buf = TransformBuffer()
    buf.set_transform("odom", "base", S, (1, 0, 0), yaw_q(0))
    buf.set_transform("map", "base", 2 * S, (5, 0, 0), yaw_q(0))
    assert buf.lookup("map", "base", 2 * S)[0, 3] == pytest.approx(5.0)
    with pytest.raises(FrameNotFoundError, match="'odom' is unknown"):
        buf.lookup("odom", "base", 2 * S)


unit = st.floats(-1, 1, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.tuples(unit, unit, unit, unit).filter(lambda q: np.linalg.norm(q) > 0.1))
def test_quaternion_round_trip(q):
    q = np.asarray(q) / np.linalg.norm(q)
    back = matrix_to_quaternion(quaternion_to_matrix(q))
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9
    R = quaternion_to_matrix(q)
    assert R @ R.T == pytest.approx(np.eye(3), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(0, 1))
def test_slerp_of_yaws_turns_by_the_fraction(a, b, u):
    q = slerp(np.array(yaw_q(a)), np.array(yaw_q(b)), u)
    d = math.atan2(math.sin(b - a), math.cos(b - a))  # the short way round
    yaw = 2 * math.atan2(q[2], q[3])
    assert math.cos(yaw - (a + u * d)) == pytest.approx(1.0, abs=1e-9)


def test_a_leading_slash_names_the_same_frame():
    buf = TransformBuffer()
    robot_tree(buf)
    buf.set_transform("/base_link", "/laser", 0, (0.5, 0.0, 0.2), yaw_q(0.0), static=True)
    assert "laser" in buf.frames and "/laser" not in buf.frames
    assert buf.lookup("/map", "laser", 2 * S) == pytest.approx(buf.lookup("map", "/laser", 2 * S))
    assert buf.latest_common_stamp("/map", "/camera") == 2 * S
