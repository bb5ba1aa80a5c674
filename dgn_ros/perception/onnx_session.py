"""One way to open an ONNX model with onnxruntime on the CPU, with errors that name the file."""

from __future__ import annotations

import os
from pathlib import Path

import onnxruntime as ort

from dgn_ros.perception.models.artifacts import ModelFileError


def open_session(model_path: str | os.PathLike, threads: int = 0) -> ort.InferenceSession:
    """An onnxruntime CPU session; ``threads`` 0 lets onnxruntime pick (all cores)."""
    path = Path(model_path)
    if not path.is_file():
        raise ModelFileError(f"{path}: model file does not exist")
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    # Detector and keypoint sessions run back to back in one process: spinning worker threads
    # of one session would steal the cores the next one needs.
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    if threads > 0:
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(path), sess_options=opts,
                                    providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types
        raise ModelFileError(f"{path}: onnxruntime cannot load it as an ONNX model ({exc})") \
            from exc
