"""dgn-launch: run a graph of nodes as separate processes (the ``ros2 launch`` of this package).

    dgn-launch launch_scripts/replay.yaml bag:=bags/tum_office
    dgn-launch launch_scripts/sim.yaml --domain-id 7 --localhost
    dgn-launch GRAPH.yaml --dry-run          # check everything, print the commands

The whole graph is checked before anything starts (graph.py). Each process's output is
forwarded line by line with a ``[name]`` prefix; a process that dies is reported with its exit
code or signal, and started again after ``respawn_delay`` when the graph says ``respawn: true``.
A ``required`` node that dies stops the graph. Ctrl-C or SIGTERM stops every process: SIGINT
first, then SIGTERM, then SIGKILL after ``--shutdown-timeout`` seconds each.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from dgn_ros.tools.cli import run_tool
from dgn_ros.tools.graph import GraphSpec, NodeSpec, load_graph, parse_overrides
from dgn_ros.tools.ros_env import ros_environment

PROG = "dgn-launch"


@dataclass
class _Managed:
    spec: NodeSpec
    popen: subprocess.Popen | None = None
    starts: int = 0
    restart_at: float | None = None
    finished: bool = False
    pumps: list = field(default_factory=list)


class GraphRunner:
    """Starts, watches, respawns and stops the processes of one graph."""

    def __init__(self, graph: GraphSpec, env: dict[str, str], shutdown_timeout: float = 5.0,
                 out=None):
        self.graph = graph
        self.env = env
        self.shutdown_timeout = shutdown_timeout
        self.out = out or sys.stdout
        self._lock = threading.Lock()
        self.nodes = [_Managed(spec) for spec in graph.nodes]
        self.stopping = False
        self.exit_code = 0

    def say(self, text: str) -> None:
        with self._lock:
            self.out.write(f"[{PROG}] {text}\n")
            self.out.flush()

    def _pump(self, name: str, stream) -> None:
        for line in stream:
            with self._lock:
                self.out.write(f"[{name}] {line.rstrip()}\n")
                self.out.flush()

    def start(self, node: _Managed) -> None:
        env = dict(self.env)
        env.update(node.spec.environment)
        cmd = node.spec.command()
        node.popen = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, bufsize=1,
                                      start_new_session=True)
        node.starts += 1
        node.restart_at = None
        t = threading.Thread(target=self._pump, args=(node.spec.name, node.popen.stdout),
                             daemon=True)
        t.start()
        node.pumps = [t]
        what = "started" if node.starts == 1 else f"respawned (start {node.starts})"
        self.say(f"{node.spec.name} {what}, pid {node.popen.pid}")

    def run(self) -> int:
        for node in self.nodes:
            self.start(node)
        while not self.stopping:
            now = time.monotonic()
            active = False
            for node in self.nodes:
                if node.finished:
                    continue
                active = True
                if node.popen is None:
                    if node.restart_at is not None and now >= node.restart_at:
                        self.start(node)
                    continue
                code = node.popen.poll()
                if code is None:
                    continue
                for t in node.pumps:
                    t.join(1.0)
                node.popen = None
                self._on_exit(node, code)
            if not active:
                break
            time.sleep(0.05)
        self.stop_all()
        return self.exit_code

    def _on_exit(self, node: _Managed, code: int) -> None:
        name = node.spec.name
        how = f"exited ({_describe(code)})"
        if node.spec.required and not self.stopping:
            self.say(f"{name} {how}; it is required, stopping the graph")
            node.finished = True
            self.exit_code = 1
            self.stopping = True
            return
        if node.spec.respawn and not self.stopping:
            if node.starts > node.spec.max_respawns:
                self.say(f"{name} {how}; respawned {node.starts - 1} times already, giving up")
                node.finished = True
                self.exit_code = 1
                return
            self.say(f"{name} {how}; respawning in {node.spec.respawn_delay:g} s")
            node.restart_at = time.monotonic() + node.spec.respawn_delay
            return
        self.say(f"{name} {how}")
        if code != 0 and self.exit_code == 0:
            self.exit_code = 1
        node.finished = True

    def request_stop(self) -> None:
        self.stopping = True

    def stop_all(self) -> None:
        running = [n for n in self.nodes if n.popen is not None and n.popen.poll() is None]
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not running:
                break
            for node in running:
                try:
                    os.killpg(node.popen.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + self.shutdown_timeout
            while running and time.monotonic() < deadline:
                running = [n for n in running if n.popen.poll() is None]
                time.sleep(0.05)
            if running and sig != signal.SIGKILL:
                names = ", ".join(n.spec.name for n in running)
                self.say(f"{names} still running after {signal.Signals(sig).name}; escalating")
        for node in self.nodes:
            if node.popen is not None:
                for t in node.pumps:
                    t.join(1.0)
                self.say(f"{node.spec.name} stopped ({_describe(node.popen.returncode)})")
                node.popen = None


def _describe(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return f"code {code}"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("graph", help="graph YAML file (see launch_scripts/)")
    p.add_argument("overrides", nargs="*", metavar="NAME:=VALUE", help="graph arguments")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for every process")
    p.add_argument("--localhost", action="store_true",
                   help="keep DDS discovery on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE)")
    p.add_argument("--shutdown-timeout", type=float, default=5.0,
                   help="seconds to wait after each stop signal before escalating")
    p.add_argument("--dry-run", action="store_true",
                   help="check the graph and print the commands without starting anything")
    return p


def _launch(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    graph = load_graph(args.graph, parse_overrides(args.overrides))
    profile = "default" if graph.fastdds_profile == "default" else graph.fastdds_profile
    env = ros_environment(domain_id=args.domain_id, localhost_only=True if args.localhost else None,
                          fastdds_profile=profile)
    env.update(graph.environment)
    if args.dry_run:
        for spec in graph.nodes:
            print(f"{spec.name}: {shlex.join(spec.command())}"
                  + ("  [respawn]" if spec.respawn else "") + ("  [required]" if spec.required else ""))
        return 0
    runner = GraphRunner(graph, env, shutdown_timeout=args.shutdown_timeout)

    def on_signal(signum, _frame):
        if not runner.stopping:
            runner.say(f"{signal.Signals(signum).name} received, stopping {len(graph.nodes)} node(s)")
        runner.request_stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    runner.say(f"graph '{graph.name}' from {graph.path}: {len(graph.nodes)} node(s), "
               f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}")
    return runner.run()


def main(argv: list[str] | None = None) -> int:
    return run_tool(PROG, lambda: _launch(argv))


if __name__ == "__main__":
    sys.exit(main())
