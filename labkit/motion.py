"""Object motions ``x_o(t)``: what the camera has to follow (Fig. 3's input).

Each motion is a callable object: ``motion(t)`` gives the object position in m at the
times ``t`` in s (any shape). The object is at rest at 0 before ``t0``. Negative times
are allowed on purpose: ``t0 < 0`` is an object already moving when the run starts at
t = 0, and recorded samples may start before it. NaN times are refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit._checks import is_number, number

__all__ = ["ObjectMotion", "Step", "Ramp", "Sinusoid", "Samples", "step", "ramp", "sinusoid", "samples", "as_motion"]


class ObjectMotion:
    """Base of the object motions: ``motion(t) -> x_o`` in m, ``t`` in s."""

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        if np.any(np.isnan(t)):
            raise ValueError("object motion evaluated at NaN times")
        return self._eval(t)

    def _eval(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class Step(ObjectMotion):
    """A step of ``amplitude`` m at ``t0`` s (the object jumps, as in Fig. 4 and 8)."""

    amplitude: float = 1.0
    t0: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", number("amplitude", self.amplitude))
        object.__setattr__(self, "t0", number("t0", self.t0))

    def _eval(self, t):
        return np.where(t >= self.t0, self.amplitude, 0.0)


@dataclass(frozen=True)
class Ramp(ObjectMotion):
    """Constant speed ``slope`` m/s from ``t0`` s (a part on a conveyor)."""

    slope: float = 0.1
    t0: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "slope", number("slope", self.slope))
        object.__setattr__(self, "t0", number("t0", self.t0))

    def _eval(self, t):
        return np.where(t >= self.t0, self.slope * (t - self.t0), 0.0)


@dataclass(frozen=True)
class Sinusoid(ObjectMotion):
    """``amplitude·sin(2π·frequency·(t - t0))`` m from ``t0`` s (frequency in Hz)."""

    amplitude: float = 0.05
    frequency: float = 0.5
    t0: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", number("amplitude", self.amplitude))
        object.__setattr__(self, "frequency", number("frequency", self.frequency))
        object.__setattr__(self, "t0", number("t0", self.t0))
        if self.frequency < 0:
            raise ValueError(f"frequency must be >= 0 Hz, got {self.frequency}")

    def _eval(self, t):
        return np.where(t >= self.t0, self.amplitude * np.sin(2 * np.pi * self.frequency * (t - self.t0)), 0.0)


class Samples(ObjectMotion):
    """A recorded or generated trajectory, linearly interpolated between its samples.

    Parameters
    ----------
    t : array_like, shape (k,)
        Strictly increasing sample times in s, ``k >= 2``.
    x : array_like, shape (k,)
        Object positions in m. Before ``t[0]`` the position is ``x[0]``, after ``t[-1]``
        it is ``x[-1]``.
    """

    def __init__(self, t, x):
        t = np.asarray(t, dtype=float)
        x = np.asarray(x, dtype=float)
        if t.ndim != 1 or x.shape != t.shape or t.size < 2:
            raise ValueError(f"t and x must be 1-D of the same length >= 2, got shapes {t.shape} and {x.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
            raise ValueError("sampled object motion contains NaN or infinite values")
        if np.any(np.diff(t) <= 0):
            raise ValueError("sample times must be strictly increasing")
        self.t = t
        self.x = x

    def _eval(self, t):
        return np.interp(t, self.t, self.x)

    def __repr__(self) -> str:
        return f"Samples({self.t.size} samples over {self.t[0]:g}…{self.t[-1]:g} s)"


step = Step
ramp = Ramp
sinusoid = Sinusoid
samples = Samples


def as_motion(x_o) -> ObjectMotion:
    """Accept an :class:`ObjectMotion`, a number (a step at 0) or ``(t, x)`` samples."""
    if isinstance(x_o, ObjectMotion):
        return x_o
    if is_number(x_o):
        return Step(float(x_o))
    if isinstance(x_o, tuple) and len(x_o) == 2:
        return Samples(*x_o)
    raise TypeError(
        "x_o must be an object motion (labkit.motion.step/ramp/sinusoid/samples), a number "
        f"(a step) or a (t, x) pair of arrays; got {type(x_o).__name__}"
    )
