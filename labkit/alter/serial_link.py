"""A link to the controller in real time: a serial port, a pty or a TCP socket, on the T1 clock.

:class:`SerialLink` opens any pyserial URL (``/dev/ttyS0``, the pty that ``python -m
labkit emulate`` prints, ``socket://127.0.0.1:PORT``, ``loop://``) with exclusive access
where the port supports it and its timeouts set once. Its :meth:`~SerialLink.tick` is
one T1 on a monotonic deadline: it collects what arrives until the deadline, sleeps the
last part of the wait precisely, and counts a tick that begins more than :data:`LATE`
of a tick after its deadline as an overrun (whole ticks are then skipped rather than fired in a
burst).

The ticks are lined up with the controller's cycle: :meth:`~SerialLink.sync`, called
after an answer, puts the middle of a tick where that answer arrived, so a correction
sent at the start of a tick is taken at the controller's next cycle and its
acknowledgement is back half a tick before the deadline. While running, an
acknowledgement that drifts more than an eighth of a tick from the middle moves the
grid by a little (at most :data:`MAX_SLEW` a tick): the robot's clock and the PC's are
not the same clock.
"""

from __future__ import annotations

import math
import time

from labkit import _checks, params

__all__ = ["SerialLink", "POLL", "SPIN", "LATE", "MAX_SLEW"]

#: The read timeout, s, set once: the longest a read waits for the first byte.
POLL = 0.001
#: The last part of a wait spent sleeping to the deadline rather than reading, s.
SPIN = 0.0015
#: A tick that begins more than this fraction of T1 after its deadline is an overrun: the
#: correction then eats into the half tick that the controller's cycle leaves it.
LATE = 0.25
#: Largest shift of the tick grid per tick while following the controller's clock, s.
MAX_SLEW = 0.0002


class SerialLink:
    """The controller at the end of a serial line, a pty or a TCP socket, on the T1 clock.

    Parameters
    ----------
    url : str
        A pyserial URL or device path.
    T1 : float
        The tick, s (default the paper's 28 ms).
    baudrate : int
        For a real serial line, bits/s (ignored by ptys and sockets).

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
        If ``T1`` or ``baudrate`` is out of range.
    OSError
        If the port cannot be opened (``serial.SerialException``), or another process
        holds it.
    """

    def __init__(self, url: str, T1: float = params.T1, *, baudrate: int = 115_200):
        import serial  # pyserial: only a real-time link needs it

        url = _checks.text("url", url)
        self.T1 = _checks.number("T1", T1, minimum=0.0, strict=True, unit="s")
        baudrate = _checks.integer("baudrate", baudrate, minimum=50, maximum=10_000_000)
        options = dict(baudrate=baudrate, timeout=POLL, write_timeout=self.T1)
        if not url.startswith(("socket://", "loop://", "rfc2217://", "spy://")):
            options["exclusive"] = True  # a second driver on the same port is refused
        self.port = serial.serial_for_url(url, **options)
        self.url = url
        self.overruns = 0
        self._deadline = None  # of the tick in progress
        self._buffer = bytearray()
        self._arrival = None  # when the first bytes of the last tick arrived
        self._synced = False
        self._t0 = time.monotonic()

    def write(self, data: bytes) -> None:
        """Send bytes now.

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
        if not isinstance(data, (bytes, bytearray)):
            raise TypeError(f"data must be bytes, got {type(data).__name__}")
        self.port.write(data)

    def read(self) -> bytes:
        """Everything received during the ticks so far and not yet read."""
        data, self._buffer = bytes(self._buffer), bytearray()
        return data

    def now(self) -> float:
        """Seconds since the link was opened, on the monotonic clock."""
        return time.monotonic() - self._t0

    def tick(self) -> bool:
        """Collect what arrives until this tick's deadline; False if the tick began late.

        The tick ends at the first point of the grid at least half a tick away, so a
        correction written at its start is in time for the controller's next cycle
        even after a late start (whole ticks are skipped, the grid's phase is kept).

        Raises
        ------
        OSError
            If the port fails (``serial.SerialException`` on a disconnect).
        """
        start = time.monotonic()
        if self._deadline is None:  # the first tick: the grid starts here
            self._deadline, self._synced = start - self.T1 / 2, True
        on_time = self._synced or start - self._deadline <= LATE * self.T1
        self.overruns += not on_time
        self._synced = False
        self._deadline += math.ceil((start + self.T1 / 2 - self._deadline) / self.T1) * self.T1
        self._arrival = None
        while True:
            remaining = self._deadline - time.monotonic()
            if remaining <= SPIN:
                break
            self._take(self.port.read(max(1, self.port.in_waiting)))
        if remaining > 0:
            time.sleep(remaining)
        self._take(self.port.read(self.port.in_waiting) if self.port.in_waiting else b"")
        self._follow()
        return on_time

    def _take(self, data: bytes) -> None:
        if data:
            if self._arrival is None:
                self._arrival = time.monotonic()
            self._buffer += data

    def _follow(self) -> None:
        """Move the grid a little towards answers arriving mid-tick (the clocks drift apart)."""
        if self._arrival is None:
            return
        error = self._arrival - (self._deadline - self.T1 / 2)
        if abs(error) > self.T1 / 8:
            self._deadline += max(-MAX_SLEW, min(MAX_SLEW, error))

    def sync(self) -> None:
        """Put the middle of the ticks where the last answer arrived (called after START's answer)."""
        if self._arrival is not None:
            self._deadline = self._arrival + self.T1 / 2
            self._synced = True

    def close(self) -> None:
        """Close the port (a second call does nothing)."""
        self.port.close()

    def __repr__(self) -> str:
        return f"SerialLink({self.url!r}, T1={self.T1})"
