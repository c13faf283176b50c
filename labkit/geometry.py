"""Rigid transforms ᴬH_B, pose vectors and the pose "difference" of Fig. 5 (§3.3).

Conventions, stated once for the whole package:

* ᴬH_B is a 4×4 homogeneous transform that takes coordinates in frame B to frame A:
  ``p_A = H @ p_B`` for ``p = (x, y, z, 1)``; its upper-left 3×3 block is the rotation
  ᴬR_B (orthonormal, determinant +1), its last column the origin of B in A, m, its last
  row ``(0, 0, 0, 1)``. Transforms chain as their frames do:
  ᴬH_C = ᴬH_B · ᴮH_C (:func:`compose`).
* A *pose vector* is ``(x, y, z, rx, ry, rz)``: the translation, m, then the rotation
  vector, rad (its direction the rotation axis, its length the angle, at most π), as
  ``cv2.Rodrigues`` and ``scipy.spatial.transform.Rotation.as_rotvec`` define it.
* Roll, pitch and yaw (:func:`rpy`, for display) are rotations about the fixed ``x``,
  ``y`` and ``z`` axes in that order: R = R_z(yaw) · R_y(pitch) · R_x(roll).
* The *difference* of a pose from a desired one (Fig. 5) is ΔH = H · H_d⁻¹
  (:func:`difference`): the motion that takes the desired pose to the measured one,
  expressed in the frame both are given in; ΔH = I when they agree.

scipy's :class:`~scipy.spatial.transform.Rotation` does the rotation arithmetic.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from labkit import _checks

__all__ = ["as_transform", "transform", "inverse", "compose", "apply", "pose_vector", "from_pose_vector",
           "rpy", "difference", "transform_error", "average", "ORTHONORMAL_TOLERANCE", "MAX_POSES"]

#: Largest deviation of ``RᵀR`` from the identity (any element) and of ``det R`` from 1
#: for a 3×3 block to count as a rotation: a rotation computed in float64 and rounded
#: to six decimals stays within it; a scaled or sheared matrix does not.
ORTHONORMAL_TOLERANCE = 1e-5
#: Most poses :func:`average` takes at once (a bound on the work and memory).
MAX_POSES = 1_000_000
_I3 = np.eye(3)


def as_transform(name: str, value) -> np.ndarray:
    """``value`` as a float 4×4 rigid transform, or raise.

    Parameters
    ----------
    name : str
        The argument's name, for the messages.
    value : array_like, shape (4, 4)
        A homogeneous transform: an orthonormal rotation block of determinant +1
        (within :data:`ORTHONORMAL_TOLERANCE`), a finite translation, m, and the last
        row ``(0, 0, 0, 1)``.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        A float64 copy.

    Raises
    ------
    TypeError
        If ``value`` does not hold real numbers.
    ValueError
        If it is not 4×4, not finite, its last row is not ``(0, 0, 0, 1)`` or its
        rotation block is not a rotation (scaled, sheared or mirrored).
    """
    H = np.array(_checks.real_values(name, value, unit="m"), dtype=float)
    if H.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 homogeneous transform, got shape {H.shape}")
    if not np.array_equal(H[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{name} must have the last row [0, 0, 0, 1], got {np.round(H[3], 6).tolist()}")
    _rotation_block(name, H[:3, :3])
    return H


def _rotation_block(name: str, R: np.ndarray) -> None:
    off = float(np.abs(R.T @ R - _I3).max())
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)  # np.linalg.det costs far more
    if not (off <= ORTHONORMAL_TOLERANCE and abs(det - 1.0) <= ORTHONORMAL_TOLERANCE):
        raise ValueError(f"{name}'s rotation block must be orthonormal with determinant +1 (within "
                         f"{ORTHONORMAL_TOLERANCE:g}); got |RᵀR - I| = {off:.3g} and det R = {det:.6g}")


def transform(rotation=None, translation=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The transform with a given rotation and translation.

    Parameters
    ----------
    rotation : array_like, shape (3, 3), or scipy Rotation, optional
        The rotation block (default: none).
    translation : array_like, shape (3,)
        The origin of the moved frame in the reference one, m.

    Returns
    -------
    numpy.ndarray, shape (4, 4)

    Raises
    ------
    TypeError
        If ``rotation`` is neither a Rotation nor numbers, or ``translation`` not numbers.
    ValueError
        If ``rotation`` is not a 3×3 rotation or ``translation`` not three finite values.
    """
    H = np.eye(4)
    if isinstance(rotation, Rotation):
        if not rotation.single:
            raise ValueError(f"rotation must be a single rotation, got {len(rotation)} of them")
        H[:3, :3] = rotation.as_matrix()
    elif rotation is not None:
        R = _checks.real_values("rotation", rotation)
        if R.shape != (3, 3):
            raise ValueError(f"rotation must be a 3x3 matrix, got shape {R.shape}")
        _rotation_block("rotation", R)
        H[:3, :3] = R
    H[:3, 3] = _vector("translation", translation, 3, "m")
    return H


def _vector(name: str, value, n: int, unit: str) -> np.ndarray:
    v = _checks.real_values(name, value, unit=unit)
    if v.shape != (n,):
        raise ValueError(f"{name} must hold {n} values ({unit}), got shape {v.shape}")
    return v


def inverse(H) -> np.ndarray:
    """ᴮH_A from ᴬH_B: ``[Rᵀ, -Rᵀ t; 0, 1]``.

    Parameters
    ----------
    H : array_like, shape (4, 4)
        A rigid transform (:func:`as_transform`).

    Returns
    -------
    numpy.ndarray, shape (4, 4)

    Raises
    ------
    TypeError, ValueError
        As :func:`as_transform`.
    """
    return _inverse(as_transform("H", H))


def _inverse(H: np.ndarray) -> np.ndarray:
    """:func:`inverse` of a transform already checked."""
    out = np.eye(4)
    out[:3, :3] = H[:3, :3].T
    out[:3, 3] = -H[:3, :3].T @ H[:3, 3]
    return out


def compose(*transforms) -> np.ndarray:
    """The product of transforms, left to right: ``compose(aHb, bHc) = aHc``.

    Parameters
    ----------
    *transforms : array_like, shape (4, 4)
        One or more rigid transforms.

    Returns
    -------
    numpy.ndarray, shape (4, 4)

    Raises
    ------
    TypeError, ValueError
        As :func:`as_transform` for any of them (named by its position); ValueError for
        none at all.
    """
    if not transforms:
        raise ValueError("compose needs at least one transform, got none")
    out = np.eye(4)
    for k, H in enumerate(transforms):
        out = out @ as_transform(f"transforms[{k}]", H)
    return out


def apply(H, points) -> np.ndarray:
    """Points of frame B expressed in frame A, for ᴬH_B.

    Parameters
    ----------
    H : array_like, shape (4, 4)
        ᴬH_B.
    points : array_like, shape (n, 3) or (3,)
        Points in B, m.

    Returns
    -------
    numpy.ndarray, the shape of ``points``
        The points in A, m.

    Raises
    ------
    TypeError, ValueError
        As :func:`as_transform`; for points that are not real numbers (TypeError) or not
        of shape (n, 3) or (3,) (ValueError).
    """
    H = as_transform("H", H)
    P = _checks.real_values("points", points, unit="m")
    if P.shape[-1:] != (3,) or P.ndim > 2:
        raise ValueError(f"points must have shape (n, 3) or (3,), m, got {P.shape}")
    return P @ H[:3, :3].T + H[:3, 3]


def pose_vector(H) -> np.ndarray:
    """The pose vector ``(x, y, z, rx, ry, rz)`` of a transform: m, then rad.

    Parameters
    ----------
    H : array_like, shape (4, 4)

    Returns
    -------
    numpy.ndarray, shape (6,)
        The translation, m, and the rotation vector, rad (angle at most π).

    Raises
    ------
    TypeError, ValueError
        As :func:`as_transform`.
    """
    H = as_transform("H", H)
    return np.concatenate([H[:3, 3], Rotation.from_matrix(H[:3, :3]).as_rotvec()])


def from_pose_vector(p) -> np.ndarray:
    """The transform of a pose vector ``(x, y, z, rx, ry, rz)`` (m, rad).

    Parameters
    ----------
    p : array_like, shape (6,)

    Returns
    -------
    numpy.ndarray, shape (4, 4)

    Raises
    ------
    TypeError
        If ``p`` does not hold real numbers.
    ValueError
        If it is not six finite values.
    """
    p = _vector("p", p, 6, "m and rad")
    return transform(Rotation.from_rotvec(p[3:]), p[:3])


def rpy(H) -> np.ndarray:
    """Roll, pitch and yaw of a transform's rotation, rad, for display.

    Parameters
    ----------
    H : array_like, shape (4, 4)

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``(roll, pitch, yaw)`` with R = R_z(yaw) · R_y(pitch) · R_x(roll); pitch in
        [-π/2, π/2]. At pitch ±π/2 (gimbal lock) roll and yaw are not unique: yaw is
        then 0.

    Raises
    ------
    TypeError, ValueError
        As :func:`as_transform`.
    """
    H = as_transform("H", H)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy's gimbal-lock warning: stated above
        yaw, pitch, roll = Rotation.from_matrix(H[:3, :3]).as_euler("ZYX")
    return np.array([roll, pitch, yaw])


def difference(H, desired) -> np.ndarray:
    """The difference of a pose from a desired one, ΔH = H · H_d⁻¹ (Fig. 5).

    Parameters
    ----------
    H : array_like, shape (4, 4)
        The measured pose, for example ᶜĤ_o.
    desired : array_like, shape (4, 4)
        The desired pose H_d, in the same frames.

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ΔH: the identity when the two agree; ``ΔH · H_d = H``.

    Raises
    ------
    TypeError, ValueError
        As :func:`as_transform` for either.
    """
    return compose(H, inverse(as_transform("desired", desired)))


def transform_error(H, reference) -> tuple[float, float]:
    """How far a transform is from a reference one between the same frames: the angle
    of the rotation that takes one orientation to the other, and the distance between
    their translations.

    Parameters
    ----------
    H, reference : array_like, shape (4, 4)
        Rigid transforms, m.

    Returns
    -------
    rotation : float
        rad, 0 to π.
    translation : float
        m.

    Raises
    ------
    TypeError, ValueError
        As :func:`as_transform` for either.
    """
    H, reference = as_transform("H", H), as_transform("reference", reference)
    angle = float(np.linalg.norm(Rotation.from_matrix(H[:3, :3] @ reference[:3, :3].T).as_rotvec()))
    return angle, float(np.linalg.norm(H[:3, 3] - reference[:3, 3]))


def average(transforms, weights=None) -> np.ndarray:
    """The mean of several poses: the weighted mean translation and the rotation that
    minimises the weighted sum of squared chordal distances (scipy's
    :meth:`~scipy.spatial.transform.Rotation.mean`).

    Parameters
    ----------
    transforms : array_like, shape (n, 4, 4)
        Rigid transforms between the same two frames, 1 to :data:`MAX_POSES` of them.
    weights : array_like, shape (n,), optional
        Non-negative weights, not all zero (default: equal).

    Returns
    -------
    numpy.ndarray, shape (4, 4)

    Raises
    ------
    TypeError
        If ``transforms`` or ``weights`` does not hold real numbers.
    ValueError
        If ``transforms`` is not of shape (n, 4, 4) with n from 1 to ``MAX_POSES``, one
        of them is not a rigid transform, or the weights are of the wrong length,
        negative, not finite or all zero.
    """
    T = _checks.real_values("transforms", transforms, unit="m", max_size=16 * MAX_POSES)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) == 0:
        raise ValueError(f"transforms must have shape (n, 4, 4) with n >= 1, got {T.shape}")
    for k in range(len(T)):
        as_transform(f"transforms[{k}]", T[k])
    if weights is None:
        w = np.ones(len(T))
    else:
        w = _checks.real_values("weights", weights)
        if w.shape != (len(T),):
            raise ValueError(f"weights must hold one value per transform ({len(T)}), got shape {w.shape}")
        if (w < 0).any() or not w.sum() > 0:
            raise ValueError(f"weights must be >= 0 and not all zero, got {np.round(w, 6).tolist()[:5]}")
    mean_rotation = Rotation.from_matrix(T[:, :3, :3]).mean(weights=w)
    return transform(mean_rotation, (w[:, None] * T[:, :3, 3]).sum(axis=0) / w.sum())
