"""The commands ``python -m labkit emulate`` and ``python -m labkit run`` (the ALTER link's side of the CLI).

``emulate`` serves the emulator in real time on a pty (its path is printed) or a TCP
port on localhost, until Ctrl-C. ``run`` runs the 1-DOF visual loop of
:func:`labkit.experiment.visual_loop` through :class:`~labkit.alter.driver.AlterDriver`:
against the in-process emulator on a virtual clock by default, against it in real
time on a pty with ``--realtime``, or against the robot (or an ``emulate``) at
``--port``. Its vision measures on frames (``--camera``: rendered by default, a folder
of images or a camera, :mod:`labkit.loop_vision`) or is emulated. It prints the limits
before anything moves, a progress line while it runs and a summary at the end, and
writes a recording with ``--out``.

Both write their results on standard output through the ``out`` function they are
given; a problem with what the user asked for raises :class:`ValueError`, which the
command line reports in one line.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import threading
import time

import numpy as np

__all__ = ["add_emulate", "add_run", "emulate", "run", "describe_limits", "Progress"]

from labkit import _checks  # noqa: E402
from labkit.alter import PORT_VARIABLE  # noqa: E402


#: ``run``'s options that configure the emulator, and their defaults (from the parser).
_EMULATOR_OPTIONS = ("faults", "stall", "restart", "noise", "quantum", "true_spread", "seed", "arm")
_DEFAULTS = dict(faults=0.0, stall=0.0, restart=0.0, noise=0.0, quantum=0.0, true_spread=0.0, seed=0, arm=None)


def add_faults(p) -> None:
    """The emulator's fault options, shared by ``emulate`` and ``run``."""
    p.add_argument("--faults", type=float, default=0.0, metavar="RATE",
                   help="drop, duplicate, corrupt and delay rate of the emulator's answers, each 0..1 (default 0)")
    p.add_argument("--stall", type=float, default=0.0, metavar="RATE",
                   help="rate per cycle of a 10-cycle stall of the emulator (default 0)")
    p.add_argument("--restart", type=float, default=0.0, metavar="RATE",
                   help="rate per cycle of a restart of the emulator (default 0)")
    p.add_argument("--noise", type=float, default=0.0, metavar="M",
                   help="standard deviation of the emulator's reported position, m (default 0)")
    p.add_argument("--quantum", type=float, default=0.0, metavar="M",
                   help="encoder resolution of the reported position, m (default 0: exact)")
    p.add_argument("--true-spread", type=float, default=0.0, metavar="F",
                   help="the emulated arm's delay and time constants drawn within ±F of the paper's (default 0)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the emulator's faults, noise and true parameters (default 0)")
    p.add_argument("--arm", choices=("puma560",), default=None,
                   help="the arm behind the emulator's axes, from its ready configuration: corrections it cannot "
                        "take are refused (default: six independent axes)")


def add_emulate(sub, func) -> None:
    """Register ``emulate`` on the CLI's subparsers.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The CLI's subparsers.
    func : callable
        What runs the command, given the parsed options.

    Raises
    ------
    argparse.ArgumentError
        If ``emulate`` is registered twice.
    """
    p = sub.add_parser("emulate", help="serve the emulated robot controller in real time on a pty or a TCP port",
                       description="Serve the emulator of the VAL-II controller in ALTER mode in real time: on a "
                                   "pty (its device path is printed) or, with --tcp, on a TCP port of localhost. "
                                   "Its data are emulator data, never robot data. Ctrl-C stops it.")
    p.add_argument("--tcp", action="store_true", help="serve on TCP instead of a pty")
    p.add_argument("--host", default="127.0.0.1", help="TCP address to listen on (default 127.0.0.1: this machine)")
    p.add_argument("--port", type=int, default=0, help="TCP port (default: any free one)")
    p.add_argument("--jitter", type=float, default=0.0, metavar="S",
                   help="largest extra latency of the answers, s (default 0)")
    p.add_argument("--disconnect", type=float, default=0.0, metavar="RATE",
                   help="rate per cycle at which the connection is cut (default 0)")
    p.add_argument("--cycles", type=int, default=None, help="stop after this many cycles (default: run until Ctrl-C)")
    p.add_argument("--lifeline", action="store_true",
                   help="stop when standard input closes (for a process that starts it and may die)")
    add_faults(p)
    p.set_defaults(func=func)


def add_run(sub, func) -> None:
    """Register ``run`` on the CLI's subparsers.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The CLI's subparsers.
    func : callable
        What runs the command, given the parsed options.

    Raises
    ------
    argparse.ArgumentError
        If ``run`` is registered twice.
    """
    p = sub.add_parser("run", help="run a closed-loop step experiment through the ALTER driver",
                       description="Run the 1-DOF visual loop (Fig. 3) through the ALTER driver: on the in-process "
                                   "emulator by default (virtual clock), on it in real time with --realtime, or on "
                                   "the controller at --port. The limits are printed before anything moves.")
    p.add_argument("--controller", choices=("p", "pid"), default="p", help="the visual-level controller (default p)")
    p.add_argument("--gain", type=float, default=0.04, help="proportional gain K, (m/tick)/m (default 0.04)")
    p.add_argument("--ki", type=float, default=0.0, help="pid: integral gain (default 0)")
    p.add_argument("--kd", type=float, default=0.0, help="pid: derivative gain (default 0)")
    p.add_argument("--n", type=int, default=5, help="T2/T1, 3..9 (default 5)")
    p.add_argument("--step", type=float, default=0.01, help="the object's step, m (default 0.01)")
    p.add_argument("--ramp", type=float, default=0.0, metavar="M/S",
                   help="the object also moves at this speed from t = 0, m/s (default 0; --step 0 for a ramp alone)")
    p.add_argument("--lens-ratio", type=float, default=1.0, metavar="R",
                   help="K_l/K̂_l, the lens gain over the vision's estimate of it, 0.25..4 (default 1: exact)")
    p.add_argument("--axis", default="x", choices=("x", "y", "z", "rx", "ry", "rz"), help="the axis (default x)")
    p.add_argument("--cycles", type=int, default=500, help="T1 cycles to run (default 500: 14 s)")
    p.add_argument("--port", default=None,
                   help="pyserial URL or device of the controller (default: $LABKIT_PORT, else the emulator)")
    p.add_argument("--realtime", action="store_true",
                   help="without --port: run the emulator in real time on a pty and the driver on the T1 clock")
    p.add_argument("--out", default=None, metavar="FILE", help="write the recording to FILE (never overwritten)")
    p.add_argument("--baud", type=int, default=230_400, metavar="BIT/S",
                   help="a serial line's baud rate (default 230400; a cycle's frames need 116429 at least)")
    p.add_argument("--limits", choices=("default", "first-session"), default="default",
                   help="the PC side's limits: the driver's defaults (a ±0.5 m box, 0.5 m/s) or "
                        "labkit.alter.limits.FIRST_SESSION (±20 mm, 50 mm/s) for a first run on a robot")
    p.add_argument("--max-missed", type=int, default=5, metavar="K",
                   help="acknowledgements missing in a row that start a controlled stop (default 5)")
    p.add_argument("--camera", default=None, metavar="SOURCE",
                   help="where the vision measures: render (synthetic images of a spot), a folder of images, "
                        "camera:N or a URL (a camera: real time only), or emulated (from the acknowledged "
                        "position); default $LABKIT_CAMERA, else render on x and y and emulated on the others")
    add_faults(p)
    p.set_defaults(func=func)


def _faults(args):
    from labkit.alter.emulator import Faults

    rate = args.faults
    return Faults(drop=rate, duplicate=rate, corrupt=rate, delay=rate, stall=args.stall, restart=args.restart)


def _emulator(args):
    from labkit.alter.emulator import Emulator, true_low_level

    rng = np.random.default_rng(args.seed)
    low = true_low_level(rng, args.true_spread) if args.true_spread else None
    arm = None
    if args.arm == "puma560":
        from labkit.kinematics import Puma560

        arm = Puma560()
    return Emulator(low, faults=_faults(args), noise=args.noise, quantum=args.quantum, rng=rng, arm=arm)


def emulate(args, out) -> int:
    """``python -m labkit emulate``: serve until Ctrl-C (or ``--cycles``).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    out : callable
        Writes one line of output.

    Returns
    -------
    int
        0.

    Raises
    ------
    ValueError
        For an option out of range, or a port that cannot be bound.
    """
    from labkit.alter.server import EmulatorServer

    try:
        server = EmulatorServer(_emulator(args), transport="tcp" if args.tcp else "pty", host=args.host,
                                port=args.port, jitter=args.jitter, disconnect=args.disconnect,
                                rng=np.random.default_rng(args.seed + 1), announce=_announce)
    except OSError as exc:
        raise ValueError(f"cannot serve: {exc.strerror or exc}") from None
    out(server.url)
    print(f"emulator of the VAL-II controller (emulator data, not a robot), T1 = {server.T1 * 1e3:g} ms, "
          f"at {server.url}; Ctrl-C stops it", file=sys.stderr, flush=True)
    sys.stdout.flush()
    if args.lifeline:
        _lifeline(server)
    try:
        with _terminate_as_interrupt():
            server.serve(args.cycles)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        e = server.emulator
        print(f"served {server.cycles} cycles: {len(e.applied)} corrections applied, {len(e.refused)} refused by "
              f"the arm, {e.restarts} restarts, "
              f"{server.disconnects} disconnects, {server.overruns} late cycles", file=sys.stderr, flush=True)
    return 0


def _announce(url: str) -> None:
    """A cut pty was replaced: its path, for the user to reconnect to."""
    print(f"the connection was cut; now at {url}", file=sys.stderr, flush=True)


def describe_limits(limits) -> list[str]:
    """The limits, as lines a person reads before anything moves.

    Parameters
    ----------
    limits : labkit.alter.limits.Limits
        What may be sent.

    Returns
    -------
    list of str

    Raises
    ------
    TypeError
        If ``limits`` is not :class:`~labkit.alter.limits.Limits`.
    """
    from labkit.alter.limits import Limits
    from labkit.alter.protocol import AXES

    _checks.instance("limits", limits, Limits, "a labkit.alter.limits.Limits")

    def axes(values, scale, unit_t, unit_r):
        v = np.asarray(values, dtype=float)
        return f"{_same(scale * v[:3])} {unit_t} (x, y, z), {_same(v[3:])} {unit_r} (rx, ry, rz)"

    scale = (1000.0,) * 3 + (1.0,) * 3
    box = ", ".join(f"{a} {k * lo:+.4g}..{k * hi:+.4g} {'mm' if k > 1 else 'rad'}"
                    for a, k, lo, hi in zip(AXES, scale, limits.lower, limits.upper))
    return [
        "limits, enforced before anything is sent:",
        f"  speed         {axes(limits.max_speed, 1000.0, 'mm/s', 'rad/s')}",
        f"  acceleration  {axes(limits.max_accel, 1.0, 'm/s²', 'rad/s²')}",
        f"  workspace     {box} (from the start; latching)",
        f"  vision age    zero correction after {limits.stale_after:g} s, controlled stop after "
        f"{limits.stop_after:g} s",
        f"  rejected      anything not six finite numbers, or over {limits.absurd:g} times the speed limit",
    ]


def _same(v) -> str:
    return f"{v[0]:.4g}" if np.all(v == v[0]) else "/".join(f"{x:.4g}" for x in v)


class Progress:
    """A progress line on standard error: rewritten in place on a terminal, every quarter otherwise.

    Parameters
    ----------
    label : str
        What is running.
    stream : file, optional
        Where to write (default standard error).

    Raises
    ------
    TypeError
        If ``label`` is not a string.
    """

    def __init__(self, label: str, stream=None):
        self.label = _checks.text("label", label)
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = -1.0
        self._quarter = -1
        self._t0 = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        quarter = 4 * done // total
        if self.tty and (now - self._last >= 0.2 or done == total):
            self._last = now
            end = "\n" if done == total else ""
            print(f"\r{self.label}: {done}/{total} cycles ({100 * done // total}%), {now - self._t0:.1f} s",
                  end=end, file=self.stream, flush=True)
        elif not self.tty and quarter > self._quarter:
            self._quarter = quarter
            print(f"{self.label}: {done}/{total} cycles ({100 * done // total}%)", file=self.stream, flush=True)


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM stops the run as Ctrl-C does (ramp, leave ALTER, close the recording), not at once."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: signals cannot be handled there
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _lifeline(server) -> None:
    """Close ``server`` when standard input reaches its end: the process that started it has gone."""
    def watch():
        try:  # os.read, not sys.stdin: a buffered reader's lock would stop the interpreter's exit
            while os.read(0, 4096):
                pass
        except OSError:
            pass
        server.close()

    threading.Thread(target=watch, name="labkit-emulate-lifeline", daemon=True).start()


def _controller(args, T2: float):
    from labkit.controllers import PID, proportional

    if not math.isfinite(args.gain):
        raise ValueError(f"--gain must be a finite number, got {args.gain}")
    if args.controller == "p":
        return proportional(args.gain, T2), {"controller": "p", "gain": args.gain}
    return PID(args.gain, args.ki, args.kd, dt=T2), {"controller": "pid", "gain": args.gain, "ki": args.ki,
                                                      "kd": args.kd}


def run(args, out) -> int:
    """``python -m labkit run``: one closed-loop experiment through the driver.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    out : callable
        Writes one line of output.

    Returns
    -------
    int
        0 when the run ended as asked, 4 when the arm faulted (the recording holds
        every cycle up to then), 130 on Ctrl-C (ramped to zero, out of ALTER).

    Raises
    ------
    ValueError
        For an option out of range, a recording that exists, or a port that cannot
        be opened.
    """
    from labkit import params
    from labkit.alter.arm import AlterFault
    from labkit.experiment import visual_loop
    from labkit.sim import DEFAULT_LENS_GAIN

    n, controller, meta, port = _checked_run(args)
    arm, server = _open_run(args, port, meta)
    frames = _open_frames(args, arm, server)  # before anything moves
    where = getattr(getattr(arm, "link", None), "url", None) or "the in-process emulator (virtual clock)"
    if port is None and args.arm:
        where += f", with the {args.arm} arm's kinematics behind its axes"
    out(f"arm: {where}" + (f" (from ${PORT_VARIABLE})" if port and not args.port else ""))
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:  # a shell's background job: Ctrl-C never arrives
        out(f"note: this process ignores Ctrl-C (started in the background?); stop the run with "
            f"`kill {os.getpid()}` (SIGTERM), which ramps to zero as Ctrl-C does")
    for line in describe_limits(arm.limits):
        out(line)
    synthetic = " (synthetic images)" if getattr(frames, "kind", "") == "renderer" else ""
    out("vision: " + ("emulated from the acknowledged position" if frames is None else
                      f"{frames.kind} frames, {frames!r}{synthetic}"))
    out(f"experiment: {meta['controller']} gain {args.gain:g}, n = {n} (T2 = {n * params.T1 * 1e3:g} ms), "
        f"step {args.step:g} m" + (f" and ramp {args.ramp:g} m/s" if args.ramp else "") + f" on {args.axis}, "
        f"{args.cycles} cycles" + (f", K_l/K̂_l = {args.lens_ratio:g}" if args.lens_ratio != 1 else ""))
    sys.stdout.flush()
    status, loop = 0, None
    try:
        with _terminate_as_interrupt():
            loop = visual_loop(arm, _object(args), controller, n, args.cycles, axis=args.axis, out=args.out,
                               meta=meta, progress=Progress("run"), frames=frames,
                               lens_gain_estimate=DEFAULT_LENS_GAIN / args.lens_ratio)
    except KeyboardInterrupt:
        status = 130
    except AlterFault as exc:
        out(f"stopped on a fault: {exc}")
        status = 4
    finally:
        try:
            arm.close()
        finally:
            if frames is not None:
                frames.close()
            if server is not None:
                server.stop()
    return _summary(args, arm, loop, status, out)


def _checked_run(args):
    """``run``'s options, checked before anything is opened, each error naming its flag."""
    from labkit import params
    from labkit.models import check_n

    def flag(name, check):
        try:
            return check()
        except (TypeError, ValueError) as exc:
            raise ValueError(f"--{name}: {exc}") from None

    n = flag("n", lambda: check_n(args.n))
    flag("cycles", lambda: _checks.integer("cycles", args.cycles, minimum=1))
    flag("max-missed", lambda: _checks.integer("max_missed", args.max_missed, minimum=1))
    flag("step", lambda: _checks.number("step", args.step, minimum=-1.0, maximum=1.0, unit="m"))
    flag("ramp", lambda: _checks.number("ramp", args.ramp, minimum=-1.0, maximum=1.0, unit="m/s"))
    flag("lens-ratio", lambda: _checks.number("lens_ratio", args.lens_ratio, minimum=0.25, maximum=4.0))
    controller, meta = flag("gain", lambda: _controller(args, n * params.T1))
    port = args.port or os.environ.get(PORT_VARIABLE) or None
    if port is None:
        flag("faults", lambda: _faults(args))
        flag("seed", lambda: _checks.integer("seed", args.seed, minimum=0))
        flag("true-spread", lambda: _emulator(args))
    else:
        source = "--port" if args.port else f"${PORT_VARIABLE} ({port})"
        given = [f"--{k.replace('_', '-')}" for k in _EMULATOR_OPTIONS if getattr(args, k) != _DEFAULTS[k]]
        if args.realtime:
            given.insert(0, "--realtime")
        if given:
            raise ValueError(f"{', '.join(given)} set the emulator, and {source} names a port: the robot, or an "
                             "emulator that has its own options; give one or the other")
    if args.out is not None:
        _check_out(args.out)
    args.camera = flag("camera", lambda: _camera(args, port))
    meta.update(step=args.step, ramp=args.ramp, cycles=args.cycles, seed=args.seed)
    return n, controller, meta, port


def _object(args):
    """The object's motion: the step, and from t = 0 the ramp on top (exact at every tick of the run)."""
    from labkit import params

    if not args.ramp:
        return args.step
    end = (args.cycles + 1) * params.T1
    return np.array([0.0, end]), args.step + args.ramp * np.array([0.0, end])


def _open_run(args, port, meta):
    """The arm ``run`` runs on, and the emulator's process when it starts one."""
    from labkit.alter.arm import open_arm
    from labkit.alter.driver import AlterDriver
    from labkit.alter.serial_link import SerialLink
    from labkit.alter.server import EmulatorProcess

    from labkit.alter.limits import FIRST_SESSION

    server = None
    limits = FIRST_SESSION if args.limits == "first-session" else None
    try:
        if port is None:  # the emulator, configured here: its configuration goes into the recording
            emulator = _emulator(args)
            meta["emulator"] = emulator.describe()
            if args.realtime:
                server = EmulatorProcess(*_emulator_options(args))
                return AlterDriver(SerialLink(server.url), limits=limits, max_missed=args.max_missed), server
            return open_arm(emulator=emulator, limits=limits, max_missed=args.max_missed), None
        return open_arm(port, limits=limits, max_missed=args.max_missed, baudrate=args.baud), None
    except (OSError, ValueError) as exc:
        if server is not None:
            server.stop()
        raise ValueError(f"cannot open the link: {getattr(exc, 'strerror', None) or exc}") from None


def _camera(args, port) -> str:
    """``--camera``, checked: a source the loop can measure on this axis, a camera only in real time."""
    from labkit.vision.frames import CAMERA_VARIABLE, parse_source

    spec = args.camera or os.environ.get(CAMERA_VARIABLE) or ("render" if args.axis in ("x", "y") else "emulated")
    if spec == "emulated":
        return spec
    if args.axis not in ("x", "y"):
        raise ValueError(f"frames measure x and y only (a spot's image moves along u and v), got --axis "
                         f"{args.axis}: give --camera emulated")
    if parse_source(spec)[0] == "camera" and port is None and not args.realtime:
        raise ValueError(f"{spec} is a camera, which runs in real time: add --realtime (or --port)")
    return spec


def _open_frames(args, arm, server):
    """The frame source of ``--camera`` (None: the emulated vision); the arm closed if it cannot be opened."""
    from labkit.loop_vision import loop_frames

    if args.camera == "emulated":
        return None
    try:
        return loop_frames(args.camera, arm, axis=args.axis)
    except (OSError, ValueError) as exc:  # FrameError is an OSError: no frames, no camera
        arm.close()
        if server is not None:
            server.stop()
        raise ValueError(f"--camera: {exc}") from None


def _summary(args, arm, loop, status, out) -> int:
    """What the run did, the counters, and the exit status (4 when the stop was not clean)."""
    if status == 130:
        if arm.stopped_cleanly:
            out("interrupted: the corrections were ramped to zero and the controller left ALTER")
        else:
            out("interrupted, and the stop was not clean: " + _unclean(arm))
            status = 4
    elif status == 0 and arm.stopped_cleanly is False:
        out("the stop was not clean: " + _unclean(arm))
        status = 4
    if loop is not None:
        out(f"source: {loop.source}; final position {loop.x_c[-1] * 1e3:.3f} mm on {args.axis} "
            f"(step {args.step * 1e3:g} mm)")
        if loop.stopped_at is not None:
            k = loop.stopped_at
            out(f"controlled stop from cycle {k} (t = {loop.t[k]:.2f} s): {loop.stop_reason}")
        from labkit.alter.arm import FLAG_NAMES
        from labkit.alter.limits import ACCEL, REJECTED, SPEED

        limited = [(FLAG_NAMES[bit], int(np.count_nonzero(loop.flags & bit))) for bit in (REJECTED, SPEED, ACCEL)]
        out("cycles " + ", ".join(f"{name} {count}" for name, count in limited))
        if loop.vision_source != "emulated":
            first = loop.vision_age[loop.n::loop.n]  # each measurement's age when first used
            out(f"vision: {loop.vision_source} frames, {loop.frames_missed} without a measurement; age at first use "
                f"{np.mean(first) * 1e3:.1f} ms mean, {np.max(first) * 1e3:.1f} ms max" if first.size else
                f"vision: {loop.vision_source} frames, {loop.frames_missed} without a measurement")
    out("counters: " + ", ".join(f"{k} {v}" for k, v in arm.counters.items()))
    if args.out is not None and os.path.exists(args.out):
        out(f"recording: {args.out}")
    return status


def _unclean(arm) -> str:
    why = arm.fault or "the controller did not confirm it left ALTER"
    return f"{why}; check the controller before anything else"


def _check_out(path: str) -> None:
    """``--out``, before anything moves: a new file in a folder that can be written into."""
    from labkit.recording import check_new

    try:
        check_new(path)
    except OSError as exc:
        raise ValueError(f"--out: {exc}") from None


def _emulator_options(args) -> list[str]:
    """The emulator's options of ``run``, for ``emulate`` in a process of its own."""
    return [item for k in _EMULATOR_OPTIONS if getattr(args, k) is not None  # an option left out is its default
            for item in (f"--{k.replace('_', '-')}", str(getattr(args, k)))]
