"""Detector backends on real photos, decoding of both YOLO layouts, and refused model files."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
import skimage.data
from onnx import TensorProto, helper, numpy_helper

from dgn_ros.perception.detectors import (
    GroundTruthSegmentationDetector, NanoDetDetector, YoloV5Detector, YoloV8Detector,
    letterbox, make_detector, nms_per_class)
from dgn_ros.perception.models.artifacts import ModelFileError


def constant_model(path, output: np.ndarray, input_hw=(64, 64), extra_outputs=()) -> str:
    """An ONNX model whose output(s) are constants (the image input is read but ignored)."""
    outs = [("output", output)] + list(extra_outputs)
    nodes, inits, infos = [], [], []
    nodes.append(helper.make_node("ReduceSum", ["images"], ["s"], keepdims=0))
    nodes.append(helper.make_node("Mul", ["s", "zero"], ["z"]))
    inits.append(numpy_helper.from_array(np.zeros((), np.float32), "zero"))
    for name, arr in outs:
        inits.append(numpy_helper.from_array(arr.astype(np.float32), f"{name}_c"))
        nodes.append(helper.make_node("Add", [f"{name}_c", "z"], [name]))
        infos.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, list(arr.shape)))
    graph = helper.make_graph(nodes, "const", [helper.make_tensor_value_info(
        "images", TensorProto.FLOAT, [1, 3, *input_hw])], infos, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return str(path)


def test_yolov3_tiny_finds_cup_in_skimage_coffee(yolo_files):
    det = make_detector("yolov5", score_threshold=0.3)
    found = det.detect(skimage.data.coffee())
    assert found and found[0].label == "cup"
    x0, y0, x1, y1 = found[0].box_xyxy
    assert 100 < (x0 + x1) / 2 < 450 and 0 < (y0 + y1) / 2 < 300  # the cup, top middle


def test_yolov3_tiny_on_thor_renders(frames_dir, yolo_files, load_rgb):
    det = make_detector("yolov5", score_threshold=0.15)
    task3 = frames_dir / "thor-render" / "task_3_start_6.25_2.50_to_door_door_4_5"
    chairs = det.detect(load_rgb(task3 / "waypoint_03_rgb.png"))
    assert "chair" in [d.label for d in chairs]
    task1 = frames_dir / "thor-render" / "task_1_start_5.50_7.75_to_door_door_5_6"
    labels = [d.label for d in det.detect(load_rgb(task1 / "waypoint_07_rgb.png"))]
    assert "book" in labels
    labels = [d.label for d in det.detect(load_rgb(task1 / "waypoint_02_rgb.png"))]
    assert "tvmonitor" in labels  # the picture on the wall reads as a screen


def test_letterbox_round_trip():
    img = np.zeros((480, 640, 3), np.uint8)
    out, scale, (px, py) = letterbox(img, (416, 416))
    assert out.shape == (416, 416, 3) and scale == pytest.approx(0.65)
    assert (px, py) == (0.0, 52.0)


def test_nms_is_per_class():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [0, 0, 10, 10]], np.float32)
    keep = nms_per_class(boxes, np.array([0.9, 0.8, 0.7]), np.array([0, 0, 1]), 0.1, 0.5, 10)
    assert sorted(keep.tolist()) == [0, 2]


def test_yolov8_layout_decodes_a_known_box(tmp_path):
    out = np.zeros((1, 4 + 3, 5), np.float32)
    out[0, :4, 2] = [32, 32, 16, 8]   # cx, cy, w, h in a 64x64 input
    out[0, 4 + 1, 2] = 0.9            # class 1
    path = constant_model(tmp_path / "v8.onnx", out)
    det = YoloV8Detector(path, class_names=["a", "b", "c"], input_size=64)
    (d,) = det.detect(np.zeros((128, 128, 3), np.uint8))  # 2x the input: boxes scale by 2
    assert d.label == "b" and d.score == pytest.approx(0.9)
    np.testing.assert_allclose(d.box_xyxy, (48, 56, 80, 72))


def test_yolov5_layout_multiplies_objectness(tmp_path):
    out = np.zeros((1, 6, 5 + 2), np.float32)
    out[0, 0] = [32, 32, 10, 10, 0.5, 0.2, 0.8]
    path = constant_model(tmp_path / "v5.onnx", out)
    (d,) = YoloV5Detector(path, class_names=["x", "y"], input_size=64,
                          score_threshold=0.3).detect(np.zeros((64, 64, 3), np.uint8))
    assert d.label == "y" and d.score == pytest.approx(0.4)


def test_wrong_class_count_is_refused(tmp_path, yolo_files):
    with pytest.raises(ModelFileError, match="80 classes.*3"):
        YoloV5Detector(yolo_files["onnx"], class_names=["a", "b", "c"])


def test_wrong_layout_is_refused_with_a_hint(tmp_path, yolo_files):
    with pytest.raises(ModelFileError, match="YOLOv5 layout"):
        YoloV8Detector(yolo_files["onnx"], class_names_file=yolo_files["names"])
    v8 = constant_model(tmp_path / "v8.onnx", np.zeros((1, 84, 8400), np.float32))
    with pytest.raises(ModelFileError, match="YOLOv8 layout"):
        YoloV5Detector(v8, class_names=[str(i) for i in range(80)], input_size=64)


def test_wrong_input_shape_and_size_are_refused(tmp_path, yolo_files):
    with pytest.raises(ModelFileError, match="fixed at 416x416.*input_size is 320"):
        YoloV5Detector(yolo_files["onnx"], class_names_file=yolo_files["names"],
                       input_size=320)
    with pytest.raises(ModelFileError, match="image input"):
        make_detector("yolov8", model=ensure_xfeat(), class_names_file=yolo_files["names"])
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    with pytest.raises(ModelFileError, match="cannot load"):
        YoloV5Detector(bad, class_names=["a"])


def ensure_xfeat():
    from dgn_ros.perception.models.fetch import ensure_model
    return ensure_model("xfeat")["onnx"]


def test_nanodet_layout_decodes_a_known_box(tmp_path):
    """Per-stride outputs; distances are softmax expectations over 8 bins times the stride."""
    nc, bins = 3, 8
    outs = []
    for stride in (8, 16, 32):
        n = (64 // stride) ** 2
        cls = np.zeros((1, n, nc), np.float32)
        box = np.full((1, n, 4 * bins), -50.0, np.float32)
        if stride == 16:
            cls[0, 5, 2] = 0.7                 # cell (x=1, y=1): centre (24, 24)
            box[0, 5].reshape(4, bins)[:, 1] = 50.0  # every side 1 bin = 16 px
        outs += [(f"cls{stride}", cls), (f"box{stride}", box)]
    path = constant_model(tmp_path / "nano.onnx", outs[0][1], extra_outputs=outs[1:])
    det = NanoDetDetector(path, class_names=["a", "b", "c"], input_size=64)
    (d,) = det.detect(np.zeros((64, 64, 3), np.uint8))
    assert d.label == "c" and d.score == pytest.approx(0.7)
    np.testing.assert_allclose(d.box_xyxy, (8, 8, 40, 40), atol=1e-3)


def test_ground_truth_segmentation_backend():
    seg = np.zeros((40, 60), np.int32)
    seg[5:15, 10:30] = 7
    seg[20:40, 0:10] = 9
    seg[0:2, 0:2] = 11  # too small
    det = GroundTruthSegmentationDetector({7: "Chair", 9: "Bed", 11: "Cup"}, min_pixels=10)
    found = det.detect(None, segmentation=seg)
    assert [(d.label, d.box_xyxy, d.instance_hint) for d in found] == [
        ("Chair", (10.0, 5.0, 30.0, 15.0), 7), ("Bed", (0.0, 20.0, 10.0, 40.0), 9)]
    assert found[0].mask.sum() == 200
    with pytest.raises(ValueError, match="segmentation"):
        det.detect(np.zeros((40, 60, 3), np.uint8))


def test_instance_pixels_are_each_masks_nonzero_pixels():
    """One sort of the image stands for a scan per instance: every id's pixels, in the
    order np.nonzero of its mask gives them, and the box of its pixels."""
    from dgn_ros.perception.segmentation import instance_pixels, pixel_box

    rng = np.random.default_rng(5)
    seg = np.full((48, 64), -1, np.int32)
    for _ in range(25):
        y, x, h, w = (int(v) for v in rng.integers(0, 40, 4))
        seg[y:y + h + 1, x:x + w + 1] = int(rng.integers(0, 30))
    got = instance_pixels(seg)
    assert [i for i, _ in got] == np.unique(seg).tolist()
    for inst, index in got:
        mask = seg == inst
        np.testing.assert_array_equal(index, np.flatnonzero(mask))
        ys, xs = np.nonzero(mask)
        assert pixel_box(index, seg.shape[1]) == (xs.min(), ys.min(), xs.max(), ys.max())
    assert instance_pixels(np.zeros((0, 4), np.int32)) == []
