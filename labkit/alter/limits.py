"""The PC side's safety limits, applied to every correction before it is sent (§3.1).

The paper's PC program "checks the reference for saturation" before it sends it; a
driver for a real arm must guarantee more than that (the interfaces that guide
industrial arms from outside, KUKA's RSI, ABB's EGM, Universal Robots' external control,
all do). :class:`Limiter` turns what a controller asks for into what may be sent, one
T1 tick at a time, on six axes (x, y, z in m; rx, ry, rz in rad):

1. a command that is not a finite number, or that is absurd (more than ``absurd`` times
   the speed limit's step on an axis: a controller gone wrong, not a large error), is
   **rejected**: nothing of it is sent;
2. the **vision watchdog**: a measurement older than ``stale_after`` gives a zero
   correction; older than ``stop_after``, a controlled stop;
3. the **speed limit** clips each axis to ``±max_speed·T1`` per tick;
4. the **acceleration limit** keeps each axis's change from the previous tick within
   ``±max_accel·T1²``;
5. the **workspace box**: a correction after which the arm could not brake (at the
   acceleration limit) before the box's wall latches the limiter: from then on only the
   ramp to zero is sent, until :meth:`rearm`. So the destination never leaves the box.

The order matters: whatever comes out of step 5 has passed steps 3 and 4 too, so
every correction sent respects every limit, including the ramps of a controlled stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit import _checks

__all__ = ["Limits", "FIRST_SESSION", "Limited", "Limiter", "REJECTED", "STALE", "STOPPING", "SPEED", "ACCEL", "WORKSPACE"]

#: Flags of a :class:`Limited` correction (bits, combined with ``|``).
REJECTED, STALE, STOPPING, SPEED, ACCEL, WORKSPACE = 1, 2, 4, 8, 16, 32


def _six(name: str, value, unit: str, positive: bool = True) -> np.ndarray:
    arr = _checks.real_array(name, value, unit=unit, minimum=0.0 if positive else None, strict=positive)
    if arr.size == 1:
        arr = np.full(6, arr[0])
    if arr.shape != (6,):
        raise ValueError(f"{name} must be one value or six (x, y, z, rx, ry, rz), got {arr.size}")
    return arr


@dataclass(frozen=True)
class Limits:
    """What the PC side allows, per axis (x, y, z in m; rx, ry, rz in rad).

    Parameters
    ----------
    max_speed : float or sequence of six
        Largest speed, m/s (rad/s): the paper's software speed limit.
    max_accel : float or sequence of six
        Largest change of speed, m/s² (rad/s²).
    lower, upper : sequence of six
        The workspace box of the destination, m and rad.
    stale_after : float
        Age of the vision measurement past which the correction is zero, s. The
        default, 0.6 s, lets through the oldest age of a healthy loop, ``2·T2 - T1``
        (476 ms at n = 9): an image is processed for one T2 and its correction used
        for the next.
    stop_after : float
        Age past which the arm is brought to a controlled stop, s (>= ``stale_after``).
    absurd : float
        A request more than this many times the speed limit's step on any axis is
        rejected rather than clipped (>= 1).

    Raises
    ------
    TypeError
        If a value is not a real number.
    ValueError
        If a limit is not positive, the box is empty, or ``stop_after < stale_after``.
    """

    max_speed: object = 0.5
    max_accel: object = 5.0
    lower: object = (-0.5, -0.5, -0.5, -1.0, -1.0, -1.0)
    upper: object = (0.5, 0.5, 0.5, 1.0, 1.0, 1.0)
    stale_after: float = 0.6
    stop_after: float = 1.5
    absurd: float = 100.0

    def __post_init__(self):
        object.__setattr__(self, "max_speed", _six("max_speed", self.max_speed, "m/s"))
        object.__setattr__(self, "max_accel", _six("max_accel", self.max_accel, "m/s²"))
        lower = _six("lower", self.lower, "m", positive=False)
        upper = _six("upper", self.upper, "m", positive=False)
        if not np.all(lower < upper):
            raise ValueError(f"the workspace box is empty: lower {lower.tolist()} must be below upper {upper.tolist()}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        stale = _checks.number("stale_after", self.stale_after, minimum=0.0, strict=True, unit="s")
        stop = _checks.number("stop_after", self.stop_after, minimum=stale, unit="s")
        object.__setattr__(self, "stale_after", stale)
        object.__setattr__(self, "stop_after", stop)
        object.__setattr__(self, "absurd", _checks.number("absurd", self.absurd, minimum=1.0))


@dataclass(frozen=True)
class Limited:
    """One tick's correction as it may be sent, and why it differs from what was asked.

    Attributes
    ----------
    correction : ndarray, shape (6,)
        What may be sent, m (rad) per tick; always finite and within every limit.
    flags : int
        :data:`REJECTED`, :data:`STALE`, :data:`STOPPING`, :data:`SPEED`, :data:`ACCEL`,
        :data:`WORKSPACE`, combined.
    """

    correction: np.ndarray
    flags: int


class Limiter:
    """Applies :class:`Limits` tick by tick (see the module docstring).

    Parameters
    ----------
    limits : Limits
        What is allowed.
    T1 : float
        The tick, s.
    start : sequence of six, optional
        The destination at the start, m and rad (default: the origin, which must be
        inside the box).

    Attributes
    ----------
    destination : ndarray, shape (6,)
        Sum of the corrections let through so far, plus ``start``.
    latched : bool
        The workspace box was hit; only ramps to zero pass until :meth:`rearm`.
    stopping : bool
        A controlled stop is under way: only the ramp to zero is sent.
    stopped : bool
        A controlled stop has ended: the correction is zero and stays zero.
    reason : str or None
        Why the controlled stop or the latch began.

    Raises
    ------
    TypeError, ValueError
        For bad limits, tick or start (a start outside the box).
    """

    def __init__(self, limits: Limits, T1: float, start=None):
        if not isinstance(limits, Limits):
            raise TypeError(f"limits must be a labkit.alter.limits.Limits, got {type(limits).__name__}")
        self.limits = limits
        self.T1 = _checks.number("T1", T1, minimum=0.0, strict=True, unit="s")
        self._step = limits.max_speed * self.T1
        self._dstep = limits.max_accel * self.T1 ** 2
        self.destination = np.zeros(6) if start is None else _six("start", start, "m", positive=False).copy()
        if np.any(self.destination < limits.lower) or np.any(self.destination > limits.upper):
            raise ValueError(f"start {self.destination.tolist()} is outside the workspace box")
        self._previous = np.zeros(6)
        self.latched = False
        self.stopping = False
        self.stopped = False
        self.reason: str | None = None

    def begin_stop(self, reason: str) -> None:
        """Start a controlled stop (the first reason given is kept).

        Parameters
        ----------
        reason : str
            Why, in words.

        Raises
        ------
        TypeError
            If ``reason`` is not a string.
        """
        reason = _checks.text("reason", reason)
        if not self.stopping:
            self.reason = self.reason or reason
        self.stopping = True

    def limit(self, requested, vision_age: float) -> Limited:
        """The correction that may be sent this tick.

        Parameters
        ----------
        requested : sequence of six float
            What the controller asks for, m (rad) per tick; anything that is not six
            finite numbers is rejected (nothing of it is sent).
        vision_age : float
            Age of the vision measurement the request was computed from, s.

        Returns
        -------
        Limited

        Raises
        ------
        TypeError, ValueError
            If ``vision_age`` is not a non-negative number (the request is never refused
            with an error: a bad one is rejected and flagged).
        """
        age = _checks.number("vision_age", vision_age, minimum=0.0, unit="s")
        flags = 0
        want = _requested(requested)
        if want is None or np.any(np.abs(want) > self.limits.absurd * self._step):
            want, flags = np.zeros(6), REJECTED
        if age > self.limits.stop_after:
            self.begin_stop(f"the vision measurement was {age:.3g} s old (more than {self.limits.stop_after:g} s)")
        elif age > self.limits.stale_after:
            want, flags = np.zeros(6), flags | STALE
        if self.stopping or self.latched:
            want = np.zeros(6)
            flags |= STOPPING if self.stopping else 0
        u = np.clip(want, -self._step, self._step)
        flags |= SPEED if np.any(u != want) else 0
        v = np.clip(u, self._previous - self._dstep, self._previous + self._dstep)
        flags |= ACCEL if np.any(v != u) else 0
        if not self._can_stop_inside(v):
            # latch, and brake as hard as the acceleration limit allows: the previous
            # tick passed this test, so its braking path stays inside the box
            if not self.latched:
                self.reason = self.reason or "the workspace box: the arm could not have braked inside it"
            self.latched = True
            v = np.sign(self._previous) * np.maximum(np.abs(self._previous) - self._dstep, 0.0)
        if self.latched:
            flags |= WORKSPACE
        self.destination = self.destination + v
        self._previous = v
        if (self.stopping or self.latched) and not np.any(v):
            self.stopped = self.stopping
        return Limited(v, flags)

    def _can_stop_inside(self, v: np.ndarray) -> bool:
        """Whether, after sending ``v``, braking at the acceleration limit stays in the box."""
        speed = np.abs(v)
        k = np.floor(speed / self._dstep)
        braking = k * speed - self._dstep * k * (k + 1) / 2  # the ticks after this one
        end = self.destination + v + np.sign(v) * braking
        return bool(np.all(end >= self.limits.lower) and np.all(end <= self.limits.upper))

    def at_rest(self) -> bool:
        """Whether sending nothing more is within the acceleration limit (the last correction is that small)."""
        return bool(np.all(np.abs(self._previous) <= self._dstep))

    def halted(self) -> None:
        """Note that nothing is being sent any more (a link that failed): the correction in force is zero."""
        self._previous = np.zeros(6)

    def rearm(self) -> None:
        """Clear a workspace latch or a controlled stop, once the arm is at rest.

        Raises
        ------
        ValueError
            If the last correction sent was not zero (the arm is still moving).
        """
        if np.any(self._previous):
            raise ValueError("rearm needs the arm at rest: the last correction sent was not zero")
        self.latched = self.stopping = self.stopped = False
        self.reason = None


def _requested(value) -> np.ndarray | None:
    """Six finite numbers, or None for anything else (a request is rejected, not an error)."""
    if isinstance(value, np.ndarray) and value.dtype.kind not in "iuf":
        return None  # strings, booleans, objects: refused as they are in a list
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
    if arr.shape != (6,) or not np.all(np.isfinite(arr)) or isinstance(value, (str, bytes)):
        return None
    if isinstance(value, (list, tuple)) and any(isinstance(v, (bool, str, bytes, complex)) for v in value):
        return None
    return arr


#: Limits for a first session on a robot: a box of ±20 mm and ±0.05 rad around where
#: ALTER started, 50 mm/s and 0.1 rad/s, 2 m/s² and 2 rad/s². Room for a 10 mm step
#: under P control up to K = 0.08 (its overshoot, 2 mm, and its fastest correction,
#: 29 mm/s, included), and little more: a controller gone wrong stops within the box.
FIRST_SESSION = Limits(max_speed=(0.05,) * 3 + (0.1,) * 3, max_accel=2.0, lower=(-0.02,) * 3 + (-0.05,) * 3,
                       upper=(0.02,) * 3 + (0.05,) * 3)
