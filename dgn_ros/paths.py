"""Where the project finds its shared data, its caches and its shipped config files.

Every path is configurable: an explicit argument wins, then an environment variable, then the
default next to the repository (``../shared/data`` for data, ``./cache`` for downloads).
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_DIR.parent

DATA_DIR_ENV = "DGN_DATA_DIR"
CACHE_DIR_ENV = "DGN_CACHE_DIR"


def data_dir(override: str | os.PathLike | None = None) -> Path:
    """The shared read-only data folder (houses, frames)."""
    if override:
        return Path(override).expanduser().resolve()
    env = os.environ.get(DATA_DIR_ENV)
    if env:
        return Path(env).expanduser().resolve()
    return (REPO_ROOT.parent / "shared" / "data").resolve()


def cache_dir(override: str | os.PathLike | None = None) -> Path:
    """A writable cache for downloaded registry packages and converted models."""
    if override:
        path = Path(override)
    elif os.environ.get(CACHE_DIR_ENV):
        path = Path(os.environ[CACHE_DIR_ENV])
    else:
        path = REPO_ROOT / "cache"
    path = path.expanduser().resolve()
    path.mkdir(parents=True, exist_ok=True)
    return path


def config_dir() -> Path:
    """The folder of shipped YAML/JSON configuration (``config/`` at the repository root).

    With an installed package the same files sit under ``share/dgn_ros/config``; the
    source-tree location is tried first because the package is installed in develop mode.
    """
    src = REPO_ROOT / "config"
    if src.is_dir():
        return src
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("dgn_ros")) / "config"
    except Exception:  # noqa: BLE001 - ament index absent or package not registered
        return src
