"""``python -m labkit bench alter``: the ALTER driver's T1 cycle in real time, against the emulator.

The driver's promise is a correction every T1 = 28 ms, on time, each acknowledged
within its tick. This benchmark runs it the way a lab runs the robot: the emulator of
the controller in a process of its own (``python -m labkit emulate`` on a pty, so the
two sides do not share an interpreter lock), the driver in this process through
:class:`~labkit.alter.serial_link.SerialLink`, and the closed visual loop of
:func:`labkit.experiment.visual_loop` (P control, K = 0.04, n = 5, a 10 mm step) on
top, recording every cycle. The recording is then read back with
:func:`labkit.recording.load`, and what it holds is the measurement:

* whether it holds every cycle asked for, with the cycle numbers rising by one (the
  recorder keeps up with the loop, and no cycle is lost or repeated);
* the period between the corrections' send times (p50, p99, max), the late cycles
  (flagged :data:`~labkit.alter.arm.OVERRUN` by the driver, and periods longer than
  T1 + 1 ms) and the acknowledgements missed (:data:`~labkit.alter.arm.MISSED`);
* the emulator's own late cycles, from the summary it prints when it stops;
* for reference, how late a bare 1 ms sleep of this process wakes, measured just
  before the run (about 1 % of its length, with the emulator serving): what the
  machine itself adds to the jitter, which the driver cannot take back.

The default run is 10,000 cycles, 280 s; the environment variable
``LABKIT_BENCH_ALTER_CYCLES`` sets another count (a few dozen make a quick check).
The timings depend on the machine and on what else it runs; the targets are printed as
information, as the other benchmarks' are. The data are the emulator's, never a
robot's.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import tempfile
import time

import numpy as np

from labkit import params
from labkit.bench import Measurement, benchmark

__all__ = ["CYCLES_VARIABLE", "DEFAULT_CYCLES", "LATE_MARGIN", "cycles_to_run", "alter"]

#: The environment variable that sets the number of T1 cycles to run.
CYCLES_VARIABLE = "LABKIT_BENCH_ALTER_CYCLES"
#: Cycles run when it is not set: 280 s, long enough for the rare late cycle to show.
DEFAULT_CYCLES = 10_000
#: A period longer than T1 by more than this is a late cycle, s.
LATE_MARGIN = 0.001
#: The loop run: the object's step (m), the proportional gain ((m/tick)/m) and T2/T1.
STEP, GAIN, N = 0.01, 0.04, 5
_SUMMARY = re.compile(r"served (\d+) cycles: .*?(\d+) late cycles")


def cycles_to_run() -> int:
    """The number of T1 cycles to run: :data:`CYCLES_VARIABLE`, else :data:`DEFAULT_CYCLES`.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If the variable is not a whole number from 3 (two periods after the first) up to
        :data:`labkit.sim.MAX_TICKS`.
    """
    from labkit.bench import count_setting
    from labkit.sim import MAX_TICKS

    return count_setting(CYCLES_VARIABLE, DEFAULT_CYCLES, 3, MAX_TICKS, "cycles")


def _record_checks(rec, cycles: int) -> list[Measurement]:
    """Every cycle recorded once, in order: the rows outside the stop's ramp, and the gaps in ``seq``."""
    from labkit.alter.limits import STOPPING

    flags = rec["flags"].astype(int)
    ramp = int(np.count_nonzero(flags & STOPPING))
    run = len(rec) - ramp
    gaps = int(np.count_nonzero(np.diff(rec["seq"]) != 1))
    return [
        Measurement("recorded cycles (rows outside the stop's ramp)", run, "cycles", f"== {cycles}", run == cycles),
        Measurement("  rows of the stop's ramp (flagged STOPPING)", ramp, "rows"),
        Measurement("sequence gaps (seq not rising by one, every row)", gaps, "", "== 0", gaps == 0),
    ]


def _timing(rec, T1: float) -> list[Measurement]:
    """The period between send times, the late cycles and the missed acknowledgements."""
    from labkit.alter.arm import MISSED, OVERRUN

    # The first period after START is left out: the driver lines its ticks up with the
    # emulator's cycle there, so it lasts between T1/2 and 3·T1/2 by design.
    periods = np.diff(rec["t"])[1:]
    p50, p99, worst = np.percentile(periods, 50), np.percentile(periods, 99), periods.max()
    flags = rec["flags"].astype(int)
    overrun = int(np.count_nonzero(flags & OVERRUN))
    long = int(np.count_nonzero(periods > T1 + LATE_MARGIN))
    missed = int(np.count_nonzero(flags & MISSED))
    limit = (T1 + LATE_MARGIN) * 1e3
    return [
        Measurement("cycle period p50 (send times; first after START left out)", p50 * 1e3, "ms"),
        Measurement("cycle period p99", p99 * 1e3, "ms", f"<= {limit:g} ms", bool(p99 * 1e3 <= limit)),
        Measurement("cycle period max", worst * 1e3, "ms"),
        Measurement("late cycles, flagged OVERRUN by the driver", overrun, "cycles", "0: no late cycle",
                    overrun == 0),
        Measurement(f"late cycles, period > T1 + {LATE_MARGIN * 1e3:g} ms", long, "cycles", "0: no late cycle",
                    long == 0),
        Measurement("missed acknowledgements (flagged MISSED)", missed, "cycles", "0", missed == 0),
    ]


def _sleep_reference(duration: float) -> list[Measurement]:
    """How late a bare 1 ms sleep of this process wakes: the machine's share of the jitter."""
    late = []
    end = time.monotonic() + duration
    while time.monotonic() < end:
        before = time.monotonic()
        time.sleep(0.001)
        late.append(time.monotonic() - before - 0.001)
    late = np.array(late) * 1e3
    return [
        Measurement(f"machine: a bare 1 ms sleep wakes late by, p99 ({late.size} sleeps)",
                    np.percentile(late, 99), "ms"),
        Measurement("machine: a bare 1 ms sleep wakes late by, max", late.max(), "ms"),
    ]


def _emulator_lateness(err: str) -> list[Measurement]:
    """The emulator's own late cycles, from the summary line it prints when it stops."""
    found = _SUMMARY.search(err)
    if found is None:
        return [Measurement.note("the emulator printed no summary: its own late cycles are not known")]
    served, late = int(found.group(1)), int(found.group(2))
    return [Measurement(f"emulator's own late cycles (> 1 ms), of {served} served", late, "cycles")]


@benchmark("alter")
def alter() -> list[Measurement]:
    """Run the visual loop through the driver on the emulator's pty in real time; check its recording.

    Returns
    -------
    list of Measurement

    Raises
    ------
    ValueError
        If :data:`CYCLES_VARIABLE` is not a usable number of cycles.
    OSError
        If the emulator does not start.
    labkit.alter.arm.AlterFault
        If the link fails during the run (the emulator is stopped all the same).
    """
    cycles = cycles_to_run()
    T1 = float(params.T1)
    # the benchmark's lines are printed when it returns: what it is about to do, now
    print(f"alter: {cycles} T1 cycles of {T1 * 1e3:g} ms against the emulator in its own process, "
          f"about {cycles * T1:.0f} s ({CYCLES_VARIABLE} sets the count)", file=sys.stderr, flush=True)
    from labkit.alter.commands import Progress
    from labkit.alter.driver import AlterDriver
    from labkit.alter.serial_link import SerialLink
    from labkit.alter.server import EmulatorProcess
    from labkit.experiment import visual_loop
    from labkit.recording import load

    folder = tempfile.mkdtemp(prefix="labkit-bench-alter-")
    proc, arm, err = None, None, ""
    try:
        proc = EmulatorProcess()
        url = proc.url
        # with the emulator serving, as during the run; about 1 % of the run's time
        machine = _sleep_reference(min(max(cycles * T1 / 100, 0.2), 5.0))
        arm = AlterDriver(SerialLink(url))
        began = time.monotonic()
        try:
            loop = visual_loop(arm, STEP, GAIN, n=N, cycles=cycles, out=os.path.join(folder, "run.txt"),
                               progress=Progress("alter (emulator)"))
        except BaseException:
            # what the emulator saw is the other half of the story
            print(f"alter: the run failed; the emulator said: {proc.stop()}", file=sys.stderr, flush=True)
            raise
        took = time.monotonic() - began
        rec = load(loop.recording)
    finally:
        try:
            if arm is not None:
                arm.close()
        finally:
            if proc is not None:
                err = proc.stop()
            shutil.rmtree(folder, ignore_errors=True)
    counters = ", ".join(f"{k} {v}" for k, v in loop.counters.items())
    return [
        Measurement.note(f"{cycles} cycles ({CYCLES_VARIABLE}) on {url} in {took:.1f} s: the driver here, "
                         f"the emulator in its own process; recording source {rec.source!r}"),
        *_record_checks(rec, cycles),
        *_timing(rec, T1),
        *_emulator_lateness(err),
        *machine,
        Measurement.note(f"driver counters: {counters}"),
    ]
