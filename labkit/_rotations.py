"""Rotation vectors and matrices in compiled code: one home for the pose refinement's
kernels and for the hot paths of the 6-DOF loop.

:func:`labkit.geometry.pose_vector` and :func:`~labkit.geometry.from_pose_vector` are the
checked, public conversions (scipy's ``Rotation``); these are the same formulas for
callers that have already checked their arrays and call them thousands of times.
"""

import numpy as np
from numba import njit

__all__ = ["rotation_into", "rotation", "rotation_vector"]


@njit(cache=True, error_model="numpy")
def rotation_into(r, R):
    """``R`` := the rotation matrix of the rotation vector ``r`` (Rodrigues' formula)."""
    theta = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    if theta < 1e-12:
        kx, ky, kz, s, c1 = r[0], r[1], r[2], 1.0, 0.0  # first order: I + [r]x
    else:
        kx, ky, kz = r[0] / theta, r[1] / theta, r[2] / theta
        s, c1 = np.sin(theta), 1 - np.cos(theta)
    R[0, 0] = 1 - c1 * (ky * ky + kz * kz)
    R[1, 1] = 1 - c1 * (kx * kx + kz * kz)
    R[2, 2] = 1 - c1 * (kx * kx + ky * ky)
    R[0, 1], R[1, 0] = c1 * kx * ky - s * kz, c1 * kx * ky + s * kz
    R[0, 2], R[2, 0] = c1 * kx * kz + s * ky, c1 * kx * kz - s * ky
    R[1, 2], R[2, 1] = c1 * ky * kz - s * kx, c1 * ky * kz + s * kx


@njit(cache=True, error_model="numpy")
def rotation(r):
    """The rotation matrix of a rotation vector."""
    R = np.empty((3, 3))
    rotation_into(r, R)
    return R


@njit(cache=True, error_model="numpy")
def rotation_vector(R):
    """The rotation vector of a rotation matrix (the inverse of :func:`rotation`)."""
    cos = min(max((R[0, 0] + R[1, 1] + R[2, 2] - 1) / 2, -1.0), 1.0)
    theta = np.arccos(cos)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-6:
        return w / 2  # sin θ ≈ θ
    if theta < np.pi - 1e-3:
        return w * (theta / (2 * np.sin(theta)))
    # Near a half turn the skew part vanishes: the axis from R + I = 2 k kᵀ (near θ = π).
    B = (R + np.eye(3)) / 2
    k = np.argmax(np.array([B[0, 0], B[1, 1], B[2, 2]]))
    axis = B[:, k] / np.sqrt(max(B[k, k], 1e-300))
    if axis @ w < 0:
        axis = -axis
    return axis * theta
