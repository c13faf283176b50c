"""A discrete PID with anti-windup (§4.2's PID + Smith). Import it from :mod:`labkit.controllers`."""

from __future__ import annotations

import math

import control

from labkit._checks import number
from labkit.controllers._base import DEFAULT_DT, _period


class PID:
    """A discrete PID with a filtered derivative and conditional-integration anti-windup.

    ::

        P_k = Kp e_k
        I_k = I_{k-1} + Ki dt e_k                   (backward Euler; frozen, see below)
        D_k = α D_{k-1} + Kd (e_k - e_{k-1}) / (Tf + dt),   α = Tf / (Tf + dt)
        u_k = clip(P_k + I_k + D_k, u_min, u_max)

    Anti-windup: when the unclipped command is beyond a limit and this step's
    integration would push it further out, the integrator keeps its previous value.

    Parameters
    ----------
    Kp : float
        Proportional gain, command unit per error unit ((m/tick)/m here).
    Ki : float
        Integral gain, per second.
    Kd : float
        Derivative gain, seconds.
    dt : float
        Sampling period, s.
    Tf : float
        Derivative filter time constant, s (0: a plain backward difference).
    u_min, u_max : float, optional
        Command limits (for the ALTER level: the speed limit as m/tick).

    Raises
    ------
    TypeError
        If a gain, a time or a limit is not a real number.
    ValueError
        If one is not finite, ``dt`` is not positive, ``Tf`` is negative, or
        ``u_min >= u_max``.
    """

    def __init__(self, Kp=0.0, Ki=0.0, Kd=0.0, dt=DEFAULT_DT, Tf=0.0, u_min=None, u_max=None):
        self.Kp = number("Kp", Kp, unit="(m/tick)/m")
        self.Ki = number("Ki", Ki, unit="(m/tick)/(m·s)")
        self.Kd = number("Kd", Kd, unit="(m/tick)·s/m")
        self.Tf = number("Tf", Tf, minimum=0.0, unit="s")
        self.dt = _period(dt)
        lo = number("u_min", u_min, unit="m/tick", allow_none=True)
        hi = number("u_max", u_max, unit="m/tick", allow_none=True)
        lo = -math.inf if lo is None else lo
        hi = math.inf if hi is None else hi
        if not lo < hi:
            raise ValueError(f"need u_min < u_max, got u_min={u_min!r}, u_max={u_max!r}")
        self.u_min, self.u_max = lo, hi
        self._alpha = self.Tf / (self.Tf + self.dt)
        self._beta = self.Kd / (self.Tf + self.dt)
        self.reset()

    @property
    def linear(self) -> bool:
        """Whether the PID is linear: it is when it has no command limits."""
        return self.u_min == -math.inf and self.u_max == math.inf

    def reset(self) -> None:
        """Forget the past: integrator, derivative filter and previous error are zero."""
        self._i = 0.0
        self._d = 0.0
        self._e = 0.0

    @property
    def integral_state(self) -> float:
        """The integrator's value ``I_k`` (command unit), after the last :meth:`step`."""
        return self._i

    def step(self, error: float) -> float:
        """Feed the error of this step, return the (clipped) command.

        Parameters
        ----------
        error : float
            ``e_k``, finite.

        Returns
        -------
        float
            ``u_k = clip(P_k + I_k + D_k, u_min, u_max)``.

        Raises
        ------
        TypeError, ValueError
            If ``error`` is not a real number, or not finite.
        """
        e = error if type(error) is float and math.isfinite(error) else number("error", error, unit="m")
        d = self._alpha * self._d + self._beta * (e - self._e)
        di = self.Ki * self.dt * e
        i = self._i + di
        v = self.Kp * e + i + d
        if (v > self.u_max and di > 0) or (v < self.u_min and di < 0):
            i = self._i
            v = self.Kp * e + i + d
        self._i, self._d, self._e = i, d, e
        return min(max(v, self.u_min), self.u_max)

    def to_tf(self) -> control.TransferFunction:
        """``Kp + Ki dt z/(z-1) + (Kd/(Tf+dt)) (z-1)/(z-α)`` (unsaturated).

        Terms with a zero gain are left out rather than added as ``0/(z-1)``, which
        would put a spurious pole at z = 1 into every loop built from it.
        """
        dt = self.dt
        tf = control.tf([self.Kp], [1], dt)
        if self.Ki != 0:
            tf = tf + control.tf([self.Ki * dt, 0], [1, -1], dt)
        if self.Kd != 0:
            tf = tf + control.tf([self._beta, -self._beta], [1, -self._alpha], dt)
        return tf

    def __repr__(self) -> str:
        limits = f"u_min={self.u_min}, u_max={self.u_max}"
        return f"PID(Kp={self.Kp}, Ki={self.Ki}, Kd={self.Kd}, dt={self.dt}, Tf={self.Tf}, {limits})"
