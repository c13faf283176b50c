"""Intrinsic calibration from views of a dot target (§2, *intrinsic camera calibration*).

Each view gives the spots' image points (:func:`labkit.vision.detect_target`) for the
target's known positions; OpenCV's ``calibrateCamera`` (Zhang's method: a homography
per view, then a Levenberg–Marquardt fit of the intrinsics, the distortion and every
view's pose to the pixel error) turns them into a camera.

Circular dots add an error point targets do not have: the centroid of a tilted
circle's image is not the image of its centre (§3.4, :mod:`labkit.vision.centre_correction`),
by up to a few tenths of a pixel, always towards the nearer side; a calibration that
takes the centroids for centres is biased. With ``correct=True`` (the default) the
centroids are corrected for that bias at each view's pose, and the calibration repeated
(:data:`CORRECTION_ROUNDS` times), which removes it.

The calibration is refused (a ValueError saying why) when its views cannot determine
the camera: fewer than :data:`MIN_VIEWS`, a view with too few spots, or views whose
planes are all nearly parallel (all fronto-parallel, say), for which the focal length
and the distance cannot be told apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from labkit import _checks, geometry
from labkit.vision.camera import Camera
from labkit.vision.centre_correction import correct_centroids
from labkit.vision.target import DotTarget
from labkit.vision.target_detect import detect_target

__all__ = ["Calibration", "calibrate", "MIN_VIEWS", "MIN_POINTS", "MIN_PLANE_SPREAD", "CORRECTION_ROUNDS",
           "DISTORTION_MODELS", "MAX_VIEWS"]

#: Fewest views: Zhang's method needs three planes in general position for the five
#: intrinsics (two with the skew and aspect fixed); three leave one to check them.
MIN_VIEWS = 3
#: Most views taken at once (a bound on the work).
MAX_VIEWS = 1000
#: Fewest spots seen in a view: a homography needs four, six leave two to check it.
MIN_POINTS = 6
#: Smallest angle, rad, between the normals of two of the views' planes: below it for
#: every pair the planes are parallel and the focal length is not determined (about
#: 5°; Zhang's method wants views tilted by tens of degrees from one another).
MIN_PLANE_SPREAD = np.radians(5.0)
#: Rounds of (centre-corrected centroids, calibration) with ``correct=True``; the
#: second changes the focal lengths by less than 1e-5 of them in the tests' views.
CORRECTION_ROUNDS = 2
#: The distortion models: the coefficients fitted, in OpenCV's order, the rest fixed at 0.
DISTORTION_MODELS = {
    "none": cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "radial": cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "opencv": 0,  # k1, k2, p1, p2, k3: calibrateCamera's default
}
_INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


@dataclass(frozen=True)
class Calibration:
    """A camera calibration and how well it fits its views.

    Attributes
    ----------
    camera : Camera
        The calibrated camera, distortion included.
    rms : float
        Root-mean-square reprojection error over every spot of every view, px.
    view_errors : numpy.ndarray, shape (n_views,)
        Each view's rms reprojection error, px.
    std : dict
        The standard deviation of each fitted parameter (``"fx"``, ``"fy"``,
        ``"cx"``, ``"cy"``: px; ``"k1"`` … ``"k3"``: dimensionless) from the fit's
        covariance; 0 for a parameter held fixed.
    poses : tuple of numpy.ndarray
        Each view's pose ᶜH_o, 4×4, translation in m.
    points : tuple of numpy.ndarray
        Each view's image points as used (centre-corrected with ``correct``), px, in
        the target's order; NaN for a spot not seen.
    corrected : bool
        Whether the projected-centre correction was applied.
    """

    camera: Camera
    rms: float
    view_errors: np.ndarray
    std: dict
    poses: tuple
    points: tuple
    corrected: bool


def _views(views, target: DotTarget, image_size, polarity, spot_options):
    """Every view's points (n, 2) and the image size."""
    if isinstance(views, (str, bytes, np.ndarray)) or not hasattr(views, "__len__"):
        raise TypeError(f"views must be a list of images or of point arrays, got {type(views).__name__}")
    if not MIN_VIEWS <= len(views) <= MAX_VIEWS:
        raise ValueError(f"views must hold {MIN_VIEWS} to {MAX_VIEWS} views, got {len(views)}: a calibration "
                         "needs views of the target from several directions")
    images = [isinstance(v, np.ndarray) and v.dtype == np.uint8 and v.ndim == 2 for v in views]
    if all(images):
        sizes = {v.shape for v in views}
        if len(sizes) != 1:
            raise ValueError(f"views: the images must all have one size, got {sorted(sizes)}")
        h, w = views[0].shape
        size = (w, h) if image_size is None else _size(image_size)
        if size != (w, h):
            raise ValueError(f"image_size {size} is not the images' size {(w, h)} (px)")
        return [detect_target(v, target, polarity, **spot_options) for v in views], size
    if any(images):
        raise TypeError("views must be all images (2-D uint8 arrays) or all point arrays, not a mixture")
    if image_size is None:
        raise ValueError("image_size (width, height), px, is needed with views given as points")
    points = [_checks.points(f"views[{k}]", v, count=target.n, allow_nan=True) for k, v in enumerate(views)]
    return points, _size(image_size)


def _size(image_size) -> tuple[int, int]:
    if not (isinstance(image_size, (tuple, list)) and len(image_size) == 2):
        raise TypeError(f"image_size must be a pair (width, height) of integers, px, got {image_size!r}")
    return (_checks.integer("image_size[0]", image_size[0], minimum=8),
            _checks.integer("image_size[1]", image_size[1], minimum=8))


def _correspondences(points, target: DotTarget):
    obj, img = [], []
    P = target.centres().astype(np.float32)
    for k, uv in enumerate(points):
        seen = np.isfinite(uv).all(axis=1)
        if seen.sum() < MIN_POINTS:
            raise ValueError(f"views[{k}] holds {int(seen.sum())} spots seen; a view needs at least {MIN_POINTS}")
        obj.append(P[seen])
        img.append(uv[seen].astype(np.float32).reshape(-1, 1, 2))
    return obj, img


def _fit(obj, img, size, flags, camera: Camera | None):
    if camera is not None:
        flags |= cv2.CALIB_USE_INTRINSIC_GUESS
        K, dist = camera.K.copy(), camera.dist_coeffs.copy()
    else:
        K, dist = None, None
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rms, K, dist, rvecs, tvecs, std, _, view_errors = cv2.calibrateCameraExtended(
        obj, img, size, K, dist, flags=flags, criteria=criteria)
    poses = []
    for r, t in zip(rvecs, tvecs):
        poses.append(geometry.from_pose_vector(np.concatenate([t.ravel(), r.ravel()])))
    cam = Camera.from_opencv(K, dist.ravel()[:5], size)
    return cam, float(rms), np.asarray(view_errors, float).ravel(), np.asarray(std, float).ravel(), poses


def _plane_spread(poses) -> float:
    """The largest angle, rad, between the target's planes in two of the views (poses
    ᶜH_o): 0 when every view sees the plane from one direction."""
    normals = np.array([H[:3, 2] for H in poses])
    return float(np.arccos(np.clip(np.abs(normals @ normals.T), 0.0, 1.0).min()))


def _check_spread(poses) -> None:
    spread = _plane_spread(poses)
    if spread < MIN_PLANE_SPREAD:
        raise ValueError(f"views: the target's planes are all within {np.degrees(spread):.1f} deg of parallel "
                         f"(less than {np.degrees(MIN_PLANE_SPREAD):.0f} deg apart); the focal length cannot be "
                         "told from the distance: tilt the target differently between views")


def calibrate(views, target: DotTarget, *, image_size=None, polarity: str = "dark", distortion: str = "opencv",
              correct: bool = True, **spot_options) -> Calibration:
    """Calibrate a camera from views of a dot target.

    Parameters
    ----------
    views : list of numpy.ndarray
        The views: grey images (2-D uint8, one size), in which the target is detected
        (:func:`labkit.vision.detect_target`), or already detected points, each
        (n, 2) px in the target's order (NaN rows for spots not seen).
    target : DotTarget
        The target (its spots' positions set the unit of the poses, m).
    image_size : (int, int), optional
        ``(width, height)``, px: needed with points, taken from images.
    polarity : {"dark", "bright"}
        The spots' polarity, for detection.
    distortion : {"opencv", "radial", "none"}
        The coefficients fitted (:data:`DISTORTION_MODELS`): OpenCV's five (k1, k2,
        p1, p2, k3), the radial k1 and k2, or none.
    correct : bool
        Correct the centroids for the projected-centre bias of circular spots.
    **spot_options
        Passed to the detection.

    Returns
    -------
    Calibration

    Raises
    ------
    TargetNotFound
        If the target is not found in one of the images (the message names it).
    TypeError
        If ``views`` is not a list of arrays, mixes images and points, ``target`` is
        not a DotTarget, ``image_size`` is not two integers, ``polarity`` or
        ``distortion`` is not a string, or ``correct`` not a bool.
    ValueError
        If there are fewer than :data:`MIN_VIEWS` views, images of several sizes, a
        view with fewer than :data:`MIN_POINTS` spots, points not one row per spot, no
        ``image_size`` with points, an unknown ``distortion`` or ``polarity``, or
        views whose planes are all nearly parallel (:data:`MIN_PLANE_SPREAD`).
    """
    _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")
    flags = DISTORTION_MODELS[_checks.choice("distortion", distortion, tuple(DISTORTION_MODELS))]
    correct = _checks.flag("correct", correct)
    points, size = _views(views, target, image_size, polarity, spot_options)
    obj, img = _correspondences(points, target)
    camera, rms, view_errors, std, poses = _fit(obj, img, size, flags, None)
    _check_spread(poses)
    used = [np.asarray(p, float) for p in points]
    if correct:
        for _ in range(CORRECTION_ROUNDS):
            used = []
            for uv, H in zip(points, poses):
                seen = np.isfinite(uv).all(axis=1)
                fixed = correct_centroids(np.where(seen[:, None], uv, 0.0), camera, target, H)
                used.append(np.where(seen[:, None], fixed, np.nan))
            obj, img = _correspondences(used, target)
            camera, rms, view_errors, std, poses = _fit(obj, img, size, flags, camera)
    return Calibration(camera, rms, view_errors, dict(zip(_INTRINSIC_NAMES, std[: len(_INTRINSIC_NAMES)])),
                       tuple(poses), tuple(used), correct)
