"""dgn-bag-play: replay a rosbag2 MCAP bag with its recorded timing.

The bag is checked whole before anything is published (damaged files and unknown types give
one error line). Playback waits until every topic has subscribers, publishes the recorded CDR
bytes unchanged, and waits for reliable subscribers to acknowledge before it exits.

    dgn-bag-play bags/tum_office --rate 0.5 --loop --clock
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Callable

from dgn_ros.tools.bag_io import BagReader
from dgn_ros.tools.cli import ToolError, run_tool, strip_ros_args
from dgn_ros.tools.qos import playback_qos_for

PROG = "dgn-bag-play"


class BagPlayer:
    """Publishes the messages of a BagReader from an rclpy node, keeping their timing.

    ``on_publish(topic, index, wall_ns)`` is called after each publish (benchmarks use it).
    ``ack_each=True`` waits for every reliable subscriber to acknowledge each message before
    the next one: slower than recorded time when subscribers lag, but lossless.
    """

    def __init__(self, node, reader: BagReader, *, rate: float = 1.0, clock_hz: float = 0.0,
                 reliability: str = "reliable", depth: int = 100, ack_each: bool = False,
                 on_publish: Callable[[str, int, int], None] | None = None):
        if rate <= 0:
            raise ToolError(f"--rate must be > 0, got {rate}")
        if clock_hz < 0:
            raise ToolError(f"--clock rate must be >= 0, got {clock_hz}")
        self.node = node
        self.reader = reader
        self.rate = rate
        self.on_publish = on_publish
        self.ack_each = ack_each
        classes = reader.message_classes()
        self.publishers = {}
        for info in reader.topic_infos():
            qos = playback_qos_for(info.offered_qos, reliability, depth)
            self.publishers[info.name] = node.create_publisher(classes[info.name], info.name, qos)
        self.clock_publisher = None
        self.clock_period = 0.0
        if clock_hz > 0:
            from rosgraph_msgs.msg import Clock

            self._clock_msg = Clock()
            self.clock_publisher = node.create_publisher(Clock, "/clock", 10)
            self.clock_period = 1.0 / clock_hz
        self.published = 0
        self.stopped = False
        self._bag_offset_ns = 0  # added to bag time in /clock across loops

    def wait_for_subscribers(self, count: int, timeout: float, spin: Callable[[], None],
                             settle_s: float = 0.5) -> list:
        """Wait until each topic has ``count`` matched subscribers (and every one discovery
        knows of), held for ``settle_s`` so that the first message is not sent into a
        half-finished match (dgn_ros.nodes.discovery); returns the topics still lacking."""
        from dgn_ros.nodes.discovery import ReaderMatchMonitor

        monitor = ReaderMatchMonitor(self.node, list(self.publishers.values()), minimum=count)
        deadline = time.monotonic() + timeout
        while not self.stopped:
            lacking = monitor.wait(min(0.2, max(0.0, deadline - time.monotonic())), settle_s,
                                   spin)
            if not lacking or time.monotonic() >= deadline:
                return [t for t, p in self.publishers.items()
                        if p.get_subscription_count() < count]
        return []

    def play_once(self) -> None:
        """One pass over the bag; honours ``self.stopped`` between messages."""
        first_ns = None
        wall_start = time.monotonic_ns()
        next_clock = 0.0
        index = 0
        for topic, stamp, data in self.reader.messages():
            if first_ns is None:
                first_ns = stamp
            due = wall_start + int((stamp - first_ns) / self.rate)
            while True:
                if self.stopped:
                    return
                now = time.monotonic_ns()
                if self.clock_publisher is not None and now / 1e9 >= next_clock:
                    self._publish_clock(first_ns + int((now - wall_start) * self.rate))
                    next_clock = now / 1e9 + self.clock_period
                wait = (due - now) / 1e9
                if wait <= 0:
                    break
                step = min(wait, self.clock_period) if self.clock_publisher else wait
                time.sleep(min(step, 0.05))
            self.publishers[topic].publish(data)
            published_ns = time.time_ns()
            if self.ack_each:
                from rclpy.duration import Duration

                self.publishers[topic].wait_for_all_acked(Duration(seconds=10))
            self.published += 1
            if self.on_publish is not None:
                self.on_publish(topic, index, published_ns)
            index += 1
        if first_ns is not None:
            self._bag_offset_ns += (self.reader.end_ns - first_ns) + 1

    def wait_for_acks(self, timeout: float) -> bool:
        from rclpy.duration import Duration

        ok = True
        for pub in self.publishers.values():
            ok &= bool(pub.wait_for_all_acked(Duration(seconds=timeout)))
        return ok

    def _publish_clock(self, bag_ns: int) -> None:
        total = bag_ns + self._bag_offset_ns
        self._clock_msg.clock.sec = total // 10**9
        self._clock_msg.clock.nanosec = total % 10**9
        self.clock_publisher.publish(self._clock_msg)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("bag", help="bag folder (metadata.yaml + .mcap)")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    p.add_argument("--loop", action="store_true", help="play again from the start at the end")
    p.add_argument("--topics", nargs="+", help="play only these topics")
    p.add_argument("--clock", type=float, nargs="?", const=100.0, default=0.0, metavar="HZ",
                   help="publish /clock from bag time (default 100 Hz) for use_sim_time")
    p.add_argument("--wait-for-subscribers", type=int, default=1, metavar="N",
                   help="before playing, wait until every topic has N subscribers (0: don't)")
    p.add_argument("--wait-timeout", type=float, default=10.0,
                   help="seconds to wait for subscribers before playing anyway")
    p.add_argument("--reliability", choices=["reliable", "best_effort"], default="reliable",
                   help="publisher reliability (reliable matches every subscriber)")
    p.add_argument("--lossless", action="store_true",
                   help="wait for subscribers to acknowledge each message (no drops when they "
                        "lag; timing then stretches)")
    p.add_argument("--ack-timeout", type=float, default=5.0,
                   help="seconds to wait at the end for reliable subscribers to acknowledge")
    return p


def _play(argv: list[str] | None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    args = build_parser().parse_args(strip_ros_args(argv))
    reader = BagReader(args.bag, topics=args.topics)
    reader.message_classes()  # unknown types fail here, before anything starts
    reader.validate()
    player_box: dict[str, BagPlayer] = {}

    def on_signal(signum, _frame):
        if "p" in player_box:
            player_box["p"].stopped = True
        else:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(args=sys.argv if argv is None else [PROG, *argv],
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("dgn_bag_play")
    try:
        player = BagPlayer(node, reader, rate=args.rate, clock_hz=args.clock,
                           reliability=args.reliability, ack_each=args.lossless)
        player_box["p"] = player
        if args.wait_for_subscribers > 0:
            lacking = player.wait_for_subscribers(
                args.wait_for_subscribers, args.wait_timeout,
                lambda: rclpy.spin_once(node, timeout_sec=0.02))
            if lacking:
                print(f"{PROG}: warning: no subscriber after {args.wait_timeout:g} s on "
                      f"{', '.join(lacking)}; playing anyway", file=sys.stderr, flush=True)
        print(f"{PROG}: playing {reader.path} ({len(player.publishers)} topics, "
              f"rate {args.rate:g})", flush=True)
        while not player.stopped:
            player.play_once()
            if not args.loop:
                break
        if not player.stopped and not player.wait_for_acks(args.ack_timeout):
            print(f"{PROG}: warning: not every message was acknowledged within "
                  f"{args.ack_timeout:g} s", file=sys.stderr, flush=True)
        print(f"{PROG}: published {player.published} messages", flush=True)
    finally:
        reader.close()
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_tool(PROG, lambda: _play(argv))


if __name__ == "__main__":
    sys.exit(main())
