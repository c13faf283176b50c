"""The VAL-II side of the ALTER link, emulated: six cartesian axes through the low level of §3.1.

Every T1 cycle the emulator takes the latest correction received, checks it against its
own (controller-side) speed limit, adds it to the destination of each axis and moves the
arm through the exact low-level model of :class:`labkit.models.AlterLowLevel` (the
transport delay, ``G_arm``, the integrator); it answers with an ACK that echoes the
correction's sequence number and reports the position reached. It speaks only bytes of
:mod:`labkit.alter.protocol`, so a driver cannot tell it from the robot but by its data,
which say ``source = "emulator"`` wherever they are recorded.

With ``arm`` (a :class:`labkit.kinematics.Puma560`) the six axes are that arm's
world-mode axes (:func:`labkit.kinematics.world_axes_pose`): at axis offsets ``d``
the gripper's pose ᵂH_G is ``world_axes_pose(forward(joints), d)``, ``joints`` the
configuration the emulator was made in. Every correction's new destination is solved
for joint angles near the present destination's (inverse kinematics from the previous
solution, the configuration kept) before it is applied: the servos move joints. One
that would cross a joint limit, come within the wrist margin or leave the arm's reach
is refused: not applied, the arm holding its destination, and answered with
NAK(KINEMATICS). The protocol carries only that code: the reason in words is in
:attr:`Emulator.refused`, and the arm's joints and pose are :attr:`Emulator.joints` and
:meth:`Emulator.gripper_pose`, read in-process.

This module runs it in-process on a virtual clock: :meth:`Emulator.exchange` hands it
the bytes the PC sent during one T1 cycle and returns what it sends back, as fast as the
computer goes. What a real controller adds to the paper's model is configurable and
seeded: other "true" parameters (a ``low_level`` of its own), an encoder quantum,
position noise, faults on its answers (dropped, duplicated, corrupted or delayed
frames), stalls and restarts. :mod:`labkit.alter.server` runs the same emulator in real
time on a pty or a TCP port.

States and answers
------------------
=========================  ==============================================================
received                   answer
=========================  ==============================================================
START with period T1       STATUS(ALTER, position); the axes start from where they are
START with another period  NAK(BAD_PERIOD)
CORRECTION in ALTER        applied at this cycle if it is the newest; ACK(seq, position)
one the arm cannot take    NAK(KINEMATICS), not applied (with ``arm`` only)
a correction seen before   ACK again, not applied again (a retransmission)
an older correction        NAK(OUT_OF_ORDER), not applied
CORRECTION outside ALTER   NAK(NOT_IN_ALTER)
STOP                       STATUS(IDLE, position)
(a restart)                STATUS(IDLE, position), sent unasked
=========================  ==============================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit import _checks
from labkit.alter import protocol as p
from labkit.models import AlterLowLevel

__all__ = ["true_low_level", "IDLE", "ALTER", "EMULATED", "BAD_PERIOD", "NOT_IN_ALTER", "OUT_OF_ORDER", "BAD_FRAME", "SUPERSEDED",
           "KINEMATICS", "Faults", "Emulator"]

#: STATUS states.
IDLE, ALTER = 0, 1
#: STATUS flag: the controller is this emulator (a robot never sets it), so that data
#: recorded through a link say where they come from.
EMULATED = 0x8000
#: NAK reasons: a START for another period, a correction outside ALTER, one older than
#: the newest seen, a frame whose payload does not fit its type, one replaced by a newer
#: correction within the same cycle, one whose destination the arm cannot take (beyond a
#: joint limit, within the wrist margin, out of reach).
BAD_PERIOD, NOT_IN_ALTER, OUT_OF_ORDER, BAD_FRAME, SUPERSEDED, KINEMATICS = 1, 2, 3, 4, 5, 6


@dataclass(frozen=True)
class Faults:
    """The faults the emulator injects: rates per frame it sends, and per cycle, each 0…1.

    Parameters
    ----------
    drop : float
        A frame is not sent.
    duplicate : float
        It is sent twice.
    corrupt : float
        One of its bytes is changed (its CRC then fails at the PC).
    delay : float
        It is sent one cycle late, after that cycle's own answers (so out of order).
    stall : float
        Per cycle: the controller's ALTER task stalls for ``stall_cycles`` cycles. It
        reads and answers nothing meanwhile (the servos hold the destination), then
        takes everything that arrived: the newest correction applied, the older ones
        refused as superseded.
    stall_cycles : int
        Length of a stall, cycles.
    restart : float
        Per cycle: the controller restarts. It forgets the link's state, leaves ALTER
        and announces STATUS(IDLE); what arrived in that cycle is lost.

    Raises
    ------
    TypeError, ValueError
        If a rate is not a number in 0…1, or ``stall_cycles`` not a positive integer.
    """

    drop: float = 0.0
    duplicate: float = 0.0
    corrupt: float = 0.0
    delay: float = 0.0
    stall: float = 0.0
    stall_cycles: int = 10
    restart: float = 0.0

    def __post_init__(self):
        for name in ("drop", "duplicate", "corrupt", "delay", "stall", "restart"):
            object.__setattr__(self, name, _checks.number(name, getattr(self, name), minimum=0.0, maximum=1.0))
        object.__setattr__(self, "stall_cycles", _checks.integer("stall_cycles", self.stall_cycles, minimum=1,
                                                                 maximum=10_000))

    @property
    def any(self) -> bool:
        """Whether any fault is injected."""
        return any((self.drop, self.duplicate, self.corrupt, self.delay, self.stall, self.restart))

    @property
    def on_frames(self) -> bool:
        """Whether a fault is injected into the frames sent."""
        return any((self.drop, self.duplicate, self.corrupt, self.delay))


def true_low_level(rng, spread: float = 0.1) -> AlterLowLevel:
    """A robot's "true" low level: the paper's delay and time constants, each off by up to ``spread``.

    The paper's numbers are nominal; a real arm's are not exactly those. Each of the
    delay, ``tau1`` and ``tau2`` is drawn uniformly within ``±spread`` of its nominal
    value (T1 is the controller's clock and stays exact).

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of the draw.
    spread : float
        Largest relative difference, 0…0.5.

    Returns
    -------
    AlterLowLevel

    Raises
    ------
    TypeError
        If ``rng`` is not a Generator or ``spread`` not a number.
    ValueError
        If ``spread`` is out of range.
    """
    _checks.instance("rng", rng, np.random.Generator, "a numpy.random.Generator")
    spread = _checks.number("spread", spread, minimum=0.0, maximum=0.5)
    nominal = AlterLowLevel()
    factors = rng.uniform(1.0 - spread, 1.0 + spread, 3)
    return AlterLowLevel(delay=nominal.delay * factors[0], tau1=nominal.tau1 * factors[1],
                         tau2=nominal.tau2 * factors[2])


class Emulator:
    """The robot controller in ALTER mode, on a virtual clock (see the module docstring).

    Parameters
    ----------
    low_level : AlterLowLevel, optional
        The "true" low level of every axis (default: the paper's; give another to
        emulate a robot whose delay or time constants differ from the nominal ones).
    speed_limit : float, optional
        The controller's own limit on a correction, per axis, in m/s (rad/s for the
        rotations): a larger one is clipped. ``None``: no limit.
    quantum : float
        Encoder resolution of the reported position, m (0: exact).
    noise : float
        Standard deviation of the reported position's noise, m (needs ``rng``).
    faults : Faults, optional
        Faults injected into the answers (needs ``rng`` when any is non-zero).
    rng : numpy.random.Generator, optional
        The source of the noise and the faults.
    arm : labkit.kinematics.Puma560, optional
        The arm behind the six axes, which are then its world-mode axes (see the module
        docstring). ``None``: six independent axes, no arm.
    joints : array_like, shape (6,), optional
        The arm's joint angles when the emulator is made, rad (default ``arm.ready``);
        needs ``arm``.

    Attributes
    ----------
    T1 : float
        The period, s.
    state : int
        :data:`IDLE` or :data:`ALTER`.
    applied : list of int
        Sequence numbers of the corrections applied, in order.
    destination : ndarray, shape (6,)
        Sum of the corrections applied (after the speed limit), per axis.
    offset : ndarray, shape (6,)
        The same sum since the last START: what each ACK reports as ``applied``.
    refused : list of (int, str)
        The corrections the arm refused, in order: sequence number and why, in words.
    arm : labkit.kinematics.Puma560 or None
        The arm behind the axes.

    Raises
    ------
    TypeError
        If an argument has the wrong type (``rng`` not a Generator when one is needed,
        ``arm`` not a Puma560).
    ValueError
        If a number is out of range, ``joints`` are given without an arm, or they are
        not a configuration the arm may take.
    """

    def __init__(self, low_level=None, *, speed_limit=None, quantum=0.0, noise=0.0, faults=None, rng=None, arm=None,
                 joints=None):
        if low_level is None:
            low_level = AlterLowLevel()
        if not isinstance(low_level, AlterLowLevel):
            raise TypeError(f"low_level must be a labkit.models.AlterLowLevel, got {type(low_level).__name__}")
        self.low_level = low_level
        self.T1 = low_level.T1
        v = _checks.number("speed_limit", speed_limit, minimum=0.0, strict=True, unit="m/s", allow_none=True)
        self._u_max = None if v is None else v * self.T1
        self.quantum = _checks.number("quantum", quantum, minimum=0.0, unit="m")
        self.noise = _checks.number("noise", noise, minimum=0.0, unit="m")
        faults = Faults() if faults is None else faults
        if not isinstance(faults, Faults):
            raise TypeError(f"faults must be a labkit.alter.emulator.Faults, got {type(faults).__name__}")
        self.faults = faults
        if (faults.any or self.noise > 0) and not isinstance(rng, np.random.Generator):
            raise TypeError(f"noise and faults need rng, a numpy.random.Generator; got {type(rng).__name__}")
        self._rng = rng
        A, B, C, _ = low_level.matrices
        self._A, self._B, self._C = A, B, C
        self._X = np.zeros((A.shape[0], 6))  # one column of states per axis
        self._parser = p.Parser()
        self._held: list[bytes] = []  # answers delayed to the next cycle
        self._seq = 0
        self._last = None  # sequence number of the newest correction applied
        self._stalled = 0  # cycles of a stall still to come
        self._stalled_in = bytearray()
        self.state = IDLE
        self.applied: list[int] = []
        self.destination = np.zeros(6)
        self.offset = np.zeros(6)
        self.restarts = 0
        self.refused: list[tuple[int, str]] = []
        self._set_arm(arm, joints)

    def _set_arm(self, arm, joints) -> None:
        """The arm behind the axes and its start, checked; its pose there is the axes' origin."""
        self.arm = arm
        if arm is None:
            if joints is not None:
                raise ValueError(f"joints, rad, need an arm: got {joints!r} without one (give arm=Puma560() too)")
            return
        from labkit import geometry
        from labkit.kinematics import KinematicsRefused, Puma560

        if not isinstance(arm, Puma560):
            raise TypeError(f"arm must be a labkit.kinematics.Puma560, got {type(arm).__name__}")
        q = arm.ready if joints is None else geometry._vector("joints", joints, 6, "rad")
        try:
            arm.check(q)
        except KinematicsRefused as exc:
            raise ValueError(f"joints must be a configuration the arm may take, rad; got "
                             f"{np.round(q, 4).tolist()}: {exc.reason}") from None
        self._joints0 = q.copy()
        self._start_pose = arm.forward(q)
        self._q_destination = q.copy()  # the destination's joints, where the next solution starts
        self._q_now, self._q_now_at = q.copy(), 0  # the arm's actual joints, and the cycle they were solved at
        self._cycles = 0

    def describe(self) -> dict:
        """The emulator's configuration, for a recording's header (JSON-ready).

        Returns
        -------
        dict
            The true low level (s), the speed limit (m/s), quantum and noise (m), the
            fault rates and, with an arm, its name and its start joints (rad).
        """
        from dataclasses import asdict

        low = self.low_level
        out = {"T1": low.T1, "delay": low.delay, "tau1": low.tau1, "tau2": low.tau2,
               "speed_limit": None if self._u_max is None else self._u_max / self.T1,
               "quantum": self.quantum, "noise": self.noise, "faults": asdict(self.faults)}
        if self.arm is not None:
            out.update(arm="PUMA 560 (labkit.kinematics.Puma560)", joints=self._joints0.tolist())
        return out

    @property
    def position(self) -> np.ndarray:
        """The arm's true position on the six axes now, m and rad (no quantum, no noise)."""
        return self._C @ self._X

    @property
    def joints(self):
        """The arm's joint angles now, shape (6,), rad, from its actual position (None without an arm).

        Solved from the actual pose (:meth:`gripper_pose`), starting from the
        destination's joints (a few cycles ahead of it), once per cycle read; the
        destination's joints are the ones checked against the limits.
        """
        if self.arm is None:
            return None
        if self._q_now_at != self._cycles:
            # not held to the limits: the actual position is a weighted mean of destinations
            # checked already, and may pass a hair nearer a margin than any of them
            self._q_now = self.arm._solve(self.gripper_pose(), self._q_destination)
            self._q_now_at = self._cycles
        return self._q_now.copy()

    def gripper_pose(self) -> np.ndarray:
        """The gripper's pose ᵂH_G now, from the arm's actual position (not the destination).

        Returns
        -------
        numpy.ndarray, shape (4, 4)
            ᵂH_G, m: ``world_axes_pose(forward(joints), position)`` for the start
            ``joints``.

        Raises
        ------
        ValueError
            If the emulator has no arm.
        """
        if self.arm is None:
            raise ValueError("the emulator has no arm: make it with arm=labkit.kinematics.Puma560()")
        from labkit.kinematics import world_axes_pose

        return world_axes_pose(self._start_pose, self.position)

    def exchange(self, data: bytes = b"") -> bytes:
        """One T1 cycle: take what the PC sent during it, move the arm, return the answers.

        Parameters
        ----------
        data : bytes
            The bytes that arrived from the PC during this cycle (any cut of the stream).

        Returns
        -------
        bytes
            What the controller sends back during this cycle.

        Raises
        ------
        TypeError
            If ``data`` is not bytes.
        """
        _checks.byte_data("data", data)
        answers: list = []
        f, rng = self.faults, self._rng
        if f.restart and rng.random() < f.restart:
            self.restart()
            answers.append(p.Status(IDLE, EMULATED, self._reported()))
            data = b""
        if f.stall and not self._stalled and rng.random() < f.stall:
            self._stalled = f.stall_cycles
        if self._stalled:
            self._stalled -= 1
            self._stalled_in += data
            self._X = self._A @ self._X
            if self.arm is not None:
                self._cycles += 1
            return self._send(answers)
        data, self._stalled_in = bytes(self._stalled_in) + bytes(data), bytearray()
        newest = None
        for frame in self._parser.feed(data):
            try:
                message = p.unpack(frame)
            except p.ProtocolError:
                answers.append(p.Nak(frame.seq, BAD_FRAME))
                continue
            newest = self._handle(frame.seq, message, answers, newest)
        u = np.zeros(6)
        if newest is not None:
            seq, delta = newest
            u = np.asarray(delta, float)
            if self._u_max is not None:
                u = np.clip(u, -self._u_max, self._u_max)
            why = self._refusal(u)
            if why is None:
                self._last = seq
                self.applied.append(seq)
                self.destination += u
                self.offset += u
            else:  # the arm holds its destination: this cycle adds nothing
                self.refused.append((seq, why))
                answers.append(p.Nak(seq, KINEMATICS))
                u, newest = np.zeros(6), None
        self._X = self._A @ self._X + np.outer(self._B, u)
        if self.arm is not None:
            self._cycles += 1
        if newest is not None:
            answers.append(p.Ack(newest[0], self._reported(), tuple(self.offset)))
        return self._send(answers)

    def _refusal(self, u: np.ndarray):
        """Why the arm cannot take the destination ``u`` leads to (None: it can, and its joints are kept)."""
        if self.arm is None or not u.any():
            return None
        from labkit.kinematics import KinematicsRefused, world_axes_pose

        try:
            q = self.arm._solve(world_axes_pose(self._start_pose, self.destination + u), self._q_destination)
            self.arm.check(q)
        except KinematicsRefused as exc:
            return exc.reason
        self._q_destination = q
        return None

    def _handle(self, seq, message, answers, newest):
        """Answer one message; return the newest correction of the cycle, ``(seq, delta)``."""
        if isinstance(message, p.Start):
            if abs(message.period - self.T1) > 1e-9:
                answers.append(p.Nak(seq, BAD_PERIOD))
            else:
                self.state = ALTER
                self._last = None
                self.offset = np.zeros(6)
                answers.append(p.Status(ALTER, EMULATED, self._reported()))
        elif isinstance(message, p.Stop):
            self.state = IDLE
            answers.append(p.Status(IDLE, EMULATED, self._reported()))
        elif isinstance(message, p.Correction):
            ref = self._last if newest is None else newest[0]
            if self.state != ALTER:
                answers.append(p.Nak(seq, NOT_IN_ALTER))
            elif seq == self._last or (newest is not None and seq == newest[0]):
                answers.append(p.Ack(seq, self._reported(), tuple(self.offset)))  # a retransmission: again only
            elif ref is not None and (seq - ref) % 256 >= 128:
                answers.append(p.Nak(seq, OUT_OF_ORDER))
            else:
                if newest is not None:
                    answers.append(p.Nak(newest[0], SUPERSEDED))
                return seq, message.delta
        return newest

    def restart(self) -> None:
        """Restart the controller: out of ALTER, the link's state forgotten, the arm where it is."""
        self.link_lost()
        self.restarts += 1

    def link_lost(self) -> None:
        """The link went down: the controller leaves ALTER and forgets the link's state."""
        self.state = IDLE
        self._parser.reset()
        self._held.clear()
        self._stalled, self._stalled_in = 0, bytearray()
        self._last = None

    def _reported(self) -> tuple:
        x = self.position
        if self.noise > 0:
            x = x + self._rng.normal(0.0, self.noise, 6)
        if self.quantum > 0:
            x = np.round(x / self.quantum) * self.quantum
        return tuple(float(v) for v in x)

    def _send(self, answers) -> bytes:
        """The answers' bytes, with the faults injected, and the frames held back last cycle after them."""
        late, self._held = self._held, []
        out = []
        f, rng = self.faults, self._rng
        for message in answers:
            raw = p.pack(message, self._seq)
            self._seq = (self._seq + 1) % 256
            if not f.on_frames:
                out.append(raw)
                continue
            if rng.random() < f.drop:
                continue
            if rng.random() < f.corrupt:
                b = bytearray(raw)
                b[int(rng.integers(len(b)))] ^= int(rng.integers(1, 256))
                raw = bytes(b)
            copies = [raw] * (2 if rng.random() < f.duplicate else 1)
            (self._held if rng.random() < f.delay else out).extend(copies)
        return b"".join(out + late)
