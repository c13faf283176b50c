"""The command line: ``python -m labkit COMMAND``.

Commands
--------
lab [JUPYTER OPTIONS]
    Start JupyterLab on the course notebooks (simulator only, no robot needed).
params
    Print the paper's constants with units and sources.
bench [NAME ...]
    Run the speed benchmarks (all, or the named ones) and print ratios against the
    reference libraries measured in the same run; exits 1 when a target is not met.
reproduce [--json] [--figures DIR]
    Print the paper's controller results (§4) as the code reproduces them, paper values
    beside ours; ``--json`` prints the same as JSON, ``--figures DIR`` also writes
    Fig. 4-, 7- and 8-style PNGs.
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
    missed = [m.name for m in results if m.met is False]
    if missed:
        print(f"{len(missed)} target(s) not met: {'; '.join(missed)}")
        return 1
    return 0


def _cmd_reproduce(args) -> int:
    import json

    from labkit import reproduce

    if args.figures:
        try:
            reproduce.check_figures_directory(args.figures)
        except NotADirectoryError as exc:
            print(f"python -m labkit reproduce: error: --figures: {exc}", file=sys.stderr)
            return 2
    rep = reproduce.reproduce()
    if args.json:
        print(json.dumps(reproduce.as_json(rep), indent=2))
    else:
        print(reproduce.format_text(rep))
    sys.stdout.flush()
    if args.figures:
        try:
            written = reproduce.write_figures(rep, args.figures)
        except OSError as exc:  # e.g. a parent of the directory is a file, or no permission
            print(f"python -m labkit reproduce: error: --figures: cannot write into {args.figures!r}: {exc}",
                  file=sys.stderr)
            return 2
        for path in written:
            print(f"wrote {path}", file=sys.stderr)
    return 0


def _cmd_lab(args) -> int:
    from labkit import lab

    return lab.main(args.jupyter_args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m labkit", description="labkit command line")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("lab", help="start JupyterLab on the course notebooks")
    p.set_defaults(func=_cmd_lab)

    p = sub.add_parser("params", help="print the paper's constants")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser("bench", help="run the speed benchmarks")
    p.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    p.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("reproduce", help="print the paper's controller results as reproduced here")
    p.add_argument("--json", action="store_true", help="print JSON instead of the text table")
    p.add_argument("--figures", metavar="DIR", help="also write Fig. 4-, 7- and 8-style PNGs into DIR")
    p.set_defaults(func=_cmd_reproduce)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if args.command == "lab":
        args.jupyter_args = unknown  # everything else is JupyterLab's
    elif unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    return args.func(args)
