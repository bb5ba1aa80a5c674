"""call_with_resend against a client that loses answers the way a half-matched Fast DDS
service does (the server handles the request; its response never arrives).

The client and the wait run on a virtual clock (``time.monotonic`` of the module is replaced),
so the copies sent and the answers taken do not depend on the machine's load."""

from __future__ import annotations

import threading

import pytest

from dgn_ros.nodes import service_call
from dgn_ros.nodes.service_call import call_with_resend, wait_on_other_thread


class _Future:
    def __init__(self, copy: int):
        self.copy = copy
        self._result = None
        self._done = False

    def done(self) -> bool:
        return self._done

    def result(self):
        return self._result

    def set_result(self, value) -> None:
        self._result, self._done = value, True


class _LossyClient:
    """Answers request copy k (from 0) with ``("answer", k)`` ``delay_s`` after it was sent,
    on the virtual clock, except the first ``lost`` copies, which the server handles but
    whose answers are lost. ``wait`` advances the clock until the awaited copy is answered or
    the time is up, answering every copy due by then."""

    def __init__(self, lost: int, delay_s: float = 0.0):
        self.lost, self.delay_s = lost, delay_s
        self.now = 100.0
        self.handled: list = []
        self.withdrawn: list = []
        self._due: list[tuple[float, _Future]] = []

    def monotonic(self) -> float:
        return self.now

    def call_async(self, request):
        future = _Future(len(self.handled))
        self.handled.append(request)
        if future.copy >= self.lost:
            self._due.append((self.now + self.delay_s, future))
        return future

    def remove_pending_request(self, future) -> None:
        self.withdrawn.append(future.copy)

    def wait(self, future, seconds: float) -> bool:
        end = self.now + max(0.0, seconds)
        mine = [t for t, f in self._due if f is future]
        self.now = min([end] + [t for t in mine if t <= end])
        for t, f in self._due:
            if t <= self.now and not f.done():
                f.set_result(("answer", f.copy))
        return future.done()


@pytest.fixture
def lossy(monkeypatch):
    def make(lost: int, delay_s: float = 0.0) -> _LossyClient:
        client = _LossyClient(lost, delay_s)
        monkeypatch.setattr(service_call.time, "monotonic", client.monotonic)
        return client
    return make


def test_an_answered_first_copy_is_not_sent_again(lossy):
    client = lossy(lost=0)
    assert call_with_resend(client, "q", 5.0, client.wait, 0.5) == ("answer", 0)
    assert client.handled == ["q"] and client.withdrawn == []


def test_lost_answers_are_recovered_by_resending_with_backoff(lossy):
    client = lossy(lost=2)
    assert call_with_resend(client, "q", 5.0, client.wait, 0.05) == ("answer", 2)
    assert client.handled == ["q", "q", "q"] and client.withdrawn == [0, 1]
    assert client.now == pytest.approx(100.0 + 0.05 + 0.1)   # sent at 0, 0.05 and 0.15 s


def test_none_when_nothing_is_answered_in_time_and_every_copy_is_withdrawn(lossy):
    client = lossy(lost=10**6)
    assert call_with_resend(client, "q", 0.35, client.wait, 0.05) is None
    # copies at 0, 0.05, 0.15 and 0.35 - 0.2 s left for the third: three, all withdrawn
    assert len(client.handled) == 3 and client.withdrawn == [0, 1, 2]
    assert client.now == pytest.approx(100.35)


def test_a_slow_server_is_not_flooded(lossy):
    """Each copy waits twice as long as the one before and a late answer to an earlier copy
    counts: a server that answers in 0.28 s is asked three times with a first resend of
    0.05 s (copies at 0, 0.05 and 0.15 s), and the first copy's answer, due at 0.28 s, is
    taken when the third copy's wait ends at 0.35 s; the unanswered third is withdrawn."""
    client = lossy(lost=0, delay_s=0.28)
    assert call_with_resend(client, "q", 5.0, client.wait, 0.05) == ("answer", 0)
    assert len(client.handled) == 3 and client.withdrawn == [2]
    assert client.now == pytest.approx(100.35)


def test_sent_once_without_a_first_resend(lossy):
    client = lossy(lost=1)
    assert call_with_resend(client, "q", 0.2, client.wait, None) is None
    assert client.handled == ["q"] and client.withdrawn == [0]
    answered = lossy(lost=0, delay_s=0.1)
    assert call_with_resend(answered, "q", 2.0, answered.wait, None) == ("answer", 0)
    assert answered.handled == ["q"]


def test_wait_on_other_thread_and_bad_arguments():
    class Future:
        def __init__(self):
            self.callbacks = []

        def add_done_callback(self, cb):
            self.callbacks.append(cb)

        def finish(self):
            for cb in self.callbacks:
                cb(self)

    f = Future()
    assert not wait_on_other_thread(f, 0.0)
    g = Future()
    threading.Timer(0.01, g.finish).start()
    assert wait_on_other_thread(g, 30.0)
    with pytest.raises(ValueError, match="must be positive"):
        call_with_resend(_LossyClient(0), "q", 0.0)
    with pytest.raises(ValueError, match="must be positive"):
        call_with_resend(_LossyClient(0), "q", 1.0, first_resend_s=-1.0)
