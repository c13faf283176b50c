"""What a dot target's layout allows: its symmetries, and the spots a detection starts from.

*Symmetries.* A camera sees a target's printed face, never its mirror image, and an
image cannot tell the target from itself turned by a rotation in its plane that takes
every spot onto a spot of the same size. Those rotations, as permutations of the spots,
are the layout's symmetry group (:func:`target_symmetries`): four for a square grid, a
square ring or ViSP's four dots, two for an oblong grid, one when spots of different
sizes break the symmetry. Only a rotation about the spots' centroid can map a finite set
of points onto itself (a similarity that does keeps their centroid and the sum of their
squared distances from it, so its scale is 1), so the rotations tried are those that
take the spot farthest from the centroid onto a spot as far, and as large.

*Start.* Detection (:mod:`labkit.vision.target_detect`) starts each hypothesis from a
*basis*: four spots of the layout, mutually near, in convex position and far from
collinear, whose images among the image's spots give a homography (:func:`basis`).
"""

from __future__ import annotations

from functools import lru_cache
from itertools import combinations
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from labkit import _checks
from labkit.vision.target import DotTarget

__all__ = ["target_symmetries", "SYMMETRY_TOLERANCE", "MIN_CONDITION"]

#: How near, as a fraction of the smallest spot's diameter, a turned spot must fall to
#: another for the turn to be a symmetry (and how alike two diameters must be): a
#: thousandth, a hundredth of a millimetre on a centimetre spot, finer than printing.
SYMMETRY_TOLERANCE = 1e-3
#: Smallest conditioning of a basis (the least, over its four triangles, of twice the
#: triangle's area over its longest side squared; 0.5 for a square, 0 for three spots on
#: a line): a flatter basis gives a homography that noise in the image tilts too far.
MIN_CONDITION = 0.1
# Spots of the layout, nearest first, among which a basis is looked for around each spot.
_BASIS_NEIGHBOURS = 8
# An image point further from the basis's first spot than this many times the model's
# farthest basis spot can still be imaged nearer than it: a tilt of 35° shortens one
# direction by cos 35° = 0.82, perspective adds about 10 % across a target.
_RANK_STRETCH = 1.45
_BASIS_STARTS = 64


def target_symmetries(target: DotTarget) -> list[np.ndarray]:
    """The re-orderings of a target's spots that its image cannot tell apart.

    Parameters
    ----------
    target : DotTarget
        The layout (a :class:`~labkit.vision.DotGrid` or any other).

    Returns
    -------
    list of numpy.ndarray, each shape (n,), read-only
        Index arrays ``p`` such that ``points[p]`` is the same target, turned (the
        rotation about the centroid that takes spot ``p[k]`` onto spot ``k``, every spot
        onto one of its own diameter), counter-clockwise in the template frame from the
        identity, which is first. For a :class:`~labkit.vision.DotGrid` the same set as
        :func:`labkit.vision.grid_rotations`.

    Raises
    ------
    TypeError
        If ``target`` is not a :class:`~labkit.vision.DotTarget`.
    """
    _checks.instance("target", target, DotTarget, "a labkit.vision.DotTarget (a DotGrid, or any layout)")
    return list(_symmetries(target))


@lru_cache(maxsize=32)
def _symmetries(target: DotTarget) -> tuple:
    pos, d = target.positions, target.diameters
    n = len(pos)
    identity = np.arange(n)
    identity.flags.writeable = False
    if n == 1:
        return (identity,)
    tol = SYMMETRY_TOLERANCE * d.min()
    rel = pos - pos.mean(axis=0)
    radius = np.hypot(rel[:, 0], rel[:, 1])
    a = int(np.argmax(radius))
    tree = cKDTree(rel)
    found = []
    for b in np.flatnonzero((np.abs(radius - radius[a]) <= tol) & (np.abs(d - d[a]) <= tol)):
        turn = (np.arctan2(rel[b, 1], rel[b, 0]) - np.arctan2(rel[a, 1], rel[a, 0])) % (2 * np.pi)
        c, s = np.cos(turn), np.sin(turn)
        turned = rel @ np.array([[c, s], [-s, c]])  # each spot turned by `turn`
        gap, onto = tree.query(turned)
        if (gap <= tol).all() and (np.abs(d[onto] - d) <= tol).all() and len(np.unique(onto)) == n:
            p = np.empty(n, dtype=int)
            p[onto] = identity  # spot p[k] is turned onto spot k
            p.flags.writeable = False
            found.append((0.0 if b == a else turn, p))
    return tuple(p for _, p in sorted(found, key=lambda f: f[0]))


class Basis(NamedTuple):
    """Four spots of a layout to start hypotheses from (:func:`basis`)."""

    spots: np.ndarray  #: (4,) spot indices, turning the same way at each (:func:`_cyclic`)
    reach: int  #: the first spot's neighbours among which the other three lie, in any view
    condition: float  #: its conditioning (:data:`MIN_CONDITION`)


def _condition(q: np.ndarray) -> float:
    """Conditioning of four points in the order given, as :data:`MIN_CONDITION`
    describes; 0 when they are not in convex position in that cyclic order."""
    worst = np.inf
    for i in range(4):
        a, b, c = q[i], q[(i + 1) % 4], q[(i + 2) % 4]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if cross <= 0:
            return 0.0
        sides = max(np.sum((b - a) ** 2), np.sum((c - b) ** 2), np.sum((a - c) ** 2))
        worst = min(worst, cross / sides)
    return float(worst)


def _cyclic(q: np.ndarray) -> np.ndarray | None:
    """The order of four points, starting at the first, that goes round them with a
    positive turn at each (counter-clockwise for x right, y up; clockwise on a screen
    whose v points down); None when they are not in convex position."""
    for order in ((0, 1, 2, 3), (0, 1, 3, 2), (0, 2, 1, 3), (0, 2, 3, 1), (0, 3, 1, 2), (0, 3, 2, 1)):
        if _condition(q[list(order)]) > 0:
            return np.array(order)
    return None


@lru_cache(maxsize=32)
def basis(target: DotTarget) -> Basis | None:
    """The basis detection starts from: around each spot, its nearest spots, four
    in convex position conditioned at least :data:`MIN_CONDITION` (else the best
    conditioned); among them the one needing the fewest image neighbours (``reach``),
    then the best conditioned. None when no four spots are in convex position (fewer
    than four, or all on a line)."""
    pos = target.positions
    n = len(pos)
    if n < 4:
        return None
    tree = cKDTree(pos)
    k = min(n, _BASIS_NEIGHBOURS + 1)
    _, near = tree.query(pos, k=k)
    best, best_key = None, None
    # Around at most _BASIS_STARTS spots, spread over the numbering (a large layout's
    # bases are alike all over it).
    for i in np.unique(np.linspace(0, n - 1, min(n, _BASIS_STARTS)).astype(int)):
        for trio in combinations(near[i, 1:], 3):
            idx = np.array((i,) + trio)
            order = _cyclic(pos[idx])
            if order is None:
                continue
            idx = idx[order]
            cond = _condition(pos[idx])
            far = np.max(np.linalg.norm(pos[idx[1:]] - pos[i], axis=1))
            reach = int(np.sum(np.linalg.norm(pos - pos[i], axis=1) <= _RANK_STRETCH * far)) - 1
            key = (cond < MIN_CONDITION, reach if cond >= MIN_CONDITION else -cond, -cond)
            if best_key is None or key < best_key:
                best, best_key = Basis(idx, reach, cond), key
    if best is None or best.condition < 1e-6:
        return None
    best.spots.flags.writeable = False
    return best
