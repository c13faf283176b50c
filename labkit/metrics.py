"""Step- and ramp-response metrics of a closed loop: rise time, settling time, overshoot, undershoot, IAE.

Two entry points for each kind of test input:

* from samples (:func:`step_metrics`, :func:`ramp_metrics`): any time series, for example
  the camera position of the multirate simulator; whether the loop is stable cannot be
  told from a finite record, so ``stable`` is ``None`` and ``settled`` says whether the
  response settled within the record;
* from a discrete closed-loop transfer function (:func:`loop_step_metrics`,
  :func:`loop_ramp_metrics`): stability is decided from the poles first; an unstable
  loop is reported as ``stable=False`` with every metric ``None``, never simulated.

Definitions (the usual ones, as in MATLAB's ``stepinfo``)
---------------------------------------------------------
final value ``y_f``
    the exact DC gain for a transfer function; the last sample for a record.
rise time
    from 10 % to 90 % of the way from the initial value to ``y_f`` (crossings linearly
    interpolated between samples), in s.
settling time
    the time of the first sample after which ``|y - y_f|`` stays within
    :data:`SETTLING_BAND` (2 %) of ``|y_f - y_0|``, in s, measured from the first sample.
overshoot
    ``max(0, (peak - y_f) / (y_f - y_0))`` in percent.
undershoot
    ``max(0, (y_0 - trough) / (y_f - y_0))`` in percent, ``trough`` the response's
    extreme on the side of ``y_0`` away from ``y_f`` (its minimum for a rising step):
    how far the response first goes the wrong way, as MATLAB's ``stepinfo`` reports it.
    A loop can undershoot by many times the step and still have no overshoot, so
    read both.
IAE
    ``Σ |r_k - y_k| (t_{k+1} - t_k)`` (left rectangles), in the reference's unit times
    seconds; a record's last sample contributes nothing. This is the exact integral of
    the error *as a sampled-data controller sees it* (each sample held until the next);
    for a continuous signal it is only a quadrature, off by up to the change of the
    error over one sample period. So an IAE from T2 samples and one from a finely
    sampled continuous signal differ even for the same motion: for P control with
    K = 0.05 on the multirate model, 28.4 mm·s from the T2 samples, 25.0 mm·s from
    the continuous camera position. Compare IAEs only between records sampled alike.
steady-state error
    ``r - y_f`` for a step; the limit of ``r(t) - y(t)`` for a ramp, in the reference's
    unit (``inf`` if the loop is stable but the error grows without bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.signal import lfilter

from labkit import _checks
from labkit._checks import number
from labkit.analysis import _check_loop, is_stable

__all__ = [
    "SETTLING_BAND",
    "StepMetrics",
    "RampMetrics",
    "step_metrics",
    "ramp_metrics",
    "loop_step_metrics",
    "loop_ramp_metrics",
]

#: Settling band, as a fraction of the step: the "2 % settling time".
SETTLING_BAND = 0.02

#: Longest response a ``duration`` may ask for, in samples (at T2 = 0.14 s, 39 hours).
MAX_RECORD = 10**6

#: Longest response :func:`loop_step_metrics` simulates, in samples, when the poles
#: are so slow that settling would take longer; the metrics then say ``settled=False``.
MAX_SAMPLES = 20000


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of a step response (see the module docstring for the definitions).

    Attributes
    ----------
    stable : bool or None
        ``True``/``False`` from the closed-loop poles; ``None`` when computed from a
        record alone.
    settled : bool
        The response entered the settling band and stayed there within the record.
    rise_time : float or None
        10-90 % rise time in s; ``None`` if not reached.
    settling_time : float or None
        2 % settling time in s; ``None`` if the response did not settle.
    overshoot : float or None
        Percent of the step.
    peak : float or None
        Largest value of the response, in the output's unit.
    iae : float or None
        Integral of the absolute error, output unit × s (over the record).
    steady_state_error : float or None
        Reference minus final value, output unit.
    undershoot : float or None
        Percent of the step by which the response goes the wrong way, beyond its
        initial value away from the final one (see the module docstring); ``None``
        when ``overshoot`` is.
    """

    stable: bool | None
    settled: bool
    rise_time: float | None
    settling_time: float | None
    overshoot: float | None
    peak: float | None
    iae: float | None
    steady_state_error: float | None
    undershoot: float | None = None

    @classmethod
    def unstable(cls) -> "StepMetrics":
        """The metrics of a loop that does not settle: every number ``None``."""
        return cls(False, False, None, None, None, None, None, None)

    def as_dict(self) -> dict:
        """Plain ``dict`` of the fields (floats or ``None``), for JSON."""
        return dict(self.__dict__)


@dataclass(frozen=True)
class RampMetrics:
    """Metrics of the response to a ramp ``r(t) = slope·t``.

    Attributes
    ----------
    stable : bool or None
        As in :class:`StepMetrics`.
    settled : bool
        The tracking error converged within the record.
    steady_state_error : float or None
        The tracking error it converges to (``r - y``, output unit); ``inf`` for a
        stable loop that cannot follow a ramp (its error grows linearly).
    max_error : float or None
        Largest ``|r - y|`` over the record, output unit.
    iae : float or None
        Integral of ``|r - y|`` over the record, output unit × s.
    """

    stable: bool | None
    settled: bool
    steady_state_error: float | None
    max_error: float | None
    iae: float | None

    @classmethod
    def unstable(cls) -> "RampMetrics":
        """The metrics of an unstable loop: ``stable=False``, every number ``None``.

        Returns
        -------
        RampMetrics
        """
        return cls(False, False, None, None, None)

    def as_dict(self) -> dict:
        """Plain ``dict`` of the fields (floats or ``None``), for JSON."""
        return dict(self.__dict__)


def _record(t, y, name="y"):
    t = _checks.real_array("t", t, unit="s")
    if isinstance(y, (str, bytes)):
        raise TypeError(f"{name} must be an array of numbers, got {y!r}")
    try:
        y = np.asarray(y)
    except (TypeError, ValueError) as exc:  # ragged nesting and the like
        raise ValueError(f"{name} must be a 1-D array of numbers: {exc}") from None
    if y.size and (y.dtype == bool or not (np.issubdtype(y.dtype, np.integer) or np.issubdtype(y.dtype, np.floating))):
        raise TypeError(f"{name} must hold real numbers, got {y.dtype} values")
    y = y.astype(float)
    if y.ndim != 1:
        raise ValueError(
            f"{name} must be a 1-D array (one signal), got shape {y.shape}; "
            "compute the metrics of each signal separately"
        )
    if t.shape != y.shape:
        raise ValueError(f"t and {name} must have the same length, got {t.size} and {y.size}")
    if t.size < 2:
        raise ValueError("a response needs at least two samples")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing (seconds)")
    return t, y


def _crossing(t, y, level, rising: bool) -> float | None:
    """First time ``y`` reaches ``level`` (linearly interpolated), or None."""
    hit = (y >= level) if rising else (y <= level)
    idx = np.nonzero(hit)[0]
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    frac = (level - y0) / (y1 - y0) if y1 != y0 else 0.0
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def _iae(t, e) -> float:
    return float(np.sum(np.abs(e[:-1]) * np.diff(t)))


def _step_from(t, y, amplitude, y_final, stable) -> StepMetrics:
    y0 = y[0]
    span = y_final - y0
    err = amplitude - y
    iae = _iae(t, err)
    peak = float(np.max(y)) if span >= 0 else float(np.min(y))
    if span == 0:
        # no motion at all: nothing rises or settles towards a new value
        return StepMetrics(stable, False, None, None, None, peak, iae, float(amplitude - y_final))
    rising = span > 0
    rise_lo = _crossing(t, y, y0 + 0.1 * span, rising)
    rise_hi = _crossing(t, y, y0 + 0.9 * span, rising)
    rise = None if rise_lo is None or rise_hi is None else rise_hi - rise_lo
    outside = np.abs(y - y_final) > SETTLING_BAND * abs(span)
    if not outside.any():
        settling, settled = 0.0, True
    else:
        last = int(np.nonzero(outside)[0][-1])
        settled = last < len(y) - 1
        settling = float(t[last + 1] - t[0]) if settled else None
    overshoot = max(0.0, 100.0 * (peak - y_final) / span)
    trough = float(np.min(y)) if rising else float(np.max(y))
    undershoot = max(0.0, 100.0 * (y0 - trough) / span)
    return StepMetrics(
        stable=stable,
        settled=settled,
        rise_time=rise,
        settling_time=settling,
        overshoot=float(overshoot),
        peak=peak,
        iae=iae,
        steady_state_error=float(amplitude - y_final),
        undershoot=float(undershoot),
    )


def step_metrics(t, y, amplitude: float = 1.0, tail: float = 0.1) -> StepMetrics:
    """Step metrics from a recorded response.

    Parameters
    ----------
    t : array_like, shape (k,)
        Sample times in s, strictly increasing; the step is applied at ``t[0]``.
    y : array_like, shape (k,)
        The response (for example the camera position, m).
    amplitude : float
        The step's size (the reference after the step), in ``y``'s unit.
    tail : float
        Fraction of the record (0 < tail < 1) whose samples must all lie inside the
        settling band around the last sample for the record to count as settled; a
        diverging or still-oscillating record fails this, so it is reported with
        ``settled=False`` and no settling time or final-value-based numbers.

    Returns
    -------
    StepMetrics
        ``stable`` is ``None``: a finite record cannot prove stability.

    Raises
    ------
    TypeError
        If ``t`` or ``y`` does not hold real numbers, or ``amplitude`` or ``tail`` is not a number.
    ValueError
        If the shapes differ, ``t`` is not finite and strictly increasing, there are
        fewer than two samples, or ``amplitude`` or ``tail`` is out of range.
    """
    t, y = _record(t, y)
    amplitude = number("amplitude", amplitude)
    tail = _tail_fraction(tail)
    if not np.all(np.isfinite(y)):
        return StepMetrics(None, False, None, None, None, None, None, None)
    y_final = float(y[-1])
    span = y_final - y[0]
    n_tail = max(2, int(math.ceil(tail * len(y))))
    if np.any(np.abs(y[-n_tail:] - y_final) > SETTLING_BAND * abs(span)) or span == 0:
        # the record has not come to rest: its last sample is no final value
        return StepMetrics(None, False, None, None, None, float(np.max(y)), _iae(t, amplitude - y), None)
    return _step_from(t, y, amplitude, y_final, None)


def ramp_metrics(t, y, slope: float, tail: float = 0.1) -> RampMetrics:
    """Ramp-tracking metrics from a recorded response to ``r(t) = slope·(t - t[0])``.

    Parameters
    ----------
    t : array_like, shape (k,)
        Sample times in s.
    y : array_like, shape (k,)
        The response, in the reference's unit.
    slope : float
        Ramp slope, reference unit per s.
    tail : float
        Fraction of the record over which the error must have converged: its spread
        there must be within 2 % of the largest error magnitude in the record.

    Returns
    -------
    RampMetrics

    Raises
    ------
    TypeError
        If ``t`` or ``y`` does not hold real numbers, or ``slope`` or ``tail`` is not a number.
    ValueError
        If the shapes differ, ``t`` is not finite and strictly increasing, there are
        fewer than two samples, or ``slope`` or ``tail`` is out of range.
    """
    t, y = _record(t, y)
    slope = number("slope", slope)
    tail = _tail_fraction(tail)
    if not np.all(np.isfinite(y)):
        return RampMetrics(None, False, None, None, None)
    e = slope * (t - t[0]) - y
    emax = float(np.max(np.abs(e)))
    n_tail = max(2, int(math.ceil(tail * len(y))))
    et = e[-n_tail:]
    settled = bool(np.ptp(et) <= SETTLING_BAND * emax) if emax > 0 else True
    ss = float(et[-1]) if settled else None
    return RampMetrics(None, settled, ss, emax, _iae(t, e))


def _n_samples(T, duration) -> int:
    if duration is not None:
        duration = number("duration", duration, minimum=0.0, strict=True, unit="s")
        n = int(round(duration / T.dt)) + 1
        _checks.work("duration", n, MAX_RECORD, f"samples of dt = {T.dt:g} s")
        if n < 2:
            raise ValueError(f"duration must cover at least two samples of dt = {T.dt} s")
        return n
    p = control.poles(T)
    r = float(np.max(np.abs(p))) if p.size else 0.0
    order = p.size
    if r < 1e-12:
        return order + 10
    # enough samples for the slowest mode to decay to 1e-3 of the 2 % band
    n = int(math.ceil(math.log(SETTLING_BAND * 1e-3) / math.log(r))) + 4 * order + 10
    return min(max(n, 20), MAX_SAMPLES)


def loop_step_metrics(T, amplitude: float = 1.0, duration: float | None = None) -> StepMetrics:
    """Step metrics of a discrete closed loop ``T`` (reference to output).

    Parameters
    ----------
    T : control.TransferFunction
        Discrete SISO closed loop, for example ``control.feedback(C * P, 1)``.
    amplitude : float
        Step size, in the output's unit.
    duration : float, optional
        Length of the simulated response in s; by default long enough for the slowest
        pole to decay well inside the settling band (at most :data:`MAX_SAMPLES`).

    Returns
    -------
    StepMetrics
        ``StepMetrics.unstable()`` if a pole lies on or outside the unit circle.

    Raises
    ------
    TypeError
        If ``T`` is not a python-control system or a number argument is not a number.
    ValueError
        If ``T`` is not a discrete SISO proper system with finite coefficients, or
        ``duration`` covers fewer than two samples or more than :data:`MAX_RECORD`.
    """
    return _loop_step(T, amplitude, duration)[2]


def _loop_step(T, amplitude=1.0, duration=None):
    """``(t, y, StepMetrics)`` of a discrete loop; ``t`` and ``y`` are ``None`` if unstable."""
    T = _check_loop(T)
    amplitude = number("amplitude", amplitude)
    if not is_stable(T):
        return None, None, StepMetrics.unstable()
    n = _n_samples(T, duration)
    t = np.arange(n) * T.dt
    y = amplitude * _filter(T, np.ones(n))
    y_final = amplitude * float(np.real(control.dcgain(T)))
    return t, y, _step_from(t, y, float(amplitude), y_final, True)


def _filter(T, u) -> np.ndarray:
    """Response of a discrete SISO system from rest to the samples ``u``.

    Same numbers as ``control.forced_response``; scipy's ``lfilter`` runs the
    difference equation in C, which matters when a sweep simulates hundreds of loops
    of up to :data:`MAX_SAMPLES` samples.
    """
    T = control.tf(T) if isinstance(T, control.StateSpace) else T
    num = np.asarray(T.num[0][0], float)
    den = np.asarray(T.den[0][0], float)
    num = np.concatenate([np.zeros(len(den) - len(num)), num]) if len(num) < len(den) else num
    return lfilter(num, den, u)


def loop_ramp_metrics(T, slope: float = 1.0, duration: float | None = None) -> RampMetrics:
    """Ramp-tracking metrics of a discrete closed loop ``T`` for ``r_k = slope·k·dt``.

    The steady-state error is exact: ``E(z) = (1 - T(z)) R(z)``, and
    ``lim e_k = lim_{z→1} (z-1) E(z) = slope·dt · lim_{z→1} (1 - T(z))/(z-1)``: ``0``
    if ``1 - T`` has a double zero at 1, finite if a single one, ``inf`` if none.

    Parameters
    ----------
    T : control.TransferFunction
        Discrete SISO closed loop.
    slope : float
        Ramp slope, output unit per s.
    duration : float, optional
        Length of the simulated response in s (default as in :func:`loop_step_metrics`).

    Returns
    -------
    RampMetrics

    Raises
    ------
    TypeError
        If ``T`` is not a python-control system or a number argument is not a number.
    ValueError
        If ``T`` is not a discrete SISO proper system with finite coefficients, or
        ``duration`` covers fewer than two samples or more than :data:`MAX_RECORD`.
    """
    T = _check_loop(T)
    slope = number("slope", slope)
    if not is_stable(T):
        return RampMetrics.unstable()
    num = np.asarray(T.num[0][0], float)
    den = np.asarray(T.den[0][0], float)
    # S = 1 - T = (den - num)/den ; count its zeros at z = 1 by synthetic division
    s_num = np.polysub(den, num)
    scale = np.max(np.abs(den))
    k = 0
    q = s_num
    while len(q) > 1 and abs(np.polyval(q, 1.0)) <= 1e-10 * scale and k < 2:
        q, _ = np.polydiv(q, [1.0, -1.0])
        k += 1
    dt = T.dt
    if k == 0:
        ss = math.inf if slope != 0 else 0.0
    elif k == 1:
        ss = float(slope * dt * np.polyval(q, 1.0) / np.polyval(den, 1.0))
    else:
        ss = 0.0
    n = _n_samples(T, duration)
    t = np.arange(n) * dt
    y = _filter(T, slope * t)
    e = slope * t - y
    emax = float(np.max(np.abs(e)))
    settled = math.isfinite(ss) and abs(e[-1] - ss) <= SETTLING_BAND * max(emax, abs(ss))
    return RampMetrics(True, bool(settled), ss, emax, _iae(t, e))


def _tail_fraction(tail) -> float:
    """The share of a record taken as its final part: a number in (0, 1), or raise."""
    tail = number("tail", tail)
    if not 0 < tail < 1:
        raise ValueError(f"tail must be a fraction in (0, 1), got {tail!r}")
    return tail
