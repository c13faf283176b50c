"""Image-based visual servoing's building blocks: point features and their interaction
matrix (the paper's Fig. 1b, the "feature-based configuration", against which its
position-based loop of Fig. 5 is set).

The reference is Chaumette & Hutchinson, "Visual servo control, Part I: basic
approaches", IEEE Robotics & Automation Magazine 13(4), 2006, §"Image-based visual
servo"; the interaction matrix is the one ViSP's ``vpFeaturePoint::interaction`` builds.

Conventions:

* The camera frame is :mod:`labkit.vision.camera`'s: ``x`` right, ``y`` down, ``z``
  along the optical axis, m. A point ``(X, Y, Z)`` in it has the *features*
  (normalised image coordinates) ``x = X/Z``, ``y = Y/Z``, dimensionless, and the
  *depth* ``Z``, m; from pixels, ``x = (u - cx)/fx``, ``y = (v - cy)/fy`` after the lens
  distortion is undone (:func:`features`).
* Transforms follow :mod:`labkit.geometry`: ᴬH_B takes B coordinates into A; a pose
  vector is ``(x, y, z, rx, ry, rz)``, m then the rotation vector, rad.
* The camera's velocity screw ``v_c = (vx, vy, vz, wx, wy, wz)``, m/s and rad/s, is the
  velocity of the camera frame relative to the (still) points, expressed in the camera
  frame. The points then move in the camera frame as ``Ṗ = -v - ω × P`` and the
  features as ``ṡ = L · v_c`` (:func:`interaction_matrix`), with
  ``s = (x1, y1, x2, y2, …)``.
* A camera *displacement* is a pose vector ``δ`` in the present camera frame C: the new
  camera frame C' is ᶜH_c' = ``from_pose_vector(δ)``, i.e. ʷH_c' = ʷH_c · ᶜH_c'. For a
  small motion ``δ ≈ v_c · dt``. It is what the position-based loop computes as
  ΔH_C = ᶜĤ_o · H_d⁻¹ (§3.3), so the two loops can share the same per-coordinate
  controllers.

The image-based control law of Chaumette & Hutchinson, with ``e = s - s*``, is
``v_c = -λ L̂⁺ e``; :func:`camera_motion` returns ``δ = -L̂⁺ e``, the displacement the
linearised model says brings the features to the desired ones, and leaves the gain to
the caller. numpy's least squares does the pseudo-inverse.

Its known weakness (Chaumette & Hutchinson 2006, Part I; Chaumette 1998, "Potential
problems of stability and convergence in image-based and position-based visual
servoing"): with L̂ = L(s, Z), a rotation near π about the optical axis makes the
camera retreat along it. Each feature's straight path to its desired place then runs
nearly through the image centre, mostly inwards; L(s, Z) turns the camera about its
axis only to move features tangentially, and moves them inwards by moving it back.
"""

from __future__ import annotations

import numpy as np

from labkit import _checks, geometry
from labkit.vision.camera import Camera
from labkit.vision.target import MAX_SPOTS, DotTarget

__all__ = ["features", "interaction_matrix", "camera_motion", "target_features", "target_depths", "INTERACTIONS",
           "MIN_POINTS", "MAX_POINTS", "MIN_DEPTH", "MAX_COORDINATE"]

#: The choices of the estimate L̂ in :func:`camera_motion` (Chaumette & Hutchinson 2006,
#: Part I): at the present features and depths, at the desired ones, or their mean.
INTERACTIONS = ("current", "desired", "mean")
#: Fewest points :func:`camera_motion` takes: three give six equations for the six
#: unknowns of the camera's displacement (C&H 2006; more remove the ambiguities of three).
MIN_POINTS = 3
#: Most points taken at once: as many as a target may have spots.
MAX_POINTS = MAX_SPOTS
#: Smallest depth accepted, m (a micrometre in front of the camera): the interaction
#: matrix holds 1/Z and x/Z, which grow without bound as Z → 0.
MIN_DEPTH = 1e-6
#: Largest normalised coordinate |x| or |y| accepted: a ray 89.94° from the optical
#: axis, beyond any pinhole lens's field of view; the matrix holds x·y and x², which
#: overflow for coordinates near float range.
MAX_COORDINATE = 1e3


def _features(name: str, value, minimum: int = 1) -> np.ndarray:
    """``value`` as an (N, 2) float array of normalised coordinates, or raise."""
    s = _checks.points(name, value, unit="", max_count=MAX_POINTS)
    if len(s) < minimum:
        need = "one point" if minimum == 1 else f"{minimum} points (N, 2) for the camera's six degrees of freedom"
        raise ValueError(f"{name} must hold at least {need}, got {len(s)}")
    if len(s) and np.abs(s).max() > MAX_COORDINATE:
        row = int(np.flatnonzero((np.abs(s) > MAX_COORDINATE).any(axis=1))[0])
        raise ValueError(f"{name} must be normalised image coordinates within ±{MAX_COORDINATE:g} (x = X/Z, "
                         f"dimensionless), got {s[row].tolist()} for point {row}; pixels? use ibvs.features")
    return s


def _depths(name: str, value, n: int) -> np.ndarray:
    """``value`` as an (n,) float array of depths (one number for all points), or raise."""
    Z = _checks.real_values(name, value, unit="m")
    if Z.ndim == 0:
        Z = np.full(n, float(Z))
    elif Z.shape != (n,):
        raise ValueError(f"{name} must be one depth per point, shape ({n},), m, or a single number, "
                         f"got shape {Z.shape}")
    if Z.min() < MIN_DEPTH:
        i = int(np.flatnonzero(Z < MIN_DEPTH)[0])
        raise ValueError(f"{name} must be >= {MIN_DEPTH:g} m everywhere (points in front of the camera), "
                         f"got {float(Z[i])!r} for point {i}")
    return Z


def features(pixels, camera) -> np.ndarray:
    """Normalised image coordinates of image points: the features of image-based servoing.

    Parameters
    ----------
    pixels : array_like, shape (N, 2)
        Image points ``(u, v)``, px (OpenCV's convention, :mod:`labkit.vision.camera`),
        1 to :data:`MAX_POINTS` of them.
    camera : labkit.vision.Camera
        The camera that saw them: its intrinsics and lens distortion.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        ``(x, y)`` of each point, dimensionless: ``x = (u - cx)/fx``, ``y = (v - cy)/fy``
        of the undistorted pixel (:meth:`Camera.undistort_pixels`), that is ``X/Z`` and
        ``Y/Z`` of the point in the camera frame.

    Raises
    ------
    TypeError
        If ``camera`` is not a :class:`~labkit.vision.Camera`, or ``pixels`` does not
        hold real numbers.
    ValueError
        If ``pixels`` is not of shape (N, 2) with 1 to :data:`MAX_POINTS` rows, not
        finite, or so far out that the undistortion is not finite.
    """
    camera = _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    uv = _checks.points("pixels", pixels, unit="px", max_count=MAX_POINTS)
    if len(uv) == 0:
        raise ValueError("pixels must hold at least one point, (N, 2) px, got none")
    return camera._undistort(uv)


def _interaction(s: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """L of checked features (N, 2) and depths (N,): (2N, 6)."""
    x, y = s[:, 0], s[:, 1]
    inv_z = 1.0 / Z
    L = np.zeros((len(s), 2, 6))
    L[:, 0, 0] = -inv_z
    L[:, 0, 2] = x * inv_z
    L[:, 0, 3] = x * y
    L[:, 0, 4] = -1.0 - x * x
    L[:, 0, 5] = y
    L[:, 1, 1] = -inv_z
    L[:, 1, 2] = y * inv_z
    L[:, 1, 3] = 1.0 + y * y
    L[:, 1, 4] = -L[:, 0, 3]
    L[:, 1, 5] = -x
    return L.reshape(-1, 6)


def interaction_matrix(features, depths) -> np.ndarray:
    """The interaction matrix of point features, ``ṡ = L · v_c``.

    For each point (Chaumette & Hutchinson 2006, Part I; ViSP's
    ``vpFeaturePoint::interaction``)::

        L_x = [-1/Z,    0, x/Z,  x y, -(1 + x²),  y]
        L_y = [   0, -1/Z, y/Z, 1 + y²,    -x y, -x]

    Sign convention: ``v_c = (vx, vy, vz, wx, wy, wz)`` is the velocity of the camera,
    m/s and rad/s, expressed in the camera frame, the points being still: the camera
    moving along ``+x`` (``vx > 0``) moves every feature towards ``-x``. Frames as in
    :mod:`labkit.geometry` (ᴬH_B maps B coordinates into A): over a short ``dt``
    the camera moves to ʷH_c' = ʷH_c · ``from_pose_vector(v_c · dt)``.

    Parameters
    ----------
    features : array_like, shape (N, 2)
        Normalised image coordinates ``(x, y)`` of the points, dimensionless
        (:func:`features`), 1 to :data:`MAX_POINTS` of them.
    depths : float or array_like, shape (N,)
        Depth ``Z`` of each point in the camera frame, m (one number: the same for
        all), at least :data:`MIN_DEPTH`.

    Returns
    -------
    numpy.ndarray, shape (2N, 6)
        Rows ``(x1, y1, x2, y2, …)``, columns ``(vx, vy, vz, wx, wy, wz)``; the first
        three columns in 1/m, the last three dimensionless (per rad).

    Raises
    ------
    TypeError
        If either argument does not hold real numbers.
    ValueError
        If ``features`` is not of shape (N, 2) with 1 to :data:`MAX_POINTS` finite rows
        within ±\\ :data:`MAX_COORDINATE`, or ``depths`` is not one number or N of
        them, each at least :data:`MIN_DEPTH` m.
    """
    s = _features("features", features)
    return _interaction(s, _depths("depths", depths, len(s)))


def camera_motion(features, desired, depths, *, desired_depths=None, interaction: str = "current") -> np.ndarray:
    """The camera displacement that brings the features to the desired ones, to first order.

    ``δ = -L̂⁺ (s - s*)``: the least-squares solution of ``L̂ δ = s* - s`` (numpy's
    :func:`~numpy.linalg.lstsq`; the smallest such ``δ`` if L̂ has not full rank, as
    for collinear points). ``from_pose_vector(δ)`` is ᶜH_c', the image-based
    counterpart of the position-based ΔH_C = ᶜĤ_o · H_d⁻¹ (§3.3): the same
    per-coordinate controllers take either. Multiplied by a gain ``λ`` per period it
    is Chaumette & Hutchinson's law ``v_c = -λ L̂⁺ e``.

    Parameters
    ----------
    features : array_like, shape (N, 2)
        The present features ``s``, normalised image coordinates (:func:`features`);
        :data:`MIN_POINTS` to :data:`MAX_POINTS` points.
    desired : array_like, shape (N, 2)
        The desired features ``s*``, the same points in the same order.
    depths : float or array_like, shape (N,)
        The points' present depths ``Z`` in the camera frame, m (estimates will do:
        they scale the translation).
    desired_depths : float or array_like, shape (N,), optional
        Their depths ``Z*`` at the desired pose, m; needed by ``"desired"`` and
        ``"mean"``, checked but not used by ``"current"``.
    interaction : {"current", "desired", "mean"}
        The estimate L̂: ``L(s, Z)``, ``L(s*, Z*)`` or ``½ (L(s, Z) + L(s*, Z*))``
        (:func:`interaction_matrix`).

    Returns
    -------
    numpy.ndarray, shape (6,)
        ``δ = (tx, ty, tz, rx, ry, rz)``: translation, m, and rotation vector, rad, of
        the camera's displacement in its present frame (a pose vector, as
        :func:`labkit.geometry.from_pose_vector` takes it).

    Raises
    ------
    TypeError
        If an array does not hold real numbers, or ``interaction`` is not a string.
    ValueError
        If ``features`` is not of shape (N, 2) with ``MIN_POINTS <= N <= MAX_POINTS``,
        ``desired`` not of the same shape, a coordinate not finite or beyond
        ±\\ :data:`MAX_COORDINATE`, a depth array not one number or N of them, a depth
        below :data:`MIN_DEPTH`, ``interaction`` not one of :data:`INTERACTIONS`, or
        ``desired_depths`` missing for ``"desired"`` or ``"mean"``.
    """
    mode = _checks.choice("interaction", interaction, INTERACTIONS)
    s = _features("features", features, minimum=MIN_POINTS)
    s_star = _features("desired", desired)
    if s_star.shape != s.shape:
        raise ValueError(f"desired must have the shape of features, ({len(s)}, 2), got {s_star.shape}")
    Z = _depths("depths", depths, len(s))
    Z_star = None if desired_depths is None else _depths("desired_depths", desired_depths, len(s))
    if Z_star is None and mode != "current":
        raise ValueError(f"desired_depths (the depths at the desired pose, m) are needed by interaction={mode!r}, "
                         "got None")
    if mode == "current":
        L = _interaction(s, Z)
    elif mode == "desired":
        L = _interaction(s_star, Z_star)
    else:
        L = 0.5 * (_interaction(s, Z) + _interaction(s_star, Z_star))
    return -np.linalg.lstsq(L, (s - s_star).ravel(), rcond=None)[0]


def _pose_and_target(cam_H_obj, target):
    H = geometry.as_transform("cam_H_obj", cam_H_obj)
    target = _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget")
    # the spots lie in the template's plane z = 0: only the first two columns of R act
    with np.errstate(all="ignore"):
        P = target.positions @ H[:3, :2].T + H[:3, 3]
    if not np.isfinite(P).all():
        raise ValueError("the spot centres in the camera frame are not finite: cam_H_obj's translation is too "
                         "large for float64")
    return P


def target_depths(cam_H_obj, target) -> np.ndarray:
    """The depths ``Z`` of a target's spot centres in the camera frame.

    Parameters
    ----------
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o, the target's pose in the camera frame (:mod:`labkit.geometry`).
    target : labkit.vision.DotTarget
        The target; its spots' centres ``(x, y, 0)`` in the template frame, m.

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``Z`` of each centre, m, in the target's order; zero or negative for a centre
        not in front of the camera (which :func:`interaction_matrix` refuses).

    Raises
    ------
    TypeError
        If ``target`` is not a :class:`~labkit.vision.DotTarget`, or ``cam_H_obj`` does
        not hold real numbers.
    ValueError
        If ``cam_H_obj`` is not a rigid transform (:func:`labkit.geometry.as_transform`),
        or its translation so large that the centres in the camera frame overflow.
    """
    return _pose_and_target(cam_H_obj, target)[:, 2].copy()


def target_features(cam_H_obj, target) -> np.ndarray:
    """The exact features of a target's spot centres seen from a pose: ``(X/Z, Y/Z)``.

    With the desired pose H_d it gives the reference ``s*`` of image-based servoing.
    These are the centres' projections, not the centroids of the spots' images
    (:mod:`labkit.vision.centre_correction` says how far apart the two are).

    Parameters
    ----------
    cam_H_obj : array_like, shape (4, 4)
        ᶜH_o, the target's pose in the camera frame.
    target : labkit.vision.DotTarget
        The target.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Normalised image coordinates of each centre, dimensionless, in the target's order.

    Raises
    ------
    TypeError
        As :func:`target_depths`.
    ValueError
        As :func:`target_depths`; also if a centre lies less than :data:`MIN_DEPTH` in
        front of the camera, or so far off the optical axis that ``X/Z`` overflows.
    """
    P = _pose_and_target(cam_H_obj, target)
    _depths("the spot centres' depths", P[:, 2], len(P))
    with np.errstate(all="ignore"):
        s = P[:, :2] / P[:, 2:]
    if not np.isfinite(s).all():
        raise ValueError("the spot centres' features X/Z, Y/Z are not finite: the centres lie too far off the "
                         "optical axis for their depth")
    return s
