"""Files from the ``procthor`` wheel on PyPI: iTHOR object metadata and the asset database.

The wheel (Apache-2.0) is fetched once with ``pip download`` into the cache and read as a zip;
nothing from it is committed. Offline once cached.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from dgn_ros.paths import cache_dir

PROCTHOR_VERSION = "0.0.1.dev2"
WHEEL_NAME = f"procthor-{PROCTHOR_VERSION}-py3-none-any.whl"
# sha256 of the wheel as published on PyPI, checked before it is used.
WHEEL_SHA256 = "ec0121ba0597525ac539df6923de11796349c329c4946637db3cfc0bd09c9831"

ITHOR_OBJECT_METADATA = "procthor/databases/ai2thor-object-metadata.json"
ASSET_DATABASE = "procthor/databases/asset-database.json"


class ProcthorDataError(RuntimeError):
    """The procthor wheel could not be fetched or does not hold the expected file."""


def wheel_path(cache: str | os.PathLike | None = None) -> Path:
    """Path of the cached wheel, downloading it with pip when it is not there yet."""
    wheels = cache_dir(cache) / "wheels"
    wheels.mkdir(parents=True, exist_ok=True)
    found = sorted(wheels.glob(f"procthor-{PROCTHOR_VERSION}-*.whl"))
    if found:
        _verify(found[0])
        return found[0]
    with tempfile.TemporaryDirectory(dir=wheels) as tmp:
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--quiet",
               "-d", tmp, f"procthor=={PROCTHOR_VERSION}"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        got = sorted(Path(tmp).glob("procthor-*.whl"))
        if proc.returncode != 0 or not got:
            raise ProcthorDataError(
                f"could not download procthor=={PROCTHOR_VERSION} with pip "
                f"(exit {proc.returncode}): {proc.stderr.strip()[-400:]}")
        target = wheels / got[0].name
        _verify(got[0])
        os.replace(got[0], target)  # atomic within the cache folder
    return target


def _verify(path: Path) -> None:
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != WHEEL_SHA256:
        raise ProcthorDataError(
            f"{path} has sha256 {digest}, expected {WHEEL_SHA256}: delete it to download again")


def read_member(member: str, cache: str | os.PathLike | None = None) -> bytes:
    """The bytes of one file inside the procthor wheel."""
    path = wheel_path(cache)
    try:
        with zipfile.ZipFile(path) as zf:
            return zf.read(member)
    except KeyError as exc:
        raise ProcthorDataError(f"{path.name} has no member {member!r}") from exc
    except zipfile.BadZipFile as exc:
        raise ProcthorDataError(
            f"cached wheel {path} is damaged ({exc}); delete it to download again") from exc


def member_sha256(member: str, cache: str | os.PathLike | None = None) -> str:
    """sha256 of one member, recorded as provenance in files built from it."""
    return hashlib.sha256(read_member(member, cache)).hexdigest()
