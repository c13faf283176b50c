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

import numpy as np

from labkit import params
from labkit.vision import _fast
from labkit import _checks
from labkit.vision._ordering import (
    LATTICE_TOLERANCE,
    MAX_POINTS,
    RESIDUAL_GATE,
    RESIDUAL_TOLERANCE,
    TIE_BAND,
    GridNotFound,
    _check_reference,
    _check_unambiguous,
    _match_rotation,
    _check_residual,
    _fmt,
    _order_grid,
    lattice_groups,
    _rotation_table,
    _shape,
    grid_rotations,
    homography_residual,
    lattice,
    match_rotation,
    order_grid,
)
from labkit.vision.blobs import candidates
from labkit.vision.spots import (
    MIN_CONTRAST,
    Found,
    Spots,
    _settings,
    check_spot_options,
    compiled,
    first_stage,
    from_kernel,
    measured,
)

__all__ = ["GridNotFound", "detect_grid", "grid_spots", "order_grid", "grid_rotations", "match_rotation",
           "homography_residual", "lattice", "LATTICE_TOLERANCE", "RESIDUAL_TOLERANCE", "RESIDUAL_GATE",
           "AREA_TOLERANCE", "ROUNDNESS_TOLERANCE", "SHAPE_FACTOR", "SHAPE_FLOOR", "TIE_BAND", "MAX_POINTS"]

#: The template's shape, (rows, cols): 5×5 spots (§2.2).
PAPER_GRID = (int(params.GRID_ROWS), int(params.GRID_COLS))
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
# A spot whose nearest neighbour is more than this many times the median
# nearest-neighbour distance is isolated (grid spots are one spacing from the next;
# 2.5 spacings leaves room for perspective foreshortening at 50° of tilt and for a
# missing neighbour).
_ISOLATED = 2.5
# Blobs whose area is more than this factor from the median (either way) are not grid
# spots: a grid's spots vary by much less under perspective (at most about 1.5 between
# the nearest and farthest at 50° of tilt), specks and merged blobs by more.
_AREA_FACTOR = 4.0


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
        spots = spots._take(keep)
    if len(spots) > need or (isolated and len(spots) > 4):
        nn = _nearest(spots.centroids)
        keep = nn < _ISOLATED * np.median(nn)
        if keep.sum() >= need or isolated:
            spots = spots._take(keep)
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
    TypeError, ValueError
        As :func:`detect_grid`.
    """
    image = _checks.image(image)
    _checks.polarity(polarity)
    shape = _shape(shape)
    check_spot_options(spot_options)
    reference = _check_reference(reference, shape)
    s = _settings(image, polarity, **spot_options)
    return _grid_of(s, first_stage(s), shape, reference)


def _grid_of(s, found: Found, shape, reference) -> Spots:
    """:func:`grid_spots` from the detection's first stage on. Blobs still to measure
    are measured first only where they could be a grid's (a cluttered scene has many
    that cannot); if the grid is not among them, every blob, for the answer or the full
    reason."""
    if found.blobs is not None:
        chosen = candidates(found.blobs, shape[0] * shape[1])
        if chosen is not None:
            try:
                return _ordered(measured(s, found, chosen), shape, reference)
            except GridNotFound:
                pass
    return _ordered(measured(s, found), shape, reference)


def _lattice_groups(spots: Spots, need: int) -> list[np.ndarray]:
    """:func:`lattice_groups` of the measured spots (their areas and depths)."""
    return lattice_groups(spots.centroids, spots.areas, need, np.abs(spots.contrast))


def _ordered(spots: Spots, shape, reference) -> Spots:
    """:func:`grid_spots` from the image's spots on: among more blobs than nodes (a
    cluttered scene), the groups of lattice neighbours first (:func:`_lattice_groups`),
    then all of them, for the answer or the reason."""
    need = shape[0] * shape[1]
    if len(spots) > need:
        for members in _lattice_groups(spots, need):
            if len(members) == len(spots):
                break  # the group is all of them: no different question to ask
            try:
                found = _ordered_among(spots._take(np.isin(np.arange(len(spots)), members)), shape, reference)
            except GridNotFound:
                continue
            # The blobs left out must not make another grid with some of these spots
            # (a blob one spacing past the outline of a small grid can): then say so.
            at = {tuple(p): i for i, p in enumerate(spots.centroids.tolist())}
            order = np.array([at[tuple(p)] for p in found.centroids.tolist()])
            try:
                _check_unambiguous(spots.centroids, order, shape)
            except GridNotFound as exc:
                raise GridNotFound(exc.reason, len(spots), need, spots.at_border) from None
            return found
    return _ordered_among(spots, shape, reference)


def _ordered_among(spots: Spots, shape, reference) -> Spots:
    """:func:`_ordered` over exactly these spots."""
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
            ordered = spots._take(order)
    compiled = ordered is not None
    if ordered is None:
        try:
            order = _order_grid(spots.centroids, (rows, cols), reference)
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
                        ordered = pruned._take(_order_grid(pruned.centroids, (rows, cols), reference))
                    except GridNotFound as exc2:
                        reason = f"{exc2.reason}; possible extra blob at {gone}"
            if ordered is None:
                raise GridNotFound(reason, len(spots), need, spots.at_border) from None
        else:
            ordered = spots._take(order)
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
        For an image that is not 2-D uint8, an empty image, a bad shape or polarity, a
        ``reference`` that is not a (rows*cols, 2) array of real numbers (NaN allowed),
        or a spot option that :func:`labkit.vision.detect_spots` does not take or
        refuses.
    """
    if spot_options:
        check_spot_options(spot_options)
    if _fast.ENABLED:
        rows, cols = _shape(shape)
        reference = _check_reference(reference, (rows, cols))
        s = _settings(image, polarity, **spot_options)
        found = compiled(_fast.detect_grid, s, rows, cols, LATTICE_TOLERANCE, _rotation_table(rows, cols),
                         RESIDUAL_GATE, AREA_TOLERANCE, ROUNDNESS_TOLERANCE, SHAPE_FLOOR, SHAPE_FACTOR)
        if found is not None:
            if found[0] == _fast.GRID:
                if reference is None:
                    return found[10]
                # The kernel's order is one of the grid's rotations: turn it to the reference's.
                return found[10][_match_rotation(found[10], reference, (rows, cols))[0]]
            # Not the usual grid: carry on from the spots found (all measured, or none)
            # and say why, or from the blobs still to measure (UNUSUAL).
            return _grid_of(s, from_kernel(found), (rows, cols), reference).centroids
    return grid_spots(image, shape, polarity, reference, **spot_options).centroids
