"""Object motions ``x_o(t)``: what the camera has to follow (Fig. 3's input).

Each motion is a callable object: ``motion(t)`` gives the object position in m at the
times ``t`` in s (any shape). The object is at rest at 0 before ``t0``. Negative times
are allowed on purpose: ``t0 < 0`` is an object already moving when the run starts at
t = 0, and recorded samples may start before it. NaN and infinite times are refused.

Every parameter is bounded (:data:`MAX_POSITION`, :data:`MAX_SPEED`,
:data:`MAX_FREQUENCY`, :data:`MAX_TIME`) far beyond a robot's reach, so that a motion
evaluated anywhere in its domain gives a finite position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit import _checks
from labkit._checks import is_number, number

__all__ = ["ObjectMotion", "Step", "Ramp", "Sinusoid", "Samples", "as_motion",
           "MAX_POSITION", "MAX_SPEED", "MAX_FREQUENCY", "MAX_TIME", "MAX_SAMPLES", "MAX_EVALUATIONS"]

#: Largest amplitude or sampled position, m: a thousand kilometres. With the other
#: bounds, every product of this module stays below 1e16, far from float overflow.
MAX_POSITION = 1e6
#: Largest ramp slope, m/s.
MAX_SPEED = 1e6
#: Largest sinusoid frequency, Hz.
MAX_FREQUENCY = 1e6
#: Largest start time or evaluation time, in s, either sign: thirty years.
MAX_TIME = 1e9
#: Most samples of a :class:`Samples` trajectory: a recording at 1 kHz for almost three
#: hours (80 MB per array).
MAX_SAMPLES = 10**7
#: Most times one evaluation takes (800 MB of floats): five times the simulator's
#: longest continuous trace.
MAX_EVALUATIONS = 10**8


def _time(name: str, value) -> float:
    return number(name, value, minimum=-MAX_TIME, maximum=MAX_TIME, unit="s")


def _position(name: str, value) -> float:
    return number(name, value, minimum=-MAX_POSITION, maximum=MAX_POSITION, unit="m")


class ObjectMotion:
    """Base of the object motions: ``motion(t) -> x_o`` in m, ``t`` in s."""

    def __call__(self, t):
        """The object position at the times ``t``.

        Parameters
        ----------
        t : float or array_like
            Times in s, any shape, each within ``±MAX_TIME``; at most
            :data:`MAX_EVALUATIONS` of them.

        Returns
        -------
        numpy.ndarray
            Positions in m, the shape of ``t``.

        Raises
        ------
        TypeError
            If a time is not a real number.
        ValueError
            If a time is NaN, infinite or beyond ``±MAX_TIME``, or there are too many.
        """
        t = _checks.real_values("t", t, unit="s", max_size=MAX_EVALUATIONS)
        if t.size and np.max(np.abs(t)) > MAX_TIME:
            raise ValueError(f"t must be within ±{MAX_TIME:g} s, got {t.flat[np.argmax(np.abs(t))]!r}")
        return self._eval(t)

    def _eval(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class Step(ObjectMotion):
    """A step of ``amplitude`` m at ``t0`` s (the object jumps, as in Fig. 4 and 8).

    Parameters
    ----------
    amplitude : float
        Height of the step, m, within ``±MAX_POSITION``.
    t0 : float
        When it happens, s, within ``±MAX_TIME``.

    Raises
    ------
    TypeError
        If a parameter is not a real number.
    ValueError
        If it is not finite or out of its range.
    """

    amplitude: float = 1.0
    t0: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", _position("amplitude", self.amplitude))
        object.__setattr__(self, "t0", _time("t0", self.t0))

    def _eval(self, t):
        return np.where(t >= self.t0, self.amplitude, 0.0)


@dataclass(frozen=True)
class Ramp(ObjectMotion):
    """Constant speed ``slope`` m/s from ``t0`` s (a part on a conveyor).

    Parameters
    ----------
    slope : float
        Speed, m/s, within ``±MAX_SPEED``.
    t0 : float
        When the motion starts, s, within ``±MAX_TIME``.

    Raises
    ------
    TypeError
        If a parameter is not a real number.
    ValueError
        If it is not finite or out of its range.
    """

    slope: float = 0.1
    t0: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "slope", number("slope", self.slope, minimum=-MAX_SPEED, maximum=MAX_SPEED,
                                                 unit="m/s"))
        object.__setattr__(self, "t0", _time("t0", self.t0))

    def _eval(self, t):
        return np.where(t >= self.t0, self.slope * (t - self.t0), 0.0)


@dataclass(frozen=True)
class Sinusoid(ObjectMotion):
    """``amplitude·sin(2π·frequency·(t - t0))`` m from ``t0`` s (frequency in Hz).

    Parameters
    ----------
    amplitude : float
        m, within ``±MAX_POSITION``.
    frequency : float
        Hz, from 0 to :data:`MAX_FREQUENCY`.
    t0 : float
        When the motion starts, s, within ``±MAX_TIME``.

    Raises
    ------
    TypeError
        If a parameter is not a real number.
    ValueError
        If it is not finite or out of its range.
    """

    amplitude: float = 0.05
    frequency: float = 0.5
    t0: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", _position("amplitude", self.amplitude))
        object.__setattr__(self, "frequency", number("frequency", self.frequency, minimum=0.0,
                                                     maximum=MAX_FREQUENCY, unit="Hz"))
        object.__setattr__(self, "t0", _time("t0", self.t0))

    def _eval(self, t):
        return np.where(t >= self.t0, self.amplitude * np.sin(2 * np.pi * self.frequency * (t - self.t0)), 0.0)


class Samples(ObjectMotion):
    """A recorded or generated trajectory, linearly interpolated between its samples.

    Parameters
    ----------
    t : array_like, shape (k,)
        Strictly increasing sample times in s, ``k >= 2``.
    x : array_like, shape (k,)
        Object positions in m, within ``±MAX_POSITION``. Before ``t[0]`` the position is
        ``x[0]``, after ``t[-1]`` it is ``x[-1]``.

    Raises
    ------
    TypeError
        If a time or position is not a real number.
    ValueError
        If ``t`` and ``x`` are not 1-D of the same length from 2 to
        :data:`MAX_SAMPLES`, hold a NaN, infinite or out-of-range value, or the times
        do not increase strictly.
    """

    def __init__(self, t, x):
        t = _checks.real_values("t", t, unit="s", allow_nan=True, allow_inf=True, max_size=MAX_SAMPLES)
        x = _checks.real_values("x", x, unit="m", allow_nan=True, allow_inf=True, max_size=MAX_SAMPLES)
        if t.ndim != 1 or x.shape != t.shape or t.size < 2:
            raise ValueError(f"t and x must be 1-D of the same length >= 2, got shapes {t.shape} and {x.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
            raise ValueError("sampled object motion contains NaN or infinite values")
        if np.max(np.abs(t)) > MAX_TIME or np.max(np.abs(x)) > MAX_POSITION:
            raise ValueError(f"sample times must be within ±{MAX_TIME:g} s and positions within "
                             f"±{MAX_POSITION:g} m")
        if np.any(np.diff(t) <= 0):
            raise ValueError("sample times must be strictly increasing")
        self.t = t
        self.x = x

    def _eval(self, t):
        return np.interp(t, self.t, self.x)

    def __repr__(self) -> str:
        return f"Samples({self.t.size} samples over {self.t[0]:g}…{self.t[-1]:g} s)"




def as_motion(x_o) -> ObjectMotion:
    """Accept an :class:`ObjectMotion`, a number (a step at 0) or ``(t, x)`` samples.

    Parameters
    ----------
    x_o : ObjectMotion, float or (array_like, array_like)
        A motion; a number, the amplitude in m of a step at t = 0; or a pair ``(t, x)``
        of sample times (s) and positions (m) for :class:`Samples`.

    Returns
    -------
    ObjectMotion

    Raises
    ------
    TypeError
        If ``x_o`` is none of these.
    ValueError
        If the step or the samples are out of range (see :class:`Step` and
        :class:`Samples`).
    """
    if isinstance(x_o, ObjectMotion):
        return x_o
    if is_number(x_o):
        return Step(_position("x_o", x_o))
    if isinstance(x_o, tuple) and len(x_o) == 2:
        return Samples(*x_o)
    raise TypeError(
        "x_o must be an object motion (labkit.motion.Step/ramp/sinusoid/samples), a number "
        f"(a step) or a (t, x) pair of arrays; got {type(x_o).__name__}"
    )
