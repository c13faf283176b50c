"""The command line: ``python -m labkit COMMAND``.

Commands
--------
params
    Print the paper's constants with units and sources.
bench [NAME ...]
    Run the speed benchmarks (all, or the named ones) and print ratios against the
    reference libraries measured in the same run.
"""

from __future__ import annotations

import argparse
import sys


def _cmd_params(args) -> int:
    from labkit import params

    for row in params.table():
        print(f"{row.name:<28s} {float(row.value):>8g} {row.unit:<4s} {row.source:<14s} {row.description}")
    return 0


def _cmd_bench(args) -> int:
    from labkit import bench

    if args.list:
        print("\n".join(bench.available()) or "no benchmarks registered")
        return 0
    try:
        results = bench.run(args.names)
    except KeyError as exc:
        print(f"error: {exc.args[0]}", file=sys.stderr)
        return 2
    if not results:
        print("no benchmarks registered")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m labkit", description="labkit command line")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("params", help="print the paper's constants")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("bench", help="run the speed benchmarks")
    p.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    p.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)
