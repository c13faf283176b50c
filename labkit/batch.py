"""Batch mode of the multirate simulator: many parameter sets at once, vectorised.

The same loop as :func:`labkit.sim.simulate` (same timing, same exact lifted maps,
same speed limit), stepped once per T2 for a whole batch with numpy. Parameter sets
that share ``n`` and the transport delay share their lifted matrices and are stepped
together as one group; the controllers are linear difference equations (§3.3), one
coefficient row per set.

Used for stability and performance maps: gains × lens-gain error × delay × n.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from labkit import _checks, params
from labkit._checks import is_number, number
from labkit.controllers import DifferenceEquation, as_controller
from labkit.models import AlterLowLevel
from labkit.motion import as_motion
from labkit.sim import DEFAULT_LENS_GAIN, MAX_TICKS, _low_level

#: Most parameter sets in one batch.
MAX_SETS = 10**6

#: Most samples one batch computes (sets × T2 instants): two float arrays of this size
#: are kept, about 320 MB.
MAX_SAMPLES = 2 * 10**7

__all__ = ["BatchGroup", "BatchResult", "CameraTrace", "Coefficients", "controller_coefficients", "simulate_batch"]


def controller_coefficients(controllers, size: int | None = None) -> Coefficients:
    """Difference-equation coefficients of a batch of linear controllers.

    Parameters
    ----------
    controllers : array_like of float, or sequence of controllers
        Proportional gains, shape (B,); or linear controllers (anything
        :func:`labkit.controllers.as_controller` takes whose ``linear`` is true: a
        :class:`~labkit.controllers.PID` with command limits is not, and is refused
        rather than run without them).
    size : int, optional
        Batch size to broadcast a single gain or controller to.

    Returns
    -------
    Coefficients
        ``(b, a)``, one row per set.

    Raises
    ------
    TypeError
        If an entry is neither a real number nor a controller.
    ValueError
        If a gain is not finite, a controller is not linear, or there are more than
        :data:`MAX_SETS` of them.
    """
    if size is not None:
        size = _checks.integer("size", size, minimum=1, maximum=MAX_SETS)
    if is_number(controllers) or isinstance(controllers, np.ndarray) or (
        isinstance(controllers, (list, tuple)) and all(is_number(c) for c in controllers)
    ):
        gains = _checks.real_array("gains", controllers, unit="(m/tick)/m", nonempty=False, max_size=MAX_SETS)
        if size is not None and gains.size == 1:
            gains = np.full(size, gains[0])
        return Coefficients(gains[:, None], np.zeros((gains.size, 0)))
    if not isinstance(controllers, (list, tuple)):
        controllers = [controllers]
    _checks.work("controllers", len(controllers), MAX_SETS, "parameter sets")
    rows_b, rows_a = [], []
    for c in controllers:
        c = as_controller(c)
        if not getattr(c, "linear", False):
            raise ValueError(
                f"the batch simulator runs linear controllers only, and {c!r} is not (a PID "
                "with command limits, or a controller that does not state linear = True); "
                "simulate it with labkit.sim.simulate, or use the batch's speed_limit"
            )
        # the paper's form of any linear controller, by the one conversion there is
        de = c if isinstance(c, DifferenceEquation) else DifferenceEquation.from_tf(c.to_tf())
        rows_b.append(de.b)
        rows_a.append(de.a)
    if not rows_b:
        return Coefficients(np.zeros((0, 1)), np.zeros((0, 0)))
    nb = max(len(r) for r in rows_b)
    na = max(len(r) for r in rows_a)
    b = np.zeros((len(rows_b), nb))
    a = np.zeros((len(rows_a), na))
    for i, (rb, ra) in enumerate(zip(rows_b, rows_a)):
        b[i, : len(rb)] = rb
        a[i, : len(ra)] = ra
    if size is not None and b.shape[0] == 1:
        b, a = np.repeat(b, size, 0), np.repeat(a, size, 0)
    return Coefficients(b, a)


def _periods(controllers) -> np.ndarray | None:
    """The ``dt`` each controller was designed for, s (``None`` for plain gains)."""
    if is_number(controllers) or isinstance(controllers, np.ndarray) or (
        isinstance(controllers, (list, tuple)) and all(is_number(c) for c in controllers)
    ):
        return None
    if not isinstance(controllers, (list, tuple)):
        controllers = [controllers]
    return np.array([float(as_controller(c).dt) for c in controllers])


class Coefficients(NamedTuple):
    """Difference-equation coefficients of a batch of controllers (§3.3).

    Attributes
    ----------
    b : ndarray, shape (B, nb)
        ``[b0, b1, …]`` per set (zero-padded).
    a : ndarray, shape (B, na)
        ``[a1, a2, …]`` per set, the paper's sign: ``u_k = Σ a_i u_{k-i} + Σ b_i e_{k-i}``.
    """

    b: np.ndarray
    a: np.ndarray


class CameraTrace(NamedTuple):
    """One set's camera position at its T2 instants.

    Attributes
    ----------
    t2 : ndarray, shape (J,)
        T2 instants in s.
    x_c2 : ndarray, shape (J,)
        Camera position in m.
    """

    t2: np.ndarray
    x_c2: np.ndarray


@dataclass(frozen=True)
class BatchGroup:
    """The parameter sets of a batch that share ``n`` and the delay.

    Attributes
    ----------
    index : ndarray of int, shape (G,)
        Positions of these sets in the batch.
    n : int
        ``T2/T1``.
    delay : float
        Transport delay in s.
    t2 : ndarray, shape (J,)
        T2 instants in s.
    x_c2 : ndarray, shape (G, J)
        Camera position at the T2 instants, m.
    command2 : ndarray, shape (G, J)
        Controller output before the speed limit, m/tick.
    """

    index: np.ndarray
    n: int
    delay: float
    t2: np.ndarray
    x_c2: np.ndarray
    command2: np.ndarray


@dataclass(frozen=True)
class BatchResult:
    """Result of :func:`simulate_batch`.

    Attributes
    ----------
    size : int
        Number of parameter sets ``B``.
    ticks : int
        Simulated T1 ticks per set.
    n, delay, lens_gain, lens_gain_estimate : ndarray, shape (B,)
        The parameters of each set (``T2/T1``, s, px/m, px/m).
    groups : list of BatchGroup
        The signals, by group.
    b, a : ndarray, shape (B, nb) and (B, na)
        The controllers' difference-equation coefficients.
    low_level : AlterLowLevel
        T1 and the arm's time constants of the run (each group has its own delay).
    diverged : ndarray of bool, shape (B,)
        Sets whose camera position left ``divergence_bound`` or overflowed: an
        unstable loop (their signals are what the model gives, growing without bound).
    source : str
        Always ``"simulation"``.
    """

    size: int
    ticks: int
    n: np.ndarray
    delay: np.ndarray
    lens_gain: np.ndarray
    lens_gain_estimate: np.ndarray
    groups: list
    b: np.ndarray
    a: np.ndarray
    diverged: np.ndarray
    low_level: AlterLowLevel = AlterLowLevel()
    source: str = "simulation"

    @property
    def lens_gain_ratio(self) -> np.ndarray:
        """``K_l/K̂_l`` of each set, shape (B,): what the loop's dynamics depend on."""
        return self.lens_gain / self.lens_gain_estimate

    def spectral_radius(self) -> np.ndarray:
        """Largest closed-loop pole magnitude of each set's linear loop, shape (B,).

        Computed from the exact reduced model of each set (its n and delay), its lens-gain
        ratio and its controller, with the speed limit left out: ``< 1`` means the
        linear loop is stable. Unlike :attr:`diverged`, it also tells a slowly
        diverging loop from a stable one within a short run.
        """
        from labkit.models import reduced_plant
        from labkit.polynomials import loop_polynomial

        out = np.empty(self.size)
        for g in self.groups:
            ll = self.low_level
            G = reduced_plant(g.n, exact=True, low_level=AlterLowLevel(T1=ll.T1, delay=g.delay, tau1=ll.tau1, tau2=ll.tau2))
            num_p = np.asarray(G.num[0][0], float)
            den_p = np.concatenate([np.asarray(G.den[0][0], float), [0.0]])  # × z: vision delay
            b, a = self.b[g.index], self.a[g.index]
            L = max(b.shape[1], a.shape[1] + 1)
            ratio = self.lens_gain_ratio[g.index]
            rows = []
            for bi, ai, ri in zip(b, a, ratio):
                # controller polynomials in z, times z^(L-1): b0 z^(L-1) + …, z^(L-1) - a1 z^(L-2) - …
                Bc = np.zeros(L)
                Bc[: bi.size] = bi
                Ac = np.zeros(L)
                Ac[0] = 1.0
                Ac[1 : ai.size + 1] = -ai
                rows.append(loop_polynomial(Bc, Ac, num_p, den_p, gain=ri))
            width = max(r.size for r in rows)
            char = np.array([np.concatenate([np.zeros(width - r.size), r]) for r in rows])
            out[g.index] = _max_root_modulus(char)
        return out

    @property
    def stable(self) -> np.ndarray:
        """Whether each set's linear closed loop is stable, shape (B,).

        :func:`labkit.analysis.radius_is_stable` of :meth:`spectral_radius`: the same
        threshold (``1 - 1e-9``) as every other stability test in labkit.
        """
        from labkit.analysis import radius_is_stable

        return np.asarray(radius_is_stable(self.spectral_radius()), dtype=bool).reshape(self.size)

    def camera(self, i: int) -> "CameraTrace":
        """The T2 samples of one parameter set.

        Parameters
        ----------
        i : int
            The set's position in the batch, ``0 … size - 1``.

        Returns
        -------
        CameraTrace
            ``(t2, x_c2)``.

        Raises
        ------
        TypeError
            If ``i`` is not an integer.
        ValueError
            If it is not a position in the batch.
        """
        i = _checks.integer("i", i, minimum=0, maximum=self.size - 1)
        for g in self.groups:
            hit = np.nonzero(g.index == i)[0]
            if hit.size:
                return CameraTrace(g.t2, g.x_c2[hit[0]])
        raise AssertionError(f"parameter set {i} is in no group")  # every set is in one

    def final_error(self, reference: float) -> np.ndarray:
        """``reference - x_c`` at the last T2 instant of each set, shape (B,).

        Parameters
        ----------
        reference : float
            The reference the camera should reach, m.

        Returns
        -------
        ndarray, shape (B,)
            The final errors, m.

        Raises
        ------
        TypeError
            If ``reference`` is not a real number.
        ValueError
            If it is not finite.
        """
        reference = number("reference", reference, unit="m")
        out = np.empty(self.size)
        for g in self.groups:
            out[g.index] = reference - g.x_c2[:, -1]
        return out


def _max_root_modulus(polys: np.ndarray) -> np.ndarray:
    """Largest root modulus of each row's monic-normalised polynomial (companion matrices)."""
    polys = polys / polys[:, :1]
    d = polys.shape[1] - 1
    C = np.zeros((polys.shape[0], d, d))
    C[:, 0, :] = -polys[:, 1:]
    C[:, np.arange(1, d), np.arange(d - 1)] = 1.0
    return np.max(np.abs(np.linalg.eigvals(C)), axis=1)


def simulate_batch(
    x_o,
    controllers,
    n=params.N_EXPERIMENT,
    duration: float = 28.0,
    *,
    lens_gain=DEFAULT_LENS_GAIN,
    lens_gain_estimate=None,
    delay=None,
    desired: float = 0.0,
    speed_limit: float | None = None,
    low_level: AlterLowLevel | None = None,
    divergence_bound: float = 1e6,
) -> BatchResult:
    """Simulate many parameter sets of the multirate loop at once.

    The arguments are those of :func:`labkit.sim.simulate`, each parameter either
    shared or given per set.

    Parameters
    ----------
    x_o : ObjectMotion, float or (t, x)
        Object motion, shared by all sets (see :func:`labkit.sim.simulate`).
    controllers : array_like or sequence
        Proportional gains, shape (B,), or linear controllers (see
        :func:`controller_coefficients`), each designed for its set's ``T2 = n·T1``.
    n : int or array_like of int, shape (B,)
        ``T2/T1`` of each set, 3…9.
    duration : float
        Simulated time in s, shared (whole T2 periods covering at least this many
        T1 ticks; default 28 s = 1,000 ticks).
    lens_gain : float or array_like, shape (B,)
        Real lens gain ``K_l`` of each set, px/m, > 0.
    lens_gain_estimate : float or array_like, shape (B,), optional
        The estimate ``K̂_l`` of each set, px/m (default: ``lens_gain``). Only the
        ratio ``K_l/K̂_l`` changes the loop.
    delay : float or array_like, shape (B,), optional
        Transport delay of each set in s (default: that of ``low_level``, 37.5 ms,
        §3.1).
    desired : float
        Desired relative position ``ĉx_o^d`` in m.
    speed_limit : float, optional
        Software speed limit in m/s, shared.
    low_level : AlterLowLevel, optional
        T1, the arm's time constants and the default delay.
    divergence_bound : float
        ``|x_c|`` in m beyond which a set is reported diverged.

    Returns
    -------
    BatchResult

    Raises
    ------
    TypeError
        For an argument of the wrong type.
    ValueError
        For a value out of range, arrays of different lengths, a controller designed
        for another period than its set's T2, a nonlinear controller, or a batch
        larger than :data:`MAX_SETS` sets or :data:`MAX_SAMPLES` samples.
    """
    base = _low_level(low_level)
    b, a = controller_coefficients(controllers)
    if b.shape[0] == 0:
        raise ValueError("the batch is empty: give at least one gain or controller")
    periods = _periods(controllers)
    n_arr = _checks.integer_array("n", n, minimum=params.N_MIN, maximum=params.N_MAX)
    K_l = _checks.real_array("lens_gain", lens_gain, unit="px/m", minimum=0.0, strict=True, max_size=MAX_SETS)
    K_hat = K_l if lens_gain_estimate is None else _checks.real_array(
        "lens_gain_estimate", lens_gain_estimate, unit="px/m", minimum=0.0, strict=True, max_size=MAX_SETS)
    d_arr = _checks.real_array("delay", base.delay if delay is None else delay, unit="s", minimum=0.0,
                               max_size=MAX_SETS)
    sizes = {x.size for x in (b[:, 0], n_arr, K_l, K_hat, d_arr)} - {1}
    if len(sizes) > 1:
        raise ValueError(f"parameter arrays have inconsistent lengths {sorted(sizes)}")
    B = sizes.pop() if sizes else 1
    if b.shape[0] == 1 and B > 1:
        b, a = np.repeat(b, B, 0), np.repeat(a, B, 0)
    n_arr = np.broadcast_to(n_arr, (B,)).astype(int)
    K_l, K_hat = np.broadcast_to(K_l, (B,)).copy(), np.broadcast_to(K_hat, (B,)).copy()
    d_arr = np.broadcast_to(d_arr, (B,)).copy()
    if periods is not None:
        _check_periods(np.broadcast_to(periods, (B,)), n_arr * base.T1)
    duration = number("duration", duration, minimum=0.0, strict=True, unit="s")
    _checks.work("duration", duration / base.T1, MAX_TICKS, f"ticks of T1 = {base.T1:g} s")
    ticks = max(int(round(duration / base.T1)), 1)
    _checks.work("the batch", B * (-(-ticks // int(n_arr.min()))), MAX_SAMPLES,
                 "samples (sets × T2 instants)", "split it, or shorten the duration")
    v_max = number("speed_limit", speed_limit, minimum=0.0, strict=True, unit="m/s", allow_none=True)
    u_max = None if v_max is None else v_max * base.T1
    desired = number("desired", desired, unit="m")
    bound = number("divergence_bound", divergence_bound, minimum=0.0, strict=True, unit="m")
    motion = as_motion(x_o)

    groups = []
    diverged = np.zeros(B, dtype=bool)
    ratio = K_l / K_hat
    if np.all(n_arr == n_arr[0]) and np.all(d_arr == d_arr[0]):
        keys = [(int(n_arr[0]), float(d_arr[0]))]  # one group: skip the costly unique
    else:
        keys = [(int(k), float(d)) for k, d in np.unique(np.stack([n_arr.astype(float), d_arr]), axis=1).T]
    for n_g, d_g in keys:
        idx = np.nonzero((n_arr == n_g) & (d_arr == d_g))[0]
        ll = AlterLowLevel(T1=base.T1, delay=d_g, tau1=base.tau1, tau2=base.tau2)
        J = -(-ticks // n_g)
        t2 = np.arange(J) * n_g * base.T1
        xo = motion(t2)
        if not np.all(np.isfinite(xo)):
            raise ValueError("object motion is not finite at some T2 instant")
        x_c2, cmd2, div = _run_group(ll.lifted(n_g), b[idx], a[idx], ratio[idx], xo, desired, u_max, bound)
        diverged[idx] = div
        groups.append(BatchGroup(index=idx, n=n_g, delay=float(d_g), t2=t2, x_c2=x_c2, command2=cmd2))
    return BatchResult(
        size=B, ticks=int(ticks), n=n_arr, delay=d_arr, lens_gain=K_l, lens_gain_estimate=K_hat,
        groups=groups, b=b, a=a, diverged=diverged, low_level=base,
    )


def _check_periods(periods: np.ndarray, T2: np.ndarray) -> None:
    """Refuse a controller designed for another period than its set's T2."""
    bad = ~np.isclose(periods, T2, rtol=1e-9, atol=0.0)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"set {k}: the controller was designed for dt = {periods[k]:g} s but the set runs at "
            f"T2 = {T2[k]:g} s; design it for that n (or give that set the n it was designed for)"
        )


def _run_group(lift, b, a, ratio, xo, desired, u_max, bound):
    """Step one group of sets through all its T2 periods (see :func:`labkit.sim.simulate`)."""
    G, J = b.shape[0], xo.size
    N = lift.A2.shape[0]
    A2 = lift.A2
    B2 = lift.B2[:, None]
    nb, na = b.shape[1], a.shape[1]
    # states as rows of an (N, G) array: one BLAS product per period, contiguous rows
    X = np.zeros((N, G))
    Xn = np.empty_like(X)
    pending = np.zeros(G)
    e_hist = np.zeros((max(nb - 1, 0), G))
    u_hist = np.zeros((na, G))
    b0 = b[:, 0].copy()
    b_rest = np.ascontiguousarray(b[:, 1:].T)
    a_t = np.ascontiguousarray(a.T)
    x_c2 = np.empty((J, G))
    cmd2 = np.empty((J, G))
    u = np.empty(G)
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(J):
            xc = X[0]
            x_c2[j] = xc
            np.multiply(b0, pending, out=u)
            if nb > 1:
                u += (b_rest * e_hist).sum(axis=0)
                e_hist[1:] = e_hist[:-1]
                e_hist[0] = pending
            if na:
                u += (a_t * u_hist).sum(axis=0)
                u_hist[1:] = u_hist[:-1]
                u_hist[0] = u
            # the image grabbed now is processed during this period
            pending = ratio * (xo[j] - xc) - desired
            cmd2[j] = u
            if u_max is not None:
                np.clip(u, -u_max, u_max, out=u)
            np.matmul(A2, X, out=Xn)
            Xn += B2 * u
            X, Xn = Xn, X
    x_c2, cmd2 = x_c2.T, cmd2.T
    diverged = ~np.all(np.isfinite(x_c2), axis=1) | np.any(np.abs(x_c2) > bound, axis=1)
    return x_c2, cmd2, diverged
