"""Depth decoding edge cases and the geometry of back-projection into the map frame."""

from __future__ import annotations

import numpy as np
import pytest

from dgn_ros.perception.backprojection import (
    CameraIntrinsics, DepthImageError, backproject, camera_pose_in_map, depth_to_metres,
    mask_points, pose_matrix, robust_depth, to_map)


def test_16uc1_millimetres_and_32fc1_metres_agree():
    mm = np.array([[0, 1500], [65535, 50]], np.uint16)
    m = depth_to_metres(mm, "16UC1", 0.001, 0.1, 10.0)
    assert np.isnan(m[0, 0]) and m[0, 1] == pytest.approx(1.5)
    assert np.isnan(m[1, 0]) and np.isnan(m[1, 1])  # beyond max, below min
    f = depth_to_metres(np.array([[0.0, 1.5], [np.inf, np.nan]], np.float32))
    assert f[0, 1] == pytest.approx(1.5) and np.isnan(f[[0, 1, 1], [0, 0, 1]]).all()


def test_depth_type_errors_name_the_problem():
    with pytest.raises(DepthImageError, match="16UC1 needs uint16"):
        depth_to_metres(np.zeros((2, 2), np.float32), "16UC1")
    with pytest.raises(DepthImageError, match="dtype int8"):
        depth_to_metres(np.zeros((2, 2), np.int8))
    with pytest.raises(DepthImageError, match=r"\(H, W\)"):
        depth_to_metres(np.zeros((2, 2, 3), np.uint16))


def test_robust_depth_ignores_holes_and_background():
    d = np.full((100, 100), 3.0, np.float32)       # background wall
    d[20:80, 20:80] = 1.2                           # the object
    d[45:55, 45:55] = np.nan                        # a hole in the object
    assert robust_depth(d, (20, 20, 80, 80)) == pytest.approx(1.2)
    mask = np.zeros_like(d, bool)
    mask[20:80, 20:80] = True
    assert robust_depth(d, (0, 0, 100, 100), mask=mask) == pytest.approx(1.2)
    assert robust_depth(np.full((10, 10), np.nan, np.float32), (0, 0, 10, 10)) is None


def test_backprojection_and_map_transform():
    intr = CameraIntrinsics(500, 500, 320, 240, 640, 480)
    p = backproject(420, 240, 2.0, intr)                 # 100 px right of centre
    np.testing.assert_allclose(p, [0.4, 0.0, 2.0])
    t = camera_pose_in_map(1.0, 2.0, np.pi / 2, height=0.5)  # facing map +y
    # 2 m ahead -> +y; 0.4 m to the right -> +x (right of +y is +x)
    np.testing.assert_allclose(to_map(p, t), [1.4, 4.0, 0.5], atol=1e-9)
    up = backproject(320, 140, 2.0, intr)                # 100 px above centre
    assert to_map(up, t)[2] == pytest.approx(0.9)


def test_pose_matrix_matches_yaw_rotation():
    q = [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]     # yaw 90 deg
    t = pose_matrix([1, 2, 3], q)
    np.testing.assert_allclose(t[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    intr = CameraIntrinsics.from_k([525, 0, 319.5, 0, 525, 239.5, 0, 0, 1], 640, 480)
    assert (intr.fx, intr.cy) == (525, 239.5)
    with pytest.raises(ValueError):
        CameraIntrinsics.from_k([1, 2, 3], 640, 480)


def test_mask_points_leave_out_holes_and_the_edges_depth_outliers():
    """The points a footprint is made of: the mask's pixels with valid depth, every
    stride-th, in the map frame; a few edge pixels that took the depth of what stands before
    or behind the object are trimmed away."""
    intr = CameraIntrinsics(100, 100, 50, 50, 100, 100)
    d = np.full((100, 100), 4.0, np.float32)
    d[30:70, 30:70] = 2.0
    d[40:44, 40:44] = np.nan                        # a hole
    d[30, 30:36] = 0.5                              # edge pixels with a nearer object's depth
    mask = np.zeros_like(d, bool)
    mask[30:70, 30:70] = True
    t = camera_pose_in_map(0.0, 0.0, 0.0, height=1.0)   # optical z -> map +x
    pts = mask_points(d, mask, intr, t, stride=2)
    assert len(pts) == 20 * 20 - 4 - 3 and np.isfinite(pts).all()   # hole, edge pixels
    np.testing.assert_allclose(pts[:, 0], 2.0)      # all 2 m ahead: the 0.5 m pixels trimmed
    assert np.abs(pts[:, 1]).max() <= 0.4 + 1e-9    # +-20 px at 2 m
    assert mask_points(np.full_like(d, np.nan), mask, intr, t).shape == (0, 3)
    with pytest.raises(DepthImageError, match="mask shape"):
        mask_points(d, mask[:10], intr, t)
