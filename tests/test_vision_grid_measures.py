"""The compiled grid tests (``_fast.grid_measures``) against an independent computation.

The reference below gets each quantity another way: the homography from OpenCV, the
nodes' images through ``cv2.perspectiveTransform``, the local affine view by finite
differences of that mapping (not the kernel's closed-form Jacobian), each spot's second
moments from rotation matrices, and the lopsidedness scale from ``numpy.linalg.lstsq``.
"""

import cv2
import numpy as np
import pytest

from labkit.vision import Camera, DotGrid, _fast, detect_spots, render, target_pose
from labkit.vision.grid import AREA_TOLERANCE, ROUNDNESS_TOLERANCE, grid_spots


def _map(H, xy):
    return cv2.perspectiveTransform(np.asarray(xy, np.float64).reshape(-1, 1, 2), H).reshape(-1, 2)


def reference(P, areas, roundness, semi, angle, rows, cols, area_tol, round_tol):
    n = rows * cols
    lattice = np.array([[k % cols, k // cols] for k in range(n)], float)
    corners = lattice[[0, cols - 1, n - 1, n - cols]]
    H = cv2.getPerspectiveTransform(corners.astype(np.float32), P[[0, cols - 1, n - 1, n - cols]].astype(np.float32))
    H = H.astype(np.float64)
    node = _map(H, lattice)
    eps = 1e-6
    Ju = (_map(H, lattice + [eps, 0]) - _map(H, lattice - [eps, 0])) / (2 * eps)
    Jv = (_map(H, lattice + [0, eps]) - _map(H, lattice - [0, eps])) / (2 * eps)
    J = np.stack([Ju, Jv], axis=2)  # J[k] = d(u, v) / d(X, Y)
    cell = np.abs(np.linalg.det(J))
    dev = np.max(np.abs(node - P).max(axis=1) / np.sqrt(cell))
    a = areas / cell
    da, dr = np.abs(a / a.mean() - 1), np.abs(roundness / roundness.mean() - 1)
    worst = int(np.argmax(np.maximum(da / area_tol, dr / round_tol)))
    C = np.empty((n, 2, 2))
    for k in range(n):
        R = np.array([[np.cos(angle[k]), -np.sin(angle[k])], [np.sin(angle[k]), np.cos(angle[k])]])
        l0 = semi[k] ** 2 / 4
        C[k] = R @ np.diag([l0, l0 * roundness[k] ** 2]) @ R.T
    M = J @ np.transpose(J, (0, 2, 1))
    aniso = lambda S: np.stack([(S[:, 0, 0] - S[:, 1, 1]) / 2, S[:, 0, 1]], axis=1)  # noqa: E731
    aC, aM = aniso(C), aniso(M)
    scale = np.linalg.lstsq(aM.reshape(-1, 1), aC.reshape(-1), rcond=None)[0][0] if np.any(aM) else 0.0
    e = np.linalg.norm(aC - scale * aM, axis=1) / np.trace(C, axis1=1, axis2=2)
    return dev, worst, da[worst], dr[worst], int(np.argmax(e)), e.max(), np.median(e)


CAM = Camera.pal()


@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_grid_measures_equal_an_independent_computation(seed):
    rng = np.random.default_rng(seed)
    shape = [(5, 5), (4, 6), (3, 7)][seed % 3]
    target = DotGrid(*shape, 0.02, 0.01)
    pose = target_pose(0.5, rng.uniform(0, np.radians(45)), rng.uniform(0, 6.3), rng.uniform(0, 6.3))
    frame = render(CAM, target, pose, rng=rng, noise=2.0, blur=0.8)
    spots = grid_spots(frame.image, shape)
    args = [np.ascontiguousarray(v, np.float64) for v in
            (spots.centroids, spots.areas, spots.roundness, spots.semi_axis, spots.angle)]
    # one spot made unlike the others, so that "worst" and "lopsided" are not ties
    args[1][3] *= 1.3
    args[2][5] *= 0.8
    got = _fast.grid_measures(*args, *shape, AREA_TOLERANCE, ROUNDNESS_TOLERANCE)
    want = reference(*args, *shape, AREA_TOLERANCE, ROUNDNESS_TOLERANCE)
    # OpenCV's getPerspectiveTransform takes float32 points (3e-5 px at 400 px): the
    # reference's homography is good to about 1e-5 of a cell and 1e-4 relative
    for g, w, name in zip(got, want, ("dev", "worst", "area_dev", "round_dev", "lopsided", "skew", "typical")):
        assert g == pytest.approx(w, rel=1e-4, abs=1e-5), name
    assert detect_spots(frame.image).centroids.shape[0] >= shape[0] * shape[1]
