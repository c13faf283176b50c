"""A link to the controller in real time: a serial port, a pty or a TCP socket, on the T1 clock.

:class:`SerialLink` opens any pyserial URL (``/dev/ttyS0``, the pty that ``python -m
labkit emulate`` prints, ``socket://127.0.0.1:PORT``, ``loop://``) with exclusive access
where the port supports it and its timeouts set once.

Its clock is a grid of send times T1 apart, on the monotonic clock. :meth:`~SerialLink.write`
waits for the next point of the grid and sends then, so the corrections leave on the
clock whatever the computation before them took; :meth:`~SerialLink.tick` collects the
answers until the one expected has come (or until :data:`GUARD` before the next send),
which leaves the caller the rest of the tick to compute the next correction. A send
more than :data:`LATE` after its time is an overrun; one too late for the controller's
cycle waits for the next point instead (the grid keeps its phase).

The grid is lined up with the controller's cycle: :meth:`~SerialLink.sync`, called
after an answer, puts the sends half a tick before the controller takes them, so an
acknowledgement is back half a tick after its correction left. While running, answers
that drift more than an eighth of a tick from there move the grid by a little (at most
:data:`MAX_SLEW` a tick): the robot's clock and the PC's are not the same clock.
"""

from __future__ import annotations

import math
import time

from labkit import _checks, params

__all__ = ["SerialLink", "POLL", "SPIN", "LATE", "GUARD", "MAX_SLEW", "EXCHANGE_BITS"]

#: The read timeout, s, set once: the longest a read waits for the first byte.
POLL = 0.001
#: The last part of the wait before a send spent awake rather than asleep, s.
SPIN = 0.001
#: A send more than this after its time on the grid is an overrun, s.
LATE = 0.001
#: Fraction of T1 before the next send at which :meth:`SerialLink.tick` stops waiting
#: for an answer that has not come, so that the caller still has time to compute.
GUARD = 0.125
#: Largest shift of the tick grid per tick while following the controller's clock, s.
MAX_SLEW = 0.0002


#: Bits on the line for one cycle: a CORRECTION frame (57 bytes) and its ACK (106), ten
#: bits a byte (start, eight, stop).
EXCHANGE_BITS = (57 + 106) * 10


def _is_serial_line(url: str) -> bool:
    """A real serial line (baud rate matters), not a pty, a socket or a loop."""
    return "://" not in url and not url.startswith("/dev/pts/") and "/dev/ptmx" not in url


class SerialLink:
    """The controller at the end of a serial line, a pty or a TCP socket, on the T1 clock.

    Parameters
    ----------
    url : str
        A pyserial URL or device path.
    T1 : float
        The tick, s (default the paper's 28 ms).
    baudrate : int
        For a real serial line, bits/s (ignored by ptys and sockets; default 230,400:
        a cycle's frames take 7 ms of the 28).

    Attributes
    ----------
    port : serial.SerialBase
        The open port.
    overruns : int
        Ticks that began after their deadline.

    Raises
    ------
    TypeError
        If ``url`` is not a string or a number is not one.
    ValueError
        If ``T1`` or ``baudrate`` is out of range, or a serial line's baud rate too slow
        for a correction and its acknowledgement to fit in half of T1
        (:data:`EXCHANGE_BITS`).
    OSError
        If the port cannot be opened (``serial.SerialException``), or another process
        holds it.
    """

    def __init__(self, url: str, T1: float = params.T1, *, baudrate: int = 230_400):
        import serial  # pyserial: only a real-time link needs it

        url = _checks.text("url", url)
        self.T1 = _checks.number("T1", T1, minimum=0.0, strict=True, unit="s")
        baudrate = _checks.integer("baudrate", baudrate, minimum=50, maximum=10_000_000)
        if _is_serial_line(url) and EXCHANGE_BITS / baudrate > self.T1 / 2:
            raise ValueError(f"baudrate {baudrate} bit/s is too slow for the T1 cycle: a correction and its "
                             f"acknowledgement take {EXCHANGE_BITS / baudrate * 1e3:.1f} ms on the line, more than "
                             f"half of T1 = {self.T1 * 1e3:g} ms (at least "
                             f"{math.ceil(2 * EXCHANGE_BITS / self.T1)} bit/s)")
        options = dict(baudrate=baudrate, timeout=POLL, write_timeout=self.T1)
        if not url.startswith(("socket://", "loop://", "rfc2217://", "spy://")):
            options["exclusive"] = True  # a second driver on the same port is refused
        self.port = serial.serial_for_url(url, **options)
        self.url = url
        self.overruns = 0
        self._next = None  # the next send time on the grid
        self._sent = None  # the grid time of the last send
        self._on_time = True
        self._arrival = None  # when the expected answer of the last tick arrived
        self._t0 = time.monotonic()

    def write(self, data: bytes) -> None:
        """Send bytes at the next point of the grid (at once, the first time).

        Parameters
        ----------
        data : bytes
            What the PC sends.

        Raises
        ------
        TypeError
            If ``data`` is not bytes.
        OSError
            If the port fails (a disconnect), or the write times out.
        """
        _checks.byte_data("data", data)
        now = time.monotonic()
        if self._next is None:
            self._next = now
        late = now - self._next
        if late > self.T1 * (0.5 - GUARD):  # after the controller's cycle: the next point, in phase
            self._next += math.ceil(late / self.T1 - (0.5 - GUARD)) * self.T1
        wait = self._next - time.monotonic()
        if wait > SPIN:
            time.sleep(wait - SPIN)
        while time.monotonic() < self._next:  # the last SPIN s awake: a sleep can wake a millisecond late
            pass
        self.port.write(data)
        # late: the caller was, or the sleep woke late (a busy machine); either way it left late
        self._on_time = time.monotonic() - self._next <= LATE and late <= LATE
        self.overruns += not self._on_time
        self._sent, self._next = self._next, self._next + self.T1

    def now(self) -> float:
        """Seconds since the link was opened, on the monotonic clock."""
        return time.monotonic() - self._t0

    def tick(self, expect) -> bool:
        """Collect the answers to the last send; whether it left on time.

        Parameters
        ----------
        expect : callable
            Called with each chunk of bytes as it arrives; the wait ends when it
            returns True, or at the guard before the next send.

        Returns
        -------
        bool
            False if the last send was an overrun.

        Raises
        ------
        OSError
            If the port fails (``serial.SerialException`` on a disconnect).
        """
        end = (self._next if self._next is not None else time.monotonic() + self.T1) - GUARD * self.T1
        self._arrival = None
        while time.monotonic() < end:
            data = self.port.read(max(1, self.port.in_waiting))
            if not data:
                continue
            if expect(data):
                self._arrival = time.monotonic()
                self._follow()
                break
        return self._on_time

    def _follow(self) -> None:
        """Move the grid a little towards answers half a tick after their send (the clocks drift apart)."""
        if self._sent is None:
            return
        error = self._arrival - (self._sent + self.T1 / 2)
        if abs(error) > self.T1 / 8:
            self._next += max(-MAX_SLEW, min(MAX_SLEW, error))

    def sync(self) -> None:
        """Put the sends half a tick before the controller's cycle, from the last answer's arrival."""
        if self._arrival is not None:
            self._next = self._arrival + self.T1 / 2
            while self._next < time.monotonic():
                self._next += self.T1

    def close(self) -> None:
        """Close the port (a second call does nothing)."""
        self.port.close()

    def __repr__(self) -> str:
        return f"SerialLink({self.url!r}, T1={self.T1})"
