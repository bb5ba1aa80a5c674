"""A small /diagnostics reporter for the nodes: rates, latencies, counters and the last problem.

diagnostic_updater is not available from PyPI here, so each node keeps a
:class:`NodeDiagnostics` and publishes ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``
once per ``period_s``: level OK, or WARN with the latest problem for ``warn_hold_s`` after it.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np


class NodeDiagnostics:
    def __init__(self, node, name: str | None = None, period_s: float = 1.0,
                 warn_hold_s: float = 5.0):
        from diagnostic_msgs.msg import DiagnosticArray

        self.node = node
        self.name = name or node.get_fully_qualified_name()
        self.warn_hold_s = warn_hold_s
        self.counters: dict[str, int] = {}
        self.values: dict[str, str] = {}
        self._latencies: dict[str, deque] = {}
        self._events: dict[str, deque] = {}
        self.last_problem: str = ""
        self._problem_time = -1e9
        self.publisher = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.timer = node.create_timer(period_s, self.publish)

    def count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n
        self._events.setdefault(key, deque(maxlen=200)).append(time.monotonic())

    def latency(self, key: str, seconds: float) -> None:
        self._latencies.setdefault(key, deque(maxlen=200)).append(seconds * 1000.0)

    def set(self, key: str, value) -> None:
        self.values[key] = str(value)

    def problem(self, text: str) -> None:
        """Log one warning (throttled per distinct text) and report it as WARN."""
        if text != self.last_problem or time.monotonic() - self._problem_time > self.warn_hold_s:
            self.node.get_logger().warning(text)
        self.last_problem = text
        self._problem_time = time.monotonic()
        self.count("frames_skipped")

    def rate(self, key: str) -> float:
        ev = self._events.get(key)
        if not ev or len(ev) < 2:
            return 0.0
        span = ev[-1] - ev[0]
        return (len(ev) - 1) / span if span > 0 else 0.0

    def status(self):
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        st = DiagnosticStatus(name=self.name, hardware_id=self.node.get_name())
        warn = time.monotonic() - self._problem_time < self.warn_hold_s
        st.level = DiagnosticStatus.WARN if warn else DiagnosticStatus.OK
        st.message = self.last_problem if warn else "ok"
        kv = [KeyValue(key=k, value=str(v)) for k, v in sorted(self.counters.items())]
        kv += [KeyValue(key=f"{k}_rate_hz", value=f"{self.rate(k):.2f}")
               for k in sorted(self._events)]
        for k, vals in sorted(self._latencies.items()):
            arr = np.asarray(vals)
            kv.append(KeyValue(key=f"{k}_ms_median", value=f"{np.median(arr):.2f}"))
            kv.append(KeyValue(key=f"{k}_ms_p95", value=f"{np.percentile(arr, 95):.2f}"))
        kv += [KeyValue(key=k, value=v) for k, v in sorted(self.values.items())]
        st.values = kv
        return st

    def publish(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [self.status()]
        self.publisher.publish(msg)
