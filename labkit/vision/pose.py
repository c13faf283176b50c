"""Pose estimation ᶜH_o from the spots' image points (§2.2, the *extrinsic calibration*
of Fig. 5).

The paper's solution is linear (§2.2, refs [3, 4]): a system whose coefficients are the
spots' calibrated positions P_wi and their image points P_i, and whose unknowns are the
transform's components. For points with the camera's intrinsics taken out (normalised
coordinates ``x_i = X_i/Z_i``, ``y_i = Y_i/Z_i``), each spot gives two equations linear
in the entries of ``[R | t]``:

    x_i (r₃·P_i + t_z) = r₁·P_i + t_x,        y_i (r₃·P_i + t_z) = r₂·P_i + t_y.

For a planar template (``z = 0`` in its own frame) only the first two columns of R
appear, and the system is the direct linear transform (DLT) of the plane's homography
H ∝ [r₁ r₂ t], nine unknowns up to scale; for a template with relief, all twelve. Either
is solved by the singular vector of least singular value (after Hartley's
normalisation), then scaled and made a rotation (the nearest orthonormal matrix). The
linear solution minimises an algebraic error, not the image error, so its accuracy
trails what the points allow; the *refined* pose minimises the reprojection error in
pixels, lens distortion included, by Levenberg–Marquardt from the linear one
(compiled here, :func:`_levenberg_marquardt`, on the camera model's own distortion,
:mod:`labkit.vision._lens`; the tests hold it to OpenCV's ``solvePnP``).

The centroid of a circular spot's image is not the image of its centre (§3.4,
:mod:`labkit.vision.centre_correction`): with ``correct=True`` the refinement is repeated
on centroids corrected for that bias at the pose found, which removes the bias the
correction models.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from labkit._rotations import rotation as _rotation, rotation_into as _rotation_into, rotation_vector as _rotation_vector

from labkit import _checks
from labkit.vision import _lens
from labkit.vision._lens import distort_xy
from labkit.vision.camera import Camera
from labkit.vision.centre_correction import correct_centroids
from labkit.vision.target import DotTarget

__all__ = ["estimate_pose", "reprojection_error", "METHODS", "PLANARITY", "CORRECTION_ROUNDS"]

#: The estimates :func:`estimate_pose` gives.
METHODS = ("linear", "refined")
#: A target counts as planar when its spots lie within this fraction of its extent of
#: their best-fitting plane: the twelve-unknown system is then ill-conditioned (a
#: printed template's relief of a few micrometres on a 10 cm template is 3e-5).
PLANARITY = 1e-3
#: Rounds of (corrected centroids, refined pose) with ``correct=True``: the correction
#: changes by a few thousandths of a pixel between poses a refinement apart, so the
#: second round moves the pose by far less than the first.
CORRECTION_ROUNDS = 2
# Levenberg–Marquardt's stopping rule: 30 iterations or a step below 1e-10 (rad, m);
# from the linear pose it stops after 3 to 6.
_LM_ITERATIONS = 30
_LM_STEP = 1e-10


@njit(cache=True)
def _normalise(xy: np.ndarray):
    """Hartley's normalisation: centred, mean distance √2. Returns the points and T."""
    c = np.array([xy[:, 0].mean(), xy[:, 1].mean()])
    d = np.sqrt(((xy - c) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2.0) / d if d > 0 else 1.0
    T = np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])
    return (xy - c) * s, T


@njit(cache=True)
def _null_vector(A: np.ndarray) -> np.ndarray:
    """The unit vector minimising ``|A h|``: the eigenvector of AᵀA of least eigenvalue
    (the last right singular vector of A, from a 9×9 or 12×12 problem)."""
    return np.ascontiguousarray(np.linalg.eigh(A.T @ A)[1][:, 0])


@njit(cache=True)
def _nearest_rotation(M: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(M)
    D = np.eye(3)
    D[2, 2] = np.linalg.det(U @ Vt)
    return U @ D @ Vt


@njit(cache=True)
def _plane_frame(P: np.ndarray):
    """The target's best-fitting plane: ``(R, c)`` with the spots at ``R (P - c)``,
    their third coordinate off the plane; that coordinate's largest size relative to
    the target's extent; and whether the spots span a plane at all (not a line)."""
    c = np.empty(3)
    for k in range(3):
        c[k] = P[:, k].mean()
    D = P - c
    # The principal axes, largest spread first: the plane's normal is the last.
    spread, axes = np.linalg.eigh(D.T @ D)
    R = np.ascontiguousarray(axes[:, ::-1].T)
    if np.linalg.det(R) < 0:
        R[2] = -R[2]
    Q = D @ R.T
    extent = max(np.sqrt((Q**2).sum(axis=1)).max(), 1e-300)
    return R, c, np.abs(Q[:, 2]).max() / extent, spread[1] > 1e-18 * max(spread[2], 1e-300)


@njit(cache=True)
def _planar_dlt(Q: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """[R | t] from points ``Q`` of a plane z = 0 and normalised image points."""
    a, Ta = _normalise(Q[:, :2])
    b, Tb = _normalise(xy)
    n = len(a)
    A = np.zeros((2 * n, 9))
    A[0::2, 0:2], A[0::2, 2] = a, 1.0
    A[1::2, 3:5], A[1::2, 5] = a, 1.0
    A[0::2, 6:8], A[0::2, 8] = -b[:, :1] * a, -b[:, 0]
    A[1::2, 6:8], A[1::2, 8] = -b[:, 1:] * a, -b[:, 1]
    H = _null_vector(A).reshape(3, 3)
    H = np.linalg.inv(Tb) @ H @ Ta  # back to the unnormalised points
    scale = 2.0 / (np.linalg.norm(H[:, 0]) + np.linalg.norm(H[:, 1]))
    if H[2, 2] < 0:  # the template in front of the camera: t_z > 0
        scale = -scale
    r1, r2, t = H[:, 0] * scale, H[:, 1] * scale, H[:, 2] * scale
    Rt = np.empty((3, 4))
    M = np.empty((3, 3))
    M[:, 0], M[:, 1], M[:, 2] = r1, r2, np.cross(r1, r2)
    Rt[:, :3] = _nearest_rotation(M)
    Rt[:, 3] = t
    return Rt


@njit(cache=True)
def _general_dlt(P: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """[R | t] from points with relief (twelve unknowns) and normalised image points."""
    c = np.array([P[:, 0].mean(), P[:, 1].mean(), P[:, 2].mean()])
    s = np.sqrt(3.0) / np.sqrt(((P - c) ** 2).sum(axis=1)).mean()
    Pn = (P - c) * s
    b, Tb = _normalise(xy)
    n = len(P)
    A = np.zeros((2 * n, 12))
    A[0::2, 0:3], A[0::2, 3] = Pn, 1.0
    A[1::2, 4:7], A[1::2, 7] = Pn, 1.0
    A[0::2, 8:11], A[0::2, 11] = -b[:, :1] * Pn, -b[:, 0]
    A[1::2, 8:11], A[1::2, 11] = -b[:, 1:] * Pn, -b[:, 1]
    M = _null_vector(A).reshape(3, 4)
    M = np.linalg.inv(Tb) @ M
    # Undo the points' normalisation: M acts on (s (P - c), 1).
    Mu = np.empty((3, 4))
    Mu[:, :3] = M[:, :3] * s
    Mu[:, 3] = M[:, 3] - np.ascontiguousarray(M[:, :3]) @ (s * c)
    det = np.linalg.det(np.ascontiguousarray(Mu[:, :3]))
    Rt = Mu * (np.sign(det) / abs(det) ** (1.0 / 3.0))
    if (np.ascontiguousarray(P) @ Rt[2, :3] + Rt[2, 3]).mean() < 0:
        Rt = -Rt
    out = np.empty((3, 4))
    out[:, :3] = _nearest_rotation(Rt[:, :3])
    out[:, 3] = Rt[:, 3]
    return out


@njit(cache=True)
def _linear_kernel(P, xy):
    """The linear pose, with the plane's relief and whether the spots span a plane
    (the pose is NaN where they do not, or where relief needs six spots and has fewer)."""
    R, c, relief, spans = _plane_frame(P)
    H = np.eye(4)
    if not spans or (relief > PLANARITY and P.shape[0] < 6):
        return H * np.nan, relief, spans
    if relief <= PLANARITY:
        Rt = _planar_dlt((P - c) @ R.T, xy)
        # ᶜH_o = ᶜH_plane · ᵖˡᵃⁿᵉH_o, the plane's frame at c with axes the rows of R.
        H[:3, :3] = np.ascontiguousarray(Rt[:, :3]) @ R
        H[:3, 3] = Rt[:, 3] - np.ascontiguousarray(H[:3, :3]) @ c
    else:
        H[:3, :] = _general_dlt(P, xy)
    return H, relief, spans


def _linear(P: np.ndarray, xy: np.ndarray) -> np.ndarray:
    H, relief, spans = _linear_kernel(P, xy)
    if not spans:
        raise ValueError(f"points: the {len(P)} spots seen lie on a line of the target; "
                         "a pose needs spots that span a plane")
    if relief > PLANARITY and len(P) < 6:
        raise ValueError(f"points must hold at least 6 finite positions (px) for a target with relief, got {len(P)}")
    return H


@njit(cache=True, error_model="numpy")
def _residuals(q, P, uv, f, d, out, R):
    """Projected spots (pose ``q = (rx, ry, rz, tx, ty, tz)``) less the image points,
    px, as ``(du₀, dv₀, du₁, …)``; the cost (sum of squares). ``R`` is scratch space."""
    _rotation_into(q[:3], R)
    cost = 0.0
    for i in range(P.shape[0]):
        X = R[0, 0] * P[i, 0] + R[0, 1] * P[i, 1] + R[0, 2] * P[i, 2] + q[3]
        Y = R[1, 0] * P[i, 0] + R[1, 1] * P[i, 1] + R[1, 2] * P[i, 2] + q[4]
        Z = R[2, 0] * P[i, 0] + R[2, 1] * P[i, 1] + R[2, 2] * P[i, 2] + q[5]
        xd, yd = distort_xy(X / Z, Y / Z, d)
        out[2 * i] = f[0] * xd + f[2] - uv[i, 0]
        out[2 * i + 1] = f[1] * yd + f[3] - uv[i, 1]
        cost += out[2 * i] ** 2 + out[2 * i + 1] ** 2
    return cost


@njit(cache=True, error_model="numpy")
def _levenberg_marquardt(P, uv, f, d, q, iterations, step_tolerance):
    """Minimise the squared pixel error over the pose ``q`` from a start near it.

    The Jacobian by central differences (steps of 1e-6 rad and 1e-6 m, whose error,
    of order 1e-12, leaves the minimum where the exact one is); damping λ times the
    diagonal of JᵀJ, divided by 10 after a step that lowers the cost and multiplied by
    10 (the step retried) after one that does not. Stops when a step moves the pose
    by less than ``step_tolerance`` (rad, m) or lowers the cost by less than its
    rounding (1e-12 of it), or after ``iterations``.
    """
    m = 2 * P.shape[0]
    r = np.empty(m)
    rp = np.empty(m)
    rm = np.empty(m)
    trial = np.empty(m)
    J = np.empty((m, 6))
    R = np.empty((3, 3))
    cost = _residuals(q, P, uv, f, d, r, R)
    lam = 1e-3
    gain = 0.0
    for _ in range(iterations):
        for k in range(6):
            h = 1e-6
            q[k] += h
            _residuals(q, P, uv, f, d, rp, R)
            q[k] -= 2 * h
            _residuals(q, P, uv, f, d, rm, R)
            q[k] += h
            J[:, k] = (rp - rm) / (2 * h)
        A = J.T @ J
        g = J.T @ r
        moved = False
        for _ in range(10):
            M = A.copy()
            for k in range(6):
                M[k, k] += lam * A[k, k]
            step = np.linalg.solve(M, -g)
            q_new = q + step
            new_cost = _residuals(q_new, P, uv, f, d, trial, R)
            if new_cost <= cost:
                gain = cost - new_cost
                q[:] = q_new
                r[:] = trial
                cost = new_cost
                lam = max(lam / 10, 1e-12)
                moved = True
                break
            lam *= 10
        # Converged: the step is negligible, or it no longer lowers the cost beyond
        # the rounding of the cost itself.
        if not moved or np.abs(step).max() < step_tolerance or gain <= 1e-12 * cost:
            break
    return q


@njit(cache=True, error_model="numpy")
def _refine_kernel(P, uv, f, d, H, iterations, step_tolerance):
    q = np.empty(6)
    q[:3] = _rotation_vector(H[:3, :3])
    q[3:] = H[:3, 3]
    q = _levenberg_marquardt(P, uv, f, d, q, iterations, step_tolerance)
    out = np.eye(4)
    out[:3, :3] = _rotation(q[:3])
    out[:3, 3] = q[3:]
    return out


def _refine(P, uv, camera: Camera, H) -> np.ndarray:
    f = np.array([camera.fx, camera.fy, camera.cx, camera.cy])
    return _refine_kernel(P, uv, f, _lens.coefficients(camera.dist), H, _LM_ITERATIONS, _LM_STEP)


def _inputs(points, target, camera, minimum: int):
    """The usable correspondences: finite points and their spots' positions."""
    _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")
    _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    uv = _checks.points("points", points, count=target.n, allow_nan=True)
    seen = np.isfinite(uv).all(axis=1)
    if seen.sum() < minimum:
        raise ValueError(f"points must hold at least {minimum} finite positions (px) for a pose, got "
                         f"{int(seen.sum())} of {target.n}")
    P = target.centres()[seen]
    return np.ascontiguousarray(P), np.ascontiguousarray(uv[seen]), seen


def estimate_pose(points, target, camera, method: str = "refined", *, correct: bool = False) -> np.ndarray:
    """The pose ᶜH_o of a target from its spots' image points.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        The spots' image points (their centroids), px, in the target's order; a row of
        NaN for a spot not seen (a tracker's lost spot).
    target : DotTarget
        The target (its spots' positions: the nominal ones, or a template
        calibration's).
    camera : Camera
        The camera, lens distortion included.
    method : {"refined", "linear"}
        ``"linear"``: the paper's linear solution (module docstring); ``"refined"``:
        then the reprojection error minimised (Levenberg–Marquardt).
    correct : bool
        With ``"refined"``: refine again on centroids corrected for the projected-centre
        bias (:func:`labkit.vision.correct_centroids`), :data:`CORRECTION_ROUNDS`
        times.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ᶜH_o: object to camera, translation in m.

    Raises
    ------
    TypeError
        If ``target`` or ``camera`` is not labkit's, ``points`` does not hold real
        numbers, ``method`` is not a string or ``correct`` not a bool.
    ValueError
        If ``points`` is not one row per spot, fewer than four (planar target) or six
        (with relief) are finite, the spots seen lie on a line, or ``method`` is
        unknown.
    """
    method = _checks.choice("method", method, METHODS)
    correct = _checks.flag("correct", correct)
    P, uv, seen = _inputs(points, target, camera, 4)
    if method == "linear":
        return _linear(P, camera._undistort(uv))
    # The refinement starts from the linear pose of the points as they are: the lens's
    # distortion moves that start by far less than the refinement's reach, and taking
    # it out first would cost more than the refinement.
    H = _linear(P, (uv - [camera.cx, camera.cy]) / [camera.fx, camera.fy])
    H = _refine(P, uv, camera, H)
    if correct:
        all_points = np.full((target.n, 2), np.nan)
        all_points[seen] = uv
        for _ in range(CORRECTION_ROUNDS):
            fixed = correct_centroids(np.where(seen[:, None], all_points, 0.0), camera, target, H)[seen]
            H = _refine(P, np.ascontiguousarray(fixed), camera, H)
    return H


def reprojection_error(points, target, camera, cam_H_obj) -> np.ndarray:
    """Distance, px, between each spot's image point and its centre projected at a pose.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Image points, px, in the target's order (NaN rows for spots not seen).
    target : DotTarget
    camera : Camera
    cam_H_obj : array_like, shape (4, 4)
        The pose, ᶜH_o.

    Returns
    -------
    numpy.ndarray, shape (n,)
        px; NaN for a spot not seen.

    Raises
    ------
    TypeError, ValueError
        As :func:`estimate_pose` for the points, target and camera; and as
        :meth:`labkit.vision.Camera.project_object` for the pose.
    """
    _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")
    _checks.instance("camera", camera, Camera, "a labkit.vision.Camera")
    uv = _checks.points("points", points, count=target.n, allow_nan=True)
    return np.linalg.norm(uv - camera.project_object(target.centres(), cam_H_obj), axis=1)
