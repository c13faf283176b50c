"""The PC side of the ALTER link: one T1 cycle at a time, limited, counted, and always stopped.

:class:`AlterDriver` talks to the controller through a *link*: anything with
``write(bytes)`` (send, on the link's clock), ``tick(expect) -> bool`` (hand the answers
to ``expect`` as they arrive, until it returns True or the tick is over; False when the
send was late), ``now()`` (the link's clock, s), ``sync()`` (line the sends up with the
controller's cycle, after an answer) and ``close()``. :class:`InProcessLink` puts the
:class:`~labkit.alter.emulator.Emulator` at the far end on a virtual clock, so a run goes
as fast as the computer; :class:`labkit.alter.serial_link.SerialLink` is a serial port,
a pty or a TCP socket to the robot or to the emulator in real time, on the T1 clock.

Each :meth:`AlterDriver.step` passes the controller's correction through the
:class:`~labkit.alter.limits.Limiter` (nothing unlimited is ever sent), sends it with
the next sequence number and takes the answers until its acknowledgement has come. It counts what a
link does wrong: acknowledgements missing, late (for a correction already counted
missing), duplicated or for a correction never sent; ``max_missed`` misses in a row
start a controlled stop. A FAULT from the controller, a controller that has left ALTER
(a restart) or a link that fails (a disconnect) puts the driver in a fault that only
:meth:`AlterDriver.rearm` clears.

A correction the controller refuses as a motion the arm cannot make (NAK(KINEMATICS):
beyond a joint limit, near the wrist singularity, out of reach) is not applied: the
controller holds the arm at its destination, the path point it could not take left
out. The driver flags the cycle :data:`REFUSED`, keeps the reason in
:attr:`AlterDriver.refusal` and starts a controlled stop with it. Nothing is ramped: no
correction the controller took is in force, and a ramp would only send more of the
motion it refused. :meth:`AlterDriver.rearm` is needed before another start. The NAK carries only its code; a link that knows more says it through an
optional ``refusal(seq)`` method (:class:`InProcessLink` asks the emulator, whose arm's
joints and pose are also there, ``link.emulator.joints`` and
``link.emulator.gripper_pose()``: the protocol carries neither).

Used as a context manager, every way out of the block (its end, an exception, Ctrl-C)
ramps the corrections to zero within the limits and leaves ALTER.
"""

from __future__ import annotations

import numpy as np

from labkit import _checks, params
from labkit.alter import emulator as _em
from labkit.alter import protocol as p
from labkit.alter.arm import LINK_FAILED, MISSED, OVERRUN, REFUSED, AlterFault, ArmBase, Cycle

__all__ = ["AlterFault", "Cycle", "InProcessLink", "AlterDriver", "MISSED", "OVERRUN", "REFUSED", "LINK_METHODS",
           "HANDSHAKE_TICKS", "KINEMATICS_REASON"]

#: What a link must have.
LINK_METHODS = ("write", "tick", "now", "sync", "close")

#: Ticks a handshake (START or STOP) may take before it counts as failed.
HANDSHAKE_TICKS = 10

#: What NAK(KINEMATICS) says when the link tells no more than its code.
KINEMATICS_REASON = "its destination is beyond a joint limit, near the wrist singularity or out of reach"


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
        self.ticks = 0
        self._out = bytearray()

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
        _checks.byte_data("data", data)
        self._out += data

    def tick(self, expect) -> bool:
        """One T1: the controller takes what was written and answers (never late).

        Parameters
        ----------
        expect : callable
            Given the answers' bytes.

        Returns
        -------
        bool
            Always True: a virtual clock is never late.
        """
        data = self.emulator.exchange(bytes(self._out))
        self._out.clear()
        self.ticks += 1
        expect(data)
        return True

    def now(self) -> float:
        """The virtual clock, s: ticks so far times T1."""
        return self.ticks * self.T1

    def refusal(self, seq: int) -> str | None:
        """Why the emulator refused the correction sent as ``seq``, in words (the NAK has only a code).

        Parameters
        ----------
        seq : int
            The correction's sequence number on the wire, 0…255.

        Returns
        -------
        str or None
            The newest refusal of that number (None: none).

        Raises
        ------
        TypeError, ValueError
            If ``seq`` is not an integer in 0…255.
        """
        seq = _checks.integer("seq", seq, minimum=0, maximum=255)
        return next((why for refused, why in reversed(self.emulator.refused) if refused == seq), None)

    def sync(self) -> None:
        """Nothing to line up: the emulator's cycle is the tick."""

    def close(self) -> None:
        """Nothing to release in-process."""


class AlterDriver(ArmBase):
    """The PC side of the link (see the module docstring).

    Parameters
    ----------
    link : object
        With the methods of :data:`LINK_METHODS` (:class:`InProcessLink`, or
        :class:`~labkit.alter.serial_link.SerialLink`).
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
        ``bad_frames``, ``overruns`` (ticks that began late) and ``refused`` (the
        corrections the arm could not take, NAK(KINEMATICS)).
    fault : str or None
        Why the driver stopped, when it did.
    refusal : str or None
        Why the controller last refused a correction as a motion the arm cannot make,
        since the last start (None: it did not).
    start_position : ndarray, shape (6,)
        Where the controller said the arm was when ALTER started, m and rad (NaN before).
    source : str or None
        What answered START: ``"emulator"`` when its STATUS carries
        :data:`~labkit.alter.emulator.EMULATED`, ``"robot"`` otherwise (None before).

    Raises
    ------
    TypeError
        If ``link`` lacks a method, ``limits`` is not :class:`Limits` or a number is not one.
    ValueError
        If ``T1`` or ``max_missed`` is out of range.
    """

    def __init__(self, link, *, limits=None, T1: float = params.T1, max_missed: int = 5):
        missing = [m for m in LINK_METHODS if not callable(getattr(link, m, None))]
        if missing:
            raise TypeError(f"link must have {', '.join(LINK_METHODS)}; {type(link).__name__} lacks {missing}")
        super().__init__(limits, T1)
        self.link = link
        self.source = None
        self.max_missed = _checks.integer("max_missed", max_missed, minimum=1)
        self.counters = dict(sent=0, acked=0, missing=0, late=0, duplicate=0, unknown=0, nak=0, bad_frames=0,
                             overruns=0, refused=0)
        self.refusal: str | None = None
        self._leaving = False
        self._parser = p.Parser()
        self._inbox: list = []  # the messages of this tick
        self._in_flight: dict = {}  # corrections sent, neither acknowledged nor refused, by number
        self._applied = np.zeros(6)  # the controller's sum of what it applied since START
        self._unacked: set[int] = set()
        self._acked: list[int] = []  # the last 128 acknowledged, to tell duplicates
        self._in_a_row = 0

    # --- the link ---------------------------------------------------------------------
    def now(self) -> float:
        """The link's clock, s."""
        return self.link.now()

    def _send(self, message) -> int:
        """Send one message with the next sequence number; return the unwrapped number."""
        self._count += 1
        self._io(self.link.write, p.pack(message, self._count % 256))
        return self._count

    def _tick(self, want) -> bool:
        """Take the answers until ``want(message)`` holds for one (or the tick is over); on time?"""
        def expect(data: bytes) -> bool:
            done = False
            for message in self._messages(data):
                self._inbox.append(message)
                done = done or want(message)
            return done

        on_time = self._io(self.link.tick, expect)
        self.counters["overruns"] += not on_time
        return on_time

    def _io(self, method, *args):
        """Call the link; a link that fails (a disconnect) is a fault, and nothing more is sent."""
        try:
            return method(*args)
        except (OSError, EOFError) as exc:  # pyserial's SerialException is an OSError
            self.fault = f"the link failed: {exc}"
            self.running = False
            self.limiter.halted()
            raise AlterFault(self.fault) from exc

    def _handshake(self, message, want_state: int):
        """Send ``message`` every tick until a STATUS in ``want_state`` answers; return it (None: no answer)."""
        for _ in range(HANDSHAKE_TICKS):  # sent again every tick until answered: both are idempotent
            self._send(message)
            self._tick(lambda m: isinstance(m, p.Status) and m.state == want_state)
            for reply in self._read():
                if isinstance(reply, p.Status) and reply.state == want_state:
                    self._position = np.asarray(reply.position, float)
                    return reply
        return None

    # --- the arm interface ------------------------------------------------------------
    def _enter(self) -> None:
        """Enter ALTER at T1: START, and wait for the controller's STATUS (AlterFault without one)."""
        reply = self._handshake(p.Start(self.T1), _em.ALTER)
        if reply is None:
            self.fault = f"no answer to START within {HANDSHAKE_TICKS} ticks"
            try:  # an answer lost on the way may have left the controller in ALTER: out again
                self._leaving = True
                self._handshake(p.Stop(), _em.IDLE)
            except AlterFault:
                pass
            finally:
                self._leaving = False
            raise AlterFault(self.fault)
        self.source = "emulator" if reply.flags & _em.EMULATED else "robot"
        self.refusal = None
        self._in_flight.clear()
        self._applied = np.zeros(6)
        self.limiter.destination = np.zeros(6)
        self._io(self.link.sync)

    def _leave(self) -> bool:
        """Leave ALTER: STOP, and wait for the controller's STATUS; whether it came."""
        self._leaving = True
        try:
            return self.running and self._handshake(p.Stop(), _em.IDLE) is not None
        except AlterFault:
            return False  # the link is gone: nothing can confirm the controller left ALTER
        finally:
            self._leaving = False

    def _rearmed(self) -> None:
        self._in_a_row = 0

    def close(self) -> None:
        """Stop (ramp and leave ALTER), then close the link."""
        try:
            self.stop()
        finally:
            self.link.close()

    # --- the cycle --------------------------------------------------------------------
    def _cycle(self, u: np.ndarray) -> tuple[int, float, int]:
        """Send ``u``, take the answers, count them; the cycle's number, when it was sent, its flags."""
        count = self._send(p.Correction(u))
        t = self.link.now()
        seq = count % 256
        self.counters["sent"] += 1
        self._unacked.add(seq)
        if seq in self._acked:  # this number comes round again: an answer to it is new
            self._acked.remove(seq)
        self._in_flight[count] = u
        try:
            flags = 0 if self._tick(lambda m: _answers(m, seq)) else OVERRUN
        except AlterFault as exc:
            exc.cycle = (count, t, MISSED | LINK_FAILED)  # sent, then the link failed: still a cycle
            raise
        acked_now = False
        for message in self._read():
            if isinstance(message, p.Ack):
                acked_now |= self._count_ack(message, seq)
            elif isinstance(message, p.Nak):
                refused = self._refused(message, seq)
                flags |= REFUSED if refused is not None else 0
                acked_now |= refused == seq  # answered: refused is not missing
        # the box is checked against what the controller says it applied, plus what is on its way
        self.limiter.destination = self._applied + sum(self._in_flight.values(), np.zeros(6))
        if not acked_now:
            flags |= MISSED
            self.counters["missing"] += 1
            self._in_a_row += 1
            if self._in_a_row >= self.max_missed:
                self.limiter.begin_stop(f"{self._in_a_row} acknowledgements missing in a row")
        return count, t, flags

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
        count = self._count_of(ack.acked)
        if count is not None:  # the controller's sum covers this correction and every one before it
            for c in [c for c in self._in_flight if c <= count]:
                del self._in_flight[c]
            self._applied = np.asarray(ack.applied, float)
        self._position = np.asarray(ack.position, float)
        if ack.acked == seq:
            self._in_a_row = 0
            return True
        self.counters["late"] += 1
        return False

    def _count_of(self, seq: int):
        """The newest correction in flight sent with wire number ``seq`` (None: none)."""
        for count in reversed(self._in_flight):
            if count % 256 == seq:
                return count
        return None

    def _refused(self, nak: p.Nak, seq: int):
        """A correction the controller refused (NAK) will not be applied: no longer in flight.

        One the arm cannot take stops the run; its number is returned (None for another NAK).
        """
        count = self._count_of(nak.refused)
        if count is not None:
            del self._in_flight[count]
        if nak.reason != _em.KINEMATICS:
            return None
        self.counters["refused"] += 1
        self._unacked.discard(nak.refused)
        explain = getattr(self.link, "refusal", None)
        why = (explain(nak.refused) if callable(explain) else None) or KINEMATICS_REASON
        self.refusal = why
        if nak.refused == seq:
            # the controller holds the destination: no correction of ours is in force, and
            # the ramp would only send more of what it refused
            self.limiter.halted()
        self.limiter.begin_stop(f"the arm refused the correction: {why}")
        return nak.refused

    def _read(self) -> list:
        """The messages of this tick."""
        out, self._inbox = self._inbox, []
        return out

    def _messages(self, data: bytes) -> list:
        """The messages in ``data``; a FAULT or a controller out of ALTER sets the fault."""
        out = []
        bad = self._parser.bad_frames
        for frame in self._parser.feed(data):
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
                if message.reason == _em.NOT_IN_ALTER and self.running and not self._leaving:
                    self.fault = "the controller is not in ALTER (restarted?)"
            out.append(message)
        self.counters["bad_frames"] += self._parser.bad_frames - bad
        return out



def _answers(message, seq: int) -> bool:
    """Whether ``message`` answers correction ``seq``: its ACK, or the arm's refusal of it."""
    if isinstance(message, p.Ack):
        return message.acked == seq
    return isinstance(message, p.Nak) and message.refused == seq and message.reason == _em.KINEMATICS
