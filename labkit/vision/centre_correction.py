"""The projected-centre bias: the centroid of a projected circle is not the projection
of its centre.

Under perspective a circle that is not parallel to the image plane projects to an
ellipse (to a slightly different oval with lens distortion) whose centroid is not the
image of the circle's centre: the half of the circle nearer the camera is magnified
more, so the centroid moves towards it [Heikkilä & Silvén, "A four-step camera
calibration procedure with implicit image correction", CVPR 1997]. The bias grows with
the square of the spot's image size and with the tilt; it is systematic, so it biases a
pose computed from centroids.

Given an estimate of the pose, the bias is computed here exactly for the camera model:
each spot's edge is projected (with distortion), and the centroid of the resulting
polygon is compared with the projected centre. Subtracting it from the measured
centroids gives estimates of the projected centres.
"""

from __future__ import annotations

import numpy as np

from labkit import _checks
from labkit.vision.camera import Camera, _as_points, _as_pose
from labkit.vision.target import DotTarget

__all__ = ["projected_centre_bias", "projected_spot_centroids", "correct_centroids"]

# Edge points per spot; the polygon's centroid converges as 1/n², and 256 points put it
# within 1e-5 px of the oval's for spots of a few tens of pixels.
_EDGE_SAMPLES = 256


def _scene(camera, target) -> None:
    _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")


def projected_spot_centroids(camera: Camera, target: DotTarget, cam_H_obj) -> np.ndarray:
    """Area centroids of the spots' images (what an ideal centroid detector measures).

    Parameters
    ----------
    camera : Camera
        The camera.
    target : DotTarget
        The target seen.
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        px, in the target's order.

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, or ``cam_H_obj`` holds other than
        real numbers.
    ValueError
        If ``cam_H_obj`` is not a finite 4x4 transform, a spot is not wholly in front
        of the camera, or a spot is seen edge-on (its image has no area).
    """
    _scene(camera, target)
    return _projected_spot_centroids(camera, target, _as_pose(cam_H_obj, "cam_H_obj"))


def _projected_spot_centroids(camera: Camera, target: DotTarget, H: np.ndarray) -> np.ndarray:
    ring = target.boundaries(_EDGE_SAMPLES)
    P = ring.reshape(-1, 3) @ H[:3, :3].T + H[:3, 3]
    if not (P[:, 2] > 0).all():
        raise ValueError("the target is not wholly in front of the camera at cam_H_obj")
    uv = camera.project_object(ring.reshape(-1, 3), H).reshape(target.n, _EDGE_SAMPLES, 2)
    x, y = uv[..., 0], uv[..., 1]
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    with np.errstate(all="ignore"):
        cross = x * yn - xn * y
        area = cross.sum(axis=1) / 2
        cx = ((x + xn) * cross).sum(axis=1) / (6 * area)
        cy = ((y + yn) * cross).sum(axis=1) / (6 * area)
    out = np.stack([cx, cy], axis=1)
    if not np.isfinite(out).all():
        raise ValueError("a spot is seen edge-on at cam_H_obj: its image has no area, and no centroid")
    return out


def projected_centre_bias(camera: Camera, target: DotTarget, cam_H_obj) -> np.ndarray:
    """Centroid of each spot's image minus the projection of its centre.

    Parameters
    ----------
    camera : Camera
        The camera.
    target : DotTarget
        The target seen.
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o, true or estimated.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        The bias, px, in the target's order.

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, or ``cam_H_obj`` holds other than
        real numbers.
    ValueError
        If ``cam_H_obj`` is not a finite 4x4 transform, a spot is not wholly in front
        of the camera, or a spot is seen edge-on (its image has no area).
    """
    _scene(camera, target)
    H = _as_pose(cam_H_obj, "cam_H_obj")
    return _projected_spot_centroids(camera, target, H) - camera.project_object(target.centres(), H)


def correct_centroids(centroids, camera: Camera, target: DotTarget, cam_H_obj) -> np.ndarray:
    """Estimates of the projected spot centres from measured centroids.

    Parameters
    ----------
    centroids : array_like, shape (n, 2)
        Measured centroids in the target's order (as :func:`~labkit.vision.detect_grid`
        returns them, matched to the pose's spot numbering), px.
    camera : Camera
        The camera.
    target : DotTarget
        The target seen.
    cam_H_obj : array_like, shape (4, 4)
        A pose estimate, e.g. from ``cv2.solvePnP`` on the uncorrected centroids; the
        bias changes slowly with the pose, so a rough estimate is enough (one
        solve–correct–solve round is the usual practice).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Corrected points, px.

    Raises
    ------
    TypeError
        If ``camera`` or ``target`` is not labkit's, or ``centroids`` or ``cam_H_obj``
        holds other than real numbers.
    ValueError
        If ``centroids`` is not a finite (n, 2) array with one row per spot, or as
        :func:`projected_centre_bias`.
    """
    _scene(camera, target)
    c = _as_points(centroids, 2, "centroids")
    if c.shape[0] != target.n:
        raise ValueError(f"centroids has {c.shape[0]} rows, the target has {target.n} spots")
    return c - projected_centre_bias(camera, target, cam_H_obj)
