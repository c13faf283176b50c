"""The paper's general controller form (§3.3) and the designs that are nothing more.

:class:`DifferenceEquation`, :func:`proportional` and :class:`PolePlacement`, with the
helpers the other controller modules share. Import them from :mod:`labkit.controllers`.
"""

from __future__ import annotations

import math

import control
import numpy as np

from labkit import _checks, params
from labkit._checks import number
from labkit.polynomials import as_poly

#: Default sampling period of a visual-level controller, s: ``T2 = 5·T1`` (§3.2).
DEFAULT_DT = params.N_EXPERIMENT * params.T1


def _period(dt) -> float:
    return number("dt", dt, minimum=0.0, strict=True, unit="s")


def _num_den(sys) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of a SISO transfer function, leading zeros trimmed."""
    num = as_poly(np.asarray(sys.num[0][0], float), "numerator")
    den = as_poly(np.asarray(sys.den[0][0], float), "denominator")
    return num, den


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

    Raises
    ------
    TypeError, ValueError
        If a coefficient or ``dt`` is not a real number, or not finite, ``dt`` is not
        positive, or the order exceeds :data:`MAX_ORDER`.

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
        TypeError, ValueError
            If ``error`` is not a real number, or not finite.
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

    Raises
    ------
    TypeError, ValueError
        As :class:`DifferenceEquation`, for ``q``, ``p`` and ``dt``.
    """

    def __init__(self, q, p, dt, poles, plant, condition):
        q = _checks.real_array("b", q)  # the numerator's weights are b of the difference equation
        p = _checks.real_array("p", p)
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
