"""Controllers of the visual level, in the paper's difference-equation form (§3.3, §4.2).

Every controller here has the three methods the simulators use:

``step(error) -> command``
    feed the error seen at this T2 instant (the estimated relative position minus the
    desired one, m), get the command of this instant (an increment per T1 tick, m/tick,
    the low level's input, §3.1-3.2); returns a Python ``float``.
``reset()``
    forget the past (zero initial conditions).
``to_tf()``
    the controller as a python-control ``TransferFunction`` at its period ``dt``
    (for a controller with saturation: its linear, unsaturated behaviour).

What is here
------------
:class:`DifferenceEquation` (the general form of §3.3) and :func:`proportional`;
:func:`sweep_proportional` and :func:`best_proportional_gain` (§4.2, K = 0.05);
:func:`pole_placement` (eq. 2); :func:`smith_predictor`; :func:`pid` and
:func:`tune_pid`; :func:`closed_loop`, :func:`characteristic_polynomial` and
:func:`ultimate_gain` to check a design.
python-control has no polynomial pole placement, no Smith predictor and no PID object
with anti-windup, so those are written here (the Diophantine solve lives in
:mod:`labkit.polynomials`, the response metrics in :mod:`labkit.metrics`).

Sign convention: negative feedback, ``u = C(z)·e`` with ``e = r - y``; a closed loop
with plant ``P`` is ``control.feedback(C.to_tf() * P, 1)``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from numbers import Integral, Real

import control
import numpy as np

from labkit import metrics as _metrics
from labkit import params
from labkit._checks import is_number, number
from labkit.polynomials import (
    CommonFactorError,
    as_poly,
    common_roots,
    loop_polynomial,
    poly_from_roots,
    solve_diophantine,
    spectral_radius,
)

__all__ = [
    "DifferenceEquation",
    "proportional",
    "GainSweep",
    "CRITERIA",
    "sweep_proportional",
    "best_proportional_gain",
    "PolePlacement",
    "pole_placement",
    "SmithPredictor",
    "smith_predictor",
    "PID",
    "pid",
    "tune_pid",
    "closed_loop",
    "ultimate_gain",
    "characteristic_polynomial",
]

#: Default sampling period of a visual-level controller, s: ``T2 = 5·T1`` (§3.2).
DEFAULT_DT = params.N_EXPERIMENT * params.T1


def _check_dt(dt) -> float:
    if isinstance(dt, bool) or not isinstance(dt, Real) or not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    return float(dt)


def _check_discrete_siso(sys, name: str = "plant") -> control.TransferFunction:
    return _metrics.check_discrete_siso(sys, name)


def _num_den(sys) -> tuple[np.ndarray, np.ndarray]:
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

    Notes
    -----
    The transfer function is ``(b0 + b1 z^-1 + … + bm z^-m) / (1 - a1 z^-1 - … - an z^-n)``.
    ``step`` works on Python floats and lists (no numpy per call): it runs once per
    T2 inside the simulators' Python loops.
    """

    def __init__(self, b, a=(), dt: float = DEFAULT_DT):
        b = np.atleast_1d(np.asarray(b, dtype=float))
        a = np.atleast_1d(np.asarray(a, dtype=float)) if np.size(a) else np.zeros(0)
        if b.ndim != 1 or b.size == 0:
            raise ValueError("b must be a non-empty 1-D sequence [b0, b1, …, bm]")
        if a.ndim != 1:
            raise ValueError("a must be a 1-D sequence [a1, …, an]")
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))):
            raise ValueError("controller coefficients must be finite")
        self.dt = _check_dt(dt)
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
        ValueError
            If ``tf`` is improper (it would need future errors) or not discrete.
        """
        tf = _check_discrete_siso(tf, "tf")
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
        """
        e = float(error)
        if not math.isfinite(e):
            raise ValueError(f"controller input must be finite, got {error!r}")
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


def proportional(K: float, dt: float = DEFAULT_DT) -> DifferenceEquation:
    """A proportional controller ``x^u_k = K x_k`` at period ``dt`` (s).

    ``K`` has the unit (m/tick)/m: the increment per T1 tick per metre of error.
    """
    if isinstance(K, bool) or not isinstance(K, Real):
        raise TypeError(f"gain must be a real number, got {K!r}")
    K = float(K)
    if not math.isfinite(K):
        raise ValueError(f"gain must be finite, got {K!r}")
    return DifferenceEquation([K], (), dt)


def closed_loop(controller, plant) -> control.TransferFunction:
    """The reference-to-output loop ``C·P/(1 + C·P)`` (negative unit feedback).

    With ``P = models.design_plant(n)`` this is the camera's response to the object,
    ``x_c/x_o`` at the T2 instants: the object is seen through the same vision delay
    as the camera, so the delay in ``P`` is also the delay from ``x_o`` to the error.

    Parameters
    ----------
    controller : object with ``to_tf()``, control.TransferFunction, or float
        A number is a proportional gain (as :func:`labkit.sim.simulate` reads it).
    plant : control.TransferFunction
        Discrete SISO, same ``dt`` as the controller.

    Returns
    -------
    control.TransferFunction

    Raises
    ------
    TypeError
        If ``controller`` is none of the above.
    ValueError
        If the periods differ.
    """
    P = _check_discrete_siso(plant)
    C = _controller_tf(controller, float(P.dt))
    if not math.isclose(float(C.dt), float(P.dt), rel_tol=1e-9):
        raise ValueError(f"controller dt = {C.dt} s and plant dt = {P.dt} s differ; design at the plant's dt")
    return control.feedback(C * P, 1)


def _controller_tf(controller, dt: float) -> control.TransferFunction:
    """The controller's transfer function; a number is a proportional gain at ``dt``."""
    if is_number(controller):
        return proportional(controller, dt).to_tf()
    if isinstance(controller, (control.TransferFunction, control.StateSpace)):
        return _check_discrete_siso(controller, "controller")
    if not callable(getattr(controller, "to_tf", None)):
        raise TypeError(
            "controller must be a gain, a python-control TransferFunction or an object with "
            f"to_tf() (labkit.controllers), got {type(controller).__name__}"
        )
    return _check_discrete_siso(controller.to_tf(), "controller")


def characteristic_polynomial(controller, plant) -> np.ndarray:
    """``A·P_c + B·Q_c``: the closed loop's characteristic polynomial, monic, descending powers.

    Computed from the numerators and denominators directly
    (:func:`labkit.polynomials.loop_polynomial`), not from ``control.feedback`` (which
    need not cancel anything, but also need not keep the factors in a form that is
    easy to compare).

    Parameters
    ----------
    controller : object with ``to_tf()``, control.TransferFunction, or float (a gain)
    plant : control.TransferFunction
        Discrete SISO.

    Returns
    -------
    ndarray
        Coefficients in descending powers of z, leading coefficient 1.
    """
    P = _check_discrete_siso(plant)
    if isinstance(controller, DifferenceEquation):
        # from the coefficients, so that a pole of the controller at z = 0 that
        # python-control would drop along with a zero numerator is kept
        Bq, Pc = controller._z_polys()
    else:
        Bq, Pc = _num_den(_controller_tf(controller, float(P.dt)))
    B, A = _num_den(P)
    return loop_polynomial(Bq, Pc, B, A)


# --- proportional design (§4.2) ------------------------------------------------------


#: The named criteria of :func:`best_proportional_gain`, with what each one picks.
CRITERIA = {
    "fastest_without_overshoot": (
        "smallest IAE among the gains whose step overshoot is at most max_overshoot "
        "(default 1 %): the fastest response that still looks overshoot-free"
    ),
    "settling_time": (
        "smallest 2 % settling time; gains that tie (settling time comes in whole "
        "periods) are separated by the smaller overshoot"
    ),
    "iae": "smallest integral of the absolute error",
    "itae": "smallest integral of time × absolute error",
    "ise": "smallest integral of the squared error",
    "spectral_radius": "smallest largest closed-loop pole magnitude (fastest slowest mode)",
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

        Returns
        -------
        ndarray, shape (k, 2)
            Primary and tie-breaking keys, compared lexicographically.
        """
        if criterion not in CRITERIA:
            raise ValueError(f"unknown criterion {criterion!r}; choose one of {sorted(CRITERIA)}")
        mo = self._max_overshoot if max_overshoot is None else float(max_overshoot)
        inf = math.inf
        keys = np.full((len(self.gains), 2), inf)
        for i, m in enumerate(self.metrics):
            if not m.stable or not m.settled:
                continue
            if criterion == "fastest_without_overshoot":
                if m.overshoot <= mo:
                    keys[i] = (m.iae, m.overshoot)
            elif criterion == "settling_time":
                keys[i] = (round(m.settling_time, 9), m.overshoot)
            elif criterion == "iae":
                keys[i] = (m.iae, 0.0)
            elif criterion == "itae":
                keys[i] = (self.itae[i], 0.0)
            elif criterion == "ise":
                keys[i] = (self.ise[i], 0.0)
            elif criterion == "spectral_radius":
                keys[i] = (self.spectral_radius[i], 0.0)
        return keys

    def best(self, criterion: str = "fastest_without_overshoot", max_overshoot: float | None = None) -> float:
        """The best gain of the sweep under ``criterion`` (see :data:`CRITERIA`).

        Raises
        ------
        ValueError
            If no swept gain qualifies (for example every loop overshoots more than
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


def _p_loop_radius(A, B, K) -> float:
    """Spectral radius of the loop ``K·B/A`` in unit feedback (characteristic ``A + K·B``)."""
    return spectral_radius(loop_polynomial([1.0], [1.0], B, A, gain=K))


def _crossing_gains(A, B) -> np.ndarray:
    """Every real gain ``K > 0`` at which a root of ``A + K·B`` can lie on the unit circle.

    On ``|z| = 1`` with real coefficients, ``A(z) + K·B(z) = 0`` implies the same for
    the reciprocal polynomials ``Ã(z) = z^d A(1/z)``, ``B̃(z) = z^d B(1/z)``
    (``d = deg A``), so such a ``z`` is a root of ``A·B̃ - Ã·B``; each of its roots near the
    unit circle gives a candidate ``K = -A(z)/B(z)``. The set is finite and contains
    every crossing (it may contain a few gains where nothing crosses, which is harmless:
    the caller tests the intervals between them). ``z = ±1`` (a real root crossing)
    are added explicitly, being the roots most sensitive to round-off.
    """
    d = len(A) - 1
    Bp = np.concatenate([np.zeros(d + 1 - len(B)), B])  # B padded to degree d
    At, Bt = A[::-1], Bp[::-1]
    W = np.polysub(np.polymul(A, Bt), np.polymul(At, Bp))
    zs = [1.0 + 0j, -1.0 + 0j]
    W = as_poly(W, "crossing polynomial")
    if np.any(W) and len(W) > 1:
        r = np.roots(W)
        zs += [z for z in r if abs(abs(z) - 1) < 1e-3]
    ks = []
    for z in zs:
        z = z / abs(z)
        bz = np.polyval(Bp, z)
        if abs(bz) < 1e-12 * max(1.0, float(np.max(np.abs(Bp)))):
            continue
        k = -np.polyval(A, z) / bz
        if k.real > 0 and abs(k.imag) <= 1e-6 * max(1.0, abs(k)):
            ks.append(float(k.real))
    return np.unique(np.asarray(ks, float))


def ultimate_gain(plant, k_max: float = 1e6) -> float:
    """The gain at which the loop ``K·P/(1+K·P)`` loses stability as ``K`` grows.

    The upper end of the first interval of positive gains with a stable loop. The
    closed-loop roots are those of ``A + K·B``; they can cross the unit circle only at
    a finite set of gains (:func:`_crossing_gains`: on ``|z| = 1``, ``K = -A(z)/B(z)``
    must be real, a polynomial condition). Stability is constant between two
    consecutive candidates, so one test per interval finds the first stable one, however
    narrow, and bisection (to 1e-12 relative) pins its end. No frequency grid is
    involved, and plants with poles on the unit circle are fine (an integrator: the
    loop is marginal at ``K = 0`` and stable just above).

    Parameters
    ----------
    plant : control.TransferFunction
        Discrete SISO plant ``B/A`` (or a loop gain ``C·P``).
    k_max : float
        Largest gain considered; ``inf`` is returned if the loop is still stable there.

    Returns
    -------
    float
        ``K_u`` in the controller's gain unit, > 0 (``inf`` if the first stable
        interval reaches ``k_max``).

    Raises
    ------
    ValueError
        If no positive gain up to ``k_max`` gives a stable loop (for example a plant
        whose gain is negative: use ``-P`` and a negative ``K``).
    """
    P = _check_discrete_siso(plant)
    k_max = float(k_max)
    if not k_max > 0:
        raise ValueError(f"k_max must be > 0, got {k_max!r}")
    B, A = _num_den(P)
    B, A = B / A[0], A / A[0]
    if not np.any(B):
        raise ValueError("the plant's numerator is zero: no gain moves its poles")
    stable = lambda k: _metrics.radius_is_stable(_p_loop_radius(A, B, k))  # noqa: E731
    cand = _crossing_gains(A, B)
    cand = cand[cand < k_max]
    edges = np.concatenate([[0.0], cand, [k_max]])
    mids = [math.sqrt(lo * hi) if lo > 0 else 0.5 * hi for lo, hi in zip(edges[:-1], edges[1:])]
    ok = [stable(m) for m in mids]
    if any(ok):
        first = ok.index(True)
        # a candidate where nothing crosses separates two stable intervals: merge them
        last = first
        while last + 1 < len(ok) and ok[last + 1]:
            last += 1
        if last == len(ok) - 1:
            return math.inf
        # one crossing between the two midpoints (at the candidate edges[last + 1])
        a, b = mids[last], mids[last + 1]
        while b - a > 1e-12 * b:
            m = 0.5 * (a + b)
            if stable(m):
                a = m
            else:
                b = m
        return float(b)
    raise ValueError(
        f"no positive gain up to {k_max:g} gives a stable loop with this plant (the roots "
        "of A + K·B stay on or outside the unit circle); if the plant's gain is negative, "
        "design for -P and use a negative gain"
    )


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
    P = _check_discrete_siso(plant)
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
        gains = np.round(resolution * np.arange(1, int(math.ceil(K_u / resolution))), 12)
    else:
        try:
            K_u = ultimate_gain(P)
        except ValueError:
            K_u = math.nan
        gains = np.sort(np.atleast_1d(np.asarray(gains, dtype=float)))
        if gains.ndim != 1 or gains.size == 0 or not np.all(np.isfinite(gains)):
            raise ValueError("gains must be a non-empty 1-D sequence of finite numbers")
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
    """
    if criterion not in CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; choose one of {sorted(CRITERIA)}")
    sweep = sweep_proportional(plant, gains=gains, resolution=resolution, max_overshoot=max_overshoot)
    return sweep.best(criterion)


# --- pole placement (§4.2, eq. 2) ----------------------------------------------------


class PolePlacement(DifferenceEquation):
    """A pole-placement controller: a :class:`DifferenceEquation` that remembers its design.

    Attributes
    ----------
    q : ndarray
        ``[q0, q1, …]``: numerator in powers of ``z^-1`` (eq. 2's ``q0 + q1 z^-1 + …``).
    p : ndarray
        ``[1, p1, p2, …]``: denominator in powers of ``z^-1``, including any fixed
        factor such as the integrator's ``1 - z^-1``.
    poles : ndarray of complex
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


#: Condition number of the Sylvester system above which :func:`pole_placement` warns:
#: a zero of the plant lies close to one of its poles (nearly a common factor), so the
#: controller's gains come out large and the design is fragile to model error. For
#: ``(z - 0.5 + δ)/((z - 1)(z - 0.5))`` with three poles at 0.1: δ = 1e-2 gives
#: condition 942 and gains ~10, δ = 1e-3 gives 9.6e3 and gains ~130, δ = 1e-5 gives
#: 9.7e5 and gains ~1.3e4. The paper's design has 44, its integral variant 66.
CONDITION_WARNING = 1e3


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
    if not isinstance(integral, (bool, np.bool_)):
        raise TypeError(f"integral must be True or False, got {integral!r}")
    integral = bool(integral)
    P = _check_discrete_siso(plant)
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
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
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


# --- Smith predictor ---------------------------------------------------------------


class _TFStepper:
    """Output of a strictly proper discrete transfer function, one sample at a time.

    ``output()`` gives ``y_k`` (which depends only on past inputs), then ``push(u_k)``
    advances the state.
    """

    def __init__(self, tf):
        num, den = _num_den(tf)
        if len(num) >= len(den):
            raise ValueError("internal: the model must be strictly proper")
        num = np.concatenate([np.zeros(len(den) - len(num)), num]) / den[0]
        self._b = tuple(float(v) for v in num[1:])  # b0 = 0
        self._a = tuple(float(v) for v in -den[1:] / den[0])
        self.reset()

    def reset(self):
        self._u = [0.0] * len(self._b)
        self._y = [0.0] * len(self._a)
        self._yk = 0.0

    def output(self) -> float:
        y = 0.0
        for bi, ui in zip(self._b, self._u):
            y += bi * ui
        for ai, yi in zip(self._a, self._y):
            y += ai * yi
        self._yk = y
        return y

    def push(self, u: float) -> None:
        if self._u:
            self._u.pop()
            self._u.insert(0, u)
        if self._y:
            self._y.pop()
            self._y.insert(0, self._yk)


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
    primary : object with ``step``, ``reset``, ``to_tf``, ``dt``
        For example :func:`proportional` or :func:`pid`.
    model : control.TransferFunction
        Delay-free model ``G_m``, strictly proper, at the primary's ``dt``.
    delay : int
        Delay ``d`` in samples (``>= 1``).

    Notes
    -----
    With an integrating model such as the paper's, the Smith predictor rejects a
    constant *input* disturbance only with a steady error; reference steps, the
    paper's test, are not affected.
    """

    def __init__(self, primary, model, delay: int):
        for meth in ("step", "reset", "to_tf"):
            if not callable(getattr(primary, meth, None)):
                raise TypeError(f"primary controller must have a {meth}() method, got {type(primary).__name__}")
        G = _check_discrete_siso(model, "model")
        dt = float(getattr(primary, "dt", G.dt))
        if not math.isclose(dt, float(G.dt), rel_tol=1e-9):
            raise ValueError(f"model dt = {G.dt} s differs from the primary controller's dt = {dt} s")
        if isinstance(delay, bool) or not isinstance(delay, Integral) or delay < 1:
            raise ValueError(f"delay must be a whole number of samples >= 1, got {delay!r}")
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
        self._pred = _TFStepper(G)
        self.reset()

    def reset(self) -> None:
        """Forget the past: reset the primary controller, the model and its delay line."""
        self.primary.reset()
        self._pred.reset()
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
        e = float(error)
        if not math.isfinite(e):
            raise ValueError(f"controller input must be finite, got {error!r}")
        y_hat = self._pred.output()
        y_old = self._hist[-1]
        u = float(self.primary.step(e - (y_hat - y_old)))
        self._pred.push(u)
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


def smith_predictor(primary, model, delay: int) -> SmithPredictor:
    """A Smith predictor around ``primary`` (see :class:`SmithPredictor`).

    For the paper's loop: ``smith_predictor(proportional(K), models.reduced_plant(5), 1)``,
    the model being ``G'_robot`` and the delay the one-T2 vision delay, since
    ``design_plant(5) = z^-1 · reduced_plant(5)``.
    """
    return SmithPredictor(primary, model, delay)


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
    """

    def __init__(self, Kp=0.0, Ki=0.0, Kd=0.0, dt=DEFAULT_DT, Tf=0.0, u_min=None, u_max=None):
        vals = {"Kp": Kp, "Ki": Ki, "Kd": Kd, "Tf": Tf}
        for k, v in vals.items():
            if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v):
                raise ValueError(f"{k} must be a finite real number, got {v!r}")
        if Tf < 0:
            raise ValueError(f"Tf must be >= 0 s, got {Tf!r}")
        self.dt = _check_dt(dt)
        self.Kp, self.Ki, self.Kd, self.Tf = float(Kp), float(Ki), float(Kd), float(Tf)
        lo = -math.inf if u_min is None else float(u_min)
        hi = math.inf if u_max is None else float(u_max)
        if not lo < hi:
            raise ValueError(f"need u_min < u_max, got u_min={u_min!r}, u_max={u_max!r}")
        self.u_min, self.u_max = lo, hi
        self._alpha = self.Tf / (self.Tf + self.dt)
        self._beta = self.Kd / (self.Tf + self.dt)
        self.reset()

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
        e = float(error)
        if not math.isfinite(e):
            raise ValueError(f"controller input must be finite, got {error!r}")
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
        return (
            f"PID(Kp={self.Kp}, Ki={self.Ki}, Kd={self.Kd}, dt={self.dt}, Tf={self.Tf}, "
            f"u_min={self.u_min}, u_max={self.u_max})"
        )


def pid(Kp=0.0, Ki=0.0, Kd=0.0, dt=DEFAULT_DT, Tf=0.0, u_min=None, u_max=None) -> PID:
    """A discrete PID with anti-windup (see :class:`PID`)."""
    return PID(Kp, Ki, Kd, dt, Tf, u_min, u_max)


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
    P = _check_discrete_siso(plant)
    dt = float(P.dt)
    for name, grid in (("Kp", Kp), ("Ki", Ki), ("Kd", Kd)):
        if np.size(grid) == 0:
            raise ValueError(f"the {name} grid is empty; give at least one value")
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
