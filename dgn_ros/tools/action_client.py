"""An rclpy ActionClient without the lost-response race of Jazzy's rclpy (ros2/rclpy#1123).

When the node is spun by an executor in another thread (as every tool here does), the goal,
cancel or result response can arrive - and be looked up - between ``send_*_request`` and the
moment ``*_async`` records its sequence number. rclpy then logs "Ignoring unexpected goal
response. There may be more than one action server" and the future never completes (seen in
CI: ``dgn-demo`` waited 60 s for a goal the server had already accepted and finished).
Upstream fixed it with a lock (ros2/rclpy#1308, backported in #1519); the wheels pinned here
predate that, so this subclass does the same: each request is sent and registered under one
lock, and the executor passes that lock before it looks a response up.
"""

from __future__ import annotations

import threading

from rclpy.action import ActionClient


class LockedActionClient(ActionClient):
    """Drop-in :class:`rclpy.action.ActionClient` whose futures always complete."""

    def __init__(self, *args, **kwargs):
        self._request_lock = threading.Lock()
        super().__init__(*args, **kwargs)

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        with self._request_lock:
            return super().send_goal_async(goal, feedback_callback, goal_uuid)

    def _cancel_goal_async(self, goal_handle):
        with self._request_lock:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._request_lock:
            return super()._get_result_async(goal_handle)

    async def execute(self, taken_data):
        # a response taken now belongs to a request whose sender may still hold the lock,
        # registering its sequence number: wait for that before looking it up
        with self._request_lock:
            pass
        await super().execute(taken_data)
