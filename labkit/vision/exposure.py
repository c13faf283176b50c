"""The camera's motion during the exposure, and how knowing the exposure time undoes it.

The paper leaves the effect of the camera's velocity on the measured centres to future
work (§3.4). While the shutter is open for ``T_e`` seconds, a spot moving across the
image at ``v`` px/s is smeared into a streak; the intensity-weighted centroid of the
streak is the time average of the spot's centroid over the exposure, because the image
is the time average of the scene and the centroid is linear in the image. For a
constant image velocity that average is the position at *mid*-exposure, so against the
frame's time stamp (the end of the exposure, :mod:`labkit.vision.render`) the centroid
lags by

    deviation = -v · T_e / 2,

and adding ``v · T_e / 2`` back compensates it. What remains is second order: the image
velocity's change over the exposure (perspective, rotation), which
:func:`exposure_shift` computes exactly for a known camera motion.
"""

from __future__ import annotations

import numpy as np

from labkit import _checks
from labkit._checks import number
from labkit.vision.camera import Camera, _as_points, _as_pose
from labkit.vision.centre_correction import _projected_spot_centroids, _scene
from labkit.vision.poses import twist_motion
from labkit.vision.target import DotTarget

__all__ = ["image_velocity", "exposure_shift", "compensate_exposure", "MAX_EXPOSURE_SAMPLES", "MAX_EXPOSURE"]

#: Most instants :func:`exposure_shift` averages over (64 by default): each projects
#: every spot's edge (256 points a spot).
MAX_EXPOSURE_SAMPLES = 10_000
#: Longest exposure, s (as :data:`labkit.vision.render.MAX_EXPOSURE`).
MAX_EXPOSURE = 60.0


def image_velocity(camera: Camera, target: DotTarget, cam_H_obj, velocity, dt: float = 1e-4) -> np.ndarray:
    """Velocity of each spot centre's image for a camera moving at ``velocity``.

    Parameters
    ----------
    camera : Camera
        The camera.
    target : DotTarget
        The target seen.
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o now.
    velocity : array_like, shape (6,)
        Camera twist ``(vx, vy, vz, wx, wy, wz)`` in its own frame, m/s and rad/s.
    dt : float
        Step of the central difference, s, in (0, 1].

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        px/s.

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, or an argument holds other than
        real numbers.
    ValueError
        If the pose or the velocity is not valid (:func:`labkit.vision.twist_motion`),
        ``dt`` is out of range, or a spot leaves the front of the camera.
    """
    _scene(camera, target)
    c = target.centres()
    dt = number("dt", dt, minimum=0.0, strict=True, maximum=1.0, unit="s")
    ahead = camera.project_object(c, twist_motion(cam_H_obj, velocity, dt))
    behind = camera.project_object(c, twist_motion(cam_H_obj, velocity, -dt))
    with np.errstate(all="ignore"):
        v = (ahead - behind) / (2 * dt)
    if not np.isfinite(v).all():
        raise ValueError(f"the image velocity is not finite for dt = {dt!r} s")
    return v


def exposure_shift(camera: Camera, target: DotTarget, cam_H_obj, velocity, exposure: float,
                   samples: int = 64) -> np.ndarray:
    """How far the camera's motion moves each spot's centroid, exactly.

    The mean, over the exposure ``[-exposure, 0]``, of each spot's image centroid,
    minus its centroid at the time stamp 0.

    Parameters
    ----------
    camera : Camera
        The camera.
    target : DotTarget
        The target seen.
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o at the time stamp (end of the exposure).
    velocity : array_like, shape (6,)
        Camera twist in its own frame, m/s and rad/s, constant during the exposure.
    exposure : float
        Exposure time, s, 0 to :data:`MAX_EXPOSURE`.
    samples : int
        Instants averaged over the exposure (midpoint rule), 1 to
        :data:`MAX_EXPOSURE_SAMPLES`.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        px; subtract it from measured centroids to undo the motion.

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, ``samples`` is not an integer, or
        an argument holds other than real numbers.
    ValueError
        If the pose or the velocity is not valid (:func:`labkit.vision.twist_motion`),
        ``exposure`` or ``samples`` is out of range, or a spot is not wholly in front
        of the camera (or seen edge-on) during the exposure.
    """
    _scene(camera, target)
    H = _as_pose(cam_H_obj, "cam_H_obj")
    exposure = number("exposure", exposure, minimum=0.0, maximum=MAX_EXPOSURE, unit="s")
    samples = _checks.integer("samples", samples, minimum=1, maximum=MAX_EXPOSURE_SAMPLES)
    twist_motion(H, velocity, 0.0)  # the velocity, checked even when the exposure is 0
    now = _projected_spot_centroids(camera, target, H)
    if exposure == 0:
        return np.zeros_like(now)
    taus = -exposure * (np.arange(samples) + 0.5) / samples
    mean = np.mean([_projected_spot_centroids(camera, target, twist_motion(H, velocity, t))
                    for t in taus], axis=0)
    return mean - now


def compensate_exposure(centroids, image_velocity, exposure: float) -> np.ndarray:
    """First-order compensation: centroids moved forward by half the exposure.

    Parameters
    ----------
    centroids : array_like, shape (n, 2)
        Measured centroids, px.
    image_velocity : array_like, shape (n, 2) or (2,)
        Image velocity of the spots, px/s: from the tracker (the difference of two
        frames over their period) or from a known camera motion (:func:`image_velocity`).
    exposure : float
        Exposure time, s, 0 to :data:`MAX_EXPOSURE`.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Estimates of the centroids at the frame's time stamp, px.

    Raises
    ------
    TypeError
        If an argument holds other than real numbers.
    ValueError
        If ``centroids`` is not a finite (n, 2) array, ``image_velocity`` not finite
        of shape (2,) or (n, 2), ``exposure`` out of range, or the result overflows.
    """
    c = _as_points(centroids, 2, "centroids")
    v = _checks.real_values("image_velocity", image_velocity, unit="px/s", allow_nan=True, allow_inf=True)
    if v.shape not in ((2,), c.shape):
        raise ValueError(f"image_velocity must have shape (2,) or {c.shape}, got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("image_velocity must be finite")
    exposure = number("exposure", exposure, minimum=0.0, maximum=MAX_EXPOSURE, unit="s")
    with np.errstate(all="ignore"):
        out = c + v * (exposure / 2)
    if not np.isfinite(out).all():
        raise ValueError("the compensated centroids are not finite: image_velocity too large for float64")
    return out
