"""From the shrunk image's blobs to measured spots: the middle of spot detection.

A blob is found on the shrunk image (:func:`labkit.vision.spots.shrink`), by OpenCV's
labelling (:func:`reference_blobs`) or by the compiled kernel (:func:`kernel_blobs`):
its coarse centre and extent, and the room its neighbours leave it. It is then
measured at full resolution (:func:`measure`): a first look over a window wide enough
for the coarse extent, then the moments over the smallest disc that holds the spot
(:func:`labkit.vision._fast.first_look`), and, for a spot whose neighbours leave no room for that disc, over
ellipses fitted to its own shape (:func:`refine_crowded`). In a cluttered scene most
blobs are no grid's spots: :func:`candidates` picks those that could be.

The measurement has two codings of the same steps, numpy (the reference) and the
compiled kernels (:mod:`labkit.vision._fast`), and both hand their moments to the same
compiled helpers for what follows (``sums_moments``, ``spot_props``).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np

from labkit.vision import _fast
from labkit.vision._ordering import lattice_groups
from labkit.vision.moments import (
    PLATEAU,
    RING,
    WindowMoments,
    _clip_to_plateau as clip_to_plateau,
    _gather as gather,
    _moment_matrix as moment_matrix,
    _moments_from_sums as moments_from_sums,
)

__all__ = ["Blobs", "reference_blobs", "kernel_blobs", "candidates", "measure", "refine_crowded",
           "stacked_blocks", "FIRST_LOOK_STEP", "INNER_SPAN", "CANDIDATE_ALIKE"]

# Pixel step of the first look at each blob (its offset, size and depth, which choose
# the measuring disc, to a whole pixel, and the plateau level): every second pixel of
# every second row: a quarter of the pixels. Against the look at every pixel, over 667
# isolated spots of 60 random grid views (noise 2, blur 0.8): semi-axis within 0.06 px
# rms, offset 0.03 px rms, depth 0.9 % rms; the disc's whole-pixel radius changes for
# one spot in 25, and the centroid accuracy not at all (0.0387 vs 0.0386 px rms).
FIRST_LOOK_STEP = 2
# Smaller discs offered inside a blob's first window, px: the first window overshoots
# the spot by the coarse extent's error (the shrink factor) and by the spread of sizes
# across a grid seen in perspective.
INNER_SPAN = 10
#: How alike two blobs' coarse areas must be to be lattice neighbours among the
#: candidates (:func:`candidates`): a coarse area is a few shrunk pixels, so within a
#: factor 3, where measured spots are held to 2.
CANDIDATE_ALIKE = 3.0


class Blobs(NamedTuple):
    """The blobs of the shrunk image that may be spots, before any is measured.

    ``lo`` and ``hi`` are the shrunk image's darkest and brightest levels, ``level`` the
    threshold (:func:`labkit.vision._fast.cuts`), ``at_border`` the blobs left out for
    touching its border; per blob
    kept, ``centre`` (n, 2) its coarse centre at full resolution, px, ``extent`` its
    coarse semi-extent, px, ``room`` the distance to the nearest other blob's edge less
    a blur allowance, px (:func:`labkit.vision._fast.room`), and ``area`` its area in
    shrunk pixels.
    """

    lo: float
    hi: float
    level: float
    at_border: int
    centre: np.ndarray
    extent: np.ndarray
    room: np.ndarray
    area: np.ndarray

    def __len__(self) -> int:
        return len(self.centre)


def reference_blobs(image, small, dark: bool, f: int, min_area: float, max_area: float,
                    min_contrast: float, tile: int = 0) -> Blobs:
    """The blobs of ``small`` (``image`` shrunk by ``f``), by OpenCV's threshold (one
    level, ``tile == 0``) or the local one of :func:`labkit.vision._fast.cuts` (blocks
    of ``tile`` shrunk px), and OpenCV's 8-connected labelling: the reference for the
    compiled :func:`kernel_blobs`.

    A blob is kept when its area (scaled to full resolution) is within a quarter of
    ``min_area`` and ``max_area``, it fills at least 0.3 of its bounding box (an
    ellipse fills π/4; lines and rings fill less) and it does not touch the border.
    No blob at all when the contrast ``hi - lo`` is below ``min_contrast``.
    """
    lo, hi, _, _ = cv2.minMaxLoc(small)
    none = np.zeros(0)
    if hi - lo < min_contrast:
        return Blobs(lo, hi, np.nan, 0, np.zeros((0, 2)), none, none, none)
    cut, side, level = _fast.cuts(small, lo, hi, tile, min_contrast, dark)
    if tile == 0:
        _, binary = cv2.threshold(small, level, 255, cv2.THRESH_BINARY_INV if dark else cv2.THRESH_BINARY)
    else:
        each = np.repeat(np.repeat(cut, side, axis=0), side, axis=1)[: small.shape[0], : small.shape[1]]
        binary = ((small <= each) if dark else (small > each)).astype(np.uint8)
    _, labels, stats, blob_centres = cv2.connectedComponentsWithStatsWithAlgorithm(binary, 8, cv2.CV_32S,
                                                                                    cv2.CCL_BBDT)
    x, y, w, hgt, area = stats[1:].T
    sh, sw = small.shape
    keep = (area * (f * f) >= 0.25 * min_area) & (area * (f * f) <= max_area)
    keep &= area >= 0.3 * w * hgt
    touching = (x == 0) | (y == 0) | (x + w == sw) | (y + hgt == sh)
    at_border = int(np.count_nonzero(keep & touching))
    keep &= ~touching
    # A shrunk pixel i covers full-resolution pixels f·i .. f·i + f - 1.
    centre = blob_centres[1:][keep] * f + (f - 1) / 2
    extent = np.maximum(w, hgt)[keep] * (f / 2)
    room = _fast.room(centre, extent, np.flatnonzero(keep).astype(np.int32), _fast.runs_of(labels), f)
    return Blobs(lo, hi, level, at_border, centre, extent, room, area[keep].astype(np.float64))


def kernel_blobs(lo, hi, level, at_border, blobs) -> Blobs:
    """The :class:`Blobs` of :func:`labkit.vision._fast.detect`'s answer (its ``lo``,
    ``hi``, ``level``, ``at_border`` and ``blobs`` array)."""
    return Blobs(float(lo), float(hi), float(level), int(at_border), blobs[:, :2], blobs[:, 2], blobs[:, 3],
                 blobs[:, 4])


def candidates(blobs: Blobs, need: int) -> np.ndarray | None:
    """The blobs that could be a ``need``-spot grid's, as indices, or None when that
    leaves none out: those in groups of coarse lattice neighbours
    (:func:`labkit.vision._ordering.lattice_groups` on the coarse centres and areas)."""
    if len(blobs) <= need:
        return None
    groups = lattice_groups(blobs.centre, blobs.area, need, alike=CANDIDATE_ALIKE)
    chosen = np.unique(np.concatenate(groups)) if groups else np.zeros(0, np.intp)
    return chosen if 0 < len(chosen) < len(blobs) else None


def measure(image, blobs: Blobs, f: int, margin: float, dark: bool, min_area: float, max_area: float,
            min_roundness: float, compiled: bool, chosen=None):
    """Measure the blobs (those at ``chosen``, or all) at full resolution.

    ``compiled`` picks the kernels (:func:`labkit.vision._fast.window_sums`, one call
    per outer radius) or numpy (the reference) for the windows' sums; the crowded spots'
    ellipses and the final tests are the same compiled helpers for both.

    Returns
    -------
    centroids : (n, 2) float64
    props : (7, n) float64
        As :func:`labkit.vision._fast.spot_props` (``good`` also False for a spot not
        wholly inside the image).
    outside : int
        Blobs too close to the image border to be measured (no room for a window, or a
        crowded spot's ellipse reaching out of the image).
    """
    centre, extent, room = blobs.centre, blobs.extent, blobs.room
    if chosen is not None:
        centre, extent, room = centre[chosen], extent[chosen], room[chosen]
    height, width = image.shape
    ic, outer = _fast.outer_radii(np.ascontiguousarray(centre), np.ascontiguousarray(extent),
                                  np.ascontiguousarray(room), f, float(margin), RING, width, height)
    # Empty or odd windows give NaNs here, which the final test drops.
    with np.errstate(divide="ignore", invalid="ignore"):
        m, semi, crowded, ok = (_sums_compiled if compiled else _sums_numpy)(image, ic, outer, extent, margin, dark)
        if crowded.any():
            m, semi, inside = refine_crowded(image, m, semi, crowded, margin, dark)
            ok &= inside
    props = _fast.spot_props(m.mass, m.cov, semi, crowded, float(min_area), float(max_area), float(min_roundness))
    props[6] *= ok
    return m.centroids, props, int(np.count_nonzero(~ok))


def _radius_groups(outer: np.ndarray, ok: np.ndarray) -> list:
    """The blobs by outer radius: ``(R, indices)``, the usual single group first."""
    if ok.all() and (outer == outer[0]).all():
        return [(int(outer[0]), np.arange(len(outer)))]
    return [(int(R), np.flatnonzero(ok & (outer == R))) for R in np.unique(outer[ok])]


def _blank(ic, outer, extent):
    """Before any blob is measured: which have room for a window (an outer radius of 2
    or more), their sums, disc centres, semi-axes and crowding as they stand."""
    n = len(ic)
    return outer >= 2, np.zeros((n, 9)), ic.copy(), np.array(extent, dtype=np.float64), np.zeros(n, dtype=bool)


def _sums_compiled(image, ic, outer, extent, margin, dark):
    """:func:`_sums_numpy` by :func:`labkit.vision._fast.window_sums`, one call per radius."""
    ok, S, centres, semi, crowded = _blank(ic, outer, extent)
    for R, sel in _radius_groups(outer, ok):
        S[sel], centres[sel], semi[sel], crowded[sel] = _fast.window_sums(
            image, np.ascontiguousarray(ic[sel]), R + RING, stacked_blocks(R, dark),
            moment_matrix(R, dark, FIRST_LOOK_STEP), FIRST_LOOK_STEP, max(2, R - INNER_SPAN), float(margin), dark,
            PLATEAU)
    return moments_from_sums(S, centres), semi, crowded & ok, ok


def _sums_numpy(image, ic, outer, extent, margin, dark):
    """Every blob's sums, in numpy: a first look in its window (every
    :data:`FIRST_LOOK_STEP`-th pixel), then the moments over the smallest disc that
    holds the spot around where that first look found it
    (:func:`labkit.vision._fast.first_look`, as the compiled path).

    Returns the moments, the first look's semi-axes, which spots are crowded and which
    had room for a window at all."""
    ok, S, centres, semi, crowded = _blank(ic, outer, extent)
    for R, sel in _radius_groups(outer, ok):
        S1 = (gather(image, ic[sel], R, FIRST_LOOK_STEP) @ moment_matrix(R, dark, FIRST_LOOK_STEP)).astype(np.float64)
        shift, r, short, a, level = _fast.first_look(S1, float(margin), max(2, R - INNER_SPAN), R, PLATEAU, dark)
        centres[sel] = ic[sel] + shift
        for radius in np.unique(r):
            these = r == radius
            W = clip_to_plateau(gather(image, centres[sel[these]], radius), level[these], dark)
            S[sel[these]] = W @ moment_matrix(int(radius), dark)
        semi[sel] = a
        crowded[sel] = short
    return moments_from_sums(S, centres), semi, crowded & ok, ok


def refine_crowded(image, m: WindowMoments, semi, crowded, margin, dark, rounds: int = 3):
    """Re-measure crowded spots over elliptical discs fitted to their own shape; a
    round disc small enough to miss the neighbours (or the image border) cuts the spot's
    long axis off, so the ellipse grows from that first, short estimate over a few
    rounds (:func:`labkit.vision._fast.refine_crowded`, every spot and round in one
    compiled call). Also says which spots lie wholly inside the image."""
    cen, mass, cov = m.centroids.copy(), m.mass.copy(), m.cov.copy()
    semi = np.array(semi, dtype=np.float64)
    inside = _fast.refine_crowded(image, cen, mass, cov, semi, np.asarray(crowded, dtype=np.bool_), float(margin),
                                  bool(dark), RING, PLATEAU, int(rounds))
    return WindowMoments(cen, mass, cov), semi, inside


@lru_cache(maxsize=64)
def stacked_blocks(outer: int, dark: bool) -> np.ndarray:
    """:func:`moment_matrix` of each radius ``max(2, outer - INNER_SPAN) .. outer`` as
    one (len(radii), P_outer, 9) array for the kernel, each on its own square window,
    in the first rows of its block (the rest zero)."""
    radii = range(max(2, outer - INNER_SPAN), outer + 1)
    P = (2 * (outer + RING) + 1) ** 2
    out = np.zeros((len(radii), P, 9), np.float32)
    for k, r in enumerate(radii):
        m = moment_matrix(int(r), dark)
        out[k, :len(m)] = m
    out.flags.writeable = False
    return out
