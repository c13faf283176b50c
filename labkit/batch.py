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

from labkit import params
from labkit._checks import is_number, number
from labkit.controllers import DifferenceEquation
from labkit.models import AlterLowLevel, check_n
from labkit.motion import as_motion

__all__ = ["BatchGroup", "BatchResult", "CameraTrace", "Coefficients", "controller_coefficients", "simulate_batch"]


def controller_coefficients(controllers, size: int | None = None) -> Coefficients:
    """Difference-equation coefficients of a batch of linear controllers.

    Parameters
    ----------
    controllers : array_like of float, or sequence of controllers
        Proportional gains, shape (B,); or objects with ``to_tf()`` (any linear
        controller of :mod:`labkit.controllers`) or with ``b`` and ``a`` attributes.
    size : int, optional
        Batch size to broadcast a single gain or controller to.

    Returns
    -------
    Coefficients
        ``(b, a)``, one row per set.
    """
    if is_number(controllers) or isinstance(controllers, np.ndarray) or (
        isinstance(controllers, (list, tuple)) and all(is_number(c) for c in controllers)
    ):
        raw = np.atleast_1d(np.asarray(controllers))
        if raw.size and (raw.dtype == bool or not np.issubdtype(raw.dtype, np.number)):
            raise TypeError(f"gains must be numbers, got {raw.dtype} values")
        gains = raw.astype(float)
        if gains.ndim != 1:
            raise ValueError(f"gains must be 1-D, got shape {gains.shape}")
        if size is not None and gains.size == 1:
            gains = np.full(size, gains[0])
        if not np.all(np.isfinite(gains)):
            raise ValueError("gains must be finite")
        return Coefficients(gains[:, None], np.zeros((gains.size, 0)))
    if not isinstance(controllers, (list, tuple)):
        controllers = [controllers]
    rows_b, rows_a = [], []
    for c in controllers:
        if hasattr(c, "to_tf"):
            # the paper's form of any linear controller, by the one conversion there is
            c = DifferenceEquation.from_tf(c.to_tf())
        if hasattr(c, "b") and hasattr(c, "a"):
            rows_b.append(np.asarray(c.b, float))
            rows_a.append(np.asarray(c.a, float))
        else:
            raise TypeError(
                "batch controllers must be gains or linear controllers with to_tf() "
                f"(labkit.controllers); got {type(c).__name__}"
            )
    nb = max(len(r) for r in rows_b)
    na = max(len(r) for r in rows_a)
    b = np.zeros((len(rows_b), nb))
    a = np.zeros((len(rows_a), na))
    for i, (rb, ra) in enumerate(zip(rows_b, rows_a)):
        b[i, : len(rb)] = rb
        a[i, : len(ra)] = ra
    if size is not None and b.shape[0] == 1:
        b, a = np.repeat(b, size, 0), np.repeat(a, size, 0)
    if not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))):
        raise ValueError("controller coefficients must be finite")
    return Coefficients(b, a)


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
    n, delay, lens_gain_ratio : ndarray, shape (B,)
        The parameters of each set.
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
    lens_gain_ratio: np.ndarray
    groups: list
    b: np.ndarray
    a: np.ndarray
    diverged: np.ndarray
    low_level: AlterLowLevel = AlterLowLevel()
    source: str = "simulation"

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

        :func:`labkit.metrics.radius_is_stable` of :meth:`spectral_radius`: the same
        threshold (``1 - 1e-9``) as every other stability test in labkit.
        """
        from labkit.metrics import radius_is_stable

        return np.asarray(radius_is_stable(self.spectral_radius()), dtype=bool).reshape(self.size)

    def camera(self, i: int) -> "CameraTrace":
        """The T2 samples of parameter set ``i``: a :class:`CameraTrace` ``(t2, x_c2)``."""
        for g in self.groups:
            hit = np.nonzero(g.index == i)[0]
            if hit.size:
                return CameraTrace(g.t2, g.x_c2[hit[0]])
        raise IndexError(f"parameter set {i} is not in this batch of {self.size}")

    def final_error(self, reference: float) -> np.ndarray:
        """``reference - x_c`` at the last T2 instant of each set, shape (B,)."""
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


def _integers(name, value) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"{name} must hold integers, got {arr.dtype} values such as {arr.flat[0]!r}")
    return arr


def _reals(name, value, positive: bool) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    if arr.dtype == bool or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise TypeError(f"{name} must hold numbers, got {arr.dtype} values such as {arr.flat[0]!r}")
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0 if positive else arr < 0):
        raise ValueError(f"{name} must be finite and {'> 0' if positive else '>= 0'} for every set")
    return arr


def simulate_batch(
    x_o,
    controllers,
    n=params.N_EXPERIMENT,
    ticks: int = 1000,
    *,
    lens_gain_ratio=1.0,
    delay=None,
    desired: float = 0.0,
    speed_limit: float | None = None,
    low_level: AlterLowLevel | None = None,
    divergence_bound: float = 1e6,
) -> BatchResult:
    """Simulate many parameter sets of the multirate loop at once.

    Parameters
    ----------
    x_o : ObjectMotion, float or (t, x)
        Object motion, shared by all sets (see :func:`labkit.sim.simulate`).
    controllers : array_like or sequence
        Proportional gains, shape (B,), or linear controllers (see
        :func:`controller_coefficients`).
    n : int or array_like of int, shape (B,)
        ``T2/T1`` of each set, 3…9.
    ticks : int
        T1 ticks to simulate (each set covers at least this many, in whole T2 periods).
    lens_gain_ratio : float or array_like, shape (B,)
        ``K_l/K̂_l`` of each set, > 0.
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
    """
    if low_level is None:
        base = AlterLowLevel()
    elif isinstance(low_level, AlterLowLevel):
        base = low_level
    else:
        raise TypeError(f"low_level must be a labkit.models.AlterLowLevel, got {type(low_level).__name__}")
    b, a = controller_coefficients(controllers)
    if b.shape[0] == 0:
        raise ValueError("the batch is empty: give at least one gain or controller")
    n_arr = _integers("n", n)
    r_arr = _reals("lens_gain_ratio K_l/K̂_l", lens_gain_ratio, positive=True)
    d_arr = _reals("delay", base.delay if delay is None else delay, positive=False)
    sizes = {x.size for x in (b[:, 0], n_arr, r_arr, d_arr)} - {1}
    if len(sizes) > 1:
        raise ValueError(f"parameter arrays have inconsistent lengths {sorted(sizes)}")
    B = sizes.pop() if sizes else 1
    if b.shape[0] == 1 and B > 1:
        b, a = np.repeat(b, B, 0), np.repeat(a, B, 0)
    for v in np.unique(n_arr):
        check_n(int(v))
    n_arr = np.broadcast_to(n_arr, (B,)).astype(int)
    r_arr = np.broadcast_to(r_arr, (B,)).copy()
    d_arr = np.broadcast_to(d_arr, (B,)).copy()
    if isinstance(ticks, bool) or not isinstance(ticks, (int, np.integer)) or ticks < 1:
        raise ValueError(f"ticks must be a positive integer, got {ticks!r}")
    v_max = number("speed_limit", speed_limit, minimum=0.0, strict=True, unit="m/s", allow_none=True)
    u_max = None if v_max is None else v_max * base.T1
    desired = number("desired relative position", desired, unit="m")
    bound = number("divergence_bound", divergence_bound, minimum=0.0, strict=True, unit="m")
    motion = as_motion(x_o)

    groups = []
    diverged = np.zeros(B, dtype=bool)
    if np.all(n_arr == n_arr[0]) and np.all(d_arr == d_arr[0]):
        keys = [(int(n_arr[0]), float(d_arr[0]))]  # one group: skip the costly unique
    else:
        keys = [(int(k), float(d)) for k, d in np.unique(np.stack([n_arr.astype(float), d_arr]), axis=1).T]
    for n_g, d_g in keys:
        idx = np.nonzero((n_arr == n_g) & (d_arr == d_g))[0]
        ll = AlterLowLevel(T1=base.T1, delay=d_g, tau1=base.tau1, tau2=base.tau2)
        lift = ll.lifted(n_g)
        J = -(-ticks // n_g)
        t2 = np.arange(J) * n_g * base.T1
        xo = motion(t2)
        if not np.all(np.isfinite(xo)):
            raise ValueError("object motion is not finite at some T2 instant")
        g_b, g_a, ratio = b[idx], a[idx], r_arr[idx]
        x_c2, cmd2, div = _run_group(lift, g_b, g_a, ratio, xo, desired, u_max, bound)
        diverged[idx] = div
        groups.append(BatchGroup(index=idx, n=n_g, delay=float(d_g), t2=t2, x_c2=x_c2, command2=cmd2))
    return BatchResult(
        size=B, ticks=int(ticks), n=n_arr, delay=d_arr, lens_gain_ratio=r_arr,
        groups=groups, b=b, a=a, diverged=diverged, low_level=base,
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
