"""Waiting until a one-shot message can no longer be lost to discovery.

Fast DDS matches a writer to a reader and the reader to the writer through two separate
discovery messages. A sample written after the writer has matched a reader but before that
reader has matched the writer is dropped by the reader, reliable or best effort alike
(eProsima/Fast-DDS#3009). A camera stream does not care: the next frame comes 33 ms later. A
lock-step simulator that sends one frame per action, or a peer that sends one message, does:
the frame is lost and nothing is ever sent again.

:class:`ReaderMatchMonitor` waits until every publisher it watches is matched with every
subscriber that discovery knows of on its topic (at least ``minimum``), and those counts have
held for ``settle_s``: the reverse match cannot be observed from the writer's side, and on
one machine it follows the forward one within milliseconds (DESIGN.md §3 measured all matches
within 0.21 s). The monitor remembers counts between calls, so a graph that has been stable
for a while pays nothing.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence


class ReaderMatchMonitor:
    def __init__(self, node, publishers: Sequence, minimum: int = 1):
        self.node = node
        self.publishers = list(publishers)
        self.minimum = minimum
        self._counts: tuple | None = None
        self._stable_since = 0.0

    def counts(self) -> tuple:
        """(matched readers, subscribers known to discovery) per publisher."""
        return tuple((pub.get_subscription_count(), self.node.count_subscribers(pub.topic_name))
                     for pub in self.publishers)

    def lacking(self, counts: tuple | None = None) -> list[str]:
        """The topics whose publisher is not yet matched with every known subscriber."""
        counts = self.counts() if counts is None else counts
        return [f"{pub.topic_name} ({matched} of {max(known, self.minimum)} subscribers matched)"
                for pub, (matched, known) in zip(self.publishers, counts)
                if matched < max(known, self.minimum)]

    def wait(self, timeout_s: float, settle_s: float = 0.5,
             spin: Callable[[], None] | None = None) -> list[str]:
        """Block until matched and settled; return what is still lacking ([] when ready).

        ``spin`` is called between polls (``time.sleep(0.02)`` when None: the counts come from
        the middleware's threads, so a node whose executor is busy running this call still
        sees them change).
        """
        deadline = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            counts = self.counts()
            if counts != self._counts:
                self._counts, self._stable_since = counts, now
            lacking = self.lacking(counts)
            if not lacking and now - self._stable_since >= settle_s:
                return []
            if now >= deadline:
                return lacking or [f"matches changed within the last {settle_s} s"]
            if spin is None:
                time.sleep(0.02)
            else:
                spin()
