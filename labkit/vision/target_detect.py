"""Detection of any dot target: its spots, in the target's order, or a reason why not.

A :class:`~labkit.vision.DotGrid` is found by :func:`labkit.vision.detect_grid` (fast
and guarded against its own failures); every other layout by hypotheses of
correspondences, each tested against the whole layout.

Method. The image's spots are found (:func:`labkit.vision.detect_spots`). Four spots of
the layout, near each other and far from collinear (its *basis*,
:func:`labkit.vision.layouts.basis`), are imaged somewhere among them: each image spot
``c`` is tried as the first, and every three of its ``reach + CLUTTER_SLACK`` nearest
spots as the other three, in the one order that turns round them the way the basis
turns (a camera sees the printed face, never its mirror image), and only when their
areas over the basis spots' diameters squared are alike (sizes prune). The count of hypotheses
is so bounded by ``m · C(reach + CLUTTER_SLACK, 3)`` for ``m`` image spots (at most
:data:`MAX_CANDIDATES`), whatever the clutter. The four pairs give a homography (OpenCV's
``getPerspectiveTransform`` formula, batched); it must keep the face's orientation
everywhere on the target, and take every spot of the layout to within
``MATCH_TOLERANCE`` of its nearest neighbour's distance (measured in the image along the
homography's most shortened direction) of an image spot, a different one for each. A
hypothesis that passes is refined by the least-squares homography through all its
spots (``cv2.findHomography``), matched again, and kept only if

* the homography's largest residual, in units of the layout's median spacing between
  nearest spots, is within :data:`labkit.vision.grid.RESIDUAL_TOLERANCE`, and
* each spot's measured area, over the area the homography gives its circle (diameter
  squared times the local area scale), is within a factor ``SIZE_TOLERANCE`` of the
  median ratio: spots of different sizes are told apart, and a blob of the wrong size
  in a spot's place (clutter, a merged spot) refuses the match.

Order. The layout's symmetries (:func:`labkit.vision.target_symmetries`) turn one valid
match into others that the image cannot tell apart; these are one answer, returned in
the rotation whose spot 0 is imaged nearest the image's top-left corner (the smallest
``u + v``, then the smallest ``v``; a spot that every rotation keeps is passed over for
the next) — the rule of :mod:`labkit.vision.grid` — or, given ``reference``, nearest the
reference points. Near a tie (a square layout turned by about 45°) pass ``reference=``
to follow a target. Two valid matches that no symmetry relates (a layout that fits
the image's spots in two ways, or clutter that completes a second copy) are an error
saying "ambiguous", never a guess: the answer is right or a :class:`TargetNotFound`.

Limits. A layout needs four spots in convex position, not all on a line. A target of
four spots (ViSP's) has none left over to check a hypothesis against: it is found only
when the image holds no other blob (with more, any four in convex position fit, and
the answer is "ambiguous"). A layout's basis must be among its first spot's
``reach + CLUTTER_SLACK`` nearest image spots: more blobs of clutter between the
target's spots than ``CLUTTER_SLACK`` can hide the match (the answer is then
:class:`TargetNotFound`, or a match with blobs in place of spots if clutter mimics the
layout — which the residual and size tests make unlikely for layouts with many spots).
"""

from __future__ import annotations

from itertools import combinations

import cv2
import numpy as np
from scipy.spatial import cKDTree

from labkit import _checks
from labkit.vision._ordering import RESIDUAL_TOLERANCE, GridNotFound, homography_residual
from labkit.vision.grid import detect_grid, grid_spots
from labkit.vision.layouts import _symmetries, basis
from labkit.vision.spots import Spots, check_spot_options, detect_spots
from labkit.vision.target import DotGrid, DotTarget

__all__ = ["TargetNotFound", "detect_target", "target_spots", "MATCH_TOLERANCE", "SIZE_TOLERANCE",
           "CLUTTER_SLACK", "MAX_CANDIDATES"]

#: Largest distance of an image spot from where a hypothesis puts a layout's spot, as a
#: fraction of that spot's distance to its nearest neighbour on the target, imaged:
#: a third (as :data:`labkit.vision.grid.LATTICE_TOLERANCE`), which leaves any other
#: spot at least two thirds away.
MATCH_TOLERANCE = 0.33
#: Largest factor between a spot's measured area over its expected one and the median
#: of those ratios. Blur inflates small spots' areas more than large ones' (a 0.8 px blur
#: adds 10 % to a spot of 5 px radius, 4 % to one of 8 px); a spot 1.6 times another's
#: diameter is 2.56 times its area.
SIZE_TOLERANCE = 1.4
#: Image neighbours of a hypothesis's first spot searched beyond those the layout needs
#: (``Basis.reach``): room for blobs of clutter among the target's spots.
CLUTTER_SLACK = 4
#: Most spots an image may hold for a detection (hypotheses grow with them).
MAX_CANDIDATES = 400
# Hypotheses tested at once (memory: a few tens of MB for 25 spots).
_CHUNK = 16384


class TargetNotFound(GridNotFound):
    """No match of the target's layout among the image's spots.

    A :class:`~labkit.vision.GridNotFound`, so that one ``except`` catches both.

    Parameters
    ----------
    reason : str
        Which test failed, in words.
    n_spots : int
        Spots found.
    expected : int
        Spots the target has.
    at_border : int
        Blobs left out at the image border.
    """

    def __init__(self, reason: str, n_spots: int, expected: int, at_border: int = 0):
        super().__init__(reason, n_spots, expected, at_border)
        border = f", {at_border} more at the image border" if at_border else ""
        Exception.__init__(self, f"{reason} (found {n_spots} spots{border}; the target has {expected})")


def _check(image, target, polarity, reference, spot_options):
    _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")
    image = _checks.image(image)
    _checks.polarity(polarity)
    check_spot_options(spot_options)
    if reference is not None:
        reference = _checks.points("reference", reference, count=target.n, allow_nan=True)
    return image, reference


def _is_grid(target) -> bool:
    return isinstance(target, DotGrid) and target.rows >= 2 and target.cols >= 2


def detect_target(image, target: DotTarget, polarity: str = "dark", reference=None, **spot_options) -> np.ndarray:
    """Find a dot target and return its spots' centroids in the target's order.

    Parameters
    ----------
    image : numpy.ndarray, shape (height, width), uint8
        The grey image.
    target : DotTarget
        The layout: a :class:`~labkit.vision.DotGrid` (found by
        :func:`~labkit.vision.detect_grid`) or any other, with at least four spots in
        convex position.
    polarity : {"dark", "bright"}
        Black spots on white or white on black.
    reference : array_like, shape (n, 2), optional
        The target's previous points (NaN rows allowed): among the rotations its
        symmetry allows, return the one nearest them rather than the top-left rule.
    **spot_options
        Passed to :func:`labkit.vision.detect_spots` (``downsample``, ``min_area``, ...).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Subpixel centroids ``(u, v)``, px, spot ``k`` of the target in row ``k`` (see
        the module docstring for which rotation).

    Raises
    ------
    TargetNotFound
        If the spots found do not match the layout, or match it in two ways no symmetry
        relates ("ambiguous"); the message says which test failed.
    TypeError
        For an image that is not a uint8 array, a ``target`` that is not a
        :class:`~labkit.vision.DotTarget`, a ``polarity`` that is not a string, a
        ``reference`` that holds other than real numbers, or an unknown spot option.
    ValueError
        For an image that is not 2-D or is empty, an unknown polarity, a ``reference``
        not of shape (n, 2), a spot option that :func:`labkit.vision.detect_spots`
        refuses, or a layout with no four spots in convex position (fewer than four,
        or all on a line).
    """
    image, reference = _check(image, target, polarity, reference, spot_options)
    if _is_grid(target):
        try:
            return detect_grid(image, target.shape, polarity, reference, **spot_options)
        except TargetNotFound:
            raise
        except GridNotFound as exc:
            raise TargetNotFound(exc.reason, exc.n_spots, exc.expected, exc.at_border) from None
    return _target_spots(image, target, polarity, reference, spot_options).centroids


def target_spots(image, target: DotTarget, polarity: str = "dark", reference=None, **spot_options) -> Spots:
    """The target's spots, in its order (what :func:`detect_target` returns, with sizes).

    Parameters
    ----------
    image, target, polarity, reference, **spot_options
        As for :func:`detect_target`.

    Returns
    -------
    Spots
        ``target.n`` spots in the target's order: their areas, roundness and contrast
        too (a :class:`~labkit.vision.SpotTracker` can start from the centroids).

    Raises
    ------
    TargetNotFound, TypeError, ValueError
        As :func:`detect_target`.
    """
    image, reference = _check(image, target, polarity, reference, spot_options)
    return _target_spots(image, target, polarity, reference, spot_options)


def _target_spots(image, target, polarity, reference, spot_options) -> Spots:
    if _is_grid(target):
        try:
            return grid_spots(image, target.shape, polarity, reference, **spot_options)
        except GridNotFound as exc:
            raise TargetNotFound(exc.reason, exc.n_spots, exc.expected, exc.at_border) from None
    b = basis(target)
    if b is None:
        raise ValueError(f"target's layout cannot be detected: its {target.n} spot(s) hold no four in convex "
                         "position (fewer than four, or all on a line); detect_spots finds its spots unordered")
    spots = detect_spots(image, polarity, **spot_options)
    n, m = target.n, len(spots)
    if m < n:
        raise TargetNotFound("too few spots", m, n, spots.at_border)
    if m > MAX_CANDIDATES:
        raise TargetNotFound(f"too many blobs to search among (at most {MAX_CANDIDATES}): crop the image, or raise "
                             "min_area", m, n, spots.at_border)
    if n == 4 and m > 4:
        # Any four blobs in convex position fit four spots: with none left to check a
        # hypothesis against, the target is told from clutter only when it is alone.
        raise TargetNotFound("ambiguous: a layout of four spots has none left over to test a match, and the "
                             "image holds more blobs; any four in convex position would fit", m, n, spots.at_border)
    matches, best = _matches(spots, target, b)
    if not matches:
        raise TargetNotFound(f"no match of the layout fits the spots: the best hypothesis placed {best} of its "
                             f"{n} spots on an image spot, and none passed the residual and size tests", m, n,
                             spots.at_border)
    order = _choose(matches, spots, target, reference)
    return spots._take(order)


def _choose(matches: list, spots: Spots, target: DotTarget, reference) -> np.ndarray:
    """The one answer among valid matches (each an (n,) array of spot indices), in
    the rotation the rule picks; TargetNotFound when two differ beyond the symmetries."""
    group = _symmetries(target)
    first = matches[0]
    same = {tuple(first[p]) for p in group}
    for other in matches[1:]:
        if tuple(other) not in same:
            moved = np.flatnonzero(other != first)
            raise TargetNotFound(
                f"ambiguous: the layout fits the spots in two ways that no symmetry of it relates (spot "
                f"{moved[0]} at {_fmt(spots.centroids[first[moved[0]]])} or {_fmt(spots.centroids[other[moved[0]]])})",
                len(spots), target.n, spots.at_border)
    options = [first[p] for p in group]
    c = spots.centroids
    if reference is not None and np.isfinite(reference).all(axis=1).any():
        known = np.isfinite(reference).all(axis=1)
        cost = [np.linalg.norm(c[o][known] - reference[known], axis=1).mean() for o in options]
        return options[int(np.argmin(cost))]
    keys = [tuple(x for k in o for x in (c[k, 0] + c[k, 1], c[k, 1])) for o in options]
    return options[min(range(len(options)), key=keys.__getitem__)]


def _fmt(p) -> str:
    return f"({p[0]:.0f}, {p[1]:.0f})"


# --- hypotheses ----------------------------------------------------------------------

# The orders of four points that start at the first.
_ORDERS = np.array([(0, 1, 2, 3), (0, 1, 3, 2), (0, 2, 1, 3), (0, 2, 3, 1), (0, 3, 1, 2), (0, 3, 2, 1)])
# Smallest conditioning (as :data:`labkit.vision.layouts.MIN_CONDITION`) of four image
# spots for a hypothesis: a fifth of the flattest basis's, foreshortened at 70° of tilt.
_IMAGE_CONDITION = 0.02
# Largest factor between two basis spots' areas over their diameters squared, for a
# hypothesis to be tried: SIZE_TOLERANCE, and perspective's change of scale across four
# neighbouring spots (under 1.3 at 35° of tilt). Spots 1.6 times another's diameter
# measure 2 to 2.6 times its area over it (blur inflates the small more).
_BASIS_SIZE = 2.0
# Spots of the layout placed first, the nearest to the basis: most hypotheses fail on
# them, and the rest are placed only for those that pass.
_PROBES = 4


def _spacing(target: DotTarget) -> np.ndarray:
    """Each spot's distance to its nearest neighbour on the target, m."""
    gap, _ = cKDTree(target.positions).query(target.positions, k=2)
    return gap[:, 1]


def _hypotheses(c: np.ndarray, tree: cKDTree, reach: int):
    """Chunks of (h, 4) image spot indices: each spot, then three of its ``reach``
    nearest, in the order that turns positively at each (the basis's way)."""
    m = len(c)
    _, near = tree.query(c, k=reach + 1)
    trios = np.array(list(combinations(range(1, reach + 1), 3)))
    per = max(1, _CHUNK // len(trios))
    for start in range(0, m, per):
        rows = np.arange(start, min(m, start + per))
        idx = np.concatenate([np.repeat(rows, len(trios))[:, None], near[rows][:, trios].reshape(-1, 3)], axis=1)
        q = c[idx][:, _ORDERS]  # (h, 6, 4, 2)
        a, b, d = q, np.roll(q, -1, axis=2), np.roll(q, -2, axis=2)
        e1, e2 = b - a, d - b
        cross = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
        side = np.maximum(np.maximum((e1 ** 2).sum(-1), (e2 ** 2).sum(-1)), ((a - d) ** 2).sum(-1))
        with np.errstate(invalid="ignore", divide="ignore"):
            ok = (cross > _IMAGE_CONDITION * side).all(axis=2)
        hit = np.flatnonzero(ok.any(axis=1))
        yield idx[hit[:, None], _ORDERS[ok[hit].argmax(axis=1)]]


def _frames(p: np.ndarray) -> np.ndarray:
    """(..., 3, 3) matrices taking the projective basis e1, e2, e3, (1, 1, 1) to the four
    points ``p`` (..., 4, 2). ``_frames(q) @ inv(_frames(p))`` is the homography of
    OpenCV's getPerspectiveTransform from ``p`` to ``q``, for thousands of hypotheses at
    once (OpenCV takes one at a time)."""
    P = np.concatenate([p, np.ones(p.shape[:-1] + (1,))], axis=-1)
    A = np.swapaxes(P[..., :3, :], -1, -2)
    lam = np.linalg.solve(A, P[..., 3, :, None])[..., 0]
    return A * lam[..., None, :]


def _project(H: np.ndarray, pos: np.ndarray):
    """Where homographies ``H`` (h, 3, 3) put the points ``pos`` (n, 2): image points
    (h, n, 2), the smallest singular value and the determinant of the local Jacobian
    (h, n), and whether the face is seen as printed (not mirrored) everywhere (h,)."""
    Q = np.einsum("hij,nj->hni", H, np.concatenate([pos, np.ones((len(pos), 1))], axis=1))
    s = np.sign(Q[:, :1, 2])  # the scale's sign that puts the target in front
    w = Q[..., 2] * s
    H = H * s[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        uv = Q[..., :2] * s[:, :, None] / w[..., None]
        u, v = uv[..., 0], uv[..., 1]
        a = (H[:, None, 0, 0] - u * H[:, None, 2, 0]) / w
        b = (H[:, None, 0, 1] - u * H[:, None, 2, 1]) / w
        c = (H[:, None, 1, 0] - v * H[:, None, 2, 0]) / w
        d = (H[:, None, 1, 1] - v * H[:, None, 2, 1]) / w
        det = a * d - b * c
        f = a * a + b * b + c * c + d * d
        sigma = np.sqrt(np.maximum(f - np.sqrt(np.maximum(f * f - 4 * det * det, 0.0)), 0.0) / 2)
    front = (w > 0).all(axis=1) & (det > 0).all(axis=1) & np.isfinite(uv).all(axis=(1, 2))
    return uv, sigma, det, front


def _place(H, pos, gap, tree):
    """For each homography, the image spot nearest each of the points ``pos`` (h, n),
    and whether it is within tolerance (h, n); hypotheses that mirror the face are
    placed nowhere."""
    uv, sigma, _, front = _project(H, pos)
    uv[~front] = 0.0
    dist, idx = tree.query(uv.reshape(-1, 2))
    dist, idx = dist.reshape(uv.shape[:2]), idx.reshape(uv.shape[:2])
    with np.errstate(invalid="ignore"):
        placed = (dist <= MATCH_TOLERANCE * gap[None, :] * sigma) & front[:, None]
    return idx, placed


def _matches(spots: Spots, target: DotTarget, b) -> tuple[list, int]:
    """The valid matches (each an (n,) array of spot indices, refined and tested),
    stopping at two that no symmetry relates; and the most spots any hypothesis placed."""
    c, pos = spots.centroids, target.positions
    n = len(pos)
    tree = cKDTree(c)
    gap = _spacing(target)
    rest = np.setdiff1d(np.arange(n), b.spots)
    middle = pos[b.spots].mean(axis=0)
    rest = rest[np.argsort(np.linalg.norm(pos[rest] - middle, axis=1), kind="stable")]
    probes, later = rest[:_PROBES], rest[_PROBES:]
    model = _frames(pos[b.spots])
    want = target.diameters[b.spots] ** 2
    candidates, best = [], 4
    for quads in _hypotheses(c, tree, min(len(c) - 1, b.reach + CLUTTER_SLACK)):
        # Sizes first: the four spots' areas over their diameters squared must be alike.
        scale = spots.areas[quads] / want
        scale /= scale[:, :1]
        quads = quads[((scale < _BASIS_SIZE) & (scale > 1 / _BASIS_SIZE)).all(axis=1)]
        if not len(quads):
            continue
        H = _frames(c[quads]) @ np.linalg.inv(model)
        assign = np.empty((len(quads), n), dtype=int)
        assign[:, b.spots] = quads
        ok = np.ones(len(quads), dtype=bool)
        for group in (probes, later):
            if not len(group) or not ok.any():
                continue
            keep = np.flatnonzero(ok)
            idx, placed = _place(H[keep], pos[group], gap[group], tree)
            best = max(best, 4 + int(placed.sum(axis=1).max()) + (len(probes) if group is later else 0))
            assign[keep[:, None], group[None, :]] = idx
            ok[keep] = placed.all(axis=1)
        rows = assign[ok]
        distinct = (np.diff(np.sort(rows, axis=1), axis=1) != 0).all(axis=1)
        candidates.extend(map(tuple, np.unique(rows[distinct], axis=0)))
    return _valid(dict.fromkeys(candidates), spots, target, gap, tree), best


def _valid(candidates, spots, target, gap, tree) -> list:
    """The candidates that stay matched when refined and pass the residual and size
    tests, without repeats; stops at the first two no symmetry relates."""
    group = _symmetries(target)
    valid, classes = [], set()
    for a in candidates:
        a = _refined(np.array(a), spots, target, gap, tree)
        if a is None or tuple(a) in classes:
            continue
        valid.append(a)
        classes.update(tuple(a[p]) for p in group)
        if len(valid) > 1:
            break
    return valid


def _refined(a, spots, target, gap, tree):
    """Match ``a`` refined by the least-squares homography (matched again until it
    stays, a few times at most), or None when a test fails."""
    pos, c = target.positions, spots.centroids
    n = len(pos)
    for _ in range(3):
        H, _ = cv2.findHomography(pos, c[a], 0)
        if H is None:
            return None
        uv, sigma, det, front = _project(H[None], pos)
        if not front[0]:
            return None
        dist, idx = tree.query(uv[0])
        if (dist > MATCH_TOLERANCE * gap * sigma[0]).any() or len(np.unique(idx)) < n:
            return None
        if np.array_equal(idx, a):
            break
        a = idx
    else:
        return None
    if n > 4 and homography_residual(c[a], pos / np.median(gap)) > RESIDUAL_TOLERANCE:
        return None
    ratio = spots.areas[a] / (np.pi / 4 * target.diameters ** 2 * det[0])
    typical = np.median(ratio)
    if not (ratio > 0).all() or np.max(np.maximum(ratio / typical, typical / ratio)) > SIZE_TOLERANCE:
        return None
    return a
