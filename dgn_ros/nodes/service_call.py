"""Calling a service whose response can be lost to discovery.

``client.wait_for_service()`` says that discovery knows the server's two endpoints; it does
not say that the server's response writer has matched this client's response reader. Fast
DDS's server waits 100 ms for that match when it answers and then drops the response
(ros2/rmw_fastrtps#390 and #467; rclpy warns "failed to send response (timeout)" in the
server's process and goes on). The first request sent by a new client can so go unanswered
for good though the server is up and the request was handled: seen in CI as a 20 s timeout of
query_priors to a running ekg_node on a loaded machine.

:func:`call_with_resend` sends the request again when no answer has come after
``first_resend_s``, then after twice that, and so on until ``timeout_s``: the first answer to
any of the copies is the result, so a slow server is asked at most about log2(its answer time /
``first_resend_s``) + 2 times. Use it only for requests that may be handled twice (queries,
resets, loads of the same episode); a service that changes state on each call (an EKG update)
is called once.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

WaitFn = Callable[[object, float], bool]


def wait_on_other_thread(future, seconds: float) -> bool:
    """Wait for ``future`` while an executor spins its node in another thread."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return done.wait(max(0.0, seconds))


def call_with_resend(client, request, timeout_s: float, wait: WaitFn = wait_on_other_thread,
                     first_resend_s: float | None = 0.5):
    """The response to ``request`` (None when no copy was answered within ``timeout_s``).

    ``wait(future, seconds) -> bool`` waits for a future: :func:`wait_on_other_thread` in a
    node whose executor runs in another thread, or a function that spins an executor
    (``executor.spin_until_future_complete``) where nothing else spins the node. Earlier
    copies stay pending, so a slow server's late answer to one of them is taken too; the
    copies left unanswered at the end are withdrawn (``remove_pending_request``: rclpy drops
    their late answers). ``first_resend_s=None`` sends the request once (a service that must
    not handle it twice).
    """
    if timeout_s <= 0 or (first_resend_s is not None and first_resend_s <= 0):
        raise ValueError(f"timeout_s ({timeout_s}) and first_resend_s ({first_resend_s}) "
                         "must be positive")
    deadline = time.monotonic() + timeout_s
    interval = timeout_s if first_resend_s is None else first_resend_s
    copies: list = []
    while True:
        copies.append(client.call_async(request))
        wait(copies[-1], min(interval, deadline - time.monotonic()))
        answered = next((f for f in copies if f.done()), None)
        if answered is not None or first_resend_s is None or time.monotonic() >= deadline:
            for f in copies:
                if not f.done():
                    client.remove_pending_request(f)
            return None if answered is None else answered.result()
        interval *= 2.0
