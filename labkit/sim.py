"""The multirate time-domain simulator of the 1-DOF loop (paper Fig. 3).

Written here because python-control has no multirate loop with a transport delay: its
documented way is one fine, fixed step for everything, which is both slower and, unless
the step divides 28 ms and 37.5 ms, inexact.

What happens, in time order (``T2 = n·T1``, tick ``k`` at ``k·T1``, T2 instant ``j`` at
tick ``n·j``):

1. At each T2 instant the camera grabs an image: the lens maps the relative position
   ``x_o - x_c`` (m) to pixels with the real lens gain ``K_l`` (module (1) of Fig. 3).
2. Processing takes one T2 (§3.2): the estimate ``ĉx_o = pixels / K̂_l`` (module (2))
   reaches the controller at the next T2 instant. Before the first image is processed
   the vision level reports zero error.
3. The controller gets ``e = ĉx_o - ĉx_o^d`` and returns the increment per T1 tick.
4. The PC program checks the increment against the software speed limit (saturation,
   §3.1) and adds it, every tick of the T2 period, to the destination it sends.
5. The destination reaches the servos ``delay`` s after the start of the tick and the
   arm follows through ``G_arm`` (:class:`labkit.models.AlterLowLevel`).

The arm is linear between events, so the state is propagated exactly with matrix
exponentials (precomputed once per configuration); within a T2 period the increment
is constant, so all its ticks follow from one lifted map. The continuous camera
position is rebuilt on a fine grid afterwards, from the exact states at the ticks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from labkit import params
from labkit import _checks
from labkit._checks import is_number, number
from labkit.controllers import as_controller
from labkit.models import AlterLowLevel, check_n
from labkit.motion import ObjectMotion, as_motion

__all__ = ["DEFAULT_LENS_GAIN", "MAX_TICKS", "SimResult", "simulate", "open_loop"]

#: Default lens gain ``K_l`` in px/m. The paper gives none (§3.2 only says it converts
#: metres to pixels). Derivation: labkit.vision's default camera, an 8 mm lens on a
#: 1/2-inch PAL CCD (6.4 mm over 768 px: 8.33 µm pixels), has f = 960 px; with the
#: object plane 0.48 m away, ``K_l = f/Z = 2000 px/m`` (``Camera.pal().lens_gain(0.48)``).
#: Only ``K_l/K̂_l`` changes the loop's dynamics; the absolute value matters for pixel
#: noise.
DEFAULT_LENS_GAIN = 2000.0

#: Longest run, in T1 ticks (7.8 hours at 28 ms): bounds the time and memory of a call.
MAX_TICKS = 10**6

#: Most points of the continuous trace (``ticks × points_per_tick``), about 160 MB of floats.
MAX_FINE_POINTS = 2 * 10**7


@dataclass(frozen=True)
class SimResult:
    """The signals of one multirate run. Times in s, positions in m.

    Attributes
    ----------
    n : int
        ``T2/T1``.
    T1, T2 : float
        The two periods (s).
    t1 : ndarray, shape (K,)
        Tick times ``k·T1``.
    x_c1 : ndarray, shape (K,)
        Camera position at the ticks.
    increment1 : ndarray, shape (K,)
        Increment added at each tick, after the speed limit (m/tick).
    destination1 : ndarray, shape (K,)
        Destination sent at each tick (the integrator's output).
    t2 : ndarray, shape (J,)
        T2 instants ``j·T2`` (image grabs and controller steps).
    x_o2, x_c2 : ndarray, shape (J,)
        Object and camera positions when each image is grabbed.
    pixels2 : ndarray, shape (J,)
        The image feature ``K_l·(x_o - x_c)`` plus pixel noise, in px.
    error2 : ndarray, shape (J,)
        Error the controller receives at each T2 instant (from the image of the
        previous instant, zero at the first), in m.
    command2 : ndarray, shape (J,)
        Controller output at each T2 instant, before the speed limit (m/tick).
    saturated2 : ndarray of bool, shape (J,)
        Where the speed limit clipped the command.
    t, x_c, x_o : ndarray, shape (F,)
        Fine time grid and the continuous camera and object positions on it.
    lens_gain, lens_gain_estimate : float
        ``K_l`` and ``K̂_l`` in px/m.
    speed_limit : float or None
        The software speed limit in m/s (None: none).
    low_level : AlterLowLevel
        The low-level chain that was simulated.
    diverged : bool
        The camera position left ``divergence_bound``: the loop is unstable and the
        run was stopped there (the signals end at that instant).
    source : str
        Always ``"simulation"``: these are model signals, not robot data.
    """

    n: int
    T1: float
    T2: float
    t1: np.ndarray
    x_c1: np.ndarray
    increment1: np.ndarray
    destination1: np.ndarray
    t2: np.ndarray
    x_o2: np.ndarray
    x_c2: np.ndarray
    pixels2: np.ndarray
    error2: np.ndarray
    command2: np.ndarray
    saturated2: np.ndarray
    t: np.ndarray
    x_c: np.ndarray
    x_o: np.ndarray
    lens_gain: float
    lens_gain_estimate: float
    speed_limit: float | None
    low_level: AlterLowLevel = field(repr=False)
    diverged: bool = False
    source: str = "simulation"

    def plot(self, ax=None, title: str | None = None, **kwargs):
        """Continuous motion with the T1 and T2 samples in one figure.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (default: a new figure).
        title : str, optional
            The axes' title.
        **kwargs
            Passed on to :func:`labkit.plots.plot_multirate`.

        Returns
        -------
        matplotlib.axes.Axes

        Raises
        ------
        TypeError, ValueError
            For a bad ``ax``, ``title`` or option (see :func:`labkit.plots.plot_multirate`).
        """
        from labkit.plots import plot_multirate

        return plot_multirate(self, ax=ax, title=title, **kwargs)


def simulate(
    x_o,
    controller,
    n: int = params.N_EXPERIMENT,
    duration: float = 28.0,
    *,
    lens_gain: float = DEFAULT_LENS_GAIN,
    lens_gain_estimate: float | None = None,
    desired: float = 0.0,
    speed_limit: float | None = None,
    low_level: AlterLowLevel | None = None,
    noise_px: float = 0.0,
    rng: np.random.Generator | None = None,
    points_per_tick: int = 28,
    divergence_bound: float = 1e6,
) -> SimResult:
    """Simulate the multirate loop of Fig. 3 exactly.

    Parameters
    ----------
    x_o : ObjectMotion, float or (t, x)
        Object position ``x_o(t)`` in m: :func:`labkit.motion.Step`, ``ramp``,
        ``sinusoid``, ``samples``; a number is a step of that size at t = 0.
    controller : Controller or float
        The visual-level controller at T2, anything
        :func:`labkit.controllers.as_controller` takes (a number is a proportional
        gain); it is reset first, and must have been designed for ``T2 = n·T1``.
    n : int
        ``T2/T1``, 3…9 (§3.2).
    duration : float
        Simulated time in s (rounded to whole T1 ticks, at most :data:`MAX_TICKS`;
        default 28 s = 1,000 ticks).
    lens_gain : float
        Real lens gain ``K_l`` in px/m (default :data:`DEFAULT_LENS_GAIN`).
    lens_gain_estimate : float, optional
        The estimate ``K̂_l`` the vision level divides by, px/m (default: ``lens_gain``).
    desired : float
        Desired relative position ``ĉx_o^d`` in m.
    speed_limit : float, optional
        Software speed limit of the low level in m/s; ``None`` (default) for none. The
        increment per tick is clipped to ``± speed_limit·T1``.
    low_level : AlterLowLevel, optional
        The ALTER chain (default: the paper's 28 ms, 37.5 ms, eq. 1).
    noise_px : float
        Standard deviation of the centroid noise in px (needs ``rng`` when > 0).
    rng : numpy.random.Generator, optional
        Source of the pixel noise.
    points_per_tick : int
        Fine-grid points per T1 for the continuous trace (default 28: 1 ms), 1…1000.
    divergence_bound : float
        ``|x_c|`` in m past which the loop counts as diverged: the run stops at that
        T2 instant and the result says ``diverged=True`` (a safe stop, not an error, so
        an unstable design can be plotted).

    Returns
    -------
    SimResult

    Raises
    ------
    TypeError
        For an argument of the wrong type (a controller lacking the contract, a
        string for a number, a float ``n``), or a controller returning a non-number.
    ValueError
        For a value out of range, a run longer than the limits, a controller designed
        for another period, a non-finite command or image feature, or a motion that
        gives NaN (the run stops there rather than go on with a wrong number).
    """
    n = check_n(n)
    low_level = _low_level(low_level)
    T1 = low_level.T1
    T2 = n * T1
    motion: ObjectMotion = as_motion(x_o)
    controller = as_controller(controller, T2)
    ticks = _ticks(duration, T1)
    K_l = number("lens_gain", lens_gain, minimum=0.0, strict=True, unit="px/m")
    K_hat = K_l if lens_gain_estimate is None else number(
        "lens_gain_estimate", lens_gain_estimate, minimum=0.0, strict=True, unit="px/m")
    v_max = number("speed_limit", speed_limit, minimum=0.0, strict=True, unit="m/s", allow_none=True)
    desired = number("desired", desired, unit="m")
    points_per_tick = _checks.integer("points_per_tick", points_per_tick, minimum=1, maximum=1000)
    _checks.work("duration × points_per_tick", ticks * points_per_tick, MAX_FINE_POINTS,
                 "points of the continuous trace", "shorten the run or lower points_per_tick")
    noise_px = number("noise_px", noise_px, minimum=0.0, unit="px")
    bound = number("divergence_bound", divergence_bound, minimum=0.0, strict=True, unit="m")
    if noise_px > 0 and not isinstance(rng, np.random.Generator):
        raise TypeError(f"pixel noise needs rng, a numpy.random.Generator; got {type(rng).__name__}")

    J = -(-ticks // n)  # T2 periods needed to cover the ticks
    t2 = np.arange(J) * T2
    x_o2 = _motion_at(motion, t2)
    noise = rng.normal(0.0, noise_px, J) if noise_px > 0 else np.zeros(J)
    lift = low_level.lifted(n)
    u_max = None if v_max is None else v_max * T1
    loop = _closed_loop(lift, controller, t2, x_o2, noise, K_l, 1.0 / K_hat, desired, u_max, bound)
    J = len(loop.x_c2)
    ticks = min(ticks, J * n)
    t1, X1, u1 = _tick_states(lift, low_level, loop.states, loop.applied2, ticks)
    t, x_c = _continuous(low_level, X1, u1, points_per_tick)
    return SimResult(
        n=n, T1=T1, T2=T2,
        t1=t1, x_c1=X1[:, 0].copy(), increment1=u1, destination1=X1[:, 2] + u1,
        t2=t2[:J], x_o2=x_o2[:J], x_c2=np.array(loop.x_c2), pixels2=np.array(loop.pixels2),
        error2=np.array(loop.error2), command2=np.array(loop.command2),
        saturated2=loop.applied2 != np.array(loop.command2),
        t=t, x_c=x_c, x_o=motion(t),
        lens_gain=K_l, lens_gain_estimate=K_hat, speed_limit=v_max, low_level=low_level,
        diverged=loop.diverged,
    )


def open_loop(increment: float, n: int = params.N_EXPERIMENT, duration: float = 1.4, *,
              low_level: AlterLowLevel | None = None, points_per_tick: int = 28) -> SimResult:
    """The chain's response to an increment held from t = 0, with no vision loop (Fig. 7).

    What the reduced model ``G'_robot(z)`` approximates: the PC adds ``increment`` to
    the destination every T1 tick, and the arm follows through the delay and ``G_arm``.

    Parameters
    ----------
    increment : float
        The increment added every tick, m/tick.
    n : int
        ``T2/T1``, 3…9: the instants ``t2`` of the result are its T2 instants.
    duration : float
        Simulated time, s.
    low_level : AlterLowLevel, optional
        The ALTER chain (default: the paper's).
    points_per_tick : int
        Fine-grid points per T1 for the continuous trace, 1…1000.

    Returns
    -------
    SimResult
        With the object at rest at 0 and no error or image signals (zeros).

    Raises
    ------
    TypeError, ValueError
        As :func:`simulate`.
    """
    n = check_n(n)
    low_level = _low_level(low_level)
    u = number("increment", increment, unit="m/tick")
    ticks = _ticks(duration, low_level.T1)
    points_per_tick = _checks.integer("points_per_tick", points_per_tick, minimum=1, maximum=1000)
    _checks.work("duration × points_per_tick", ticks * points_per_tick, MAX_FINE_POINTS,
                 "points of the continuous trace")
    lift = low_level.lifted(n)
    J = -(-ticks // n)
    states, x = [], np.zeros(low_level.n_states)
    for _ in range(J):
        states.append(x)
        x = lift.A2 @ x + lift.B2 * u
    applied2 = np.full(J, u)
    t1, X1, u1 = _tick_states(lift, low_level, states, applied2, ticks)
    t, x_c = _continuous(low_level, X1, u1, points_per_tick)
    zeros = np.zeros(J)
    return SimResult(
        n=n, T1=low_level.T1, T2=n * low_level.T1,
        t1=t1, x_c1=X1[:, 0].copy(), increment1=u1, destination1=X1[:, 2] + u1,
        t2=np.arange(J) * n * low_level.T1, x_o2=zeros, x_c2=np.array([s[0] for s in states]),
        pixels2=zeros, error2=zeros, command2=applied2, saturated2=np.zeros(J, bool),
        t=t, x_c=x_c, x_o=np.zeros_like(t),
        lens_gain=DEFAULT_LENS_GAIN, lens_gain_estimate=DEFAULT_LENS_GAIN, speed_limit=None,
        low_level=low_level,
    )


def _low_level(low_level) -> AlterLowLevel:
    """The ALTER chain a simulator runs: the paper's by default, else the one given."""
    if low_level is None:
        return AlterLowLevel()
    if not isinstance(low_level, AlterLowLevel):
        raise TypeError(f"low_level must be a labkit.models.AlterLowLevel, got {type(low_level).__name__}")
    return low_level


def _ticks(duration, T1: float) -> int:
    """Whole T1 ticks covering ``duration`` (at least one), within :data:`MAX_TICKS`."""
    duration = number("duration", duration, minimum=0.0, strict=True, unit="s")
    _checks.work("duration", duration / T1, MAX_TICKS, f"ticks of T1 = {T1:g} s",
                 f"the longest run is {MAX_TICKS * T1:g} s")
    return max(int(round(duration / T1)), 1)


def _motion_at(motion: ObjectMotion, t2: np.ndarray) -> np.ndarray:
    x_o2 = motion(t2)
    if not np.all(np.isfinite(x_o2)):
        bad = t2[~np.isfinite(x_o2)][0]
        raise ValueError(f"object motion is not finite at t = {bad:.4g} s")
    return x_o2


class _Loop(NamedTuple):
    """The T2 signals of one closed-loop run (lists, one entry per instant reached)."""

    states: list
    x_c2: list
    pixels2: list
    error2: list
    command2: list
    applied2: np.ndarray
    diverged: bool


def _closed_loop(lift, controller, t2, x_o2, noise, K_l, scale, desired, u_max, bound) -> _Loop:
    """Run the vision loop once per T2 (steps 1–4 of the module docstring)."""
    # The loop runs on plain floats: at N <= 5 states a hand-written product is several
    # times faster than numpy's per-call overhead.
    A2_rows = [tuple(map(float, row)) for row in lift.A2]
    B2_list = [float(b) for b in lift.B2]
    x_o_list, noise_list = x_o2.tolist(), noise.tolist()
    states, x_c2, pixels2, error2, command2, applied2 = [], [], [], [], [], []
    controller.reset()
    x = [0.0] * len(B2_list)
    pending = 0.0  # processed estimate waiting for the next instant: none before the first image
    step, isfinite = controller.step, math.isfinite
    diverged = False
    for j in range(len(x_o_list)):
        xc = x[0]
        if not abs(xc) <= bound:  # also catches NaN
            diverged = True
            break
        states.append(x)
        x_c2.append(xc)
        e = pending
        error2.append(e)
        px = K_l * (x_o_list[j] - xc) + noise_list[j]
        if not isfinite(px):
            raise ValueError(f"the image feature K_l·(x_o - x_c) = {px!r} px is not finite at "
                             f"t = {t2[j]:.4g} s: the object position or the lens gain is too large")
        pixels2.append(px)
        pending = px * scale - desired
        u = step(e)
        if not is_number(u):
            raise TypeError(f"controller.step returned {u!r}, not a number, at t = {t2[j]:.4g} s")
        u = float(u)
        if not isfinite(u):
            raise ValueError(f"controller returned a non-finite command {u!r} at t = {t2[j]:.4g} s")
        command2.append(u)
        if u_max is not None:
            u = min(max(u, -u_max), u_max)
        applied2.append(u)
        x = [sum(a * xi for a, xi in zip(row, x)) + b * u for row, b in zip(A2_rows, B2_list)]
    return _Loop(states, x_c2, pixels2, error2, command2, np.array(applied2), diverged)


def _tick_states(lift, low_level: AlterLowLevel, states, applied2: np.ndarray, ticks: int):
    """Times, states and increments at every tick, from the states at the T2 instants."""
    J, N = len(states), low_level.n_states
    X2 = np.array(states, dtype=float).reshape(J, N)
    # x_{nj+i} = A^i x_j + (A^{i-1}+…+I) B u_j
    X1 = (np.einsum("inm,jm->jin", lift.L, X2) + applied2[:, None, None] * lift.M[None]).reshape(-1, N)
    u1 = np.repeat(applied2, lift.L.shape[0])
    return np.arange(ticks) * low_level.T1, X1[:ticks], u1[:ticks]


@lru_cache(maxsize=64)
def _fine_maps(low_level: AlterLowLevel, offsets: tuple):
    """Arm maps from the tick (or the servo event) to each offset into a tick, s."""
    eps = low_level.eps
    tau = np.array(offsets, dtype=float)
    before = tau < eps
    Phi_a, Gam_a = low_level.arm_step(np.where(before, tau, 0.0))
    Phi_b, Gam_b = low_level.arm_step(np.where(before, 0.0, tau - eps))
    Phi_e, Gam_e = low_level.arm_step(eps)
    return before, Phi_a, Gam_a, Phi_b, Gam_b, Phi_e, Gam_e


def _within_ticks(low_level: AlterLowLevel, X1: np.ndarray, u1: np.ndarray, offsets: tuple) -> np.ndarray:
    """Camera position at ``offsets`` (s, each in [0, T1)) into every tick, exactly, from
    the tick states; shape (ticks, offsets)."""
    before, Phi_a, Gam_a, Phi_b, Gam_b, Phi_e, Gam_e = _fine_maps(low_level, offsets)
    m = low_level.m
    arm = X1[:, :2]
    p_a = X1[:, 2 + m]  # p_{k-m-1}: held for the first eps seconds of tick k
    p_b = X1[:, 2] + u1 if m == 0 else X1[:, 2 + m - 1]  # p_{k-m}: held for the rest
    mid = arm @ Phi_e.T + np.outer(p_a, Gam_e)  # arm state when the servos take p_{k-m}
    # position (row 0 of the state) at each offset
    pos_a = arm @ Phi_a[:, 0, :].T + np.outer(p_a, Gam_a[:, 0])
    pos_b = mid @ Phi_b[:, 0, :].T + np.outer(p_b, Gam_b[:, 0])
    return np.where(before[None, :], pos_a, pos_b)


def _continuous(low_level: AlterLowLevel, X1: np.ndarray, u1: np.ndarray, points_per_tick: int):
    """Camera position on a fine grid inside every tick, exactly, from the tick states."""
    step = low_level.T1 / points_per_tick
    pos = _within_ticks(low_level, X1, u1, tuple(np.arange(points_per_tick) * step)).ravel()
    K = X1.shape[0]
    t = (np.arange(K)[:, None] * low_level.T1 + np.arange(points_per_tick)[None, :] * step).ravel()
    return t, pos
