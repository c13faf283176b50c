"""Poses of a target in front of the camera, as 4×4 transforms ᶜH_o.

Helpers to place a planar target: at a distance, tilted, rotated in its plane, moved
across the image; and the motion of the camera over an exposure. Rotations come from
``scipy.spatial.transform.Rotation``, the twist exponential from ``scipy.linalg.expm``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from labkit import _checks
from labkit._checks import number
from labkit.vision.camera import _as_pose

__all__ = ["target_pose", "random_target_pose", "twist_motion", "tilt_of", "MAX_DISTANCE"]

#: Largest distance or lateral offset of a target, m: a kilometre, where a 10 cm
#: template is under a pixel wide. Keeps every pose and its random draws in range.
MAX_DISTANCE = 1e3


def _length(name: str, value, minimum: float, strict: bool = False) -> float:
    return number(name, value, minimum=minimum, strict=strict, maximum=MAX_DISTANCE, unit="m")


def _angle(name: str, value, minimum: float | None = None) -> float:
    # Angles beyond a million turns say nothing more and lose float precision.
    return number(name, value, minimum=-1e6 if minimum is None else minimum, maximum=1e6, unit="rad")


def target_pose(distance: float, tilt: float = 0.0, tilt_axis: float = 0.0, roll: float = 0.0,
                offset=(0.0, 0.0)) -> np.ndarray:
    """The pose ᶜH_o of a planar target facing the camera.

    Parameters
    ----------
    distance : float
        Depth of the target's origin, m (> 0).
    tilt : float
        Angle between the target's normal and the optical axis, rad.
    tilt_axis : float
        Direction, in the image plane, of the axis the target is tilted about, rad
        (0: about the camera ``x`` axis).
    roll : float
        In-plane rotation of the target about its own normal, rad.
    offset : (float, float)
        Lateral position ``(x, y)`` of the target's origin in the camera frame, m.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        Object-to-camera transform.

    Raises
    ------
    TypeError
        If an argument is not a real number (``offset``: not two of them).
    ValueError
        If one is not finite, ``distance`` is not in (0, ``MAX_DISTANCE``], an offset
        is beyond ``±MAX_DISTANCE``, an angle beyond ±1e6 rad, or ``offset`` is not
        of shape (2,).
    """
    distance = _length("distance", distance, minimum=0.0, strict=True)
    tilt = _angle("tilt", tilt)
    tilt_axis = _angle("tilt_axis", tilt_axis)
    roll = _angle("roll", roll)
    off = _checks.real_values("offset", offset, unit="m", allow_nan=True, allow_inf=True)
    if off.shape != (2,):
        raise ValueError(f"offset must be (x, y), m, got shape {off.shape}")
    offset = (_length("offset[0]", off[0], minimum=-MAX_DISTANCE), _length("offset[1]", off[1], minimum=-MAX_DISTANCE))
    axis = np.array([np.cos(tilt_axis), np.sin(tilt_axis), 0.0])
    R = Rotation.from_rotvec(tilt * axis) * Rotation.from_rotvec([0.0, 0.0, roll])
    H = np.eye(4)
    H[:3, :3] = R.as_matrix()
    H[:3, 3] = [offset[0], offset[1], distance]
    return H


def random_target_pose(rng: np.random.Generator, distance: float, max_tilt: float,
                       max_offset: float = 0.0) -> np.ndarray:
    """A random facing pose: tilt uniform in [0, max_tilt], any tilt axis and roll.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness.
    distance : float
        Depth of the target's origin, m.
    max_tilt : float
        Largest tilt, rad.
    max_offset : float
        Largest lateral offset of the origin along ``x`` and ``y``, m, at most
        :data:`MAX_DISTANCE`.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        Object-to-camera transform, as :func:`target_pose` gives.

    Raises
    ------
    TypeError
        If ``rng`` is not a numpy Generator or a number is not a real number.
    ValueError
        If a number is not finite or out of range (see :func:`target_pose`), or
        ``max_tilt`` or ``max_offset`` is negative.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    distance = _length("distance", distance, minimum=0.0, strict=True)
    max_tilt = _angle("max_tilt", max_tilt, minimum=0.0)
    max_offset = _length("max_offset", max_offset, minimum=0.0)
    tilt = rng.uniform(0, max_tilt)
    axis, roll = rng.uniform(0, 2 * np.pi, size=2)
    off = rng.uniform(-max_offset, max_offset, size=2)
    return target_pose(distance, tilt, axis, roll, off)


def tilt_of(cam_H_obj) -> float:
    """Angle between the target's normal and the optical axis.

    Parameters
    ----------
    cam_H_obj : array_like, shape (4, 4)
        Pose of the target in the camera frame.

    Returns
    -------
    float
        The tilt, rad, in [0, π]: ``arccos`` of the rotation's ``(2, 2)`` entry.

    Raises
    ------
    TypeError
        If an entry is not a real number.
    ValueError
        If ``cam_H_obj`` is not a finite 4x4 transform with last row ``[0, 0, 0, 1]``.
    """
    H = _as_pose(cam_H_obj, "cam_H_obj")
    return float(np.arccos(np.clip(H[2, 2], -1.0, 1.0)))


def twist_motion(cam_H_obj, velocity, dt: float) -> np.ndarray:
    """Where a still object appears after the camera moved for ``dt`` at ``velocity``.

    Parameters
    ----------
    cam_H_obj : array_like, shape (4, 4)
        Pose of the object in the camera frame at time 0.
    velocity : array_like, shape (6,)
        Camera twist ``(vx, vy, vz, wx, wy, wz)`` in its own frame, m/s and rad/s,
        constant over ``dt``.
    dt : float
        Time, s (negative for the past).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ᶜH_o at time ``dt``: the camera's motion ``exp(dt·ξ)`` undone on the object.

    Raises
    ------
    TypeError
        If an argument holds other than real numbers.
    ValueError
        If ``cam_H_obj`` is not a finite 4x4 transform, ``velocity`` not a finite
        6-vector, ``dt`` not finite, or the motion over ``dt`` leaves float range.
    """
    H = _as_pose(cam_H_obj, "cam_H_obj")
    xi = _checks.real_values("velocity", velocity, unit="m/s and rad/s", allow_nan=True, allow_inf=True)
    if xi.shape != (6,):
        raise ValueError(f"velocity must be a 6-vector (vx, vy, vz, wx, wy, wz), got shape {xi.shape}")
    if not np.isfinite(xi).all():
        raise ValueError(f"velocity must be finite, got {xi.tolist()}")
    dt = number("dt", dt, unit="s")
    w = xi[3:]
    X = np.zeros((4, 4))
    X[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    X[:3, 3] = xi[:3]
    with np.errstate(all="ignore"):
        A = -dt * X
        out = expm(A) @ H if np.isfinite(A).all() else A
    if not np.isfinite(out).all():
        raise ValueError(f"the camera's motion over dt = {dt!r} s at velocity {xi.tolist()} is too large "
                         "for float64")
    return out
