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

from labkit.vision.camera import Camera, _as_points, _as_pose
from labkit.vision.target import DotGrid

__all__ = ["projected_centre_bias", "projected_spot_centroids", "correct_centroids"]

# Edge points per spot; the polygon's centroid converges as 1/n², and 256 points put it
# within 1e-5 px of the oval's for spots of a few tens of pixels.
_EDGE_SAMPLES = 256


def projected_spot_centroids(camera: Camera, target: DotGrid, cam_H_obj) -> np.ndarray:
    """Area centroids of the spots' images (what an ideal centroid detector measures).

    Parameters
    ----------
    camera : Camera
    target : DotGrid
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        px, in the target's order.
    """
    H = _as_pose(cam_H_obj, "cam_H_obj")
    ring = target.boundaries(_EDGE_SAMPLES)
    uv = camera.project_object(ring.reshape(-1, 3), H).reshape(target.n, _EDGE_SAMPLES, 2)
    x, y = uv[..., 0], uv[..., 1]
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    area = cross.sum(axis=1) / 2
    cx = ((x + xn) * cross).sum(axis=1) / (6 * area)
    cy = ((y + yn) * cross).sum(axis=1) / (6 * area)
    return np.stack([cx, cy], axis=1)


def projected_centre_bias(camera: Camera, target: DotGrid, cam_H_obj) -> np.ndarray:
    """Centroid of each spot's image minus the projection of its centre.

    Parameters
    ----------
    camera : Camera
    target : DotGrid
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o, true or estimated.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        The bias, px, in the target's order.
    """
    H = _as_pose(cam_H_obj, "cam_H_obj")
    return projected_spot_centroids(camera, target, H) - camera.project_object(target.centres(), H)


def correct_centroids(centroids, camera: Camera, target: DotGrid, cam_H_obj) -> np.ndarray:
    """Estimates of the projected spot centres from measured centroids.

    Parameters
    ----------
    centroids : array_like, shape (n, 2)
        Measured centroids in the target's order (as :func:`~labkit.vision.detect_grid`
        returns them, matched to the pose's spot numbering), px.
    camera : Camera
    target : DotGrid
    cam_H_obj : array_like, shape (4, 4)
        A pose estimate, e.g. from ``cv2.solvePnP`` on the uncorrected centroids; the
        bias changes slowly with the pose, so a rough estimate is enough (one
        solve–correct–solve round is the usual practice).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Corrected points, px.
    """
    c = _as_points(centroids, 2, "centroids")
    if c.shape[0] != target.n:
        raise ValueError(f"centroids has {c.shape[0]} rows, the target has {target.n} spots")
    return c - projected_centre_bias(camera, target, cam_H_obj)
