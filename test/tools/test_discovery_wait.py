"""ReaderMatchMonitor (dgn_ros.nodes.discovery) on stand-in publishers whose match counts change
over time: it waits for every known subscriber to be matched, then for the counts to hold, and
a graph that has held still since the previous call costs nothing."""

from __future__ import annotations

import time

from dgn_ros.nodes.discovery import ReaderMatchMonitor


class FakeGraph:
    """count_subscribers(topic) = known[topic]; publishers report matched[topic]."""

    def __init__(self, **known):
        self.known = dict(known)
        self.matched = {t: 0 for t in known}

    def count_subscribers(self, topic: str) -> int:
        return self.known[topic]

    def publisher(self, topic: str):
        graph = self

        class Pub:
            topic_name = topic

            def get_subscription_count(self):
                return graph.matched[topic]

        return Pub()


def test_waits_for_every_known_subscriber_then_settles():
    g = FakeGraph(**{"/cam": 2, "/tf": 1})
    mon = ReaderMatchMonitor(g, [g.publisher("/cam"), g.publisher("/tf")], minimum=0)
    t0 = time.monotonic()
    steps = iter([("/cam", 1), ("/tf", 1), ("/cam", 2)])
    last = [t0]

    def spin():        # one more match every 50 ms
        if time.monotonic() - last[0] >= 0.05:
            topic, n = next(steps, (None, 0))
            if topic:
                g.matched[topic] = n
            last[0] = time.monotonic()
        time.sleep(0.005)

    assert mon.wait(5.0, settle_s=0.2, spin=spin) == []
    waited = time.monotonic() - t0
    assert waited >= 0.15 + 0.2 - 0.02, waited          # the last match, then the settle time
    # nothing changed since: the next wait returns at once
    t1 = time.monotonic()
    assert mon.wait(5.0, settle_s=0.2) == []
    assert time.monotonic() - t1 < 0.1


def test_minimum_and_timeout_name_what_is_lacking():
    g = FakeGraph(**{"/cam": 0})
    mon = ReaderMatchMonitor(g, [g.publisher("/cam")], minimum=1)
    t0 = time.monotonic()
    lacking = mon.wait(0.2, settle_s=0.0)
    assert 0.2 <= time.monotonic() - t0 < 1.0
    assert lacking == ["/cam (0 of 1 subscribers matched)"]
    # minimum 0: nobody known, nobody needed
    assert ReaderMatchMonitor(g, [g.publisher("/cam")], minimum=0).wait(0.5, 0.0) == []


def test_a_change_restarts_the_settle_time():
    g = FakeGraph(**{"/cam": 1})
    g.matched["/cam"] = 1
    mon = ReaderMatchMonitor(g, [g.publisher("/cam")])
    assert mon.wait(1.0, settle_s=0.1) == []
    g.known["/cam"], g.matched["/cam"] = 2, 2          # a new subscriber arrived, matched
    t0 = time.monotonic()
    assert mon.wait(1.0, settle_s=0.1) == []
    assert time.monotonic() - t0 >= 0.09
    g.known["/cam"] = 3                                 # known but never matched
    assert mon.wait(0.2, settle_s=0.1) == ["/cam (2 of 3 subscribers matched)"]
