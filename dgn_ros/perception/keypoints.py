"""Keypoint extractors for the internal feature F_int (Sec. III-A.1), pluggable by name.

The paper uses SuperPoint; no SuperPoint weights can be had here, so the default is XFeat
(converted to ONNX by ``make models``), with ORB and AKAZE from OpenCV needing no model, and a
SuperPoint ONNX backend for users who bring the common export. Every backend returns keypoints
``(K, 2)`` float32 pixels ``(x, y)``, scores ``(K,)`` and descriptors ``(K, D)`` float32;
binary descriptors (ORB/AKAZE) are unpacked to 0/1 floats so that one L2 matcher serves all
(L2² between unpacked bits is the Hamming distance).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from dgn_ros.perception.models.artifacts import ModelFileError
from dgn_ros.perception.onnx_session import open_session


@dataclass
class Keypoints:
    """Keypoints of one image: pixel positions, scores and one descriptor row per point."""

    points: np.ndarray       # (K, 2) float32, x right, y down, pixels
    scores: np.ndarray       # (K,) float32
    descriptors: np.ndarray  # (K, D) float32

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def inside(self, box_xyxy: tuple[float, float, float, float],
               mask: np.ndarray | None = None) -> "Keypoints":
        """The keypoints inside a box (and, when given, on the mask): F_int of one instance."""
        x0, y0, x1, y1 = box_xyxy
        p = self.points
        keep = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        if mask is not None and keep.any():
            xi = np.clip(p[:, 0].astype(int), 0, mask.shape[1] - 1)
            yi = np.clip(p[:, 1].astype(int), 0, mask.shape[0] - 1)
            keep &= mask[yi, xi].astype(bool)
        return Keypoints(p[keep], self.scores[keep], self.descriptors[keep])


@runtime_checkable
class KeypointExtractor(Protocol):
    """Anything that turns an RGB image into :class:`Keypoints`."""

    name: str
    descriptor_size: int

    def extract(self, rgb: np.ndarray) -> Keypoints:
        """Keypoints of an (H, W, 3) uint8 RGB image (or (H, W) grey)."""
        ...


def _to_gray_u8(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if img.ndim == 2:
        return img if img.dtype == np.uint8 else np.clip(img, 0, 255).astype(np.uint8)
    raise ValueError(f"image must be (H, W, 3) RGB or (H, W) grey, got shape {img.shape}")


def _empty(d: int) -> Keypoints:
    return Keypoints(np.zeros((0, 2), np.float32), np.zeros(0, np.float32),
                     np.zeros((0, d), np.float32))


class OpenCVExtractor:
    """ORB or AKAZE from OpenCV (no weights); binary descriptors unpacked to float bits."""

    def __init__(self, kind: str = "orb", max_keypoints: int = 2048):
        if kind == "orb":
            self._det = cv2.ORB_create(nfeatures=max_keypoints)
            self.descriptor_size = 256
        elif kind == "akaze":
            self._det = cv2.AKAZE_create()
            self.descriptor_size = 486
        else:
            raise ValueError(f"keypoints.backend: unknown OpenCV extractor {kind!r}")
        self.name = kind
        self.max_keypoints = int(max_keypoints)

    def extract(self, rgb: np.ndarray) -> Keypoints:
        kps, desc = self._det.detectAndCompute(_to_gray_u8(rgb), None)
        if desc is None or not kps:
            return _empty(self.descriptor_size)
        order = np.argsort([-k.response for k in kps])[: self.max_keypoints]
        pts = np.array([kps[i].pt for i in order], np.float32).reshape(-1, 2)
        scores = np.array([kps[i].response for i in order], np.float32)
        bits = np.unpackbits(desc[order], axis=1).astype(np.float32)
        return Keypoints(pts, scores, bits)


# --- XFeat -------------------------------------------------------------------------------

def _cubic_weights(t: np.ndarray, a: float = -0.75) -> np.ndarray:
    """Keys cubic convolution weights for taps -1..2 (PyTorch's bicubic, A = -0.75)."""
    def near(x: np.ndarray) -> np.ndarray:  # |x| <= 1
        return ((a + 2) * x - (a + 3)) * x * x + 1

    def far(x: np.ndarray) -> np.ndarray:   # 1 < |x| < 2
        return ((a * x - 5 * a) * x + 8 * a) * x - 4 * a

    return np.stack([far(t + 1), near(t), near(1 - t), far(2 - t)], axis=-1)


def sample_bicubic(fmap: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(C, h, w) map sampled at continuous pixel coords (u, v) → (N, C); zeros outside."""
    c, h, w = fmap.shape
    u0, v0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    wu, wv = _cubic_weights(u - u0), _cubic_weights(v - v0)
    out = np.zeros((u.shape[0], c), np.float64)
    for dy in range(4):
        yy = v0 + dy - 1
        vy = (yy >= 0) & (yy < h)
        for dx in range(4):
            xx = u0 + dx - 1
            ok = vy & (xx >= 0) & (xx < w)
            wgt = (wu[:, dx] * wv[:, dy] * ok)[:, None]
            out += wgt * fmap[:, np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)].T
    return out.astype(np.float32)


def sample_bilinear(fmap: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(C, h, w) map sampled bilinearly at (u, v) → (N, C); zeros outside."""
    c, h, w = fmap.shape
    u0, v0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = u - u0, v - v0
    out = np.zeros((u.shape[0], c), np.float64)
    for dy, wy in ((0, 1 - fv), (1, fv)):
        for dx, wx in ((0, 1 - fu), (1, fu)):
            yy, xx = v0 + dy, u0 + dx
            ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
            out += (wx * wy * ok)[:, None] * fmap[:, np.clip(yy, 0, h - 1),
                                                  np.clip(xx, 0, w - 1)].T
    return out.astype(np.float32)


def xfeat_sparse(feats: np.ndarray, logits: np.ndarray, heatmap: np.ndarray, top_k: int,
                 threshold: float, image_hw: tuple[int, int]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """XFeat's sparse step on the dense outputs, as ``XFeat.detectAndCompute`` does it.

    ``feats`` (64, h, w), ``logits`` (65, h, w), ``heatmap`` (h, w) for an input of ``image_hw``
    = (8h, 8w). Softmax over the 65 cells, drop the dustbin, unfold to full resolution, keep
    5×5 local maxima above ``threshold``, score = keypoint prob × bilinear reliability, keep the
    best ``top_k``, sample L2-normalised descriptors bicubically (grid_sample semantics,
    align_corners False, coordinates normalised by W-1/H-1 as in the wheel).
    """
    H, W = image_hw
    c, h, w = logits.shape
    z = logits - logits.max(axis=0, keepdims=True)
    e = np.exp(z)
    prob = (e[:64] / e.sum(axis=0, keepdims=True)).astype(np.float32)
    full = prob.reshape(8, 8, h, w).transpose(2, 0, 3, 1).reshape(h * 8, w * 8)
    local_max = cv2.dilate(full, np.ones((5, 5), np.uint8))
    ys, xs = np.nonzero((full == local_max) & (full > threshold))
    if xs.size == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros((0, 64), np.float32)
    # grid_sample(align_corners=False) of a map with n cells at x normalised by (N-1):
    # cell coordinate = x * n / (N - 1) - 0.5
    u = xs * (w / (W - 1)) - 0.5
    v = ys * (h / (H - 1)) - 0.5
    rel = sample_bilinear(heatmap[None], u, v)[:, 0]
    scores = full[ys, xs] * rel
    order = np.argsort(-scores, kind="stable")[:top_k]
    order = order[scores[order] > 0]
    xs, ys, u, v, scores = xs[order], ys[order], u[order], v[order], scores[order]
    norm = np.linalg.norm(feats, axis=0, keepdims=True)
    dense = feats / np.maximum(norm, 1e-12)
    desc = sample_bicubic(dense, u, v)
    desc /= np.maximum(np.linalg.norm(desc, axis=1, keepdims=True), 1e-12)
    pts = np.stack([xs, ys], axis=1).astype(np.float32)
    return pts, scores.astype(np.float32), desc


class XFeatExtractor:
    """XFeat dense network in ONNX + the sparse step in numpy: 64-d float descriptors."""

    name = "xfeat"
    descriptor_size = 64

    def __init__(self, model_path: str | os.PathLike, max_keypoints: int = 2048,
                 threshold: float = 0.05, threads: int = 0):
        self.session = open_session(model_path, threads)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        shape = inputs[0].shape if len(inputs) == 1 else None
        if shape is None or len(shape) != 4 or shape[1] not in (1, "1") or len(outputs) != 3:
            raise ModelFileError(
                f"{model_path}: expected an XFeat export with one input [1,1,H,W] and outputs "
                f"feats/keypoint_logits/heatmap; found inputs "
                f"{[(i.name, i.shape) for i in inputs]}, outputs {[o.name for o in outputs]}")
        self.input_name = inputs[0].name
        self.max_keypoints = int(max_keypoints)
        self.threshold = float(threshold)

    def extract(self, rgb: np.ndarray) -> Keypoints:
        img = np.asarray(rgb)
        if img.ndim == 3:
            gray = img.astype(np.float32).mean(axis=2) / 255.0  # XFeat averages the channels
        elif img.ndim == 2:
            gray = img.astype(np.float32) / 255.0
        else:
            raise ValueError(f"image must be (H, W, 3) or (H, W), got shape {img.shape}")
        H, W = gray.shape
        h32, w32 = (H // 32) * 32, (W // 32) * 32
        if h32 == 0 or w32 == 0:
            raise ValueError(f"image {W}x{H} is smaller than XFeat's 32-pixel cell")
        if (h32, w32) != (H, W):
            gray = cv2.resize(gray, (w32, h32), interpolation=cv2.INTER_LINEAR)
        feats, logits, heat = self.session.run(None, {self.input_name: gray[None, None]})
        pts, scores, desc = xfeat_sparse(feats[0], logits[0], heat[0, 0], self.max_keypoints,
                                         self.threshold, (h32, w32))
        pts *= np.array([W / w32, H / h32], np.float32)
        return Keypoints(pts, scores, desc)


class SuperPointExtractor:
    """SuperPoint ONNX in the common export's form, for users who bring the weights.

    Input ``image`` [1,1,H,W] float grey in [0,1]; outputs ``keypoints`` [1,K,2] (x, y; int64
    or float), ``scores`` [1,K] and ``descriptors`` [1,K,256]. The model is never shipped here.
    """

    name = "superpoint"
    descriptor_size = 256

    def __init__(self, model_path: str | os.PathLike, max_keypoints: int = 2048,
                 threads: int = 0):
        self.session = open_session(model_path, threads)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        names = [o.name for o in outputs]
        if (len(inputs) != 1 or len(inputs[0].shape) != 4 or inputs[0].shape[1] not in (1, "1")
                or not {"keypoints", "scores", "descriptors"} <= set(names)):
            raise ModelFileError(
                f"{model_path}: expected SuperPoint with input [1,1,H,W] and outputs "
                f"keypoints/scores/descriptors; found inputs "
                f"{[(i.name, i.shape) for i in inputs]}, outputs {names}")
        self.input_name = inputs[0].name
        self.output_names = ["keypoints", "scores", "descriptors"]
        self.max_keypoints = int(max_keypoints)

    def extract(self, rgb: np.ndarray) -> Keypoints:
        gray = _to_gray_u8(rgb).astype(np.float32) / 255.0
        kp, sc, desc = self.session.run(self.output_names, {self.input_name: gray[None, None]})
        kp, sc, desc = np.asarray(kp)[0], np.asarray(sc)[0], np.asarray(desc)[0]
        if kp.ndim != 2 or kp.shape[1] != 2 or desc.shape[0] != kp.shape[0]:
            raise ModelFileError(
                f"SuperPoint output shapes keypoints {kp.shape}, descriptors {desc.shape}: "
                "expected [K,2] and [K,D]")
        order = np.argsort(-sc, kind="stable")[: self.max_keypoints]
        self.descriptor_size = int(desc.shape[1])
        return Keypoints(kp[order].astype(np.float32), sc[order].astype(np.float32),
                         desc[order].astype(np.float32))


def make_keypoint_extractor(backend: str, model_path: str | os.PathLike | None = None,
                            max_keypoints: int = 2048, threads: int = 0) -> KeypointExtractor:
    """The extractor named ``backend`` (``xfeat``, ``orb``, ``akaze``, ``superpoint``)."""
    if backend in ("orb", "akaze"):
        return OpenCVExtractor(backend, max_keypoints)
    if backend in ("xfeat", "superpoint"):
        if model_path is None:
            if backend == "superpoint":
                raise ValueError("keypoints.model: the superpoint backend needs a model file")
            from dgn_ros.perception.models.fetch import ensure_model

            model_path = ensure_model("xfeat")["onnx"]
        if not Path(model_path).is_file():
            raise ModelFileError(f"keypoints.model: {model_path} does not exist")
        if backend == "xfeat":
            return XFeatExtractor(model_path, max_keypoints, threads=threads)
        return SuperPointExtractor(model_path, max_keypoints, threads=threads)
    raise ValueError(f"keypoints.backend: unknown backend {backend!r} "
                     "(expected xfeat, orb, akaze or superpoint)")
