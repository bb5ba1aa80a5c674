"""Darknet yolov3-tiny (cfg + weights) to ONNX, with a numpy reference forward to check it.

The Darknet ``.weights`` file is a 20-byte header followed by plain float32 arrays in cfg order
(per convolution: biases, then BN scales/means/variances when ``batch_normalize=1``, then the
kernel). The ONNX graph is built with the ``onnx`` helper API; batch norm is folded into the
convolutions, and the two ``[yolo]`` heads are decoded inside the graph so the model emits the
YOLOv5/v3 layout ``[1, N, 5 + nc]``: ``cx, cy, w, h`` in input pixels, objectness, class
probabilities. :func:`reference_forward` computes the same thing layer by layer in numpy with the
batch norm applied unfolded, which is what the build compares the ONNX output against.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from dgn_ros.perception.models.artifacts import ModelFileError

BN_EPS = 1e-5  # Darknet's .00001 in normalize_cpu
LEAKY_SLOPE = 0.1


@dataclass
class Section:
    """One ``[name]`` block of a Darknet cfg with its key=value options."""

    kind: str
    options: dict[str, str] = field(default_factory=dict)

    def int(self, key: str, default: int | None = None) -> int:
        if key not in self.options:
            if default is None:
                raise ModelFileError(f"darknet cfg: [{self.kind}] lacks '{key}'")
            return default
        return int(self.options[key])

    def ints(self, key: str) -> list[int]:
        return [int(v) for v in self.options[key].split(",") if v.strip()]


def parse_cfg(text: str) -> list[Section]:
    """Sections of a Darknet cfg, comments and blank lines dropped."""
    sections: list[Section] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            sections.append(Section(line.strip("[]").strip()))
        elif "=" in line:
            if not sections:
                raise ModelFileError("darknet cfg: option before the first [section]")
            key, value = line.split("=", 1)
            sections[-1].options[key.strip()] = value.strip()
    if not sections or sections[0].kind not in ("net", "network"):
        raise ModelFileError("darknet cfg: must start with a [net] section")
    return sections


@dataclass
class ConvWeights:
    """The arrays of one ``[convolutional]`` layer, as Darknet stores them."""

    kernel: np.ndarray          # (out, in, k, k)
    bias: np.ndarray            # (out,) beta with BN, bias without
    bn: tuple[np.ndarray, np.ndarray, np.ndarray] | None  # scales, means, variances

    def folded(self) -> tuple[np.ndarray, np.ndarray]:
        """Kernel and bias with the batch norm folded in (what the ONNX Conv carries)."""
        if self.bn is None:
            return self.kernel, self.bias
        scales, means, variances = self.bn
        factor = scales / np.sqrt(variances + BN_EPS)
        return ((self.kernel * factor[:, None, None, None]).astype(np.float32),
                (self.bias - means * factor).astype(np.float32))


@dataclass
class DarknetModel:
    """A parsed network: its sections and per-layer weights (None for layers without any)."""

    sections: list[Section]
    weights: list[ConvWeights | None]
    width: int
    height: int
    channels: int


def _layer_channels(sections: list[Section], channels: int) -> list[int]:
    """Output channel count of every layer (index = layer number, [net] excluded)."""
    out: list[int] = []
    for sec in sections[1:]:
        if sec.kind == "convolutional":
            out.append(sec.int("filters"))
        elif sec.kind in ("maxpool", "upsample", "yolo"):
            out.append(out[-1] if out else channels)
        elif sec.kind == "route":
            layers = [l if l >= 0 else len(out) + l for l in sec.ints("layers")]
            out.append(sum(out[l] for l in layers))
        else:
            raise ModelFileError(f"darknet cfg: layer type [{sec.kind}] is not supported")
    return out


def load(cfg_text: str, weights_bytes: bytes) -> DarknetModel:
    """Parse a cfg and its weights; the byte count must match the cfg exactly."""
    sections = parse_cfg(cfg_text)
    net = sections[0]
    channels = net.int("channels", 3)
    major, minor, _rev = np.frombuffer(weights_bytes[:12], np.int32)
    offset = 12 + (8 if major * 10 + minor >= 2 else 4)
    data = np.frombuffer(weights_bytes, np.float32, offset=offset)
    out_channels = _layer_channels(sections, channels)
    pos = 0
    weights: list[ConvWeights | None] = []

    def take(n: int) -> np.ndarray:
        nonlocal pos
        if pos + n > data.size:
            raise ModelFileError(
                f"darknet weights: file ends after {data.size} floats, cfg needs more "
                f"(at layer {len(weights)})")
        arr = data[pos:pos + n].copy()
        pos += n
        return arr

    for i, sec in enumerate(sections[1:]):
        if sec.kind != "convolutional":
            weights.append(None)
            continue
        c_in = out_channels[i - 1] if i > 0 else channels
        n, k = sec.int("filters"), sec.int("size")
        bias = take(n)
        bn = None
        if sec.int("batch_normalize", 0):
            bn = (take(n), take(n), take(n))
        kernel = take(n * c_in * k * k).reshape(n, c_in, k, k)
        weights.append(ConvWeights(kernel, bias, bn))
    if pos != data.size:
        raise ModelFileError(
            f"darknet weights: {data.size - pos} floats left over after the last layer; "
            "cfg and weights do not belong together")
    return DarknetModel(sections, weights, net.int("width"), net.int("height"), channels)


def _yolo_params(sec: Section) -> tuple[np.ndarray, int]:
    anchors = np.array(sec.ints("anchors"), np.float32).reshape(-1, 2)
    return anchors[sec.ints("mask")], sec.int("classes")


def _decode_grid(h: int, w: int, na: int) -> np.ndarray:
    """Cell offsets (na*h*w, 2) in the (anchor, y, x) order used by both forwards."""
    ys, xs = np.meshgrid(np.arange(h, dtype=np.float32), np.arange(w, dtype=np.float32),
                         indexing="ij")
    grid = np.stack([xs, ys], -1).reshape(1, h * w, 2)
    return np.repeat(grid, na, axis=0).reshape(na * h * w, 2)


def to_onnx(model: DarknetModel, opset: int = 17) -> onnx.ModelProto:
    """Build the ONNX graph: input ``images`` [1,3,H,W] RGB in [0,1], output ``output``."""
    nodes: list[onnx.NodeProto] = []
    inits: list[onnx.TensorProto] = []
    outputs: list[str] = []     # tensor name of every layer's output
    shapes: list[tuple[int, int, int]] = []  # (c, h, w) of every layer
    heads: list[str] = []
    cur, shape = "images", (model.channels, model.height, model.width)

    def const(name: str, arr: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.asarray(arr), name))
        return name

    for i, sec in enumerate(model.sections[1:]):
        name = f"layer{i}"
        if sec.kind == "convolutional":
            wts = model.weights[i]
            assert wts is not None
            kernel, bias = wts.folded()
            k, stride = sec.int("size"), sec.int("stride", 1)
            pad = k // 2 if sec.int("pad", 0) else sec.int("padding", 0)
            conv_out = name if sec.options.get("activation") == "linear" else f"{name}_conv"
            nodes.append(helper.make_node(
                "Conv", [cur, const(f"{name}_w", kernel), const(f"{name}_b", bias)], [conv_out],
                kernel_shape=[k, k], strides=[stride, stride], pads=[pad] * 4))
            act = sec.options.get("activation", "linear")
            if act == "leaky":
                nodes.append(helper.make_node("LeakyRelu", [conv_out], [name], alpha=LEAKY_SLOPE))
            elif act != "linear":
                raise ModelFileError(f"darknet cfg: activation {act!r} is not supported")
            h = (shape[1] + 2 * pad - k) // stride + 1
            w = (shape[2] + 2 * pad - k) // stride + 1
            shape = (kernel.shape[0], h, w)
        elif sec.kind == "maxpool":
            k, stride = sec.int("size"), sec.int("stride", 1)
            extra = k - 1  # Darknet pads size-1 on the bottom/right, no offset
            h = (shape[1] + extra - k) // stride + 1
            w = (shape[2] + extra - k) // stride + 1
            pad_h = (h - 1) * stride + k - shape[1]
            pad_w = (w - 1) * stride + k - shape[2]
            nodes.append(helper.make_node(
                "MaxPool", [cur], [name], kernel_shape=[k, k], strides=[stride, stride],
                pads=[0, 0, max(pad_h, 0), max(pad_w, 0)]))
            shape = (shape[0], h, w)
        elif sec.kind == "upsample":
            s = sec.int("stride")
            nodes.append(helper.make_node(
                "Resize", [cur, "", const(f"{name}_scales", np.array([1, 1, s, s], np.float32))],
                [name], mode="nearest", nearest_mode="floor",
                coordinate_transformation_mode="asymmetric"))
            shape = (shape[0], shape[1] * s, shape[2] * s)
        elif sec.kind == "route":
            layers = [l if l >= 0 else i + l for l in sec.ints("layers")]
            if len(layers) == 1:
                nodes.append(helper.make_node("Identity", [outputs[layers[0]]], [name]))
            else:
                nodes.append(helper.make_node("Concat", [outputs[l] for l in layers], [name],
                                              axis=1))
            shape = (sum(shapes[l][0] for l in layers), shapes[layers[0]][1],
                     shapes[layers[0]][2])
        elif sec.kind == "yolo":
            anchors, nc = _yolo_params(sec)
            na, (_, h, w) = len(anchors), shape
            if shape[0] != na * (5 + nc):
                raise ModelFileError(
                    f"darknet cfg: [yolo] layer {i} gets {shape[0]} channels, "
                    f"expected {na}*(5+{nc})")
            stride = np.array([model.width / w, model.height / h], np.float32)
            r = f"{name}_r"
            nodes += [
                helper.make_node("Reshape", [cur, const(f"{name}_s1", np.array(
                    [1, na, 5 + nc, h * w], np.int64))], [f"{r}1"]),
                helper.make_node("Transpose", [f"{r}1"], [f"{r}2"], perm=[0, 1, 3, 2]),
                helper.make_node("Reshape", [f"{r}2", const(f"{name}_s2", np.array(
                    [1, na * h * w, 5 + nc], np.int64))], [f"{r}3"]),
                helper.make_node("Split", [f"{r}3", const(f"{name}_split", np.array(
                    [2, 2, 1 + nc], np.int64))], [f"{r}xy", f"{r}wh", f"{r}rest"], axis=2),
                helper.make_node("Sigmoid", [f"{r}xy"], [f"{r}sxy"]),
                helper.make_node("Add", [f"{r}sxy", const(f"{name}_grid", _decode_grid(
                    h, w, na)[None])], [f"{r}gxy"]),
                helper.make_node("Mul", [f"{r}gxy", const(f"{name}_stride", stride)],
                                 [f"{r}pxy"]),
                helper.make_node("Exp", [f"{r}wh"], [f"{r}ewh"]),
                helper.make_node("Mul", [f"{r}ewh", const(f"{name}_anchors", np.repeat(
                    anchors, h * w, axis=0)[None])], [f"{r}pwh"]),
                helper.make_node("Sigmoid", [f"{r}rest"], [f"{r}srest"]),
                helper.make_node("Concat", [f"{r}pxy", f"{r}pwh", f"{r}srest"], [name],
                                 axis=2),
            ]
            heads.append(name)
        else:
            raise ModelFileError(f"darknet cfg: layer type [{sec.kind}] is not supported")
        outputs.append(name)
        shapes.append(shape)
        cur = name
    if not heads:
        raise ModelFileError("darknet cfg: no [yolo] layer")
    n_total = sum(len(_yolo_params(s)[0]) * shapes[j][1] * shapes[j][2]
                  for j, s in enumerate(model.sections[1:]) if s.kind == "yolo")
    nc = _yolo_params(next(s for s in model.sections if s.kind == "yolo"))[1]
    nodes.append(helper.make_node("Concat", heads, ["output"], axis=1))
    graph = helper.make_graph(
        nodes, "yolov3_tiny_darknet",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT,
                                       [1, model.channels, model.height, model.width])],
        [helper.make_tensor_value_info("output", TensorProto.FLOAT, [1, n_total, 5 + nc])],
        inits)
    onnx_model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)],
                                   producer_name="dgn_ros.perception.models.darknet")
    onnx_model.ir_version = 8
    onnx.checker.check_model(onnx_model)
    return onnx_model


def _conv_ref(x: np.ndarray, kernel: np.ndarray, bias: np.ndarray, stride: int,
              pad: int) -> np.ndarray:
    """Plain convolution of (C,H,W) by im2col + matmul."""
    k = kernel.shape[2]
    xp = np.pad(x, ((0, 0), (pad, pad), (pad, pad)))
    win = np.lib.stride_tricks.sliding_window_view(xp, (k, k), axis=(1, 2))[:, ::stride, ::stride]
    # win: (C, Ho, Wo, k, k) -> (Ho, Wo, C*k*k)
    cols = win.transpose(1, 2, 0, 3, 4).reshape(win.shape[1], win.shape[2], -1)
    out = cols @ kernel.reshape(kernel.shape[0], -1).T + bias
    return out.transpose(2, 0, 1)


def reference_forward(model: DarknetModel, image_chw: np.ndarray) -> np.ndarray:
    """Darknet's forward pass in numpy, BN unfolded, heads decoded: (N, 5 + nc) float32."""
    x = image_chw.astype(np.float32)
    outs: list[np.ndarray] = []
    heads: list[np.ndarray] = []
    for i, sec in enumerate(model.sections[1:]):
        if sec.kind == "convolutional":
            wts = model.weights[i]
            assert wts is not None
            k, stride = sec.int("size"), sec.int("stride", 1)
            pad = k // 2 if sec.int("pad", 0) else sec.int("padding", 0)
            x = _conv_ref(x, wts.kernel, np.zeros_like(wts.bias) if wts.bn else wts.bias,
                          stride, pad)
            if wts.bn is not None:
                scales, means, variances = wts.bn
                x = ((x - means[:, None, None]) / np.sqrt(variances[:, None, None] + BN_EPS)
                     * scales[:, None, None] + wts.bias[:, None, None])
            if sec.options.get("activation") == "leaky":
                x = np.where(x > 0, x, LEAKY_SLOPE * x)
        elif sec.kind == "maxpool":
            k, stride = sec.int("size"), sec.int("stride", 1)
            xp = np.pad(x, ((0, 0), (0, k - 1), (0, k - 1)), constant_values=-np.inf)
            win = np.lib.stride_tricks.sliding_window_view(xp, (k, k), axis=(1, 2))
            x = win[:, ::stride, ::stride].max(axis=(3, 4))
            h = (outs[-1].shape[1] + k - 1 - k) // stride + 1
            w = (outs[-1].shape[2] + k - 1 - k) // stride + 1
            x = x[:, :h, :w]
        elif sec.kind == "upsample":
            s = sec.int("stride")
            x = x.repeat(s, axis=1).repeat(s, axis=2)
        elif sec.kind == "route":
            layers = [l if l >= 0 else i + l for l in sec.ints("layers")]
            x = np.concatenate([outs[l] for l in layers], axis=0)
        elif sec.kind == "yolo":
            anchors, nc = _yolo_params(sec)
            na, h, w = len(anchors), x.shape[1], x.shape[2]
            t = x.reshape(na, 5 + nc, h * w).transpose(0, 2, 1).reshape(na * h * w, 5 + nc)
            sig = 1.0 / (1.0 + np.exp(-t))
            stride = np.array([model.width / w, model.height / h], np.float32)
            xy = (sig[:, :2] + _decode_grid(h, w, na)) * stride
            wh = np.exp(t[:, 2:4]) * np.repeat(anchors, h * w, axis=0)
            heads.append(np.concatenate([xy, wh, sig[:, 4:]], axis=1))
        outs.append(x)
    return np.concatenate(heads, axis=0).astype(np.float32)
