"""dgn-bag-record: record ROS 2 topics into a rosbag2-compatible MCAP bag.

Subscribes raw (serialized CDR, no deserialisation cost) with a QoS compatible with every
publisher, stamps each message with its receive time (rosbag2 convention) and writes the bag
atomically: the folder exists only once the recording was closed cleanly.

    dgn-bag-record -o bags/run1 /camera/camera/color/image_raw /camera/camera/color/camera_info
    dgn-bag-record -o bags/all --all --duration 30
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from dgn_ros.tools.bag_io import BagWriter
from dgn_ros.tools.cli import ToolError, run_tool, strip_ros_args
from dgn_ros.tools.msg_types import UnknownMessageType, import_message_class
from dgn_ros.tools.qos import subscription_qos_for, to_bag_qos

PROG = "dgn-bag-record"
# Topics every ROS graph has; --all leaves them out, like rosbag2.
_HIDDEN = {"/rosout", "/parameter_events"}


class BagRecorder:
    """Records topics from a node into a BagWriter; topics may appear at any time."""

    def __init__(self, node, writer: BagWriter, topics: list[str] | None, depth: int = 100):
        self.node = node
        self.writer = writer
        self.wanted = list(topics) if topics else None
        self.depth = depth
        self.subscriptions: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def discover(self) -> list[str]:
        """Subscribe to wanted topics that now have publishers; returns newly added topics."""
        added = []
        for name, types in self.node.get_topic_names_and_types():
            if name in self.subscriptions:
                continue
            if self.wanted is not None and name not in self.wanted:
                continue
            if self.wanted is None and (name in _HIDDEN or name.endswith("/_action/status")):
                continue
            pubs = self.node.get_publishers_info_by_topic(name)
            if not pubs:
                continue
            msgtype = types[0]
            try:
                cls = import_message_class(msgtype)
            except UnknownMessageType as exc:
                self.node.get_logger().warning(f"not recording {name}: {exc}")
                self.subscriptions[name] = None
                continue
            profiles = [p.qos_profile for p in pubs]
            self.writer.add_topic(name, msgtype, [to_bag_qos(p) for p in profiles])
            qos = subscription_qos_for(profiles, self.depth)
            self.subscriptions[name] = self.node.create_subscription(
                cls, name, self._callback_for(name), qos, raw=True)
            self.counts[name] = 0
            added.append(name)
        return added

    def missing(self) -> list[str]:
        if self.wanted is None:
            return []
        return [t for t in self.wanted if t not in self.subscriptions]

    def _callback_for(self, topic: str):
        def callback(data: bytes) -> None:
            self.writer.write(topic, time.time_ns(), data)
            self.counts[topic] += 1
        return callback


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("topics", nargs="*", help="topics to record")
    p.add_argument("-o", "--output", required=True, help="bag folder to create")
    p.add_argument("-a", "--all", action="store_true", help="record every topic that appears")
    p.add_argument("--duration", type=float, default=0.0,
                   help="stop after this many seconds of recording (0: until Ctrl-C)")
    p.add_argument("--max-messages", type=int, default=0,
                   help="stop after this many messages in total (0: no limit)")
    p.add_argument("--discovery-timeout", type=float, default=10.0,
                   help="seconds to wait for every named topic to have a publisher")
    p.add_argument("--depth", type=int, default=100, help="subscription queue depth")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag folder")
    return p


def _record(argv: list[str] | None) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    args = build_parser().parse_args(strip_ros_args(argv))
    if not args.topics and not args.all:
        raise ToolError("name the topics to record, or pass --all")
    if args.topics and args.all:
        raise ToolError("give either topics or --all, not both")
    out = Path(args.output)
    if out.exists() and not args.overwrite:
        raise ToolError(f"bag {out}: already exists (use --overwrite)")

    stop = {"flag": False}

    def on_signal(signum, _frame):
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(args=sys.argv if argv is None else [PROG, *argv],
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("dgn_bag_record")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    writer = BagWriter(out, overwrite=args.overwrite)
    recorder = BagRecorder(node, writer, args.topics or None, depth=args.depth)
    try:
        deadline = time.monotonic() + args.discovery_timeout
        announced = False
        while not stop["flag"]:
            recorder.discover()
            missing = recorder.missing()
            if not missing:
                break
            if time.monotonic() > deadline:
                raise ToolError(f"no publisher appeared within {args.discovery_timeout:g} s "
                                f"for {', '.join(missing)}")
            executor.spin_once(timeout_sec=0.05)
        print(f"{PROG}: recording {len(recorder.counts)} topic(s) into {out}", flush=True)
        announced = True
        started = time.monotonic()
        last_discovery = started
        receiving: set[str] = set()
        while not stop["flag"]:
            executor.spin_once(timeout_sec=0.05)
            for topic, n in recorder.counts.items():
                if n and topic not in receiving:  # the subscription is matched: data flows
                    receiving.add(topic)
                    print(f"{PROG}: first message on {topic}", flush=True)
            now = time.monotonic()
            if args.all and now - last_discovery > 0.5:
                for topic in recorder.discover():
                    print(f"{PROG}: recording new topic {topic}", flush=True)
                last_discovery = now
            if args.duration and now - started >= args.duration:
                break
            if args.max_messages and writer.count >= args.max_messages:
                break
        # Drain what already arrived.
        for _ in range(20):
            executor.spin_once(timeout_sec=0.0)
    finally:
        path = writer.close()
        executor.shutdown()
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    if announced:
        summary = ", ".join(f"{t}: {n}" for t, n in sorted(recorder.counts.items()))
        print(f"{PROG}: wrote {writer.count} messages to {path} ({summary})", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_tool(PROG, lambda: _record(argv))


if __name__ == "__main__":
    sys.exit(main())
