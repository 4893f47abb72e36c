"""The ``mba`` command: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import sys


def _bench(args) -> int:
    from . import bench

    return bench.run(args.what, args.json, args.airframe)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mba", description="Multi-Body HALE aircraft SITL, autopilot and design tools")
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="benchmarks: print a table (or JSON)")
    b.add_argument("what", nargs="?", default="all", choices=["plant", "all"])
    b.add_argument("--airframe", default="hale10")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(func=_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:  # bad input: a clear message, no traceback
        print(f"mba {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
