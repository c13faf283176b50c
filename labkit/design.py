"""Designing the visual-level controller: proportional gain sweeps, pole placement, PID tuning (§4.2).

:func:`sweep_proportional` and :func:`best_proportional_gain` (the best P gain by a named
criterion of :data:`CRITERIA`; the paper's K = 0.05), :func:`pole_placement` (eq. 2, by a
Diophantine solve in :mod:`labkit.polynomials`: python-control has no polynomial pole
placement), :func:`tune_pid` (a grid search by the same criterion). The course's design
settings live here too: :data:`STEP_AMPLITUDE`, :data:`DURATION` and :data:`PID_GRID`,
used by the notebooks and by ``python -m labkit reproduce``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np

from labkit import _checks
from labkit import metrics as _metrics
from labkit._checks import number
from labkit.analysis import ultimate_gain
from labkit.controllers import PID, PolePlacement
from labkit.controllers._base import _num_den
from labkit.polynomials import (
    CommonFactorError,
    common_roots,
    loop_polynomial,
    poly_from_roots,
    solve_diophantine,
    spectral_radius,
)

__all__ = [
    "STEP_AMPLITUDE",
    "DURATION",
    "PID_GRID",
    "CRITERIA",
    "GainSweep",
    "sweep_proportional",
    "best_proportional_gain",
    "CONDITION_WARNING",
    "pole_placement",
    "tune_pid",
]

#: Step of the object position used for the course's step responses, m. The paper does
#: not give its amplitude; without the speed limit the loop is linear, so it only scales.
STEP_AMPLITUDE = 0.05

#: Length of the course's simulated step responses, s (every design settles within 2 s).
DURATION = 4.2

#: PID grid for the PID + Smith design: Kp in (m/tick)/m, Ki in 1/s, Kd in s.
PID_GRID = dict(Kp=np.round(np.arange(0.05, 0.301, 0.01), 3), Ki=(0.0, 0.01, 0.02, 0.05), Kd=(0.0, 0.005, 0.01, 0.02))

#: Most gains one sweep evaluates (each is a closed-loop step response).
MAX_GAINS = 10_000

#: Most (Kp, Ki, Kd) combinations :func:`tune_pid` evaluates.
MAX_PID_GRID = 10_000

#: Most closed-loop poles :func:`pole_placement` places.
MAX_POLES = 64


# --- the criteria of the proportional design: one scoring function each ---------------
# A function gets the sweep, the index of a gain whose loop is stable and settles, and
# the overshoot cap; it returns (primary, tie-break) keys, lower better, or None to
# exclude the gain. Its docstring is what the criterion picks.


def _fastest_without_overshoot(sweep, i, max_overshoot):
    """smallest IAE among the gains whose step overshoot is at most max_overshoot (default 1 %): the fastest response that still looks overshoot-free"""
    m = sweep.metrics[i]
    return (m.iae, m.overshoot) if m.overshoot <= max_overshoot else None


def _settling_time(sweep, i, max_overshoot):
    """smallest 2 % settling time; gains that tie (settling time comes in whole periods) are separated by the smaller overshoot"""
    m = sweep.metrics[i]
    return (round(m.settling_time, 9), m.overshoot)


def _iae(sweep, i, max_overshoot):
    """smallest integral of the absolute error"""
    return (sweep.metrics[i].iae, 0.0)


def _itae(sweep, i, max_overshoot):
    """smallest integral of time × absolute error"""
    return (sweep.itae[i], 0.0)


def _ise(sweep, i, max_overshoot):
    """smallest integral of the squared error"""
    return (sweep.ise[i], 0.0)


def _spectral_radius(sweep, i, max_overshoot):
    """smallest largest closed-loop pole magnitude (fastest slowest mode)"""
    return (sweep.spectral_radius[i], 0.0)


#: The named criteria of :func:`best_proportional_gain`: name -> scoring function, whose
#: docstring says what the criterion picks.
CRITERIA = {
    "fastest_without_overshoot": _fastest_without_overshoot,
    "settling_time": _settling_time,
    "iae": _iae,
    "itae": _itae,
    "ise": _ise,
    "spectral_radius": _spectral_radius,
}


@dataclass(frozen=True)
class GainSweep:
    """A sweep of proportional gains on one plant: the step metrics of every gain.

    Attributes
    ----------
    gains : ndarray, shape (k,)
        The gains swept, increasing, (m/tick)/m.
    resolution : float
        Spacing of the grid.
    metrics : tuple of StepMetrics, length k
        Step metrics of each closed loop.
    itae : ndarray, shape (k,)
        ITAE of each loop (``inf`` if unstable), m·s².
    ise : ndarray, shape (k,)
        ISE of each loop (``inf`` if unstable), m²·s.
    spectral_radius : ndarray, shape (k,)
        Largest closed-loop pole magnitude.
    ultimate_gain : float
        The gain at which the loop becomes unstable (:func:`ultimate_gain`); ``nan``
        if the gains were given and no positive gain stabilises the plant.
    """

    gains: np.ndarray
    resolution: float
    metrics: tuple
    itae: np.ndarray
    ise: np.ndarray
    spectral_radius: np.ndarray
    ultimate_gain: float
    _max_overshoot: float = field(default=1.0, repr=False)

    def score(self, criterion: str = "fastest_without_overshoot", max_overshoot: float | None = None):
        """Score of every gain under ``criterion`` (lower is better; ``inf`` = excluded).

        Parameters
        ----------
        criterion : str
            One of :data:`CRITERIA`.
        max_overshoot : float, optional
            Overshoot cap in percent (default: the sweep's).

        Returns
        -------
        ndarray, shape (k, 2)
            Primary and tie-breaking keys, compared lexicographically.

        Raises
        ------
        TypeError
            If ``criterion`` is not a string or ``max_overshoot`` not a number.
        ValueError
            If ``criterion`` is unknown or ``max_overshoot`` negative.
        """
        score = CRITERIA[_checks.choice("criterion", criterion, CRITERIA)]
        mo = self._max_overshoot if max_overshoot is None else number(
            "max_overshoot", max_overshoot, minimum=0.0, unit="%")
        keys = np.full((len(self.gains), 2), math.inf)
        for i, m in enumerate(self.metrics):
            if m.stable and m.settled:
                key = score(self, i, mo)
                if key is not None:
                    keys[i] = key
        return keys

    def best(self, criterion: str = "fastest_without_overshoot", max_overshoot: float | None = None) -> float:
        """The best gain of the sweep under ``criterion`` (see :data:`CRITERIA`).

        Parameters
        ----------
        criterion : str
            One of :data:`CRITERIA`.
        max_overshoot : float, optional
            Overshoot cap in percent (default: the sweep's).

        Returns
        -------
        float
            The gain, (m/tick)/m.

        Raises
        ------
        TypeError
            If ``criterion`` is not a string.
        ValueError
            If ``criterion`` is unknown, or if no swept gain qualifies (for example every loop overshoots more than
            ``max_overshoot``).
        """
        keys = self.score(criterion, max_overshoot)
        if not np.any(np.isfinite(keys[:, 0])):
            raise ValueError(
                f"no gain of the sweep satisfies criterion {criterion!r}; widen the sweep "
                "or relax max_overshoot"
            )
        order = np.lexsort((keys[:, 1], keys[:, 0]))
        return float(self.gains[order[0]])


def _nice_step(x: float) -> float:
    """The largest 1-2-5 number not above ``x``."""
    e = math.floor(math.log10(x))
    for m in (5, 2, 1):
        if m * 10.0 ** e <= x:
            return m * 10.0 ** e
    return 10.0 ** e


def sweep_proportional(plant, gains=None, resolution: float | None = None, max_overshoot: float = 1.0) -> GainSweep:
    """Step metrics of ``proportional(K)`` on ``plant`` for a grid of gains.

    Parameters
    ----------
    plant : control.TransferFunction
        Discrete SISO design plant (e.g. ``models.design_plant(5)``).
    gains : array_like, optional
        The gains to try. By default the multiples of ``resolution`` below the
        ultimate gain ``K_u`` (:func:`ultimate_gain`).
    resolution : float, optional
        Grid spacing when ``gains`` is not given; by default the 1-2-5 number just
        below ``K_u/100`` (0.001 for the paper's plant, whose ``K_u`` ≈ 0.193). Must
        be below ``K_u``, and cannot be combined with ``gains``.
    max_overshoot : float
        Overshoot limit in percent used by ``"fastest_without_overshoot"``.

    Returns
    -------
    GainSweep
        With explicit ``gains`` on a plant no positive gain stabilises, its
        ``ultimate_gain`` is ``nan`` (every gain is then reported unstable).

    Raises
    ------
    ValueError
        If no positive gain stabilises the plant and ``gains`` is not given, if
        ``resolution`` is not below ``K_u``, or if both ``gains`` and ``resolution`` are
        given.
    """
    P = _checks.discrete_siso(plant, "plant")
    max_overshoot = number("max_overshoot", max_overshoot, minimum=0.0, unit="%")
    if gains is not None and resolution is not None:
        raise ValueError("give either gains or resolution, not both (resolution spaces the default grid)")
    if gains is None:
        K_u = ultimate_gain(P)
        if not math.isfinite(K_u):
            raise ValueError("the plant has no finite ultimate gain; pass the gains to sweep explicitly")
        if resolution is None:
            resolution = _nice_step(K_u / 100)
        resolution = number("resolution", resolution, minimum=0.0, strict=True)
        if resolution >= K_u:
            raise ValueError(
                f"resolution {resolution:g} leaves no grid gain below the ultimate gain K_u = {K_u:.4g}; "
                "choose a resolution below K_u (the default is about K_u/100)"
            )
        count = math.ceil(K_u / resolution) - 1
        _checks.work("resolution", count, MAX_GAINS, "gains", f"choose a resolution above {K_u / MAX_GAINS:.3g}")
        gains = np.round(resolution * np.arange(1, count + 1), 12)
    else:
        try:
            K_u = ultimate_gain(P)
        except ValueError:
            K_u = math.nan
        gains = np.sort(_checks.real_array("gains", gains, unit="(m/tick)/m", max_size=MAX_GAINS))
        resolution = float(np.min(np.diff(gains))) if gains.size > 1 else math.nan
    dt = float(P.dt)
    B, A = _num_den(P)
    ms, itae, ise, rho = [], [], [], []
    for K in gains:
        # K·B/(A + K·B) directly: control.feedback would give the same polynomials, slower
        T = control.tf(K * B, np.polyadd(A, K * B), dt)
        rho.append(spectral_radius(loop_polynomial([1.0], [1.0], B, A, gain=K)))
        t, y, m = _metrics._loop_step(T)
        ms.append(m)
        if m.stable:
            e = np.abs(1.0 - y[:-1])
            itae.append(float(np.sum(t[:-1] * e) * dt))
            ise.append(float(np.sum(e**2) * dt))
        else:
            itae.append(math.inf)
            ise.append(math.inf)
    return GainSweep(
        gains=gains,
        resolution=resolution,
        metrics=tuple(ms),
        itae=np.array(itae),
        ise=np.array(ise),
        spectral_radius=np.array(rho),
        ultimate_gain=K_u,
        _max_overshoot=float(max_overshoot),
    )


def best_proportional_gain(
    plant,
    criterion: str = "fastest_without_overshoot",
    *,
    gains=None,
    resolution: float | None = None,
    max_overshoot: float = 1.0,
) -> float:
    """The best proportional gain on ``plant`` by a named criterion (§4.2).

    The default, ``"fastest_without_overshoot"``, takes the gain with the smallest IAE
    among those whose step response overshoots by at most ``max_overshoot`` = 1 %:
    the fastest response that still looks overshoot-free on a plot. It is the reading
    of §4.2 that fits the paper's wording: the Smith predictor's "slight overshoot" is
    named as its drawback against the P and pole-placement responses. On
    ``models.design_plant(5)`` it gives 0.051 on the default 0.001 grid (the paper:
    0.05). How the choice moves the answer, on that plant and grid:

    ==========================  =====  ======================================
    criterion                   K      why
    ==========================  =====  ======================================
    fastest_without_overshoot   0.051  overshoot reaches 1 % at K ≈ 0.0514
    (same, max_overshoot=0.5)   0.049  0.5 % at K ≈ 0.0495
    (same, max_overshoot=2)     0.054  2 % at K ≈ 0.0543
    settling_time               0.052  0.98 s (7 periods) for 0.052…0.054
    spectral_radius             0.043  real poles meet (breakaway), |p| ≈ 0.57
    itae                        0.065  8 % overshoot
    iae                         0.078  17 % overshoot
    ise                         0.088  24 % overshoot
    ==========================  =====  ======================================

    Parameters
    ----------
    plant : control.TransferFunction
        Discrete SISO design plant.
    criterion : str
        One of :data:`CRITERIA`.
    gains, resolution, max_overshoot
        As in :func:`sweep_proportional`.

    Returns
    -------
    float
        The gain, (m/tick)/m.

    Raises
    ------
    TypeError
        If ``plant`` is not a python-control system or ``criterion`` not a string.
    ValueError
        If ``criterion`` is unknown, the sweep's arguments are bad (see
        :func:`sweep_proportional`) or no swept gain satisfies the criterion.
    """
    _checks.choice("criterion", criterion, CRITERIA)
    sweep = sweep_proportional(plant, gains=gains, resolution=resolution, max_overshoot=max_overshoot)
    return sweep.best(criterion)


# --- pole placement (§4.2, eq. 2) ----------------------------------------------------


#: Condition number of the Sylvester system above which :func:`pole_placement` warns:
#: a zero of the plant lies close to one of its poles (nearly a common factor), so the
#: controller's gains come out large and the design is fragile to model error. For
#: ``(z - 0.5 + δ)/((z - 1)(z - 0.5))`` with three poles at 0.1: δ = 1e-2 gives
#: condition 942 and gains ~10, δ = 1e-3 gives 9.6e3 and gains ~130, δ = 1e-5 gives
#: 9.7e5 and gains ~1.3e4. The paper's design has 44, its integral variant 66.
CONDITION_WARNING = 1e3

def _poles(poles) -> np.ndarray:
    """The requested closed-loop poles as a complex array, or raise."""
    arr = _checks.complex_array("poles", poles, nonempty=True)
    _checks.work("poles", arr.size, MAX_POLES, "closed-loop poles")
    return arr


def pole_placement(plant, poles, integral: bool = False) -> PolePlacement:
    """Place the closed-loop poles of a discrete SISO plant by solving the Diophantine equation.

    With the plant ``B(z)/A(z)`` (``deg A = n``, coprime) and the controller
    ``Q(z)/(F(z)·R(z))``, where ``F = z - 1`` with ``integral=True`` and ``F = 1``
    otherwise, the closed loop's characteristic polynomial is
    ``A·F·R + B·Q``; it is set equal to ``A_cl(z) = Π (z - p_i)`` and solved as one
    linear (Sylvester) system (:func:`labkit.polynomials.solve_diophantine`) with
    ``deg Q = n + deg F - 1`` and ``deg R = len(poles) - n - deg F``.

    The minimal (and default) number of poles is ``2n - 1 + deg F``; the controller
    then has degree ``n - 1 + deg F`` and is causal (``deg Q <= deg(F·R)``). More poles
    raise the controller's denominator degree; fewer cannot be placed by a causal
    controller. For ``models.design_plant(5)`` (``A = z^3 - z^2``, ``B = 4z + 1``) and
    five poles the controller is eq. (2)::

        (q0 + q1 z^-1 + q2 z^-2) / (1 + p1 z^-1 + p2 z^-2)

    Parameters
    ----------
    plant : control.TransferFunction
        Discrete SISO plant (proper; numerator and denominator without common roots).
    poles : sequence of complex
        Closed-loop poles, repeated by multiplicity, complex ones in conjugate pairs.
    integral : bool
        Add an integrator ``1/(1 - z^-1)`` to the controller (one more pole to give):
        one more ``z = 1`` in the loop, so a ramp is followed with zero steady error on
        a plant that already integrates, like the paper's.

    Returns
    -------
    PolePlacement
        A :class:`DifferenceEquation` with the design's ``q``, ``p`` and ``poles``.

    Raises
    ------
    TypeError
        If the plant is not a python-control system, or ``integral`` is not a bool.
    ValueError
        If the plant is continuous or not SISO, is improper, the number of poles is
        wrong, a complex pole has no conjugate, a pole is not finite or not strictly
        inside the unit circle (an unstable closed loop), or ``integral=True`` on a
        plant with a zero at ``z = 1`` (it would cancel the integrator).
    labkit.polynomials.CommonFactorError
        If ``A`` and ``B`` share a root (a cancelled mode cannot be moved); remove it
        first (for the exact models: ``models.design_plant(n, exact=True, minimal=True)``).

    Warns
    -----
    RuntimeWarning
        If the Sylvester system's condition number exceeds :data:`CONDITION_WARNING`
        (a plant zero close to a plant pole: large gains, a fragile design).
    """
    integral = _checks.flag("integral", integral)
    P = _checks.discrete_siso(plant, "plant")
    B, A = _num_den(P)
    if not np.any(B):
        raise ValueError("the plant's numerator is zero: feedback cannot move any pole")
    if len(B) > len(A):
        raise ValueError(
            f"the plant is improper (numerator degree {len(B) - 1} > denominator degree "
            f"{len(A) - 1}); a physical sampled plant has deg B <= deg A"
        )
    if integral and len(B) > 1 and abs(np.polyval(B, 1.0)) <= 1e-9 * float(np.max(np.abs(B))):
        raise ValueError(
            "the plant has a zero at z = 1, which cancels the integrator that integral=True "
            "puts in the controller (1/(z - 1)): that pole-zero pair could not be moved. "
            "Use integral=False, or a plant without a zero at 1"
        )
    shared = common_roots(A, B)
    if shared.size:
        raise CommonFactorError(
            "the plant's numerator and denominator share the root(s) "
            f"{', '.join(f'{z.real:.3g}' if abs(z.imag) < 1e-12 else f'{z:.3g}' for z in shared)} (to 1e-6): a cancelled mode cannot be "
            "moved by feedback, and it also inflates deg A. Cancel the pair first (for the "
            "exact resampled models, which carry such a pair near z = 0: "
            "models.design_plant(n, exact=True, minimal=True); otherwise e.g. "
            "control.minreal(plant, tol)), and if the cancelled root is stable, count it "
            "among the closed-loop poles",
            shared,
        )
    poles = _poles(poles)
    A_cl = poly_from_roots(poles)
    outside = poles[np.abs(poles) >= 1]
    if outside.size:
        raise ValueError(
            "an unstable closed loop was asked for: the pole(s) "
            f"{', '.join(f'{p.real:.4g}' if p.imag == 0 else f'{p:.4g}' for p in outside)} "
            "lie on or outside the unit circle; give poles with |p| < 1"
        )
    F = np.array([1.0, -1.0]) if integral else np.ones(1)
    n, nf = len(A) - 1, len(F) - 1
    needed = 2 * n - 1 + nf
    if n == 0:
        raise ValueError("the plant is a static gain (deg A = 0): there is no pole to place")
    if len(poles) < needed:
        raise ValueError(
            f"a causal controller for this plant (deg A = {n}{', with integrator' if integral else ''}) "
            f"needs at least {needed} closed-loop poles, got {len(poles)}; give {needed} "
            "poles (extra ones can be put at 0 for deadbeat modes)"
        )
    AF = np.polymul(A, F)
    deg_q = n + nf - 1
    deg_r = len(poles) - n - nf
    sol = solve_diophantine(AF, B, A_cl, deg_r, deg_q)
    R, Q = sol.x, sol.y
    if sol.condition > CONDITION_WARNING:
        warnings.warn(
            f"pole placement is ill-conditioned (Sylvester condition number {sol.condition:.3g} > "
            f"{CONDITION_WARNING:g}): a zero of the plant is close to one of its poles, so the "
            "controller needs large gains and is fragile to model error; check the plant, or "
            "cancel the near pair and place its root among the poles",
            RuntimeWarning,
            stacklevel=2,
        )
    if abs(R[0]) <= 1e-12 * max(1.0, np.max(np.abs(Q))):
        # happens only for a biproper plant: A·F·R + B·Q keeps its degree with R's lead 0
        raise ValueError(
            "the requested poles need an improper controller for this biproper plant "
            "(1 + C(∞)·P(∞) = 0, an algebraic loop); move a pole or add a delay to the plant"
        )
    den = np.polymul(F, R)
    lead = den[0]
    den, Q = den / lead, Q / lead
    # as powers of z^-1: both padded to the denominator's degree
    q = np.concatenate([np.zeros(len(den) - len(Q)), Q])
    return PolePlacement(q=q, p=den, dt=float(P.dt), poles=poles, plant=P, condition=sol.condition)


# --- PID ---------------------------------------------------------------------------


def tune_pid(
    plant,
    Kp,
    Ki=(0.0,),
    Kd=(0.0,),
    *,
    Tf: float = 0.0,
    max_overshoot: float = 1.0,
) -> PID:
    """The PID of a gain grid with the smallest step IAE whose overshoot is at most ``max_overshoot``.

    The same criterion as :func:`best_proportional_gain`'s default, over a grid of
    ``(Kp, Ki, Kd)``: every combination is put in unit feedback with ``plant`` (no
    saturation) and its step response measured with :func:`labkit.metrics.loop_step_metrics`.

    Parameters
    ----------
    plant : control.TransferFunction
        Discrete SISO plant the PID acts on (for a PID + Smith design: the delay-free
        model).
    Kp, Ki, Kd : sequence of float
        Grid values (units as in :class:`PID`).
    Tf : float
        Derivative filter time constant, s.
    max_overshoot : float
        Overshoot limit, percent.

    Returns
    -------
    PID
        At the plant's ``dt``, without limits.

    Raises
    ------
    ValueError
        If a grid is empty, or no combination gives a stable loop within the
        overshoot limit.
    """
    P = _checks.discrete_siso(plant, "plant")
    dt = float(P.dt)
    Kp = _checks.real_array("Kp", Kp, unit="(m/tick)/m")
    Ki = _checks.real_array("Ki", Ki, unit="1/s")
    Kd = _checks.real_array("Kd", Kd, unit="s")
    _checks.work("the PID grid", Kp.size * Ki.size * Kd.size, MAX_PID_GRID, "combinations")
    Tf = number("Tf", Tf, minimum=0.0, unit="s")
    max_overshoot = number("max_overshoot", max_overshoot, minimum=0.0, unit="%")
    best, best_iae = None, math.inf
    for kp in np.atleast_1d(Kp):
        for ki in np.atleast_1d(Ki):
            for kd in np.atleast_1d(Kd):
                c = PID(float(kp), float(ki), float(kd), dt, Tf)
                m = _metrics.loop_step_metrics(control.feedback(c.to_tf() * P, 1))
                if m.stable and m.settled and m.overshoot <= max_overshoot and m.iae < best_iae:
                    best, best_iae = c, m.iae
    if best is None:
        raise ValueError(
            f"no PID of the grid keeps the overshoot within {max_overshoot} %; widen the grid "
            "(smaller Kp) or relax max_overshoot"
        )
    return best
