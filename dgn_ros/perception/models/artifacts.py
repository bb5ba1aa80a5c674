"""Checksums, atomic writes and the models manifest: what makes the model cache trustworthy.

Everything written into the cache goes through :func:`atomic_write_bytes` so that an interrupted
``make models`` never leaves a half-written ONNX file that a later run would take for finished.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from dgn_ros.core.atomic_io import write_bytes_atomic


class ModelFileError(ValueError):
    """A model file that does not have the shape, layout or class count a backend expects."""


class ChecksumError(ValueError):
    """A fetched package or a cached model whose sha256 is not the recorded one."""


class ModelFetchError(RuntimeError):
    """A registry package could not be downloaded (no network, client missing, ...)."""


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file, read in chunks so large packages do not fill memory."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def verify_sha256(path: str | os.PathLike, expected: str) -> None:
    """Raise :class:`ChecksumError` naming the file when its digest is not ``expected``."""
    got = sha256_file(path)
    if got != expected:
        raise ChecksumError(
            f"{path}: sha256 is {got}, expected {expected}; delete the file to fetch it again")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` atomically (the project's one implementation, dgn_ros.core.atomic_io)."""
    write_bytes_atomic(path, data)


def atomic_move(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Move a finished temp file into place (same filesystem: atomic), after an fsync."""
    with open(src, "rb+") as fh:
        os.fsync(fh.fileno())
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    os.replace(src, dst)


def read_manifest(path: Path) -> dict[str, Any]:
    """The manifest JSON (``{"models": {name: entry}}``); empty when absent."""
    if not path.exists():
        return {"models": {}}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: not valid JSON ({exc}); delete it to rebuild") from exc
    if not isinstance(data, dict) or not isinstance(data.get("models"), dict):
        raise ModelFileError(f"{path}: expected an object with a 'models' object")
    return data


def write_manifest(path: Path, manifest: dict[str, Any]) -> None:
    """Write the manifest atomically, keys sorted so diffs between builds stay readable."""
    atomic_write_bytes(path, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())
