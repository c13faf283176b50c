"""The 1-DOF visual loop of Fig. 3, run tick by tick on an arm: the model, the emulator or the robot.

:func:`visual_loop` is one experiment function for every kind of arm of
:mod:`labkit.alter.arm`. Every T2 = n·T1 the vision measures the object's position
relative to the camera on one axis; the measurement reaches the controller one T2
later (the processing time of §3.2); the controller's correction is sent every tick
of the next T2 through the arm, which limits it before anything moves. Each cycle is
recorded as it happens when a file is given.

By default the vision is emulated from the acknowledged position, as the multirate
simulator does it: ``K_l·(x_o - x_c)`` pixels, plus noise, divided by ``K̂_l``. On the
model arm and without limits that bind, the positions are those of
:func:`labkit.sim.simulate` at the ticks. Given ``frames``, a source of
:mod:`labkit.vision.frames`, the loop measures on images instead (:mod:`labkit.loop_vision`):
each T2 it reads a frame, finds the spot, and converts its offset along the axis to
metres with ``K̂_l``; the measurement's age is measured from the frame's capture stamp.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field

import numpy as np

from labkit import _checks, params
from labkit.alter.arm import ArmBase, Cycle
from labkit.alter.protocol import AXES
from labkit.controllers import as_controller
from labkit.models import check_n
from labkit.motion import as_motion
from labkit.sim import DEFAULT_LENS_GAIN, MAX_TICKS

__all__ = ["COLUMNS", "UNITS", "LoopRun", "visual_loop", "cycle_row"]

#: The columns of a recording of an arm's cycles: time, cycle number, the correction
#: asked for and the one sent (after the limits) on each axis, the acknowledged
#: position, the vision measurement the correction came from and its age, the flags.
COLUMNS = (["t", "seq"] + [f"asked_{a}" for a in AXES] + [f"sent_{a}" for a in AXES] + list(AXES)
           + ["vision", "vision_age", "flags"])
#: Their units (corrections per T1 tick; ``vision`` in m along the loop's axis).
UNITS = {"t": "s", "seq": "1", "vision": "m", "vision_age": "s", "flags": "1",
         **{f"{k}_{a}": ("m" if a in "xyz" else "rad") for k in ("asked", "sent") for a in AXES},
         **{a: ("m" if a in "xyz" else "rad") for a in AXES}}


def cycle_row(cycle: Cycle, vision: float = math.nan, vision_age: float = math.nan) -> list:
    """One recording row (:data:`COLUMNS`) for a cycle.

    Parameters
    ----------
    cycle : Cycle
        What the arm did.
    vision : float
        The measurement the correction came from, m (NaN: none, as in a stop's ramp).
    vision_age : float
        Its age, s.

    Returns
    -------
    list of float

    Raises
    ------
    TypeError
        If ``cycle`` is not a :class:`~labkit.alter.arm.Cycle`.
    """
    _checks.instance("cycle", cycle, Cycle, "a labkit.alter.arm.Cycle")
    return [cycle.t, cycle.seq, *cycle.requested, *cycle.sent, *cycle.position, vision, vision_age, cycle.flags]


@dataclass(frozen=True)
class LoopRun:
    """What :func:`visual_loop` did, tick by tick. Positions relative to the start, m.

    Attributes
    ----------
    n, T1, T2 : int, float, float
        The rates.
    t : ndarray, shape (K,)
        When each correction was sent, s from the first.
    seq : ndarray of int
        The cycle numbers.
    x_c : ndarray
        The camera's acknowledged position on the axis after each tick.
    x_o : ndarray
        The object's position at each tick.
    asked, sent : ndarray
        The correction asked for and the one sent on the axis, m per tick.
    flags : ndarray of int
        The cycles' flags (:mod:`labkit.alter.limits`, :data:`~labkit.alter.arm.MISSED`,
        :data:`~labkit.alter.arm.OVERRUN`).
    counters : dict
        The arm's counters at the end.
    source : str
        ``"simulation"``, ``"emulator"`` or ``"robot"``.
    recording : str or None
        The file written, if any.
    stop_reason : str or None
        Why a controlled stop (or the workspace latch) began during the run, if one did.
    vision, vision_age : ndarray
        The measurement each correction came from, m along the axis, and its age, s
        (assumed, one T2 of processing, for the emulated vision; measured on frames).
    vision_source : str
        ``"emulated"``, or the frame source's kind: ``"renderer"`` (synthetic images),
        ``"folder"`` or ``"camera"``.
    frames_missed : int
        T2 periods whose frame gave no measurement (none read, no spot found): the
        last one was held, older.
    """

    n: int
    T1: float
    T2: float
    t: np.ndarray
    seq: np.ndarray
    x_c: np.ndarray
    x_o: np.ndarray
    asked: np.ndarray
    sent: np.ndarray
    flags: np.ndarray
    counters: dict = field(default_factory=dict)
    source: str = "simulation"
    recording: str | None = None
    stop_reason: str | None = None
    vision: np.ndarray = field(default_factory=lambda: np.zeros(0))
    vision_age: np.ndarray = field(default_factory=lambda: np.zeros(0))
    vision_source: str = "emulated"
    frames_missed: int = 0

    @property
    def stopped_at(self) -> int | None:
        """Index of the first cycle of a controlled stop or a latch (None: the run went on to its end)."""
        from labkit.alter.limits import STOPPING, WORKSPACE

        hit = np.flatnonzero(self.flags & (STOPPING | WORKSPACE))
        return int(hit[0]) if hit.size else None

    def plot(self, ax=None, model=None):
        """The acknowledged positions, and a model's response over them.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw (default: a new figure).
        model : labkit.sim.SimResult, optional
            A simulation of the same loop, drawn as a line.

        Returns
        -------
        matplotlib.axes.Axes

        Raises
        ------
        AttributeError
            If ``model`` is not a simulation (it has no ``t`` and ``x_c``).
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 3.5))
        ax.step(self.t + self.T1, self.x_o * 1e3, where="post", color="0.5", lw=1, label="object")
        ax.plot(self.t + self.T1, self.x_c * 1e3, "o", ms=3.5, mfc="none", mew=0.7, color="C1",
                label=f"acknowledged ({self.source})")
        if model is not None:  # a thin dark line over the markers: dense markers would hide it
            ax.plot(model.t, model.x_c * 1e3, color="k", lw=1.0, zorder=3, label="model (labkit.sim)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("camera position (mm)")
        ax.legend(loc="lower right")
        return ax


def visual_loop(arm, x_o, controller, n: int = params.N_EXPERIMENT, cycles: int = 1000, *, axis: str = "x",
                lens_gain: float = DEFAULT_LENS_GAIN, lens_gain_estimate: float | None = None,
                noise_px: float = 0.0, rng=None, out=None, meta: dict | None = None, progress=None,
                frames=None, measure=None) -> LoopRun:
    """Run the visual loop on ``arm`` for ``cycles`` T1 ticks, from start to stop.

    Parameters
    ----------
    arm : labkit.alter.arm.ArmBase
        Not running: the loop starts it and, on every way out, stops it (the ramp to
        zero is recorded too).
    x_o : ObjectMotion, float or (t, x)
        The object's position relative to the camera's start, m (a number is a step).
    controller : Controller or float
        At T2, anything :func:`labkit.controllers.as_controller` takes (a number is a
        proportional gain); reset first.
    n : int
        ``T2/T1``, 3…9.
    cycles : int
        T1 ticks to run, at most :data:`labkit.sim.MAX_TICKS`.
    axis : str
        The axis the loop runs on: x, y, z, rx, ry or rz (x or y on frames).
    lens_gain, lens_gain_estimate : float
        ``K_l`` and ``K̂_l``, px/m (as in :func:`labkit.sim.simulate`). On frames the
        true lens gain is the camera's, and only ``K̂_l`` is used (default ``lens_gain``).
    noise_px : float
        Centroid noise of the emulated vision, px (needs ``rng``; none on frames, whose
        noise is in the images).
    rng : numpy.random.Generator, optional
        Source of the noise.
    out : str or os.PathLike, optional
        A recording to write, every cycle as it happens (never overwritten).
    meta : dict, optional
        More header entries for the recording.
    progress : callable, optional
        Called as ``progress(done, cycles)`` after each T2 period.
    frames : labkit.vision.frames.FrameSource, optional
        Measure on its frames instead of emulating the vision: each T2 one frame is
        read and measured (:mod:`labkit.loop_vision`), its measurement used the next
        T2. A :class:`~labkit.vision.frames.RenderedFrames` whose ``pose_of`` is a
        :class:`~labkit.loop_vision.LoopScene` is shown ``x_o - x_c`` before each frame.
        A frame that cannot be read or shows no spot gives no new measurement: the last
        one is held and ages, and the limits' vision watchdog zeroes the correction,
        then stops the arm. The loop does not close it.
    measure : labkit.loop_vision.SpotMeasure, optional
        How a frame is measured (default: dark spots, the spot followed).

    Returns
    -------
    LoopRun

    Raises
    ------
    TypeError, ValueError
        For arguments of the wrong type or value, an arm already running, ``meta``
        setting an entry the loop writes (``T1``, ``limits``, ``source``…), frames on
        an axis other than x and y, or frames whose stamps have no clock.
    FileExistsError, FileNotFoundError, PermissionError
        If ``out`` exists, or its folder does not or cannot be written into (checked
        before the arm starts).
    labkit.alter.arm.AlterFault
        If the arm faults (a disconnect, the controller's FAULT): it is stopped, and
        the recording holds every cycle up to then.
    """
    from labkit.recording import RecordingWriter

    T1, T2, k_axis, motion, controller, cycles, vision, meta = _checked(
        arm, x_o, controller, n, cycles, axis, lens_gain, lens_gain_estimate, noise_px, rng, meta, out, progress,
        frames, measure)
    n = int(round(T2 / T1))
    x_o1 = np.asarray(motion(np.arange(cycles) * T1), float)
    seen = {"vision": math.nan, "age": math.nan}
    cycles_run: list[Cycle] = []
    used = []  # the measurement and its age, each tick
    writer = None
    mine_observers = [cycles_run.append]
    controller.reset()
    try:
        arm.start()  # inside: an interrupt taken as START completes still stops the arm
        if out is not None:
            header = _header(arm, n, AXES[k_axis], controller, vision)
            writer = RecordingWriter(out, COLUMNS, UNITS, arm.source, **{**header, **meta})
            mine_observers.append(lambda c: writer.append(cycle_row(c, seen["vision"], seen["age"])))
        arm.observers.extend(mine_observers)
        start = arm.start_position[k_axis]
        x_c = e = 0.0
        u = np.zeros(6)
        vision.begin()
        for k in range(cycles):
            i = k % n
            if i == 0:
                e = vision.take(x_o1[k] - x_c)  # the last T2's measurement; this T2's is taken
                u = np.zeros(6)
                u[k_axis] = controller.step(e)
                if progress is not None and k:
                    progress(k, cycles)
            seen["vision"], seen["age"] = e, vision.age(i)
            used.append((e, seen["age"]))
            cycle = arm.step(u, seen["age"])
            x_c = cycle.position[k_axis] - start
        if progress is not None:
            progress(cycles, cycles)
        seen["vision"] = seen["age"] = math.nan  # the stop's ramp follows no measurement
        reason = arm.limiter.reason
    finally:
        try:
            arm.stop()
        finally:
            arm.observers[:] = [o for o in arm.observers if o not in mine_observers]
            if writer is not None:
                writer.close()
    return _result(arm, cycles_run[:cycles], k_axis, start, x_o1, n, T1, writer, reason, vision, used)


def _checked(arm, x_o, controller, n, cycles, axis, lens_gain, lens_gain_estimate, noise_px, rng, meta, out,
             progress, frames, measure):
    """:func:`visual_loop`'s arguments, checked before anything moves; the vision it measures with."""
    from labkit.loop_vision import _EmulatedVision, _FrameVision
    from labkit.recording import check_new

    _checks.instance("arm", arm, ArmBase, "an arm of labkit.alter.arm (ModelArm, AlterDriver)")
    if arm.running:
        raise ValueError("arm is running: visual_loop starts and stops it itself")
    n = check_n(n)
    T1, T2 = arm.T1, n * arm.T1
    motion = as_motion(x_o)
    controller = as_controller(controller, T2)
    cycles = _checks.integer("cycles", cycles, minimum=1, maximum=MAX_TICKS)
    k_axis = AXES.index(_checks.choice("axis", axis, AXES))
    K_l = _checks.number("lens_gain", lens_gain, minimum=0.0, strict=True, unit="px/m")
    K_hat = K_l if lens_gain_estimate is None else _checks.number(
        "lens_gain_estimate", lens_gain_estimate, minimum=0.0, strict=True, unit="px/m")
    noise_px = _checks.number("noise_px", noise_px, minimum=0.0, unit="px")
    if noise_px > 0 and not isinstance(rng, np.random.Generator):
        raise TypeError(f"pixel noise needs rng, a numpy.random.Generator; got {type(rng).__name__}")
    meta = {} if meta is None else _checks.instance("meta", meta, dict, "a dict of header entries")
    clash = sorted(set(meta) & set(_HEADER_KEYS))
    if clash:
        raise ValueError(f"meta may not set {', '.join(clash)}: the loop writes them itself")
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable, got {type(progress).__name__}")
    if frames is None:
        if measure is not None:
            raise ValueError("measure measures frames: give frames too (or leave measure out)")
        vision = _EmulatedVision(K_l, K_hat, noise_px, rng, T1, n)
    elif noise_px > 0:
        raise ValueError(f"noise_px is the emulated vision's ({noise_px:g} px given): on frames the noise is in "
                         "the images (RenderedFrames(noise=...))")
    else:
        vision = _FrameVision(frames, measure, axis, K_hat)
    vision.K_l, vision.K_hat = K_l, K_hat
    if out is not None:
        check_new(out)  # before anything moves
    vision.prepare()
    return T1, T2, k_axis, motion, controller, cycles, vision, meta


def _result(arm, mine, k_axis, start, x_o1, n, T1, writer, reason, vision, used) -> LoopRun:
    if not mine:
        raise ValueError("the arm ran no cycle")
    t = np.array([c.t for c in mine])
    used = np.array(used[:len(mine)], float).reshape(-1, 2)
    return LoopRun(
        n=n, T1=T1, T2=n * T1, t=t - t[0], seq=np.array([c.seq for c in mine]),
        x_c=np.array([c.position[k_axis] for c in mine]) - start, x_o=x_o1[:len(mine)],
        asked=np.array([c.requested[k_axis] for c in mine]), sent=np.array([c.sent[k_axis] for c in mine]),
        flags=np.array([c.flags for c in mine]), counters=dict(arm.counters), source=arm.source,
        recording=None if writer is None else str(writer.path), stop_reason=reason,
        vision=used[:, 0], vision_age=used[:, 1], vision_source=vision.kind, frames_missed=vision.missed)


#: The header entries :func:`visual_loop` writes itself (``meta`` may add others, and say
#: more of the controller than its class name).
_HEADER_KEYS = ("source", "columns", "units", "T1", "n", "T2", "axis", "lens_gain", "lens_gain_estimate",
                "noise_px", "vision", "limits", "labkit", "date")


def _header(arm, n, axis, controller, vision) -> dict:
    """The recording's header entries that :func:`visual_loop` writes itself (``vision``: where the
    measurements came from, the frame source for a run on frames)."""
    return dict(T1=arm.T1, n=n, T2=n * arm.T1, axis=axis, controller=type(controller).__name__,
                lens_gain=vision.K_l, lens_gain_estimate=vision.K_hat, noise_px=getattr(vision, "noise_px", 0.0),
                vision=vision.describe(), limits=_limits_meta(arm.limits), labkit=_version(),
                date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))


def _limits_meta(limits) -> dict:
    return {name: np.asarray(getattr(limits, name)).tolist()
            for name in ("max_speed", "max_accel", "lower", "upper", "stale_after", "stop_after", "absurd")}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("labkit")
    except PackageNotFoundError:
        return "unknown"
