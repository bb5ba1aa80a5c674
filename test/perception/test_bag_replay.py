"""Frames → MCAP bags with realsense-ros topics, replayed through the perception pipeline.

The bags are built once per session into a temporary folder with the same code as
``dgn-frames-to-bag``. TUM office: metric depth; the folder ships no camera poses, so the
camera pose is the identity (camera at the map origin, optical axis along map x) in every frame
and "consistent positions" means consistent in that fixed frame while the camera moves a little.
THOR renders: no metric depth in the bag (their depth PNGs are normalised), so only the
detector stage of the pipeline can run on them.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dgn_ros.core.vocabulary import coco_to_thor
from dgn_ros.perception.backprojection import camera_pose_in_map
from dgn_ros.perception.config import load_perception_config
from dgn_ros.tools import frames_to_bag as frames_bag
from dgn_ros.tools.frames_to_bag import (
    COLOR_TOPIC, DEPTH_TOPIC, FRAME_ID, INFO_TOPIC, FramesError, replay_frames)
from dgn_ros.perception.pipeline import InstancePerception
from dgn_ros.tools.bag_io import BagReader


@pytest.fixture(scope="session")
def bags(tmp_path_factory, frames_dir):
    out = tmp_path_factory.mktemp("bags")
    assert frames_bag.main(["--data-dir", str(frames_dir.parent), "--out", str(out)]) == 0
    return {p.name: p for p in out.iterdir() if p.is_dir()}


def test_bags_carry_realsense_topics_and_camera_info(bags, tum_pairs):
    assert set(bags) == {"tum-office", "thor-task_1", "thor-task_3"}
    with BagReader(bags["tum-office"]) as reader:
        infos = {i.name: (i.msgtype, i.count) for i in reader.topic_infos()}
        assert reader.validate() == 3 * len(tum_pairs)
    assert infos == {COLOR_TOPIC: ("sensor_msgs/msg/Image", len(tum_pairs)),
                     DEPTH_TOPIC: ("sensor_msgs/msg/Image", len(tum_pairs)),
                     INFO_TOPIC: ("sensor_msgs/msg/CameraInfo", len(tum_pairs))}
    with BagReader(bags["thor-task_3"]) as reader:
        assert {i.name for i in reader.topic_infos()} == {COLOR_TOPIC, INFO_TOPIC}  # no depth

    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import CameraInfo, Image
    with BagReader(bags["tum-office"]) as reader:
        msgs = {}
        for topic, stamp, data in reader.messages():
            msgs.setdefault(topic, deserialize_message(
                data, CameraInfo if topic == INFO_TOPIC else Image))
    assert msgs[COLOR_TOPIC].encoding == "rgb8" and msgs[DEPTH_TOPIC].encoding == "16UC1"
    assert {m.header.frame_id for m in msgs.values()} == {FRAME_ID}
    info = msgs[INFO_TOPIC]
    assert (info.width, info.height, info.distortion_model) == (640, 480, "plumb_bob")
    np.testing.assert_allclose(info.k, [525, 0, 319.5, 0, 525, 239.5, 0, 0, 1])


def test_replayed_images_equal_the_files_depth_in_millimetres(bags, tum_pairs, load_rgb):
    frames = list(replay_frames(bags["tum-office"]))
    assert len(frames) == len(tum_pairs)
    first, (rgb_path, depth_path) = frames[0], tum_pairs[0]
    np.testing.assert_array_equal(first.rgb, load_rgb(rgb_path))
    raw = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
    assert first.depth_encoding == "16UC1" and first.depth.dtype == np.uint16
    np.testing.assert_array_equal(first.depth, np.rint(raw / 5.0).astype(np.uint16))
    assert ((first.depth == 0) == (raw == 0)).all()
    assert all(a.stamp_ns < b.stamp_ns for a, b in zip(frames, frames[1:]))
    thor = list(replay_frames(bags["thor-task_3"]))
    assert len(thor) == 16 and thor[0].depth is None
    assert thor[0].intrinsics.fx == pytest.approx(320.0)  # 90 deg FoV at 640 px


def test_thor_bag_replay_finds_chairs_and_a_bed(bags, nanodet_files):
    cfg = load_perception_config(overrides={"keypoints.backend": "orb"})
    seen: dict[str, int] = {}
    perc = None
    for name in ("thor-task_1", "thor-task_3"):
        for frame in replay_frames(bags[name]):
            perc = perc or InstancePerception.from_config(cfg, frame.intrinsics)
            cats = {coco_to_thor(d.label, frozenset(perc.categories))
                    for d in perc.detector.detect(frame.rgb)}
            for c in cats - {None}:
                seen[c] = seen.get(c, 0) + 1
    assert seen.get("Chair", 0) >= 6 and seen.get("Bed", 0) >= 8, seen
    assert seen.get("DiningTable", 0) >= 1, seen


def test_tum_bag_replay_places_a_static_object_consistently(bags, nanodet_files):
    """The kettle on the desk (NanoDet reads it as a bottle) stays put in 3-D across frames."""
    cfg = load_perception_config(overrides={"keypoints.backend": "orb",
                                            "detector.score_threshold": 0.25})
    pose = camera_pose_in_map(0.0, 0.0, 0.0, 0.0)   # identity camera pose (no poses shipped)
    perc, tracks = None, []
    for frame in replay_frames(bags["tum-office"]):
        perc = perc or InstancePerception.from_config(cfg, frame.intrinsics)
        res = perc.process(frame.rgb, frame.depth, pose, stamp=frame.stamp_ns * 1e-9,
                           depth_encoding=frame.depth_encoding)   # 16UC1 mm: default scale
        for o in res.observations:
            assert 0.1 <= o.position[0] < 5.0    # in front (depth.min_m 0.1), in the room
            if o.category == "Bottle":
                tracks.append((o.stamp, o.position, len(o.keypoints)))
    assert len(tracks) >= 4, tracks
    pos = np.array([p for _, p, _ in tracks])
    centre = np.median(pos, axis=0)
    assert 0.3 < centre[0] < 1.0 and centre[1] > 0 and centre[2] < 0  # ahead, left, below
    assert np.linalg.norm(pos - centre, axis=1).max() < 0.2
    close = [(a, b) for a, b in zip(tracks, tracks[1:]) if b[0] - a[0] < 0.1]
    assert close and all(np.linalg.norm(a[1] - b[1]) < 0.05 for a, b in close)
    assert all(k > 0 for _, _, k in tracks)          # F_int: keypoints inside the box


def test_bad_frames_folders_are_refused_clearly(tmp_path, bags, capsys):
    with pytest.raises(FramesError, match="associations.txt"):
        frames_bag.tum_source(tmp_path)
    with pytest.raises(FramesError, match="waypoint_"):
        frames_bag.thor_source(tmp_path)
    (tmp_path / "associations.txt").write_text("1.0 depth/a.png 1.0 rgb/a.png\n")
    with pytest.raises(FramesError, match="none of the associated"):
        frames_bag.tum_source(tmp_path)
    (tmp_path / "associations.txt").write_text("1.0 depth/a.png\n")
    with pytest.raises(FramesError, match=r"associations.txt:1"):
        frames_bag.tum_source(tmp_path)
    out = bags["tum-office"].parent
    assert frames_bag.main([str(bags["tum-office"].parent), "--out", str(out)]) == 1
    assert frames_bag.main(["--out", str(out)]) == 1    # bags exist, no --overwrite
    assert "already exists" in capsys.readouterr().err
