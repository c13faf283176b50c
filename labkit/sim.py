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

import numpy as np

from labkit import params
from labkit._checks import is_number, number
from labkit.controllers import proportional
from labkit.models import AlterLowLevel, check_n
from labkit.motion import ObjectMotion, as_motion

__all__ = ["DEFAULT_LENS_GAIN", "SimResult", "simulate", "check_controller"]

#: Default lens gain ``K_l`` in px/m. The paper gives none (§3.2 only says it converts
#: metres to pixels). Derivation: labkit.vision's default camera, an 8 mm lens on a
#: 1/2-inch PAL CCD (6.4 mm over 768 px: 8.33 µm pixels), has f = 960 px; with the
#: object plane 0.48 m away, ``K_l = f/Z = 2000 px/m`` (``Camera.pal().lens_gain(0.48)``).
#: Only ``K_l/K̂_l`` changes the loop's dynamics; the absolute value matters for pixel
#: noise.
DEFAULT_LENS_GAIN = 2000.0


def check_controller(controller, dt: float):
    """Return a controller object for the visual level at period ``dt``, or raise.

    Parameters
    ----------
    controller : float or object
        A number is taken as a proportional gain; anything else needs callable
        ``step(error) -> command`` and ``reset()`` methods. A controller that states its
        period (a ``dt`` attribute) must have been designed for this one.
    dt : float
        The visual level's period ``T2`` in s.

    Returns
    -------
    object
        The controller (a :func:`labkit.controllers.proportional` for a number).

    Raises
    ------
    TypeError
        If it is neither a number nor an object with ``step`` and ``reset``.
    ValueError
        If its ``dt`` is not ``T2`` (a design for another ``n`` would run at the
        wrong rate without a word).
    """
    if is_number(controller):
        return proportional(float(controller), dt)
    step = getattr(controller, "step", None)
    reset = getattr(controller, "reset", None)
    if not callable(step) or not callable(reset):
        raise TypeError(
            "controller must be a gain (a number) or an object with callable step(error) -> "
            f"command and reset() methods; got {type(controller).__name__}"
        )
    own = getattr(controller, "dt", None)
    if is_number(own) and not math.isclose(float(own), dt, rel_tol=1e-9):
        raise ValueError(
            f"the controller was designed for dt = {float(own):g} s but the visual level runs at "
            f"T2 = {dt:g} s; design it for this n (or use the n it was designed for)"
        )
    return controller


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

        Keyword arguments go to :func:`labkit.plots.plot_multirate`.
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
        Object position ``x_o(t)`` in m: :func:`labkit.motion.step`, ``ramp``,
        ``sinusoid``, ``samples``; a number is a step of that size at t = 0.
    controller : float or object
        The visual-level controller at T2: a proportional gain, or any object with
        ``step(error) -> command`` and ``reset()`` (it is reset first).
    n : int
        ``T2/T1``, 3…9 (§3.2).
    duration : float
        Simulated time in s (rounded to whole T1 ticks; default 28 s = 1,000 ticks).
    lens_gain : float
        Real lens gain ``K_l`` in px/m (default :data:`DEFAULT_LENS_GAIN`).
    lens_gain_estimate : float, optional
        The estimate ``K̂_l`` the vision level divides by (default: ``lens_gain``).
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
        Fine-grid points per T1 for the continuous trace (default 28: 1 ms).
    divergence_bound : float
        ``|x_c|`` in m past which the loop counts as diverged: the run stops at that
        T2 instant and the result says ``diverged=True`` (a safe stop, not an error, so
        an unstable design can be plotted).

    Returns
    -------
    SimResult

    Raises
    ------
    TypeError, ValueError
        For a bad ``n``, time, gain, controller or motion; ``ValueError`` also when the
        controller returns a non-finite command or the motion gives NaN (the run stops
        there rather than go on with a wrong number).
    """
    n = check_n(n)
    if low_level is None:
        low_level = AlterLowLevel()
    elif not isinstance(low_level, AlterLowLevel):
        raise TypeError(f"low_level must be a labkit.models.AlterLowLevel, got {type(low_level).__name__}")
    T1 = low_level.T1
    T2 = n * T1
    motion: ObjectMotion = as_motion(x_o)
    controller = check_controller(controller, T2)
    duration = number("duration", duration, minimum=0.0, strict=True, unit="s")
    K_l = number("lens_gain", lens_gain, minimum=0.0, strict=True, unit="px/m")
    K_hat = K_l if lens_gain_estimate is None else number(
        "lens_gain_estimate", lens_gain_estimate, minimum=0.0, strict=True, unit="px/m")
    v_max = number("speed_limit", speed_limit, minimum=0.0, strict=True, unit="m/s", allow_none=True)
    desired = number("desired relative position", desired, unit="m")
    if not (isinstance(points_per_tick, (int, np.integer)) and points_per_tick >= 1):
        raise ValueError(f"points_per_tick must be a positive integer, got {points_per_tick!r}")
    noise_px = number("noise_px", noise_px, minimum=0.0, unit="px")
    bound = number("divergence_bound", divergence_bound, minimum=0.0, strict=True, unit="m")
    if noise_px > 0 and not isinstance(rng, np.random.Generator):
        raise TypeError("pixel noise needs rng, a numpy.random.Generator")

    ticks = max(int(round(duration / T1)), 1)
    J = -(-ticks // n)  # T2 periods needed to cover the ticks
    lift = low_level.lifted(n)
    A2, B2 = lift.A2, lift.B2
    u_max = None if v_max is None else v_max * T1

    t2 = np.arange(J) * T2
    x_o2 = motion(t2)
    if not np.all(np.isfinite(x_o2)):
        bad = t2[~np.isfinite(x_o2)][0]
        raise ValueError(f"object motion is not finite at t = {bad:.4g} s")
    noise = rng.normal(0.0, noise_px, J) if noise_px > 0 else np.zeros(J)

    N = low_level.n_states
    # The loop runs once per T2 on plain floats: at N <= 5 states a hand-written
    # product is several times faster than numpy's per-call overhead.
    A2_rows = [tuple(map(float, row)) for row in A2]
    B2_list = [float(b) for b in B2]
    x_o_list = x_o2.tolist()
    noise_list = noise.tolist()
    states, x_c2, pixels2, error2, command2, applied2 = [], [], [], [], [], []

    controller.reset()
    x = [0.0] * N
    pending = 0.0  # processed estimate waiting for the next instant: none before the first image
    scale = 1.0 / K_hat
    step = controller.step
    isfinite = math.isfinite
    diverged = False
    for j in range(J):
        xc = x[0]
        if not abs(xc) <= bound:  # also catches NaN
            diverged = True
            break
        states.append(x)
        x_c2.append(xc)
        e = pending
        error2.append(e)
        px = K_l * (x_o_list[j] - xc) + noise_list[j]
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
    if diverged:
        J = len(states)
        ticks = min(ticks, J * n)
        t2, x_o2 = t2[:J], x_o2[:J]
    X2 = np.array(states).reshape(J, N)
    x_c2, pixels2, error2 = np.array(x_c2), np.array(pixels2), np.array(error2)
    command2, applied2 = np.array(command2), np.array(applied2)

    # every tick from the T2 states: x_{nj+i} = A^i x_j + (A^{i-1}+…+I) B u_j
    X1 = (np.einsum("inm,jm->jin", lift.L, X2) + applied2[:, None, None] * lift.M[None]).reshape(J * n, N)
    u1 = np.repeat(applied2, n)
    X1, u1 = X1[:ticks], u1[:ticks]
    t1 = np.arange(ticks) * T1
    destination1 = X1[:, 2] + u1

    t, x_c = _continuous(low_level, X1, u1, points_per_tick)
    return SimResult(
        n=n, T1=T1, T2=T2,
        t1=t1, x_c1=X1[:, 0].copy(), increment1=u1, destination1=destination1,
        t2=t2, x_o2=x_o2, x_c2=x_c2, pixels2=pixels2, error2=error2, command2=command2,
        saturated2=applied2 != command2,
        t=t, x_c=x_c, x_o=motion(t),
        lens_gain=K_l, lens_gain_estimate=K_hat, speed_limit=v_max, low_level=low_level,
        diverged=diverged,
    )


@lru_cache(maxsize=64)
def _fine_maps(low_level: AlterLowLevel, points_per_tick: int):
    """Arm maps from the tick (or the servo event) to each fine-grid offset of a tick."""
    T1, eps = low_level.T1, low_level.eps
    tau = np.arange(points_per_tick) * (T1 / points_per_tick)
    before = tau < eps
    Phi_a, Gam_a = low_level.arm_step(np.where(before, tau, 0.0))
    Phi_b, Gam_b = low_level.arm_step(np.where(before, 0.0, tau - eps))
    Phi_e, Gam_e = low_level.arm_step(eps)
    return before, Phi_a, Gam_a, Phi_b, Gam_b, Phi_e, Gam_e


def _continuous(low_level: AlterLowLevel, X1: np.ndarray, u1: np.ndarray, points_per_tick: int):
    """Camera position on a fine grid inside every tick, exactly, from the tick states."""
    before, Phi_a, Gam_a, Phi_b, Gam_b, Phi_e, Gam_e = _fine_maps(low_level, points_per_tick)
    m = low_level.m
    arm = X1[:, :2]
    p_a = X1[:, 2 + m]  # p_{k-m-1}: held for the first eps seconds of tick k
    p_b = X1[:, 2] + u1 if m == 0 else X1[:, 2 + m - 1]  # p_{k-m}: held for the rest
    mid = arm @ Phi_e.T + np.outer(p_a, Gam_e)  # arm state when the servos take p_{k-m}
    # position (row 0 of the state) at each offset
    pos_a = arm @ Phi_a[:, 0, :].T + np.outer(p_a, Gam_a[:, 0])
    pos_b = mid @ Phi_b[:, 0, :].T + np.outer(p_b, Gam_b[:, 0])
    pos = np.where(before[None, :], pos_a, pos_b).ravel()
    K = X1.shape[0]
    t = (np.arange(K)[:, None] * low_level.T1 + np.arange(points_per_tick)[None, :] * (low_level.T1 / points_per_tick)).ravel()
    return t, pos
