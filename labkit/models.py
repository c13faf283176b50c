"""Transfer-function models of the 1-DOF loop: the arm, the ALTER low level, the reduced model.

The chain of one cartesian coordinate (paper §3.1, Fig. 2; §4.1, Figs. 6-7):

1. The PC program runs every ``T1`` = 28 ms. It adds the increment ``u_k`` it receives
   from the visual level to the destination it keeps (the integrator of §3.1, because
   the visual level is a velocity loop) and sends the new destination
   ``p_k = p_{k-1} + u_k`` in the same cycle.
2. VAL-II hands ``p_k`` to the servos 37.5 ms after the start of the cycle: a pure
   transport delay ``d``.
3. The arm follows the destination through ``G_arm(s) = 1/((1+τ1 s)(1+τ2 s))`` (eq. 1).

python-control has no pure delay in discrete design, so the delay is handled here by
**state augmentation** (not by a Padé approximation): writing ``d = m·T1 + ε`` with
``m = floor(d/T1)`` and ``0 <= ε < T1``, during the tick interval ``[jT1, (j+1)T1)`` the
servos hold ``p_{j-m-1}`` for the first ``ε`` seconds and ``p_{j-m}`` for the rest. The
discrete state carries the arm's continuous state at the tick and the last ``m + 1``
destinations; the arm is propagated exactly across both sub-intervals with matrix
exponentials. The result is exact at the ticks (it equals the modified z-transform of
the delayed arm, times ``z/(z-1)``).

Sign convention: positions in metres along the coordinate, increments in metres per
tick; the camera position ``x_c`` is the arm's output.

The paper writes the low level as ``G_robot(z) = G_arm(z)/(z-1)``; its reduced model
``(4z+1)/(z(z-1))`` at ``T2 = 5·T1`` is what the chain above gives when the integrator
accumulates and sends in the same cycle (``z/(z-1)``) and ``G_arm(z)`` includes the
37.5 ms delay: the first four of the five increments of a T2 period reach the servos
within that period (at 37.5, 65.5, 93.5 and 121.5 ms) and the fifth at 149.5 ms, in the
next one. :func:`reduced_plant` with ``exact=True`` derives the exact numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import NamedTuple
from numbers import Integral

import control
import numpy as np
from scipy.linalg import expm

from labkit import params
from labkit import _checks
from labkit._checks import number

__all__ = ["G_arm", "AlterLowLevel", "ArmStep", "Lifted", "check_n", "reduced_plant",
           "design_plant", "MIN_TIME", "MAX_TIME", "MAX_DELAY_TICKS", "MAX_ARM_STEPS", "MAX_LENS_GAIN_RATIO"]

#: Shortest period, delay or time constant accepted, in s. The paper's are milliseconds;
#: from a microsecond to a quarter of an hour (:data:`MAX_TIME`) the arm's exponentials
#: stay finite, accurate to 1e-7 even at T1/τ = 1e9 (1e-12 at the paper's numbers).
MIN_TIME = 1e-6
#: Longest period, delay or time constant accepted, in s (see :data:`MIN_TIME`).
MAX_TIME = 1e3
#: Most whole T1 periods in the delay, one state each: beyond about 30 the T1 transfer
#: function from ``control.ss2tf`` loses its digits (1e-9 at 30, 1e-6 at 40, nothing at
#: 60). 32 ticks is 0.9 s at the paper's T1, 24 times its 37.5 ms.
MAX_DELAY_TICKS = 32
#: Most durations in one :meth:`AlterLowLevel.arm_step` call, each a 3×3 exponential of
#: 0.25 ms: a few seconds at most (the simulator asks for 28, one per point in a tick).
MAX_ARM_STEPS = 10_000
#: Largest lens-gain ratio ``K_l / K̂_l`` (and smallest, its inverse): an estimate off a
#: millionfold is no calibration, and the loop polynomials stay far from overflow.
MAX_LENS_GAIN_RATIO = 1e6


def check_n(n) -> int:
    """Validate the rate ratio ``n = T2/T1`` (an integer in 3…9, §3.2) and return it.

    Parameters
    ----------
    n : int
        The ratio to check (numpy integers are accepted).

    Returns
    -------
    int

    Raises
    ------
    TypeError
        If ``n`` is not an integer (a bool or a float such as 5.0 is refused).
    ValueError
        If ``n`` is outside ``params.N_MIN … params.N_MAX``.
    """
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, Integral):
        raise TypeError(f"n = T2/T1 must be an integer, got {n!r} ({type(n).__name__})")
    if not params.N_MIN <= n <= params.N_MAX:
        raise ValueError(
            f"n = T2/T1 must be in {params.N_MIN}…{params.N_MAX} (paper §3.2), got {n}"
        )
    return int(n)


def _check_time(name: str, value, allow_zero: bool = False) -> float:
    t = number(name, value, minimum=0.0, strict=not allow_zero, unit="s")
    if (t != 0.0 or not allow_zero) and not MIN_TIME <= t <= MAX_TIME:
        zero = "0 or " if allow_zero else ""
        raise ValueError(f"{name} must be {zero}{MIN_TIME:g} s to {MAX_TIME:g} s, got {value!r}")
    return t


def G_arm(tau1: float = params.TAU1, tau2: float = params.TAU2) -> control.TransferFunction:
    """The arm's response to a new destination, eq. (1): ``1/((1+τ1 s)(1+τ2 s))``.

    Parameters
    ----------
    tau1, tau2 : float
        Time constants in s (default 3 ms and 5 ms, eq. 1), each from :data:`MIN_TIME`
        to :data:`MAX_TIME`.

    Returns
    -------
    control.TransferFunction
        Continuous-time, unit DC gain (metres of motion per metre of destination).

    Raises
    ------
    TypeError, ValueError
        For a time constant that is not a real number from ``MIN_TIME`` to ``MAX_TIME``.
    """
    tau1 = _check_time("tau1", tau1)
    tau2 = _check_time("tau2", tau2)
    return control.tf([1.0], [tau1 * tau2, tau1 + tau2, 1.0])


class ArmStep(NamedTuple):
    """Exact arm propagation over a duration with the destination held (:meth:`AlterLowLevel.arm_step`).

    Attributes
    ----------
    Phi : ndarray, shape (2, 2) or (k, 2, 2)
        ``exp(A tau)``: how the arm state carries over.
    Gamma : ndarray, shape (2,) or (k, 2)
        ``∫_0^tau exp(A s) ds · B``: the response to a held unit destination.
    """

    Phi: np.ndarray
    Gamma: np.ndarray


class Lifted(NamedTuple):
    """The low level's exact maps over one T2 period with the increment held (lifting).

    Attributes
    ----------
    A2 : ndarray, shape (N, N)
        State map over a whole period, ``A^n``.
    B2 : ndarray, shape (N,)
        Input map over a whole period, ``(A^{n-1} + … + A + I) B``.
    L : ndarray, shape (n, N, N)
        ``A^i`` for the ticks ``i = 0 … n-1`` inside the period.
    M : ndarray, shape (n, N)
        ``(A^{i-1} + … + I) B`` for the same ticks (zero for ``i = 0``).
    """

    A2: np.ndarray
    B2: np.ndarray
    L: np.ndarray
    M: np.ndarray


def _read_only(*arrays):
    for a in arrays:
        a.flags.writeable = False
    return arrays


@dataclass(frozen=True)
class AlterLowLevel:
    """The ALTER low level of one coordinate: integrator, transport delay and arm (Fig. 2).

    Parameters
    ----------
    T1 : float
        Low-level period in s (28 ms, §3.1), from :data:`MIN_TIME` to :data:`MAX_TIME`.
    delay : float
        Transport delay from the start of a cycle to the servos, in s (37.5 ms, §3.1):
        0, or from :data:`MIN_TIME` to :data:`MAX_TIME`, and at most
        :data:`MAX_DELAY_TICKS` whole periods T1 (one state each).
    tau1, tau2 : float
        Time constants of ``G_arm`` in s (eq. 1), :data:`MIN_TIME` to :data:`MAX_TIME`.

    Raises
    ------
    TypeError, ValueError
        For a parameter that is not a real number in its range, a delay of more than
        ``MAX_DELAY_TICKS`` periods, or an exact discrete model that is not finite.

    Notes
    -----
    The arm's continuous state is ``[x, dx/dt]`` (position in m, velocity in m/s) with
    ``τ1 τ2 x'' + (τ1+τ2) x' + x = r``, ``r`` the destination the servos hold.
    The discrete state at tick ``j`` (before the increment ``u_j`` is added) is
    ``[x, dx/dt, p_{j-1}, p_{j-2}, …, p_{j-m-1}]``.
    """

    T1: float = params.T1
    delay: float = params.ALTER_DELAY
    tau1: float = params.TAU1
    tau2: float = params.TAU2

    def __post_init__(self):
        object.__setattr__(self, "T1", _check_time("T1", self.T1))
        object.__setattr__(self, "delay", _check_time("delay", self.delay, allow_zero=True))
        object.__setattr__(self, "tau1", _check_time("tau1", self.tau1))
        object.__setattr__(self, "tau2", _check_time("tau2", self.tau2))
        _checks.work("delay / T1", self.m, MAX_DELAY_TICKS, "whole periods of delay (one state each)",
                     "use a longer T1 or a shorter delay")
        # The model every method uses, made (and checked) once, here.
        if not all(np.isfinite(m).all() for m in self.matrices):
            raise ValueError(f"{self!r} gives a discrete model that is not finite: the time constants are too far "
                             "from T1")

    # --- the delay split d = m*T1 + eps ------------------------------------------------
    @property
    def m(self) -> int:
        """Whole T1 periods in the delay."""
        return int(math.floor(self.delay / self.T1 + 1e-12))

    @property
    def eps(self) -> float:
        """Fractional part of the delay, in s (``0 <= eps < T1``)."""
        return max(self.delay - self.m * self.T1, 0.0)

    @property
    def n_states(self) -> int:
        """Size of the discrete state: 2 arm states and ``m + 1`` destinations."""
        return 2 + self.m + 1

    # --- the arm in continuous time -----------------------------------------------------
    @property
    def A_arm(self) -> np.ndarray:
        """Continuous arm matrix (2×2) for the state ``[x, dx/dt]``."""
        t12, ts = self.tau1 * self.tau2, self.tau1 + self.tau2
        return np.array([[0.0, 1.0], [-1.0 / t12, -ts / t12]])

    @property
    def B_arm(self) -> np.ndarray:
        """Continuous arm input vector (2,) for the destination ``r`` in m."""
        return np.array([0.0, 1.0 / (self.tau1 * self.tau2)])

    def arm_step(self, tau) -> ArmStep:
        """Exact arm propagation over ``tau`` seconds with the destination held.

        Parameters
        ----------
        tau : float or array_like, shape (k,)
            Durations in s, each from 0 to :data:`MAX_TIME`; at most
            :data:`MAX_ARM_STEPS` of them.

        Returns
        -------
        ArmStep
            ``(Phi, Gamma)``, one per duration when ``tau`` is an array.

        Raises
        ------
        TypeError, ValueError
            For a duration that is not a real number from 0 to ``MAX_TIME``, or a
            ``tau`` that is empty, not 1-D or longer than ``MAX_ARM_STEPS``.
        """
        taus = _checks.real_values("tau", tau, unit="s", max_size=MAX_ARM_STEPS)
        if taus.ndim > 1 or taus.size == 0:
            raise ValueError(f"tau must be a duration or a non-empty 1-D array of them, in s, got shape {taus.shape}")
        taus = np.atleast_1d(taus)
        out = (taus < 0) | (taus > MAX_TIME)
        if out.any():
            raise ValueError(f"tau must be 0 s to {MAX_TIME:g} s, got {taus[out][0]!r}")
        M = np.zeros((3, 3))
        M[:2, :2] = self.A_arm
        M[:2, 2] = self.B_arm
        # (finite throughout the bounds: from 1 µs to 1000 s for every time and duration)
        E = np.array([expm(M * t) for t in taus])
        Phi, Gamma = E[:, :2, :2], E[:, :2, 2]
        if np.ndim(tau) == 0:
            return ArmStep(Phi[0], Gamma[0])
        return ArmStep(Phi, Gamma)

    # --- the discrete model at T1 -------------------------------------------------------
    @cached_property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of the exact discrete model at T1 (input u in m/tick, output x_c in m)."""
        # shared by equal low levels: a simulator builds the default one on every call
        return _matrices(self)

    def _build_matrices(self):
        m, eps, T1 = self.m, self.eps, self.T1
        N = self.n_states
        Phi_T, _ = self.arm_step(T1)
        Phi_b, Gam_b = self.arm_step(T1 - eps)  # second sub-interval, holds p_{j-m}
        _, Gam_a = self.arm_step(eps)  # first sub-interval, holds p_{j-m-1}
        A = np.zeros((N, N))
        B = np.zeros(N)
        # arm: x+ = Phi(T1) x + Phi(T1-eps) Gamma(eps) p_{j-m-1} + Gamma(T1-eps) p_{j-m}
        A[:2, :2] = Phi_T
        A[:2, 2 + m] += Phi_b @ Gam_a  # q_{m+1} = p_{j-m-1}
        if m == 0:
            # p_j = p_{j-1} + u_j reaches the servos within this interval
            A[:2, 2] += Gam_b
            B[:2] += Gam_b
        else:
            A[:2, 2 + m - 1] += Gam_b  # q_m = p_{j-m}
        # integrator: q1+ = q1 + u ; buffer shifts
        A[2, 2] = 1.0
        B[2] = 1.0
        for i in range(3, N):
            A[i, i - 1] = 1.0
        C = np.zeros(N)
        C[0] = 1.0
        return _read_only(A, B, C, np.zeros(1))

    def discrete(self) -> control.StateSpace:
        """The low level at T1 as a python-control state-space system.

        Returns
        -------
        control.StateSpace
            ``dt = T1``. Input: the increment ``u_k`` from the visual level, in m per
            tick. Output: the camera (arm) position at the tick, in m.
        """
        A, B, C, D = self.matrices
        return control.ss(A, B.reshape(-1, 1), C.reshape(1, -1), D.reshape(1, 1), dt=self.T1)

    def tf(self) -> control.TransferFunction:
        """The low level at T1 as a transfer function.

        Returns
        -------
        control.TransferFunction
            ``dt = T1``, from the increment (m/tick) to the camera position (m), with
            the terms below the :func:`_trim_tf` threshold removed.
        """
        return _trim_tf(control.ss2tf(self.discrete()))

    def lifted(self, n: int) -> Lifted:
        """Exact maps over one ``T2 = n·T1`` period with the increment held for ``n`` ticks.

        Parameters
        ----------
        n : int
            ``T2/T1``, 3…9.

        Returns
        -------
        Lifted
            Cached per ``(low level, n)``; the arrays are read-only.

        Raises
        ------
        TypeError, ValueError
            For an ``n`` that is not an integer in 3…9.
        """
        return _lifted(self, check_n(n))

    def resampled(self, n: int) -> control.StateSpace:
        """The low level seen at ``T2 = n·T1`` with the increment held for ``n`` ticks.

        Parameters
        ----------
        n : int
            ``T2/T1``, 3…9.

        Returns
        -------
        control.StateSpace
            The exact single-rate equivalent (lifting): ``A2 = A^n``,
            ``B2 = (A^{n-1} + … + A + I) B``, ``dt = n·T1``.

        Raises
        ------
        TypeError, ValueError
            For an ``n`` that is not an integer in 3…9.
        """
        lift = self.lifted(n)
        _, _, C, D = self.matrices
        return control.ss(lift.A2, lift.B2.reshape(-1, 1), C.reshape(1, -1), D.reshape(1, 1), dt=n * self.T1)


@lru_cache(maxsize=128)
def _matrices(low_level: AlterLowLevel):
    return low_level._build_matrices()


@lru_cache(maxsize=128)
def _lifted(low_level: AlterLowLevel, n: int) -> Lifted:
    A, B, _, _ = low_level.matrices
    N = A.shape[0]
    L = np.empty((n, N, N))
    M = np.empty((n, N))
    L[0] = np.eye(N)
    M[0] = 0.0
    for i in range(1, n):
        L[i] = A @ L[i - 1]
        M[i] = A @ M[i - 1] + B
    return Lifted(*_read_only(A @ L[n - 1], A @ M[n - 1] + B, L, M))


def _z_tf(num, den, dt) -> control.TransferFunction:
    return control.tf(np.asarray(num, float), np.asarray(den, float), dt)


def _paper_reduced_plant(n: int = params.N_EXPERIMENT) -> control.TransferFunction:
    """The paper's rounded reduced model at ``T2 = n·T1`` (§4.1).

    Parameters
    ----------
    n : int
        ``T2/T1``, 3…9.

    Returns
    -------
    control.TransferFunction
        ``((n-1)z + 1)/(z(z-1))``, ``dt = n·T1``; for ``n = 5`` the paper's
        ``(4z+1)/(z(z-1))``.

    Raises
    ------
    TypeError, ValueError
        For an ``n`` that is not an integer in 3…9.
    """
    n = check_n(n)
    return _z_tf([n - 1, 1], [1, -1, 0], n * params.T1)


def _trim_tf(sys: control.TransferFunction, tol: float = 1e-13) -> control.TransferFunction:
    """Drop coefficients below ``tol`` (relative to the largest) and common powers of z.

    ``ss2tf`` leaves round-off-sized leading coefficients (about 1e-16) and common ``z``
    factors (poles at the origin cancelled by zeros at the origin). The one rule, for
    every ``n``: a coefficient below 1e-13 of the largest is set to zero. That also
    drops an arm mode once ``exp(-T2/τ2) < 1e-13`` (from ``n = 6`` on: ``exp(-168/5)``
    is 2.5e-15), whose whole contribution to any output is below that fraction; for
    ``n = 3…5`` the arm pole (5.1e-8, 1.9e-10, 6.9e-13) is kept.
    """
    num = np.asarray(sys.num[0][0], float)
    den = np.asarray(sys.den[0][0], float)
    scale = max(np.max(np.abs(num)), np.max(np.abs(den)))
    num = np.where(np.abs(num) < tol * scale, 0.0, num)
    den = np.where(np.abs(den) < tol * scale, 0.0, den)
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    if den.size == 0:  # ss2tf's numerator dwarfs its denominator: an ill-conditioned model
        raise ValueError("the model's transfer function is not defined to working precision")
    # cancel common trailing zeros: z^k factors on both sides
    while len(num) > 1 and len(den) > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num, den = num[:-1], den[:-1]
    lead = den[0]
    return _z_tf(num / lead, den / lead, sys.dt)


def reduced_plant(
    n: int = params.N_EXPERIMENT,
    exact: bool = False,
    *,
    low_level: AlterLowLevel | None = None,
    minimal: bool = False,
) -> control.TransferFunction:
    """The single-rate model of the low level at ``T2 = n·T1`` (§4.1, Fig. 7).

    Parameters
    ----------
    n : int
        Rate ratio ``T2/T1``, 3…9 (§3.2).
    exact : bool
        ``False`` (default): the rounded ``((n-1)z+1)/(z(z-1))``, the paper's at n = 5 (§4.1), carried to other n.
        ``True``: the exact resampling of the chain of :class:`AlterLowLevel`
        (integrator, transport delay, arm), derived by lifting its T1 model.
    low_level : AlterLowLevel, optional
        The chain to resample when ``exact=True`` (default: the paper's numbers); use it
        to study a different delay or arm.
    minimal : bool
        With ``exact=True``: leave out the arm's residual motion at the T2 instants,
        which the exact model carries as a pole ``exp(-T2/τ2)`` next to a zero, both
        near the origin (pole 5.1e-8 at n = 3, 1.9e-10 at n = 4, 6.9e-13 at n = 5). Such a
        near-cancelling pair makes pole placement ill-conditioned. The result is the
        integrator times the T2 increments of a held input, those below 1e-6 of ``n``
        dropped and the last kept one adjusted so that the increments still add up to
        ``n`` (the integrator's gain stays exact); for the paper's chain that is
        ``(b1 z + (n - b1))/(z(z-1))`` with ``b1 = 3.9411`` at n = 5. Its pulse
        response differs from the exact one by less than ``1e-6·n`` (8.5e-7 at n = 3,
        3.1e-9 at n = 4, 1.2e-11 at n = 5).

    Returns
    -------
    control.TransferFunction
        Input: the increment per T1 tick, held over the T2 period (m/tick). Output: the
        camera position at the T2 instants (m). ``dt = n·T1``.

    Raises
    ------
    TypeError, ValueError
        For an ``n`` that is not an integer in 3…9, an ``exact`` or ``minimal`` that is
        not a bool, a ``low_level`` that is not an :class:`AlterLowLevel`, ``low_level``
        or ``minimal`` without ``exact=True``, or (``minimal``) a pulse response that
        does not settle within 64 T2 periods.
    """
    n = check_n(n)
    exact = _checks.flag("exact", exact)
    _checks.instance("low_level", low_level, AlterLowLevel, "a labkit.models.AlterLowLevel", allow_none=True)
    minimal = _checks.flag("minimal", minimal)
    if not exact:
        if low_level is not None or minimal:
            raise ValueError("low_level and minimal are used only with exact=True; the paper's form is fixed")
        return _paper_reduced_plant(n)
    low_level = low_level or AlterLowLevel()
    if minimal:
        return _integrator_fir(low_level, n)
    return _trim_tf(control.ss2tf(low_level.resampled(n)))


# T2 periods for the short model's pulse response to settle: 3 for the paper's chain, at
# most 11 more for the longest delay accepted.
_FIR_PERIODS = 64


def _integrator_fir(low_level: AlterLowLevel, n: int, tol: float = 1e-6) -> control.TransferFunction:
    """``G(z) = z/(z-1) · Σ g_k z^-k`` from the exact T2 increments of a held input."""
    lift = low_level.lifted(n)
    _, _, C, _ = low_level.matrices
    # pulse response h_k = C A2^(k-1) B2 until it has settled at n increments
    h, x = [0.0], lift.B2.copy()
    for _ in range(_FIR_PERIODS):
        h.append(float(C @ x))
        if len(h) > 2 and abs(h[-1] - n) < 1e-15 * n and abs(h[-2] - n) < 1e-15 * n:
            break
        x = lift.A2 @ x
    else:
        raise ValueError(f"minimal=True needs the pulse response to settle within {_FIR_PERIODS} T2 periods; it "
                         f"has not for {low_level!r} at n = {n}: use the exact model (minimal=False)")
    g = np.diff(h, prepend=0.0)
    g[np.abs(g) < tol * n] = 0.0
    last = int(np.nonzero(g)[0][-1])
    g = g[: last + 1]
    g[last] += n - g.sum()
    # Σ g_k z^-k · z/(z-1) = (Σ g_k z^(L-k)) / (z^(L-1) (z-1)), L = last
    num = np.trim_zeros(g, "f")
    den = np.polymul([1.0, -1.0], np.eye(1, max(last, 1), 0).ravel()) if last >= 1 else np.array([1.0, -1.0])
    if last == 0:  # g_0 only: feedthrough, G = g0 z/(z-1)
        return _z_tf([g[0], 0.0], [1.0, -1.0], n * low_level.T1)
    return _z_tf(num, den, n * low_level.T1)


def design_plant(
    n: int = params.N_EXPERIMENT,
    exact: bool = False,
    lens_gain_ratio: float = 1.0,
    *,
    low_level: AlterLowLevel | None = None,
    minimal: bool = False,
) -> control.TransferFunction:
    """The plant controller design works on: vision delay, lens-gain ratio, reduced model.

    ``P(z) = (K_l / K̂_l) · z^{-1} · G'_robot(z)`` (Fig. 3 reduced as in Fig. 7): the
    image grabbed at one T2 instant is processed during one T2 period (§3.2), and the
    lens gain ``K_l`` and its estimate ``K̂_l`` cancel only when the estimate is right.

    Parameters
    ----------
    n : int
        Rate ratio ``T2/T1``, 3…9.
    exact : bool
        Use the exact resampled model instead of the paper's rounded one.
    lens_gain_ratio : float
        ``K_l / K̂_l``, 1 for an exact estimate; ``1/MAX_LENS_GAIN_RATIO`` to :data:`MAX_LENS_GAIN_RATIO`.
    low_level : AlterLowLevel, optional
        Passed to :func:`reduced_plant` (``exact=True`` only).
    minimal : bool
        Passed to :func:`reduced_plant` (``exact=True`` only): the exact model without
        the arm's near-cancelling residual mode, for pole placement.

    Returns
    -------
    control.TransferFunction
        From the controller output (m/tick) to the camera displacement as the controller
        sees it through the vision level (m), ``dt = n·T1``. For ``n = 5`` and the
        defaults: ``(4z+1)/(z^3 - z^2)``.

    Notes
    -----
    Sign: the controller's input is ``e = ĉx_o - ĉx_o^d``, and the camera moving towards
    the object lowers it, so the loop is the usual negative feedback
    ``e = r - P·u`` with ``r = (K_l/K̂_l)·z^{-1}·x_o - ĉx_o^d``:
    ``control.feedback(C * P, 1)`` is the loop from ``x_o`` to ``x_c``.

    Raises
    ------
    TypeError, ValueError
        As :func:`reduced_plant`; also for a ``lens_gain_ratio`` that is not a real
        number, or not within ``1/MAX_LENS_GAIN_RATIO … MAX_LENS_GAIN_RATIO``.
    """
    ratio = number("lens_gain_ratio K_l/K̂_l", lens_gain_ratio, minimum=1 / MAX_LENS_GAIN_RATIO,
                   maximum=MAX_LENS_GAIN_RATIO)
    G = reduced_plant(n, exact=exact, low_level=low_level, minimal=minimal)
    num = ratio * np.asarray(G.num[0][0], float)
    den = np.polymul(np.asarray(G.den[0][0], float), [1.0, 0.0])  # the vision delay z^-1
    return _z_tf(num, den, G.dt)
