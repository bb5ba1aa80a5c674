"""RGB-D → instances: ground-truth path with known geometry, real TUM RGB-D, goal images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data

from dgn_ros.core.config import ConfigError
from dgn_ros.core.matching import MutualNearestNeighbourMatcher
from dgn_ros.perception.backprojection import (
    CameraIntrinsics, backproject, camera_pose_in_map, depth_to_metres)
from dgn_ros.perception.config import PerceptionConfig, load_perception_config
from dgn_ros.perception.detectors import GroundTruthSegmentationDetector, make_detector
from dgn_ros.perception.keypoints import make_keypoint_extractor
from dgn_ros.perception.pipeline import InstancePerception

TUM_K = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)  # TUM RGB-D default


def test_ground_truth_path_places_instances_and_computes_fext():
    intr = CameraIntrinsics.from_fov(640, 480, 90.0)
    seg = np.zeros((480, 640), np.int32)
    depth = np.full((480, 640), 4000, np.uint16)        # wall at 4 m, millimetres
    seg[200:280, 280:360] = 1                           # chair straight ahead at 2 m
    depth[200:280, 280:360] = 2000
    seg[200:280, 400:440] = 2                           # table 2.1 m, to the right
    depth[200:280, 400:440] = 2100
    depth[230:250, 300:340] = 0                         # invalid pixels inside the chair
    rgb = np.zeros((480, 640, 3), np.uint8)
    det = GroundTruthSegmentationDetector({1: "Chair", 2: "DiningTable"})
    perc = InstancePerception(det, make_keypoint_extractor("orb"), intr,
                              categories=["Chair", "DiningTable", "Bed"])
    t = camera_pose_in_map(1.0, 0.0, 0.0, height=1.0)
    res = perc.process(rgb, depth, t, stamp=3.0, segmentation=seg)
    by = {o.category: o for o in res.observations}
    np.testing.assert_allclose(by["Chair"].position, [3.0, 0.0, 1.0], atol=0.01)
    assert by["DiningTable"].position[1] < -0.5          # right of the camera is -y
    assert by["Chair"].instance_hint == 1 and by["Chair"].stamp == 3.0
    assert res.fext.shape == (2, 3)
    d = np.linalg.norm(by["Chair"].position - by["DiningTable"].position)
    assert d > 2 * 0.2 and np.all(res.fext == 0)         # farther than 2 S: not counted
    perc.config = PerceptionConfig(robot_size_m=1.0)
    res = perc.process(rgb, depth, t, segmentation=seg)
    i = [o.category for o in res.observations].index("Chair")
    assert res.fext[i, 1] == pytest.approx(d, rel=1e-5)  # Eq. 1-2: distance to the table
    assert set(res.timings_ms) >= {"detector", "keypoints", "backprojection", "total"}


def test_tum_office_static_points_are_consistent_across_frames(tum_pairs, xfeat_path,
                                                               load_rgb):
    """Two real RGB-D frames 33 ms apart: matched XFeat points land at the same 3-D place."""
    xfeat = make_keypoint_extractor("xfeat", xfeat_path, max_keypoints=1024)
    (rgb_a, dep_a), (rgb_b, dep_b) = tum_pairs[12], tum_pairs[13]
    ka, kb = xfeat.extract(load_rgb(rgb_a)), xfeat.extract(load_rgb(rgb_b))
    da = depth_to_metres(cv2.imread(str(dep_a), cv2.IMREAD_UNCHANGED), "16UC1", 0.0002)
    db = depth_to_metres(cv2.imread(str(dep_b), cv2.IMREAD_UNCHANGED), "16UC1", 0.0002)
    matches = MutualNearestNeighbourMatcher(0.9).match(ka.descriptors, kb.descriptors)
    dists = []
    for i, j in matches:
        (ua, va), (ub, vb) = ka.points[i], kb.points[j]
        za, zb = da[int(va), int(ua)], db[int(vb), int(ub)]
        if np.isfinite(za) and np.isfinite(zb):
            pa, pb = backproject(ua, va, za, TUM_K), backproject(ub, vb, zb, TUM_K)
            dists.append(np.linalg.norm(pa - pb))
    assert len(dists) >= 100
    assert np.median(dists) < 0.05  # camera moved a few cm at most in 33 ms


def test_yolo_pipeline_on_tum_office_runs_end_to_end(tum_pairs, yolo_files, xfeat_path,
                                                     load_rgb):
    cfg = load_perception_config(overrides={"depth.mm_scale": 0.0002,
                                            "detector.backend": "yolov5",
                                            "detector.score_threshold": 0.08})
    perc = InstancePerception.from_config(cfg, TUM_K)
    rgb_path, dep_path = tum_pairs[16]
    res = perc.process(load_rgb(rgb_path), cv2.imread(str(dep_path), cv2.IMREAD_UNCHANGED),
                       camera_pose_in_map(0, 0, 0, 1.2), stamp=1.0)
    for o in res.observations:                        # whatever it finds lies in the room
        assert 0.2 < o.position[0] < 6.0 and abs(o.position[1]) < 4.0
        assert o.keypoints.shape[0] == o.descriptors.shape[0]
    assert res.fext.shape == (len(res.observations), len(perc.categories))


def test_goal_image_category_and_keypoints(yolo_files, xfeat_path):
    perc = InstancePerception(make_detector("yolov5", score_threshold=0.3),
                              make_keypoint_extractor("xfeat", xfeat_path),
                              CameraIntrinsics.from_fov(600, 400, 90))
    category, kps, desc = perc.describe_goal_image(skimage.data.coffee())
    assert category == "Cup"
    assert len(kps) >= 50 and desc.shape == (len(kps), 64)
    category, kps, _ = perc.describe_goal_image(np.full((480, 640, 3), 128, np.uint8))
    assert category is None


def test_depth_must_be_aligned_to_colour():
    perc = InstancePerception(GroundTruthSegmentationDetector({}), None,
                              CameraIntrinsics.from_fov(64, 48, 90))
    with pytest.raises(ValueError, match="aligned"):
        perc.process(np.zeros((48, 64, 3), np.uint8), np.zeros((24, 32), np.uint16), np.eye(4))


def test_config_errors_name_the_key(tmp_path):
    cfg = load_perception_config()
    assert cfg.detector.backend == "nanodet" and cfg.keypoints.backend == "xfeat"
    for override, pattern in [({"detector.bogus": 1}, "unknown key detector.bogus"),
                              ({"detector.score_threshold": "high"}, "must be a number"),
                              ({"keypoints.backend": "sift"}, "keypoints.backend must be one"),
                              ({"depth.max_m": 0.05}, "depth.max_m must exceed"),
                              ({"matcher.ratio": 1.5}, "matcher.ratio = 1.5 out of range")]:
        with pytest.raises(ConfigError, match=pattern):
            load_perception_config(overrides=override)
    bad = tmp_path / "p.yaml"
    bad.write_text("detector: [1, 2]\n")
    with pytest.raises(ConfigError, match="detector must be a mapping"):
        load_perception_config(bad)


def test_the_goal_depth_picks_the_object_on_the_surface():
    """describe_goal with the goal image's depth (perception_node's describe_goal_image with
    a depth in the request): the bowl on the table instead of the table; a depth image of
    another size is an error naming both sizes."""
    seg = np.zeros((120, 160), np.int32)
    seg[60:120, 10:130] = 1                      # the table, its columns hold the centre
    seg[50:60, 82:92] = 2                        # the bowl on it, a little off the centre
    det = GroundTruthSegmentationDetector({1: "DiningTable", 2: "Bowl"}, min_pixels=20)

    class Fixed:
        name = det.name

        def detect(self, rgb, segmentation=None):
            return det.detect(rgb, segmentation=seg)

    perc = InstancePerception(Fixed(), None, CameraIntrinsics.from_fov(160, 120, 90))
    rgb = np.full((120, 160, 3), 90, np.uint8)
    depth = np.where(seg == 2, 0.9, 0.6).astype(np.float32)
    assert perc.describe_goal(rgb).category == "DiningTable"
    bowl = perc.describe_goal(rgb, depth)
    assert bowl.category == "Bowl"
    # the table is the goal image's other object (the context test's input)
    assert [(c, tuple(d.box_xyxy)) for c, d in bowl.context] == \
        [("DiningTable", tuple(perc.describe_goal(rgb).detection.box_xyxy))]
    assert perc.describe_goal_image(rgb, depth)[0] == "Bowl"
    with pytest.raises(ValueError, match="goal depth is 80x60, the goal image 160x120"):
        perc.describe_goal(rgb, depth[::2, ::2])
