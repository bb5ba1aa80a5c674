"""Object detectors behind one interface, chosen by a parameter (Sec. III-A.1, "target recognition").

Backends: YOLOv8-layout ONNX (``[1, 4+nc, N]``, e.g. a user's own ``yolov8n.onnx``), YOLOv5/v3
layout (``[1, N, 5+nc]``; the converted yolov3-tiny), NanoDet (per-stride class scores and
distribution-focal box bins) and the simulator's ground-truth segmentation. All return
:class:`Detection` lists with boxes in the pixel frame of the image given. A model whose input or
outputs do not fit the backend is refused with :class:`ModelFileError` saying what was expected
and what was found.
"""

from __future__ import annotations

import ast
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Protocol, Sequence, runtime_checkable

import cv2
import numpy as np

from dgn_ros.perception.models.artifacts import ModelFileError
from dgn_ros.perception.onnx_session import open_session
from dgn_ros.perception.segmentation import instance_pixels, pixel_box


@dataclass
class Detection:
    """One detected object: label (detector vocabulary), score in [0,1], box, optional mask."""

    label: str
    score: float
    box_xyxy: tuple[float, float, float, float]
    mask: np.ndarray | None = None
    class_id: int = -1
    instance_hint: int = -1  # ground-truth instance id (simulator only)


@runtime_checkable
class Detector(Protocol):
    """Anything that finds objects in an RGB image."""

    name: str

    def detect(self, rgb: np.ndarray, segmentation: np.ndarray | None = None) -> list[Detection]:
        ...


def read_class_names(path: str | os.PathLike) -> list[str]:
    """One class name per line (Darknet ``coco.names`` style); blank lines ignored."""
    p = Path(path)
    try:
        names = [line.strip() for line in p.read_text(encoding="utf-8").splitlines()]
    except OSError as exc:
        raise ModelFileError(f"{p}: cannot read class-name file ({exc.strerror})") from exc
    names = [n for n in names if n]
    if not names:
        raise ModelFileError(f"{p}: class-name file has no names")
    return names


def letterbox(image: np.ndarray, size: tuple[int, int], pad_value: int = 114
              ) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Resize keeping the aspect ratio and pad to ``size`` (h, w), centred.

    Returns the padded image, the scale applied and the (x, y) padding, so that a box in the
    padded image maps back with ``(box - pad) / scale``.
    """
    h, w = image.shape[:2]
    th, tw = size
    scale = min(th / h, tw / w)
    nh, nw = int(round(h * scale)), int(round(w * scale))
    resized = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR) if (nh, nw) != (h, w) \
        else image
    px, py = (tw - nw) / 2.0, (th - nh) / 2.0
    top, left = int(round(py - 0.1)), int(round(px - 0.1))
    out = cv2.copyMakeBorder(resized, top, th - nh - top, left, tw - nw - left,
                             cv2.BORDER_CONSTANT, value=(pad_value,) * 3)
    return out, scale, (float(left), float(top))


def nms_per_class(boxes_xyxy: np.ndarray, scores: np.ndarray, class_ids: np.ndarray,
                  score_threshold: float, iou_threshold: float, max_detections: int
                  ) -> np.ndarray:
    """Indices kept by per-class non-maximum suppression (OpenCV's batched NMS), best first."""
    if len(scores) == 0:
        return np.zeros(0, np.int64)
    xywh = np.concatenate([boxes_xyxy[:, :2], boxes_xyxy[:, 2:] - boxes_xyxy[:, :2]], axis=1)
    keep = cv2.dnn.NMSBoxesBatched(xywh.astype(np.float64).tolist(),
                                   scores.astype(np.float64).tolist(),
                                   class_ids.astype(np.int64).tolist(),
                                   float(score_threshold), float(iou_threshold))
    keep = np.asarray(keep, np.int64).reshape(-1)
    keep = keep[np.argsort(-scores[keep], kind="stable")]
    return keep[:max_detections]


def _fixed(dim: object) -> int | None:
    return dim if isinstance(dim, int) and dim > 0 else None


class _OnnxDetector:
    """Shared part of the ONNX backends: session, input checks, names, thresholds."""

    name = "onnx"

    def __init__(self, model_path: str | os.PathLike, class_names: Sequence[str] | None = None,
                 class_names_file: str | os.PathLike | None = None, input_size: int = 416,
                 score_threshold: float = 0.25, iou_threshold: float = 0.45,
                 max_detections: int = 100, threads: int = 0, use_letterbox: bool = True):
        self.model_path = Path(model_path)
        self.session = open_session(model_path, threads)
        inputs = self.session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4 or inputs[0].shape[1] not in (3, "3"):
            raise ModelFileError(
                f"{model_path}: expected one image input [1,3,H,W]; found "
                f"{[(i.name, i.shape) for i in inputs]}")
        self.input_name = inputs[0].name
        h, w = _fixed(inputs[0].shape[2]), _fixed(inputs[0].shape[3])
        if h is not None and w is not None:
            if (h, w) != (input_size, input_size) and input_size != 0:
                raise ModelFileError(
                    f"{model_path}: model input is fixed at {w}x{h}, parameter input_size is "
                    f"{input_size}; set input_size to {h} (or 0 to take the model's)")
            self.input_hw = (h, w)
        else:
            if input_size <= 0 or input_size % 32:
                raise ModelFileError(
                    f"{model_path}: model input size is dynamic; input_size must be a positive "
                    f"multiple of 32, got {input_size}")
            self.input_hw = (input_size, input_size)
        if class_names is None and class_names_file is not None:
            class_names = read_class_names(class_names_file)
        if class_names is None:
            class_names = self._embedded_names()
        if class_names is None:
            raise ModelFileError(
                f"{model_path}: no class names: give a class-name file (one name per line)")
        self.class_names = list(class_names)
        if not 0.0 <= score_threshold <= 1.0 or not 0.0 < iou_threshold <= 1.0:
            raise ValueError(f"score_threshold {score_threshold} / iou_threshold "
                             f"{iou_threshold} out of range [0,1]")
        self.score_threshold = float(score_threshold)
        self.iou_threshold = float(iou_threshold)
        self.max_detections = int(max_detections)
        self.use_letterbox = use_letterbox

    def _embedded_names(self) -> list[str] | None:
        """Ultralytics exports carry ``names`` ({0: 'person', ...}) in the ONNX metadata."""
        meta = self.session.get_modelmeta().custom_metadata_map
        if "names" not in meta:
            return None
        try:
            names = ast.literal_eval(meta["names"])
        except (ValueError, SyntaxError) as exc:
            raise ModelFileError(f"{self.model_path}: metadata 'names' is unreadable") from exc
        if isinstance(names, dict):
            return [str(names[k]) for k in sorted(names)]
        return [str(n) for n in names]

    def _check_classes(self, found: int, layout: str) -> None:
        if found != len(self.class_names):
            raise ModelFileError(
                f"{self.model_path}: {layout} output has {found} classes, the class names give "
                f"{len(self.class_names)}; model and class-name file do not belong together")

    def _prepare(self, rgb: np.ndarray) -> tuple[np.ndarray, float, float, float, float]:
        img = np.asarray(rgb)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"detector input must be (H, W, 3) uint8 RGB, got {img.shape} "
                             f"{img.dtype}")
        if self.use_letterbox:
            padded, scale, (px, py) = letterbox(img, self.input_hw)
            return padded, scale, scale, px, py
        h, w = img.shape[:2]
        resized = cv2.resize(img, (self.input_hw[1], self.input_hw[0]),
                             interpolation=cv2.INTER_LINEAR)
        return resized, self.input_hw[1] / w, self.input_hw[0] / h, 0.0, 0.0

    def _finish(self, boxes: np.ndarray, scores: np.ndarray, cls: np.ndarray, sx: float,
                sy: float, px: float, py: float, image_hw: tuple[int, int]) -> list[Detection]:
        ok = scores >= self.score_threshold
        boxes, scores, cls = boxes[ok], scores[ok], cls[ok]
        keep = nms_per_class(boxes, scores, cls, self.score_threshold, self.iou_threshold,
                             self.max_detections)
        h, w = image_hw
        out = []
        for i in keep:
            x0, y0, x1, y1 = boxes[i]
            x0, x1 = np.clip([(x0 - px) / sx, (x1 - px) / sx], 0, w)
            y0, y1 = np.clip([(y0 - py) / sy, (y1 - py) / sy], 0, h)
            if x1 - x0 < 1 or y1 - y0 < 1:
                continue
            out.append(Detection(self.class_names[int(cls[i])], float(scores[i]),
                                 (float(x0), float(y0), float(x1), float(y1)),
                                 class_id=int(cls[i])))
        return out


def _cxcywh_to_xyxy(b: np.ndarray) -> np.ndarray:
    return np.concatenate([b[:, :2] - b[:, 2:4] / 2, b[:, :2] + b[:, 2:4] / 2], axis=1)


class YoloV5Detector(_OnnxDetector):
    """YOLOv5/v3 layout ``[1, N, 5+nc]``: cx, cy, w, h (input pixels), objectness, classes."""

    name = "yolov5"

    def __init__(self, model_path: str | os.PathLike, **kw):
        super().__init__(model_path, **kw)
        outs = self.session.get_outputs()
        shape = outs[0].shape
        if len(outs) != 1 or len(shape) != 3 or _fixed(shape[0]) not in (1, None):
            raise ModelFileError(
                f"{model_path}: expected one output [1, N, 5+nc] (YOLOv5/v3 layout); found "
                f"{[(o.name, o.shape) for o in outs]}")
        last, middle = _fixed(shape[2]), _fixed(shape[1])
        nc = len(self.class_names)
        if last is not None and last - 5 != nc and middle is not None and middle - 4 == nc:
            raise ModelFileError(
                f"{model_path}: output {list(shape)} looks like the YOLOv8 layout [1, 4+nc, N] "
                f"(nc = {nc}); use detector backend 'yolov8'")
        if last is not None:
            self._check_classes(last - 5, "YOLOv5 [1, N, 5+nc]")

    def detect(self, rgb: np.ndarray, segmentation: np.ndarray | None = None) -> list[Detection]:
        img, sx, sy, px, py = self._prepare(rgb)
        blob = (img.transpose(2, 0, 1)[None].astype(np.float32) / 255.0)
        out = self.session.run(None, {self.input_name: blob})[0]
        pred = np.asarray(out)[0]
        self._check_classes(pred.shape[1] - 5, "YOLOv5 [1, N, 5+nc]")
        cls_scores = pred[:, 5:] * pred[:, 4:5]
        cls = cls_scores.argmax(axis=1)
        scores = cls_scores[np.arange(len(cls)), cls]
        return self._finish(_cxcywh_to_xyxy(pred[:, :4]), scores, cls, sx, sy, px, py,
                            rgb.shape[:2])


class YoloV8Detector(_OnnxDetector):
    """YOLOv8 layout ``[1, 4+nc, N]``: cx, cy, w, h (input pixels), class scores (no objectness)."""

    name = "yolov8"

    def __init__(self, model_path: str | os.PathLike, **kw):
        super().__init__(model_path, **kw)
        outs = self.session.get_outputs()
        shape = outs[0].shape
        if len(outs) != 1 or len(shape) != 3:
            raise ModelFileError(
                f"{model_path}: expected one output [1, 4+nc, N] (YOLOv8 layout); found "
                f"{[(o.name, o.shape) for o in outs]}")
        rows, cols = _fixed(shape[1]), _fixed(shape[2])
        nc = len(self.class_names)
        if rows is not None and rows - 4 != nc and cols is not None and cols - 5 == nc:
            raise ModelFileError(
                f"{model_path}: output {list(shape)} looks like the YOLOv5 layout [1, N, 5+nc] "
                f"(nc = {nc}); use detector backend 'yolov5'")
        if rows is not None:
            self._check_classes(rows - 4, "YOLOv8 [1, 4+nc, N]")

    def detect(self, rgb: np.ndarray, segmentation: np.ndarray | None = None) -> list[Detection]:
        img, sx, sy, px, py = self._prepare(rgb)
        blob = (img.transpose(2, 0, 1)[None].astype(np.float32) / 255.0)
        pred = np.asarray(self.session.run(None, {self.input_name: blob})[0])[0].T
        self._check_classes(pred.shape[1] - 4, "YOLOv8 [1, 4+nc, N]")
        cls = pred[:, 4:].argmax(axis=1)
        scores = pred[np.arange(len(cls)), 4 + cls]
        return self._finish(_cxcywh_to_xyxy(pred[:, :4]), scores, cls, sx, sy, px, py,
                            rgb.shape[:2])


class NanoDetDetector(_OnnxDetector):
    """NanoDet: per stride, class scores ``[1, N, nc]`` (sigmoid applied) and box bins
    ``[1, N, 4*(reg_max+1)]`` (distances to left/top/right/bottom as a softmax over bins, in
    units of the stride, measured from the cell centre (i + 0.5)·stride). Input BGR normalised
    by mean (103.53, 116.28, 123.675) and std (57.375, 57.12, 58.395).
    """

    name = "nanodet"
    MEAN = np.array([103.53, 116.28, 123.675], np.float32)
    STD = np.array([57.375, 57.12, 58.395], np.float32)

    def __init__(self, model_path: str | os.PathLike, **kw):
        kw.setdefault("use_letterbox", False)
        super().__init__(model_path, **kw)
        outs = self.session.get_outputs()
        nc = len(self.class_names)
        by_n: dict[int, dict[str, str]] = {}
        for o in outs:
            if len(o.shape) != 3 or _fixed(o.shape[1]) is None or _fixed(o.shape[2]) is None:
                raise ModelFileError(f"{model_path}: NanoDet output {o.name} has shape "
                                     f"{o.shape}; expected [1, N, C] with fixed N and C")
            n, c = o.shape[1], o.shape[2]
            kind = "cls" if c == nc else "box" if c % 4 == 0 and c != nc else None
            if kind is None:
                raise ModelFileError(
                    f"{model_path}: NanoDet output {o.name} {o.shape}: last dim {c} is neither "
                    f"the class count {nc} nor 4*(reg_max+1)")
            by_n.setdefault(n, {})[kind] = o.name
        self.levels: list[tuple[int, str, str, int]] = []  # (stride, cls, box, bins)
        h, w = self.input_hw
        for n, pair in sorted(by_n.items(), reverse=True):
            if set(pair) != {"cls", "box"}:
                raise ModelFileError(
                    f"{model_path}: NanoDet level with {n} cells lacks a class or box output "
                    f"(found {sorted(pair)}); class count {nc} may be wrong")
            stride = int(round(np.sqrt(h * w / n)))
            if (h // stride) * (w // stride) != n:
                raise ModelFileError(f"{model_path}: {n} cells do not fit input {w}x{h}")
            bins = next(o.shape[2] for o in outs if o.name == pair["box"]) // 4
            self.levels.append((stride, pair["cls"], pair["box"], bins))
        if not self.levels:
            raise ModelFileError(f"{model_path}: no NanoDet outputs")

    def detect(self, rgb: np.ndarray, segmentation: np.ndarray | None = None) -> list[Detection]:
        img, sx, sy, px, py = self._prepare(rgb)
        bgr = img[:, :, ::-1].astype(np.float32)
        blob = ((bgr - self.MEAN) / self.STD).transpose(2, 0, 1)[None]
        names = [n for _, c, b, _ in self.levels for n in (c, b)]
        results = dict(zip(names, self.session.run(names, {self.input_name: blob})))
        all_boxes, all_scores, all_cls = [], [], []
        h, w = self.input_hw
        for stride, cname, bname, bins in self.levels:
            scores = results[cname][0]
            cls = scores.argmax(axis=1)
            best = scores[np.arange(len(cls)), cls]
            sel = best >= self.score_threshold
            if not sel.any():
                continue
            reg = results[bname][0][sel].reshape(-1, 4, bins)
            reg = np.exp(reg - reg.max(axis=2, keepdims=True))
            reg /= reg.sum(axis=2, keepdims=True)
            dist = (reg * np.arange(bins, dtype=np.float32)).sum(axis=2) * stride
            idx = np.nonzero(sel)[0]
            gw = w // stride
            cx = (idx % gw + 0.5) * stride
            cy = (idx // gw + 0.5) * stride
            all_boxes.append(np.stack([cx - dist[:, 0], cy - dist[:, 1], cx + dist[:, 2],
                                       cy + dist[:, 3]], axis=1))
            all_scores.append(best[sel])
            all_cls.append(cls[sel])
        if not all_boxes:
            return []
        return self._finish(np.concatenate(all_boxes), np.concatenate(all_scores),
                            np.concatenate(all_cls), sx, sy, px, py, rgb.shape[:2])


class GroundTruthSegmentationDetector:
    """Detections from the simulator's instance-id image: one per visible known instance.

    ``id_to_category`` maps instance ids to AI2-THOR types; ids not in it (walls, floor,
    background) are ignored. The box is the extent of the instance's pixels, the mask its
    pixels, the score 1. Same output as the learned detectors, so the rest of the pipeline
    cannot tell them apart.
    """

    name = "ground_truth"

    def __init__(self, id_to_category: Mapping[int, str], min_pixels: int = 50):
        self.id_to_category = {int(k): str(v) for k, v in id_to_category.items()}
        self.min_pixels = int(min_pixels)

    def detect(self, rgb: np.ndarray | None = None,
               segmentation: np.ndarray | None = None) -> list[Detection]:
        if segmentation is None:
            raise ValueError("ground_truth detector needs the instance-id segmentation image")
        seg = np.asarray(segmentation)
        if seg.ndim != 2 or not np.issubdtype(seg.dtype, np.integer):
            raise ValueError(f"segmentation must be an (H, W) integer image, got {seg.shape} "
                             f"{seg.dtype}")
        found = []
        for inst, index in instance_pixels(seg):
            category = self.id_to_category.get(inst)
            if category is None or index.size < self.min_pixels:
                continue
            x0, y0, x1, y1 = pixel_box(index, seg.shape[1])
            found.append((index.size, Detection(category, 1.0, (float(x0), float(y0),
                                                                float(x1 + 1), float(y1 + 1)),
                                                mask=seg == inst, instance_hint=int(inst))))
        found.sort(key=lambda sized: -sized[0])   # largest first; stable, ids ascending on ties
        return [det for _, det in found]


#: detector backend → default fetched model (``make models``)
DEFAULT_MODELS = {"yolov5": "yolov3-tiny", "nanodet": "nanodet-m"}
#: fetched NanoDet-m builds by input side (``input_size``): 416 as published, 320 (0.59 of the
#: arithmetic, for 320x240 frames; it finds somewhat fewer objects)
NANODET_BY_INPUT = {416: "nanodet-m", 320: "nanodet-m-320"}
#: the default backend: NanoDet-m finds chairs, beds and tables in the AI2-THOR renders where
#: yolov3-tiny finds almost nothing (benchmarks/bench_perception.py, test_nanodet_*)
DEFAULT_BACKEND = "nanodet"


def make_detector(backend: str, model: str | os.PathLike | None = None,
                  class_names_file: str | os.PathLike | None = None, input_size: int = 416,
                  score_threshold: float = 0.25, iou_threshold: float = 0.45,
                  max_detections: int = 100, threads: int = 0, letterbox: bool | None = None,
                  id_to_category: Mapping[int, str] | None = None,
                  min_mask_pixels: int = 15) -> Detector:
    """The detector named ``backend``; ``model`` None takes the model ``make models`` built."""
    if backend == "ground_truth":
        return GroundTruthSegmentationDetector(id_to_category or {}, min_mask_pixels)
    classes = {"yolov5": YoloV5Detector, "yolov8": YoloV8Detector, "nanodet": NanoDetDetector}
    if backend not in classes:
        raise ValueError(f"detector.backend: unknown backend {backend!r} (expected "
                         f"{', '.join(list(classes) + ['ground_truth'])})")
    if model is None:
        if backend not in DEFAULT_MODELS:
            raise ValueError(f"detector.model: backend {backend!r} has no bundled model; give "
                             "the path of your ONNX file (e.g. yolov8n.onnx)")
        from dgn_ros.perception.models.fetch import ensure_model

        name = DEFAULT_MODELS[backend]
        if backend == "nanodet":
            if input_size not in NANODET_BY_INPUT:
                raise ValueError(
                    f"detector.input_size: the fetched NanoDet-m exists for input sizes "
                    f"{', '.join(map(str, sorted(NANODET_BY_INPUT)))}, not {input_size}; give "
                    "detector.model for another size")
            name = NANODET_BY_INPUT[input_size]
        files = ensure_model(name)
        model = files["onnx"]
        class_names_file = class_names_file or files.get("names")
    kw = dict(class_names_file=class_names_file, input_size=input_size,
              score_threshold=score_threshold, iou_threshold=iou_threshold,
              max_detections=max_detections, threads=threads)
    if letterbox is not None:
        kw["use_letterbox"] = letterbox
    return classes[backend](model, **kw)
