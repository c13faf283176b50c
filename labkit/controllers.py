"""Controllers of the visual level, in the paper's difference-equation form (§3.3).

Every controller here has the three methods the simulators use: ``step(error) ->
command``, ``reset()`` and ``to_tf()``.
"""

from __future__ import annotations

import math
from collections import deque

import control
import numpy as np

__all__ = ["DifferenceEquation", "proportional"]


class DifferenceEquation:
    """The paper's general controller (§3.3), one coordinate::

        x^u_k = a1 x^u_{k-1} + … + an x^u_{k-n} + b0 x_k + b1 x_{k-1} + … + bm x_{k-m}

    ``x_k`` is the error fed in at step ``k``, ``x^u_k`` the command returned.

    Parameters
    ----------
    b : sequence of float
        ``[b0, b1, …, bm]``, the weights of the current and past errors.
    a : sequence of float, optional
        ``[a1, …, an]``, the weights of the past commands (the paper's sign: added).
    dt : float
        Sampling period in s (``T2`` for the visual level).

    Notes
    -----
    The transfer function is ``(b0 + b1 z^-1 + … ) / (1 - a1 z^-1 - … - an z^-n)``.
    """

    def __init__(self, b, a=(), dt: float = 0.14):
        b = np.atleast_1d(np.asarray(b, dtype=float))
        a = np.atleast_1d(np.asarray(a, dtype=float)) if len(a) else np.zeros(0)
        if b.ndim != 1 or b.size == 0:
            raise ValueError("b must be a non-empty 1-D sequence [b0, b1, …, bm]")
        if a.ndim != 1:
            raise ValueError("a must be a 1-D sequence [a1, …, an]")
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))):
            raise ValueError("controller coefficients must be finite")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.b = b
        self.a = a
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        """Forget the past: all previous errors and commands are zero."""
        self._x = deque([0.0] * (len(self.b) - 1), maxlen=max(len(self.b) - 1, 0))
        self._u = deque([0.0] * len(self.a), maxlen=len(self.a))

    def step(self, error: float) -> float:
        """Feed the error of this step, return the command of this step."""
        e = float(error)
        if not math.isfinite(e):
            raise ValueError(f"controller input must be finite, got {error!r}")
        u = self.b[0] * e
        for bi, xi in zip(self.b[1:], self._x):
            u += bi * xi
        for ai, ui in zip(self.a, self._u):
            u += ai * ui
        if self._x.maxlen:
            self._x.appendleft(e)
        if self._u.maxlen:
            self._u.appendleft(u)
        return u

    def to_tf(self) -> control.TransferFunction:
        """The controller as a python-control transfer function at ``dt``."""
        order = max(len(self.b) - 1, len(self.a))
        num = np.zeros(order + 1)
        num[: len(self.b)] = self.b
        den = np.zeros(order + 1)
        den[0] = 1.0
        den[1 : len(self.a) + 1] = -self.a
        return control.tf(num, den, self.dt)

    def __repr__(self) -> str:
        return f"DifferenceEquation(b={self.b.tolist()}, a={self.a.tolist()}, dt={self.dt})"


def proportional(K: float, dt: float) -> DifferenceEquation:
    """A proportional controller ``x^u_k = K x_k`` at period ``dt`` (s)."""
    K = float(K)
    if not math.isfinite(K):
        raise ValueError(f"gain must be finite, got {K!r}")
    return DifferenceEquation([K], (), dt)
