"""Common ``main()`` for the nodes: init, spin, clean shutdown, one-line errors."""

from __future__ import annotations

import sys
from typing import Callable


def run_node(make_node: Callable[[], object], argv: list[str] | None = None) -> int:
    """Create the node with ``make_node()`` after rclpy.init and spin it until shutdown.

    A configuration problem (bad parameter, missing file) is printed as one line
    ``<node>: error: ...`` with exit code 2; Ctrl-C and SIGTERM stop the node cleanly (exit
    code 0, ``close()`` and ``destroy_node()`` called), also when the shutdown races the
    executor.
    """
    import rclpy
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException, ParameterException)
    from rclpy.executors import ExternalShutdownException

    args = sys.argv if argv is None else [sys.argv[0], *argv]
    prog = args[0].rsplit("/", 1)[-1]
    try:
        rclpy.init(args=args)
    except Exception as exc:  # malformed --ros-args, unreadable params file
        print(f"{prog}: error: {str(exc).splitlines()[0]}", file=sys.stderr, flush=True)
        return 2
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # rclpy's signal handler shuts the context down from another thread; an executor
        # between two waits then fails to build its wait set ("the given context is not
        # valid": RCLError) instead of raising ExternalShutdownException (ros2/ros2cli#854).
        # With the context shut down that is the requested stop; otherwise a real error.
        if rclpy.ok():
            raise
    except (ValueError, FileNotFoundError, InvalidParameterTypeException,
            InvalidParameterValueException, ParameterException) as exc:
        print(f"{prog}: error: {str(exc).splitlines()[0]}", file=sys.stderr, flush=True)
        return 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
