"""The model's parameters identified from recorded runs, with confidence intervals.

:func:`identify` fits the model's response at the ticks (:func:`labkit.sim.simulate`)
to the acknowledged positions of one or several recordings
(:func:`labkit.validation.load_experiment`) by ``scipy.optimize.least_squares``, over
the transport delay, ``τ1``, ``τ2`` and the lens-gain ratio ``K_l/K̂_l``, each bounded to
a physical range (:data:`BOUNDS`). Two things of this loop shape it:

* The emulated vision (``vision`` "emulated" in the header, as ``python -m labkit run``
  records it) measures the *acknowledged* position: its noise goes round the loop, and
  the residuals of a free-running model are correlated. The noise is modelled as white
  Gaussian noise on each acknowledged position, fed back at every image grab; the
  residuals are whitened with the loop's own response to it before they are fitted,
  and two offsets are fitted with them (where the arm rested, and how far from that
  START read it). On frames (a camera) the residuals are taken as they are.
* At the 28 ms ticks the arm has nearly settled: the ticks see the delay and the time
  constants almost only through the fraction of a destination step still to go at the
  next tick. They are not separately identifiable. By default (:data:`IDENTIFIABLE`)
  the delay and the lens ratio are fitted with ``τ1`` and ``τ2`` held at the paper's
  values, and the delay found is then the *tick-equivalent* delay
  (:func:`equivalent_delay`) of the arm's.

A 95 % confidence interval (CI) is an interval that holds the true value in 95 % of
repeated experiments. Here standard errors and CIs come from the Jacobian at the
solution: they assume Gaussian residuals (after whitening), a noise level estimated
from the residuals, and a model linear enough over the interval (where the response
changes slowly with the delay, ``profile=True`` gives the delay's profile likelihood
and an interval from it, ``Identification.profile_interval``). They are
clipped to the parameters' bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labkit import _checks, params
from labkit.models import AlterLowLevel
from labkit.validation import LENS_RATIO_RANGE, Experiment, _check_experiment, _simulate

__all__ = ["PARAMETERS", "IDENTIFIABLE", "NOMINAL", "BOUNDS", "UNITS", "CHI2_95", "Estimate", "Identification", "identify",
           "equivalent_delay"]

#: The model's parameters that can be identified.
PARAMETERS = ("delay", "tau1", "tau2", "lens_ratio")
#: Those the ticks determine (the default of :func:`identify`).
IDENTIFIABLE = ("delay", "lens_ratio")
#: The paper's values (§3.1, eq. 1; a correct lens-gain estimate, §3.2).
NOMINAL = {"delay": float(params.ALTER_DELAY), "tau1": float(params.TAU1), "tau2": float(params.TAU2),
           "lens_ratio": 1.0}
#: Physical ranges: a delay of up to three T1 periods, time constants from 0.1 ms to 20 ms
#: (the arm reaches a destination within 27 ms, §3.1), a lens-gain estimate within a factor 4.
BOUNDS = {"delay": (0.001, 0.084), "tau1": (1e-4, 0.02), "tau2": (1e-4, 0.02), "lens_ratio": LENS_RATIO_RANGE}
#: The parameters' units.
UNITS = {"delay": "s", "tau1": "s", "tau2": "s", "lens_ratio": "1"}
#: The 95 % point of a χ² distribution with one degree of freedom (a profile's level).
CHI2_95 = 3.841458820694124
#: Scale of each parameter for the optimiser (its typical change).
_SCALE = {"delay": 1e-3, "tau1": 1e-3, "tau2": 1e-3, "lens_ratio": 1e-2}


@dataclass(frozen=True)
class Estimate:
    """One parameter of an :class:`Identification`.

    Attributes
    ----------
    name, unit : str
        The parameter (one of :data:`PARAMETERS`) and its unit.
    value : float
        The estimate (a fixed parameter: the value it was held at).
    free : bool
        Whether it was fitted.
    stderr : float
        Its standard error (NaN when held fixed; inf when the data do not determine it).
    low, high : float
        The 95 % confidence interval, clipped to :data:`BOUNDS` (the value itself when fixed).
    nominal : float
        The paper's value.
    """

    name: str
    unit: str
    value: float
    free: bool
    stderr: float
    low: float
    high: float
    nominal: float

    @property
    def relative_ci(self) -> float:
        """Half the confidence interval's width over the value (NaN when held fixed)."""
        return (self.high - self.low) / 2 / abs(self.value) if self.free else math.nan

    def brackets(self, value: float) -> bool:
        """Whether ``value`` lies in the confidence interval.

        Parameters
        ----------
        value : float
            A value of the parameter, in its unit.

        Returns
        -------
        bool

        Raises
        ------
        TypeError, ValueError
            If ``value`` is not a finite number.
        """
        return bool(self.low <= _checks.number("value", value, unit=self.unit) <= self.high)


@dataclass(frozen=True)
class Identification:
    """The model's parameters fitted to recorded runs (made by :func:`identify`).

    Attributes
    ----------
    delay, tau1, tau2, lens_ratio : Estimate
        The four parameters, fitted or held fixed.
    free : tuple of str
        Those fitted.
    sigma : float
        The noise level of the acknowledged positions estimated from the whitened
        residuals, m.
    dof : int
        Degrees of freedom: points less fitted parameters less two offsets per run.
    correlation : ndarray, shape (p, p)
        Correlation of the free parameters' estimates, in the order of ``free``.
    singular_values : ndarray, shape (p,)
        Of the Jacobian, each column scaled by its parameter's typical change: a tiny
        one is a direction the data do not determine.
    residuals : tuple of ndarray
        The whitened residuals of each run, m (white if the noise model holds).
    errors : tuple of ndarray
        Each run's output error: acknowledged positions less the model and offsets, m.
    offsets : ndarray, shape (runs, 2)
        Per run, where the arm rested and where START read it less that, m.
    experiments : tuple of Experiment
        The runs.
    nfev : int
        Evaluations of the model's residuals by the optimiser.
    profile : tuple of ndarray or None
        With ``identify(..., profile=True)`` and a free delay: a grid of delays (one
        every ``T1/32``), s, and the delay's *profile*: at each, the least sum of
        squared whitened residuals with the other free parameters re-fitted, less the
        least of all, in units of ``sigma²`` (Δχ²; below 3.84: inside the 95 %
        likelihood interval).
    profile_interval : tuple of float or None
        With the profile: the smallest interval holding every delay it does not
        exclude at 95 % (Δχ² below 3.84), s, its ends found between the grid's points
        by root finding (a grid end where the profile stays below). Unlike the
        interval from the Jacobian, it does not assume the response linear in the delay.
    """

    delay: Estimate
    tau1: Estimate
    tau2: Estimate
    lens_ratio: Estimate
    free: tuple
    sigma: float
    dof: int
    correlation: np.ndarray
    singular_values: np.ndarray
    residuals: tuple
    errors: tuple
    offsets: np.ndarray
    experiments: tuple
    nfev: int
    profile: tuple | None = None
    profile_interval: tuple | None = None

    @property
    def estimates(self) -> dict:
        """The four :class:`Estimate`, by name."""
        return {k: getattr(self, k) for k in PARAMETERS}

    @property
    def low_level(self) -> AlterLowLevel:
        """The identified low level (at the first run's T1)."""
        return AlterLowLevel(T1=self.experiments[0].T1, delay=self.delay.value, tau1=self.tau1.value,
                             tau2=self.tau2.value)


def _impulse(T1: float):
    """A unit object impulse at the first image grab only (zero at every later grab)."""
    from labkit.motion import Samples

    return Samples([-0.5 * T1, 0.0, 0.5 * T1], [0.0, 1.0, 0.0])


def _step_response(g: np.ndarray, n: int) -> np.ndarray:
    """The response to a unit object step, from the response ``g`` to a unit impulse at the first grab."""
    s1 = np.zeros(g.size)
    for j in range(-(-g.size // n)):
        s1[n * j:] += g[:g.size - n * j]
    return s1


def _whiten(r: np.ndarray, g: np.ndarray, n: int) -> np.ndarray:
    """The position noise ``w`` behind residuals ``r = (I + F)·w`` (columns of ``r`` each).

    The grab at tick ``n·j`` (``j >= 1``) reads the position acknowledged in row
    ``n·j − 1``: its noise moves the arm as an object impulse of the opposite sign at
    that grab, ``−g`` from row ``n·j`` on. The grab at tick 0 reads no acknowledgement
    (it takes 0). Row ``n·j − 1`` has all its share of earlier grabs once they are
    taken in order, so one pass solves the triangular system.
    """
    w = np.array(r, dtype=float)
    N = w.shape[0]
    for j in range(1, -(-N // n)):
        w[n * j:] += np.multiply.outer(g[:N - n * j], w[n * j - 1])
    return w


def _run_residuals(exp: Experiment, p: dict):
    """Whitened residuals, output error and the two offsets of one run for the parameters ``p``."""
    low = AlterLowLevel(T1=exp.T1, delay=p["delay"], tau1=p["tau1"], tau2=p["tau2"])
    N = exp.cycles
    model = _simulate(exp, low, p["lens_ratio"]).x_c1[1:N + 1]
    g = _simulate(exp, low, p["lens_ratio"], x_o=_impulse(exp.T1)).x_c1[1:N + 1]
    if model.size < N or g.size < N:
        raise ValueError(f"the model diverges at {p} for {exp.label}: start the fit nearer (fixed=...)")
    # the arm's rest position, and START's reading less it: seen from grab 1 on, as an object offset
    X = np.column_stack([np.ones(N), _step_response(g, exp.n) - g])
    y = exp.x - model
    both = np.column_stack([y, X])
    if exp.vision == "emulated":
        both = _whiten(both, g, exp.n)
    c = np.linalg.lstsq(both[:, 1:], both[:, 0], rcond=None)[0]
    return both[:, 0] - both[:, 1:] @ c, y - X @ c, c


def _check_identify(experiments, free, fixed):
    """:func:`identify`'s arguments: the runs, the free parameters and every parameter's start or value."""
    if isinstance(experiments, Experiment):
        experiments = (experiments,)
    if not isinstance(experiments, (list, tuple)) or not experiments:
        raise TypeError(f"experiments must be an Experiment or a non-empty list of them, got "
                        f"{_checks._got(experiments)}")
    for k, e in enumerate(experiments):
        _check_experiment(f"experiments[{k}]", e)
    if isinstance(free, str) or not isinstance(free, (list, tuple)):
        raise TypeError(f"free must be a tuple of parameter names from {PARAMETERS}, got {_checks._got(free)}")
    for name in free:
        _checks.choice("free parameter", name, PARAMETERS)
    if not free or len(set(free)) != len(free):
        raise ValueError(f"free must name one or more of {PARAMETERS}, each once, got {tuple(free)}")
    fixed = {} if fixed is None else _checks.instance("fixed", fixed, dict, "a dict of parameter values")
    values = dict(NOMINAL)
    for name, value in fixed.items():
        _checks.choice("fixed parameter", name, PARAMETERS)
        lo, hi = BOUNDS[name]
        values[name] = _checks.number(f"fixed {name}", value, minimum=lo, maximum=hi, unit=UNITS[name])
    return tuple(experiments), tuple(p for p in PARAMETERS if p in free), values


def _delay_grid(T1: float, per_period: int) -> np.ndarray:
    lo, hi = BOUNDS["delay"]
    return np.arange(lo, hi + 1e-12, T1 / per_period)


def identify(experiments, free=IDENTIFIABLE, fixed: dict | None = None, *, profile: bool = False) -> Identification:
    """Fit the delay, ``τ1``, ``τ2`` and ``K_l/K̂_l`` to recorded runs (see the module docstring).

    The model's response at the ticks (:func:`labkit.sim.simulate`, and its response to
    the noise fed back) is fitted to every run's acknowledged positions at once by
    ``scipy.optimize.least_squares``, the parameters held within :data:`BOUNDS`; a free
    delay starts from the best of a grid of delays (one every ``T1/4``), since the
    response changes slowly where the arm has settled by the tick.

    Parameters
    ----------
    experiments : Experiment or sequence of Experiment
        The runs (:func:`load_experiment`); the parameters are those of one arm, shared.
    free : sequence of str
        The parameters to fit, from :data:`PARAMETERS` (default :data:`IDENTIFIABLE`).
    fixed : dict, optional
        Values, in their units, for parameters not fitted, or starts for those fitted
        (default: the paper's, :data:`NOMINAL`).
    profile : bool
        Also compute the delay's profile over a grid, the other free parameters
        re-fitted at each delay (``Identification.profile``, ``profile_interval``).

    Returns
    -------
    Identification

    Raises
    ------
    TypeError
        If ``experiments`` holds something other than Experiment, ``free`` is not a
        sequence of names, ``fixed`` not a dict of numbers, or ``profile`` not a bool.
    ValueError
        If a name is not a parameter or repeats, or a value is out of :data:`BOUNDS`.
    """
    from scipy.optimize import least_squares

    exps, free, values = _check_identify(experiments, free, fixed)
    profile = _checks.flag("profile", profile)

    def unpack(theta):
        return {**values, **dict(zip(free, map(float, theta)))}

    def residuals(theta):
        return np.concatenate([_run_residuals(e, unpack(theta))[0] for e in exps])

    x0 = np.array([values[k] for k in free])
    if "delay" in free:
        i = free.index("delay")
        grid = _delay_grid(exps[0].T1, 4)
        costs = [np.sum(residuals(np.r_[x0[:i], d, x0[i + 1:]]) ** 2) for d in grid]
        x0[i] = grid[int(np.argmin(costs))]
    lo, hi = (np.array([BOUNDS[k][j] for k in free]) for j in (0, 1))
    res = least_squares(residuals, np.clip(x0, lo, hi), bounds=(lo, hi), x_scale=[_SCALE[k] for k in free],
                        jac="2-point", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=100 * len(free))
    return _result(exps, free, values, res, unpack, residuals if profile else None)


def _result(exps, free, values, res, unpack, residuals) -> Identification:
    """The estimates, their standard errors and intervals from the Jacobian at the solution."""
    from scipy.stats import t as student

    theta = res.x.copy()
    points = res.fun.size
    dof = max(points - len(free) - 2 * len(exps), 1)
    sigma2 = float(np.sum(res.fun ** 2) / dof)
    scale = np.array([_SCALE[k] for k in free])
    _, s, Vt = np.linalg.svd(res.jac * scale, full_matrices=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = sigma2 * (Vt.T / np.where(s > 0, s, 0.0) ** 2) @ Vt * np.outer(scale, scale)
    order = list(range(len(free)))
    if "tau1" in free and "tau2" in free and theta[free.index("tau1")] > theta[free.index("tau2")]:
        i, j = free.index("tau1"), free.index("tau2")  # G_arm is symmetric in them: τ1 the shorter
        order[i], order[j] = j, i
    theta, cov = theta[order], cov[np.ix_(order, order)]
    se = np.sqrt(np.abs(np.diag(cov)))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(se, se)
    q = float(student.ppf(0.975, dof))
    p = unpack(theta)
    est = {}
    for name in PARAMETERS:
        if name in free:
            k = free.index(name)
            lo, hi = BOUNDS[name]
            est[name] = Estimate(name, UNITS[name], p[name], True, float(se[k]), max(p[name] - q * se[k], lo),
                                 min(p[name] + q * se[k], hi), NOMINAL[name])
        else:
            est[name] = Estimate(name, UNITS[name], p[name], False, math.nan, p[name], p[name], NOMINAL[name])
    runs = [_run_residuals(e, p) for e in exps]
    scan = interval = None
    if residuals is not None and "delay" in free:
        grid, path = _delay_grid(exps[0].T1, 32), _Profile(residuals, free, theta)
        costs, starts = path.scan(grid)
        least = min(costs.min(), 2 * res.cost)
        scan = (grid, (costs - least) / sigma2)
        interval = path.interval(*scan, starts, least, sigma2)
    return Identification(**est, free=free, sigma=math.sqrt(sigma2), dof=dof, correlation=corr,
                          singular_values=s, residuals=tuple(r[0] for r in runs), errors=tuple(r[1] for r in runs),
                          offsets=np.array([r[2] for r in runs]), experiments=exps, nfev=int(res.nfev),
                          profile=scan, profile_interval=interval)


class _Profile:
    """The delay's profile: the least sum of squared residuals at a delay, the other free parameters re-fitted."""

    def __init__(self, residuals, free: tuple, theta: np.ndarray):
        self.residuals, self.k = residuals, free.index("delay")
        self.others = [name for name in free if name != "delay"]
        self.theta = theta
        self.bounds = tuple(np.array([BOUNDS[name][j] for name in self.others]) for j in (0, 1))

    def at(self, d: float, start: np.ndarray):
        """The least cost at delay ``d`` and the other parameters there, their fit started at ``start``."""
        from scipy.optimize import least_squares

        if not self.others:
            return float(np.sum(self.residuals(np.array([d])) ** 2)), start
        fit = least_squares(lambda x: self.residuals(np.insert(x, self.k, d)), np.clip(start, *self.bounds),
                            bounds=self.bounds, x_scale=[_SCALE[name] for name in self.others], jac="2-point",
                            xtol=1e-10, ftol=1e-10, max_nfev=50 * len(self.others))
        return float(np.sum(fit.fun ** 2)), fit.x

    def scan(self, grid: np.ndarray):
        """The costs over ``grid`` and each point's fitted other parameters.

        The grid is walked outwards from the estimate, each fit starting where its
        neighbour's ended, so that the path follows one valley of the cost.
        """
        costs, starts = np.empty(grid.size), [None] * grid.size
        centre = int(np.argmin(np.abs(grid - self.theta[self.k])))
        for step, first, stop in ((1, centre, grid.size), (-1, centre - 1, -1)):
            start = np.delete(self.theta, self.k)
            for i in range(first, stop, step):
                costs[i], start = self.at(grid[i], start)
                starts[i] = start
        return costs, starts

    def interval(self, grid, chi2, starts, least: float, sigma2: float) -> tuple:
        """The smallest interval holding every delay with Δχ² below :data:`CHI2_95`, its ends
        found between grid points by root finding (a grid end where the profile stays below)."""
        from scipy.optimize import brentq

        inside = np.flatnonzero(chi2 < CHI2_95)
        i, j = int(inside[0]), int(inside[-1])

        def crossing(a, b):  # a inside, b outside; the fit at each trial starts from a's
            return brentq(lambda d: (self.at(d, starts[a])[0] - least) / sigma2 - CHI2_95, grid[a], grid[b],
                          xtol=1e-7)

        return (float(grid[0] if i == 0 else crossing(i, i - 1)),
                float(grid[-1] if j == grid.size - 1 else crossing(j, j + 1)))


def equivalent_delay(low_level: AlterLowLevel, tau1: float = NOMINAL["tau1"], tau2: float = NOMINAL["tau2"]) -> float:
    """The delay that, with ``tau1`` and ``tau2``, looks at the ticks as ``low_level`` does.

    A destination reaches the servos ``delay`` s after its tick; by the next tick but
    ``m = floor(delay/T1)`` the arm has covered all but a fraction ``r`` of the step,
    the residual of ``G_arm``'s step response at ``(m+1)·T1 − delay``. Tick samples see
    (almost) only ``m`` and ``r``: this is the delay in the same period that leaves the
    same ``r`` with the other time constants. The velocity the arm carries into the
    next tick is neglected (its share is of the order of ``exp(−T1/τ2)``, 0.4 % here).

    Parameters
    ----------
    low_level : AlterLowLevel
        The true low level.
    tau1, tau2 : float
        The time constants of the model the delay is for, s (default the paper's).

    Returns
    -------
    float
        The delay, s; ``m·T1`` if even a whole period leaves less than ``r``.

    Raises
    ------
    TypeError
        If ``low_level`` is not an AlterLowLevel or a time constant not a number.
    ValueError
        If a time constant is out of :data:`BOUNDS`.
    """
    from scipy.optimize import brentq

    _checks.instance("low_level", low_level, AlterLowLevel, "a labkit.models.AlterLowLevel")
    tau1 = _checks.number("tau1", tau1, minimum=BOUNDS["tau1"][0], maximum=BOUNDS["tau1"][1], unit="s")
    tau2 = _checks.number("tau2", tau2, minimum=BOUNDS["tau2"][0], maximum=BOUNDS["tau2"][1], unit="s")
    T1, m = low_level.T1, low_level.m
    r = _residual_fraction(T1 - low_level.eps, low_level.tau1, low_level.tau2)
    if r <= _residual_fraction(T1, tau1, tau2):
        return m * T1
    t = brentq(lambda s: _residual_fraction(s, tau1, tau2) - r, 0.0, T1, xtol=1e-15)
    return (m + 1) * T1 - t


def _residual_fraction(t: float, tau1: float, tau2: float) -> float:
    """``1 −`` the unit step response of ``1/((1+τ1 s)(1+τ2 s))`` at ``t`` s."""
    if math.isclose(tau1, tau2, rel_tol=1e-9):
        return (1.0 + t / tau1) * math.exp(-t / tau1)
    return (tau2 * math.exp(-t / tau2) - tau1 * math.exp(-t / tau1)) / (tau2 - tau1)

