"""Shared behaviour of the command-line tools: one clear error line instead of a traceback."""

from __future__ import annotations

import sys
from typing import Callable


class ToolError(Exception):
    """An error the user can fix (bad file, bad argument); printed as one line, exit code 2."""


def run_tool(prog: str, body: Callable[[], int | None]) -> int:
    """Run ``body``; turn expected failures into ``prog: error: ...`` and an exit code."""
    try:
        code = body()
        return 0 if code is None else int(code)
    except KeyboardInterrupt:
        return 130
    except (ToolError, ValueError, FileNotFoundError, PermissionError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr, flush=True)
        return 2


def strip_ros_args(argv: list[str] | None) -> list[str]:
    """Arguments without the ``--ros-args ... [--]`` section (which rclpy.init consumes)."""
    args = list(sys.argv[1:] if argv is None else argv)
    out: list[str] = []
    inside = False
    for arg in args:
        if arg == "--ros-args":
            inside = True
            continue
        if inside and arg == "--":
            inside = False
            continue
        if not inside:
            out.append(arg)
    return out
