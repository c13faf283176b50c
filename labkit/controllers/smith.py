"""The Smith predictor around a primary controller (§4.2). Import it from :mod:`labkit.controllers`."""

from __future__ import annotations

import math

import control
import numpy as np

from labkit import _checks
from labkit._checks import number
from labkit.controllers._base import DifferenceEquation, _num_den
from labkit.controllers.protocol import as_controller

#: Largest delay of a :class:`SmithPredictor`, in samples (28 s at T2 = 0.14 s). Its
#: transfer function has a pole per delay sample, and finding them grows with the cube.
MAX_DELAY_SAMPLES = 200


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

        Raises
        ------
        TypeError, ValueError
            If ``error`` is not a real number, or not finite.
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
