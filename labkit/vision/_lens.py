"""OpenCV's lens distortion, compiled: the one coding of the formula, for the camera's
projection (:meth:`labkit.vision.Camera.distort`, the renderer) and the pose refinement
(:mod:`labkit.vision.pose`).

With ``r² = x² + y²`` of the ideal normalised coordinates and the coefficients
``(k1, k2, p1, p2, k3, k4, k5, k6)`` (OpenCV's order, missing ones zero)::

    radial = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)
    x'' = x radial + 2 p1 x y + p2 (r² + 2 x²)
    y'' = y radial + p1 (r² + 2 y²) + 2 p2 x y
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["distort_xy", "distort", "coefficients"]


def coefficients(dist) -> np.ndarray:
    """The eight coefficients of a camera's ``dist`` tuple (4, 5 or 8 of them), float64."""
    d = np.zeros(8)
    d[: len(dist)] = dist
    return d


@njit(cache=True, error_model="numpy")
def distort_xy(x, y, d):
    """The distorted ``(x'', y'')`` of one ideal normalised point (module docstring)."""
    r2 = x * x + y * y
    radial = (1 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]))) / (1 + r2 * (d[5] + r2 * (d[6] + r2 * d[7])))
    xd = x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x)
    yd = y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y
    return xd, yd


@njit(cache=True, error_model="numpy")
def distort(xy, d):
    """:func:`distort_xy` of every row of ``xy`` (n, 2)."""
    out = np.empty_like(xy)
    for i in range(xy.shape[0]):
        out[i, 0], out[i, 1] = distort_xy(xy[i, 0], xy[i, 1], d)
    return out
