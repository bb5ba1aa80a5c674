"""call_with_resend against a client that loses answers the way a half-matched Fast DDS
service does (the server handles the request; its response never arrives)."""

from __future__ import annotations

import threading

import pytest

from dgn_ros.nodes.service_call import call_with_resend, wait_on_other_thread


class _Future:
    def __init__(self):
        self._done = threading.Event()
        self._result = None
        self._callbacks = []

    def done(self) -> bool:
        return self._done.is_set()

    def result(self):
        return self._result

    def set_result(self, value) -> None:
        self._result = value
        self._done.set()
        for cb in self._callbacks:
            cb(self)

    def add_done_callback(self, cb) -> None:
        self._callbacks.append(cb)
        if self.done():
            cb(self)


class _LossyClient:
    """Answers request copy k (from 0) with ``("answer", k)`` after ``delay_s``, except the
    first ``lost`` copies, which the server handles but whose answers are lost."""

    def __init__(self, lost: int, delay_s: float = 0.0):
        self.lost, self.delay_s = lost, delay_s
        self.handled: list = []
        self.withdrawn: list = []
        self._timers: list = []

    def call_async(self, request):
        k = len(self.handled)
        self.handled.append(request)
        future = _Future()
        future.copy = k
        if k >= self.lost:
            t = threading.Timer(self.delay_s, future.set_result, args=(("answer", k),))
            t.start()
            self._timers.append(t)
        return future

    def remove_pending_request(self, future) -> None:
        self.withdrawn.append(future.copy)

    def join(self) -> None:
        for t in self._timers:
            t.join()


def test_an_answered_first_copy_is_not_sent_again():
    client = _LossyClient(lost=0)
    assert call_with_resend(client, "q", 5.0, first_resend_s=0.5) == ("answer", 0)
    assert client.handled == ["q"] and client.withdrawn == []


def test_lost_answers_are_recovered_by_resending_with_backoff():
    client = _LossyClient(lost=2)
    assert call_with_resend(client, "q", 5.0, first_resend_s=0.05) == ("answer", 2)
    assert client.handled == ["q", "q", "q"] and client.withdrawn == [0, 1]


def test_none_when_nothing_is_answered_in_time_and_every_copy_is_withdrawn():
    client = _LossyClient(lost=10**6)
    assert call_with_resend(client, "q", 0.35, first_resend_s=0.05) is None
    # 0.05 + 0.1 + 0.2 and the rest of 0.35: four copies at most, all withdrawn
    assert 3 <= len(client.handled) <= 4
    assert client.withdrawn == list(range(len(client.handled)))


def test_a_slow_server_is_not_flooded():
    """Each copy waits twice as long as the one before and a late answer to an earlier copy
    counts, so a server that answers in 0.2 s is asked three times with a first resend of
    0.05 s: copies at 0, 0.05 and 0.15 s; the first one's answer is taken at 0.35 s."""
    client = _LossyClient(lost=0, delay_s=0.2)
    assert call_with_resend(client, "q", 5.0, first_resend_s=0.05) == ("answer", 0)
    client.join()
    assert len(client.handled) == 3 and client.withdrawn == [2]   # copy 1 answered at 0.25 s


def test_sent_once_without_a_first_resend():
    client = _LossyClient(lost=1)
    assert call_with_resend(client, "q", 0.2, first_resend_s=None) is None
    assert client.handled == ["q"] and client.withdrawn == [0]
    answered = _LossyClient(lost=0, delay_s=0.1)
    assert call_with_resend(answered, "q", 2.0, first_resend_s=None) == ("answer", 0)
    assert answered.handled == ["q"]


def test_wait_on_other_thread_and_bad_arguments():
    f = _Future()
    assert not wait_on_other_thread(f, 0.01)
    threading.Timer(0.02, f.set_result, args=(1,)).start()
    assert wait_on_other_thread(f, 2.0)
    with pytest.raises(ValueError, match="must be positive"):
        call_with_resend(_LossyClient(0), "q", 0.0)
