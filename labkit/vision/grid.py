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
each, every node taken. Three more tests guard against a grid that fits but is not the
template's:

* *Residual.* When the corner homography leaves some spot more than
  ``RESIDUAL_GATE`` of a cell off its node (a cheap test, run always), the
  least-squares homography through all the spots must fit each within
  ``RESIDUAL_TOLERANCE`` (:func:`homography_residual`).
* *Ambiguity.* When there are more spots than nodes, a blob next to the outline can
  take the place of a corner spot (a small grid's shifted copy then fits as well as the
  true one). Each chosen corner is dropped in turn and the fit repeated; if another grid
  fits, the answer is a :class:`GridNotFound` saying "ambiguous", not a guess.
* *Spot shape* (:func:`grid_spots`, which has the areas): a spot partly hidden, or with
  a blob touching it, has a biased centroid; its area, scaled by the local cell area,
  or its roundness then differs from the others' (``AREA_TOLERANCE``,
  ``ROUNDNESS_TOLERANCE``), or it is lopsided for the view (``SHAPE_FACTOR``), and
  the grid is refused.

When the fit fails and there are surplus spots, it is retried with each hull vertex
left out (a blob on the outline spoils the corners); the error then names the blob most
likely to be extra. The answer is either right or a :class:`GridNotFound` that says
which test failed.

Ties. At a roll near 45° (a quarter turn between two of a square grid's corners' ``u +
v``), two rotations score nearly the same and image noise picks one or the other from
frame to frame: the "top-left" rule is only stable away from that band (about
``TIE_BAND`` px of ``u + v``). A caller following the grid passes ``reference=`` (the
previous points) and gets the rotation nearest them instead
(:func:`match_rotation`; the tracker does).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from labkit import params
from labkit.vision import _fast
from labkit import _checks
from labkit.vision.spots import MIN_CONTRAST, Spots, _settings, _spots_from_kernel, compiled, detect_spots

__all__ = ["GridNotFound", "detect_grid", "grid_spots", "order_grid", "grid_rotations", "match_rotation",
           "homography_residual", "lattice", "LATTICE_TOLERANCE", "RESIDUAL_TOLERANCE", "RESIDUAL_GATE",
           "AREA_TOLERANCE", "ROUNDNESS_TOLERANCE", "SHAPE_FACTOR", "SHAPE_FLOOR", "TIE_BAND"]

#: The template's shape, (rows, cols): 5×5 spots (§2.2).
PAPER_GRID = (int(params.GRID_ROWS), int(params.GRID_COLS))
#: Largest distance, in grid cells, between a spot mapped by the corner homography and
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
#: Largest relative difference between a spot's area, scaled by its local cell area
#: (:func:`_spot_shape_outlier`), and the grid's mean. Under perspective a spot and the
#: cell around it are images of the same small patch of the plane, so the ratio is the
#: same for all spots. Measured on clean grids: at most 0.13 over 300 synthetic poses up
#: to 50° of tilt (99 % below 0.05), 0.05 on the ViSP photographs, 0.035 behind a k1 =
#: −0.35 lens; a spot with a fifth of its area hidden, or a 3 px blob touching it
#: (centroids 1 to 2 px off), measures 0.16 to 0.18.
AREA_TOLERANCE = 0.15
#: Largest relative difference between a spot's roundness and the grid's mean (all
#: spots of a plane share the tilt, so nearly the roundness). Clean grids: at most 0.10
#: synthetic, 0.19 on the ViSP photographs (their lens and lighting); a fifth hidden
#: or a blob touching: 0.2 to 0.4.
ROUNDNESS_TOLERANCE = 0.25
#: How lopsided a spot may be for the view (:func:`_spot_shape_outlier`), as a multiple
#: of the grid's median: the anisotropic part of a spot's second moments against a
#: round spot of the plane seen through the homography's local affine map at its node
#: (an isotropic blur does not enter), relative to the spot's size. Clean grids are
#: lopsided only by their noise, alike for all spots: the worst spot measures at most
#: 5.3 times the median over 300 synthetic poses up to 50° of tilt at noise 2, 4 and
#: 8 grey levels, 2.4 times on the ViSP photographs; a blob of 2 to 5 px radius near a
#: spot that pulls its centroid 0.2 px or more measures 12.8 times and above (200
#: random trials), 14.5 for 0.5 px or more.
SHAPE_FACTOR = 8.0
#: ... and at least this (a noise-free image's spots are all nearly perfect: ratios of
#: tiny numbers say nothing). Clean noise-free views measure at most 0.005; a blob
#: that pulls a centroid 0.5 px, 0.048 or more.
SHAPE_FLOOR = 0.01
#: Width, in px of ``u + v``, of the band in which two corners count as tied for
#: "nearest the top-left" in the documented order: outside it the choice is stable
#: against centroid noise (a few hundredths of a px); inside it (a square grid turned
#: by about 45°) either may be returned, so pass ``reference=`` to follow a grid.
TIE_BAND = 0.5
# A spot whose nearest neighbour is more than this many times the median
# nearest-neighbour distance is isolated (grid spots are one spacing from the next;
# 2.5 spacings leaves room for perspective foreshortening at 50° of tilt and for a
# missing neighbour).
_ISOLATED = 2.5
# Blobs whose area is more than this factor from the median (either way) are not grid
# spots: a grid's spots vary by much less under perspective (at most about 1.5 between
# the nearest and farthest at 50° of tilt), specks and merged blobs by more.
_AREA_FACTOR = 4.0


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
    return list(_rotations(*_checks.grid_shape(shape)))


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
    """
    rots = _rotations(*_checks.grid_shape(shape))
    ref = np.asarray(reference, dtype=float)
    known = np.isfinite(ref).all(axis=1)
    if not known.any():
        return rots[0], float("inf"), float("inf")
    cost = [float(np.linalg.norm(points[r][known] - ref[known], axis=1).mean()) for r in rots]
    best = int(np.argmin(cost))
    return rots[best], cost[best], min(c for i, c in enumerate(cost) if i != best)


@lru_cache(maxsize=64)
def lattice(rows: int, cols: int) -> np.ndarray:
    """The integer lattice ``(col, row)`` of a rows×cols grid in grid order.

    Parameters
    ----------
    rows, cols : int

    Returns
    -------
    numpy.ndarray, shape (rows*cols, 2), read-only
        Node ``k = row * cols + col`` at ``(col, row)``, in cells.
    """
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
    r = homography_residual(ordered, lattice(*shape))
    if r > RESIDUAL_TOLERANCE:
        rows, cols = shape
        raise GridNotFound(
            f"the spots are not a projected {rows}x{cols} grid: the least-squares homography leaves "
            f"a spot {r:.2f} cell off its node (tolerance {RESIDUAL_TOLERANCE}); a biased or extra spot?",
            n_spots, rows * cols)


def _check_points(points) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (n, 2), got {pts.shape}")
    if not np.isfinite(pts).all():
        bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
        raise ValueError(f"points must be finite; rows {bad[:5].tolist()} hold NaN or inf "
                         "(leave spots that were not measured out)")
    return pts


def _pick_rotation(pts, order, shape, reference):
    rows, cols = shape
    need = rows * cols
    if reference is not None:
        ref = np.asarray(reference, dtype=float)
        if ref.shape != (need, 2):
            raise ValueError(f"reference must have shape ({need}, 2), got {ref.shape}")
        perm, _, _ = match_rotation(pts[order], ref, shape)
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
    ValueError
        For points of the wrong shape or not finite.
    """
    rows, cols = _checks.grid_shape(shape)
    pts = _check_points(points)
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
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    H, _ = cv2.findHomography(src, dst, 0)
    if H is None:
        return float("inf")
    q = cv2.perspectiveTransform(src.reshape(-1, 1, 2), H).reshape(-1, 2)
    return float(np.abs(q - dst).max())


def _prune(spots: Spots, need: int, isolated: bool = False) -> Spots:
    """Leave out blobs unlike the grid's spots when there are more than ``need``: far
    from the median size (``_AREA_FACTOR``), then far from every other spot
    (``_ISOLATED``). With ``isolated``, isolated blobs are left out even when that
    leaves fewer than ``need`` (to say so in the error)."""
    if (len(spots) <= need and not isolated) or len(spots) <= 4:
        return spots  # (too few to tell a spot from a blob by its neighbours)
    a = spots.areas
    med = np.median(a)
    keep = (a > med / _AREA_FACTOR) & (a < med * _AREA_FACTOR)
    if keep.sum() >= need:
        spots = spots.take(keep)
    if len(spots) > need or (isolated and len(spots) > 4):
        nn = _nearest(spots.centroids)
        keep = nn < _ISOLATED * np.median(nn)
        if keep.sum() >= need or isolated:
            spots = spots.take(keep)
    return spots


def _nearest(c):
    d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(axis=2))
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def _spot_shape_outlier(spots: Spots, shape):
    """Why the spot (in grid order) least like the others is refused, or None when
    every spot is alike; and the corner fit's largest distance of a spot from its node,
    in cells.

    Two tests (:func:`labkit.vision._fast.grid_measures`). The area is compared after
    dividing by the local cell area, ``det G / w³`` for the lattice-to-image homography
    ``G`` through the four corners (``w`` its third row at the node): a spot and the
    cell around it are images of the same small patch of the plane, so their ratio
    does not change with perspective; likewise the roundness. And each spot's shape is
    compared with a round spot seen through ``G``'s local affine map at its node: a
    blob touching it makes it lopsided (``SHAPE_FACTOR``, ``SHAPE_FLOOR``).
    """
    rows, cols = shape
    f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    dev, i, a_dev, r_dev, k, skew, typical = _fast.grid_measures(
        f64(spots.centroids), f64(spots.areas), f64(spots.roundness), f64(spots.semi_axis), f64(spots.angle),
        rows, cols, AREA_TOLERANCE, ROUNDNESS_TOLERANCE)
    if skew > max(SHAPE_FLOOR, SHAPE_FACTOR * typical):
        return (f"the spot at {_fmt(spots.centroids[k])} is lopsided for the view ({skew:.3f}, "
                f"{skew / typical:.0f} times the grid's median {typical:.4f}; tolerance {SHAPE_FACTOR:g} times, "
                f"at least {SHAPE_FLOOR}): another blob touches it, or it is partly hidden"), dev
    if a_dev <= AREA_TOLERANCE and r_dev <= ROUNDNESS_TOLERANCE:
        return None, dev
    return (f"the spot at {_fmt(spots.centroids[i])} is unlike the others (area {a_dev:.0%} and "
            f"roundness {r_dev:.0%} off the grid's mean, tolerances {AREA_TOLERANCE:.0%} and "
            f"{ROUNDNESS_TOLERANCE:.0%}): partly hidden, or another blob touches it"), dev


def grid_spots(image, shape, polarity: str = "dark", reference=None, **spot_options) -> Spots:
    """The grid's spots, in grid order (what :func:`detect_grid` returns, with sizes).

    Parameters
    ----------
    image, shape, polarity, reference, **spot_options
        As for :func:`detect_grid`.

    Returns
    -------
    Spots
        ``rows*cols`` spots in grid order.

    Raises
    ------
    GridNotFound
        As :func:`detect_grid`; also when one spot's area (scaled by its cell's) or
        roundness is far from the others' (``AREA_TOLERANCE``, ``ROUNDNESS_TOLERANCE``):
        a spot partly hidden or touched by another blob, whose centroid is off by a
        pixel or more, is refused rather than returned.
    """
    image = _checks.image(image)
    _checks.polarity(polarity)
    shape = _checks.grid_shape(shape)
    return _ordered(detect_spots(image, polarity, **spot_options), shape, reference)


def _ordered(spots: Spots, shape, reference) -> Spots:
    """:func:`grid_spots` from the image's spots on."""
    rows, cols = shape
    need = rows * cols
    if len(spots) == 0 and spots.image_contrast < MIN_CONTRAST:
        raise GridNotFound(
            f"the image has no contrast ({spots.image_contrast:.0f} grey levels between its darkest "
            "and brightest parts): blank, saturated or unlit", 0, need)
    spots = _prune(spots, need)
    ordered = None
    if _fast.ENABLED and len(spots) == need and reference is None:
        # The usual case, compiled; an empty answer means a test failed, and the
        # reference below says which.
        order = _fast.order_grid(spots.centroids, rows, cols, LATTICE_TOLERANCE, _rotation_table(rows, cols))
        if len(order):
            ordered = spots.take(order)
    compiled = ordered is not None
    if ordered is None:
        try:
            order = order_grid(spots.centroids, (rows, cols), reference)
        except GridNotFound as exc:
            # An isolated blob among no more spots than nodes (then a spot is missing,
            # or the fit failed for it): leave it out and say where it is.
            pruned = _prune(spots, need, isolated=True)
            reason = exc.reason
            if len(pruned) < len(spots):
                gone = ", ".join(_fmt(p) for p in spots.centroids
                                 if not (pruned.centroids == p).all(axis=1).any())
                if len(pruned) < need:
                    reason = (f"too few spots: {len(pruned)} once the blob(s) at {gone}, far from the "
                              "others, are left out (a spot hidden or outside the image?)")
                else:
                    try:
                        ordered = pruned.take(order_grid(pruned.centroids, (rows, cols), reference))
                    except GridNotFound as exc2:
                        reason = f"{exc2.reason}; possible extra blob at {gone}"
            if ordered is None:
                raise GridNotFound(reason, len(spots), need, spots.at_border) from None
        else:
            ordered = spots.take(order)
    bad, dev = _spot_shape_outlier(ordered, (rows, cols))
    if compiled:
        # order_grid runs the residual test; the compiled ordering does not.
        try:
            _check_residual(ordered.centroids, (rows, cols), dev, len(spots))
        except GridNotFound as exc:
            raise GridNotFound(exc.reason, len(spots), need, spots.at_border) from None
    if bad is not None:
        raise GridNotFound(bad, len(spots), need, spots.at_border)
    return ordered


def detect_grid(image, shape=PAPER_GRID, polarity: str = "dark", reference=None, **spot_options) -> np.ndarray:
    """Find a rows×cols grid of spots and return their centroids in grid order.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    shape : (int, int)
        ``(rows, cols)`` of the grid, each >= 2 (default the paper's 5×5, §2.2).
    polarity : {"dark", "bright"}
        Black spots on white or white on black.
    reference : array_like, shape (rows*cols, 2), optional
        The grid's previous points (NaN rows allowed): return the rotation nearest them
        rather than the top-left rule, which is unstable near a 45° roll
        (``TIE_BAND``).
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
    if _fast.ENABLED and reference is None:
        rows, cols = _checks.grid_shape(shape)
        found = compiled(_fast.detect_grid, _settings(image, polarity, **spot_options), rows, cols,
                         LATTICE_TOLERANCE, _rotation_table(rows, cols), RESIDUAL_GATE, AREA_TOLERANCE,
                         ROUNDNESS_TOLERANCE, SHAPE_FLOOR, SHAPE_FACTOR)
        if found is not None:
            if found[0] == 6:
                return found[8]
            # Not the usual grid: the reference carries on from the spots found (5: all
            # measured; 0, 1: none) and says why; 2 leaves the spots to the reference too.
            spots = _spots_from_kernel(4 if found[0] == 5 else found[0], *found[1:8])
            if spots is not None:
                return _ordered(spots, (rows, cols), None).centroids
    return grid_spots(image, shape, polarity, reference, **spot_options).centroids
