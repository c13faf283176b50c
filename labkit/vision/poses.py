"""Poses of a target in front of the camera, as 4×4 transforms ᶜH_o.

Helpers to place a planar target: at a distance, tilted, rotated in its plane, moved
across the image; and the motion of the camera over an exposure. Rotations come from
``scipy.spatial.transform.Rotation``, the twist exponential from ``scipy.linalg.expm``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from labkit._checks import number

__all__ = ["target_pose", "random_target_pose", "twist_motion", "tilt_of"]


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
    """
    distance = number("distance", distance, minimum=0.0, strict=True, unit="m")
    tilt = number("tilt", tilt, unit="rad")
    tilt_axis = number("tilt_axis", tilt_axis, unit="rad")
    roll = number("roll", roll, unit="rad")
    if np.shape(offset) != (2,):
        raise ValueError(f"offset must be (x, y), m, got {offset!r}")
    offset = (number("offset[0]", offset[0], unit="m"), number("offset[1]", offset[1], unit="m"))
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
        Largest lateral offset of the origin along ``x`` and ``y``, m.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        Object-to-camera transform, as :func:`target_pose` gives.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    max_tilt = number("max_tilt", max_tilt, minimum=0.0, unit="rad")
    max_offset = number("max_offset", max_offset, minimum=0.0, unit="m")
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
    """
    H = np.asarray(cam_H_obj, dtype=float)
    if H.shape != (4, 4) or not np.isfinite(H).all():
        raise ValueError(f"cam_H_obj must be a finite 4x4 transform, got shape {H.shape}")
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
    """
    xi = np.asarray(velocity, dtype=float)
    if xi.shape != (6,):
        raise ValueError(f"velocity must be a 6-vector (vx, vy, vz, wx, wy, wz), got shape {xi.shape}")
    if not np.isfinite(xi).all():
        raise ValueError(f"velocity must be finite, got {xi.tolist()}")
    dt = number("dt", dt, unit="s")
    w = xi[3:]
    X = np.zeros((4, 4))
    X[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    X[:3, 3] = xi[:3]
    return expm(-dt * X) @ np.asarray(cam_H_obj, dtype=float)
