"""The 6-DOF position-based loop of Fig. 5, simulated exactly (§3.3), and its
image-based counterpart (Fig. 1b).

The parts, in time order (``T2 = n·T1``, T2 instant ``j`` at ``j·T2``):

1. The world frame W is the PUMA 560's base. The gripper starts at ᵂH_G(0) (the arm's
   forward kinematics at its starting joints), the camera is at ᵂH_C = ᵂH_G·ᴳH_C (the
   true mounting), and the object at ᵂH_o = ᵂH_C(0)·``start``; it moves, if it does,
   on W's six world-mode axes (:func:`labkit.kinematics.world_axes_pose`).
2. At each T2 instant the camera grabs an image of the target, at the true relative
   pose ᶜH_o = (ᵂH_C)⁻¹·ᵂH_o (*World-to-Screen*): the spots' centres projected through
   the true camera (``vision="points"``, plus centroid noise and the motion blur's
   shift), or a rendered image in which the grid is detected (``vision="images"``).
3. Processing takes one T2, as in the 1-DOF loop (§3.2): the image of instant ``j``
   becomes the six coordinates of the correction (:class:`labkit.servo.Servo`: pose,
   ΔH_C, ΔH_G, ΔH_G(W), with the calibrations the servo was given) that the
   controllers get at instant ``j + 1``; before the first image is processed they get
   zeros.
4. Each coordinate's controller returns an increment per T1 tick; the low level of
   each axis (:class:`labkit.models.AlterLowLevel`: the integrator, the transport
   delay, ``G_arm``) moves it exactly as in :func:`labkit.sim.simulate`.
5. With the arm's kinematics (the default), each period's final destination is solved
   for joint angles first; a correction the arm must not take (a joint limit, the
   wrist singularity, out of reach) stops the run there, with the reason.

The six axes are the world-mode axes of the ALTER: independent integrators on the
gripper's origin along W's axes and its rotation vector. That is the paper's claim
(§3.1: "the six coordinates can be considered as independent"); it is exact for
translations, and rotations compose only approximately additively, so a large
rotation makes the axes' responses differ from the 1-DOF loop's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from labkit import _checks, geometry, kinematics, params
from labkit.models import AlterLowLevel, _lifted
from labkit.motion import as_motion
from labkit.servo import AXES, DEFAULT_GRIPPER_H_CAMERA, N_MAX, Servo
from labkit.sim import _low_level, _tick_states, _ticks, _within_ticks
from labkit.vision import Camera, DotGrid, DotTarget
from labkit.vision.exposure import MAX_EXPOSURE, exposure_shift

__all__ = ["PbvsResult", "simulate", "VISION", "MAX_PERIODS"]

#: How the camera is simulated: projected spot centres, or rendered images.
VISION = ("points", "images")
#: Most T2 periods a run may have (a bound on its time and memory).
MAX_PERIODS = 100_000


@dataclass(frozen=True)
class PbvsResult:
    """The signals of one 6-DOF run, at the T2 instants and at the T1 ticks.

    Every 6-vector is ``(x, y, z, rx, ry, rz)`` (:data:`labkit.servo.AXES`): m, then
    a rotation vector, rad.

    Attributes
    ----------
    n : int
        ``T2/T1``.
    T1, T2 : float
        The periods, s.
    law : str
        ``"position"`` or ``"image"``.
    vision : str
        ``"points"`` or ``"images"``.
    t : ndarray, shape (J,)
        The T2 instants, s.
    error : ndarray, shape (J, 6)
        The true relative pose's error from the desired one at each instant:
        the pose vector of ᶜH_o·H_d⁻¹ (the camera's motion still to make, in its frame).
    measured : ndarray, shape (J, 6)
        What the controllers were given at each instant: ΔH_G(W) on the world-mode
        axes, from the image of the instant before (zeros at the first).
    command : ndarray, shape (J, 6)
        The controllers' outputs, per T1 tick, before the speed limit.
    applied : ndarray, shape (J, 6)
        The increments the axes were given, per T1 tick.
    axes : ndarray, shape (J, 6)
        The axes' positions (offsets from the start) at the instants.
    camera, object : ndarray, shape (J, 4, 4)
        ᵂH_C and ᵂH_o at the instants, m.
    points : ndarray, shape (J, n_spots, 2)
        The spots' image points measured at each grab, px (NaN for a spot not found).
    joints : ndarray, shape (J, 6) or None
        The joint angles of each period's final destination, rad (None without the
        kinematics).
    t1 : ndarray, shape (K,)
        The T1 ticks, s.
    axes1, destination1, increment1 : ndarray, shape (K, 6)
        Each axis's position, the destination sent and the increment added, per tick:
        the 1-DOF traces of :class:`labkit.sim.SimResult` (``x_c1``, ``destination1``,
        ``increment1``), one column per axis.
    desired : ndarray, shape (4, 4)
        H_d.
    world_H_gripper0 : ndarray, shape (4, 4)
        The gripper's starting pose, m.
    gripper_H_camera : ndarray, shape (4, 4)
        The true camera mounting ᴳH_C.
    stopped : str or None
        Why the run ended before its duration (a refused correction, the target lost),
        or None.
    states1 : ndarray, shape (K, N, 6)
        The low level's state of each axis at each tick (for :meth:`continuous`).
    low_level : AlterLowLevel
        The chain every axis ran.
    source : str
        Always ``"simulation"``: model signals, not robot data.
    """

    n: int
    T1: float
    T2: float
    law: str
    vision: str
    t: np.ndarray
    error: np.ndarray
    measured: np.ndarray
    command: np.ndarray
    applied: np.ndarray
    axes: np.ndarray
    camera: np.ndarray = field(repr=False)
    object: np.ndarray = field(repr=False)
    points: np.ndarray = field(repr=False)
    joints: np.ndarray | None = field(repr=False)
    t1: np.ndarray = field(repr=False)
    axes1: np.ndarray = field(repr=False)
    destination1: np.ndarray = field(repr=False)
    increment1: np.ndarray = field(repr=False)
    desired: np.ndarray = field(repr=False)
    world_H_gripper0: np.ndarray = field(repr=False)
    gripper_H_camera: np.ndarray = field(repr=False)
    stopped: str | None = None
    states1: np.ndarray | None = field(default=None, repr=False)
    low_level: AlterLowLevel | None = field(default=None, repr=False)
    source: str = "simulation"

    def continuous(self, points_per_tick: int = 28) -> tuple[np.ndarray, np.ndarray]:
        """The six axes' positions on a fine time grid, exactly (the arm between ticks).

        Parameters
        ----------
        points_per_tick : int
            Points per T1, 1 to 1000 (default 28: 1 ms).

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            Times, s, shape (F,), and the axes' offsets from the start, shape (F, 6).

        Raises
        ------
        TypeError, ValueError
            For a ``points_per_tick`` that is not an integer in range, or a trace
            longer than :data:`labkit.sim.MAX_FINE_POINTS`.
        """
        from labkit.sim import MAX_FINE_POINTS, _continuous

        ppt = _checks.integer("points_per_tick", points_per_tick, minimum=1, maximum=1000)
        _checks.work("ticks × points_per_tick", len(self.t1) * ppt, MAX_FINE_POINTS, "points of the trace")
        columns = [_continuous(self.low_level, self.states1[:, :, i], self.increment1[:, i], ppt) for i in range(6)]
        return columns[0][0], np.stack([pos for _, pos in columns], axis=1)

    @property
    def final_error(self) -> np.ndarray:
        """The error at the last instant, shape (6,): m, then rad."""
        return self.error[-1]

    @property
    def relative(self) -> np.ndarray:
        """The true relative pose ᶜH_o at each instant, shape (J, 4, 4), m."""
        return np.linalg.inv(self.camera) @ self.object

    @property
    def position_error(self) -> np.ndarray:
        """Where the target's origin is in the camera frame less where it should be,
        shape (J, 3), m: the 1-DOF loop's ``ᶜx_o - ᶜx_o^d`` on three axes. Unlike the
        translation of :attr:`error`, a turn of the camera about its own centre does
        not show in it multiplied by the target's distance."""
        return self.relative[:, :3, 3] - self.desired[:3, 3]


@dataclass
class _Scene:
    """What the simulated world holds: the true camera, target, mounting and motions."""

    camera: Camera
    target: DotTarget
    start: np.ndarray
    G_C: np.ndarray
    W_G0: np.ndarray
    W_o0: np.ndarray
    motions: list
    vision: str
    noise_px: float
    grey_noise: float
    exposure: float
    rng: np.random.Generator | None
    low_level: AlterLowLevel | None = None

    def object_pose(self, t: float) -> np.ndarray:
        if not self.motions:
            return self.W_o0
        offset = np.array([0.0 if m is None else float(m(np.array([t]))[0]) for m in self.motions])
        return kinematics._axes_pose(self.W_o0, offset)

    def view(self, offsets: np.ndarray, t: float):
        """ᵂH_G, ᵂH_C, ᵂH_o and the relative pose ᶜH_o with the axes at ``offsets`` at time ``t``."""
        W_G = kinematics._axes_pose(self.W_G0, offsets)
        W_C = W_G @ self.G_C
        W_o = self.object_pose(t)
        return W_G, W_C, W_o, geometry._inverse(W_C) @ W_o


def simulate(start, desired, controller, n: int = params.N_EXPERIMENT, duration: float = 5.0, *,
             law: str = "position", vision: str = "points", camera: Camera | None = None,
             target: DotTarget | None = None, gripper_H_camera=None, camera_estimate: Camera | None = None,
             target_estimate: DotTarget | None = None, hand_eye_estimate=None, noise_px: float = 0.0,
             grey_noise: float = 0.0, exposure: float = 0.0, motion=None, kinematics_check: bool = True,
             joints=None, interaction: str = "current", correct: bool = False, speed_limit=None,
             low_level: AlterLowLevel | None = None, rng: np.random.Generator | None = None) -> PbvsResult:
    """Run the 6-DOF loop of Fig. 5 from a relative pose to a desired one.

    Parameters
    ----------
    start, desired : array_like, shape (4, 4)
        The starting relative pose ᶜH_o and the desired one H_d, m.
    controller : Controller, float, or a sequence of six
        Each coordinate's controller at ``T2 = n·T1`` (one is copied per axis; a number
        is a proportional gain, (m/tick)/m).
    n : int
        ``T2/T1``, 1 to 9 (the paper's 3…9; 1 and 2 need vision that fast).
    duration : float
        Simulated time, s.
    law : {"position", "image"}
        Position-based servoing (the paper's) or image-based (Fig. 1b).
    vision : {"points", "images"}
        The spots' centres projected (fast), or rendered images and grid detection.
    camera, target : Camera, DotTarget, optional
        The true camera and template (default ``Camera.pal()``, the 5×5 ``DotGrid``).
    gripper_H_camera : array_like, shape (4, 4), optional
        The true mounting ᴳH_C (default :data:`labkit.servo.DEFAULT_GRIPPER_H_CAMERA`).
    camera_estimate, target_estimate, hand_eye_estimate : optional
        What the servo believes (its intrinsic, template and hand-eye calibrations):
        default the truth.
    noise_px : float
        ``vision="points"``: the centroids' noise, px (needs ``rng``).
    grey_noise : float
        ``vision="images"``: the images' noise, grey levels (needs ``rng``).
    exposure : float
        Exposure time, s, at most T1: the camera's motion relative to the object during
        it blurs the image (``"images"``) or shifts the centroids by the blur's mean
        (``"points"``); the motion is the mean over the exposure of the true path.
    motion : sequence of six, optional
        The object's motion on W's world-mode axes: one item per axis, ``None`` for a
        still one or anything :func:`labkit.motion.as_motion` takes (m or rad).
    kinematics_check : bool
        Solve each destination through the PUMA 560's inverse kinematics and stop on a
        refusal (default True).
    joints : array_like, shape (6,), optional
        The arm's starting joint angles, rad (default ``Puma560().ready``).
    interaction : {"current", "desired", "mean"}
        The image-based law's interaction matrix.
    correct : bool
        The projected-centre correction inside the pose refinement.
    speed_limit : float or (float, float), optional
        The low level's limit on the increments: m/s for the translations (and rad/s
        for the rotations when two are given; else the same number).
    low_level : AlterLowLevel, optional
        The ALTER chain of every axis (default the paper's).
    rng : numpy.random.Generator, optional
        The noise's source.

    Returns
    -------
    PbvsResult

    Raises
    ------
    TypeError
        For an argument of the wrong type.
    ValueError
        For a bad value (poses that are not rigid transforms, a target behind the
        camera, options out of range, noise without ``rng``, an option that does not
        apply to the vision chosen).
    """
    low_level = _low_level(low_level)
    n = _checks.integer("n", n, minimum=1, maximum=N_MAX)
    law = _checks.choice("law", law, ("position", "image"))
    vision = _checks.choice("vision", vision, VISION)
    scene = _scene(start, camera, target, gripper_H_camera, motion, vision, noise_px, grey_noise, exposure, rng)
    servo = Servo(desired, controller, n, T1=low_level.T1, law=law, interaction=interaction, correct=correct,
                  target=scene.target if target_estimate is None else target_estimate,
                  camera=scene.camera if camera_estimate is None else camera_estimate,
                  gripper_H_camera=scene.G_C if hand_eye_estimate is None else hand_eye_estimate)
    if servo.target.n != scene.target.n:
        raise ValueError(f"target_estimate must describe the same {scene.target.n} spots as the target, got "
                         f"{servo.target.n}")
    scene.low_level = low_level
    if scene.exposure > low_level.T1:
        raise ValueError(f"exposure must be at most one tick, T1 = {low_level.T1:g} s, got {scene.exposure:g} s")
    check = _checks.flag("kinematics_check", kinematics_check)
    arm = kinematics.Puma560()
    q0 = arm.ready if joints is None else arm._joints("joints", joints)
    if check:
        arm.check(q0)
    scene.W_G0 = arm.forward(q0)
    scene.W_o0 = scene.W_G0 @ scene.G_C @ scene.start
    ticks = _ticks(duration, low_level.T1)
    J = -(-ticks // n)
    _checks.work("duration", J, MAX_PERIODS, f"periods of T2 = {n * low_level.T1:g} s", "shorten the run")
    u_max = _speed_limit(speed_limit, low_level.T1)
    run = _run(scene, servo, arm if check else None, q0, _lifted(low_level, n), J, u_max)
    return _result(run, scene, servo, low_level, n, ticks, law, vision)


def _scene(start, camera, target, gripper_H_camera, motion, vision, noise_px, grey_noise, exposure, rng) -> _Scene:
    """The true world of a run, checked."""
    camera = Camera.pal() if camera is None else _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    target = DotGrid() if target is None else _checks.instance(
        "target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")
    G_C = geometry.as_transform("gripper_H_camera",
                                DEFAULT_GRIPPER_H_CAMERA if gripper_H_camera is None else gripper_H_camera)
    start = geometry.as_transform("start", start)
    camera.project_object(target.centres(), start)  # the target in front of the camera at the start
    noise_px = _checks.number("noise_px", noise_px, minimum=0.0, unit="px")
    grey_noise = _checks.number("grey_noise", grey_noise, minimum=0.0, unit="grey levels")
    exposure = _checks.number("exposure", exposure, minimum=0.0, maximum=MAX_EXPOSURE, unit="s")
    if vision == "points" and grey_noise > 0:
        raise ValueError("grey_noise applies to vision='images' (rendered images); for projected points give noise_px")
    if vision == "images" and noise_px > 0:
        raise ValueError("noise_px applies to vision='points'; rendered images take grey_noise, in grey levels")
    if (noise_px > 0 or grey_noise > 0) and not isinstance(rng, np.random.Generator):
        raise TypeError(f"noise needs rng, a numpy.random.Generator; got {type(rng).__name__}")
    return _Scene(camera, target, start, G_C, np.eye(4), np.eye(4), _motions(motion), vision, noise_px,
                  grey_noise, exposure, rng)


def _motions(motion) -> list:
    """The object's motion on the six axes: [] for a still object."""
    if motion is None:
        return []
    if not isinstance(motion, (list, tuple)):
        raise TypeError(f"motion must be a sequence of six axis motions (None for a still axis), got "
                        f"{type(motion).__name__}")
    if len(motion) != 6:
        raise ValueError(f"motion must hold six axis motions ({', '.join(AXES)}), got {len(motion)}")
    return [None if m is None else as_motion(m) for m in motion]


def _speed_limit(speed_limit, T1: float):
    """The largest increments per tick, (translation, rotation), or None."""
    if speed_limit is None:
        return None
    if isinstance(speed_limit, (list, tuple)):
        if len(speed_limit) != 2:
            raise ValueError(f"speed_limit must be one number or two (m/s, rad/s), got {len(speed_limit)}")
        v, w = speed_limit
    else:
        v = w = speed_limit
    v = _checks.number("speed_limit", v, minimum=0.0, strict=True, unit="m/s")
    w = _checks.number("speed_limit", w, minimum=0.0, strict=True, unit="rad/s")
    return np.array([v, v, v, w, w, w]) * T1


class _Run:
    """The signals of a run as they are produced, one entry per T2 instant."""

    def __init__(self):
        self.states, self.error, self.measured, self.command, self.applied = [], [], [], [], []
        self.camera, self.object, self.points, self.joints = [], [], [], []
        self.stopped = None


def _run(scene: _Scene, servo: Servo, arm, q, lift, J: int, u_max) -> _Run:
    """The loop, one T2 period per pass (steps 2–5 of the module docstring)."""
    A2, B2 = lift.A2, lift.B2[:, None]
    X = np.zeros((A2.shape[0], 6))  # one column of the low level's state per axis
    Hd_inv = geometry.inverse(servo.desired)
    servo.reset(scene.W_G0)
    run, pending, reference = _Run(), np.zeros(6), servo.desired_points
    X_before, u_before = X, np.zeros(6)  # at rest before the start
    for j in range(J):
        t = j * servo.T2
        W_G, W_C, W_o, C_o = scene.view(X[0], t)
        run.states.append(X)
        run.camera.append(W_C)
        run.object.append(W_o)
        run.error.append(geometry.pose_vector(C_o @ Hd_inv))
        run.measured.append(pending)
        u = servo.step(pending)
        applied = u if u_max is None else np.clip(u, -u_max, u_max)
        run.command.append(u)
        if arm is not None:
            try:
                q = arm.inverse(kinematics._axes_pose(scene.W_G0, X[2] + servo.n * applied), q)
            except kinematics.KinematicsRefused as refused:
                run.stopped = f"the arm refused the correction at t = {t:.3f} s: {refused.reason}"
                applied = np.zeros(6)
            run.joints.append(q)
        run.applied.append(applied)
        if run.stopped:
            run.points.append(np.full((scene.target.n, 2), np.nan))
            break
        points = _grab(scene, C_o, _exposure_twist(scene, lift, X_before, u_before, C_o, t), reference)
        run.points.append(points)
        if np.isfinite(points).all(axis=1).sum() < 4:
            run.stopped = f"the target left the camera's view at t = {t:.3f} s"
            break
        reference = points
        try:
            pending = servo.error(points, W_G)
        except ValueError as exc:  # the spots in view give no pose (on a line): the loop is blind
            run.stopped = f"no pose from the spots in view at t = {t:.3f} s: {exc}"
            break
        X_before, u_before = X, applied
        X = A2 @ X + B2 * applied
    return run


def _exposure_twist(scene: _Scene, lift, X_before: np.ndarray, u_before: np.ndarray, C_o: np.ndarray, t: float):
    """The constant twist of the camera relative to the object, in its frame, that takes
    the relative pose at the exposure's start to the one at the grab (to first order
    in the rotation over the exposure): the blur's mean motion, exactly from the arm's
    path."""
    if scene.exposure == 0:
        return None
    n = lift.L.shape[0]
    # The last tick of the previous period: its state and increment, then the axes'
    # positions ``exposure`` before its end (the exposure is at most one tick).
    X_tick = np.einsum("nm,ma->na", lift.L[n - 1], X_before) + lift.M[n - 1][:, None] * u_before
    x = _within_ticks(scene.low_level, X_tick.T, u_before, (scene.low_level.T1 - scene.exposure,))[:, 0]
    C_o_before = scene.view(x, t - scene.exposure)[3]
    # A camera moving at twist ξ sees ᶜH_o(t + τ) = exp(-ξτ)·ᶜH_o(t).
    return -geometry.pose_vector(C_o @ geometry._inverse(C_o_before)) / scene.exposure


def _grab(scene: _Scene, C_o: np.ndarray, twist, reference: np.ndarray) -> np.ndarray:
    """The spots' image points of one grab, px, NaN for those out of the image or not found."""
    camera, target = scene.camera, scene.target
    if scene.vision == "images":
        return _grab_image(scene, C_o, twist, reference)
    uv = camera.project_object(target.centres(), C_o)
    if twist is not None:
        uv = uv + exposure_shift(camera, target, C_o, twist, scene.exposure)
    if scene.noise_px > 0:
        uv = uv + scene.rng.normal(0.0, scene.noise_px, uv.shape)
    width, height = camera.size
    outside = (uv[:, 0] < 0) | (uv[:, 0] > width - 1) | (uv[:, 1] < 0) | (uv[:, 1] > height - 1)
    uv[outside] = np.nan
    return uv


def _grab_image(scene: _Scene, C_o: np.ndarray, twist, reference: np.ndarray) -> np.ndarray:
    from labkit.vision import GridNotFound, TargetNotFound, detect_grid, detect_target, render

    camera, target = scene.camera, scene.target
    try:
        frame = render(camera, target, C_o, rng=scene.rng, noise=scene.grey_noise, velocity=twist,
                       exposure=scene.exposure if twist is not None else 0.0)
    except ValueError:  # a spot behind the camera or edge-on: nothing to see
        return np.full((target.n, 2), np.nan)
    try:
        if isinstance(target, DotGrid):
            return detect_grid(frame.image, (target.rows, target.cols), reference=reference)
        return detect_target(frame.image, target)
    except (GridNotFound, TargetNotFound):
        return np.full((target.n, 2), np.nan)


def _result(run: _Run, scene: _Scene, servo: Servo, low_level: AlterLowLevel, n: int, ticks: int,
            law: str, vision: str) -> PbvsResult:
    J = len(run.states)
    X2 = np.array(run.states)  # (J, N, 6)
    applied = np.array(run.applied)
    lift = _lifted(low_level, n)
    ticks = min(ticks, J * n)
    traces = [_tick_states(lift, low_level, X2[:, :, i], applied[:, i], ticks) for i in range(6)]
    t1 = traces[0][0]
    axes1 = np.stack([X1[:, 0] for _, X1, _ in traces], axis=1)
    destination1 = np.stack([X1[:, 2] + u1 for _, X1, u1 in traces], axis=1)
    increment1 = np.stack([u1 for _, _, u1 in traces], axis=1)
    return PbvsResult(
        n=n, T1=low_level.T1, T2=n * low_level.T1, law=law, vision=vision,
        t=np.arange(J) * n * low_level.T1, error=np.array(run.error), measured=np.array(run.measured),
        command=np.array(run.command), applied=applied, axes=X2[:, 0, :].copy(),
        camera=np.array(run.camera), object=np.array(run.object), points=np.array(run.points),
        joints=np.array(run.joints) if run.joints else None,
        t1=t1, axes1=axes1, destination1=destination1, increment1=increment1,
        states1=np.stack([X1 for _, X1, _ in traces], axis=2), low_level=low_level,
        desired=servo.desired, world_H_gripper0=scene.W_G0, gripper_H_camera=scene.G_C, stopped=run.stopped,
    )
