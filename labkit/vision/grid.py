"""Dot-grid detection: the template's spots, in grid order, or a reason why not.

Order. Points come row by row, ``k = row * cols + col``, as the template numbers its
spots (:class:`labkit.vision.DotGrid`), seen from the template's printed face (a camera
cannot see it mirrored). The image alone cannot tell a 5×5 grid from itself turned a
quarter turn, nor a rows×cols one from itself turned half a turn, so among those
rotations the one returned is the one whose first spot (row 0, column 0) is nearest the
image's top-left corner: the smallest ``u + v`` (then the smallest ``v``). With no
rotation the first row is along the top and its first spot at the left. Matching to a
template whose spots are told apart (a pose estimate, a tracker) is left to the caller.

Method. The grid's four corners are the four sharpest turns of the convex hull of the
spots; the homography that takes them to the corners of the integer lattice must then
take *every* spot to within a third of a cell of a lattice node, a different node for
each, every node taken. The order is read off those nodes, so it cannot be wrong
unless the spots themselves were a different grid: a misplaced corner moves the
homography and with it spots by whole fractions of a cell off their nodes. The answer
is either right or a :class:`GridNotFound` that says which test failed.
(:func:`homography_residual` measures how far a set of points is from a projected
grid, for a stricter check by the caller.)
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from labkit import params
from labkit.vision._checks import check_image, check_polarity, check_shape
from labkit.vision.spots import Spots, detect_spots

__all__ = ["GridNotFound", "detect_grid", "grid_spots", "order_grid", "grid_rotations", "homography_residual",
           "LATTICE_TOLERANCE"]

#: The template's shape, (rows, cols): 5×5 spots (§2.2).
PAPER_GRID = (int(params.GRID_ROWS), int(params.GRID_COLS))
#: Largest distance, in grid cells, between a spot mapped by the corner homography and
#: its lattice node. Perspective is exact under a homography; the slack is for lens
#: distortion and centroid errors. A third of a cell leaves any wrong node at least two
#: thirds of a cell away.
LATTICE_TOLERANCE = 0.33


class GridNotFound(Exception):
    """No grid of the requested shape in the image.

    Attributes
    ----------
    reason : str
        Which test failed, in words.
    n_spots : int
        Spots found (after leaving out blobs unlike the others).
    expected : int
        ``rows * cols``.
    at_border : int
        Blobs left out because they touch the image border.
    """

    def __init__(self, reason: str, n_spots: int, expected: int, at_border: int = 0):
        self.reason = reason
        self.n_spots = n_spots
        self.expected = expected
        self.at_border = at_border
        border = f", {at_border} more at the image border" if at_border else ""
        super().__init__(f"{reason} (found {n_spots} spots{border}; a grid needs {expected})")


def grid_rotations(shape) -> list[np.ndarray]:
    """The re-orderings of a grid that its shape cannot tell apart (rotations only).

    Parameters
    ----------
    shape : (int, int)
        ``(rows, cols)``.

    Returns
    -------
    list of numpy.ndarray, each shape (rows*cols,)
        Index arrays ``p`` such that ``points[p]`` is the same grid, turned; the first
        is the identity. Four for a square grid, two otherwise.
    """
    return list(_rotations(*check_shape(shape)))


@lru_cache(maxsize=64)
def _rotations(rows: int, cols: int) -> tuple:
    k = np.arange(rows * cols).reshape(rows, cols)
    rots = [np.rot90(k, i).ravel() for i in range(4)] if rows == cols else [k.ravel(), k[::-1, ::-1].ravel()]
    for r in rots:
        r.flags.writeable = False
    return tuple(rots)


def _hull_corners(points: np.ndarray) -> np.ndarray | None:
    """Indices of the four sharpest turns of the convex hull, in the image's clockwise
    order (row-major order on the screen: top-left, top-right, bottom-right, ...)."""
    hull = cv2.convexHull(points.astype(np.float32), returnPoints=False).ravel()
    if len(hull) < 4:
        return None
    p = points[hull]
    nxt = (np.arange(len(hull)) + 1) % len(hull)
    # Shoelace sign with v pointing down: positive means clockwise on the screen.
    area = np.sum(p[:, 0] * p[nxt, 1] - p[nxt, 0] * p[:, 1])
    if area < 0:
        hull, p = hull[::-1], p[::-1]
    e_out = p[nxt] - p
    e_in = e_out[nxt - 2]  # the edge before each vertex (index -1 for the first)
    turn = np.arctan2(e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0],
                      (e_in * e_out).sum(axis=1))
    four = np.sort(np.argsort(-turn)[:4])
    return hull[four]


def _lattice_fit(points, corners, shape):
    """Lattice indices of ``points`` if the homography from ``corners`` fits, else a reason."""
    rows, cols = shape
    target = np.array([[0, 0], [cols - 1, 0], [cols - 1, rows - 1], [0, rows - 1]], np.float32)
    H = cv2.getPerspectiveTransform(points[corners].astype(np.float32), target)
    q = cv2.perspectiveTransform(points.reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
    node = np.rint(q)
    near = np.abs(q - node).max(axis=1) <= LATTICE_TOLERANCE
    inside = (node[:, 0] >= 0) & (node[:, 0] < cols) & (node[:, 1] >= 0) & (node[:, 1] < rows)
    on = near & inside
    k = (node[on, 1] * cols + node[on, 0]).astype(int)
    counts = np.bincount(k, minlength=rows * cols)
    if counts.max(initial=0) > 1:
        return None, "two spots fall on the same grid node"
    if (counts == 0).any():
        return None, (f"{int((counts == 0).sum())} grid node(s) have no spot within "
                      f"{LATTICE_TOLERANCE} cell of them")
    order = np.empty(rows * cols, dtype=int)
    order[k] = on.nonzero()[0]
    return order, ""


def order_grid(points, shape) -> np.ndarray:
    """Put spot positions in grid order.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Spot centres, px, n >= rows*cols (extra points off the grid's nodes are allowed
        when they do not lie on its outline).
    shape : (int, int)
        ``(rows, cols)``, each >= 2.

    Returns
    -------
    numpy.ndarray, shape (rows*cols,)
        Indices into ``points``, in the order described in the module docstring.

    Raises
    ------
    GridNotFound
        With the test that failed.
    """
    rows, cols = check_shape(shape)
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
    need = rows * cols
    if len(pts) < need:
        raise GridNotFound("too few spots", len(pts), need)
    corners = _hull_corners(pts)
    if corners is None:
        raise GridNotFound("the spots are collinear", len(pts), need)
    order, why = None, ""
    # The hull gives the corners in screen-clockwise order but not which one is (0, 0)
    # nor, for rows != cols, which side is a row: two starts cover both.
    for start in (0, 1):
        order, why = _lattice_fit(pts, np.roll(corners, -start), (rows, cols))
        if order is not None:
            break
    if order is None:
        raise GridNotFound(f"the spots do not form a {rows}x{cols} grid: {why}", len(pts), need)
    # Among the rotations the shape allows, the one starting nearest the top-left; the
    # first spot of each rotation is one of the grid's corners.
    corner_k = [0, cols - 1, need - 1, need - cols] if rows == cols else [0, need - 1]
    first = pts[order[corner_k]]
    best = min(range(len(corner_k)), key=lambda i: (first[i, 0] + first[i, 1], first[i, 1]))
    return order[grid_rotations((rows, cols))[best]] if best else order


@lru_cache(maxsize=64)
def _lattice(rows: int, cols: int) -> np.ndarray:
    r, c = np.divmod(np.arange(rows * cols), cols)
    out = np.stack([c, r], axis=1).astype(np.float64)
    out.flags.writeable = False
    return out


def homography_residual(src: np.ndarray, dst: np.ndarray) -> float:
    """Largest residual, in ``dst`` units, of the least-squares homography src → dst.

    Parameters
    ----------
    src, dst : numpy.ndarray, shape (n, 2)
        Matched points, n >= 4 (e.g. :func:`detect_grid`'s output and the lattice
        ``(col, row)``).

    The direct linear transform with ``h33 = 1`` on centred, scaled coordinates (Hartley
    normalisation), solved through its normal equations (8×8); OpenCV's
    ``findHomography`` adds an iterative refinement that costs a hundred times more and
    changes nothing here.
    """
    n = len(src)
    mu = src.mean(axis=0)
    p = src - mu
    p *= np.sqrt(2) / np.sqrt((p * p).sum(axis=1)).mean()
    A = np.zeros((2 * n, 8))
    A[:n, 0:2] = p
    A[:n, 2] = 1.0
    A[n:, 3:5] = p
    A[n:, 5] = 1.0
    b = np.concatenate([dst[:, 0], dst[:, 1]])
    A[:, 6:8] = -b[:, None] * np.concatenate([p, p])
    h = np.linalg.solve(A.T @ A, A.T @ b)
    num_u = p @ h[0:2] + h[2]
    num_v = p @ h[3:5] + h[5]
    den = p @ h[6:8] + 1.0
    return float(max(np.abs(num_u / den - dst[:, 0]).max(), np.abs(num_v / den - dst[:, 1]).max()))


def _prune(spots: Spots, need: int) -> Spots:
    """Leave out blobs unlike the grid's spots when there are more than ``need``: far
    from the median size, then far from every other spot."""
    if len(spots) <= need:
        return spots
    a = spots.areas
    med = np.median(a)
    keep = (a > med / 4) & (a < med * 4)
    if keep.sum() >= need:
        spots = spots.take(keep)
    if len(spots) > need:
        c = spots.centroids
        d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(axis=2))
        np.fill_diagonal(d, np.inf)
        nn = d.min(axis=1)
        keep = nn < 2.5 * np.median(nn)
        if keep.sum() >= need:
            spots = spots.take(keep)
    return spots


def grid_spots(image, shape, polarity: str = "dark", **spot_options) -> Spots:
    """The grid's spots, in grid order (what :func:`detect_grid` returns, with sizes)."""
    image = check_image(image)
    check_polarity(polarity)
    rows, cols = check_shape(shape)
    need = rows * cols
    spots = detect_spots(image, polarity, **spot_options)
    if len(spots) == 0 and spots.image_contrast < 20:
        raise GridNotFound(
            f"the image has no contrast ({spots.image_contrast:.0f} grey levels between its darkest "
            "and brightest parts): blank, saturated or unlit", 0, need)
    spots = _prune(spots, need)
    try:
        order = order_grid(spots.centroids, (rows, cols))
    except GridNotFound as exc:
        raise GridNotFound(exc.reason, len(spots), need, spots.at_border) from None
    return spots.take(order)


def detect_grid(image, shape=PAPER_GRID, polarity: str = "dark", **spot_options) -> np.ndarray:
    """Find a rows×cols grid of spots and return their centroids in grid order.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    shape : (int, int)
        ``(rows, cols)`` of the grid, each >= 2 (default the paper's 5×5, §2.2).
    polarity : {"dark", "bright"}
        Black spots on white or white on black.
    **spot_options
        Passed to :func:`labkit.vision.detect_spots` (``downsample``, ``min_area``, ...).

    Returns
    -------
    numpy.ndarray, shape (rows*cols, 2)
        Subpixel centroids ``(u, v)``, px, row by row (see the module docstring for
        which corner comes first).

    Raises
    ------
    GridNotFound
        If the spots found do not make such a grid; the message gives how many spots
        were found and which test failed.
    TypeError, ValueError
        For an image that is not 2-D uint8, an empty image, or a bad shape.
    """
    return grid_spots(image, shape, polarity, **spot_options).centroids
