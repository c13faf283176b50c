"""The command line: ``python -m labkit COMMAND``.

Commands
--------
lab [JUPYTER OPTIONS]
    Start JupyterLab on the course notebooks (simulator only, no robot needed).
params
    Print the paper's constants with units and sources.
bench [NAME ...] [--list] [--check]
    Run the speed benchmarks (all, or the named ones) and print each measurement, the
    ratios against the reference libraries measured in the same run, and the targets
    with whether this machine meets them. The targets are information: a slower
    machine is not a failure, so the exit status is 0 whatever the timings, unless
    ``--check`` asks for the targets to be checked (exit status 1 when one is not met).
reproduce [--json] [--figures DIR]
    Print the paper's controller results (§4) as the code reproduces them, paper values
    beside ours; ``--json`` prints the same as JSON, ``--figures DIR`` also writes
    Fig. 4-, 7- and 8-style PNGs into DIR. DIR is created, and tested by writing a file
    in it, before anything is computed.

emulate [--tcp] [--host H] [--port P] [--jitter S] [--disconnect RATE] [--faults RATE] ...
    Serve the emulated VAL-II controller in real time on a pty (the device path is
    printed on standard output) or a TCP port of localhost, until Ctrl-C.
run [--controller p|pid] [--gain K] [--n N] [--cycles N] [--port URL] [--out FILE] [--realtime] [--camera SOURCE] ...
    Run the 1-DOF visual loop through the ALTER driver (the in-process emulator by
    default), printing the limits first and a progress line while it runs; ``--camera``
    takes its measurements from frames (``render``, a folder of images, a camera) or
    emulates them (``emulated``); ``--out`` writes the recording. Exit status 4 when
    the arm faulted, 130 on Ctrl-C.

Exit status
-----------
0
    Success.
1
    ``bench --check``: a target was not met.
2
    Usage error: an unknown option or benchmark, or a ``--figures`` directory that
    cannot be created or written into.
4
    ``run``: the arm faulted (a disconnect, the controller's FAULT); it was stopped and
    the recording holds every cycle up to the fault.
130
    ``run``, ``emulate``: stopped by Ctrl-C or SIGTERM, after the ramp to zero.
3
    The output could not be written: standard output is closed, fails (a full disk)
    or cannot encode the text, or a figure could not be saved.
141
    Standard output is a pipe that its reader closed early (``... | head -1``): the
    command stops quietly, with the status a shell reports for a program stopped by
    SIGPIPE (128 + 13).

Every error is one line on standard error, ``python -m labkit COMMAND: error: ...``,
without a traceback (argparse's own usage errors also print the usage line).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

EXIT_OK = 0
EXIT_TARGET_MISSED = 1
EXIT_USAGE = 2
EXIT_OUTPUT = 3
EXIT_BROKEN_PIPE = 128 + 13  # 13 = SIGPIPE
EXIT_INTERRUPTED = 128 + 2  # 2 = SIGINT

PROG = "python -m labkit"

_EXIT_STATUS = f"""exit status:
  {EXIT_OK}    success
  {EXIT_TARGET_MISSED}    bench --check: a target was not met
  {EXIT_USAGE}    usage error (unknown option or benchmark, unusable --figures directory)
  {EXIT_OUTPUT}    the output could not be written (stdout closed or failing, a figure not saved)
  4    run: the arm faulted and was stopped (the recording holds every cycle up to then)
  130  run: stopped by Ctrl-C or SIGTERM, after the ramp to zero
  {EXIT_BROKEN_PIPE}  stdout is a pipe its reader closed early (| head): stopped without a message
labkit's errors are one line on stderr (argparse's usage errors add the usage line)."""


class _StdoutFailed(Exception):
    """Writing to standard output failed; the OSError or encoding error is the cause."""


class _CommandError(Exception):
    """An error reported as one line on stderr, with ``status`` as the exit status."""

    def __init__(self, message: str, status: int):
        super().__init__(message)
        self.status = status


def _out(text: str = "") -> None:
    """Write one line to standard output, turning a failure into :class:`_StdoutFailed`."""
    try:
        sys.stdout.write(text + "\n")
    except (OSError, ValueError) as exc:  # ValueError: closed file, or an encoding error
        raise _StdoutFailed from exc


def _flush() -> None:
    # Block-buffered output (a file, a pipe) fails only when it is written out; doing
    # it here, not at interpreter exit, lets the failure be reported like any other.
    try:
        sys.stdout.flush()
    except (OSError, ValueError) as exc:
        raise _StdoutFailed from exc


def _error(command: str | None, message: str) -> None:
    """Print ``message`` as one line on stderr (nothing if stderr itself is unusable)."""
    prefix = f"{PROG} {command}" if command else PROG
    line = f"{prefix}: error: {' '.join(str(message).splitlines())}"
    if sys.stderr is None:  # print(file=None) would write to stdout instead
        return
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _discard_stdout() -> None:
    """Point file descriptor 1 at the null device after a write to it failed.

    What is left in the buffer is then written there when the interpreter exits, rather
    than failing a second time as an "Exception ignored" message (the Python
    documentation's note on SIGPIPE, in the :mod:`signal` module).
    """
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real file behind sys.stdout
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


def _shown(value: str) -> str:
    """``value`` quoted for a one-line message, a long one shortened."""
    if len(value) > 60:
        return f"{value[:40]!r}... ({len(value)} characters)"
    return repr(value)


def figures_directory(value: str) -> Path:
    """Create the ``--figures`` directory and check that a file can be written in it.

    Parameters
    ----------
    value : str
        The directory given on the command line; created with its parents if missing.

    Returns
    -------
    pathlib.Path
        The directory, existing and writable.

    Raises
    ------
    TypeError
        If ``value`` is not a string.
    ValueError
        If ``value`` is empty, or the directory cannot be created or written into (a
        name too long for the file system, a parent that is a file, no permission, a
        read-only file system); the message says which, in one line.
    """
    if not isinstance(value, str):
        raise TypeError(f"--figures must be a directory name (a string), got {type(value).__name__}")
    if value == "":
        raise ValueError("--figures must name a directory, got an empty string")
    path = Path(value)
    try:
        path.mkdir(parents=True, exist_ok=True)
        # The figures are written only after the report is computed; a file written
        # and removed now is the one sure test that they can be.
        with tempfile.NamedTemporaryFile(dir=path, prefix=".labkit-write-test-"):
            pass
    except FileExistsError:
        raise ValueError(f"--figures {_shown(value)} exists and is not a directory") from None
    except NotADirectoryError:
        blocker = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
        where = f"{_shown(str(blocker))} is a file, not a directory" if blocker else "a parent is not a directory"
        raise ValueError(f"--figures {_shown(value)} cannot be created: {where}") from None
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ValueError(f"--figures {_shown(value)} cannot be created or written into: {reason}") from None
    except ValueError as exc:  # e.g. an embedded NUL character
        raise ValueError(f"--figures {_shown(value)} is not a usable path: {exc}") from None
    return path


def _cmd_params(args) -> int:
    from labkit import params

    for row in params.table():
        _out(f"{row.name:<28s} {float(row.value):>8g} {row.unit:<4s} {row.source:<14s} {row.description}")
    return EXIT_OK


def _cmd_bench(args) -> int:
    from labkit import bench

    if args.list:
        _out("\n".join(bench.available()) or "no benchmarks registered")
        return EXIT_OK
    known = bench.available()
    unknown = [name for name in args.names if name not in known]
    if unknown:
        raise _CommandError(f"unknown benchmark(s) {', '.join(map(repr, unknown))}; available: "
                            f"{', '.join(known) or 'none'}", EXIT_USAGE)
    try:
        results = bench.run(args.names, out=_out)
    except ValueError as exc:  # a benchmark's setting (an environment variable) is unusable
        raise _CommandError(str(exc), EXIT_USAGE) from None
    if not results:
        _out("no benchmarks registered")
    missed = [m.name for m in results if m.met is False]
    if missed:
        if args.check:
            _out(f"{len(missed)} target(s) not met: {'; '.join(missed)}")
            return EXIT_TARGET_MISSED
        _out(f"{len(missed)} target(s) not met on this machine (information; --check makes it an error): "
             f"{'; '.join(missed)}")
    return EXIT_OK


def _cmd_reproduce(args) -> int:
    figures = None
    if args.figures is not None:  # checked before the report's seconds of work
        try:
            figures = figures_directory(args.figures)
        except ValueError as exc:
            raise _CommandError(str(exc), EXIT_USAGE) from None

    import json

    from labkit import report, reproduce

    rep = reproduce.reproduce()
    if args.json:
        _out(json.dumps(report.as_json(rep), indent=2))
    else:
        _out(report.format_text(rep))
    _flush()
    if figures is not None:
        try:
            written = report.write_figures(rep, figures)
        except OSError as exc:  # e.g. the disk filled up, or the directory was removed
            raise _CommandError(f"--figures: cannot write into {_shown(args.figures)}: {exc.strerror or exc}",
                                EXIT_OUTPUT) from None
        for path in written:
            print(f"wrote {path}", file=sys.stderr)
    return EXIT_OK


def _cmd_emulate(args) -> int:
    from labkit.alter import commands

    try:
        return commands.emulate(args, _out)
    except (TypeError, ValueError) as exc:
        raise _CommandError(str(exc), EXIT_USAGE) from None


def _cmd_run(args) -> int:
    from labkit.alter import commands

    try:
        return commands.run(args, _out)
    except (TypeError, ValueError) as exc:
        raise _CommandError(str(exc), EXIT_USAGE) from None


def _cmd_lab(args) -> int:
    from labkit import lab

    return lab.main(args.jupyter_args)


class _Parser(argparse.ArgumentParser):
    """argparse's parser, except that a failed write of ``--help`` to stdout is
    reported (argparse itself ignores it)."""

    def _print_message(self, message, file=None):
        if message and file is not None and file is sys.stdout:
            try:
                file.write(message)
            except (OSError, ValueError) as exc:
                raise _StdoutFailed from exc
        else:
            super()._print_message(message, file)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m labkit`` (its commands, options and exit statuses)."""
    parser = _Parser(
        prog=PROG, description="labkit command line", epilog=_EXIT_STATUS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("lab", help="start JupyterLab on the course notebooks")
    p.set_defaults(func=_cmd_lab)

    p = sub.add_parser("params", help="print the paper's constants")
    p.set_defaults(func=_cmd_params)

    p = sub.add_parser(
        "bench", help="run the speed benchmarks",
        description="Run the speed benchmarks and print each measurement, the ratios against the reference "
                    "libraries measured in the same run, and the targets. The targets are information: the "
                    "exit status is 0 whatever the timings unless --check is given.",
    )
    p.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    p.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    p.add_argument("--check", action="store_true",
                   help="exit with status 1 when a target is not met (without it, targets are information)")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("reproduce", help="print the paper's controller results as reproduced here")
    p.add_argument("--json", action="store_true", help="print JSON instead of the text table")
    p.add_argument("--figures", metavar="DIR",
                   help="also write Fig. 4-, 7- and 8-style PNGs into DIR (created, and checked for writing, "
                        "before anything is computed)")
    p.set_defaults(func=_cmd_reproduce)

    from labkit.alter import commands

    commands.add_emulate(sub, _cmd_emulate)
    commands.add_run(sub, _cmd_run)
    return parser


def _stdout_failed(command: str | None, failed: _StdoutFailed) -> int:
    """Report a failed write to standard output; returns the exit status."""
    cause = failed.__cause__
    if isinstance(cause, OSError):
        _discard_stdout()
    if isinstance(cause, BrokenPipeError):
        return EXIT_BROKEN_PIPE  # the reader has all it wanted: no message
    if isinstance(cause, UnicodeEncodeError):
        reason = (f"it cannot encode {cause.object[cause.start:cause.end]!r} ({cause.encoding}); "
                  "set PYTHONIOENCODING=utf-8")
    else:
        reason = getattr(cause, "strerror", None) or str(cause)
    _error(command, f"cannot write to standard output: {reason}")
    return EXIT_OUTPUT


def main(argv: list[str] | None = None) -> int:
    """Run one command and return its exit status (see the module docstring).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``python -m labkit`` (default: the process's own).

    Returns
    -------
    int
        The exit status; every failure is reported as one line on stderr.
    """
    parser = build_parser()
    try:
        try:
            args, unknown = parser.parse_known_args(argv)
        except SystemExit:  # --help was printed, or argparse refused the arguments
            if sys.stdout is not None:
                _flush()
            raise
    except _StdoutFailed as failed:
        return _stdout_failed(None, failed)
    if args.command == "lab":
        args.jupyter_args = unknown  # everything else is JupyterLab's
        return args.func(args)  # JupyterLab replaces this process and has its own logs
    if unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    if sys.stdout is None:  # started with file descriptor 1 closed (`>&-`)
        _error(args.command, "standard output is closed; nothing to write the output to")
        return EXIT_OUTPUT
    try:
        status = args.func(args)
        _flush()
        return status
    except KeyboardInterrupt:  # before anything could move, or in a command that holds nothing
        _error(args.command, "interrupted")
        return EXIT_INTERRUPTED
    except _CommandError as exc:
        _error(args.command, str(exc))
        return exc.status
    except _StdoutFailed as failed:
        return _stdout_failed(args.command, failed)
