"""Controllers of the visual level, in the paper's difference-equation form (§3.3, §4.2).

Every controller follows one contract, :class:`Controller`: ``step(error) -> command``
(the error seen at this T2 instant, m, in; the increment per T1 tick, m/tick, out, as a
Python ``float``), ``reset()`` (zero initial conditions), ``to_tf()`` (the controller as
a python-control ``TransferFunction``; for one with saturation, its linear part) and
``dt`` (the period it was designed for, s). :func:`as_controller` turns a gain, a
transfer function or such an object into a controller; the simulators, the batch mode
and :mod:`labkit.analysis` all take controllers through it.

Here: :class:`DifferenceEquation` (§3.3's form), :func:`proportional`, :class:`PolePlacement`
(eq. 2, from :func:`labkit.design.pole_placement`), :class:`SmithPredictor` and :class:`PID`
(python-control has neither); designing is :mod:`labkit.design`, checking :mod:`labkit.analysis`.

Sign convention: negative feedback, ``u = C(z)·e`` with ``e = r - y``; a closed loop
with plant ``P`` is ``control.feedback(C.to_tf() * P, 1)``.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import control
import numpy as np

from labkit import _checks, params
from labkit._checks import is_number, number
from labkit.polynomials import as_poly

__all__ = [
    "Controller",
    "as_controller",
    "retimed",
    "DifferenceEquation",
    "proportional",
    "PolePlacement",
    "SmithPredictor",
    "PID",
]

#: Default sampling period of a visual-level controller, s: ``T2 = 5·T1`` (§3.2).
DEFAULT_DT = params.N_EXPERIMENT * params.T1

#: Largest delay of a :class:`SmithPredictor`, in samples (28 s at T2 = 0.14 s). Its
#: transfer function has a pole per delay sample, and finding them grows with the cube.
MAX_DELAY_SAMPLES = 200


@runtime_checkable
class Controller(Protocol):
    """What labkit takes as a controller of the visual level (see the module docstring)."""

    dt: float

    def step(self, error: float) -> float: ...  # error in m -> command in m/tick
    def reset(self) -> None: ...
    def to_tf(self) -> control.TransferFunction: ...


def _period(dt) -> float:
    return number("dt", dt, minimum=0.0, strict=True, unit="s")


def _num_den(sys) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of a SISO transfer function, leading zeros trimmed."""
    num = as_poly(np.asarray(sys.num[0][0], float), "numerator")
    den = as_poly(np.asarray(sys.den[0][0], float), "denominator")
    return num, den


def as_controller(controller, dt: float | None = None) -> Controller:
    """A controller of the contract, from a gain, a transfer function or a controller.

    Parameters
    ----------
    controller : float, control.TransferFunction or Controller
        A real number is a proportional gain, (m/tick)/m; a discrete SISO transfer
        function becomes its :class:`DifferenceEquation`; an object with ``step``,
        ``reset``, ``to_tf`` and a numeric ``dt`` is returned as it is.
    dt : float, optional
        The period the controller is to run at, s. A gain gets it (default
        :data:`DEFAULT_DT`); a controller that states another one is refused.

    Returns
    -------
    Controller

    Raises
    ------
    TypeError
        If ``controller`` is none of the above (a string, a complex, an object lacking one).
    ValueError
        If ``dt`` is not a positive number of seconds, or the controller was designed
        for another period (a design for another ``n`` would run at the wrong rate).
    """
    dt = None if dt is None else _period(dt)
    if is_number(controller):
        return proportional(controller, DEFAULT_DT if dt is None else dt)
    if isinstance(controller, (control.TransferFunction, control.StateSpace)):
        controller = DifferenceEquation.from_tf(controller)
    missing = [m for m in ("step", "reset", "to_tf") if not callable(getattr(controller, m, None))]
    own = getattr(controller, "dt", None)
    if missing or not is_number(own):
        lacks = ", ".join([f"{m}()" for m in missing] + ([] if is_number(own) else ["a numeric dt"]))
        raise TypeError(
            "controller must be a gain (a real number), a discrete transfer function or an "
            "object with step(error), reset(), to_tf() and dt (labkit.controllers); "
            f"got {type(controller).__name__}, which lacks {lacks}"
        )
    if dt is not None and not math.isclose(float(own), dt, rel_tol=1e-9):
        raise ValueError(
            f"the controller was designed for dt = {float(own):g} s but runs at {dt:g} s; "
            "design it for this period (for the visual level: T2 = n·T1 of this n)"
        )
    return controller


def retimed(controller, dt: float) -> "DifferenceEquation":
    """The same difference equation run at another period: what a linear controller
    designed for one ``n`` does when the loop runs at another. (The simulators refuse a
    controller whose ``dt`` is not their T2; this runs one there on purpose.)

    Parameters
    ----------
    controller : Controller or float
        A linear controller (or a gain), anything :func:`as_controller` takes.
    dt : float
        The new period, s.

    Returns
    -------
    DifferenceEquation

    Raises
    ------
    TypeError
        If ``controller`` is not a controller.
    ValueError
        If it is not linear, or ``dt`` is not a positive number of seconds.
    """
    c = as_controller(controller)
    if not getattr(c, "linear", False):
        raise ValueError(f"only a linear controller can be retimed, and {c!r} is not")
    de = c if isinstance(c, DifferenceEquation) else DifferenceEquation.from_tf(c.to_tf())
    return DifferenceEquation(de.b, de.a, dt)


class DifferenceEquation:
    """The paper's general controller (§3.3), one coordinate::

        x^u_k = a1 x^u_{k-1} + … + an x^u_{k-n} + b0 x_k + b1 x_{k-1} + … + bm x_{k-m}

    ``x_k`` is the error fed in at step ``k``, ``x^u_k`` the command returned.

    Parameters
    ----------
    b : sequence of float, shape (m + 1,)
        ``[b0, b1, …, bm]``, the weights of the current and past errors.
    a : sequence of float, shape (n,), optional
        ``[a1, …, an]``, the weights of the past commands (the paper's sign: added).
    dt : float
        Sampling period in s (``T2`` for the visual level; default ``5·T1`` = 0.14 s).

    Notes
    -----
    The transfer function is ``(b0 + b1 z^-1 + … + bm z^-m) / (1 - a1 z^-1 - … - an z^-n)``.
    ``step`` works on Python floats (no numpy per call): it runs once per T2 in a loop.
    """

    #: Its output is a linear function of its inputs (the batch simulator needs that).
    linear = True

    def __init__(self, b, a=(), dt: float = DEFAULT_DT):
        b = _checks.real_array("b", b, max_size=MAX_ORDER + 1)
        a = _checks.real_array("a", a, nonempty=False, max_size=MAX_ORDER)
        self.dt = _period(dt)
        self._b = tuple(float(v) for v in b)
        self._a = tuple(float(v) for v in a)
        self.reset()

    @property
    def b(self) -> np.ndarray:
        """``[b0, …, bm]`` (a copy)."""
        return np.array(self._b)

    @property
    def a(self) -> np.ndarray:
        """``[a1, …, an]`` (a copy)."""
        return np.array(self._a)

    @classmethod
    def from_tf(cls, tf) -> "DifferenceEquation":
        """The difference equation of a proper discrete SISO transfer function.

        Parameters
        ----------
        tf : control.TransferFunction
            Discrete, SISO, ``deg num <= deg den`` (causal).

        Raises
        ------
        TypeError
            If ``tf`` is not a python-control system.
        ValueError
            If ``tf`` is improper (it would need future errors) or not discrete.
        """
        tf = _checks.discrete_siso(tf, "tf")
        num, den = _num_den(tf)
        if len(num) > len(den):
            raise ValueError(
                f"the transfer function is improper (numerator degree {len(num) - 1} > "
                f"denominator degree {len(den) - 1}): a causal controller needs deg num <= deg den"
            )
        num = np.concatenate([np.zeros(len(den) - len(num)), num]) / den[0]
        a = -den[1:] / den[0]
        b = np.trim_zeros(num, "b") if np.any(num) else np.zeros(1)
        a = np.trim_zeros(a, "b")
        return cls(b if b.size else np.zeros(1), a, float(tf.dt))

    def reset(self) -> None:
        """Forget the past: all previous errors and commands are zero."""
        self._x = [0.0] * (len(self._b) - 1)
        self._u = [0.0] * len(self._a)

    def step(self, error: float) -> float:
        """Feed the error of this step (m), return the command of this step (m/tick).

        Parameters
        ----------
        error : float
            The error ``x_k`` of this step, finite.

        Returns
        -------
        float
            The command ``x^u_k``.

        Raises
        ------
        TypeError
            If ``error`` is not a real number.
        ValueError
            If it is not finite.
        """
        e = error if type(error) is float and math.isfinite(error) else number("error", error, unit="m")
        b = self._b
        u = b[0] * e
        x = self._x
        for i in range(len(x)):
            u += b[i + 1] * x[i]
        us = self._u
        for i, ai in enumerate(self._a):
            u += ai * us[i]
        if x:
            x.pop()
            x.insert(0, e)
        if us:
            us.pop()
            us.insert(0, u)
        return u

    def _z_polys(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator in descending powers of z, both of the order's degree."""
        order = max(len(self._b) - 1, len(self._a))
        num = np.zeros(order + 1)
        num[: len(self._b)] = self._b
        den = np.zeros(order + 1)
        den[0] = 1.0
        den[1: len(self._a) + 1] = -np.asarray(self._a)
        return num, den

    def to_tf(self) -> control.TransferFunction:
        """The controller as a python-control transfer function at ``dt``."""
        num, den = self._z_polys()
        return control.tf(num, den, self.dt)

    def __repr__(self) -> str:
        return f"DifferenceEquation(b={list(self._b)}, a={list(self._a)}, dt={self.dt})"

#: Largest order of a :class:`DifferenceEquation` (past errors or past commands kept):
#: far above any design here (eq. 2 has order 2), small enough to step quickly.
MAX_ORDER = 64


def proportional(K: float, dt: float = DEFAULT_DT) -> DifferenceEquation:
    """A proportional controller ``x^u_k = K x_k`` at period ``dt``.

    Parameters
    ----------
    K : float
        The gain, (m/tick)/m: the increment per T1 tick per metre of error.
    dt : float
        Sampling period, s (default ``5·T1`` = 0.14 s).

    Returns
    -------
    DifferenceEquation

    Raises
    ------
    TypeError
        If ``K`` or ``dt`` is not a real number.
    ValueError
        If ``K`` is not finite or ``dt`` not positive.
    """
    return DifferenceEquation([number("K", K, unit="(m/tick)/m")], (), dt)


class PolePlacement(DifferenceEquation):
    """A pole-placement controller: a :class:`DifferenceEquation` that remembers its design.

    Made by :func:`labkit.design.pole_placement`; each parameter is kept as the
    attribute of the same name.

    Parameters
    ----------
    q : array_like
        ``[q0, q1, …]``: numerator in powers of ``z^-1`` (eq. 2's ``q0 + q1 z^-1 + …``).
    p : array_like
        ``[1, p1, p2, …]``: denominator in powers of ``z^-1``, including any fixed
        factor such as the integrator's ``1 - z^-1``.
    dt : float
        Sampling period, s.
    poles : array_like of complex
        The requested closed-loop poles.
    plant : control.TransferFunction
        The plant it was designed for.
    condition : float
        Condition number of the Sylvester system that was solved.
    """

    def __init__(self, q, p, dt, poles, plant, condition):
        q = np.asarray(q, float)
        p = np.asarray(p, float)
        super().__init__(q, -p[1:], dt)
        self.q = q
        self.p = p
        self.poles = np.asarray(poles, complex)
        self.plant = plant
        self.condition = float(condition)

    @property
    def p1(self) -> float:
        """Eq. (2)'s ``p1``: the coefficient of ``z^-1`` in the denominator (0 if absent)."""
        return float(self.p[1]) if len(self.p) > 1 else 0.0

    @property
    def p2(self) -> float:
        """Eq. (2)'s ``p2``: the coefficient of ``z^-2`` in the denominator (0 if absent)."""
        return float(self.p[2]) if len(self.p) > 2 else 0.0

    def __repr__(self) -> str:
        return f"PolePlacement(q={self.q.tolist()}, p={self.p.tolist()}, dt={self.dt})"


# --- Smith predictor ---------------------------------------------------------------


class SmithPredictor:
    """A Smith predictor around a primary controller, usable as a controller.

    With the delay-free model ``G_m`` and the delay ``d`` (samples), the primary
    controller ``C`` is fed the corrected error::

        e'_k = e_k - (ŷ_k - ŷ_{k-d}),   ŷ = G_m·u

    so that with a perfect model (plant ``= z^-d G_m``) the loop behaves as ``C`` on
    ``G_m`` with the output delayed by ``d`` samples. As a transfer function,
    ``C_s = C / (1 + C·G_m·(1 - z^-d))``.

    Parameters
    ----------
    primary : Controller or float
        For example :func:`proportional` or a :class:`PID` (a number is a gain), at the
        model's ``dt``.
    model : control.TransferFunction
        Delay-free model ``G_m``, strictly proper, at the primary's ``dt``.
    delay : int
        Delay ``d`` in samples, 1 … :data:`MAX_DELAY_SAMPLES`.

    Raises
    ------
    TypeError
        If ``primary`` is not a controller, ``model`` not a python-control system, or
        ``delay`` not an integer.
    ValueError
        If the periods differ, the model is not discrete SISO or not strictly proper,
        or ``delay`` is out of range.

    Notes
    -----
    For the paper's loop: ``SmithPredictor(proportional(K), models.reduced_plant(5), 1)``,
    the model being ``G'_robot`` and the delay the one-T2 vision delay, since
    ``design_plant(5) = z^-1 · reduced_plant(5)``.

    With an integrating model such as the paper's, the Smith predictor rejects a
    constant *input* disturbance only with a steady error; reference steps, the
    paper's test, are not affected.
    """

    def __init__(self, primary, model, delay: int):
        G = _checks.discrete_siso(model, "model")
        primary = as_controller(primary, float(G.dt))
        dt = float(G.dt)
        delay = _checks.integer("delay", delay, minimum=1, maximum=MAX_DELAY_SAMPLES, unit="samples")
        num, den = _num_den(G)
        if len(num) >= len(den):
            raise ValueError(
                "the Smith predictor's model must be strictly proper (deg num < deg den), or "
                "the predictor forms an algebraic loop with the primary; move one sample of "
                "delay from `delay` into the model"
            )
        self.primary = primary
        self.model = G
        self.delay = int(delay)
        self.dt = dt
        # G_m·z as a difference equation: fed u_k, it returns the next prediction ŷ_{k+1}
        num = np.concatenate([np.zeros(len(den) - len(num)), num]) / den[0]
        self._ahead = DifferenceEquation(num[1:], -den[1:] / den[0], dt)
        self.reset()

    @property
    def linear(self) -> bool:
        """Whether the whole predictor is linear: it is when its primary is."""
        return bool(getattr(self.primary, "linear", False))

    def reset(self) -> None:
        """Forget the past: reset the primary controller, the model and its delay line."""
        self.primary.reset()
        self._ahead.reset()
        self._y_hat = 0.0
        self._hist = [0.0] * self.delay

    def step(self, error: float) -> float:
        """Feed the measured error of this step, return the primary's command.

        Parameters
        ----------
        error : float
            ``e_k`` (m), finite.

        Returns
        -------
        float
            The command ``u_k`` (m/tick), computed by the primary from the corrected
            error ``e_k - (ŷ_k - ŷ_{k-d})``.
        """
        e = error if type(error) is float and math.isfinite(error) else number("error", error, unit="m")
        y_hat = self._y_hat
        y_old = self._hist[-1]
        u = float(self.primary.step(e - (y_hat - y_old)))
        self._y_hat = self._ahead.step(u)
        self._hist.pop()
        self._hist.insert(0, y_hat)
        return u

    #: Distance within which :meth:`to_tf` cancels a pole against a zero. The exact
    #: algebra leaves one such pair at z = 1 whenever the model integrates (both
    #: ``G_m``'s denominator and ``1 - z^-d`` vanish there); it comes out of the root
    #: finder within ~1e-15, so this is far from cancelling anything real.
    CANCEL_TOL = 1e-7

    def to_tf(self) -> control.TransferFunction:
        """``C / (1 + C·G_m·(1 - z^-d))`` (linear part of the primary).

        With ``C = N_c/D_c`` and ``G_m = N_g/D_g``:
        ``C_s = N_c D_g z^d / (D_c D_g z^d + N_c N_g (z^d - 1))``, with the pole-zero pair
        at z = 1 of an integrating model cancelled (see :attr:`CANCEL_TOL`).
        """
        C = self.primary.to_tf()
        Nc, Dc = (np.asarray(x, float) for x in (C.num[0][0], C.den[0][0]))
        Ng, Dg = _num_den(self.model)
        zd = np.concatenate([[1.0], np.zeros(self.delay)])
        zd_minus_1 = zd.copy()
        zd_minus_1[-1] -= 1.0
        num = np.polymul(np.polymul(Nc, Dg), zd)
        den = np.polyadd(np.polymul(np.polymul(Dc, Dg), zd), np.polymul(np.polymul(Nc, Ng), zd_minus_1))
        return control.minreal(control.tf(num, den, self.dt), tol=self.CANCEL_TOL, verbose=False)

    def __repr__(self) -> str:
        return f"SmithPredictor(primary={self.primary!r}, delay={self.delay}, dt={self.dt})"


# --- PID -----------------------------------------------------------------------------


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
