"""One interface to the arm for experiment code: the model, the emulator and the robot answer the same calls.

As TCLab's ``TCLab`` and ``TCLabModel`` share ``T1``, ``Q1()`` and ``close()``, every
arm here has ``T1``, ``source``, ``limiter``, ``counters``, ``start_position``,
``start()``, ``step(correction, vision_age) -> Cycle``, ``stop()``, ``rearm()`` and
``close()``, and is a context manager whose every way out ramps the corrections to
zero within the limits and stops (``close()`` also releases the port). Three kinds:

- :class:`ModelArm`: the low-level model of :mod:`labkit.models` on six axes, no link
  (``source = "simulation"``);
- :class:`~labkit.alter.driver.AlterDriver` over
  :class:`~labkit.alter.driver.InProcessLink`: the emulated controller, bytes and all
  (``"emulator"``);
- :class:`~labkit.alter.driver.AlterDriver` over
  :class:`~labkit.alter.serial_link.SerialLink`: the robot (``"robot"``), or the
  emulator in real time (``"emulator"``: the emulator says so in its answer to START).

:func:`open_arm` makes any of them from one argument, so an experiment switches to the
robot by changing one constructor. What they share is written once, in :class:`ArmBase`.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from dataclasses import dataclass

import numpy as np

from labkit import _checks, params
from labkit.alter import PORT_VARIABLE
from labkit.alter.limits import ACCEL, REJECTED, SPEED, STALE, STOPPING, WORKSPACE, Limiter, Limits, _requested
from labkit.models import AlterLowLevel

__all__ = ["AlterFault", "Cycle", "ArmBase", "ModelArm", "open_arm", "deferred_interrupts", "MISSED", "OVERRUN", "LINK_FAILED", "REFUSED", "FLAG_NAMES",
           "MAX_STOP_TICKS", "PORT_VARIABLE"]

#: Flag of a :class:`Cycle` whose correction was not acknowledged within its tick (the
#: limiter's flags use the lower bits).
MISSED = 64
#: Flag of a :class:`Cycle` whose tick began late (the computer was busy).
OVERRUN = 128
#: Flag of a :class:`Cycle` whose correction was sent and then the link failed.
LINK_FAILED = 256
#: Flag of a :class:`Cycle` in which the controller refused a correction as a motion the
#: arm cannot make (beyond a joint limit, near the wrist singularity, out of reach): it
#: was not applied, and a controlled stop began.
REFUSED = 512
#: Each flag of a :class:`Cycle` in words: the limiter's (:mod:`labkit.alter.limits`) and the arm's.
FLAG_NAMES = {REJECTED: "rejected", STALE: "stale vision", STOPPING: "stopping", SPEED: "speed-limited",
              ACCEL: "accel-limited", WORKSPACE: "workspace",
              MISSED: "not acknowledged", OVERRUN: "a late tick", LINK_FAILED: "link failed",
              REFUSED: "refused by the controller"}

#: Ticks a controlled stop may take: enough to ramp any correction the limits allow.
MAX_STOP_TICKS = 10_000



@contextlib.contextmanager
def deferred_interrupts():
    """Hold Ctrl-C and SIGTERM until the block ends, then act on them as they would have.

    A cycle is sent, answered and recorded as a whole, and a stop's ramp runs to its
    end: an interrupt is taken between cycles, never inside one. Outside the main
    thread, where Python delivers no signals, it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    held = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(signum)
        if callable(handler):  # a Python handler (KeyboardInterrupt's, a CLI's): hold it
            held[signum] = handler
            signal.signal(signum, lambda s, frame: pending.append((s, frame)))
    try:
        yield
    finally:
        for signum, handler in held.items():
            signal.signal(signum, handler)
        for signum, frame in pending[:1]:
            held[signum](signum, frame)


class AlterFault(RuntimeError):
    """The link or the controller failed: the arm stopped sending and needs :meth:`ArmBase.rearm`."""


@dataclass(frozen=True)
class Cycle:
    """One T1 cycle of an arm.

    Attributes
    ----------
    seq : int
        The cycle's number, rising by one from the start (a driver sends it mod 256).
    t : float
        When the correction was sent, s, on the arm's clock (on a real-time link, the
        moment it left, on the T1 grid).
    requested : ndarray, shape (6,)
        What the controller asked for (NaN where it was not a number).
    sent : ndarray, shape (6,)
        What was sent, after the limits, m (rad) per tick.
    flags : int
        The limiter's flags, :data:`MISSED`, :data:`OVERRUN`, :data:`LINK_FAILED` and
        :data:`REFUSED`.
    position : ndarray, shape (6,)
        The position last acknowledged (at the start, before the first
        acknowledgement), m and rad.
    """

    seq: int
    t: float
    requested: np.ndarray
    sent: np.ndarray
    flags: int
    position: np.ndarray


class ArmBase:
    """What every arm shares; a kind implements ``_enter``, ``_leave``, ``_cycle`` and ``now``.

    Parameters
    ----------
    limits : Limits, optional
        What may be sent (default :class:`~labkit.alter.limits.Limits`).
    T1 : float
        The cycle, s.

    Attributes
    ----------
    limiter : Limiter
        Applies the limits to every correction before it is sent.
    counters : dict
        What went wrong, by kind (all zero for a model).
    fault : str or None
        Why the arm stopped, when it did.
    running : bool
        Started and not stopped.
    observers : list of callable
        Each is called with every :class:`Cycle` the arm runs, the stop's ramp
        included (a recorder, a live plot).
    stopped_cleanly : bool or None
        After :meth:`stop`: whether the ramp reached rest and the controller confirmed
        it left (None before any stop). False means the controller may still hold the
        last correction, or still be in ALTER: look at it before anything else.
    start_position : ndarray, shape (6,)
        Where the arm was at the start, m and rad (NaN before).

    Raises
    ------
    TypeError, ValueError
        For bad limits or ``T1``.
    """

    source = "simulation"

    def __init__(self, limits=None, T1: float = params.T1):
        self.T1 = _checks.number("T1", T1, minimum=0.0, strict=True, unit="s")
        self.limiter = Limiter(Limits() if limits is None else limits, self.T1)
        self.counters: dict = {}
        self.fault: str | None = None
        self.running = False
        self.start_position = np.full(6, np.nan)
        self._position = np.full(6, np.nan)
        self._count = 0
        self.observers: list = []  # called with every Cycle, the stop's ramp included
        self.stopped_cleanly: bool | None = None
        self._observer_errors: list = []

    @property
    def limits(self) -> Limits:
        """What may be sent."""
        return self.limiter.limits

    def start(self) -> None:
        """Start taking corrections.

        Raises
        ------
        AlterFault
            If the arm is in a fault or held by a controlled stop or the workspace latch
            (:meth:`rearm` first), or the controller does not answer.
        """
        if self.fault is not None:
            raise AlterFault(f"the arm is in a fault ({self.fault}); rearm() first")
        if self.limiter.stopping or self.limiter.latched:
            raise AlterFault(f"the arm is held ({self.limiter.reason}); rearm() first")
        self.stopped_cleanly = None
        with deferred_interrupts():  # in ALTER and running, or neither
            self._enter()
            self.start_position = self._position.copy()
            self.running = True

    def stop(self) -> None:
        """Ramp the corrections to zero within the limits, then stop (a second call does nothing).

        A correction is an increment per tick, and a tick without one adds nothing: the
        ramp ends once the last correction sent is within one step of the acceleration
        limit of zero, and the zero itself is not sent.
        """
        if not self.running:
            return
        with deferred_interrupts():  # a second Ctrl-C does not cut the ramp short
            asked = not self.limiter.stopping and not self.limiter.latched
            self.limiter.begin_stop("stop() was called")
            ramped = False
            try:
                for _ in range(MAX_STOP_TICKS):
                    if self.fault is not None:
                        break
                    if self.limiter.at_rest():
                        ramped = True
                        break
                    self.step(np.zeros(6), 0.0)
            except AlterFault:
                pass  # the link failed while ramping: nothing more can be sent
            finally:
                self.limiter.halted()
                try:
                    left = self._leave()
                finally:
                    self.running = False
            self.stopped_cleanly = bool(ramped and left and self.fault is None)
            if asked and self.stopped_cleanly:
                self.limiter.rearm()  # a stop asked for and done holds nothing: start() may follow

    def rearm(self) -> None:
        """Clear a fault or a controlled stop once the arm is at rest; :meth:`start` again after it.

        Raises
        ------
        ValueError
            If the last correction sent was not zero and no fault has stopped the sending.
        """
        if self.fault is not None:
            self.limiter.halted()  # nothing has been sent since the fault
        self.fault = None
        self.limiter.rearm()
        self._rearmed()

    def _rearmed(self) -> None:
        """What a kind clears besides the limiter's latch (nothing, for a model)."""

    def close(self) -> None:
        """Stop, and release what the arm holds."""
        self.stop()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()  # what the arm holds stays open: it may be started again

    def step(self, correction, vision_age: float = 0.0) -> Cycle:
        """One T1 cycle: limit ``correction``, send it, let the tick pass, take the answer.

        Parameters
        ----------
        correction : sequence of six float
            What the controller asks for this tick, m (rad) per tick; anything that is
            not six finite numbers is rejected and a zero correction sent instead.
        vision_age : float
            Age of the measurement it was computed from, s (see the watchdog of
            :class:`~labkit.alter.limits.Limits`).

        Returns
        -------
        Cycle

        Raises
        ------
        AlterFault
            If the arm is not running or in a fault (nothing is sent then).
        TypeError, ValueError
            For a bad ``vision_age``.
        """
        if self.fault is not None:
            raise AlterFault(f"the arm is in a fault ({self.fault}); rearm() and start() first")
        if not self.running:
            raise AlterFault("the arm is not running: start() first (or use it as a context manager)")
        with deferred_interrupts():  # sent, answered and recorded as a whole
            limited = self.limiter.limit(correction, vision_age)
            requested = _requested(correction)
            requested = np.full(6, np.nan) if requested is None else requested
            try:
                count, t, flags = self._cycle(limited.correction)
            except AlterFault as exc:
                if getattr(exc, "cycle", None) is not None:  # it was sent: the record says so
                    count, t, flags = exc.cycle
                    self._observe(Cycle(count, t, requested, limited.correction, limited.flags | flags,
                                        self._position.copy()))
                raise
            cycle = Cycle(count, t, requested, limited.correction, limited.flags | flags, self._position.copy())
            self._observe(cycle)
        return cycle

    def _observe(self, cycle: Cycle) -> None:
        """Hand ``cycle`` to every observer; while stopping, one that fails does not cut the ramp short."""
        for observer in self.observers:
            if not self.limiter.stopping:
                observer(cycle)
                continue
            try:
                observer(cycle)
            except Exception:  # a full disk, say: the ramp goes on, the error is kept for after it
                self._observer_errors.append(observer)

    def now(self) -> float:  # pragma: no cover - every kind has its own clock
        """The arm's clock, s."""
        raise NotImplementedError

    def _enter(self) -> None:  # pragma: no cover
        raise NotImplementedError

    def _leave(self) -> bool:  # pragma: no cover
        """Leave; whether the far end confirmed it."""
        raise NotImplementedError

    def _cycle(self, u: np.ndarray) -> tuple[int, float, int]:  # pragma: no cover
        """Send ``u`` for one tick; return the cycle's number, when ``u`` was sent and the flags."""
        raise NotImplementedError


class ModelArm(ArmBase):
    """The low-level model on six axes, behind the arm interface (no link, no faults).

    Each tick adds the limited correction to the destination and moves every axis
    through the exact model of :class:`labkit.models.AlterLowLevel`; the position it
    reports is the one the emulator would acknowledge without noise or quantum.

    Parameters
    ----------
    low_level : AlterLowLevel, optional
        The chain of every axis (default: the paper's).
    limits : Limits, optional
        What may be sent.

    Raises
    ------
    TypeError, ValueError
        For a bad ``low_level`` or bad limits.
    """

    def __init__(self, low_level=None, *, limits=None):
        low_level = AlterLowLevel() if low_level is None else low_level
        if not isinstance(low_level, AlterLowLevel):
            raise TypeError(f"low_level must be a labkit.models.AlterLowLevel, got {type(low_level).__name__}")
        super().__init__(limits, low_level.T1)
        self.low_level = low_level
        self._A, self._B, self._C, _ = low_level.matrices
        self._X = np.zeros((self._A.shape[0], 6))
        self._position = self._C @ self._X
        self.counters = dict(sent=0)

    def now(self) -> float:
        """The virtual clock, s: ticks so far times T1."""
        return self._count * self.T1

    def _enter(self) -> None:
        self._position = self._C @ self._X

    def _leave(self) -> bool:
        return True

    def _cycle(self, u):
        t = self.now()
        self._X = self._A @ self._X + np.outer(self._B, u)
        self._position = self._C @ self._X
        self._count += 1
        self.counters["sent"] += 1
        return self._count, t, 0


def open_arm(port: str | None = None, *, model: bool = False, emulator=None, arm=None, limits=None,
             T1: float = params.T1, max_missed: int = 5, baudrate: int = 230_400):
    """The arm an experiment runs on, from one argument.

    Parameters
    ----------
    port : str, optional
        A pyserial URL or device path of the robot's controller (or of ``python -m
        labkit emulate``). Default: the emulator in-process. The robot is never
        reached unless a port is given: code that takes it from the environment
        reads :data:`PORT_VARIABLE` itself, and says so.
    model : bool
        The low-level model itself (:class:`ModelArm`), no link at all.
    emulator : labkit.alter.emulator.Emulator, optional
        The in-process emulator to use (default: one with the paper's parameters).
    arm : labkit.kinematics.Puma560, optional
        The arm behind the default emulator's axes (``Emulator(arm=arm)``: its
        world-mode axes, corrections it cannot take refused). Without a port only.
    limits : Limits, optional
        What may be sent.
    T1 : float
        The cycle, s (a real port only; the emulator and the model have their own).
    max_missed : int
        A driver's acknowledgements missing in a row that start a controlled stop.
    baudrate : int
        A real serial line's rate, bit/s (see :class:`~labkit.alter.serial_link.SerialLink`).

    Returns
    -------
    ArmBase
        Not started: use it in a ``with`` block.

    Raises
    ------
    TypeError, ValueError
        For arguments of the wrong type or value, ``model`` with a port, or ``arm``
        with a port, an emulator or the model.
    OSError
        If the port cannot be opened.
    """
    from labkit.alter.driver import AlterDriver, InProcessLink
    from labkit.alter.emulator import Emulator

    model = _checks.flag("model", model)
    if model:
        if port is not None or emulator is not None or arm is not None:
            raise ValueError("model=True runs the model itself: give no port, no emulator and no arm")
        return ModelArm(limits=limits)
    if arm is not None and (port is not None or emulator is not None):
        # a port's controller has its own arm, and a given emulator was made with its own
        raise ValueError(f"arm is the default emulator's: got {type(arm).__name__} with "
                         f"{'a port' if port is not None else 'an emulator'} (give the emulator arm= itself)")
    if port is None:
        return AlterDriver(InProcessLink(Emulator(arm=arm) if emulator is None else emulator), limits=limits,
                           max_missed=max_missed)
    if emulator is not None:
        raise ValueError("give either a port or an in-process emulator, not both")
    from labkit.alter.serial_link import SerialLink

    link = SerialLink(port, T1, baudrate=baudrate)
    try:
        return AlterDriver(link, limits=limits, T1=T1, max_missed=max_missed)
    except (TypeError, ValueError):
        link.close()  # a bad option of the driver: the port is not left open
        raise
