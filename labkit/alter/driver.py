"""The PC side of the ALTER link: one T1 cycle at a time, limited, counted, and always stopped.

:class:`AlterDriver` talks to the controller through a *link*: anything with
``write(bytes)``, ``read() -> bytes`` (what has arrived, without waiting), ``tick()``
(let one T1 pass) and ``close()``. :class:`InProcessLink` puts the
:class:`~labkit.alter.emulator.Emulator` at the far end on a virtual clock, so a run goes
as fast as the computer; a serial or TCP link to the robot or to the emulator in real
time has the same four methods.

Each :meth:`AlterDriver.step` passes the controller's correction through the
:class:`~labkit.alter.limits.Limiter` (nothing unlimited is ever sent), sends it with
the next sequence number, lets the tick pass and reads the answers. It counts what a
link does wrong: acknowledgements missing, late (for a correction already counted
missing), duplicated or for a correction never sent; ``max_missed`` misses in a row
start a controlled stop. A FAULT from the controller, or a controller that has left
ALTER (a restart), puts the driver in a fault that only :meth:`AlterDriver.rearm` clears.

Used as a context manager, every way out of the block (its end, an exception, Ctrl-C)
ramps the corrections to zero within the limits and leaves ALTER.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit import _checks, params
from labkit.alter import emulator as _em
from labkit.alter import protocol as p
from labkit.alter.limits import Limiter, Limits, _requested

__all__ = ["AlterFault", "Cycle", "InProcessLink", "AlterDriver", "MISSED"]

#: Flag of a :class:`Cycle` whose correction was not acknowledged within its tick (the
#: limiter's flags use the lower bits).
MISSED = 64

#: Ticks a handshake (START or STOP) may take before it counts as failed.
HANDSHAKE_TICKS = 10

#: Ticks a controlled stop may take: enough to ramp any correction the limits allow.
MAX_STOP_TICKS = 10_000


class AlterFault(RuntimeError):
    """The link or the controller failed: the driver stopped sending and needs :meth:`AlterDriver.rearm`."""


class InProcessLink:
    """The emulator at the far end of the link, on a virtual clock (one :meth:`tick` is one T1).

    Parameters
    ----------
    emulator : labkit.alter.emulator.Emulator
        The controller's side.

    Raises
    ------
    TypeError
        If ``emulator`` is not an :class:`~labkit.alter.emulator.Emulator`.
    """

    def __init__(self, emulator):
        if not isinstance(emulator, _em.Emulator):
            raise TypeError(f"emulator must be a labkit.alter.emulator.Emulator, got {type(emulator).__name__}")
        self.emulator = emulator
        self.T1 = emulator.T1
        self._out = bytearray()
        self._in = bytearray()

    def write(self, data: bytes) -> None:
        """Queue bytes for the controller (they arrive within this tick).

        Parameters
        ----------
        data : bytes
            What the PC sends.

        Raises
        ------
        TypeError
            If ``data`` is not bytes.
        """
        if not isinstance(data, (bytes, bytearray)):
            raise TypeError(f"data must be bytes, got {type(data).__name__}")
        self._out += data

    def read(self) -> bytes:
        """Everything the controller has sent and not yet been read."""
        data, self._in = bytes(self._in), bytearray()
        return data

    def tick(self) -> None:
        """One T1: the controller takes what was written and answers."""
        self._in += self.emulator.exchange(bytes(self._out))
        self._out.clear()

    def close(self) -> None:
        """Nothing to release in-process."""


@dataclass(frozen=True)
class Cycle:
    """One T1 cycle of the driver.

    Attributes
    ----------
    seq : int
        The sequence number the correction was sent with.
    requested : ndarray, shape (6,)
        What the controller asked for (NaN where it was not a number).
    sent : ndarray, shape (6,)
        What was sent, after the limits, m (rad) per tick.
    flags : int
        The limiter's flags, and :data:`MISSED`.
    position : ndarray, shape (6,)
        The position the controller last acknowledged, m and rad (NaN before the first).
    """

    seq: int
    requested: np.ndarray
    sent: np.ndarray
    flags: int
    position: np.ndarray


class AlterDriver:
    """The PC side of the link (see the module docstring).

    Parameters
    ----------
    link : object
        With ``write``, ``read``, ``tick`` and ``close`` (for example :class:`InProcessLink`).
    limits : Limits, optional
        What may be sent (default :class:`~labkit.alter.limits.Limits`).
    T1 : float
        The cycle, s (default the paper's 28 ms).
    max_missed : int
        Acknowledgements missing in a row that start a controlled stop.

    Attributes
    ----------
    counters : dict
        ``sent``, ``acked``, ``missing``, ``late``, ``duplicate``, ``unknown``, ``nak``,
        ``bad_frames``.
    fault : str or None
        Why the driver stopped, when it did.

    Raises
    ------
    TypeError
        If ``link`` lacks a method, ``limits`` is not :class:`Limits` or a number is not one.
    ValueError
        If ``T1`` or ``max_missed`` is out of range.
    """

    def __init__(self, link, *, limits=None, T1: float = params.T1, max_missed: int = 5):
        missing = [m for m in ("write", "read", "tick", "close") if not callable(getattr(link, m, None))]
        if missing:
            raise TypeError(f"link must have write, read, tick and close; {type(link).__name__} lacks {missing}")
        self.link = link
        self.T1 = _checks.number("T1", T1, minimum=0.0, strict=True, unit="s")
        self.limiter = Limiter(Limits() if limits is None else limits, self.T1)
        self.max_missed = _checks.integer("max_missed", max_missed, minimum=1)
        self.counters = dict(sent=0, acked=0, missing=0, late=0, duplicate=0, unknown=0, nak=0, bad_frames=0)
        self.fault: str | None = None
        self.running = False  # in ALTER, as far as the driver knows
        self._leaving = False
        self._parser = p.Parser()
        self._seq = 0
        self._unacked: set[int] = set()
        self._acked: list[int] = []  # the last 128 acknowledged, to tell duplicates
        self._in_a_row = 0
        self._position = np.full(6, np.nan)

    # --- handshakes ------------------------------------------------------------------
    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) % 256
        return self._seq

    def _handshake(self, message, want_state: int) -> bool:
        for _ in range(HANDSHAKE_TICKS):  # sent again every tick until answered: both are idempotent
            self.link.write(p.pack(message, self._next_seq()))
            self.link.tick()
            for reply in self._read():
                if isinstance(reply, p.Status) and reply.state == want_state:
                    return True
        return False

    def start(self) -> None:
        """Enter ALTER at T1: START, and wait for the controller's STATUS.

        Raises
        ------
        AlterFault
            If the controller does not answer within :data:`HANDSHAKE_TICKS` ticks, or
            the driver is in a fault.
        """
        if self.fault is not None:
            raise AlterFault(f"the driver is in a fault ({self.fault}); rearm() first")
        if not self._handshake(p.Start(self.T1), _em.ALTER):
            self.fault = f"no answer to START within {HANDSHAKE_TICKS} ticks"
            raise AlterFault(self.fault)
        self.running = True

    def stop(self) -> None:
        """Ramp the corrections to zero within the limits, then leave ALTER (a second call does nothing)."""
        if not self.running:
            return
        self.limiter.stopping = True
        try:
            for _ in range(MAX_STOP_TICKS):
                if self.fault is not None or not self.step(np.zeros(6), 0.0).sent.any():
                    break
        except AlterFault:
            pass  # the link failed while ramping: nothing more can be sent but the STOP
        finally:
            self._leaving = True
            self._handshake(p.Stop(), _em.IDLE)
            self.running = self._leaving = False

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
        self._in_a_row = 0

    def __enter__(self) -> "AlterDriver":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- the cycle --------------------------------------------------------------------
    def step(self, correction, vision_age: float = 0.0) -> Cycle:
        """One T1 cycle: limit ``correction``, send it, let the tick pass, read the answers.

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
            If the driver is not running or in a fault (nothing is sent then).
        TypeError, ValueError
            For a bad ``vision_age``.
        """
        if self.fault is not None:
            raise AlterFault(f"the driver is in a fault ({self.fault}); rearm() and start() first")
        if not self.running:
            raise AlterFault("the driver is not running: start() first (or use it as a context manager)")
        limited = self.limiter.limit(correction, vision_age)
        seq = self._next_seq()
        self.link.write(p.pack(p.Correction(limited.correction), seq))
        self.counters["sent"] += 1
        self._unacked.add(seq)
        self.link.tick()
        acked_now = False
        for message in self._read():
            if isinstance(message, p.Ack):
                acked_now |= self._count_ack(message, seq)
        flags = limited.flags
        if not acked_now:
            flags |= MISSED
            self.counters["missing"] += 1
            self._in_a_row += 1
            if self._in_a_row >= self.max_missed:
                self.limiter.stopping = True  # a controlled stop: only the ramp to zero is sent
        requested = _requested(correction)
        requested = np.full(6, np.nan) if requested is None else requested
        return Cycle(seq, requested, limited.correction, flags, self._position.copy())

    def _count_ack(self, ack: p.Ack, seq: int) -> bool:
        """Count one acknowledgement; True when it is this cycle's."""
        if ack.acked in self._acked:
            self.counters["duplicate"] += 1
            return False
        if ack.acked not in self._unacked:
            self.counters["unknown"] += 1
            return False
        self._unacked.discard(ack.acked)
        self._acked = (self._acked + [ack.acked])[-128:]
        self.counters["acked"] += 1
        self._position = np.asarray(ack.position, float)
        if ack.acked == seq:
            self._in_a_row = 0
            return True
        self.counters["late"] += 1
        return False

    def _read(self) -> list:
        """The messages that arrived; a FAULT or a controller out of ALTER sets the fault."""
        out = []
        bad = self._parser.bad_frames
        for frame in self._parser.feed(self.link.read()):
            try:
                message = p.unpack(frame)
            except p.ProtocolError:
                self.counters["bad_frames"] += 1
                continue
            if isinstance(message, p.Fault):
                self.fault = f"the controller reports fault {message.code}: {message.text}"
            elif isinstance(message, p.Status) and message.state == _em.IDLE and self.running and not self._leaving:
                self.fault = "the controller left ALTER (restarted?)"
            elif isinstance(message, p.Nak):
                self.counters["nak"] += 1
            out.append(message)
        self.counters["bad_frames"] += self._parser.bad_frames - bad
        return out

