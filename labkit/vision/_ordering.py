"""The ordering of a dot grid's points, from the points alone (for :mod:`labkit.vision.grid`).

The corner homography, the lattice fit and its retries, the residual and ambiguity
tests, the rotations a grid's shape allows and the choice among them; the module
docstring of :mod:`labkit.vision.grid` describes the method. Everything public here is
re-exported by :mod:`labkit.vision.grid`.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from labkit import _checks
from labkit.vision import _fast
from labkit.vision.target import MAX_SPOTS

__all__ = ["GridNotFound", "order_grid", "grid_rotations", "match_rotation", "homography_residual", "lattice",
           "LATTICE_TOLERANCE", "RESIDUAL_TOLERANCE", "RESIDUAL_GATE", "TIE_BAND", "MAX_POINTS"]

#: its lattice node. Perspective is exact under a homography; the slack is for lens
#: distortion and centroid errors. A third of a cell leaves any wrong node at least two
#: thirds of a cell away.
LATTICE_TOLERANCE = 0.33
#: Largest residual, in grid cells, of the least-squares homography through every spot.
#: Correct grids measure at most 0.014 cell on the four ViSP photographs and 0.081 for a
#: 7×9 grid behind a strong barrel lens (k1 = −0.35); one spot 3 px off in a 38 px cell
#: is 0.08.
RESIDUAL_TOLERANCE = 0.1
#: The cheap test that decides whether the least-squares residual is computed: the
#: corner homography is itself a homography, so when it puts every spot within this of
#: its node the best one does too, and the least-squares one (which spreads the error
#: over all spots instead of pinning the corners) within about twice this: the
#: tolerance. Clean synthetic grids measure at most 0.008 cell.
RESIDUAL_GATE = RESIDUAL_TOLERANCE / 2
#: Width, in px of ``u + v``, of the band in which two corners count as tied for
#: "nearest the top-left" in the documented order: outside it the choice is stable
#: against centroid noise (a few hundredths of a px); inside it (a square grid turned
#: by about 45°) either may be returned, so pass ``reference=`` to follow a grid.
TIE_BAND = 0.5
#: Most points :func:`order_grid` (and :func:`homography_residual`) accepts. A blob on
#: the outline is searched for by refitting without each hull vertex, work that can
#: grow with the square of the points; ten thousand blobs is far more than any image of
#: a grid holds.
MAX_POINTS = 10_000


def _shape(shape) -> tuple[int, int]:
    """A grid's ``(rows, cols)``, checked, with at most ``MAX_SPOTS`` spots."""
    rows, cols = _checks.grid_shape(shape)
    _checks.work("shape", rows * cols, MAX_SPOTS, "spots")
    return rows, cols


class GridNotFound(Exception):
    """No grid of the requested shape in the image.

    Parameters
    ----------
    reason : str
        Which test failed, in words.
    n_spots : int
        Spots found.
    expected : int
        Spots the grid has.
    at_border : int
        Blobs left out at the image border.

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

    Raises
    ------
    TypeError
        If ``shape`` is not a pair of integers.
    ValueError
        If a side is below 2, or the grid has more than ``MAX_SPOTS`` spots.
    """
    return list(_rotations(*_shape(shape)))


@lru_cache(maxsize=64)
def _rotations(rows: int, cols: int) -> tuple:
    k = np.arange(rows * cols).reshape(rows, cols)
    rots = [np.rot90(k, i).ravel() for i in range(4)] if rows == cols else [k.ravel(), k[::-1, ::-1].ravel()]
    for r in rots:
        r.flags.writeable = False
    return tuple(rots)


def match_rotation(points, reference, shape) -> tuple[np.ndarray, float, float]:
    """The rotation of a grid nearest a reference, and how near.

    Parameters
    ----------
    points : numpy.ndarray, shape (rows*cols, 2)
        A grid in grid order (some rotation of the reference's numbering), px.
    reference : numpy.ndarray, shape (rows*cols, 2)
        The same grid's earlier positions in the numbering to keep, px; rows of NaN
        (spots not known) are left out.
    shape : (int, int)
        ``(rows, cols)``.

    Returns
    -------
    perm : numpy.ndarray, shape (rows*cols,)
        Index array: ``points[perm]`` is numbered like ``reference``.
    cost : float
        Mean distance, px, between ``points[perm]`` and the known reference points
        (``inf`` when none is known).
    runner_up : float
        The same for the next best rotation: a runner-up close to ``cost`` means the
        choice is a guess.

    Raises
    ------
    TypeError
        If ``shape`` is not a pair of integers, or the points hold other than real
        numbers.
    ValueError
        If ``shape`` is not a valid grid, or ``points`` (finite) or ``reference``
        (finite or NaN) is not of shape (rows*cols, 2).
    """
    rows, cols = _shape(shape)
    points = _checks.points("points", points, count=rows * cols)
    return _match_rotation(points, _checks.points("reference", reference, count=rows * cols, allow_nan=True),
                           (rows, cols))


@lru_cache(maxsize=64)
def _rotation_stack(rows: int, cols: int) -> np.ndarray:
    return np.array(_rotations(rows, cols))


def _match_rotation(points, ref, shape):
    rots = _rotations(*shape)
    cost = _fast.rotation_costs(np.ascontiguousarray(points, dtype=float), np.ascontiguousarray(ref, dtype=float),
                                _rotation_stack(*shape))
    if np.isnan(cost[0]):
        return rots[0], float("inf"), float("inf")
    best = int(np.argmin(cost))
    return rots[best], float(cost[best]), float(np.delete(cost, best).min())


def lattice(rows: int, cols: int) -> np.ndarray:
    """The integer lattice ``(col, row)`` of a rows×cols grid in grid order.

    Parameters
    ----------
    rows, cols : int
        The grid's rows and columns, each at least 1, with at most ``MAX_SPOTS``
        nodes.

    Returns
    -------
    numpy.ndarray, shape (rows*cols, 2), read-only
        Node ``k = row * cols + col`` at ``(col, row)``, in cells.

    Raises
    ------
    TypeError
        If ``rows`` or ``cols`` is not an integer.
    ValueError
        If one is below 1, or the lattice has more than ``MAX_SPOTS`` nodes.
    """
    rows = _checks.integer("rows", rows, minimum=1)
    cols = _checks.integer("cols", cols, minimum=1)
    _checks.work("lattice", rows * cols, MAX_SPOTS, "nodes")
    return _lattice(rows, cols)


@lru_cache(maxsize=64)
def _lattice(rows: int, cols: int) -> np.ndarray:
    r, c = np.divmod(np.arange(rows * cols), cols)
    out = np.stack([c, r], axis=1).astype(np.float64)
    out.flags.writeable = False
    return out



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
    """Fit of ``points`` to the lattice through ``corners``: (order or None, reason,
    badness = nodes empty or doubly taken, largest distance of a spot from its node)."""
    rows, cols = shape
    target = np.array([[0, 0], [cols - 1, 0], [cols - 1, rows - 1], [0, rows - 1]], np.float32)
    H = cv2.getPerspectiveTransform(points[corners].astype(np.float32), target)
    q = cv2.perspectiveTransform(points.reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
    node = np.rint(q)
    off = np.abs(q - node).max(axis=1)
    near = off <= LATTICE_TOLERANCE
    inside = (node[:, 0] >= 0) & (node[:, 0] < cols) & (node[:, 1] >= 0) & (node[:, 1] < rows)
    on = near & inside
    k = (node[on, 1] * cols + node[on, 0]).astype(int)
    counts = np.bincount(k, minlength=rows * cols)
    empty, double = int((counts == 0).sum()), int((counts > 1).sum())
    if double:
        return None, "two spots fall on the same grid node", empty + double, np.inf
    if empty:
        return None, (f"{empty} grid node(s) have no spot within {LATTICE_TOLERANCE} cell of them"), empty, np.inf
    order = np.empty(rows * cols, dtype=int)
    order[k] = on.nonzero()[0]
    return order, "", 0, float(off[on].max())


def _fit(pts, shape):
    """Both starts of the hull's corners (the hull gives them in screen-clockwise order
    but not which one is (0, 0) nor, for rows != cols, which side is a row)."""
    corners = _hull_corners(pts)
    if corners is None:
        return None, "the spots are collinear", np.inf, np.inf
    best = (None, "", np.inf, np.inf)
    for start in (0, 1):
        order, why, bad, dev = _lattice_fit(pts, np.roll(corners, -start), shape)
        if order is not None:
            return order, why, bad, dev
        if bad < best[2]:
            best = (order, why, bad, dev)
    return best


def _fmt(p) -> str:
    return f"({p[0]:.0f}, {p[1]:.0f})"


def _fit_without_extras(pts, shape, need, why):
    """Retry a failed fit leaving out each hull vertex in turn (a surplus blob on the
    outline spoils the corners). One level only: a fit found after leaving out two
    points could as well have left out a real spot. Returns (order, reason)."""
    hull = cv2.convexHull(pts.astype(np.float32), returnPoints=False).ravel()
    found, best = [], (np.inf, None)
    for v in hull:
        keep = np.delete(np.arange(len(pts)), v)
        order, _, bad, _ = _fit(pts[keep], shape)
        if order is None:
            if bad < best[0]:
                best = (bad, v)
            continue
        if len(keep) > need:
            try:
                _check_unambiguous(pts[keep], order, shape)
            except GridNotFound as exc:
                return None, exc.reason
        found.append(keep[order])
    if found:
        first = set(found[0].tolist())
        if any(set(f.tolist()) != first for f in found[1:]):
            return None, "ambiguous: more than one grid fits, leaving out different blobs on its outline"
        return found[0], ""
    if best[1] is None:
        return None, why
    return None, f"{why}; possible extra blob at {_fmt(pts[best[1]])}"


def _check_unambiguous(pts, order, shape):
    """With surplus points, no other grid may fit once a chosen corner is left out."""
    rows, cols = shape
    need = rows * cols
    for c in dict.fromkeys(order[[0, cols - 1, need - 1, need - cols]].tolist()):
        keep = np.delete(np.arange(len(pts)), c)
        if _fit(pts[keep], shape)[0] is not None:
            raise GridNotFound(
                f"ambiguous: another {rows}x{cols} grid fits without the spot at {_fmt(pts[c])} "
                "(extra blobs along the grid's outline)", len(pts), need)


def _check_residual(ordered, shape, dev, n_spots):
    """The least-squares residual test, run when the corner fit's ``dev`` says so."""
    if dev <= RESIDUAL_GATE:
        return
    r = _homography_residual(ordered, _lattice(*shape))
    if r > RESIDUAL_TOLERANCE:
        rows, cols = shape
        raise GridNotFound(
            f"the spots are not a projected {rows}x{cols} grid: the least-squares homography leaves "
            f"a spot {r:.2f} cell off its node (tolerance {RESIDUAL_TOLERANCE}); a biased or extra spot?",
            n_spots, rows * cols)


def _check_points(points) -> np.ndarray:
    pts = _checks.points("points", points, allow_nan=True, max_count=MAX_POINTS)
    if not np.isfinite(pts).all():
        bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
        raise ValueError(f"points must be finite; rows {bad[:5].tolist()} hold NaN or inf "
                         "(leave spots that were not measured out)")
    return pts


def _check_reference(reference, shape):
    """``reference`` as a (rows*cols, 2) array (NaN rows allowed), or None."""
    if reference is None:
        return None
    return _checks.points("reference", reference, count=shape[0] * shape[1], allow_nan=True)


def _pick_rotation(pts, order, shape, reference):
    rows, cols = shape
    need = rows * cols
    if reference is not None:
        perm, _, _ = _match_rotation(pts[order], reference, shape)
        return order[perm]
    # Among the rotations the shape allows, the one starting nearest the top-left; the
    # first spot of each rotation is one of the grid's corners.
    corner_k = [0, cols - 1, need - 1, need - cols] if rows == cols else [0, need - 1]
    first = pts[order[corner_k]]
    best = min(range(len(corner_k)), key=lambda i: (first[i, 0] + first[i, 1], first[i, 1]))
    return order[_rotations(rows, cols)[best]] if best else order


def order_grid(points, shape, reference=None) -> np.ndarray:
    """Put spot positions in grid order.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Spot centres, px, finite, n >= rows*cols (extra points off the grid's nodes are
        allowed; one that makes the grid ambiguous is an error).
    shape : (int, int)
        ``(rows, cols)``, each >= 2.
    reference : array_like, shape (rows*cols, 2), optional
        Earlier positions of the same grid (NaN rows allowed): the rotation nearest them
        is returned instead of the top-left rule of the module docstring.

    Returns
    -------
    numpy.ndarray, shape (rows*cols,)
        Indices into ``points``, in the order described in the module docstring.

    Raises
    ------
    GridNotFound
        With the test that failed.
    TypeError
        For a ``shape`` that is not a pair of integers, or points that are not real
        numbers.
    ValueError
        For points of the wrong shape, not finite or more than :data:`MAX_POINTS`, a
        ``reference`` of the wrong shape, or a bad ``shape``.
    """
    rows, cols = _shape(shape)
    pts = _check_points(points)
    return _order_grid(pts, (rows, cols), _check_reference(reference, (rows, cols)))


def _order_grid(pts, shape, reference) -> np.ndarray:
    """:func:`order_grid` on checked arguments."""
    rows, cols = shape
    need = rows * cols
    if len(pts) < need:
        raise GridNotFound("too few spots", len(pts), need)
    order, why, _, dev = _fit(pts, (rows, cols))
    if order is None and len(pts) > need:
        first_why = why
        order, why = _fit_without_extras(pts, (rows, cols), need, why)
        dev = np.inf  # through the full residual test below
        if order is not None and len(pts) > need + 1:
            # With two or more surplus points a grid found this way may hold one of
            # them in place of a real spot (4 in 3,000 random poses of a 2×6 grid with
            # two blobs by its outline): name the candidates, do not guess.
            off = np.setdiff1d(np.arange(len(pts)), order)
            order, why = None, f"{first_why}; possible extra blobs among {', '.join(_fmt(pts[i]) for i in off)}"
    if order is None:
        reason = why if why.startswith(("the spots are", "ambiguous")) else \
            f"the spots do not form a {rows}x{cols} grid: {why}"
        raise GridNotFound(reason, len(pts), need)
    if len(pts) > need:
        _check_unambiguous(pts, order, (rows, cols))
    _check_residual(pts[order], (rows, cols), dev, len(pts))
    return _pick_rotation(pts, order, (rows, cols), reference)


@lru_cache(maxsize=64)
def _rotation_table(rows: int, cols: int) -> np.ndarray:
    """:func:`grid_rotations` as one (n_rotations, rows*cols) array, for the kernel."""
    out = np.stack(_rotations(rows, cols))
    out.flags.writeable = False
    return out


def homography_residual(src: np.ndarray, dst: np.ndarray) -> float:
    """Largest residual, in ``dst`` units, of the least-squares homography src → dst.

    Parameters
    ----------
    src, dst : numpy.ndarray, shape (n, 2)
        Matched points, n >= 4 (e.g. :func:`detect_grid`'s output and
        :func:`lattice`).

    Returns
    -------
    float
        ``max |H(src) - dst|`` over the points and both coordinates, for the homography
        ``H`` of ``cv2.findHomography`` (all points, no RANSAC); ``inf`` when OpenCV
        finds none.

    Raises
    ------
    TypeError
        If a coordinate is not a real number.
    ValueError
        If ``src`` and ``dst`` are not finite (n, 2) arrays of the same length, with
        4 to :data:`MAX_POINTS` points.
    """
    src = _checks.points("src", src, max_count=MAX_POINTS)
    dst = _checks.points("dst", dst, count=len(src))
    if len(src) < 4:
        raise ValueError(f"a homography needs at least 4 matched points, got {len(src)}")
    return _homography_residual(src, dst)


def _homography_residual(src: np.ndarray, dst: np.ndarray) -> float:
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    H, _ = cv2.findHomography(src, dst, 0)
    if H is None:
        return float("inf")
    q = cv2.perspectiveTransform(src.reshape(-1, 1, 2), H).reshape(-1, 2)
    return float(np.abs(q - dst).max())


# Lattice neighbours (:func:`lattice_groups`): at most this many times the smaller of the
# two spots' own spacings apart (a grid's row and column neighbours are one spacing
# apart, its diagonal ones 1.41: left out; perspective at 35° of tilt changes the
# spacing along a row by about 10 % between neighbours) ...
NEIGHBOUR = 1.3
# ... and alike: area (and depth, when known) within this factor of each other
# (neighbouring spots of a grid differ by a few per cent; a clutter blob as near and as
# dark and as large is rare).
ALIKE = 2.0


def lattice_groups(centres, sizes, need: int, depths=None, alike: float = ALIKE) -> list:
    """Groups of spots that could be a grid, among the blobs of a cluttered scene.

    Two spots are *lattice neighbours* when they are about one spacing apart (at most
    :data:`NEIGHBOUR` times the smaller of their own spacings, each the mean distance to
    its two nearest spots) and alike (size, and depth when given, within ``alike`` of
    each other). Every spot of a grid has two such neighbours at least (a corner has
    two); a blob that has fewer is not one of its spots, and going, it may leave another
    with fewer: those are left out until none is. The groups are what is left,
    connected through lattice neighbours, with at least ``need`` spots each, the
    smallest first, as arrays of indices.

    Parameters
    ----------
    centres : ndarray, shape (n, 2)
        The spots' centres, px.
    sizes : ndarray, shape (n,)
        Their areas, px².
    need : int
        Spots in the grid.
    depths : ndarray, shape (n,), optional
        How much darker (brighter) each spot is than its background, grey levels.
    alike : float
        The largest ratio of two neighbours' sizes (and depths).

    Returns
    -------
    list of ndarray
    """
    c = np.ascontiguousarray(centres, float)
    if len(c) < 3:
        return []
    sizes = np.ascontiguousarray(sizes, float)
    depths = np.zeros(0) if depths is None else np.ascontiguousarray(depths, float)
    label, count = _fast.lattice_labels(c, sizes, depths, NEIGHBOUR, float(alike))
    order = np.argsort(label, kind="stable")
    bounds = np.searchsorted(label[order], np.arange(count + 1))
    groups = [order[bounds[g]:bounds[g + 1]] for g in range(count)]
    return sorted((g for g in groups if len(g) >= need), key=len)
