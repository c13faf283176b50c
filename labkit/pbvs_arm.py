"""The 6-DOF loop of Fig. 5 run tick by tick on an arm: the model, the emulator or the robot.

:func:`run` is :func:`labkit.pbvs.simulate`'s loop with the low level replaced by an
arm of :mod:`labkit.alter.arm` (:class:`~labkit.alter.arm.ModelArm`, or
:class:`~labkit.alter.driver.AlterDriver` to the emulator, with the PUMA 560's
kinematics behind it, or to the robot): every T2 = n·T1 the vision measures the
target from the gripper's pose the arm acknowledged, the six coordinates reach the
controllers one T2 later, and their increments are sent every tick of the next T2
through the arm, which limits them before anything moves and stops safely on a fault
or a refusal (the reason is the run's ``stop_reason``).

The camera here is emulated from the acknowledged pose, as :func:`labkit.pbvs.simulate`
grabs (projected spot centres, or rendered images): the run's data say
``source = "emulator"`` or ``"simulation"`` (the arm's ``source``), never robot data,
even on a robot, until a real camera takes the renderer's place. On the model arm and
with limits that do not bind, the positions are those of :func:`labkit.pbvs.simulate`
at the ticks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labkit import _checks, geometry, kinematics, params
from labkit.alter.arm import ArmBase
from labkit.pbvs import MAX_PERIODS, VISION, _grab, _scene
from labkit.servo import N_MAX, Servo

__all__ = ["ArmRun", "run"]


@dataclass(frozen=True)
class ArmRun:
    """What a 6-DOF run on an arm did, per T2 instant and per T1 cycle.

    Attributes
    ----------
    n : int
        ``T2/T1``.
    T1, T2 : float
        The periods, s.
    t : ndarray, shape (J,)
        The grabs' times from the start, s.
    error : ndarray, shape (J, 6)
        The relative pose's error at each grab, from the acknowledged pose: the pose
        vector of ᶜH_o·H_d⁻¹, m then rad.
    measured : ndarray, shape (J, 6)
        What the controllers were given at each grab (zeros at the first).
    t1 : ndarray, shape (K,)
        The cycles' times from the start, s.
    position : ndarray, shape (K, 6)
        The axes' acknowledged positions after each cycle, from the start, m and rad.
    asked, sent : ndarray, shape (K, 6)
        The increments the controllers asked for and the ones the limits let through.
    flags : ndarray, shape (K,)
        The cycles' flags (:mod:`labkit.alter.limits`).
    counters : dict
        The arm's counters.
    stop_reason : str or None
        Why the arm stopped before the end (a limit, a refusal, a fault), or None.
    source : str
        The arm's: ``"simulation"`` (the model) or ``"emulator"``; the camera is
        emulated in either case.
    """

    n: int
    T1: float
    T2: float
    t: np.ndarray
    error: np.ndarray
    measured: np.ndarray
    t1: np.ndarray
    position: np.ndarray
    asked: np.ndarray
    sent: np.ndarray
    flags: np.ndarray
    counters: dict
    stop_reason: str | None
    source: str


def run(arm, start, desired, controller, n: int = params.N_EXPERIMENT, cycles: int = 500, *,
        law: str = "position", vision: str = "points", camera=None, target=None, gripper_H_camera=None,
        camera_estimate=None, target_estimate=None, hand_eye_estimate=None, noise_px: float = 0.0,
        world_H_gripper0=None, rng: np.random.Generator | None = None, progress=None) -> ArmRun:
    """Run the 6-DOF loop on ``arm`` for ``cycles`` T1 ticks, from start to stop.

    Parameters
    ----------
    arm : labkit.alter.arm.ArmBase
        Not running: the loop starts it and, on every way out, stops it.
    start, desired : array_like, shape (4, 4)
        The starting relative pose ᶜH_o and the desired one, m.
    controller : Controller, float, or a sequence of six
        As :func:`labkit.pbvs.simulate`.
    n : int
        ``T2/T1``, 1 to 9.
    cycles : int
        T1 ticks to run, at most ``n`` × :data:`labkit.pbvs.MAX_PERIODS`.
    law, vision, camera, target, gripper_H_camera : optional
        As :func:`labkit.pbvs.simulate`.
    camera_estimate, target_estimate, hand_eye_estimate : optional
        As :func:`labkit.pbvs.simulate`.
    noise_px : float
        The centroids' noise, px (``vision="points"``; needs ``rng``).
    world_H_gripper0 : array_like, shape (4, 4), optional
        ᵂH_G at the start, m (default the PUMA 560's at its ready joints, where the
        emulator's arm starts).
    rng : numpy.random.Generator, optional
        The noise's source.
    progress : callable, optional
        Called as ``progress(done, cycles)`` after each T2 period.

    Returns
    -------
    ArmRun

    Raises
    ------
    TypeError, ValueError
        For arguments of the wrong type or value, or an arm already running.
    labkit.alter.arm.AlterFault
        If the arm faults: it is stopped first.
    """
    _checks.instance("arm", arm, ArmBase, "an arm of labkit.alter.arm (ModelArm, AlterDriver)")
    if arm.running:
        raise ValueError("arm is running: the loop starts and stops it itself")
    n = _checks.integer("n", n, minimum=1, maximum=N_MAX)
    cycles = _checks.integer("cycles", cycles, minimum=1, maximum=n * MAX_PERIODS)
    vision = _checks.choice("vision", vision, VISION)
    scene = _scene(start, camera, target, gripper_H_camera, None, vision, noise_px, 0.0, 0.0, rng)
    servo = Servo(desired, controller, n, T1=arm.T1, law=law,
                  target=scene.target if target_estimate is None else target_estimate,
                  camera=scene.camera if camera_estimate is None else camera_estimate,
                  gripper_H_camera=scene.G_C if hand_eye_estimate is None else hand_eye_estimate)
    if world_H_gripper0 is None:
        world_H_gripper0 = kinematics.Puma560().forward(kinematics.Puma560().ready)
    scene.W_G0 = geometry.as_transform("world_H_gripper0", world_H_gripper0)
    scene.W_o0 = scene.W_G0 @ scene.G_C @ scene.start
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable, got {type(progress).__name__}")
    return _loop(arm, scene, servo, cycles, progress)


def _loop(arm: ArmBase, scene, servo: Servo, cycles: int, progress) -> ArmRun:
    """Start the arm, run the periods, stop it on every way out."""
    n = servo.n
    Hd_inv = geometry.inverse(servo.desired)
    mine: list = []
    grabs = {"t": [], "error": [], "measured": []}
    servo.reset(scene.W_G0)
    try:
        arm.start()  # inside: an interrupt taken as START completes still stops the arm
        arm.observers.append(mine.append)
        pending, reference, u = np.zeros(6), servo.desired_points, np.zeros(6)
        offsets = np.zeros(6)
        for k in range(cycles):
            if k % n == 0:
                W_G, _, _, C_o = scene.view(offsets, k * arm.T1)
                grabs["t"].append(k * arm.T1)
                grabs["error"].append(geometry.pose_vector(C_o @ Hd_inv))
                grabs["measured"].append(pending)
                u = servo.step(pending)
                points = _grab(scene, C_o, None, reference)
                if np.isfinite(points).all(axis=1).sum() >= 4:
                    try:
                        reference, pending = points, servo.error(points, W_G)
                    except ValueError:  # the spots in view give no pose (on a line): none new
                        pass
                if progress is not None and k:
                    progress(k, cycles)
            cycle = arm.step(u, (k % n + n) * arm.T1)
            offsets = cycle.position - arm.start_position
        if progress is not None:
            progress(cycles, cycles)
        reason = arm.limiter.reason
    finally:
        try:
            arm.stop()
        finally:
            arm.observers[:] = [o for o in arm.observers if o is not mine.append]
    ran = mine[:cycles]
    t = np.array([c.t for c in ran])
    return ArmRun(n=n, T1=arm.T1, T2=n * arm.T1, t=np.array(grabs["t"]), error=np.array(grabs["error"]),
                  measured=np.array(grabs["measured"]), t1=t - t[0],
                  position=np.array([c.position for c in ran]) - arm.start_position,
                  asked=np.array([c.requested for c in ran]), sent=np.array([c.sent for c in ran]),
                  flags=np.array([c.flags for c in ran]), counters=dict(arm.counters), stop_reason=reason,
                  source=arm.source)
