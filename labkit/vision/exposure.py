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

from labkit._checks import number
from labkit.vision.camera import Camera, _as_points
from labkit.vision.centre_correction import projected_spot_centroids
from labkit.vision.poses import twist_motion
from labkit.vision.target import DotGrid

__all__ = ["image_velocity", "exposure_shift", "compensate_exposure"]


def image_velocity(camera: Camera, target: DotGrid, cam_H_obj, velocity, dt: float = 1e-4) -> np.ndarray:
    """Velocity of each spot centre's image for a camera moving at ``velocity``.

    Parameters
    ----------
    camera : Camera
    target : DotGrid
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o now.
    velocity : array_like, shape (6,)
        Camera twist ``(vx, vy, vz, wx, wy, wz)`` in its own frame, m/s and rad/s.
    dt : float
        Step of the central difference, s.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        px/s.
    """
    c = target.centres()
    dt = number("dt", dt, minimum=0.0, strict=True, unit="s")
    ahead = camera.project_object(c, twist_motion(cam_H_obj, velocity, dt))
    behind = camera.project_object(c, twist_motion(cam_H_obj, velocity, -dt))
    return (ahead - behind) / (2 * dt)


def exposure_shift(camera: Camera, target: DotGrid, cam_H_obj, velocity, exposure: float,
                   samples: int = 64) -> np.ndarray:
    """How far the camera's motion moves each spot's centroid, exactly.

    The mean, over the exposure ``[-exposure, 0]``, of each spot's image centroid,
    minus its centroid at the time stamp 0.

    Parameters
    ----------
    camera : Camera
    target : DotGrid
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o at the time stamp (end of the exposure).
    velocity : array_like, shape (6,)
        Camera twist in its own frame, m/s and rad/s, constant during the exposure.
    exposure : float
        Exposure time, s.
    samples : int
        Instants averaged over the exposure (midpoint rule).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        px; subtract it from measured centroids to undo the motion.
    """
    exposure = number("exposure", exposure, minimum=0.0, unit="s")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    now = projected_spot_centroids(camera, target, cam_H_obj)
    if exposure == 0:
        return np.zeros_like(now)
    taus = -exposure * (np.arange(samples) + 0.5) / samples
    mean = np.mean([projected_spot_centroids(camera, target, twist_motion(cam_H_obj, velocity, t))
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
        Exposure time, s.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Estimates of the centroids at the frame's time stamp, px.
    """
    c = _as_points(centroids, 2, "centroids")
    v = np.asarray(image_velocity, dtype=float)
    if v.shape not in ((2,), c.shape):
        raise ValueError(f"image_velocity must have shape (2,) or {c.shape}, got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("image_velocity must be finite")
    exposure = number("exposure", exposure, minimum=0.0, unit="s")
    return c + v * (exposure / 2)
