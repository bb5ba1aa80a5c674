"""Keypoints + matcher on a real photo and its known homography warp; XFeat against ORB."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data

from dgn_ros.core.matching import MutualNearestNeighbourMatcher
from dgn_ros.perception.keypoints import (
    Keypoints, SuperPointExtractor, make_keypoint_extractor, sample_bicubic)
from dgn_ros.perception.models.artifacts import ModelFileError

H_TRUE = np.array([[0.9, 0.05, 30.0], [-0.04, 0.95, 20.0], [1e-4, 5e-5, 1.0]])


@pytest.fixture(scope="module")
def pair():
    img = cv2.resize(skimage.data.astronaut(), (640, 640))[80:560]  # 640x480
    warped = cv2.warpPerspective(img, H_TRUE, (640, 480))
    return img, warped


def correct_matches(extractor, img, warped, ratio=0.9) -> tuple[int, int]:
    a, b = extractor.extract(img), extractor.extract(warped)
    m = MutualNearestNeighbourMatcher(ratio).match(a.descriptors, b.descriptors)
    proj = cv2.perspectiveTransform(a.points[m[:, 0]].reshape(-1, 1, 2).astype(np.float64),
                                    H_TRUE).reshape(-1, 2)
    err = np.linalg.norm(proj - b.points[m[:, 1]], axis=1)
    return int((err < 3.0).sum()), len(m)


def test_xfeat_matches_homography_pair_as_well_as_orb(pair, xfeat_path):
    """On this mild warp ORB is strong too: XFeat must be in its league, not far behind."""
    xfeat = make_keypoint_extractor("xfeat", xfeat_path, max_keypoints=2048)
    orb = make_keypoint_extractor("orb", max_keypoints=2048)
    good_x, all_x = correct_matches(xfeat, *pair)
    good_o, all_o = correct_matches(orb, *pair)
    print(f"xfeat {good_x}/{all_x} correct, orb {good_o}/{all_o}")
    assert good_x >= 300 and good_x / all_x >= 0.8
    assert good_x >= 0.5 * good_o and good_x / all_x >= good_o / all_o - 0.1


def test_akaze_and_orb_find_correct_matches(pair):
    for name in ("akaze", "orb"):
        good, total = correct_matches(make_keypoint_extractor(name), *pair, ratio=0.8)
        assert good >= 50 and good / total >= 0.6, name


def test_xfeat_output_shapes_and_odd_sizes(xfeat_path):
    xfeat = make_keypoint_extractor("xfeat", xfeat_path, max_keypoints=500)
    img = skimage.data.coffee()  # 600x400: not a multiple of 32 -> resized and rescaled
    k = xfeat.extract(img)
    assert len(k) == 500 and k.descriptors.shape == (500, 64)
    np.testing.assert_allclose(np.linalg.norm(k.descriptors, axis=1), 1.0, atol=1e-5)
    assert k.points[:, 0].max() < 600 and k.points[:, 1].max() < 400
    assert np.all(np.diff(k.scores) <= 0)


def test_keypoints_inside_box_and_mask():
    k = Keypoints(np.array([[1, 1], [5, 5], [9, 2]], np.float32), np.ones(3, np.float32),
                  np.eye(3, dtype=np.float32))
    assert len(k.inside((0, 0, 6, 6))) == 2
    mask = np.zeros((10, 10), bool)
    mask[5, 5] = True
    sub = k.inside((0, 0, 6, 6), mask)
    assert sub.points.tolist() == [[5, 5]] and sub.descriptors.tolist() == [[0, 1, 0]]


def test_bicubic_sampling_is_exact_at_cell_centres_and_keeps_constants():
    """PyTorch's A = -0.75 kernel interpolates samples and reproduces constants (not ramps)."""
    ramp = np.tile(np.arange(10, dtype=np.float32), (6, 1))[None]
    got = sample_bicubic(ramp, np.array([2.0, 3.5, 7.0]), np.array([2.0, 2.0, 3.0]))
    np.testing.assert_allclose(got[:, 0], [2.0, 3.5, 7.0], atol=1e-5)
    flat = np.full((2, 6, 10), 3.0, np.float32)
    got = sample_bicubic(flat, np.array([2.3, 5.7]), np.array([1.6, 3.1]))
    np.testing.assert_allclose(got, 3.0, atol=1e-5)


def test_superpoint_backend_refuses_a_model_of_another_kind(yolo_files, xfeat_path):
    with pytest.raises(ModelFileError, match="SuperPoint"):
        SuperPointExtractor(yolo_files["onnx"])
    with pytest.raises(ValueError, match="superpoint backend needs a model"):
        make_keypoint_extractor("superpoint")
    with pytest.raises(ValueError, match="unknown backend"):
        make_keypoint_extractor("sift")
