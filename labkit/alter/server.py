"""The emulator in real time: a pty or a TCP port that answers like the controller, every T1.

:class:`EmulatorServer` runs an :class:`~labkit.alter.emulator.Emulator` on a monotonic
T1 grid. Each cycle it takes the bytes that arrived since the last one, hands them to
:meth:`~labkit.alter.emulator.Emulator.exchange` and sends the answers, after a seeded
latency when ``jitter`` is set. On a pty (the default) a driver opens the device path
:attr:`EmulatorServer.url` as it would a serial port; on TCP it connects to
``socket://127.0.0.1:PORT``. The server listens on localhost unless told otherwise.

Faults of the link itself, on top of the emulator's own (:class:`~labkit.alter.emulator.Faults`):
``disconnect``, a rate per cycle at which the connection is cut (TCP: the client is
dropped and a new one accepted; pty: the device is closed and a new one opened, with a
new path). A controller that loses its link leaves ALTER.

``python -m labkit emulate`` starts one and prints its URL; :class:`EmulatorProcess`
runs that command in a process of its own (so that the emulator and a driver do not
share an interpreter lock), which ends when the process that started it ends.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np

from labkit import _checks
from labkit.alter.emulator import Emulator

__all__ = ["EmulatorServer", "EmulatorProcess"]


class EmulatorServer:
    """An emulator answering on a pty or a TCP port in real time (see the module docstring).

    Parameters
    ----------
    emulator : Emulator
        The controller's side; its ``T1`` is the server's cycle.
    transport : {"pty", "tcp"}
        Where to answer.
    host : str
        TCP only: the address to listen on (default localhost only).
    port : int
        TCP only: the port, 0 for any free one.
    jitter : float
        Largest extra latency of the answers, s (uniform from 0; needs ``rng``); less
        than half a cycle.
    disconnect : float
        Rate per cycle at which the connection is cut, 0…1 (needs ``rng``).
    rng : numpy.random.Generator, optional
        Source of the jitter and the disconnects.
    announce : callable, optional
        Called with the new :attr:`url` when a cut pty is replaced by a new one.

    Attributes
    ----------
    url : str
        What a driver opens: the pty's device path or ``socket://HOST:PORT``.
    cycles : int
        Cycles served.
    overruns : int
        Cycles that began more than a millisecond late (the machine was busy).
    disconnects : int
        Connections cut by the ``disconnect`` fault.

    Raises
    ------
    TypeError
        For an argument of the wrong type (``rng`` not a Generator when needed).
    ValueError
        For a value out of range.
    OSError
        If the pty cannot be opened or the port cannot be bound.
    """

    def __init__(self, emulator, *, transport: str = "pty", host: str = "127.0.0.1", port: int = 0,
                 jitter: float = 0.0, disconnect: float = 0.0, rng=None, announce=None):
        if not isinstance(emulator, Emulator):
            raise TypeError(f"emulator must be a labkit.alter.emulator.Emulator, got {type(emulator).__name__}")
        self.emulator = emulator
        self.T1 = emulator.T1
        self.transport = _checks.choice("transport", transport, ("pty", "tcp"))
        self.jitter = _checks.number("jitter", jitter, minimum=0.0, maximum=self.T1 / 2, unit="s")
        self.disconnect = _checks.number("disconnect", disconnect, minimum=0.0, maximum=1.0)
        if (self.jitter or self.disconnect) and not isinstance(rng, np.random.Generator):
            raise TypeError(f"jitter and disconnect need rng, a numpy.random.Generator; got {type(rng).__name__}")
        self._rng = rng
        if announce is not None and not callable(announce):
            raise TypeError(f"announce must be callable, got {type(announce).__name__}")
        self._announce = announce
        self.cycles = self.overruns = self.disconnects = 0
        self._stop = threading.Event()
        self._idle = threading.Event()  # set while no serve() loop runs
        self._idle.set()
        self._lock = threading.Lock()
        self._closed = False
        self._thread = None
        self._client = None  # TCP: the connected driver's socket
        if self.transport == "pty":
            self._open_pty()
        else:
            host = _checks.text("host", host)
            port = _checks.integer("port", port, minimum=0, maximum=65535)
            self._listener = socket.create_server((host, port))
            self._listener.setblocking(False)
            name, bound = self._listener.getsockname()[:2]
            self.url = f"socket://{name}:{bound}"

    # --- transports -------------------------------------------------------------------
    def _open_pty(self) -> None:
        import tty

        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # bytes pass unchanged, no echo
        os.set_blocking(self._master, False)
        self.url = os.ttyname(self._slave)

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:  # never close a number that may have been given to another file
                os.close(fd)
        self._master = self._slave = -1

    def _receive(self) -> bytes:
        """What arrived since the last cycle (nothing when no driver is connected)."""
        if self.transport == "pty":
            chunks = []
            while select.select([self._master], [], [], 0)[0]:
                try:
                    chunk = os.read(self._master, 65536)
                except OSError:  # EIO: nobody holds the other end
                    break
                if not chunk:
                    break
                chunks.append(chunk)
            return b"".join(chunks)
        if self._client is None:
            try:
                self._client, _ = self._listener.accept()
            except BlockingIOError:
                return b""
            self._client.setblocking(False)
            self._client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        chunks = []
        while True:
            try:
                chunk = self._client.recv(65536)
            except BlockingIOError:
                break
            except OSError:
                chunk = b""
            if not chunk:  # the driver hung up
                self._hang_up()
                break
            chunks.append(chunk)
        return b"".join(chunks)

    def _send(self, data: bytes) -> None:
        try:
            if self.transport == "pty":
                os.write(self._master, data)
            elif self._client is not None:
                self._client.sendall(data)
        except OSError:
            self._hang_up()

    def _hang_up(self) -> None:
        """The connection is gone: the controller leaves ALTER; a new one can come."""
        self.emulator.link_lost()
        if self.transport == "pty":
            self._close_pty()
            self._open_pty()
            if self._announce is not None:
                self._announce(self.url)
        elif self._client is not None:
            self._client.close()
            self._client = None

    # --- the cycle --------------------------------------------------------------------
    def cycle(self) -> None:
        """One cycle now: receive, exchange, answer (after the jitter), maybe cut the link."""
        answers = self.emulator.exchange(self._receive())
        if answers:
            if self.jitter:
                time.sleep(float(self._rng.uniform(0.0, self.jitter)))
            self._send(answers)
        if self.disconnect and self._rng.random() < self.disconnect:
            self.disconnects += 1
            self._hang_up()
        self.cycles += 1

    def serve(self, cycles: int | None = None) -> None:
        """Serve on the T1 grid until :meth:`close` (or ``cycles`` cycles).

        Parameters
        ----------
        cycles : int, optional
            How many cycles to serve (default: until closed).

        Raises
        ------
        TypeError, ValueError
            For a bad ``cycles``.
        """
        cycles = _checks.integer("cycles", cycles, minimum=1, allow_none=True)
        deadline = time.monotonic()
        served = 0
        self._idle.clear()
        try:
            while not self._stop.is_set() and (cycles is None or served < cycles):
                self.cycle()
                served += 1
                deadline += self.T1
                now = time.monotonic()
                if now > deadline + 0.001:
                    self.overruns += 1
                    deadline += (now - deadline) // self.T1 * self.T1  # skip, keeping the phase
                self._stop.wait(max(0.0, deadline - time.monotonic()))
        finally:
            self._idle.set()

    def start(self) -> "EmulatorServer":
        """Serve in a background thread; returns the server."""
        if self._thread is None:
            self._thread = threading.Thread(target=self.serve, name="labkit-emulator", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving and release the pty or the port (a second call does nothing).

        From another thread than the one serving, it waits for the cycle under way to end.
        """
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        self._idle.wait()
        with self._lock:
            if self._closed:
                return
            self._closed = True
        if self.transport == "pty":
            self._close_pty()
        else:
            if self._client is not None:
                self._client.close()
                self._client = None
            self._listener.close()

    def __enter__(self) -> "EmulatorServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"EmulatorServer({self.url!r}, T1={self.T1})"


class EmulatorProcess:
    """``python -m labkit emulate`` in a process of its own, ended with this one.

    Its standard input is a pipe from this process (``--lifeline``): when this process
    ends, even by SIGKILL, the emulator ends too.

    Parameters
    ----------
    *options : str
        More options of ``python -m labkit emulate`` (``"--faults", "0.1"``, ``"--tcp"``).

    Attributes
    ----------
    url : str
        What a driver opens.
    process : subprocess.Popen
        The emulator's process.

    Raises
    ------
    TypeError
        If an option is not a string.
    OSError
        If the emulator does not start (its error is in the message).
    """

    def __init__(self, *options: str):
        for option in options:
            _checks.text("options", option)
        self._err = None
        # a session of its own: a Ctrl-C at the terminal reaches the driver, which ramps to
        # zero and leaves ALTER, not the emulator it is talking to
        self.process = subprocess.Popen([sys.executable, "-m", "labkit", "emulate", "--lifeline", *options],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True, start_new_session=True)
        self.url = self.process.stdout.readline().strip()
        if not self.url:
            err = self.stop()
            raise OSError(f"the emulator did not start (exit status {self.process.returncode}): "
                          f"{' '.join(err.split())[-300:]}")

    def stop(self, timeout: float = 5.0) -> str:
        """Stop it as Ctrl-C does (a kill after ``timeout`` s); what it wrote on standard error.

        Parameters
        ----------
        timeout : float
            How long it has to stop, s.

        Returns
        -------
        str
            Its standard error: the line it starts with and the summary it ends with.

        Raises
        ------
        TypeError, ValueError
            For a bad ``timeout``.
        """
        timeout = _checks.number("timeout", timeout, minimum=0.0, unit="s")
        if self._err is not None:  # stopped before
            return self._err
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            _, err = self.process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            _, err = self.process.communicate()
        self._err = err or ""
        return self._err

    def __enter__(self) -> "EmulatorProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
