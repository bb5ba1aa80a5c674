"""Shared fixtures: real images and the converted models (built once through the fetch code)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from dgn_ros.paths import data_dir
from dgn_ros.perception.models.fetch import ensure_model


def _load_rgb(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, f"cannot read {path}"
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


@pytest.fixture(scope="session")
def load_rgb():
    """Reads a colour image file as RGB uint8."""
    return _load_rgb


@pytest.fixture(scope="session")
def frames_dir() -> Path:
    path = data_dir() / "frames"
    assert path.is_dir(), f"shared frames missing at {path} (set DGN_DATA_DIR)"
    return path


@pytest.fixture(scope="session")
def yolo_files() -> dict[str, Path]:
    return ensure_model("yolov3-tiny")


@pytest.fixture(scope="session")
def nanodet_files() -> dict[str, Path]:
    return ensure_model("nanodet-m")


@pytest.fixture(scope="session")
def xfeat_path() -> Path:
    return ensure_model("xfeat")["onnx"]


@pytest.fixture(scope="session")
def tum_pairs(frames_dir: Path) -> list[tuple[Path, Path]]:
    root = frames_dir / "tum-office"
    pairs = []
    for line in (root / "associations.txt").read_text().splitlines():
        parts = line.split()
        if len(parts) == 4:
            items = {p.split("/")[0]: p for p in parts if "/" in p}
            rgb, depth = root / items["rgb"], root / items["depth"]
            if rgb.is_file() and depth.is_file():  # the list names more frames than ship
                pairs.append((rgb, depth))
    assert len(pairs) >= 16, f"{len(pairs)} associated RGB-D pairs in {root}"
    return pairs
