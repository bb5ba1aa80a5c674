"""Reading the project's YAML files (configs, parameter files, graph files) with one-line errors.

Every loader wants the same thing: a mapping from a file, and, when the file is missing,
unreadable, not YAML or not a mapping, an error of its own type whose message names the file
and the problem (no traceback from deep inside the YAML parser).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml


def read_yaml_mapping(path: str | os.PathLike, error: type[Exception], what: str,
                      empty_ok: bool = True) -> dict[str, Any]:
    """The top-level mapping of a YAML file; raises ``error`` naming ``path`` and ``what``.

    ``what`` describes the file ("config file", "graph file", ...). An empty file is ``{}``
    when ``empty_ok``.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: {what} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise error(f"{path}: cannot read {what} ({reason})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML: {' '.join(str(exc).split())[:300]}") from None
    if data is None and empty_ok:
        return {}
    if not isinstance(data, dict):
        raise error(f"{path}: top level of the {what} must be a mapping, got "
                    f"{type(data).__name__}")
    return data
