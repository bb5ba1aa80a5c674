"""dgn-bag-info: what a bag holds (topics, types, counts, duration), and whether it is intact."""

from __future__ import annotations

import argparse
import sys

from dgn_ros.tools.bag_io import BagReader
from dgn_ros.tools.cli import run_tool

PROG = "dgn-bag-info"


def _info(argv: list[str] | None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__)
    p.add_argument("bag")
    p.add_argument("--check", action="store_true", help="read every message to find damage")
    args = p.parse_args(argv)
    with BagReader(args.bag) as reader:
        infos = reader.topic_infos()
        duration = (reader.end_ns - reader.start_ns) / 1e9 if infos else 0.0
        print(f"bag:      {reader.path}")
        print(f"duration: {duration:.3f} s")
        print(f"messages: {sum(i.count for i in infos)}")
        for info in infos:
            print(f"  {info.name}  {info.msgtype}  {info.count}")
        if args.check:
            print(f"check:    {reader.validate()} messages read, intact")
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_tool(PROG, lambda: _info(argv))


if __name__ == "__main__":
    sys.exit(main())
